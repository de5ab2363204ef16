"""The signals of a run: one table of names, topics, fields, units and meanings.

Every producer and reader of run records uses this table: the offline runner fills
its record with these names, :func:`sea_bag.record_bag.to_bag` writes them to these
topics and fields, and :func:`sea_bag.record_bag.from_bag` (the analysis' playback and
the diagnosis' reader) reads them back from there.

Two kinds of signal, by when they hold:

* **measurements** (:data:`MEASUREMENT_FIELDS`): the driver's calibrated values of the
  sample taken at ``t_k``;
* **commands and inputs** (:data:`COMMAND_FIELDS`): what was applied over the period
  that starts at ``t_k``.  They are held between samples (zero-order hold).

``shift_periods``: the motor effort of ``/sea/joint_states`` at sample ``k`` is the
torque the driver applied over the period *before* that sample, so it belongs to
period ``k - 1`` (a bag therefore lacks the torque applied over a run's last period:
a reader holds the one before).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from sea_msgs_py import contract

from .errors import BagError

MEASUREMENT = 'measurement'
COMMAND = 'command'

CLOSED_LOOP = 'closed_loop'
PENDULUM = 'pendulum'


@dataclass(frozen=True)
class Signal:
    """One signal of a run record.

    Attributes
    ----------
    name : str
        Record name, unit in the name.
    topic, field : str
        Where a bag holds it (``field`` as :class:`sea_bag.reader.Series` names it);
        empty for a derived signal.
    unit : str
    meaning : str
    kind : str
        :data:`MEASUREMENT` (sampled, interpolated between samples) or
        :data:`COMMAND` (held over its period).
    shift_periods : int
        The value stamped at sample ``k`` belongs to period ``k - shift_periods``.
    only_when : str or None
        The topic exists only in :data:`CLOSED_LOOP` runs or on a :data:`PENDULUM`.
    also : tuple of (topic, field)
        Other places the same value is published (written, never read).
    """

    name: str
    topic: str
    field: str
    unit: str
    meaning: str
    kind: str = MEASUREMENT
    shift_periods: int = 0
    only_when: str | None = None
    also: tuple[tuple[str, str], ...] = ()

    @property
    def held(self) -> bool:
        """Held over its period (a command) rather than sampled (a measurement)."""
        return self.kind == COMMAND

    @property
    def derived(self) -> bool:
        return not self.topic


def _joint(kind: str, joint: str) -> str:
    return f'{kind}.{joint}'


_J = contract.TOPIC_JOINT_STATES
_M, _A, _O = contract.JOINT_MOTOR, contract.JOINT_ACTUATOR, contract.JOINT_OUTPUT

SIGNALS: tuple[Signal, ...] = (
    # the driver's measurements of the sample at t_k
    Signal('motor_angle_rad', _J, _joint('position', _M), 'rad', 'motor angle'),
    Signal('motor_velocity_rad_s', _J, _joint('velocity', _M), 'rad/s', 'motor velocity'),
    Signal('actuator_angle_rad', _J, _joint('position', _A), 'rad', 'actuator angle'),
    Signal('actuator_velocity_rad_s', _J, _joint('velocity', _A), 'rad/s',
           'actuator velocity'),
    Signal('output_angle_rad', _J, _joint('position', _O), 'rad', 'output angle'),
    Signal('output_velocity_rad_s', _J, _joint('velocity', _O), 'rad/s', 'output velocity'),
    Signal('spring_deflection_rad', '', '', 'rad',
           'spring deflection (actuator angle - output angle)'),
    Signal('spring_torque_nm', contract.TOPIC_SPRING_WRENCH, 'torque_z', 'N·m',
           'spring torque (deflection x stiffness)', also=((_J, _joint('effort', _A)),)),
    Signal('load_cell_force_n', contract.TOPIC_LOAD_CELL_WRENCH, 'force_y', 'N',
           'load-cell force'),
    Signal('load_cell_torque_nm', contract.TOPIC_LOAD_CELL_WRENCH, 'torque_z', 'N·m',
           'load-cell torque', also=((_J, _joint('effort', _O)),)),
    Signal('pressure_a_pa', contract.TOPIC_PRESSURE_A, 'pressure_pa', 'Pa',
           'pressure of line A'),
    Signal('pressure_b_pa', contract.TOPIC_PRESSURE_B, 'pressure_pa', 'Pa',
           'pressure of line B'),
    Signal('motor_current_a', contract.TOPIC_MOTOR_CURRENT, _joint('effort', _M), 'A',
           'motor current'),
    # what was applied over the period starting at t_k
    Signal('reference_nm', contract.TOPIC_TORQUE_REFERENCE, 'torque_z', 'N·m',
           'torque reference', COMMAND, only_when=CLOSED_LOOP),
    Signal('motor_command_nm', contract.TOPIC_MOTOR_COMMAND, _joint('effort', _M), 'N·m',
           'motor torque command', COMMAND),
    Signal('motor_torque_nm', _J, _joint('effort', _M), 'N·m',
           'motor torque applied by the driver (after its limits)', COMMAND,
           shift_periods=1),
    Signal('setpoint_v', contract.TOPIC_RAW_COMMAND,
           _joint('position', contract.RAW_SETPOINT), 'V', 'amplifier current set point',
           COMMAND),
    Signal('enable', contract.TOPIC_RAW_COMMAND, _joint('position', contract.RAW_ENABLE),
           '0/1', 'amplifier enable', COMMAND),
    Signal('external_torque_nm', contract.TOPIC_EXTERNAL_TORQUE, 'torque_z', 'N·m',
           'external torque on the pendulum', COMMAND, only_when=PENDULUM),
    Signal('grf_horizontal_n', contract.TOPIC_GROUND_REACTION, 'force_x', 'N',
           'horizontal ground reaction at the pendulum tip', COMMAND, only_when=PENDULUM),
    Signal('grf_vertical_n', contract.TOPIC_GROUND_REACTION, 'force_y', 'N',
           'vertical ground reaction at the pendulum tip', COMMAND, only_when=PENDULUM),
)
"""Every signal of a run record, in record order."""

BY_NAME: dict[str, Signal] = {s.name: s for s in SIGNALS}

MEASUREMENT_FIELDS = tuple(s.name for s in SIGNALS if s.kind == MEASUREMENT)
"""Names of the driver's measurements (``DriverCore.process_sample`` attributes)."""
COMMAND_FIELDS = tuple(s.name for s in SIGNALS if s.kind == COMMAND)
"""Names of the commands and plan inputs applied over each period."""
NAMES = MEASUREMENT_FIELDS + COMMAND_FIELDS

DERIVED = {'spring_deflection_rad': ('actuator_angle_rad', 'output_angle_rad')}
"""Derived signal -> (a, b): the signal is ``a - b`` (both recorded)."""

CLOCK_SIGNAL = 'spring_torque_nm'
"""The signal whose samples say which control periods a bag covers (the driver
publishes it every period, and the controller feeds back on it)."""


def signal(name: str) -> Signal:
    """The :class:`Signal` of ``name``; :class:`BagError` if unknown."""
    found = BY_NAME.get(name)
    if found is None:
        raise BagError(f'unknown signal {name!r} (signals: {", ".join(NAMES)})')
    return found


def canonical(names: Iterable[str]) -> list[str]:
    """Record names of ``names`` (checked, order kept, duplicates dropped)."""
    out: list[str] = []
    for name in names:
        record_name = signal(name).name
        if record_name not in out:
            out.append(record_name)
    return out


def present_in(sig: Signal, control: str | None, output_mode: str | None) -> bool:
    """Whether a run of this control and output mode publishes ``sig``'s topic."""
    if sig.only_when == CLOSED_LOOP:
        return control == CLOSED_LOOP
    if sig.only_when == PENDULUM:
        return output_mode == PENDULUM
    return True
