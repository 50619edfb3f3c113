"""Message types by name, and CDR bytes as ROS 2 puts them on the wire and in bags.

Messages are the rosidl-generated classes (``sensor_msgs.msg.Image``, ...);
``message_class('sensor_msgs/msg/Image')`` finds one by name. Bags need the
message definitions as text: :func:`typestore` is rosbags' ROS 2 Jazzy type
store with eyehand_msgs parsed from the very .msg files colcon builds.
"""
import difflib
import functools
import importlib
import os
import sys
from pathlib import Path


OWN_PACKAGE = 'eyehand_msgs'


class MessageTypeError(TypeError):
    """An unknown message type, a field that does not exist or has the wrong type."""


class MalformedMessageError(ValueError):
    """Bytes that are not a valid CDR encoding of the expected message type."""


def normalize_typename(typename):
    """'sensor_msgs/Image' and 'sensor_msgs/msg/Image' -> 'sensor_msgs/msg/Image'."""
    if not isinstance(typename, str):
        raise MessageTypeError(f'message type must be a string like "sensor_msgs/msg/Image", got {typename!r}')
    parts = typename.strip('/').split('/')
    if len(parts) == 2:
        parts.insert(1, 'msg')
    if len(parts) != 3 or not all(parts):
        raise MessageTypeError(f'malformed message type {typename!r}; expected "<package>/msg/<Name>"')
    return '/'.join(parts)


def _msg_dir_candidates():
    env = os.environ.get('EYEHAND_MSGS_DIR')
    if env:
        yield Path(env), 'EYEHAND_MSGS_DIR'
        return
    # editable install / source tree: ros2_ws/src/eyehand_common/eyehand_common/messages.py
    yield Path(__file__).resolve().parents[2] / OWN_PACKAGE / 'msg', 'source tree'
    for prefix in filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)):
        yield Path(prefix) / 'share' / OWN_PACKAGE / 'msg', 'AMENT_PREFIX_PATH'
    yield Path(sys.prefix) / 'share' / OWN_PACKAGE / 'msg', 'sys.prefix'


def msg_dir():
    """The directory holding eyehand_msgs' .msg files."""
    tried = []
    for path, origin in _msg_dir_candidates():
        if path.is_dir() and any(path.glob('*.msg')):
            return path
        tried.append(f'{path} ({origin})')
    raise MessageTypeError(f'{OWN_PACKAGE} .msg files not found; looked in: {"; ".join(tried)}. '
                           f'Set EYEHAND_MSGS_DIR to the msg directory of {OWN_PACKAGE}.')


def own_message_types():
    """Type names of eyehand_msgs, from the .msg files."""
    return sorted(f'{OWN_PACKAGE}/msg/{p.stem}' for p in msg_dir().glob('*.msg'))


@functools.lru_cache(maxsize=None)
def typestore():
    """The ROS 2 Jazzy type store with eyehand_msgs registered (cached)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(msg_dir().glob('*.msg')):
        name = f'{OWN_PACKAGE}/msg/{path.stem}'
        try:
            types.update(get_types_from_msg(path.read_text(), name))
        except Exception as exc:
            raise MessageTypeError(f'{path}: cannot parse message definition: {exc}') from None
    store.register(types)
    return store


@functools.lru_cache(maxsize=1024)
def check_type(typename):
    """Normalised ``typename`` if the store knows it, else a clear MessageTypeError."""
    name = normalize_typename(typename)
    store = typestore()
    if name not in store.fielddefs:
        close = difflib.get_close_matches(name, store.fielddefs.keys(), n=3)
        hint = f'; did you mean {", ".join(close)}?' if close else ''
        raise MessageTypeError(f'unknown message type {typename!r}{hint}')
    return name


@functools.lru_cache(maxsize=None)
def message_class(typename):
    """The generated message class of ``typename`` ('pkg/msg/Name')."""
    package, _, name = normalize_typename(typename).split('/')
    try:
        module = importlib.import_module(f'{package}.msg')
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise MessageTypeError(f'unknown message type {typename!r} ({exc})') from None


def typename_of(msg):
    """'pkg/msg/Name' of a generated message class or instance."""
    cls = msg if isinstance(msg, type) else type(msg)
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def exact_cdr(data, typename):
    """``data`` cut to the CDR the message's fields take.

    ``rclpy.serialization.serialize_message`` (rmw_fastrtps, these wheels)
    returns a buffer of the estimated size with uninitialised bytes at its
    end (164 for a 152-byte JointTrajectory); strict readers such as
    rosbags refuse it. What arrives on a raw subscription is exact already.
    """
    name = check_type(typename)
    store = typestore()
    raw = memoryview(data)
    if len(raw) < 4 or bytes(raw[:2]) != b'\x00\x01':
        raise MalformedMessageError(f'{name}: not little-endian CDR ({len(raw)} bytes)')
    msgdef = store.get_msgdef(name)
    try:
        _, pos = msgdef.deserialize_cdr_le(raw[4:], 0, msgdef.cls, store)
    except Exception as exc:
        raise MalformedMessageError(f'malformed {name} sample ({len(raw)} bytes): {exc}') from None
    end = 4 + pos
    if end > len(raw):
        raise MalformedMessageError(f'malformed {name} sample: {len(raw)} bytes, its fields need {end}')
    return bytes(raw[:end])


def serialize(msg):
    """The CDR bytes of a generated message as rosbags writes them: exact length, zeroed padding.

    serialize_message leaves its padding bytes uninitialised too, so the
    same message would not always give the same bytes; re-encoding makes
    them canonical (and byte-identical to what other ROS 2 tools write).
    """
    from rclpy.serialization import serialize_message

    name = typename_of(msg)
    store = typestore()
    return bytes(store.serialize_cdr(store.deserialize_cdr(exact_cdr(serialize_message(msg), name), name), name))


def deserialize(data, typename):
    """The generated message of ``typename`` in CDR ``data``; MalformedMessageError when invalid."""
    from rclpy.serialization import deserialize_message

    cls = message_class(typename)
    try:
        return deserialize_message(bytes(data), cls)
    except Exception as exc:
        raise MalformedMessageError(f'malformed {typename_of(cls)} sample ({len(data)} bytes): {exc}') from None


def type_hash(typename):
    """ROS 2's RIHS01 type hash, 'RIHS01_<hex>'."""
    return typestore().hash_rihs01(check_type(typename))
