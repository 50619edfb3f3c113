"""Cyclone DDS with ROS 2's wire conventions, carrying pre-serialised CDR bytes.

This is the one module that touches cyclonedds' non-public C layer
(``ddspy_write`` / ``ddspy_take``): cyclonedds-python would otherwise
serialise every element of a ``sequence<uint8>`` in Python (~80 images/s).
The payload is rosbags' CDR, byte-identical to what rmw_cyclonedds writes.

A large sample (an image) is taken without a copy, as rmw_cyclonedds takes a
serialised message: ``dds_takecdr`` hands over Cyclone's sample, and its
bytes are read in place, read-only, until the last view of them is gone.
``ddspy_take`` would copy each sample twice (into a C buffer, then into bytes).
"""
import ctypes
import os
import platform
import sys
import threading
import weakref
from importlib import metadata
from pathlib import Path

from .. import messages
from ._common import TransportError

TESTED_CYCLONEDDS = '11.0.1'
LOCAL_CONFIG = Path(__file__).resolve().parent.parent / 'cyclonedds_local.xml'
MAX_DOMAIN_ID = 232

try:
    from cyclonedds.core import InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState, WaitSet
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import make_idl_struct
    import cyclonedds.idl.types as idl_types
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds._clayer import ddspy_take, ddspy_write
    IMPORT_ERROR = None
except ImportError as exc:  # reported when the dds adapter is chosen
    IMPORT_ERROR = exc

ANY_STATE = None if IMPORT_ERROR else SampleState.Any | ViewState.Any | InstanceState.Any


def check_available():
    if IMPORT_ERROR is not None:
        raise TransportError(f'dds transport unavailable: cannot import cyclonedds ({IMPORT_ERROR}); '
                             f'install cyclonedds=={TESTED_CYCLONEDDS} (bash scripts/setup.sh)')


def cyclonedds_version():
    try:
        return metadata.version('cyclonedds')
    except metadata.PackageNotFoundError:
        return 'unknown'


def apply_local_config(environ=os.environ):
    """Point Cyclone DDS at the loopback configuration unless the user chose one.

    A user's CYCLONEDDS_URI always wins; EYEHAND_DDS_LOCAL=0 keeps Cyclone's
    own defaults (multicast on the default interface, for multi-host graphs).
    Returns the configuration in force (None = Cyclone's defaults).
    """
    if environ.get('CYCLONEDDS_URI'):
        return environ['CYCLONEDDS_URI']
    if environ.get('EYEHAND_DDS_LOCAL', '1').strip().lower() in ('0', 'false', 'no', 'off'):
        return None
    environ['CYCLONEDDS_URI'] = LOCAL_CONFIG.as_uri()
    return environ['CYCLONEDDS_URI']


def domain_id(environ=os.environ):
    text = environ.get('ROS_DOMAIN_ID', '').strip() or '0'
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise TransportError(f'ROS_DOMAIN_ID={text!r} is not a domain id (0..{MAX_DOMAIN_ID})')
    return value


# glibc hands each buffer over 128 kB (one 320x240 image) fresh pages from mmap, or trims the heap once two
# are freed: every sample then page-faults through its whole size, in Cyclone's writer copy and in each
# sample ddspy_take returns (about a third of a receive). Heap buffers of up to 32 MB make them reusable.
MMAP_THRESHOLD_BYTES = 32 << 20
TRIM_THRESHOLD_BYTES = 64 << 20
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def tune_allocator(environ=os.environ):
    """Keep large sample buffers on glibc's heap; True when applied.

    Skipped off glibc, with EYEHAND_DDS_TUNE_MALLOC=0, and when the user tunes malloc already
    (GLIBC_TUNABLES or the MALLOC_*_ variables).
    """
    if environ.get('EYEHAND_DDS_TUNE_MALLOC', '1').strip().lower() in ('0', 'false', 'no', 'off'):
        return False
    if 'malloc' in environ.get('GLIBC_TUNABLES', '') or any(k.startswith('MALLOC_') for k in environ):
        return False
    if platform.libc_ver()[0] != 'glibc':
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) & bool(mallopt(_M_TRIM_THRESHOLD,
                                                                                    TRIM_THRESHOLD_BYTES))


_lock = threading.Lock()
_participant = None
_topics = {}
_idl_types = {}


def participant():
    """The process's one DomainParticipant (rmw_cyclonedds also uses one per context)."""
    global _participant
    check_available()
    with _lock:
        if _participant is None:
            apply_local_config()
            tune_allocator()
            did = domain_id()
            if cyclonedds_version() != TESTED_CYCLONEDDS:
                sys.stderr.write(f'[WARN] eyehand dds transport: cyclonedds {cyclonedds_version()} installed, '
                                 f'tested with {TESTED_CYCLONEDDS} (raw-bytes writes use its C layer)\n')
            try:
                _participant = DomainParticipant(did, qos=Qos(Policy.Userdata(data=b'enclave=/;')))
            except Exception as exc:
                raise TransportError(f'cannot create a DDS participant on domain {did} '
                                     f'(CYCLONEDDS_URI={os.environ.get("CYCLONEDDS_URI")!r}): {exc}') from None
        return _participant


_BASE = None if IMPORT_ERROR else {
    'bool': bool, 'byte': idl_types.byte, 'char': idl_types.uint8,
    'int8': idl_types.int8, 'uint8': idl_types.uint8, 'int16': idl_types.int16, 'uint16': idl_types.uint16,
    'int32': idl_types.int32, 'uint32': idl_types.uint32, 'int64': idl_types.int64, 'uint64': idl_types.uint64,
    'float32': idl_types.float32, 'float64': idl_types.float64,
}


def _idl_field(desc):
    kind = desc[0]
    if kind == messages.Nodetype.NAME:
        return idl_type(desc[1])
    if kind == messages.Nodetype.BASE:
        base, bound = desc[1]
        if base in ('string', 'bounded_string'):
            return idl_types.bounded_str[bound] if bound else str
        if base not in _BASE:
            raise TransportError(f'field type {base} is not supported by the dds transport')
        return _BASE[base]
    sub, length = desc[1]
    if kind == messages.Nodetype.ARRAY:
        return idl_types.array[_idl_field(sub), length]
    return idl_types.sequence[_idl_field(sub), length] if length else idl_types.sequence[_idl_field(sub)]


def idl_type(typename):
    """A cyclonedds struct named like rmw_cyclonedds names it; it only gives the topic its type.

    Samples never go through it: they travel as rosbags CDR bytes.
    """
    name = messages.check_type(typename)
    if name not in _idl_types:
        fields = {field: _idl_field(desc) for field, desc in messages.fields_of(name)}
        dds_name = messages.dds_type_name(name)
        _idl_types[name] = make_idl_struct(dds_name.rsplit('::', 1)[-1], dds_name, fields, dataclassify=False)
    return _idl_types[name]


def ros_topic_name(name):
    """'/stereo/left/image_raw' -> 'rt/stereo/left/image_raw' (rmw's prefix for topics)."""
    if not name or not isinstance(name, str) or name.endswith('/') or '//' in name or ' ' in name:
        raise TransportError(f'invalid topic name {name!r}')
    return 'rt/' + name.lstrip('/')


def topic(name, typename, dds_name=None):
    """The DDS topic for ROS topic ``name`` of ``typename`` (one per name, as in ROS 2)."""
    dp = participant()
    dds_name = dds_name or ros_topic_name(name)
    typename = messages.check_type(typename)
    with _lock:
        have = _topics.get(dds_name)
        if have is not None:
            if have[0] != typename:
                raise TransportError(f'topic {name} already has type {have[0]} in this process, not {typename}')
            return have[1]
        t = Topic(dp, dds_name, idl_type(typename))
        _topics[dds_name] = (typename, t)
        return t


def _qos(profile, typename, writer):
    policies = [
        Policy.Reliability.Reliable(max_blocking_time=100_000_000) if profile.reliable
        else Policy.Reliability.BestEffort,
        Policy.History.KeepLast(profile.depth),
        Policy.Durability.TransientLocal if profile.transient_local else Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True),
        Policy.Userdata(data=f'typehash={messages.type_hash(typename)};'.encode()),
    ]
    if writer:
        policies.append(Policy.WriterDataLifecycle(autodispose=False))
    return Qos(*policies)


class RawWriter:
    """A DataWriter fed with CDR bytes (encapsulation header included)."""

    def __init__(self, name, typename, profile, dds_name=None):
        self.typename = messages.check_type(typename)
        self.writer = DataWriter(participant(), topic(name, self.typename, dds_name),
                                 _qos(profile, self.typename, True))
        self.gid = self.writer.guid.bytes

    def write(self, data):
        """Write one sample; Cyclone wants whole 4-byte units (rmw pads with zeros the same way)."""
        pad = -len(data) % 4
        if pad:
            data = bytes(data) + bytes(pad)
        ret = ddspy_write(self.writer._ref, data)
        if ret < 0:
            raise TransportError(f'DDS write failed on {self.writer.topic.get_name()} (return code {ret})')

    def matched_count(self):
        return len(self.writer.get_matched_subscriptions())

    def close(self):
        _delete(self.writer)


class _Iovec(ctypes.Structure):
    _fields_ = [('iov_base', ctypes.c_void_p), ('iov_len', ctypes.c_size_t)]  # POSIX struct iovec


class SampleInfo(ctypes.Structure):
    """dds_sample_info_t (dds.h); cyclonedds' SampleInfo has the same fields in the same order."""
    _fields_ = [('sample_state', ctypes.c_int), ('view_state', ctypes.c_int), ('instance_state', ctypes.c_int),
                ('valid_data', ctypes.c_bool), ('source_timestamp', ctypes.c_int64),
                ('instance_handle', ctypes.c_uint64), ('publication_handle', ctypes.c_uint64),
                ('disposed_generation_count', ctypes.c_uint32), ('no_writers_generation_count', ctypes.c_uint32),
                ('sample_rank', ctypes.c_uint32), ('generation_rank', ctypes.c_uint32),
                ('absolute_generation_rank', ctypes.c_uint32)]


def _c_function(lib, name, restype, *argtypes):
    function = getattr(lib, name)
    function.restype = restype
    function.argtypes = list(argtypes)
    return function


_cdr_api = []


def cdr_api():
    """libddsc's serialised-sample calls as ctypes functions, or None where they are not used.

    None off POSIX (Windows lays out its iovec the other way round), without the
    library, or with EYEHAND_DDS_ZERO_COPY=0 (every sample then copied by ddspy_take).
    """
    if not _cdr_api:
        api = None
        off = os.environ.get('EYEHAND_DDS_ZERO_COPY', '1').strip().lower() in ('0', 'false', 'no', 'off')
        if IMPORT_ERROR is None and os.name == 'posix' and not off:
            try:
                from cyclonedds.internal import DDS
                lib, vp, size_t = DDS._dll_handle, ctypes.c_void_p, ctypes.c_size_t
                api = {
                    'takecdr': _c_function(lib, 'dds_takecdr', ctypes.c_int32, ctypes.c_int32, vp, ctypes.c_uint32,
                                           vp, ctypes.c_uint32),
                    'size': _c_function(lib, 'ddsi_serdata_size', ctypes.c_uint32, vp),
                    'to_ser': _c_function(lib, 'ddsi_serdata_to_ser', None, vp, size_t, size_t, vp),
                    'to_ser_ref': _c_function(lib, 'ddsi_serdata_to_ser_ref', vp, vp, size_t, size_t, vp),
                    'to_ser_unref': _c_function(lib, 'ddsi_serdata_to_ser_unref', None, vp, vp),
                    'unref': _c_function(lib, 'ddsi_serdata_unref', None, vp),
                }
            except (ImportError, AttributeError):
                api = None
        _cdr_api.append(api)
    return _cdr_api[0]


class RawReader:
    """A DataReader whose samples come out as CDR bytes (a read-only memoryview for large ones)."""

    BATCH = 64  # samples per take
    ZERO_COPY_BYTES = 16 << 10  # smaller samples are copied into bytes: cheaper than keeping Cyclone's

    def __init__(self, name, typename, profile):
        self.typename = messages.check_type(typename)
        self.reader = DataReader(participant(), topic(name, self.typename), _qos(profile, self.typename, False))
        self.gid = self.reader.guid.bytes
        self.condition = ReadCondition(self.reader, ANY_STATE)
        self._api = cdr_api()
        if self._api is not None:
            self._samples = (ctypes.c_void_p * self.BATCH)()
            self._infos = (SampleInfo * self.BATCH)()

    def take(self, n=BATCH):
        """Up to ``n`` valid samples as (CDR bytes or read-only memoryview, SampleInfo), oldest first.

        Not thread-safe: one thread takes from a reader at a time (the node's spin does).
        """
        if self._api is None:
            ret = ddspy_take(self.reader._ref, ANY_STATE, n)
            if isinstance(ret, int):
                raise TransportError(f'DDS take failed on {self.reader.topic.get_name()} (return code {ret})')
            return [(data, info) for data, info in ret if info.valid_data]
        api, samples, infos = self._api, self._samples, self._infos
        count = api['takecdr'](self.reader._ref, samples, min(n, self.BATCH), infos, ANY_STATE)
        if count < 0:
            raise TransportError(f'DDS take failed on {self.reader.topic.get_name()} (return code {count})')
        out = []
        try:
            for i in range(count):
                if infos[i].valid_data:
                    out.append((self._bytes_of(samples[i]), SampleInfo.from_buffer_copy(infos[i])))
        finally:
            for i in range(count):
                api['unref'](samples[i])
        return out

    def _bytes_of(self, serdata):
        api = self._api
        size = api['size'](serdata)
        if size >= self.ZERO_COPY_BYTES:
            iov = _Iovec()
            ref = api['to_ser_ref'](serdata, 0, size, ctypes.byref(iov))
            if ref and iov.iov_len == size:
                view = (ctypes.c_char * size).from_address(iov.iov_base)
                # Cyclone's reference to the bytes goes when the last view of them does (numpy arrays included)
                release = weakref.finalize(view, api['to_ser_unref'], ref, ctypes.byref(iov))
                release.atexit = False  # at exit Cyclone may be gone already: the memory goes with the process
                return memoryview(view).cast('B').toreadonly()
            if ref:  # not in one piece: copied like a small sample
                api['to_ser_unref'](ref, ctypes.byref(iov))
        buffer = ctypes.create_string_buffer(size)
        api['to_ser'](serdata, 0, size, buffer)
        return buffer.raw

    def matched_count(self):
        return len(self.reader.get_matched_publications())

    def close(self):
        _delete(self.condition)
        _delete(self.reader)


class GraphInfo:
    """The process's nodes and their endpoints on ``ros_discovery_info``, as rmw_cyclonedds publishes them.

    ROS 2 tools read it to tell which node owns which reader and writer
    (``ros2 node list``, ``ros2 node info``); topics are visible without it.
    """

    TOPIC = 'ros_discovery_info'
    TYPE = 'rmw_dds_common/msg/ParticipantEntitiesInfo'

    def __init__(self):
        from ._common import QosProfile

        self.nodes = {}
        self._lock = threading.Lock()
        self._writer = RawWriter(self.TOPIC, self.TYPE, QosProfile('discovery', True, 1, True), dds_name=self.TOPIC)

    def message(self):
        gid = lambda data: messages.new_message('rmw_dds_common/msg/Gid', data=bytearray(data))  # noqa: E731
        infos = [messages.new_message('rmw_dds_common/msg/NodeEntitiesInfo', node_namespace='/', node_name=name,
                                      reader_gid_seq=[gid(g) for g in readers],
                                      writer_gid_seq=[gid(g) for g in writers])
                 for name, readers, writers in self.nodes.values()]
        return messages.new_message(self.TYPE, gid=gid(participant().guid.bytes), node_entities_info_seq=infos)

    def update(self, key, name=None, readers=(), writers=()):
        """Set (or, with name None, remove) one node's entry and publish the whole table."""
        with self._lock:
            if name is None:
                self.nodes.pop(key, None)
            else:
                self.nodes[key] = (name, list(readers), list(writers))
            self._writer.write(messages.serialize(self.message()))


_graph = None
_graph_lock = threading.Lock()


def graph():
    """The process's GraphInfo (created with the first node)."""
    global _graph
    with _graph_lock:
        if _graph is None:
            _graph = GraphInfo()
        return _graph


def new_waitset():
    return WaitSet(participant())


def _delete(entity):
    # cyclonedds deletes an entity in __del__ (guarded against a second call)
    try:
        entity.__del__()
    except Exception:
        pass
