"""Issue 12.1: more driver fault classes, cut and reset through the real service.

Like ``test_driver_reset.py`` (spring limit, command watchdog): plant_sim (thesis_sim,
fixed output), hw_driver and torque_controller run as separate processes in lockstep;
this test process publishes the torque reference and calls ``/sea/driver/reset``.

* **stale sensors**: the plant_sim process is stopped (SIGSTOP) so no raw sample comes;
  after ``sensor_timeout_s`` of wall time the driver latches, the reset is refused while
  the stream is paused, and after SIGCONT the reset succeeds and the spring tracks again.
* **sensor fault** (same graph): plant_sim's raw samples reach the driver through a
  relay in this process; a 'broken wire' puts pressure_a_v at 12 V (beyond the 10.5 V
  analog range).  The output is cut in the first bad sample, the reset is refused while
  the wire is broken, and succeeds once it reads again; the spring tracks 10 N·m.
* **pressure limit** (the driver's ``pressure_limit_pa`` lowered between the line
  pressure of a 10 N·m and of a 40 N·m spring torque): a 40 N·m step trips it, the
  output is cut in that very sample; with the reference back at 10 N·m the reset is
  refused while the pressure stays high, then succeeds and the spring tracks 10 N·m.
* **NaN command** (same graph): a NaN reference makes the controller command NaN; the
  output is cut, the reset refused while it does (its state stays NaN, also with a
  finite reference); a restarted controller commands finite torques, the reset
  succeeds and the spring tracks 10 N·m.

Three graphs (the sensor faults and the pressure limit relayed through this process);
on a shared 2-core machine the module took 106 to 118 s over three runs (load 5.5).
"""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest
import rclpy
from bench_probe import series
from sensor_msgs.msg import JointState
from test_driver_reset import TRACK_NM, ResetProbe, assert_resumes, mean_spring_after

from sea_experiments import bench
from sea_experiments.graph import ros_args
from sea_experiments.launch_bench import start_simulated_bench, write_params_file
from sea_msgs_py import contract, datasheet
from sea_msgs_py.node import CONTROL_QOS

SENSOR_TIMEOUT_S = 1.5
"""Wall time without a raw sample before the driver calls the sensors stale.  At 0.5 s a
machine at load 12 (2 cores) once stalled the relayed sample stream that long by itself,
and the driver rightly latched a third fault."""
BROKEN_WIRE_V = 12.0
"""What the relayed pressure_a_v channel reads while its wire is 'broken' (beyond the
driver's 10.5 V analog range)."""
PLANT_RAW_TOPIC = '/sea/raw/sensors_from_plant'
CONTROLLER = {'kp': 1.3, 'ki_per_s': 0.3, 'feedback': 'spring'}


class RelayProbe(ResetProbe):
    """A reset probe that also relays the plant's raw samples to the driver.

    While ``broken`` the pressure_a_v channel is replaced by :data:`BROKEN_WIRE_V`, as a
    broken transducer wire driving the DAQ input to its rail would.
    """

    def __init__(self) -> None:
        super().__init__()
        self.broken = False
        self._raw_pub = self.create_publisher(JointState, contract.TOPIC_RAW_SENSORS,
                                              CONTROL_QOS)
        self.create_subscription(JointState, PLANT_RAW_TOPIC, self._relay, CONTROL_QOS)

    def _relay(self, msg: JointState) -> None:
        if self.broken:
            values = list(msg.position)
            values[list(msg.name).index('pressure_a_v')] = BROKEN_WIRE_V
            msg.position = values
        self._raw_pub.publish(msg)


@pytest.fixture
def probe():
    rclpy.init()
    node = RelayProbe()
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


def start_relayed_bench(graph, driver: dict) -> None:
    """The lockstep bench whose raw samples reach the driver through the probe's relay.

    The bench then cannot run ahead of this process: what the probe records (and the
    moment it calls a reset) stays within a few samples of what the driver sees.
    """
    plant = bench.bench_plant('thesis_sim', overrides={'output.mode': 'fixed'})
    parameters = bench.node_parameters(plant, controller=CONTROLLER, driver=driver)
    for name, values in parameters.items():
        args = ros_args(params_file=write_params_file(graph.log_dir / f'{name}.yaml', name,
                                                      values))
        if name == 'plant_sim':  # its raw samples reach the driver through the probe
            args += ['-r', f'{contract.TOPIC_RAW_SENSORS}:={PLANT_RAW_TOPIC}']
        graph.start_bench(name, args)


def test_stale_sensors_and_sensor_out_of_range_faults_reset_through_the_service(
        graph, probe):
    start_relayed_bench(graph, driver={'sensor_timeout_s': SENSOR_TIMEOUT_S})
    # the controller may meet the reference's first publications before discovery:
    # judge the tracking well after the reference's start
    start_s = probe.settle_tracking(2.0)
    assert probe.fault() == ''
    assert mean_spring_after(probe, start_s + 1.5, start_s + 2.0) == \
        pytest.approx(TRACK_NM, abs=3.0)
    t, pa = series(probe.pressure_a)
    _, pb = series(probe.pressure_b)
    print(f'at {TRACK_NM} N·m: p_a {pa[t > 0.6].max():.0f} Pa, p_b {pb[t > 0.6].max():.0f} Pa')

    plant_pid = graph.nodes['plant_sim'].process.pid
    os.kill(plant_pid, signal.SIGSTOP)
    try:
        probe.spin_until(lambda: False, timeout_s=0.3)  # take what the plant sent just before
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

    # ---- sensor fault: the pressure_a wire breaks (its input at the rail), then is mended
    probe.broken = True
    broken_ns = probe.t_clock_ns
    fault = probe.wait_fault('out of range')
    assert f'sensor pressure_a_v out of range: {BROKEN_WIRE_V:.3f} V' in fault, fault
    broken_pa = BROKEN_WIRE_V / datasheet.PRESSURE_SENSITIVITY_V_PER_PA  # 72 bar
    # the diagnostics can overtake the pressure samples still queued in this process
    assert probe.spin_until(lambda: any(np.isclose(v, broken_pa) for _, v in
                                        probe.pressure_a), 30), 'no broken-wire sample'
    t, pa = series(probe.pressure_a)
    bad = np.isclose(pa, broken_pa)
    assert bad.any()
    bad_ns = int(round(t[np.argmax(bad)] * 1e9))
    assert bad_ns >= broken_ns  # the sample of that tick may not be relayed yet
    assert probe.spin_until(lambda: any(s >= bad_ns for s, _, _ in probe.raw_cmd), 30)
    cut = [(s, v, e) for s, v, e in probe.raw_cmd if s >= bad_ns]
    assert cut[0][0] == bad_ns and cut[0][1] == 0.0 and cut[0][2] == 0.0, cut[:3]
    probe.settle(0.3)
    refused = probe.reset()
    assert not refused.success and 'pressure_a_v out of range' in refused.message, \
        refused.message
    assert all(e == 0.0 for e in probe.enabled_after(bad_ns))
    probe.broken = False
    answer = reset_when_clear(probe, 'pressure_a_v out of range')
    assert answer.success
    print(f'sensor fault: {fault}')
    assert_resumes(probe, probe.t_clock_ns)
    graph.check_alive()
    assert graph.nodes['hw_driver'].log().count('FAULT latched') == 2


def step_trips(probe: ResetProbe, words: str, over) -> tuple[int, int]:
    """Step the reference to 40 N·m until the ``words`` fault; the cut is in that sample.

    ``over(p_pa)``: which recorded line pressures violate the limit.  Returns the stamp
    of the first violating sample and the number of refused resets (with the reference
    back at ``TRACK_NM``) before the one that succeeded.
    """
    probe.target_nm = 40.0
    step_ns = probe.t_clock_ns
    # the cut shows in the very next raw command; /diagnostics (1 Hz) names it later
    assert probe.spin_until(lambda: any(e == 0.0 for s, _, e in probe.raw_cmd
                                        if s > step_ns), 30), 'no cut after the step'
    first = probe.reset()  # at once: the line pressure is still high
    fault = probe.wait_fault(words)
    print(f'{words}: {fault}')
    # the diagnostics can overtake the pressure samples still queued in this process
    assert probe.spin_until(lambda: any(over(np.array([v for _, v in pairs])).any()
                                        for pairs in (probe.pressure_a, probe.pressure_b)
                                        if pairs), 30), 'no pressure sample past the limit'
    stamps = []
    for pairs in (probe.pressure_a, probe.pressure_b):
        t, p = series(pairs)
        if over(p).any():
            stamps.append(int(round(t[np.argmax(over(p))] * 1e9)))
    over_ns = min(stamps)
    assert probe.spin_until(lambda: any(s >= over_ns for s, _, _ in probe.raw_cmd), 30)
    cut = [(s, v, e) for s, v, e in probe.raw_cmd if s >= over_ns]
    assert cut[0][0] == over_ns and cut[0][1] == 0.0 and cut[0][2] == 0.0, cut[:3]
    refusals = 0
    if not first.success:
        refusals += 1
        assert words in first.message, first.message
    probe.target_nm = TRACK_NM
    # held cut, nothing by itself; the controller's integrator unwinds meanwhile, so the
    # restart does not overshoot into the limit again
    probe.settle(0.8)
    assert all(e == 0.0 for e in probe.enabled_after(over_ns))
    if not first.success:
        for _ in range(100):
            answer = probe.reset()
            if answer.success:
                break
            refusals += 1
            assert words in answer.message or 'motor command' in answer.message, \
                answer.message
            probe.settle(0.1)
        assert answer.success, answer.message
    return over_ns, refusals


PRESSURE_LIMIT_PA = 14e5
"""Absolute; the lines hold about 9 bar at 10 N·m and 15.7 bar at 40 N·m, which stays
above the limit long enough after the cut for a reset to be refused."""


def _tracking_bench(graph, probe, driver=None, relayed: bool = False) -> dict:
    files = {}
    if relayed:
        start_relayed_bench(graph, driver or {})
    else:
        plant = bench.bench_plant('thesis_sim', overrides={'output.mode': 'fixed'})
        files = start_simulated_bench(graph, plant, controller=CONTROLLER, driver=driver)
    # the controller may meet the reference's first publications before discovery:
    # judge the tracking well after the reference's start
    start_s = probe.settle_tracking(2.0)
    assert probe.fault() == ''
    assert mean_spring_after(probe, start_s + 1.5, start_s + 2.0) == \
        pytest.approx(TRACK_NM, abs=3.0)
    return files


def test_pressure_limit_fault_resets_through_the_service(graph, probe):
    # relayed: after the cut the line pressure stays above the limit for about 0.27 s of
    # bench time (offline), and an unrelayed lockstep bench, answered at once while
    # FAULTED, ran further ahead of this process than that under load: the first reset
    # then came too late to be refused
    _tracking_bench(graph, probe, driver={'pressure_limit_pa': PRESSURE_LIMIT_PA},
                    relayed=True)
    over_ns, refusals = step_trips(probe, 'line pressure', lambda p: p > PRESSURE_LIMIT_PA)
    print(f'pressure limit: {refusals} resets refused')
    assert refusals >= 1
    assert_resumes(probe, probe.t_clock_ns)
    graph.check_alive()
    assert graph.nodes['hw_driver'].log().count('FAULT latched') == 1


def test_nan_command_fault_resets_through_the_service(graph, probe):
    # the default pressure limit: a restarted controller's step from rest, through the
    # driver's restart ramp, overshoots well past the low limit of the test above
    files = _tracking_bench(graph, probe)
    # a NaN reference poisons the controller, which commands NaN
    probe.target_nm = float('nan')
    fault = probe.wait_fault('motor command is nan')
    nan_ns = probe.t_clock_ns
    probe.target_nm = TRACK_NM
    probe.settle(0.5)  # the controller's state stays NaN: every reset is refused
    refused = probe.reset()
    assert not refused.success and 'motor command is nan' in refused.message, refused.message
    assert all(e == 0.0 for e in probe.enabled_after(nan_ns))
    # a restarted controller commands finite torques: the condition clears
    graph.nodes['torque_controller'].kill()
    graph.start_bench('torque_controller', ros_args(params_file=files['torque_controller']))
    assert probe.spin_until(lambda: probe.reset().success, timeout_s=60), \
        'reset never succeeded after the controller came back'
    print(f'NaN command: {fault}')
    assert_resumes(probe, probe.t_clock_ns)
    graph.check_alive()
    assert graph.nodes['hw_driver'].log().count('FAULT latched') == 1
