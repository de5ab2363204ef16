"""Thesis figures of the experiments that physics fixes (docs/thesis-comparison.md,
"Experiments"), on short variants of the thesis's runs (thesis_sim).

Each test runs a few seconds of the offline bench and compares with a closed-form value:
the holding pressure and current of the calibration, the per-step error of a proportional
loop (the thesis's 0.22 N·m per step), the closed-loop gain at low frequency, the spring
mode of the closed loop (the resonance the thesis did not report) and the open-loop input
clipped by the 12 A drive (why the thesis's open-loop gain is not reproduced).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sea_bench.thesis_figures import (
    UNPROTECTED_DRIVER,
    FigureSession,
    RunSpec,
    analyze_calibration,
    analyze_sweep,
    classic_verdict,
    first_below,
    last_downward_crossing,
    static_output_ratio,
    sweep_verdict,
)
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_experiments.offline import run_plan
from sea_plant_sim.figures import FRICTIONLESS, natural_frequency_analytic, static_holding_current

ATM_PA = 101325.0
# Three 25 N·m levels held 4 s each, entered through 1 s ramps: 75 N·m from 8 to 12 s.
SHORT_STAIRCASE = {'step_nm': 25.0, 'n_steps': 3, 'step_interval_s': 4.0, 'ramp_s': 1.0,
                   'unload_s': 0.0}


@pytest.fixture(scope='module')
def session() -> FigureSession:
    return FigureSession(quick=True)


def _calibration(session: FigureSession, controller: dict | None = None):
    spec = RunSpec.make('spring_calibration', SHORT_STAIRCASE, controller)
    rec, plan, plant = session.record('thesis_sim', spec)
    assert rec.status == 'completed', rec.reason
    return analyze_calibration(rec, plan, spec), rec, plant


def test_calibration_holds_75_nm_with_the_static_pressure_and_current(session):
    cal, _, plant = _calibration(session)
    d_a = plant['actuator.displacement_m3_per_rad']
    held_nm = cal.end_value_nm                               # 74.3 N·m after a 4 s hold
    assert held_nm == pytest.approx(75.0, abs=1.0)
    # The vane is at rest: its friction is zero and D_a Δp carries the whole torque.
    assert cal.holding_dp_pa == pytest.approx(held_nm / d_a, rel=0.005)
    # Peak pressure: line B stays near the 5 bar charge (check valve 0.2 bar below it),
    # line A carries 75/D_a = 20 bar on top; the thesis's "about 21 bar" is the Δp.
    charge = plant['accumulator.charge_pressure_pa']
    assert cal.peak_pressure_a_pa == pytest.approx(charge + 75.0 / d_a, abs=1.0e5)
    assert (cal.peak_pressure_a_pa - ATM_PA) / 1e5 < 40.0     # working-pressure rating
    # Holding current: the static balance (ideal transmission + pump friction), < 11 A.
    ideal_a = held_nm / (plant['gearbox.ratio'] * plant.torque_constant_nm_per_a
                         * plant.hydraulic_ratio)
    assert cal.holding_current_a == pytest.approx(
        static_holding_current(plant, held_nm)['current_a'], rel=0.02)
    assert ideal_a < cal.holding_current_a < 11.0
    assert cal.peak_current_a < 12.0 * 0.98                   # 1 s ramps stay off the limit


def test_proportional_loop_error_grows_by_step_over_one_plus_p_r(session):
    kp = 1.1
    cal, _, plant = _calibration(session, {'kp': kp, 'ki_per_s': 0.0})
    big_r = static_output_ratio(plant)
    assert big_r == pytest.approx(19.2, rel=0.01)             # r = 20.7 taxed by eta_m
    # Static P loop: error = level / (1 + P R) plus a friction offset (the vane creeps).
    slope = np.polyfit(cal.levels_nm, cal.errors_nm, 1)[0]
    assert slope == pytest.approx(1.0 / (1.0 + kp * big_r), rel=0.05)
    assert 0.0 < cal.errors_nm[0] - 25.0 / (1.0 + kp * big_r) < 0.3
    # Per 5 N·m step that is the thesis's +0.22 N·m, and 75 N·m ends near its 71.67.
    assert 5.0 * slope == pytest.approx(0.22, abs=0.01)
    assert cal.end_value_nm == pytest.approx(71.67, abs=0.3)


def test_closed_loop_low_frequency_gain_is_p_r_over_one_plus_p_r():
    kp = 0.5
    plan = build_plan('large_force_bandwidth', {
        'f_min_hz': 0.25, 'n_sines': 1, 'amplitude_law_nm_hz': 5.0, 'n_cycles': 4,
        'settling_s': 0.0, 'rest_s': 0.5, 'law': 'pi', 'kp': kp, 'ki_per_s': 0.0})
    plant = bench.bench_plant('thesis_sim', plan)
    rec = run_plan(plan, plant)
    assert rec.status == 'completed', rec.reason
    sw = analyze_sweep(rec, plan, plant, RunSpec.make(plan.name, plan.params))
    (line,) = sw.lines
    # Quasi-static loop: output = P r X / (1 + P r X) of the reference, X the open-loop
    # spring mode's amplification 1 / (1 - (f/f_n)^2) at 0.25 Hz (1.04).
    f_n = natural_frequency_analytic(plant)['omega_rad_s'] / (2 * math.pi)
    x = 1.0 / (1.0 - (0.25 / f_n) ** 2)
    loop = kp * plant.hydraulic_ratio * x
    assert 10 ** (line.gain_db / 20) == pytest.approx(loop / (1 + loop), rel=0.02)
    assert abs(line.phase_deg) < 10.0


def test_closed_loop_spring_mode_matches_sqrt_k_one_plus_p_r_over_j():
    """The resonance of the P = 1.3 loop (no peak in the thesis): a step ring-down."""
    kp = 1.3
    plan = build_plan('spring_calibration', {'step_nm': 2.0, 'n_steps': 1,
                                             'step_interval_s': 1.5, 'ramp_s': 0.0,
                                             'unload_s': 0.0})
    plant = bench.bench_plant('thesis_sim', plan, FRICTIONLESS)
    rec = run_plan(plan, plant, controller_overrides={'kp': kp, 'ki_per_s': 0.0})
    assert rec.status == 'completed', rec.reason
    # Spring estimate: noise-free here (2^20-count sensor), unlike the load cell.
    t, y = rec.t_s, rec['spring_torque_nm']
    sel = t > 0.05
    dev = y[sel] - np.mean(y[sel])
    # Upward crossings of the mean by the ringing (interpolated), over the first 1 s.
    i = np.nonzero((dev[:-1] < 0) & (dev[1:] >= 0))[0]
    ts = t[sel][i] - dev[i] * (t[sel][i + 1] - t[sel][i]) / (dev[i + 1] - dev[i])
    ts = ts[ts < 1.0]
    assert len(ts) >= 4
    f_ring = (len(ts) - 1) / (ts[-1] - ts[0])
    nf = natural_frequency_analytic(plant)
    f_c = math.sqrt(nf['k_eff_nm_per_rad'] * (1 + kp * plant.hydraulic_ratio)
                    / nf['j_eff_kgm2']) / (2 * math.pi)
    assert f_c == pytest.approx(6.84, abs=0.05)
    assert f_ring == pytest.approx(f_c, rel=0.03)


def test_open_loop_2hz_input_is_clipped_by_the_12_a_drive():
    plan = build_plan('open_loop_sines', {'n_sines': 1, 'sine_duration_s': 4.0, 'rest_s': 0.5,
                                          'amplitude_law_nm_hz': 24.0})  # the thesis's law
    plant = bench.bench_plant('thesis_sim', plan)
    rec = run_plan(plan, plant, driver_overrides=UNPROTECTED_DRIVER)
    assert rec.status == 'completed', rec.reason
    sw = analyze_sweep(rec, plan, plant, RunSpec.make(plan.name, plan.params))
    (line,) = sw.lines
    # U = 24/2 = 12 N·m at the pump shaft needs 28 A; the drive gives 5.13 N·m at most.
    limit = 12.0 * plant.torque_constant_nm_per_a * plant['gearbox.ratio']
    a = line.input_nm
    assert a == pytest.approx(12.0, rel=1e-3)
    q = limit / a
    clipped = 2 * a / math.pi * (math.asin(q) + q * math.sqrt(1 - q * q))  # 6.33 N·m
    assert line.applied_nm == pytest.approx(clipped, rel=0.01)
    # Above the 1.29 Hz spring mode: output / applied input ≈ r / ((f/f_n)^2 - 1).
    f_n = natural_frequency_analytic(plant)['omega_rad_s'] / (2 * math.pi)
    assert line.applied_gain == pytest.approx(
        plant.hydraulic_ratio / ((2.0 / f_n) ** 2 - 1.0), rel=0.06)
    assert abs(abs(line.phase_deg) - 180.0) < 25.0               # antiphase above the mode
    # Per commanded U the gain is about twice the thesis's 3.83 (7.6), and the unprotected
    # spring torque exceeds the driver's 85 N·m cut-off.
    assert 10 ** (line.gain_db / 20) > 1.5 * 3.83
    assert sw.peak_spring_nm > 85.0


def test_crossing_helpers_interpolate_in_log_frequency():
    f = np.array([1.0, 10.0, 100.0])
    g = np.array([2.0, 1.0, -1.0])
    assert last_downward_crossing(f, g) == pytest.approx(math.sqrt(1000.0))
    assert first_below(f, g, 0.0) == pytest.approx(math.sqrt(1000.0))
    assert last_downward_crossing(f, -np.abs(g)) is None
    assert first_below(f, g, -5.0) is None



def test_large_force_sweep_at_the_drive_limit_is_not_measured():
    """The main job's case: 24/f N·m at 1-4 Hz through P = 1.3, I = 0.3.  The 4 Hz line
    rings at +8 dB with the 12 A drive clipped most of the time: the first -3 dB crossing
    (the old verdict) says PASS; the line criteria say NOT MEASURED (saturated)."""
    plan = build_plan('large_force_bandwidth', {'n_sines': 4, 'n_cycles': 8,
                                                'settling_s': 0.0, 'rest_s': 0.5})
    plant = bench.bench_plant('thesis_sim', plan)
    rec = run_plan(plan, plant)
    assert rec.status == 'completed', rec.reason
    sw = analyze_sweep(rec, plan, plant, RunSpec.make(plan.name, plan.params))
    assert classic_verdict(sw, 4.0) == 'PASS'
    v = sweep_verdict(sw, 'large')
    assert v.label == 'NOT MEASURED (saturated)'
    line4 = sw.line(4.0)
    assert line4.gain_db > 3.0
    # The driver's clip (applied motor torque at 12 A x K_t) and the plant's amplifier
    # current at its limit tell the same story: most of the 4 Hz line.
    (check4,) = [c for c in v.checks if c.frequency_hz == 4.0]
    assert check4.saturated and check4.saturated_pct > 50.0
    assert check4.saturated_pct == pytest.approx(line4.current_limited_pct, abs=15.0)
    assert [c.saturated for c in v.checks[:2]] == [False, False]
