"""Issue 9.1: the driver on the wall clock, in real processes.

plant_sim (``clock_mode: realtime``, 250 Hz, fixed output), hw_driver and
torque_controller run as separate processes without simulated time; this test process
publishes a constant 5 N·m reference to a gentle proportional loop and listens.  On a
loaded 2-core machine answers are often late: they must be applied and counted, never
a fault, and every answer on ``/sea/raw/command`` must carry its delay, so the bag says
which command acted when.
"""

from __future__ import annotations

import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from sea_experiments import bench
from sea_experiments.launch_bench import start_simulated_bench
from sea_hw_driver.timing import applied_schedule
from sea_msgs_py import contract, messages
from sea_msgs_py.node import CONTROL_QOS

RATE_HZ = 250.0
RUN_S = 8.0
REFERENCE_NM = 5.0
# The semantics, not the speed, are tested here: on a 2-core machine shared with other
# jobs (load average 13 seen) answers came up to 124 periods (0.5 s) late, and the
# default 20 ms wall-time watchdog rightly trips within seconds.  Its trip is tested in
# src/sea_hw_driver/test/test_realtime.py; the timing figures belong to the benchmark.
LOADED_MACHINE_WATCHDOG = {'watchdog_timeout_s': 2.0, 'watchdog_periods': 500}


class RealtimeProbe(Node):
    def __init__(self) -> None:
        super().__init__('realtime_probe')
        self.samples: list[int] = []
        self.answers: list[tuple[int, float, float, float]] = []
        self.spring: list[float] = []
        self.diag: list[dict[str, str]] = []
        self.ref_pub = self.create_publisher(WrenchStamped, contract.TOPIC_TORQUE_REFERENCE,
                                             CONTROL_QOS)
        self.create_subscription(JointState, contract.TOPIC_RAW_SENSORS, self._on_sample,
                                 CONTROL_QOS)
        self.create_subscription(JointState, contract.TOPIC_RAW_COMMAND, self._on_answer,
                                 CONTROL_QOS)
        self.create_subscription(WrenchStamped, contract.TOPIC_SPRING_WRENCH,
                                 lambda m: self.spring.append(messages.read_torque(m)),
                                 CONTROL_QOS)
        self.create_subscription(DiagnosticArray, contract.TOPIC_DIAGNOSTICS, self._on_diag,
                                 CONTROL_QOS)

    def _on_sample(self, m: JointState) -> None:
        self.samples.append(messages.stamp_ns(m.header.stamp))

    def _on_answer(self, m: JointState) -> None:
        v, e, d = messages.read_raw(m, contract.RAW_COMMAND_RECORD_CHANNELS)
        self.answers.append((messages.stamp_ns(m.header.stamp), v, e, d))

    def _on_diag(self, m: DiagnosticArray) -> None:
        for s in m.status:
            if s.name == 'sea/hw_driver':
                self.diag.append({kv.key: kv.value for kv in s.values})

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self, timeout_sec=0.01)


def test_realtime_driver_applies_late_answers_without_fault_and_records_their_delay(graph):
    rclpy.init()
    probe = RealtimeProbe()
    try:
        plant = bench.bench_plant('thesis_sim', overrides={'output.mode': 'fixed'})
        start_simulated_bench(graph, plant, clock_mode='realtime', control_rate_hz=RATE_HZ,
                              controller={'kp': 0.05, 'ki_per_s': 0.0, 'feedback': 'spring'},
                              # the glitch limits are per period: 3 rad/ms at 1 kHz
                              driver={'max_motor_encoder_step_rad': 3.0 * 1000 / RATE_HZ,
                                      'max_encoder_step_rad': 0.5 * 1000 / RATE_HZ,
                                      **LOADED_MACHINE_WATCHDOG})
        deadline = time.monotonic() + 120
        while not probe.answers and time.monotonic() < deadline:  # discovery, start-up
            probe.ref_pub.publish(messages.make_torque(0, REFERENCE_NM))
            probe.spin_for(0.2)
        assert probe.answers, 'the driver never answered'
        probe.ref_pub.publish(messages.make_torque(0, REFERENCE_NM))
        first = len(probe.samples)
        t0 = time.monotonic()
        probe.spin_for(RUN_S)
        wall_rate = (len(probe.samples) - first) / (time.monotonic() - t0)
        probe.spin_for(1.2)  # one more diagnostics message
        graph.check_alive()

        d = probe.diag[-1]
        print(d)
        assert d['timing'] == 'realtime'
        assert d['state'] == 'ACTIVE' and d['fault'] == '', {k: d[k] for k in sorted(d)}
        assert int(d['faults_total']) == 0
        in_time, late = int(d['answered_in_time']), int(d['answered_late'])
        missed = int(d['answers_missed'])
        answered = (in_time + late) / (in_time + late + missed)
        print(f'realtime {RATE_HZ:g} Hz: {wall_rate:.1f} samples per wall second seen; '
              f'in time {in_time}, late '
              f'{late} (max {d["max_answer_delay_periods"]} periods), missed {missed}, '
              f'answered {100 * answered:.2f} %, in time '
              f'{100 * float(d["answered_in_time_share"]):.1f} %')
        assert answered >= 0.99
        # a gentle loop (kp 0.05: loop gain 1), whatever the delays: it pulls, stays bounded
        assert 0.5 < np.mean(probe.spring[-int(RATE_HZ):]) < REFERENCE_NM

        # every answer carries its delay; they agree with the counts
        delays = np.array([a[3] for a in probe.answers])
        assert set(np.unique(delays)) <= set(range(0, 1 + int(d['max_answer_delay_periods'])))
        # the recorded answers give one set point per sample period, enabled throughout
        stamps = [a[0] for a in probe.answers]
        _, enable = applied_schedule(probe.samples, stamps, delays.astype(int),
                                     [a[1] for a in probe.answers],
                                     [a[2] for a in probe.answers])
        assert enable[first:].min() == 1.0
    finally:
        probe.destroy_node()
        rclpy.shutdown()
