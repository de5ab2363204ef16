"""Separating experiments: the tests a diagnosis proposes when look-alike effects explain
the same residual about equally (``docs/diagnosis.md``, "Ambiguity").

``pressure_step_hold`` — closed loop on the fixed end: raised-cosine torque steps up a
staircase and back down, each level held.  What it separates:

* entrained air against hose compliance: air stiffens with pressure (the step response
  at the low levels is slower than at the high levels), an elastic hose does not;
* leakage against friction: while a level is held, leakage makes the motor turn on
  (the motor angle drifts at constant torque), friction does not;
* pump against vane friction: the up and down staircases differ between the current
  and ΔP (pump) or between ΔP and the spring torque (vane).

``slow_triangle`` — closed loop on the fixed end: a slow triangle of torque reference
through zero, ``±amplitude_nm``.  What it separates: backlash in the spring coupling
(a flat of the load cell against the deflection around zero), a rotation-sensor dead
band (the spring-torque reading flat around zero while the load cell moves), a sensor
play (the reading flat after every reversal, wherever it happens, while the load cell
moves by ``k`` x the width), a wrong stiffness (a constant ratio everywhere) and friction
(a loop whose width does not depend on the deflection).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .definition import ExperimentDefinition
from .params import (
    PEAK_TORQUE_NM,
    ParamSpec,
    check_peak,
    common_specs,
    controller_specs,
    resolve_controller_gains,
)
from .plan import ControllerSettings, ExperimentPlan, PlanBuilder
from .waveforms import add_staircase

PRESSURE_STEP_HOLD = 'pressure_step_hold'
SLOW_TRIANGLE = 'slow_triangle'

STEP_SPECS = common_specs(settle_s=0.5) + controller_specs(feedback='spring') + (
    ParamSpec('step_nm', 10.0, 'height of each torque step', unit='N·m', lower=0.0,
              exclusive_lower=True, upper=PEAK_TORQUE_NM),
    ParamSpec('n_steps', 4, 'levels up (then the same levels down to zero)', unit='-',
              lower=1),
    ParamSpec('hold_s', 2.0, 'time each level is held, ramp included', unit='s', lower=0.0,
              exclusive_lower=True),
    ParamSpec('ramp_s', 0.05, 'raised-cosine ramp between levels', unit='s', lower=0.0),
)

TRIANGLE_SPECS = common_specs(settle_s=0.5) + controller_specs(feedback='spring') + (
    ParamSpec('amplitude_nm', 15.0, 'peak torque of the triangle (both signs)', unit='N·m',
              lower=0.0, exclusive_lower=True, upper=PEAK_TORQUE_NM),
    ParamSpec('period_s', 8.0, 'period of one triangle (slow: quasi-static)', unit='s',
              lower=0.0, exclusive_lower=True),
    ParamSpec('cycles', 2, 'number of triangles', unit='-', lower=1),
)


def build_step_hold(params: dict[str, Any], given: Mapping[str, Any]) -> ExperimentPlan:
    """Staircase of held torque levels up and back down (closed loop, fixed end)."""
    resolve_controller_gains(PRESSURE_STEP_HOLD, params, given)
    plan = PlanBuilder()
    plan.add('settle', params['settle_s'], 'zero', 'settle')
    add_staircase(plan, PRESSURE_STEP_HOLD, params, hold_param='hold_s', segment='hold',
                  index_key='index', down=True)
    return plan.build(name=PRESSURE_STEP_HOLD, params=params, output_mode='fixed',
                      control='closed_loop',
                      controller=ControllerSettings.from_params('robot_in_control', params),
                      settle_s=params['settle_s'])


def _triangle(start_s: float, period_s: float, amplitude_nm: float):
    """Triangle from 0 up to +A, down to -A and back to 0 over one period."""
    def ev(t: Any) -> np.ndarray:
        phase = np.mod((np.asarray(t, dtype=float) - start_s) / period_s + 0.25, 1.0)
        return amplitude_nm * (1.0 - 4.0 * np.abs(phase - 0.5))
    return ev


def build_triangle(params: dict[str, Any], given: Mapping[str, Any]) -> ExperimentPlan:
    """Slow triangles of torque reference through zero (closed loop, fixed end)."""
    resolve_controller_gains(SLOW_TRIANGLE, params, given)
    amp, period = params['amplitude_nm'], params['period_s']
    check_peak(SLOW_TRIANGLE, 'amplitude_nm', amp)
    plan = PlanBuilder()
    plan.add('settle', params['settle_s'], 'zero', 'settle')
    plan.add('triangle', period * params['cycles'], 'profile', 'measure',
             {'amplitude_nm': amp, 'period_s': period, 'cycles': params['cycles'],
              'shape': 'triangle'},
             reference_nm=_triangle(plan.t_s, period, amp))
    return plan.build(name=SLOW_TRIANGLE, params=params, output_mode='fixed',
                      control='closed_loop',
                      controller=ControllerSettings.from_params('robot_in_control', params),
                      settle_s=params['settle_s'])


STEP_HOLD_DEFINITION = ExperimentDefinition(
    name=PRESSURE_STEP_HOLD,
    summary='held torque steps up and down on the fixed end: air vs hose compliance, '
            'leakage vs friction (separating experiment)',
    specs=STEP_SPECS,
    build=build_step_hold,
)
TRIANGLE_DEFINITION = ExperimentDefinition(
    name=SLOW_TRIANGLE,
    summary='slow torque triangle through zero deflection on the fixed end: backlash vs '
            'stiffness vs sensor dead band (separating experiment)',
    specs=TRIANGLE_SPECS,
    build=build_triangle,
)
