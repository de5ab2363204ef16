"""``plant_sim`` node: the simulated bench, speaking the raw-channel interface.

It plays the hardware: it receives ``/sea/raw/command`` (amplifier set point
and enable) and publishes ``/sea/raw/sensors`` (encoder counts, transducer
volts), exactly as a DAQ bridge to the real bench would.  It also takes the
simulated-only physical inputs ``/sea/external_torque`` (the patient's torque
on the pendulum) and ``/sea/ground_reaction`` (stance forces), and publishes
the true state on ``/sea/plant/truth`` for verification.

Every plant parameter in force is declared as ``plant.<name>`` (read-only,
with its unit and range), so ``ros2 param get /plant_sim
plant.spring.stiffness_nm_per_rad`` shows the bench being simulated.

Clock modes
-----------
``lockstep``
    Publishes ``/clock`` and advances exactly one control period each time the
    driver's command for the current sample (same stamp) arrives:
    deterministic, as fast as the graph allows.  The other nodes run with
    ``use_sim_time``.  If no command arrives for ``kick_s`` of wall time the
    current sample is re-sent (discovery at start-up, a lost message).
``realtime``
    Samples on the wall clock like a DAQ: a dedicated thread sleeps to absolute
    deadlines ``t0 + k T`` (monotonic clock) and steps the plant with the
    latest raw command (zero-order hold).  Sample ``k`` is stamped
    ``t0_wall + k T`` (ROS/system time).  A late wake-up catches up (every due
    period is stepped and published); more than ``max_catch_up_periods`` behind,
    the older periods are stepped unpublished and counted as overruns, so the
    simulated time never runs slower than the wall clock
    (:mod:`sea_plant_sim.realtime`).  ``/diagnostics`` (``sea/plant_sim``, 1 Hz)
    shows the sample rate, late samples, overruns, and the sample -> raw command
    latency measured here at the hardware boundary (p50/p99/max, answers in time,
    late, missing).
"""

from __future__ import annotations

import ctypes
import os
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from sea_msgs_py import cdr, contract, messages
from sea_msgs_py.cli import node_help, wants_help
from sea_msgs_py.node import (
    CLOCK_QOS,
    CONTROL_QOS,
    DIAGNOSTICS_QOS,
    DescriptionPublisher,
    declare_parameters,
    read_validated_parameters,
    read_wrench,
    run_node,
)
from sea_msgs_py.params import ParamSchema, ParamSpec
from sea_msgs_py.stamped import StampedBuffer
from sea_plant_sim.params import SCHEMA as PLANT_SCHEMA
from sea_plant_sim.params import available_profiles, load_profile
from sea_plant_sim.plant import Plant
from sea_plant_sim.realtime import AnswerStats, DeadlineSchedule

PLANT_PREFIX = 'plant.'

# Read-only: the plant is built once from these (and so is every plant.<name>).
NODE_SCHEMA = ParamSchema([
    ParamSpec('profile', 'thesis_sim', 'plant profile: thesis_sim, as_built, thesis_bench, '
              'or a path to a profile YAML'),
    ParamSpec('overrides_file', '', 'optional YAML of plant-parameter overrides'),
    ParamSpec('clock_mode', 'lockstep', 'lockstep (publish /clock, one period per driver '
              'answer) or realtime (wall-clock timer)', choices=('lockstep', 'realtime')),
    contract.CONTROL_RATE_SPEC,
    ParamSpec('publish_truth', True, 'publish the true state on /sea/plant/truth'),
    ParamSpec('kick_s', 0.2, 'lockstep: re-send the current sample after this wall time '
              'without a command', unit='s', lower=0.0, exclusive_lower=True),
    ParamSpec('max_catch_up_periods', 5, 'realtime: most due periods published at one '
              'late wake-up; older ones are stepped unpublished (overruns)', unit='-',
              lower=1),
    ParamSpec('realtime_priority', 0, 'realtime: SCHED_FIFO priority of the sampling '
              'thread (0: normal scheduling; needs CAP_SYS_NICE or an rtprio limit)',
              unit='-', lower=0, upper=99),
    ParamSpec('cpu', -1, 'realtime: pin the process to this CPU (-1: any)', unit='-',
              lower=-1),
], read_only=True)


class PlantSimNode(Node):
    """ROS adapter of :class:`~sea_plant_sim.plant.Plant`."""

    def __init__(self) -> None:
        super().__init__('plant_sim', automatically_declare_parameters_from_overrides=True)
        values, plant_overrides = read_validated_parameters(
            self, NODE_SCHEMA, passthrough_prefixes=(PLANT_PREFIX,))
        overrides = {k[len(PLANT_PREFIX):]: v for k, v in plant_overrides.items()}
        if values['overrides_file']:
            import yaml

            with open(values['overrides_file'], encoding='utf-8') as fh:
                overrides = {**(yaml.safe_load(fh) or {}), **overrides}
        params = load_profile(values['profile'], overrides or None)
        # every plant parameter in force, described and read-only: plant.<name>
        declare_parameters(self, PLANT_SCHEMA, params.values, prefix=PLANT_PREFIX)
        self.period_ns = int(round(1e9 / values['control_rate_hz']))
        self.plant = Plant(params, control_period_s=self.period_ns * 1e-9)
        # compile the kernels now (numba), not on the first command: the driver
        # would otherwise see the sensors stall for seconds
        self.plant.step(0.0, False)
        self.plant.reset()
        self.lockstep = values['clock_mode'] == 'lockstep'
        self.publish_truth = values['publish_truth']
        self._kick_s = values['kick_s']
        self._setpoint_v = 0.0
        self._enable = False
        # the pendulum's inputs, published ahead by the sequencer: each step uses the
        # values stamped at or before its sample, as the offline runner does
        # (pushed by the executor thread, read by the sampling thread in realtime: locked)
        self._external_torque_nm = StampedBuffer()
        self._grf_horizontal_n = StampedBuffer()
        self._grf_vertical_n = StampedBuffer()
        self._inputs_lock = threading.Lock()
        self._t0_wall_ns = self.get_clock().now().nanoseconds  # realtime stamps: ROS time
        self._last_advance = time.monotonic()
        self._sample = self.plant.sample()

        self._raw_pub = self.create_publisher(JointState, contract.TOPIC_RAW_SENSORS,
                                              CONTROL_QOS)
        self._truth_pub = self.create_publisher(JointState, contract.TOPIC_PLANT_TRUTH,
                                                CONTROL_QOS)
        self._clock_pub = self.create_publisher(Clock, contract.TOPIC_CLOCK, CLOCK_QOS)
        # the per-period inputs taken as bytes, read by sea_msgs_py.cdr (1 µs, not rclpy's
        # 25-35 µs); another layout is read in full
        self.create_subscription(JointState, contract.TOPIC_RAW_COMMAND, self._on_command,
                                 CONTROL_QOS, raw=True)
        self.create_subscription(WrenchStamped, contract.TOPIC_EXTERNAL_TORQUE,
                                 self._on_external_torque, CONTROL_QOS, raw=True)
        self.create_subscription(WrenchStamped, contract.TOPIC_GROUND_REACTION,
                                 self._on_ground_reaction, CONTROL_QOS, raw=True)
        wall = RosClock(clock_type=ClockType.STEADY_TIME)
        self.schedule: DeadlineSchedule | None = None
        self.answers = AnswerStats(self.period_ns)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._sampling_error: BaseException | None = None
        if self.lockstep:
            self.create_timer(0.02, self._kick, clock=wall)
        else:
            self._max_catch_up = values['max_catch_up_periods']
            # the sampling thread's failure is raised in the executor, so the process ends
            self._sampling_failed = self.create_guard_condition(self._raise_sampling_error)
            self._rt_priority = values['realtime_priority']
            if values['cpu'] >= 0:
                os.sched_setaffinity(0, {values['cpu']})
            self._diag_pub = self.create_publisher(DiagnosticArray, contract.TOPIC_DIAGNOSTICS,
                                                   DIAGNOSTICS_QOS)
            self.create_timer(1.0, self._publish_diagnostics, clock=wall)
        DescriptionPublisher(self, contract.TOPIC_PLANT_DESCRIPTION).publish(
            {**params.to_dict(), 'clock_mode': values['clock_mode'],
             'control_rate_hz': values['control_rate_hz']})
        self.get_logger().info(
            f"profile {params.profile} ({values['clock_mode']}, "
            f"{values['control_rate_hz']:g} Hz), overrides {sorted(overrides)}")
        if self.lockstep:
            self._publish()
        else:
            # the executor thread hands the GIL over within 0.2 ms, not the default 5 ms
            sys.setswitchinterval(2e-4)
            self._thread = threading.Thread(target=self._sample_loop, name='sampling',
                                            daemon=True)
            self._thread.start()

    # --------------------------------------------------------------- time
    def _stamp_ns(self) -> int:
        if self.lockstep:
            return self.plant.sample_index * self.period_ns
        return self._t0_wall_ns + self.plant.sample_index * self.period_ns

    # ------------------------------------------------------ realtime sampling
    def _sample_loop(self) -> None:
        """The sampling thread; it ends quietly when rclpy shuts down under it.

        Any other failure ends the process (through the executor): a thread that died
        alone would leave a live node whose sensors have stopped.
        """
        try:
            self._sample_on_deadlines()
        except Exception as exc:  # noqa: BLE001 - a publish after shutdown ends the thread
            if not self._stop.is_set() and self.context.ok():
                self._sampling_error = exc
                self._sampling_failed.trigger()

    def _raise_sampling_error(self) -> None:
        raise RuntimeError('plant_sim: the sampling thread failed, the sensors stopped'
                           ) from self._sampling_error

    def _sample_on_deadlines(self) -> None:
        """Sample on absolute wall-clock deadlines."""
        _tighten_timer_slack()
        if self._rt_priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self._rt_priority))
            except OSError as exc:
                self.get_logger().warn(f'realtime_priority {self._rt_priority} refused '
                                       f'({exc}): normal scheduling')
        start_ns = time.monotonic_ns() + self.period_ns
        # sample k is stamped t0_wall + k T: the wall time of its monotonic deadline
        self._t0_wall_ns = time.time_ns() + (start_ns - time.monotonic_ns())
        self.schedule = schedule = DeadlineSchedule(self.period_ns, start_ns,
                                                    self._max_catch_up)
        while not self._stop.is_set():
            now = time.monotonic_ns()
            wait_ns = schedule.next_deadline_ns - now
            if wait_ns > 0:
                time.sleep(wait_ns * 1e-9)
                continue
            due = schedule.due(now)
            # sample j is the plant after j steps (sample 0: the initial state)
            index = due.first_index
            for _ in range(due.skipped):  # overrun: the physics keeps the wall clock's pace
                if index > 0:
                    self._step()
                index += 1
            for _ in range(due.published):
                if index > 0:
                    self._step()
                index += 1
                self._publish()
                self.answers.sent(self.plant.sample_index, time.monotonic_ns())
            # behind, this loop never sleeps: hand the GIL to the executor thread
            # (the raw commands) after every batch, or it starves and the set point
            # freezes
            time.sleep(0)

    def _step(self) -> None:
        stamp = self._stamp_ns()  # of the sample the step starts from
        with self._inputs_lock:
            external = self._external_torque_nm.at(stamp)
            grf_h, grf_v = self._grf_horizontal_n.at(stamp), self._grf_vertical_n.at(stamp)
        self._sample = self.plant.step(self._setpoint_v, self._enable,
                                       external_torque_nm=external, grf_horizontal_n=grf_h,
                                       grf_vertical_n=grf_v)

    def _publish_diagnostics(self) -> None:
        schedule = self.schedule
        if schedule is None:
            return
        now = time.monotonic_ns()
        values = {'samples': schedule.published, 'sample_rate_hz': schedule.rate_hz(now),
                  'samples_late': schedule.late, 'overruns': schedule.overruns,
                  'max_wakeup_lateness_ms': schedule.max_lateness_ns * 1e-6,
                  'sim_time_s': self.plant.sample_index * self.period_ns * 1e-9,
                  'wall_time_s': (now - schedule.start_ns) * 1e-9,
                  **self.answers.summary()}
        level, message = 'OK', 'sampling on the wall clock'
        if schedule.overruns:
            level, message = 'WARN', f'{schedule.overruns} overruns (samples dropped)'
        elif schedule.late:
            level, message = 'WARN', f'{schedule.late} samples published late'
        self._diag_pub.publish(messages.make_diagnostics(
            self.get_clock().now().nanoseconds, 'sea/plant_sim', level, message, values))

    def destroy_node(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        super().destroy_node()

    # --------------------------------------------------------- callbacks
    def _on_command(self, data: bytes) -> None:
        fast = cdr.decode_joint_state(data, contract.RAW_COMMAND_RECORD_CHANNELS,
                                      len(contract.RAW_COMMAND_RECORD_CHANNELS))
        if fast is not None:  # the driver's layout
            stamp, (setpoint_v, enable, _) = fast[0], fast[1]
        else:  # any other: the channels by name
            msg = deserialize_message(data, JointState)
            try:
                setpoint_v, enable = messages.read_raw(msg, contract.RAW_COMMAND_CHANNELS)
            except ValueError as exc:
                self.get_logger().error(f'bad raw command: {exc}')
                return
            stamp = messages.stamp_ns(msg.header.stamp)
        self._setpoint_v, self._enable = setpoint_v, enable > 0.5
        if self.lockstep:
            if stamp == self._stamp_ns():
                self._advance()
        else:
            index, rest = divmod(stamp - self._t0_wall_ns, self.period_ns)
            if rest == 0:
                self.answers.answer(index, time.monotonic_ns())

    def _on_external_torque(self, data: bytes) -> None:
        stamp, _, torque = read_wrench(data)  # the sequencer's frame: the fast path
        with self._inputs_lock:
            self._external_torque_nm.push(stamp, torque[2])

    def _on_ground_reaction(self, data: bytes) -> None:
        stamp, force, _ = read_wrench(data)
        with self._inputs_lock:
            self._grf_horizontal_n.push(stamp, force[0])
            self._grf_vertical_n.push(stamp, force[1])

    def _kick(self) -> None:
        if time.monotonic() - self._last_advance > self._kick_s:
            self._publish()
            self._last_advance = time.monotonic()

    # ------------------------------------------------------------ stepping
    def _advance(self) -> None:
        self._step()
        self._last_advance = time.monotonic()
        self._publish()

    def _publish(self) -> None:
        """One period's samples, handed to rclpy as CDR bytes (:mod:`sea_msgs_py.cdr`).

        Only the thread that publishes samples (the executor's in lockstep, the sampling
        thread in realtime) calls this.
        """
        stamp = self._stamp_ns()
        if self.lockstep:
            self._clock_pub.publish(cdr.encode_clock(stamp))
        self._raw_pub.publish(cdr.encode_joint_state(stamp, contract.RAW_SENSOR_CHANNELS,
                                                    self._sample))
        if self.publish_truth:
            self._truth_pub.publish(cdr.encode_joint_state(
                stamp, contract.PLANT_TRUTH_NAMES, self.plant.truth_vector().tolist()))


def _tighten_timer_slack() -> None:
    """Wake-ups within 1 µs of the deadline instead of Linux's default 50 µs slack."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(29, 1000, 0, 0, 0)  # PR_SET_TIMERSLACK, ns, this thread
    except (OSError, AttributeError):
        pass  # not Linux: the default slack


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run sea_plant_sim plant_sim``."""
    if wants_help(args):
        sys.stdout.write(node_help(
            'sea_plant_sim', 'plant_sim', __doc__, NODE_SCHEMA,
            epilog='plant profiles: ' + ', '.join(available_profiles())
            + '; every plant parameter is also declared as plant.<name> (read-only)'))
        return 0
    return run_node(PlantSimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
