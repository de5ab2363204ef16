"""Record a run into a rosbag2 bag (mcap or sqlite3) with its metadata.

:class:`BagRecorder` writes messages of the contract topics (types looked up
in :data:`sea_msgs_py.contract.TOPICS`) and of extra topics, and keeps the run
metadata twice: as JSON events on ``/sea/experiment/event`` (``run_start``
with all metadata, ``segment`` changes, ``run_end`` with the end status) and,
when the bag closes, in ``metadata.yaml`` ``custom_data['sea_run_metadata']``.

Crash safety
------------
* An exception or Ctrl-C inside ``with BagRecorder(...)`` ends the run with a
  ``run_end`` event of status ``'aborted'`` and the reason, and closes the bag
  properly (mcap index and footer, ``metadata.yaml``), then re-raises.
* Everything written is flushed to the storage file at least every
  ``flush_interval_s`` of wall time (mcap: the pending chunk is written with
  its index; sqlite3: a commit).  A writer killed with SIGKILL leaves no
  ``metadata.yaml`` (rosbags writes it on close) and, for mcap, no summary;
  :func:`sea_bag.repair.repair_bag` rebuilds both from what
  reached the file.

Timestamps are integer nanoseconds.  ``stamp_ns`` is the bag (receive) time of
a message; the convenience writers also put it in ``header.stamp``.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.interfaces import Connection
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, WriterError

from sea_msgs_py import cdr, contract

from .errors import BagError
from .msgtypes import (
    CLOCK,
    DIAGNOSTIC_ARRAY,
    FLUID_PRESSURE,
    JOINT_STATE,
    STRING,
    WRENCH_STAMPED,
    msgtype_of,
    qos_of,
    typestore,
)
from .naming import claim_bag_path, ensure_writable_directory, utc_stamp
from .run_metadata import (
    CUSTOM_DATA_KEY,
    EVENT_RUN_END,
    EVENT_RUN_START,
    EVENT_SEGMENT,
    FORMAT_KEY,
    FORMAT_VERSION,
    STATUS_ABORTED,
    STATUS_COMPLETED,
    software_versions,
    to_json,
)
from .storage_writers import SeaWriter

STORAGES = {'mcap': (StoragePlugin.MCAP, CompressionMode.STORAGE),
            'mcap_uncompressed': (StoragePlugin.MCAP, CompressionMode.NONE),
            'sqlite3': (StoragePlugin.SQLITE3, CompressionMode.NONE)}
"""The ``storage`` choices: storage plugin and compression.  ``'mcap'`` compresses each
chunk with zstd (rosbag2's own mcap chunk compression: every rosbag2 and mcap reader
reads it): a 1 kHz bench run takes about 30 MB per minute instead of 120 MB (the
uncompressed message indexes are a third of that)."""
DIAGNOSTIC_LEVELS = {'OK': 0, 'WARN': 1, 'ERROR': 2, 'STALE': 3}
_FLUSH_CHECK_EVERY = 1024  # writes between two looks at the wall clock
_MAX_REASON_CHARS = 500

DiagnosticStatusTuple = tuple[int | str, str, str, str, Mapping[str, Any] | Iterable[tuple]]
"""``(level, name, message, hardware_id, key/values)`` of one diagnostic status."""


class BagRecorder:
    """Write one run into a new rosbag2 bag.

    Parameters
    ----------
    path
        Bag directory to create; it must not exist (nothing is overwritten).
        Use :meth:`create` to get a unique name in a directory instead.
    storage
        ``'mcap'`` (default: zstd-compressed chunks), ``'mcap_uncompressed'`` or
        ``'sqlite3'`` (see :data:`STORAGES`).
    metadata
        Run metadata, a JSON-serialisable mapping (numpy scalars and arrays
        are converted; NaN/inf are refused).  ``start_time_ns``,
        ``start_time_utc`` and ``software`` are added unless given (not None).
        Give ``start_time_utc`` (the wall clock) when recording in simulated
        time; otherwise it is ``start_ns`` read as a date.
    start_ns
        Bag time of the ``run_start`` event, ns (default: wall clock at
        :meth:`open`).  Pass the first data stamp when recording in simulated
        time so the events sort with the data.
    extra_topics
        ``{topic: 'pkg/msg/Type'}`` for topics outside the contract.
    flush_interval_s
        Wall-time interval between flushes to the file (``None``: only on
        close and :meth:`flush`).

    Examples
    --------
    >>> with BagRecorder(path, metadata={'experiment': 'step'}) as rec:  # doctest: +SKIP
    ...     rec.write_wrench('/sea/spring/wrench', stamp_ns, torque_z=1.5)
    """

    def __init__(self, path: str | Path, *, storage: str = 'mcap',
                 metadata: Mapping[str, Any] | None = None, start_ns: int | None = None,
                 extra_topics: Mapping[str, str] | None = None,
                 flush_interval_s: float | None = 1.0) -> None:
        if storage not in STORAGES:
            raise BagError(f'storage={storage!r}: must be one of {", ".join(STORAGES)}')
        if flush_interval_s is not None and not flush_interval_s > 0:
            raise BagError(f'flush_interval_s={flush_interval_s}: must be > 0 or None')
        if start_ns is not None and start_ns < 0:
            raise BagError(f'start_ns={start_ns}: bag times must be >= 0')
        self.path = Path(path)
        self.storage = storage
        self._metadata_in = dict(metadata or {})
        to_json(self._metadata_in)  # refuse bad metadata before touching the disk
        self._start_ns = start_ns
        self._extra_topics = dict(extra_topics or {})
        self._flush_interval_s = flush_interval_s
        self._writer: SeaWriter | None = None
        self._connections: dict[str, Connection] = {}
        self._writes_since_check = 0
        self._last_flush = time.monotonic()
        self._last_stamp_ns = 0
        self.metadata: dict[str, Any] = {}
        self.closed = False
        self.end_status: str | None = None

    # ------------------------------------------------------------------ opening
    @classmethod
    def create(cls, directory: str | Path, experiment: str, *, when_ns: int | None = None,
               **kwargs: Any) -> BagRecorder:
        """Open a recorder on a new, uniquely named bag in ``directory``.

        The name is ``<UTC time>_<experiment>_<NN>`` (see
        :mod:`sea_bag.naming`); ``experiment`` is also stored in
        the metadata unless given there.  Other arguments as for the class.
        """
        metadata = dict(kwargs.pop('metadata', None) or {})
        metadata.setdefault('experiment', experiment)
        # The path is a placeholder until claim_bag_path finds the free name.
        recorder = cls(Path(directory) / experiment, metadata=metadata, **kwargs)
        claim_bag_path(directory, experiment, when_ns, create=recorder._open_at)
        return recorder

    def open(self) -> BagRecorder:
        """Create the bag directory and storage and write the ``run_start`` event."""
        if self._writer is not None or self.closed:
            raise BagError(f'bag {str(self.path)!r} is already open or closed')
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f'bag path {str(self.path)!r} exists already; refusing to overwrite')
        ensure_writable_directory(self.path.parent)
        try:
            self._open_at(self.path)
        except FileExistsError:
            raise BagError(f'bag path {str(self.path)!r} exists already; '
                           'refusing to overwrite') from None
        except OSError as exc:
            raise BagError(f'cannot create bag {str(self.path)!r}: {exc.strerror}') from None
        return self

    def _open_at(self, path: Path) -> None:
        """Open the writer at ``path``; :class:`FileExistsError` if it exists."""
        plugin, compression = STORAGES[self.storage]
        try:
            writer = SeaWriter(path, version=9, storage_plugin=plugin)
        except WriterError:  # rosbags refuses an existing path
            raise FileExistsError(path) from None
        writer.set_compression(compression, CompressionFormat.ZSTD)
        writer.open()
        self.path = path
        self._writer = writer
        start_ns = time.time_ns() if self._start_ns is None else self._start_ns
        metadata = dict(self._metadata_in)
        for key, value in (('start_time_ns', start_ns), ('start_time_utc', utc_stamp(start_ns)),
                           ('software', software_versions())):
            if metadata.get(key) is None:  # missing or not known to the caller
                metadata[key] = value
        self.metadata = metadata
        self.add_connection(contract.TOPIC_EXPERIMENT_EVENT)
        self.event(start_ns, EVENT_RUN_START, metadata=metadata)
        self.flush()  # the run_start metadata reaches the file before any data

    def add_connection(self, topic: str, msgtype: str | None = None) -> None:
        """Register ``topic`` (type from ``msgtype``, the extras, or the contract).

        Contract topics are registered automatically on their first write;
        registering a topic twice with the same type does nothing.
        """
        writer = self._open_writer()
        extras = dict(self._extra_topics)
        if msgtype is not None:
            extras[topic] = msgtype
        resolved = msgtype_of(topic, extras)
        existing = self._connections.get(topic)
        if existing is not None:
            if existing.msgtype != resolved:
                raise BagError(f'topic {topic!r} is recorded as {existing.msgtype}, '
                               f'not {resolved}')
            return
        self._connections[topic] = writer.add_connection(
            topic, resolved, typestore=typestore(), offered_qos_profiles=qos_of(topic))

    # ------------------------------------------------------------------ writing
    def _open_writer(self) -> SeaWriter:
        if self._writer is None:
            state = 'closed' if self.closed else 'not open'
            raise BagError(f'bag {str(self.path)!r} is {state}')
        return self._writer

    def _connection(self, topic: str, msgtype: str) -> Connection:
        conn = self._connections.get(topic)
        if conn is None:
            self.add_connection(topic)
            conn = self._connections[topic]
        if conn.msgtype != msgtype:
            raise BagError(f'topic {topic!r} carries {conn.msgtype}, not {msgtype}')
        return conn

    def write_cdr(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Write an already serialised (CDR) message at bag time ``stamp_ns``.

        The topic must be registered (:meth:`add_connection`) or be a contract
        or extra topic.
        """
        conn = self._connections.get(topic)
        if conn is None:
            self.add_connection(topic)
            conn = self._connections[topic]
        self._write(conn, stamp_ns, data)

    def _write(self, conn: Connection, stamp_ns: int, data: bytes) -> None:
        writer = self._writer
        if writer is None:
            self._open_writer()
        try:
            writer.write(conn, stamp_ns, data)
        except (OverflowError, TypeError, ValueError, struct.error) as exc:
            raise BagError(f'topic {conn.topic!r}: stamp_ns={stamp_ns!r} is not a valid bag '
                           f'time (integer ns >= 0): {exc}') from None
        if stamp_ns > self._last_stamp_ns:
            self._last_stamp_ns = stamp_ns
        self._writes_since_check += 1
        if self._writes_since_check >= _FLUSH_CHECK_EVERY:
            self._writes_since_check = 0
            interval = self._flush_interval_s
            if interval is not None and time.monotonic() - self._last_flush >= interval:
                self.flush()

    def write(self, topic: str, stamp_ns: int, msg: Any) -> None:
        """Write a rosbags message object (any typestore class) at bag time ``stamp_ns``."""
        msgtype = getattr(msg, '__msgtype__', None)
        if msgtype is None:
            raise BagError(f'topic {topic!r}: {type(msg).__name__} is not a rosbags message '
                           'object (no __msgtype__)')
        conn = self._connection(topic, msgtype)
        self._write(conn, stamp_ns, bytes(typestore().serialize_cdr(msg, msgtype)))

    def write_wrench(self, topic: str, stamp_ns: int, torque_z: float = 0.0,
                     force_xyz: Sequence[float] = (0.0, 0.0, 0.0), frame_id: str = '',
                     torque_xy: Sequence[float] = (0.0, 0.0)) -> None:
        """Write a ``WrenchStamped``: torque N·m (``torque_z`` = knee axis), force N."""
        conn = self._connection(topic, WRENCH_STAMPED)
        try:
            data = cdr.encode_wrench_stamped(stamp_ns, force_xyz,
                                             (torque_xy[0], torque_xy[1], torque_z), frame_id)
        except (TypeError, ValueError, struct.error) as exc:
            raise _bad_values(topic, exc) from None
        self._write(conn, stamp_ns, data)

    def write_joint_state(self, topic: str, stamp_ns: int, names: Sequence[str],
                          position: Sequence[float] = (), velocity: Sequence[float] = (),
                          effort: Sequence[float] = (), frame_id: str = '') -> None:
        """Write a ``JointState`` (rad, rad/s, N·m, or raw units on the raw channels)."""
        conn = self._connection(topic, JOINT_STATE)
        try:
            data = cdr.encode_joint_state(stamp_ns, names, position, velocity, effort, frame_id)
        except cdr.EncodeError as exc:
            raise BagError(f'topic {topic!r}: {exc}') from None
        except (TypeError, ValueError, struct.error) as exc:
            raise _bad_values(topic, exc) from None
        self._write(conn, stamp_ns, data)

    def write_fluid_pressure(self, topic: str, stamp_ns: int, pressure_pa: float,
                             variance_pa2: float = 0.0, frame_id: str = '') -> None:
        """Write a ``FluidPressure`` in Pa (variance 0 = unknown)."""
        conn = self._connection(topic, FLUID_PRESSURE)
        try:
            data = cdr.encode_fluid_pressure(stamp_ns, pressure_pa, variance_pa2, frame_id)
        except (TypeError, ValueError, struct.error) as exc:
            raise _bad_values(topic, exc) from None
        self._write(conn, stamp_ns, data)

    def write_string(self, topic: str, stamp_ns: int, text: str) -> None:
        """Write a ``std_msgs/String``."""
        if not isinstance(text, str):
            raise BagError(f'topic {topic!r}: text must be a str, got {type(text).__name__}')
        self._write(self._connection(topic, STRING), stamp_ns, cdr.encode_string(text))

    def write_clock(self, stamp_ns: int, clock_ns: int | None = None,
                    topic: str = contract.TOPIC_CLOCK) -> None:
        """Write a ``/clock`` tick at bag time ``stamp_ns`` (clock value: ``clock_ns``)."""
        conn = self._connection(topic, CLOCK)
        try:
            data = cdr.encode_clock(stamp_ns if clock_ns is None else clock_ns)
        except cdr.EncodeError as exc:
            raise BagError(f'topic {topic!r}: {exc}') from None
        self._write(conn, stamp_ns, data)

    def write_diagnostics(self, stamp_ns: int, statuses: Iterable[DiagnosticStatusTuple],
                          topic: str = contract.TOPIC_DIAGNOSTICS, frame_id: str = '') -> None:
        """Write a ``DiagnosticArray``.

        ``statuses`` holds ``(level, name, message, hardware_id, values)``
        tuples; ``level`` is 0..3 or ``'OK'``/``'WARN'``/``'ERROR'``/``'STALE'``
        and ``values`` a mapping or pairs (values are converted with ``str``).
        """
        types = typestore().types
        status_cls = types['diagnostic_msgs/msg/DiagnosticStatus']
        key_value = types['diagnostic_msgs/msg/KeyValue']
        status_msgs = []
        for index, status in enumerate(statuses):
            try:
                level, name, message, hardware_id, values = status
            except (TypeError, ValueError):
                raise BagError(f'topic {topic!r}: status[{index}] must be (level, name, '
                               'message, hardware_id, values)') from None
            level = DIAGNOSTIC_LEVELS.get(level, level) if isinstance(level, str) else level
            if level not in (0, 1, 2, 3):
                raise BagError(f'topic {topic!r}: status[{index}] level={level!r}: must be '
                               "0..3 or 'OK', 'WARN', 'ERROR', 'STALE'")
            pairs = values.items() if isinstance(values, Mapping) else values
            status_msgs.append(status_cls(
                level=level, name=str(name), message=str(message),
                hardware_id=str(hardware_id),
                values=[key_value(key=str(k), value=str(v)) for k, v in pairs]))
        try:
            sec, nanosec = cdr.split_stamp(stamp_ns)
        except cdr.EncodeError as exc:
            raise BagError(f'topic {topic!r}: {exc}') from None
        msg = types[DIAGNOSTIC_ARRAY](
            header=types['std_msgs/msg/Header'](
                stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
                frame_id=frame_id),
            status=status_msgs)
        self.write(topic, stamp_ns, msg)

    # ------------------------------------------------------------------ events
    def event(self, stamp_ns: int, event: str, **fields: Any) -> None:
        """Write a JSON event ``{'event': event, **fields}`` on the experiment-event topic."""
        text = to_json({'event': event, **fields}, label=f'event {event!r}')
        self.write_string(contract.TOPIC_EXPERIMENT_EVENT, stamp_ns, text)

    def segment(self, stamp_ns: int, name: str, **fields: Any) -> None:
        """Write a ``segment`` event (a new phase of the run begins at ``stamp_ns``)."""
        self.event(stamp_ns, EVENT_SEGMENT, name=name, **fields)

    # ------------------------------------------------------------------ closing
    def flush(self) -> None:
        """Make everything written so far durable in the storage file."""
        self._open_writer().flush()
        self._last_flush = time.monotonic()

    def close(self, status: str = STATUS_COMPLETED, reason: str | None = None,
              stamp_ns: int | None = None) -> None:
        """Write the ``run_end`` event, store the metadata and close the bag.

        ``stamp_ns`` defaults to the latest bag time written so far.
        """
        if status not in (STATUS_COMPLETED, STATUS_ABORTED):
            raise BagError(f"status={status!r}: must be 'completed' or 'aborted'")
        writer = self._open_writer()
        stamp_ns = max(self._last_stamp_ns, self.metadata['start_time_ns']) \
            if stamp_ns is None else stamp_ns
        counts = {conn.topic: writer.counts[conn.id] for conn in writer.connections}
        counts[contract.TOPIC_EXPERIMENT_EVENT] += 1  # the run_end event itself
        end = {'status': status, 'reason': reason, 'end_time_ns': stamp_ns,
               'message_counts': counts}
        self.event(stamp_ns, EVENT_RUN_END, **end)
        self.metadata.update({'end_status': status, 'end_reason': reason,
                              'end_time_ns': stamp_ns, 'message_counts': counts})
        writer.set_custom_data(CUSTOM_DATA_KEY, to_json(self.metadata))
        writer.set_custom_data(FORMAT_KEY, FORMAT_VERSION)
        self._writer = None
        self.closed = True
        self.end_status = status
        try:
            writer.close()
        except OSError as exc:
            writer.abort()
            raise BagError(f'closing bag {str(self.path)!r} failed: {exc.strerror or exc}; '
                           'run repair_bag on it') from None

    def __enter__(self) -> BagRecorder:
        if self._writer is None and not self.closed:
            self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._writer is None:
            return
        if exc is None:
            self.close(STATUS_COMPLETED)
            return
        if isinstance(exc, KeyboardInterrupt):
            reason = 'KeyboardInterrupt (Ctrl-C)'
        else:
            reason = f'{type(exc).__name__}: {exc}'.splitlines()[0][:_MAX_REASON_CHARS]
        try:
            self.close(STATUS_ABORTED, reason)
        except Exception:
            # Closing failed (e.g. disk full): keep what reached the file for repair_bag;
            # the original exception is the one to report.
            writer, self._writer = self._writer, None
            self.closed = True
            if writer is not None:
                writer.abort()


def _bad_values(topic: str, exc: Exception) -> BagError:
    return BagError(f'topic {topic!r}: values must be numbers ({exc})')
