"""numpy images <-> sensor_msgs/Image (rgb8, mono8), without copying where the layout allows."""
import numpy as np

from . import messages
from .transport._common import seconds_to_sec_nanosec

CHANNELS = {'rgb8': 3, 'bgr8': 3, 'mono8': 1, 'rgba8': 4, 'bgra8': 4}


def to_image_msg(node, image, stamp=None, frame_id=''):
    """A sensor_msgs/Image of an HxWx3 (rgb8) or HxW (mono8) uint8 array.

    ``stamp`` is seconds, a builtin_interfaces/Time message, or None for the node's now.
    """
    if type(image) is not np.ndarray:
        image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f'image must be uint8, got {image.dtype}')
    if image.ndim == 3 and image.shape[2] == 3:
        encoding = 'rgb8'
    elif image.ndim == 2:
        encoding = 'mono8'
    else:
        raise ValueError(f'image must be HxWx3 (rgb8) or HxW (mono8), got shape {image.shape}')
    if not image.flags.c_contiguous:
        image = np.ascontiguousarray(image)
    height, width = image.shape[:2]
    if node.new_message is messages.new_message and (stamp is None or type(stamp) in (int, float)):
        # the dds adapter's messages, from fields checked here: built directly (a third of the time)
        sec, nanosec = seconds_to_sec_nanosec(node.now() if stamp is None else stamp)
        return messages.new_image(sec, nanosec, frame_id, height, width, encoding, image.strides[0],
                                  image.reshape(-1))
    if stamp is None or isinstance(stamp, (int, float)):
        stamp = node.time_msg(stamp)
    header = node.new_message('std_msgs/msg/Header', stamp=stamp, frame_id=frame_id)
    return node.new_message('sensor_msgs/msg/Image', header=header, height=height, width=width,
                            encoding=encoding, is_bigendian=0, step=image.strides[0], data=image.reshape(-1))


def from_image_msg(msg):
    """The image of a sensor_msgs/Image as an HxWxC (or HxW for mono8) uint8 array.

    A view on the message's buffer when possible: treat it as read-only.
    """
    encoding = msg.encoding
    if encoding not in CHANNELS:
        raise ValueError(f'unsupported image encoding {encoding!r}; supported: {", ".join(CHANNELS)}')
    channels = CHANNELS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(msg.data, dtype=np.uint8) if not isinstance(msg.data, np.ndarray) else msg.data
    row = width * channels
    if step < row or data.size < step * height:
        raise ValueError(f'image {width}x{height} {encoding}: step {step} and {data.size} bytes '
                         f'do not hold {height} rows of {row} bytes')
    rows = data[:step * height].reshape(height, step)[:, :row]
    return rows.reshape(height, width, channels) if channels > 1 else rows.reshape(height, width)
