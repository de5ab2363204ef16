"""Realtime semantics of the driver (pure): late answers are applied and counted, the
watchdogs fire on wall-time age and on consecutive missing answers, and the recorded
delays reproduce what the bench applied."""

import math
import random

import numpy as np
import pytest

from sea_hw_driver.core import DriverCore, DriverState, read_raw_sample
from sea_hw_driver.timing import RealtimeDriver, applied_schedule
from sea_msgs_py import contract

PERIOD_NS = 1_000_000  # 1 kHz
T0_NS = 1_700_000_000 * 10**9  # wall-clock stamps, as plant_sim and a DAQ send them
RAW = [0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0]
COMMAND_NM = 0.3
CONFIG = {'watchdog_periods': 5, 'watchdog_timeout_s': 0.02, 'restart_ramp_s': 0.0}


class Bench:
    """A realtime driver fed on a simulated wall clock: sample k at k ms."""

    def __init__(self, **config):
        self.core = DriverCore({**CONFIG, **config})
        self.rt = RealtimeDriver(self.core)
        self.k = -1
        self.sent = []

    def stamp(self, k):
        return T0_NS + k * PERIOD_NS

    def wall(self, k, frac=0.0):
        return (k + frac) * PERIOD_NS * 1e-9

    def sample(self):
        self.k += 1
        send = self.rt.on_sample(RAW, self.stamp(self.k), self.wall(self.k))
        if send:
            self.sent.append(send)
        return send

    def answer(self, k, torque=COMMAND_NM, frac=0.5):
        """The controller's command computed from sample k arrives now (after sample self.k)."""
        send = self.rt.on_command(self.stamp(k), torque, self.wall(self.k, frac))
        if send:
            self.sent.append(send)
        return send


def test_in_time_answer_is_applied_with_zero_delay():
    b = Bench()
    assert b.sample() is None  # INACTIVE: waits for the controller
    send = b.answer(0)
    assert send.stamp_ns == b.stamp(0) and send.delay_periods == 0
    expected_v = b.core.command(COMMAND_NM).setpoint_v
    assert send.actuation.enable and send.actuation.setpoint_v == pytest.approx(expected_v)
    assert b.core.state is DriverState.ACTIVE
    assert (b.rt.answers.in_time, b.rt.answers.late, b.rt.answers.missed) == (1, 0, 0)


def test_one_period_late_answers_are_applied_counted_and_no_fault():
    """The controller always answers just after the next sample: d = 1, every period."""
    b = Bench()
    b.sample()
    for _ in range(500):
        assert b.sample() is None
        send = b.answer(b.k - 1)  # computed from the previous sample
        assert send.delay_periods == 1 and send.actuation.enable
    a = b.rt.answers
    assert b.core.state is DriverState.ACTIVE and b.core.fault is None
    assert (a.in_time, a.late, a.missed, a.max_delay_periods) == (0, 500, 0, 1)
    assert a.answered_share() == pytest.approx(0.0, abs=1e-3)


def test_late_answer_within_limits_is_no_fault_but_consecutive_missing_answers_are():
    b = Bench(watchdog_periods=5)
    b.sample()
    b.answer(0)
    for _ in range(4):  # 4 samples, no answer: within the 5 periods
        b.sample()
    send = b.answer(b.k - 3)  # computed from sample 1, arrives after sample 4
    assert send.delay_periods == 3 and send.actuation.enable
    assert b.core.state is DriverState.ACTIVE
    assert b.rt.answers.late == 1
    for _ in range(5):
        b.sample()
    assert b.core.state is DriverState.ACTIVE
    cut = b.sample()  # the 6th sample without an answer
    assert b.core.state is DriverState.FAULTED
    assert 'no valid motor command for 5 periods' in b.core.fault
    assert cut.stamp_ns == b.stamp(b.k) and not cut.actuation.enable
    assert cut.actuation.setpoint_v == 0.0


def test_skipped_samples_are_counted_as_missed():
    b = Bench()
    b.sample()
    b.answer(0)
    b.sample()
    b.sample()
    send = b.answer(2)  # sample 1 was never answered
    assert send.delay_periods == 0
    assert b.rt.answers.missed == 1
    assert b.answer(1) is None  # older than the applied one: not applied
    assert b.rt.answers.stale == 1


def test_wall_time_watchdog_cuts_between_samples():
    """Samples stop being answered and arrive slowly: the 20 ms age limit fires first."""
    b = Bench(watchdog_periods=1000)
    b.sample()
    b.answer(0, frac=0.0)  # the last valid command, at 0 ms of wall time
    assert b.rt.on_timer(0.0195) is None
    assert b.core.state is DriverState.ACTIVE
    cut = b.rt.on_timer(0.0205)
    assert b.core.state is DriverState.FAULTED
    assert '20.5 ms ago (limit 20 ms)' in b.core.fault
    assert cut.stamp_ns == b.stamp(0) and not cut.actuation.enable
    assert b.rt.on_timer(0.03) is None  # cut once


def test_faulted_samples_are_cut_at_once_and_a_reset_resumes_from_zero():
    b = Bench(watchdog_periods=1000, restart_ramp_s=0.002)
    b.sample()
    b.answer(0, frac=0.0)
    b.rt.on_timer(0.021)
    assert b.core.state is DriverState.FAULTED
    ok, msg = b.core.reset()
    assert not ok and 'no valid motor command has arrived since the fault' in msg
    for _ in range(3):
        cut = b.sample()
        assert cut.stamp_ns == b.stamp(b.k) and not cut.actuation.enable
        assert b.answer(b.k) is None  # observed (the controller is alive), never applied
    assert b.core.commands_observed_faulted == 3
    ok, msg = b.core.reset()
    assert ok, msg
    limit_a = b.core.config['current_limit_a']
    b.sample()  # 1 ms after the reset: half way up the 2 ms ramp from 0 A
    first = b.answer(b.k, torque=1.0)
    assert first.actuation.current_a == pytest.approx(0.5 * limit_a, rel=1e-3)
    b.sample()
    b.sample()
    b.sample()
    later = b.answer(b.k, torque=1.0)
    assert later.actuation.current_a == pytest.approx(limit_a)
    assert b.rt.answers.missed == 2  # the two samples skipped by the controller


def test_look_ahead_command_is_applied_at_its_sample():
    b = Bench()
    b.sample()
    assert b.answer(3) is None  # stamped for sample 3, which has not come yet
    for _ in range(2):
        b.sample()
    send = b.sample()
    assert send.stamp_ns == b.stamp(3) and send.delay_periods == 0 and send.actuation.enable


def test_non_finite_late_answer_cuts():
    b = Bench()
    b.sample()
    b.answer(0)
    b.sample()
    send = b.answer(1, torque=math.nan)
    assert b.core.state is DriverState.FAULTED and 'motor command is nan' in b.core.fault
    assert not send.actuation.enable


def test_recorded_delays_reproduce_what_the_bench_applied():
    """A zero-order-hold bench with random answer delays and skips: the set point it held
    over each period equals ``applied_schedule`` of the driver's recorded answers."""
    rng = random.Random(3)
    core = DriverCore({**CONFIG, 'watchdog_periods': 50, 'watchdog_timeout_s': 1.0})
    rt = RealtimeDriver(core)
    n = 2000
    # answer to sample k arrives after sample k + d (d in 0..3), or never (5 %)
    arrivals = {}
    for k in range(n):
        if rng.random() < 0.05:
            continue
        d = rng.choice((0, 0, 0, 1, 1, 2, 3))
        arrivals.setdefault(k + d, []).append(k)
    held_v, held_enable = 0.0, 0.0
    bench_v, bench_enable = [], []
    recorded = []

    def send(s):
        nonlocal held_v, held_enable
        if s is not None:
            recorded.append(s)
            held_v, held_enable = s.actuation.setpoint_v, float(s.actuation.enable)

    for j in range(n):
        stamp = T0_NS + j * PERIOD_NS
        send(rt.on_sample(RAW, stamp, j * 1e-3))
        for k in sorted(arrivals.get(j, ())):
            torque = 0.5 * math.sin(0.01 * k)
            send(rt.on_command(T0_NS + k * PERIOD_NS, torque, (j + 0.5) * 1e-3))
        bench_v.append(held_v)  # the bench steps over [t_j, t_j+1) with what it holds
        bench_enable.append(held_enable)
    assert core.state is DriverState.ACTIVE
    assert rt.answers.late > 500 and rt.answers.missed > 50
    setpoint, enable = applied_schedule(
        [T0_NS + j * PERIOD_NS for j in range(n)], [s.stamp_ns for s in recorded],
        [s.delay_periods for s in recorded], [s.actuation.setpoint_v for s in recorded],
        [float(s.actuation.enable) for s in recorded])
    np.testing.assert_array_equal(setpoint, bench_v)
    np.testing.assert_array_equal(enable, bench_enable)
    # the naive reading (each answer acts over its own sample's period) does not
    naive, _ = applied_schedule(
        [T0_NS + j * PERIOD_NS for j in range(n)], [s.stamp_ns for s in recorded],
        [0] * len(recorded), [s.actuation.setpoint_v for s in recorded],
        [float(s.actuation.enable) for s in recorded])
    assert np.mean(naive != np.asarray(bench_v)) > 0.3


def test_malformed_sample_names_the_missing_channel():
    channels = list(contract.RAW_SENSOR_CHANNELS)
    names = channels[:4] + channels[5:] + ['extra_channel_8']
    values = [float(i) for i in range(len(names))]
    raw, problem, unknown = read_raw_sample(names, values)
    assert problem == f"malformed raw sample: lacks channel '{channels[4]}'"
    assert unknown == ('extra_channel_8',)
    assert math.isnan(raw[4]) and raw[5] == 4.0
    core = DriverCore()
    core.process_sample(raw, 0.0, problem)
    assert core.fault == problem
    _, problem, _ = read_raw_sample(channels, [0.0] * 5)
    assert problem == ('malformed raw sample: has 7 names but 5 values: no value for '
                       f"'{channels[5]}', '{channels[6]}'")
    raw, problem, unknown = read_raw_sample(channels, RAW)
    assert problem is None and unknown == () and raw == RAW
