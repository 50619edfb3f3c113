"""numpy images <-> sensor_msgs/Image (rgb8, mono8) through the buffer: no per-pixel Python."""
import array

import numpy as np
from sensor_msgs.msg import Image

CHANNELS = {'rgb8': 3, 'mono8': 1}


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
