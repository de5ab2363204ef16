"""Re-simulate a recorded run from its bag's metadata alone.

A run bag's :class:`~sea_bag.run_metadata.RunMetadata` carries the experiment plan
(name and every signal parameter), the controller and driver configuration in force,
the plant profile with its overrides (simulated benches), the control rate and
``plan_start_ns`` (when the plan started after the bench came up).
:func:`resimulate` rebuilds all of that and runs it offline; with the same plant it
reproduces a lockstep graph run exactly::

    from sea_bag import RunBag
    record = resimulate(RunBag.open(BAG).metadata)

Given the bag itself (``resimulate(RunBag.open(BAG))``) it also replays a realtime
run's answer delays (:func:`answer_schedule`): which controller answer acted over
which period, so a realtime run is reproduced delay included.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from sea_bag.record_bag import RunBag
from sea_bag.run_metadata import CLOCK_LOCKSTEP, RunMetadata
from sea_bag.run_record import RunRecord
from sea_controller.law import CONTROLLER_SCHEMA
from sea_experiments import bench
from sea_experiments.experiments import ExperimentPlan
from sea_experiments.offline import run_plan
from sea_hw_driver.core import DRIVER_SCHEMA
from sea_msgs_py import contract
from sea_plant_sim.params import PlantParams, load_profile


class MetadataError(ValueError):
    """The bag's metadata lacks what a re-simulation needs (the message says what)."""


def plan_from_metadata(metadata: Mapping[str, Any]) -> ExperimentPlan:
    """The exact plan of the run."""
    plan = metadata.get('plan')
    if not plan:
        raise MetadataError("run metadata has no 'plan': not a bag written by this project")
    return ExperimentPlan.from_json(plan)


def plant_from_metadata(metadata: Mapping[str, Any]) -> PlantParams:
    """The simulated bench's plant (profile + overrides) of the run."""
    plant = metadata.get('plant')
    if not plant or 'profile' not in plant:
        raise MetadataError("run metadata has no 'plant': the bench was not simulated; "
                            'give a model profile instead')
    return load_profile(plant['profile'], plant.get('overrides') or None)


def controller_settings(metadata: Mapping[str, Any]) -> dict[str, Any]:
    """Controller parameters in force during the run (schema keys only)."""
    ctrl = metadata.get('controller') or metadata.get('controller_requested') or {}
    return {k: v for k, v in ctrl.items() if k in CONTROLLER_SCHEMA}


def driver_settings(metadata: Mapping[str, Any]) -> dict[str, Any]:
    """Driver calibration and limits in force during the run (schema keys only)."""
    return {k: v for k, v in (metadata.get('driver') or {}).items() if k in DRIVER_SCHEMA}


def answer_schedule(bag: RunBag) -> np.ndarray:
    """The recorded answer delay of every plan sample of ``bag`` (``run_plan``'s input).

    The record's ``answer_delay_periods`` (``/sea/raw/command``): per sample ``k`` the
    delay of the answer stamped ``t_k``, -1 where no answer to it was sent (missed or
    superseded).  A bag without the field (recorded before it existed, lockstep) gives
    0 for every sample.
    """
    name = 'answer_delay_periods'
    record = bag.record([name])
    if name not in record.signals:
        raise MetadataError(f'bag {bag.name!r}: {bag.topic_problem(name)}: no answer schedule')
    return np.asarray(record.signals[name], dtype=np.int64)


def resimulate(metadata: Mapping[str, Any] | RunBag,
               plant: PlantParams | str | None = None, *,
               overrides: Mapping[str, Any] | None = None, keep_driver: bool = True,
               duration_s: float | None = None,
               answer_delay_periods: Any = None) -> RunRecord:
    """Run the recorded experiment again, offline.

    Parameters
    ----------
    metadata
        The bag's run metadata (``RunBag.open(path).metadata``, or the stored mapping),
        or the opened bag: then a realtime run's answer delays are replayed too
        (:func:`answer_schedule`).
    plant
        The model to run: a profile name/path or parameters; default the
        bench's own plant from the metadata (simulated benches).
    overrides
        Extra plant overrides (a candidate effect, say).
    keep_driver
        Use the run's driver calibration and limits (default); otherwise the
        ones matching the model.
    duration_s
        Stop early.
    answer_delay_periods
        The answer delay of every plan sample (see
        :func:`sea_hw_driver.timing.acting_answers`); default: the bag's when
        ``metadata`` is a realtime bag, else 0 (lockstep).
    """
    if isinstance(metadata, RunBag):
        bag = metadata
        metadata = bag.metadata
        if metadata is None:
            raise MetadataError(f'bag {bag.name!r} has no run metadata')
        if answer_delay_periods is None and metadata.get('clock_mode') != CLOCK_LOCKSTEP:
            answer_delay_periods = answer_schedule(bag)
    if not isinstance(metadata, RunMetadata) and metadata.get('plan'):
        metadata = RunMetadata.from_dict(metadata)
    plan = plan_from_metadata(metadata)
    if plant is None:
        params = plant_from_metadata(metadata)
    elif isinstance(plant, PlantParams):
        params = plant
    else:
        params = load_profile(plant)
    params = bench.bench_plant(params, plan, overrides)
    rate = float(metadata.get('control_rate_hz') or contract.CONTROL_RATE_HZ_DEFAULT)
    return run_plan(plan, params, control_rate_hz=rate,
                    controller_overrides=controller_settings(metadata),
                    driver_overrides=driver_settings(metadata) if keep_driver else None,
                    duration_s=duration_s,
                    pre_roll_s=int(metadata.get('plan_start_ns') or 0) * 1e-9,
                    answer_delay_periods=answer_delay_periods)
