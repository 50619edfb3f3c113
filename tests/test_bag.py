"""rosbag2 recording: bags that independent readers (mcap + mcap-ros2-support) decode, written from the
generated message classes or from the exact CDR bytes rclpy puts on the wire."""
import array
import dataclasses
import threading

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration
from eyehand_msgs.msg import ArmControllerStatus, FoveationResult, ObjectState, SceneState
from geometry_msgs.msg import Point, Pose
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Header, Int32, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from eyehand_common import messages
from eyehand_common.bag import BagError, BagRecorder, bag_topics, read_bag, rosbag_qos
from eyehand_common.interfaces import LATCHED, SENSOR_DATA, time_msg


def stamp(t_ns):
    return time_msg(int(t_ns))


def image(t_ns, seed):
    pixels = np.random.default_rng(seed).integers(0, 256, (4, 5, 3), dtype=np.uint8)
    return Image(header=Header(stamp=stamp(t_ns), frame_id='left_camera'), height=4, width=5, encoding='rgb8',
                 is_bigendian=0, step=15, data=pixels.tobytes())


def trajectory():
    point = JointTrajectoryPoint(positions=[0.0, 0.5, -1.0, 0.2, 0.3, 0.4], time_from_start=Duration(sec=2, nanosec=500))
    return JointTrajectory(joint_names=[f'joint_{k}' for k in range(1, 7)], points=[point])


def episode():
    """(topic, typename, t_ns, msg) of a short synthetic episode: images, joint states, eyehand_msgs types
    (nested, with fixed arrays, sequences of messages and constants) and a trajectory."""
    items = []
    for i in range(3):
        t = 1_000_000_000 + i * 50_000_000
        items.append(('/stereo/left/image_raw', 'sensor_msgs/msg/Image', t, image(t, i)))
        items.append(('/joint_states', 'sensor_msgs/msg/JointState', t + 1, JointState(
            header=Header(stamp=stamp(t)), name=['pan', 'tilt'], position=[0.1 * i, -0.2 * i])))
        items.append(('/foveation/result', 'eyehand_msgs/msg/FoveationResult', t + 2, FoveationResult(
            header=Header(stamp=stamp(t)), success=i == 2, saccade_count=i + 1, goal_colour='red', centre_region=0.01,
            target_left=[160.5 + i, 120.25], target_right=[158.0, 119.0 - i], pan=0.3, tilt=-0.4,
            vergence=0.05, foveated_image=image(t, 10 + i))))
    items.append(('/arm_controller/joint_trajectory', 'trajectory_msgs/msg/JointTrajectory', 1_200_000_000,
                  trajectory()))
    items.append(('/arm_controller/status', 'eyehand_msgs/msg/ArmControllerStatus', 1_200_000_001, ArmControllerStatus(
        header=Header(stamp=stamp(1_200_000_000)), trajectory_stamp=stamp(1_100_000_000),
        status=ArmControllerStatus.REJECTED, reason='joint_3 beyond its limit')))
    items.append(('/sim/scene_state', 'eyehand_msgs/msg/SceneState', 1_200_000_002, SceneState(
        header=Header(stamp=stamp(1_200_000_000)), seed=7, brick_pose=Pose(position=Point(x=0.1, y=-0.2, z=0.012)),
        objects=[ObjectState(name=f'o{k}', colour='red', shape='box', size=[0.05, 0.05, 0.1 * k]) for k in range(2)])))
    return items


def record(path, items, storage='mcap', as_bytes=False):
    with BagRecorder(path, storage=storage) as bag:
        for topic, typename in dict((t, n) for t, n, _, _ in items).items():
            bag.add_topic(topic, typename)
        for topic, typename, t_ns, msg in items:
            bag.write(topic, messages.serialize(msg) if as_bytes else msg, t_ns)
    return bag


def plain(msg):
    """A ROS message of any reader (rclpy's generated classes, mcap_ros2's, rosbags' dataclasses) as nested
    Python values, for comparison across libraries."""
    if hasattr(type(msg), 'get_fields_and_field_types'):
        return {name: plain(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if dataclasses.is_dataclass(msg):
        return {f.name: plain(getattr(msg, f.name)) for f in dataclasses.fields(msg) if not f.name.startswith('__')}
    if isinstance(msg, (bytes, bytearray, memoryview)):
        return list(bytearray(msg))
    if isinstance(msg, (np.ndarray, array.array)):
        return np.asarray(msg).tolist()
    if isinstance(msg, (list, tuple)):
        return [plain(v) for v in msg]
    if hasattr(msg, '__slots__'):
        return {name: plain(getattr(msg, name)) for name in msg.__slots__}
    return msg


@pytest.mark.parametrize('as_bytes', [False, True])
def test_mcap_bag_is_decoded_by_the_independent_mcap_readers(tmp_path, as_bytes):
    items = episode()
    bag = record(tmp_path / 'run', items, as_bytes=as_bytes)
    files = sorted(p.name for p in (tmp_path / 'run').iterdir())
    assert files == ['metadata.yaml', 'run.mcap']
    assert bag.message_counts['/foveation/result'] == 3 and bag.closed

    with open(tmp_path / 'run' / 'run.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        assert {s.name: s.encoding for s in reader.get_summary().schemas.values()} == {
            n: 'ros2msg' for _, n, _, _ in items}
        decoded = list(reader.iter_decoded_messages(log_time_order=True))
    assert [(c.topic, s.name, m.log_time) for s, c, m, _ in decoded] == [(t, n, s) for t, n, s, _ in items]
    for (_, _, _, ros_msg), (_, _, _, original) in zip(decoded, items):
        assert plain(ros_msg) == plain(original)
    fov = decoded[2][3]
    assert fov.foveated_image.encoding == 'rgb8' and bytes(fov.foveated_image.data) == bytes(items[2][3].foveated_image.data)


def test_metadata_is_rosbag2_jazzy(tmp_path):
    record(tmp_path / 'run', episode())
    info = yaml.safe_load((tmp_path / 'run' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['message_count'] == 12 and info['relative_file_paths'] == ['run.mcap']
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    fov = topics['/foveation/result']
    assert fov['message_count'] == 3
    assert fov['topic_metadata']['type'] == 'eyehand_msgs/msg/FoveationResult'
    assert fov['topic_metadata']['type_description_hash'] == messages.type_hash('eyehand_msgs/msg/FoveationResult')
    assert fov['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'reliable'


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_read_bag_returns_what_was_written_in_order(tmp_path, storage):
    items = episode()
    record(tmp_path / 'run', items, storage=storage)
    back = list(read_bag(tmp_path / 'run'))
    assert [(m.topic, m.typename, m.t_ns) for m in back] == [(t, n, s) for t, n, s, _ in items]
    assert all(type(m.msg) is messages.message_class(m.typename) for m in back)
    assert [plain(m.msg) for m in back] == [plain(i[3]) for i in items]
    raw = list(read_bag(tmp_path / 'run', topics={'/joint_states'}, raw=True))
    assert [r.msg for r in raw] == [messages.serialize(i[3]) for i in items if i[0] == '/joint_states']
    assert bag_topics(tmp_path / 'run')['/stereo/left/image_raw'] == ('sensor_msgs/msg/Image', 3)
    if storage == 'sqlite3':
        assert (tmp_path / 'run' / 'run.db3').exists()


def test_equal_timestamps_keep_write_order(tmp_path):
    with BagRecorder(tmp_path / 'run') as bag:
        bag.add_topic('/a', 'std_msgs/msg/Int32')
        bag.add_topic('/b', 'std_msgs/msg/Int32')
        for i in range(20):
            bag.write('/b' if i % 3 else '/a', Int32(data=i), 5)
    assert [m.msg.data for m in read_bag(tmp_path / 'run')] == list(range(20))


def test_types_unknown_to_the_project_decode_from_the_embedded_definitions(tmp_path, monkeypatch):
    record(tmp_path / 'run', episode())
    from rosbags.typesys import Stores, get_typestore
    monkeypatch.setattr(messages, 'typestore', lambda: get_typestore(Stores.ROS2_JAZZY))
    back = [m for m in read_bag(tmp_path / 'run') if m.topic == '/foveation/result']
    assert [m.msg.saccade_count for m in back] == [1, 2, 3]
    assert back[0].msg.foveated_image.width == 5


def test_sensor_data_qos_is_stored(tmp_path):
    class Profile:
        reliability, durability, history, depth = 'best_effort', 'volatile', 'keep_last', 5

    with BagRecorder(tmp_path / 'run') as bag:
        bag.add_topic('/stereo/left/image_raw', 'sensor_msgs/Image', Profile())
    info = yaml.safe_load((tmp_path / 'run' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    qos = info['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles'][0]
    assert (qos['reliability'], qos['durability'], qos['history'], qos['depth']) == ('best_effort', 'volatile', 'keep_last', 5)
    assert info['topics_with_message_count'][0]['topic_metadata']['type'] == 'sensor_msgs/msg/Image'
    assert rosbag_qos(SENSOR_DATA)[:4] == rosbag_qos(Profile())[:4]
    latched = rosbag_qos(LATCHED)
    assert (latched.reliability.name, latched.durability.name, latched.depth) == ('RELIABLE', 'TRANSIENT_LOCAL', 1)
    assert rosbag_qos(3).depth == 3 and rosbag_qos(None).reliability.name == 'RELIABLE'
    Profile.reliability = 'sometimes'
    with pytest.raises(BagError, match="reliability 'sometimes'"):
        rosbag_qos(Profile())


def test_clear_errors(tmp_path):
    (tmp_path / 'taken').mkdir()
    with pytest.raises(BagError, match='taken: exists already'):
        BagRecorder(tmp_path / 'taken')
    with pytest.raises(BagError, match='storage must be one of mcap, sqlite3'):
        BagRecorder(tmp_path / 'x', storage='bag')
    with BagRecorder(tmp_path / 'run') as bag:
        with pytest.raises(BagError, match='/a: unknown message type'):
            bag.add_topic('/a', 'sensor_msgs/msg/Imag')
        bag.add_topic('/a', 'std_msgs/msg/Int32')
        with pytest.raises(BagError, match='/a: already recorded'):
            bag.add_topic('/a', 'std_msgs/msg/Int32')
        with pytest.raises(BagError, match='/b: not a recorded topic'):
            bag.write('/b', Int32(), 1)
        with pytest.raises(BagError, match='/a: recorded as std_msgs/msg/Int32, got a std_msgs/msg/String'):
            bag.write('/a', String(), 1)
        with pytest.raises(BagError, match='/a: timestamp must be >= 0 ns'):
            bag.write('/a', Int32(), -1)
    with pytest.raises(BagError, match='recorder is closed'):
        bag.write('/a', Int32(), 1)
    bag.close()
    with pytest.raises(BagError, match='absent: no such bag'):
        list(read_bag(tmp_path / 'absent'))
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='empty: not a readable rosbag2 bag'):
        bag_topics(tmp_path / 'empty')


def test_an_exception_inside_the_context_still_leaves_a_complete_bag(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with BagRecorder(tmp_path / 'run') as bag:
            bag.add_topic('/a', 'std_msgs/msg/Int32')
            for i in range(5):
                bag.write('/a', Int32(data=i), i)
            raise KeyboardInterrupt
    assert [m.msg.data for m in read_bag(tmp_path / 'run')] == [0, 1, 2, 3, 4]


def test_concurrent_writers_lose_nothing(tmp_path):
    with BagRecorder(tmp_path / 'run') as bag:
        bag.add_topic('/a', 'std_msgs/msg/Int32')

        def writer(offset):
            for i in range(200):
                bag.write('/a', Int32(data=offset + i), offset + i)

        threads = [threading.Thread(target=writer, args=(k * 1000,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    values = sorted(m.msg.data for m in read_bag(tmp_path / 'run'))
    assert values == sorted(k * 1000 + i for k in range(4) for i in range(200))


def test_rclpy_serialised_messages_go_to_the_bag_exact(tmp_path):
    # serialize_message leaves bytes at its end and in its padding uninitialised (these wheels): never record
    # its output as it is; messages.serialize gives the exact, canonical CDR that rosbags itself writes
    store = messages.typestore()
    for _, typename, _, msg in episode():
        exact = messages.serialize(msg)
        assert exact == bytes(store.serialize_cdr(store.deserialize_cdr(exact, typename), typename))
        assert plain(messages.deserialize(exact, typename)) == plain(msg)
    traj = trajectory()
    assert len(serialize_message(traj)) > len(messages.serialize(traj))   # the padding this guards against
    with BagRecorder(tmp_path / 'run') as bag:
        bag.add_topic('/arm_controller/joint_trajectory', 'trajectory_msgs/msg/JointTrajectory')
        bag.write('/arm_controller/joint_trajectory', traj, 1)
        bag.write('/arm_controller/joint_trajectory', messages.serialize(traj), 2)
    raw = [m.msg for m in read_bag(tmp_path / 'run', raw=True)]
    assert raw == [messages.serialize(traj)] * 2
    with open(tmp_path / 'run' / 'run.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        stored = [(m.data, decoded) for _, _, m, decoded in reader.iter_decoded_messages()]
    assert [data for data, _ in stored] == raw
    assert [plain(decoded) for _, decoded in stored] == [plain(traj)] * 2


def unclosed_mcap_messages(path):
    """What a stream reader (no summary, no index) decodes from an MCAP file whose writer is still open."""
    from mcap.reader import NonSeekingReader

    found = []
    with open(path, 'rb') as f:
        try:
            for _, channel, _, msg in NonSeekingReader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                    log_time_order=False):
                found.append((channel.topic, msg.data))
        except Exception:   # the file ends where the open chunk would start
            pass
    return found


def test_full_chunks_reach_the_file_before_the_bag_is_closed(tmp_path):
    with BagRecorder(tmp_path / 'run', chunk_bytes=2000, chunk_s=3600) as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String')
        for i in range(60):
            bag.write('/chatter', String(data=f'{i:03d}' + 'x' * 97), i)
        got = unclosed_mcap_messages(tmp_path / 'run' / 'run.mcap')
        # every closed chunk (2000 bytes: 17 records of 120 bytes each), none of the open one
        assert 30 <= len(got) < 60 and [d[:3] for _, d in got] == [f'{i:03d}' for i in range(len(got))]
    assert len(unclosed_mcap_messages(tmp_path / 'run' / 'run.mcap')) == 60


def test_an_old_chunk_reaches_the_file_on_flush(tmp_path):
    import time

    with BagRecorder(tmp_path / 'run', chunk_s=0.2) as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String')
        bag.write('/chatter', String(data='first'), 1)
        bag.flush()
        assert unclosed_mcap_messages(tmp_path / 'run' / 'run.mcap') == []    # 0.2 s not over yet
        time.sleep(0.25)
        bag.flush()
        assert unclosed_mcap_messages(tmp_path / 'run' / 'run.mcap') == [('/chatter', 'first')]
        bag.write('/chatter', String(data='second'), 2)
    assert [m.msg.data for m in read_bag(tmp_path / 'run')] == ['first', 'second']


@pytest.mark.parametrize('options, message', [(dict(chunk_bytes=0), 'chunk_bytes must be an integer in'),
                                              (dict(chunk_bytes=2**21), 'chunk_bytes must be an integer in'),
                                              (dict(chunk_s=0), 'chunk_s must be > 0 s')])
def test_chunk_limits_are_checked(tmp_path, options, message):
    with pytest.raises(BagError, match=message):
        BagRecorder(tmp_path / 'run', **options)


def test_sqlite3_messages_are_committed_before_the_bag_is_closed(tmp_path):
    import sqlite3
    import time

    with BagRecorder(tmp_path / 'run', storage='sqlite3', chunk_s=0.2) as bag:
        bag.add_topic('/chatter', 'std_msgs/msg/String')
        bag.write('/chatter', String(data='first'), 1)

        def committed():
            other = sqlite3.connect(tmp_path / 'run' / 'run.db3', timeout=5)
            try:
                return other.execute('SELECT COUNT(*) FROM messages').fetchone()[0]
            finally:
                other.close()
        assert committed() == 0
        time.sleep(0.25)
        bag.flush()
        assert committed() == 1
    assert [m.msg.data for m in read_bag(tmp_path / 'run')] == ['first']
