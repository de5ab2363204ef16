"""``hw_driver`` node: a thin ROS adapter around :class:`DriverCore`.

Raw side: subscribes ``/sea/raw/sensors`` (one sample per control period,
from ``plant_sim`` or a DAQ bridge) and answers every sample with exactly one
``/sea/raw/command`` carrying the amplifier set point and enable, stamped
with the sample's stamp.

Contract side: publishes the calibrated joint states, spring and load-cell
wrenches, line pressures and motor current of each sample, and turns
``/sea/motor/command`` into the answer: a command answers the sample waiting
for one; a command that arrives while no sample waits is kept for the sample
with its stamp (an open-loop sequencer publishes one period ahead).
If the controller does not answer a
sample within ``answer_timeout_s`` (wall clock), the driver answers itself
(holding the last output) and counts a missed period; after
``watchdog_periods`` samples without a valid command the output is cut and a
fault latched.

The lifecycle (INACTIVE, ACTIVE, FAULTED: :class:`~sea_hw_driver.core.DriverState`,
``docs/driver.md``) lives in the core.  While FAULTED every sample is answered at
once with the cut output, and the controller's commands are still read: they are
the evidence that it is alive, which ``/sea/driver/reset`` (std_srvs/Trigger)
needs besides every fault condition having cleared.  Each latched fault is logged
once at ERROR; ``/diagnostics`` (1 Hz of wall time) shows the state, the fault and
what still blocks a reset.

All parameters are read-only once the driver runs (``ros2 param describe``
shows each one's unit and range): a calibration or a safety limit cannot be
changed under a running bench.
"""

from __future__ import annotations

import json
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from sea_hw_driver.core import (
    DRIVER_SCHEMA,
    Actuation,
    DriverCore,
    DriverState,
    Measurement,
    read_raw_sample,
)
from sea_hw_driver.owner import UNKNOWN_NODE, CommandClaim
from sea_hw_driver.timing import RealtimeDriver, Send
from sea_msgs_py import cdr, contract, messages
from sea_msgs_py.cli import node_help, wants_help
from sea_msgs_py.node import (
    CONTROL_QOS,
    DIAGNOSTICS_QOS,
    EVENTS_QOS,
    DescriptionPublisher,
    read_validated_parameters,
    run_node,
)
from sea_msgs_py.params import ParamSchema, ParamSpec
from sea_msgs_py.stamped import StampedBuffer

# Every driver parameter is read-only: the calibration, the limits and the timeouts are
# fixed while the driver runs (a new calibration needs a restart).
NODE_SCHEMA = ParamSchema([
    *DRIVER_SCHEMA,
    ParamSpec('answer_timeout_s', 0.25, 'wall time the driver waits for the controller '
              'before answering a raw sample itself (a missed period); generous, so a '
              'loaded machine does not turn a slow answer into a held output', unit='s',
              lower=0.0, exclusive_lower=True),
    ParamSpec('sensor_timeout_s', 2.0, 'wall time without any raw sample before the '
              'sensors count as stale (fault)', unit='s', lower=0.0, exclusive_lower=True),
    ParamSpec('command_owner', 'torque_controller', 'node that owns /sea/motor/command '
              "(name, or /namespace/name): only its commands are applied while it is "
              'enabled; no command is stamped ahead of the newest sample'),
    ParamSpec('open_loop_owner', 'sequencer', 'node that may command the motor (and stamp '
              'ahead) in a declared open-loop run: while the owner is disabled or absent'),
    ParamSpec('graph_check_s', 0.1, 'wall-time period of the check for second writers on '
              '/sea/motor/command', unit='s', lower=0.0, exclusive_lower=True),
], read_only=True)


DEADLINE_PERIOD_REALTIME_S = 0.005
"""Period of the driver's deadline check in realtime mode (wall clock), s."""


class HardwareDriverNode(Node):
    """ROS adapter of the bench driver."""

    def __init__(self) -> None:
        super().__init__('hw_driver', automatically_declare_parameters_from_overrides=True)
        values, _ = read_validated_parameters(self, NODE_SCHEMA)
        self.core = DriverCore({k: v for k, v in values.items() if k in DRIVER_SCHEMA})
        self._answer_timeout_s = values['answer_timeout_s']
        self._sensor_timeout_s = values['sensor_timeout_s']
        self._pending_ns: int | None = None
        self._pending_since = 0.0
        self._answered: tuple[int, Actuation] | None = None
        self._early = StampedBuffer()  # commands that came before their sample
        self._last_sample_wall = time.monotonic()
        self.missed_total = 0
        # realtime on the wall clock unless the bench is simulated in lockstep (sim time)
        self.realtime = not self.get_parameter('use_sim_time').value
        self.rt = RealtimeDriver(self.core)
        self.claim = CommandClaim(values['command_owner'], values['open_loop_owner'])
        self._latest_sample_ns: int | None = None
        self._writers_matched = -1
        self._writers_settled = False
        self.malformed_total = 0
        self._unknown_logged: set[str] = set()

        pub = self.create_publisher
        self._raw_pub = pub(JointState, contract.TOPIC_RAW_COMMAND, CONTROL_QOS)
        self._joint_pub = pub(JointState, contract.TOPIC_JOINT_STATES, CONTROL_QOS)
        self._spring_pub = pub(WrenchStamped, contract.TOPIC_SPRING_WRENCH, CONTROL_QOS)
        self._load_cell_pub = pub(WrenchStamped, contract.TOPIC_LOAD_CELL_WRENCH,
                                  CONTROL_QOS)
        self._pa_pub = pub(FluidPressure, contract.TOPIC_PRESSURE_A, CONTROL_QOS)
        self._pb_pub = pub(FluidPressure, contract.TOPIC_PRESSURE_B, CONTROL_QOS)
        self._current_pub = pub(JointState, contract.TOPIC_MOTOR_CURRENT, CONTROL_QOS)
        self._diag_pub = pub(DiagnosticArray, contract.TOPIC_DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._publish = [p.publish for p in (self._joint_pub, self._spring_pub,
                                             self._load_cell_pub, self._pa_pub, self._pb_pub,
                                             self._current_pub)]
        self._raw_names = list(contract.RAW_SENSOR_CHANNELS)
        # taken as bytes and read by sea_msgs_py.cdr (1 µs, not rclpy's 25-35 µs for a
        # message object); a sample or command of another layout is read in full
        self.create_subscription(JointState, contract.TOPIC_RAW_SENSORS, self._on_raw,
                                 CONTROL_QOS, raw=True)
        self._command_sub = self.create_subscription(
            JointState, contract.TOPIC_MOTOR_COMMAND, self._on_command, CONTROL_QOS, raw=True)
        self.create_subscription(String, contract.TOPIC_CONTROLLER_DESCRIPTION,
                                 self._on_controller_description, EVENTS_QOS)
        self.create_service(Trigger, contract.SERVICE_DRIVER_RESET, self._on_reset)
        DescriptionPublisher(self, contract.TOPIC_DRIVER_DESCRIPTION).publish(values)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        # realtime: the 5 ms resolution of the wall-time watchdog (20 ms by default);
        # lockstep has only the answer and sensor timeouts (0.25 s, 2 s) to watch, and
        # a 200 Hz timer costs an executor pass every 5 ms (docs/real-bench.md)
        deadline_period_s = (DEADLINE_PERIOD_REALTIME_S if self.realtime else max(
            DEADLINE_PERIOD_REALTIME_S,
            min(self._answer_timeout_s, self._sensor_timeout_s) / 5.0))
        self.create_timer(deadline_period_s, self._check_deadlines, clock=wall)
        self.create_timer(1.0, self._publish_diagnostics, clock=wall)
        self.create_timer(values['graph_check_s'], self._check_writers, clock=wall)

    # ------------------------------------------------------------ raw side
    def _on_raw(self, data: bytes) -> None:
        fast = cdr.decode_joint_state(data, contract.RAW_SENSOR_CHANNELS, len(self._raw_names))
        if fast is not None:  # the contract's channels in its order
            stamp, raw, problem = fast[0], list(fast[1]), None
        else:
            msg = deserialize_message(data, JointState)
            stamp = messages.stamp_ns(msg.header.stamp)
            raw, problem = self._parse_sample(msg)
        now = time.monotonic()
        self._last_sample_wall = now
        if self._latest_sample_ns is None or stamp > self._latest_sample_ns:
            self._latest_sample_ns = stamp
        if self.realtime:
            self._on_raw_realtime(raw, problem, stamp, now)
        else:
            self._on_raw_lockstep(raw, problem, stamp)
        self._report_faults()

    def _parse_sample(self, msg: JointState) -> tuple[list[float], str | None]:
        """The sample's values by channel name; a malformed one is logged (throttled)."""
        names, values = msg.name, msg.position
        if names == self._raw_names and len(values) >= len(names):
            return list(values[:len(names)]), None  # the contract's order: no lookup
        raw, problem, unknown = read_raw_sample(names, values)
        new_unknown = set(unknown) - self._unknown_logged
        if new_unknown:  # once per name: a DAQ bridge that sends more than the contract
            self._unknown_logged |= new_unknown
            self.get_logger().warn('raw sample has channels the driver does not know, '
                                   'ignored: ' + ', '.join(sorted(new_unknown)))
        if problem is not None:
            self.malformed_total += 1
            self.get_logger().error(f'{problem} ({self.malformed_total} malformed so far)',
                                    throttle_duration_sec=1.0)
        return raw, problem

    def _on_raw_lockstep(self, raw: list[float], problem: str | None, stamp: int) -> None:
        """Lockstep: every sample gets exactly one answer with its stamp; the bench waits."""
        if self._answered is not None and stamp == self._answered[0]:
            self._send(stamp, self._answered[1])  # a re-sent sample: same answer
            return
        if stamp == self._pending_ns:
            return
        if self._pending_ns is not None:  # the previous sample was never answered
            self.missed_total += 1
            self._send(self._pending_ns, self.core.missed_period())
        self._publish_measurement(stamp, self.core.process_sample(raw, stamp * 1e-9, problem))
        if self._early.has(stamp):  # commanded ahead (open loop): apply, or observe
            self._send(stamp, self.core.command(self._early.at(stamp)))
        elif self.core.state is DriverState.FAULTED:
            self._send(stamp, self.core.missed_period())  # cut, at once: no waiting
        else:
            self._pending_ns = stamp
            self._pending_since = time.monotonic()

    def _on_raw_realtime(self, raw: list[float], problem: str | None, stamp: int,
                         now: float) -> None:
        """Realtime: the bench samples on its own clock and holds the last set point."""
        if self.core.command_overdue(now):
            self._drain_commands()
        send = self.rt.on_sample(raw, stamp, now, problem)
        if self.core.last is not None:
            self._publish_measurement(stamp, self.core.last)
        self._send_answer(send)

    def _on_command(self, data: bytes) -> None:
        fast = cdr.decode_motor_command(data)
        if fast is not None:  # the controller's and the sequencer's layout
            stamp, torque = fast
        else:
            msg = deserialize_message(data, JointState)
            try:
                torque = messages.read_motor_command(msg)
            except ValueError as exc:
                self.get_logger().error(f'bad motor command: {exc}',
                                        throttle_duration_sec=1.0)
                return
            stamp = messages.stamp_ns(msg.header.stamp)
        ahead = self._latest_sample_ns is None or stamp > self._latest_sample_ns
        if self.claim.observe(stamp, torque, ahead):  # message-level second source
            if self.claim.conflict is not None:
                self.get_logger().error(f'second writer on {contract.TOPIC_MOTOR_COMMAND}: '
                                        f'{self.claim.conflict}; every command is refused '
                                        'until the commands agree again')
            self.core.owner_condition(self.claim.second_writer())
            self._report_faults()
        if not self.claim.accepts(ahead):
            self.get_logger().warn(f'motor command refused: {self.claim.last_refusal} '
                                   f'({self.claim.refused_total} refused so far)',
                                   throttle_duration_sec=1.0)
            return
        if self.realtime:
            self._on_command_realtime(stamp, torque)
        else:
            self._on_command_lockstep(stamp, torque)
        self._report_faults()

    def _on_command_lockstep(self, stamp: int, torque: float) -> None:
        pending = self._pending_ns
        if pending is not None and stamp <= pending:  # the answer to the waiting sample
            self._send(pending, self.core.command(torque))
        elif self._answered is not None and stamp <= self._answered[0]:
            # for a sample already answered: while FAULTED it is the evidence that the
            # controller is alive (observed, never applied); otherwise a stale re-send
            if self.core.state is DriverState.FAULTED:
                self.core.command(torque)
        else:  # stamped for a sample still to come (a sequencer driving open loop, ahead)
            self._early.push(stamp, torque)
            if pending is not None and self._early.has(pending):
                self._send(pending, self.core.command(self._early.at(pending)))

    def _on_command_realtime(self, stamp: int, torque: float) -> None:
        self._send_answer(self.rt.on_command(stamp, torque, time.monotonic()))

    def _drain_commands(self) -> None:
        """Process the commands already delivered but not yet handed to a callback.

        Before the wall-time watchdog blames the controller: when this process was
        itself held up (CPU load), its executor may run a timer or a raw sample before
        the commands waiting in its own queue.
        """
        sub = self._command_sub
        for _ in range(1000):
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                return
            self._on_command(taken[0])

    def _send_answer(self, send: Send | None) -> None:
        if send is not None:
            self._send(send.stamp_ns, send.actuation, send.delay_periods)

    def _send(self, stamp: int, actuation: Actuation, delay_periods: int = 0) -> None:
        if actuation.saturated:
            self.get_logger().warn(
                f'motor command clipped to {actuation.motor_torque_nm:.4g} N·m '
                f'({actuation.current_a:.3g} A, {actuation.setpoint_v:.3g} V): current limit '
                f'or restart ramp ({self.core.saturated_total} clipped so far)',
                throttle_duration_sec=5.0)
        self._raw_pub.publish(cdr.encode_joint_state(
            stamp, contract.RAW_COMMAND_RECORD_CHANNELS,
            (actuation.setpoint_v, 1.0 if actuation.enable else 0.0, float(delay_periods))))
        self._answered = (stamp, actuation)
        if stamp == self._pending_ns:
            self._pending_ns = None

    def _report_faults(self) -> None:
        """Every latched fault at ERROR, once, with its reason."""
        for reason in self.core.take_new_faults():
            self.get_logger().error(f'FAULT latched: {reason} -> output cut (0 V, '
                                    'amplifier disabled) until /sea/driver/reset')

    def _check_deadlines(self) -> None:
        now = time.monotonic()
        if self.realtime:
            if self.core.command_overdue(now):
                self._drain_commands()
            self._send_answer(self.rt.on_timer(now))  # the wall-time watchdog cuts at once
            self._report_faults()
        if (self._pending_ns is not None
                and now - self._pending_since > self._answer_timeout_s):
            self.missed_total += 1
            self.get_logger().warn(f'no command for the sample at {self._pending_ns * 1e-9:.3f} s '
                                   f'within {self._answer_timeout_s:g} s: output held',
                                   throttle_duration_sec=5.0)
            self._send(self._pending_ns, self.core.missed_period())
        age_s = now - self._last_sample_wall
        if self.core.last is not None and age_s > self._sensor_timeout_s:
            self.core.sensors_stale(age_s)  # re-stated while it lasts: a reset stays refused
            self._report_faults()

    # ----------------------------------------------------------- the claim
    def _on_controller_description(self, msg: String) -> None:
        try:
            enabled = json.loads(msg.data).get('enabled')
        except (ValueError, AttributeError):
            return
        if isinstance(enabled, bool):
            self.claim.owner_described(enabled)

    def _check_writers(self) -> None:
        """Second writers on the command topic: logged once each, a fault while present.

        The graph query costs milliseconds of this process's time on a loaded machine,
        so it runs only when the number of matched writers changed, or while the last
        answer was not settled (an endpoint still unnamed, or not all of them listed);
        the matched count costs about a microsecond.
        """
        count = self._command_sub.get_publisher_count()
        if count == self._writers_matched and self._writers_settled:
            return
        writers = [(e.node_name, e.node_namespace) for e in
                   self.get_publishers_info_by_topic(contract.TOPIC_MOTOR_COMMAND)]
        self._writers_matched = count
        self._writers_settled = (len(writers) == count
                                 and all(n != UNKNOWN_NODE for n, _ in writers))
        for name in self.claim.update_graph(writers, time.monotonic()):
            self.get_logger().error(f'second writer on {contract.TOPIC_MOTOR_COMMAND}: '
                                    f'node {name} is not the command owner '
                                    f'({self.claim.command_owner}) nor the open-loop owner '
                                    f'({self.claim.open_loop_owner}); its commands and all '
                                    'others are refused while it publishes')
        self.core.owner_condition(self.claim.second_writer())
        self._report_faults()

    # -------------------------------------------------------- contract side
    def _publish_measurement(self, stamp: int, m: Measurement) -> None:
        """The six contract topics of one sample, handed to rclpy as CDR bytes.

        Packed by :mod:`sea_msgs_py.cdr` (about 1 µs each) instead of converted from
        message objects by rclpy (7-15 µs each): seven publications a period
        (``docs/real-bench.md``, sixth round).
        """
        publish = self._publish
        publish[0](cdr.encode_joint_state(
            stamp, contract.JOINT_NAMES,
            (m.motor_angle_rad, m.actuator_angle_rad, m.output_angle_rad),
            (m.motor_velocity_rad_s, m.actuator_velocity_rad_s, m.output_velocity_rad_s),
            (self.core.last_actuation.motor_torque_nm, m.spring_torque_nm,
             m.load_cell_torque_nm)))
        publish[1](cdr.encode_torque(stamp, m.spring_torque_nm, contract.FRAME_SPRING))
        publish[2](cdr.encode_torque(stamp, m.load_cell_torque_nm, contract.FRAME_LOAD_CELL,
                                     (0.0, m.load_cell_force_n, 0.0)))
        publish[3](cdr.encode_fluid_pressure(stamp, m.pressure_a_pa, 0.0, 'line_a'))
        publish[4](cdr.encode_fluid_pressure(stamp, m.pressure_b_pa, 0.0, 'line_b'))
        publish[5](cdr.encode_joint_state(stamp, (contract.JOINT_MOTOR,), (), (),
                                          (m.motor_current_a,)))

    # --------------------------------------------------------------- admin
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        response.success, response.message = self.core.reset()
        if response.success:
            self.get_logger().info(f'reset: {response.message}')
        else:
            self.get_logger().warn(f'reset refused: {response.message}')
        return response

    def _publish_diagnostics(self) -> None:
        core = self.core
        m = core.last
        level = 'OK' if core.fault is None else 'ERROR'
        message = {DriverState.ACTIVE: 'running',
                   DriverState.INACTIVE: 'inactive: output cut until the first motor command',
                   }.get(core.state, f'FAULT: {core.fault}')
        if m is None and core.fault is None:
            level, message = 'WARN', 'no raw sample received yet'
        values = {'state': core.state.value, 'fault': core.fault or '',
                  'reset_blocked_by': '; '.join(core.conditions()) if core.fault else '',
                  'samples': core.samples,
                  'periods_without_command': core.periods_without_command,
                  'missed_periods_total': self.missed_total,
                  'faults_total': core.faults_total,
                  'commands_observed_faulted': core.commands_observed_faulted,
                  'saturated_total': core.saturated_total,
                  'malformed_samples_total': self.malformed_total,
                  'unknown_raw_channels': ', '.join(sorted(self._unknown_logged)),
                  'timing': 'realtime' if self.realtime else 'lockstep',
                  'command_owner': self.claim.command_owner,
                  'command_mode': self.claim.mode,
                  'second_writers': ', '.join(self.claim.foreign),
                  'command_conflict': self.claim.conflict or '',
                  'command_conflicts_total': self.claim.conflicts_total,
                  'unnamed_writers_tolerated': self.claim.unknown_tolerated,
                  'second_writers_seen': ', '.join(sorted(self.claim.seen_foreign)),
                  'commands_refused_total': self.claim.refused_total,
                  'commands_refused_ahead': self.claim.refused_ahead,
                  'commands_refused_second_writer': self.claim.refused_second_writer,
                  'last_refusal': self.claim.last_refusal,
                  'setpoint_v': core.last_actuation.setpoint_v,
                  'enable': core.last_actuation.enable}
        if self.realtime:
            a = self.rt.answers
            values.update(answered_in_time=a.in_time, answered_late=a.late,
                          answers_missed=a.missed, answers_stale=a.stale,
                          max_answer_delay_periods=a.max_delay_periods,
                          answered_in_time_share=a.answered_share(),
                          command_age_ms=core.command_age_s * 1e3)
        if m is not None:
            values.update(spring_torque_nm=m.spring_torque_nm,
                          load_cell_torque_nm=m.load_cell_torque_nm,
                          pressure_a_pa=m.pressure_a_pa, pressure_b_pa=m.pressure_b_pa,
                          motor_current_a=m.motor_current_a)
        self._diag_pub.publish(messages.make_diagnostics(
            self.get_clock().now().nanoseconds, 'sea/hw_driver', level, message, values))


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run sea_hw_driver hw_driver``."""
    if wants_help(args):
        sys.stdout.write(node_help('sea_hw_driver', 'hw_driver', __doc__, NODE_SCHEMA))
        return 0
    return run_node(HardwareDriverNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
