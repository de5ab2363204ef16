"""Broadband excitation from a bag (multisine): Welch H1 and Blackman–Tukey responses.

The measure periods of a multisine are analysed as one contiguous record.
Welch H1 uses one period per segment by default (rectangular window, no
overlap: every line falls on a bin, no leakage), so the number of averages is
the number of periods; the response is read at the excited lines, and the full
spectrum (kept in the JSON) shows the coherence dropping between the lines,
where the input has no power.  Blackman–Tukey (thesis eqs. 4.2–4.8) is
evaluated at the same lines with the lag size of :func:`choose_lag_size`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._common import ABOVE_RANGE, BELOW_RANGE, NOT_MEASURABLE, MeasuredValue
from ..frequency import (
    SPA_DEFAULT_MAX_LAG,
    FrequencyResponse,
    blackman_tukey,
    build_response,
    welch_h1,
)
from .errors import PlaybackError
from .options import LAG_SIZE_SPA, AnalysisOptions
from .result import ExperimentAnalysis, fmt_value, measured, num
from .run_data import Progress, RunData
from .stepped import open_loop_input

EXPERIMENTS = ('multisine',)


def needs(plan: dict) -> tuple[dict[str, str], list[str]]:
    """Required and optional signals of a multisine analysis."""
    opt = ['load_cell_torque_nm', 'pressure_a_pa', 'pressure_b_pa']
    if plan.get('control') == 'open_loop':
        return {}, ['motor_torque_nm', 'motor_command_nm', *opt]
    return {'reference_nm': 'the input of the response'}, opt


def choose_lag_size(n_samples: int, fs_hz: float, f_low_hz: float,
                    requested: int | str | None) -> tuple[int, str]:
    """Blackman–Tukey lag size ``M`` and a note on the choice.

    ``requested`` an integer: used as is; ``'spa'``: MATLAB ``spa``'s default
    ``min(N/10, 30)``; ``None``: ``M`` such that the resolution ``fs/M`` is
    half the lowest frequency of interest, ``M = ceil(2 fs / f_low)``, but at
    least ``spa``'s and at most ``N/10`` (the variance grows with ``M/N``).
    """
    spa = max(1, min(n_samples // 10, SPA_DEFAULT_MAX_LAG))
    if requested == LAG_SIZE_SPA:
        return spa, (f'Blackman–Tukey lag size M = {spa} (MATLAB spa default min(N/10, 30)): '
                     f'resolution about fs/M = {fs_hz / spa:.3g} Hz')
    if requested is not None:
        m = int(requested)
        if not 1 <= m < n_samples:
            raise PlaybackError(f'lag size M = {m}: must lie in [1, {n_samples - 1}] for this '
                                f'record of {n_samples} samples')
        note = f'Blackman–Tukey lag size M = {m} (given): resolution about {fs_hz / m:.3g} Hz'
        if fs_hz / m > f_low_hz:
            note += (f', coarser than the lowest frequency of interest {f_low_hz:g} Hz: '
                     'low lines are smeared')
        return m, note
    target = math.ceil(2.0 * fs_hz / f_low_hz)
    m = int(max(spa, min(target, n_samples // 10)))
    note = (f'Blackman–Tukey lag size M = {m} samples (resolution about fs/M = '
            f'{fs_hz / m:.3g} Hz) chosen for the lowest frequency of interest {f_low_hz:g} Hz; '
            f"MATLAB spa's default M = {spa} would smooth over about {fs_hz / spa:.3g} Hz at "
            f'{fs_hz:g} Hz sampling; --lag-size sets M')
    if m < target:
        note += ' (limited to N/10 by the record length)'
    return m, note


def select_lines(fr: FrequencyResponse, lines_hz: np.ndarray) -> FrequencyResponse:
    """The response at the bins nearest to ``lines_hz`` (bounds recomputed identically)."""
    idx = np.unique([int(np.argmin(np.abs(fr.freqs_hz - f))) for f in lines_hz])
    return build_response(
        fr.freqs_hz[idx], fr.response[idx], fr.coherence[idx], fr.n_averages, fr.method,
        confidence=fr.confidence, coherence_threshold=fr.coherence_threshold,
        gain_unit=fr.gain_unit,
        input_psd=None if fr.input_psd is None else fr.input_psd[idx],
        output_psd=None if fr.output_psd is None else fr.output_psd[idx])


def _crossing(freqs: np.ndarray, gains_db: np.ndarray, level: float, what: str
              ) -> MeasuredValue:
    """First downward crossing of ``level`` (dB), interpolated in log f."""
    if freqs.size < 2:
        return MeasuredValue.missing('Hz', NOT_MEASURABLE, f'{freqs.size} coherent point(s)')
    if gains_db[0] < level and what == 'unity crossover':
        return MeasuredValue.missing('Hz', NOT_MEASURABLE, f'gain below 0 dB at the lowest '
                                     f'coherent point ({freqs[0]:g} Hz): no downward crossing')
    if gains_db[0] < level:
        return MeasuredValue.missing('Hz', BELOW_RANGE, f'{what}: gain already below '
                                     f'{level:g} dB at {freqs[0]:g} Hz', bound=float(freqs[0]))
    below = np.nonzero(gains_db < level)[0]
    if below.size == 0:
        return MeasuredValue.missing('Hz', ABOVE_RANGE, f'{what}: gain above {level:g} dB up '
                                     f'to {freqs[-1]:g} Hz', bound=float(freqs[-1]))
    i = int(below[0])
    la, lb = np.log10(freqs[i - 1]), np.log10(freqs[i])
    frac = (level - gains_db[i - 1]) / (gains_db[i] - gains_db[i - 1])
    return MeasuredValue(float(10 ** (la + frac * (lb - la))), 'Hz')


def response_summary(fr: FrequencyResponse) -> dict[str, Any]:
    """Bandwidth (re 0 dB and re the lowest coherent point) and crossover from coherent points."""
    ok = ~fr.flags & np.isfinite(fr.magnitude_db)
    f, g = fr.freqs_hz[ok], fr.magnitude_db[ok]
    out = {'coherent_points': int(np.count_nonzero(ok)), 'points': int(fr.freqs_hz.size),
           'low_coherence_hz': [float(x) for x in fr.freqs_hz[fr.flags]]}
    out['bandwidth_unit_hz'] = measured(_crossing(f, g, -3.0, 'unit-referenced'))
    out['bandwidth_low_ref_hz'] = measured(
        _crossing(f, g, float(g[0]) - 3.0, 'low-frequency-referenced') if g.size
        else MeasuredValue.missing('Hz', NOT_MEASURABLE, 'no coherent point'))
    out['unity_crossover_hz'] = measured(_crossing(f, g, 0.0, 'unity crossover'))
    out['low_frequency_gain_db'] = num(g[0]) if g.size else None
    if g.size:
        i = int(np.argmax(g))
        out['peak_gain_db'], out['peak_frequency_hz'] = num(g[i]), num(f[i])
    return out


def line_table(fr: FrequencyResponse, bt: FrequencyResponse | None) -> list[dict]:
    """Per-frequency rows (Welch and, where evaluated at the same points, Blackman–Tukey)."""
    rows = []
    for i, f in enumerate(fr.freqs_hz):
        row = {'frequency_hz': float(f), 'gain_db': num(fr.magnitude_db[i]),
               'phase_deg': num(fr.phase_deg[i]), 'coherence': num(fr.coherence[i]),
               'gain_low_db': num(20 * np.log10(fr.mag_low[i])) if fr.mag_low[i] > 0 else None,
               'gain_high_db': num(20 * np.log10(fr.mag_high[i])),
               'low_coherence': bool(fr.flags[i])}
        if bt is not None and bt.freqs_hz.size == fr.freqs_hz.size:
            row['bt_gain_db'] = num(bt.magnitude_db[i])
            row['bt_phase_deg'] = num(bt.phase_deg[i])
            row['bt_coherence'] = num(bt.coherence[i])
        rows.append(row)
    return rows


def analyze(run: RunData, options: AnalysisOptions,
            progress: Progress | None = None) -> ExperimentAnalysis:
    """Welch H1 (per-period) and Blackman–Tukey responses of a multisine at its lines."""
    segs = run.measure_segments(kinds=('multisine',))
    if not segs:
        lo, hi = run.span_s
        raise PlaybackError(f'bag {run.name!r}: empty time window: no multisine period of '
                            f'{run.experiment} has data in [{lo:.3f}, {hi:.3f}] s')
    meta = segs[0].meta
    lines_hz = np.asarray(meta.get('frequencies_hz') or [], dtype=float)
    period_s = float(meta.get('period_s') or (segs[0].end_s - segs[0].start_s))
    if lines_hz.size == 0:
        raise PlaybackError(f"bag {run.name!r}: multisine segment {segs[0].name} has no "
                            "'frequencies_hz' in its meta")
    if run.plan.get('control') == 'open_loop':
        u_all, u_source, _ = open_loop_input(run)
        u_name = 'pump_torque_nm'
    else:
        u_all, u_source, u_name = run.get('reference_nm'), run.sources['reference_nm'], \
            'reference_nm'
    start, end = segs[0].start_s, segs[-1].end_s
    sl = run.index(start, end)
    n_period = int(round(period_s * run.fs_hz))
    n = sl.stop - sl.start
    n_periods = n // n_period if n_period else 0
    if options.welch_segment_s is None and n_periods >= 1:
        nperseg, window, overlap = n_period, 'boxcar', 0.0
        sl = slice(sl.start, sl.start + n_periods * n_period)
        seg_note = f'Welch H1: {n_periods} whole periods of {period_s:g} s, rectangular window'
    else:
        nperseg = int(round((options.welch_segment_s or 4.0) * run.fs_hz))
        nperseg = max(8, min(nperseg, n))
        window, overlap = 'hann', 0.5
        seg_note = f'Welch H1: Hann segments of {nperseg / run.fs_hz:g} s, 50 % overlap'
    if sl.stop - sl.start < 16:
        raise PlaybackError(f'bag {run.name!r}: empty time window: only {sl.stop - sl.start} '
                            'multisine samples')
    u = u_all[sl]
    outputs = {'spring': run.get('spring_torque_nm')[sl]}
    if run.has('load_cell_torque_nm'):
        outputs['load_cell'] = run.get('load_cell_torque_nm')[sl]
    f_low = float(lines_hz.min())
    m, m_note = choose_lag_size(u.size, run.fs_hz, f_low, options.lag_size_m)
    run.note(m_note)
    run.note(seg_note)
    analysis = ExperimentAnalysis(kind='broadband', input_signal=u_name)
    gain_unit = 'N·m/N·m'
    fig: dict[str, Any] = {'input_signal': u_name, 'input_source': u_source,
                           'gain_unit': gain_unit, 'lines_hz': [float(x) for x in lines_hz],
                           'period_s': period_s, 'n_periods': int(n_periods),
                           'window_s': [float(run.t_s[sl.start]), float(run.t_s[sl.stop - 1])],
                           'lag_size_m': m, 'welch_nperseg': nperseg, 'welch_window': window}
    for key, y in outputs.items():
        if progress:
            progress(f'{run.name}: spectra of the {key.replace("_", " ")} torque')
        full = welch_h1(u, y, run.fs_hz, nperseg=nperseg, window=window, overlap=overlap,
                        coherence_threshold=options.coherence_threshold,
                        confidence=options.confidence, f_max_hz=1.25 * float(lines_hz.max()),
                        gain_unit=gain_unit)
        at_lines = select_lines(full, lines_hz)
        bt = blackman_tukey(u, y, run.fs_hz, m, freqs_hz=at_lines.freqs_hz,
                            coherence_threshold=options.coherence_threshold,
                            confidence=options.confidence, gain_unit=gain_unit)
        analysis.responses[f'{key}_welch'] = at_lines
        analysis.responses[f'{key}_bt'] = bt
        analysis.results[f'{key}_welch_lines'] = at_lines
        analysis.results[f'{key}_welch_full'] = full
        analysis.results[f'{key}_blackman_tukey'] = bt
        name = key.replace('_', ' ')
        analysis.sections[f'{name}: Welch H1 at the lines'] = at_lines
        analysis.sections[f'{name}: Blackman–Tukey (M = {m}) at the lines'] = bt
        summary = response_summary(at_lines)
        fig[key] = {'welch': summary, 'blackman_tukey': response_summary(bt),
                    'lines': line_table(at_lines, bt)}
        analysis.row(f'{name}: -3 dB bandwidth re unit gain (Welch)',
                     MeasuredValue(**_mv(summary['bandwidth_unit_hz'])),
                     'first line where the gain is below -3 dB (coherent lines only)')
        analysis.row(f'{name}: unity-gain crossover (Welch)',
                     MeasuredValue(**_mv(summary['unity_crossover_hz'])),
                     'first downward crossing of 0 dB')
        analysis.row(f'{name}: low-coherence lines',
                     f'{len(summary["low_coherence_hz"])} of {summary["points"]}',
                     f'lines with γ² < {options.coherence_threshold:g} (kept, flagged)')
    analysis.row('Blackman–Tukey lag size M', f'{m} samples',
                 f'resolution about fs/M = {run.fs_hz / m:.3g} Hz')
    analysis.row('Welch averages', fmt_value(analysis.responses['spring_welch'].n_averages),
                 'effective number of independent segments in the 95 % bounds')
    analysis.figures = fig
    analysis.verdict_inputs['torque_nm'] = outputs.get('load_cell', outputs['spring'])
    analysis.trace_windows_s = [(start, min(end, start + 2 * period_s))]
    analysis.extra['span_s'] = (start, end)
    return analysis


def _mv(d: dict) -> dict:
    return {'value': d['value'], 'unit': d['unit'], 'status': d['status'],
            'reason': d['reason'], 'bound': d['bound']}
