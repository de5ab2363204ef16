"""Stepped sines from a bag: open-loop sines (6.4) and the closed-loop bandwidth sweeps (6.5).

Input ``u``: closed loop, the torque reference; open loop, the torque ``U`` at
the pump shaft (eq. 6.8) = the motor torque the driver applied (joint-state
effort, after its limits) x the gear ratio -- or the recorded command, or the
plan's ``U`` when that is all the bag has.  Outputs: the spring torque
(primary) and the load-cell torque (second output, when recorded); the
library analyses every line on the same steady cycles of both.

Drive saturation, open and closed loop: a sample is at the drive limit when
the motor torque the driver applied (else the command) is at the driver's
torque limit, which the driver's own law computes from the calibration and
limits in the run metadata (:func:`drive_limit_nm`); without them, when the
applied torque differs from the command.  Every line reports the share of
its steady samples at the limit.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from sea_experiments.resim import driver_settings
from sea_hw_driver.core import DriverCore

from ..bandwidth import at_drive_limit, check_lines
from ..stepped_sine import (
    SineSegment,
    SteppedSineResult,
    SteppedSineSummary,
    analyze_line,
    summarize_lines,
)
from .errors import PlaybackError
from .options import AnalysisOptions
from .result import ExperimentAnalysis, fmt_value, measured, num
from .run_data import Progress, RunData

EXPERIMENTS = ('open_loop_sines', 'large_force_bandwidth', 'small_force_bandwidth')
PRESSURES = ['pressure_a_pa', 'pressure_b_pa']
_SUMMARY_KEYS = ('low_frequency_gain_db', 'bandwidth_low_ref_hz', 'bandwidth_unit_hz',
                 'bandwidth_criteria_hz', 'unity_crossover_hz', 'peak_gain_db',
                 'peak_frequency_hz', 'resonance_peak_db',
                 'phase_at_bandwidth_low_ref_deg', 'phase_at_bandwidth_unit_deg')


def needs(plan: dict) -> tuple[dict[str, str], list[str]]:
    """Required and optional signals of a stepped-sine analysis of ``plan``."""
    if plan.get('control') == 'open_loop':
        return {}, ['motor_torque_nm', 'motor_command_nm', 'load_cell_torque_nm', *PRESSURES]
    # Closed loop: the applied torque against the driver's limit tells saturation; the
    # command (one more topic to read, ~1 s per 10 min of bag) adds nothing then.
    return ({'reference_nm': 'the input of the closed-loop response'},
            ['load_cell_torque_nm', 'motor_torque_nm', *PRESSURES])


def drive_limit_nm(metadata: dict) -> float | None:
    """The driver's motor-torque limit (N·m at the motor shaft), None if the run's
    metadata lacks the driver's torque constant or current limit.

    The driver's own command law clips a huge command, so the limit follows
    the driver (current limit, set-point range x amplifier gain).
    """
    settings = driver_settings(metadata)
    if not {'torque_constant_nm_per_a', 'current_limit_a'} <= set(settings):
        return None
    return abs(DriverCore(settings).command(1e12).motor_torque_nm)


def drive_at_limit(run: RunData) -> np.ndarray | None:
    """Samples where the drive was at its torque limit (module docstring), None if unknown."""
    limit = drive_limit_nm(run.metadata)
    applied = run.signals.get('motor_torque_nm')
    command = run.signals.get('motor_command_nm')
    mask = at_drive_limit(applied, command, limit)
    if mask is None:
        run.note('drive saturation not checked: the bag lacks the applied motor torque '
                 "(/sea/joint_states) or the driver's limits (run metadata) and the command")
    elif limit is None:
        run.note("the driver's limits are not in the run metadata: a sample counts as at the "
                 'drive limit where the applied motor torque differs from the command')
    return mask


def gear_ratio(run: RunData) -> float:
    """Motor turns per pump turn: the plan's, else the controller's, else the plant's."""
    meta = run.metadata
    candidates = [run.plan.get('gear_ratio'), (meta.get('controller') or {}).get('gear_ratio'),
                  ((meta.get('plant') or {}).get('values') or {}).get('gearbox.ratio')]
    for value in candidates:
        if isinstance(value, (int, float)) and value > 0:
            return float(value)
    run.note('gear ratio not found in the plan or metadata: 8 assumed')
    return 8.0


def open_loop_input(run: RunData) -> tuple[np.ndarray, str, np.ndarray | None]:
    """``U`` at the pump shaft (N·m), its source, and the commanded ``U`` (None if unknown).

    Stored in ``run.signals['pump_torque_nm']`` (and ``'pump_torque_command_nm'``).
    """
    n_gear = gear_ratio(run)
    commanded = None
    if run.has('motor_command_nm'):
        commanded = run.get('motor_command_nm') * n_gear
        cmd_source = f'motor command ({run.sources["motor_command_nm"]}) x N = {n_gear:g}'
    else:
        commanded = run.plan_object().pump_torque_nm(run.t_s)
        cmd_source = "the plan's U (eq. 6.8)"
    if run.has('motor_torque_nm'):
        u = run.get('motor_torque_nm') * n_gear
        source = (f'motor torque applied by the driver ({run.sources["motor_torque_nm"]}) '
                  f'x gear ratio N = {n_gear:g}')
    else:
        u, source = commanded, cmd_source
        commanded = None
        run.note(f'open-loop input taken from {source}: the applied motor torque '
                 '(/sea/joint_states effort) is not recorded, driver limits are not seen')
    run.signals['pump_torque_nm'] = u
    run.sources['pump_torque_nm'] = source
    if commanded is not None:
        run.signals['pump_torque_command_nm'] = commanded
        run.sources['pump_torque_command_nm'] = cmd_source
    return u, source, commanded


def _line_segments(run: RunData) -> list[SineSegment]:
    segs = []
    for seg in run.measure_segments(kinds=('sine',)):
        f = seg.meta.get('frequency_hz')
        if not isinstance(f, (int, float)) or f <= 0:
            run.note(f'segment {seg.name}: no frequency_hz in its meta: skipped')
            continue
        segs.append(SineSegment(seg.start_s, seg.end_s, float(f)))
    if not segs:
        lo, hi = run.span_s
        raise PlaybackError(f'bag {run.name!r}: empty time window: no sine line of '
                            f'{run.experiment} has data in [{lo:.3f}, {hi:.3f}] s')
    return segs


def summary_figures(summary: SteppedSineSummary | None) -> dict | None:
    """The headline figures of one output's summary (MeasuredValue dicts)."""
    if summary is None:
        return None
    out: dict[str, Any] = {k: measured(getattr(summary, k)) for k in _SUMMARY_KEYS}
    out['n_lines'] = summary.n_lines
    out['resonance_method'] = summary.resonance_method
    out['lines_without_response_hz'] = list(summary.lines_without_response_hz)
    out['lines_not_measurable_hz'] = list(summary.lines_not_measurable_hz)
    return out


def analyze(run: RunData, options: AnalysisOptions,
            progress: Progress | None = None) -> ExperimentAnalysis:
    """Per-line gain, phase, SNR and transient; bandwidth, crossover, resonance; both torques."""
    open_loop = run.plan.get('control') == 'open_loop'
    if open_loop:
        u, u_source, _ = open_loop_input(run)
        u_name = 'pump_torque_nm'
    else:
        u, u_source = run.get('reference_nm'), run.sources['reference_nm']
        u_name = 'reference_nm'
    y = run.get('spring_torque_nm')
    y2 = run.signals.get('load_cell_torque_nm')
    segs = _line_segments(run)
    t = run.t_s
    at_limit = drive_at_limit(run)
    lines = []
    last = time.monotonic()
    for i, seg in enumerate(segs):
        sl = run.index(seg.start_s - 1.0 / run.fs_hz, seg.end_s + 1.0 / run.fs_hz)
        lines.append(analyze_line(t[sl], u[sl], y[sl], seg, None if y2 is None else y2[sl],
                                  min_snr_db=options.min_snr_db,
                                  at_limit=None if at_limit is None else at_limit[sl]))
        if progress and time.monotonic() - last > 2.0:
            progress(f'{run.name}: line {i + 1}/{len(segs)} ({seg.frequency_hz:g} Hz)')
            last = time.monotonic()
    crit = options.criteria
    result = SteppedSineResult(
        lines=lines, summary=summarize_lines(lines, 1, options.min_snr_db, crit),
        summary_output2=(summarize_lines(lines, 2, options.min_snr_db, crit)
                         if y2 is not None else None),
        min_snr_db=float(options.min_snr_db))
    saturated = [ln for ln in lines if ln.saturated_pct is not None
                 and ln.saturated_pct > crit.max_saturated_pct]
    if saturated:
        run.note('the drive was at its torque limit in more than '
                 f'{crit.max_saturated_pct:g} % of the steady samples of the lines at '
                 + ', '.join(f'{ln.frequency_hz:g} ({ln.saturated_pct:.0f} %)' for ln in saturated)
                 + ' Hz: their gains are those of the clipped drive'
                 + (', referred to the applied torque' if open_loop else
                    ', not of the linear loop'))

    analysis = ExperimentAnalysis(kind='stepped_sine', input_signal=u_name)
    gain_unit = 'N·m/N·m'
    analysis.responses['spring'] = result.to_frequency_response(
        1, confidence=options.confidence, gain_unit=gain_unit, include_unmeasurable=True)
    if y2 is not None:
        analysis.responses['load_cell'] = result.to_frequency_response(
            2, confidence=options.confidence, gain_unit=gain_unit, include_unmeasurable=True)
    judged = 2 if y2 is not None else 1
    f_judged, g_judged, sat_judged = result.line_response(judged)
    check_list = check_lines(f_judged, g_judged, crit, sat_judged)
    checks = {c.frequency_hz: c for c in check_list}
    if not open_loop:
        analysis.sections[
            f'Bandwidth criteria per line ({"load-cell" if judged == 2 else "spring"} torque): '
            f'|G| within -{crit.max_droop_db:g}…+{crit.max_peak_db:g} dB, '
            f'|1 - G| <= {crit.max_tracking_error:g}, at most {crit.max_saturated_pct:g} % of '
            'the steady samples at the drive limit'] = check_list
    analysis.results['stepped_sine'] = result
    analysis.sections['Stepped sines: per-line gain, phase and transient '
                      '(output y = spring torque, y2 = load-cell torque)'] = result

    line_rows = []
    for ln in result.lines:
        snr = ln.snr_output_db
        chk = checks.get(ln.frequency_hz) if ln.measurable else None
        coh = None if snr is None or not np.isfinite(snr) else 10 ** (snr / 10) / (
            1 + 10 ** (snr / 10))
        line_rows.append({
            'frequency_hz': ln.frequency_hz, 'measurable': ln.measurable, 'reason': ln.reason,
            'input_amplitude_nm': num(ln.input_amplitude),
            'spring_amplitude_nm': num(ln.output_amplitude),
            'gain_db': num(ln.gain_db), 'phase_deg': num(ln.phase_deg),
            'snr_db': num(snr), 'coherence': num(coh),
            'load_cell_amplitude_nm': num(ln.output2_amplitude),
            'load_cell_gain_db': num(ln.gain2_db), 'load_cell_phase_deg': num(ln.phase2_deg),
            'load_cell_snr_db': num(ln.snr_output2_db),
            'disagreement_db': num(ln.disagreement_db),
            'disagreement_phase_deg': num(ln.disagreement_phase_deg),
            'build_up_time_s': num(ln.build_up_time_s), 'overshoot_pct': num(ln.overshoot_pct),
            'settled': bool(ln.settled), 'responded': bool(ln.responded),
            'n_cycles_steady': ln.n_cycles_steady, 'n_cycles_total': ln.n_cycles_total,
            'thd_pct': num(ln.thd_output_pct),
            'saturated_pct': num(ln.saturated_pct),
            'saturated': bool(chk.saturated) if chk else None,
            'tracking_error': num(chk.tracking_error) if chk and not open_loop else None,
            'criteria_failed': list(chk.failed) if chk and not open_loop else None})
    meas = [ln for ln in result.lines if ln.measurable]
    dis = [abs(ln.disagreement_db) for ln in meas if ln.disagreement_db is not None
           and np.isfinite(ln.disagreement_db)]
    dis_ph = [abs(ln.disagreement_phase_deg) for ln in meas
              if ln.disagreement_phase_deg is not None]
    overshoot = [ln.overshoot_pct for ln in meas if np.isfinite(ln.overshoot_pct)]
    build_up = [ln.build_up_time_s for ln in meas if np.isfinite(ln.build_up_time_s)]
    fig = {
        'input_signal': u_name, 'input_source': u_source, 'gain_unit': gain_unit,
        'control': run.plan.get('control'), 'n_lines': len(result.lines),
        'f_min_hz': num(min(s.frequency_hz for s in segs)),
        'f_max_hz': num(max(s.frequency_hz for s in segs)),
        'spring': summary_figures(result.summary),
        'load_cell': summary_figures(result.summary_output2),
        'disagreement_max_abs_db': num(max(dis)) if dis else None,
        'disagreement_max_abs_phase_deg': num(max(dis_ph)) if dis_ph else None,
        'overshoot_max_pct': num(max(overshoot)) if overshoot else None,
        'build_up_time_max_s': num(max(build_up)) if build_up else None,
        'lines_not_settled_hz': [ln.frequency_hz for ln in meas if not ln.settled],
        'lines_saturated_hz': [f for f, c in checks.items() if c.saturated],
        'drive_limit_nm': num(drive_limit_nm(run.metadata)),
        'saturated_max_pct': num(max((ln.saturated_pct for ln in meas
                                      if ln.saturated_pct is not None), default=None)),
        'criteria': crit.to_dict(), 'criteria_output': 'load_cell' if judged == 2 else 'spring',
        'lines': line_rows,
    }
    analysis.figures = fig
    _headline(analysis, result, open_loop)

    kind = {'large_force_bandwidth': 'large_force', 'small_force_bandwidth': 'small_force'}
    if run.experiment in kind:
        analysis.verdict_inputs[kind[run.experiment]] = (result, 2 if y2 is not None else 1)
    analysis.verdict_inputs['torque_nm'] = y2 if y2 is not None else y

    picks = sorted({0, len(segs) // 2, len(segs) - 1})
    for i in picks:
        seg = segs[i]
        show = min(seg.end_s - seg.start_s, max(8.0 / seg.frequency_hz, 0.5))
        analysis.trace_windows_s.append((max(run.span_s[0], seg.start_s - 0.1),
                                         seg.start_s + show))
    return analysis


def _headline(analysis: ExperimentAnalysis, result: SteppedSineResult, open_loop: bool) -> None:
    what = 'U (pump shaft) -> ' if open_loop else 'reference -> '
    crit = analysis.figures['criteria']
    for name, s in (('spring', result.summary), ('load cell', result.summary_output2)):
        if s is None:
            continue
        analysis.row(f'{name}: low-frequency gain', s.low_frequency_gain_db,
                     f'gain {what}{name} torque at the lowest responding line')
        if not open_loop:
            analysis.row(f'{name}: bandwidth by the criteria', s.bandwidth_criteria_hz,
                         f"frequency up to which every line tracks: |G| within "
                         f"-{crit['max_droop_db']:g}…+{crit['max_peak_db']:g} dB and |1 - G| "
                         f"<= {crit['max_tracking_error']:g}; what the requirement is judged by")
        analysis.row(f'{name}: -3 dB bandwidth re unit gain', s.bandwidth_unit_hz,
                     'first frequency where the gain falls below -3 dB re 1 N·m/N·m' if open_loop
                     else 'classic closed-loop figure: first frequency where the gain falls '
                          'below -3 dB re 0 dB (blind to a resonance peak below it)')
        analysis.row(f'{name}: -3 dB bandwidth re low-frequency gain', s.bandwidth_low_ref_hz,
                     'classic bandwidth: 3 dB below the lowest line\'s gain')
        analysis.row(f'{name}: unity-gain crossover', s.unity_crossover_hz,
                     'first downward crossing of 0 dB')
        analysis.row(f'{name}: resonance peak', s.resonance_peak_db,
                     'peak gain above the low-frequency gain' + (
                         ' (parabola through the lines)' if s.resonance_method == 'parabola'
                         else ' (highest line: a lower bound, the lines do not resolve the '
                              'peak)' if s.resonance_method else ''))
        analysis.row(f'{name}: resonance frequency', s.peak_frequency_hz, {
            'parabola': 'vertex of the parabola through the three lines around the peak',
            'phase': 'where the phase passes -90° (the lines do not resolve the peak)',
            'between': 'the lines do not resolve the peak: it lies between these lines',
        }.get(s.resonance_method, 'frequency of the peak'))
        analysis.row(f'{name}: phase at the bandwidth (unit ref)', s.phase_at_bandwidth_unit_deg,
                     'phase lag of the output at the -3 dB frequency')
    fig = analysis.figures
    sat = fig['lines_saturated_hz']
    if fig['saturated_max_pct'] is None:
        sat_text = 'not checked (no drive torque in the bag)'
    else:
        sat_text = ((', '.join(f'{f:g}' for f in sat) + ' Hz' if sat else 'none')
                    + f" (largest share {fig['saturated_max_pct']:.0f} % of a line's samples)")
    analysis.row('lines at the drive limit', sat_text,
                 f"lines with more than {crit['max_saturated_pct']:g} % of their steady samples "
                 'at the driver\'s current / set-point limit: gains of the clipped drive')
    analysis.row('spring vs load cell: largest disagreement',
                 fmt_value(fig['disagreement_max_abs_db'], 'dB'),
                 'largest |gain difference| of the two torque measurements over the lines')
    analysis.row('largest start-up overshoot', fmt_value(fig['overshoot_max_pct'], '%'),
                 'largest per-cycle peak before settling over the steady peak, over the lines')
    analysis.row('longest build-up', fmt_value(fig['build_up_time_max_s'], 's'),
                 'time until the per-cycle gain settles, excluded from the gain fit')
