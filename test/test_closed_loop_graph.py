"""Issue 2 section 5: the closed loop through three node processes, in lockstep.

plant_sim (thesis_sim, fixed end), hw_driver and torque_controller (PI,
P = 1.3, I = 0.3) run as separate processes started from their ament-index
paths; this test process publishes the torque reference.  A 20 N·m step,
then a 2 Hz sine, timed from the first /clock tick the probe sees (an idle machine's
bench runs a second or more of sim time before the probe has discovered it).  The
assertions are what the physics predicts:

* the settled step error is at most the proportional loop's static error
  20 / (1 + kp r) (the integral only shrinks it), plus a sensor-free margin;
* the 2 Hz sine is tracked with the gain of Robinson's closed loop (eq. 1.8,
  K_p = kp r, no derivative) on the plant's reflected inertia and spring;
* no limit is violated (pressure < 40 bar, |current| <= 12 A, no fault);
* killing the controller process makes the driver fault (watchdog) and cut
  the amplifier (set point 0 V, disabled).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import rclpy
from bench_probe import BenchProbe, series

from sea_experiments import bench
from sea_experiments.launch_bench import start_simulated_bench

STEP_AT, SINE_AT, END = 0.5, 3.0, 5.0
STEP_NM, SINE_AMP_NM, SINE_HZ = 20.0, 10.0, 2.0


def reference(t: float) -> float:
    if t < STEP_AT:
        return 0.0
    if t < SINE_AT:
        return STEP_NM
    return STEP_NM + SINE_AMP_NM * math.sin(2 * math.pi * SINE_HZ * (t - SINE_AT))


def robinson_gain(plant, kp: float, f_hz: float) -> float:
    """|F_l/F_d| of eq. 1.8 (no derivative) with the plant's reflected quantities."""
    v = plant.values
    r = plant.hydraulic_ratio
    m = plant.pump_side_inertia_kgm2 * r ** 2 + v['actuator.inertia_kgm2']
    k = v['spring.stiffness_nm_per_rad']
    kp_out = kp * r
    s = 2j * math.pi * f_hz
    return abs((kp_out + 1) / (m / k * s ** 2 + kp_out + 1))


@pytest.fixture
def probe():
    rclpy.init()
    node = BenchProbe(lambda t: reference(t - node.reference_start_ns * 1e-9))
    yield node
    node.destroy_node()
    rclpy.shutdown()


def test_step_and_sine_through_the_graph_then_watchdog(graph, probe):
    plant = bench.bench_plant('thesis_sim', overrides={'output.mode': 'fixed'})
    kp, ki = 1.3, 0.3
    start_simulated_bench(graph, plant, controller={'kp': kp, 'ki_per_s': ki,
                                                    'feedback': 'spring'})
    assert probe.spin_until(lambda: probe.reference_start_ns >= 0, timeout_s=60), \
        'the probe never saw the bench clock'
    start_s = probe.reference_start_ns * 1e-9
    assert probe.spin_until(lambda: probe.sim_time_s >= start_s + END, timeout_s=150), \
        f'lockstep stalled at {probe.sim_time_s:.3f} s'
    graph.check_alive()

    t, spring = series(probe.spring)
    t = t - start_s
    r = plant.hydraulic_ratio
    # settled step: mean error over the last 0.4 s of the step
    window = (t > SINE_AT - 0.4) & (t < SINE_AT)
    error = STEP_NM - spring[window].mean()
    p_only_error = STEP_NM / (1 + kp * r)
    assert 0.0 <= error <= p_only_error + 0.3, (error, p_only_error, probe.driver_status[-2:])

    # sine: amplitude and phase by least squares over whole cycles after 0.5 s
    sine = (t >= SINE_AT + 0.5) & (t < END - 1e-9)
    tau = t[sine] - SINE_AT
    basis = np.c_[np.sin(2 * np.pi * SINE_HZ * tau), np.cos(2 * np.pi * SINE_HZ * tau),
                  np.ones_like(tau)]
    coef = np.linalg.lstsq(basis, spring[sine], rcond=None)[0]
    gain = math.hypot(coef[0], coef[1]) / SINE_AMP_NM
    phase_deg = math.degrees(math.atan2(coef[1], coef[0]))
    expected = robinson_gain(plant, kp, SINE_HZ)
    assert gain == pytest.approx(expected, rel=0.06), (gain, expected)
    assert abs(phase_deg) < 10.0

    # limits: pressure below 40 bar, current within the drive limit, no fault
    _, pa = series(probe.pressure_a)
    _, pb = series(probe.pressure_b)
    assert max(pa.max(), pb.max()) < 40e5
    _, current = series(probe.current)
    assert np.abs(current).max() <= 12.0 + 0.1
    assert not any(fault for _, _, fault in probe.driver_status)

    # kill the controller: the driver must fault and cut the output
    graph.nodes['torque_controller'].kill()
    assert probe.spin_until(lambda: any('watchdog' in f for _, _, f in probe.driver_status),
                            timeout_s=30), 'driver never reported the watchdog fault'
    _, setpoint, enable = probe.raw_cmd[-1]
    assert setpoint == 0.0 and enable == 0.0
