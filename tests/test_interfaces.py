"""The interface contract, images through the buffer, exact CDR for bags."""
import array
import ast
import re

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from conftest import ROOT, SRC
from eyehand_common import interfaces, messages
from eyehand_common.images import ImageError, check_image_msg, from_image_msg, to_image_msg
from eyehand_common.interfaces import CLOCK_QOS, LATCHED, SENSOR_DATA, TOPICS, time_msg, stamp_seconds, topic


def test_every_topic_has_a_generated_type_known_to_the_bag_type_store():
    store = messages.typestore()
    for t in TOPICS.values():
        assert t.name.startswith('/') and t.description
        assert messages.message_class(t.typename) is t.type
        assert t.typename in store.types, t.typename


def test_every_eyehand_message_is_in_the_contract_or_nested_in_one():
    own = set(messages.own_message_types())
    used = {t.typename for t in TOPICS.values()}
    nested = {'eyehand_msgs/msg/ObjectState'}  # SceneState.objects
    assert own == (used & own) | nested


def test_the_qos_of_the_streams_that_need_one():
    assert topic('/sim/scene_state').qos is LATCHED
    assert LATCHED.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert topic('/clock').qos is CLOCK_QOS and CLOCK_QOS.reliability == ReliabilityPolicy.BEST_EFFORT
    assert topic('/stereo/left/image_raw').qos is SENSOR_DATA
    assert topic('/joint_states').qos.reliability == ReliabilityPolicy.RELIABLE
    with pytest.raises(KeyError, match='not a topic of the eyehand graph'):
        topic('/nope')


def test_every_topic_name_is_a_constant_of_the_contract():
    constants = {v for k, v in vars(interfaces).items() if k.isupper() and isinstance(v, str)}
    assert set(TOPICS) <= constants
    assert interfaces.IMAGE == {'left': '/stereo/left/image_raw', 'right': '/stereo/right/image_raw'}
    assert interfaces.CAMERA_INFO['right'] == '/stereo/right/camera_info'
    assert interfaces.FOVEATION_EXPIRE not in TOPICS and interfaces.BENCH_IMAGE not in TOPICS


# The names interfaces.py declares: the graph's topics and those outside it (bag-only inputs, the benchmark's).
DECLARED = sorted({v for k, v in vars(interfaces).items() if k.isupper() and isinstance(v, str) and v[:1] == '/'},
                  key=len, reverse=True)
MENTION = re.compile('(?<![A-Za-z0-9_/.{])(' + '|'.join(map(re.escape, DECLARED)) + ')(?![A-Za-z0-9_/])')
# An absolute name of two segments or more ('/a/b', '/a/{}/b' in an f-string) looks like a topic; a single
# segment ('/raw', a column header) is too common in other roles to tell.
ROS_NAME = re.compile(r'/[A-Za-z_{][A-Za-z0-9_{}]*(/[A-Za-z0-9_{}]+)+')
# absolute names that are no topics: file system paths, the parameter services of every node
FILE_SYSTEM = ('/proc/', '/sys/', '/dev/', '/usr/', '/tmp/', '/etc/', '/opt/', '/var/')
PARAMETER_SERVICES = ('get_parameters', 'set_parameters', 'set_parameters_atomically', 'list_parameters',
                      'describe_parameters', 'get_parameter_types')


def foxglove_channels():
    """The live view's channels: Foxglove WebSocket channels, not DDS topics."""
    from eyehand_viz import view
    return {*view.ANNOTATIONS.values(), view.SCENE, view.TF, view.GAZE_RAYS, view.POSTURES, view.TRIALS,
            view.ROBOT_DESCRIPTION} - set(TOPICS)


def string_literals(tree):
    """(line, text) of every string literal but docstrings; an f-string as its text with {} for each field."""
    docstrings, in_fstrings = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                docstrings.add(id(first.value))
        elif isinstance(node, ast.JoinedStr):
            in_fstrings.update(id(v) for v in node.values)
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr):
            yield node.lineno, ''.join(v.value if isinstance(v, ast.Constant) else '{}' for v in node.values)
        elif (isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings
              and id(node) not in in_fstrings):
            yield node.lineno, node.value


def topic_name_defects(text, channels):
    """Why a string literal must take its topic name from eyehand_common.interfaces, or None."""
    found = MENTION.search(text)
    if found:
        return f'names {found.group(1)}'
    if ROS_NAME.fullmatch(text) and not text.startswith(FILE_SYSTEM) \
            and text.rsplit('/', 1)[1] not in PARAMETER_SERVICES:
        pattern = re.escape(text).replace(re.escape('{}'), '[^/]+')
        if not any(re.fullmatch(pattern, channel) for channel in channels):
            return 'looks like a topic name'
    return None


def test_topic_names_come_only_from_the_contract():
    channels = foxglove_channels()
    sources = sorted(set(SRC.rglob('*.py')) | set((ROOT / 'scripts').glob('*.py')))
    defects = []
    for path in sources:
        if path.name in ('interfaces.py', 'setup.py'):
            continue
        for line, text in string_literals(ast.parse(path.read_text(), str(path))):
            why = topic_name_defects(text, channels)
            if why:
                defects.append(f'{path.relative_to(ROOT)}:{line}: {text[:80]!r} {why}')
    for path in sorted((ROOT / 'scripts').glob('*.sh')):
        for line, text in enumerate(path.read_text().splitlines(), 1):
            found = None if text.lstrip().startswith('#') else MENTION.search(text)
            if found:
                defects.append(f'{path.relative_to(ROOT)}:{line}: names {found.group(1)}')
    assert len(sources) > 50 and not defects, 'take topic names from eyehand_common.interfaces:\n' + '\n'.join(defects)


def test_the_topic_name_check_finds_what_it_is_for():
    channels = foxglove_channels()
    found = [(line, topic_name_defects(text, channels)) for line, text in string_literals(ast.parse(
        'import x\n'
        'def f(eye):\n'
        '    """Publishes /joint_states."""\n'
        '    x.pub("/joint_states")\n'
        '    x.pub(f"/stereo/{eye}/image_raw")\n'
        '    x.log(f"no {x.TOPIC} in the bag; see /sim/scene_state")\n'
        '    x.pub("/my_node/topic")\n'
        '    x.read("/proc/self/status"), x.call(f"/{eye}/get_parameters"), x.serve(f"/viz/{eye}/annotations")\n'
        '    x.header("/raw"), x.f(f"{x.SCENE_STATE} at {eye} Hz")\n'))]
    assert sorted((line, why) for line, why in found if why) == [
        (4, 'names /joint_states'), (5, 'looks like a topic name'), (6, 'names /sim/scene_state'),
        (7, 'looks like a topic name')]


def test_time_messages_round_trip():
    t = time_msg(12.345678901)
    assert (t.sec, t.nanosec) == (12, 345678901)
    assert stamp_seconds(t) == pytest.approx(12.345678901, abs=1e-9)
    assert (time_msg(3_000_000_001).sec, time_msg(3_000_000_001).nanosec) == (3, 1)


@pytest.mark.parametrize('shape, encoding', [((240, 320, 3), 'rgb8'), ((48, 64), 'mono8')])
def test_images_round_trip_through_the_buffer(shape, encoding):
    image = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    msg = to_image_msg(image, time_msg(1.5), 'left_camera_optical_frame')
    assert isinstance(msg.data, array.array) and msg.encoding == encoding and msg.step == image.strides[0]
    assert msg.header.frame_id == 'left_camera_optical_frame' and msg.header.stamp.nanosec == 500_000_000
    back = from_image_msg(msg)
    assert np.array_equal(back, image) and not back.flags.writeable
    assert np.shares_memory(back, np.frombuffer(msg.data, np.uint8))


def test_a_padded_step_is_read_row_by_row():
    image = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    padded = np.zeros((4, 16), np.uint8)
    padded[:, :15] = image.reshape(4, 15)
    msg = Image(height=4, width=5, encoding='rgb8', step=16, data=array.array('B', padded.tobytes()))
    assert np.array_equal(from_image_msg(msg), image)


@pytest.mark.parametrize('fields, defect', [
    (dict(encoding='16UC1'), "encoding '16UC1'"),
    (dict(step=50), 'step 50 < width'),
    (dict(data=array.array('B', bytes(10))), '10 bytes of data'),
    (dict(height=0), 'empty image'),
])
def test_malformed_images_are_named(fields, defect):
    msg = to_image_msg(np.zeros((24, 32, 3), np.uint8), time_msg(0.0))
    for k, v in fields.items():
        setattr(msg, k, v)
    assert defect in check_image_msg(msg)
    with pytest.raises(ImageError, match=defect.split()[0]):
        from_image_msg(msg)


def test_serialize_gives_the_exact_cdr_a_strict_reader_takes():
    msg = JointTrajectory(joint_names=[f'arm_joint_{i}' for i in range(1, 7)],
                          points=[JointTrajectoryPoint(positions=[0.1] * 6)])
    padded = serialize_message(msg)
    exact = messages.serialize(msg)
    store = messages.typestore()
    assert len(exact) <= len(padded)
    again = store.serialize_cdr(store.deserialize_cdr(exact, 'trajectory_msgs/msg/JointTrajectory'),
                                'trajectory_msgs/msg/JointTrajectory')
    assert bytes(again) == exact
    assert messages.deserialize(exact, 'trajectory_msgs/msg/JointTrajectory') == msg
    with pytest.raises(messages.MalformedMessageError):
        messages.exact_cdr(exact[:20], 'trajectory_msgs/msg/JointTrajectory')
