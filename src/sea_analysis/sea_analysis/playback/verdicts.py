"""Requirement verdicts per bag and over several bags (which bag showed what).

Per bag the library's verdicts are taken as they are, with two additions:

* peak torque is read from the load-cell torque (the output torque) over the
  analysed window, else from the spring torque;
* a bandwidth verdict is judged on the load-cell torque (the spring torque
  when there is no load cell) with the options' criteria, and records the
  reference amplitude the sweep had at the required frequency: the sweeps of
  sec. 6.5 play 24/f N·m (6 N·m at 4 Hz, 2 N·m at 12 Hz), far below the
  75 N·m / 20 N·m of the requirements, and the library does not check that;
  the detail says so.

Over several bags, bandwidth and tracking verdicts are listed for every bag
that ran their experiment (a saturated or unresolved NOT MEASURED included);
the peak torque for the best bag of each bench (plant profile, or
``hardware``); a requirement no bag recorded is one NOT MEASURED row.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..requirements import (
    LARGE_FORCE_BANDWIDTH_HZ,
    LARGE_FORCE_TORQUE_NM,
    NO_RECORD,
    NOT_MEASURED,
    SMALL_FORCE_BANDWIDTH_HZ,
    SMALL_FORCE_TORQUE_NM,
    Verdict,
    verdict_bandwidth,
    verdict_peak_torque,
    verdict_tracking,
)
from .options import AnalysisOptions
from .result import ExperimentAnalysis, num
from .run_data import RunData

ORDER = ('peak torque', 'large-force bandwidth', 'small-force bandwidth', 'torque tracking')


@dataclass(frozen=True)
class VerdictRow:
    """A library :class:`Verdict` plus the bench it came from and extra figures."""

    verdict: Verdict
    bench: str = ''
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """Requirement name."""
        return self.verdict.name

    @property
    def status(self) -> str:
        """PASS / FAIL / NOT MEASURED."""
        return self.verdict.status

    @property
    def label(self) -> str:
        """Status with its reason, e.g. ``'NOT MEASURED (saturated)'``."""
        return self.verdict.label

    def to_dict(self) -> dict[str, Any]:
        """JSON form: the verdict's fields, the bench and the extras."""
        return {**self.verdict.to_dict(), 'bench': self.bench, **self.extra}


def bench_of(run: RunData) -> str:
    """``'<profile>'`` for a simulated bench, ``'hardware'`` otherwise."""
    meta = run.metadata
    plant = meta.get('plant')
    if isinstance(plant, dict) and plant.get('profile'):
        return str(plant['profile'])
    return str(meta.get('bench') or 'hardware')


def _amplitude_note(verdict: Verdict, result: Any, required_hz: float, level_nm: float
                    ) -> tuple[Verdict, dict]:
    lines = [ln for ln in result.lines if ln.measurable]
    if not lines:
        return verdict, {}
    ln = min(lines, key=lambda x: abs(np.log(x.frequency_hz / required_hz)))
    extra = {'tested_amplitude_nm': num(ln.input_amplitude), 'tested_at_hz': ln.frequency_hz,
             'required_amplitude_nm': level_nm,
             'amplitude_below_requirement': bool(ln.input_amplitude < 0.95 * level_nm)}
    if extra['amplitude_below_requirement']:
        note = (f'reference amplitude {ln.input_amplitude:.3g} N·m at {ln.frequency_hz:g} Hz, '
                f'below the {level_nm:g} N·m the requirement specifies: the verdict holds for '
                'the tested amplitude only')
        verdict = replace(verdict, detail='; '.join(x for x in (verdict.detail, note) if x))
    return verdict, extra


def bag_verdicts(run: RunData, analysis: ExperimentAnalysis,
                 options: AnalysisOptions) -> list[VerdictRow]:
    """The four verdicts of one bag (NOT MEASURED for what this experiment does not test)."""
    source = run.label
    bench = bench_of(run)
    # The output torque: the load cell on the fixed end; on the pendulum it carries nothing.
    use_cell = ('load_cell_torque_nm' in run.signals
                and run.plan.get('output_mode') != 'pendulum')
    torque = run.signals['load_cell_torque_nm' if use_cell else 'spring_torque_nm']
    sensor = 'load cell' if use_cell else 'spring'
    # what the run asked for: the reference's peaks (closed loop); an open-loop run
    # drives the motor, and asks for no output torque
    reference = run.signals.get('reference_nm')
    if reference is None or not np.any(np.isfinite(reference)):
        demanded = 0.0
    else:
        demanded = min(float(np.nanmax(reference)), float(-np.nanmin(reference)))
    peak = verdict_peak_torque(torque, source, demanded_nm=demanded)
    peak = replace(peak, detail=f'{sensor}: {peak.detail}' if peak.detail else sensor)
    rows = [VerdictRow(peak, bench)]
    for kind, name, req_hz, level in (('large', 'large_force', LARGE_FORCE_BANDWIDTH_HZ,
                                       LARGE_FORCE_TORQUE_NM),
                                      ('small', 'small_force', SMALL_FORCE_BANDWIDTH_HZ,
                                       SMALL_FORCE_TORQUE_NM)):
        given = analysis.verdict_inputs.get(name)
        if given is None:
            rows.append(VerdictRow(verdict_bandwidth(None, kind, source,
                                                     criteria=options.criteria), bench))
            continue
        result, output = given
        v = verdict_bandwidth(result, kind, source, criteria=options.criteria, output=output)
        sensor = 'load cell' if output == 2 else 'spring'
        v = replace(v, detail=f'{v.detail}; judged on the {sensor} torque' if v.detail
                    else f'judged on the {sensor} torque')
        v, extra = _amplitude_note(v, result, req_hz, level)
        rows.append(VerdictRow(v, bench, {'output': sensor, **extra}))
    rows.append(VerdictRow(verdict_tracking(analysis.verdict_inputs.get('tracking'), source,
                                            threshold_pct=options.tracking_threshold_pct),
                           bench))
    return rows


def combine_verdicts(per_bag: list[list[VerdictRow]]) -> list[VerdictRow]:
    """One table over several bags (module docstring)."""
    out: list[VerdictRow] = []
    for name in ORDER:
        rows = [r for bag in per_bag for r in bag if r.name == name]
        # A bag that ran the experiment counts, whatever its verdict (saturated...).
        measured = [r for r in rows if r.verdict.reason != NO_RECORD]
        if name == 'peak torque' and measured:
            measured = [r for r in measured if r.status != NOT_MEASURED] or measured
            best: dict[str, VerdictRow] = {}
            for r in measured:
                cur = best.get(r.bench)
                if cur is None or (r.verdict.measured_value or 0) > (
                        cur.verdict.measured_value or 0):
                    best[r.bench] = r
            out.extend(best.values())
        elif measured:
            out.extend(measured)
        elif rows:
            v = rows[0].verdict
            out.append(VerdictRow(replace(v, source='–', detail=f'none of the {len(per_bag)} '
                                                                 'bag(s) measured it'), ''))
    return out
