"""The library of candidate unmodelled effects: physically parameterised model changes.

Each :class:`Candidate` changes the nominal plant through its own parameters (one or
two, with units, bounds and a search scale) and nothing else.  ``kind='effect'`` are the
unmodelled effects the thesis suspected (sec. 6.9, ch. 7); ``kind='component'`` are
mismatched component sizes (the model's pump or vane is not the bench's), which a
diagnosis against a model of *another* design should name instead of inventing effects.

Scale candidates multiply the value of the model they are added to, so they compose in
forward selection (actuator friction x 8 on top of a model that already has leaky
pump is still x 8 of the nominal friction).

=====================  =====================================  ===========  ======
candidate              parameter                              bounds       scale
=====================  =====================================  ===========  ======
pump_leakage           pump volumetric efficiency (-)          0.30-0.99   linear
entrained_air          air volume fraction (-)               1e-4-0.10     log
actuator_friction      x breakaway, Coulomb, viscous (-)       0.2-50      log
pump_friction          x breakaway, Coulomb, viscous (-)       0.2-50      log
spring_stiffness       true / calibrated stiffness (-)        0.40-1.60    linear
spring_softening       c of T = k d (1 - c|d|) (1/rad)         0-c_max     linear
spring_hysteresis      Dahl half-width z_max (N·m)            0.02-10      log
sensor_resolution      spring torque per count (N·m)         1e-4-5        log
transport_delay        set-point delay (ms)                    0-40        whole periods
pump_displacement      x pump displacement D_p (-)             0.3-3.3     log
actuator_displacement  x vane displacement D_a (-)             0.3-3.3     log
orifice_leakage        sqrt(dp) leak share of nominal flow    0.003-0.5    log
hose_compliance        extra volume per line (x V_line)       0.02-3       log
spring_backlash        total play of the coupling (rad)       2e-4-0.05    log
sensor_deadband        rotation-sensor dead band (rad)        2e-4-0.05    log
amplifier_gain         true / datasheet amplifier gain (-)    0.5-1.5      linear
current_loop_lag       current-loop bandwidth (Hz)            5-3000       log
pump_mechanical_eff.   pump mechanical efficiency (-)         0.3-0.995    linear
friction_stribeck      x vane Stribeck velocity (-)           0.1-10       log
sensor_play            rotation-sensor play, width (rad)      2e-4-0.05    log
=====================  =====================================  ===========  ======

Choices (documented in ``docs/diagnosis.md``): the leakage candidate keeps the pump's
mechanical efficiency (total = eta_m x eta_v); the hysteresis candidate ties the Dahl
initial stiffness to four times the spring stiffness (the loop closes within a
quarter of z_max / k of deflection); the softening bound keeps ``|d| < 1/(2c)`` over the
largest recorded deflection with a 20 % margin; the sensor resolution is the spring
torque of one count at the recorded calibration, ``2 pi k_cal / counts``, and the step
of the lattice the recorded spring torque lives on (:func:`torque_quantum`) is tried
besides the search grid: a quantised sensor's objective is a needle at the true count
(two lattices agree only there), which no grid finds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sea_plant_sim.params import PlantParams

from .data import BenchRun
from .errors import DiagnosisError

__all__ = ['CANDIDATES', 'HYSTERESIS_STIFFNESS_RATIO', 'PUMP_FRICTION_LEVELS',
           'VANE_FRICTION_LEVELS', 'Candidate', 'CandidateContext', 'Model', 'ParamDef',
           'build_model', 'candidate_names', 'get_candidate', 'hysteresis_overrides',
           'keep_pressure_friction', 'spring_stiffness_overrides']

SCALES = ('linear', 'log', 'int')


@dataclass(frozen=True)
class ParamDef:
    """One fitted parameter: name, unit, bounds, search scale and nominal (no-effect) value."""

    name: str
    unit: str
    lower: float
    upper: float
    scale: str
    nominal: float
    doc: str

    def __post_init__(self) -> None:
        if self.scale not in SCALES:
            raise DiagnosisError(f'{self.name}: scale must be one of {SCALES}')
        if not self.lower < self.upper:
            raise DiagnosisError(f'{self.name}: lower bound must be below the upper bound')

    def to_unit(self, value: float) -> float:
        """Parameter value -> search coordinate in [0, 1]."""
        if self.scale == 'log':
            return (math.log(value) - math.log(self.lower)) / (
                math.log(self.upper) - math.log(self.lower))
        return (value - self.lower) / (self.upper - self.lower)

    def from_unit(self, u: float) -> float:
        """Search coordinate in [0, 1] -> parameter value (whole numbers for 'int')."""
        u = min(max(float(u), 0.0), 1.0)
        if self.scale == 'log':
            return math.exp(math.log(self.lower) + u * (math.log(self.upper)
                                                        - math.log(self.lower)))
        value = self.lower + u * (self.upper - self.lower)
        return float(round(value)) if self.scale == 'int' else value

    def to_dict(self) -> dict:
        return {'name': self.name, 'unit': self.unit, 'lower': self.lower, 'upper': self.upper,
                'scale': self.scale, 'nominal': self.nominal, 'doc': self.doc}


@dataclass(frozen=True)
class CandidateContext:
    """What the bounds and conversions of some candidates need from the recorded runs."""

    spring_calibration_nm_per_rad: float
    max_deflection_rad: float
    control_period_s: float


@dataclass(frozen=True)
class Model:
    """A plant model: parameters plus a set-point delay (whole control periods)."""

    params: PlantParams
    delay_periods: int = 0
    terms: tuple[tuple[str, tuple[float, ...]], ...] = ()

    @property
    def label(self) -> str:
        return ' + '.join(name for name, _ in self.terms) or 'nominal'


Apply = Callable[[PlantParams, Sequence[float], CandidateContext],
                 tuple[dict[str, Any], int]]


@dataclass(frozen=True)
class Candidate:
    """One candidate effect (or component mismatch)."""

    name: str
    title: str
    kind: str
    params: tuple[ParamDef, ...]
    apply: Apply
    physics: str
    bounds: Callable[[CandidateContext], tuple[ParamDef, ...]] | None = None
    hint: Callable[[Sequence[BenchRun], CandidateContext], list[tuple[float, ...]]] | None = None
    exact_interval: Callable[[Sequence[float], CandidateContext],
                             list[tuple[float, float]]] | None = None

    def hints(self, runs: Sequence[BenchRun], ctx: CandidateContext
              ) -> list[tuple[float, ...]]:
        """Values read directly off the data, evaluated besides the search grid."""
        return self.hint(runs, ctx) if self.hint is not None else []

    def param_defs(self, ctx: CandidateContext) -> tuple[ParamDef, ...]:
        """Parameter definitions, with bounds that depend on the data resolved."""
        return self.bounds(ctx) if self.bounds is not None else self.params

    def overrides(self, base: PlantParams, values: Sequence[float],
                  ctx: CandidateContext) -> tuple[dict[str, Any], int]:
        """Plant overrides and extra delay periods for ``values`` on top of ``base``."""
        if len(values) != len(self.params):
            raise DiagnosisError(f'{self.name}: expected {len(self.params)} value(s), '
                                 f'got {len(values)}')
        return self.apply(base, values, ctx)

    def to_dict(self, ctx: CandidateContext | None = None) -> dict:
        defs = self.param_defs(ctx) if ctx is not None else self.params
        return {'name': self.name, 'title': self.title, 'kind': self.kind,
                'physics': self.physics, 'params': [p.to_dict() for p in defs]}


# --------------------------------------------------------------------------
# The library
# --------------------------------------------------------------------------
def _scale(base: PlantParams, names: Sequence[str], factor: float) -> dict[str, Any]:
    return {n: base[n] * factor for n in names}


VANE_FRICTION_LEVELS = ('actuator.friction.breakaway_nm', 'actuator.friction.coulomb_nm',
                        'actuator.friction.viscous_nm_s_per_rad')
PUMP_FRICTION_LEVELS = ('pump.friction.breakaway_nm', 'pump.friction.coulomb_nm',
                        'pump.friction.viscous_nm_s_per_rad')
"""The friction levels a friction factor scales (vane and pump)."""
HYSTERESIS_STIFFNESS_RATIO = 4.0
"""Dahl initial stiffness of a spring hysteresis per unit spring stiffness: the loop
closes within a quarter of ``z_max / k`` of deflection."""


def keep_pressure_friction(base: PlantParams, over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` (new pump friction levels) plus the total efficiency that keeps ``base``'s
    pressure-dependent pump friction ``k_tp |dp|``: that friction is an effect of its own
    (``pump_mechanical_efficiency``), which a change of the levels must not move (with the
    mechanical efficiency held, x 6 levels would take half of it away)."""
    k_tp = base.pressure_friction_coefficient_nm_per_pa
    return {**over, 'pump.total_efficiency': base.with_overrides(over).total_efficiency_for(k_tp)}


def _leakage(base: PlantParams, v: Sequence[float], ctx: CandidateContext
             ) -> tuple[dict[str, Any], int]:
    eta_m = base['pump.total_efficiency'] / base['pump.volumetric_efficiency']
    return {'pump.volumetric_efficiency': v[0], 'pump.total_efficiency': eta_m * v[0]}, 0


def _air(base: PlantParams, v: Sequence[float], ctx: CandidateContext
         ) -> tuple[dict[str, Any], int]:
    return {'fluid.air_fraction': v[0]}, 0


def _actuator_friction(base: PlantParams, v: Sequence[float], ctx: CandidateContext
                       ) -> tuple[dict[str, Any], int]:
    # the bristle's stiffness T_C / presliding is the seal's contact stiffness, kept: the
    # presliding deflection grows with the level (LuGre's and Dahl's fixed sigma)
    return _scale(base, (*VANE_FRICTION_LEVELS,
                         'actuator.friction.presliding_deflection_rad'), v[0]), 0


def _pump_friction(base: PlantParams, v: Sequence[float], ctx: CandidateContext
                   ) -> tuple[dict[str, Any], int]:
    return keep_pressure_friction(base, _scale(base, PUMP_FRICTION_LEVELS, v[0])), 0


def spring_stiffness_overrides(base: PlantParams, factor: float) -> dict[str, float]:
    """The spring stiffness ``factor`` x the base's; a Dahl hysteresis of the base keeps
    its loop's shape (its initial stiffness scales alike)."""
    over = {'spring.stiffness_nm_per_rad': float(base['spring.stiffness_nm_per_rad']) * factor}
    if base['spring.hysteresis_torque_nm'] > 0.0:
        over['spring.hysteresis_stiffness_nm_per_rad'] = (
            float(base['spring.hysteresis_stiffness_nm_per_rad']) * factor)
    return over


def hysteresis_overrides(base: PlantParams, z_max_nm: float, stiffness_factor: float = 1.0
                         ) -> dict[str, float]:
    """A spring Dahl hysteresis of half-width ``z_max_nm`` whose initial stiffness is
    :data:`HYSTERESIS_STIFFNESS_RATIO` x the spring's (the base's x ``stiffness_factor``)."""
    k_nm_per_rad = float(base['spring.stiffness_nm_per_rad']) * stiffness_factor
    return {'spring.hysteresis_torque_nm': float(z_max_nm),
            'spring.hysteresis_stiffness_nm_per_rad': HYSTERESIS_STIFFNESS_RATIO * k_nm_per_rad}


def _stiffness(base: PlantParams, v: Sequence[float], ctx: CandidateContext
               ) -> tuple[dict[str, Any], int]:
    return spring_stiffness_overrides(base, v[0]), 0


def _softening(base: PlantParams, v: Sequence[float], ctx: CandidateContext
               ) -> tuple[dict[str, Any], int]:
    return {'spring.softening_per_rad': v[0]}, 0


def _softening_bounds(ctx: CandidateContext) -> tuple[ParamDef, ...]:
    c_max = min(3.0, 1.0 / (2.0 * 1.2 * max(ctx.max_deflection_rad, 1e-3)))
    return (ParamDef('softening_per_rad', '1/rad', 0.0, c_max, 'linear', 0.0,
                     'c of T = k d (1 - c |d|): stiffness falls by c |d|'),)


def _hysteresis(base: PlantParams, v: Sequence[float], ctx: CandidateContext
                ) -> tuple[dict[str, Any], int]:
    return hysteresis_overrides(base, v[0]), 0


def _resolution_counts(resolution_nm: float, ctx: CandidateContext) -> int:
    return max(1, int(round(2.0 * math.pi * ctx.spring_calibration_nm_per_rad / resolution_nm)))


def _resolution(base: PlantParams, v: Sequence[float], ctx: CandidateContext
                ) -> tuple[dict[str, Any], int]:
    return {'sensors.spring_encoder_counts_per_rev': _resolution_counts(v[0], ctx)}, 0


def torque_quantum(x: np.ndarray, min_steps: int = 20) -> float | None:
    """Step of the lattice a quantised signal lives on (None if it is not quantised).

    The smallest non-zero change between samples; accepted when at least 95 % of all
    non-zero changes are whole multiples of it (within 2 %).
    """
    d = np.abs(np.diff(np.asarray(x, dtype=float)))
    d = d[d > 1e-9 * max(1.0, float(np.max(np.abs(x))))]
    if d.size < min_steps:
        return None
    q = float(np.min(d))
    ratio = d / q
    if np.mean(np.abs(ratio - np.round(ratio)) < 0.02) < 0.95:
        return None
    return q


def _resolution_hint(runs: Sequence[BenchRun], ctx: CandidateContext
                     ) -> list[tuple[float, ...]]:
    out: list[tuple[float, ...]] = []
    for run in runs:
        q = torque_quantum(run.signals['spring_torque_nm'])
        if q is not None and all(abs(q / v[0] - 1.0) > 1e-6 for v in out):
            out.append((q,))
    return out


def _resolution_interval(values: Sequence[float], ctx: CandidateContext
                         ) -> list[tuple[float, float]]:
    counts = _resolution_counts(values[0], ctx)
    k = 2.0 * math.pi * ctx.spring_calibration_nm_per_rad
    return [(k / (counts + 1), k / max(counts - 1, 1))]


def _delay(base: PlantParams, v: Sequence[float], ctx: CandidateContext
           ) -> tuple[dict[str, Any], int]:
    return {}, int(round(v[0] * 1e-3 / ctx.control_period_s))


def _delay_bounds(ctx: CandidateContext) -> tuple[ParamDef, ...]:
    period_ms = ctx.control_period_s * 1e3
    n_max = max(2, int(round(40.0 / period_ms)))
    return (ParamDef('delay_ms', 'ms', 0.0, n_max * period_ms, 'int', 0.0,
                     'set-point delay (whole control periods)'),)


def _pump_disp(base: PlantParams, v: Sequence[float], ctx: CandidateContext
               ) -> tuple[dict[str, Any], int]:
    return _scale(base, ('pump.displacement_m3_per_rad',), v[0]), 0


def _act_disp(base: PlantParams, v: Sequence[float], ctx: CandidateContext
              ) -> tuple[dict[str, Any], int]:
    return _scale(base, ('actuator.displacement_m3_per_rad',), v[0]), 0


def _orifice(base: PlantParams, v: Sequence[float], ctx: CandidateContext
             ) -> tuple[dict[str, Any], int]:
    return {'pump.orifice_leakage_fraction': v[0]}, 0


def _hose(base: PlantParams, v: Sequence[float], ctx: CandidateContext
          ) -> tuple[dict[str, Any], int]:
    return {'lines.extra_volume_m3': base['lines.extra_volume_m3']
            + v[0] * base.line_volume_m3}, 0


def _backlash(base: PlantParams, v: Sequence[float], ctx: CandidateContext
              ) -> tuple[dict[str, Any], int]:
    return {'spring.backlash_rad': v[0]}, 0


def _deadband(base: PlantParams, v: Sequence[float], ctx: CandidateContext
              ) -> tuple[dict[str, Any], int]:
    return {'sensors.spring_encoder_deadband_rad': v[0]}, 0


def _play(base: PlantParams, v: Sequence[float], ctx: CandidateContext
          ) -> tuple[dict[str, Any], int]:
    return {'sensors.spring_encoder_play_rad': v[0]}, 0


def _gain(base: PlantParams, v: Sequence[float], ctx: CandidateContext
          ) -> tuple[dict[str, Any], int]:
    return {'amplifier.gain_error': base['amplifier.gain_error'] * v[0]}, 0


def _current_lag(base: PlantParams, v: Sequence[float], ctx: CandidateContext
                 ) -> tuple[dict[str, Any], int]:
    return {'amplifier.current_loop_bandwidth_hz': v[0]}, 0


def _mech_eff(base: PlantParams, v: Sequence[float], ctx: CandidateContext
              ) -> tuple[dict[str, Any], int]:
    return {'pump.total_efficiency': v[0] * base['pump.volumetric_efficiency']}, 0


def _stribeck(base: PlantParams, v: Sequence[float], ctx: CandidateContext
              ) -> tuple[dict[str, Any], int]:
    key = 'actuator.friction.breakaway_velocity_rad_s'
    return {key: base[key] * v[0]}, 0


CANDIDATES: dict[str, Candidate] = {c.name: c for c in (
    Candidate('pump_leakage', 'pump leakage', 'effect',
              (ParamDef('volumetric_efficiency', '-', 0.30, 0.99, 'linear', float('nan'),
                        'pump volumetric efficiency at the nominal point'),),
              _leakage, 'internal + external pump leakage ~ (1 - eta_v) D_p w_nom / dp_nom per '
              'Pa: a flow path across the pump (slow pressure build-up, lower static gain '
              'in open loop)'),
    Candidate('entrained_air', 'entrained air', 'effect',
              (ParamDef('air_fraction', '-', 1e-4, 0.10, 'log', float('nan'),
                        'free-air volume fraction at the reference pressure'),),
              _air, 'softer fluid at low pressure: slower pressure build-up, lower hydraulic '
              'stiffness (phase lag, lower resonance)'),
    Candidate('actuator_friction', 'actuator (vane) friction', 'effect',
              (ParamDef('scale', 'x', 0.2, 50.0, 'log', 1.0,
                        'factor on the vane breakaway, Coulomb and viscous friction (and '
                        'on the presliding deflection: the bristle stiffness is kept)'),),
              _actuator_friction, 'vane seal friction (Stribeck): torque lost between '
              'ΔP and the spring, no response to small inputs, stick-slip'),
    Candidate('pump_friction', 'pump friction', 'effect',
              (ParamDef('scale', 'x', 0.2, 50.0, 'log', 1.0,
                        'factor on the pump breakaway, Coulomb and viscous friction'),),
              _pump_friction, 'pump (and coupling) friction: torque lost between the motor and '
              'ΔP'),
    Candidate('spring_stiffness', 'spring stiffness (true vs calibrated)', 'effect',
              (ParamDef('scale', 'x', 0.40, 1.60, 'linear', 1.0,
                        'true spring stiffness / the stiffness of the model'),),
              _stiffness, 'the spring is softer or stiffer than the driver\'s calibration '
              'assumes: spring-torque estimate and load cell disagree by a constant ratio, the '
              'resonance moves'),
    Candidate('spring_softening', 'spring non-linearity (softening)', 'effect',
              (ParamDef('softening_per_rad', '1/rad', 0.0, 1.0, 'linear', 0.0,
                        'c of T = k d (1 - c |d|)'),),
              _softening, 'printed spring softens with deflection: large torques read high on '
              'the deflection sensor', bounds=_softening_bounds),
    Candidate('spring_hysteresis', 'spring hysteresis', 'effect',
              (ParamDef('hysteresis_torque_nm', 'N·m', 0.02, 10.0, 'log', 0.0,
                        'Dahl hysteresis half-width z_max'),),
              _hysteresis, 'polymer spring hysteresis (Dahl): loops between deflection and '
              'torque, phase lead of the load cell on the deflection'),
    Candidate('sensor_resolution', 'rotation-sensor resolution', 'effect',
              (ParamDef('resolution_nm', 'N·m', 1e-4, 5.0, 'log', float('nan'),
                        'spring torque of one count of the deflection sensor'),),
              _resolution, 'coarse spring rotation sensor: the loop cannot see torques below '
              'one count (dead band, limit cycles), staircase spring-torque signal',
              hint=_resolution_hint, exact_interval=_resolution_interval),
    Candidate('transport_delay', 'transport delay', 'effect',
              (ParamDef('delay_ms', 'ms', 0.0, 40.0, 'int', 0.0,
                        'set-point delay (whole control periods)'),),
              _delay, 'latency between the controller and the amplifier (communication, '
              'filters): phase lag growing with frequency', bounds=_delay_bounds),
    Candidate('pump_displacement', 'pump displacement (component)', 'component',
              (ParamDef('scale', 'x', 0.3, 3.3, 'log', 1.0,
                        'bench pump displacement / the model\'s'),),
              _pump_disp, 'another pump: torque per pressure and flow per revolution change '
              '(static open-loop gain ~ D_a/D_p)'),
    Candidate('actuator_displacement', 'vane displacement (component)', 'component',
              (ParamDef('scale', 'x', 0.3, 3.3, 'log', 1.0,
                        'bench vane displacement / the model\'s'),),
              _act_disp, 'another vane actuator: torque per pressure and flow per radian '
              'change (static open-loop gain ~ D_a/D_p, reflected inertia ~ (D_a/D_p)^2)'),
    # ---- effect forms beyond the laws above (issue 11.2)
    Candidate('orifice_leakage', 'turbulent (orifice) leakage', 'effect',
              (ParamDef('orifice_leakage_fraction', '-', 0.003, 0.5, 'log', 0.0,
                        'share of the nominal flow lost through a sqrt(dp) orifice at the '
                        'nominal pressure'),),
              _orifice, 'leakage through a worn gap or orifice, q ~ sqrt(dp): relatively '
              'more loss at low pressure than a laminar leak of the same nominal loss'),
    Candidate('hose_compliance', 'line/hose compliance', 'effect',
              (ParamDef('extra_volume_ratio', 'x V_line', 0.02, 3.0, 'log', 0.0,
                        'hose-wall compliance as extra liquid volume per line, in line volumes'),),
              _hose, 'elastic hoses: a softer hydraulic column at every pressure (unlike air, '
              'which softens most at low pressure)'),
    Candidate('spring_backlash', 'spring-coupling backlash', 'effect',
              (ParamDef('backlash_rad', 'rad', 2e-4, 0.05, 'log', 0.0,
                        'total play of the spring coupling'),),
              _backlash, 'play in the spring coupling: no torque within +-play/2 of zero '
              'deflection (a flat through zero, harmonics at small torques)'),
    Candidate('sensor_deadband', 'rotation-sensor dead band', 'effect',
              (ParamDef('deadband_rad', 'rad', 2e-4, 0.05, 'log', 0.0,
                        'dead band of the spring rotation sensor (reads 0 within +-band)'),),
              _deadband, 'spring rotation sensor with a dead band: the spring-torque reading '
              'is flat near zero while the load cell moves'),
    Candidate('amplifier_gain', 'amplifier gain error', 'effect',
              (ParamDef('gain_error', 'x', 0.5, 1.5, 'linear', 1.0,
                        'true amplifier gain / the datasheet gain'),),
              _gain, 'amplifier transconductance off its datasheet value: current (and all '
              'downstream) scaled in open loop'),
    Candidate('current_loop_lag', 'current-loop lag', 'effect',
              (ParamDef('current_loop_bandwidth_hz', 'Hz', 5.0, 3000.0, 'log', float('nan'),
                        'closed current-loop bandwidth'),),
              _current_lag, 'a slow current loop: phase lag of the current behind the command, '
              'growing with frequency'),
    Candidate('pump_mechanical_efficiency', 'pump mechanical efficiency', 'effect',
              (ParamDef('mechanical_efficiency', '-', 0.3, 0.995, 'linear', float('nan'),
                        'pump mechanical efficiency at the nominal point'),),
              _mech_eff, 'pressure-dependent pump friction k_tp |dp| (torque lost in '
              'proportion to the load), apart from the Coulomb level'),
    Candidate('friction_stribeck', 'vane friction Stribeck velocity', 'effect',
              (ParamDef('scale', 'x', 0.1, 10.0, 'log', 1.0,
                        'factor on the vane Stribeck (breakaway) velocity'),),
              _stribeck, 'vane friction whose breakaway hump is wider or narrower in speed '
              '(presliding freedom): the low-speed loss at small amplitudes'),
    # the dead band's other form: a play (hysteretic) rather than a zero zone
    Candidate('sensor_play', 'rotation-sensor play (hysteretic dead band)', 'effect',
              (ParamDef('play_rad', 'rad', 2e-4, 0.05, 'log', 0.0,
                        'total width of the play of the spring rotation sensor'),),
              _play, 'spring rotation sensor with play: after each reversal the spring-torque '
              'reading stays flat for the width of deflection travel, then lags it by half '
              'the width, anywhere in the range (a zero-zone dead band is flat around zero '
              'only; coupling backlash flattens the load cell too)'),
)}
"""The candidate library by name."""

EFFECTS = tuple(n for n, c in CANDIDATES.items() if c.kind == 'effect')
COMPONENTS = tuple(n for n, c in CANDIDATES.items() if c.kind == 'component')


def candidate_names(kinds: Sequence[str] = ('effect', 'component')) -> tuple[str, ...]:
    """Names of the candidates of the given kinds, in library order."""
    return tuple(n for n, c in CANDIDATES.items() if c.kind in kinds)


def get_candidate(name: str) -> Candidate:
    """The candidate ``name`` (DiagnosisError if unknown)."""
    try:
        return CANDIDATES[name]
    except KeyError:
        raise DiagnosisError(f'unknown candidate {name!r} (known: {", ".join(CANDIDATES)})'
                             ) from None


def nominal_values(candidate: Candidate, base: PlantParams,
                   ctx: CandidateContext | None = None) -> tuple[float, ...]:
    """The parameter values at which ``candidate`` leaves ``base`` unchanged.

    ``ctx`` is needed only where the value depends on the runs (the sensor resolution, in
    N·m of the driver's spring calibration)."""
    if candidate.name == 'pump_leakage':
        return (float(base['pump.volumetric_efficiency']),)
    if candidate.name == 'entrained_air':
        return (float(base['fluid.air_fraction']),)
    if candidate.name == 'spring_softening':
        return (float(base['spring.softening_per_rad']),)
    if candidate.name == 'spring_hysteresis':
        return (float(base['spring.hysteresis_torque_nm']),)
    if candidate.name == 'current_loop_lag':
        return (float(base['amplifier.current_loop_bandwidth_hz']),)
    if candidate.name == 'pump_mechanical_efficiency':
        return (float(base['pump.total_efficiency'] / base['pump.volumetric_efficiency']),)
    if candidate.name == 'orifice_leakage':
        return (float(base['pump.orifice_leakage_fraction']),)
    if candidate.name == 'spring_backlash':
        return (float(base['spring.backlash_rad']),)
    if candidate.name == 'sensor_deadband':
        return (float(base['sensors.spring_encoder_deadband_rad']),)
    if candidate.name == 'sensor_play':
        return (float(base['sensors.spring_encoder_play_rad']),)
    if candidate.name == 'sensor_resolution':
        if ctx is None:
            raise DiagnosisError('nominal_values: sensor_resolution needs the runs\' context')
        counts = float(base['sensors.spring_encoder_counts_per_rev'])
        return (2.0 * math.pi * ctx.spring_calibration_nm_per_rad / counts,)
    return tuple(p.nominal for p in candidate.params)


def build_model(nominal: PlantParams, terms: Sequence[tuple[str, Sequence[float]]],
                ctx: CandidateContext) -> Model:
    """The nominal model with the candidate ``terms`` ``(name, values)`` added in order."""
    params = nominal
    delay = 0
    for name, values in terms:
        over, extra = get_candidate(name).overrides(params, values, ctx)
        if over:
            params = params.with_overrides(over)
        delay += extra
    return Model(params, delay, tuple((n, tuple(float(x) for x in v)) for n, v in terms))


def describe_values(name: str, values: Sequence[float], base: PlantParams,
                    ctx: CandidateContext) -> dict[str, Any]:
    """Physical meaning of fitted values (the plant parameters they set)."""
    over, delay = get_candidate(name).overrides(base, values, ctx)
    out: dict[str, Any] = {k: (float(v) if isinstance(v, (int, float, np.floating)) else v)
                           for k, v in over.items()}
    if delay:
        out['delay_periods'] = delay
    return out


def context_from(spring_cal: Sequence[float], deflections: Sequence[float],
                 period_s: float) -> CandidateContext:
    """Context from the runs' calibrations and largest deflections."""
    return CandidateContext(float(np.median(spring_cal)), float(max(deflections, default=0.1)),
                            float(period_s))


def check_names(names: Sequence[str]) -> tuple[str, ...]:
    """Validate candidate names (DiagnosisError naming the unknown one)."""
    for n in names:
        get_candidate(n)
    return tuple(names)
