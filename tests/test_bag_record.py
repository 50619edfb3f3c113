"""eyehand_record: raw subscriptions through the transport port into a rosbag2 bag."""
import os
import signal
import subprocess
import threading
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from conftest import VENV_BIN
from eyehand_common import messages
from eyehand_common.bag import BagError, BagRecorder, read_bag
from eyehand_common.record import KNOWN_TOPICS, Recording, main, parse_topic
from eyehand_common.transport import COMMAND, SENSOR_DATA, create_node
from helpers import wait_for  # noqa: E402

new = messages.new_message


def test_topic_specs():
    assert parse_topic('/stereo/left/image_raw') == ('/stereo/left/image_raw', 'sensor_msgs/msg/Image', SENSOR_DATA)
    assert parse_topic('/x:std_msgs/Int32') == ('/x', 'std_msgs/msg/Int32', COMMAND)
    assert parse_topic('/x:std_msgs/msg/Int32:sensor_data')[2] == SENSOR_DATA
    with pytest.raises(BagError, match='/x: not a known topic, give its type as /x:pkg/msg/Type'):
        parse_topic('/x')
    with pytest.raises(BagError, match='/x: unknown message type'):
        parse_topic('/x:std_msgs/msg/Nope')
    with pytest.raises(BagError, match="QoS 'fast' is not one of"):
        parse_topic('/x:std_msgs/msg/Int32:fast')
    for topic, (typename, _) in KNOWN_TOPICS.items():
        messages.check_type(typename)


def test_recording_stores_what_was_published(tmp_path):
    image = new('sensor_msgs/msg/Image', height=2, width=2, encoding='rgb8', step=6,
                data=np.arange(12, dtype=np.uint8))
    talker = create_node('bag_test_talker', [])
    listener = create_node('bag_test_recorder', [])
    stop = threading.Event()
    try:
        pubs = {
            '/stereo/left/image_raw': talker.create_publisher('sensor_msgs/msg/Image', '/stereo/left/image_raw',
                                                              SENSOR_DATA),
            '/foveation/result': talker.create_publisher('eyehand_msgs/msg/FoveationResult', '/foveation/result',
                                                         COMMAND),
        }
        with BagRecorder(tmp_path / 'run') as bag:
            recording = Recording(listener, bag, [parse_topic(t) for t in pubs])
            spinner = threading.Thread(target=recording.spin, kwargs={'stop': stop})
            spinner.start()
            assert wait_for(lambda: all(p.get_subscription_count() for p in pubs.values()))
            for i in range(5):
                pubs['/stereo/left/image_raw'].publish(image)
                pubs['/foveation/result'].publish(new('eyehand_msgs/msg/FoveationResult', saccade_count=i,
                                                      foveated_image=image))
                time.sleep(0.01)
            assert wait_for(lambda: sum(bag.message_counts.values()) == 10), bag.message_counts
            stop.set()
            spinner.join(5)
    finally:
        stop.set()
        talker.destroy()
        listener.destroy()
    back = list(read_bag(tmp_path / 'run'))
    assert [m.msg.saccade_count for m in back if m.topic == '/foveation/result'] == [0, 1, 2, 3, 4]
    assert all(bytes(m.msg.data) == bytes(range(12)) for m in back if m.topic == '/stereo/left/image_raw')
    stamps = [m.t_ns for m in back]
    assert stamps == sorted(stamps) and abs(stamps[0] / 1e9 - time.time()) < 60
    with open(tmp_path / 'run' / 'run.mcap', 'rb') as f:
        decoded = [m for _, _, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert sorted(getattr(m, 'saccade_count', -1) for m in decoded) == [-1] * 5 + [0, 1, 2, 3, 4]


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


@pytest.mark.processes
def test_ctrl_c_leaves_a_complete_bag(tmp_path):
    out = tmp_path / 'interrupted'
    env = dict(os.environ, EYEHAND_TRANSPORT='dds')
    proc = subprocess.Popen([str(VENV_BIN / 'eyehand_record'), '--topics', '/clock', '/scene/state:eyehand_msgs/msg/SceneState:command',
                             '--output', str(out), '--no-progress'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    talker = create_node('bag_test_clock', [])
    try:
        clock = talker.create_publisher('rosgraph_msgs/msg/Clock', '/clock', SENSOR_DATA)
        state = talker.create_publisher('eyehand_msgs/msg/SceneState', '/scene/state', COMMAND)
        assert wait_for(lambda: clock.get_subscription_count() and state.get_subscription_count(), 20)
        for i in range(20):
            clock.publish(new('rosgraph_msgs/msg/Clock', clock=new('builtin_interfaces/msg/Time', sec=i)))
            state.publish(new('eyehand_msgs/msg/SceneState', seed=i,
                              objects=[new('eyehand_msgs/msg/ObjectState', name=f'o{k}') for k in range(i % 3)]))
            time.sleep(0.01)
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        talker.destroy()
    assert proc.returncode == 0, stderr
    assert stdout.strip() == str(out)
    states = [m.msg for m in read_bag(out, topics={'/scene/state'})]
    assert [s.seed for s in states] == list(range(20))  # reliable: nothing lost
    assert [len(s.objects) for s in states[:3]] == [0, 1, 2]
    assert len(list(read_bag(out, topics={'/clock'}))) >= 15  # best effort, same host
