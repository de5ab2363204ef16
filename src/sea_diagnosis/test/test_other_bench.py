"""Physics of the independent bench emulator (``sea_diagnosis.other_bench``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sea_diagnosis.other_bench import (
    S_THV,
    OtherBench,
    healthy_spec,
    static_spring_torque_nm,
    steady_leakage_m3_per_s,
)

QUIET = {'load_cell_noise_v': 0.0, 'pressure_noise_v': 0.0, 'current_monitor_noise_v': 0.0}


def _hold(bench: OtherBench, current_a: float, seconds: float) -> list[tuple]:
    setpoint = current_a / bench.spec.amplifier_gain_a_per_v
    return [bench.step(setpoint, True) for _ in range(int(seconds / bench.control_period_s))]


def test_lossless_bench_keeps_its_energy() -> None:
    """No friction, leakage, air, damping or hysteresis: a released spring preload swings
    between spring, fluid and inertias and the total energy stays put."""
    spec = healthy_spec(
        **QUIET, pump_coulomb_nm=1e-9, pump_static_nm=1e-9, pump_sigma0_nm_per_rad=0.0,
        pump_sigma1_nm_s_per_rad=0.0, pump_viscous_nm_s_per_rad=0.0, pump_pressure_friction=0.0,
        vane_coulomb_nm=1e-9, vane_static_nm=1e-9, vane_sigma0_nm_per_rad=0.0,
        vane_sigma1_nm_s_per_rad=0.0, vane_viscous_nm_s_per_rad=0.0,
        leak_laminar_m3_per_s_pa=0.0, leak_turbulent_m3_per_s_sqrtpa=0.0,
        leak_external_m3_per_s_pa=0.0, vane_leak_m3_per_s_pa=0.0,
        check_conductance_m3_per_s_pa=0.0, air_fraction=0.0, spring_damping_nm_s_per_rad=0.0,
        spring_dahl_max_nm=0.0, spring_softening_rad=1e6)
    bench = OtherBench(spec)
    x = bench.state
    x[S_THV] = 0.05          # 8 N·m of preload
    bench.set_state(x)
    e0 = bench.energy_j()
    energies, vane = [], []
    for _ in range(2000):
        bench.step(0.0, True)
        energies.append(bench.energy_j())
        vane.append(bench.state[S_THV])
    assert np.ptp(vane) > 0.05                     # it does swing
    assert max(abs(e - e0) for e in energies) < 0.01 * e0


@pytest.mark.parametrize('current_a', [1.0, 2.5])
def test_stalled_vane_pump_flow_is_the_leakage_law(current_a: float) -> None:
    """Output fixed, current held: once the vane stalls on the spring, the pump's
    displacement flow (motor encoder) equals the laminar + square-root leakage at the
    measured pressure difference (transducers)."""
    spec = healthy_spec(**QUIET, leak_external_m3_per_s_pa=0.0, vane_leak_m3_per_s_pa=0.0)
    bench = OtherBench(spec)
    raw = _hold(bench, current_a, 6.0)
    tail = np.array(raw[-500:])
    motor_rad = tail[:, 0] * 2 * math.pi / spec.motor_counts_per_rev / spec.gear_ratio
    speed = np.polyfit(np.arange(500) * bench.control_period_s, motor_rad, 1)[0]
    dp = float(np.mean(tail[:, 4] - tail[:, 5]) / spec.pressure_v_per_pa)
    assert dp > 1e5
    flow = spec.pump_displacement_m3_per_rad * speed
    assert flow == pytest.approx(steady_leakage_m3_per_s(spec, dp), rel=0.03)
    # the square-root share makes it unlike a laminar law through the same point
    laminar_only = spec.leak_laminar_m3_per_s_pa * dp
    assert flow > 1.5 * laminar_only


def test_rotation_sensor_dead_band() -> None:
    """The spring reading holds while the deflection moves inside the band, then follows
    it half a band behind."""
    band = 0.01
    spec = healthy_spec(**QUIET, spring_deadband_rad=band)
    bench = OtherBench(spec)
    rad_per_count = 2 * math.pi / spec.spring_counts_per_rev

    def read(deflection: float) -> float:
        x = bench.state
        x[S_THV] = deflection
        bench._x[:] = x          # move the shaft, keep the sensor's memory
        return bench.sample()[1] * rad_per_count

    assert read(0.004) == pytest.approx(0.0, abs=2 * rad_per_count)       # inside
    assert read(-0.004) == pytest.approx(0.0, abs=2 * rad_per_count)
    assert read(0.012) == pytest.approx(0.007, abs=2 * rad_per_count)     # dragged
    assert read(0.004) == pytest.approx(0.007, abs=2 * rad_per_count)     # back: held
    assert read(-0.010) == pytest.approx(-0.005, abs=2 * rad_per_count)


@pytest.mark.parametrize('backlash_rad', [0.0, 0.02])
def test_static_spring_torque_against_deflection(backlash_rad: float) -> None:
    """Held currents: the load-cell torque against the sensed deflection follows the
    softening law (not the linear one) within the Dahl band; backlash shifts it."""
    spec = healthy_spec(**QUIET, spring_softening_rad=0.2, backlash_rad=backlash_rad)
    rad_per_count = 2 * math.pi / spec.spring_counts_per_rev
    for current_a in (0.5, 1.0, 1.5):
        bench = OtherBench(spec)
        raw = np.array(_hold(bench, current_a, 5.0)[-200:])
        torque = float(np.mean(raw[:, 3])) / spec.load_cell_v_per_n * spec.load_cell_lever_m
        deflection = float(np.mean(raw[:, 1])) * rad_per_count
        law = static_spring_torque_nm(spec, deflection)
        assert torque > 2.0
        assert abs(torque - law) <= spec.spring_dahl_max_nm + 0.05
        linear = spec.spring_stiffness_nm_per_rad * deflection
        if deflection > 0.08 and backlash_rad == 0.0:
            assert linear - torque > 0.5
    assert static_spring_torque_nm(spec, 0.4 * backlash_rad) == 0.0


@pytest.mark.parametrize('delay_periods', [1, 5])
def test_set_point_delay_is_whole_periods(delay_periods: int) -> None:
    """A set-point step reaches the current loop exactly ``delay_periods`` periods later
    than on the undelayed bench, with the same response after it."""
    spec = healthy_spec(**QUIET)
    currents = []
    for delay in (0, delay_periods):
        bench = OtherBench(spec, delay_periods=delay)
        trace = []
        for k in range(30):
            bench.step(1.0 if k >= 10 else 0.0, True)
            trace.append(bench.truth_vector()[0])
        currents.append(np.array(trace))
    base, late = currents
    first = int(np.argmax(base > 0.01))
    assert first == 10
    assert int(np.argmax(late > 0.01)) == first + delay_periods
    np.testing.assert_allclose(late[first + delay_periods:], base[first:30 - delay_periods],
                               rtol=1e-9, atol=1e-12)
