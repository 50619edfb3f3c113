"""The same core step live on the transport and in the offline replay: record a live run, replay it."""
import threading

from eyehand_common import messages
from eyehand_common.bag import BagRecorder, read_bag
from eyehand_common.record import Recording, parse_topic
from eyehand_common.replay import attach_step, replay
from eyehand_common.transport import COMMAND, SENSOR_DATA, create_node
from test_replay import COMMAND as COMMAND_TOPIC, JOINTS, RESULT, TARGET, SaccadeStep
from helpers import wait_for  # noqa: E402

new = messages.new_message


class CountingStep(SaccadeStep):
    types = {TARGET: 'geometry_msgs/msg/Point'}

    def __init__(self):
        super().__init__()
        self.calls = 0

    def __call__(self, topic, msg, t_ns):
        out = super().__call__(topic, msg, t_ns)
        self.calls += 1
        return out


def spin_until(node, stop):
    while not stop.is_set():
        node.spin_once(0.05)


def test_live_run_recorded_two_ways_replays_identically(tmp_path):
    talker, core_node, recorder_node = (create_node(n, []) for n in ('live_talker', 'live_core', 'live_recorder'))
    stop = threading.Event()
    threads = []
    step = CountingStep()
    try:
        with BagRecorder(tmp_path / 'outside') as outside, BagRecorder(tmp_path / 'inside') as inside:
            attach_step(core_node, step, recorder=inside)
            Recording(recorder_node, outside, [parse_topic(t) for t in (JOINTS, f'{TARGET}:geometry_msgs/msg/Point',
                                                                         COMMAND_TOPIC, RESULT)])
            for node in (core_node, recorder_node):
                threads.append(threading.Thread(target=spin_until, args=(node, stop)))
                threads[-1].start()
            joints = talker.create_publisher('sensor_msgs/msg/JointState', JOINTS, SENSOR_DATA)
            target = talker.create_publisher('geometry_msgs/msg/Point', TARGET, COMMAND)
            assert wait_for(lambda: joints.get_subscription_count() == 2 and target.get_subscription_count() == 2)
            pan = tilt = 0.0
            x, y = 230.0, 70.0
            for i in range(5):
                # causal hand-over: the next input only once the previous one was taken
                joints.publish(new('sensor_msgs/msg/JointState', name=['pan', 'tilt'], position=[pan, tilt]))
                assert wait_for(lambda: step.calls == 2 * i + 1 and outside.message_counts[JOINTS] == i + 1)
                target.publish(new('geometry_msgs/msg/Point', x=x, y=y))
                assert wait_for(lambda: outside.message_counts[RESULT] == i + 1
                                and outside.message_counts[COMMAND_TOPIC] == i + 1)
                pan, tilt = step.pan - 0.002 * (x - 160.0), step.tilt - 0.002 * (y - 120.0)
                x, y = 160.0 + 0.4 * (x - 160.0) + 0.3, 120.0 + 0.4 * (y - 120.0) - 0.2
            stop.set()
            for t in threads:
                t.join(5)
    finally:
        stop.set()
        for node in (talker, core_node, recorder_node):
            node.destroy()

    for bag in ('outside', 'inside'):
        report = replay(tmp_path / bag, [SaccadeStep()])
        assert report.ok, report.summary()
        assert report.inputs == {JOINTS: 5, TARGET: 5}
        assert len(report.recorded[RESULT]) == 5
    commands = [m.msg.data.tolist() for m in read_bag(tmp_path / 'inside', topics={COMMAND_TOPIC})]
    assert commands == [m.msg.data.tolist() for m in read_bag(tmp_path / 'outside', topics={COMMAND_TOPIC})]
    assert not replay(tmp_path / 'outside', [SaccadeStep(bug_at=5)]).ok
