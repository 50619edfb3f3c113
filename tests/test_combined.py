"""eval_combined: brick poses, the lift-and-hold judgement on ground truth, the summary and its table."""
import math

import numpy as np
import pytest

from eyehand_common import messages
from eyehand_grasp import combined
from eyehand_sim import config

new = messages.new_message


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


def _time(t):
    ns = int(round(t * 1e9))
    return new('builtin_interfaces/msg/Time', sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class FakeGraph:
    """Stands in for the node graph behind the driver's topics: answers a scene request with a
    scene state, a goal with a foveation result and a grasp result, and publishes the brick's
    ground truth every 0.1 s of sim time with height ``brick_z(t)``."""

    def __init__(self, fixated=True, grasped=True, brick_z=lambda t, t_lift: 0.012):
        self.fixated, self.grasped, self.brick_z = fixated, grasped, brick_z
        self.t = 10.0
        self.seed = 0
        self.t_lift = None
        self.pending = []

    def scene_state(self):
        z = self.brick_z(self.t, self.t_lift)
        pose = new('geometry_msgs/msg/Pose', position=new('geometry_msgs/msg/Point', x=0.1, y=-0.2, z=z))
        return new('eyehand_msgs/msg/SceneState', header=new('std_msgs/msg/Header', stamp=_time(self.t)),
                   seed=self.seed, brick_pose=pose)

    def on_publish(self, driver, topic, msg):
        if topic == combined.SCENE_REQUEST:
            self.seed = msg.seed
            self.t_lift = None
            self.pending.append((driver.scenes, self.scene_state()))
        elif topic == combined.FOVEATION_GOAL:
            self.pending.append((driver.foveations, new(
                'eyehand_msgs/msg/FoveationResult', success=self.fixated, saccade_count=3 if self.fixated else 10,
                goal_colour=msg.data, centre_region=0.0025, pan=0.1, tilt=0.6)))
            self.t_lift = self.t + 4.0
            plan = new('eyehand_msgs/msg/GraspPlan', pre_grasp_posture=np.full(6, 0.1), grasp_posture=np.full(6, 0.2),
                       recall_distance=1.5, winning_unit=7)
            ok = self.fixated and self.grasped
            self.pending.append((driver.grasps, new(
                'eyehand_msgs/msg/GraspResult', header=new('std_msgs/msg/Header', stamp=_time(self.t_lift)),
                success=ok, outcome='grasped' if ok else 'foveation_failed' if not self.fixated else 'missed',
                plan=plan, lift_height=0.06 if ok else 0.0)))

    def spin_once(self, driver):
        for box, msg in self.pending:
            box.append(msg)
        self.pending = []
        self.t += 0.1
        driver.scenes.append(self.scene_state())


class FakePublisher:
    def __init__(self, graph, driver, topic):
        self.graph, self.driver, self.topic = graph, driver, topic

    def publish(self, msg):
        self.graph.on_publish(self.driver, self.topic, msg)

    def get_subscription_count(self):
        return 1


class FakeNode:
    def __init__(self, graph, driver):
        self.graph, self.driver = graph, driver

    def spin_once(self, timeout_s):
        self.graph.spin_once(self.driver)

    def new_message(self, typename, **fields):
        return new(typename, **fields)


def driver_on(graph):
    driver = combined.TrialDriver.__new__(combined.TrialDriver)
    driver.goal_colour, driver.liveness = 'red', None
    driver.scenes, driver.foveations, driver.grasps = [], [], []
    driver.node = FakeNode(graph, driver)
    driver.scene_pub = FakePublisher(graph, driver, combined.SCENE_REQUEST)
    driver.goal_pub = FakePublisher(graph, driver, combined.FOVEATION_GOAL)
    return driver


def lifted_by(height, drop_after=None):
    def z(t, t_lift):
        if t_lift is None or t < t_lift - 1.0:
            return 0.012
        if drop_after is not None and t > t_lift + drop_after:
            return 0.012
        return 0.012 + height
    return z


@pytest.mark.parametrize('graph, outcome, grasped', [
    (FakeGraph(brick_z=lifted_by(0.06)), 'grasped', True),
    (FakeGraph(brick_z=lifted_by(0.06, drop_after=0.5)), 'dropped', False),   # lifted, lost within the second
    (FakeGraph(brick_z=lifted_by(0.03)), 'not_lifted', False),              # the node said grasped: 3 cm only
    (FakeGraph(grasped=False), 'missed', False),
    (FakeGraph(fixated=False), 'foveation_failed', False),
])
def test_a_trial_is_judged_on_the_ground_truth_through_the_hold(graph, outcome, grasped):
    record = driver_on(graph).trial(0, 123, (0.1, -0.2, 0.3), timeout_s=5.0)
    assert record['outcome'] == outcome and record['grasped'] is grasped
    assert record['fixated'] is graph.fixated and record['scene_seed'] == 123
    assert record['brick_pose'] == {'x': 0.1, 'y': -0.2, 'yaw': 0.3, 'z': 0.012}
    if graph.fixated and graph.grasped:
        assert record['hold_samples'] >= 10   # 1 s of ground truth at 10 Hz
        assert record['grasp_posture'] == [0.2] * 6 and record['winning_unit'] == 7


def test_a_silent_graph_is_an_error_naming_the_topic():
    graph = FakeGraph()
    driver = driver_on(graph)
    graph.on_publish = lambda *a: None
    with pytest.raises(combined.GraphError, match='/sim/scene_state'):
        driver.trial(0, 5, (0.1, -0.2, 0.3), timeout_s=0.3)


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
