"""Issue 12.2: one command owner.  A real second publisher on ``/sea/motor/command``.

plant_sim (thesis_sim, fixed output), hw_driver and torque_controller run as separate
processes in lockstep, tracking 10 N·m.  This test process then publishes motor commands
of 40 N·m stamped 50 ms ahead (the takeover of issue 12, where 940 of 940 set points
were the intruder's and the spring went to 43 N·m).  Now:

* the driver names the second writer in one ERROR line and latches a fault: output cut;
* not one set point is the intruder's (the spring never goes past the 10 N·m it tracked);
* ``/diagnostics`` shows the writer and the refused commands;
* the reset is refused while the writer is on the graph, and succeeds once it is gone;
  motion resumes under the controller.

An impostor that takes the owner's node name (the graph cannot tell it from the owner)
and answers every sample the controller answers, with 40 N·m: two different commands
for one sample stamp are the driver's message-level proof of a second source.  The
fault latches within a few periods, the spring stays at its track, the reset is refused
while the impostor answers and succeeds once it has stopped.
"""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from bench_probe import series
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from test_driver_reset import TRACK_NM, ResetProbe, assert_resumes, mean_spring_after

from sea_experiments import bench
from sea_experiments.launch_bench import start_simulated_bench
from sea_msgs_py import contract, messages
from sea_msgs_py.node import CONTROL_QOS

INTRUDER_NM = 40.0
AHEAD_NS = 50_000_000


class OwnerProbe(ResetProbe):
    """The bench probe, with the driver's diagnostics values and a second writer."""

    def __init__(self) -> None:
        super().__init__()
        self.diag_values: list[dict[str, str]] = []
        self.intruder = None
        self.intruder_sent = 0
        self.impostor = None
        self.impostor_from_ns = -1
        self.create_subscription(WrenchStamped, contract.TOPIC_SPRING_WRENCH,
                                 self._impostor_answer, CONTROL_QOS)

    def _impostor_answer(self, m: WrenchStamped) -> None:
        stamp = messages.stamp_ns(m.header.stamp)
        if self.impostor is not None and stamp > self.impostor_from_ns:
            self.impostor.publish(messages.make_motor_command(stamp, INTRUDER_NM))
            self.intruder_sent += 1

    def _on_diag(self, m) -> None:
        super()._on_diag(m)
        for s in m.status:
            if s.name == 'sea/hw_driver':
                self.diag_values.append({kv.key: kv.value for kv in s.values})

    def _on_clock(self, msg) -> None:
        super()._on_clock(msg)
        if self.intruder is not None:
            stamp = self.t_clock_ns + AHEAD_NS
            self.intruder.publish(messages.make_motor_command(stamp, INTRUDER_NM))
            self.intruder_sent += 1


@pytest.fixture
def probe():
    rclpy.init()
    node = OwnerProbe()
    yield node
    node.destroy_node()
    rclpy.shutdown()


def _start_tracking(graph, probe) -> None:
    """The closed loop tracking TRACK_NM, checked before anything is injected."""
    plant = bench.bench_plant('thesis_sim', overrides={'output.mode': 'fixed'})
    start_simulated_bench(
        graph, plant, controller={'kp': 1.3, 'ki_per_s': 0.3, 'feedback': 'spring'},
        driver={'answer_timeout_s': 0.05})
    # the controller may meet the reference's first publications before discovery:
    # judge the tracking well after the reference's start
    start_s = probe.settle_tracking(2.0)
    assert probe.fault() == ''
    assert mean_spring_after(probe, start_s + 1.5, start_s + 2.0) == \
        pytest.approx(TRACK_NM, abs=3.0)


def test_second_writer_is_refused_and_logged_and_the_reset_waits_until_it_is_gone(
        graph, probe):
    _start_tracking(graph, probe)

    intruder_from_ns = probe.t_clock_ns
    probe.intruder = probe.create_publisher(JointState, contract.TOPIC_MOTOR_COMMAND,
                                            CONTROL_QOS)
    fault = probe.wait_fault('second writer')
    # named on the graph, or caught first by its conflicting commands: on an idle machine
    # the bench can pass the intruder's look-ahead stamp before its commands arrive
    assert '/bench_probe' in fault or 'second source' in fault, fault
    probe.settle(0.3)  # the plant runs on, cut, while the intruder keeps publishing
    assert probe.intruder_sent > 100
    refused = probe.reset()
    assert not refused.success and 'second writer' in refused.message, refused.message
    assert probe.spin_until(lambda: any(
        d.get('second_writers') == '/bench_probe'
        and int(d.get('commands_refused_second_writer', '0')) > 0
        for d in probe.diag_values), timeout_s=10), probe.diag_values[-1:]

    # no set point of the intruder's went out: the spring stayed at or below its track
    t, spring = series(probe.spring)
    after = t * 1e9 >= intruder_from_ns
    assert np.max(np.abs(spring[after])) < TRACK_NM + 5.0, np.max(np.abs(spring[after]))

    probe.destroy_publisher(probe.intruder)
    probe.intruder = None
    assert probe.spin_until(lambda: probe.reset().success, timeout_s=30), \
        'reset never succeeded after the second writer left'
    assert_resumes(probe, probe.t_clock_ns)
    graph.check_alive()
    log = graph.nodes['hw_driver'].log()
    assert log.count('second writer on /sea/motor/command: node /bench_probe') == 1, \
        log[-2000:]
    assert log.count('FAULT latched') == 1


def test_an_impostor_with_the_owners_name_is_caught_by_its_conflicting_commands(
        graph, probe):
    _start_tracking(graph, probe)

    impostor_node = Node('torque_controller')  # the owner's name: the graph check passes
    try:
        probe.impostor_from_ns = probe.t_clock_ns
        probe.impostor = impostor_node.create_publisher(
            JointState, contract.TOPIC_MOTOR_COMMAND, CONTROL_QOS)
        fault = probe.wait_fault('second source')
        assert 'two different motor commands' in fault, fault
        sent_at_fault = probe.intruder_sent
        probe.settle(0.3)
        refused = probe.reset()
        assert not refused.success and 'second source' in refused.message, refused.message
        assert probe.intruder_sent > sent_at_fault  # refused while it still answers
        t, spring = series(probe.spring)
        after = t * 1e9 >= probe.impostor_from_ns
        peak = float(np.max(np.abs(spring[after])))
        print(f'impostor: spring peak {peak:.2f} N·m after it started')
        assert peak < TRACK_NM + 5.0
        # it answers at the clamp (40 N·m is clipped to the current limit, 10 V); the
        # controller's 10 N·m track needs well under 1 V.  Its first answer may win a
        # sample before the owner's answer to that sample shows the conflict: at most a
        # few samples, then the cut.
        wins = [s for s, v, e in probe.raw_cmd
                if s > probe.impostor_from_ns and e == 1.0 and abs(v) > 9.9]
        print(f'impostor: {len(wins)} of its set points reached the amplifier')
        assert len(wins) <= 3, wins
        probe.impostor = None
    finally:
        impostor_node.destroy_node()
    assert probe.spin_until(lambda: probe.reset().success, timeout_s=30), \
        'reset never succeeded after the impostor stopped'
    assert_resumes(probe, probe.t_clock_ns)
    graph.check_alive()
    log = graph.nodes['hw_driver'].log()
    found = [ln for ln in log.splitlines()
             if '[hw_driver]: second writer on /sea/motor/command: two different' in ln]
    assert len(found) == 1, log[-2000:]  # at ERROR, once, not per conflict
    assert '[ERROR]' in found[0]
    assert log.count('FAULT latched') == 1
