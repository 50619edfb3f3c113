"""foveation_node on rclpy: closed loop with a rendered head in the test process, bad input, parameters."""
import math
import os
import time

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from eyehand_common.images import from_image_msg, to_image_msg
from eyehand_common.interfaces import TOPICS, time_msg
from eyehand_common.io import ModelFileError
from eyehand_common.node import ParameterError
from eyehand_experiments.foveation_collection import collect_geometric, make_geometry
from eyehand_foveation.controller import FoveationController
from eyehand_foveation.node import FoveationNode
from eyehand_sim.world import World

pytestmark = pytest.mark.slow


def _pub(node, name):
    t = TOPICS[name]
    return node.create_publisher(t.type, t.name, t.qos)


def _sub(node, name, callback):
    t = TOPICS[name]
    return node.create_subscription(t.type, t.name, callback, t.qos)


@pytest.fixture(scope='module')
def model_path(tmp_path_factory):
    _, sv = make_geometry()
    s = collect_geometric(40000, seed=31, progress=False)
    model = FoveationController(n_hidden=30, epochs=800, random_state=0, vergence_geometry=sv).fit(s['X'], s['Y'])
    return str(model.save(tmp_path_factory.mktemp('fov') / 'fov.npz'))


class Head:
    """A test head on rclpy: renders the World, publishes joint states and images, obeys commands."""

    def __init__(self, world, encoding='rgb8'):
        import rclpy

        self.world = world
        self.node = rclpy.create_node('test_head')
        self.js = _pub(self.node, '/joint_states')
        self.left = _pub(self.node, '/stereo/left/image_raw')
        self.right = _pub(self.node, '/stereo/right/image_raw')
        self.goal = _pub(self.node, '/foveation/goal')
        self.results, self.gazes, self.commands = [], [], []
        _sub(self.node, '/foveation/result', self.results.append)
        _sub(self.node, '/foveation/gaze', self.gazes.append)
        _sub(self.node, '/pan_tilt_controller/commands', self.on_command)
        self.t = 1.0
        self.encoding = encoding
        self.nan = False
        self.bad_every = 0   # > 0: every so many stereo pairs is a bgr8 pair (refused by the node)
        self.pairs = 0

    def on_command(self, msg):
        self.commands.append(list(msg.data))
        self.world.set_pan_tilt(*msg.data)

    def tick(self, images=True):
        self.t += 0.05
        stamp = time_msg(self.t)
        pan, tilt = self.world.pan_tilt()
        if self.nan:
            pan = math.nan
        self.js.publish(JointState(header=Header(stamp=stamp), name=['pan_joint', 'tilt_joint'],
                                   position=[float(pan), float(tilt)], velocity=[0.0, 0.0]))
        if images:
            left, right = self.world.render_stereo()
            if self.encoding == 'mono8':
                left, right = left[:, :, 0].copy(), right[:, :, 0].copy()
            left, right = to_image_msg(left, stamp=stamp, frame_id='left'), to_image_msg(right, stamp, 'right')
            self.pairs += 1
            if self.bad_every and self.pairs % self.bad_every == 0:
                left.encoding = right.encoding = 'bgr8'
            self.left.publish(left)
            self.right.publish(right)

    def destroy(self):
        self.node.destroy_node()


class Graph:
    """The node under test and the head, spun by one executor in the test thread."""

    def __init__(self, fov, head):
        self.fov, self.head = fov, head
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(fov)
        self.executor.add_node(head.node)

    def spin(self, n=6, timeout_s=0.005):
        for _ in range(n):
            self.executor.spin_once(timeout_sec=timeout_s)

    def wait_matched(self, timeout_s=10.0):
        """The head's publishers and subscriptions matched with the node's (DDS discovery)."""
        pubs = [self.head.js, self.head.left, self.head.right, self.head.goal]
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if all(p.get_subscription_count() > 0 for p in pubs) and all(
                    self.fov.count_subscribers(t) > 0 for t in ('/foveation/result', '/foveation/gaze',
                                                                '/pan_tilt_controller/commands')):
                return
            self.spin(1, 0.02)
        raise AssertionError('the test head and foveation_node did not match within 10 s')

    def run(self, until, timeout_s=30.0):
        end = time.monotonic() + timeout_s
        n = 0
        while not until() and time.monotonic() < end:
            self.head.tick(images=n % 2 == 1)
            n += 1
            self.spin()
        return until()

    def close(self):
        self.executor.shutdown()
        self.fov.destroy_node()
        self.head.destroy()


@pytest.fixture()
def world():
    w = World(gui=False, seed=4, num_objects=30)
    yield w
    w.close()


def fov_node(*params):
    return FoveationNode(cli_args=['--ros-args'] + [a for p in params for a in ('-p', p)])


def test_node_foveates_the_goal_colour_in_closed_loop(ros, model_path, world):
    graph = Graph(fov_node(f'model_path:={model_path}', 'centre_region:=0.01', 'settle_timeout_s:=3.0'),
                  Head(world))
    head = graph.head
    try:
        graph.wait_matched()
        # gaze near the brick so that the red brick is in both input images
        pan, tilt, _ = make_geometry()[0].gaze_at(world.brick_pose()[0] + np.array([0.08, 0.06, 0.0]))
        world.set_pan_tilt(pan, tilt)
        assert graph.run(lambda: len(head.gazes) > 2, 10), 'no gaze state'
        head.goal.publish(String(data='red'))
        assert graph.run(lambda: head.results, 60), 'no foveation result'
        r = head.results[0]
        assert r.success, r
        assert 1 <= r.saccade_count <= 10 and len(head.commands) == r.saccade_count
        assert r.goal_colour == 'red' and r.centre_region == pytest.approx(0.01)
        half = math.sqrt(0.01 * 256 * 192) / 2
        assert np.all(np.abs(np.asarray(r.target_left) - [128, 96]) <= half)
        assert np.all(np.abs(np.asarray(r.target_right) - [128, 96]) <= half)
        img = from_image_msg(r.foveated_image)
        assert img.shape == (192, 256, 3)
        assert (img[:, :, 0] > 150).sum() > 50   # the red brick is in the foveated image
        assert r.pan == pytest.approx(world.pan_tilt()[0], abs=1e-6)
        assert head.gazes[-1].vergence == pytest.approx(r.vergence)
    finally:
        graph.close()


def test_bad_input_gives_failure_results_and_the_node_keeps_running(ros, model_path, world, tmp_path):
    graph = Graph(fov_node(f'model_path:={model_path}', 'centre_region:=0.01', 'settle_timeout_s:=3.0'),
                  Head(world))
    head = graph.head
    try:
        graph.wait_matched()
        assert graph.run(lambda: len(head.gazes) > 2, 10), 'no gaze state'

        def goal(colour):
            n = len(head.results)
            head.goal.publish(String(data=colour))
            assert graph.run(lambda: len(head.results) > n, 30), f'no result for {colour!r}'
            return head.results[-1]

        r = goal('chartreuse')
        assert not r.success and r.goal_colour == 'chartreuse'
        head.encoding = 'mono8'   # every frame dropped: the goal ends on its own (settle) timeout
        assert not goal('red').success
        head.encoding = 'rgb8'
        head.nan = True
        assert not goal('red').success
        head.nan = False
        # no object of that colour in view: look away from the table
        world.set_pan_tilt(0.0, -0.3)
        assert not goal('red').success
        pan, tilt, _ = make_geometry()[0].gaze_at(world.brick_pose()[0])
        world.set_pan_tilt(pan + 0.05, tilt)
        assert goal('red').success   # still running and working after all that
        head.bad_every = 2            # every other stereo pair bgr8: dropped, the goal goes on with the next
        world.set_pan_tilt(pan + 0.12, tilt - 0.05)
        dropped = graph.fov.step.drop.counts.get('/stereo/left/image_raw', 0)
        r = goal('red')
        assert r.success and r.saccade_count >= 1
        assert graph.fov.step.drop.counts['/stereo/left/image_raw'] > dropped
    finally:
        graph.close()
    with pytest.raises(ModelFileError, match='none.npz: no such file; make a good one with: train_foveation '
                                             '--output .*none.npz'):
        fov_node(f'model_path:={tmp_path / "none.npz"}')


@pytest.mark.processes
def test_node_and_sim_node_in_separate_processes(ros, model_path):
    import subprocess
    import sys
    env = dict(os.environ, PYTHONUNBUFFERED='1')   # ROS_DOMAIN_ID: this session's (conftest)
    bin_dir = os.path.dirname(sys.executable)
    procs = [subprocess.Popen([os.path.join(bin_dir, 'sim_node'), '--ros-args', '-p', 'seed:=5', '-p', 'robot_seed:=ideal'], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True),
             subprocess.Popen([os.path.join(bin_dir, 'foveation_node'), '--ros-args', '-p',
                               f'model_path:={model_path}', '-p', 'centre_region:=0.0025'], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)]
    node = ros.create_node('test_goal')
    results, commands, gazes = [], [], []
    _sub(node, '/foveation/result', results.append)
    _sub(node, '/pan_tilt_controller/commands', lambda m: commands.append(list(m.data)))
    _sub(node, '/foveation/gaze', gazes.append)
    goal = _pub(node, '/foveation/goal')
    try:
        end = time.monotonic() + 60
        while (not gazes or goal.get_subscription_count() == 0) and time.monotonic() < end:
            ros.spin_once(node, timeout_sec=0.05)
        assert gazes, 'no gaze state: sim_node and foveation_node did not connect'
        goal.publish(String(data='red'))
        end = time.monotonic() + 60
        while not results and time.monotonic() < end:
            ros.spin_once(node, timeout_sec=0.05)
        assert results, 'no foveation result'
        r = results[0]
        assert r.success and r.goal_colour == 'red', r
        assert r.saccade_count == len(commands) and r.saccade_count <= 10
        half = math.sqrt(0.0025 * 256 * 192) / 2
        assert np.all(np.abs(np.asarray(r.target_left) - [128, 96]) <= half)
        assert abs(r.pan - commands[-1][0]) < 0.01 and abs(r.tilt - commands[-1][1]) < 0.01
    finally:
        node.destroy_node()
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                out, _ = p.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                out, _ = p.communicate()
            print(out[-3000:])


def test_bad_parameters_are_rejected_loudly(ros, model_path):
    for bad in ('centre_region:=1.5', 'centre_region:=0.0', 'max_saccades:=0', 'settle_timeout_s:=-1.0',
                'goal_topic:=relative', 'precise_region:=0.0025', 'precise_region:=-0.001'):
        with pytest.raises(ParameterError, match=bad.split(':=')[0]):
            fov_node(f'model_path:={model_path}', bad)


def test_parameters_are_described_read_only_and_refuse_changes(ros, model_path):
    from rclpy.parameter import Parameter

    fov = fov_node(f'model_path:={model_path}')
    try:
        descriptor = fov.describe_parameter('centre_region')
        assert descriptor.read_only and 'centre region' in descriptor.description.lower()
        assert descriptor.floating_point_range[0].to_value == 1.0
        result, = fov.set_parameters([Parameter('centre_region', value=0.01)])
        assert not result.successful and fov.param('centre_region') == pytest.approx(0.0025)
    finally:
        fov.destroy_node()


def test_use_sim_time_the_node_runs_on_clock_and_records_sim_time(ros, model_path, tmp_path):
    from rosgraph_msgs.msg import Clock

    from eyehand_common.bag import read_bag

    fov = fov_node(f'model_path:={model_path}', 'use_sim_time:=true', f'bag_path:={tmp_path / "bag"}')
    client = ros.create_node('test_clock')
    clock, joints = _pub(client, '/clock'), _pub(client, '/joint_states')
    gazes = []
    _sub(client, '/foveation/gaze', gazes.append)
    graph = None
    try:
        graph = SingleThreadedExecutor()
        graph.add_node(fov)
        graph.add_node(client)
        sim_ns = 1234_500_000_000
        end = time.monotonic() + 10
        while fov.get_clock().now().nanoseconds != sim_ns and time.monotonic() < end:
            clock.publish(Clock(clock=time_msg(sim_ns)))
            graph.spin_once(timeout_sec=0.02)
        assert fov.get_clock().now().nanoseconds == sim_ns, 'foveation_node did not take /clock'
        end = time.monotonic() + 10
        while not gazes and time.monotonic() < end:
            if joints.get_subscription_count():
                joints.publish(JointState(header=Header(stamp=time_msg(7.0)), name=['pan_joint', 'tilt_joint'],
                                          position=[0.1, -0.5], velocity=[0.0, 0.0]))
            graph.spin_once(timeout_sec=0.05)
        assert gazes and gazes[0].header.stamp.sec == 7      # the gaze keeps the joint state's stamp
    finally:
        if graph is not None:
            graph.shutdown()
        fov.destroy_node()                                    # closes the bag
        client.destroy_node()
    received = [m.t_ns for m in read_bag(tmp_path / 'bag', topics={'/joint_states', '/foveation/gaze'})]
    assert received and set(received) == {sim_ns}             # stamped with the sim clock, not the wall clock
