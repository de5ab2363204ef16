"""Series of sines: open loop (thesis 6.4), large and small force bandwidth (6.5)."""

from __future__ import annotations

import numpy as np
import pytest

from sea_experiments.experiments import build_plan
from sea_experiments.experiments.waveforms import eq69_end_s


def _sines(plan):
    return [s for s in plan.segments if s.kind == 'sine']


def _fit_sine(plan, seg, fn, rate_hz=2000.0):
    """Least-squares amplitude and phase of the segment's signal at its frequency."""
    t_s = seg.start_s + np.arange(int(round(seg.duration_s * rate_hz))) / rate_hz
    w = 2 * np.pi * seg.meta['frequency_hz'] * (t_s - seg.start_s)
    basis = np.column_stack([np.sin(w), np.cos(w)])
    coef, *_ = np.linalg.lstsq(basis, fn(t_s), rcond=None)
    residual = fn(t_s) - basis @ coef
    return coef, np.max(np.abs(residual))


def test_open_loop_amplitude_law_at_the_pump_and_motor():
    plan = build_plan('open_loop_sines', {'amplitude_law_nm_hz': 24.0})  # the thesis's
    sines = _sines(plan)
    assert [s.meta['frequency_hz'] for s in sines] == [2.0 * k for k in range(1, 10)]
    assert plan.control == 'open_loop' and plan.controller is None
    assert plan.gear_ratio == 8.0
    first = sines[0]
    assert first.meta['pump_amplitude_nm'] == pytest.approx(12.0)   # 24 / 2 Hz
    assert first.meta['motor_amplitude_nm'] == pytest.approx(1.5)   # 12 / 8
    quarter = first.start_s + 0.125  # quarter period at 2 Hz
    assert float(plan.pump_torque_nm(quarter)) == pytest.approx(12.0)
    assert float(plan.motor_torque_nm(quarter)) == pytest.approx(1.5)
    np.testing.assert_array_equal(plan.reference_nm(np.linspace(0, plan.duration_s, 999)), 0.0)
    for seg in sines:
        f_hz = seg.meta['frequency_hz']
        coef, residual = _fit_sine(plan, seg, plan.pump_torque_nm)
        assert coef[0] == pytest.approx(24.0 / f_hz, rel=1e-9)   # sin, phase 0
        assert abs(coef[1]) < 1e-9 and residual < 1e-9
        assert seg.duration_s >= 6.0
        assert seg.meta['cycles'] == pytest.approx(seg.duration_s * f_hz)
    rests = [s for s in plan.segments if s.role == 'rest']
    assert len(rests) == 9
    for seg in rests:
        t_s = np.linspace(seg.start_s, seg.end_s, 50, endpoint=False)
        np.testing.assert_array_equal(plan.motor_torque_nm(t_s), 0.0)


def test_open_loop_min_cycles():
    plan = build_plan('open_loop_sines', {'sine_duration_s': 1.0, 'min_cycles': 20})
    durations = [s.duration_s for s in _sines(plan)]
    assert durations[0] == pytest.approx(10.0)  # 20 cycles at 2 Hz
    assert durations[-1] == pytest.approx(20 / 18.0)  # 20 cycles at 18 Hz > 1 s


def test_large_force_sweep_follows_eq_6_8_and_6_9():
    plan = build_plan('large_force_bandwidth')
    sines = _sines(plan)
    assert [s.meta['frequency_hz'] for s in sines] == [float(k) for k in range(1, 21)]
    assert plan.controller.kp == 1.3 and plan.controller.ki_per_s == 0.3
    assert plan.controller.feedback == 'spring'
    assert plan.controller.mode == 'robot_in_control'
    for seg in sines:
        f_hz = seg.meta['frequency_hz']
        assert seg.meta['amplitude_nm'] == pytest.approx(24.0 / f_hz)
        # at least 150 cycles after the 10 s settling time, whole cycles
        assert f_hz * (seg.duration_s - 10.0) >= 150.0 - 1e-9
        assert seg.meta['cycles'] == pytest.approx(f_hz * seg.duration_s)
        # eq. 6.9 (eta relative to f_base = 1): 150/2 + 0.5 (150/f + 10)
        assert seg.meta['t_end_eq69_s'] == pytest.approx(75.0 + 0.5 * (150.0 / f_hz + 10.0))
        assert seg.duration_s >= seg.meta['t_end_eq69_s'] - 1e-9
        coef, residual = _fit_sine(plan, seg, plan.reference_nm, rate_hz=400.0)
        assert coef[0] == pytest.approx(24.0 / f_hz) and residual < 1e-9
    assert sines[0].duration_s == pytest.approx(160.0)  # settling + 150 cycles dominates
    assert sines[1].duration_s == pytest.approx(117.5)  # eq. 6.9 dominates
    for seg in plan.segments:
        if seg.role == 'rest':
            assert seg.duration_s == pytest.approx(2.0)


def test_eq_6_9_reproduces_the_thesis_simulation_lengths():
    # thesis: "a sine at 1 Hertz is maintained for 15 seconds" (fig. 6.26) and the
    # small-force sweep's "main signal lasted for 7.5 seconds" (fig. 6.28, 2 Hz):
    # n = 15 cycles and no settling time in the reading of eq. 6.9 used here.
    assert eq69_end_s(1.0, 15, 1.0, 1.0, 0.0) == pytest.approx(15.0)
    assert eq69_end_s(2.0, 15, 2.0, 2.0, 0.0) == pytest.approx(7.5)
    large = build_plan('large_force_bandwidth', {'n_cycles': 15, 'settling_s': 0.0})
    small = build_plan('small_force_bandwidth', {'n_cycles': 15, 'settling_s': 0.0})
    assert _sines(large)[0].duration_s == pytest.approx(15.0)
    assert _sines(small)[0].duration_s == pytest.approx(7.5)


def test_small_force_sweep_is_capped_at_10_nm():
    plan = build_plan('small_force_bandwidth')
    sines = _sines(plan)
    assert [s.meta['frequency_hz'] for s in sines] == [2.0 * k for k in range(1, 26)]
    amplitudes = [s.meta['amplitude_nm'] for s in sines]
    assert amplitudes[0] == pytest.approx(10.0) and sines[0].meta['capped']
    assert amplitudes[1] == pytest.approx(6.0) and not sines[1].meta['capped']
    assert amplitudes[-1] == pytest.approx(0.48)
    assert max(amplitudes) <= 10.0
    peak = np.max(np.abs(plan.reference_nm(np.arange(0.0, plan.duration_s, 1e-3))))
    assert peak == pytest.approx(10.0, rel=1e-6)
    for seg in sines:
        assert seg.meta['frequency_hz'] * (seg.duration_s - 10.0) >= 150.0 - 1e-9
    assert plan.segments[-1].end_s == pytest.approx(plan.duration_s)


def test_equal_slots_pad_every_sine_to_the_longest():
    plan = build_plan('small_force_bandwidth', {'n_cycles': 15, 'settling_s': 0.0,
                                                'n_sines': 4, 'equal_slots': True})
    sines = _sines(plan)
    slots = [b.start_s - a.start_s for a, b in zip(sines[:-1], sines[1:], strict=True)]
    np.testing.assert_allclose(slots, sines[0].duration_s + 2.0)


def test_overrides_of_the_sweep():
    plan = build_plan('large_force_bandwidth', {'f_min_hz': 4.0, 'n_sines': 1,
                                                'amplitude_law_nm_hz': 12.0,
                                                'n_cycles': 20, 'settling_s': 1.0})
    (seg,) = _sines(plan)
    assert seg.meta['frequency_hz'] == 4.0 and seg.meta['amplitude_nm'] == 3.0
    assert plan.params['base_frequency_hz'] == 4.0
