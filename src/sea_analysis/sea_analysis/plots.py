"""Figures of the analysis (matplotlib, Agg, no pyplot state).

Every function takes data and an output path, writes the figure (format
from the suffix, e.g. ``.png`` / ``.svg``) and returns the path.  Figures
are built on :class:`matplotlib.figure.Figure` directly, so nothing depends
on (or changes) the interactive backend.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from ._common import AnalysisInputError, as_signal, positive
from .frequency import FrequencyResponse
from .spring_fit import BucketTestResult

_MAX_POINTS = 6000  # per trace and window; plenty for a readable line


def _items(responses: Mapping[str, FrequencyResponse] | Sequence[tuple[str, FrequencyResponse]]
           ) -> list[tuple[str, FrequencyResponse]]:
    items = list(responses.items()) if isinstance(responses, Mapping) else list(responses)
    if not items:
        raise AnalysisInputError('responses: empty')
    for label, fr in items:
        if not isinstance(fr, FrequencyResponse):
            raise AnalysisInputError(f'responses[{label!r}]: not a FrequencyResponse')
    return items


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


_MARKERS = ('o', 's', '^', 'D', 'v', 'P')


def _nice_log_ticks(f_lo: float, f_hi: float) -> list[float]:
    """Plain-number ticks (1, 2, 3, 4, 5, 6, 8, 10, 20 ...) over [f_lo, f_hi]."""
    out: list[float] = []
    for mantissas in ((1, 2, 3, 4, 5, 6, 8), (1, 2, 3, 5), (1, 2, 5), (1,)):
        k_lo, k_hi = int(np.floor(np.log10(f_lo))), int(np.ceil(np.log10(f_hi)))
        out = [m * 10.0 ** k for k in range(k_lo, k_hi + 1) for m in mantissas
               if f_lo * (1 - 1e-9) <= m * 10.0 ** k <= f_hi * (1 + 1e-9)]
        if len(out) <= 11:
            break
    return out


def _reliable_line(y: np.ndarray, unreliable: np.ndarray) -> np.ndarray:
    """``y`` with unreliable and missing points as NaN: the joining line breaks there."""
    out = np.array(y, dtype=float)
    out[unreliable | ~np.isfinite(out)] = np.nan
    return out


def bode_plot(responses: Mapping[str, FrequencyResponse] | Sequence[tuple[str, FrequencyResponse]],
              path: str | Path, *, title: str | None = None, f_min_hz: float | None = None,
              f_max_hz: float | None = None, show_bounds: bool = True,
              show_coherence: bool = True, gain_label: str = 'Magnitude [dB]',
              markers_hz: Sequence[tuple[float, str]] = (),
              gain_band_db: tuple[float, float] | None = None,
              tracking_error_limit: float | None = None,
              saturated_hz: Sequence[float] = ()) -> Path:
    """Bode plot (magnitude dB, unwrapped phase deg, coherence) of overlaid responses.

    Stepped-sine responses are drawn as markers joined only between adjacent
    reliable lines (no line across an unmeasured line or a low-coherence one),
    with their confidence bounds as error bars; spectral estimates as lines
    with a shaded band, at least a few pixels wide.  The bounds' width is
    stated in a note (and that they are narrower than the markers, when so).
    Low-coherence points / lines without response are crossed, not hidden.

    Parameters
    ----------
    markers_hz
        ``(frequency, label)`` vertical markers (e.g. the required bandwidths).
    gain_band_db
        ``(low, high)`` dB: a shaded band on the magnitude (e.g. the bandwidth
        criteria's -3…+3 dB), dashed at its edges.  Default: a dashed -3 dB line.
    tracking_error_limit
        When given, a panel of the tracking error ``|1 - G|`` with this limit.
    saturated_hz
        Frequencies of lines at the drive limit: marked on every panel.
    """
    items = _items(responses)
    n_rows = 2 + (tracking_error_limit is not None) + bool(show_coherence)
    ratios = [3, 2] + ([1.4] if tracking_error_limit is not None else []) + (
        [1.1] if show_coherence else [])
    fig = Figure(figsize=(9.0, 2.0 + 1.9 * sum(ratios) / 2.0), layout='constrained')
    axes = fig.subplots(n_rows, 1, sharex=True, height_ratios=ratios)
    ax_m, ax_p = axes[0], axes[1]
    ax_e = axes[2] if tracking_error_limit is not None else None
    ax_c = axes[-1] if show_coherence else None
    mag_all: list[float] = []
    phase_ok: list[float] = []
    f_all: list[float] = []
    half_db: list[float] = []
    half_deg: list[float] = []
    drawn = []
    any_flag = any_gap = False
    for i, (label, fr) in enumerate(items):
        keep = fr.freqs_hz > 0
        if f_min_hz is not None:
            keep &= fr.freqs_hz >= f_min_hz
        if f_max_hz is not None:
            keep &= fr.freqs_hz <= f_max_hz
        f = fr.freqs_hz[keep]
        if f.size == 0:
            continue
        f_all += [float(f.min()), float(f.max())]
        color = f'C{i % 10}'
        mag, ph = fr.magnitude_db[keep], fr.phase_deg[keep]
        gap = np.isnan(fr.response[keep])            # a line that could not be measured
        flags = fr.flags[keep] & ~gap
        ok = ~flags & ~gap & np.isfinite(mag)
        any_flag |= bool(np.any(flags))
        any_gap |= bool(np.any(gap))
        stepped = fr.method == 'stepped_sine'
        with np.errstate(divide='ignore', invalid='ignore'):
            lo = 20 * np.log10(fr.mag_low[keep])
            hi = 20 * np.log10(fr.mag_high[keep])
        mag_all += list(mag[np.isfinite(mag)])
        phase_ok += list(ph[ok])
        fin = ok & np.isfinite(lo) & np.isfinite(hi)
        half_db += list(np.maximum(hi - mag, mag - lo)[fin])
        half_deg += list(((fr.phase_high_deg - fr.phase_low_deg)[keep] / 2)[ok])
        err = np.abs(1.0 - fr.response[keep])
        panels = [(ax_m, mag), (ax_p, ph)] + ([(ax_e, err)] if ax_e is not None else [])
        if stepped:
            # Lines: markers, joined only between adjacent reliable lines; unreliable
            # ones faint and crossed on the magnitude.
            mk = _MARKERS[i % len(_MARKERS)]
            style = dict(marker=mk, ms=5 if i == 0 else 7, mew=1.2, color=color,
                         mfc=color if i == 0 else 'none', ls='none')
            for ax, y in panels:
                ax.semilogx(f, _reliable_line(y, ~ok), color=color, lw=1.0)
                ax.semilogx(f[ok], y[ok], **style, label=label if ax is ax_m else None)
                ax.semilogx(f[flags], y[flags], **style, alpha=0.3)
            if ax_c is not None:
                ax_c.semilogx(f[~gap], fr.coherence[keep][~gap], **style)
        else:
            for ax, y in panels:
                ax.semilogx(f, y, color=color, lw=1.2, label=label if ax is ax_m else None)
            if ax_c is not None:
                ax_c.semilogx(f, fr.coherence[keep], color=color, lw=1.2)
        if np.any(flags):
            ax_m.semilogx(f[flags], mag[flags], ls='none', marker='x', ms=8, color='0.35',
                          mew=1.0)
        if ax_c is not None:
            ax_c.axhline(fr.coherence_threshold, color='0.5', ls=':', lw=0.8)
        drawn.append((stepped, f, mag, lo, hi, fr.phase_low_deg[keep], fr.phase_high_deg[keep],
                      ph, color, ok))
    # Magnitude: every measured point (no response included), at most 60 dB below the top.
    if mag_all:
        top = max(mag_all)
        lo_lim = max(min(mag_all), top - 60.0) - 4.0
        hi_lim = top + 6.0
        if gain_band_db is not None:
            lo_lim = min(lo_lim, gain_band_db[0] - 3.0)
            hi_lim = max(hi_lim, gain_band_db[1] + 3.0)
        ax_m.set_ylim(lo_lim, hi_lim)
    else:
        ax_m.text(0.5, 0.5, 'no measured point', transform=ax_m.transAxes, ha='center',
                  color='0.4')
    if phase_ok:
        # Scaled to the reliable points; noisy phases may fall outside.
        ax_p.set_ylim(min(phase_ok) - 30.0, max(phase_ok) + 30.0)
    y_lo, y_hi = ax_m.get_ylim()
    p_lo, p_hi = ax_p.get_ylim()
    # Bands on the reliable points: error bars on lines, a shaded band at least ~3 px
    # wide on spectra.
    min_half_db = 0.006 * (y_hi - y_lo)
    min_half_deg = 0.006 * (p_hi - p_lo)
    zero_output = False
    for stepped, f, mag, lo, hi, plo, phi, ph, color, ok in drawn:
        floor = np.isneginf(mag)
        if np.any(floor):
            zero_output = True
            ax_m.semilogx(f[floor], np.full(int(floor.sum()), y_lo), ls='none', marker='v',
                          ms=7, color=color, clip_on=False)
        if not show_bounds:
            continue
        lo = np.where(np.isfinite(lo), lo, y_lo - 100.0)
        hi = np.where(np.isfinite(hi), hi, y_hi + 100.0)
        if stepped:
            ax_m.errorbar(f[ok], mag[ok], yerr=[(mag - lo)[ok], (hi - mag)[ok]], fmt='none',
                          ecolor=color, elinewidth=1.0, capsize=4, capthick=1.0)
            ax_p.errorbar(f[ok], ph[ok], yerr=[(ph - plo)[ok], (phi - ph)[ok]], fmt='none',
                          ecolor=color, elinewidth=1.0, capsize=4, capthick=1.0)
        else:
            ax_m.fill_between(f, np.minimum(lo, mag - min_half_db),
                              np.maximum(hi, mag + min_half_db), color=color, alpha=0.25, lw=0)
            ax_p.fill_between(f, np.minimum(plo, ph - min_half_deg),
                              np.maximum(phi, ph + min_half_deg), color=color, alpha=0.25,
                              lw=0)
    ax_m.set_ylim(y_lo, y_hi)
    ax_p.set_ylim(p_lo, p_hi)
    note = None
    if show_bounds and half_db:
        note = (f'{items[0][1].confidence:.0%} bounds (reliable points): '
                f'±{min(half_db):.2g}–{max(half_db):.2g} dB, '
                f'±{min(half_deg):.2g}–{max(half_deg):.2g}°')
        if max(half_db) < 2 * min_half_db:
            note += ' (narrower than the markers: the caps show where they end)'

    # Reference levels and requirement markers.
    ax_m.axhline(0.0, color='0.6', lw=0.6)
    if gain_band_db is not None:
        ax_m.axhspan(gain_band_db[0], gain_band_db[1], color='C2', alpha=0.08, lw=0,
                     label=f'criteria band {gain_band_db[0]:+g}…{gain_band_db[1]:+g} dB')
        for level in gain_band_db:
            ax_m.axhline(level, color='C2', lw=0.8, ls='--')
    else:
        ax_m.axhline(-3.0, color='0.6', lw=0.6, ls='--', label='-3 dB')
    if ax_e is not None:
        ax_e.axhline(tracking_error_limit, color='C2', lw=0.8, ls='--',
                     label=f'limit {tracking_error_limit:g}')
        ax_e.set_ylabel('|1 - G| [-]')
        ax_e.set_ylim(0.0, min(max(ax_e.get_ylim()[1], 1.5 * tracking_error_limit), 4.0))
        ax_e.legend(loc='upper left', fontsize=7.5)
    if f_all:
        span = (min(f_all) / 1.15, max(f_all) * 1.15)
        for ax in axes:
            ax.set_xlim(*span)
        for f_mark, text in markers_hz:
            if span[0] <= f_mark <= span[1]:
                for ax in axes:
                    ax.axvline(f_mark, color='C3', lw=0.9, ls='-.', alpha=0.7)
                ax_m.text(f_mark, 1.01, text, transform=ax_m.get_xaxis_transform(),
                          color='C3', fontsize=7.5, va='bottom', ha='center')
        ticks = _nice_log_ticks(*span)
        if ticks:
            axes[-1].set_xticks(ticks)
            axes[-1].set_xticklabels([f'{t:g}' for t in ticks])
            axes[-1].xaxis.set_minor_formatter(NullFormatter())
    for f_sat in saturated_hz:
        for ax in axes:
            ax.axvspan(f_sat / 1.03, f_sat * 1.03, color='C3', alpha=0.15, lw=0)
    if saturated_hz:
        ax_m.fill_between([], [], color='C3', alpha=0.15, label='drive at its limit')
    if any_flag:
        ax_m.plot([], [], ls='none', marker='x', color='0.35', label='low coherence / no response')
    if zero_output:
        ax_m.plot([], [], ls='none', marker='v', color='0.35', label='zero output (axis floor)')
    if any_gap:
        ax_m.plot([], [], ls='none', label='gaps: lines not measurable')
    ax_m.set_ylabel(gain_label)
    ax_p.set_ylabel('Phase, unwrapped [deg]')
    if ax_c is not None:
        lines_only = all(fr.method == 'stepped_sine' for _, fr in items)
        ax_c.set_ylabel('Coherence\nSNR/(1+SNR) [-]' if lines_only else 'Coherence γ² [-]')
        ax_c.set_ylim(-0.02, 1.02)
    axes[-1].set_xlabel('Frequency [Hz]')
    for ax in axes:
        ax.grid(True, which='major', alpha=0.35)
        ax.grid(True, which='minor', alpha=0.12)
    # Outside the axes: nothing of the data hides behind it.
    fig.legend(*ax_m.get_legend_handles_labels(), loc='outside lower center', ncol=4,
               fontsize=7.5, frameon=False, title=note, title_fontsize=7.5)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def _decimate(t: np.ndarray, *ys: np.ndarray | None) -> tuple:
    step = max(1, t.size // _MAX_POINTS)
    return (t[::step],) + tuple(None if y is None else y[::step] for y in ys)


def time_traces_plot(time_s: np.ndarray, path: str | Path, *,
                     reference_nm: np.ndarray | None = None,
                     spring_torque_nm: np.ndarray | None = None,
                     load_cell_torque_nm: np.ndarray | None = None,
                     pressure_pa: np.ndarray | Mapping[str, np.ndarray] | None = None,
                     windows: Sequence[tuple[float, float]] | None = None,
                     title: str | None = None) -> Path:
    """Time traces: torque reference vs spring and load-cell torque (N·m), pressure (bar).

    One column per window ``(start_s, end_s)`` (default the whole record).
    ``pressure_pa`` may be one array or a mapping label -> array (e.g. lines
    A and B).
    """
    t = as_signal('time_s', time_s, min_len=2)
    torques = [(label, y) for label, y in (('reference', reference_nm),
                                           ('spring', spring_torque_nm),
                                           ('load cell', load_cell_torque_nm)) if y is not None]
    if isinstance(pressure_pa, Mapping):
        pressures = list(pressure_pa.items())
    elif pressure_pa is not None:
        pressures = [('pressure', pressure_pa)]
    else:
        pressures = []
    if not torques and not pressures:
        raise AnalysisInputError('time_traces_plot: no trace given')
    for label, y in torques + pressures:
        if np.shape(y) != t.shape:
            raise AnalysisInputError(f'{label}: length {np.shape(y)} differs from time_s')
    windows = list(windows) if windows else [(float(t[0]), float(t[-1]))]
    n_rows = (1 if torques else 0) + (1 if pressures else 0)
    fig = Figure(figsize=(max(6.0, 4.0 * len(windows)), 2.8 * n_rows + 0.6),
                 layout='constrained')
    axes = np.atleast_2d(fig.subplots(n_rows, len(windows), sharex='col', squeeze=False))
    styles = {'reference': dict(color='k', ls='--', lw=1.0), 'spring': dict(color='C0', lw=1.0),
              'load cell': dict(color='C3', lw=1.0)}
    for j, (w0, w1) in enumerate(windows):
        sel = (t >= w0) & (t <= w1)
        if not np.any(sel):
            raise AnalysisInputError(f'windows[{j}]: no samples in [{w0}, {w1}] s')
        row = 0
        if torques:
            ax = axes[row, j]
            for label, y in torques:
                ts, ys = _decimate(t[sel], np.asarray(y)[sel])
                ax.plot(ts, ys, label=label, **styles[label])
            ax.set_ylabel('Torque [N·m]')
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.legend(loc='best', fontsize=8)
            row += 1
        if pressures:
            ax = axes[row, j]
            for k, (label, p) in enumerate(pressures):
                ts, ps = _decimate(t[sel], np.asarray(p)[sel])
                ax.plot(ts, ps / 1e5, color=f'C{k + 4}', lw=1.0, label=label)
            ax.set_ylabel('Pressure [bar]')
            ax.grid(True, alpha=0.3)
            if j == 0 and len(pressures) > 1:
                ax.legend(loc='best', fontsize=8)
        axes[-1, j].set_xlabel('Time [s]')
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def spectra_plot(signals: Mapping[str, np.ndarray], fs_hz: float, path: str | Path, *,
                 unit: str = 'N·m', f_max_hz: float | None = None,
                 title: str | None = None) -> Path:
    """Single-sided amplitude spectra ``2 |X(f)| / N`` (as thesis figs 6.17, 6.21)."""
    fs_hz = positive('fs_hz', fs_hz)
    if not signals:
        raise AnalysisInputError('signals: empty')
    fig = Figure(figsize=(8.0, 4.0), layout='constrained')
    ax = fig.subplots()
    for i, (label, x) in enumerate(signals.items()):
        x = as_signal(label, x, min_len=2)
        spec = 2.0 * np.abs(np.fft.rfft(x - x.mean())) / x.size
        f = np.fft.rfftfreq(x.size, 1.0 / fs_hz)
        keep = f > 0
        if f_max_hz is not None:
            keep &= f <= f_max_hz
        f, spec = f[keep], spec[keep]
        step = max(1, f.size // (4 * _MAX_POINTS))
        if step > 1:  # keep peaks visible: max over blocks
            n_blk = f.size // step
            spec = spec[:n_blk * step].reshape(n_blk, step).max(axis=1)
            f = f[:n_blk * step].reshape(n_blk, step).mean(axis=1)
        ax.plot(f, spec, color=f'C{i % 10}', lw=1.0, label=label)
    ax.set_xlabel('Frequency [Hz]')
    ax.set_ylabel(f'Amplitude [{unit}]')
    ax.set_yscale('log')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def spring_plot(results: Mapping[str, BucketTestResult], path: str | Path, *,
                title: str | None = None) -> Path:
    """Torque vs deflection of bucket tests with their fits (as thesis fig. 6.11)."""
    if not results:
        raise AnalysisInputError('results: empty')
    fig = Figure(figsize=(6.5, 4.5), layout='constrained')
    ax = fig.subplots()
    for i, (label, res) in enumerate(results.items()):
        color = f'C{i % 10}'
        d_deg = np.degrees(res.deflection_zeroed_rad)
        ax.plot(d_deg, res.torque_zeroed_nm, 'o', color=color,
                label=f'{label} ({res.verdict})')
        d_line = np.linspace(0.0, d_deg.max(), 50)
        fit = res.fit
        ax.plot(d_line, fit.intercept_nm + fit.k_intercept_nm_per_rad * np.radians(d_line),
                '-', color=color, lw=1.0,
                label=f'  LS k = {fit.k_intercept_nm_per_rad:.1f} N·m/rad (with intercept)')
        ax.plot(d_line, res.k_thesis_nm_per_rad * np.radians(d_line), ':', color=color,
                lw=1.0, label=f'  thesis k = {res.k_thesis_nm_per_rad:.1f} N·m/rad')
    ax.set_xlabel('Deflection from the first loaded reading [deg]')
    ax.set_ylabel('Torque from the first loaded reading [N·m]')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, path)
