"""``torque_controller`` node: a thin ROS adapter around :class:`TorqueController`.

Subscribes the fed-back torque in use (``/sea/spring/wrench`` or
``/sea/load_cell/wrench``), the reference and, only in patient-in-control
mode with gravity compensation, the joint states; on every
fed-back sample it runs one control period with the latest reference stamped
at or before the sample, and publishes ``/sea/motor/command`` stamped with the
sample's stamp (the driver matches commands to samples by stamp): lockstep
runs are deterministic.
Mode, law, feedback, gains and filters can be changed at run time
(``ros2 param set``), bumplessly; the drive constants (``gear_ratio``,
``transmission_ratio``, ``output_limit_nm``) and ``control_rate_hz`` are
read-only.  ``ros2 param describe`` shows each parameter's unit, range and flag.
"""

from __future__ import annotations

import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from sea_controller.law import CONTROLLER_SCHEMA, TorqueController
from sea_msgs_py import cdr, contract, messages
from sea_msgs_py.cli import node_help, wants_help
from sea_msgs_py.node import (
    CONTROL_QOS,
    DIAGNOSTICS_QOS,
    DescriptionPublisher,
    on_parameter_change,
    read_validated_parameters,
    read_wrench,
    run_node,
)
from sea_msgs_py.params import ParamSchema, ParamSpec
from sea_msgs_py.stamped import StampedBuffer


def _torque_of(data: bytes, frame_id: str) -> tuple[int, float]:
    """``(stamp_ns, torque about z)`` of a WrenchStamped taken as bytes (:func:`read_wrench`)."""
    stamp, _, torque = read_wrench(data, frame_id)
    return stamp, torque[2]

NODE_SCHEMA = ParamSchema([
    *CONTROLLER_SCHEMA,
    ParamSpec('enabled', True, 'publish motor commands (false: silent, e.g. while an open-loop '
              'experiment drives the motor directly)'),
])


class TorqueControllerNode(Node):
    """ROS adapter of the torque controller."""

    def __init__(self) -> None:
        super().__init__('torque_controller',
                         automatically_declare_parameters_from_overrides=True)
        values, _ = read_validated_parameters(self, NODE_SCHEMA)
        self.enabled = values.pop('enabled')
        self.law = TorqueController(values)
        self._references = StampedBuffer()
        self._output_angle_rad = 0.0
        self._last_stamp_ns: int | None = None
        self._updates = 0
        self._references_received = 0
        self._cmd_pub = self.create_publisher(JointState, contract.TOPIC_MOTOR_COMMAND,
                                              CONTROL_QOS)
        self._diag_pub = self.create_publisher(
            DiagnosticArray, contract.TOPIC_DIAGNOSTICS, DIAGNOSTICS_QOS)
        # per-period inputs taken as bytes, read by sea_msgs_py.cdr (_torque_of)
        self.create_subscription(WrenchStamped, contract.TOPIC_TORQUE_REFERENCE,
                                 self._on_reference, CONTROL_QOS, raw=True)
        # only the inputs the law in force reads: every subscription costs one
        # executor pass per control period (see docs/real-bench.md)
        self._feedback_sub = None
        self._feedback_source = ''
        self._joints_sub = None
        self._subscribe_inputs()
        self._description = DescriptionPublisher(self, contract.TOPIC_CONTROLLER_DESCRIPTION)
        self._describe()
        on_parameter_change(self, NODE_SCHEMA, self._reconfigure)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f"law {values['law']} kp={values['kp']} ki={values['ki_per_s']}/s "
            f"mode {values['mode']} feedback {values['feedback']}")

    # ------------------------------------------------------------ callbacks
    def _on_reference(self, data: bytes) -> None:
        self._references.push(*_torque_of(data, contract.FRAME_OUTPUT))
        self._references_received += 1

    def _on_joint_states(self, msg: JointState) -> None:
        angle = messages.joint_values(msg, 'position').get(contract.JOINT_OUTPUT)
        if angle is not None:
            self._output_angle_rad = angle

    def _subscribe_inputs(self) -> None:
        """Subscribe the fed-back torque in use, and the joints if the mode reads them."""
        cfg = self.law.config
        source = cfg['feedback']
        if source != self._feedback_source:
            if self._feedback_sub is not None:
                self.destroy_subscription(self._feedback_sub)
            topic, frame = {'spring': (contract.TOPIC_SPRING_WRENCH, contract.FRAME_SPRING),
                            'load_cell': (contract.TOPIC_LOAD_CELL_WRENCH,
                                          contract.FRAME_LOAD_CELL)}[source]
            self._feedback_sub = self.create_subscription(
                WrenchStamped, topic,
                lambda data: self._on_feedback(source, *_torque_of(data, frame)),
                CONTROL_QOS, raw=True)
            self._feedback_source = source
        needs_joints = cfg['mode'] == 'patient_in_control' and cfg['gravity_compensation']
        if needs_joints and self._joints_sub is None:
            self._joints_sub = self.create_subscription(
                JointState, contract.TOPIC_JOINT_STATES, self._on_joint_states, CONTROL_QOS)
        elif not needs_joints and self._joints_sub is not None:
            self.destroy_subscription(self._joints_sub)
            self._joints_sub = None

    def _describe(self) -> None:
        self._description.publish({**self.law.config, 'enabled': self.enabled})

    def _on_feedback(self, source: str, stamp: int, torque_nm: float) -> None:
        if source != self.law.config['feedback'] or not self.enabled:
            return
        if self._last_stamp_ns is not None and stamp <= self._last_stamp_ns:
            if stamp == self._last_stamp_ns:  # a re-sent sample: answer it again
                self._publish_command(stamp, self.law.last_command_nm)
            return
        if self._last_stamp_ns is None:
            dt_s = 1.0 / self.law.config['control_rate_hz']
        else:
            dt_s = (stamp - self._last_stamp_ns) * 1e-9
        self._last_stamp_ns = stamp
        command = self.law.update(self._references.at(stamp), torque_nm, dt_s,
                                  self._output_angle_rad)
        self._updates += 1
        self._publish_command(stamp, command)

    def _publish_command(self, stamp: int, command_nm: float) -> None:
        # CDR bytes as make_motor_command's message would serialise: 1 µs, not 10
        self._cmd_pub.publish(cdr.encode_motor_command(stamp, command_nm))

    def _reconfigure(self, changes: dict[str, Any]) -> None:
        """Apply validated run-time changes (a ParameterError refuses them)."""
        enabled = changes.pop('enabled', None)
        if changes:
            self.law.configure(**changes)
            self._subscribe_inputs()
        if enabled is not None and enabled != self.enabled:
            self.enabled = enabled
            if enabled:  # resume from rest: no stale integrator from before the pause
                self.law.reset()
                self._last_stamp_ns = None
        self.get_logger().info(f'reconfigured (bumpless): {changes} enabled={self.enabled}')
        self._describe()

    def _publish_diagnostics(self) -> None:
        st = self.law.state
        cfg = self.law.config
        level = 'WARN' if st.saturated else 'OK'
        message = 'command saturated' if st.saturated else 'running'
        if self._updates == 0:
            level, message = 'WARN', 'no feedback received yet'
        elif self.enabled and self._references_received == 0:
            # e.g. restarted while the reference source has not discovered it yet: the
            # loop holds 0 N·m until the first reference arrives
            level, message = 'WARN', 'no reference received yet: holding 0 N·m'
        stamp = self.get_clock().now().nanoseconds
        self._diag_pub.publish(messages.make_diagnostics(
            stamp, 'sea/torque_controller', level, message,
            {'mode': cfg['mode'], 'law': cfg['law'], 'feedback': cfg['feedback'],
             'kp': cfg['kp'], 'ki_per_s': cfg['ki_per_s'], 'kd_s': cfg['kd_s'],
             'reference_nm': st.reference_nm, 'integrator_nm': st.integrator_nm,
             'command_pump_nm': st.command_pump_nm, 'updates': self._updates,
             'references_received': self._references_received}))


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run sea_controller torque_controller``."""
    if wants_help(args):
        sys.stdout.write(node_help('sea_controller', 'torque_controller', __doc__, NODE_SCHEMA))
        return 0
    return run_node(TorqueControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
