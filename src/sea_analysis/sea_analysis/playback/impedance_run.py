"""Zero impedance from a bag (thesis 6.8): output impedance, interaction torque.

The interaction torque is the torque the actuator exerts on the output
through the spring, taken with the sign that opposes the output's motion:
``T_int = -T_spring`` (spring torque = k (actuator - output) pulls the output
towards the actuator), so a spring-like resistance reads as a positive
dynamic stiffness.  ``Z_angle = T_int / theta`` and ``Z_velocity = T_int /
omega`` are Welch H1 estimates with the output motion as input (the library's
:func:`~sea_analysis.output_impedance`); Blackman–Tukey gives a
second ``Z_angle``.  A mass-spring-damper ``Z(jw) = K - w^2 J + j w B`` is fitted
to the coherent points (weighted by coherence) to read the apparent
stiffness, damping and inertia the patient feels.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..frequency import FrequencyResponse, blackman_tukey
from ..impedance import output_impedance
from .broadband import choose_lag_size
from .errors import PlaybackError
from .options import AnalysisOptions
from .result import ExperimentAnalysis, fmt_value, num, rms
from .run_data import Progress, RunData

EXPERIMENTS = ('zero_impedance',)
REPORT_FREQUENCIES_HZ = (1.0, 2.0, 5.0, 10.0, 20.0)


def needs(plan: dict) -> tuple[dict[str, str], list[str]]:
    """Required and optional signals of a zero-impedance analysis."""
    return ({'output_angle_rad': 'the output motion the impedance refers to'},
            ['external_torque_nm', 'load_cell_torque_nm', 'reference_nm', 'pressure_a_pa',
             'pressure_b_pa'])


def fit_mass_spring_damper(z: FrequencyResponse) -> dict[str, Any]:
    """Least-squares ``K - w^2 J + j w B`` on the coherent points (coherence-weighted)."""
    ok = ~z.flags & np.isfinite(z.response)
    if np.count_nonzero(ok) < 3:
        return {'stiffness_nm_per_rad': None, 'damping_nm_s_per_rad': None,
                'inertia_kgm2': None, 'points': int(np.count_nonzero(ok)),
                'reason': 'fewer than 3 coherent points'}
    w = 2 * np.pi * z.freqs_hz[ok]
    weight = np.sqrt(z.coherence[ok])
    re, im = z.response[ok].real, z.response[ok].imag
    a_re = np.column_stack((np.ones_like(w), -w ** 2)) * weight[:, None]
    (k, j), *_ = np.linalg.lstsq(a_re, re * weight, rcond=None)
    b = float(np.sum(weight ** 2 * w * im) / np.sum(weight ** 2 * w ** 2))
    model = k - w ** 2 * j + 1j * w * b
    rel = float(np.sqrt(np.mean(np.abs(z.response[ok] - model) ** 2))
                / np.sqrt(np.mean(np.abs(z.response[ok]) ** 2)))
    return {'stiffness_nm_per_rad': float(k), 'damping_nm_s_per_rad': b,
            'inertia_kgm2': float(j), 'points': int(np.count_nonzero(ok)),
            'relative_rms_misfit': rel, 'reason': None}


def _at(z_angle: FrequencyResponse, z_vel: FrequencyResponse, f_hz: float) -> dict | None:
    if z_angle.freqs_hz.size == 0 or f_hz > z_angle.freqs_hz.max() * 1.0001:
        return None
    i = int(np.argmin(np.abs(z_angle.freqs_hz - f_hz)))
    return {'frequency_hz': float(z_angle.freqs_hz[i]),
            'z_angle_nm_per_rad': num(z_angle.magnitude[i]),
            'z_angle_phase_deg': num(z_angle.phase_deg[i]),
            'z_velocity_nm_s_per_rad': num(z_vel.magnitude[i]),
            'z_velocity_phase_deg': num(z_vel.phase_deg[i]),
            'coherence': num(z_angle.coherence[i]), 'low_coherence': bool(z_angle.flags[i])}


def analyze(run: RunData, options: AnalysisOptions,
            progress: Progress | None = None) -> ExperimentAnalysis:
    """Output impedance (angle, velocity), RMS interaction torque, fitted K, B, J."""
    segs = run.measure_segments(kinds=('noise',))
    if not segs:
        lo, hi = run.span_s
        raise PlaybackError(f'bag {run.name!r}: empty time window: no noise segment of '
                            f'{run.experiment} has data in [{lo:.3f}, {hi:.3f}] s')
    seg = segs[0]
    band_low = float(seg.meta.get('band_low_hz') or 0.5)
    band_high = float(seg.meta.get('band_high_hz') or 20.0)
    sl = run.index(seg.start_s, seg.end_s)
    if sl.stop - sl.start < 64:
        raise PlaybackError(f'bag {run.name!r}: empty time window: only {sl.stop - sl.start} '
                            'samples of noise')
    theta = run.get('output_angle_rad')[sl]
    t_int = -run.get('spring_torque_nm')[sl]
    nperseg = (None if options.welch_segment_s is None
               else max(8, min(int(round(options.welch_segment_s * run.fs_hz)), theta.size)))
    f_max = min(run.fs_hz / 2.0, 2.0 * band_high)
    if progress:
        progress(f'{run.name}: impedance spectra')
    imp = output_impedance(theta, t_int, run.fs_hz, nperseg=nperseg, f_max_hz=f_max,
                           coherence_threshold=options.coherence_threshold,
                           confidence=options.confidence)
    m, m_note = choose_lag_size(theta.size, run.fs_hz, band_low, options.lag_size_m)
    run.note(m_note)
    run.note('interaction torque = -spring torque (opposing the output motion); velocity '
             'from central differences of the output angle')
    th = theta - theta.mean()
    bt = blackman_tukey(th, t_int, run.fs_hz, m, freqs_hz=imp.z_angle.freqs_hz,
                        coherence_threshold=options.coherence_threshold,
                        confidence=options.confidence, gain_unit='N·m/rad')
    fit = fit_mass_spring_damper(imp.z_angle.band(band_low, band_high))

    analysis = ExperimentAnalysis(kind='zero_impedance', input_signal='external_torque_nm')
    analysis.responses['z_angle_welch'] = imp.z_angle
    analysis.responses['z_angle_bt'] = bt
    analysis.responses['z_velocity_welch'] = imp.z_velocity
    analysis.results['impedance'] = imp
    analysis.results['z_angle_blackman_tukey'] = bt
    analysis.sections['Output impedance (Welch H1; interaction torque = -spring torque)'] = imp
    analysis.sections[f'Z_angle by Blackman–Tukey (M = {m})'] = bt
    ext_rms = rms(run.get('external_torque_nm')[sl]) if run.has('external_torque_nm') else None
    fig: dict[str, Any] = {
        'band_low_hz': band_low, 'band_high_hz': band_high,
        'window_s': [float(run.t_s[sl.start]), float(run.t_s[sl.stop - 1])],
        'torque_rms_nm': num(imp.torque_rms_nm), 'torque_peak_nm': num(imp.torque_peak_nm),
        'torque_mean_nm': num(imp.torque_mean_nm), 'angle_rms_rad': num(imp.angle_rms_rad),
        'angle_range_rad': [num(theta.min()), num(theta.max())],
        'velocity_rms_rad_s': num(imp.velocity_rms_rad_s),
        'external_torque_rms_nm': num(ext_rms),
        'interaction_to_external_rms_ratio': (num(imp.torque_rms_nm / ext_rms)
                                              if ext_rms else None),
        'lag_size_m': m, 'welch_averages': num(imp.z_angle.n_averages),
        'low_coherence_points': int(np.count_nonzero(imp.z_angle.band(
            band_low, band_high).flags)),
        'points_in_band': int(imp.z_angle.band(band_low, band_high).freqs_hz.size),
        'mass_spring_damper_fit': fit,
        'at_frequencies': [x for x in (_at(imp.z_angle, imp.z_velocity, f)
                                       for f in REPORT_FREQUENCIES_HZ if f <= band_high) if x],
    }
    analysis.figures = fig
    analysis.row('interaction torque RMS', fmt_value(imp.torque_rms_nm, 'N·m'),
                 'what the patient feels of the actuator while moving it; 0 = transparent')
    analysis.row('interaction torque peak', fmt_value(imp.torque_peak_nm, 'N·m'),
                 'largest |interaction torque| in the noise segment')
    if ext_rms:
        analysis.row('interaction / external torque RMS',
                     fmt_value(fig['interaction_to_external_rms_ratio']),
                     'share of the patient\'s torque the actuator resists')
    analysis.row('apparent stiffness K', fmt_value(fit['stiffness_nm_per_rad'], 'N·m/rad'),
                 'Re Z_angle at low frequency (fit K - w²J + jwB over the coherent band)')
    analysis.row('apparent damping B', fmt_value(fit['damping_nm_s_per_rad'], 'N·m·s/rad'),
                 'Im Z_angle / w from the same fit')
    analysis.row('apparent inertia J', fmt_value(fit['inertia_kgm2'], 'kg·m²'),
                 'reflected inertia the patient accelerates, from the same fit')
    misfit = fit.get('relative_rms_misfit')
    analysis.row('K, B, J fit misfit', fmt_value(None if misfit is None else 100 * misfit, '%'),
                 'RMS |Z - model| / RMS |Z| over the coherent band: above ~30 % the '
                 'mass-spring-damper reading does not describe the impedance')
    analysis.row('low-coherence points in the band',
                 f"{fig['low_coherence_points']} of {fig['points_in_band']}",
                 f'γ² < {options.coherence_threshold:g}: flagged, not hidden')
    analysis.verdict_inputs['torque_nm'] = -t_int
    analysis.trace_windows_s = [(seg.start_s, min(seg.end_s, seg.start_s + 3.0))]
    analysis.extra['span_s'] = (seg.start_s, seg.end_s)
    return analysis
