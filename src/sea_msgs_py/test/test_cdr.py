"""The CDR encoders write what rclpy writes, so a node may publish their bytes as they are.

rclpy's own bytes cannot be the reference byte for byte: Fast CDR leaves the alignment
padding uninitialised and hands out a buffer rounded up past the message's end.  So
every field is read back through rclpy's deserialiser (the bag's tests compare the bytes
with rosbags').
"""

from __future__ import annotations

import random

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from sea_msgs_py import cdr, contract, messages
from sea_msgs_py.node import read_wrench


def _text(rng: random.Random, n_max: int) -> str:
    return ''.join(rng.choice('ab_9é') for _ in range(rng.randrange(n_max + 1)))


def _same(data: bytes, msg) -> bool:
    return deserialize_message(data, type(msg)) == msg


def test_encoders_match_rclpy():
    rng = random.Random(11)
    for _ in range(300):
        stamp = rng.randrange(0, 2**31 * 10**9)
        frame = _text(rng, 11)
        force = [rng.uniform(-1e3, 1e3) for _ in range(3)]
        torque = [rng.uniform(-1e3, 1e3) for _ in range(3)]
        msg = messages.make_torque(stamp, torque[2], frame, tuple(force))
        msg.wrench.torque.x, msg.wrench.torque.y = torque[:2]
        assert _same(cdr.encode_wrench_stamped(stamp, force, torque, frame), msg)
        pressure = messages.make_pressure(stamp, force[0], frame)
        assert _same(cdr.encode_fluid_pressure(stamp, force[0], 0.0, frame), pressure)
        names = [_text(rng, 8) for _ in range(rng.randrange(6))]
        arrays = [[rng.uniform(-9, 9) for _ in names] if rng.random() < 0.7 else []
                  for _ in range(3)]
        joint = messages.make_joint_state(stamp, names, *arrays)
        assert _same(cdr.encode_joint_state(stamp, names, *arrays), joint)
        assert _same(cdr.encode_clock(stamp), messages.make_clock(stamp))


def test_the_contracts_per_period_messages_read_back_as_sent():
    """What the driver and the plant publish every period, read by a subscriber."""
    values = [0.1 * k - 0.3 for k in range(len(contract.PLANT_TRUTH_NAMES))]
    stamp = 1_234_567_890_123
    truth = deserialize_message(
        cdr.encode_joint_state(stamp, contract.PLANT_TRUTH_NAMES, values), JointState)
    assert list(truth.name) == list(contract.PLANT_TRUTH_NAMES)
    assert list(truth.position) == values and len(truth.velocity) == 0
    assert messages.stamp_ns(truth.header.stamp) == stamp
    raw = deserialize_message(
        cdr.encode_joint_state(stamp, contract.RAW_SENSOR_CHANNELS,
                               values[:len(contract.RAW_SENSOR_CHANNELS)]), JointState)
    assert messages.read_raw(raw, list(reversed(contract.RAW_SENSOR_CHANNELS))) == \
        list(reversed(values[:len(contract.RAW_SENSOR_CHANNELS)]))
    clock = deserialize_message(cdr.encode_clock(stamp), Clock)
    assert messages.stamp_ns(clock.clock) == stamp


def test_encoder_input_errors_name_the_problem():
    with pytest.raises(cdr.EncodeError, match='position has 2 values for 3 names'):
        cdr.encode_joint_state(0, ('a', 'b', 'c'), (1.0, 2.0))
    with pytest.raises(cdr.EncodeError, match='int32 seconds'):
        cdr.encode_clock(2**31 * 10**9)


def test_decoders_read_rclpys_bytes_and_refuse_another_layout():
    """The decoders read what rclpy serialises, padding left uninitialised included, and
    give None (the caller reads the message in full) for other names, order, lengths or
    frame: a fast path never returns another message's values."""
    rng = random.Random(5)
    for _ in range(200):
        stamp = rng.randrange(0, 2**31 * 10**9)
        frame = _text(rng, 7)
        names = [_text(rng, 8) for _ in range(rng.randrange(1, 6))]
        arrays = [[rng.uniform(-9, 9) for _ in names] if rng.random() < 0.6 else []
                  for _ in range(3)]
        lengths = [len(a) for a in arrays]
        for data in (serialize_message(messages.make_joint_state(stamp, names, *arrays)),
                     cdr.encode_joint_state(stamp, names, *arrays)):
            assert cdr.decode_joint_state(data, names, *lengths) == \
                (stamp, *(tuple(a) for a in arrays))
            assert cdr.decode_joint_state(data, names, *lengths, frame_id=frame or 'x') \
                is None
            assert cdr.decode_joint_state(data, [*names, 'extra'], *lengths) is None
            if len(set(names)) > 1:
                assert cdr.decode_joint_state(data, names[::-1], *lengths) is None
            assert cdr.decode_joint_state(data, names, lengths[0] ^ len(names),
                                          *lengths[1:]) is None
        force = tuple(rng.uniform(-1e3, 1e3) for _ in range(3))
        torque = tuple(rng.uniform(-1e3, 1e3) for _ in range(3))
        msg = messages.make_torque(stamp, torque[2], frame, force)
        msg.wrench.torque.x, msg.wrench.torque.y = torque[:2]
        for data in (serialize_message(msg), cdr.encode_wrench_stamped(stamp, force, torque,
                                                                       frame)):
            assert cdr.decode_wrench_stamped(data, frame) == (stamp, force, torque)
            assert cdr.decode_wrench_stamped(data, frame + 'x') is None


def test_the_contracts_torque_and_motor_command_as_the_message_helpers_build_them():
    """encode_torque / encode_motor_command carry what make_torque / make_motor_command
    build; decode_wrench_stamped / decode_motor_command read them back, and read_wrench
    reads a wrench in any frame (the fast path or rclpy's)."""
    stamp = 987_654_321_012
    for frame in (contract.FRAME_OUTPUT, contract.FRAME_SPRING, contract.FRAME_LOAD_CELL):
        data = cdr.encode_torque(stamp, -12.5, frame, (0.0, 3.25, 0.0))
        assert _same(data, messages.make_torque(stamp, -12.5, frame, (0.0, 3.25, 0.0)))
        assert cdr.decode_wrench_stamped(data, frame) == \
            (stamp, (0.0, 3.25, 0.0), (0.0, 0.0, -12.5))
        assert read_wrench(data, frame) == (stamp, (0.0, 3.25, 0.0), (0.0, 0.0, -12.5))
    spring = cdr.encode_torque(stamp, 1.0, contract.FRAME_SPRING)
    assert cdr.decode_wrench_stamped(spring, contract.FRAME_OUTPUT) is None
    assert read_wrench(spring) == (stamp, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0))  # read in full
    assert read_wrench(serialize_message(messages.make_torque(stamp, 2.0, 'other'))) == \
        (stamp, (0.0, 0.0, 0.0), (0.0, 0.0, 2.0))
    command = cdr.encode_motor_command(stamp, 0.75)
    assert _same(command, messages.make_motor_command(stamp, 0.75))
    assert cdr.decode_motor_command(command) == (stamp, 0.75)
    assert cdr.decode_motor_command(cdr.encode_joint_state(
        stamp, contract.JOINT_NAMES, (), (), (1.0, 2.0, 3.0))) is None
