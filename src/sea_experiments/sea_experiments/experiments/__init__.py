"""Signal definitions of the bench experiments (thesis ch. 6), as plain Python.

Each named experiment turns a parameter dict (defaults = the thesis protocol, see
``docs/experiments.md``) into an :class:`ExperimentPlan`: its segments on a time line and
vectorised signal functions (torque reference, open-loop motor torque, external torque,
ground reaction forces), the controller settings it needs and the pendulum angle range.
No ROS import: the sequencer node, the offline runner and the analysis all use this.

Example
-------
>>> from sea_experiments.experiments import build_plan
>>> plan = build_plan('spring_calibration', {'ramp_s': 1.0})
>>> plan.duration_s, float(plan.reference_nm(145.0))
(155.0, 75.0)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from . import calibration, gait, multisine, separating, sine_sweeps, zero_impedance
from .definition import ExperimentDefinition
from .errors import ExperimentParameterError, PlanMismatchError
from .params import PEAK_TORQUE_NM, ParamSpec, resolve_params
from .plan import ControllerSettings, ExperimentPlan, Segment

__all__ = [
    'EXPERIMENTS',
    'PEAK_TORQUE_NM',
    'ControllerSettings',
    'ExperimentDefinition',
    'ExperimentParameterError',
    'ExperimentPlan',
    'ParamSpec',
    'PlanMismatchError',
    'Segment',
    'UnknownExperimentError',
    'build_plan',
    'default_params',
    'experiment_names',
    'get_definition',
    'plan_from_json',
]

EXPERIMENTS: dict[str, ExperimentDefinition] = {
    definition.name: definition
    for definition in (
        calibration.DEFINITION,
        sine_sweeps.OPEN_LOOP_DEFINITION,
        sine_sweeps.LARGE_FORCE_DEFINITION,
        sine_sweeps.SMALL_FORCE_DEFINITION,
        gait.STANCE_DEFINITION,
        gait.SWING_DEFINITION,
        zero_impedance.DEFINITION,
        multisine.DEFINITION,
        separating.STEP_HOLD_DEFINITION,
        separating.TRIANGLE_DEFINITION,
    )
}
"""Registry: experiment name → definition (parameters and builder)."""


class UnknownExperimentError(ValueError):
    """No experiment of that name."""


def experiment_names() -> tuple[str, ...]:
    """Names of all registered experiments."""
    return tuple(EXPERIMENTS)


def get_definition(name: str) -> ExperimentDefinition:
    """The definition of experiment ``name``.

    Raises
    ------
    UnknownExperimentError
        If there is no such experiment.
    """
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise UnknownExperimentError(
            f'unknown experiment {name!r} (known: {", ".join(EXPERIMENTS)})') from None


def default_params(name: str) -> dict[str, Any]:
    """The fully resolved default parameters of experiment ``name``."""
    return dict(build_plan(name).params)


def build_plan(name: str, params: Mapping[str, Any] | None = None) -> ExperimentPlan:
    """Build the plan of experiment ``name`` with ``params`` over its defaults.

    Parameters
    ----------
    name : str
        Registered experiment name (:func:`experiment_names`).
    params : Mapping or None
        Overrides; the full resolved dict of a plan (``plan.params``) is accepted too and
        builds the same plan.

    Raises
    ------
    UnknownExperimentError
        Unknown experiment name.
    ExperimentParameterError
        A parameter is unknown, of the wrong type, NaN/inf, out of range, or inconsistent
        with the others; the message names it and says why.
    """
    definition = get_definition(name)
    given = dict(params or {})
    resolved = resolve_params(name, definition.specs, given)
    return definition.build(resolved, given)


def plan_from_json(text: str | Mapping[str, Any], check: bool = True) -> ExperimentPlan:
    """Rebuild a plan from :meth:`ExperimentPlan.to_json` output (see there)."""
    return ExperimentPlan.from_json(text, check=check)
