"""Issue 12.4: every default experiment completes on every shipped plant profile.

Each experiment runs with its default amplitudes through the offline runner (the same
driver limits, controller and player as the graph) on every profile of
``sea_plant_sim/profiles``.  To keep this quick, only what does not change an amplitude
is shortened: hold times, cycle counts, repetitions of the fixed-end stance, noise
length, multisine periods.  The swing keeps its ten repetitions: the free pendulum
carries its swing from one repetition into the next.

A default must leave a margin: spring torque at most 90 % of the driver's limit, the
pendulum at least 0.1 rad inside its angle range.  Before issue 12 three of the eight
defaults tripped on ``thesis_sim`` (open-loop sines 126.6 N·m unprotected, stance
85.0 N·m, swing past −0.5 rad) and the zero-impedance noise took the ``as_built``
pendulum to −0.62 rad.
"""

from __future__ import annotations

import numpy as np
import pytest

from sea_experiments import bench
from sea_experiments.experiments import build_plan, default_params, experiment_names
from sea_experiments.offline import run_plan
from sea_hw_driver.core import DRIVER_SCHEMA
from sea_plant_sim.params import available_profiles

SHORTENED = {
    'spring_calibration': {'step_interval_s': 2.0, 'unload_s': 2.0},
    'open_loop_sines': {'sine_duration_s': 2.0},
    'large_force_bandwidth': {'n_cycles': 3, 'settling_s': 0.5, 'rest_s': 0.3},
    'small_force_bandwidth': {'n_cycles': 3, 'settling_s': 0.5, 'rest_s': 0.3},
    'stance_torque_tracking': {'repetitions': 3},
    'swing_torque_tracking': {},
    'zero_impedance': {'duration_s': 20.0},
    'multisine': {'periods': 3},
    'pressure_step_hold': {'hold_s': 1.0},
    'slow_triangle': {'cycles': 1},
}
AMPLITUDES = ('amplitude_law_nm_hz', 'max_amplitude_nm', 'step_nm', 'n_steps', 'moment_scale',
              'body_mass_kg', 'noise_rms_nm', 'peak_nm', 'amplitude_nm')
SPRING_MARGIN = 0.9
ANGLE_MARGIN_RAD = 0.1


def test_every_experiment_is_covered_and_no_amplitude_is_shortened():
    assert set(SHORTENED) == set(experiment_names())
    for name, params in SHORTENED.items():
        assert not set(params) & set(AMPLITUDES), name
        assert set(params) <= set(default_params(name)), name


@pytest.mark.parametrize('profile', available_profiles())
@pytest.mark.parametrize('name', experiment_names())
def test_default_completes_with_margin(name, profile):
    plan = build_plan(name, SHORTENED[name])
    plant = bench.bench_plant(profile, plan)
    limit_nm = DRIVER_SCHEMA.resolve(bench.driver_config(plant))['spring_torque_limit_nm']
    record = run_plan(plan, plant)
    assert record.status == 'completed', f'{name} on {profile}: {record.reason}'
    peak_nm = float(np.nanmax(np.abs(record.signals['spring_torque_nm'])))
    assert peak_nm <= SPRING_MARGIN * limit_nm, f'{name} on {profile}: {peak_nm:.1f} N·m'
    if plan.angle_limits_rad is not None:
        low, high = plan.angle_limits_rad
        angle = record.signals['output_angle_rad']
        assert low + ANGLE_MARGIN_RAD <= np.nanmin(angle), f'{name} on {profile}'
        assert np.nanmax(angle) <= high - ANGLE_MARGIN_RAD, f'{name} on {profile}'
