"""PNG figures of a bag analysis and of a multi-bag comparison (matplotlib, Agg).

Uses the library's :func:`~sea_analysis.plots.bode_plot`,
:func:`~sea_analysis.plots.time_traces_plot` and
:func:`~sea_analysis.plots.spectra_plot`; the figures the library
has no form for (open-loop input on its own axis, pendulum angle, the spring
fit of a calibration run, overlaid traces of several bags) are drawn here the
same way (a bare :class:`~matplotlib.figure.Figure`, no pyplot state).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..plots import bode_plot, spectra_plot, time_traces_plot
from ..requirements import LARGE_FORCE_BANDWIDTH_HZ, SMALL_FORCE_BANDWIDTH_HZ
from .result import ExperimentAnalysis
from .run_data import RunData

Plots = dict[str, tuple[str, str]]
"""Figure key -> (file name, caption)."""

_MAX_POINTS = 6000
REQUIREMENT_MARKERS = ((LARGE_FORCE_BANDWIDTH_HZ, f'{LARGE_FORCE_BANDWIDTH_HZ:g} Hz large force'),
                       (SMALL_FORCE_BANDWIDTH_HZ, f'{SMALL_FORCE_BANDWIDTH_HZ:g} Hz small force'))
"""Required bandwidths marked on closed-loop Bode plots."""


def _save(fig: Figure, path: Path) -> None:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)


def _decimate(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    step = max(1, t.size // _MAX_POINTS)
    return t[::step], y[::step]


def _pressures(run: RunData) -> dict[str, np.ndarray] | None:
    out = {f'line {x.upper()}': run.signals[f'pressure_{x}_pa'] for x in ('a', 'b')
           if f'pressure_{x}_pa' in run.signals}
    return out or None


def traces_plot(t: np.ndarray, path: Path, rows: Sequence[tuple[str, list[tuple[str, Any]]]],
                windows: Sequence[tuple[float, float]], title: str) -> None:
    """Time traces, one row per quantity (label, [(trace label, array)]), one column per window."""
    rows = [r for r in rows if r[1]]
    fig = Figure(figsize=(max(6.0, 4.0 * len(windows)), 2.4 * len(rows) + 0.6),
                 layout='constrained')
    axes = fig.subplots(len(rows), len(windows), sharex='col', squeeze=False)
    for j, (w0, w1) in enumerate(windows):
        sel = (t >= w0) & (t <= w1)
        for i, (ylabel, traces) in enumerate(rows):
            ax = axes[i, j]
            for k, (label, y) in enumerate(traces):
                ts, ys = _decimate(t[sel], np.asarray(y)[sel])
                if label.startswith('reference'):
                    style = dict(color='k', ls='--')
                elif label.startswith('limit') or not label:
                    style = dict(color='C3', ls=':')
                else:
                    style = dict(color=f'C{k}')
                ax.plot(ts, ys, lw=1.0, label=label or None, **style)
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.legend(loc='best', fontsize=8)
        axes[-1, j].set_xlabel('Plan time [s]')
    fig.suptitle(title)
    _save(fig, path)


def spring_fit_plot(deflection_rad: np.ndarray, torque_nm: np.ndarray, fit: Any,
                    k_driver: float | None, path: Path, title: str) -> None:
    """Load-cell torque vs spring deflection with the fits, and the residuals."""
    fig = Figure(figsize=(7.0, 6.0), layout='constrained')
    ax, ax_r = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1.3])
    d_deg = np.degrees(deflection_rad)
    ax.plot(d_deg, torque_nm, 'o', color='C0', label='settled readings')
    line = np.linspace(min(0.0, d_deg.min()), d_deg.max(), 50)
    rad = np.radians(line)
    ax.plot(line, fit.intercept_nm + fit.k_intercept_nm_per_rad * rad, '-', color='C1',
            label=f'LS with intercept: k = {fit.k_intercept_nm_per_rad:.1f} N·m/rad')
    ax.plot(line, fit.k_origin_nm_per_rad * rad, ':', color='C2',
            label=f'LS through origin: k = {fit.k_origin_nm_per_rad:.1f} N·m/rad')
    if k_driver:
        ax.plot(line, k_driver * rad, '--', color='0.5', lw=0.8,
                label=f"driver's calibration: k = {k_driver:.1f} N·m/rad")
    ax.set_ylabel('Load-cell torque [N·m]')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8, title=f'linearity: {fit.verdict}')
    ax_r.axhline(0.0, color='0.6', lw=0.6)
    ax_r.plot(d_deg, fit.residuals_nm, 'o-', color='C1', ms=4, lw=0.8)
    ax_r.set_ylabel('Residual [N·m]')
    ax_r.set_xlabel('Spring deflection [deg]')
    ax_r.grid(True, alpha=0.3)
    fig.suptitle(title)
    _save(fig, path)


def _span(analysis: ExperimentAnalysis, run: RunData) -> slice:
    span = analysis.extra.get('span_s')
    if span is None:
        segs = run.measure_segments()
        span = (segs[0].start_s, segs[-1].end_s) if segs else run.span_s
    return run.index(*span)


def plot_run(run: RunData, analysis: ExperimentAnalysis, out_dir: Path) -> Plots:
    """Write the figures of one bag into ``out_dir``; returns key -> (file, caption)."""
    plots: Plots = {}
    title = run.experiment if run.label == run.name else f'{run.label}: {run.experiment}'
    t = run.t_s
    kind = analysis.kind
    r = analysis.responses
    if kind in ('stepped_sine', 'broadband'):
        items = {}
        for key, lab in (('spring', 'spring'), ('load_cell', 'load cell'),
                         ('spring_welch', 'spring, Welch H1'),
                         ('spring_bt', 'spring, Blackman–Tukey'),
                         ('load_cell_welch', 'load cell, Welch H1')):
            if key in r:
                items[lab] = r[key]
        what = 'U at the pump shaft' if analysis.input_signal == 'pump_torque_nm' \
            else 'reference'
        closed = analysis.input_signal == 'reference_nm'
        crit = analysis.figures.get('criteria') if closed and kind == 'stepped_sine' else None
        extra: dict[str, Any] = dict(markers_hz=REQUIREMENT_MARKERS) if closed else {}
        if crit:
            extra.update(gain_band_db=(-crit['max_droop_db'], crit['max_peak_db']),
                         tracking_error_limit=crit['max_tracking_error'])
        saturated = analysis.figures.get('lines_saturated_hz') or []
        bode_plot(items, out_dir / 'bode.png', title=f'{title}: {what} -> torque',
                  saturated_hz=saturated, **extra)
        caption = (f'Bode plot, {what} -> measured torque: magnitude (dB), unwrapped phase '
                   '(deg, negative = the torque lags)')
        if crit:
            caption += (f", tracking error |1 - G| with its limit {crit['max_tracking_error']:g}"
                        f" and the criteria band -{crit['max_droop_db']:g}…"
                        f"+{crit['max_peak_db']:g} dB shaded")
        if closed:
            caption += ('; vertical markers at the required 4 Hz (large force) and 12 Hz '
                        '(small force)')
        caption += (f'; coherence on its own axis; error bars / bands are the '
                    f'{r[next(iter(r))].confidence:.0%} confidence bounds (their width is '
                    'noted in the plot); crosses mark low-coherence points or lines without '
                    'response (kept, not hidden); lines are joined only between adjacent '
                    'reliable lines')
        if saturated:
            caption += ('; red bands mark the lines where the drive sat at its limit (gains of '
                        'the clipped drive)')
        plots['bode'] = ('bode.png', caption + '.')
    if kind == 'zero_impedance':
        bode_plot({'Z_angle, Welch H1': r['z_angle_welch'],
                   'Z_angle, Blackman–Tukey': r['z_angle_bt']},
                  out_dir / 'impedance_angle.png', gain_label='|Z_angle| [dB re 1 N·m/rad]',
                  title=f'{title}: interaction torque / output angle')
        plots['impedance_angle'] = ('impedance_angle.png', (
            'Output impedance over angle (dynamic stiffness the patient feels), N·m/rad: Welch '
            'H1 and Blackman–Tukey; low magnitude = transparent; bands = confidence bounds, '
            'open circles = low coherence.'))
        bode_plot({'Z_velocity, Welch H1': r['z_velocity_welch']},
                  out_dir / 'impedance_velocity.png',
                  gain_label='|Z_velocity| [dB re 1 N·m·s/rad]',
                  title=f'{title}: interaction torque / output velocity')
        plots['impedance_velocity'] = ('impedance_velocity.png', (
            'Output impedance over velocity (mechanical impedance), N·m·s/rad: a flat '
            'magnitude with ~0° phase is damping, a rising one with +90° inertia.'))

    windows = analysis.trace_windows_s or [run.span_s]
    pressures = _pressures(run)
    torques = [('spring', run.signals['spring_torque_nm'])]
    if 'load_cell_torque_nm' in run.signals and run.plan.get('output_mode') != 'pendulum':
        torques.append(('load cell', run.signals['load_cell_torque_nm']))
    limit = analysis.figures.get('drive_limit_nm') if kind == 'stepped_sine' else None
    drive = [(name, run.signals[key]) for name, key in (('command', 'motor_command_nm'),
                                                       ('applied', 'motor_torque_nm'))
             if key in run.signals] if kind == 'stepped_sine' else []
    if drive and limit:
        ones = np.ones_like(t)
        drive += [(f'limit ±{limit:.3g} N·m', limit * ones), ('', -limit * ones)]
    if analysis.input_signal == 'pump_torque_nm' or run.plan.get('output_mode') == 'pendulum' \
            or drive:
        rows = []
        if analysis.input_signal == 'pump_torque_nm':
            rows.append(('U at pump [N·m]', [('U applied', run.signals['pump_torque_nm'])]))
        ref = [('reference', run.signals['reference_nm'])] if 'reference_nm' in run.signals \
            and analysis.input_signal != 'pump_torque_nm' else []
        ext = [('external (patient)', run.signals['external_torque_nm'])] \
            if 'external_torque_nm' in run.signals else []
        rows.append(('Torque [N·m]', ref + torques + ext))
        if pressures:
            rows.append(('Pressure [bar]', [(k, v / 1e5) for k, v in pressures.items()]))
        if 'output_angle_rad' in run.signals and run.plan.get('output_mode') == 'pendulum':
            rows.append(('Output angle [rad]', [('pendulum', run.signals['output_angle_rad'])]))
        if drive:
            rows.append(('Motor torque [N·m]', drive))
        traces_plot(t, out_dir / 'time_traces.png', rows, windows, title)
    else:
        time_traces_plot(t, out_dir / 'time_traces.png',
                         reference_nm=run.signals.get('reference_nm'),
                         spring_torque_nm=run.signals['spring_torque_nm'],
                         load_cell_torque_nm=run.signals.get('load_cell_torque_nm'),
                         pressure_pa=pressures, windows=windows, title=title)
    plots['time_traces'] = ('time_traces.png', (
        'Time traces (plan time): the input (reference, or U at the pump shaft in open loop) '
        'against the spring and load-cell torques, and the line pressures A and B'
        + (', and the pendulum angle' if run.plan.get('output_mode') == 'pendulum' else '')
        + (', and the motor torque commanded and applied by the driver against its limit'
           if drive else '')
        + '; one column per window (the start of a few lines shows the build-up transient).'))

    if kind != 'spring_calibration':
        sl = _span(analysis, run)
        sig = {}
        if analysis.input_signal and analysis.input_signal in run.signals:
            sig['input' if analysis.input_signal != 'external_torque_nm'
                else 'external torque'] = run.signals[analysis.input_signal][sl]
        sig['spring'] = run.signals['spring_torque_nm'][sl]
        if 'load_cell_torque_nm' in run.signals and run.plan.get('output_mode') != 'pendulum':
            sig['load cell'] = run.signals['load_cell_torque_nm'][sl]
        f_max = _spectrum_f_max(analysis, run)
        if sl.stop - sl.start >= 16:
            spectra_plot(sig, run.fs_hz, out_dir / 'spectra.png', f_max_hz=f_max,
                         title=f'{title}: amplitude spectra')
            plots['spectra'] = ('spectra.png', (
                'Single-sided amplitude spectra 2|X(f)|/N (N·m) of the input and the torques '
                'over the analysed span: excitation lines, their harmonics (nonlinearity) and '
                'the noise floor.'))
    else:
        d, tq = analysis.extra['pairs']
        k_drv = analysis.figures.get('k_driver_nm_per_rad')
        spring_fit_plot(d, tq, analysis.results['stiffness_fit'], k_drv,
                        out_dir / 'spring_fit.png', title=f'{title}: stiffness')
        plots['spring_fit'] = ('spring_fit.png', (
            'Settled load-cell torque over spring deflection (one point per step), the '
            'least-squares lines with and without intercept and the driver\'s calibration; '
            'below, the residuals: a systematic arch means the spring is not linear.'))
    return plots


def _spectrum_f_max(analysis: ExperimentAnalysis, run: RunData) -> float:
    fig = analysis.figures
    if analysis.kind == 'stepped_sine' and fig.get('f_max_hz'):
        f = 3.5 * fig['f_max_hz']
    elif analysis.kind == 'broadband':
        f = 1.5 * max(fig['lines_hz'])
    elif analysis.kind == 'zero_impedance':
        f = 2.0 * fig['band_high_hz']
    else:
        f = 30.0
    return float(min(run.fs_hz / 2.0, f))


def plot_comparison(entries: Sequence[tuple[RunData, ExperimentAnalysis]],
                    out_dir: Path) -> Plots:
    """Overlaid Bode plots of the responses several bags share, overlaid torque traces."""
    plots: Plots = {}
    keys: list[str] = []
    for _, a in entries:
        keys += [k for k in a.responses if k not in keys]
    for key in keys:
        items = [(f'{run.label}: {key.replace("_", " ")}', a.responses[key])
                 for run, a in entries if key in a.responses]
        if len(items) < 2:
            continue
        name = f'compare_{key}.png'
        bode_plot(items, out_dir / name, title=f'{key.replace("_", " ")}: '
                                                f'{len(items)} bags overlaid')
        plots[f'compare_{key}'] = (name, (
            f'Overlay of the {key.replace("_", " ")} response of every bag that has it (e.g. '
            'simulated vs bench), with confidence bands and coherence.'))
    by_exp: dict[str, list[tuple[RunData, ExperimentAnalysis]]] = {}
    for run, a in entries:
        by_exp.setdefault(run.experiment, []).append((run, a))
    for exp, group in by_exp.items():
        if len(group) < 2:
            continue
        run0, a0 = group[0]
        w0, w1 = (a0.trace_windows_s or [run0.span_s])[0]
        fig = Figure(figsize=(9.0, 4.0), layout='constrained')
        ax = fig.subplots()
        ref_name = a0.input_signal if a0.input_signal in run0.signals else None
        if ref_name == 'reference_nm':
            sel = (run0.t_s >= w0) & (run0.t_s <= w1)
            ax.plot(*_decimate(run0.t_s[sel], run0.signals[ref_name][sel]), 'k--', lw=1.0,
                    label=f'reference ({run0.label})')
        for i, (run, _) in enumerate(group):
            sel = (run.t_s >= w0) & (run.t_s <= w1)
            ax.plot(*_decimate(run.t_s[sel], run.signals['spring_torque_nm'][sel]),
                    color=f'C{i}', lw=1.0, label=f'spring torque ({run.label})')
        ax.set_xlabel('Plan time [s]')
        ax.set_ylabel('Torque [N·m]')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
        fig.suptitle(f'{exp}: spring torque of {len(group)} bags, [{w0:g}, {w1:g}] s')
        name = f'compare_traces_{exp}.png'
        _save(fig, out_dir / name)
        plots[f'compare_traces_{exp}'] = (name, (
            f'Spring torque of every {exp} bag over the same window of plan time, with the '
            'reference of the first bag.'))
    return plots
