"""The driver's lifecycle, driven as the node drives it: one sample, then its command.

For each fault class: the output is cut, a reset is refused while the condition
persists, a reset succeeds once it has cleared and the controller is sending, and the
output resumes from 0 A (the restart ramp), never by itself.
"""

import math

import pytest

from sea_hw_driver.core import DriverCore, DriverState

PERIOD_S = 1e-3
RAMP_S = 0.01
SPRING_COUNTS_PER_NM = 1000.0 / (2 * math.pi * 400.0)
CONFIG = {'spring_encoder_counts_per_rev': 1000.0, 'spring_stiffness_nm_per_rad': 400.0,
          'spring_torque_limit_nm': 80.0, 'watchdog_periods': 5, 'restart_ramp_s': RAMP_S}
COMMAND_NM = 0.3  # about 4.5 A, well inside the 12 A limit


def raw(spring_nm=0.0, pa_v=0.5, lc_v=0.0):
    return [0.0, spring_nm * SPRING_COUNTS_PER_NM, 0.0, lc_v, pa_v, 0.5, 0.0]


class Loop:
    """A driver core with a clock: ``period()`` = one raw sample, then (maybe) a command."""

    def __init__(self, **config):
        self.core = DriverCore({**CONFIG, **config})
        self.k = 0

    def period(self, command=COMMAND_NM, stamp_s=None, **sample):
        stamp = self.k * PERIOD_S if stamp_s is None else stamp_s
        self.k += 1
        self.core.process_sample(raw(**sample), stamp)
        if command is None:
            return self.core.missed_period()
        return self.core.command(command)

    def run(self, n, **kw):
        return [self.period(**kw) for _ in range(n)]


def healthy(**config):
    loop = Loop(**config)
    assert loop.core.state is DriverState.INACTIVE
    assert loop.period().enable
    assert loop.core.state is DriverState.ACTIVE
    return loop


def assert_recovers(loop):
    """Reset succeeds, the output resumes from 0 through the ramp, then follows again."""
    ok, msg = loop.core.reset()
    assert ok, msg
    assert loop.core.state is DriverState.ACTIVE
    assert not loop.core.missed_period().enable  # nothing restarts by itself
    currents = [a.current_a for a in loop.run(int(RAMP_S / PERIOD_S) + 3)]
    full = COMMAND_NM / loop.core.config['torque_constant_nm_per_a']
    assert currents[0] < 0.25 * full  # resumes from (near) 0 ...
    assert all(b >= a for a, b in zip(currents, currents[1:]))  # ... ramping up ...
    assert currents[-1] == pytest.approx(full)  # ... to the command
    assert loop.core.fault is None


def assert_cut(actuation):
    assert actuation.setpoint_v == 0.0 and not actuation.enable


def test_inactive_until_the_first_command():
    loop = Loop()
    assert_cut(loop.period(command=None))
    assert loop.core.state is DriverState.INACTIVE
    assert loop.period().enable


def test_watchdog_fault_cut_refused_reset_recovered():
    loop = healthy()
    held = loop.run(5, command=None)
    assert all(a.enable for a in held)  # held for watchdog_periods ...
    assert_cut(loop.period(command=None))  # ... then cut
    assert 'watchdog' in loop.core.fault
    loop.run(50, command=None)  # the controller stays away: cut, and reset refused
    ok, msg = loop.core.reset()
    assert not ok and 'no valid motor command' in msg
    cut = loop.run(3)  # the controller is back: observed, output still cut
    assert all(not a.enable for a in cut) and loop.core.fault
    assert loop.core.commands_observed_faulted == 3
    assert_recovers(loop)


def test_nan_command_fault():
    loop = healthy()
    assert_cut(loop.period(command=float('nan')))
    assert 'motor command is nan' in loop.core.fault
    loop.period(command=float('nan'))
    ok, msg = loop.core.reset()
    assert not ok and 'motor command is nan' in msg
    loop.run(2)  # finite commands again
    assert_recovers(loop)


def test_sensor_fault():
    loop = healthy()
    assert_cut(loop.period(lc_v=float('nan')))
    assert 'load_cell_v reads nan' in loop.core.fault
    assert_cut(loop.period(lc_v=11.0))
    ok, msg = loop.core.reset()
    assert not ok and 'out of range' in msg
    loop.run(2)
    assert_recovers(loop)


def test_spring_limit_fault():
    loop = healthy()
    assert_cut(loop.period(spring_nm=85.0))
    assert 'spring torque 85.0 N·m beyond the 80.0 N·m limit' in loop.core.fault
    loop.period(spring_nm=81.0)
    ok, msg = loop.core.reset()
    assert not ok and 'spring torque 81.0' in msg
    loop.run(2, spring_nm=10.0)
    assert_recovers(loop)


def test_pressure_limit_fault():
    loop = healthy()
    over_v = 10.0 * 42e5 / 60e5  # 42 bar absolute on line A
    assert_cut(loop.period(pa_v=over_v))
    assert 'bar limit' in loop.core.fault
    loop.period(pa_v=over_v)
    assert not loop.core.reset()[0]
    loop.run(2)
    assert_recovers(loop)


def test_stale_sensors_fault():
    loop = healthy()
    loop.core.sensors_stale(2.5)
    assert 'stale sensors' in loop.core.fault
    assert_cut(loop.core.missed_period())
    ok, msg = loop.core.reset()
    assert not ok and 'stale sensors' in msg
    loop.run(2)  # samples are back (and the controller answers them)
    assert_recovers(loop)


def test_stale_stamp_fault():
    loop = healthy()
    assert_cut(loop.period(stamp_s=0.0))  # does not advance past the first sample
    assert 'does not advance' in loop.core.fault
    loop.run(2)
    assert_recovers(loop)


def test_each_fault_reported_once_and_the_first_reason_kept():
    loop = healthy()
    loop.period(spring_nm=85.0)
    loop.period(spring_nm=90.0, command=float('nan'))
    assert loop.core.take_new_faults() == [loop.core.fault]
    assert 'spring torque 85.0' in loop.core.fault
    assert loop.core.take_new_faults() == []
    assert loop.core.faults_total == 1


def test_clipping_counted():
    loop = healthy()
    loop.run(3, command=5.0)  # 5 N·m at the motor: far past 12 A
    assert loop.core.saturated_total == 3
