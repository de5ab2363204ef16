"""Torque tracking of Winter's knee moment (thesis secs. 6.6 and 6.7).

* ``stance_torque_tracking``: the knee moment "between heel strike and toe off", fixed end
  (sec. 6.6), "applied to the system multiple times to average out any effects of noise".
  Optionally on the pendulum with the ground reaction forces of the same stride applied at
  its tip, as in the thesis's simulation model (sec. 5.3.2, eqs. 5.2, 5.3).
* ``swing_torque_tracking``: the knee moment "between toe off and heel strike", free
  pendulum (sec. 6.7), repeated. The thesis's simulated pendulum swung to 240° and spun
  round; here the plan carries an angle range the sequencer enforces (stops the run).

Readings
--------
* Profile: :func:`sea_plant_sim.winter.knee_moment_nm`, a periodic cubic spline through
  Winter's samples, times the body mass (default 120 kg: peak 0.615 N·m/kg × 120 =
  73.8 N·m, the thesis's 75 N·m requirement). Sign: Winter's (positive extensor), which is
  the bench's positive torque (``sea_msgs_py.contract``).
* Toe-off at 61.5 % of the 1.1396 s cycle (:func:`sea_plant_sim.winter.toe_off_percent`):
  stance 0.701 s, swing 0.438 s.
* The profile starts and ends away from zero (heel strike −0.196 N·m/kg, toe-off
  +0.125 N·m/kg, i.e. −23.5 and +14.9 N·m at 120 kg). Steps of that size are what cracked
  the real spring (sec. 6.3.2), so each repetition is entered and left through
  raised-cosine ramps of ``ramp_s`` (default 0.3 s; 0 = sudden, as the thesis's
  simulation) from and to zero, and repetitions are separated by ``rest_s`` at zero.
* The thesis does not give the number of repetitions; default 10.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from sea_plant_sim import winter

from .definition import ExperimentDefinition
from .params import (
    ParamSpec,
    check_peak,
    common_specs,
    controller_specs,
    refuse,
    resolve_controller_gains,
)
from .plan import ControllerSettings, ExperimentPlan, PlanBuilder
from .waveforms import Evaluator, ramp_evaluator

STANCE = 'stance_torque_tracking'
SWING = 'swing_torque_tracking'

DEFAULT_ANGLE_LIMITS_RAD = [-0.5, 2.0]


def body_specs() -> tuple[ParamSpec, ...]:
    """Body mass and height of the person whose gait (and shank) is used."""
    return (
        ParamSpec('body_mass_kg', 120.0,
                  "body mass: scales Winter's moment and forces and the shank "
                  '(thesis: 120 kg, peak 73.8 N·m)', unit='kg', lower=0.0, exclusive_lower=True),
        ParamSpec('body_height_m', 1.80,
                  'body height: shank length of the pendulum (Winter 0.246 H)', unit='m',
                  lower=0.0, exclusive_lower=True),
    )


def angle_limit_spec() -> ParamSpec:
    """Pendulum angle range the sequencer enforces."""
    return ParamSpec('angle_limits_rad', list(DEFAULT_ANGLE_LIMITS_RAD),
                     'pendulum angle range from hanging [low, high]; the run stops outside it',
                     unit='rad', lower=-2.0 * np.pi, upper=2.0 * np.pi, kind='pair')


STANCE_MOMENT_SCALE = 0.6
"""Default fraction of Winter's stance moment: the full moment (73.8 N·m at 120 kg) drives
the thesis's PI into the current limit on ``thesis_sim`` and the spring to the 85 N·m
limit (1.3 s); 0.6 (44 N·m) peaks at 66 N·m there."""
SWING_MOMENT_SCALE = 0.08
"""Default fraction of Winter's swing moment: the free pendulum is transparent between
repetitions, so each adds to the swing; the full moment takes it past −0.5 rad on
``thesis_sim`` and ``as_built`` in the first repetition, 0.08 keeps it within ±0.37 rad
over the ten."""


def _gait_specs(moment_scale: float) -> tuple[ParamSpec, ...]:
    return common_specs() + controller_specs(feedback='spring') + body_specs() + (
        ParamSpec('repetitions', 10, 'number of repetitions of the profile', unit='-', lower=1),
        ParamSpec('moment_scale', moment_scale, "fraction of Winter's knee moment played as "
                  'the reference (1 = the full moment of body_mass_kg)', unit='-', lower=0.0,
                  exclusive_lower=True, upper=1.0),
        ParamSpec('rest_s', 1.0, 'zero reference between repetitions (after '
                  'the ramp out, before the ramp in)', unit='s', lower=0.0),
        ParamSpec('ramp_s', 0.3, 'raised-cosine ramp from zero to the '
                  'profile start and from its end back to zero (0 = sudden)', unit='s', lower=0.0),
        ParamSpec('toe_off_pct', None, 'toe-off in percent of the cycle '
                  '(None = where the vertical force falls below 5 % of body weight)', unit='%',
                  lower=0.0, upper=100.0, exclusive_lower=True, exclusive_upper=True,
                  optional=True, kind='float'),
        angle_limit_spec(),
    )


STANCE_SPECS = _gait_specs(STANCE_MOMENT_SCALE) + (
    ParamSpec('output_mode', 'fixed',
              "'fixed' (thesis 6.6) or 'pendulum' with the stance ground reaction forces "
              'at its tip (thesis simulation, sec. 5.3.2)', choices=('fixed', 'pendulum')),
)
SWING_SPECS = _gait_specs(SWING_MOMENT_SCALE)


def check_angle_limits(name: str, limits: list[float]) -> tuple[float, float]:
    """The hanging rest position (0 rad) must lie inside the range."""
    low, high = limits
    if not low < 0.0 < high:
        refuse(name, 'angle_limits_rad', f'[{low:g}, {high:g}] does not contain the hanging '
               'position 0 rad: the run would stop at once')
    return low, high


def pendulum_info(params: Mapping[str, Any]) -> dict[str, float]:
    """Winter's shank for the experiment's body mass and height."""
    shank = winter.shank_parameters(params['body_mass_kg'], params['body_height_m'])
    return {'mass_kg': shank.mass_kg, 'length_m': shank.length_m,
            'com_from_knee_m': shank.com_from_knee_m,
            'inertia_about_knee_kgm2': shank.inertia_about_knee_kgm2,
            'body_mass_kg': params['body_mass_kg'], 'body_height_m': params['body_height_m']}


def _moment_evaluator(start_s: float, body_mass_kg: float, start_pct: float,
                      cycle_s: float, scale: float = 1.0) -> Evaluator:
    def evaluate(t: np.ndarray) -> np.ndarray:
        percent = start_pct + 100.0 * (np.asarray(t) - start_s) / cycle_s
        return scale * winter.knee_moment_nm(body_mass_kg, percent)
    return evaluate


def _grf_evaluators(start_s: float, body_mass_kg: float) -> tuple[Evaluator, Evaluator]:
    return (lambda t: winter.grf_horizontal_n(body_mass_kg, np.asarray(t) - start_s),
            lambda t: winter.grf_vertical_n(body_mass_kg, np.asarray(t) - start_s))


def _build(name: str, phase: str, output_mode: str, params: dict[str, Any],
           given: Mapping[str, Any]) -> ExperimentPlan:
    resolve_controller_gains(name, params, given)
    data = winter.default_gait_data()
    if params['toe_off_pct'] is None:
        params['toe_off_pct'] = winter.toe_off_percent(data)
    toe_off = params['toe_off_pct']
    start_pct, end_pct = (0.0, toe_off) if phase == 'stance' else (toe_off, 100.0)
    cycle_s = data.cycle_duration_s
    duration_s = (end_pct - start_pct) / 100.0 * cycle_s
    mass, scale = params['body_mass_kg'], params['moment_scale']
    fine_pct = np.linspace(start_pct, end_pct, 2001)
    profile = scale * winter.knee_moment_nm(mass, fine_pct)
    check_peak(name, 'body_mass_kg', float(np.max(np.abs(profile))))
    first_nm = scale * float(winter.knee_moment_nm(mass, start_pct))
    last_nm = scale * float(winter.knee_moment_nm(mass, end_pct))
    pendulum = output_mode == 'pendulum'
    limits = check_angle_limits(name, params['angle_limits_rad']) if pendulum else None
    ramp_s = params['ramp_s']

    plan = PlanBuilder()
    plan.add('settle', params['settle_s'], 'zero', 'settle')
    for k in range(1, params['repetitions'] + 1):
        plan.add(f'ramp_in_{k:02d}', ramp_s, 'profile', 'transition',
                 {'repetition': k, 'from_nm': 0.0, 'to_nm': first_nm},
                 reference_nm=ramp_evaluator(plan.t_s, ramp_s, 0.0, first_nm))
        channels = {'reference_nm': _moment_evaluator(plan.t_s, mass, start_pct, cycle_s,
                                                      scale)}
        if pendulum and phase == 'stance':
            channels['grf_horizontal_n'], channels['grf_vertical_n'] = _grf_evaluators(
                plan.t_s, mass)
        plan.add(f'{phase}_{k:02d}', duration_s, 'profile', 'measure',
                 {'repetition': k, 'phase': phase, 'start_pct': start_pct,
                  'end_pct': end_pct, 'body_mass_kg': mass, 'moment_scale': scale,
                  'start_nm': first_nm,
                  'end_nm': last_nm, 'peak_nm': float(np.max(profile)),
                  'min_nm': float(np.min(profile)),
                  'ground_reaction': bool(pendulum and phase == 'stance')},
                 **channels)
        plan.add(f'ramp_out_{k:02d}', ramp_s, 'profile', 'transition',
                 {'repetition': k, 'from_nm': last_nm, 'to_nm': 0.0},
                 reference_nm=ramp_evaluator(plan.t_s, ramp_s, last_nm, 0.0))
        plan.add(f'rest_{k:02d}', params['rest_s'], 'zero', 'rest', {'repetition': k})
    return plan.build(name=name, params=params, output_mode=output_mode,
                      control='closed_loop',
                      controller=ControllerSettings.from_params('robot_in_control', params),
                      settle_s=params['settle_s'], angle_limits_rad=limits,
                      pendulum=pendulum_info(params) if pendulum else None)


def build_stance(params: dict[str, Any], given: Mapping[str, Any]) -> ExperimentPlan:
    """Heel strike → toe-off knee moment, repeated (thesis 6.6)."""
    return _build(STANCE, 'stance', params['output_mode'], params, given)


def build_swing(params: dict[str, Any], given: Mapping[str, Any]) -> ExperimentPlan:
    """Toe-off → heel strike knee moment on the free pendulum, repeated (thesis 6.7)."""
    return _build(SWING, 'swing', 'pendulum', params, given)


STANCE_DEFINITION = ExperimentDefinition(
    name=STANCE,
    summary="Winter's knee moment heel strike → toe-off, repeated, fixed end (thesis 6.6)",
    specs=STANCE_SPECS,
    build=build_stance,
)
SWING_DEFINITION = ExperimentDefinition(
    name=SWING,
    summary="Winter's knee moment toe-off → heel strike, repeated, free pendulum with angle "
            'limits (thesis 6.7)',
    specs=SWING_SPECS,
    build=build_swing,
)
