"""A bench run as the diagnosis sees it: recorded signals, inputs, configuration.

:class:`BenchRun` holds, on the control-period grid from the plan start, the measured
signals of the causal chain (motor command, motor current, line pressures, actuator
angle, spring torque, load-cell torque), the recorded inputs to re-simulate (torque
reference, open-loop motor command, external torque, ground reaction) and the recorded
controller and driver configurations.  It comes from a run record
(:func:`from_record`): one of the offline runner in memory, or one read from a bag
(:func:`load_bag`, through :func:`sea_bag.record_bag.from_bag`, the one adapter
between bags and run records, on its time grid :mod:`sea_bag.grid`).

The plant description that simulated bags carry is never read: the diagnosis must not
know the bench's parameters.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sea_bag.errors import BagError
from sea_bag.grid import plan_time_s
from sea_bag.record_bag import RunBag
from sea_bag.signals import canonical, present_in, signal
from sea_experiments import bench
from sea_experiments.experiments import plan_from_json
from sea_experiments.experiments.plan import ExperimentPlan
from sea_experiments.player import PlanPlayer
from sea_experiments.resim import controller_settings, driver_settings
from sea_msgs_py import contract
from sea_plant_sim.params import PlantParams

from .errors import DiagnosisError
from .runner import RunSetup

__all__ = ['MEASURED', 'BenchRun', 'from_record', 'load_bag', 'model_for', 'setup_from_plan']

MEASURED = tuple(canonical(('motor_command_nm', 'motor_current_a', 'pressure_a_pa',
                            'pressure_b_pa', 'actuator_angle_rad', 'spring_torque_nm',
                            'load_cell_torque_nm', 'output_angle_rad')))
"""Measured signals the diagnosis compares (names of :mod:`sea_bag.signals`)."""
INPUTS = ('reference_nm', 'external_torque_nm', 'grf_horizontal_n', 'grf_vertical_n')
"""Recorded inputs of a re-simulation besides the open-loop motor command."""
MIN_PERIODS = 10


@dataclass(eq=False)
class BenchRun:
    """One recorded run on the control-period grid.

    Attributes
    ----------
    label : str
        Bag directory name (or a given label).
    experiment : str
    plan : ExperimentPlan
    setup : RunSetup
        Inputs and configurations for the re-simulation.
    signals : dict
        Measured signals (:data:`MEASURED`) plus ``dp_pa`` (A minus B), each (n,).
    status : str
        ``'completed'``, ``'aborted'`` ... as recorded.
    source : str
        Path of the bag, or ``'memory'``.
    """

    label: str
    experiment: str
    plan: ExperimentPlan
    setup: RunSetup
    signals: dict[str, np.ndarray]
    status: str = 'completed'
    reason: str = ''
    source: str = 'memory'
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def t_s(self) -> np.ndarray:
        """Sample times from the plan start, s."""
        return self.setup.t_s

    @property
    def closed_loop(self) -> bool:
        return self.setup.closed_loop

    @property
    def input_signal(self) -> np.ndarray:
        """The excitation: torque reference (closed loop) or motor command (open loop)."""
        return self.setup.reference_nm if self.closed_loop else self.setup.motor_open_nm

    @property
    def input_name(self) -> str:
        return 'reference_nm' if self.closed_loop else 'motor_command_nm'

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]


def _with_dp(signals: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    out = {name: np.asarray(signals[name], dtype=float) for name in MEASURED}
    out['dp_pa'] = out['pressure_a_pa'] - out['pressure_b_pa']
    return out


def setup_from_plan(plan: ExperimentPlan, driver: Mapping[str, Any],
                    controller: Mapping[str, Any], *,
                    control_rate_hz: float = contract.CONTROL_RATE_HZ_DEFAULT,
                    n: int | None = None, label: str | None = None) -> RunSetup:
    """Inputs of ``plan`` on the control grid with the given configurations (the inputs
    the offline runner and the sequencer play: :class:`~sea_experiments.player.PlanPlayer`)."""
    player = PlanPlayer(plan, control_rate_hz=control_rate_hz)
    n = player.n_periods if n is None else min(int(n), player.n_periods)
    inputs = player.inputs(0, n)
    return RunSetup(plan_time_s(np.arange(n), player.period_ns), inputs.reference_nm,
                    inputs.motor_command_nm, inputs.external_torque_nm,
                    inputs.grf_horizontal_n, inputs.grf_vertical_n,
                    plan.control == 'closed_loop', dict(controller), dict(driver),
                    bench.plant_overrides_for(plan), label or plan.name)


def from_record(record: Any, label: str | None = None, *, source: str = 'memory') -> BenchRun:
    """A :class:`~sea_bag.run_record.RunRecord` (offline, or read from a bag) as a bench run.

    The recorded reference (closed loop) or motor command (open loop) and, on a pendulum,
    the recorded external torque and ground reaction are the inputs.
    """
    meta = record.metadata
    if meta is None or not isinstance(meta.get('plan'), Mapping):
        raise DiagnosisError(f'{label or "record"}: run metadata has no plan (not a bench run '
                             'recorded by this software?)')
    plan = plan_from_json(meta['plan'])
    sig = record.signals
    t = np.asarray(record.t_s, dtype=float)
    label = label or meta.get('label') or plan.name
    closed = plan.control == 'closed_loop'
    zeros = np.zeros(t.size)

    def recorded(name: str) -> np.ndarray:
        if not _published(name, plan):
            return zeros
        if name not in sig:
            raise DiagnosisError(f'{label}: no {name} in the record (needed to re-simulate)')
        return np.asarray(sig[name], dtype=float)

    missing = [name for name in MEASURED if name not in sig]
    if missing:
        raise DiagnosisError(f'{label}: no {missing[0]} in the record (needed to compare)')
    setup = RunSetup(t, recorded('reference_nm'),
                     zeros if closed else np.asarray(sig['motor_command_nm'], dtype=float),
                     recorded('external_torque_nm'), recorded('grf_horizontal_n'),
                     recorded('grf_vertical_n'), closed, controller_settings(meta),
                     driver_settings(meta), bench.plant_overrides_for(plan), label,
                     sig.get('answer_delay_periods'))  # realtime runs: which answer acted when
    return BenchRun(label, plan.name, plan, setup, _with_dp(sig), record.status, record.reason,
                    source, {k: meta.get(k) for k in ('runner', 'bench', 'control_rate_hz')})


def _published(name: str, plan: ExperimentPlan) -> bool:
    """Whether a run of ``plan`` publishes signal ``name``'s topic."""
    return present_in(signal(name), plan.control, plan.output_mode)


# --------------------------------------------------------------------------
# Bags
# --------------------------------------------------------------------------
def load_bag(path: str | Path) -> BenchRun:
    """Read a recorded bag (graph or offline, any schema version the bag reader reads)
    as a :class:`BenchRun`.

    Raises
    ------
    DiagnosisError
        The bag cannot be read, lacks the run metadata (plan, driver) or a needed topic,
        or holds fewer than 10 control periods.
    """
    path = Path(path)
    try:
        bag = RunBag.open(path)
    except BagError as exc:
        raise DiagnosisError(f'{path}: {exc}') from None
    meta = bag.metadata
    if meta is None or meta.driver is None:
        what = 'run metadata' if meta is None else "the driver's configuration"
        raise DiagnosisError(f'{path.name}: the bag has no {what} (not a bench run recorded '
                             'by this software?)')
    if meta.closed_loop and meta.controller is None:
        raise DiagnosisError(f"{path.name}: closed-loop run without the controller's "
                             'configuration in its metadata')
    plan = plan_from_json(meta.plan)
    needed = [*MEASURED, *(n for n in INPUTS if _published(n, plan))]
    for name in needed:
        problem = bag.topic_problem(name)
        if problem:
            raise DiagnosisError(f'{path.name}: {problem} (needed to re-simulate)')
    try:
        record = bag.record(needed)
    except BagError as exc:
        raise DiagnosisError(f'{path.name}: {exc}') from None
    if record.n < MIN_PERIODS:
        raise DiagnosisError(f'{path.name}: only {record.n} control periods recorded')
    return from_record(record, path.name, source=str(path))


def model_for(run: BenchRun | RunSetup, base: PlantParams) -> PlantParams:
    """``base`` with what the run's experiment implies (output mode, pendulum body)."""
    setup = run.setup if isinstance(run, BenchRun) else run
    over = {k: v for k, v in setup.plant_overrides.items() if base[k] != v}
    return base.with_overrides(over) if over else base
