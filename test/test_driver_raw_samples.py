"""Issue 12.5, driver side: malformed raw samples and unknown channels, in a real process.

A lone ``hw_driver`` (realtime: no simulated time) gets raw samples from this test
process at 200 Hz.  First good ones that carry an 8th channel the contract does not
know; then samples without the ``pressure_a_v`` channel.  The driver must

* log the unknown channel once, at WARN, and go on;
* latch one fault that names the missing channel (not the first channel of the list);
* log the malformed samples throttled (a few lines for hundreds of samples), with the
  running count that ``/diagnostics`` shows too.
"""

from __future__ import annotations

import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState

from sea_experiments.graph import ros_args
from sea_msgs_py import contract, messages
from sea_msgs_py.node import CONTROL_QOS

GOOD = [0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0]
RATE_HZ = 200.0


class RawFeeder(Node):
    def __init__(self) -> None:
        super().__init__('raw_feeder')
        self.pub = self.create_publisher(JointState, contract.TOPIC_RAW_SENSORS, CONTROL_QOS)
        self.diag: list[dict[str, str]] = []
        self.create_subscription(DiagnosticArray, contract.TOPIC_DIAGNOSTICS, self._on_diag,
                                 CONTROL_QOS)
        self.k = 0

    def _on_diag(self, m: DiagnosticArray) -> None:
        for s in m.status:
            if s.name == 'sea/hw_driver':
                self.diag.append({kv.key: kv.value for kv in s.values})

    def feed(self, names: list[str], values: list[float], seconds: float) -> int:
        sent = 0
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.k += 1
            self.pub.publish(messages.make_joint_state(int(self.k * 1e9 / RATE_HZ), names,
                                                       position=values))
            sent += 1
            rclpy.spin_once(self, timeout_sec=1.0 / RATE_HZ)
        return sent


def test_malformed_samples_name_the_channel_and_are_throttled_unknown_logged_once(graph):
    rclpy.init()
    feeder = RawFeeder()
    try:
        driver = graph.start_bench('hw_driver', ros_args({'use_sim_time': False}))
        deadline = time.monotonic() + 60
        while feeder.pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            rclpy.spin_once(feeder, timeout_sec=0.1)
        assert feeder.pub.get_subscription_count() > 0, driver.log()[-2000:]
        channels = list(contract.RAW_SENSOR_CHANNELS)
        feeder.feed(channels + ['spare_adc_8'], GOOD + [1.0], 1.0)
        missing = contract.RAW_PRESSURE_A
        without = [c for c in channels if c != missing]
        values = [v for c, v in zip(channels, GOOD) if c != missing]
        malformed = feeder.feed(without, values, 2.5)
        assert malformed > 200
        end = time.monotonic() + 5
        while time.monotonic() < end and not (
                feeder.diag and int(feeder.diag[-1]['malformed_samples_total']) > 200):
            rclpy.spin_once(feeder, timeout_sec=0.1)
        d = feeder.diag[-1]
        assert d['state'] == 'FAULTED'
        assert d['fault'] == f"malformed raw sample: lacks channel '{missing}'"
        assert d['unknown_raw_channels'] == 'spare_adc_8'
        assert int(d['malformed_samples_total']) > 200

        log = driver.log()
        assert log.count('spare_adc_8') == 1, log[-3000:]
        lines = [ln for ln in log.splitlines()
                 if f"malformed raw sample: lacks channel '{missing}'" in ln
                 and 'malformed so far' in ln]
        assert 1 <= len(lines) <= 5, lines  # about one a second for 2.5 s, not one a sample
        assert log.count('FAULT latched') == 1
        assert f"FAULT latched: malformed raw sample: lacks channel '{missing}'" in log
        assert f"sensor {channels[0]} reads nan" not in log  # the wrong channel of issue 12
    finally:
        feeder.destroy_node()
        rclpy.shutdown()
