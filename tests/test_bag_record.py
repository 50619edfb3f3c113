"""eyehand_record: rclpy raw subscriptions of the contract's topics into a rosbag2 bag."""
import signal
import subprocess
import threading
import time

import pytest
from builtin_interfaces.msg import Time
from eyehand_msgs.msg import ArmControllerStatus, FoveationResult, ObjectState, SceneState
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image

from conftest import VENV_BIN
from eyehand_common import messages
from eyehand_common.bag import BagError, BagRecorder, read_bag
from eyehand_common.interfaces import DEFAULT, LATCHED, SENSOR_DATA, TOPICS
from eyehand_common.record import RecorderNode, all_topics, main, parse_topic, selected_topics
from helpers import wait_for


def test_topic_specs():
    assert parse_topic('/stereo/left/image_raw') == ('/stereo/left/image_raw', 'sensor_msgs/msg/Image', SENSOR_DATA)
    assert parse_topic('/sim/scene_state') == ('/sim/scene_state', 'eyehand_msgs/msg/SceneState', LATCHED)
    assert parse_topic('/arm_controller/status')[1] == 'eyehand_msgs/msg/ArmControllerStatus'
    assert parse_topic('/x:std_msgs/Int32') == ('/x', 'std_msgs/msg/Int32', DEFAULT)
    assert parse_topic('/x:std_msgs/msg/Int32:sensor_data')[2] == SENSOR_DATA
    # a known topic with its own type keeps the contract's QoS
    assert parse_topic('/joint_states:sensor_msgs/msg/JointState') == parse_topic('/joint_states')
    with pytest.raises(BagError, match='/x: not a topic of the eyehand graph, give its type as /x:pkg/msg/Type'):
        parse_topic('/x')
    with pytest.raises(BagError, match='/x: unknown message type'):
        parse_topic('/x:std_msgs/msg/Nope')
    with pytest.raises(BagError, match="QoS 'fast' is not one of"):
        parse_topic('/x:std_msgs/msg/Int32:fast')
    with pytest.raises(BagError, match='/arm_controller/status: the graph publishes it as '
                                       'eyehand_msgs/msg/ArmControllerStatus, not std_msgs/msg/String'):
        parse_topic('/arm_controller/status:std_msgs/msg/String')
    assert [t for t, _, _ in all_topics()] == list(TOPICS)
    for topic, typename, qos in all_topics():
        assert messages.message_class(typename) is TOPICS[topic].type and qos is TOPICS[topic].qos


def test_topics_of_a_type_are_left_out():
    without_images = [t for t, _, _ in selected_topics(exclude_types=['sensor_msgs/Image'])]
    assert without_images == [t for t in TOPICS if TOPICS[t].typename != 'sensor_msgs/msg/Image']
    assert '/stereo/left/camera_info' in without_images and '/stereo/left/image_raw' not in without_images
    assert selected_topics(['/clock', '/stereo/left/image_raw'], ['sensor_msgs/msg/Image']) == [
        parse_topic('/clock')]
    with pytest.raises(BagError, match="--exclude-topic-types: unknown message type 'sensor_msgs/msg/Picture'"):
        selected_topics(exclude_types=['sensor_msgs/msg/Picture'])
    with pytest.raises(BagError, match='no topic left to record without rosgraph_msgs/msg/Clock'):
        selected_topics(['/clock'], ['rosgraph_msgs/msg/Clock'])


def _spin_in_thread(executor, stop):
    def loop():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    return thread


def test_recording_stores_what_was_published(ros, tmp_path):
    image = Image(height=2, width=2, encoding='rgb8', step=6, data=bytes(range(12)))
    names = ('/stereo/left/image_raw', '/foveation/result', '/arm_controller/status')
    talker = Node('bag_test_talker')
    pubs = {n: talker.create_publisher(TOPICS[n].type, n, TOPICS[n].qos) for n in names}
    stop = threading.Event()
    executor = SingleThreadedExecutor()
    with BagRecorder(tmp_path / 'run') as bag:
        recorder = RecorderNode(bag, [parse_topic(n) for n in names], node_name='bag_test_recorder')
        executor.add_node(recorder)
        thread = _spin_in_thread(executor, stop)
        try:
            assert wait_for(lambda: all(p.get_subscription_count() for p in pubs.values()), 20)
            for i in range(5):
                pubs['/stereo/left/image_raw'].publish(image)
                pubs['/foveation/result'].publish(FoveationResult(saccade_count=i, foveated_image=image))
                pubs['/arm_controller/status'].publish(ArmControllerStatus(
                    trajectory_stamp=Time(sec=i), status=ArmControllerStatus.DONE, reason=f'r{i}'))
            assert wait_for(lambda: sum(bag.message_counts.values()) == 15, 20), bag.message_counts
        finally:
            stop.set()
            thread.join(5)
            executor.shutdown()
            recorder.destroy_node()
            talker.destroy_node()
    back = list(read_bag(tmp_path / 'run'))
    assert [m.msg.saccade_count for m in back if m.topic == '/foveation/result'] == [0, 1, 2, 3, 4]
    assert all(bytes(m.msg.data) == bytes(range(12)) for m in back if m.topic == '/stereo/left/image_raw')
    statuses = [m.msg for m in back if m.topic == '/arm_controller/status']
    assert [(s.trajectory_stamp.sec, s.status, s.reason) for s in statuses] == [(i, 1, f'r{i}') for i in range(5)]
    stamps = [m.t_ns for m in back]
    assert stamps == sorted(stamps) and abs(stamps[0] / 1e9 - time.time()) < 60
    # the bag holds the wire's CDR: the independent mcap readers decode it, eyehand_msgs types included
    with open(tmp_path / 'run' / 'run.mcap', 'rb') as f:
        decoded = [(c.topic, m) for _, c, _, m in make_reader(f, decoder_factories=[DecoderFactory()])
                   .iter_decoded_messages()]
    assert sorted(m.saccade_count for t, m in decoded if t == '/foveation/result') == [0, 1, 2, 3, 4]
    assert [m.reason for t, m in decoded if t == '/arm_controller/status'] == [f'r{i}' for i in range(5)]
    assert all(bytes(m.data) == bytes(range(12)) for t, m in decoded if t == '/stereo/left/image_raw')


def test_main_duration_and_existing_output(tmp_path, capsys):
    out = tmp_path / 'quiet'
    started = time.monotonic()
    assert main(['--topics', '/joint_states', '/x:std_msgs/msg/Int32', '--output', str(out),
                 '--duration', '0.3', '--no-progress', '--storage', 'sqlite3']) == 0
    assert time.monotonic() - started < 10
    assert capsys.readouterr().out.strip() == str(out)
    assert (out / 'quiet.db3').exists() and list(read_bag(out)) == []
    assert main(['--topics', '/joint_states', '--output', str(out), '--duration', '0.3', '--no-progress']) == 2
    assert 'exists already' in capsys.readouterr().err


def test_bad_ros_arguments_are_one_line(tmp_path, capsys):
    assert main(['--topics', '/joint_states', '--output', str(tmp_path / 'b'), '--no-progress',
                 '--ros-args', '-p', 'not a rule']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('eyehand_record: ') and 'parameter override' in err[0], err
    assert not (tmp_path / 'b').exists()


@pytest.mark.processes
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_leaves_a_complete_bag(ros, tmp_path, signum):
    out = tmp_path / 'interrupted'
    proc = subprocess.Popen([str(VENV_BIN / 'eyehand_record'), '--topics', '/clock',
                             '/scene/state:eyehand_msgs/msg/SceneState:latched', '--output', str(out),
                             '--no-progress'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    talker = Node('bag_test_clock')
    try:
        clock = talker.create_publisher(Clock, '/clock', TOPICS['/clock'].qos)
        # transient local with the whole stream in its history: a reader that matches this writer after the
        # first samples were sent still gets them (a volatile one would not), so "nothing lost" is well defined
        state = talker.create_publisher(SceneState, '/scene/state', QoSProfile(
            depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        assert wait_for(lambda: clock.get_subscription_count() and state.get_subscription_count(), 20)
        for i in range(20):
            state.publish(SceneState(seed=i, objects=[ObjectState(name=f'o{k}') for k in range(i % 3)]))
        # reliable: every sample acknowledged by the recorder's reader, so the recorder has discovered this
        # node (its /clock writer too, announced with it) and must write them all before it stops
        assert state.wait_for_all_acked(Duration(seconds=10))
        for i in range(20):
            clock.publish(Clock(clock=Time(sec=i)))
            time.sleep(0.01)   # paced, as the sim's stream: best effort samples are not flooded out
        state.publish(SceneState(seed=20))
        assert state.wait_for_all_acked(Duration(seconds=10))
        proc.send_signal(signum)
        stdout, stderr = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        talker.destroy_node()
    assert proc.returncode == 0, stderr
    assert stdout.strip() == str(out)
    assert 'Traceback' not in stderr
    states = [m.msg for m in read_bag(out, topics={'/scene/state'})]
    assert [s.seed for s in states] == list(range(21))  # reliable: nothing lost
    assert [len(s.objects) for s in states[:3]] == [0, 1, 2]
    assert len(list(read_bag(out, topics={'/clock'}))) >= 15  # best effort, same host
