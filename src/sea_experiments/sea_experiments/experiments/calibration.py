"""Spring calibration (thesis sec. 6.3): a staircase of torque steps on the fixed end.

Reading of the thesis
---------------------
* "This step signal initiates with a 5 Nm value and after the system has settled, in
  approximately 10 seconds, the reference value increases by 5Nm ... until the maximum
  value of 75Nm is reached. The input signal has a total duration of 150 seconds": 15
  levels 5, 10, …, 75 N·m, each held 10 s, the first from t = 0 (fig. 6.12). So the
  default ``settle_s`` is 0 here: level k occupies ``[10 (k − 1), 10 k)`` s and 75 N·m
  is held from 140 to 150 s, as in the thesis (the bench starts at rest at zero).
* "the ideal torque sensor is used in the control loop": feedback ``load_cell``; the
  spring deflection is only recorded (that is what is being calibrated).
* The thesis's steps were sudden and their overshoot broke the real spring (sec. 6.3.2),
  so each step is a raised-cosine ramp of ``ramp_s`` (default 0.5 s; 0 restores the
  sudden steps) at the start of its 10 s interval.
* After the last level the thesis's signal simply ends; here an ``unload`` segment ramps
  the reference back to zero over ``unload_s`` (default 5 s; 0 = end at once).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .definition import ExperimentDefinition
from .params import (
    PEAK_TORQUE_NM,
    ParamSpec,
    common_specs,
    controller_specs,
    resolve_controller_gains,
)
from .plan import ControllerSettings, ExperimentPlan, PlanBuilder
from .waveforms import add_staircase, ramp_evaluator

NAME = 'spring_calibration'

SPECS = common_specs(settle_s=0.0) + controller_specs(feedback='load_cell') + (
    ParamSpec('step_nm', 5.0, 'height of each step (thesis: 5 N·m)', unit='N·m', lower=0.0,
              exclusive_lower=True, upper=PEAK_TORQUE_NM),
    ParamSpec('n_steps', 15, 'number of steps (thesis: 15, up to 75 N·m)', unit='-', lower=1),
    ParamSpec('step_interval_s', 10.0, 'time each level is held, ramp included (thesis: 10 s)',
              unit='s', lower=0.0, exclusive_lower=True),
    ParamSpec('ramp_s', 0.5,
              'raised-cosine ramp between levels (0 = sudden steps as in the thesis, which '
              'cracked the real spring)', unit='s', lower=0.0),
    ParamSpec('unload_s', 5.0,
              'raised-cosine ramp from the last level back to zero (0 = end at once)', unit='s',
              lower=0.0),
)


def build(params: dict[str, Any], given: Mapping[str, Any]) -> ExperimentPlan:
    """Build the calibration plan from resolved parameters."""
    resolve_controller_gains(NAME, params, given)
    plan = PlanBuilder()
    plan.add('settle', params['settle_s'], 'zero', 'settle')
    previous_nm = add_staircase(plan, NAME, params, hold_param='step_interval_s',
                                segment='step', index_key='step_index')
    plan.add('unload', params['unload_s'], 'step', 'transition',
             {'from_nm': previous_nm, 'to_nm': 0.0, 'ramp_s': params['unload_s']},
             reference_nm=ramp_evaluator(plan.t_s, params['unload_s'], previous_nm, 0.0))
    return plan.build(name=NAME, params=params, output_mode='fixed', control='closed_loop',
                      controller=ControllerSettings.from_params('robot_in_control', params),
                      settle_s=params['settle_s'])


DEFINITION = ExperimentDefinition(
    name=NAME,
    summary='staircase of 5 N·m steps every 10 s to 75 N·m on the fixed end, load-cell '
            'feedback (thesis 6.3)',
    specs=SPECS,
    build=build,
)
