"""The simulated bench as a Python object: step, sample, truth, batch run.

:class:`Plant` wraps the numba kernels of :mod:`sea_plant_sim.dynamics` and
:mod:`sea_plant_sim.sensors`.  Every path (``step``, ``run``) goes through the same
compiled :func:`run_kernel`, so a batch run is bit-identical to the same inputs fed
one period at a time.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from sea_msgs_py import contract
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
from sea_plant_sim.params import K_SUBSTEPS, PlantParams
from sea_plant_sim.sensors import NMEM, NRAW, raw_sample, reset_memory

__all__ = ['Plant', 'RawSample', 'period_kernel', 'run_kernel']

N_INPUTS = 5
"""Columns of the input table of :func:`run_kernel`: set point V, enable, external
torque N m, horizontal and vertical ground reaction force N."""


class RawSample(NamedTuple):
    """One raw sample, in the order of ``contract.RAW_SENSOR_CHANNELS``."""

    motor_encoder_counts: float
    spring_encoder_counts: float
    output_encoder_counts: float
    load_cell_v: float
    pressure_a_v: float
    pressure_b_v: float
    motor_current_monitor_v: float


assert RawSample._fields == contract.RAW_SENSOR_CHANNELS
assert NTRUTH == len(contract.PLANT_TRUTH_NAMES)


@nb.njit(cache=True, error_model='numpy')
def period_kernel(x: np.ndarray, mem: np.ndarray, u: np.ndarray, k: np.ndarray, seed: int,
                  index: int, period_s: float, substeps: int, setpoint_v: float, enable: float,
                  external_torque_nm: float, grf_horizontal_n: float, grf_vertical_n: float,
                  raw_out: np.ndarray, truth_out: np.ndarray, work: np.ndarray,
                  piv: np.ndarray) -> None:
    """One control period: amplifier command, ``substeps`` ROS2 steps with the inputs
    held, then the raw sample (noise keyed by ``index``) and the truth at the new time.

    The building block of :func:`run_kernel` and of a compiled closed loop; ``mem`` is the
    sensor memory (:func:`sea_plant_sim.sensors.reset_memory`).
    """
    u[U_ICMD] = amplifier_command(setpoint_v, enable, k)
    u[U_EN] = 1.0 if enable > 0.5 else 0.0
    u[U_TEXT] = external_torque_nm
    u[U_FH] = grf_horizontal_n
    u[U_FV] = grf_vertical_n
    advance_period(x, u, k, period_s, substeps, work, piv)
    raw_sample(x, mem, u, k, seed, index, raw_out)
    truth(x, u, k, truth_out)


@nb.njit(cache=True, error_model='numpy')
def run_kernel(x: np.ndarray, mem: np.ndarray, u: np.ndarray, k: np.ndarray, seed: int,
               index0: int, period_s: float, substeps: int, inputs: np.ndarray,
               raw_out: np.ndarray, truth_out: np.ndarray, work: np.ndarray,
               piv: np.ndarray) -> None:
    """Advance ``len(inputs)`` control periods; write raw samples and truth per period.

    Parameters
    ----------
    x : (NX,) state, advanced in place.
    mem : (NMEM,) sensor memory, updated in place.
    u : (NU,) input vector, left holding the last period's inputs.
    k : kernel parameter vector (``PlantParams.kernel``).
    seed, index0 : noise seed and the sample index before the first period.
    period_s, substeps : control period and ROS2 steps per period.
    inputs : (n, 5) set point V, enable 0/1, external torque, F_h, F_v per period.
    raw_out : (n, 7) raw samples at the end of each period.
    truth_out : (n, 13) true state at the end of each period.
    work, piv : scratch from :func:`sea_plant_sim.dynamics.make_workspace`.
    """
    for n in range(inputs.shape[0]):
        period_kernel(x, mem, u, k, seed, index0 + n + 1, period_s, substeps, inputs[n, 0],
                      inputs[n, 1], inputs[n, 2], inputs[n, 3], inputs[n, 4], raw_out[n],
                      truth_out[n], work, piv)


@nb.njit(cache=True, error_model='numpy')
def _step_kernel(buf: np.ndarray, piv: np.ndarray, k: np.ndarray, seed: int, index: int,
                 period_s: float, substeps: int, setpoint_v: float, enable: float,
                 external_torque_nm: float, grf_horizontal_n: float,
                 grf_vertical_n: float) -> None:
    """:func:`period_kernel` on the views of one buffer (few arguments: cheap dispatch)."""
    o = 0
    x = buf[o:o + NX]
    o += NX
    mem = buf[o:o + NMEM]
    o += NMEM
    u = buf[o:o + NU]
    o += NU
    raw = buf[o:o + NRAW]
    o += NRAW
    tru = buf[o:o + NTRUTH]
    o += NTRUTH
    period_kernel(x, mem, u, k, seed, index, period_s, substeps, setpoint_v, enable,
                  external_torque_nm, grf_horizontal_n, grf_vertical_n, raw, tru, buf[o:],
                  piv)


def _column(name: str, value: np.ndarray | float | None, n: int, default: float) -> np.ndarray:
    if value is None:
        return np.full(n, default)
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f'{name}: expected shape ({n},), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name}: contains NaN or inf')
    return arr


class Plant:
    """The simulated bench: motor, pump, lines, vane, spring, output, sensors.

    Parameters
    ----------
    params : PlantParams
        Validated parameters (see :func:`sea_plant_sim.params.load_profile`).
    control_period_s : float
        Control period; inputs are held over it (zero-order hold).
    """

    def __init__(self, params: PlantParams, control_period_s: float = 1e-3) -> None:
        if not (math.isfinite(control_period_s) and control_period_s > 0.0):
            raise ValueError(f'control_period_s: must be a positive number, '
                             f'got {control_period_s!r}')
        self.params = params
        self.control_period_s = float(control_period_s)
        self._k = params.kernel
        self._seed = params.seed
        self._substeps = int(self._k[K_SUBSTEPS])
        work, self._piv = make_workspace()
        # One buffer, viewed as state | sensor memory | inputs | raw sample | truth |
        # integrator scratch.
        self._buf = np.zeros(NX + NMEM + NU + NRAW + NTRUTH + work.size)
        o = 0
        self._x = self._buf[o:o + NX]
        o += NX
        self._mem = self._buf[o:o + NMEM]
        o += NMEM
        self._u = self._buf[o:o + NU]
        o += NU
        self._raw1 = self._buf[o:o + NRAW]
        o += NRAW
        self._truth1 = self._buf[o:o + NTRUTH]
        o += NTRUTH
        self._work = self._buf[o:]
        self._raw = np.zeros(NRAW)
        self._index = 0
        # set-point latency of the amplifier, whole control periods (FIFO of set points)
        self._delay = int(round(params['amplifier.transport_delay_s'] / self.control_period_s))
        self._fifo = np.zeros(self._delay)
        self.reset()

    # ------------------------------------------------------------ state
    def reset(self) -> None:
        """At rest: zero speeds and current, both lines at the accumulator charge pressure,
        spring unloaded, sensors settled on the unloaded spring, time 0, sample index 0."""
        initial_state(self._k, self._x)
        reset_memory(self._x, self._mem)
        self._u[:] = 0.0
        self._index = 0
        self._fifo[:] = 0.0
        truth(self._x, self._u, self._k, self._truth1)

    @property
    def time_s(self) -> float:
        """Simulated time, s (sample index x control period)."""
        return self._index * self.control_period_s

    @property
    def sample_index(self) -> int:
        """Number of control periods since reset."""
        return self._index

    @property
    def state(self) -> np.ndarray:
        """Copy of the internal state vector (see :mod:`sea_plant_sim.dynamics`)."""
        return self._x.copy()

    def set_state(self, x: np.ndarray) -> None:
        """Replace the internal state (tests, warm starts); the time is kept, the sensors
        settle on the new state (the play's reading at its deflection)."""
        arr = np.asarray(x, dtype=float)
        if arr.shape != (NX,) or not np.all(np.isfinite(arr)):
            raise ValueError(f'state: expected {NX} finite values')
        self._x[:] = arr
        reset_memory(self._x, self._mem)
        truth(self._x, self._u, self._k, self._truth1)

    # ------------------------------------------------------------ stepping
    def step(self, setpoint_v: float, enable: bool, external_torque_nm: float = 0.0,
             grf_horizontal_n: float = 0.0, grf_vertical_n: float = 0.0) -> RawSample:
        """Advance one control period with the inputs held; raw sensors at the new time."""
        sp, ext = float(setpoint_v), float(external_torque_nm)
        fh, fv = float(grf_horizontal_n), float(grf_vertical_n)
        if not (math.isfinite(sp) and math.isfinite(ext) and math.isfinite(fh)
                and math.isfinite(fv)):
            for name, val in (('setpoint_v', sp), ('external_torque_nm', ext),
                              ('grf_horizontal_n', fh), ('grf_vertical_n', fv)):
                if not math.isfinite(val):
                    raise ValueError(f'{name}: must be finite, got {val!r}')
        self._index += 1
        if self._delay:
            sp, self._fifo[:-1], self._fifo[-1] = self._fifo[0], self._fifo[1:], sp
        _step_kernel(self._buf, self._piv, self._k, self._seed, self._index,
                     self.control_period_s, self._substeps, sp, 1.0 if enable else 0.0, ext,
                     fh, fv)
        return RawSample._make(self._raw1.tolist())

    def sample(self) -> RawSample:
        """Raw sensors at the current time (no advance; same noise as ``step`` returned)."""
        raw_sample(self._x, self._mem, self._u, self._k, self._seed, self._index, self._raw)
        return RawSample(*self._raw.tolist())

    def truth_vector(self) -> np.ndarray:
        """True state in the order of ``contract.PLANT_TRUTH_NAMES`` (a copy)."""
        truth(self._x, self._u, self._k, self._truth1)
        return self._truth1.copy()

    def truth(self) -> dict[str, float]:
        """True state by ``contract.PLANT_TRUTH_NAMES``."""
        return dict(zip(contract.PLANT_TRUTH_NAMES, self.truth_vector().tolist()))

    def run(self, setpoint_v: np.ndarray, enable: np.ndarray | None = None,
            external_torque_nm: np.ndarray | None = None,
            grf_horizontal_n: np.ndarray | None = None,
            grf_vertical_n: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Open-loop batch run, one row per control period, in one compiled call.

        Missing inputs default to: enabled, no external torque, no ground reaction.
        Scalars are broadcast.  Bit-identical to calling :meth:`step` once per row.

        Returns
        -------
        (raw, truth) : ((n, 7), (n, 13)) arrays
        """
        sp = np.asarray(setpoint_v, dtype=float)
        if sp.ndim != 1:
            raise ValueError(f'setpoint_v: expected a 1-D array, got shape {sp.shape}')
        n = sp.shape[0]
        inputs = np.empty((n, N_INPUTS))
        inputs[:, 0] = _column('setpoint_v', sp, n, 0.0)
        if self._delay:
            held = np.concatenate((self._fifo, inputs[:, 0]))
            inputs[:, 0] = held[:n]
            self._fifo[:] = held[n:]
        inputs[:, 1] = (_column('enable', enable, n, 1.0) > 0.5).astype(float)
        inputs[:, 2] = _column('external_torque_nm', external_torque_nm, n, 0.0)
        inputs[:, 3] = _column('grf_horizontal_n', grf_horizontal_n, n, 0.0)
        inputs[:, 4] = _column('grf_vertical_n', grf_vertical_n, n, 0.0)
        raw = np.empty((n, NRAW))
        tru = np.empty((n, NTRUTH))
        run_kernel(self._x, self._mem, self._u, self._k, self._seed, self._index,
                   self.control_period_s, self._substeps, inputs, raw, tru, self._work,
                   self._piv)
        self._index += n
        return raw, tru
