"""Large samples are taken without a copy: Cyclone's bytes, read in place, released with their last view."""
import ctypes
import gc
import os
import time

import numpy as np
import pytest

from eyehand_common import messages
from eyehand_common.images import from_image_msg, to_image_msg
from eyehand_common.transport import COMMAND, _cyclone, create_node
from helpers import wait_for  # noqa: E402

IMAGE = 'sensor_msgs/msg/Image'
pytestmark = pytest.mark.skipif(_cyclone.cdr_api() is None, reason='zero-copy take is POSIX only')


def image_cdr(seed, shape=(240, 320, 3)):
    pixels = np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)
    msg = messages.new_message(IMAGE, height=shape[0], width=shape[1], encoding='rgb8', step=shape[1] * 3,
                               data=pixels.reshape(-1))
    return pixels, bytes(messages.serialize_into(msg, align=4))


@pytest.fixture
def pair(request):
    topic = '/zero_copy/' + request.node.name.split('[')[0]
    writer = _cyclone.RawWriter(topic, IMAGE, COMMAND)
    reader = _cyclone.RawReader(topic, IMAGE, COMMAND)
    assert wait_for(lambda: writer.matched_count() > 0)
    yield writer, reader
    reader.close()
    writer.close()


def take_n(reader, n):
    out = []
    assert wait_for(lambda: out.extend(reader.take()) or len(out) >= n)
    return out


def resident_bytes():
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE')


def test_sample_info_layout_is_cyclones(pair):
    writer, reader = pair
    for seed in range(3):
        writer.write(image_cdr(seed, (4, 5, 3))[1])
    lib = __import__('cyclonedds.internal', fromlist=['DDS']).DDS._dll_handle
    readcdr = _cyclone._c_function(lib, 'dds_readcdr', ctypes.c_int32, ctypes.c_int32, ctypes.c_void_p,
                                   ctypes.c_uint32, ctypes.c_void_p, ctypes.c_uint32)
    samples, infos = (ctypes.c_void_p * 8)(), (_cyclone.SampleInfo * 8)()
    assert wait_for(lambda: readcdr(reader.reader._ref, samples, 8, infos, _cyclone.ANY_STATE) == 3)
    for i in range(3):
        _cyclone.cdr_api()['unref'](samples[i])
    # read leaves the samples in the reader: cyclonedds' own take now reports them, field by field
    theirs = _cyclone.ddspy_take(reader.reader._ref, _cyclone.ANY_STATE, 8)
    assert len(theirs) == 3
    for ours, (_, info) in zip(infos, theirs):
        # read, then take: not read and new at the first look (dds.h's state bits), read and not new after
        assert (ours.sample_state, ours.view_state, info.sample_state, info.view_state) == (2, 4, 1, 8)
        for field, _ in _cyclone.SampleInfo._fields_[2:]:
            assert getattr(ours, field) == getattr(info, field), field
    assert all(i.valid_data and i.source_timestamp > 0 and i.publication_handle for i in infos[:3])


def test_large_samples_are_read_only_views_that_outlive_the_take(pair):
    writer, reader = pair
    pixels, cdr = image_cdr(1)
    writer.write(cdr)
    (data, info), = take_n(reader, 1)
    assert isinstance(data, memoryview) and data.readonly and info.valid_data
    assert data == cdr
    image = from_image_msg(messages.deserialize(data, IMAGE))
    del data
    gc.collect()
    with pytest.raises(ValueError):
        image[0, 0, 0] = 1  # Cyclone's bytes may be shared with other readers in the process
    for seed in range(2, 8):  # new samples must not land in the memory the image still uses
        writer.write(image_cdr(seed)[1])
    assert len(take_n(reader, 6)) == 6
    gc.collect()
    assert np.array_equal(image, pixels)


def test_samples_are_released_with_their_last_view(pair):
    writer, reader = pair
    _, cdr = image_cdr(3)
    for _ in range(50):  # warm the allocator
        writer.write(cdr)
        take_n(reader, 1)
    gc.collect()
    before = resident_bytes()
    for _ in range(400):
        writer.write(cdr)
        (data, _), = take_n(reader, 1)
        assert from_image_msg(messages.deserialize(data, IMAGE)).shape == (240, 320, 3)
        del data
    gc.collect()
    # 400 images kept would be 92 MB
    assert resident_bytes() - before < 20 << 20


def test_small_samples_come_as_bytes_and_the_fallback_copies(pair):
    writer, reader = pair
    _, small = image_cdr(4, (8, 8, 3))
    writer.write(small)
    (data, _), = take_n(reader, 1)
    assert type(data) is bytes and data == small
    reader._api = None  # what EYEHAND_DDS_ZERO_COPY=0 or a non-POSIX system gives
    _, large = image_cdr(5)
    writer.write(large)
    (data, _), = take_n(reader, 1)
    assert type(data) is bytes and data == large


def test_to_image_msg_builds_the_message_new_message_would():
    node = create_node('zero_copy_image')
    try:
        image = np.random.default_rng(6).integers(0, 256, (6, 7, 3), dtype=np.uint8)
        fast = to_image_msg(node, image, stamp=12.25, frame_id='left')
        header = messages.new_message('std_msgs/msg/Header', frame_id='left',
                                      stamp=messages.new_message('builtin_interfaces/msg/Time', sec=12,
                                                                 nanosec=250_000_000))
        slow = messages.new_message(IMAGE, header=header, height=6, width=7, encoding='rgb8', step=21,
                                    data=image.reshape(-1))
        assert messages.serialize(fast) == messages.serialize(slow)
        assert abs(to_image_msg(node, image).header.stamp.sec - time.time()) < 5  # no stamp: the node's now
        with pytest.raises(messages.MessageTypeError, match='frame_id'):
            to_image_msg(node, image, stamp=1.0, frame_id=3)
        with pytest.raises(messages.MessageTypeError, match='out of range'):
            to_image_msg(node, image, stamp=2.0 ** 40)
    finally:
        node.destroy()
