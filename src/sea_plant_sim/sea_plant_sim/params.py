"""Parameter schema, profiles and the kernel parameter vector of the plant.

Every plant parameter has one flat dotted name with its unit in the name
(``spring.stiffness_nm_per_rad``), a default, bounds, a unit and a one-line meaning:
:data:`SCHEMA`, a :class:`sea_msgs_py.params.ParamSchema`.  The defaults are the
thesis's simulation (profile ``thesis_sim``); its drive, transmission and sensor
constants come from :mod:`sea_msgs_py.datasheet`, where the driver's and the
controller's defaults read them too.  Every plant parameter is read-only in a running
``plant_sim`` (the kernel vector is built once).  A profile YAML holds only what
differs from them, nested or dotted, and may name a ``base`` profile that it
extends.  Loading refuses unknown keys, NaN/inf, wrong types and out-of-bound
values with a :class:`ParameterError` naming the parameter and the reason.

:class:`PlantParams` also builds the float64 vector that the numba kernels read
(:attr:`PlantParams.kernel`), indexed by the ``K_*`` constants of this module.
Derived quantities (torque constant, leakage coefficients, friction referred to
the pump shaft, pendulum mass properties) are computed here once, so the
kernels only do arithmetic.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np
import yaml

from sea_msgs_py import datasheet as ds
from sea_msgs_py.jit import refresh_stale_cache
from sea_msgs_py.params import ParameterError, ParamSchema, ParamSpec, flatten
from sea_plant_sim.fluid import orifice_flow

__all__ = [
    'CALIBRATION_KEY', 'PROFILE_DIR', 'SCHEMA', 'UNITS', 'ParameterError', 'PlantParams',
    'available_profiles', 'load_profile', 'profile_calibration', 'resolve', 'N_KERNEL',
    'KERNEL_SOURCES',
]

PROFILE_DIR = Path(__file__).resolve().parent / 'profiles'
CALIBRATION_KEY = 'calibration'
"""Top-level key of a calibrated profile's provenance section (read by
:func:`profile_calibration`, ignored by :func:`load_profile`)."""
P_ATM_PA = 101325.0
GRAVITY_M_S2 = 9.81


def _spec(name: str, default: Any, unit: str, doc: str, lower: float | None = None,
          upper: float | None = None, gt: bool = False,
          choices: tuple[str, ...] | None = None) -> ParamSpec:
    """A row of the table: a read-only :class:`ParamSpec` (``gt``: lower bound open)."""
    return ParamSpec(name, default, doc, lower=lower, upper=upper, exclusive_lower=gt,
                     choices=choices, unit=unit, read_only=True)


PRESLIDING_MIN_RAD = 1e-6
"""Smallest vane presliding deflection modelled as a bristle; below it: none."""

_TABLE = [
    # ---------------------------------------------------------------- motor
    _spec('motor.speed_constant_v_per_rpm', ds.MOTOR_SPEED_CONSTANT_V_PER_RPM, 'V/rpm',
          'back-EMF constant; Kt = Ke = 0.0056*60/(2 pi) = 0.05348 N m/A (EC60 flat)',
          0.0, gt=True),
    _spec('motor.rotor_inertia_kgm2', 1.21e-4, 'kg m^2', 'rotor inertia (1210 g cm^2)',
          0.0, gt=True),
    _spec('motor.resistance_ohm', 0.128, 'ohm', 'armature resistance', 0.0, gt=True),
    _spec('motor.inductance_h', 0.062e-3, 'H', 'armature inductance', 0.0, gt=True),
    # ------------------------------------------------------------ amplifier
    _spec('amplifier.gain_a_per_v', ds.AMPLIFIER_GAIN_A_PER_V, 'A/V',
          'current command per volt of analog set point (10 V = 12 A)', 0.0, gt=True),
    _spec('amplifier.current_limit_a', ds.MOTOR_CURRENT_LIMIT_A, 'A',
          'current command clip (rated current)', 0.0, gt=True),
    _spec('amplifier.supply_voltage_v', 48.0, 'V', 'bridge supply; armature voltage clip',
          0.0, gt=True),
    _spec('amplifier.current_loop_bandwidth_hz', 2000.0, 'Hz',
          'closed current-loop bandwidth (first order while the voltage is not clipped)',
          0.0, gt=True),
    _spec('amplifier.gain_error', 1.0, '-',
          'true amplifier gain / amplifier.gain_a_per_v (the driver keeps the datasheet gain)',
          0.0, 10.0, gt=True),
    _spec('amplifier.transport_delay_s', 0.0, 's',
          'set-point latency (communication, filters), whole control periods', 0.0, 1.0),
    # -------------------------------------------------------------- gearbox
    _spec('gearbox.ratio', ds.GEAR_RATIO, '-', 'motor speed / pump speed', 0.0, gt=True),
    _spec('gearbox.efficiency', 1.0, '-',
          'torque efficiency, as a Coulomb loss (1 - eta) |N Kt i| at the pump shaft',
          0.0, 1.0, gt=True),
    _spec('gearbox.inertia_kgm2', 0.0, 'kg m^2', 'gearbox inertia at the motor shaft', 0.0),
    # ----------------------------------------------------------------- pump
    _spec('pump.displacement_m3_per_rad', ds.PUMP_DISPLACEMENT_M3_PER_RAD, 'm^3/rad',
          'pump displacement', 0.0, gt=True),
    _spec('pump.rotor_inertia_kgm2', 1.0e-5, 'kg m^2', 'pump rotor inertia', 0.0),
    _spec('pump.volumetric_efficiency', 0.92, '-',
          'volumetric efficiency at the nominal point (leakage = (1-eta_v) D w_nom)',
          0.0, 1.0, gt=True),
    _spec('pump.total_efficiency', 0.80, '-',
          'total efficiency at the nominal point; eta_m = eta_total / eta_v', 0.0, 1.0, gt=True),
    _spec('pump.nominal_pressure_pa', 4.0e6, 'Pa', 'pressure rise of the nominal point',
          0.0, gt=True),
    _spec('pump.nominal_speed_rad_s', 188.0, 'rad/s', 'shaft speed of the nominal point',
          0.0, gt=True),
    _spec('pump.external_leakage_fraction', 0.02, '-',
          'share of the nominal leakage that goes to the case drain (lost from the circuit)',
          0.0, 1.0),
    _spec('pump.case_pressure_pa', P_ATM_PA, 'Pa', 'case-drain (reservoir) pressure, absolute',
          0.0, gt=True),
    _spec('pump.orifice_leakage_fraction', 0.0, '-',
          'turbulent (orifice, sqrt dp) internal leakage: share of the nominal flow D_p w_nom '
          'lost at the nominal pressure (laminar below pump.orifice_transition_pa)', 0.0, 1.0),
    _spec('pump.orifice_transition_pa', 1.0e4, 'Pa',
          'pressure difference below which the orifice leakage turns laminar (smooth)',
          0.0, gt=True),
    _spec('pump.friction.referred_to', 'actuator', '-',
          "where the pump friction values below act: 'actuator' = the same table seen at "
          "the actuator (divided by r = D_a/D_p at the pump shaft, viscous by r^2, "
          "velocity multiplied by r), 'pump_shaft' = literally at the pump shaft",
          choices=('actuator', 'pump_shaft')),
    _spec('pump.friction.breakaway_nm', 3.1, 'N m', 'pump breakaway friction torque', 0.0),
    _spec('pump.friction.coulomb_nm', 1.3, 'N m', 'pump Coulomb friction torque', 0.0),
    _spec('pump.friction.viscous_nm_s_per_rad', 1.0, 'N m s/rad', 'pump viscous friction',
          0.0),
    _spec('pump.friction.breakaway_velocity_rad_s', 0.1, 'rad/s',
          'breakaway velocity; Stribeck w_brk*sqrt(2), Coulomb w_brk/10 (Simscape)',
          0.0, gt=True),
    # ------------------------------------------------------------- actuator
    _spec('actuator.displacement_m3_per_rad', ds.ACTUATOR_DISPLACEMENT_M3_PER_RAD, 'm^3/rad',
          'vane displacement D_a: torque = D_a (p_A - p_B) (eq. 3.2)', 0.0, gt=True),
    _spec('actuator.travel_deg', 270.0, 'deg', 'vane travel between the end stops',
          0.0, 350.0, gt=True),
    _spec('actuator.inertia_kgm2', 5.0e-4, 'kg m^2',
          'vane + shaft + spring inner hub inertia', 0.0, gt=True),
    _spec('actuator.dead_volume_m3', 5.0e-6, 'm^3',
          'per line: pump port, fittings, T-pieces, chamber at the end stop', 0.0, gt=True),
    _spec('actuator.friction.breakaway_nm', 3.1, 'N m', 'vane breakaway friction (table 3.2)',
          0.0),
    _spec('actuator.friction.coulomb_nm', 1.3, 'N m', 'vane Coulomb friction (table 3.2)', 0.0),
    _spec('actuator.friction.viscous_nm_s_per_rad', 1.0, 'N m s/rad',
          'vane viscous friction (table 3.2)', 0.0),
    _spec('actuator.friction.breakaway_velocity_rad_s', 0.1, 'rad/s',
          'vane breakaway velocity (Simscape default)', 0.0, gt=True),
    _spec('actuator.friction.memory_time_s', 1e-2, 's',
          'frictional memory: lag of the Stribeck hump behind the speed (0 = none)', 0.0),
    _spec('actuator.friction.presliding_deflection_rad', 0.0, 'rad',
          'presliding: the Coulomb part is a Dahl bristle of stiffness T_C / this '
          'deflection, elastic before it slides (below 1e-6 rad: none, a stateless tanh)',
          0.0, 0.05),
    _spec('actuator.cross_leakage_m3_per_s_pa', 0.0, 'm^3/(s Pa)',
          'laminar leakage across the vane seal', 0.0),
    _spec('actuator.end_stop_stiffness_nm_per_rad', 1.0e5, 'N m/rad', 'end-stop stiffness',
          0.0, gt=True),
    _spec('actuator.end_stop_damping_nm_s_per_rad', 20.0, 'N m s/rad',
          'end-stop damping (ramps in over the first mrad of penetration)', 0.0),
    # ---------------------------------------------------------------- lines
    _spec('lines.hose_length_m', 0.6, 'm', 'hose length per line', 0.0),
    _spec('lines.hose_bore_m', 0.006, 'm', 'hose inner diameter', 0.0, gt=True),
    _spec('lines.extra_volume_m3', 0.0, 'm^3',
          'per line: hose-wall compliance as an equivalent extra liquid volume '
          '(V_eq = V beta_L / beta_wall); negative: less volume than modelled', -1.0e-3, 1.0e-3),
    # ---------------------------------------------------------------- fluid
    _spec('fluid.liquid_bulk_modulus_pa', 3.0e9, 'Pa',
          'isothermal bulk modulus of the 60/40 water-glycol liquid', 1e6),
    _spec('fluid.air_fraction', 0.005, '-',
          'entrained air volume fraction at the reference pressure', 0.0, 0.5),
    _spec('fluid.air_polytropic_index', 1.0, '-', 'air polytropic index (1 = isothermal)',
          1.0, 1.4),
    _spec('fluid.air_dissolution_pressure_pa', 0.0, 'Pa',
          'absolute pressure at which all entrained air is dissolved (the free share '
          'falls from 1 at the reference pressure to 0 there, in equilibrium); 0: none',
          0.0, 1e8),
    _spec('fluid.reference_pressure_pa', P_ATM_PA, 'Pa', 'reference pressure of the air fraction',
          0.0, gt=True),
    _spec('fluid.vapour_pressure_pa', 2.0e3, 'Pa',
          'vapour pressure: the numerical floor of every absolute pressure', 0.0, gt=True),
    _spec('fluid.density_kg_per_m3', 1070.0, 'kg/m^3', 'liquid density (hose-loss figures)',
          0.0, gt=True),
    _spec('fluid.kinematic_viscosity_m2_per_s', 1.657e-6, 'm^2/s',
          'kinematic viscosity (table 3.1; hose-loss figures)', 0.0, gt=True),
    # ---------------------------------------------------------- accumulator
    _spec('accumulator.charge_pressure_pa', 5.0e5, 'Pa',
          'absolute pressure of the accumulator and of both lines at reset', 0.0, gt=True),
    _spec('accumulator.precharge_pressure_pa', 3.0e5, 'Pa',
          'gas precharge pressure (accumulator empty of liquid), absolute', 0.0, gt=True),
    _spec('accumulator.gas_volume_m3', 5.0e-4, 'm^3', 'gas volume at precharge (size)',
          0.0, gt=True),
    _spec('accumulator.polytropic_index', 1.0, '-', 'gas polytropic index', 1.0, 1.4),
    _spec('check_valve.cracking_pressure_pa', 2.0e4, 'Pa',
          'opens when p_line < p_acc - cracking pressure', 0.0),
    _spec('check_valve.conductance_m3_per_s_pa', 3.0e-9, 'm^3/(s Pa)',
          'open conductance (about 10 l/min at 0.5 bar)', 0.0, gt=True),
    _spec('check_valve.transition_pa', 5.0e3, 'Pa', 'width of the smooth opening', 0.0, gt=True),
    # --------------------------------------------------------------- spring
    _spec('spring.stiffness_nm_per_rad', ds.SPRING_STIFFNESS_NM_PER_RAD, 'N m/rad',
          'linear torsional stiffness k', 0.0, gt=True),
    _spec('spring.softening_per_rad', 0.0, '1/rad',
          'T = k d (1 - c abs(d)); keep abs(d) < 1/(2c)', 0.0),
    _spec('spring.damping_nm_s_per_rad', 0.1, 'N m s/rad', 'structural damping', 0.0),
    _spec('spring.hysteresis_torque_nm', 0.0, 'N m',
          'Dahl hysteresis half-width z_max (0 = off)', 0.0),
    _spec('spring.hysteresis_stiffness_nm_per_rad', 0.0, 'N m/rad',
          'Dahl initial stiffness sigma (0 = off)', 0.0),
    _spec('spring.backlash_rad', 0.0, 'rad',
          'total play of the spring coupling (dead zone of +-backlash/2 in the deflection, '
          '0 = off)', 0.0, 0.5),
    # --------------------------------------------------------------- output
    _spec('output.mode', 'fixed', '-',
          "'fixed' = held through the load cell, 'pendulum' = free pendulum",
          choices=('fixed', 'pendulum')),
    _spec('output.body_mass_kg', 75.0, 'kg', 'body mass of the simulated person (shank)',
          0.0, gt=True),
    _spec('output.body_height_m', 1.75, 'm', 'body height of the simulated person (shank)',
          0.0, gt=True),
    _spec('output.hardware_inertia_kgm2', 0.01, 'kg m^2',
          'output plate, shaft, pendulum rod and mount about the axis', 0.0),
    _spec('output.hardware_mass_kg', 0.3, 'kg', 'pendulum rod and mount mass', 0.0),
    _spec('output.hardware_com_m', 0.15, 'm', 'its centre of mass from the axis', 0.0),
    _spec('output.bearing_damping_nm_s_per_rad', 0.01, 'N m s/rad', 'output bearing damping',
          0.0),
    _spec('output.knee_stiffness_nm_per_rad', 3.4, 'N m/rad', 'knee stiffness (Oatis)', 0.0),
    _spec('output.knee_damping_nm_s_per_rad', 0.09, 'N m s/rad', 'knee damping (Oatis)', 0.0),
    _spec('output.gravity_m_per_s2', GRAVITY_M_S2, 'm/s^2', 'gravitational acceleration', 0.0),
    _spec('output.load_cell_stiffness_n_per_m', 2.0e6, 'N/m',
          'load cell + linkage linear stiffness (fixed mode)', 0.0, gt=True),
    _spec('output.load_cell_lever_m', ds.LOAD_CELL_LEVER_M, 'm', 'load-cell lever arm', 0.0,
          gt=True),
    _spec('output.initial_angle_rad', 0.0, 'rad', 'output angle at reset (from hanging)',
          -math.pi, math.pi),
    # -------------------------------------------------------------- sensors
    _spec('sensors.motor_encoder_counts_per_rev', ds.MOTOR_ENCODER_COUNTS_PER_REV, 'counts/rev',
          'motor-shaft encoder resolution', 1),
    _spec('sensors.spring_encoder_counts_per_rev', ds.SPRING_ENCODER_COUNTS_PER_REV, 'counts/rev',
          'spring rotation sensor resolution (deflection)', 1),
    _spec('sensors.spring_encoder_deadband_rad', 0.0, 'rad',
          'spring rotation sensor dead band: reads 0 within +-deadband, then sign(d)(|d| - '
          'deadband) (before the quantisation; 0 = off)', 0.0, 0.5),
    _spec('sensors.spring_encoder_play_rad', 0.0, 'rad',
          'spring rotation sensor play (hysteretic dead band), total width w: the reading '
          'moves only when the deflection leaves the band of width w centred on the reading, '
          'so after a reversal it lags the deflection by w/2 (before the dead band and the '
          'quantisation; 0 = off)', 0.0, 0.5),
    _spec('sensors.output_encoder_counts_per_rev', ds.OUTPUT_ENCODER_COUNTS_PER_REV, 'counts/rev',
          'output encoder resolution', 1),
    _spec('sensors.load_cell_sensitivity_v_per_n', ds.LOAD_CELL_SENSITIVITY_V_PER_N, 'V/N',
          'load-cell amplifier gain', 0.0, gt=True),
    _spec('sensors.load_cell_offset_v', 0.0, 'V', 'load-cell zero offset'),
    _spec('sensors.load_cell_noise_v', 0.002, 'V', 'load-cell noise standard deviation', 0.0),
    _spec('sensors.pressure_sensitivity_v_per_pa', ds.PRESSURE_SENSITIVITY_V_PER_PA, 'V/Pa',
          'transducer gain (absolute, 0-10 V for 0-60 bar)', 0.0, gt=True),
    _spec('sensors.pressure_offset_v', 0.0, 'V', 'transducer output at zero absolute pressure'),
    _spec('sensors.pressure_noise_v', 0.005, 'V', 'transducer noise standard deviation', 0.0),
    _spec('sensors.current_monitor_v_per_a', ds.CURRENT_MONITOR_V_PER_A, 'V/A',
          'amplifier current monitor', 0.0, gt=True),
    _spec('sensors.current_monitor_noise_v', 0.005, 'V', 'monitor noise standard deviation',
          0.0),
    _spec('sensors.seed', 0, '-', 'seed of the counter-based sensor noise', 0, 2.0 ** 63 - 1),
    # ----------------------------------------------------------- integrator
    _spec('integrator.substeps', 4, '-', 'ROS2 steps per control period', 1, 1000),
]

SCHEMA = ParamSchema(_TABLE)
"""Every plant parameter, by flat dotted name."""
UNITS: dict[str, str] = {spec.name: spec.unit for spec in SCHEMA}
"""Unit of every parameter."""

# --------------------------------------------------------------------------
# Kernel parameter vector layout (module constants: numba freezes them)
# --------------------------------------------------------------------------
_KERNEL_NAMES = (
    'KT', 'R', 'L', 'GAIN', 'ILIM', 'VS', 'WC', 'TAU_OFF', 'N', 'GEAR_LOSS', 'J_PS',
    'DP', 'K_INT', 'K_EXT', 'P_CASE', 'K_TP',
    'PF_A', 'PF_TC', 'PF_F', 'PF_WST', 'PF_WC',
    'DA', 'THALF', 'JV', 'AF_A', 'AF_TC', 'AF_F', 'AF_WST', 'AF_WC', 'AF_TAU', 'K_CROSS',
    'STOP_K', 'STOP_C', 'STOP_W', 'V_LINE',
    'BETA_L', 'AIR_R', 'AIR_N', 'P0', 'P_VAP', 'LN_P_VAP',
    'P_PRE', 'V_GAS', 'ACC_N', 'V_ACC0', 'P_CHARGE', 'CV_PCR', 'CV_G', 'CV_W',
    'KS', 'SOFT', 'CS', 'HYS_ZMAX', 'HYS_SIGMA',
    'MODE_FIXED', 'JO', 'MGL', 'BO', 'K_KNEE', 'B_KNEE', 'K_LC', 'L_GRF', 'THETA_O0',
    'ENC_M', 'ENC_S', 'ENC_O', 'LC_SENS', 'LC_LEVER', 'LC_OFF', 'LC_NOISE',
    'PR_SENS', 'PR_OFF', 'PR_NOISE', 'CM_SENS', 'CM_NOISE', 'SUBSTEPS',
    'K_ORIF', 'P_ORIF', 'BACKLASH', 'DEADBAND', 'PLAY', 'AIR_PSOL', 'AF_SIGMA',
)
N_KERNEL = len(_KERNEL_NAMES)
"""Length of the kernel parameter vector."""
# One constant per name of _KERNEL_NAMES, in the same order (checked below).
(K_KT, K_R, K_L, K_GAIN, K_ILIM, K_VS, K_WC, K_TAU_OFF, K_N, K_GEAR_LOSS, K_J_PS,
 K_DP, K_K_INT, K_K_EXT, K_P_CASE, K_K_TP,
 K_PF_A, K_PF_TC, K_PF_F, K_PF_WST, K_PF_WC,
 K_DA, K_THALF, K_JV, K_AF_A, K_AF_TC, K_AF_F, K_AF_WST, K_AF_WC, K_AF_TAU, K_K_CROSS,
 K_STOP_K, K_STOP_C, K_STOP_W, K_V_LINE,
 K_BETA_L, K_AIR_R, K_AIR_N, K_P0, K_P_VAP, K_LN_P_VAP,
 K_P_PRE, K_V_GAS, K_ACC_N, K_V_ACC0, K_P_CHARGE, K_CV_PCR, K_CV_G, K_CV_W,
 K_KS, K_SOFT, K_CS, K_HYS_ZMAX, K_HYS_SIGMA,
 K_MODE_FIXED, K_JO, K_MGL, K_BO, K_K_KNEE, K_B_KNEE, K_K_LC, K_L_GRF, K_THETA_O0,
 K_ENC_M, K_ENC_S, K_ENC_O, K_LC_SENS, K_LC_LEVER, K_LC_OFF, K_LC_NOISE,
 K_PR_SENS, K_PR_OFF, K_PR_NOISE, K_CM_SENS, K_CM_NOISE, K_SUBSTEPS,
 K_K_ORIF, K_P_ORIF, K_BACKLASH, K_DEADBAND, K_PLAY, K_AIR_PSOL, K_AF_SIGMA) = range(N_KERNEL)
assert all(globals()['K_' + n] == i for i, n in enumerate(_KERNEL_NAMES))


# --------------------------------------------------------------------------
# Numba cache guard: a kernel that calls into another module (run_kernel -> rhs ->
# bulk_modulus) would otherwise keep stale machine code after that module is edited.
# --------------------------------------------------------------------------
_KERNEL_MODULES = ('params', 'fluid', 'friction', 'dynamics', 'sensors', 'plant')
KERNEL_SOURCES = tuple(Path(__file__).resolve().parent / f'{mod}.py' for mod in _KERNEL_MODULES)
"""Source files of the plant kernels (for the cache guard of compiled callers)."""


@nb.njit(cache=True)
def _cache_probe() -> int:  # locates numba's cache directory for this package
    return 0


refresh_stale_cache(_cache_probe, KERNEL_SOURCES, 'sea_plant_sim_kernels')

# --------------------------------------------------------------------------
# YAML: also read 1e6 / 3.0e9 as floats (PyYAML's YAML 1.1 reads them as strings)
# --------------------------------------------------------------------------
class _Loader(yaml.SafeLoader):
    pass


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'''^(?:[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)
                |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$''', re.X),
    list('-+0123456789.'))


def _int_or_float(loader: yaml.SafeLoader, node: yaml.Node) -> Any:
    text = loader.construct_scalar(node)
    if re.fullmatch(r'[-+]?[0-9][0-9_]*', text):
        return int(text.replace('_', ''))
    return loader.construct_yaml_float(node)


_Loader.add_constructor('tag:yaml.org,2002:float', _int_or_float)


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ParameterError('profile', f'cannot read {path}: {exc}') from None
    try:
        data = yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise ParameterError('profile', f'{path}: YAML syntax error{where}: '
                             f"{getattr(exc, 'problem', None) or exc}") from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ParameterError('profile', f'{path} must hold a mapping, not {type(data).__name__}')
    return dict(data)


def available_profiles() -> list[str]:
    """Names of the shipped profiles."""
    return sorted(p.stem for p in PROFILE_DIR.glob('*.yaml'))


def _profile_path(name_or_path: str | Path) -> tuple[str, Path]:
    text = str(name_or_path)
    shipped = PROFILE_DIR / f'{text}.yaml'
    if '/' not in text and not text.endswith(('.yaml', '.yml')) and shipped.is_file():
        return text, shipped
    path = Path(text).expanduser()
    if path.is_file():
        return path.stem, path
    raise ParameterError('profile', f'{text!r} is neither a shipped profile '
                         f'({", ".join(available_profiles())}) nor a YAML file')


def _profile_values(name_or_path: str | Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """Flat values of a profile file, its ``base`` chain applied first."""
    _, path = _profile_path(name_or_path)
    path = path.resolve()
    if path in seen:
        raise ParameterError('base', f'circular profile bases: {[str(p) for p in seen]}')
    data = _read_yaml(path)
    data.pop(CALIBRATION_KEY, None)  # provenance and uncertainties of a calibrated profile
    base = data.pop('base', None)
    flat: dict[str, Any] = {}
    if base is not None:
        if not isinstance(base, str):
            raise ParameterError('base', f'must name a profile, got {base!r}')
        base_ref: str | Path = base
        if '/' in base or base.endswith(('.yaml', '.yml')):
            base_ref = (path.parent / base).resolve()
        flat.update(_profile_values(base_ref, seen + (path,)))
    flat.update(flatten(data))
    return flat


def profile_calibration(name_or_path: str | Path) -> dict[str, Any] | None:
    """The ``calibration`` section of a profile written by ``calibrate`` (None if absent).

    It holds the provenance (bags, date, software version), the fitted values with their
    uncertainties and the gap left between the calibrated model and the healthy bench; it
    sets no parameter.
    """
    _, path = _profile_path(name_or_path)
    section = _read_yaml(path.resolve()).get(CALIBRATION_KEY)
    return dict(section) if isinstance(section, Mapping) else None


def resolve(values: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Schema defaults overridden by ``values`` (flat or nested), validated.

    Raises
    ------
    ParameterError
        Unknown name, wrong type, NaN/inf, out of bounds, or an inconsistent pair
        (breakaway below Coulomb friction, total above volumetric efficiency,
        precharge not below the charge pressure).
    """
    out = SCHEMA.resolve(values)
    for part in ('pump', 'actuator'):
        brk, coul = out[f'{part}.friction.breakaway_nm'], out[f'{part}.friction.coulomb_nm']
        if brk < coul:
            raise ParameterError(f'{part}.friction.breakaway_nm',
                                 f'breakaway {brk:g} N m is below the Coulomb torque {coul:g}')
    if out['pump.total_efficiency'] > out['pump.volumetric_efficiency']:
        raise ParameterError('pump.total_efficiency',
                             'must not exceed the volumetric efficiency (eta_m <= 1)')
    if out['accumulator.precharge_pressure_pa'] >= out['accumulator.charge_pressure_pa']:
        raise ParameterError('accumulator.precharge_pressure_pa',
                             'must be below the charge pressure (else the accumulator is empty)')
    if (out['spring.hysteresis_torque_nm'] > 0.0
            and out['spring.hysteresis_stiffness_nm_per_rad'] == 0.0):
        raise ParameterError('spring.hysteresis_stiffness_nm_per_rad',
                             'must be > 0 when spring.hysteresis_torque_nm > 0')
    return out


def load_profile(name_or_path: str | Path,
                 overrides: Mapping[str, Any] | str | Path | None = None) -> PlantParams:
    """Load a shipped profile (by name) or a profile YAML (by path), then overrides.

    Parameters
    ----------
    name_or_path
        ``'thesis_sim'``, ``'as_built'``, ``'thesis_bench'``, or a path to a YAML file.
    overrides
        A mapping (nested or dotted keys) or the path of a YAML file of overrides.

    Returns
    -------
    PlantParams
    """
    name, _ = _profile_path(name_or_path)
    base = _profile_values(name_or_path)
    resolve(base)  # a broken profile is reported before the overrides
    if isinstance(overrides, (str, Path)):
        over = flatten(_read_yaml(Path(overrides).expanduser()))
    else:
        over = flatten(dict(overrides or {}))
    return PlantParams(resolve({**base, **over}), name, over)


@dataclass(frozen=True, eq=False)
class PlantParams:
    """Validated plant parameters of one profile plus overrides.

    Attributes
    ----------
    profile : str
        Profile name (the file stem for a path).
    overrides : dict
        The flat overrides applied on top of the profile.
    """

    _values: dict[str, Any]
    profile: str = 'defaults'
    overrides: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, '_values', resolve(self._values))
        object.__setattr__(self, 'overrides', dict(self.overrides or {}))
        object.__setattr__(self, '_kernel', None)

    @property
    def values(self) -> dict[str, Any]:
        """All parameter values, flat (a copy)."""
        return dict(self._values)

    def __getitem__(self, name: str) -> Any:
        try:
            return self._values[name]
        except KeyError:
            raise ParameterError(name, 'unknown parameter') from None

    def to_dict(self) -> dict[str, Any]:
        """Profile name, overrides and every value: run metadata, YAML/JSON-ready."""
        return {'profile': self.profile, 'overrides': dict(self.overrides),
                'values': dict(self._values)}

    def with_overrides(self, mapping: Mapping[str, Any] | None = None,
                       **kwargs: Any) -> PlantParams:
        """A copy with more overrides; keyword names use ``__`` for dots.

        ``p.with_overrides({'spring.stiffness_nm_per_rad': 160.0})`` and
        ``p.with_overrides(spring__stiffness_nm_per_rad=160.0)`` are the same.
        """
        extra = flatten(dict(mapping or {}))
        extra.update({k.replace('__', '.'): v for k, v in kwargs.items()})
        over = {**self.overrides, **extra}
        return PlantParams({**self._values, **extra}, self.profile, over)

    # ------------------------------------------------------------ derived
    @property
    def torque_constant_nm_per_a(self) -> float:
        """Kt = Ke (SI), from the speed constant in V/rpm."""
        return ds.torque_constant_nm_per_a(self._values['motor.speed_constant_v_per_rpm'])

    @property
    def hydraulic_ratio(self) -> float:
        """r = D_a / D_p: actuator torque per pump torque, pump speed per actuator speed."""
        return (self._values['actuator.displacement_m3_per_rad']
                / self._values['pump.displacement_m3_per_rad'])

    @property
    def leakage_coefficient_m3_per_s_pa(self) -> float:
        """Total pump leakage per Pa: (1 - eta_v) D_p w_nom / dp_nom."""
        v = self._values
        return ((1.0 - v['pump.volumetric_efficiency']) * v['pump.displacement_m3_per_rad']
                * v['pump.nominal_speed_rad_s'] / v['pump.nominal_pressure_pa'])

    @property
    def orifice_coefficient(self) -> float:
        """k_o of the orifice leakage ``q = k_o dp / sqrt(|dp| + p_t)``
        (:func:`~sea_plant_sim.fluid.orifice_flow`): ``k_o sqrt(dp_nom) = x D_p w_nom``."""
        v = self._values
        return (v['pump.orifice_leakage_fraction'] * v['pump.displacement_m3_per_rad']
                * v['pump.nominal_speed_rad_s'] / math.sqrt(v['pump.nominal_pressure_pa']))

    def pump_leakage_m3_per_s(self, dp_pa: float) -> float:
        """Steady flow lost by the pump at a pressure difference ``dp_pa``, m^3/s: the
        laminar leakage (:attr:`leakage_coefficient_m3_per_s_pa`, its external share
        counted across ``dp`` as the volumetric efficiency counts it) plus the orifice
        leakage (:func:`~sea_plant_sim.fluid.orifice_flow`)."""
        q_orif, _ = orifice_flow(float(dp_pa), self.orifice_coefficient,
                                 self._values['pump.orifice_transition_pa'])
        return self.leakage_coefficient_m3_per_s_pa * float(dp_pa) + q_orif

    @property
    def pump_friction_at_shaft(self) -> tuple[float, float, float, float]:
        """(breakaway N m, Coulomb N m, viscous N m s/rad, breakaway velocity rad/s) at the
        pump shaft, after referring the table from the actuator if so configured."""
        v = self._values
        brk, coul = v['pump.friction.breakaway_nm'], v['pump.friction.coulomb_nm']
        visc, wbrk = (v['pump.friction.viscous_nm_s_per_rad'],
                      v['pump.friction.breakaway_velocity_rad_s'])
        if v['pump.friction.referred_to'] == 'actuator':
            r = self.hydraulic_ratio
            return brk / r, coul / r, visc / r ** 2, wbrk * r
        return brk, coul, visc, wbrk

    @property
    def pressure_friction_coefficient_nm_per_pa(self) -> float:
        """k_tp of the pressure-dependent pump friction ``k_tp |dp|``.

        Chosen so that at the nominal point (dp_nom, w_nom) the whole friction torque
        (Coulomb + viscous + k_tp dp_nom) equals the loss of the mechanical efficiency,
        ``D_p dp_nom (1/eta_m - 1)``, eta_m = eta_total / eta_v; never negative.
        """
        v = self._values
        eta_m = v['pump.total_efficiency'] / v['pump.volumetric_efficiency']
        dp_nom, w_nom = v['pump.nominal_pressure_pa'], v['pump.nominal_speed_rad_s']
        _, coul, visc, _ = self.pump_friction_at_shaft
        loss = v['pump.displacement_m3_per_rad'] * dp_nom * (1.0 / eta_m - 1.0)
        return max(0.0, (loss - coul - visc * w_nom) / dp_nom)

    def total_efficiency_for(self, pressure_friction_nm_per_pa: float) -> float:
        """The ``pump.total_efficiency`` that gives the pressure-dependent pump friction
        ``k_tp`` with this plant's friction levels and volumetric efficiency: the inverse
        of :attr:`pressure_friction_coefficient_nm_per_pa` (for ``k_tp >= 0``)."""
        v = self._values
        dp_nom, w_nom = v['pump.nominal_pressure_pa'], v['pump.nominal_speed_rad_s']
        _, coul, visc, _ = self.pump_friction_at_shaft
        loss = pressure_friction_nm_per_pa * dp_nom + coul + visc * w_nom
        eta_m = 1.0 / (1.0 + loss / (v['pump.displacement_m3_per_rad'] * dp_nom))
        return eta_m * v['pump.volumetric_efficiency']

    @property
    def pump_side_inertia_kgm2(self) -> float:
        """Motor + gearbox (times N^2) + pump rotor, at the pump shaft."""
        v = self._values
        n = v['gearbox.ratio']
        return ((v['motor.rotor_inertia_kgm2'] + v['gearbox.inertia_kgm2']) * n * n
                + v['pump.rotor_inertia_kgm2'])

    @property
    def line_volume_m3(self) -> float:
        """Hose + dead volume of one line (without the chamber's swept volume)."""
        v = self._values
        hose = math.pi / 4.0 * v['lines.hose_bore_m'] ** 2 * v['lines.hose_length_m']
        return hose + v['actuator.dead_volume_m3']

    def output_mass_properties(self) -> tuple[float, float, float]:
        """(inertia kg m^2, gravity moment m g l_c N m, GRF lever m) of the output:
        Winter's shank for the body mass/height plus the pendulum hardware."""
        from sea_plant_sim.winter import shank_parameters

        v = self._values
        shank = shank_parameters(v['output.body_mass_kg'], v['output.body_height_m'])
        inertia = shank.inertia_about_knee_kgm2 + v['output.hardware_inertia_kgm2']
        mgl = v['output.gravity_m_per_s2'] * (shank.mass_kg * shank.com_from_knee_m
                                              + v['output.hardware_mass_kg']
                                              * v['output.hardware_com_m'])
        return inertia, mgl, shank.length_m

    def accumulator_initial_fluid_m3(self) -> float:
        """Liquid in the accumulator at the charge pressure (polytropic gas)."""
        v = self._values
        ratio = v['accumulator.precharge_pressure_pa'] / v['accumulator.charge_pressure_pa']
        n_gas = v['accumulator.polytropic_index']
        return v['accumulator.gas_volume_m3'] * (1.0 - ratio ** (1.0 / n_gas))

    @property
    def kernel(self) -> np.ndarray:
        """The float64 parameter vector of the numba kernels (read-only, cached)."""
        if self._kernel is None:
            object.__setattr__(self, '_kernel', self._build_kernel())
        return self._kernel

    def _build_kernel(self) -> np.ndarray:
        v = self._values
        k = np.zeros(N_KERNEL)
        kt = self.torque_constant_nm_per_a
        k[K_KT] = kt
        k[K_R] = v['motor.resistance_ohm']
        k[K_L] = v['motor.inductance_h']
        k[K_GAIN] = v['amplifier.gain_a_per_v'] * v['amplifier.gain_error']
        k[K_ILIM] = v['amplifier.current_limit_a']
        k[K_VS] = v['amplifier.supply_voltage_v']
        k[K_WC] = 2.0 * math.pi * v['amplifier.current_loop_bandwidth_hz']
        # Bridge off: the current falls through the freewheel diodes against the supply.
        k[K_TAU_OFF] = v['motor.inductance_h'] * v['amplifier.current_limit_a'] / v[
            'amplifier.supply_voltage_v']
        k[K_N] = v['gearbox.ratio']
        k[K_GEAR_LOSS] = 1.0 - v['gearbox.efficiency']
        k[K_J_PS] = self.pump_side_inertia_kgm2
        k[K_DP] = v['pump.displacement_m3_per_rad']
        k_leak = self.leakage_coefficient_m3_per_s_pa
        x_ext = v['pump.external_leakage_fraction']
        k[K_K_INT] = (1.0 - x_ext) * k_leak
        k[K_K_EXT] = x_ext * k_leak
        k[K_P_CASE] = v['pump.case_pressure_pa']
        k[K_K_TP] = self.pressure_friction_coefficient_nm_per_pa
        brk, coul, visc, wbrk = self.pump_friction_at_shaft
        k[K_PF_A] = math.sqrt(2.0 * math.e) * (brk - coul)
        k[K_PF_TC] = coul
        k[K_PF_F] = visc
        k[K_PF_WST] = wbrk * math.sqrt(2.0)
        k[K_PF_WC] = wbrk / 10.0
        k[K_DA] = v['actuator.displacement_m3_per_rad']
        k[K_THALF] = math.radians(v['actuator.travel_deg']) / 2.0
        k[K_JV] = v['actuator.inertia_kgm2']
        brk, coul = v['actuator.friction.breakaway_nm'], v['actuator.friction.coulomb_nm']
        wbrk = v['actuator.friction.breakaway_velocity_rad_s']
        k[K_AF_A] = math.sqrt(2.0 * math.e) * (brk - coul)
        k[K_AF_TC] = coul
        k[K_AF_F] = v['actuator.friction.viscous_nm_s_per_rad']
        k[K_AF_WST] = wbrk * math.sqrt(2.0)
        k[K_AF_WC] = wbrk / 10.0
        k[K_AF_TAU] = v['actuator.friction.memory_time_s']
        # A bristle stiffer than T_C per micro-radian is Coulomb friction for any step the
        # plant takes (and the stateless law's regularisation then serves it better).
        presliding = v['actuator.friction.presliding_deflection_rad']
        k[K_AF_SIGMA] = coul / presliding if presliding >= PRESLIDING_MIN_RAD else 0.0
        k[K_K_CROSS] = v['actuator.cross_leakage_m3_per_s_pa']
        k[K_STOP_K] = v['actuator.end_stop_stiffness_nm_per_rad']
        k[K_STOP_C] = v['actuator.end_stop_damping_nm_s_per_rad']
        k[K_STOP_W] = 1e-3
        k[K_V_LINE] = self.line_volume_m3
        if v['lines.extra_volume_m3'] != 0.0:
            k[K_V_LINE] = max(self.line_volume_m3 + v['lines.extra_volume_m3'], 1e-8)
        k[K_BETA_L] = v['fluid.liquid_bulk_modulus_pa']
        air = v['fluid.air_fraction']
        k[K_AIR_R] = air / (1.0 - air)
        k[K_AIR_N] = v['fluid.air_polytropic_index']
        k[K_AIR_PSOL] = v['fluid.air_dissolution_pressure_pa']
        k[K_P0] = v['fluid.reference_pressure_pa']
        k[K_P_VAP] = v['fluid.vapour_pressure_pa']
        k[K_LN_P_VAP] = math.log(v['fluid.vapour_pressure_pa'])
        k[K_P_PRE] = v['accumulator.precharge_pressure_pa']
        k[K_V_GAS] = v['accumulator.gas_volume_m3']
        k[K_ACC_N] = v['accumulator.polytropic_index']
        k[K_V_ACC0] = self.accumulator_initial_fluid_m3()
        k[K_P_CHARGE] = v['accumulator.charge_pressure_pa']
        k[K_CV_PCR] = v['check_valve.cracking_pressure_pa']
        k[K_CV_G] = v['check_valve.conductance_m3_per_s_pa']
        k[K_CV_W] = v['check_valve.transition_pa']
        k[K_KS] = v['spring.stiffness_nm_per_rad']
        k[K_SOFT] = v['spring.softening_per_rad']
        k[K_CS] = v['spring.damping_nm_s_per_rad']
        k[K_HYS_ZMAX] = v['spring.hysteresis_torque_nm']
        k[K_HYS_SIGMA] = v['spring.hysteresis_stiffness_nm_per_rad']
        k[K_MODE_FIXED] = 1.0 if v['output.mode'] == 'fixed' else 0.0
        inertia, mgl, l_grf = self.output_mass_properties()
        k[K_JO] = inertia
        k[K_MGL] = mgl
        k[K_BO] = v['output.bearing_damping_nm_s_per_rad']
        k[K_K_KNEE] = v['output.knee_stiffness_nm_per_rad']
        k[K_B_KNEE] = v['output.knee_damping_nm_s_per_rad']
        lever = v['output.load_cell_lever_m']
        k[K_K_LC] = v['output.load_cell_stiffness_n_per_m'] * lever * lever
        k[K_L_GRF] = l_grf
        k[K_THETA_O0] = v['output.initial_angle_rad']
        k[K_ENC_M] = float(v['sensors.motor_encoder_counts_per_rev'])
        k[K_ENC_S] = float(v['sensors.spring_encoder_counts_per_rev'])
        k[K_ENC_O] = float(v['sensors.output_encoder_counts_per_rev'])
        k[K_LC_SENS] = v['sensors.load_cell_sensitivity_v_per_n']
        k[K_LC_LEVER] = lever
        k[K_LC_OFF] = v['sensors.load_cell_offset_v']
        k[K_LC_NOISE] = v['sensors.load_cell_noise_v']
        k[K_PR_SENS] = v['sensors.pressure_sensitivity_v_per_pa']
        k[K_PR_OFF] = v['sensors.pressure_offset_v']
        k[K_PR_NOISE] = v['sensors.pressure_noise_v']
        k[K_CM_SENS] = v['sensors.current_monitor_v_per_a']
        k[K_CM_NOISE] = v['sensors.current_monitor_noise_v']
        k[K_SUBSTEPS] = float(v['integrator.substeps'])
        k[K_K_ORIF] = self.orifice_coefficient
        k[K_P_ORIF] = v['pump.orifice_transition_pa']
        k[K_BACKLASH] = 0.5 * v['spring.backlash_rad']
        k[K_DEADBAND] = v['sensors.spring_encoder_deadband_rad']
        k[K_PLAY] = v['sensors.spring_encoder_play_rad']
        k.setflags(write=False)
        return k

    @property
    def seed(self) -> int:
        """Sensor-noise seed."""
        return int(self._values['sensors.seed'])
