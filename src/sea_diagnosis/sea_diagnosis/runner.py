"""Compiled re-simulation of a run: plant, driver calibration and controller in one loop.

The diagnosis simulates every recorded experiment hundreds of times (nominal model,
each candidate effect at each trial value).  The reference offline runner
(:func:`sea_experiments.offline.run_plan`) spends about 70 us of Python per control
period around an 18 us plant kernel; this module runs the same period, in the same
order, inside one numba function:

1. the raw sample at ``t_k`` is calibrated by the driver's own step function
   (:func:`sea_hw_driver.kernel.calibrate`, compiled);
2. closed loop: the controller's own update (:func:`sea_controller.kernel.update`,
   compiled), which :class:`sea_controller.law.TorqueController` runs too; open loop: the
   recorded motor command;
3. the driver's torque -> current -> set-point conversion with its current clip
   (:func:`sea_hw_driver.kernel.actuate`);
4. optionally a transport delay of ``delay_periods`` control periods on the set point
   (the candidate effect "transport delay": the plant has no delay parameter);
5. the plant advances one period (:func:`sea_plant_sim.dynamics.advance_period`).

Differences from ``run_plan``, on purpose: the driver's protective limits and faults
are not modelled (a model has nothing to protect, and a model that trips would predict
nothing for the rest of the record; the comparison ends where the bench record ends),
and the sensor noise is off unless asked for (a model predicts the expected signal).
No arithmetic of the law or the calibration is written here: the loop calls the step
functions of ``sea_controller`` and ``sea_hw_driver``.  The equivalence with
``run_plan`` (same plan, same parameters, noise on) is guarded by
``test_diagnosis_runner.py``.

The simulated driver reads the encoders with the plant's own counts per revolution: the
encoder resolution is a property of the (model) hardware, and a driver is configured
for the encoders it has.  Every other calibration value (spring stiffness, load-cell,
pressure and current-monitor gains, torque constant) is the recorded one.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numba as nb
import numpy as np

from sea_controller import compiled as law_jit
from sea_controller import kernel as law
from sea_controller.law import CONTROLLER_SCHEMA
from sea_hw_driver import compiled as driver_jit
from sea_hw_driver import kernel as drv_k
from sea_hw_driver.core import DRIVER_SCHEMA
from sea_hw_driver.timing import acting_answers
from sea_msgs_py.jit import refresh_stale_cache
from sea_plant_sim.dynamics import (
    NTRUTH,
    NU,
    NX,
    U_EN,
    U_FH,
    U_FV,
    U_ICMD,
    U_TEXT,
    advance_period,
    amplifier_command,
    initial_state,
    make_workspace,
    truth,
)
from sea_plant_sim.params import (
    K_CM_NOISE,
    K_LC_NOISE,
    K_PR_NOISE,
    K_SUBSTEPS,
    KERNEL_SOURCES,
    PlantParams,
)
from sea_plant_sim.sensors import NMEM, NRAW, raw_sample, reset_memory

from .errors import DiagnosisError

__all__ = [
    'SIGNALS', 'RunSetup', 'SimResult', 'simulate', 'controller_vector', 'driver_vector',
]

SIGNALS = ('motor_command_nm', 'motor_current_a', 'pressure_a_pa', 'pressure_b_pa',
           'actuator_angle_rad', 'spring_torque_nm', 'load_cell_torque_nm',
           'output_angle_rad', 'spring_deflection_rad', 'setpoint_v', 'motor_torque_nm')
"""Columns of a simulation, named as the offline runner's signals."""
(O_CMD, O_CUR, O_PA, O_PB, O_ACT, O_SPRING, O_LC, O_OUT, O_DEFL, O_SP, O_MT) = range(11)
NOUT = len(SIGNALS)


def driver_vector(driver: Mapping[str, Any], params: PlantParams) -> np.ndarray:
    """The driver's configuration vector (:mod:`sea_hw_driver.kernel`); encoder counts
    from ``params``."""
    v = params.values
    counts = {f'{name}_encoder_counts_per_rev': float(v[f'sensors.{name}_encoder_counts_per_rev'])
              for name in ('motor', 'spring', 'output')}
    return np.array(drv_k.config_vector(DRIVER_SCHEMA.resolve({**driver, **counts})))


def controller_vector(controller: Mapping[str, Any]) -> np.ndarray:
    """The controller's configuration vector (:mod:`sea_controller.kernel`)."""
    return np.array(law.config_vector(CONTROLLER_SCHEMA.resolve(dict(controller))))


@nb.njit(cache=True)
def _loop(k: np.ndarray, seed: int, period_s: float, substeps: int, drv: np.ndarray,
          ctl: np.ndarray, closed: bool, inputs: np.ndarray, delay: int, out: np.ndarray,
          raw_out: np.ndarray, truth_out: np.ndarray, work: np.ndarray,
          piv: np.ndarray, acting: np.ndarray) -> None:
    """Run ``inputs.shape[0]`` control periods; see the module docstring."""
    x = np.zeros(NX)
    u = np.zeros(NU)
    raw = np.zeros(NRAW)
    tru = np.zeros(NTRUTH)
    m = np.zeros(drv_k.NM)
    state = np.zeros(law.NS)
    mem = np.zeros(NMEM)
    initial_state(k, x)
    reset_memory(x, mem)
    truth(x, u, k, tru)
    raw_sample(x, mem, u, k, seed, 0, raw)
    fifo = np.zeros(delay + 1)
    head = 0
    answer_sp = np.zeros(inputs.shape[0])  # each sample's answer (realtime schedule)
    answer_mt = np.zeros(inputs.shape[0])
    load_cell_feedback = ctl[law.C_FB_LOAD_CELL] > 0.5
    keep_raw = raw_out.shape[0] > 0
    keep_truth = truth_out.shape[0] > 0
    for n in range(inputs.shape[0]):
        if keep_raw:
            raw_out[n, :] = raw
        if keep_truth:
            truth_out[n, :] = tru
        # ---- driver calibration of the sample at t_n
        driver_jit.calibrate(drv, raw, m)
        out[n, O_CUR] = m[drv_k.M_CURRENT_A]
        out[n, O_PA] = m[drv_k.M_PA]
        out[n, O_PB] = m[drv_k.M_PB]
        out[n, O_ACT] = m[drv_k.M_ACTUATOR]
        out[n, O_SPRING] = m[drv_k.M_SPRING_NM]
        out[n, O_LC] = m[drv_k.M_LC_NM]
        out[n, O_OUT] = m[drv_k.M_OUTPUT]
        out[n, O_DEFL] = m[drv_k.M_DEFLECTION]
        # ---- controller or the open-loop command
        if closed:
            measured = m[drv_k.M_LC_NM] if load_cell_feedback else m[drv_k.M_SPRING_NM]
            command = law_jit.update(ctl, state, inputs[n, 0], measured, period_s,
                                     m[drv_k.M_OUTPUT])
        else:
            command = inputs[n, 1]
        # ---- driver: torque -> current (clipped) -> set point
        setpoint, _, motor_torque, _ = driver_jit.actuate(drv, command)
        # ---- realtime: the answer of sample acting[n] acts now (0 V before the first)
        answer_sp[n] = setpoint
        answer_mt[n] = motor_torque
        a = acting[n]
        setpoint = answer_sp[a] if a >= 0 else 0.0
        motor_torque = answer_mt[a] if a >= 0 else 0.0
        out[n, O_CMD] = command
        out[n, O_MT] = motor_torque
        # ---- transport delay on the set point (FIFO of delay + 1 entries)
        fifo[head] = setpoint
        head = (head + 1) % (delay + 1)
        applied = fifo[head]
        out[n, O_SP] = applied
        # ---- plant: one period with the inputs held
        u[U_ICMD] = amplifier_command(applied, 1.0, k)
        u[U_EN] = 1.0
        u[U_TEXT] = inputs[n, 2]
        u[U_FH] = inputs[n, 3]
        u[U_FV] = inputs[n, 4]
        advance_period(x, u, k, period_s, substeps, work, piv)
        raw_sample(x, mem, u, k, seed, n + 1, raw)
        if keep_truth:
            truth(x, u, k, tru)


# _loop compiles the plant kernels, the law and the calibration into its own machine code.
refresh_stale_cache(_loop, (__file__, *KERNEL_SOURCES, *law_jit.SOURCES, *driver_jit.SOURCES),
                    'sea_diagnosis_runner')


# --------------------------------------------------------------------------
# Python API
# --------------------------------------------------------------------------
def _column(name: str, values: Any, n: int) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,):
        raise DiagnosisError(f'{name}: expected shape ({n},), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise DiagnosisError(f'{name}: contains NaN or inf')
    return arr


@dataclass(frozen=True, eq=False)
class RunSetup:
    """Everything the re-simulation of one run needs, as recorded.

    Attributes
    ----------
    t_s : (n,) sample times from the run start, s (uniform, ``control_period_s`` apart)
    reference_nm : (n,) torque reference (closed loop), N·m
    motor_open_nm : (n,) motor-shaft command (open loop), N·m
    external_torque_nm, grf_horizontal_n, grf_vertical_n : (n,) plant inputs
    closed_loop : bool
    controller, driver : dict
        Controller and driver configurations (``CONTROLLER_SCHEMA`` /
        ``DRIVER_SCHEMA`` names), as recorded (other keys are ignored, old names
        renamed).
    plant_overrides : dict
        Plant parameters the experiment implies (output mode, pendulum body).
    label : str
        Name for messages (bag name or experiment).
    answer_delay_periods : (n,) int array or None
        A realtime run's recorded answer delays (see :func:`simulate`); None: lockstep.
    """

    t_s: np.ndarray
    reference_nm: np.ndarray
    motor_open_nm: np.ndarray
    external_torque_nm: np.ndarray
    grf_horizontal_n: np.ndarray
    grf_vertical_n: np.ndarray
    closed_loop: bool
    controller: dict
    driver: dict
    plant_overrides: dict = field(default_factory=dict)
    label: str = 'run'
    answer_delay_periods: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise DiagnosisError(f'{self.label}: t_s needs at least 2 samples')
        dt = np.diff(t)
        if np.any(dt <= 0) or np.ptp(dt) > 1e-6 * np.median(dt) + 1e-9:
            raise DiagnosisError(f'{self.label}: t_s must be uniform and increasing')
        object.__setattr__(self, 't_s', t)
        n = t.size
        for name in ('reference_nm', 'motor_open_nm', 'external_torque_nm', 'grf_horizontal_n',
                     'grf_vertical_n'):
            object.__setattr__(self, name, _column(f'{self.label}: {name}', getattr(self, name),
                                                   n))
        # as recorded: a node's description also holds the node's own parameters
        # (enabled, timeouts), and bags of earlier releases say rate_hz
        object.__setattr__(self, 'controller', CONTROLLER_SCHEMA.resolve(
            CONTROLLER_SCHEMA.upgrade(self.controller)))
        object.__setattr__(self, 'driver', DRIVER_SCHEMA.resolve(
            DRIVER_SCHEMA.upgrade(self.driver)))
        inputs = np.stack((self.reference_nm, self.motor_open_nm, self.external_torque_nm,
                           self.grf_horizontal_n, self.grf_vertical_n), axis=1)
        object.__setattr__(self, '_inputs', np.ascontiguousarray(inputs))
        object.__setattr__(self, '_ctl', controller_vector(self.controller))
        digest = hashlib.sha256(inputs.tobytes())
        digest.update(self._ctl.tobytes())
        digest.update(b'closed' if self.closed_loop else b'open')
        digest.update(repr(sorted(self.driver.items())).encode())
        digest.update(repr(sorted(self.plant_overrides.items())).encode())
        digest.update(np.float64(self.control_period_s).tobytes())
        if self.answer_delay_periods is not None:
            given = np.asarray(self.answer_delay_periods, dtype=float)[:n]
            delays = np.zeros(n, dtype=np.int64)
            delays[:given.size] = np.where(np.isfinite(given), given, -1)
            object.__setattr__(self, 'answer_delay_periods', delays if delays.any() else None)
            if delays.any():
                digest.update(delays.tobytes())
        object.__setattr__(self, 'key', digest.hexdigest()[:20])

    @property
    def n(self) -> int:
        """Number of control periods."""
        return int(self.t_s.size)

    @property
    def control_period_s(self) -> float:
        """Control period, s."""
        return float(self.t_s[1] - self.t_s[0])

    def truncated(self, n: int) -> RunSetup:
        """The first ``n`` periods only."""
        n = int(min(max(n, 2), self.n))
        return RunSetup(self.t_s[:n], self.reference_nm[:n], self.motor_open_nm[:n],
                        self.external_torque_nm[:n], self.grf_horizontal_n[:n],
                        self.grf_vertical_n[:n], self.closed_loop, self.controller,
                        self.driver, self.plant_overrides, self.label,
                        None if self.answer_delay_periods is None
                        else self.answer_delay_periods[:n])


@dataclass(frozen=True, eq=False)
class SimResult:
    """Signals of one simulation (``SIGNALS`` names), optionally raw samples and truth."""

    t_s: np.ndarray
    signals: dict[str, np.ndarray]
    raw: np.ndarray | None = None
    truth: np.ndarray | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]


def simulate(setup: RunSetup, params: PlantParams, *, delay_periods: int = 0,
             noise: bool = False, keep_raw: bool = False,
             answer_delay_periods: np.ndarray | None = None) -> SimResult:
    """Re-simulate ``setup`` on the plant ``params`` (see the module docstring).

    Parameters
    ----------
    setup
        The recorded inputs and configurations.
    params
        Plant parameters; ``setup.plant_overrides`` must already be applied (see
        :func:`sea_diagnosis.data.model_for`).
    delay_periods
        Transport delay of the amplifier set point, control periods (>= 0), added to the
        plant's ``amplifier.transport_delay_s``.
    noise
        Keep the plant's sensor noise (default off: the model's expected signals).
    keep_raw
        Also return the raw samples and the true state (``RunRecord`` layout).
    answer_delay_periods
        A realtime run's recorded answer delays, one per sample (the record's
        ``answer_delay_periods``): the answer computed from sample ``k`` acts from
        ``k + d`` on (:func:`sea_hw_driver.timing.acting_answers`); default the
        setup's (``RunSetup.answer_delay_periods``; None there: 0, lockstep).

    Returns
    -------
    SimResult
    """
    delay = int(delay_periods)
    if delay != delay_periods or delay < 0:
        raise DiagnosisError(f'delay_periods: must be a whole number >= 0, got {delay_periods!r}')
    # the plant's own set-point latency (a calibrated profile's), in whole periods
    delay += int(round(params['amplifier.transport_delay_s'] / setup.control_period_s))
    k = params.kernel
    if not noise:
        k = k.copy()
        k[K_LC_NOISE] = k[K_PR_NOISE] = k[K_CM_NOISE] = 0.0
    n = setup.n
    out = np.empty((n, NOUT))
    raw_out = np.empty((n if keep_raw else 0, NRAW))
    truth_out = np.empty((n if keep_raw else 0, NTRUTH))
    work, piv = make_workspace()
    drv = driver_vector(setup.driver, params)
    answers = np.zeros(n, dtype=np.int64)
    if answer_delay_periods is None:
        answer_delay_periods = setup.answer_delay_periods
    if answer_delay_periods is not None:
        given = np.asarray(answer_delay_periods, dtype=float)[:n]
        answers[:given.size] = np.where(np.isfinite(given), given, -1)
    _loop(k, params.seed, setup.control_period_s, int(k[K_SUBSTEPS]), drv, setup._ctl,
          setup.closed_loop, setup._inputs, delay, out, raw_out, truth_out, work, piv,
          acting_answers(answers))
    signals = {name: out[:, i] for i, name in enumerate(SIGNALS)}
    return SimResult(setup.t_s, signals, raw_out if keep_raw else None,
                     truth_out if keep_raw else None)
