"""Issue 12.1: a latched driver fault is reset through the real service, in real processes.

plant_sim (thesis_sim, fixed output), hw_driver and torque_controller run as separate
processes in lockstep; this test process publishes the torque reference and calls
``/sea/driver/reset`` (std_srvs/Trigger).  Two fault classes:

* **spring limit** (the driver's limit lowered to 25 N·m): a 40 N·m reference trips it;
  the output is cut in the very sample that crossed the limit; with the reference back
  at 10 N·m the reset succeeds and the spring tracks 10 N·m again.
* **command watchdog**: the controller process is killed; after ``watchdog_periods``
  samples the output is cut; the reset is refused while no command arrives; a restarted
  controller's commands are observed, the reset succeeds, and motion resumes from 0.
"""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from bench_probe import BenchProbe, series
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from sea_experiments import bench
from sea_experiments.graph import ros_args
from sea_experiments.launch_bench import start_simulated_bench
from sea_msgs_py import contract, messages
from sea_msgs_py.node import CONTROL_QOS

LIMIT_NM = 25.0
WATCHDOG_PERIODS = 20
IN_FLIGHT = 3  # commands a killed controller may have delivered to some readers only
TRACK_NM = 10.0


class ResetProbe(BenchProbe):
    """A bench probe whose reference can be changed, with a reset client."""

    def __init__(self) -> None:
        self.target_nm = TRACK_NM
        super().__init__(lambda t: self.target_nm)
        self.reset_client = self.create_client(Trigger, contract.SERVICE_DRIVER_RESET)
        self.commands: list[int] = []  # stamps of the controller's motor commands
        self.create_subscription(
            JointState, contract.TOPIC_MOTOR_COMMAND,
            lambda m: self.commands.append(messages.stamp_ns(m.header.stamp)), CONTROL_QOS)

    def reset(self, timeout_s: float = 10.0) -> Trigger.Response:
        assert self.reset_client.wait_for_service(timeout_sec=timeout_s)
        future = self.reset_client.call_async(Trigger.Request())
        assert self.spin_until(future.done, timeout_s)
        return future.result()

    def first_answer_s(self, after_ns: int, level_nm: float = 1.0,
                       timeout_s: float = 60.0) -> float:
        """Stamp (s) of the first spring sample after ``after_ns`` beyond ``level_nm``.

        The reference reaches a controller only once it has discovered the reference's
        publisher: on an idle machine the lockstep bench can run a second or more of sim
        time before that, at the start and after a controller restart.
        """
        seen = 0

        def answered() -> bool:
            nonlocal seen
            for s, v in self.spring[seen:]:
                if s > after_ns and abs(v) > level_nm:
                    return True
            seen = len(self.spring)
            return False

        assert self.spin_until(answered, timeout_s), \
            f'the spring never answered the reference; the controller said ' \
            f'{self.controller_status[-2:]} (message, references received)'
        return min(s for s, v in self.spring if s > after_ns and abs(v) > level_nm) * 1e-9

    def settle_tracking(self, sim_s: float = 2.0, timeout_s: float = 150.0) -> float:
        """Let the loop track ``sim_s`` from its response's start; returns the start (s)."""
        assert self.spin_until(lambda: self.reference_start_ns >= 0, timeout_s), \
            'no /clock from the bench'
        start_s = self.first_answer_s(-1, timeout_s=timeout_s)
        assert self.spin_until(lambda: self.sim_time_s >= start_s + sim_s, timeout_s), \
            f'lockstep stalled at {self.sim_time_s:.3f} s'
        return start_s

    def settle(self, sim_s: float, timeout_s: float = 120.0) -> None:
        end = self.sim_time_s + sim_s
        assert self.spin_until(lambda: self.sim_time_s >= end, timeout_s), \
            f'lockstep stalled at {self.sim_time_s:.3f} s'

    def fault(self) -> str:
        return self.driver_status[-1][2] if self.driver_status else ''

    def wait_fault(self, words: str, timeout_s: float = 30.0) -> str:
        assert self.spin_until(lambda: words in self.fault(), timeout_s), \
            f'no {words!r} fault; driver said {self.driver_status[-3:]}'
        return self.fault()

    def enabled_after(self, stamp_ns: int) -> np.ndarray:
        return np.array([e for s, _, e in self.raw_cmd if s > stamp_ns])


@pytest.fixture
def probe():
    rclpy.init()
    node = ResetProbe()
    yield node
    node.destroy_node()
    rclpy.shutdown()


def mean_spring_after(probe: ResetProbe, t0_s: float, t1_s: float) -> float:
    t, spring = series(probe.spring)
    window = (t > t0_s) & (t < t1_s)
    assert window.any()
    return float(spring[window].mean())


def assert_resumes(probe: ResetProbe, reset_ns: int) -> None:
    """After a reset the output is enabled again and the spring tracks ``TRACK_NM``.

    A freshly started controller may still miss its first answers on a loaded machine:
    the driver then holds the cut output until the first command, and from there on
    stays enabled (a missed period holds the last output, it does not cut). Tracking is
    judged from the spring's first answer after the reset (past half the target: a cut
    output can leave a few N·m in the spring): a restarted controller holds 0 N·m until
    it has discovered the reference's publisher.
    """
    answer_s = probe.first_answer_s(reset_ns, TRACK_NM / 2)
    probe.settle(max(answer_s + 1.5 - probe.sim_time_s, 0.0))
    enabled = probe.enabled_after(reset_ns)
    assert enabled.size and enabled.max() == 1.0, 'motion never resumed after the reset'
    first = int(np.argmax(enabled == 1.0))
    assert first <= 200, f'output resumed only {first} periods after the reset'
    assert enabled[first:].min() == 1.0
    assert mean_spring_after(probe, answer_s + 1.0, answer_s + 1.5) == \
        pytest.approx(TRACK_NM, abs=3.0)
    print(f'output resumed {first} periods after the reset, the spring answered '
          f'{answer_s - reset_ns * 1e-9:.3f} s after it')


def test_spring_limit_and_watchdog_faults_reset_through_the_service(graph, probe):
    plant = bench.bench_plant('thesis_sim', overrides={'output.mode': 'fixed'})
    files = start_simulated_bench(
        graph, plant, controller={'kp': 1.3, 'ki_per_s': 0.3, 'feedback': 'spring'},
        driver={'spring_torque_limit_nm': LIMIT_NM, 'watchdog_periods': WATCHDOG_PERIODS,
                'answer_timeout_s': 0.05})
    # the controller may meet the reference's first publications before discovery:
    # judge the tracking well after the reference's start
    start_s = probe.settle_tracking(2.0)
    assert probe.fault() == ''
    assert mean_spring_after(probe, start_s + 1.5, start_s + 2.0) == \
        pytest.approx(TRACK_NM, abs=3.0)

    # ---- spring limit: trip, cut in the same sample, reset once the torque is back
    probe.target_nm = 40.0
    fault = probe.wait_fault('spring torque')
    assert f'{LIMIT_NM:.1f} N·m limit' in fault
    # the diagnostics can overtake the spring samples still queued in this process
    assert probe.spin_until(lambda: any(abs(v) > LIMIT_NM for _, v in probe.spring), 30), \
        'no spring sample past the limit recorded'
    t, spring = series(probe.spring)
    over_ns = int(round(t[np.argmax(np.abs(spring) > LIMIT_NM)] * 1e9))
    assert probe.spin_until(lambda: any(s >= over_ns for s, _, _ in probe.raw_cmd), 30), \
        'no answer to the sample past the limit recorded'
    cut = [(s, v, e) for s, v, e in probe.raw_cmd if s >= over_ns]
    assert cut[0][0] == over_ns and cut[0][1] == 0.0 and cut[0][2] == 0.0, cut[:3]
    probe.target_nm = TRACK_NM
    probe.settle(0.5)
    assert all(e == 0.0 for e in probe.enabled_after(over_ns))  # held cut, nothing by itself
    # cut, the spring and the actuator's inertia ring on: a reset is refused while the
    # spring still swings past the limit, and succeeds once it has decayed
    for _ in range(100):
        answer = probe.reset()
        if answer.success:
            break
        assert 'spring torque' in answer.message, answer.message
        probe.settle(0.1)
    assert answer.success, answer.message
    reset_ns = probe.t_clock_ns
    print(f'spring limit: reset accepted {(reset_ns - over_ns) * 1e-9:.2f} s after the trip')
    assert_resumes(probe, reset_ns)

    # ---- watchdog: kill the controller, refused reset, restart it, reset, motion resumes
    graph.nodes['torque_controller'].kill()
    fault = probe.wait_fault('watchdog')
    refused = probe.reset()
    assert not refused.success and 'no valid motor command' in refused.message
    probe.settle(0.5)  # the plant runs on (answered at once, cut): still refused
    assert not probe.reset().success
    # counted on the bench's own stamps, from the dead controller's last command this
    # probe received to the first cut answer: the driver holds the output for
    # ``watchdog_periods`` missing answers and cuts the next sample (sooner if a last
    # command came too late). A SIGKILL can land between the writer's deliveries: the
    # driver may have received up to IN_FLIGHT commands more than this probe.
    last_command_ns = max(probe.commands)
    first_cut_ns = min(s for s, _, e in probe.raw_cmd if s > last_command_ns and e == 0.0)
    periods = round((first_cut_ns - last_command_ns) / 1e6)
    assert 1 <= periods <= WATCHDOG_PERIODS + 1 + IN_FLIGHT, periods
    print(f'watchdog: output cut {periods} periods after the last command')
    # cut, the spring and the actuator ring on (seen: -18 N·m a second after the cut); a
    # fresh controller stepping to 10 N·m from there peaked at 16-21 N·m and once tripped
    # this bench's lowered 25 N·m limit, against about 14 N·m from rest: restart it at rest
    assert probe.spin_until(lambda: len(probe.spring) > 50 and max(
        abs(v) for _, v in probe.spring[-50:]) < 2.0, 60), 'the spring never came to rest'
    graph.start_bench('torque_controller', ros_args(params_file=files['torque_controller']))
    assert probe.spin_until(lambda: probe.reset().success, timeout_s=60), \
        'reset never succeeded after the controller came back'
    assert_resumes(probe, probe.t_clock_ns)
    graph.check_alive()
    log = graph.nodes['hw_driver'].log()
    assert log.count('FAULT latched') == 2, log[-2000:]
