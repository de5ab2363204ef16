"""Registry, time line, JSON round trip and parameter refusal of all experiments."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sea_experiments.experiments import (
    EXPERIMENTS,
    ExperimentParameterError,
    ExperimentPlan,
    PlanMismatchError,
    UnknownExperimentError,
    build_plan,
    default_params,
    experiment_names,
    plan_from_json,
)

# small overrides that keep every plan short for the checks over all experiments
QUICK = {
    'spring_calibration': {},
    'open_loop_sines': {'amplitude_law_nm_hz': 24.0},  # the thesis's law
    'large_force_bandwidth': {'n_cycles': 15, 'settling_s': 0.0, 'n_sines': 5},
    'small_force_bandwidth': {'n_cycles': 15, 'settling_s': 0.0, 'n_sines': 5},
    'stance_torque_tracking': {'repetitions': 3},
    'swing_torque_tracking': {'repetitions': 3},
    'zero_impedance': {'duration_s': 10.0},
    'multisine': {'periods': 3},
    'pressure_step_hold': {},
    'slow_triangle': {},
}

# the largest rate of change of each signal (N·m/s) that its ramps and sines allow
MAX_RATE_NM_S = {
    'spring_calibration': 75.0 * math.pi / (2 * 5.0),     # unload: 75 N·m cosine in 5 s
    'open_loop_sines': 2 * math.pi * 24.0,                # equal peak velocity 2π A_m
    'large_force_bandwidth': 2 * math.pi * 24.0,
    'small_force_bandwidth': 2 * math.pi * 24.0,
}


def test_registry_names():
    assert set(experiment_names()) == {
        'spring_calibration', 'open_loop_sines', 'large_force_bandwidth',
        'small_force_bandwidth', 'stance_torque_tracking', 'swing_torque_tracking',
        'zero_impedance', 'multisine', 'pressure_step_hold', 'slow_triangle'}
    with pytest.raises(UnknownExperimentError, match='unknown experiment'):
        build_plan('bucket_test')


@pytest.mark.parametrize('name', list(EXPERIMENTS))
def test_segments_tile_the_run_and_signals_vanish_outside(name):
    plan = build_plan(name, QUICK[name])
    starts = np.array([s.start_s for s in plan.segments])
    ends = np.array([s.end_s for s in plan.segments])
    assert starts[0] == 0.0
    assert (plan.segments[0].name == 'settle') == (plan.settle_s > 0.0)
    np.testing.assert_allclose(starts[1:], ends[:-1])
    assert ends[-1] == pytest.approx(plan.duration_s)
    assert len({s.name for s in plan.segments}) == len(plan.segments)
    assert all(s.role in ('settle', 'measure', 'transition', 'rest') for s in plan.segments)
    assert plan.measure_segments()
    outside = np.array([-1.0, -1e-9, plan.duration_s, plan.duration_s + 3.0])
    for values in plan.signals(outside).values():
        np.testing.assert_array_equal(values, 0.0)
    # segment_at / progress
    for k, seg in enumerate(plan.segments):
        mid = 0.5 * (seg.start_s + seg.end_s)
        assert plan.segment_at(mid) == (k, seg)
        assert plan.segment_at(seg.start_s)[0] == k
    assert plan.segment_at(plan.duration_s) == (-1, None)
    assert plan.segment_at(-0.1) == (-1, None)
    assert plan.progress(0.5 * plan.duration_s) == pytest.approx(50.0)
    assert plan.progress(2 * plan.duration_s) == 100.0
    assert not plan.is_finished(0.0) and plan.is_finished(plan.duration_s)


@pytest.mark.parametrize('name', list(EXPERIMENTS))
def test_json_round_trip_rebuilds_identical_signals(name):
    plan = build_plan(name, QUICK[name])
    text = plan.to_json()
    stored = json.loads(text)
    assert stored['params'] == json.loads(json.dumps(plan.params))
    rebuilt = ExperimentPlan.from_json(text)
    assert rebuilt.params == plan.params
    assert rebuilt.segments == plan.segments
    assert rebuilt.controller == plan.controller
    t_s = np.linspace(0.0, plan.duration_s, 20001)
    for key, values in plan.signals(t_s).items():
        np.testing.assert_array_equal(rebuilt.signals(t_s)[key], values, err_msg=key)
    # building again from the resolved parameters gives the same plan
    assert build_plan(name, plan.params).segments == plan.segments


def test_tampered_json_is_detected():
    plan = build_plan('spring_calibration')
    stored = json.loads(plan.to_json())
    stored['segments'][3]['end_s'] += 0.5
    with pytest.raises(PlanMismatchError, match=r'segments\[3\]\.end_s'):
        plan_from_json(json.dumps(stored))
    stored = json.loads(plan.to_json())
    stored['format'] = 'something else'
    with pytest.raises(PlanMismatchError, match='not an experiment plan'):
        plan_from_json(stored)


@pytest.mark.parametrize('name', list(MAX_RATE_NM_S))
def test_no_jumps_in_the_input(name):
    plan = build_plan(name, QUICK[name])
    rate_hz = 5000.0
    t_s = np.arange(0.0, plan.duration_s, 1.0 / rate_hz)
    values = plan.reference_nm(t_s) + plan.pump_torque_nm(t_s)
    max_rate = np.max(np.abs(np.diff(values))) * rate_hz
    assert max_rate <= MAX_RATE_NM_S[name] * 1.001
    assert max_rate >= MAX_RATE_NM_S[name] * 0.98  # the bound is reached: it is the law


def test_scalar_and_shaped_times():
    plan = build_plan('spring_calibration')
    assert float(plan.reference_nm(145.0)) == pytest.approx(75.0)
    grid = np.full((3, 4), 25.0)
    assert plan.reference_nm(grid).shape == (3, 4)
    np.testing.assert_allclose(plan.reference_nm(grid), 15.0)


def test_default_params_are_complete_and_json():
    for name in EXPERIMENTS:
        params = default_params(name)
        assert set(params) == {spec.name for spec in EXPERIMENTS[name].specs}
        assert json.loads(json.dumps(params, allow_nan=False)) == params


@pytest.mark.parametrize(('name', 'params', 'parameter', 'reason'), [
    ('spring_calibration', {'step_size': 5.0}, 'step_size', 'unknown parameter'),
    ('spring_calibration', {'step_nm': float('nan')}, 'step_nm', 'NaN'),
    ('spring_calibration', {'step_nm': float('inf')}, 'step_nm', 'infinite'),
    ('spring_calibration', {'step_interval_s': -10.0}, 'step_interval_s', 'refused'),
    ('spring_calibration', {'step_interval_s': 0.0}, 'step_interval_s', 'zero or negative'),
    ('spring_calibration', {'n_steps': 2.5}, 'n_steps', 'integer'),
    ('spring_calibration', {'n_steps': True}, 'n_steps', 'expected a number'),
    ('spring_calibration', {'step_nm': '5'}, 'step_nm', 'expected a number'),
    ('spring_calibration', {'n_steps': 16}, 'n_steps', '80.000 N·m, above the 75 N·m'),
    ('spring_calibration', {'ramp_s': 10.0}, 'ramp_s', 'not shorter than step_interval_s'),
    ('spring_calibration', {'kp': -1.0}, 'kp', 'negative'),
    ('spring_calibration', {'kd_s': 0.1}, 'kd_s', "needs law 'pd_ff'"),
    ('spring_calibration', {'law': 'pid'}, 'law', 'not one of'),
    ('spring_calibration', {'law': 'pd_ff', 'ki_per_s': 0.3}, 'ki_per_s', "needs law 'pi'"),
    ('open_loop_sines', {'rest_s': -1.0}, 'rest_s', 'negative'),
    ('open_loop_sines', {'sample_rate_hz': 30.0}, 'n_sines', 'Nyquist'),
    ('open_loop_sines', {'amplitude_law_nm_hz': 200.0}, 'amplitude_law_nm_hz', 'above the 75'),
    ('open_loop_sines', {'gear_ratio': 0.0}, 'gear_ratio', 'zero or negative'),
    ('large_force_bandwidth', {'amplitude_law_nm_hz': 80.0}, 'amplitude_law_nm_hz',
     '80.000 N·m, above the 75'),
    ('large_force_bandwidth', {'n_sines': 600}, 'n_sines', 'Nyquist'),
    ('large_force_bandwidth', {'f_min_hz': 600.0, 'n_sines': 1}, 'f_min_hz', 'Nyquist'),
    ('small_force_bandwidth', {'max_amplitude_nm': 80.0}, 'max_amplitude_nm', '<= 75'),
    ('stance_torque_tracking', {'body_mass_kg': 130.0, 'moment_scale': 1.0}, 'body_mass_kg',
     'above the 75'),
    ('stance_torque_tracking', {'output_mode': 'free'}, 'output_mode', 'not one of'),
    ('swing_torque_tracking', {'angle_limits_rad': [0.2, 2.0]}, 'angle_limits_rad',
     'hanging position'),
    ('swing_torque_tracking', {'angle_limits_rad': [1.0, -1.0]}, 'angle_limits_rad',
     'must be below'),
    ('swing_torque_tracking', {'angle_limits_rad': [float('nan'), 1.0]}, 'angle_limits_rad[0]',
     'NaN'),
    ('zero_impedance', {'band_high_hz': 600.0}, 'band_high_hz', 'Nyquist'),
    ('zero_impedance', {'band_low_hz': 30.0}, 'band_high_hz', 'not above band_low_hz'),
    ('zero_impedance', {'noise_rms_nm': 40.0}, 'noise_rms_nm', 'above the 75'),
    ('zero_impedance', {'duration_s': 0.0}, 'duration_s', 'zero or negative'),
    ('zero_impedance', {'fade_s': 40.0}, 'fade_s', 'does not fit'),
    ('multisine', {'f_min_hz': 0.1}, 'f_min_hz', 'below the frequency grid'),
    ('multisine', {'f_max_hz': 600.0}, 'f_max_hz', 'Nyquist'),
    ('multisine', {'peak_nm': 90.0}, 'peak_nm', '<= 75'),
    ('multisine', {'transient_periods': 10}, 'transient_periods', 'leaves no period'),
])
def test_bad_parameters_are_refused_by_name(name, params, parameter, reason):
    with pytest.raises(ExperimentParameterError, match=reason) as info:
        build_plan(name, params)
    assert info.value.name == parameter
    assert f"parameter '{parameter}'" in str(info.value)
    assert name in str(info.value)
    assert isinstance(info.value, ValueError)
