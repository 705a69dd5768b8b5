"""MCAP recordings of the shoulder topics: writing raw CDR, reading back, numpy views.

Writing (`McapRecorder`)
    One MCAP file, profile ``ros2``: every topic gets a ``ros2msg`` Schema (the full
    concatenated message definition, each dependency appended in the rosbag2 / Foxglove format:
    a line of 80 ``=``, then ``MSG: pkg/Name``, then its .msg text; see `message_definition`)
    and a Channel with message_encoding ``cdr``; messages are the serialized CDR bytes exactly as
    received (``raw=True`` subscriptions), so nothing is decoded on the hot path.

    The file is *chunked* (zstd): records are gathered in an in-memory chunk which is written
    out when it reaches ``chunk_size`` bytes, and additionally every ``flush_interval`` seconds
    of wall-clock time (`McapRecorder.flush_if_due`, called on every write and by the recorder
    node's wall-clock timer), when the chunk is finished and the file object is flushed to the
    operating system.

What survives an interruption
    * ``close()`` (the recorder node calls it on SIGINT / SIGTERM, and on any normal exit):
      a complete, indexed MCAP file with summary, statistics, chunk and message indexes and
      footer. Nothing is lost.
    * SIGKILL, a crash, or an ``os._exit`` without ``close()``: there is no summary section and
      no footer (``mcap info`` and seeking readers refuse the file), but every chunk already
      flushed is complete on disk, as the operating system holds it even though the process
      died. `read_recording` detects the missing footer and recovers by a linear scan: every
      complete chunk is read (its CRC checked), a partially written trailing record is dropped.
      What is lost is the chunk still in memory: at most the messages of the last
      ``flush_interval`` seconds (wall clock, default 0.5 s; fewer if ``chunk_size`` bytes
      came first), and the schemas/channels registered since the last flush (they travel in
      the chunks too). `Recording.truncated` is then True; the official ``mcap recover`` CLI
      can rewrite such a file into a finished one. A power loss can lose more: nothing is
      fsynced before close().
    * A file killed before the header was flushed (empty or shorter than the MCAP magic) is
      unusable: `read_recording` raises `RecordingError` saying so.

Reading (`read_recording`, `topic_arrays`)
    `read_recording` returns ``{topic: [(log_time_ns, decoded message), ...]}`` (a `Recording`,
    a dict with ``schemas``, ``truncated`` and ``path`` attributes), decoding with
    ``mcap_ros2.decoder.DecoderFactory``; `topic_arrays` turns the contract topics into numpy
    arrays sorted by header stamp.

No rclpy import here: the module is usable without a ROS graph (tests, report).
"""
from __future__ import annotations

import io
import os
import re
import struct
import sys
import threading
import time
from typing import Any, Iterable, Mapping

import numpy as np

from shoulder_kinematics import contract
from shoulder_kinematics.contract import ACTUATOR_NAMES, JOINT_NAMES

__all__ = [
    'DEFAULT_CHUNK_SIZE', 'DEFAULT_FLUSH_INTERVAL', 'McapRecorder', 'Recording', 'RecordingError',
    'message_definition', 'read_recording', 'topic_arrays',
]

DEFAULT_CHUNK_SIZE = 1024 * 1024      # bytes of uncompressed records per chunk
DEFAULT_FLUSH_INTERVAL = 0.5          # [s] wall clock: the most a SIGKILL can lose

_SEPARATOR = '=' * 80
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})
_MAGIC = b'\x89MCAP0\r\n'


class RecordingError(RuntimeError):
    """A recording that cannot be written or read; the message says which file and why."""


# --------------------------------------------------------------------------------------------
# Message definitions
# --------------------------------------------------------------------------------------------

def _split_type(type_name: str) -> tuple[str, str]:
    """'pkg/msg/Name' or 'pkg/Name' -> ('pkg', 'Name')."""
    parts = type_name.strip().split('/')
    if len(parts) == 3 and parts[1] == 'msg' and parts[0] and parts[2]:
        return parts[0], parts[2]
    if len(parts) == 2 and parts[0] and parts[1]:
        return parts[0], parts[1]
    raise RecordingError(f'message type {type_name!r}: expected "pkg/msg/Name"')


def _msg_file(pkg: str, name: str) -> str:
    """Path of pkg/msg/Name.msg, found through the ament index (fallback: sys.prefix/share)."""
    candidates = []
    try:
        from ament_index_python.packages import (PackageNotFoundError,
                                                 get_package_share_directory)
        try:
            candidates.append(os.path.join(get_package_share_directory(pkg), 'msg', name + '.msg'))
        except PackageNotFoundError:
            pass
    except ImportError:     # pragma: no cover - ament_index_python is a dependency
        pass
    candidates.append(os.path.join(sys.prefix, 'share', pkg, 'msg', name + '.msg'))
    for path in candidates:
        if os.path.isfile(path):
            return path
    raise RecordingError(
        f'message definition {pkg}/msg/{name}.msg not found (looked in: {", ".join(candidates)}); '
        f'is the package installed and its prefix on AMENT_PREFIX_PATH?')


def _dependencies(pkg: str, text: str) -> list[tuple[str, str]]:
    """Complex field types of a .msg text, in order of appearance, without duplicates."""
    deps: list[tuple[str, str]] = []
    for raw_line in text.splitlines():
        line = raw_line.split('#', 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        if len(tokens) < 2 or '=' in line:       # constants are always primitive
            continue
        base = re.sub(r'\[.*?\]$', '', tokens[0])   # type[], type[N], type[<=N]
        base = base.split('<=', 1)[0]               # string<=N
        if base in _PRIMITIVES:
            continue
        if '/' in base:
            dep = _split_type(base)
        elif base == 'Header':
            dep = ('std_msgs', 'Header')
        else:
            dep = (pkg, base)
        if dep not in deps:
            deps.append(dep)
    return deps


def message_definition(type_name: str) -> str:
    """The full ros2msg schema text of type_name ('pkg/msg/Name'), as rosbag2 writes it.

    The .msg text of the type itself, then each dependency (depth first, each once) as
    ``\\n================================================================================\\n``
    ``MSG: pkg/Name\\n`` followed by its .msg text.
    """
    pkg, name = _split_type(type_name)
    seen: set[tuple[str, str]] = set()

    def text_of(p: str, n: str) -> str:
        with open(_msg_file(p, n), encoding='utf-8') as f:
            return f.read()

    def append(p: str, n: str, depth: int) -> str:
        if depth > 50:
            raise RecordingError(f'{type_name}: message definitions nested too deeply')
        text = text_of(p, n)
        out = text
        for dp, dn in _dependencies(p, text):
            if (dp, dn) in seen:
                continue
            seen.add((dp, dn))
            out += f'\n{_SEPARATOR}\nMSG: {dp}/{dn}\n' + append(dp, dn, depth + 1)
        return out

    seen.add((pkg, name))
    return append(pkg, name, 0)


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------

class McapRecorder:
    """Chunked MCAP writer of raw CDR messages (see the module docstring for what survives).

    ``add_topic(topic, type_name)`` before the first ``write`` on that topic; ``close()``
    finishes the file and is idempotent. Also a context manager. Thread-safe.
    """

    def __init__(self, path: str, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = 'zstd', flush_interval: float = DEFAULT_FLUSH_INTERVAL):
        from mcap.writer import CompressionType, Writer

        comp = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE, '': CompressionType.NONE}.get(compression)
        if comp is None:
            raise RecordingError(f'compression {compression!r}: expected zstd, lz4 or none')
        if not path:
            raise RecordingError('McapRecorder: empty output path')
        self.path = str(path)
        parent = os.path.dirname(os.path.abspath(self.path))
        try:
            os.makedirs(parent, exist_ok=True)
            self._file = open(self.path, 'wb')
        except OSError as exc:
            raise RecordingError(f'cannot open {self.path!r} for writing: {exc}') from exc
        self._lock = threading.RLock()
        self._writer = Writer(self._file, chunk_size=int(chunk_size), compression=comp)
        try:
            from mcap_ros2 import __version__ as ros2_version
            library = f'shoulder_sim McapRecorder; mcap-ros2-support/{ros2_version}'
        except ImportError:     # pragma: no cover
            library = 'shoulder_sim McapRecorder'
        self._writer.start(profile='ros2', library=library)
        self._file.flush()
        self._schemas: dict[str, int] = {}      # type name -> schema id
        self._channels: dict[str, int] = {}     # topic -> channel id
        self._types: dict[str, str] = {}        # topic -> type name
        self._counts: dict[str, int] = {}       # topic -> messages written
        self.flush_interval = float(flush_interval)
        self._last_flush = time.monotonic()
        self._dirty = False
        self._closed = False

    # -- registration --------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str) -> int:
        """Register topic with its type ('pkg/msg/Name'); returns the channel id.

        Registering the same topic with the same type again is a no-op; with another type it
        is an error. The schema of each type is written once.
        """
        pkg, name = _split_type(type_name)
        canonical = f'{pkg}/msg/{name}'
        with self._lock:
            self._check_open()
            if topic in self._channels:
                if self._types[topic] != canonical:
                    raise RecordingError(f'topic {topic!r} already registered with type '
                                         f'{self._types[topic]}, not {canonical}')
                return self._channels[topic]
            schema_id = self._schemas.get(canonical)
            if schema_id is None:
                from mcap.well_known import SchemaEncoding
                text = message_definition(canonical)
                schema_id = self._writer.register_schema(canonical, SchemaEncoding.ROS2,
                                                         text.encode('utf-8'))
                self._schemas[canonical] = schema_id
            channel_id = self._writer.register_channel(topic=topic, message_encoding='cdr',
                                                       schema_id=schema_id)
            self._channels[topic] = channel_id
            self._types[topic] = canonical
            self._counts[topic] = 0
            self._dirty = True
            return channel_id

    # -- writing -------------------------------------------------------------------------
    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Append one serialized (CDR) message of a registered topic."""
        with self._lock:
            self._check_open()
            channel_id = self._channels.get(topic)
            if channel_id is None:
                raise RecordingError(f'topic {topic!r} is not registered (call add_topic first)')
            log_time_ns = int(log_time_ns)
            self._writer.add_message(
                channel_id=channel_id, log_time=log_time_ns, data=bytes(data),
                publish_time=log_time_ns if publish_time_ns is None else int(publish_time_ns),
                sequence=int(sequence))
            self._counts[topic] += 1
            self._dirty = True
            self.flush_if_due()

    def flush(self) -> None:
        """Finish the chunk in progress and hand everything to the operating system."""
        with self._lock:
            if self._closed:
                return
            self._writer.flush()
            self._last_flush = time.monotonic()
            self._dirty = False

    def flush_if_due(self) -> None:
        """flush() if there is unflushed data older than flush_interval (wall clock)."""
        if self._dirty and time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def close(self) -> None:
        """Write the summary, indexes and footer and close the file (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
                self._file.flush()
                try:
                    os.fsync(self._file.fileno())
                except OSError:
                    pass
            finally:
                self._file.close()

    # -- state ---------------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per registered topic."""
        with self._lock:
            return dict(self._counts)

    @property
    def topics(self) -> dict[str, str]:
        """Registered topic -> type name."""
        return dict(self._types)

    def _check_open(self):
        if self._closed:
            raise RecordingError(f'{self.path}: recorder already closed')

    def __enter__(self) -> 'McapRecorder':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):   # pragma: no cover - best effort
        try:
            if not self._closed:
                self.close()
        except Exception:
            pass


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------

class Recording(dict):
    """topic -> [(log_time_ns, decoded message), ...] plus what was learnt reading it.

    Attributes: ``path``; ``schemas`` (topic -> schema name, e.g. 'sensor_msgs/msg/JointState',
    also for topics without messages); ``truncated`` (True when the file had no footer and was
    recovered by a linear scan); ``dropped_bytes`` (bytes of a partial trailing record ignored).
    """

    def __init__(self, *args, path: str = '', schemas: Mapping[str, str] | None = None,
                 truncated: bool = False, dropped_bytes: int = 0):
        super().__init__(*args)
        self.path = path
        self.schemas = dict(schemas or {})
        self.truncated = truncated
        self.dropped_bytes = dropped_bytes

    def counts(self) -> dict[str, int]:
        return {topic: len(msgs) for topic, msgs in self.items()}


def _has_footer(f) -> bool:
    """True when the file ends with a Footer record and the closing magic."""
    from mcap.opcode import Opcode
    size = f.seek(0, io.SEEK_END)
    footer_size = 1 + 8 + 8 + 8 + 4
    if size < 2 * len(_MAGIC) + footer_size:
        return False
    f.seek(size - len(_MAGIC) - footer_size)
    tail = f.read(footer_size + len(_MAGIC))
    return tail[-len(_MAGIC):] == _MAGIC and tail[0] == Opcode.FOOTER and \
        struct.unpack('<Q', tail[1:9])[0] == 20


def _complete_prefix(data: bytes) -> int:
    """Length of the longest prefix of data made of the magic and whole records."""
    pos = len(_MAGIC)
    n = len(data)
    while pos + 9 <= n:
        (length,) = struct.unpack_from('<Q', data, pos + 1)
        end = pos + 9 + length
        if end > n:
            break
        pos = end
    return pos


def _decode_all(records, decoder_factory, topics, out: dict, schemas: dict) -> None:
    from mcap.records import Channel, Message, Schema
    schema_by_id: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    decoders: dict[int, Any] = {}
    for record in records:
        if isinstance(record, Schema):
            schema_by_id[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
            schema = schema_by_id.get(record.schema_id)
            if topics is None or topics(record.topic):
                schemas[record.topic] = schema.name if schema is not None else ''
                out.setdefault(record.topic, [])
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None:
                raise RecordingError(f'message on unknown channel id {record.channel_id}')
            if topics is not None and not topics(channel.topic):
                continue
            dec = decoders.get(channel.id)
            if dec is None:
                dec = decoder_factory.decoder_for(channel.message_encoding,
                                                  schema_by_id.get(channel.schema_id))
                if dec is None:
                    raise RecordingError(f'{channel.topic}: no decoder for encoding '
                                         f'{channel.message_encoding!r}')
                decoders[channel.id] = dec
            out[channel.topic].append((record.log_time, dec(record.data)))


def read_recording(path: str, topics: Iterable[str] | None = None, *,
                   allow_truncated: bool = True) -> Recording:
    """Read an MCAP recording: topic -> [(log_time_ns, decoded message)] in log-time order.

    Each topic's list is sorted by log time (stable: equal log times keep the file order).

    topics: only these; an absolute name ('/shoulder/platform_state') matches exactly, a
        relative one ('platform_state', 'sim/true_state') any topic ending in it; None: all.
    A file without footer (the writer was killed) is recovered by a linear scan of its complete
    chunks (``Recording.truncated`` True; a RecordingError instead if allow_truncated is
    False). Raises RecordingError for a missing, empty or non-MCAP file.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    path = str(path)
    wanted = _topic_matcher(topics)
    if not os.path.isfile(path):
        raise RecordingError(f'{path}: no such file')
    with open(path, 'rb') as f:
        head = f.read(len(_MAGIC))
        if len(head) < len(_MAGIC):
            raise RecordingError(f'{path}: empty or shorter than the MCAP magic '
                                 f'({len(head)} bytes): nothing recoverable')
        if head != _MAGIC:
            raise RecordingError(f'{path}: not an MCAP file (bad magic {head!r})')
        factory = DecoderFactory()
        if _has_footer(f):
            f.seek(0)
            try:
                reader = make_reader(f, decoder_factories=[factory])
                summary = reader.get_summary()
                out: dict[str, list] = {}
                schemas: dict[str, str] = {}
                selected = None
                if summary is not None:
                    selected = []
                    for ch in summary.channels.values():
                        if wanted is None or wanted(ch.topic):
                            sch = summary.schemas.get(ch.schema_id)
                            schemas[ch.topic] = sch.name if sch is not None else ''
                            out.setdefault(ch.topic, [])
                            selected.append(ch.topic)
                if wanted is None:
                    selected = None
                elif selected is None:
                    raise RecordingError(f'{path}: finished MCAP file without a summary section')
                # File order (cheaper than the reader's log-time merge), sorted per topic below.
                for _schema, channel, message, decoded in reader.iter_decoded_messages(
                        topics=selected, log_time_order=False):
                    out.setdefault(channel.topic, []).append((message.log_time, decoded))
                for msgs in out.values():
                    msgs.sort(key=lambda item: item[0])
                return Recording(out, path=path, schemas=schemas)
            except (McapError, ValueError, struct.error) as exc:
                raise RecordingError(f'{path}: corrupt MCAP file: {exc}') from exc
        # No footer: recover what was flushed.
        if not allow_truncated:
            raise RecordingError(f'{path}: the MCAP file is not finished (no footer): the '
                                 f'recorder did not close it')
        f.seek(0)
        data = f.read()
    end = _complete_prefix(data)
    out, schemas = {}, {}
    try:
        records = StreamReader(io.BytesIO(data[:end]), validate_crcs=True).records
        _decode_all(_until_eof(records), factory, wanted, out, schemas)
    except (McapError, ValueError, struct.error) as exc:
        raise RecordingError(f'{path}: unfinished MCAP file, recovery failed: {exc}') from exc
    for msgs in out.values():
        msgs.sort(key=lambda item: item[0])
    return Recording(out, path=path, schemas=schemas, truncated=True,
                     dropped_bytes=len(data) - end)


def _topic_matcher(topics):
    """None (all topics) or a predicate: an absolute entry matches exactly, a relative one
    ('platform_state') matches any topic ending in '/platform_state'."""
    if topics is None:
        return None
    if isinstance(topics, str):
        topics = [topics]
    absolute = {t for t in topics if t.startswith('/')}
    relative = tuple('/' + t for t in topics if not t.startswith('/'))

    def matches(topic: str) -> bool:
        return topic in absolute or (bool(relative) and topic.endswith(relative))
    return matches


def _until_eof(records):
    from mcap.exceptions import EndOfFile
    try:
        yield from records
    except EndOfFile:
        return


# --------------------------------------------------------------------------------------------
# numpy views of the contract topics
# --------------------------------------------------------------------------------------------

def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _find_topic(recording: Mapping[str, Any], relative: str, namespace: str | None):
    if relative.startswith('/'):
        return relative if relative in recording else None
    if namespace is not None:
        name = namespace.rstrip('/') + '/' + relative
        return name if name in recording else None
    hits = [t for t in recording if t == '/' + relative or t.endswith('/' + relative)]
    if not hits:
        return None
    if '/shoulder/' + relative in hits:
        return '/shoulder/' + relative
    hits.sort(key=len)
    return hits[0]


def _columns(values, names, wanted) -> np.ndarray:
    """values of one JointState field ordered by the wanted names (NaN where missing)."""
    row = np.full(len(wanted), np.nan)
    vals = list(values)
    if not vals:
        return row
    names = list(names)
    if names and all(w in names for w in wanted) and len(vals) == len(names):
        for i, w in enumerate(wanted):
            row[i] = vals[names.index(w)]
    else:
        k = min(len(vals), len(wanted))
        row[:k] = vals[:k]
    return row


def _sorted(d: dict) -> dict:
    order = np.argsort(d['stamp_ns'], kind='stable')
    return {k: (v[order] if isinstance(v, np.ndarray) and v.shape[:1] == order.shape else v)
            for k, v in d.items()}


def _joint_state_arrays(msgs, wanted) -> dict:
    n = len(msgs)
    out = {'stamp_ns': np.empty(n, dtype=np.int64), 'log_time_ns': np.empty(n, dtype=np.int64),
           'position': np.empty((n, len(wanted))), 'velocity': np.empty((n, len(wanted))),
           'effort': np.empty((n, len(wanted)))}
    for i, (log_ns, m) in enumerate(msgs):
        out['stamp_ns'][i] = _stamp_ns(m.header)
        out['log_time_ns'][i] = log_ns
        out['position'][i] = _columns(m.position, m.name, wanted)
        out['velocity'][i] = _columns(m.velocity, m.name, wanted)
        out['effort'][i] = _columns(m.effort, m.name, wanted)
    return out


def _vector_arrays(msgs, get, key) -> dict:
    n = len(msgs)
    out = {'stamp_ns': np.empty(n, dtype=np.int64), 'log_time_ns': np.empty(n, dtype=np.int64),
           key: np.empty((n, 3))}
    for i, (log_ns, m) in enumerate(msgs):
        out['stamp_ns'][i] = _stamp_ns(m.header)
        out['log_time_ns'][i] = log_ns
        v = get(m)
        out[key][i] = (v.x, v.y, v.z)
    return out


def topic_arrays(recording: Mapping[str, list], namespace: str | None = None) -> dict:
    """numpy arrays of the contract topics present in recording, each sorted by header stamp.

    Keys (a topic without messages or not recorded is absent):
      platform_state, true_state: t [s], stamp_ns, log_time_ns, position (N,3) [rad],
          velocity (N,3) [rad/s], effort (N,3) -- columns theta_x, theta_y, theta_z
      actuator_states: t, stamp_ns, log_time_ns, position (N,4) [m], velocity (N,4),
          effort (N,4) [N] -- columns actuator_1..4
      actuator_commands: same layout as actuator_states (effort = force command [N])
      impedance_error: t, stamp_ns, log_time_ns, vector (N,3) [rad]
      impedance_residual: t, stamp_ns, log_time_ns, vector (N,3) [N m]
      external_torque: t, stamp_ns, log_time_ns, torque_base (N,3) [N m], force (N,3) [N]
      platform_pose: t, stamp_ns, log_time_ns, quaternion (N,4) (x,y,z,w), position (N,3)
      clock: t (sim time carried), log_time_ns
    namespace: e.g. '/shoulder'; None finds the topics by their relative names.
    """
    out: dict[str, dict] = {}

    def msgs_of(relative):
        name = _find_topic(recording, relative, namespace)
        if name is None or not recording[name]:
            return None
        return recording[name]

    for key, rel, names in (('platform_state', contract.PLATFORM_STATE, JOINT_NAMES),
                            ('true_state', contract.TRUE_STATE, JOINT_NAMES),
                            ('actuator_states', contract.ACTUATOR_STATES, ACTUATOR_NAMES),
                            ('actuator_commands', contract.ACTUATOR_COMMANDS, ACTUATOR_NAMES)):
        msgs = msgs_of(rel)
        if msgs is not None:
            out[key] = _sorted(_joint_state_arrays(msgs, names))
    for key, rel in (('impedance_error', contract.IMPEDANCE_ERROR),
                     ('impedance_residual', contract.IMPEDANCE_RESIDUAL)):
        msgs = msgs_of(rel)
        if msgs is not None:
            out[key] = _sorted(_vector_arrays(msgs, lambda m: m.vector, 'vector'))
    msgs = msgs_of(contract.EXTERNAL_TORQUE)
    if msgs is not None:
        d = _vector_arrays(msgs, lambda m: m.wrench.torque, 'torque_base')
        d['force'] = np.array([(m.wrench.force.x, m.wrench.force.y, m.wrench.force.z)
                               for _, m in msgs], dtype=float).reshape(-1, 3)
        out['external_torque'] = _sorted(d)
    msgs = msgs_of(contract.PLATFORM_POSE)
    if msgs is not None:
        n = len(msgs)
        d = {'stamp_ns': np.array([_stamp_ns(m.header) for _, m in msgs], dtype=np.int64),
             'log_time_ns': np.array([t for t, _ in msgs], dtype=np.int64),
             'quaternion': np.array([(m.pose.orientation.x, m.pose.orientation.y,
                                      m.pose.orientation.z, m.pose.orientation.w)
                                     for _, m in msgs], dtype=float).reshape(n, 4),
             'position': np.array([(m.pose.position.x, m.pose.position.y, m.pose.position.z)
                                   for _, m in msgs], dtype=float).reshape(n, 3)}
        out['platform_pose'] = _sorted(d)
    msgs = msgs_of(contract.CLOCK)
    if msgs is not None:
        stamp = np.array([int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec)
                          for _, m in msgs], dtype=np.int64)
        out['clock'] = _sorted({'stamp_ns': stamp,
                                'log_time_ns': np.array([t for t, _ in msgs], dtype=np.int64)})
    for d in out.values():
        d['t'] = d['stamp_ns'].astype(float) * 1e-9
    return out
