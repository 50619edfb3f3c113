"""rosbag2 recording and reading through ``rosbags``.

Bags are ordinary rosbag2 directories (``metadata.yaml`` plus one ``.mcap``
or ``.db3`` file) with every message definition embedded, our eyehand_msgs
types included, so ``ros2 bag info/play`` and independent readers (``mcap`` +
``mcap-ros2-support``) open them without our code.
"""
import functools
import threading
import time
from pathlib import Path
from typing import NamedTuple

from rosbags.interfaces import (
    MessageDefinitionFormat,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore, get_types_from_idl, get_types_from_msg

from eyehand_common import messages

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
BAG_VERSION = 9  # rosbag2 metadata version written by Jazzy
# What a killed recorder can lose: the MCAP chunk being filled, at most this many bytes of records or this
# many seconds (wall clock) of them. rosbags' writer closes a chunk at 1 MiB only, and keeps what it wrote
# in a Python buffer: a recorder killed with -9 lost everything since the last 1 MiB. The recorder closes
# the chunk itself and pushes it to the operating system, so the file holds every closed chunk.
CHUNK_BYTES = 1 << 20
CHUNK_S = 2.0


class BagError(RuntimeError):
    """A bag cannot be written or read as asked."""


class BagMessage(NamedTuple):
    topic: str
    typename: str
    t_ns: int
    msg: object


def rosbag_qos(qos=None):
    """The offered QoS profile stored in the bag for a topic.

    ``qos`` is ``None`` (ROS 2's default: reliable, volatile, keep-last 10),
    a history depth, an rclpy ``QoSProfile`` (those of
    :mod:`eyehand_common.interfaces`), or a ``rosbags`` :class:`Qos`.
    """
    if isinstance(qos, Qos):
        return qos
    if qos is None or (isinstance(qos, int) and not isinstance(qos, bool)):
        depth = 10 if qos is None else qos
        reliability, durability, history = QosReliability.RELIABLE, QosDurability.VOLATILE, QosHistory.KEEP_LAST
    else:
        def policy(enum, name, default):
            value = getattr(qos, name, None)
            if value is None:
                return default
            key = str(getattr(value, 'name', value)).rsplit('.', 1)[-1].upper()
            try:
                return enum[key]
            except KeyError:
                raise BagError(f'QoS {name} {value!r} is not one of {", ".join(m.name.lower() for m in enum)}') from None

        depth = getattr(qos, 'depth', 10)
        reliability = policy(QosReliability, 'reliability', QosReliability.RELIABLE)
        durability = policy(QosDurability, 'durability', QosDurability.VOLATILE)
        history = policy(QosHistory, 'history', QosHistory.KEEP_LAST)
    never = QosTime(0, 0)  # ROS 2's "default" for deadline, lifespan and lease: infinite
    return Qos(history, int(depth), reliability, durability, never, never, QosLiveliness.AUTOMATIC, never, False)


class BagRecorder:
    """Write chosen topics to a new rosbag2 bag.

    Parameters
    ----------
    path : str or Path
        The bag directory to create; an existing path is refused.
    storage : {'mcap', 'sqlite3'}
    chunk_bytes, chunk_s : int, float
        MCAP: a chunk is closed and written through to the file once it holds ``chunk_bytes`` of
        records, or ``chunk_s`` seconds (wall clock) after its first message (on the next ``write`` or
        :meth:`flush`, which a recorder calls between callbacks). A recorder killed with -9 leaves a file
        that stream readers (``mcap.reader``) read up to its last closed chunk. sqlite3: the messages are
        committed ``chunk_s`` after the first uncommitted one (the .db3 holds them; ``metadata.yaml`` is
        only written on close).

    Types come from :func:`eyehand_common.messages.typestore` (ROS 2 Jazzy
    plus eyehand_msgs); their definitions are embedded in the bag.

    ``write`` is thread-safe, so subscription callbacks on several threads
    may share one recorder. Use it as a context manager, or call ``close``
    in a ``finally``: the bag is only complete (index and metadata.yaml
    written) once closed.
    """

    def __init__(self, path, storage='mcap', chunk_bytes=CHUNK_BYTES, chunk_s=CHUNK_S):
        if storage not in STORAGES:
            raise BagError(f'storage must be one of {", ".join(STORAGES)}, got {storage!r}')
        if not (isinstance(chunk_bytes, int) and 0 < chunk_bytes <= CHUNK_BYTES):
            raise BagError(f'chunk_bytes must be an integer in [1, {CHUNK_BYTES}], got {chunk_bytes!r}')
        if not chunk_s > 0:
            raise BagError(f'chunk_s must be > 0 s, got {chunk_s!r}')
        self.chunk_bytes, self.chunk_s = chunk_bytes, float(chunk_s)
        self.path = Path(path)
        self.storage = storage
        if self.path.exists():
            raise BagError(f'{self.path}: exists already; a bag is never overwritten, choose another output path')
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        self._writer.open()
        self._connections = {}
        self._typenames = {}
        self._counts = {}
        self._lock = threading.Lock()
        self._chunk_started = None   # monotonic time of the first message of the open MCAP chunk
        self._chunks_closed = 0

    def add_topic(self, topic, typename, qos=None):
        try:
            typename = messages.check_type(typename)
        except messages.MessageTypeError as exc:
            raise BagError(f'{topic}: {exc}') from None
        with self._lock:
            self._check_open()
            if topic in self._connections:
                raise BagError(f'{topic}: already recorded (as {self._typenames[topic]})')
            self._connections[topic] = self._writer.add_connection(
                topic, typename, typestore=messages.typestore(), offered_qos_profiles=[rosbag_qos(qos)])
            self._typenames[topic] = typename
            self._counts[topic] = 0

    def write(self, topic, msg, t_ns):
        """Store ``msg`` (a message object or its CDR bytes) received at ``t_ns``."""
        if topic not in self._connections:
            raise BagError(f'{topic}: not a recorded topic; add_topic it first (recorded: {", ".join(self._connections) or "none"})')
        t_ns = int(t_ns)
        if t_ns < 0:
            raise BagError(f'{topic}: timestamp must be >= 0 ns, got {t_ns}')
        if isinstance(msg, (bytes, bytearray, memoryview)):
            data = bytes(msg)
        else:
            if messages.typename_of(msg) != self._typenames[topic]:
                raise BagError(f'{topic}: recorded as {self._typenames[topic]}, got a {messages.typename_of(msg)}')
            data = messages.serialize(msg)
        with self._lock:
            self._check_open()
            self._writer.write(self._connections[topic], t_ns, data)
            self._counts[topic] += 1
            if self._chunk_started is None:
                self._chunk_started = time.monotonic()
            self._end_chunk_if_due()

    def flush(self):
        """Close the open MCAP chunk if it is ``chunk_s`` old (a recorder calls this between callbacks, so
        a quiet topic's last messages reach the file too)."""
        with self._lock:
            if self._writer is not None:
                self._end_chunk_if_due()

    def _end_chunk_if_due(self):
        # rosbags' McapWriter: ``chunk`` (the open chunk, its records in a BytesIO), ``chunks`` (the
        # closed ones' index records), ``close_chunk()``, ``bio`` (the file); its Sqlite3Writer keeps one
        # transaction open until close, on ``conn``; pinned rosbags==0.11.9
        storage = self._writer.storage
        if storage is None:
            return
        if self.storage == 'sqlite3':
            if self._chunk_started is not None and time.monotonic() - self._chunk_started >= self.chunk_s:
                storage.conn.commit()
                self._chunk_started = None
            return
        if len(storage.chunks) > self._chunks_closed:   # rosbags closed one itself (1 MiB)
            self._chunks_closed = len(storage.chunks)
            self._chunk_started = None
            storage.bio.flush()
        if storage.chunk.msgs and (storage.chunk.bio.tell() >= self.chunk_bytes or (
                self._chunk_started is not None and time.monotonic() - self._chunk_started >= self.chunk_s)):
            storage.close_chunk()
            self._chunks_closed = len(storage.chunks)
            self._chunk_started = None
            storage.bio.flush()

    @property
    def topics(self):
        return dict(self._typenames)

    @property
    def message_counts(self):
        with self._lock:
            return dict(self._counts)

    @property
    def closed(self):
        return self._writer is None

    def _check_open(self):
        if self._writer is None:
            raise BagError(f'{self.path}: recorder is closed')

    def close(self):
        with self._lock:
            writer, self._writer = self._writer, None
            if writer is not None:
                writer.close()
        return self.path

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()
        return False

    def __repr__(self):
        state = 'closed' if self.closed else 'open'
        return f'BagRecorder({str(self.path)!r}, storage={self.storage!r}, {len(self._connections)} topics, {state})'


def _embedded_types(connections):
    types = {}
    for connection in connections:
        definition = connection.msgdef
        if definition.format == MessageDefinitionFormat.MSG:
            types.update(get_types_from_msg(definition.data, connection.msgtype))
        elif definition.format == MessageDefinitionFormat.IDL:
            separator = '=' * 80 + '\n'
            for part in definition.data.split(separator)[1:] or [definition.data]:
                types.update(get_types_from_idl(part.split('\n', 1)[1] if part.startswith('IDL: ') else part))
    return types


def _importable(typename):
    try:
        messages.message_class(typename)
    except messages.MessageTypeError:
        return False
    return True


def _open_reader(path):
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:
        raise BagError(f'{path}: not a readable rosbag2 bag ({exc})') from None
    return reader


def bag_topics(path):
    """``{topic: (typename, message_count)}`` of a bag, from its metadata."""
    reader = _open_reader(path)
    try:
        return {topic: (info.msgtype, info.msgcount) for topic, info in reader.topics.items()}
    finally:
        reader.close()


def read_bag(path, topics=None, raw=False):
    """Iterate ``(topic, typename, t_ns, msg)`` over a bag in recorded order.

    Messages of the types this environment has (ROS 2 Jazzy's and
    eyehand_msgs, with the same definition hash) are decoded into their
    generated classes, the ones the nodes use; other types into rosbags
    dataclasses from the definitions embedded in the bag.
    ``raw=True`` yields the CDR bytes instead. ``topics`` restricts the
    iteration to those topics.
    """
    reader = _open_reader(path)
    try:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        if not connections:
            return
        decoders = {}
        if not raw and connections:
            store = messages.typestore()
            foreign = {c.id for c in connections
                       if c.msgtype not in store.types or (c.digest and store.hash_rihs01(c.msgtype) != c.digest)
                       or not _importable(c.msgtype)}
            embedded = None
            if foreign:
                embedded = get_typestore(Stores.EMPTY)
                try:
                    embedded.register(_embedded_types(c for c in connections if c.id in foreign))
                except Exception as exc:
                    raise BagError(f'{path}: cannot use the message definitions embedded in the bag ({exc})') from None
            for c in connections:
                decoders[c.id] = (functools.partial(embedded.deserialize_cdr, typename=c.msgtype) if c.id in foreign
                                  else functools.partial(messages.deserialize, typename=c.msgtype))
        for connection, t_ns, data in reader.messages(connections=connections):
            if raw:
                msg = data
            else:
                try:
                    msg = decoders[connection.id](data)
                except Exception as exc:
                    raise BagError(f'{path}: {connection.topic} message at {t_ns} ns does not decode as '
                                   f'{connection.msgtype} ({exc})') from None
            yield BagMessage(connection.topic, connection.msgtype, t_ns, msg)
    finally:
        reader.close()
