"""ROS 2 wire compatibility of the dds adapter: names, CDR bytes, USER_DATA, QoS."""
import os
import time

import numpy as np
import pytest

os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
os.environ['EYEHAND_TRANSPORT'] = 'dds'

from rosbags.interfaces import Nodetype  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from eyehand_common import messages  # noqa: E402
from eyehand_common.transport import COMMAND, LATCHED, SENSOR_DATA, create_node  # noqa: E402
from eyehand_common.transport import _cyclone  # noqa: E402
from helpers import wait_for  # noqa: E402

STANDARD = ['sensor_msgs/msg/Image', 'sensor_msgs/msg/CameraInfo', 'sensor_msgs/msg/JointState',
            'trajectory_msgs/msg/JointTrajectory', 'std_msgs/msg/Float64MultiArray', 'rosgraph_msgs/msg/Clock']
TYPES = STANDARD + messages.own_message_types()


def populated(typename, rng):
    """A message with every field set to a non-default value."""
    def value(desc):
        kind = desc[0]
        if kind == Nodetype.NAME:
            return populated(desc[1], rng)
        if kind == Nodetype.BASE:
            base = desc[1][0]
            if base == 'string':
                return 'x' * int(rng.integers(1, 7))
            if base == 'bool':
                return True
            if base.startswith('float'):
                return float(rng.normal())
            return int(rng.integers(1, 100))
        sub, length = desc[1]
        n = length if kind == Nodetype.ARRAY else int(rng.integers(1, 5))
        if sub[0] == Nodetype.BASE and sub[1][0] not in ('string',):
            base = sub[1][0]
            if base.startswith('float'):
                return rng.normal(size=n)
            if base == 'bool':
                return np.ones(n, bool)
            return rng.integers(1, 100, size=n).astype(messages._dtype(base))
        return [value(sub) for _ in range(n)]
    return messages.new_message(typename, **{f: value(d) for f, d in messages.fields_of(typename)})


def independent_store():
    """A rosbags store built here, not the one the transport uses."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in messages.msg_dir().glob('*.msg'):
        types.update(get_types_from_msg(path.read_text(), f'eyehand_msgs/msg/{path.stem}'))
    store.register(types)
    return store


@pytest.fixture(scope='module')
def node():
    n = create_node('wire_test')
    yield n
    n.destroy()


@pytest.mark.parametrize('typename', TYPES)
def test_payload_is_rosbags_cdr_byte_for_byte(node, typename):
    rng = np.random.default_rng(len(typename))
    msg = populated(typename, rng)
    topic = '/wire/' + typename.replace('/', '_')
    pub = node.create_publisher(typename, topic, COMMAND)
    raw = _cyclone.RawReader(topic, typename, COMMAND)
    try:
        assert wait_for(lambda: pub.get_subscription_count() > 0)
        pub.publish(msg)
        samples = []
        assert wait_for(lambda: samples.extend(raw.take()) or samples)
        data = samples[0][0]
        expected = bytes(independent_store().serialize_cdr(msg, typename))
        assert data[:4] == b'\x00\x01\x00\x00'  # XCDR1, little endian, no options
        # Cyclone carries whole 4-byte units; the tail is zero padding as rmw_cyclonedds writes it
        assert data == expected + b'\0' * (-len(expected) % 4)
        assert messages.serialize(messages.deserialize(data, typename)) == expected
    finally:
        raw.close()
        pub.destroy()


def foreign_reader(topic, typename, qos):
    """A plain cyclonedds reader in another participant, as a ROS 2 peer would be."""
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    dp = DomainParticipant(_cyclone.domain_id())
    rel = Policy.Reliability.Reliable(0) if qos.reliable else Policy.Reliability.BestEffort
    reader = DataReader(dp, Topic(dp, 'rt' + topic, _cyclone.idl_type(typename)), Qos(rel))
    return dp, reader


@pytest.mark.parametrize('qos', [SENSOR_DATA, COMMAND, LATCHED], ids=lambda q: q.name)
def test_remote_peer_sees_ros2_names_typehash_and_qos(node, qos):
    from cyclonedds.core import Policy

    typename = 'sensor_msgs/msg/Image'
    topic = f'/wire/seen_{qos.name}'
    pub = node.create_publisher(typename, topic, qos)
    dp, reader = foreign_reader(topic, typename, qos)
    try:
        assert wait_for(lambda: reader.get_matched_publications())
        endpoint = reader.get_matched_publication_data(reader.get_matched_publications()[0])
        assert endpoint.topic_name == 'rt' + topic
        assert endpoint.type_name == 'sensor_msgs::msg::dds_::Image_'
        assert endpoint.qos[Policy.Userdata].data == f'typehash={messages.type_hash(typename)};'.encode()
        assert endpoint.qos[Policy.Userdata].data.startswith(b'typehash=RIHS01_')
        assert endpoint.qos[Policy.History] == Policy.History.KeepLast(qos.depth)
        reliability = endpoint.qos[Policy.Reliability]
        assert (reliability != Policy.Reliability.BestEffort) == qos.reliable
        durability = endpoint.qos[Policy.Durability]
        assert durability == (Policy.Durability.TransientLocal if qos.transient_local else Policy.Durability.Volatile)
        assert endpoint.qos[Policy.DataRepresentation] == Policy.DataRepresentation(use_cdrv0_representation=True)
    finally:
        del reader, dp
        pub.destroy()


def test_type_hash_is_ros2_jazzy_rihs01():
    # the value `ros2 interface hash`-equivalent rosbags computes for Jazzy's sensor_msgs/Image
    assert messages.type_hash('sensor_msgs/msg/Image') == independent_store().hash_rihs01('sensor_msgs/msg/Image')
    assert messages.dds_type_name('eyehand_msgs/msg/GazeState') == 'eyehand_msgs::msg::dds_::GazeState_'
    assert _cyclone.ros_topic_name('/stereo/left/image_raw') == 'rt/stereo/left/image_raw'


def test_participant_carries_enclave_user_data(node):
    from cyclonedds.core import Policy

    assert _cyclone.participant().get_qos()[Policy.Userdata].data == b'enclave=/;'


def test_writers_do_not_autodispose(node):
    from cyclonedds.core import InstanceState, Policy

    from cyclonedds._clayer import ddspy_take

    pub = node.create_publisher('std_msgs/msg/Float64MultiArray', '/wire/lifecycle', COMMAND)
    writer_qos = pub._writer.writer.get_qos()
    assert writer_qos[Policy.WriterDataLifecycle] == Policy.WriterDataLifecycle(autodispose=False)
    raw = _cyclone.RawReader('/wire/lifecycle', 'std_msgs/msg/Float64MultiArray', COMMAND)
    try:
        assert wait_for(lambda: pub.get_subscription_count() > 0)
        pub.publish(node.new_message('std_msgs/msg/Float64MultiArray', data=[1.0]))
        assert wait_for(lambda: raw.take())
        pub.destroy()
        infos = []
        assert wait_for(lambda: infos.extend(i for _, i in ddspy_take(raw.reader._ref, _cyclone.ANY_STATE, 8)) or infos)
        # a ROS 2 writer going away leaves "no writers", not "disposed"
        assert infos[-1].instance_state == InstanceState.NotAliveNoWriters
    finally:
        raw.close()


def test_latched_topic_reaches_a_late_joiner(node):
    pub = node.create_publisher('eyehand_msgs/msg/SceneState', '/wire/latched', LATCHED)
    pub.publish(node.new_message('eyehand_msgs/msg/SceneState', seed=1))
    pub.publish(node.new_message('eyehand_msgs/msg/SceneState', seed=7))
    late = create_node('late_joiner')
    got = []
    try:
        late.create_subscription('eyehand_msgs/msg/SceneState', '/wire/latched', got.append, LATCHED)
        end = time.monotonic() + 5
        while not got and time.monotonic() < end:
            late.spin_once(0.05)
        assert [m.seed for m in got] == [7]
    finally:
        late.destroy()
        pub.destroy()


def test_ros_discovery_info_maps_nodes_to_their_endpoints(node):
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    from cyclonedds._clayer import ddspy_read

    info_type = 'rmw_dds_common/msg/ParticipantEntitiesInfo'
    owner = create_node('graph_owner')
    pub = owner.create_publisher('std_msgs/msg/Float64MultiArray', '/wire/graph', COMMAND)
    owner.create_subscription('sensor_msgs/msg/JointState', '/wire/graph_in', print, COMMAND)
    dp = DomainParticipant(_cyclone.domain_id())
    qos = Qos(Policy.Reliability.Reliable(0), Policy.Durability.TransientLocal, Policy.History.KeepLast(1))
    info_reader = DataReader(dp, Topic(dp, 'ros_discovery_info', _cyclone.idl_type(info_type)), qos)
    data_reader, dp2 = foreign_reader('/wire/graph', 'std_msgs/msg/Float64MultiArray', COMMAND)[::-1]
    try:
        assert wait_for(lambda: data_reader.get_matched_publications())
        writer_key = data_reader.get_matched_publication_data(data_reader.get_matched_publications()[0]).key

        def latest():
            samples = ddspy_read(info_reader._ref, _cyclone.ANY_STATE, 4)
            return [messages.deserialize(d, info_type) for d, i in samples if i.valid_data]

        def owner_entry():
            for info in latest():
                for entry in info.node_entities_info_seq:
                    if entry.node_name == 'graph_owner':
                        return info, entry
            return None

        assert wait_for(owner_entry)
        info, entry = owner_entry()
        assert entry.node_namespace == '/'
        assert bytes(info.gid.data) == _cyclone.participant().guid.bytes
        assert [bytes(g.data) for g in entry.writer_gid_seq] == [writer_key.bytes]
        assert len(entry.reader_gid_seq) == 1
        owner.destroy()
        assert wait_for(lambda: owner_entry() is None)
    finally:
        owner.destroy()
        del info_reader, data_reader, dp, dp2


def test_reused_send_buffer_leaves_no_stale_bytes(node):
    # the publisher serialises into one buffer; a shorter string after a longer one must not leave junk
    typename = 'sensor_msgs/msg/JointState'
    pub = node.create_publisher(typename, '/wire/reuse', COMMAND)
    raw = _cyclone.RawReader('/wire/reuse', typename, COMMAND)
    try:
        assert wait_for(lambda: pub.get_subscription_count() > 0)
        sent = [messages.new_message(typename, name=names, position=np.arange(len(names), dtype=float))
                for names in (['shoulder_pan_joint', 'elbow_joint'], ['pan'], ['a', 'tilt_joint', 'b'], [])]
        for msg in sent:
            msg.header.frame_id = 'x' * len(msg.name)
            pub.publish(msg)
        samples = []
        assert wait_for(lambda: samples.extend(raw.take()) or len(samples) >= len(sent))
        store = independent_store()
        for (data, _), msg in zip(samples, sent):
            expected = bytes(store.serialize_cdr(msg, typename))
            assert data == expected + b'\0' * (-len(expected) % 4)
    finally:
        raw.close()
        pub.destroy()


def cyclone_struct(typename, cache={}):
    """A cyclonedds dataclass for ``typename``: Cyclone's own Python serialiser, independent of rosbags."""
    from cyclonedds.idl import make_idl_struct
    import cyclonedds.idl.types as t

    if typename in cache:
        return cache[typename]

    def field(desc):
        if desc[0] == Nodetype.NAME:
            return cyclone_struct(desc[1])
        if desc[0] == Nodetype.BASE:
            base = desc[1][0]
            if base in ('string', 'bool'):
                return {'string': str, 'bool': bool}[base]
            return getattr(t, {'char': 'uint8', 'byte': 'uint8'}.get(base, base))
        sub, length = desc[1]
        return t.array[field(sub), length] if desc[0] == Nodetype.ARRAY else t.sequence[field(sub)]

    dds_name = messages.dds_type_name(typename)
    cache[typename] = make_idl_struct(dds_name.split('::')[-1], dds_name,
                                      {name: field(desc) for name, desc in messages.fields_of(typename)})
    return cache[typename]


def to_cyclone(msg):
    typename = messages.typename_of(msg)
    values = {}
    for name, desc in messages.fields_of(typename):
        value = getattr(msg, name)
        if desc[0] == Nodetype.NAME:
            value = to_cyclone(value)
        elif desc[0] != Nodetype.BASE and desc[1][0][0] == Nodetype.NAME:
            value = [to_cyclone(v) for v in value]
        elif desc[0] != Nodetype.BASE:
            value = value.tolist() if isinstance(value, np.ndarray) else list(value)
        values[name] = value
    return cyclone_struct(typename)(**values)


@pytest.mark.parametrize('typename', TYPES)
def test_payload_matches_cyclonedds_own_xcdr1_serialiser(typename):
    msg = populated(typename, np.random.default_rng(7 + len(typename)))
    ours = messages.serialize(msg)
    theirs = to_cyclone(msg).serialize(use_version_2=False)
    assert theirs[:4] == b'\x00\x01\x00\x00'
    assert ours == theirs
