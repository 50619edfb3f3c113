"""rosbag2 recording: bags that independent readers (mcap + mcap-ros2-support) decode."""
import dataclasses
import threading

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from eyehand_common import messages
from eyehand_common.bag import BagError, BagRecorder, bag_topics, read_bag, rosbag_qos

new = messages.new_message


def stamp(t_ns):
    return new('builtin_interfaces/msg/Time', sec=t_ns // 10**9, nanosec=t_ns % 10**9)


def image(t_ns, seed):
    pixels = np.random.default_rng(seed).integers(0, 256, (4, 5, 3), dtype=np.uint8)
    return new('sensor_msgs/msg/Image', header=new('std_msgs/msg/Header', stamp=stamp(t_ns), frame_id='left_camera'),
               height=4, width=5, encoding='rgb8', is_bigendian=0, step=15, data=pixels.reshape(-1))


def episode():
    """(topic, typename, t_ns, msg) of a short synthetic episode, all four kinds of message."""
    items = []
    for i in range(3):
        t = 1_000_000_000 + i * 50_000_000
        items.append(('/stereo/left/image_raw', 'sensor_msgs/msg/Image', t, image(t, i)))
        items.append(('/joint_states', 'sensor_msgs/msg/JointState', t + 1, new(
            'sensor_msgs/msg/JointState', header=new('std_msgs/msg/Header', stamp=stamp(t)),
            name=['pan', 'tilt'], position=[0.1 * i, -0.2 * i], velocity=[], effort=[])))
        items.append(('/foveation/result', 'eyehand_msgs/msg/FoveationResult', t + 2, new(
            'eyehand_msgs/msg/FoveationResult', header=new('std_msgs/msg/Header', stamp=stamp(t)),
            success=i == 2, saccade_count=i + 1, goal_colour='red', centre_region=0.01,
            target_left=[160.5 + i, 120.25], target_right=[158.0, 119.0 - i], pan=0.3, tilt=-0.4,
            vergence=0.05, foveated_image=image(t, 10 + i))))
    point = new('trajectory_msgs/msg/JointTrajectoryPoint', positions=[0.0, 0.5, -1.0, 0.2, 0.3, 0.4],
                time_from_start=new('builtin_interfaces/msg/Duration', sec=2, nanosec=500))
    items.append(('/arm_controller/joint_trajectory', 'trajectory_msgs/msg/JointTrajectory', 1_200_000_000, new(
        'trajectory_msgs/msg/JointTrajectory', joint_names=[f'joint_{k}' for k in range(1, 7)], points=[point])))
    return items


def record(path, items, storage='mcap', as_bytes=False):
    with BagRecorder(path, storage=storage) as bag:
        for topic, typename in dict((t, n) for t, n, _, _ in items).items():
            bag.add_topic(topic, typename)
        for topic, typename, t_ns, msg in items:
            bag.write(topic, messages.serialize(msg) if as_bytes else msg, t_ns)
    return bag


def plain(msg):
    """A ROS message of any reader as nested Python values, for comparison across libraries."""
    if dataclasses.is_dataclass(msg):
        return {f.name: plain(getattr(msg, f.name)) for f in dataclasses.fields(msg) if not f.name.startswith('__')}
    if hasattr(msg, '__slots__'):
        return {name: plain(getattr(msg, name)) for name in msg.__slots__}
    if isinstance(msg, (bytes, bytearray, memoryview, np.ndarray)):
        return np.asarray(bytearray(msg) if isinstance(msg, (bytes, bytearray, memoryview)) else msg).tolist()
    if isinstance(msg, (list, tuple)):
        return [plain(v) for v in msg]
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
            'sensor_msgs/msg/Image': 'ros2msg', 'sensor_msgs/msg/JointState': 'ros2msg',
            'eyehand_msgs/msg/FoveationResult': 'ros2msg', 'trajectory_msgs/msg/JointTrajectory': 'ros2msg'}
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
    assert info['message_count'] == 10 and info['relative_file_paths'] == ['run.mcap']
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
            bag.write('/b' if i % 3 else '/a', new('std_msgs/msg/Int32', data=i), 5)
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
    from eyehand_common.transport import LATCHED, SENSOR_DATA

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
            bag.write('/b', new('std_msgs/msg/Int32'), 1)
        with pytest.raises(BagError, match='/a: cannot serialise a std_msgs/msg/String'):
            bag.write('/a', new('std_msgs/msg/String'), 1)
    with pytest.raises(BagError, match='recorder is closed'):
        bag.write('/a', new('std_msgs/msg/Int32'), 1)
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
                bag.write('/a', new('std_msgs/msg/Int32', data=i), i)
            raise KeyboardInterrupt
    assert [m.msg.data for m in read_bag(tmp_path / 'run')] == [0, 1, 2, 3, 4]


def test_concurrent_writers_lose_nothing(tmp_path):
    with BagRecorder(tmp_path / 'run') as bag:
        bag.add_topic('/a', 'std_msgs/msg/Int32')

        def writer(offset):
            for i in range(200):
                bag.write('/a', new('std_msgs/msg/Int32', data=offset + i), offset + i)

        threads = [threading.Thread(target=writer, args=(k * 1000,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    values = sorted(m.msg.data for m in read_bag(tmp_path / 'run'))
    assert values == sorted(k * 1000 + i for k in range(4) for i in range(200))
