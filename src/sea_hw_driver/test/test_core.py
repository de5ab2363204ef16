"""Driver-core tests: calibrations, the actuation chain, every limit and the fault latch."""

import math

import pytest

from sea_hw_driver.core import DriverCore
from sea_msgs_py.params import ParameterError

KT = 0.0056 * 60 / (2 * math.pi)


def raw(motor=0.0, spring=0.0, output=0.0, lc_v=0.0, pa_v=0.5, pb_v=0.5, cur_v=0.0):
    return [motor, spring, output, lc_v, pa_v, pb_v, cur_v]


def feed(core, n=1, t0=0.0, **kw):
    m = None
    for i in range(n):
        m = core.process_sample(raw(**kw), t0 + i * 1e-3)
    return m


def test_calibrations_counts_volts_to_si():
    core = DriverCore({'spring_encoder_counts_per_rev': 1000.0,
                       'spring_stiffness_nm_per_rad': 160.0})
    m = core.process_sample(raw(motor=2048, spring=25, output=1024, lc_v=1.0, pa_v=5.0,
                                pb_v=1.0, cur_v=5.0), 0.0)
    assert m.motor_angle_rad == pytest.approx(2 * math.pi * 2048 / 8192)
    assert m.spring_deflection_rad == pytest.approx(2 * math.pi * 25 / 1000)
    assert m.spring_torque_nm == pytest.approx(160.0 * 2 * math.pi * 25 / 1000)
    assert m.output_angle_rad == pytest.approx(math.pi / 2)
    assert m.actuator_angle_rad == pytest.approx(math.pi / 2 + 2 * math.pi * 25 / 1000)
    assert m.load_cell_force_n == pytest.approx(50.0)           # 1 V / 0.02 V/N
    assert m.load_cell_torque_nm == pytest.approx(50.0 * 0.37)  # lever 0.37 m
    assert m.pressure_a_pa == pytest.approx(30e5)               # 5 V of 10 V = 60 bar
    assert m.motor_current_a == pytest.approx(6.0)


def test_torque_to_current_to_setpoint_and_saturation():
    core = DriverCore()
    a = core.command(0.3)
    assert a.current_a == pytest.approx(0.3 / KT)
    assert a.setpoint_v == pytest.approx(0.3 / KT / 1.2)
    assert a.enable and not a.saturated
    big = core.command(-5.0)
    assert big.saturated and big.current_a == pytest.approx(-12.0)
    assert big.motor_torque_nm == pytest.approx(-12.0 * KT)
    assert big.setpoint_v == pytest.approx(-10.0)


def test_velocity_estimate_converges_on_a_ramp():
    core = DriverCore()
    counts_per_s = 8192.0 * 2  # 2 rev/s
    m = None
    for i in range(200):
        m = core.process_sample(raw(motor=counts_per_s * i * 1e-3), i * 1e-3)
    assert m.motor_velocity_rad_s == pytest.approx(4 * math.pi, rel=1e-3)


def test_spring_torque_limit_cuts_and_latches_until_cleared_and_reset():
    core = DriverCore({'spring_encoder_counts_per_rev': 1000.0,
                       'spring_stiffness_nm_per_rad': 160.0, 'spring_torque_limit_nm': 80.0})
    core.command(0.2)
    over = 80.0 / 160.0 / (2 * math.pi) * 1000 + 2   # counts just past 80 N·m
    core.process_sample(raw(spring=over), 0.0)
    assert core.fault and 'spring torque' in core.fault and '80.0 N·m limit' in core.fault
    cut = core.command(0.2)
    assert cut.setpoint_v == 0.0 and not cut.enable
    ok, msg = core.reset()
    assert not ok and 'still present' in msg
    core.process_sample(raw(spring=10), 1e-3)
    ok, msg = core.reset()
    assert ok and core.fault is None
    assert core.command(0.2).enable


def test_pressure_limit():
    core = DriverCore()
    core.process_sample(raw(pa_v=10.0 * 42e5 / 60e5), 0.0)
    assert core.fault and 'bar limit' in core.fault


def test_watchdog_holds_then_cuts():
    """As the node drives the core: samples keep coming, commands stop."""
    core = DriverCore({'watchdog_periods': 5})
    feed(core)
    held = core.command(0.2)
    for i in range(5):  # five samples without a command: the output is held
        core.process_sample(raw(), (i + 1) * 1e-3)
        assert core.missed_period() == held and core.fault is None
    core.process_sample(raw(), 6e-3)  # the sixth: cut
    assert 'watchdog' in core.fault and 'for 5 periods' in core.fault
    assert not core.missed_period().enable
    assert core.reset()[0] is False  # still no command
    core.process_sample(raw(), 7e-3)
    assert not core.command(0.1).enable  # observed while FAULTED, not applied
    assert core.reset()[0]


@pytest.mark.parametrize('bad, words', [
    (dict(lc_v=float('nan')), 'load_cell_v reads nan'),
    (dict(pa_v=11.0), 'out of range'),
    (dict(output=900.0), 'output encoder jumped'),
])
def test_sensor_sanity_faults(bad, words):
    core = DriverCore()
    feed(core, 3)
    core.process_sample(raw(**bad), 0.01)
    assert core.fault is not None and words in core.fault


def test_stale_stamp_faults():
    core = DriverCore()
    core.process_sample(raw(), 0.010)
    core.process_sample(raw(), 0.010)
    assert 'stale' in core.fault


def test_nan_command_faults():
    core = DriverCore()
    feed(core)
    assert not core.command(float('nan')).enable
    assert 'motor command' in core.fault


@pytest.mark.parametrize('config, name', [
    ({'spring_stiffness_nm_per_rad': -160.0}, 'spring_stiffness_nm_per_rad'),
    ({'current_limit_a': float('nan')}, 'current_limit_a'),
    ({'lever': 0.37}, 'lever'),
])
def test_bad_configuration_refused(config, name):
    with pytest.raises(ParameterError, match=name):
        DriverCore(config)
