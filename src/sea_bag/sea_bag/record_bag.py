"""Run record <-> bag: the one adapter between producers, bags and readers.

* :func:`to_bag` writes a :class:`~sea_bag.run_record.RunRecord` as the bag a lockstep
  graph run records: the same topics, message types, frames and stamps (bag time =
  sample stamp = plan start + k x control period), the configuration descriptions,
  the run events and the metadata.  The analysis and the diagnosis cannot tell the two
  apart except by the metadata's ``runner``.
* :func:`from_bag` (or :meth:`RunBag.record`) reads any run bag (offline or graph, this
  schema or an older one) back as a record on the control-period grid
  (:mod:`sea_bag.grid`): only the signals asked for are decoded.

Reading the metadata of a bag
-----------------------------
The stored metadata (``custom_data``, else the ``run_start`` event of a repaired bag)
is checked by :meth:`RunMetadata.from_dict`.  The ``plan_start`` event supplies
``plan_start_ns`` and the controller configuration in force (a closed bag's metadata
holds the same; a repaired bag's only what was known when its recorder started).
Schema-1 graph bags recorded the controller's description from *before* the sequencer
configured it: the one in force at the plan start is read from
``/sea/controller/description`` instead (noted).

Time origin and rate: ``plan_start_ns`` and ``control_rate_hz`` of the metadata.  For
bags that lack them: the ``plan_start`` event, the first ``segment`` event (its bag
time minus its plan time), the run start, the first message (origin); the median
step of the spring-torque stamps (rate).  Each fallback is noted.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sea_msgs_py import contract

from .errors import BagError
from .grid import TimeGrid, period_ns_of, periods_in, plan_time_s
from .naming import parse_bag_name, utc_stamp
from .reader import BagRecord, Series, read_bag
from .run_metadata import (
    DRIVER_FAULT_PREFIX,
    EVENT_PLAN_START,
    EVENT_SEGMENT,
    RUNNER_GRAPH,
    SCHEMA_KEY,
    STATUS_COMPLETED,
    RunMetadata,
)
from .run_record import RunRecord
from .signals import (
    CLOCK_SIGNAL,
    DERIVED,
    NAMES,
    SIGNALS,
    Signal,
    canonical,
    present_in,
    signal,
)
from .writer import BagRecorder

_NS = 1_000_000_000
_END_KEYS = ('end_status', 'end_reason', 'end_time_ns', 'message_counts')
"""Metadata keys the bag writer sets when it closes the bag."""
_JOINTS = {contract.TOPIC_JOINT_STATES: contract.JOINT_NAMES,
           contract.TOPIC_MOTOR_COMMAND: (contract.JOINT_MOTOR,),
           contract.TOPIC_MOTOR_CURRENT: (contract.JOINT_MOTOR,),
           contract.TOPIC_RAW_COMMAND: contract.RAW_COMMAND_CHANNELS}
"""Names of the JointState topics, in the order the graph's nodes publish them."""
_FRAMES = {contract.TOPIC_SPRING_WRENCH: contract.FRAME_SPRING,
           contract.TOPIC_LOAD_CELL_WRENCH: contract.FRAME_LOAD_CELL,
           contract.TOPIC_PRESSURE_A: 'line_a', contract.TOPIC_PRESSURE_B: 'line_b',
           contract.TOPIC_TORQUE_REFERENCE: contract.FRAME_OUTPUT,
           contract.TOPIC_EXTERNAL_TORQUE: contract.FRAME_OUTPUT,
           contract.TOPIC_GROUND_REACTION: contract.FRAME_OUTPUT}
"""Frame ids as the driver and the sequencer set them."""
_DESCRIPTIONS = ((contract.TOPIC_PLANT_DESCRIPTION, 'plant'),
                 (contract.TOPIC_DRIVER_DESCRIPTION, 'driver'),
                 (contract.TOPIC_CONTROLLER_DESCRIPTION, 'controller'))
_DRIVER_STATUS = 'sea/hw_driver'


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------
def _topic_writer(rec: BagRecorder, topic: str, columns: list[tuple[str, np.ndarray]]
                  ) -> Callable[[int, int], None]:
    """A function ``write(k, stamp_ns)`` that writes period ``k``'s message of ``topic``."""
    msgtype = contract.TOPICS_BY_NAME[topic].msg_type
    frame = _FRAMES.get(topic, '')
    by_field = dict(columns)
    if msgtype.endswith('WrenchStamped'):
        torque = by_field.get('torque_z')
        forces = [by_field.get(f'force_{axis}') for axis in 'xyz']

        def write(k: int, stamp: int) -> None:
            rec.write_wrench(topic, stamp, 0.0 if torque is None else float(torque[k]),
                             force_xyz=[0.0 if f is None else float(f[k]) for f in forces],
                             frame_id=frame)
        return write
    if msgtype.endswith('FluidPressure'):
        pressure = by_field['pressure_pa']

        def write(k: int, stamp: int) -> None:
            rec.write_fluid_pressure(topic, stamp, float(pressure[k]), frame_id=frame)
        return write
    names = _JOINTS[topic]
    kinds = [kind for kind in ('position', 'velocity', 'effort')
             if any(f'{kind}.{name}' in by_field for name in names)]
    cols = {kind: [by_field.get(f'{kind}.{name}') for name in names] for kind in kinds}
    for kind, per_joint in cols.items():
        if any(c is None for c in per_joint):
            missing = names[per_joint.index(None)]
            raise BagError(f'run record: {topic} needs {kind}.{missing} as well')

    def write(k: int, stamp: int) -> None:
        values = {kind: [float(c[k]) for c in per_joint] for kind, per_joint in cols.items()}
        rec.write_joint_state(topic, stamp, names, **values)
    return write


def _columns(record: RunRecord, meta: RunMetadata) -> dict[str, list[tuple[str, np.ndarray]]]:
    """Topic -> (field, values per period) of every recorded signal the run publishes."""
    control, output_mode = meta.plan.get('control'), meta.plan.get('output_mode')
    topics: dict[str, list[tuple[str, np.ndarray]]] = {}
    for sig in SIGNALS:
        values = record.signals.get(sig.name)
        if sig.derived or values is None or not present_in(sig, control, output_mode):
            continue
        values = np.asarray(values, dtype=float)
        if sig.shift_periods:  # stamped one period later: nothing applied before period 0
            values = np.concatenate([np.zeros(sig.shift_periods), values[:-sig.shift_periods]])
        topics.setdefault(sig.topic, []).append((sig.field, values))
        for topic, fld in sig.also:
            topics.setdefault(topic, []).append((fld, np.asarray(record.signals[sig.name],
                                                                 dtype=float)))
    return topics


def _segment_stamp(event: Mapping[str, Any], grid: TimeGrid) -> int:
    """Bag time of a segment event: its stamp, else the first period at its plan time."""
    if isinstance(event.get('stamp_ns'), int):
        return int(event['stamp_ns'])
    k = int(np.ceil(float(event['t_s']) * _NS / grid.period_ns - 1e-6))
    return grid.origin_ns + max(k, 0) * grid.period_ns


def to_bag(record: RunRecord, bag_dir: str | Path | None = None, *, storage: str = 'mcap',
           path: str | Path | None = None) -> Path:
    """Write ``record`` into a new uniquely named bag in ``bag_dir`` (or at ``path``).

    Returns
    -------
    Path
        The bag's directory.

    Raises
    ------
    BagError
        Invalid record or metadata, or the bag cannot be written.
    """
    record.check()
    meta = record.run_metadata
    grid = record.grid
    meta = meta.replace(plan_start_ns=grid.origin_ns)  # where the samples are written
    stored = {k: v for k, v in meta.to_dict().items() if k not in _END_KEYS}
    start_ns = meta.start_time_ns if meta.start_time_ns is not None else grid.origin_ns
    kwargs = dict(storage=storage, metadata=stored, start_ns=start_ns)
    if path is not None:
        recorder = BagRecorder(path, **kwargs).open()
    elif bag_dir is not None:
        recorder = BagRecorder.create(bag_dir, meta.experiment, **kwargs)
    else:
        raise BagError('to_bag: give bag_dir or path')
    stamps = grid.stamps_ns
    n = grid.n
    segments = {}
    for event in record.events:
        if event.get('event') == EVENT_SEGMENT:
            segments.setdefault(_segment_stamp(event, grid), event)
    with recorder as rec:
        for topic, key in _DESCRIPTIONS:
            if meta[key] is not None:
                rec.write_string(topic, start_ns, json.dumps(meta[key], default=str))
        writers = [_topic_writer(rec, topic, cols)
                   for topic, cols in _columns(record, meta).items()]
        diag_every = max(1, int(round(_NS / grid.period_ns)))
        raw, truth = record.raw, record.truth
        for k in range(n):
            stamp = int(stamps[k])
            if k == 0:
                rec.event(stamp, EVENT_PLAN_START, plan_start_ns=grid.origin_ns,
                          controller=meta.controller)
            event = segments.get(stamp)
            if event is not None:
                rec.segment(stamp, event['name'], index=event['index'], kind=event['kind'],
                            t_s=event['t_s'], meta=event['meta'])
            rec.write_clock(stamp)
            if raw is not None:
                rec.write_joint_state(contract.TOPIC_RAW_SENSORS, stamp,
                                      contract.RAW_SENSOR_CHANNELS, position=raw[k])
            if truth is not None:
                rec.write_joint_state(contract.TOPIC_PLANT_TRUTH, stamp,
                                      contract.PLANT_TRUTH_NAMES, position=truth[k])
            for write in writers:
                write(k, stamp)
            if k % diag_every == 0:
                rec.write_diagnostics(stamp, [(0, _DRIVER_STATUS, 'running', 'sea_bench',
                                               {'state': 'OK', 'fault': ''})])
        end_ns = int(stamps[-1]) if n else start_ns
        if record.reason.startswith(DRIVER_FAULT_PREFIX):
            rec.write_diagnostics(end_ns, [(2, _DRIVER_STATUS, f'FAULT: {record.reason}',
                                            'sea_bench', {'state': 'FAULT',
                                                          'fault': record.reason})])
        rec.close(record.status, record.reason or None, stamp_ns=end_ns)
    return rec.path


# --------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------
def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _values(series: Series, sig: Signal) -> np.ndarray | None:
    """The signal's values in ``series`` (None when the field is absent or all NaN)."""
    try:
        values = np.asarray(series[sig.field], dtype=float)
    except BagError:
        return None
    if values.size == 0 or not np.any(np.isfinite(values)):
        return None
    return values


class RunBag:
    """A run bag opened for reading: its metadata now, its signals on demand.

    Attributes
    ----------
    bag : BagRecord
        The bag as :func:`sea_bag.reader.read_bag` opened it.
    metadata : RunMetadata or None
        The run metadata; None for a bag without any (not recorded by this software).
    stored_metadata : dict
        The metadata as stored (whatever its schema).
    notes : list of str
        What was inferred or repaired on opening.
    """

    def __init__(self, bag: BagRecord) -> None:
        self.bag = bag
        self.path = bag.path
        self.name = bag.path.name
        self.notes: list[str] = []
        self.stored_metadata = dict(bag.metadata)
        self.metadata = self._resolve_metadata(self.stored_metadata)

    @classmethod
    def open(cls, path: str | Path) -> RunBag:
        """Open ``path`` (:class:`BagError` if unreadable or of an unknown schema)."""
        return cls(read_bag(path))

    # ---------------------------------------------------------------- metadata
    def _events(self, kind: str) -> list[tuple[dict[str, Any], int]]:
        return [(e, int(t)) for e, t in zip(self.bag.events, self.bag.event_log_ns)
                if e.get('event') == kind]

    def _resolve_metadata(self, stored: dict[str, Any]) -> RunMetadata | None:
        if 'plan' not in stored and SCHEMA_KEY not in stored:
            return None
        version = stored.get(SCHEMA_KEY, 1)
        values = dict(stored)
        starts = self._events(EVENT_PLAN_START)
        if starts:  # the plan start's facts win (a repaired bag has only the early metadata)
            event = starts[-1][0]
            if _is_int(event.get('plan_start_ns')):
                values['plan_start_ns'] = int(event['plan_start_ns'])
            if isinstance(event.get('controller'), dict):
                values['controller'] = event['controller']
        meta = RunMetadata.from_dict(values, where=f'bag {self.name!r}: run metadata')
        if version == 1:
            meta = self._migrate_v1(meta)
        return meta

    def _migrate_v1(self, meta: RunMetadata) -> RunMetadata:
        """What a schema-1 bag got wrong, repaired from the bag itself."""
        if meta.start_time_utc is None:
            try:
                meta = meta.replace(start_time_utc=utc_stamp(
                    int(parse_bag_name(self.name).utc.timestamp() * _NS)))
            except BagError:
                pass
        if meta.runner != RUNNER_GRAPH:
            return meta
        in_force = self._controller_at_plan_start(meta.plan_start_ns)  # one topic: a scan
        if in_force is not None and in_force != meta.controller:
            meta = meta.replace(controller=in_force)
            self.notes.append('schema-1 graph bag: controller configuration taken from the '
                              'last /sea/controller/description before the plan start (the '
                              'metadata held the one from before the sequencer configured it)')
        return meta

    def _controller_at_plan_start(self, plan_start_ns: int | None) -> dict[str, Any] | None:
        topic = contract.TOPIC_CONTROLLER_DESCRIPTION
        if plan_start_ns is None or topic not in self.bag.topics:
            return None
        series = self.bag.series(topic)
        before = np.flatnonzero(series.log_ns <= plan_start_ns)
        if before.size == 0:
            return None
        try:
            value = json.loads(series.texts[int(before[-1])])
        except ValueError:
            return None
        return value if isinstance(value, dict) else None

    # ------------------------------------------------------------------ topics
    def topic_problem(self, name: str) -> str | None:
        """Why signal ``name`` cannot be read from this bag (None when it can)."""
        sig = signal(name)
        if sig.derived:
            for part in DERIVED[sig.name]:
                problem = self.topic_problem(part)
                if problem:
                    return problem
            return None
        topics = self.bag.topics
        if sig.topic not in topics:
            return (f'topic {sig.topic!r} is missing (topics: '
                    f'{", ".join(sorted(topics)) or "none"})')
        if topics[sig.topic].count == 0:
            return f'topic {sig.topic!r} has no usable messages'
        return None

    def message_count(self, names: Iterable[str]) -> tuple[int, int]:
        """Topics and messages that reading ``names`` decodes."""
        topics = self._topics_of(canonical(names))
        return len(topics), sum(self.bag.topics[t].count for t in topics)

    def _topics_of(self, names: Sequence[str]) -> list[str]:
        topics: list[str] = []
        for name in [CLOCK_SIGNAL, *names]:
            parts = DERIVED.get(name, (name,))
            for part in parts:
                sig = signal(part)
                if self.topic_problem(part) is None and sig.topic not in topics:
                    topics.append(sig.topic)
        return topics

    # -------------------------------------------------------------------- grid
    def _origin_ns(self) -> int:
        meta = self.metadata
        if meta is not None and meta.plan_start_ns is not None:
            return meta.plan_start_ns
        for event, _ in self._events(EVENT_PLAN_START):
            if _is_int(event.get('plan_start_ns')):
                return int(event['plan_start_ns'])
        for event, log_ns in self._events(EVENT_SEGMENT):
            if isinstance(event.get('t_s'), int | float) and not isinstance(event['t_s'], bool):
                self.notes.append('plan start taken from the first segment event (the bag '
                                  'has no plan_start_ns)')
                return log_ns - int(round(float(event['t_s']) * _NS))
        start = self.stored_metadata.get('start_time_ns')
        self.notes.append('plan start taken as the run start (the bag has no plan_start_ns '
                          'and no segment events)')
        return int(start) if _is_int(start) else int(self.bag.start_ns)

    def _period_ns(self, clock: Series | None) -> int:
        meta = self.metadata
        if meta is not None:
            return meta.period_ns
        rate = self.stored_metadata.get('control_rate_hz')
        if isinstance(rate, int | float) and not isinstance(rate, bool) and rate > 0:
            return period_ns_of(float(rate))
        if clock is None or len(clock) < 2:
            raise BagError(f'bag {self.name!r}: no control rate in the metadata and too few '
                           'spring-torque samples to measure it')
        period = int(np.median(np.diff(np.unique(clock.stamp_ns))))
        self.notes.append(f'control period {period / 1e6:g} ms measured from the spring-torque '
                          'stamps (the bag has no control_rate_hz)')
        return period

    # ----------------------------------------------------------------- reading
    def record(self, signals: Iterable[str] | None = None, *, duration_s: float | None = None,
               raw: bool = False, truth: bool = False) -> RunRecord:
        """The run as a :class:`RunRecord` on the control-period grid.

        Parameters
        ----------
        signals
            Record names to read; default every signal the bag carries.  Those the
            bag lacks are left out (:meth:`topic_problem` says why).
        duration_s
            Run length (default: the metadata's ``duration_s``).
        raw, truth
            Also read the raw channels / the plant truth.

        Raises
        ------
        BagError
            Unreadable storage, no control rate, no sample inside the run.
        """
        names = canonical(NAMES if signals is None else signals)
        notes = list(self.notes)
        topics = self._topics_of(names)
        if raw and contract.TOPIC_RAW_SENSORS in self.bag.topics:
            topics.append(contract.TOPIC_RAW_SENSORS)
        if truth and contract.TOPIC_PLANT_TRUTH in self.bag.topics:
            topics.append(contract.TOPIC_PLANT_TRUTH)
        series = self.bag.series_many(topics)
        clock_sig = signal(CLOCK_SIGNAL)
        clock = series.get(clock_sig.topic)
        origin = self._origin_ns()
        period = self._period_ns(clock)
        if duration_s is None:
            if self.metadata is None:
                raise BagError(f'bag {self.name!r}: no run metadata: give the run length')
            duration_s = float(self.metadata.duration_s)
        plan_grid = TimeGrid(origin, period, periods_in(duration_s, period))
        if clock is None:
            raise BagError(f'bag {self.name!r}: {self.topic_problem(CLOCK_SIGNAL)}; it carries '
                           f'the {clock_sig.meaning}, which says which periods the bag covers')
        clock_values = _values(clock, clock_sig)
        placed_clock = None if clock_values is None else plan_grid.place(clock.stamp_ns,
                                                                         clock_values)
        if placed_clock is None:
            span = ((clock.stamp_ns[[0, -1]] - origin) / 1e9 if len(clock) else (np.nan,) * 2)
            raise BagError(f'bag {self.name!r}: no sample inside the plan time line [0, '
                           f'{duration_s:g}) s (data at {span[0]:.3f}–{span[-1]:.3f} s)')
        grid = TimeGrid(origin, period, placed_clock.last_k + 1)
        out: dict[str, np.ndarray] = {}
        sources: dict[str, str] = {}
        resampled: list[str] = []
        for name in names:
            sig = signal(name)
            if sig.derived or sig.topic not in series:
                continue
            values = _values(series[sig.topic], sig)
            placed = None if values is None else plan_grid.place(
                series[sig.topic].stamp_ns, values, shift_periods=sig.shift_periods,
                held=sig.held)
            if placed is None:
                notes.append(f'{sig.meaning} not in {sig.topic} (field {sig.field}): not read')
                continue
            out[name] = placed.values[:grid.n]
            sources[name] = f'{sig.topic} {sig.field}' + (' (one period earlier)'
                                                           if sig.shift_periods else '')
            notes.extend(placed.describe(f'{sig.meaning} ({sig.topic})', grid))
            if placed.missing_periods or placed.off_grid_ns:
                resampled.append(name)
        for name, (a, b) in DERIVED.items():
            if name in names and a in out and b in out:
                out[name] = out[a] - out[b]
                sa, sb = signal(a), signal(b)
                where = f' ({sa.topic})' if sa.topic == sb.topic else ''
                sources[name] = f'{sa.meaning} - {sb.meaning}{where}'
        raw_values = self._channels(series, contract.TOPIC_RAW_SENSORS,
                                    contract.RAW_SENSOR_CHANNELS, plan_grid, grid) if raw else None
        truth_values = self._channels(series, contract.TOPIC_PLANT_TRUTH,
                                      contract.PLANT_TRUTH_NAMES, plan_grid, grid) \
            if truth else None
        meta = self.metadata
        stored = self.stored_metadata
        status = str(stored.get('end_status') or STATUS_COMPLETED)
        span = (float(plan_time_s(placed_clock.first_k, period)),
                float(plan_time_s(min(placed_clock.last_k, grid.n - 1), period)))
        return RunRecord(grid.t_s, out, raw_values, truth_values, meta, status=status,
                         reason=str(stored.get('end_reason') or ''),
                         events=list(self.bag.events), notes=notes, sources=sources,
                         resampled=resampled, span_s=span, origin_ns=origin)

    def _channels(self, series: Mapping[str, Series], topic: str, channels: Sequence[str],
                  plan_grid: TimeGrid, grid: TimeGrid) -> np.ndarray | None:
        if topic not in series:
            return None
        ser = series[topic]
        out = np.full((grid.n, len(channels)), np.nan)
        for j, channel in enumerate(channels):
            values = ser.fields.get(f'position.{channel}')
            placed = None if values is None else plan_grid.place(ser.stamp_ns, values)
            if placed is not None:
                out[:, j] = placed.values[:grid.n]
        return out


def from_bag(path: str | Path, signals: Iterable[str] | None = None, *,
             raw: bool = False, truth: bool = False) -> RunRecord:
    """Read the run bag ``path`` as a :class:`RunRecord` (see :meth:`RunBag.record`).

    Raises
    ------
    BagError
        Unreadable bag, metadata of a newer or unknown schema (named), no run metadata,
        no sample inside the run.
    """
    bag = RunBag.open(path)
    if bag.metadata is None:
        raise BagError(f'bag {bag.name!r}: no run metadata (not recorded by the sequencer '
                       'or the offline runner)')
    return bag.record(signals, raw=raw, truth=truth)


__all__ = ['RunBag', 'from_bag', 'to_bag']
