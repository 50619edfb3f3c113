"""The interface contract, images through the buffer, exact CDR for bags."""
import array

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from eyehand_common import messages
from eyehand_common.images import ImageError, check_image_msg, from_image_msg, to_image_msg
from eyehand_common.interfaces import CLOCK, LATCHED, SENSOR_DATA, TOPICS, time_msg, stamp_seconds, topic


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
    assert topic('/clock').qos is CLOCK and CLOCK.reliability == ReliabilityPolicy.BEST_EFFORT
    assert topic('/stereo/left/image_raw').qos is SENSOR_DATA
    assert topic('/joint_states').qos.reliability == ReliabilityPolicy.RELIABLE
    with pytest.raises(KeyError, match='not a topic of the eyehand graph'):
        topic('/nope')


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
