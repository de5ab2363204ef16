"""Zero-impedance test (thesis 6.8): band-limited white-noise external torque."""

from __future__ import annotations

import numpy as np
import pytest

from sea_experiments.experiments import build_plan


def _noise_samples(plan):
    seg = plan.segments[1]
    rate_hz = plan.params['sample_rate_hz']
    t_s = seg.start_s + np.arange(int(round(seg.duration_s * rate_hz))) / rate_hz
    return plan.external_torque_nm(t_s), rate_hz


def test_settings_and_zero_reference():
    plan = build_plan('zero_impedance')
    assert plan.controller.mode == 'patient_in_control'
    assert plan.output_mode == 'pendulum' and plan.control == 'closed_loop'
    assert tuple(plan.angle_limits_rad) == (-0.5, 2.0)
    t_s = np.linspace(0.0, plan.duration_s, 20000)
    np.testing.assert_array_equal(plan.reference_nm(t_s), 0.0)
    assert plan.segments[1].duration_s == 60.0
    np.testing.assert_array_equal(plan.external_torque_nm(np.linspace(0, 0.999, 50)), 0.0)


def test_noise_is_band_limited_with_the_requested_rms():
    plan = build_plan('zero_impedance', {'fade_s': 0.0, 'band_low_hz': 2.0,
                                         'band_high_hz': 15.0, 'noise_rms_nm': 3.0})
    x, rate_hz = _noise_samples(plan)
    assert np.sqrt(np.mean(x**2)) == pytest.approx(3.0, rel=1e-9)
    power = np.abs(np.fft.rfft(x)) ** 2
    freqs = np.fft.rfftfreq(x.size, 1.0 / rate_hz)
    band = (freqs >= 2.0) & (freqs <= 15.0)
    assert power[~band].sum() < 1e-20 * power.sum()
    # white inside the band: the power of the lower and upper half agree
    lower = power[band & (freqs < 8.5)].mean()
    upper = power[band & (freqs >= 8.5)].mean()
    assert lower == pytest.approx(upper, rel=0.25)
    # gaussian: kurtosis about 3
    kurtosis = np.mean(x**4) / np.mean(x**2) ** 2
    assert kurtosis == pytest.approx(3.0, abs=0.3)


def test_fades_keep_nearly_all_power_in_band():
    plan = build_plan('zero_impedance', {'noise_rms_nm': 2.0})
    x, rate_hz = _noise_samples(plan)
    assert abs(x[0]) < 1e-12 and abs(x[-1]) < 1e-3
    power = np.abs(np.fft.rfft(x)) ** 2
    freqs = np.fft.rfftfreq(x.size, 1.0 / rate_hz)
    band = (freqs >= 0.5) & (freqs <= 20.0)
    assert power[~band].sum() < 0.01 * power.sum()
    meta = plan.segments[1].meta
    assert meta['peak_nm'] == pytest.approx(np.max(np.abs(x)))
    assert 4.0 < meta['peak_nm'] < 12.0  # a few RMS of 2 N·m


def test_seeded_reproducibility():
    a, _ = _noise_samples(build_plan('zero_impedance', {'seed': 7, 'duration_s': 10.0}))
    b, _ = _noise_samples(build_plan('zero_impedance', {'seed': 7, 'duration_s': 10.0}))
    c, _ = _noise_samples(build_plan('zero_impedance', {'seed': 8, 'duration_s': 10.0}))
    np.testing.assert_array_equal(a, b)
    assert np.corrcoef(a, c)[0, 1] < 0.2


def test_between_samples_is_linear_interpolation():
    plan = build_plan('zero_impedance', {'duration_s': 5.0, 'sample_rate_hz': 200.0})
    start = plan.segments[1].start_s
    t_a, t_b = start + 2.0, start + 2.005
    mid = float(plan.external_torque_nm(0.5 * (t_a + t_b)))
    assert mid == pytest.approx(0.5 * float(plan.external_torque_nm(t_a) +
                                            plan.external_torque_nm(t_b)))
