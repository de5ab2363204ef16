"""Torque tracking from a bag (thesis 6.6, 6.7): per repetition and overall, swing angle range.

The measured torque is the fed-back one (the controller's ``feedback``:
spring or load cell); the other sensor is reported as well on the fixed end.
Windows are the ``measure`` segments (``stance_NN`` / ``swing_NN``), so the
ramps and rests between repetitions do not count.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..tracking import TrackingReport, tracking_metrics
from .errors import PlaybackError
from .options import AnalysisOptions
from .result import ExperimentAnalysis, fmt_value, num
from .run_data import Progress, RunData

EXPERIMENTS = ('stance_torque_tracking', 'swing_torque_tracking')


def needs(plan: dict) -> tuple[dict[str, str], list[str]]:
    """Required and optional signals of a tracking analysis."""
    required = {'reference_nm': 'the torque profile to track'}
    optional = ['load_cell_torque_nm', 'pressure_a_pa', 'pressure_b_pa']
    if plan.get('output_mode') == 'pendulum':
        required['output_angle_rad'] = "the pendulum's angle range"
    else:
        optional.append('output_angle_rad')
    return required, optional


def _metrics_dict(report: TrackingReport) -> dict[str, Any]:
    def one(m: Any) -> dict[str, Any]:
        return {'start_s': num(m.start_s), 'end_s': num(m.end_s), 'rmse_nm': num(m.rmse),
                'fit_pct': num(m.fit_pct), 'vaf_pct': num(m.vaf_pct),
                'correlation': num(m.correlation), 'lag_s': num(m.lag_s),
                'peak_error_nm': num(m.peak_error), 'peak_error_time_s': num(m.peak_error_time_s),
                'mean_error_nm': num(m.mean_error), 'reference_rms_nm': num(m.reference_rms)}
    return {'overall': one(report.overall), 'repetitions': [one(m) for m in report.repetitions]}


def analyze(run: RunData, options: AnalysisOptions,
            progress: Progress | None = None) -> ExperimentAnalysis:
    """Tracking metrics of the fed-back torque (and the other sensor) and the angle range."""
    segs = run.measure_segments(kinds=('profile',), min_duration_s=0.01)
    if not segs:
        lo, hi = run.span_s
        raise PlaybackError(f'bag {run.name!r}: empty time window: no {run.experiment} '
                            f'repetition has data in [{lo:.3f}, {hi:.3f}] s')
    windows = [(s.start_s, s.end_s) for s in segs]
    feedback = str((run.plan.get('controller') or {}).get('feedback') or 'spring')
    primary = 'load_cell_torque_nm' if feedback == 'load_cell' else 'spring_torque_nm'
    pendulum = run.plan.get('output_mode') == 'pendulum'
    others = [s for s in ('spring_torque_nm', 'load_cell_torque_nm')
              if s != primary and run.has(s) and not pendulum]
    ref = run.get('reference_nm')
    analysis = ExperimentAnalysis(kind='tracking', input_signal='reference_nm')
    reports: dict[str, TrackingReport] = {}
    for sig in [primary, *others]:
        key = 'load_cell' if sig == 'load_cell_torque_nm' else 'spring'
        try:
            reports[key] = tracking_metrics(run.t_s, ref, run.get(sig), windows, unit='N·m')
        except ValueError as exc:
            raise PlaybackError(f'bag {run.name!r}: tracking metrics of the {key} torque: '
                                f'{exc}') from None
        fed = ' (fed back)' if sig == primary else ''
        analysis.results[f'tracking_{key}'] = reports[key]
        analysis.sections[f'Tracking: {key.replace("_", "-")} torque{fed} vs reference'] = \
            reports[key]
    pkey = 'load_cell' if primary == 'load_cell_torque_nm' else 'spring'
    main = reports[pkey]
    fig: dict[str, Any] = {'measured_signal': primary, 'feedback': feedback,
                           'repetitions': len(segs),
                           **{k: _metrics_dict(r) for k, r in reports.items()}}
    if pendulum and run.has('output_angle_rad'):
        theta = run.get('output_angle_rad')
        per = []
        for s in segs:
            sl = run.index(s.start_s, s.end_s)
            a = theta[sl]
            per.append({'segment': s.name, 'min_rad': num(a.min()), 'max_rad': num(a.max()),
                        'range_rad': num(np.ptp(a)), 'range_deg': num(np.degrees(np.ptp(a)))})
        sl = run.index(segs[0].start_s, segs[-1].end_s)
        a = theta[sl]
        fig['angle_range'] = {'min_rad': num(a.min()), 'max_rad': num(a.max()),
                              'range_rad': num(np.ptp(a)),
                              'range_deg': num(np.degrees(np.ptp(a))), 'repetitions': per}
    analysis.figures = fig
    o = main.overall
    analysis.row('NRMSE fit (overall)', fmt_value(o.fit_pct, '%'),
                 'MATLAB compare fit of the fed-back torque to the reference: 100 % = perfect, '
                 '0 % = no better than the mean')
    worst = min((m.fit_pct for m in main.repetitions if np.isfinite(m.fit_pct)), default=None)
    analysis.row('NRMSE fit (worst repetition)', fmt_value(worst, '%'),
                 'the same for the worst single repetition')
    analysis.row('RMSE', fmt_value(o.rmse, 'N·m'), 'root-mean-square tracking error')
    analysis.row('VAF', fmt_value(o.vaf_pct, '%'), 'variance of the reference accounted for')
    analysis.row('correlation', fmt_value(o.correlation, '', '.4f'),
                 'Pearson correlation of reference and torque')
    analysis.row('lag', fmt_value(None if o.lag_s is None else 1e3 * o.lag_s, 'ms'),
                 'delay of the torque behind the reference (cross-correlation peak)')
    analysis.row('peak error', fmt_value(o.peak_error, 'N·m'), 'largest |reference - torque|')
    if 'angle_range' in fig:
        ar = fig['angle_range']
        analysis.row('output angle range',
                     f"{ar['min_rad']:.3f} … {ar['max_rad']:.3f} rad "
                     f"({ar['range_deg']:.1f}°)", 'pendulum swing over the repetitions')
    analysis.verdict_inputs['tracking'] = main
    analysis.verdict_inputs['torque_nm'] = run.get(primary)
    analysis.trace_windows_s = [(max(run.span_s[0], s.start_s - 0.2),
                                 min(run.span_s[1], s.end_s + 0.2)) for s in segs[:2]]
    analysis.extra['span_s'] = (segs[0].start_s, segs[-1].end_s)
    return analysis
