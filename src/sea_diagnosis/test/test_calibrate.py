"""Calibration: a joint fit recovers known bench parameters, writes a profile that the
plant and the diagnosis load, flags a value on its bound, and the diagnosis reports the
two gaps apart."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sea_diagnosis.calibrate import (
    CalParam,
    calibrate,
    default_parameters,
    gauss_newton_covariance,
)
from sea_diagnosis.candidates import ParamDef
from sea_diagnosis.engine import NO_CHANGE, NO_GAP, DiagnosisOptions, diagnose
from sea_diagnosis.floor import TRAINING_FLOOR_KEY, floor_of_profile, measure_floor
from sea_diagnosis.validation import Case, generate_runs
from sea_experiments.experiments import build_plan
from sea_plant_sim.params import load_profile, profile_calibration

BENCH = {'amplifier.gain_error': 0.85, 'fluid.air_fraction': 0.02}


def _healthy(seed: int, label: str = 'open_loop'):
    return _healthy_of(BENCH, seed, label)


def _healthy_of(bench: dict, seed: int, label: str = 'open_loop'):
    plans = {label: build_plan('open_loop_sines', {
        'n_sines': 2, 'sine_duration_s': 1.5, 'rest_s': 0.3, 'settle_s': 0.3,
        'amplitude_law_nm_hz': 2.0})}
    return generate_runs(Case('healthy', 'control', (), bench, 0, seed), nominal='as_built',
                         plans=plans)


@pytest.fixture(scope='module')
def runs():
    return _healthy(4)


def _two(base):
    by_name = {cp.name: cp for cp in default_parameters(base)}
    return [by_name['amplifier_gain_error'], by_name['air_fraction']]


def test_joint_fit_recovers_gain_and_air_and_writes_a_loadable_profile(runs, tmp_path):
    base = load_profile('as_built')
    cal = calibrate(runs, 'as_built', parameters=_two(base), jobs=1, fit_delay=False)
    gain = cal.estimate('amplifier_gain_error')
    air = cal.estimate('air_fraction')
    assert gain.value == pytest.approx(0.85, rel=0.02)
    assert air.value == pytest.approx(0.02, rel=0.10)
    assert gain.low is not None and gain.low < gain.value < gain.high
    assert not gain.at_bound and not air.at_bound
    before = cal.gap_before['open_loop']['overall_excess_nrmse']
    after = cal.gap_after['open_loop']['overall_excess_nrmse']
    assert after < 0.2 * before
    path = cal.write(tmp_path / 'calibrated.yaml')
    loaded = load_profile(path)
    assert loaded['amplifier.gain_error'] == pytest.approx(gain.value, rel=1e-9)
    assert loaded['fluid.air_fraction'] == pytest.approx(air.value, rel=1e-9)
    # everything not fitted is the base profile's
    assert loaded['spring.stiffness_nm_per_rad'] == base['spring.stiffness_nm_per_rad']
    section = profile_calibration(path)
    assert section['model'] == 'as_built'
    assert section['runs'][0]['label'] == 'open_loop'
    assert 'sea_diagnosis' in section['software'] and section['date_utc']
    est = {e['name']: e for e in section['estimates']}
    assert est['amplifier_gain_error']['sigma'] > 0.0


def test_value_on_a_bound_is_flagged(runs):
    """Bounds that exclude the true gain (0.85): the fit stops on the lower bound and says
    so, with the bound in the text."""
    narrow = CalParam(ParamDef('amplifier_gain_error', '-', 0.95, 1.3, 'linear', 1.0, 'gain'),
                      ('amplifier.gain_error',))
    cal = calibrate(runs, 'as_built', parameters=[narrow], jobs=1, fit_delay=False)
    e = cal.estimate('amplifier_gain_error')
    assert e.at_bound and e.value == pytest.approx(0.95, abs=1e-3)
    assert 'AT BOUND' in e.text()
    assert 'amplifier_gain_error' in cal.calibration_section()['at_bound']


def test_covariance_is_scale_free_and_conditional_on_a_held_parameter():
    """A parameter whose residual moves 1e20 times more than the others' (a stiff bristle
    switched on by the difference step) leaves the others' covariance the exact inverse
    of their block; before, its eigenvalue made every other direction look singular.  A
    parameter held at a bound is left out of the others' covariance, with its own
    conditional variance 1 / I_jj."""
    rng = np.random.default_rng(1)
    a = rng.normal(size=(50, 3))
    a[:, 1] += 0.8 * a[:, 0]  # correlated, well determined
    a[:, 2] *= 1e10
    info = a.T @ a
    cov, undetermined = gauss_newton_covariance(info)
    assert not undetermined.any()
    np.testing.assert_allclose(cov, np.linalg.inv(info), rtol=1e-6, atol=0.0)
    held = np.array([False, False, True])
    cov, undetermined = gauss_newton_covariance(info, held=held)
    assert not undetermined.any()
    np.testing.assert_allclose(cov[:2, :2], np.linalg.inv(info[:2, :2]), rtol=1e-9)
    assert cov[2, 2] == pytest.approx(1.0 / info[2, 2]) and cov[0, 2] == 0.0
    # a truly singular pair (two equal columns) and a parameter with no information
    b = np.column_stack([a[:, 0], a[:, 0], np.zeros(50)])
    cov, undetermined = gauss_newton_covariance(b.T @ b)
    assert undetermined.tolist() == [True, True, True]


def test_orifice_leakage_of_zero_is_not_present_not_at_bound(runs):
    """The bench has no turbulent leakage; its lower bound 0 is the physical 'off': the
    fit ends there and reports it as not present, not as a clipped fit."""
    base = load_profile('as_built')
    assert float(base['pump.orifice_leakage_fraction']) == 0.0
    by_name = {cp.name: cp for cp in default_parameters(base)}
    cal = calibrate(runs, 'as_built', parameters=_two(base) + [
        by_name['orifice_leakage_fraction']], jobs=1, fit_delay=False)
    e = cal.estimate('orifice_leakage_fraction')
    assert e.value <= 1e-3 * e.upper
    assert e.absent and not e.at_bound
    assert e.text().startswith('not present (0')
    section = cal.calibration_section()
    assert 'orifice_leakage_fraction' in section['not_present']
    assert 'orifice_leakage_fraction' not in section['at_bound']
    # the leak where the runs saw it is the bench's own (laminar only), and the nominal
    # point (40 bar) lies beyond these sub-bar runs
    leak = section['leakage_in_recorded_range']
    assert leak['extrapolated'] and leak['dp_pa']['max'] < 0.25 * leak['dp_pa']['nominal']
    assert leak['after_m3_per_s']['rms'] == pytest.approx(
        base.pump_leakage_m3_per_s(leak['dp_pa']['rms']), rel=0.05)


def test_pump_efficiencies_split_into_laminar_leakage_and_mechanical_efficiency():
    """eta_v and eta_m fitted apart set the total efficiency as their product."""
    from sea_diagnosis.calibrate import overrides_for

    base = load_profile('as_built')
    by_name = {cp.name: cp for cp in default_parameters(base)}
    over = overrides_for(base, [by_name['pump_volumetric_efficiency'],
                                by_name['pump_mechanical_efficiency']], [0.8, 0.7])
    assert over['pump.total_efficiency'] == pytest.approx(0.56, rel=1e-12)
    only_v = overrides_for(base, [by_name['pump_volumetric_efficiency']], [0.8])
    eta_m = base['pump.total_efficiency'] / base['pump.volumetric_efficiency']
    assert only_v['pump.total_efficiency'] == pytest.approx(0.8 * eta_m, rel=1e-12)
    assert math.isclose(by_name['extra_line_volume_m3'].pdef.upper, 2 * base.line_volume_m3)


def test_floor_is_measured_on_held_out_runs_stored_and_read_back_by_diagnose(runs, tmp_path):
    """A healthy repeat (other noise seed) held out of the fit: the floor is its residual
    against the calibrated model, stored in the profile; a diagnosis against the profile
    reads it and reports it as the gap 'model vs healthy bench'."""
    base = load_profile('as_built')
    repeat = _healthy(5)
    cal = calibrate(runs, 'as_built', parameters=_two(base), jobs=1, fit_delay=False,
                    held_out=repeat)
    assert cal.floor is not None and cal.floor.held_out
    run = cal.floor.runs['open_loop']
    assert run['experiment'] == repeat[0].experiment
    # the model is the bench's form: what is left is small, and noise is not counted
    assert cal.floor.excess_nrmse < 0.03
    assert set(run['signals_excess_nrmse']) >= {'load_cell_torque_nm', 'dp_pa'}
    path = cal.write(tmp_path / 'calibrated.yaml')
    back = floor_of_profile(path)
    assert back == cal.floor
    # the training floor: the same figures on the fitted runs, in-sample, stored beside it
    assert cal.training_floor is not None and not cal.training_floor.held_out
    assert set(cal.training_floor.runs) == {r.label for r in runs}
    assert floor_of_profile(path, TRAINING_FLOOR_KEY) == cal.training_floor
    dg = diagnose(repeat, path, options=DiagnosisOptions(jobs=1), keep_signals=False)
    assert dg.verdict == NO_GAP
    apart = dg.gaps_apart()
    assert apart['model_vs_healthy_bench']['excess_nrmse'] == pytest.approx(
        cal.floor.excess_nrmse)
    assert apart['healthy_bench_vs_today']['change_since_calibration'] == pytest.approx(
        dg.gap_before['held_out']['overall_excess_nrmse'] - cal.floor.excess_nrmse)
    # without held-out runs the fitted ones give it, flagged in-sample
    insample = calibrate(runs, 'as_built', parameters=_two(base), jobs=1, fit_delay=False)
    assert insample.floor is not None and not insample.floor.held_out


def test_a_repeat_at_both_floors_names_nothing_where_the_held_out_floor_alone_would():
    """A model that leaves a form gap on the healthy bench (``as_built`` against a bench
    with 0.85 amplifier gain and 2 % air), its floors measured on healthy runs: a repeat
    (other noise seeds) at both floors is *no change since calibration* with no step
    taken.  With the held-out floor alone, a candidate that mends that form gap is
    named on a bench that did not change (the rule's reason, ``engine.change_left``)."""
    model = load_profile('as_built')
    floor = measure_floor(_healthy(5), model)
    training_floor = measure_floor(_healthy(4), model, held_out=False)
    today = _healthy(6) + _healthy(7, 'repeat')   # the first trains, the repeat is held out
    opts = DiagnosisOptions(jobs=1, candidates=('amplifier_gain', 'entrained_air'),
                            detection_limits=False)
    assert floor.excess_nrmse > 0.1          # a form gap far above gap_tol
    dg = diagnose(today, model, options=opts, floor=floor, training_floor=training_floor,
                  keep_signals=False)
    assert dg.verdict == NO_CHANGE and not dg.selected and not dg.steps
    named = diagnose(today, model, options=opts, floor=floor, keep_signals=False)
    assert named.selected and named.verdict != NO_CHANGE


def test_presliding_released_after_the_others_recovers_the_bristle():
    """A bench whose vane seal presslides over 0.3 mrad (and whose amplifier gain is off):
    the gain is fitted first, the presliding deflection is then released from that optimum
    and both are recovered."""
    base = load_profile('as_built')
    by_name = {cp.name: cp for cp in default_parameters(base)}
    presliding = by_name['actuator_presliding_deflection_rad']
    assert presliding.refines and not by_name['amplifier_gain_error'].refines
    plans = {'open_loop': build_plan('open_loop_sines', {
        'n_sines': 2, 'sine_duration_s': 1.5, 'rest_s': 0.3, 'settle_s': 0.3,
        'amplitude_law_nm_hz': 2.0})}
    bench = {'amplifier.gain_error': 0.9, 'actuator.friction.presliding_deflection_rad': 3e-4}
    runs = generate_runs(Case('healthy', 'control', (), bench, 0, 4), nominal='as_built',
                         plans=plans)
    cal = calibrate(runs, 'as_built', parameters=[by_name['amplifier_gain_error'], presliding],
                    jobs=1, fit_delay=False)
    assert cal.estimate('amplifier_gain_error').value == pytest.approx(0.9, rel=0.02)
    fit = cal.estimate('actuator_presliding_deflection_rad')
    assert fit.value == pytest.approx(3e-4, rel=0.2)
    assert not fit.at_bound and not fit.absent


def test_spring_damping_and_hysteresis_recovered_with_the_candidates_loop_stiffness():
    """A spring with 0.8 N m s/rad of damping and a 0.12 N m Dahl loop (the load cell
    leads the deflection sensor, most at small forces): both are recovered from two
    open-loop sines, and the fitted loop has the hysteresis candidate's initial stiffness
    (4 k), so a later diagnosis of a hysteresis change starts from the same law."""
    from sea_diagnosis.calibrate import overrides_for
    from sea_diagnosis.candidates import HYSTERESIS_STIFFNESS_RATIO

    base = load_profile('as_built')
    by_name = {cp.name: cp for cp in default_parameters(base)}
    spring = [by_name['spring_damping'], by_name['spring_hysteresis']]
    k_nm_per_rad = float(base['spring.stiffness_nm_per_rad'])
    bench = {'spring.damping_nm_s_per_rad': 0.8, 'spring.hysteresis_torque_nm': 0.12,
             'spring.hysteresis_stiffness_nm_per_rad': HYSTERESIS_STIFFNESS_RATIO * k_nm_per_rad}
    runs = generate_runs(Case('healthy', 'control', (), bench, 0, 4), nominal='as_built',
                         plans={'small_force': build_plan('small_force_bandwidth', {
                             'n_cycles': 6, 'settling_s': 0.0, 'n_sines': 2,
                             'amplitude_law_nm_hz': 4.0, 'rest_s': 0.3, 'settle_s': 0.3,
                             'law': 'pd_ff', 'kp': 0.2, 'kd_s': 0.02})})
    cal = calibrate(runs, 'as_built', parameters=spring, jobs=1, fit_delay=False)
    assert cal.estimate('spring_damping').value == pytest.approx(0.8, rel=0.1)
    assert cal.estimate('spring_hysteresis').value == pytest.approx(0.12, rel=0.15)
    assert cal.params['spring.hysteresis_stiffness_nm_per_rad'] == pytest.approx(
        HYSTERESIS_STIFFNESS_RATIO * k_nm_per_rad)
    # a stiffer spring carries its loop's stiffness along, by the same rule
    over = overrides_for(base, [by_name['spring_stiffness'], by_name['spring_hysteresis']],
                         [1.25, 0.1])
    assert over['spring.hysteresis_stiffness_nm_per_rad'] == pytest.approx(
        HYSTERESIS_STIFFNESS_RATIO * 1.25 * k_nm_per_rad)


def test_pump_stribeck_velocity_recovered_beside_the_pump_friction_level():
    """A pump whose breakaway hump is 2.5 x wider and whose friction is 1.5 x higher:
    the level and the width, fitted together, are both recovered (the calibration has a
    Stribeck velocity per side)."""
    base = load_profile('as_built')
    by_name = {cp.name: cp for cp in default_parameters(base)}
    pump = [by_name['pump_friction'], by_name['pump_stribeck_velocity']]
    keys = ('pump.friction.breakaway_nm', 'pump.friction.coulomb_nm',
            'pump.friction.viscous_nm_s_per_rad')
    bench = {k: 1.5 * float(base[k]) for k in keys} | {
        'pump.friction.breakaway_velocity_rad_s':
            2.5 * float(base['pump.friction.breakaway_velocity_rad_s'])}
    runs = _healthy_of(bench, 4)
    cal = calibrate(runs, 'as_built', parameters=pump, jobs=1, fit_delay=False)
    assert cal.estimate('pump_friction').value == pytest.approx(1.5, rel=0.1)
    assert cal.estimate('pump_stribeck_velocity').value == pytest.approx(2.5, rel=0.15)
