"""The topics a run bag holds, with their message classes (no rclpy).

Every contract topic at full rate, the raw channels, the plant truth, the
diagnostics and the clock; the latched description topics; the run events
are written by the recorder itself.
"""

from __future__ import annotations

import zlib

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from sea_msgs_py import contract

RECORDED = {
    contract.TOPIC_TORQUE_REFERENCE: WrenchStamped,
    contract.TOPIC_MOTOR_COMMAND: JointState,
    contract.TOPIC_JOINT_STATES: JointState,
    contract.TOPIC_SPRING_WRENCH: WrenchStamped,
    contract.TOPIC_LOAD_CELL_WRENCH: WrenchStamped,
    contract.TOPIC_PRESSURE_A: FluidPressure,
    contract.TOPIC_PRESSURE_B: FluidPressure,
    contract.TOPIC_MOTOR_CURRENT: JointState,
    contract.TOPIC_DIAGNOSTICS: DiagnosticArray,
    contract.TOPIC_EXTERNAL_TORQUE: WrenchStamped,
    contract.TOPIC_GROUND_REACTION: WrenchStamped,
    contract.TOPIC_PLANT_TRUTH: JointState,
    contract.TOPIC_RAW_SENSORS: JointState,
    contract.TOPIC_RAW_COMMAND: JointState,
    contract.TOPIC_CLOCK: Clock,
}
"""Streamed topics and their message classes (written as received, raw CDR)."""

LATCHED = (contract.TOPIC_PLANT_DESCRIPTION, contract.TOPIC_DRIVER_DESCRIPTION,
           contract.TOPIC_CONTROLLER_DESCRIPTION)
"""Latched JSON descriptions of the configuration in force."""


def text_crc(text: str) -> int:
    """CRC-32 of a description's text: how recorder and sequencer compare what they hold."""
    return zlib.crc32(text.encode('utf-8'))
