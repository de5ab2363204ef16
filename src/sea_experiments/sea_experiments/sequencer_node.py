"""``sequencer`` node: run one named experiment against whatever bench is up.

``ros2 run sea_experiments sequencer --ros-args -p experiment:=NAME [-p KEY:=VALUE ...]``

Every parameter that is not one of the node's own (:data:`NODE_SCHEMA`) is an
experiment parameter (amplitudes, frequencies, repetitions, durations ...) and
is validated by the experiment's builder: unknown or invalid values are
refused with a one-line message.

The run is :class:`sea_experiments.sequencer.Sequencer` (phases, timeouts, the
plan played by :class:`sea_experiments.player.PlanPlayer`); this node feeds it
what the graph shows and carries out its actions: it publishes the inputs
``lookahead_periods`` ahead, stamped with their samples (deterministic however late
it runs), the run events and the log lines, calls the controller's and the
driver's services, and starts the ``bag_recorder``
(:class:`sea_bag.recorder_process.RecorderProcess`).  Exit status 0 only for a
completed run; the last stdout line is JSON with the status, the reason and the
bag's path (plus ``end_ns``, the first sample after the run, and what the recorder
last reported durable).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Mapping
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.srv import SetParameters
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from sea_bag.errors import BagError
from sea_bag.recorded_topics import LATCHED, text_crc
from sea_bag.recorder_process import RecorderProcess
from sea_bag.run_metadata import EVENT_PROGRESS, EVENT_RUN_END, STATUS_COMPLETED
from sea_bag.writer import STORAGES
from sea_experiments.experiments import EXPERIMENTS, build_plan
from sea_experiments.graph import ExecutableNotFoundError, find_executable
from sea_experiments.player import PlanInputs
from sea_experiments.sequencer import (
    RECORDER_LOST,
    Action,
    BenchView,
    RecorderHealth,
    Sequencer,
    Step,
    Timeouts,
)
from sea_msgs_py import cdr, contract, messages
from sea_msgs_py.cli import node_help, wants_help
from sea_msgs_py.node import CONTROL_QOS, EVENTS_QOS, builtin, run_node_own_signals
from sea_msgs_py.params import ParamSchema, ParamSpec

_POSITIVE = dict(lower=0.0, exclusive_lower=True)
NODE_SCHEMA = ParamSchema([
    ParamSpec('experiment', '', 'name of the experiment to run'),
    ParamSpec('bag_dir', 'bags', 'directory for the run bags'),
    ParamSpec('storage', 'mcap', 'bag storage: ' + ', '.join(STORAGES) + ' (mcap: zstd chunks)',
              choices=tuple(STORAGES)),
    ParamSpec('record', True, 'record the run into a bag'),
    ParamSpec('controller_node', 'torque_controller', 'name of the torque controller node'),
    ParamSpec('bench_timeout_s', 30.0, 'wall time to wait for the bench, s', **_POSITIVE),
    ParamSpec('discovery_s', 3.0, 'wall time to discover the bench before concluding that '
              'it has no controller (open loop) or no simulated plant (realtime), s',
              **_POSITIVE),
    ParamSpec('recorder_match_timeout_s', 10.0, 'wall time to wait for the recorder to be '
              'matched on every input topic, s', **_POSITIVE),
    ParamSpec('configure_timeout_s', 10.0, 'wall time for the controller and the driver to '
              'take the settings, s', **_POSITIVE),
    ParamSpec('recorder_stall_s', 1.0, 'abort the run (recorder lost) when the recorder '
              'sends no heartbeat, or writes nothing while the bench runs, for this long, s',
              **_POSITIVE),
    ParamSpec('recorder_close_timeout_s', 90.0, 'wall time for the recorder to drain the '
              "run's data and close the bag before it is interrupted, s", **_POSITIVE),
    ParamSpec('control_rate_hz', contract.CONTROL_RATE_HZ_DEFAULT,
              'benches that do not announce their rate (the hardware): control rate, Hz',
              lower=1.0),
    ParamSpec('lookahead_periods', 900, 'publish inputs this many control periods ahead '
              '(consumers use them at their stamps: deterministic however late this '
              'node runs, up to that many periods late)', lower=1,
              upper=contract.QOS_DEPTH_CONTROL - 10),
    ParamSpec('duration_s', 0.0, 'stop after this much run time, s (0 = whole plan)',
              lower=0.0),
])


def _set_parameters(values: Mapping[str, Any]) -> SetParameters.Request:
    return SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                             for k, v in values.items()])


class SequencerNode(Node):
    """ROS adapter of :class:`~sea_experiments.sequencer.Sequencer`."""

    def __init__(self) -> None:
        super().__init__('sequencer', automatically_declare_parameters_from_overrides=True)
        given = {n: p.value for n, p in self.get_parameters_by_prefix('').items()
                 if not builtin(n)}
        o = self.options = NODE_SCHEMA.resolve({k: v for k, v in given.items()
                                                if k in NODE_SCHEMA})
        if not o['experiment']:
            raise ValueError("parameter 'experiment': required, one of "
                             + ', '.join(sorted(EXPERIMENTS)))
        plan = build_plan(o['experiment'], {k: v for k, v in given.items()
                                            if k not in NODE_SCHEMA})
        lockstep = bool(self.get_parameter('use_sim_time').value)
        self.core = Sequencer(
            plan, control_rate_hz=o['control_rate_hz'], duration_s=o['duration_s'],
            lookahead_periods=o['lookahead_periods'], record=o['record'], lockstep=lockstep,
            timeouts=Timeouts(o['bench_timeout_s'], o['discovery_s'],
                              o['recorder_match_timeout_s'], o['configure_timeout_s'],
                              o['recorder_stall_s']),
            now_s=time.monotonic())
        self.recorder: RecorderProcess | None = None
        self._futures: list = []
        self._reset_future = None
        self._reset_answer: tuple[bool, str] | None = None
        pub = self.create_publisher
        self._ref_pub = pub(WrenchStamped, contract.TOPIC_TORQUE_REFERENCE, CONTROL_QOS)
        self._cmd_pub = pub(JointState, contract.TOPIC_MOTOR_COMMAND, CONTROL_QOS)
        self._ext_pub = pub(WrenchStamped, contract.TOPIC_EXTERNAL_TORQUE, CONTROL_QOS)
        self._grf_pub = pub(WrenchStamped, contract.TOPIC_GROUND_REACTION, CONTROL_QOS)
        self._event_pub = pub(String, contract.TOPIC_EXPERIMENT_EVENT, EVENTS_QOS)
        # CRC of the newest description per topic received (the bench's nodes)
        self._described: dict[str, int] = {}
        for topic in LATCHED:
            self.create_subscription(String, topic, self._description_cb(topic), EVENTS_QOS)
        self.create_subscription(JointState, contract.TOPIC_JOINT_STATES, self._on_joints,
                                 QoSProfile(depth=1))  # only the newest angle matters
        self.create_subscription(messages.DiagnosticArray, contract.TOPIC_DIAGNOSTICS,
                                 self._on_diagnostics, CONTROL_QOS)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        if lockstep:  # depth 1: always act on the newest tick
            self.create_subscription(Clock, contract.TOPIC_CLOCK, self._on_clock,
                                     QoSProfile(depth=1))
        else:
            self.create_timer(1.0 / o['control_rate_hz'], self._on_wall_tick, clock=steady)
        self._param_client = self.create_client(
            SetParameters, f"/{o['controller_node']}/set_parameters")
        self._reset_client = self.create_client(Trigger, contract.SERVICE_DRIVER_RESET)
        self.create_timer(0.1, self._supervise, clock=steady)
        self.get_logger().info(
            f'experiment {plan.name}: {len(plan.segments)} segments, {plan.duration_s:.1f} s, '
            f'{plan.control}, output {plan.output_mode}')

    # ----------------------------------------------------------- observations
    def _description_cb(self, topic: str):
        def callback(msg: String) -> None:
            self._described[topic] = text_crc(msg.data)
            try:
                self.core.on_description(topic, json.loads(msg.data))
            except json.JSONDecodeError:
                self.get_logger().warn(f'unreadable description on {topic}')
        return callback

    def _on_joints(self, msg: JointState) -> None:
        self.core.on_measurement(messages.joint_values(msg, 'position').get(
            contract.JOINT_OUTPUT))

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name == 'sea/hw_driver':
                self.core.on_driver_fault({kv.key: kv.value for kv in status.values}
                                          .get('fault', ''))

    def _on_clock(self, msg: Clock) -> None:
        self._apply(self.core.tick(messages.stamp_ns(msg.clock)))

    def _on_wall_tick(self) -> None:
        self._apply(self.core.tick(self.get_clock().now().nanoseconds))

    def _supervise(self) -> None:
        if self.core.finished:
            return
        answers = None
        if all(f.done() for f in self._futures):
            answers = tuple(r.reason for f in self._futures
                            for r in f.result().results if not r.successful)
        if self._reset_future is not None and self._reset_future.done():
            # the answer's success field, not only that an answer came back
            result = self._reset_future.result()
            self._reset_answer = (bool(result.success), str(result.message))
            self._reset_future = None
        self._apply(self.core.supervise(time.monotonic(), BenchView(
            self._param_client.service_is_ready(),
            self.count_publishers(contract.TOPIC_PLANT_DESCRIPTION) > 0,
            self._match_counts(), answers, self._reset_answer, self._recorder_health())))

    def _recorder_health(self) -> RecorderHealth | None:
        rec = self.recorder
        if rec is None or rec.process is None:
            return None
        alive = rec.alive()
        recorded = all(rec.latched_crc.get(t) == crc for t, crc in self._described.items())
        return RecorderHealth(alive, None if alive else rec.process.returncode,
                              rec.heartbeat_s, rec.written, recorded)

    def _match_counts(self) -> dict[str, int]:
        """Subscriptions matched by the publishers whose messages the bag must hold."""
        pubs = {'event': self._event_pub,
                'input': self._ref_pub if self.core.closed_loop else self._cmd_pub}
        if self.core.plan.output_mode == 'pendulum':
            pubs.update(external=self._ext_pub, grf=self._grf_pub)
        return {name: pub.get_subscription_count() for name, pub in pubs.items()}

    # ---------------------------------------------------------------- actions
    def _apply(self, step: Step) -> None:
        log = self.get_logger()
        for text in step.warnings:
            log.warn(text)
        if step.inputs is not None:
            self._publish(step.inputs)
        for event in step.events:
            if event.kind != EVENT_PROGRESS:
                self._event_pub.publish(String(data=json.dumps(event.to_message(),
                                                               default=str)))
            if event.kind == EVENT_RUN_END and event['status'] != STATUS_COMPLETED:
                log.error(event.text)  # (rclpy: one severity per call site)
            elif event.text:
                log.info(event.text)
        for action in step.actions:
            if action is Action.START_RECORDER:
                before = self._match_counts()
                o = self.options
                try:  # before the controller is touched
                    self.recorder = RecorderProcess(
                        find_executable('sea_bag', 'bag_recorder'), bag_dir=o['bag_dir'],
                        experiment=self.core.plan.name, storage=o['storage'],
                        use_sim_time=self.core.lockstep,
                        # the recorder must have discovered the nodes we have
                        expect_topics=sorted(self._described))
                    log.info(f'recording into {self.recorder.start(self.core.metadata())}')
                except (BagError, ExecutableNotFoundError) as exc:
                    self._apply(self.core.recorder_failed(str(exc)))
                    return
                self.core.recorder_started(time.monotonic(), before)
            elif action is Action.CONFIGURE:
                if self._param_client.service_is_ready() or self.core.closed_loop:
                    self._futures.append(self._param_client.call_async(
                        _set_parameters(self.core.settings())))
            elif action is Action.RESET_DRIVER:
                if self._reset_client.service_is_ready():
                    self._reset_future = self._reset_client.call_async(Trigger.Request())
                else:
                    self._reset_answer = (
                        False, f'service {contract.SERVICE_DRIVER_RESET} not available')
            elif action is Action.RESTORE_CONTROLLER and self._param_client.service_is_ready():
                self._param_client.call_async(_set_parameters({'enabled': True}))

    def _publish(self, inputs: PlanInputs) -> None:
        """Publish the plan's inputs, each stamped with the sample it is for."""
        closed, pendulum = self.core.closed_loop, self.core.plan.output_mode == 'pendulum'
        # CDR bytes (sea_msgs_py.cdr), as the make_* messages would serialise: a plan
        # publishes one to three messages a period, ahead of the bench
        torque = cdr.encode_torque
        stamps = inputs.stamps_ns.tolist()
        if closed:
            for stamp, ref in zip(stamps, inputs.reference_nm.tolist(), strict=True):
                self._ref_pub.publish(torque(stamp, ref))
        else:
            for stamp, cmd in zip(stamps, inputs.motor_command_nm.tolist(), strict=True):
                self._cmd_pub.publish(cdr.encode_motor_command(stamp, cmd))
        if pendulum:
            for stamp, ext, h, v in zip(stamps, inputs.external_torque_nm.tolist(),
                                        inputs.grf_horizontal_n.tolist(),
                                        inputs.grf_vertical_n.tolist(), strict=True):
                self._ext_pub.publish(torque(stamp, ext))
                self._grf_pub.publish(torque(stamp, 0.0, force_n=(h, v, 0.0)))

    def abort(self, reason: str) -> None:
        """Stop the run (Ctrl-C): zero the inputs, close the bag as aborted."""
        self._apply(self.core.abort(reason))


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run sea_experiments sequencer``."""
    if wants_help(args):
        from sea_experiments.cli import catalogue

        sys.stdout.write(node_help(
            'sea_experiments', 'sequencer', __doc__, NODE_SCHEMA,
            epilog='Every other -p NAME:=VALUE is a parameter of the experiment.\n\n'
            + catalogue(profiles=False)))
        return 0
    return run_node_own_signals(SequencerNode, _sequence, args)


def _sequence(node: SequencerNode, executor: Executor, interrupted: list[str]) -> int:
    """Spin the sequencer through its plan (aborted by a signal), print its result."""
    import rclpy

    while rclpy.ok() and not node.core.finished:
        executor.spin_once(timeout_sec=0.05)
        if interrupted:
            node.abort(f'interrupted by {interrupted[0]}')
    # let the last publications and the controller re-enable go out
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
    bag = None
    if node.recorder is not None:
        # a lost (stalled) recorder gets 2 s to close what it has, then is killed
        lost = (node.core.reason or '').startswith(RECORDER_LOST)
        node.recorder.wait(2.0 if lost else node.options['recorder_close_timeout_s'])
        bag = node.recorder.bag_path
        node.get_logger().info(f'bag closed: {bag}')
    status, reason = node.core.status, node.core.reason
    result = {'status': status, 'reason': reason, 'bag': bag}
    if node.recorder is not None:  # what the recorder last reported durable
        result['recorder'] = {'written': node.recorder.written,
                              'flushed_ns': node.recorder.flushed_ns}
    if node.core.last_tick_ns is not None:
        result['end_ns'] = node.core.last_tick_ns + node.core.period_ns
    print(json.dumps(result), flush=True)
    return 0 if status == STATUS_COMPLETED else 1


if __name__ == '__main__':
    raise SystemExit(main())
