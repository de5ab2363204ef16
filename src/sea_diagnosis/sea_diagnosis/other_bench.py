"""A second, independent bench model: other effect laws than the plant and the candidates.

The validation harness needs benches that are *not* the diagnosis model plus one
candidate.  This module is written from the thesis (*Design of a hydraulic transmission
system with series elastic element for a knee joint gait training application*) and its
component sizes only; it imports no physics of ``sea_plant_sim`` (only the ``as_built``
profile's *sizes*, read as numbers) and no candidate code.  Its laws differ in form from
the plant's:

* **friction** (pump shaft and vane): LuGre, a bristle state ``z`` with presliding
  stiffness ``sigma0``, micro-damping ``sigma1``, viscous ``sigma2`` and the Stribeck curve
  ``g(v) = Fc + (Fs - Fc) exp(-(v/vs)^2)``; the pump's Coulomb and breakaway levels grow
  with the pressure difference (``mu D_p |dp|``: its mechanical efficiency);
* **leakage** across the pump: laminar ``C_lam dp`` plus orifice-like
  ``C_turb dp / sqrt(|dp| + p_t)`` (the square-root law, smoothed near zero); laminar
  external leakage of each line to the case; laminar cross-port leakage of the vane;
* **air**: free air, a volume fraction ``alpha`` of the line at the reference pressure,
  compressed polytropically (index ``n``); above ``p_dissolve`` it dissolves (equilibrium
  fraction ``alpha0 / (1 + ((p - p_d)/w)^2)``) with time constant ``tau_dissolve`` and
  comes back out below it with ``tau_release``;
* **lines**: one volume per line (pump port, hose, vane chamber), whose compliance is the
  liquid's, the hose wall's (``beta_hose``: a rubber section is a hose compliance) and the
  air's; check valves from the accumulator refill a line below the charge pressure;
* **spring**: softening ``k d_s tanh(d/d_s)``, Dahl hysteresis ``h`` (``dh = sigma_h dd
  (1 - sign(dd) h / h_max)``), damping; **backlash** of the spring coupling: a dead zone of
  ``backlash_rad`` in the deflection that carries torque;
* **sensors**: the spring's rotation sensor reads through a **dead band** (the reading
  moves only when the deflection leaves a band of ``deadband_rad`` around it), then its
  counts; encoders, load cell (the coupling torque through the lever), pressure
  transducers, current monitor with Gaussian noise;
* **amplifier**: a current loop of first order (bandwidth), gain error, current clip.

Mechanics and lines are integrated with a fixed-step semi-implicit Euler scheme (velocities
first, then angles and pressures with the new velocities), ``substeps`` steps per control
period; the LuGre bristle state is advanced exactly for the step's velocity.  The bench sits
behind the project's own ``DriverCore`` and controller through the raw channels:
:class:`OtherBench` has the interface of :class:`sea_plant_sim.plant.Plant` that
:func:`sea_experiments.offline.run_plan` drives (``reset``, ``sample``, ``step``,
``truth_vector``, ``time_s``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numba as nb
import numpy as np

from sea_msgs_py import contract
from sea_plant_sim.params import PlantParams

__all__ = ['HEALTHY_DEFAULT', 'HEALTHY_VARIANTS', 'BenchSpec', 'OtherBench', 'healthy_spec',
           'static_spring_torque_nm', 'steady_leakage_m3_per_s']

P_ATM_PA = 101325.0


@dataclass(frozen=True)
class BenchSpec:
    """Every number of the emulated bench (SI units; defaults: the healthy bench).

    Sizes come from :func:`healthy_spec` (the ``as_built`` profile's components); the
    effect laws' parameters are this bench's own.
    """

    # drive
    gear_ratio: float = 8.0
    torque_constant_nm_per_a: float = 0.0535
    amplifier_gain_a_per_v: float = 1.2
    amplifier_gain_factor: float = 1.0          # true gain / nominal gain
    current_limit_a: float = 12.0
    current_loop_bandwidth_hz: float = 1500.0
    inertia_pump_side_kgm2: float = 7.8e-3      # N^2 J_motor + J_pump at the pump shaft
    # transmission
    pump_displacement_m3_per_rad: float = 2.55e-6
    actuator_displacement_m3_per_rad: float = 1.106e-4
    line_volume_m3: float = 3.0e-4              # per line at mid travel
    hose_volume_m3: float = 2.83e-5             # per line (part of line_volume_m3)
    liquid_bulk_modulus_pa: float = 2.8e9
    hose_bulk_modulus_pa: float = 2.0e10        # wall compliance of the hose volume
    # air
    air_fraction: float = 0.004                 # free air at the reference pressure
    air_polytropic_index: float = 1.2
    air_dissolve_pressure_pa: float = 30e5
    air_dissolve_width_pa: float = 10e5
    air_tau_dissolve_s: float = 0.3
    air_tau_release_s: float = 2.0
    # refill
    charge_pressure_pa: float = 5.0e5
    check_conductance_m3_per_s_pa: float = 3e-9
    check_cracking_pa: float = 2.0e4
    vapour_pressure_pa: float = 2000.0
    # leakage
    leak_laminar_m3_per_s_pa: float = 5.8e-12
    leak_turbulent_m3_per_s_sqrtpa: float = 7.7e-9
    leak_transition_pa: float = 1.0e4
    leak_external_m3_per_s_pa: float = 2.0e-13
    vane_leak_m3_per_s_pa: float = 1.0e-13
    # pump friction (pump shaft): LuGre + pressure-dependent levels
    pump_coulomb_nm: float = 0.035
    pump_static_nm: float = 0.06
    pump_stribeck_rad_s: float = 3.0
    pump_sigma0_nm_per_rad: float = 60.0
    pump_sigma1_nm_s_per_rad: float = 0.4
    pump_viscous_nm_s_per_rad: float = 6e-4
    pump_pressure_friction: float = 0.06        # extra Coulomb / (D_p |dp|)
    # vane friction: LuGre
    vane_coulomb_nm: float = 1.5
    vane_static_nm: float = 2.6
    vane_stribeck_rad_s: float = 0.08
    vane_sigma0_nm_per_rad: float = 2.0e4
    vane_sigma1_nm_s_per_rad: float = 6.0
    vane_viscous_nm_s_per_rad: float = 0.8
    vane_inertia_kgm2: float = 2.0e-3
    # spring
    spring_stiffness_nm_per_rad: float = 160.0
    spring_softening_rad: float = 2.0           # d_s of k d_s tanh(d/d_s)
    spring_damping_nm_s_per_rad: float = 0.3
    spring_dahl_max_nm: float = 0.1
    spring_dahl_stiffness_nm_per_rad: float = 640.0
    backlash_rad: float = 0.0
    # output
    output_fixed: bool = True
    output_inertia_kgm2: float = 0.19
    output_gravity_nm: float = 6.8              # m g l_c of the pendulum
    output_damping_nm_s_per_rad: float = 0.01
    # sensors
    motor_counts_per_rev: float = 8192.0
    spring_counts_per_rev: float = 1048576.0
    output_counts_per_rev: float = 4096.0
    spring_deadband_rad: float = 0.0
    load_cell_v_per_n: float = 0.02
    load_cell_lever_m: float = 0.37
    load_cell_noise_v: float = 0.002
    pressure_v_per_pa: float = 10.0 / 6.0e6
    pressure_noise_v: float = 0.005
    current_monitor_v_per_a: float = 1.0 / 1.2
    current_monitor_noise_v: float = 0.005
    seed: int = 0
    substeps: int = 40

    def with_changes(self, **changes: Any) -> BenchSpec:
        """A copy with some fields changed (unknown names are an error)."""
        known = {f.name for f in fields(self)}
        bad = sorted(set(changes) - known)
        if bad:
            raise ValueError(f'unknown bench field {bad[0]!r}')
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


_VECTOR_FIELDS = tuple(f.name for f in fields(BenchSpec))
_I = {name: i for i, name in enumerate(_VECTOR_FIELDS)}
# indices into the parameter vector (compile-time constants for the kernel)
P_N, P_KT, P_GAIN, P_GAINF, P_ILIM, P_IBW, P_JP = (_I[n] for n in (
    'gear_ratio', 'torque_constant_nm_per_a', 'amplifier_gain_a_per_v', 'amplifier_gain_factor',
    'current_limit_a', 'current_loop_bandwidth_hz', 'inertia_pump_side_kgm2'))
P_DP, P_DA, P_V0, P_VH, P_BL, P_BH = (_I[n] for n in (
    'pump_displacement_m3_per_rad', 'actuator_displacement_m3_per_rad', 'line_volume_m3',
    'hose_volume_m3', 'liquid_bulk_modulus_pa', 'hose_bulk_modulus_pa'))
P_A0, P_AN, P_APD, P_APW, P_ATD, P_ATR = (_I[n] for n in (
    'air_fraction', 'air_polytropic_index', 'air_dissolve_pressure_pa', 'air_dissolve_width_pa',
    'air_tau_dissolve_s', 'air_tau_release_s'))
P_PC, P_GCV, P_PCR, P_PV = (_I[n] for n in (
    'charge_pressure_pa', 'check_conductance_m3_per_s_pa', 'check_cracking_pa',
    'vapour_pressure_pa'))
P_LL, P_LT, P_LPT, P_LE, P_LV = (_I[n] for n in (
    'leak_laminar_m3_per_s_pa', 'leak_turbulent_m3_per_s_sqrtpa', 'leak_transition_pa',
    'leak_external_m3_per_s_pa', 'vane_leak_m3_per_s_pa'))
P_PFC, P_PFS, P_PVS, P_PS0, P_PS1, P_PS2, P_PMU = (_I[n] for n in (
    'pump_coulomb_nm', 'pump_static_nm', 'pump_stribeck_rad_s', 'pump_sigma0_nm_per_rad',
    'pump_sigma1_nm_s_per_rad', 'pump_viscous_nm_s_per_rad', 'pump_pressure_friction'))
P_VFC, P_VFS, P_VVS, P_VS0, P_VS1, P_VS2, P_JV = (_I[n] for n in (
    'vane_coulomb_nm', 'vane_static_nm', 'vane_stribeck_rad_s', 'vane_sigma0_nm_per_rad',
    'vane_sigma1_nm_s_per_rad', 'vane_viscous_nm_s_per_rad', 'vane_inertia_kgm2'))
P_K, P_KS, P_KC, P_HM, P_HS, P_BK = (_I[n] for n in (
    'spring_stiffness_nm_per_rad', 'spring_softening_rad', 'spring_damping_nm_s_per_rad',
    'spring_dahl_max_nm', 'spring_dahl_stiffness_nm_per_rad', 'backlash_rad'))
P_OFIX, P_JO, P_MGL, P_BO = (_I[n] for n in (
    'output_fixed', 'output_inertia_kgm2', 'output_gravity_nm', 'output_damping_nm_s_per_rad'))
P_NSUB = _I['substeps']

# state vector
(S_I, S_THP, S_WP, S_ZP, S_PA, S_PB, S_AA, S_AB, S_THV, S_WV, S_ZV, S_H, S_THO, S_WO,
 S_TS, S_TV) = range(16)
NSTATE = 16
"""Current; pump angle, speed, bristle; line pressures, free-air fractions; vane angle,
speed, bristle; Dahl state; output angle, speed; last coupling torque and vane torque."""


@nb.njit(cache=True, inline='always')
def _lugre(z: float, v: float, fc: float, fs: float, vs: float, s0: float, s1: float,
           s2: float, h: float) -> tuple[float, float]:
    """Advance a LuGre bristle over ``h`` at velocity ``v``; (new z, friction torque)."""
    g = fc + (fs - fc) * math.exp(-(v / vs) ** 2)
    a = s0 * abs(v) / g
    if a * h < 1e-9:
        z1 = z + v * h
    else:
        z_ss = v / a
        z1 = z_ss + (z - z_ss) * math.exp(-a * h)
    zdot = (z1 - z) / h
    return z1, s0 * z1 + s1 * zdot + s2 * v


@nb.njit(cache=True, inline='always')
def _air_volume_and_slope(alpha: float, vol: float, p: float, pref: float, n: float
                          ) -> tuple[float, float]:
    """Free-air volume at ``p`` and its derivative d/dp (negative)."""
    va = alpha * vol * (pref / p) ** (1.0 / n)
    return va, -va / (n * p)


@nb.njit(cache=True)
def advance(x: np.ndarray, c: np.ndarray, setpoint_v: float, enable: float,
            external_torque_nm: float, period_s: float) -> None:
    """One control period with the set point held (see the module docstring)."""
    nsub = int(c[P_NSUB])
    h = period_s / nsub
    i_cmd = 0.0
    if enable > 0.5:
        i_cmd = setpoint_v * c[P_GAIN] * c[P_GAINF]
        lim = c[P_ILIM]
        i_cmd = min(max(i_cmd, -lim), lim)
    lag = 1.0 - math.exp(-2.0 * math.pi * c[P_IBW] * h)
    dp_ = c[P_DP]
    da = c[P_DA]
    half_gap = 0.5 * c[P_BK]
    fixed = c[P_OFIX] > 0.5
    for _ in range(nsub):
        x[S_I] += (i_cmd - x[S_I]) * lag
        pa, pb = x[S_PA], x[S_PB]
        dp = pa - pb
        # ---- pump shaft: motor torque, pressure load, LuGre with pressure-dependent levels
        extra = c[P_PMU] * dp_ * abs(dp)
        x[S_ZP], fp = _lugre(x[S_ZP], x[S_WP], c[P_PFC] + extra, c[P_PFS] + extra, c[P_PVS],
                             c[P_PS0], c[P_PS1], c[P_PS2], h)
        tau_m = c[P_N] * c[P_KT] * x[S_I]
        x[S_WP] += h * (tau_m - dp_ * dp - fp) / c[P_JP]
        # ---- spring with coupling backlash, softening, Dahl hysteresis, damping
        d = x[S_THV] - x[S_THO]
        rate = x[S_WV] - x[S_WO]
        if d > half_gap:
            ds = d - half_gap
        elif d < -half_gap:
            ds = d + half_gap
        else:
            ds = 0.0
            rate = 0.0
        hm = c[P_HM]
        if hm > 0.0:
            sgn = 1.0 if rate > 0.0 else (-1.0 if rate < 0.0 else 0.0)
            x[S_H] += h * c[P_HS] * rate * (1.0 - sgn * x[S_H] / hm)
            x[S_H] = min(max(x[S_H], -hm), hm)
        dsoft = c[P_KS]
        tau_el = c[P_K] * dsoft * math.tanh(ds / dsoft)
        if ds == 0.0:
            tau_s = 0.0
        else:
            tau_s = tau_el + x[S_H] + c[P_KC] * rate
        # ---- vane
        x[S_ZV], fv = _lugre(x[S_ZV], x[S_WV], c[P_VFC], c[P_VFS], c[P_VVS], c[P_VS0],
                             c[P_VS1], c[P_VS2], h)
        tau_v = da * dp
        x[S_WV] += h * (tau_v - fv - tau_s) / c[P_JV]
        # ---- output
        if not fixed:
            x[S_WO] += h * (tau_s - c[P_MGL] * math.sin(x[S_THO])
                            - c[P_BO] * x[S_WO] + external_torque_nm) / c[P_JO]
            x[S_THO] += h * x[S_WO]
        x[S_THP] += h * x[S_WP]
        x[S_THV] += h * x[S_WV]
        x[S_TS] = tau_s
        x[S_TV] = tau_v
        # ---- lines: flows with the new speeds
        q_int = c[P_LL] * dp + c[P_LT] * dp / math.sqrt(abs(dp) + c[P_LPT])
        q_vane = c[P_LV] * dp
        q_pump = dp_ * x[S_WP]
        for line in range(2):
            p = pa if line == 0 else pb
            sign = 1.0 if line == 0 else -1.0
            vol = c[P_V0] + sign * da * x[S_THV]
            dvol = sign * da * x[S_WV]
            q = sign * (q_pump - q_int - q_vane) - c[P_LE] * (p - P_ATM_PA)
            refill = c[P_PC] - c[P_PCR] - p
            if refill > 0.0:
                q += c[P_GCV] * refill
            ia = S_AA + line
            alpha = x[ia]
            a0 = c[P_A0]
            dalpha = 0.0
            if a0 > 0.0:
                excess = (p - c[P_APD]) / c[P_APW]
                eq = a0 if excess <= 0.0 else a0 / (1.0 + excess * excess)
                tau = c[P_ATD] if alpha > eq else c[P_ATR]
                dalpha = (eq - alpha) / tau
            va, dva_dp = _air_volume_and_slope(alpha, vol, p, P_ATM_PA, c[P_AN])
            comp = (vol - va) / c[P_BL] + c[P_VH] / c[P_BH] - dva_dp
            dva_dalpha = va / alpha if alpha > 0.0 else 0.0
            p_new = p + h * (q - dvol + dva_dalpha * dalpha) / comp
            x[S_PA + line] = max(p_new, c[P_PV])
            x[ia] = alpha + h * dalpha


HEALTHY_VARIANTS: dict[str, dict[str, float]] = {
    'a': {},
    'b': {
        # vane friction: a wider Stribeck hump, softer and less damped bristles
        'vane_stribeck_rad_s': 0.25, 'vane_sigma0_nm_per_rad': 4.0e3,
        'vane_sigma1_nm_s_per_rad': 3.0,
        # pump friction: a wider hump, softer bristles
        'pump_stribeck_rad_s': 10.0, 'pump_sigma0_nm_per_rad': 20.0,
        # leakage: the sqrt(dp) term smoothed up to 2 bar, more external and vane leakage
        'leak_transition_pa': 2.0e5, 'leak_external_m3_per_s_pa': 6.0e-13,
        'vane_leak_m3_per_s_pa': 3.0e-13,
        # air: nearer adiabatic, dissolving from 15 bar and slower
        'air_polytropic_index': 1.35, 'air_dissolve_pressure_pa': 15e5,
        'air_dissolve_width_pa': 5e5, 'air_tau_dissolve_s': 1.0,
        # spring: softening twice as strong, more damping, a softer Dahl loop
        'spring_softening_rad': 1.0, 'spring_damping_nm_s_per_rad': 0.8,
        'spring_dahl_stiffness_nm_per_rad': 320.0,
        # a noisier load-cell amplifier
        'load_cell_noise_v': 0.003,
    },
    'c': {
        # the other way from b: a narrower vane hump and stiffer bristles, a narrower
        # pump hump, the sqrt(dp) leakage sharp down to 0.03 bar
        'vane_stribeck_rad_s': 0.04, 'vane_sigma0_nm_per_rad': 5.0e4,
        'pump_stribeck_rad_s': 1.5, 'leak_transition_pa': 3.0e3,
        # air nearer isothermal, dissolving only from 40 bar
        'air_polytropic_index': 1.1, 'air_dissolve_pressure_pa': 40e5,
        # a nearly linear spring with little damping and a stiffer Dahl loop
        'spring_softening_rad': 4.0, 'spring_damping_nm_s_per_rad': 0.15,
        'spring_dahl_stiffness_nm_per_rad': 1000.0,
        'load_cell_noise_v': 0.0015,
    },
}
"""Healthy benches of the same sizes with other constants in the same laws.

``a`` is the emulator's own healthy bench; ``b`` and ``c`` other labs', which differ
from it in the laws' form constants (Stribeck widths, bristle stiffness, the leakage's
laminar / sqrt transition, the air's index and dissolution, the spring's softening and
damping), ``b`` softer and wider, ``c`` the other way, so a diagnosis that was tuned to
``a`` meets healthy benches it has not seen.  A variant changes no field a validation
case sets (the cases' levels, air fraction, Dahl band, dead band, backlash, gain,
current loop, pressure friction keep their meaning on it)."""
HEALTHY_DEFAULT = 'a'
"""The healthy bench used where none is named: the emulator's own."""


def healthy_spec(sizes: PlantParams | None = None, variant: str = HEALTHY_DEFAULT,
                 **changes: Any) -> BenchSpec:
    """The healthy emulated bench, sized from ``sizes`` (default: the ``as_built``
    profile's components and sensors) with this bench's own effect laws, their
    constants those of the healthy ``variant`` (:data:`HEALTHY_VARIANTS`), then
    ``changes``, which may not set a constant of the variant (a change would then not mean
    what it says on the bench it is played on)."""
    if variant not in HEALTHY_VARIANTS:
        raise ValueError(f'unknown healthy bench {variant!r} (known: '
                         f'{", ".join(HEALTHY_VARIANTS)})')
    clash = sorted(set(changes) & set(HEALTHY_VARIANTS[variant]))
    if clash:
        raise ValueError(f'healthy bench {variant!r} sets {clash[0]} itself: a change of '
                         'it would not mean what it says there')
    from sea_plant_sim.params import load_profile

    p = sizes if sizes is not None else load_profile('as_built')
    v = p.values
    n = float(v['gearbox.ratio'])
    da = float(v['actuator.displacement_m3_per_rad'])
    hose = math.pi / 4.0 * float(v['lines.hose_bore_m']) ** 2 * float(v['lines.hose_length_m'])
    half_travel = 0.5 * math.radians(float(v['actuator.travel_deg']))
    inertia, mgl, _ = p.output_mass_properties() if v['output.mode'] == 'pendulum' else (
        0.19, 6.8, 0.0)
    base = BenchSpec(
        gear_ratio=n, torque_constant_nm_per_a=p.torque_constant_nm_per_a,
        amplifier_gain_a_per_v=float(v['amplifier.gain_a_per_v']),
        current_limit_a=float(v['amplifier.current_limit_a']),
        inertia_pump_side_kgm2=n * n * float(v['motor.rotor_inertia_kgm2'])
        + float(v['pump.rotor_inertia_kgm2']),
        pump_displacement_m3_per_rad=float(v['pump.displacement_m3_per_rad']),
        actuator_displacement_m3_per_rad=da,
        line_volume_m3=float(v['actuator.dead_volume_m3']) + hose + da * half_travel,
        hose_volume_m3=hose, vane_inertia_kgm2=float(v['actuator.inertia_kgm2']),
        spring_stiffness_nm_per_rad=float(v['spring.stiffness_nm_per_rad']),
        spring_dahl_stiffness_nm_per_rad=4.0 * float(v['spring.stiffness_nm_per_rad']),
        output_fixed=v['output.mode'] != 'pendulum', output_inertia_kgm2=float(inertia),
        output_gravity_nm=float(mgl),
        output_damping_nm_s_per_rad=float(v['output.bearing_damping_nm_s_per_rad']),
        motor_counts_per_rev=float(v['sensors.motor_encoder_counts_per_rev']),
        spring_counts_per_rev=float(v['sensors.spring_encoder_counts_per_rev']),
        output_counts_per_rev=float(v['sensors.output_encoder_counts_per_rev']),
        load_cell_v_per_n=float(v['sensors.load_cell_sensitivity_v_per_n']),
        load_cell_lever_m=float(v['output.load_cell_lever_m']),
        pressure_v_per_pa=float(v['sensors.pressure_sensitivity_v_per_pa']),
        current_monitor_v_per_a=float(v['sensors.current_monitor_v_per_a']),
        charge_pressure_pa=float(v['accumulator.charge_pressure_pa']))
    return base.with_changes(**{**HEALTHY_VARIANTS[variant], **changes})


def steady_leakage_m3_per_s(spec: BenchSpec, dp_pa: float) -> float:
    """The pump's internal leakage at a steady pressure difference (the bench's law)."""
    return (spec.leak_laminar_m3_per_s_pa * dp_pa + spec.leak_turbulent_m3_per_s_sqrtpa * dp_pa
            / math.sqrt(abs(dp_pa) + spec.leak_transition_pa))


def static_spring_torque_nm(spec: BenchSpec, deflection_rad: float) -> float:
    """Elastic spring torque at a static deflection (no hysteresis, no damping)."""
    gap = 0.5 * spec.backlash_rad
    d = deflection_rad
    ds = d - gap if d > gap else (d + gap if d < -gap else 0.0)
    return spec.spring_stiffness_nm_per_rad * spec.spring_softening_rad * math.tanh(
        ds / spec.spring_softening_rad)


class OtherBench:
    """The emulated bench with the plant's stepping interface (raw channels in and out).

    Parameters
    ----------
    spec
        The bench (:func:`healthy_spec` plus changes).
    control_period_s
        Control period; the set point is held over it.
    delay_periods
        Transport delay of the set point (DAQ or amplifier latency), whole periods.
    """

    def __init__(self, spec: BenchSpec, control_period_s: float = 1e-3,
                 delay_periods: int = 0) -> None:
        self.spec = spec
        self.delay_periods = int(delay_periods)
        self.control_period_s = float(control_period_s)
        vals = []
        for name in _VECTOR_FIELDS:
            val = getattr(spec, name)
            vals.append(float(val))
        self._c = np.array(vals)
        self._x = np.zeros(NSTATE)
        self.reset()

    def reset(self) -> None:
        """At rest, both lines at the charge pressure with their free air, time 0."""
        self._x[:] = 0.0
        self._x[S_PA] = self._x[S_PB] = self.spec.charge_pressure_pa
        self._x[S_AA] = self._x[S_AB] = self.spec.air_fraction
        self._reading = 0.0
        self._index = 0
        self._rng = np.random.default_rng(self.spec.seed)
        self._noise = self._rng.standard_normal(4)
        self._fifo = [(0.0, True)] * self.delay_periods

    @property
    def time_s(self) -> float:
        """Bench time, s."""
        return self._index * self.control_period_s

    @property
    def state(self) -> np.ndarray:
        """Copy of the state vector (``S_*`` indices)."""
        return self._x.copy()

    def set_state(self, x: np.ndarray) -> None:
        """Replace the state (tests)."""
        self._x[:] = np.asarray(x, dtype=float)
        self._reading = self._x[S_THV] - self._x[S_THO]

    def step(self, setpoint_v: float, enable: bool, external_torque_nm: float = 0.0,
             grf_horizontal_n: float = 0.0, grf_vertical_n: float = 0.0) -> tuple:
        """Advance one control period; the raw sample at the new time.

        The ground reaction forces are not modelled (the harness runs the fixed output).
        """
        if self.delay_periods:
            self._fifo.append((setpoint_v, enable))
            setpoint_v, enable = self._fifo.pop(0)
        advance(self._x, self._c, float(setpoint_v), 1.0 if enable else 0.0,
                float(external_torque_nm), self.control_period_s)
        self._index += 1
        self._noise = self._rng.standard_normal(4)
        return self.sample()

    def _spring_reading_rad(self) -> float:
        """Deflection as the rotation sensor reports it: through its dead band."""
        d = self._x[S_THV] - self._x[S_THO]
        half = 0.5 * self.spec.spring_deadband_rad
        if d - self._reading > half:
            self._reading = d - half
        elif self._reading - d > half:
            self._reading = d + half
        return self._reading

    def coupling_torque_nm(self) -> float:
        """Torque through the spring coupling into the output (the load cell's)."""
        return float(self._x[S_TS])

    def sample(self) -> tuple:
        """Raw sample at the current time, ``contract.RAW_SENSOR_CHANNELS`` order."""
        s, x, e = self.spec, self._x, self._noise
        two_pi = 2.0 * math.pi
        motor = math.floor(s.gear_ratio * x[S_THP] * s.motor_counts_per_rev / two_pi + 0.5)
        spring = math.floor(self._spring_reading_rad() * s.spring_counts_per_rev / two_pi + 0.5)
        output = math.floor(x[S_THO] * s.output_counts_per_rev / two_pi + 0.5)
        lc = s.load_cell_v_per_n * x[S_TS] / s.load_cell_lever_m + s.load_cell_noise_v * e[0]
        pa = s.pressure_v_per_pa * x[S_PA] + s.pressure_noise_v * e[1]
        pb = s.pressure_v_per_pa * x[S_PB] + s.pressure_noise_v * e[2]
        cm = s.current_monitor_v_per_a * x[S_I] + s.current_monitor_noise_v * e[3]
        return (float(motor), float(spring), float(output), float(lc), float(pa), float(pb),
                float(cm))

    def truth_vector(self) -> np.ndarray:
        """True state in the order of ``contract.PLANT_TRUTH_NAMES``."""
        x = self._x
        return np.array([x[S_I], x[S_THP], x[S_WP], x[S_PA], x[S_PB], x[S_THV], x[S_WV],
                         x[S_THO], x[S_WO], x[S_TS], x[S_TS], self.spec.charge_pressure_pa,
                         x[S_TV]])

    def energy_j(self) -> float:
        """Kinetic + spring + liquid compression energy (for a lossless, air-free,
        linear-spring bench: the conserved quantity)."""
        s, x = self.spec, self._x
        kin = 0.5 * s.inertia_pump_side_kgm2 * x[S_WP] ** 2 + 0.5 * s.vane_inertia_kgm2 * (
            x[S_WV] ** 2) + 0.5 * s.output_inertia_kgm2 * x[S_WO] ** 2
        d = x[S_THV] - x[S_THO]
        spring = 0.5 * s.spring_stiffness_nm_per_rad * d * d
        fluid = 0.0
        for line, sign in ((S_PA, 1.0), (S_PB, -1.0)):
            vol = s.line_volume_m3 + sign * s.actuator_displacement_m3_per_rad * x[S_THV]
            comp = vol / s.liquid_bulk_modulus_pa + s.hose_volume_m3 / s.hose_bulk_modulus_pa
            fluid += 0.5 * comp * x[line] ** 2
        return float(kin + spring + fluid)


assert len(contract.RAW_SENSOR_CHANNELS) == 7
assert len(contract.PLANT_TRUTH_NAMES) == 13
