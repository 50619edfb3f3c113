"""The hand-written sensor_msgs/Image codec against rosbags' generated one (an independent type store)."""
import itertools

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from eyehand_common import messages

IMAGE = 'sensor_msgs/msg/Image'


@pytest.fixture(scope='module')
def store():
    return get_typestore(Stores.ROS2_JAZZY)


def image(frame_id, encoding, data, sec=1_700_000_000, nanosec=123_456_789, is_bigendian=0):
    stamp = messages.new_message('builtin_interfaces/msg/Time', sec=sec, nanosec=nanosec)
    header = messages.new_message('std_msgs/msg/Header', stamp=stamp, frame_id=frame_id)
    return messages.new_message(IMAGE, header=header, height=2, width=3, encoding=encoding,
                                is_bigendian=is_bigendian, step=9, data=data)


CASES = [(frame, enc, n) for frame, enc, n in itertools.product(
    ['', 'a', 'ab', 'abc', 'left_camera', 'kamera_ü', '相机'], ['', 'rgb8', 'mono8', 'bgra8', '16UC1'],
    [0, 1, 3, 4, 7, 230_400])]


@pytest.mark.parametrize('frame_id, encoding, n', CASES)
def test_image_cdr_is_rosbags_byte_for_byte(store, frame_id, encoding, n):
    data = np.random.default_rng(n).integers(0, 256, n, dtype=np.uint8)
    msg = image(frame_id, encoding, data, sec=-3 if n % 2 else 5, is_bigendian=n % 2)
    expected = bytes(store.serialize_cdr(msg, IMAGE))
    assert messages.serialize(msg) == expected
    # Cyclone's 4-byte units: zero padding, and nothing left from a buffer full of junk
    junk = bytearray(b'\xa5' * (len(expected) + 16))
    view = messages.serialize_into(msg, IMAGE, junk, align=4)
    assert view.obj is junk
    assert bytes(view) == expected + b'\0' * (-len(expected) % 4)

    got = messages.deserialize(bytes(view), IMAGE)
    ref = store.deserialize_cdr(expected, IMAGE)
    assert got.header == ref.header
    assert (got.height, got.width, got.encoding, got.is_bigendian, got.step) == \
           (ref.height, ref.width, ref.encoding, ref.is_bigendian, ref.step)
    assert got.data.dtype == np.uint8 and np.array_equal(got.data, data)
    assert messages.serialize(got) == expected


def test_shorter_image_after_longer_leaves_no_stale_bytes(store):
    buffer = None
    for frame_id, encoding, n in [('a_long_frame_name', 'rgb8', 27), ('f', 'mono8', 6), ('', '', 0)]:
        msg = image(frame_id, encoding, np.full(n, 0xee, np.uint8))
        view = messages.serialize_into(msg, IMAGE, buffer, align=4)
        buffer = view.obj
        expected = bytes(store.serialize_cdr(msg, IMAGE))
        assert bytes(view) == expected + b'\0' * (-len(expected) % 4)


def test_image_data_that_is_not_a_flat_uint8_array_goes_through_rosbags(store):
    msg = image('cam', 'rgb8', np.arange(18, dtype=np.uint8))
    msg.data = np.arange(36, dtype=np.uint8)[::2]  # not contiguous: the generic serialiser handles it
    assert messages.serialize(msg) == bytes(store.serialize_cdr(msg, IMAGE))


def test_image_fields_out_of_range_are_named():
    msg = image('cam', 'rgb8', np.zeros(18, np.uint8))
    msg.height = -1
    with pytest.raises(messages.MessageTypeError, match='cannot serialise sensor_msgs/msg/Image'):
        messages.serialize(msg)
    msg.height, msg.is_bigendian = 2, 256
    with pytest.raises(messages.MessageTypeError, match='cannot serialise sensor_msgs/msg/Image'):
        messages.serialize(msg)


def test_image_decoder_rejects_what_rosbags_rejects(store):
    good = messages.serialize(image('cam', 'rgb8', np.arange(18, dtype=np.uint8)))
    for cut in range(len(good)):
        with pytest.raises(messages.MalformedMessageError, match='malformed sensor_msgs/msg/Image'):
            messages.deserialize(good[:cut], IMAGE)
    unterminated = bytearray(good)
    unterminated[4 + 4 + 4 + 4 + 3] = ord('x')  # frame_id 'cam' loses its NUL
    with pytest.raises(messages.MalformedMessageError):
        messages.deserialize(bytes(unterminated), IMAGE)
    bad_utf8 = bytearray(good)
    bad_utf8[16] = 0xff
    with pytest.raises(messages.MalformedMessageError):
        messages.deserialize(bytes(bad_utf8), IMAGE)
    with pytest.raises(messages.MalformedMessageError):
        messages.deserialize(good + bytes(8), IMAGE)  # more than padding after the data


def test_big_endian_image_is_decoded_by_rosbags(store):
    msg = image('cam', 'rgb8', np.arange(18, dtype=np.uint8))
    data = bytes(store.serialize_cdr(msg, IMAGE, little_endian=False))
    got = messages.deserialize(data, IMAGE)
    assert got.header.stamp.sec == msg.header.stamp.sec and np.array_equal(got.data, msg.data)
