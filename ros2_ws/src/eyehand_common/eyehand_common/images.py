"""numpy images <-> sensor_msgs/Image (rgb8, mono8) through the buffer: no per-pixel Python."""
import array
import ctypes
import os
import sys

import numpy as np
from sensor_msgs.msg import Image

CHANNELS = {'rgb8': 3, 'mono8': 1}

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3   # glibc's mallopt parameters (malloc.h)


def tune_allocator(mmap_threshold=16 << 20, trim_threshold=64 << 20):
    """Keep image-sized buffers on glibc's heap instead of a fresh mmap per message.

    glibc serves blocks above M_MMAP_THRESHOLD with mmap and trims the heap
    top above M_TRIM_THRESHOLD, so every Image built or received (230 kB at
    320x240, 900 kB at 640x480) started on new pages and page-faulted on each
    of them: to_image_msg took 0.19 ms at 320x240 and 1.1 ms at 640x480, 0.02
    and 0.2 ms with these thresholds (scripts/bench.py --only transport --graph-env
    measures the whole path). No-op off glibc, with EYEHAND_TUNE_MALLOC=0, or
    when the user tunes glibc's allocator already (MALLOC_MMAP_THRESHOLD_, ...).
    """
    if (os.environ.get('EYEHAND_TUNE_MALLOC', '1') == '0' or not sys.platform.startswith('linux')
            or any(k in os.environ for k in ('MALLOC_MMAP_THRESHOLD_', 'MALLOC_TRIM_THRESHOLD_'))):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):   # not glibc
        return False
    return bool(mallopt(M_MMAP_THRESHOLD, int(mmap_threshold))) and bool(mallopt(M_TRIM_THRESHOLD, int(trim_threshold)))


tune_allocator()   # every process that converts images (sim_node, foveation_node, grasp_node, tests)


class ImageError(ValueError):
    """An Image message that does not hold the image its fields describe."""


def to_image_msg(image, stamp, frame_id=''):
    """A sensor_msgs/Image of an HxWx3 (rgb8) or HxW (mono8) uint8 array; ``stamp`` a builtin_interfaces/Time."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ImageError(f'image must be uint8, got {image.dtype}')
    if image.ndim == 3 and image.shape[2] == 3:
        encoding = 'rgb8'
    elif image.ndim == 2:
        encoding = 'mono8'
    else:
        raise ImageError(f'image must be HxWx3 (rgb8) or HxW (mono8), got shape {image.shape}')
    image = np.ascontiguousarray(image)
    data = array.array('B')
    data.frombytes(memoryview(image).cast('B'))
    msg = Image(height=image.shape[0], width=image.shape[1], encoding=encoding, is_bigendian=0,
                step=image.strides[0], data=data)
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    return msg


def check_image_msg(msg, encodings=tuple(CHANNELS)):
    """None when ``msg`` holds a whole image of one of ``encodings``, else the defect in a few words."""
    if msg.encoding not in encodings:
        return f'encoding {msg.encoding[:32]!r}, expected {" or ".join(encodings)}'
    channels = CHANNELS[msg.encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height == 0 or width == 0:
        return f'empty image ({width}x{height})'
    if step < width * channels:
        return f'step {step} < width {width} x {channels} bytes'
    if len(msg.data) < step * height:
        return f'{len(msg.data)} bytes of data, {width}x{height} with step {step} needs {step * height}'
    return None


def from_image_msg(msg):
    """The image of a sensor_msgs/Image as an HxWx3 (rgb8) or HxW (mono8) uint8 array.

    A read-only view on the message's buffer; ImageError when the message
    does not hold the image its fields describe.
    """
    defect = check_image_msg(msg)
    if defect:
        raise ImageError(defect)
    channels = CHANNELS[msg.encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(msg.data, dtype=np.uint8)
    rows = data[:step * height].reshape(height, step)[:, :width * channels]
    image = rows.reshape(height, width, channels) if channels > 1 else rows.reshape(height, width)
    image.flags.writeable = False
    return image
