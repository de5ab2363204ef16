"""Bag -> arrays: the signals an analysis needs on the run's control-period grid.

The bag is read through :class:`sea_bag.record_bag.RunBag`, the one adapter between
bags and run records: the signal names, topics and fields are those of
:mod:`sea_bag.signals`, and the time grid is the one of :mod:`sea_bag.grid` (one
sample per control period from the plan start, ``plan_start_ns``; off-grid stamps,
gaps and jitter of a realtime or real-DAQ run are handled and noted as described
there).  The analysis keeps the span the spring-torque samples cover inside the plan
time line (and the ``--window``).

The analysis modules ask for signals by their record names (those of the table); the
applied motor torque is ``motor_torque_nm``, read one period earlier from
``/sea/joint_states``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sea_bag.record_bag import RunBag
from sea_bag.run_metadata import STATUS_COMPLETED
from sea_bag.signals import DERIVED, signal
from sea_experiments.experiments import build_plan, plan_from_json
from sea_experiments.experiments.plan import ExperimentPlan, Segment

from .errors import PlaybackError, one_line

Progress = Callable[[str], None]

MASTER_SIGNAL = 'spring_torque_nm'
"""Always read: the spring torque says which periods the bag covers."""


@dataclass
class RunSource:
    """An opened bag with its resolved experiment and plan (no signals read yet)."""

    path: Path
    bag: RunBag
    experiment: str
    plan: dict
    duration_s: float
    notes: list[str] = field(default_factory=list)

    @property
    def metadata(self) -> Mapping[str, Any]:
        """The bag's run metadata (as stored when the bag has no run metadata)."""
        return self.bag.metadata if self.bag.metadata is not None else self.bag.stored_metadata


@dataclass
class RunData:
    """The signals of one bag on a uniform grid of plan time.

    Attributes
    ----------
    path, label
        Bag directory and the short label used in tables and legends.
    experiment, plan, metadata
        Experiment name, the plan as a dict (``ExperimentPlan.to_dict``), run metadata.
    t_s
        Plan time of every sample, s (uniform).
    fs_hz
        Sample rate, Hz.
    signals
        Signal name (a :mod:`sea_bag.signals` record name) -> array
        on ``t_s``.
    sources
        Signal name -> where it came from (topic, 'derived', 'plan').
    data_span_s
        Plan-time span of the bag's samples before any window.
    notes
        Remarks on the data (resampling, aborted run, missing optional topics...).
    """

    path: Path
    label: str
    experiment: str
    plan: dict
    metadata: Mapping[str, Any]
    t_s: np.ndarray
    fs_hz: float
    signals: dict[str, np.ndarray]
    sources: dict[str, str]
    data_span_s: tuple[float, float]
    notes: list[str] = field(default_factory=list)
    resampled: bool = False
    _plan_object: ExperimentPlan | None = field(default=None, repr=False)

    @property
    def name(self) -> str:
        """Bag directory name."""
        return self.path.name

    @property
    def end_status(self) -> str:
        """``'completed'``, ``'aborted'`` or ``'incomplete'``."""
        return str(self.metadata.get('end_status') or 'unknown')

    @property
    def end_reason(self) -> str:
        """Why the run ended early (empty when completed)."""
        return str(self.metadata.get('end_reason') or '')

    @property
    def span_s(self) -> tuple[float, float]:
        """First and last sample time (after the window), s."""
        return float(self.t_s[0]), float(self.t_s[-1])

    def has(self, name: str) -> bool:
        """Whether signal ``name`` is available."""
        return name in self.signals

    def get(self, name: str) -> np.ndarray:
        """Signal ``name``; :class:`PlaybackError` naming the bag when missing."""
        try:
            return self.signals[name]
        except KeyError:
            raise PlaybackError(f'bag {self.name!r}: signal {name!r} is not available') from None

    def segments(self) -> list[Segment]:
        """All plan segments."""
        return [Segment(s['name'], float(s['start_s']), float(s['end_s']), s['kind'],
                        dict(s.get('meta') or {})) for s in self.plan['segments']]

    def measure_segments(self, kinds: Iterable[str] | None = None,
                         min_duration_s: float = 0.0) -> list[Segment]:
        """The ``measure`` segments (of ``kinds``) clipped to the data, with a note for those
        cut short or without data."""
        kinds = None if kinds is None else set(kinds)
        t0, t1 = self.span_s
        t1 += 1.0 / self.fs_hz  # the last sample covers one period
        out = []
        for seg in self.segments():
            if seg.role != 'measure' or (kinds is not None and seg.kind not in kinds):
                continue
            start, end = max(seg.start_s, t0), min(seg.end_s, t1)
            if end - start <= max(min_duration_s, 2.0 / self.fs_hz):
                self.note(f'segment {seg.name} [{seg.start_s:g}, {seg.end_s:g}) s has no data '
                          f'in the analysed span [{t0:g}, {t1:g}) s: skipped')
                continue
            if start > seg.start_s + 1e-9 or end < seg.end_s - 1e-9:
                self.note(f'segment {seg.name} [{seg.start_s:g}, {seg.end_s:g}) s is cut to '
                          f'[{start:g}, {end:g}) s by the data or the window')
            out.append(Segment(seg.name, start, end, seg.kind, seg.meta))
        return out

    def index(self, start_s: float, end_s: float) -> slice:
        """Slice of the samples in ``[start_s, end_s)``."""
        i0, i1 = np.searchsorted(self.t_s, [start_s, end_s])
        return slice(int(i0), int(i1))

    def plan_object(self) -> ExperimentPlan:
        """The :class:`ExperimentPlan` rebuilt from the stored plan (for its signal functions)."""
        if self._plan_object is None:
            try:
                self._plan_object = plan_from_json(self.plan)
            except ValueError as exc:
                self.note(f'plan rebuilt without the consistency check ({one_line(exc)})')
                try:
                    self._plan_object = plan_from_json(self.plan, check=False)
                except (ValueError, KeyError) as exc2:
                    raise PlaybackError(f'bag {self.name!r}: cannot rebuild the experiment plan '
                                        f'({one_line(exc2)})') from None
        return self._plan_object

    def note(self, text: str) -> None:
        """Add a remark (once)."""
        if text not in self.notes:
            self.notes.append(text)


# --------------------------------------------------------------------------
# Opening: experiment, plan
# --------------------------------------------------------------------------
def _stored_plan(bag: RunBag) -> dict | None:
    if bag.metadata is not None:
        return bag.metadata.plan
    plan = bag.stored_metadata.get('plan')
    if isinstance(plan, str):
        try:
            plan = json.loads(plan)
        except ValueError:
            raise PlaybackError(f"bag {bag.name!r}: metadata 'plan' is not valid JSON"
                                ) from None
    return plan if isinstance(plan, dict) else None


def open_run(path: str | Path, known: Iterable[str], *, experiment: str | None = None,
             params: Mapping[str, Any] | None = None) -> RunSource:
    """Open a bag and resolve which experiment (and plan) to analyse it as.

    Parameters
    ----------
    path
        Bag directory.
    known
        Experiment names that have an analysis.
    experiment
        Override of the bag's experiment (e.g. for a bag without run metadata).
    params
        Experiment parameters to rebuild the plan with (with ``experiment``, or
        over the bag's plan).

    Raises
    ------
    BagError
        The bag cannot be read.
    PlaybackError
        No experiment metadata and no override, unknown experiment, bad plan.
    """
    bag = RunBag.open(path)
    name = bag.name
    known = tuple(known)
    stored = _stored_plan(bag)
    bag_experiment = (bag.metadata.experiment if bag.metadata is not None
                      else bag.stored_metadata.get('experiment')) or (stored or {}).get('name')
    chosen = experiment or bag_experiment
    if not chosen:
        raise PlaybackError(f'bag {name!r}: no experiment metadata (not recorded by the '
                            'sequencer or run_experiment?); pass --experiment NAME')
    if chosen not in known:
        where = 'given' if experiment else 'in the metadata of'
        raise PlaybackError(f'unknown experiment {chosen!r} {where} bag {name!r}: no analysis '
                            f'for it (known: {", ".join(known)})')
    notes: list[str] = []
    if stored is not None and stored.get('name') == chosen and not params:
        plan = stored
        duration_s = float(bag.metadata.duration_s if bag.metadata is not None
                           else plan.get('duration_s') or 0.0)
    else:
        try:
            plan = build_plan(chosen, dict(params or {})).to_dict()
        except ValueError as exc:
            raise PlaybackError(f'bag {name!r}: cannot build the {chosen} plan '
                                f'({one_line(exc)})') from None
        why = ('the bag has no plan' if stored is None else
               f"the bag's plan is {stored.get('name')!r}" if stored.get('name') != chosen
               else 'parameters were given')
        notes.append(f'time line rebuilt from the {chosen} definition'
                     f'{" with " + json.dumps(dict(params)) if params else " (defaults)"} '
                     f'because {why}')
        duration_s = float(plan['duration_s'])
    if not isinstance(plan.get('segments'), list) or not plan['segments']:
        raise PlaybackError(f"bag {name!r}: the experiment plan has no segments")
    return RunSource(bag.path, bag, chosen, plan, duration_s, notes)


# --------------------------------------------------------------------------
# Signals
# --------------------------------------------------------------------------
def load_signals(source: RunSource, required: Mapping[str, str],
                 optional: Iterable[str] = (), *, window_s: tuple[float, float] | None = None,
                 label: str | None = None, progress: Progress | None = None) -> RunData:
    """Read the signals an analysis needs onto the run's control-period grid.

    Parameters
    ----------
    source
        From :func:`open_run`.
    required
        Signal name -> why it is needed (for the error message), e.g.
        ``{'reference_nm': 'the input'}``.  The spring torque is always read
        (its samples say which periods the bag covers).
    optional
        Signals used when present (their absence is noted).
    window_s
        ``(start_s, end_s)`` of plan time to keep.
    label
        Label of the run (default: the bag name).
    progress
        Called with a short text per stage.

    Raises
    ------
    PlaybackError
        A required topic is missing or empty, the time window holds no sample.
    BagError
        The storage cannot be read (truncated, corrupt), no sample inside the plan.
    """
    bag = source.bag
    name = bag.name
    required = {MASTER_SIGNAL: 'the spring torque and the periods the bag covers',
                **dict(required)}
    optional = [s for s in optional if s not in required]
    for sig, why in required.items():
        problem = bag.topic_problem(sig)
        if problem:
            raise PlaybackError(f'bag {name!r}: {problem}; it carries the '
                                f'{signal(sig).meaning}, needed for {source.experiment} ({why})')
    notes = list(source.notes)
    wanted = list(required)
    for sig in optional:
        if bag.topic_problem(sig) is None:
            wanted.append(sig)
        else:
            notes.append(f'{signal(sig).meaning} not recorded ({signal(sig).topic}): not used')
    record_names = {sig: signal(sig).name for sig in wanted}
    asked = list(record_names.values())
    asked += [d for d, parts in DERIVED.items() if all(p in asked for p in parts)]
    if progress:
        n_topics, n_msgs = bag.message_count(asked)
        progress(f'{name}: reading {n_topics} topics ({n_msgs} messages)')
    record = bag.record(asked, duration_s=source.duration_s)
    notes.extend(record.notes)

    t_all = record.t_s
    first_s, last_s = record.span_s
    keep = (t_all >= first_s - 1e-9) & (t_all <= last_s + 1e-9)
    data_span = (float(first_s), float(last_s))
    if window_s is not None:
        keep &= (t_all >= window_s[0]) & (t_all < window_s[1])
        if np.count_nonzero(keep) < 2:
            raise PlaybackError(f'bag {name!r}: empty time window [{window_s[0]:g}, '
                                f'{window_s[1]:g}) s (data from {data_span[0]:.3f} to '
                                f'{data_span[1]:.3f} s of plan time)')
    idx = np.nonzero(keep)[0]
    sel = slice(int(idx[0]), int(idx[-1]) + 1)

    signals: dict[str, np.ndarray] = {}
    sources: dict[str, str] = {}
    for sig, record_name in record_names.items():
        if not record.has(record_name):
            if sig in required:
                spec = signal(sig)
                raise PlaybackError(f'bag {name!r}: {spec.topic!r} has no field {spec.field!r} '
                                    f'({spec.meaning}), needed for {source.experiment}')
            continue
        signals[sig] = record[record_name][sel]
        sources[sig] = record.sources[record_name]
    for derived in DERIVED:
        if record.has(derived):
            signals[derived] = record[derived][sel]
            sources[derived] = record.sources[derived]
    status = record.status
    if status != STATUS_COMPLETED:
        notes.append(f'run {status}: {record.reason or "no reason given"}')
    return RunData(path=bag.path, label=label or name, experiment=source.experiment,
                   plan=source.plan, metadata=source.metadata, t_s=t_all[sel],
                   fs_hz=1e9 / record.period_ns, signals=signals, sources=sources,
                   data_span_s=data_span, notes=notes, resampled=bool(record.resampled))
