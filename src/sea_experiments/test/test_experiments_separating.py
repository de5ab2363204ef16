"""Separating experiments: the pressure step-hold staircase and the slow triangle."""

from __future__ import annotations

import numpy as np
import pytest

from sea_experiments.experiments import ExperimentParameterError, build_plan


def test_step_hold_goes_up_and_back_down_holding_each_level():
    plan = build_plan('pressure_step_hold', {'step_nm': 10.0, 'n_steps': 3, 'hold_s': 2.0,
                                             'ramp_s': 0.1, 'settle_s': 0.5})
    holds = plan.measure_segments()
    assert [s.meta['level_nm'] for s in holds] == [10.0, 20.0, 30.0, 20.0, 10.0, 0.0]
    assert [s.meta['direction'] for s in holds] == ['up'] * 3 + ['down'] * 3
    np.testing.assert_allclose([s.start_s for s in holds], 0.5 + 2.0 * np.arange(6))
    assert plan.duration_s == pytest.approx(0.5 + 12.0)
    for seg in holds:
        # from the end of the ramp to the end of the hold the reference is the level
        t_s = np.linspace(seg.meta['settled_from_s'], seg.end_s - 1e-9, 50)
        np.testing.assert_allclose(plan.reference_nm(t_s), seg.meta['level_nm'], atol=1e-12)
        # halfway up the ramp: halfway between the levels (raised cosine)
        mid = float(plan.reference_nm(seg.start_s + 0.05))
        assert mid == pytest.approx(0.5 * (seg.meta['previous_nm'] + seg.meta['level_nm']))


def test_step_hold_and_calibration_refuse_the_same_way():
    with pytest.raises(ExperimentParameterError, match='ramp_s.*not shorter than hold_s'):
        build_plan('pressure_step_hold', {'hold_s': 1.0, 'ramp_s': 1.0})
    with pytest.raises(ExperimentParameterError,
                       match='ramp_s.*not shorter than step_interval_s'):
        build_plan('spring_calibration', {'step_interval_s': 1.0, 'ramp_s': 1.0})
    for name in ('pressure_step_hold', 'spring_calibration'):
        with pytest.raises(ExperimentParameterError, match='n_steps.*above the 75 N·m'):
            build_plan(name, {'step_nm': 20.0, 'n_steps': 4})


def test_slow_triangle_passes_zero_with_constant_slope():
    plan = build_plan('slow_triangle', {'amplitude_nm': 12.0, 'period_s': 8.0, 'cycles': 1,
                                        'settle_s': 0.5})
    seg = plan.measure_segments()[0]
    t_s = seg.start_s + np.array([0.0, 1.0, 2.0, 4.0, 6.0, 8.0 - 1e-9])
    np.testing.assert_allclose(plan.reference_nm(t_s), [0.0, 6.0, 12.0, 0.0, -12.0, 0.0],
                               atol=1e-6)
