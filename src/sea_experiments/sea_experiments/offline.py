"""Offline runner: an experiment in-process, no ROS graph, same code as the graph.

One control period, exactly as the lockstep graph runs it:

1. the plant's raw sample at ``t_k`` goes through :class:`DriverCore`
   (calibration, limits);
2. the :class:`TorqueController` turns the reference at ``t_k`` and the
   fed-back torque into a motor command (open loop: the plan's motor torque);
3. the driver turns the command into the amplifier set point;
4. the plant advances one period with that set point held.

A realtime run is replayed with its recorded answer delays (``answer_delay_periods``):
the answer computed from sample ``k`` acts from sample ``k + d`` on, exactly as the
driver applied it (:func:`sea_hw_driver.timing.applied_schedule`, the one law); until
then the plant holds the previous answer.

The plan is played by the :class:`~sea_experiments.player.PlanPlayer` the
``sequencer`` node uses (inputs, segment and progress events, the angle-limit and
driver-fault stops).  The result is a :class:`~sea_bag.run_record.RunRecord` of every
signal at every period, which :func:`sea_bag.record_bag.to_bag` writes as the same bag
the graph records.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from sea_bag.grid import plan_time_s
from sea_bag.run_metadata import EVENT_PROGRESS, EVENT_RUN_END
from sea_bag.run_record import RunRecord
from sea_bag.signals import COMMAND_FIELDS, MEASUREMENT_FIELDS
from sea_controller.law import TorqueController
from sea_experiments import bench
from sea_experiments.player import PlanPlayer, RunEvent, run_metadata
from sea_hw_driver.core import CUT, DriverCore
from sea_hw_driver.timing import acting_answers
from sea_msgs_py import contract
from sea_plant_sim.params import PlantParams
from sea_plant_sim.plant import Plant

__all__ = ['run_plan']


def run_plan(plan: Any, plant_params: PlantParams, *,
             control_rate_hz: float = contract.CONTROL_RATE_HZ_DEFAULT,
             driver_overrides: Mapping[str, Any] | None = None,
             controller_overrides: Mapping[str, Any] | None = None,
             duration_s: float | None = None,
             pre_roll_s: float = 0.0,
             progress: Callable[[RunEvent], None] | None = None,
             plant: Any = None,
             answer_delay_periods: Sequence[int] | None = None) -> RunRecord:
    """Run ``plan`` on the simulated bench ``plant_params`` in-process.

    Parameters
    ----------
    plan
        An :class:`~sea_experiments.experiments.plan.ExperimentPlan`.
    plant_params
        The bench (output mode and pendulum body must match the plan: use
        :func:`sea_experiments.bench.bench_plant`).
    control_rate_hz
        Control rate.
    driver_overrides, controller_overrides
        Extra driver / controller parameters (e.g. other limits or gains).
    duration_s
        Stop early (default: the plan's duration).
    pre_roll_s
        Bench time before the plan starts, with zero inputs and the loop
        running (not recorded).  A graph run starts its plan ``plan_start_ns``
        after the bench came up; re-simulating it with that pre-roll replays
        the same plant states and sensor-noise samples (and the record's
        ``plan_start_ns`` is that of the graph run).
    progress
        Called with each segment change and progress event of the
        :class:`~sea_experiments.player.PlanPlayer` (``event.text`` is the line to
        show: percent, elapsed wall time and the time left).
    plant
        Another bench behind the raw channels, with the stepping interface of
        :class:`~sea_plant_sim.plant.Plant` (``reset``, ``sample``, ``step``,
        ``truth_vector``, ``time_s``); default: ``Plant(plant_params)``.  The driver and
        controller are still configured from ``plant_params`` (what the lab believes).
    answer_delay_periods
        A realtime run's recorded answer delays, one per plan sample (see
        :func:`sea_hw_driver.timing.acting_answers`; the record's ``answer_delay_periods``, or
        :func:`sea_experiments.resim.answer_schedule` of its bag).  The answer
        computed from sample ``k`` acts from ``k + d`` on.  Default: lockstep (0 everywhere).
        Samples past its end are answered in time.

    Returns
    -------
    RunRecord
        Every signal at every period (:mod:`sea_bag.signals`), raw channels, plant
        truth, metadata and events.
    """
    player = PlanPlayer(plan, control_rate_hz=control_rate_hz, duration_s=duration_s)
    period_ns, n = player.period_ns, player.n_periods
    dt_s = period_ns * 1e-9
    closed = plan.control == 'closed_loop'

    driver = DriverCore(bench.driver_config(plant_params, **(driver_overrides or {})))
    ctrl_settings = dict(plan.controller.to_config()) if plan.controller is not None else {}
    ctrl_settings.update(controller_overrides or {})
    controller = TorqueController(bench.controller_config(plant_params, ctrl_settings))
    feedback = controller.config['feedback']
    if plant is None:
        plant = Plant(plant_params, control_period_s=dt_s)
    plant.reset()
    sample = plant.sample()
    n_pre = int(round(pre_roll_s / dt_s))
    act = CUT  # the bench's output before any answer
    for _ in range(n_pre):
        m = driver.process_sample(sample, plant.time_s)
        measured = m.spring_torque_nm if feedback == 'spring' else m.load_cell_torque_nm
        command = controller.update(0.0, measured, dt_s, m.output_angle_rad) if closed else 0.0
        act = driver.command(command)
        sample = plant.step(act.setpoint_v, act.enable)
    origin_ns = n_pre * period_ns
    metadata = run_metadata(plan, plant_params, driver.config, controller.config,
                            control_rate_hz, plan_start_ns=origin_ns,
                            duration_s=player.duration_s,
                            controller_requested=ctrl_settings or None)

    delays = np.zeros(n, dtype=np.int64)
    if answer_delay_periods is not None:
        given = np.asarray(answer_delay_periods, dtype=float)[:n]
        delays[:given.size] = np.where(np.isfinite(given), given, -1).astype(np.int64)
    acting = acting_answers(delays)
    answers: list[Any] = []
    held = act  # what the bench holds when the plan starts (the pre-roll's last answer)
    inputs = player.inputs(0, n)
    ref, motor_open = inputs.reference_nm, inputs.motor_command_nm
    ext, grf_h, grf_v = inputs.external_torque_nm, inputs.grf_horizontal_n, inputs.grf_vertical_n
    out = {name: np.full(n, np.nan) for name in MEASUREMENT_FIELDS + COMMAND_FIELDS}
    raw_out = np.full((n, len(contract.RAW_SENSOR_CHANNELS)), np.nan)
    truth_out = np.full((n, len(contract.PLANT_TRUTH_NAMES)), np.nan)
    events = [player.start(origin_ns, controller=controller.config).to_message()]
    wall0 = time.perf_counter()
    k = -1
    for k in range(n):
        stamp_ns = origin_ns + k * period_ns
        raw_out[k] = sample
        truth_out[k] = plant.truth_vector()
        m = driver.process_sample(sample, stamp_ns / 1e9)
        for name in MEASUREMENT_FIELDS:
            out[name][k] = getattr(m, name)
        if closed:
            measured = m.spring_torque_nm if feedback == 'spring' else m.load_cell_torque_nm
            command = controller.update(float(ref[k]), measured, dt_s, m.output_angle_rad)
        else:
            command = float(motor_open[k])
        act = driver.command(command)  # the answer to sample k
        answers.append(act)
        if acting[k] >= 0:
            held = answers[acting[k]]
        applied = held
        out['reference_nm'][k] = ref[k]
        out['motor_command_nm'][k] = command
        out['motor_torque_nm'][k] = applied.motor_torque_nm
        out['setpoint_v'][k] = act.setpoint_v
        out['enable'][k] = 1.0 if act.enable else 0.0
        out['answer_delay_periods'][k] = delays[k]
        out['external_torque_nm'][k] = ext[k]
        out['grf_horizontal_n'][k] = grf_h[k]
        out['grf_vertical_n'][k] = grf_v[k]
        for event in player.tick(stamp_ns, output_angle_rad=m.output_angle_rad,
                                 driver_fault=driver.fault or ''):
            _note(event, events, progress)
        if player.finished:
            break
        sample = plant.step(applied.setpoint_v, applied.enable,
                            external_torque_nm=float(ext[k]),
                            grf_horizontal_n=float(grf_h[k]),
                            grf_vertical_n=float(grf_v[k]))
    stop = k + 1
    end = player.finish(origin_ns + max(stop - 1, 0) * period_ns)
    if end is not None:
        _note(end, events, progress)
    return RunRecord(
        t_s=plan_time_s(np.arange(stop), period_ns),
        signals={name: a[:stop] for name, a in out.items()},
        raw=raw_out[:stop], truth=truth_out[:stop], metadata=metadata,
        status=player.status, reason=player.reason,
        wall_time_s=time.perf_counter() - wall0, events=events, origin_ns=origin_ns)


def _note(event: RunEvent, events: list[dict[str, Any]],
          progress: Callable[[RunEvent], None] | None) -> None:
    """Keep a run event in the record (progress is only shown) and show it."""
    if event.kind != EVENT_PROGRESS:
        events.append(event.to_message())
    if progress is not None and event.text and event.kind != EVENT_RUN_END:
        progress(event)
