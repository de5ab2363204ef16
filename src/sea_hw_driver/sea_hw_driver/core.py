"""Hardware driver core of the SEA bench (pure Python, no ROS).

The driver sits between the controller (contract topics, SI units) and the
hardware (raw channels: counts and volts).  It owns

* every calibration (its arithmetic: :mod:`sea_hw_driver.kernel`, which the
  diagnosis's compiled re-simulation runs too): encoder counts -> rad, spring deflection -> torque
  through the stiffness, load-cell volts -> N -> N·m through the lever arm,
  pressure-transducer volts -> Pa, current-monitor volts -> A, and
  motor torque -> current (torque constant) -> amplifier set-point volts
  (amplifier gain);
* every limit: current and set-point saturation, a spring-torque limit (the
  thesis cracked printed springs with overshoot), a line-pressure limit
  (40 bar), a command watchdog, sensor sanity checks.

The driver is a lifecycle (:class:`DriverState`, in the spirit of a ros2_control
hardware component; ``docs/driver.md`` draws it):

``UNCONFIGURED`` -> ``INACTIVE``
    configure: the parameters validate (the :class:`DriverCore` constructor; an
    invalid configuration raises and the node exits).  Output cut.
``INACTIVE`` -> ``ACTIVE``
    activate: the first finite motor command.  The output follows the commands
    through the limits.
``INACTIVE``/``ACTIVE`` -> ``FAULTED``
    any violated limit latches a fault (logged once): the output is cut (set point
    0 V, amplifier disabled) and stays cut, whatever the commands say.
``FAULTED`` -> ``ACTIVE``
    :meth:`DriverCore.reset`, which succeeds only once every fault condition has
    cleared *and* the controller is sending (valid commands keep arriving while
    FAULTED: they are observed, never applied).  The output then resumes from 0: the
    held output is the cut one, and the current limit ramps up from 0 A over
    ``restart_ramp_s``, so a wound-up controller cannot jerk the knee.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from operator import itemgetter
from typing import Any

from sea_hw_driver import kernel
from sea_msgs_py import contract, datasheet
from sea_msgs_py.params import ParamSchema, ParamSpec

ATMOSPHERE_PA = 101_325.0

# The calibration and the limits are fixed once the driver runs (read-only parameters):
# a bench is re-calibrated by restarting its driver with the new sheet.
DRIVER_SCHEMA = ParamSchema([
    # actuation chain
    ParamSpec('torque_constant_nm_per_a', datasheet.MOTOR_TORQUE_CONSTANT_NM_PER_A,
              'motor torque constant', unit='N·m/A', lower=0.0, exclusive_lower=True),
    ParamSpec('amplifier_gain_a_per_v', datasheet.AMPLIFIER_GAIN_A_PER_V,
              'amplifier current per set-point volt', unit='A/V', lower=0.0,
              exclusive_lower=True),
    ParamSpec('setpoint_limit_v', datasheet.AMPLIFIER_SETPOINT_RANGE_V,
              'analog set-point range, +/-', unit='V', lower=0.0, exclusive_lower=True),
    ParamSpec('current_limit_a', datasheet.MOTOR_CURRENT_LIMIT_A, 'motor current limit, +/-',
              unit='A', lower=0.0, exclusive_lower=True),
    # calibrations
    ParamSpec('motor_encoder_counts_per_rev', float(datasheet.MOTOR_ENCODER_COUNTS_PER_REV),
              'motor encoder resolution', unit='counts/rev', lower=0.0, exclusive_lower=True),
    ParamSpec('spring_encoder_counts_per_rev', float(datasheet.SPRING_ENCODER_COUNTS_PER_REV),
              'spring rotation sensor resolution (deflection)', unit='counts/rev', lower=0.0,
              exclusive_lower=True),
    ParamSpec('output_encoder_counts_per_rev', float(datasheet.OUTPUT_ENCODER_COUNTS_PER_REV),
              'output encoder resolution', unit='counts/rev', lower=0.0, exclusive_lower=True),
    ParamSpec('spring_stiffness_nm_per_rad', datasheet.SPRING_STIFFNESS_NM_PER_RAD,
              'calibrated spring stiffness', unit='N·m/rad', lower=0.0, exclusive_lower=True),
    ParamSpec('load_cell_sensitivity_v_per_n', datasheet.LOAD_CELL_SENSITIVITY_V_PER_N,
              'load-cell amplifier gain', unit='V/N', lower=0.0, exclusive_lower=True),
    ParamSpec('load_cell_offset_v', 0.0, 'load-cell signal at zero force', unit='V'),
    ParamSpec('load_cell_lever_m', datasheet.LOAD_CELL_LEVER_M,
              'lever arm of the load cell', unit='m', lower=0.0, exclusive_lower=True),
    ParamSpec('pressure_sensitivity_v_per_pa', datasheet.PRESSURE_SENSITIVITY_V_PER_PA,
              'pressure transducers (absolute)', unit='V/Pa', lower=0.0, exclusive_lower=True),
    ParamSpec('pressure_offset_v', 0.0, 'pressure-transducer signal at 0 Pa absolute',
              unit='V'),
    ParamSpec('current_monitor_v_per_a', datasheet.CURRENT_MONITOR_V_PER_A,
              'amplifier current monitor', unit='V/A', lower=0.0, exclusive_lower=True),
    # limits
    ParamSpec('spring_torque_limit_nm', 85.0,
              'measured spring torque beyond which the output is cut (the thesis cracked '
              'printed springs with overshoot)', unit='N·m', lower=0.0, exclusive_lower=True),
    ParamSpec('pressure_limit_pa', 40e5 + ATMOSPHERE_PA,
              'absolute line pressure beyond which the output is cut (40 bar gauge)',
              unit='Pa', lower=0.0, exclusive_lower=True),
    ParamSpec('watchdog_periods', 20, 'consecutive raw samples without a valid motor '
              'command before the output is cut', unit='-', lower=1),
    ParamSpec('watchdog_timeout_s', 0.02, 'realtime: wall-time age of the last valid motor '
              'command beyond which the output is cut', unit='s', lower=0.0,
              exclusive_lower=True),
    ParamSpec('restart_ramp_s', 0.2, 'after a reset the current limit ramps from 0 A to '
              'its full value over this time (the output resumes from 0)', unit='s',
              lower=0.0),
    ParamSpec('signal_limit_v', 10.5, 'an analog input beyond +/- this is out of range '
              '(broken wire, saturated amplifier)', unit='V', lower=0.0, exclusive_lower=True),
    ParamSpec('max_encoder_step_rad', 0.5, 'largest plausible change of an encoder angle '
              'in one period (larger = glitch)', unit='rad', lower=0.0, exclusive_lower=True),
    ParamSpec('max_motor_encoder_step_rad', 3.0, 'largest plausible change of the motor '
              'angle in one period (3 rad/ms = 28 000 rpm)', unit='rad', lower=0.0,
              exclusive_lower=True),
    ParamSpec('velocity_filter_hz', 150.0, 'low-pass on encoder velocities', unit='Hz',
              lower=0.0, exclusive_lower=True),
], read_only=True)


@dataclass
class Measurement:
    """One calibrated sample (SI units)."""

    stamp_s: float
    motor_angle_rad: float
    motor_velocity_rad_s: float
    actuator_angle_rad: float
    actuator_velocity_rad_s: float
    output_angle_rad: float
    output_velocity_rad_s: float
    spring_deflection_rad: float
    spring_torque_nm: float
    load_cell_force_n: float
    load_cell_torque_nm: float
    pressure_a_pa: float
    pressure_b_pa: float
    motor_current_a: float


@dataclass
class Actuation:
    """What goes out to the amplifier, and what the motor is asked for."""

    setpoint_v: float
    enable: bool
    motor_torque_nm: float
    """Motor-shaft torque actually commanded after all limits, N·m."""
    current_a: float
    saturated: bool


# Measurement fields after the stamp, from the kernel's measurement vector.
_MEASUREMENT_FIELDS = itemgetter(kernel.M_MOTOR, kernel.M_MOTOR_VEL, kernel.M_ACTUATOR,
                                 kernel.M_ACTUATOR_VEL, kernel.M_OUTPUT, kernel.M_OUTPUT_VEL,
                                 kernel.M_DEFLECTION, kernel.M_SPRING_NM, kernel.M_LC_FORCE_N,
                                 kernel.M_LC_NM, kernel.M_PA, kernel.M_PB, kernel.M_CURRENT_A)

CUT = Actuation(setpoint_v=0.0, enable=False, motor_torque_nm=0.0, current_a=0.0,
                saturated=False)


def read_raw_sample(names: Sequence[str], values: Sequence[float]
                    ) -> tuple[list[float], str | None, tuple[str, ...]]:
    """A raw sample by channel name: (values in ``RAW_SENSOR_CHANNELS`` order, problem, unknown).

    Parameters
    ----------
    names, values
        The message's channel names and values (``JointState.name``, ``.position``).

    Returns
    -------
    raw
        One value per ``contract.RAW_SENSOR_CHANNELS``; NaN for a missing channel.
    problem
        None, or what is wrong, naming the channels: missing, without a value, or
        given twice.
    unknown
        Names that are not sensor channels (ignored).
    """
    channels = contract.RAW_SENSOR_CHANNELS
    index: dict[str, int] = {}
    twice: list[str] = []
    for i, name in enumerate(names):
        if name in index:
            twice.append(name)
        index.setdefault(name, i)
    raw, missing, no_value = [], [], []
    for channel in channels:
        i = index.get(channel)
        if i is None:
            missing.append(channel)
        elif i >= len(values):
            no_value.append(channel)
        else:
            raw.append(float(values[i]))
            continue
        raw.append(math.nan)
    parts = []
    if missing:
        parts.append('lacks channel ' + ', '.join(f"'{c}'" for c in missing))
    if no_value:
        parts.append(f'has {len(names)} names but {len(values)} values: no value for '
                     + ', '.join(f"'{c}'" for c in no_value))
    if twice:
        parts.append('names ' + ', '.join(f"'{c}'" for c in twice) + ' twice')
    unknown = tuple(n for n in dict.fromkeys(names) if n not in channels)
    problem = ('malformed raw sample: ' + '; '.join(parts)) if parts else None
    return raw, problem, unknown


class DriverState(str, Enum):
    """Lifecycle states of the driver (see the module docstring for the transitions)."""

    UNCONFIGURED = 'UNCONFIGURED'
    """Parameters not (yet) validated; the node only, output cut."""
    INACTIVE = 'INACTIVE'
    """Configured, no motor command applied yet; output cut."""
    ACTIVE = 'ACTIVE'
    """Commands go to the amplifier through every limit."""
    FAULTED = 'FAULTED'
    """A limit latched; output cut until a successful :meth:`DriverCore.reset`."""


class DriverCore:
    """Calibration, limits, watchdog and the fault lifecycle of the bench driver.

    Parameters
    ----------
    config
        Values for :data:`DRIVER_SCHEMA` (missing keys take defaults).  Building the
        core is the *configure* transition: it starts ``INACTIVE``.

    Attributes
    ----------
    state : DriverState
    fault : str or None
        Reason of the latched fault (the first one), None unless ``FAULTED``.
    periods_without_command : int
        Raw samples since the last valid motor command (the watchdog's count).
    """

    def __init__(self, config: Mapping[str, Any] | None = None) -> None:
        self.config = DRIVER_SCHEMA.resolve(config)
        self._d = kernel.config_vector(self.config)
        self._last_vector: list[float] | None = None
        self.state = DriverState.INACTIVE
        self.fault: str | None = None
        self.fault_stamp_s: float | None = None
        self.periods_without_command = 0
        self.last: Measurement | None = None
        self.last_actuation = CUT
        self._sensor_condition: str | None = None
        self._command_condition: str | None = None
        self._owner_condition: str | None = None
        self._commands_since_fault = 0
        self._last_command_wall_s: float | None = None
        self.command_age_s = 0.0
        """Wall-time age of the last valid command at the last :meth:`check_command_age`."""
        self._ramp_from_s: float | None = None
        self._new_faults: list[str] = []
        self.samples = 0
        self.faults_total = 0
        self.commands_observed_faulted = 0
        """Valid commands that arrived while FAULTED (observed, not applied)."""
        self.saturated_total = 0
        """Commands clipped by the current limit (or the restart ramp)."""

    # -------------------------------------------------------------- sensors
    def process_sample(self, raw: Sequence[float], stamp_s: float,
                       problem: str | None = None) -> Measurement:
        """Convert one raw sample (order of ``contract.RAW_SENSOR_CHANNELS``).

        Sanity and limit checks run on every sample; a violation latches a
        fault (see :attr:`fault`) but the measurement is still returned so it
        can be published and recorded.  ``problem``: what was wrong with the
        message itself (:func:`read_raw_sample`), the fault's reason if given.
        Every sample also advances the command
        watchdog: after ``watchdog_periods`` samples without a valid command an
        ``ACTIVE`` driver latches.
        """
        n_channels = len(contract.RAW_SENSOR_CHANNELS)
        values = [float(v) for v in raw]
        shape_problem = None
        if len(values) != n_channels:
            shape_problem = (f'raw sample has {len(values)} channels, expected '
                             f'{n_channels}')
            values = (values + [math.nan] * n_channels)[:n_channels]
        vector = [0.0] * kernel.NM
        kernel.calibrate(self._d, values, vector)
        prev = self.last
        if prev is not None:
            kernel.filter_velocities(self._d, self._last_vector, vector, stamp_s - prev.stamp_s)
        m = Measurement(stamp_s, *_MEASUREMENT_FIELDS(vector))
        self._sensor_condition = problem or shape_problem or self._check(values, m, prev)
        if self._sensor_condition is not None:
            self.latch(self._sensor_condition, stamp_s)
        self.last = m
        self._last_vector = vector
        self.samples += 1
        self.periods_without_command += 1
        if (self.state is DriverState.ACTIVE
                and self.periods_without_command > self.config['watchdog_periods']):
            self.latch(f'command watchdog: no valid motor command for '
                       f'{self.periods_without_command - 1} periods', stamp_s)
        return m

    def _check(self, values: list[float], m: Measurement, prev: Measurement | None
               ) -> str | None:
        """The first violated sensor condition of a sample, or None."""
        c = self.config
        for name, value in zip(contract.RAW_SENSOR_CHANNELS, values):
            if not math.isfinite(value):
                return f'sensor {name} reads {value}'
        if prev is not None and m.stamp_s <= prev.stamp_s:
            return (f'stale sensor sample: stamp {m.stamp_s:.6f} s does not '
                    f'advance past {prev.stamp_s:.6f} s')
        for name, value in zip(contract.RAW_SENSOR_CHANNELS[3:], values[3:]):
            if abs(value) > c['signal_limit_v']:
                return f'sensor {name} out of range: {value:.3f} V'
        if prev is not None:
            for label, step, limit in (
                    ('motor encoder', m.motor_angle_rad - prev.motor_angle_rad,
                     c['max_motor_encoder_step_rad']),
                    ('spring sensor', m.spring_deflection_rad - prev.spring_deflection_rad,
                     c['max_encoder_step_rad']),
                    ('output encoder', m.output_angle_rad - prev.output_angle_rad,
                     c['max_encoder_step_rad'])):
                if abs(step) > limit:
                    return f'{label} jumped {step:.3f} rad in one period (glitch)'
        if abs(m.spring_torque_nm) > c['spring_torque_limit_nm']:
            return (f'spring torque {m.spring_torque_nm:.1f} N·m beyond the '
                    f'{c["spring_torque_limit_nm"]:.1f} N·m limit')
        p_max = max(m.pressure_a_pa, m.pressure_b_pa)
        if p_max > c['pressure_limit_pa']:
            return (f'line pressure {p_max / 1e5:.1f} bar beyond the '
                    f'{c["pressure_limit_pa"] / 1e5:.1f} bar limit')
        return None

    def sensors_stale(self, age_s: float) -> None:
        """No raw sample for ``age_s`` of wall time: latch (cleared by the next good sample)."""
        self._sensor_condition = f'stale sensors: no raw sample for {age_s:.2f} s'
        self.latch(self._sensor_condition, self.last.stamp_s if self.last else 0.0)

    def owner_condition(self, reason: str | None) -> None:
        """A command-claim violation (a second writer, :mod:`sea_hw_driver.owner`).

        A reason latches a fault and blocks a reset until it is withdrawn (None).
        """
        self._owner_condition = reason
        if reason is not None:
            self.latch(reason, self.last.stamp_s if self.last else 0.0)

    def latch(self, reason: str, stamp_s: float) -> bool:
        """Latch a fault (the first reason is kept until a successful reset).

        Returns whether this call latched it (False: already ``FAULTED``).
        """
        if self.state is DriverState.FAULTED:
            return False
        self.state = DriverState.FAULTED
        self.fault = reason
        self.fault_stamp_s = stamp_s
        self.faults_total += 1
        self._commands_since_fault = 0
        self.last_actuation = CUT
        self._new_faults.append(reason)
        return True

    def take_new_faults(self) -> list[str]:
        """Reasons of the faults latched since the last call (each reported once)."""
        out, self._new_faults = self._new_faults, []
        return out

    # -------------------------------------------------------------- command
    def command(self, motor_torque_nm: float, wall_s: float | None = None) -> Actuation:
        """Turn a motor-shaft torque command (N·m) into the amplifier output.

        ``wall_s``: arrival time on a monotonic wall clock, s (realtime mode, for
        :meth:`check_command_age`).  A finite command is the controller's sign of
        life: it resets the watchdog in every state.  ``INACTIVE`` -> ``ACTIVE`` on
        the first one.  While ``FAULTED`` the command is observed, never applied: the
        output stays cut.  A non-finite command latches a fault; the condition clears
        with the next finite one.
        """
        stamp = self.last.stamp_s if self.last else 0.0
        if not math.isfinite(motor_torque_nm):
            self._command_condition = f'motor command is {motor_torque_nm}'
            self.latch(self._command_condition, stamp)
            return CUT
        self._command_condition = None
        self.periods_without_command = 0
        if wall_s is not None:
            self._last_command_wall_s = wall_s
            self.command_age_s = 0.0
        if self.state is DriverState.FAULTED:
            self._commands_since_fault += 1
            self.commands_observed_faulted += 1
            return CUT
        self.state = DriverState.ACTIVE
        self.last_actuation = self._actuation(motor_torque_nm)
        if self.last_actuation.saturated:
            self.saturated_total += 1
        return self.last_actuation

    def _actuation(self, motor_torque_nm: float) -> Actuation:
        setpoint_v, current_a, torque_nm, saturated = kernel.actuate(self._d, motor_torque_nm)
        if self._ramp_from_s is not None:  # soft restart after a reset
            ramp_s = self.config['restart_ramp_s']
            now_s = self.last.stamp_s if self.last else self._ramp_from_s
            share = (now_s - self._ramp_from_s) / ramp_s if ramp_s > 0.0 else 1.0
            if share >= 1.0:
                self._ramp_from_s = None
            else:
                limit = max(share, 0.0) * self._d[kernel.D_CURRENT_LIMIT]
                if abs(current_a) > limit:
                    current_a = math.copysign(limit, current_a)
                    setpoint_v = current_a / self._d[kernel.D_GAIN]
                    torque_nm = current_a * self._d[kernel.D_KT]
                    saturated = True
        return Actuation(setpoint_v=setpoint_v, enable=True, motor_torque_nm=torque_nm,
                         current_a=current_a, saturated=saturated)

    def command_overdue(self, wall_s: float) -> bool:
        """Whether the last valid command is older than ``watchdog_timeout_s`` at ``wall_s``."""
        last = self._last_command_wall_s
        return last is not None and wall_s - last > self.config['watchdog_timeout_s']

    def check_command_age(self, wall_s: float) -> None:
        """Realtime watchdog: latch if the last valid command is older than ``watchdog_timeout_s``.

        Only commands given with ``wall_s`` count; lockstep runs never call this (the
        simulated bench waits for the controller).
        """
        if self._last_command_wall_s is None:
            return
        self.command_age_s = wall_s - self._last_command_wall_s
        limit_s = self.config['watchdog_timeout_s']
        if self.state is DriverState.ACTIVE and self.command_age_s > limit_s:
            stamp = self.last.stamp_s if self.last else 0.0
            self.latch(f'command watchdog: last valid motor command '
                       f'{self.command_age_s * 1e3:.1f} ms ago (limit {limit_s * 1e3:g} ms)',
                       stamp)

    def missed_period(self) -> Actuation:
        """A sample answered without a command: hold the last output (cut unless ACTIVE).

        The watchdog counts samples (:meth:`process_sample`), so holding does not.
        """
        if self.state is not DriverState.ACTIVE:
            self.last_actuation = CUT
        return self.last_actuation

    # ---------------------------------------------------------------- reset
    def conditions(self) -> list[str]:
        """Why a reset would be refused now (empty: it would succeed)."""
        out = [c for c in (self._sensor_condition, self._command_condition,
                           self._owner_condition) if c]
        if self.state is DriverState.FAULTED and self._commands_since_fault == 0:
            out.append('no valid motor command has arrived since the fault')
        elif self.periods_without_command > self.config['watchdog_periods']:
            out.append(f'no valid motor command for {self.periods_without_command} periods')
        elif self.command_age_s > self.config['watchdog_timeout_s']:
            out.append(f'no valid motor command for {self.command_age_s * 1e3:.0f} ms')
        return out

    def reset(self) -> tuple[bool, str]:
        """``FAULTED`` -> ``ACTIVE`` once every condition has cleared; (success, message).

        The output stays cut until the next command, which is applied through the
        restart ramp (from 0 A).
        """
        if self.state is not DriverState.FAULTED:
            return True, f'no fault latched (state {self.state.value})'
        present = self.conditions()
        if present:
            return False, 'fault condition still present: ' + '; '.join(present)
        old = self.fault
        self.state = DriverState.ACTIVE
        self.fault = None
        self.fault_stamp_s = None
        self.last_actuation = CUT
        self._ramp_from_s = self.last.stamp_s if self.last else 0.0
        return True, f'fault cleared ({old}); output resumes from 0'
