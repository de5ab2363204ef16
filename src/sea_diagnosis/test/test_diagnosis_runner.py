"""The compiled re-simulation reproduces the offline runner; the delay and noise switches."""

from __future__ import annotations

import numpy as np
import pytest

from sea_diagnosis.data import from_record, model_for, setup_from_plan
from sea_diagnosis.errors import DiagnosisError
from sea_diagnosis.runner import simulate
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_experiments.offline import run_plan

SIGNALS = ('motor_command_nm', 'motor_current_a', 'pressure_a_pa', 'pressure_b_pa',
           'actuator_angle_rad', 'spring_torque_nm', 'load_cell_torque_nm', 'output_angle_rad')

PLANS = {
    'open_loop': ('open_loop_sines', {'n_sines': 2, 'sine_duration_s': 1.0, 'rest_s': 0.3,
                                      'settle_s': 0.2, 'amplitude_law_nm_hz': 2.0}),
    'pi': ('large_force_bandwidth', {'n_cycles': 4, 'settling_s': 0.0, 'n_sines': 2,
                                     'f_min_hz': 2.0, 'f_step_hz': 2.0, 'rest_s': 0.3,
                                     'settle_s': 0.2}),
    'pd_ff': ('small_force_bandwidth', {'n_cycles': 4, 'settling_s': 0.0, 'n_sines': 2,
                                        'rest_s': 0.3, 'settle_s': 0.2, 'law': 'pd_ff',
                                        'kp': 0.2, 'kd_s': 0.02}),
    'pendulum': ('zero_impedance', {'duration_s': 1.5, 'settle_s': 0.2}),
}


@pytest.mark.parametrize('key', list(PLANS))
def test_compiled_loop_matches_offline_runner(key: str) -> None:
    """Same plan, same plant, noise on: every calibrated signal as run_plan gives it."""
    name, params = PLANS[key]
    plan = build_plan(name, params)
    plant = bench.bench_plant('thesis_bench', plan)
    record = run_plan(plan, plant)
    run = from_record(record)
    sim = simulate(run.setup, model_for(run, load_thesis_bench()), noise=True)
    for sig in SIGNALS:
        scale = max(1.0, float(np.max(np.abs(record[sig]))))
        assert np.max(np.abs(sim[sig] - record[sig])) <= 1e-9 * scale, sig


def load_thesis_bench():
    from sea_plant_sim.params import load_profile
    return load_profile('thesis_bench')


def test_delay_shifts_the_set_point_by_whole_periods() -> None:
    """Open loop: the applied set point is the undelayed one, N periods later."""
    plan = build_plan(*PLANS['open_loop'])
    plant = bench.bench_plant('as_built', plan)
    setup = setup_from_plan(plan, bench.driver_config(plant), bench.controller_config(plant))
    base = simulate(setup, plant)
    late = simulate(setup, plant, delay_periods=7)
    assert np.array_equal(late['setpoint_v'][7:], base['setpoint_v'][:-7])
    assert np.all(late['setpoint_v'][:7] == 0.0)
    # the plant sees the same input 7 ms later: the response shifts by 7 periods (to the
    # numerical drift of a plant at rest, ~1e-21 N·m, over 7 periods)
    lc_late, lc_base = late['load_cell_torque_nm'][7:], base['load_cell_torque_nm'][:-7]
    assert np.max(np.abs(lc_late - lc_base)) <= 1e-3 * np.max(np.abs(lc_base))
    # ... and differs from the undelayed response by far more than that
    assert np.max(np.abs(late['load_cell_torque_nm'] - base['load_cell_torque_nm'])) > (
        0.02 * np.max(np.abs(lc_base)))
    with pytest.raises(DiagnosisError, match='delay_periods'):
        simulate(setup, plant, delay_periods=-1)


def test_noise_off_gives_the_expected_signal() -> None:
    """Without noise the settle segment is exactly at rest; with noise it scatters by the
    load cell's 2 mV (0.037 N·m at 0.02 V/N and 0.37 m)."""
    plan = build_plan(*PLANS['open_loop'])
    plant = bench.bench_plant('as_built', plan)
    setup = setup_from_plan(plan, bench.driver_config(plant), bench.controller_config(plant))
    quiet = simulate(setup, plant)['load_cell_torque_nm'][:150]
    noisy = simulate(setup, plant, noise=True)['load_cell_torque_nm'][:150]
    assert np.max(np.abs(quiet)) < 1e-12
    assert np.std(noisy) == pytest.approx(0.002 / 0.02 * 0.37, rel=0.2)


def test_recorded_node_descriptions_configure_the_same_run() -> None:
    """A graph bag records the nodes' descriptions: the node's own keys (enabled, timeouts)
    and the old controller name rate_hz do not change the re-simulation."""
    plan = build_plan(*PLANS['pi'])
    plant = bench.bench_plant('as_built', plan)
    driver, controller = bench.driver_config(plant), bench.controller_config(plant)
    setup = setup_from_plan(plan, driver, controller, n=400)
    recorded = setup_from_plan(plan, {**driver, 'answer_timeout_s': 0.25},
                               {**controller, 'enabled': True, 'rate_hz': 1000.0}, n=400)
    assert recorded.key == setup.key
    np.testing.assert_array_equal(simulate(recorded, plant)['motor_command_nm'],
                                  simulate(setup, plant)['motor_command_nm'])


def test_compiled_loop_carries_the_sensor_play_as_the_offline_runner() -> None:
    """Closed loop on the spring torque with a rotation-sensor play of 0.02 rad (3.2 N·m): the
    compiled loop keeps the play's reading as the plant object does (every calibrated
    signal as run_plan gives it), and the play changes the run (the model without it
    reads the spring torque two counts or more off)."""
    from sea_plant_sim.params import load_profile

    over = {'sensors.spring_encoder_play_rad': 0.02}
    plan = build_plan(*PLANS['pd_ff'])
    record = run_plan(plan, bench.bench_plant('thesis_bench', plan, over))
    run = from_record(record)
    sim = simulate(run.setup, model_for(run, load_profile('thesis_bench', over)), noise=True)
    for sig in SIGNALS:
        scale = max(1.0, float(np.max(np.abs(record[sig]))))
        assert np.max(np.abs(sim[sig] - record[sig])) <= 1e-9 * scale, sig
    without = simulate(run.setup, model_for(run, load_thesis_bench()), noise=True)
    assert np.max(np.abs(without['spring_torque_nm'] - record['spring_torque_nm'])) >= 2.0
