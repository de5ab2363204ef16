"""CDR encoders and the numpy fast-path decoders agree with rosbags' (de)serialiser."""

from __future__ import annotations

import random

import numpy as np
import pytest

from sea_bag.cdr_decode import decode, decode_reference
from sea_bag.errors import BagError
from sea_bag.mcap_index import FixedPayloads
from sea_bag.msgtypes import (
    CLOCK,
    FLUID_PRESSURE,
    JOINT_STATE,
    STRING,
    WRENCH_STAMPED,
    typestore,
)
from sea_msgs_py import cdr as enc

STORE = typestore()
T = STORE.types


def _header(stamp_ns: int, frame_id: str):
    sec, nanosec = divmod(stamp_ns, 10**9)
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=sec,
                                                                           nanosec=nanosec),
                                    frame_id=frame_id)


def _wrench(stamp_ns, frame_id, force, torque):
    vec = T['geometry_msgs/msg/Vector3']
    return T[WRENCH_STAMPED](header=_header(stamp_ns, frame_id),
                             wrench=T['geometry_msgs/msg/Wrench'](force=vec(*force),
                                                                  torque=vec(*torque)))


def _joint(stamp_ns, frame_id, names, position, velocity, effort):
    return T[JOINT_STATE](header=_header(stamp_ns, frame_id), name=list(names),
                          position=np.array(position, float), velocity=np.array(velocity, float),
                          effort=np.array(effort, float))


def _ser(msg, little_endian=True) -> bytes:
    return bytes(STORE.serialize_cdr(msg, msg.__msgtype__, little_endian=little_endian))


def _rand_text(rng: random.Random, n_max: int) -> str:
    return ''.join(rng.choice('ab_9é') for _ in range(rng.randrange(n_max + 1)))


def test_encoders_match_rosbags_byte_for_byte():
    rng = random.Random(7)
    for _ in range(300):
        frame = _rand_text(rng, 11)
        stamp = rng.randrange(-10**12, 2**31 * 10**9)
        force = [rng.uniform(-1e3, 1e3) for _ in range(3)]
        torque = [rng.uniform(-1e3, 1e3) for _ in range(3)]
        assert enc.encode_wrench_stamped(stamp, force, torque, frame) == \
            _ser(_wrench(stamp, frame, force, torque))
        fluid = T[FLUID_PRESSURE](header=_header(stamp, frame), fluid_pressure=force[0],
                                  variance=force[1])
        assert enc.encode_fluid_pressure(stamp, force[0], force[1], frame) == _ser(fluid)
        names = [_rand_text(rng, 8) for _ in range(rng.randrange(5))]
        arrays = [[rng.uniform(-9, 9) for _ in names] if rng.random() < 0.7 else []
                  for _ in range(3)]
        assert enc.encode_joint_state(stamp, names, *arrays, frame_id=frame) == \
            _ser(_joint(stamp, frame, names, *arrays))
        clock = T[CLOCK](clock=_header(stamp, '').stamp)
        assert enc.encode_clock(stamp) == _ser(clock)
        text = _rand_text(rng, 300)
        assert enc.encode_string(text) == _ser(T[STRING](data=text))


def _assert_same(fast, ref):
    for name in ('stamp_ns',):
        a, b = getattr(fast, name), getattr(ref, name)
        assert (a is None and b is None) or np.array_equal(a, b)
    assert list(fast.fields) == list(ref.fields)
    for key in fast.fields:
        np.testing.assert_array_equal(fast.fields[key], ref.fields[key])
    assert fast.names == ref.names and fast.texts == ref.texts
    assert fast.frame_id == ref.frame_id


def test_fast_wrench_and_pressure_equal_reference_with_mixed_frames_and_endianness():
    rng = random.Random(3)
    wrenches, pressures = [], []
    for k in range(400):
        frame = rng.choice(['sea_spring', 'x', '', 'load_cell_frame'])
        le = rng.random() > 0.1  # some big-endian messages go through the fallback
        values = [rng.uniform(-50, 50) for _ in range(6)]
        wrenches.append(_ser(_wrench(k * 10**6 + 7, frame, values[:3], values[3:]), le))
        fluid = T[FLUID_PRESSURE](header=_header(k * 10**6, frame), fluid_pressure=1e5 + k,
                                  variance=values[0])
        pressures.append(_ser(fluid, le))
    fast = decode(WRENCH_STAMPED, wrenches)
    _assert_same(fast, decode_reference(WRENCH_STAMPED, wrenches))
    np.testing.assert_array_equal(fast.stamp_ns, np.arange(400) * 10**6 + 7)
    _assert_same(decode(FLUID_PRESSURE, pressures), decode_reference(FLUID_PRESSURE, pressures))


def test_fast_joint_state_equals_reference_for_several_layouts():
    rng = random.Random(5)
    layouts = [('f', ('motor', 'actuator', 'output'), (3, 3, 3)),
               ('f', ('motor',), (0, 0, 1)),
               ('', ('a', 'bb'), (2, 0, 2)),
               ('frame', ('output', 'motor'), (2, 2, 0))]
    payloads = []
    for k in range(500):
        frame, names, counts = rng.choice(layouts)
        arrays = [[rng.uniform(-3, 3) for _ in range(n)] for n in counts]
        payloads.append(_ser(_joint(k * 10**6, frame, names, *arrays), rng.random() > 0.05))
    fast = decode(JOINT_STATE, payloads)
    ref = decode_reference(JOINT_STATE, payloads)
    _assert_same(fast, ref)
    assert set(fast.names) == {'motor', 'actuator', 'output', 'a', 'bb'}
    # a message that does not carry a joint gives NaN there
    first_single = next(i for i, p in enumerate(payloads) if len(decode_reference(
        JOINT_STATE, [p]).names) == 1)
    assert np.isnan(fast.fields['position.actuator'][first_single])


def test_fast_paths_accept_a_payload_matrix():
    payloads = [enc.encode_wrench_stamped(k, (k, 0, 0), (0, 0, -k), 'f') for k in range(50)]
    matrix = FixedPayloads(np.frombuffer(b''.join(payloads), np.uint8).reshape(50, -1))
    _assert_same(decode(WRENCH_STAMPED, matrix), decode_reference(WRENCH_STAMPED, payloads))
    np.testing.assert_array_equal(decode(WRENCH_STAMPED, matrix).fields['torque_z'],
                                  -np.arange(50.0))


def test_clock_and_string_fast_equal_reference():
    clocks = [enc.encode_clock(k * 999_999_937) for k in range(300)]
    fast = decode(CLOCK, clocks)
    _assert_same(fast, decode_reference(CLOCK, clocks))
    np.testing.assert_array_equal(fast.fields['clock_ns'], np.arange(300) * 999_999_937)
    texts = ['', 'run_start', '{"a": "é"}' * 40]
    strings = [enc.encode_string(t) for t in texts] + [_ser(T[STRING](data='be'), False)]
    assert decode(STRING, strings).texts == (*texts, 'be')


def test_corrupt_payload_is_a_clear_error():
    good = enc.encode_wrench_stamped(1, (0, 0, 0), (0, 0, 1), 'f')
    with pytest.raises(BagError, match='message 1 is not a valid geometry_msgs/msg/Wrench'):
        decode(WRENCH_STAMPED, [good, good[:20]])


def test_fast_path_does_not_touch_rosbags_for_plain_little_endian_data(monkeypatch):
    from sea_bag import cdr_decode

    def refuse(*_args):
        raise AssertionError('fell back to rosbags')

    monkeypatch.setattr(cdr_decode, '_deserialize', refuse)
    names = ('motor', 'actuator', 'output')
    joints = [enc.encode_joint_state(k, names, (k, 1, 2), (), (0, 0, k)) for k in range(100)]
    result = decode(JOINT_STATE, joints)
    np.testing.assert_array_equal(result.fields['effort.output'], np.arange(100.0))
    assert 'velocity.motor' not in result.fields
    wrenches = [enc.encode_wrench_stamped(k, (0, 0, 0), (0, 0, k), 'a' * (k % 9)) for k in
                range(100)]
    np.testing.assert_array_equal(decode(WRENCH_STAMPED, wrenches).fields['torque_z'],
                                  np.arange(100.0))
    decode(FLUID_PRESSURE, [enc.encode_fluid_pressure(1, 2.0)])
    decode(CLOCK, [enc.encode_clock(5)])
