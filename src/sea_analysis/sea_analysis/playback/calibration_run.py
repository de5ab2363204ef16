"""Spring calibration from a bag (thesis 6.3): step metrics and the fitted stiffness.

Per step (segments ``step_NN``, meta ``level_nm``): settled value, steady-state
error, overshoot, rise and settling time of the load-cell torque (the fed-back
torque) and of the spring torque.  Stiffness: one (deflection, torque) pair
per step -- the means over the second half of the step after its ramp, with
the deflection from the joint states (actuator - output angle, independent of
the driver's stiffness calibration) and the torque from the load cell -- plus
the rest reading of the settle segment when there is one; fitted through the
origin and with an intercept, with the linearity test of
:func:`~sea_analysis.fit_spring`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..spring_fit import fit_spring, step_response_metrics
from .errors import PlaybackError
from .options import AnalysisOptions
from .result import ExperimentAnalysis, fmt_value, num
from .run_data import Progress, RunData

EXPERIMENTS = ('spring_calibration',)


def needs(plan: dict) -> tuple[dict[str, str], list[str]]:
    """Required and optional signals of a spring-calibration analysis."""
    return ({'load_cell_torque_nm': 'the calibrated torque',
             'actuator_angle_rad': 'the spring deflection (actuator - output angle)',
             'output_angle_rad': 'the spring deflection (actuator - output angle)'},
            ['reference_nm', 'pressure_a_pa', 'pressure_b_pa'])


def _pairs(run: RunData, steps: list) -> tuple[list[dict], np.ndarray, np.ndarray]:
    d, tq = run.get('spring_deflection_rad'), run.get('load_cell_torque_nm')
    rows, ds, ts = [], [], []
    settle = [s for s in run.segments() if s.role == 'settle']
    windows = []
    if settle and settle[0].end_s - settle[0].start_s >= 0.2:
        s = settle[0]
        windows.append(('rest', 0.0, 0.5 * (s.start_s + s.end_s), s.end_s))
    for seg in steps:
        settled_from = float(seg.meta.get('settled_from_s', seg.start_s))
        windows.append((seg.name, float(seg.meta['level_nm']),
                        0.5 * (max(settled_from, seg.start_s) + seg.end_s), seg.end_s))
    for name, level, w0, w1 in windows:
        sl = run.index(w0, w1)
        if sl.stop - sl.start < 3:
            continue
        dm, tm = float(np.mean(d[sl])), float(np.mean(tq[sl]))
        rows.append({'segment': name, 'level_nm': level, 'window_s': [w0, w1],
                     'deflection_rad': dm, 'deflection_deg': float(np.degrees(dm)),
                     'load_cell_torque_nm': tm,
                     'torque_std_nm': float(np.std(tq[sl])),
                     'deflection_std_rad': float(np.std(d[sl]))})
        ds.append(dm)
        ts.append(tm)
    return rows, np.array(ds), np.array(ts)


def analyze(run: RunData, options: AnalysisOptions,
            progress: Progress | None = None) -> ExperimentAnalysis:
    """Step metrics of both torques and the stiffness fit."""
    steps = [s for s in run.measure_segments(kinds=('step',)) if 'level_nm' in s.meta]
    if not steps:
        lo, hi = run.span_s
        raise PlaybackError(f'bag {run.name!r}: empty time window: no calibration step has '
                            f'data in [{lo:.3f}, {hi:.3f}] s')
    sl = run.index(steps[0].start_s, steps[-1].end_s)
    t = run.t_s[sl]
    step_times = [s.start_s for s in steps]
    levels = [float(s.meta['level_nm']) for s in steps]
    analysis = ExperimentAnalysis(kind='spring_calibration', input_signal='reference_nm')
    step_results: dict[str, Any] = {}
    for key, sig in (('load_cell', 'load_cell_torque_nm'), ('spring', 'spring_torque_nm')):
        try:
            step_results[key] = step_response_metrics(t, run.get(sig)[sl], step_times, levels,
                                                      initial_output=float(
                                                          run.get(sig)[sl][0]))
        except ValueError as exc:
            raise PlaybackError(f'bag {run.name!r}: step metrics of the {key} torque: '
                                f'{exc}') from None
        name = 'load-cell' if key == 'load_cell' else 'spring'
        analysis.results[f'steps_{key}'] = step_results[key]
        analysis.sections[f'Steps: {name} torque (settled value = mean of the last 20 % of '
                          'the step; settling band 2 % of the step)'] = step_results[key]
    rows, d, tq = _pairs(run, steps)
    if len(rows) < 2 or np.ptp(d) == 0:
        raise PlaybackError(f'bag {run.name!r}: fewer than 2 distinct (deflection, torque) '
                            'readings: no stiffness fit')
    fit = fit_spring(d, tq, confidence=options.confidence)
    analysis.results['stiffness_fit'] = fit
    analysis.sections['Stiffness fit: load-cell torque vs spring deflection'] = fit
    k_driver = (run.metadata.get('driver') or {}).get('spring_stiffness_nm_per_rad')
    k_driver = float(k_driver) if isinstance(k_driver, (int, float)) else None
    lc = step_results['load_cell']
    sse = [abs(s.steady_state_error) for s in lc]
    over = [s.overshoot_pct for s in lc]
    settle = [s.settling_time_s for s in lc if s.settling_time_s is not None]
    fig = {
        'k_origin_nm_per_rad': num(fit.k_origin_nm_per_rad),
        'k_origin_std_nm_per_rad': num(fit.k_origin_std_nm_per_rad),
        'k_intercept_nm_per_rad': num(fit.k_intercept_nm_per_rad),
        'k_intercept_std_nm_per_rad': num(fit.k_intercept_std_nm_per_rad),
        'intercept_nm': num(fit.intercept_nm), 'r2_origin': num(fit.r2_origin),
        'r2_intercept': num(fit.r2_intercept), 'residual_rms_nm': num(fit.residual_rms_nm),
        'linearity': fit.verdict,
        'curvature_nm_per_rad2': num(fit.linearity.curvature_nm_per_rad2),
        'linearity_p_value': num(fit.linearity.p_value),
        'k_driver_nm_per_rad': num(k_driver),
        'k_fit_vs_driver_pct': (num(100.0 * (fit.k_intercept_nm_per_rad / k_driver - 1.0))
                                if k_driver else None),
        'pairs': rows,
        'steps': [{'segment': seg.name, 'level_nm': s.level,
                   'settled_load_cell_nm': num(s.settled_value),
                   'steady_state_error_nm': num(s.steady_state_error),
                   'overshoot_pct': num(s.overshoot_pct), 'rise_time_s': num(s.rise_time_s),
                   'settling_time_s': num(s.settling_time_s), 'settled': bool(s.settled),
                   'settled_spring_nm': num(sp.settled_value),
                   'overshoot_spring_pct': num(sp.overshoot_pct)}
                  for seg, s, sp in zip(steps, lc, step_results['spring'])],
        'steady_state_error_max_abs_nm': num(max(sse)),
        'overshoot_max_pct': num(max(over)),
        'settling_time_max_s': num(max(settle)) if settle else None,
        'steps_not_settled': [seg.name for seg, s in zip(steps, lc) if not s.settled],
    }
    analysis.figures = fig
    analysis.row('stiffness (with intercept)',
                 f'{fit.k_intercept_nm_per_rad:.1f} ± {fit.k_intercept_std_nm_per_rad:.1f} '
                 'N·m/rad', 'slope of load-cell torque over spring deflection, ± 1 standard '
                 'error')
    analysis.row('stiffness (through origin)', fmt_value(fit.k_origin_nm_per_rad, 'N·m/rad'),
                 'the same without an offset')
    analysis.row('R² (with intercept)', fmt_value(fit.r2_intercept, '', '.5f'),
                 'share of the torque variance the straight line explains')
    analysis.row('linearity', f'{fit.verdict} (p = {fmt_value(fit.linearity.p_value)})',
                 'curvature test of T = a + k d + c d|d| at '
                 f'{options.confidence:.0%}: softening / stiffening / linear')
    if k_driver:
        analysis.row("driver's stiffness calibration", fmt_value(k_driver, 'N·m/rad'),
                     f"fitted k differs by {fig['k_fit_vs_driver_pct']:+.2f} %: the spring "
                     "torque topic scales with the driver's value")
    analysis.row('largest |steady-state error|', fmt_value(fig['steady_state_error_max_abs_nm'],
                                                           'N·m'),
                 'step level minus settled load-cell torque, worst step')
    analysis.row('largest overshoot', fmt_value(fig['overshoot_max_pct'], '%'),
                 'peak beyond the settled value, % of the step, worst step')
    analysis.row('longest settling time', fmt_value(fig['settling_time_max_s'], 's'),
                 'time from the step until it stays within 2 % of the step size')
    analysis.verdict_inputs['torque_nm'] = run.get('load_cell_torque_nm')
    analysis.trace_windows_s = [(steps[0].start_s, steps[-1].end_s)]
    analysis.extra['span_s'] = (steps[0].start_s, steps[-1].end_s)
    analysis.extra['pairs'] = (d, tq)
    return analysis
