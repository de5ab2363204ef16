"""Mechanics: natural frequency, energy, end stops, amplifier, friction, pendulum."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from sea_plant_sim import dynamics as dyn
from sea_plant_sim.figures import (
    FRICTIONLESS,
    LOSSLESS,
    natural_frequency_analytic,
    natural_frequency_ringdown,
)
from sea_plant_sim.fluid import specific_volume
from sea_plant_sim.friction import stribeck, stribeck_torque
from sea_plant_sim.params import K_JO, K_JV, K_K_LC, K_MGL, K_V_LINE, load_profile
from sea_plant_sim.plant import Plant
from sea_plant_sim.winter import shank_parameters


@pytest.mark.parametrize('profile', ['thesis_sim', 'as_built'])
def test_spring_actuator_natural_frequency(profile):
    """Free ring-down (friction and pump losses off, amplifier off, output fixed) against
    the linearised three-inertia model; the two-mass estimate sqrt(k_eff/J_eff) with
    J_eff = J_m N^2 r^2 + ... and k_eff = k_s in series with the oil columns."""
    p = load_profile(profile, LOSSLESS)
    ana = natural_frequency_analytic(p)
    r = p.hydraulic_ratio
    j_eff = (1.21e-4 * 64 + p['pump.rotor_inertia_kgm2']) * r ** 2 + p['actuator.inertia_kgm2']
    assert ana['j_eff_kgm2'] == pytest.approx(j_eff)
    assert ana['k_eff_nm_per_rad'] < p['spring.stiffness_nm_per_rad']
    assert ana['omega_2mass_rad_s'] == pytest.approx(ana['omega_rad_s'], rel=2e-3)
    ring = natural_frequency_ringdown(p)
    assert ring == pytest.approx(ana['omega_rad_s'], rel=0.005)
    if profile == 'thesis_sim':
        assert ana['omega_rad_s'] == pytest.approx(8.13, abs=0.05)  # 1.29 Hz


def _hydraulic_energy(p_pa, vol_m3, params, p_ref):
    """Stored compression energy (exergy against p_ref) of the mixture in a volume at p:
    m (u(p) - u(p_ref) + p_ref (v(p) - v(p_ref))) >= 0, with u = integral of q (-dv/dq) dq
    per unit reference liquid volume, in closed form for isothermal air:
    -(q + beta_L) e(q) + R p0 ln q.  (The p_ref v terms add p_ref (V_A + V_B) - const,
    which does not change in a closed circuit.)"""
    v = params.values
    air = v['fluid.air_fraction']
    beta_l, p0 = v['fluid.liquid_bulk_modulus_pa'], v['fluid.reference_pressure_pa']
    ratio = air / (1 - air)

    def u(q):
        return -(q + beta_l) * math.exp(-(q - p0) / beta_l) + ratio * p0 * math.log(q)

    v_p = specific_volume(p_pa, beta_l, ratio, 1.0, p0, 0.0)
    v_ref = specific_volume(p_ref, beta_l, ratio, 1.0, p0, 0.0)
    return vol_m3 / v_p * (u(p_pa) - u(p_ref) + p_ref * (v_p - v_ref))


def _stored_energy(plant, params):
    x = plant.state
    k = params.kernel
    tr = plant.truth()
    j_ps = params.pump_side_inertia_kgm2
    kin = 0.5 * (j_ps * x[dyn.X_WP] ** 2 + k[K_JV] * x[dyn.X_WV] ** 2
                 + k[K_JO] * x[dyn.X_WO] ** 2)
    defl = x[dyn.X_THV] - x[dyn.X_THO]
    tho = x[dyn.X_THO]
    pot = (0.5 * params['spring.stiffness_nm_per_rad'] * defl ** 2
           + 0.5 * k[K_K_LC] * tho ** 2 + k[K_MGL] * (1 - math.cos(tho))
           + 0.5 * params['output.knee_stiffness_nm_per_rad'] * tho ** 2)
    half = math.radians(params['actuator.travel_deg']) / 2
    d_a = params['actuator.displacement_m3_per_rad']
    p_ref = params['accumulator.charge_pressure_pa'] + 2e5
    hyd = (_hydraulic_energy(tr['pressure_a_pa'], k[K_V_LINE] + d_a * (half + x[dyn.X_THV]),
                             params, p_ref)
           + _hydraulic_energy(tr['pressure_b_pa'], k[K_V_LINE] + d_a * (half - x[dyn.X_THV]),
                               params, p_ref))
    return kin + pot + hyd


@pytest.mark.parametrize('overrides', [FRICTIONLESS, {}], ids=['frictionless', 'friction'])
def test_no_energy_created_with_zero_input(overrides):
    """From a wound spring and pressurised lines, amplifier off, no external leakage:
    kinetic + elastic + gravity + compression energy never rises."""
    params = load_profile('thesis_sim', {'pump.external_leakage_fraction': 0.0, **overrides})
    plant = Plant(params)
    x = plant.state
    preload = 15.0
    x[dyn.X_THV] = preload / 225.0
    dp = preload / 3.75e-5
    mean = params['accumulator.charge_pressure_pa'] + 2e5
    x[dyn.X_YA] = math.log(mean + dp / 2)
    x[dyn.X_YB] = math.log(mean - dp / 2)
    plant.set_state(x)
    energies = [_stored_energy(plant, params)]
    for _ in range(60):
        plant.run(np.zeros(50), enable=np.zeros(50))
        energies.append(_stored_energy(plant, params))
    e = np.array(energies)
    assert e[0] > 0.4  # 0.5 k d^2 = 0.5 J plus compression energy
    assert np.max(np.diff(e)) < 2e-3 * e[0]
    assert e.max() < e[0] * (1 + 2e-3)
    assert e[-1] < 0.9 * e[0]  # leakage, friction and damping dissipate


@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_end_stops_hold(sign):
    """Free pendulum driven hard: the vane runs into its stop at +-135 deg and stays."""
    p = load_profile('thesis_sim', {'output.mode': 'pendulum'})
    plant = Plant(p)
    _, truth = plant.run(np.full(6000, sign * 2.0))
    half = math.radians(135.0)
    vane = sign * truth[:, 5]
    # the impact compresses the stop (and the oil columns behind the reflected inertia)
    assert half < vane.max() < half + 1e-2
    assert abs(truth[-1, 6]) < 1e-3
    # at rest on the stop: it carries the vane torque minus the spring torque
    stop_nm = sign * (truth[-1, 12] - truth[-1, 9])
    assert stop_nm > 0.0
    assert vane[-1] - half == pytest.approx(stop_nm / 1e5, rel=0.02)


def test_current_loop_first_order_and_disable():
    p = load_profile('thesis_sim', {'integrator.substeps': 1})
    plant = Plant(p, control_period_s=1e-5)
    i_cmd = 5.0 * 1.2
    cur = [plant.step(5.0, True) and plant.truth()['motor_current_a'] for _ in range(40)]
    t = np.arange(1, 41) * 1e-5
    w_c = 2 * math.pi * 2000.0
    np.testing.assert_allclose(cur, i_cmd * (1 - np.exp(-w_c * t)), rtol=0.01, atol=0.01)
    # the set point clips at the current limit
    for _ in range(100):
        plant.step(50.0, True)
    assert plant.truth()['motor_current_a'] == pytest.approx(12.0, rel=1e-4)
    # disabled: the bridge is off, the current falls within L I / V_s ~ 15 us
    for _ in range(10):
        plant.step(5.0, False)
    assert abs(plant.truth()['motor_current_a']) < 0.01 * 12.0


def test_armature_voltage_clip_law():
    """Near the no-load speed the loop runs out of supply voltage: L di/dt = V_s - R i - Ke w."""
    p = load_profile('thesis_sim')
    k = p.kernel
    x = np.zeros(dyn.NX)
    dyn.initial_state(k, x)
    x[dyn.X_WP] = 100.0  # motor 800 rad/s, back-EMF 42.8 V
    x[dyn.X_I] = 2.0
    u = np.zeros(dyn.NU)
    u[dyn.U_ICMD], u[dyn.U_EN] = 10.0, 1.0
    f = np.zeros(dyn.NX)
    jm = np.zeros((dyn.NX, dyn.NX))
    dyn.rhs(x, u, k, f, jm, True)
    ke = p.torque_constant_nm_per_a
    assert f[dyn.X_I] == pytest.approx((48.0 - 0.128 * 2.0 - ke * 800.0) / 0.062e-3)
    x[dyn.X_WP] = 0.0
    dyn.rhs(x, u, k, f, jm, True)
    assert f[dyn.X_I] == pytest.approx(2 * math.pi * 2000.0 * (10.0 - 2.0))


def test_stribeck_law():
    """Simscape form: odd, continuous at 0, peak T_brk (+ f w_brk) near w_brk, Coulomb
    plus viscous at speed; the analytic slope matches."""
    t = [stribeck_torque(w, 3.1, 1.3, 1.0, 0.1) for w in (-1e-9, 0.0, 1e-9)]
    assert t[1] == 0.0 and abs(t[0]) < 1e-6 and t[0] == -t[2]
    peak = max(stribeck_torque(w, 3.1, 1.3, 1.0, 0.1) for w in np.linspace(0.01, 0.5, 2000))
    assert peak == pytest.approx(3.1 + 0.1, abs=0.02)
    assert stribeck_torque(5.0, 3.1, 1.3, 1.0, 0.1) == pytest.approx(1.3 + 5.0, rel=1e-6)
    a = math.sqrt(2 * math.e) * 1.8
    for w in (-0.3, -0.05, 0.0, 0.02, 0.1, 0.4):
        _, slope = stribeck(w, a, 1.3, 1.0, 0.1 * math.sqrt(2), 0.01)
        h = 1e-7
        num = (stribeck_torque(w + h, 3.1, 1.3, 1.0, 0.1)
               - stribeck_torque(w - h, 3.1, 1.3, 1.0, 0.1)) / (2 * h)
        assert slope == pytest.approx(num, rel=1e-5, abs=1e-6)


@pytest.mark.parametrize('presliding_rad', [0.0, 2e-4])
def test_jacobian_matches_finite_differences(presliding_rad):
    p = load_profile('thesis_bench', {'spring.hysteresis_torque_nm': 0.5,
                                      'spring.hysteresis_stiffness_nm_per_rad': 300.0,
                                      'spring.softening_per_rad': 0.3,
                                      'output.mode': 'pendulum',
                                      'actuator.friction.presliding_deflection_rad':
                                          presliding_rad})
    k = p.kernel
    rng = np.random.default_rng(3)
    x0 = np.zeros(dyn.NX)
    dyn.initial_state(k, x0)
    for _ in range(5):
        x = x0 + rng.normal(size=dyn.NX) * np.array(
            [2, 1, 3, 0.3, 0.3, 0.3, 1.0, 0.2, 0.5, 1e-5, 0.2, 1.0, 5.0])
        u = np.array([rng.normal() * 5, 1.0, rng.normal(), 10.0, 100.0])
        f = np.zeros(dyn.NX)
        jm = np.zeros((dyn.NX, dyn.NX))
        dyn.rhs(x, u, k, f, jm, True)
        exact = np.zeros_like(jm)
        for j in range(dyn.NX):
            h = 1e-6 * max(1.0, abs(x[j])) if j != dyn.X_VACC else 1e-12
            xp, xm = x.copy(), x.copy()
            xp[j] += h
            xm[j] -= h
            fp, fm = np.zeros(dyn.NX), np.zeros(dyn.NX)
            dyn.rhs(xp, u, k, fp, np.zeros_like(jm), False)
            dyn.rhs(xm, u, k, fm, np.zeros_like(jm), False)
            exact[:, j] = (fp - fm) / (2 * h)
        # the friction slopes on the diagonal use max(tangent, secant) by design
        mask = np.ones_like(jm, dtype=bool)
        mask[dyn.X_WP, dyn.X_WP] = mask[dyn.X_WV, dyn.X_WV] = False
        if presliding_rad > 0.0:
            mask[dyn.X_FV, dyn.X_WV] = False  # the lagged hump's slope, likewise
        scale = np.abs(exact) + 1e-6 * np.abs(exact).max(axis=1, keepdims=True) + 1e-9
        assert np.all((np.abs(jm - exact) / scale)[mask] < 1e-3)


def test_pendulum_static_balance_gravity_knee_grf():
    """Free pendulum, friction off, motor at zero current, heavy knee damping: the
    output settles where m g l_c sin a + k_knee a + l sin a F_v = T_ext + l cos a F_h
    (eqs. 5.1-5.3), with Winter's shank for 75 kg / 1.75 m, and the load cell reads
    the external torque with the output's sign convention."""
    p = load_profile('thesis_sim', {**FRICTIONLESS, 'output.mode': 'pendulum',
                                    'output.knee_damping_nm_s_per_rad': 20.0})
    shank = shank_parameters(75.0, 1.75)
    mgl = 9.81 * (shank.mass_kg * shank.com_from_knee_m + 0.3 * 0.15)
    assert p.kernel[K_MGL] == pytest.approx(mgl)
    t_ext, f_h, f_v = 2.0, 5.0, 20.0
    length = shank.length_m

    def balance(a):
        return (t_ext + length * math.cos(a) * f_h - mgl * math.sin(a) - 3.4 * a
                - length * math.sin(a) * f_v)

    a_eq = brentq(balance, 0.0, 1.5)
    plant = Plant(p)
    n = 40000
    _, truth = plant.run(np.zeros(n), external_torque_nm=np.full(n, t_ext),
                         grf_horizontal_n=np.full(n, f_h), grf_vertical_n=np.full(n, f_v))
    assert truth[-1, 7] == pytest.approx(a_eq, rel=2e-3)
    assert abs(truth[-1, 9]) < 0.02  # nothing left in the spring
    assert truth[-1, 10] == -t_ext


def test_printed_spring_softening_and_hysteresis():
    """Softening law T = k d (1 - c |d|) under a slow ramp, and a Dahl loop whose
    loading and unloading branches sit ~2 z_max apart at the same deflection."""
    soft = load_profile('thesis_sim', {'spring.softening_per_rad': 0.5,
                                       'spring.damping_nm_s_per_rad': 0.0})
    plant = Plant(soft)
    _, truth = plant.run(np.linspace(0.0, 6.0, 20000))
    defl = truth[:, 5] - truth[:, 7]
    law = 225.0 * defl * (1 - 0.5 * np.abs(defl))
    np.testing.assert_allclose(truth[:, 9], law, atol=0.02)
    assert defl.max() > 0.2  # well into the softening
    hyst = load_profile('thesis_sim', {'spring.hysteresis_torque_nm': 1.0,
                                       'spring.hysteresis_stiffness_nm_per_rad': 5000.0,
                                       'spring.damping_nm_s_per_rad': 0.0})
    plant = Plant(hyst)
    n = 8000
    sp = np.concatenate([np.linspace(0, 4, n), np.linspace(4, 0, n)])
    _, truth = plant.run(sp)
    defl = truth[:, 5] - truth[:, 7]
    elastic = 225.0 * defl
    up = truth[n // 4:n // 2, 9] - elastic[n // 4:n // 2]
    down = truth[n + n // 4:n + n // 2, 9] - elastic[n + n // 4:n + n // 2]
    assert up.mean() == pytest.approx(1.0, abs=0.05)
    assert down.mean() == pytest.approx(-1.0, abs=0.05)


def test_gearbox_efficiency_taxes_the_holding_current():
    from sea_plant_sim.figures import holding_point, static_holding_current

    p = load_profile('thesis_sim', {'gearbox.efficiency': 0.9})
    hold = holding_point(p, 50.0, settle_s=20.0)
    assert hold['spring_torque_nm'] == pytest.approx(50.0, abs=0.1)
    ideal = static_holding_current(load_profile('thesis_sim'), 50.0)['current_a']
    assert hold['current_a'] == pytest.approx(ideal / 0.9, rel=2e-3)
