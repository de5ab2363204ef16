"""Issue 12.1: more driver fault classes, cut and reset through the real service.

Like ``test_driver_reset.py`` (spring limit, command watchdog): plant_sim (thesis_sim,
fixed output), hw_driver and torque_controller run as separate processes in lockstep;
this test process publishes the torque reference and calls ``/sea/driver/reset``.

* **stale sensors**: the plant_sim process is stopped (SIGSTOP) so no raw sample comes;
  after ``sensor_timeout_s`` of wall time the driver latches, the reset is refused while
  the stream is paused, and after SIGCONT the reset succeeds and the spring tracks again.
* **pressure limit** (the driver's ``pressure_limit_pa`` lowered between the line
  pressure of a 10 N·m and of a 40 N·m spring torque): a 40 N·m step trips it, the
  output is cut in that very sample; with the reference back at 10 N·m the reset is
  refused while the pressure stays high, then succeeds and the spring tracks 10 N·m.
"""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest
import rclpy
from bench_probe import series
from test_driver_reset import TRACK_NM, ResetProbe, mean_spring_after

from sea_experiments import bench
from sea_experiments.launch_bench import start_simulated_bench

SENSOR_TIMEOUT_S = 0.5
CONTROLLER = {'kp': 1.3, 'ki_per_s': 0.3, 'feedback': 'spring'}


@pytest.fixture
def probe():
    rclpy.init()
    node = ResetProbe()
    yield node
    node.destroy_node()
    rclpy.shutdown()


def reset_when_clear(probe: ResetProbe, words: str, tries: int = 100):
    """Call the reset until it succeeds; every refusal must name ``words``."""
    for _ in range(tries):
        answer = probe.reset()
        if answer.success:
            return answer
        assert words in answer.message, answer.message
        probe.settle(0.1)
    raise AssertionError(f'reset never succeeded: {answer.message}')


def assert_resumes(probe: ResetProbe, reset_ns: int) -> None:
    """After a reset the output is enabled again and the spring tracks ``TRACK_NM``."""
    probe.settle(1.5)
    enabled = probe.enabled_after(reset_ns)
    assert enabled.size and enabled.max() == 1.0, 'motion never resumed after the reset'
    first = int(np.argmax(enabled == 1.0))
    assert first <= 200, f'output resumed only {first} periods after the reset'
    assert enabled[first:].min() == 1.0
    assert mean_spring_after(probe, reset_ns * 1e-9 + 1.0, probe.sim_time_s) == \
        pytest.approx(TRACK_NM, abs=3.0)


def test_stale_sensors_fault_resets_once_the_stream_is_back(graph, probe):
    plant = bench.bench_plant('thesis_sim', overrides={'output.mode': 'fixed'})
    start_simulated_bench(graph, plant, controller=CONTROLLER,
                          driver={'sensor_timeout_s': SENSOR_TIMEOUT_S})
    probe.settle(1.0, timeout_s=150)
    assert probe.fault() == ''
    assert mean_spring_after(probe, 0.6, 1.0) == pytest.approx(TRACK_NM, abs=3.0)
    t, pa = series(probe.pressure_a)
    _, pb = series(probe.pressure_b)
    print(f'at {TRACK_NM} N·m: p_a {pa[t > 0.6].max():.0f} Pa, p_b {pb[t > 0.6].max():.0f} Pa')

    plant_pid = graph.nodes['plant_sim'].process.pid
    os.kill(plant_pid, signal.SIGSTOP)
    try:
        paused_ns = probe.t_clock_ns
        fault = probe.wait_fault('stale sensors')
        assert probe.t_clock_ns == paused_ns  # not one sample since the pause
        refused = probe.reset()
        assert not refused.success and 'stale sensors' in refused.message, refused.message
        cut = [(s, v, e) for s, v, e in probe.raw_cmd if s > paused_ns]
        assert cut == []  # nothing is answered while no sample comes
    finally:
        os.kill(plant_pid, signal.SIGCONT)
    print(f'stale sensors: {fault}')
    # the first sample after the pause is answered cut (the fault is latched)
    assert probe.spin_until(lambda: probe.t_clock_ns > paused_ns, timeout_s=30)
    probe.settle(0.05)
    resumed = [(s, v, e) for s, v, e in probe.raw_cmd if s > paused_ns]
    assert resumed and all(v == 0.0 and e == 0.0 for _, v, e in resumed), resumed[:3]
    answer = reset_when_clear(probe, 'motor command')
    assert answer.success
    assert_resumes(probe, probe.t_clock_ns)
    graph.check_alive()
    assert graph.nodes['hw_driver'].log().count('FAULT latched') == 1
