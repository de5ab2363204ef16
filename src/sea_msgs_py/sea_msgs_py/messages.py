"""Build and read the contract's messages.

Only standard message packages are used (geometry_msgs, sensor_msgs,
std_msgs, rosgraph_msgs, diagnostic_msgs).  This module imports the message
classes but not rclpy; stamps are plain integer nanoseconds so the helpers
work with any clock.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from sea_msgs_py import contract
from sea_msgs_py.cdr import NS_PER_S


def time_msg(stamp_ns: int) -> Time:
    """``builtin_interfaces/Time`` from integer nanoseconds."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def stamp_ns(stamp: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def seconds_to_ns(t_s: float) -> int:
    """Round a time in seconds to integer nanoseconds."""
    return int(round(t_s * NS_PER_S))


# --------------------------------------------------------------------------
# Wrenches (torques in torque.z, N·m)
# --------------------------------------------------------------------------
def make_torque(stamp: int, torque_nm: float, frame_id: str = contract.FRAME_OUTPUT,
                force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> WrenchStamped:
    """A WrenchStamped carrying ``torque_nm`` about z (and optionally a force)."""
    msg = WrenchStamped()
    msg.header.stamp = time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.wrench.torque.z = float(torque_nm)
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = (float(f) for f in force_n)
    return msg


def read_torque(msg: WrenchStamped) -> float:
    """Torque about z of a WrenchStamped, N·m."""
    return float(msg.wrench.torque.z)


# --------------------------------------------------------------------------
# Joint states
# --------------------------------------------------------------------------
def make_joint_state(stamp: int, names: Sequence[str], position: Sequence[float] = (),
                     velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> JointState:
    """A JointState with the given per-joint arrays (empty arrays allowed)."""
    msg = JointState()
    msg.header.stamp = time_msg(stamp)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def make_motor_command(stamp: int, motor_torque_nm: float) -> JointState:
    """The controller's command: joint ``motor``, effort = torque at the motor shaft, N·m."""
    return make_joint_state(stamp, [contract.JOINT_MOTOR], effort=[motor_torque_nm])


def read_motor_command(msg: JointState) -> float:
    """Motor-shaft torque command of a ``/sea/motor/command`` message, N·m.

    Raises
    ------
    ValueError
        If the message has no ``motor`` joint with an effort.
    """
    try:
        index = list(msg.name).index(contract.JOINT_MOTOR)
        return float(msg.effort[index])
    except (ValueError, IndexError):
        raise ValueError("motor command has no 'motor' joint with an effort") from None


def joint_values(msg: JointState, field: str) -> dict[str, float]:
    """Map joint name -> value of ``field`` ('position', 'velocity' or 'effort')."""
    values = getattr(msg, field)
    return {name: float(values[i]) for i, name in enumerate(msg.name) if i < len(values)}


# --------------------------------------------------------------------------
# Raw channels
# --------------------------------------------------------------------------
def make_raw_sensors(stamp: int, values: Sequence[float]) -> JointState:
    """Raw sensor sample: names = RAW_SENSOR_CHANNELS, position[] = raw values."""
    if len(values) != len(contract.RAW_SENSOR_CHANNELS):
        raise ValueError(f'expected {len(contract.RAW_SENSOR_CHANNELS)} raw values, '
                         f'got {len(values)}')
    return make_joint_state(stamp, contract.RAW_SENSOR_CHANNELS, position=values)


def read_raw(msg: JointState, channels: Sequence[str]) -> list[float]:
    """Values of ``channels`` from a raw-channel message (by name, any order).

    Raises
    ------
    ValueError
        Naming the first missing channel.
    """
    index = {name: i for i, name in enumerate(msg.name)}
    out = []
    for channel in channels:
        i = index.get(channel)
        if i is None or i >= len(msg.position):
            raise ValueError(f"raw message lacks channel '{channel}'")
        out.append(float(msg.position[i]))
    return out


def make_raw_command(stamp: int, setpoint_v: float, enable: bool) -> JointState:
    """Raw command: amplifier set point (V) and enable line (1/0)."""
    return make_joint_state(stamp, contract.RAW_COMMAND_CHANNELS,
                            position=[setpoint_v, 1.0 if enable else 0.0])


# --------------------------------------------------------------------------
# Pressures, clock, diagnostics
# --------------------------------------------------------------------------
def make_pressure(stamp: int, pressure_pa: float, frame_id: str = '') -> FluidPressure:
    """FluidPressure in Pa (variance 0 = unknown)."""
    msg = FluidPressure()
    msg.header.stamp = time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.fluid_pressure = float(pressure_pa)
    msg.variance = 0.0
    return msg


def make_clock(stamp: int) -> Clock:
    """``/clock`` message."""
    msg = Clock()
    msg.clock = time_msg(stamp)
    return msg


LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
          'ERROR': DiagnosticStatus.ERROR, 'STALE': DiagnosticStatus.STALE}


def make_diagnostics(stamp: int, name: str, level: str, message: str,
                     values: Mapping[str, object], hardware_id: str = 'sea_bench'
                     ) -> DiagnosticArray:
    """A one-status DiagnosticArray; ``values`` become key/value pairs."""
    status = DiagnosticStatus()
    status.level = LEVELS[level]
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
    msg = DiagnosticArray()
    msg.header.stamp = time_msg(stamp)
    msg.status = [status]
    return msg


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return 'nan' if math.isnan(value) else f'{value:.6g}'
    return str(value)
