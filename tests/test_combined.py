"""eval_combined: brick poses, the wait for the graph, the lift-and-hold judgement on ground truth (against an
rclpy stand-in for the graph), the summary and its table, the graph's command lines."""
import contextlib
import math
import re
import threading

import numpy as np
import pytest
from eyehand_msgs.msg import FoveationResult, GraspPlan, GraspResult, SceneRequest, SceneState
from geometry_msgs.msg import Point, Pose
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header, String

from eyehand_common.interfaces import TOPICS, time_msg
from eyehand_experiments import combined
from eyehand_description import config


def test_brick_poses_are_seeded_in_the_reachable_region_and_do_not_depend_on_the_trial_count():
    poses, seeds = combined.brick_poses(50, seed=4)
    again, seeds_again = combined.brick_poses(50, seed=4)
    np.testing.assert_array_equal(poses, again)
    np.testing.assert_array_equal(seeds, seeds_again)
    first, first_seeds = combined.brick_poses(3, seed=4)
    np.testing.assert_array_equal(first, poses[:3])
    np.testing.assert_array_equal(first_seeds, seeds[:3])
    assert np.all((poses[:, 0] >= config.REACHABLE_RECT_X[0]) & (poses[:, 0] <= config.REACHABLE_RECT_X[1]))
    assert np.all((poses[:, 1] >= config.REACHABLE_RECT_Y[0]) & (poses[:, 1] <= config.REACHABLE_RECT_Y[1]))
    assert np.all(np.abs(poses[:, 2]) <= math.pi) and len(set(seeds.tolist())) == 50
    assert not np.allclose(combined.brick_poses(3, seed=5)[0], first)


class FakeGraph(Node):
    """An rclpy node standing in for the graph behind the driver's topics (contract types and QoS): answers a
    scene request with a scene state, a goal with a foveation result and a grasp result, runs sim time
    (0.1 s per 10 ms tick on /clock) and publishes the brick's ground truth every tick with height
    ``brick_z(t, t_lift)``."""

    def __init__(self, fixated=True, grasped=True, brick_z=lambda t, t_lift: 0.012, answer=True, answer_goal=True,
                 result_stamp=None, robot_seed=None):
        super().__init__('fake_graph')
        if robot_seed is not None:
            self.declare_parameter('robot_seed', robot_seed)
        self.fixated, self.grasped, self.brick_z, self.answer = fixated, grasped, brick_z, answer
        self.answer_goal, self.result_stamp = answer_goal, result_stamp
        self.t, self.seed, self.request_id, self.t_lift = 10.0, 0, 0, None
        self.requests = []
        pub = {n: self.create_publisher(TOPICS[n].type, n, TOPICS[n].qos)
               for n in ('/clock', combined.SCENE_STATE, combined.FOVEATION_RESULT, combined.GRASP_RESULT)}
        self.pub = pub
        self.create_subscription(SceneRequest, combined.SCENE_REQUEST, self.on_scene_request,
                                 TOPICS[combined.SCENE_REQUEST].qos)
        self.create_subscription(String, combined.FOVEATION_GOAL, self.on_goal, TOPICS[combined.FOVEATION_GOAL].qos)
        self.create_timer(0.01, self.tick)

    def scene_state(self):
        pose = Pose(position=Point(x=0.1, y=-0.2, z=self.brick_z(self.t, self.t_lift)))
        return SceneState(header=Header(stamp=time_msg(self.t)), seed=self.seed, request_id=self.request_id,
                          brick_pose=pose)

    def on_scene_request(self, msg):
        self.requests.append(msg)
        if self.answer:
            self.seed, self.request_id, self.t_lift = msg.seed, msg.request_id, None

    def on_goal(self, msg):
        if not (self.answer and self.answer_goal):
            return
        self.pub[combined.FOVEATION_RESULT].publish(FoveationResult(
            header=Header(stamp=time_msg(self.result_stamp or 0)), success=self.fixated, saccade_count=3 if self.fixated else 10, goal_colour=msg.data,
            centre_region=0.0025, pan=0.1, tilt=0.6))
        self.t_lift = self.t + 4.0
        plan = GraspPlan(pre_grasp_posture=np.full(6, 0.1), grasp_posture=np.full(6, 0.2), recall_distance=1.5,
                         winning_unit=7)
        ok = self.fixated and self.grasped
        self.pub[combined.GRASP_RESULT].publish(GraspResult(
            header=Header(stamp=time_msg(self.t_lift)), success=ok,
            outcome='grasped' if ok else 'foveation_failed' if not self.fixated else 'missed', plan=plan,
            lift_height=0.06 if ok else 0.0))

    def tick(self):
        self.t += 0.1
        self.pub['/clock'].publish(Clock(clock=time_msg(self.t)))
        if self.answer:
            self.pub[combined.SCENE_STATE].publish(self.scene_state())


@contextlib.contextmanager
def running(graph):
    """``graph`` spun in its own thread (the driver spins its own executor in the test's thread)."""
    executor = SingleThreadedExecutor()
    executor.add_node(graph)
    stop = threading.Event()

    def loop():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.02)
    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield graph
    finally:
        stop.set()
        thread.join(5)
        executor.shutdown()
        graph.destroy_node()


@contextlib.contextmanager
def driver(**kwargs):
    d = combined.TrialDriver(nodes=('fake_graph',), **kwargs)
    try:
        yield d
    finally:
        d.destroy()


def lifted_by(height, drop_after=None):
    def z(t, t_lift):
        if t_lift is None or t < t_lift - 1.0:
            return 0.012
        if drop_after is not None and t > t_lift + drop_after:
            return 0.012
        return 0.012 + height
    return z


@pytest.mark.parametrize('options, outcome, grasped', [
    (dict(brick_z=lifted_by(0.06)), 'grasped', True),
    (dict(brick_z=lifted_by(0.06, drop_after=0.5)), 'dropped', False),   # lifted, lost within the second
    (dict(brick_z=lifted_by(0.03)), 'not_lifted', False),              # the node said grasped: 3 cm only
    (dict(grasped=False), 'missed', False),
    (dict(fixated=False), 'foveation_failed', False),
])
def test_a_trial_is_judged_on_the_ground_truth_through_the_hold(ros, options, outcome, grasped):
    with running(FakeGraph(**options)) as graph, driver() as d:
        d.wait_for_graph(20)
        assert d.sim_time() is not None and d.get_parameter('use_sim_time').value is True
        record = d.trial(0, 123, (0.1, -0.2, 0.3), timeout_s=10.0)
    assert record['outcome'] == outcome and record['grasped'] is grasped
    assert record['fixated'] is graph.fixated and record['scene_seed'] == 123
    assert record['brick_pose'] == {'x': 0.1, 'y': -0.2, 'yaw': 0.3, 'z': 0.012}
    request, = graph.requests
    assert (request.seed, request.place_brick, request.brick_x, request.brick_yaw) == (123, True, 0.1, 0.3)
    if graph.fixated and graph.grasped:
        assert record['hold_samples'] >= 10   # 1 s of ground truth at 10 Hz
        assert record['grasp_posture'] == [0.2] * 6 and record['winning_unit'] == 7


def test_waiting_for_the_graph_names_what_is_missing(ros):
    with driver() as d:
        with pytest.raises(combined.GraphError) as err:
            d.wait_for_graph(0.3)
    message = str(err.value)
    assert message.startswith('the graph did not come up within 0.3 s: missing node fake_graph')
    for part in ('subscribers of /sim/scene_request (0 of 1 matched)', 'subscribers of /foveation/goal',
                 'a publisher of /foveation/result', 'a publisher of /grasp/result', 'a publisher of /clock'):
        assert part in message
    with running(FakeGraph()), driver() as d:
        d.wait_for_graph(20)
        with pytest.raises(combined.GraphError, match=r'subscribers of /sim/scene_request \(1 of 2 matched\)'):
            d.wait_for_graph(0.3, subscribers=2)   # a bag recorder that is not there


def test_the_robot_is_asked_of_the_simulator_and_a_silent_one_named(ros):
    for seed in ('ideal', 4):                      # a string or an integer, as -p robot_seed:= gives them
        with running(FakeGraph(robot_seed=seed)), driver() as d:
            assert d.simulated_robot(20, node='fake_graph') == str(seed)
    with running(FakeGraph()), driver() as d, pytest.raises(combined.GraphError, match='has no robot_seed'):
        d.simulated_robot(20, node='fake_graph')
    with driver() as d, pytest.raises(combined.GraphError, match="sim_node's parameter service did not come up"):
        d.simulated_robot(0.3)


def test_a_node_that_died_ends_the_wait(ros):
    def dead():
        raise combined.GraphError('node died: sim_node (exit code 2)')
    with driver(liveness=dead) as d, pytest.raises(combined.GraphError, match='sim_node'):
        d.wait_for_graph(20)


def test_a_silent_graph_is_an_error_naming_the_topic(ros):
    with running(FakeGraph(answer=False)) as graph, driver() as d:
        d.wait_for_graph(20)
        with pytest.raises(combined.GraphError, match='scene 5 on /sim/scene_state: nothing within 0.5 s'):
            d.trial(0, 5, (0.1, -0.2, 0.3), timeout_s=0.5)
    assert [r.seed for r in graph.requests] == [5]


def test_graph_processes_command_lines(tmp_path):
    graph = combined.GraphProcesses(tmp_path, 'fov.npz', 'grasp.npz', bin_dir=tmp_path / 'bin', env={},
                                    command_prefix={'sim_node': ['ip', 'netns', 'exec', 'eh_sim']},
                                    extra_args={'grasp_node': ['-p', 'x:=1']})
    assert graph.command('sim_node') == ['ip', 'netns', 'exec', 'eh_sim', str(tmp_path / 'bin' / 'sim_node'),
                                         '--ros-args', '-p', 'scene_state_rate_hz:=10.0']
    assert graph.command('foveation_node')[:4] == [str(tmp_path / 'bin' / 'foveation_node'), '--ros-args', '-p',
                                                   'use_sim_time:=true']
    assert 'model_path:=fov.npz' in graph.command('foveation_node')
    assert graph.command('grasp_node')[-2:] == ['-p', 'x:=1']
    ideal = combined.GraphProcesses(tmp_path, bin_dir=tmp_path / 'bin', env={}, robot_seed='ideal')
    assert ideal.command('sim_node')[-2:] == ['-p', 'robot_seed:=ideal']
    assert graph.env['PYTHONUNBUFFERED'] == '1'
    with pytest.raises(combined.GraphError, match='not a node of the graph: sim'):
        combined.GraphProcesses(tmp_path, command_prefix={'sim': ['x']})
    with pytest.raises(combined.GraphError, match='bin/sim_node not found'):
        graph.start()
    assert graph.procs == {}


def test_summary_counts_and_the_table():
    records = []
    for i, (fixated, saccades, outcome, grasped) in enumerate([(True, 1, 'grasped', True), (True, 4, 'missed', False),
                                                               (False, 10, 'foveation_failed', False),
                                                               (True, 3, 'grasped', True)]):
        records.append({'trial': i, 'brick_pose': {'x': 0.0, 'y': -0.2, 'yaw': 0.5}, 'fixated': fixated,
                        'saccades': saccades, 'outcome': outcome, 'grasped': grasped, 'seconds': 9.0,
                        'hold_lift_m': 0.06 if grasped else None})
    s = combined.summarise(records, seed=7)
    assert (s['trials'], s['seed'], s['fixated'], s['grasped'], s['fixated_and_grasped']) == (4, 7, 3, 2, 2)
    assert s['mean_saccades'] == pytest.approx(8 / 3)     # over the fixated trials, as the paper counts
    assert s['outcomes'] == {'foveation_failed': 1, 'grasped': 2, 'missed': 1}
    table = combined.format_table(records).splitlines()
    assert len(table) == 5 and 'foveation_failed' in table[3] and ' 60 ' in table[1]
    assert 'fixated 3/4' in combined.format_summary(s) and 'grasped (lifted >= 5 cm, held 1 s) 2/4' in \
        combined.format_summary(s)


def test_a_clock_that_jumps_back_loses_the_trial_with_the_reason_and_the_next_one_runs(ros):
    with running(FakeGraph(answer_goal=False, brick_z=lifted_by(0.06))) as graph, driver() as d:
        d.wait_for_graph(20)
        d.remember_graph()
        restart = threading.Timer(1.0, lambda: setattr(graph, 't', 0.3))   # the sim starting over
        restart.start()
        try:
            record = d.trial(0, 123, (0.1, -0.2, 0.3), timeout_s=20.0)
        finally:
            restart.cancel()
        assert record['outcome'] == 'node_lost' and not record['grasped'] and not record['fixated']
        assert re.fullmatch(r'sim_node restarted \(sim clock jumped back from \d+\.\d s to 0\.\d s\)', record['reason'])
        assert d.lost.nodes == ('sim_node',)
        assert 'trial 0 lost: sim_node restarted' in combined.format_table([record])
        d.recover(d.lost, 20)
        graph.answer_goal = True
        assert d.trial(1, 124, (0.1, -0.2, 0.3), timeout_s=20.0)['outcome'] == 'grasped'


def test_a_node_replaced_by_a_new_instance_loses_the_trial(ros):
    with running(FakeGraph(answer_goal=False)), driver() as d:
        d.wait_for_graph(20)
        d.remember_graph()
        with running(FakeGraph()):   # a second fake_graph: new endpoints under the same node name
            record = d.trial(0, 5, (0.1, -0.2, 0.3), timeout_s=20.0)
    assert record['outcome'] == 'node_lost'
    assert record['reason'] == 'fake_graph restarted (a new fake_graph joined the graph)'


def test_a_lost_node_that_does_not_come_back_is_an_error_naming_it(ros):
    with running(FakeGraph(answer_goal=False)), driver() as d:
        d.wait_for_graph(20)
        d.remember_graph()
        lost = combined.NodeLost('fake_graph left the graph', ['fake_graph'])
        with pytest.raises(combined.GraphError, match=r'fake_graph left the graph; not back within 0.5 s: no new '
                                                      r'fake_graph with all its topics'):
            d.recover(lost, 0.5)


def test_exit_status_names_the_signal_and_restart_only_knows_the_graphs_nodes(tmp_path):
    from eyehand_experiments import graph_processes
    assert graph_processes.exit_status(-9) == 'killed by SIGKILL' and graph_processes.exit_status(2) == 'exit code 2'
    with pytest.raises(graph_processes.GraphError, match='not a node of the graph: sim'):
        graph_processes.GraphProcesses(tmp_path).restart('sim')


def test_a_result_stamped_before_the_trials_scene_is_a_restarted_sim(ros):
    # the clock of a restarted sim may reach the driver after the result a node stamped with it
    with running(FakeGraph(result_stamp=0.4)), driver() as d:
        d.wait_for_graph(20)
        d.remember_graph()
        record = d.trial(0, 5, (0.1, -0.2, 0.3), timeout_s=20.0)
    assert record['outcome'] == 'node_lost' and d.lost.nodes == ('sim_node',)
    assert re.fullmatch(r'sim_node restarted \(sim clock jumped back from \d+\.\d s to 0\.4 s, the stamp of the '
                        r'foveation result\)', record['reason']), record['reason']



@pytest.mark.timeout(180)
def test_a_signal_while_messages_pour_in_ends_eval_combined_with_its_summary_not_a_traceback(ros):
    """A signal handler that raised KeyboardInterrupt could fire inside rclpy's conversion of a message,
    which came out as pybind11's 'Unable to convert call argument' RuntimeError and a traceback (seen
    in CI when run_graph.sh stopped the driver). The stop request is now checked between callbacks."""
    import random
    import signal
    import subprocess
    import time

    from eyehand_msgs.msg import ObjectState

    from conftest import VENV_BIN

    flood = ros.create_node('scene_state_flood')
    pub = flood.create_publisher(SceneState, combined.SCENE_STATE, TOPICS[combined.SCENE_STATE].qos)
    msg = SceneState(objects=[ObjectState(name=f'object_{i}', colour='red', shape='box') for i in range(300)])
    pouring = threading.Event()
    pouring.set()

    def pour():
        while pouring.is_set():
            pub.publish(msg)
    thread = threading.Thread(target=pour, daemon=True)
    thread.start()
    rng = random.Random(0)
    try:
        for attempt in range(6):
            driver = subprocess.Popen([str(VENV_BIN / 'eval_combined'), '--trials', '2', '--graph-timeout-s', '60',
                                       '--no-progress'], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                end = time.monotonic() + 30
                while pub.get_subscription_count() < 1 and time.monotonic() < end:
                    time.sleep(0.05)
                assert pub.get_subscription_count() >= 1, 'eval_combined never subscribed the scene state'
                time.sleep(rng.uniform(0.3, 1.0))
                driver.send_signal(signal.SIGINT)
                out, err = driver.communicate(timeout=30)
            finally:
                if driver.poll() is None:
                    driver.kill()
                    driver.communicate()
            assert 'Traceback' not in err, f'attempt {attempt}: {err}'
            assert driver.returncode == 1 and 'stopped after 0 of 2 trials: interrupted' in err, err
            while pub.get_subscription_count() > 0 and time.monotonic() < end:
                time.sleep(0.05)
    finally:
        pouring.clear()
        thread.join(5)
        flood.destroy_node()
