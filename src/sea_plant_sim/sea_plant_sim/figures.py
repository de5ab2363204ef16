"""Figures that physics alone fixes, analytic and simulated (docs/thesis-comparison.md).

``python -m sea_plant_sim.figures`` prints them for the three shipped profiles.
The functions are also what the tests pin.
"""

from __future__ import annotations

import math

import numpy as np

from sea_plant_sim.dynamics import X_THO, X_THV, X_YA, X_YB
from sea_plant_sim.fluid import bulk_modulus, hose_loss_figures
from sea_plant_sim.friction import stribeck_torque
from sea_plant_sim.params import PlantParams, load_profile
from sea_plant_sim.plant import Plant

__all__ = [
    'FRICTIONLESS', 'LOSSLESS', 'accumulator_endurance_s', 'convergence_table', 'holding_point',
    'hydraulic_stiffness_nm_per_rad',
    'max_actuator_speed', 'natural_frequency_analytic', 'natural_frequency_ringdown',
    'output_per_amp_nm', 'static_holding_current', 'windup_volumes',
]

FRICTIONLESS = {
    'pump.friction.breakaway_nm': 0.0, 'pump.friction.coulomb_nm': 0.0,
    'pump.friction.viscous_nm_s_per_rad': 0.0, 'actuator.friction.breakaway_nm': 0.0,
    'actuator.friction.coulomb_nm': 0.0, 'actuator.friction.viscous_nm_s_per_rad': 0.0,
}
"""Overrides that switch every mechanical friction off."""
LOSSLESS = {**FRICTIONLESS, 'pump.volumetric_efficiency': 1.0, 'pump.total_efficiency': 1.0}
"""FRICTIONLESS plus a pump without leakage or pressure-dependent friction."""


def _beta(params: PlantParams, p_pa: float) -> float:
    v = params.values
    air = v['fluid.air_fraction']
    beta, _ = bulk_modulus(p_pa, v['fluid.liquid_bulk_modulus_pa'], air / (1.0 - air),
                           v['fluid.air_polytropic_index'], v['fluid.reference_pressure_pa'],
                           v['fluid.air_dissolution_pressure_pa'])
    return beta


def hydraulic_stiffness_nm_per_rad(params: PlantParams, p_a_pa: float | None = None,
                                   p_b_pa: float | None = None, vane_rad: float = 0.0) -> float:
    """Torsional stiffness of the two oil columns at the vane, pump locked:
    ``D_a^2 (beta_A/V_A + beta_B/V_B)``."""
    v = params.values
    p_c = v['accumulator.charge_pressure_pa']
    p_a = p_c if p_a_pa is None else p_a_pa
    p_b = p_c if p_b_pa is None else p_b_pa
    d_a = v['actuator.displacement_m3_per_rad']
    half = math.radians(v['actuator.travel_deg']) / 2.0
    v_a = params.line_volume_m3 + d_a * (half + vane_rad)
    v_b = params.line_volume_m3 + d_a * (half - vane_rad)
    return d_a * d_a * (_beta(params, p_a) / v_a + _beta(params, p_b) / v_b)


def natural_frequency_analytic(params: PlantParams) -> dict[str, float]:
    """Spring-actuator mode, output fixed, motor current zero, linearised at rest.

    Three inertias (pump side referred to the vane ``J_ps r^2``, vane ``J_v``, output
    ``J_o``) and three springs (oil columns ``k_h``, series spring ``k_s``, load cell
    ``k_lc``): the lowest eigenfrequency, and the two-mass estimate
    ``sqrt(k_eff / J_eff)`` with ``k_eff = 1/(1/k_s + 1/k_h)``.
    """
    r = params.hydraulic_ratio
    k = params.kernel
    from sea_plant_sim.params import K_JO, K_JV, K_K_LC

    j_p = params.pump_side_inertia_kgm2 * r * r
    j_v, j_o, k_lc = k[K_JV], k[K_JO], k[K_K_LC]
    k_h = hydraulic_stiffness_nm_per_rad(params)
    k_s = params['spring.stiffness_nm_per_rad']
    mass = np.diag([j_p, j_v, j_o])
    stiff = np.array([[k_h, -k_h, 0.0], [-k_h, k_h + k_s, -k_s], [0.0, -k_s, k_s + k_lc]])
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(mass, stiff)).real)
    k_eff = 1.0 / (1.0 / k_s + 1.0 / k_h)
    return {'omega_rad_s': float(math.sqrt(w2[0])), 'omega_2mass_rad_s':
            math.sqrt(k_eff / (j_p + j_v)), 'j_eff_kgm2': j_p + j_v, 'k_h_nm_per_rad': k_h,
            'k_eff_nm_per_rad': k_eff, 'omega_2_rad_s': float(math.sqrt(w2[1])),
            'omega_3_rad_s': float(math.sqrt(w2[2]))}


def natural_frequency_ringdown(params: PlantParams, preload_nm: float = 5.0,
                               duration_s: float = 20.0) -> float:
    """Free ring-down from a wound spring (amplifier disabled, so the pump side is free
    and the spring relaxes to zero torque): mean frequency (rad/s) from the zero
    crossings of the spring torque."""
    plant = Plant(params)
    x = plant.state
    defl = preload_nm / params['spring.stiffness_nm_per_rad']
    x[X_THV] = defl
    x[X_THO] = 0.0
    dp = preload_nm / params['actuator.displacement_m3_per_rad']
    p_c = params['accumulator.charge_pressure_pa']
    x[X_YA] = math.log(p_c + 0.5 * dp + 1e5)
    x[X_YB] = math.log(p_c - 0.5 * dp + 1e5)
    plant.set_state(x)
    n = int(round(duration_s / plant.control_period_s))
    _, truth = plant.run(np.zeros(n), enable=np.zeros(n))
    torque = truth[:, 9]
    t = (np.arange(n) + 1) * plant.control_period_s
    idx = np.nonzero(np.diff(np.signbit(torque)))[0]
    cross = t[idx] - torque[idx] * (t[idx + 1] - t[idx]) / (torque[idx + 1] - torque[idx])
    half_periods = np.diff(cross)
    return float(math.pi / half_periods.mean())


def static_holding_current(params: PlantParams, torque_nm: float,
                           p_low_pa: float | None = None) -> dict[str, float]:
    """Steady state of the fixed-end plant holding ``torque_nm`` (analytic).

    The vane is at rest, so ``p_A - p_B = T / D_a``; the pump turns just fast enough
    to feed the leakage out of line A; the motor torque balances the pump torque,
    its friction at that speed and the pressure-dependent friction.
    """
    v = params.values
    d_a, d_p = v['actuator.displacement_m3_per_rad'], v['pump.displacement_m3_per_rad']
    k = params.kernel
    from sea_plant_sim.params import K_K_EXT, K_K_INT, K_K_TP, K_KT, K_N, K_P_CASE

    p_low = (v['accumulator.charge_pressure_pa'] - v['check_valve.cracking_pressure_pa']
             if p_low_pa is None else p_low_pa)
    dp = torque_nm / d_a
    p_a = p_low + dp
    q_leak = (k[K_K_INT] + v['actuator.cross_leakage_m3_per_s_pa']) * dp + k[K_K_EXT] * (
        p_a - k[K_P_CASE])
    w_p = q_leak / d_p
    brk, coul, visc, wbrk = params.pump_friction_at_shaft
    t_fric = stribeck_torque(w_p, brk, coul, visc, wbrk)
    t_press = k[K_K_TP] * dp * math.tanh(w_p / (wbrk / 10.0))
    t_pump = d_p * dp + t_fric + t_press
    eta_g = v['gearbox.efficiency']
    current = t_pump / (k[K_N] * k[K_KT] * eta_g)
    return {'current_a': current, 'setpoint_v': current / v['amplifier.gain_a_per_v'],
            'dp_pa': dp, 'p_a_pa': p_a, 'pump_speed_rad_s': w_p, 'pump_torque_nm': t_pump,
            'friction_torque_nm': t_fric + t_press}


def holding_point(params: PlantParams, torque_nm: float = 75.0, settle_s: float = 30.0,
                  ) -> dict[str, float]:
    """Simulate the fixed-end plant held at the analytic holding set point.

    The set point ramps over 2 s (no overshoot to speak of), then holds; returns the
    final truth and the peak line pressure.
    """
    params = params.with_overrides({'output.mode': 'fixed'})
    plant = Plant(params)
    target = static_holding_current(params, torque_nm)['setpoint_v']
    n = int(round(settle_s / plant.control_period_s))
    t = (np.arange(n) + 1) * plant.control_period_s
    sp = target * np.clip(t / 2.0, 0.0, 1.0)
    _, truth = plant.run(sp)
    last = truth[-1]
    return {'setpoint_v': target, 'current_a': last[0], 'spring_torque_nm': last[9],
            'load_cell_torque_nm': last[10], 'p_a_pa': last[3], 'p_b_pa': last[4],
            'dp_pa': last[3] - last[4], 'pump_speed_rad_s': last[2],
            'accumulator_pa': last[11], 'peak_p_a_pa': float(truth[:, 3].max())}


def max_actuator_speed(params: PlantParams, motor_limit_rpm: float | None = None) -> float:
    """No-load vane speed when the armature voltage reaches the supply (rad/s).

    Pump friction and leakage at zero pressure are neglected (no load, no pressure);
    ``motor_limit_rpm`` caps the motor speed instead (EC60: 6000 rpm).
    """
    v = params.values
    kt = params.torque_constant_nm_per_a
    w_m = v['amplifier.supply_voltage_v'] / kt
    if motor_limit_rpm is not None:
        w_m = min(w_m, motor_limit_rpm * 2.0 * math.pi / 60.0)
    return w_m / v['gearbox.ratio'] / params.hydraulic_ratio


def windup_volumes(params: PlantParams, torque_nm: float = 75.0) -> dict[str, float]:
    """Liquid the pump must deliver into line A to raise the fixed-end torque from 0 to
    ``torque_nm``: the vane's swept volume (spring wind-up) and the compression of the
    aerated liquid in line A (line B held at the charge pressure)."""
    v = params.values
    d_a = v['actuator.displacement_m3_per_rad']
    k_s = v['spring.stiffness_nm_per_rad']
    swept = d_a * torque_nm / k_s
    p_c = v['accumulator.charge_pressure_pa']
    dp = torque_nm / d_a
    half = math.radians(v['actuator.travel_deg']) / 2.0
    vol = params.line_volume_m3 + d_a * (half + torque_nm / k_s)
    pressures = np.linspace(p_c, p_c + dp, 401)
    inv_beta = np.array([1.0 / _beta(params, q) for q in pressures])
    compression = vol * float(np.sum(0.5 * (inv_beta[1:] + inv_beta[:-1]) * np.diff(pressures)))
    return {'swept_m3': swept, 'compression_m3': compression,
            'compression_share': compression / (swept + compression)}


def accumulator_endurance_s(params: PlantParams, torque_nm: float = 75.0) -> float:
    """Seconds until the accumulator's liquid is gone through the external leakage while
    holding ``torque_nm`` (line B at the charge pressure less the cracking pressure)."""
    v = params.values
    hold = static_holding_current(params, torque_nm)
    k_ext = v['pump.external_leakage_fraction'] * params.leakage_coefficient_m3_per_s_pa
    p_b = v['accumulator.charge_pressure_pa'] - v['check_valve.cracking_pressure_pa']
    q = k_ext * (hold['p_a_pa'] + p_b - 2.0 * v['pump.case_pressure_pa'])
    return params.accumulator_initial_fluid_m3() / q if q > 0.0 else math.inf


def output_per_amp_nm(params: PlantParams) -> float:
    """Small-signal static gain of the fixed-end plant: output torque per amp,
    ``N Kt eta_g r D_p / (D_p + k_tp)`` (the pressure-dependent friction taxes every
    pascal; Coulomb friction is an offset, not a gain)."""
    d_p = params['pump.displacement_m3_per_rad']
    k_tp = params.pressure_friction_coefficient_nm_per_pa
    return (params['gearbox.ratio'] * params.torque_constant_nm_per_a
            * params['gearbox.efficiency'] * params.hydraulic_ratio * d_p / (d_p + k_tp))


def convergence_table(profile: str, overrides: dict | None = None,
                      steps: tuple[int, ...] = (1, 2, 4, 8, 16), reference: int = 128,
                      duration_s: float = 3.0) -> list[tuple[int, float, float, float]]:
    """Spring-torque error against a fine reference under a 2 Hz sine set point
    (4 V amplitude, 1 V offset, fixed end): (substeps, rms N m, max N m, max p_A Pa)."""
    n = int(round(duration_s * 1000))
    t = np.arange(n) * 1e-3
    sp = 4.0 * np.sin(2 * np.pi * 2.0 * t) + 1.0

    def run(substeps: int) -> np.ndarray:
        p = load_profile(profile, {'integrator.substeps': substeps, **(overrides or {})})
        return Plant(p).run(sp)[1]

    ref = run(reference)
    rows = []
    for s in steps:
        err = run(s) - ref
        rows.append((s, float(np.sqrt(np.mean(err[:, 9] ** 2))), float(np.abs(err[:, 9]).max()),
                     float(np.abs(err[:, 3]).max())))
    return rows


def _fmt(x: float, unit: str = '') -> str:
    return f'{x:.4g} {unit}'.strip()


def main() -> None:
    """Print the figures of every shipped profile."""
    for name in ('thesis_sim', 'as_built', 'thesis_bench'):
        p = load_profile(name)
        print(f'## {name}')
        print(f'  hydraulic ratio r = D_a/D_p = {p.hydraulic_ratio:.4g}')
        print(f'  total ratio N r = {p["gearbox.ratio"] * p.hydraulic_ratio:.4g}')
        print(f'  leakage coefficient {p.leakage_coefficient_m3_per_s_pa:.4g} m3/(s Pa)')
        print(f'  pump friction at shaft {p.pump_friction_at_shaft}')
        print(f'  k_tp {p.pressure_friction_coefficient_nm_per_pa:.4g} N m/Pa')
        a = static_holding_current(p, 75.0)
        print('  analytic hold 75 N m:', {k: _fmt(x) for k, x in a.items()})
        s = holding_point(p, 75.0)
        print('  simulated hold 75 N m:', {k: _fmt(x) for k, x in s.items()})
        i_max = p['amplifier.current_limit_a']
        kt = p.torque_constant_nm_per_a
        t_pump = i_max * kt * p['gearbox.ratio'] * p['gearbox.efficiency']
        d_p = p['pump.displacement_m3_per_rad']
        dp_max = t_pump / (d_p + p.pressure_friction_coefficient_nm_per_pa)
        print(f'  stall at {i_max} A: dp {dp_max / 1e5:.4g} bar, '
              f'torque {dp_max * p["actuator.displacement_m3_per_rad"]:.4g} N m')
        print(f'  output per amp (ideal) {kt * p["gearbox.ratio"] * p.hydraulic_ratio:.4g} N m/A'
              f', model {output_per_amp_nm(p):.4g} N m/A, '
              f'{output_per_amp_nm(p) * p["amplifier.gain_a_per_v"]:.4g} N m/V')
        print('  wind-up volumes for 75 N m:', {k: _fmt(x) for k, x in
                                                windup_volumes(p).items()})
        print(f'  accumulator endurance at 75 N m: {accumulator_endurance_s(p):.4g} s '
              f'({p.accumulator_initial_fluid_m3() * 1e6:.4g} ml)')
        nf = natural_frequency_analytic(p)
        print('  natural frequency analytic', {k: _fmt(x) for k, x in nf.items()})
        print(f'  ... in Hz {nf["omega_rad_s"] / 2 / math.pi:.4g}')
        ring = natural_frequency_ringdown(p.with_overrides(LOSSLESS))
        print(f'  ring-down (lossless) {ring:.4g} rad/s')
        print(f'  max vane speed at {p["amplifier.supply_voltage_v"]} V: '
              f'{max_actuator_speed(p):.4g} rad/s; at 6000 rpm {max_actuator_speed(p, 6000):.4g}')
        bore, length = p['lines.hose_bore_m'], p['lines.hose_length_m']
        rho, nu = p['fluid.density_kg_per_m3'], p['fluid.kinematic_viscosity_m2_per_s']
        q_gait = 6.19 * p['actuator.displacement_m3_per_rad']
        q_max = max_actuator_speed(p) * p['actuator.displacement_m3_per_rad']
        print('  hose at gait peak 6.19 rad/s:', {k: _fmt(x) for k, x in hose_loss_figures(
            q_gait, bore, length, rho, nu).items()})
        print('  hose at max speed:', {k: _fmt(x) for k, x in hose_loss_figures(
            q_max, bore, length, rho, nu).items()})
        for pr in (1.013e5, 5e5, 2.5e6):
            print(f'  beta at {pr / 1e5:.3g} bar: {_beta(p, pr) / 1e6:.4g} MPa')
        print()
    for name, over in (('thesis_sim', FRICTIONLESS), ('thesis_sim', None),
                       ('thesis_bench', None)):
        label = 'frictionless' if over else 'with friction'
        print(f'## convergence {name} {label}: substeps, rms N m, max N m, max dp_A Pa')
        for row in convergence_table(name, over):
            print('  {:>3d}  {:.3e}  {:.3e}  {:.3e}'.format(*row))


if __name__ == '__main__':
    main()
