"""An in-test rclpy node that plays a reference against a lockstep bench and records it."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from sea_msgs_py import contract, messages
from sea_msgs_py.node import CONTROL_QOS, make_executor


class BenchProbe(Node):
    """Publishes ``reference(t)`` ahead of the /clock ticks (by stamp); records topics."""

    def __init__(self, reference: Callable[[float], float], period_s: float = 1e-3,
                 lookahead_periods: int = 200) -> None:
        super().__init__('bench_probe')
        self.reference = reference
        self.period_ns = int(round(period_s * 1e9))
        self.lookahead = lookahead_periods
        self.published_ns = -1
        self.reference_start_ns = -1
        self.t_clock_ns = -1
        self.spring: list[tuple[int, float]] = []
        self.load_cell: list[tuple[int, float]] = []
        self.pressure_a: list[tuple[int, float]] = []
        self.pressure_b: list[tuple[int, float]] = []
        self.raw_cmd: list[tuple[int, float, float]] = []
        self.current: list[tuple[int, float]] = []
        self.refs: list[tuple[int, float]] = []
        self.driver_status: list[tuple[int, str, str]] = []
        # (monotonic ns, message, references received) of the controller's diagnostics
        self.controller_status: list[tuple[int, str, str]] = []
        # the nodes' executor: the probe takes every contract message and must keep up
        # with the bench, or its references (ahead by ``lookahead``) run out
        self._executor = make_executor()
        self._executor.add_node(self)
        self._pub = self.create_publisher(WrenchStamped, contract.TOPIC_TORQUE_REFERENCE,
                                          CONTROL_QOS)
        self.create_subscription(Clock, contract.TOPIC_CLOCK, self._on_clock,
                                 QoSProfile(depth=1))
        self.create_subscription(WrenchStamped, contract.TOPIC_SPRING_WRENCH,
                                 lambda m: self.spring.append(self._torque(m)), CONTROL_QOS)
        self.create_subscription(WrenchStamped, contract.TOPIC_LOAD_CELL_WRENCH,
                                 lambda m: self.load_cell.append(self._torque(m)), CONTROL_QOS)
        self.create_subscription(FluidPressure, contract.TOPIC_PRESSURE_A,
                                 lambda m: self.pressure_a.append(self._pressure(m)),
                                 CONTROL_QOS)
        self.create_subscription(FluidPressure, contract.TOPIC_PRESSURE_B,
                                 lambda m: self.pressure_b.append(self._pressure(m)),
                                 CONTROL_QOS)
        self.create_subscription(JointState, contract.TOPIC_RAW_COMMAND, self._on_raw_cmd,
                                 CONTROL_QOS)
        self.create_subscription(JointState, contract.TOPIC_MOTOR_CURRENT,
                                 lambda m: self.current.append(
                                     (messages.stamp_ns(m.header.stamp), m.effort[0])),
                                 CONTROL_QOS)
        self.create_subscription(DiagnosticArray, contract.TOPIC_DIAGNOSTICS, self._on_diag,
                                 CONTROL_QOS)

    @staticmethod
    def _torque(m: WrenchStamped) -> tuple[int, float]:
        return messages.stamp_ns(m.header.stamp), m.wrench.torque.z

    @staticmethod
    def _pressure(m: FluidPressure) -> tuple[int, float]:
        return messages.stamp_ns(m.header.stamp), m.fluid_pressure

    def _on_clock(self, msg: Clock) -> None:
        now = messages.stamp_ns(msg.clock)
        if now <= self.t_clock_ns:
            return
        self.t_clock_ns = now
        # publish ahead, like the sequencer: the controller uses each value at its stamp
        if self.published_ns < 0:
            self.published_ns = now
            self.reference_start_ns = now
        while self.published_ns < now + self.lookahead * self.period_ns:
            self.published_ns += self.period_ns
            value = float(self.reference(self.published_ns * 1e-9))
            self.refs.append((self.published_ns, value))
            self._pub.publish(messages.make_torque(self.published_ns, value))

    def _on_raw_cmd(self, m: JointState) -> None:
        setpoint, enable = messages.read_raw(m, contract.RAW_COMMAND_CHANNELS)
        self.raw_cmd.append((messages.stamp_ns(m.header.stamp), setpoint, enable))

    def _on_diag(self, m: DiagnosticArray) -> None:
        for s in m.status:
            values = {kv.key: kv.value for kv in s.values}
            if s.name == 'sea/hw_driver':
                self.driver_status.append((time.monotonic_ns(), s.message,
                                           values.get('fault', '')))
            elif s.name == 'sea/torque_controller':
                self.controller_status.append((time.monotonic_ns(), s.message,
                                               values.get('references_received', '')))

    def destroy_node(self) -> None:
        self._executor.shutdown()
        super().destroy_node()

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self._executor.spin_once(timeout_sec=0.01)
            if predicate():
                return True
        return predicate()

    @property
    def sim_time_s(self) -> float:
        return max(self.t_clock_ns, 0) * 1e-9


def series(pairs) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, value) arrays, sorted and de-duplicated by stamp."""
    if not pairs:
        return np.zeros(0), np.zeros(0)
    d = dict(pairs)
    t = np.array(sorted(d))
    return t * 1e-9, np.array([d[k] for k in t])
