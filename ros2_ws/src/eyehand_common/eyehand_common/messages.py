"""Message types without ROS: the rosbags type store for ROS 2 Jazzy plus eyehand_msgs.

The eyehand_msgs definitions are parsed from the very .msg files that rosidl
builds on a ROS 2 machine, so both transports see one definition. Messages
are rosbags dataclasses; CDR is rosbags' serialiser (what ROS 2 writes).
"""
import difflib
import functools
import os
import struct
import sys
from pathlib import Path

import numpy as np
from rosbags.interfaces import Nodetype

OWN_PACKAGE = 'eyehand_msgs'


# .msg default values that rosbags' type store does not carry; rclpy's messages have them
FIELD_DEFAULTS = {('geometry_msgs/msg/Quaternion', 'w'): 1.0}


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


def prepare(typename):
    """Generate the (de)serialisers of ``typename`` now, so that the first message is not late."""
    name = check_type(typename)
    deserialize(serialize(new_message(name)), name)  # runs every generated code path once
    return name


def message_class(typename):
    return typestore().types[check_type(typename)]


def typename_of(msg):
    """'pkg/msg/Name' of a message instance (rosbags dataclass), or None."""
    return getattr(type(msg), '__msgtype__', None)


def fields_of(typename):
    """[(field name, rosbags field description)] of a message type."""
    return typestore().fielddefs[check_type(typename)][1]


def _base_default(basetype):
    if basetype in ('string', 'wstring', 'bounded_string'):
        return ''
    if basetype == 'bool':
        return False
    if basetype in ('float32', 'float64', 'float128'):
        return 0.0
    return 0


def _dtype(basetype):
    return np.dtype({'bool': 'bool', 'char': 'uint8', 'byte': 'uint8', 'float128': 'longdouble'}.get(basetype, basetype))


def _is_string(desc):
    return desc[0] == Nodetype.BASE and desc[1][0] in ('string', 'wstring', 'bounded_string')


def _default(desc):
    kind = desc[0]
    if kind == Nodetype.BASE:
        return _base_default(desc[1][0])
    if kind == Nodetype.NAME:
        return new_message(desc[1])
    sub, length = desc[1]
    if kind == Nodetype.SEQUENCE:
        length = 0
    if sub[0] == Nodetype.BASE and not _is_string(sub):
        return np.zeros(length, dtype=_dtype(sub[1][0]))
    return [_default(sub) for _ in range(length)]


def _fail(where, expected, value):
    raise MessageTypeError(f'{where}: expected {expected}, got {type(value).__name__}')


def _converter(where, desc):
    """A function checking and converting a value given for a field described by ``desc``."""
    kind = desc[0]
    if kind == Nodetype.NAME:
        want = desc[1]

        def message(value):
            if getattr(type(value), '__msgtype__', None) != want:
                got = typename_of(value) or type(value).__name__
                raise MessageTypeError(f'{where}: expected a {want} message, got {got}')
            return value
        return message
    if kind == Nodetype.BASE:
        base = desc[1][0]
        if _is_string(desc):
            return lambda v: v if isinstance(v, str) else _fail(where, 'str', v)
        if base == 'bool':
            return lambda v: bool(v) if isinstance(v, (bool, np.bool_)) else _fail(where, 'bool', v)
        if base.startswith('float'):
            def number(v):
                if type(v) is float:
                    return v
                if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
                    _fail(where, 'a number', v)
                return float(v)
            return number
        info = np.iinfo(_dtype(base))
        low, high = int(info.min), int(info.max)

        def integer(v):
            if type(v) is int and low <= v <= high:
                return v
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
                _fail(where, f'an integer ({base})', v)
            v = int(v)
            if not low <= v <= high:
                raise MessageTypeError(f'{where}: {v} out of range for {base}')
            return v
        return integer
    sub, length = desc[1]
    fixed = kind == Nodetype.ARRAY

    def check_length(n):
        if fixed and n != length:
            raise MessageTypeError(f'{where}: got {n} elements, expected {length}')
        if not fixed and length and n > length:
            raise MessageTypeError(f'{where}: got {n} elements, at most {length} allowed')

    if sub[0] == Nodetype.BASE and not _is_string(sub):
        dtype = _dtype(sub[1][0])

        def numeric(value):
            if type(value) is np.ndarray and value.ndim == 1 and value.dtype == dtype and value.flags.c_contiguous:
                if fixed or length:
                    check_length(value.size)
                return value
            if isinstance(value, (bytes, bytearray, memoryview)) and dtype == np.uint8:
                array = np.frombuffer(value, dtype=np.uint8)
            else:
                try:
                    array = np.asarray(value, dtype=dtype)
                except (TypeError, ValueError) as exc:
                    raise MessageTypeError(f'{where}: cannot convert to {sub[1][0]} array: {exc}') from None
            array = array.reshape(-1)
            if not array.flags.c_contiguous:
                array = np.ascontiguousarray(array)
            check_length(array.size)
            return array
        return numeric
    element = _converter(f'{where}[]', sub)

    def elements(value):
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
            _fail(where, 'a list', value)
        check_length(len(value))
        return [element(v) for v in value]
    return elements


@functools.lru_cache(maxsize=None)
def _plan(name):
    """(class, {field: converter}, {field: default factory}) of a known type."""
    converters, defaults = {}, {}
    for field, desc in fields_of(name):
        converters[field] = _converter(f'{name}.{field}', desc)
        if desc[0] == Nodetype.BASE:
            value = FIELD_DEFAULTS.get((name, field), _base_default(desc[1][0]))
            defaults[field] = lambda value=value: value
        else:
            defaults[field] = lambda desc=desc: _default(desc)
    return typestore().types[name], converters, defaults


_PLANS = {}  # the name as given -> _plan(name): one dict look-up per message


def new_message(typename, **fields):
    """A message of ``typename``; fields not given get their defaults.

    Numeric arrays are numpy arrays (a uint8 image buffer is kept without copy
    when it is already contiguous uint8).
    """
    plan = _PLANS.get(typename) if type(typename) is str else None
    if plan is None:
        plan = _PLANS[typename] = _plan(check_type(typename))
    cls, converters, defaults = plan
    values = {}
    try:
        for f, v in fields.items():
            values[f] = converters[f](v)
    except KeyError:
        if converters.keys() >= fields.keys():
            raise
        unknown = sorted(set(fields) - set(converters))
        raise MessageTypeError(f'{check_type(typename)} has no field {", ".join(map(repr, unknown))}; '
                               f'fields: {", ".join(converters)}') from None
    if len(values) < len(defaults):
        for f, make in defaults.items():
            if f not in values:
                values[f] = make()
    return cls(**values)


def serialize(msg, typename=None):
    """CDR bytes (with the 4-byte encapsulation header) of ``msg``, as ROS 2 writes them."""
    return bytes(serialize_into(msg, typename))


def serialize_into(msg, typename=None, buffer=None, align=1):
    """CDR of ``msg`` as a memoryview, in ``buffer`` (a bytearray, reused when large enough).

    The view's length is rounded up to ``align`` with zero bytes (Cyclone DDS wants 4).
    """
    got = typename_of(msg)
    name = check_type(typename) if typename else got
    if got is None or got != name:
        raise MessageTypeError(f'cannot serialise a {got or type(msg).__name__} as {name}')
    if name == IMAGE:
        view = _serialize_image(msg, buffer, align)
        if view is not None:
            return view
    store = typestore()
    msgdef = store.get_msgdef(name)
    try:
        size = 4 + msgdef.getsize_cdr(0, msg, store)
        padded = size + (-size % align)
        if buffer is None or len(buffer) < padded:
            buffer = bytearray(padded)
        else:
            # rosbags' serialiser leaves string terminators and alignment gaps untouched: start from zeros
            np.frombuffer(buffer, np.uint8, padded).fill(0)
        view = memoryview(buffer)[:padded]
        view[:4] = b'\x00\x01\x00\x00'
        view[size:padded] = bytes(padded - size)
        end = msgdef.serialize_cdr_le(view[4:], 0, msg, store)
    except Exception as exc:
        raise MessageTypeError(f'cannot serialise {name}: {type(exc).__name__}: {exc}') from None
    if end + 4 != size:
        raise MessageTypeError(f'cannot serialise {name}: wrote {end + 4} bytes, expected {size}')
    return view


def deserialize(data, typename):
    """The message of ``typename`` encoded in CDR ``data``; MalformedMessageError when invalid.

    Numeric arrays of the message are views on ``data`` (no copy).
    """
    name = check_type(typename)
    if name == IMAGE:
        msg = _deserialize_image(data)
        if msg is not None:
            return msg
    store = typestore()
    try:
        msg = store.deserialize_cdr(memoryview(data), name)
        # rosbags accepts trailing bytes only; a sample that claims more than it holds is invalid
        size = 4 + store.get_msgdef(name).getsize_cdr(0, msg, store)
    except Exception as exc:
        raise MalformedMessageError(f'malformed {name} sample ({len(data)} bytes): {exc}') from None
    if size > len(data):
        raise MalformedMessageError(f'malformed {name} sample: {len(data)} bytes, its fields need {size}')
    return msg


# sensor_msgs/Image is most of the bytes a graph moves: one hand-written codec for it, byte-identical to
# rosbags' generated one, writes every byte (gaps and padding included) so a reused buffer needs no clearing
IMAGE = 'sensor_msgs/msg/Image'
_IMAGE_HEAD = struct.Struct('<4siII')  # encapsulation, stamp.sec, stamp.nanosec, len(frame_id)
_IMAGE_SIZE = struct.Struct('<III')  # height, width, len(encoding)
_IMAGE_STEP = struct.Struct('<II')  # step, len(data)
_U32 = struct.Struct('<I')
_XCDR1_LE = b'\x00\x01\x00\x00'
_ZEROS = bytes(8)


def _serialize_image(msg, buffer, align):
    """CDR of an Image in ``buffer``; None when a field is not what new_message makes (rosbags' path decides)."""
    header = msg.header
    data = msg.data
    if (type(data) is not np.ndarray or data.dtype != np.uint8 or data.ndim != 1 or not data.flags.c_contiguous
            or type(header.frame_id) is not str or type(msg.encoding) is not str):
        return None
    frame = header.frame_id.encode()
    encoding = msg.encoding.encode()
    stamp = header.stamp
    body = 12 + len(frame) + 1  # CDR offsets count from the end of the 4-byte encapsulation
    gap_size = -body % 4
    body += gap_size + 12 + len(encoding) + 1 + 1
    gap_step = -body % 4
    try:
        prefix = b''.join((
            _IMAGE_HEAD.pack(_XCDR1_LE, stamp.sec, stamp.nanosec, len(frame) + 1), frame, _ZEROS[:1 + gap_size],
            _IMAGE_SIZE.pack(msg.height, msg.width, len(encoding) + 1), encoding,
            b'\x00', bytes((msg.is_bigendian,)), _ZEROS[:gap_step], _IMAGE_STEP.pack(msg.step, data.size)))
    except (struct.error, TypeError, ValueError) as exc:
        raise MessageTypeError(f'cannot serialise {IMAGE}: {type(exc).__name__}: {exc}') from None
    start = len(prefix)
    size = start + data.size
    padded = size + (-size % align)
    if buffer is None or len(buffer) < padded:
        buffer = bytearray(padded)
    view = memoryview(buffer)[:padded]
    view[:start] = prefix
    view[start:size] = data
    view[size:padded] = _ZEROS[:padded - size]
    return view


def _deserialize_image(data):
    """The Image in little-endian CDR ``data`` as views on it; None when anything is off (rosbags' path decides)."""
    try:
        raw = memoryview(data)
        if raw[:2] != b'\x00\x01':
            return None
        total = len(raw)
        sec, nanosec, n = _IMAGE_HEAD.unpack_from(raw, 0)[1:]
        pos = 16 + n
        if n < 1 or pos > total or raw[pos - 1] != 0:
            return None
        frame_id = bytes(raw[16:pos - 1]).decode()
        pos += -pos % 4  # the encapsulation is 4 bytes: CDR alignment is the same counted from 0
        height, width, n = _IMAGE_SIZE.unpack_from(raw, pos)
        pos += 12 + n
        if n < 1 or pos + 1 > total or raw[pos - 1] != 0:
            return None
        encoding = bytes(raw[pos - n:pos - 1]).decode()
        is_bigendian = raw[pos]
        pos += 1
        pos += -pos % 4
        step, n = _IMAGE_STEP.unpack_from(raw, pos)
        pos += 8
        if pos + n > total or total - (pos + n) > 3:
            return None
        pixels = np.frombuffer(raw, np.uint8, n, pos)
    except (struct.error, UnicodeDecodeError, ValueError, TypeError):
        return None
    time_cls, header_cls, image_cls = _image_classes()
    return image_cls(header=header_cls(stamp=time_cls(sec=sec, nanosec=nanosec), frame_id=frame_id),
                     height=height, width=width, encoding=encoding, is_bigendian=is_bigendian, step=step,
                     data=pixels)


def new_image(sec, nanosec, frame_id, height, width, encoding, step, data):
    """new_message('sensor_msgs/msg/Image', ...) for fields already known good (images.to_image_msg's):
    ints, str, a flat C-contiguous uint8 array. Builds the three messages directly, without the converters."""
    if type(frame_id) is not str:
        raise MessageTypeError(f'std_msgs/msg/Header.frame_id: expected str, got {type(frame_id).__name__}')
    if not (0 <= sec + 2**31 < 2**32 and 0 <= nanosec < 2**32):
        raise MessageTypeError(f'builtin_interfaces/msg/Time: sec {sec}, nanosec {nanosec} out of range')
    time_cls, header_cls, image_cls = _image_classes()
    return image_cls(header=header_cls(stamp=time_cls(sec=sec, nanosec=nanosec), frame_id=frame_id),
                     height=height, width=width, encoding=encoding, is_bigendian=0, step=step, data=data)


@functools.lru_cache(maxsize=1)
def _image_classes():
    types = typestore().types
    return types['builtin_interfaces/msg/Time'], types['std_msgs/msg/Header'], types[IMAGE]


def message_definition(typename):
    """The ROS 2 message definition text (as recorded in rosbag2 metadata)."""
    return typestore().generate_msgdef(check_type(typename), ros_version=2)[0]


def type_hash(typename):
    """ROS 2's RIHS01 type hash, 'RIHS01_<hex>'."""
    return typestore().hash_rihs01(check_type(typename))


def dds_type_name(typename):
    """The DDS type name rmw_cyclonedds uses: 'pkg::msg::dds_::Name_'."""
    package, interface, name = check_type(typename).split('/')
    return f'{package}::{interface}::dds_::{name}_'
