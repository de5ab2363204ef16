"""Fast CDR encoders for the contract's fixed-shape messages.

The wire bytes of the control-rate messages, for the nodes that publish them
(``Publisher.publish`` takes bytes as they are) and for the bag writer.  rclpy
converts every field of a message object to C and serialises it on each
publish (7-15 µs for a WrenchStamped or a JointState here), and a rosbags
message object costs about 14 µs to build and serialise; packing the same bytes
with a cached :class:`struct.Struct` costs 0.4-1.3 µs.  The layouts follow the
ROS 2 CDR rules (little endian, 4-byte encapsulation header, alignment counted
from the end of that header, strings NUL-terminated with a length that includes
the NUL, no element padding for empty sequences).  The bag's tests check every
encoder byte for byte against rosbags' serialiser; ``test_cdr.py`` reads every field
back through rclpy's (whose own bytes leave the padding uninitialised).  No rclpy
import: plain Python.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from functools import lru_cache

from sea_msgs_py import contract


class EncodeError(ValueError):
    """Values that the message cannot carry; the message names the problem."""


ENCAPSULATION_LE = b'\x00\x01\x00\x00'
NS_PER_S = 1_000_000_000
_INT32_MAX = 2**31 - 1


def split_stamp(stamp_ns: int) -> tuple[int, int]:
    """``(sec, nanosec)`` of a ``builtin_interfaces/Time`` from integer nanoseconds."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    if not -_INT32_MAX - 1 <= sec <= _INT32_MAX:
        raise EncodeError(f'stamp_ns={stamp_ns}: outside the int32 seconds range of '
                          'builtin_interfaces/Time')
    return sec, nanosec


def _string_blob(text: str, pos: int) -> tuple[bytes, int, tuple[int, int]]:
    """CDR bytes of a string whose length field is due at body offset ``pos``, the offset
    after it, and where its length and characters lie within the bytes (not the padding
    before them, which a serialiser may leave uninitialised)."""
    data = text.encode() + b'\x00'
    pad = (-pos) % 4
    blob = b'\x00' * pad + struct.pack('<I', len(data)) + data
    return blob, pos + len(blob), (pad, len(blob))


@lru_cache(maxsize=1024)
def _wrench_layout(frame_id: str) -> tuple[struct.Struct, bytes, tuple[tuple[int, int], ...]]:
    blob, pos, frame = _string_blob(frame_id, 8)  # the frame follows the 8-byte stamp
    return struct.Struct(f'<4siI{len(blob)}s{(-pos) % 8}x6d'), blob, (frame,)


@lru_cache(maxsize=1024)
def _pressure_layout(frame_id: str) -> tuple[struct.Struct, bytes]:
    blob, pos, _ = _string_blob(frame_id, 8)
    return struct.Struct(f'<4siI{len(blob)}s{(-pos) % 8}x2d'), blob


@lru_cache(maxsize=1024)
def _joint_state_layout(frame_id: str, names: tuple[str, ...], n_position: int,
                        n_velocity: int, n_effort: int
                        ) -> tuple[struct.Struct, bytes, tuple[tuple[int, int], ...]]:
    """The message's struct, the bytes of its frame and names (the prefix), and the
    slices of the prefix that carry them (its padding left out)."""
    blob, pos, frame = _string_blob(frame_id, 8)
    pad = (-pos) % 4
    segments = [frame, (len(blob) + pad, len(blob) + pad + 4)]
    parts = [blob, b'\x00' * pad, struct.pack('<I', len(names))]
    pos += pad + 4
    size = len(blob) + pad + 4
    for name in names:
        sblob, pos, (a, b) = _string_blob(name, pos)
        segments.append((size + a, size + b))
        parts.append(sblob)
        size += len(sblob)
    prefix = b''.join(parts)
    fmt = [f'<4siI{len(prefix)}s']
    for count in (n_position, n_velocity, n_effort):
        pad = (-pos) % 4
        fmt.append(f'{pad}xI')
        pos += pad + 4
        if count:
            pad = (-pos) % 8
            fmt.append(f'{pad}x{count}d')
            pos += pad + 8 * count
    return struct.Struct(''.join(fmt)), prefix, tuple(segments)


def encode_wrench_stamped(stamp_ns: int, force_xyz: Sequence[float],
                          torque_xyz: Sequence[float], frame_id: str = '') -> bytes:
    """CDR of ``geometry_msgs/WrenchStamped`` (force N, torque N·m)."""
    layout, blob, _ = _wrench_layout(frame_id)
    sec, nanosec = split_stamp(stamp_ns)
    fx, fy, fz = force_xyz
    tx, ty, tz = torque_xyz
    return layout.pack(ENCAPSULATION_LE, sec, nanosec, blob, fx, fy, fz, tx, ty, tz)


def encode_fluid_pressure(stamp_ns: int, pressure_pa: float, variance_pa2: float = 0.0,
                          frame_id: str = '') -> bytes:
    """CDR of ``sensor_msgs/FluidPressure`` (Pa; variance 0 = unknown)."""
    layout, blob = _pressure_layout(frame_id)
    sec, nanosec = split_stamp(stamp_ns)
    return layout.pack(ENCAPSULATION_LE, sec, nanosec, blob, pressure_pa, variance_pa2)


def encode_joint_state(stamp_ns: int, names: Sequence[str], position: Sequence[float] = (),
                       velocity: Sequence[float] = (), effort: Sequence[float] = (),
                       frame_id: str = '') -> bytes:
    """CDR of ``sensor_msgs/JointState``.

    Each of ``position``, ``velocity``, ``effort`` is either empty or has one
    value per name (the ROS convention).
    """
    names = tuple(names)
    n_names = len(names)
    for label, values in (('position', position), ('velocity', velocity), ('effort', effort)):
        if len(values) not in (0, n_names):
            raise EncodeError(f'joint state: {label} has {len(values)} values for {n_names} '
                              'names (must be 0 or one per name)')
    layout, prefix, _ = _joint_state_layout(frame_id, names, len(position), len(velocity),
                                            len(effort))
    sec, nanosec = split_stamp(stamp_ns)
    return layout.pack(ENCAPSULATION_LE, sec, nanosec, prefix, len(position), *position,
                       len(velocity), *velocity, len(effort), *effort)


# The contract's own per-period messages, as messages.make_torque and
# messages.make_motor_command build them
_MOTOR = (contract.JOINT_MOTOR,)
_ZERO3 = (0.0, 0.0, 0.0)


def encode_torque(stamp_ns: int, torque_nm: float, frame_id: str = contract.FRAME_OUTPUT,
                  force_n: Sequence[float] = _ZERO3) -> bytes:
    """CDR of a torque about z (and optionally a force) as a ``WrenchStamped``."""
    return encode_wrench_stamped(stamp_ns, force_n, (0.0, 0.0, torque_nm), frame_id)


def encode_motor_command(stamp_ns: int, motor_torque_nm: float) -> bytes:
    """CDR of the controller's command: joint ``motor``, effort = motor torque, N·m."""
    return encode_joint_state(stamp_ns, _MOTOR, (), (), (motor_torque_nm,))


# ---------------------------------------------------------------------- decoders
# The other way, for a node that takes its control-rate messages as bytes (a raw
# subscription): about 1 µs against rclpy's 25-35 µs for taking a message object.  Only
# the layout the caller expects is read; anything else gives None, and the caller
# deserialises the message the general way.


def _same_prefix(data: bytes, prefix: bytes, segments: tuple[tuple[int, int], ...]) -> bool:
    """Whether ``data`` carries ``prefix`` after its stamp (the padding not compared)."""
    return all(data[12 + a:12 + b] == prefix[a:b] for a, b in segments)


def decode_joint_state(data: bytes, names: Sequence[str], n_position: int = 0,
                       n_velocity: int = 0, n_effort: int = 0, frame_id: str = ''
                       ) -> tuple[int, tuple[float, ...], tuple[float, ...],
                                  tuple[float, ...]] | None:
    """``(stamp_ns, position, velocity, effort)`` of a little-endian CDR
    ``sensor_msgs/JointState`` with exactly these names (in this order), array lengths
    and frame; None for any other message, which the caller then reads in full."""
    layout, prefix, segments = _joint_state_layout(frame_id, tuple(names), n_position,
                                                   n_velocity, n_effort)
    if (len(data) < layout.size or data[:2] != ENCAPSULATION_LE[:2]
            or not _same_prefix(data, prefix, segments)):
        return None
    values = layout.unpack_from(data)
    arrays, i = [], 4  # after the encapsulation, the stamp and the prefix
    for n in (n_position, n_velocity, n_effort):
        if values[i] != n:
            return None
        arrays.append(values[i + 1:i + 1 + n])
        i += 1 + n
    return values[1] * NS_PER_S + values[2], arrays[0], arrays[1], arrays[2]


def decode_wrench_stamped(data: bytes, frame_id: str = ''
                          ) -> tuple[int, tuple[float, ...], tuple[float, ...]] | None:
    """``(stamp_ns, force_xyz, torque_xyz)`` of a little-endian CDR
    ``geometry_msgs/WrenchStamped`` in this frame; None for any other message."""
    layout, blob, segments = _wrench_layout(frame_id)
    if (len(data) < layout.size or data[:2] != ENCAPSULATION_LE[:2]
            or not _same_prefix(data, blob, segments)):
        return None
    values = layout.unpack_from(data)
    return values[1] * NS_PER_S + values[2], values[4:7], values[7:10]


def decode_motor_command(data: bytes) -> tuple[int, float] | None:
    """``(stamp_ns, motor torque)`` of a command in :func:`encode_motor_command`'s layout,
    or None."""
    fast = decode_joint_state(data, _MOTOR, 0, 0, 1)
    return None if fast is None else (fast[0], fast[3][0])


def encode_clock(stamp_ns: int) -> bytes:
    """CDR of ``rosgraph_msgs/Clock``."""
    sec, nanosec = split_stamp(stamp_ns)
    return struct.pack('<4siI', ENCAPSULATION_LE, sec, nanosec)


def encode_string(text: str) -> bytes:
    """CDR of ``std_msgs/String``."""
    data = text.encode() + b'\x00'
    return ENCAPSULATION_LE + struct.pack('<I', len(data)) + data
