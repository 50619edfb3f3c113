"""The same core step live on rclpy and in the offline replay: record a live run two ways, replay it."""
import threading

from geometry_msgs.msg import Point
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from eyehand_common.bag import BagRecorder, read_bag
from eyehand_common.interfaces import DEFAULT, TOPICS
from eyehand_common.record import RecorderNode, parse_topic
from eyehand_common.replay import attach_step, replay
from test_replay import COMMAND as COMMAND_TOPIC, JOINTS, RESULT, TARGET, SaccadeStep
from helpers import wait_for  # noqa: E402


class CountingStep(SaccadeStep):
    types = {TARGET: Point}     # not a topic of the graph's contract

    def __init__(self):
        super().__init__()
        self.calls = 0

    def __call__(self, topic, msg, t_ns):
        out = super().__call__(topic, msg, t_ns)
        self.calls += 1
        return out


def test_live_run_recorded_two_ways_replays_identically(ros, tmp_path):
    talker, core_node = ros.create_node('live_talker'), ros.create_node('live_core')
    nodes = [talker, core_node]
    executor = SingleThreadedExecutor()
    stop = threading.Event()
    spinner = None
    step = CountingStep()
    try:
        with BagRecorder(tmp_path / 'outside') as outside, BagRecorder(tmp_path / 'inside') as inside:
            attach_step(core_node, step, recorder=inside)
            nodes.append(RecorderNode(outside, [parse_topic(t) for t in (
                JOINTS, f'{TARGET}:geometry_msgs/msg/Point', COMMAND_TOPIC, RESULT)], node_name='live_recorder'))
            for node in nodes[1:]:
                executor.add_node(node)

            def spin():
                while not stop.is_set():
                    executor.spin_once(timeout_sec=0.05)

            spinner = threading.Thread(target=spin)
            spinner.start()
            joints = talker.create_publisher(JointState, JOINTS, TOPICS[JOINTS].qos)
            target = talker.create_publisher(Point, TARGET, DEFAULT)   # what attach_step gives a topic off the contract
            assert wait_for(lambda: joints.get_subscription_count() == 2 and target.get_subscription_count() == 2)
            assert wait_for(lambda: core_node.count_subscribers(COMMAND_TOPIC) == 1
                            and core_node.count_subscribers(RESULT) == 1)
            pan = tilt = 0.0
            x, y = 230.0, 70.0
            for i in range(5):
                # causal hand-over: the next input only once the previous one was taken
                joints.publish(JointState(name=['pan', 'tilt'], position=[pan, tilt]))
                assert wait_for(lambda: step.calls == 2 * i + 1 and outside.message_counts[JOINTS] == i + 1)
                target.publish(Point(x=x, y=y))
                assert wait_for(lambda: outside.message_counts[RESULT] == i + 1
                                and outside.message_counts[COMMAND_TOPIC] == i + 1)
                pan, tilt = step.pan - 0.002 * (x - 160.0), step.tilt - 0.002 * (y - 120.0)
                x, y = 160.0 + 0.4 * (x - 160.0) + 0.3, 120.0 + 0.4 * (y - 120.0) - 0.2
            stop.set()
            spinner.join(5)
    finally:
        stop.set()
        if spinner is not None:
            spinner.join(5)
        executor.shutdown()
        for node in nodes:
            node.destroy_node()

    for bag in ('outside', 'inside'):
        report = replay(tmp_path / bag, [SaccadeStep()])
        assert report.ok, report.summary()
        assert report.inputs == {JOINTS: 5, TARGET: 5}
        assert len(report.recorded[RESULT]) == 5
    commands = [m.msg.data.tolist() for m in read_bag(tmp_path / 'inside', topics={COMMAND_TOPIC})]
    assert commands == [m.msg.data.tolist() for m in read_bag(tmp_path / 'outside', topics={COMMAND_TOPIC})]
    assert len(commands) == 5
    assert not replay(tmp_path / 'outside', [SaccadeStep(bug_at=5)]).ok
