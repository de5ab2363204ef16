"""The ``sequencer`` node's run as a pure state machine (no ROS, no processes).

:class:`Sequencer` holds what the node has seen of the bench (descriptions,
measurements, the driver's fault) and decides, at each supervision step and each
control tick, what happens next.  The node (:mod:`sea_experiments.sequencer_node`)
only feeds it observations and carries out its :class:`Action` s.

Phases (:class:`Phase`)
-----------------------
1. ``WAIT_BENCH``: until the driver measures, has described itself and has
   reported its state on ``/diagnostics`` (1 Hz: until then a latched fault would go
   unseen and unreset, and the plan would start into a cut output), the
   controller is up and described (open loop: or not discovered within
   :attr:`Timeouts.discovery_s`), and a simulated plant has described itself (always
   in lockstep, where the simulated ``/clock`` is the plant's; otherwise when a plant
   description is published, or none was discovered within :attr:`Timeouts.discovery_s`).
   Then the control rate is known (the plant's, else the node's) and the run's
   :class:`~sea_experiments.player.PlanPlayer` and metadata are made.
2. ``WAIT_RECORDER`` (when recording): the recorder is started (``START_RECORDER``)
   before the controller is touched; the phase ends once every publisher whose
   messages the bag must hold is matched by it (or after
   :attr:`Timeouts.recorder_match_s`, with a warning).
3. ``CONFIGURING``: ``CONFIGURE`` sends the plan's controller settings (open loop:
   silences the controller); ``RESET_DRIVER`` resets a latched driver fault: in open
   loop at once, in closed loop once the controller has answered and describes the
   settings, i.e. runs (the driver accepts a reset only while valid commands arrive,
   and a controller restarted after a watchdog fault needs a moment to send its
   first; reset before that, the run aborted on the refusal).  The phase ends once
   every request is answered without a refusal and, in closed loop, the controller's
   description shows the settings; that description is the controller configuration
   in force recorded with the plan start.  A reset the driver refuses (its ``success``
   field false, or no reset service) aborts the run with the driver's message; after
   an accepted reset the plan waits until the driver reports the fault cleared.
4. ``RUNNING``: each tick plays the plan (:class:`PlanPlayer`): inputs ahead, segment
   and progress events, the end (completed, driver fault, pendulum out of range).
5. ``DONE``: ``RESTORE_CONTROLLER`` re-enables a controller an open-loop run silenced.

Recorder supervision
--------------------
From the moment the recorder is started until the run ends, every supervision step
gets a :class:`RecorderHealth` (the process is alive, the wall time of its last
heartbeat, its count of messages written).  A dead recorder, a heartbeat older than
:attr:`Timeouts.recorder_stall_s`, or a write count that has not moved for that long
while the bench clock advanced aborts the run at once with the reason
``recorder lost: ...`` (:data:`RECORDER_LOST`): a run whose data is not being kept
must not go on driving the motor.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from sea_bag.run_metadata import (
    CLOCK_LOCKSTEP,
    CLOCK_REALTIME,
    RUNNER_GRAPH,
    STATUS_ABORTED,
    RunMetadata,
)
from sea_experiments.player import PlanInputs, PlanPlayer, RunEvent, run_metadata
from sea_msgs_py import contract

PLANT, DRIVER, CONTROLLER = (contract.TOPIC_PLANT_DESCRIPTION,
                             contract.TOPIC_DRIVER_DESCRIPTION,
                             contract.TOPIC_CONTROLLER_DESCRIPTION)
RECORDER_LOST = 'recorder lost'
"""Start of the abort reason when the recorder dies or stalls."""


class Phase(enum.Enum):
    WAIT_BENCH = 'waiting for the bench'
    WAIT_RECORDER = 'waiting for the recorder'
    CONFIGURING = 'configuring the controller'
    RUNNING = 'running'
    DONE = 'done'


class Action(enum.Enum):
    START_RECORDER = 'start the recorder with metadata()'
    CONFIGURE = 'send settings() to the controller'
    RESET_DRIVER = "reset the driver's latched fault"
    RESTORE_CONTROLLER = 're-enable the controller the open-loop run silenced'


@dataclass(frozen=True)
class Timeouts:
    """Wall-time limits of the phases, s (parameters of the node)."""

    bench_s: float = 30.0
    discovery_s: float = 3.0
    recorder_match_s: float = 10.0
    configure_s: float = 10.0
    recorder_stall_s: float = 1.0


@dataclass(frozen=True)
class RecorderHealth:
    """What the node knows of its recorder process at a supervision step.

    Attributes
    ----------
    alive
        The process is running.
    exit_status
        Its exit status once it has ended (None while alive).
    heartbeat_s
        Wall time of its last heartbeat line (None before the first).
    written
        Messages written into the bag, as of that heartbeat.
    descriptions_recorded
        The bag holds the newest description the sequencer has of every bench node
        (the recorder's heartbeat names what it received; the plan's configuration must
        be in the bag before the plan starts).
    """

    alive: bool
    exit_status: int | None = None
    heartbeat_s: float | None = None
    written: int = 0
    descriptions_recorded: bool = True


@dataclass(frozen=True)
class BenchView:
    """What the node sees of the graph at a supervision step.

    Attributes
    ----------
    controller_present
        The controller's parameter service is up.
    plant_announced
        Someone publishes a plant description (a simulated bench).
    matched
        Subscriptions matched, per publisher whose messages the bag must hold.
    answers
        Once every configuration request is answered: the refusals (empty: all
        accepted); None while some are pending.
    reset
        The driver's answer to a fault reset, ``(success, message)``; None while it
        is pending or when none was asked.
    recorder
        The recorder's health once it was started (None: not recording).
    """

    controller_present: bool = False
    plant_announced: bool = False
    matched: Mapping[str, int] = field(default_factory=dict)
    answers: tuple[str, ...] | None = None
    reset: tuple[bool, str] | None = None
    recorder: RecorderHealth | None = None


@dataclass
class Step:
    """What the node must do after a supervision step or a tick."""

    actions: list[Action] = field(default_factory=list)
    events: list[RunEvent] = field(default_factory=list)
    inputs: PlanInputs | None = None
    warnings: list[str] = field(default_factory=list)


class Sequencer:
    """One run of ``plan`` through the bench; see the module docstring.

    Parameters
    ----------
    plan
        The experiment plan.
    control_rate_hz
        Rate when the bench does not announce one (hardware).
    duration_s
        Stop after this much plan time (0 or None: the whole plan).
    lookahead_periods
        Inputs are published this many periods ahead.
    record
        Start a recorder before configuring.
    lockstep
        The bench's clock is a simulated ``/clock``.
    timeouts
        Wall-time limits.
    now_s
        Wall time at the start, s.
    """

    def __init__(self, plan: Any, *, control_rate_hz: float, duration_s: float | None,
                 lookahead_periods: int, record: bool, lockstep: bool,
                 timeouts: Timeouts, now_s: float) -> None:
        self.plan = plan
        self.control_rate_hz = float(control_rate_hz)
        self.duration_s = duration_s
        self.lookahead_periods = lookahead_periods
        self.record = record
        self.lockstep = lockstep
        self.timeouts = timeouts
        self.closed_loop = plan.control == 'closed_loop'
        self.phase = Phase.WAIT_BENCH
        self.descriptions: dict[str, dict[str, Any]] = {}
        self.measured = False
        self.output_angle_rad: float | None = None
        self.driver_fault = ''
        self.driver_state_known = False  # a /diagnostics status of the driver came in
        self.reset_fault = False
        self.reset_sent = False
        self.player: PlanPlayer | None = None
        self.status: str | None = None
        self.reason = ''
        self.last_tick_ns: int | None = None
        self._start_s = now_s
        self._phase_s = now_s
        self._matched_before: dict[str, int] = {}
        self._written = -1  # recorder write count last seen, when it last moved:
        self._written_s = now_s  # wall time and bench time
        self._written_tick_ns: int | None = None

    # ---------------------------------------------------------- observations
    def on_description(self, topic: str, value: dict[str, Any]) -> None:
        self.descriptions[topic] = value

    def on_measurement(self, output_angle_rad: float | None) -> None:
        self.measured = True
        if output_angle_rad is not None:
            self.output_angle_rad = output_angle_rad

    def on_driver_fault(self, fault: str) -> None:
        """The driver's latched fault from its ``/diagnostics`` status ('' = none)."""
        self.driver_fault = fault
        self.driver_state_known = True

    @property
    def finished(self) -> bool:
        return self.phase is Phase.DONE

    @property
    def period_ns(self) -> int:
        """Control period (the plant's once the bench is known)."""
        return self.player.period_ns if self.player is not None else int(
            round(1e9 / self.control_rate_hz))

    # -------------------------------------------------------- what to send
    def settings(self) -> dict[str, Any]:
        """Parameters for the controller: the plan's (closed loop) or ``enabled=False``
        (open loop: the sequencer drives the motor command itself)."""
        if self.closed_loop:
            return {**self.plan.controller.to_config(), 'enabled': True}
        return {'enabled': False}

    def controller_in_force(self) -> dict[str, Any] | None:
        """The controller's last description (its configuration and state)."""
        return self.descriptions.get(CONTROLLER)

    def metadata(self) -> RunMetadata:
        """The run's metadata as far as it is known before the plan starts."""
        plant = self.descriptions.get(PLANT)
        return run_metadata(
            self.plan, plant, self.descriptions.get(DRIVER), self.controller_in_force(),
            self.player.control_rate_hz, RUNNER_GRAPH, None,
            clock_mode=CLOCK_LOCKSTEP if self.lockstep else CLOCK_REALTIME,
            duration_s=self.player.duration_s)

    # ---------------------------------------------------------- supervision
    def supervise(self, now_s: float, view: BenchView) -> Step:
        """One wall-clock supervision step."""
        step = Step()
        elapsed = now_s - self._phase_s
        if view.recorder is not None and self.phase is not Phase.DONE:
            lost = self._recorder_lost(now_s, view.recorder)
            if lost:
                if self.player is not None and self.player.started \
                        and self.last_tick_ns is not None:
                    step.inputs = self.player.zero_inputs(self.last_tick_ns + self.period_ns)
                self._abort(f'{RECORDER_LOST}: {lost}', step)
                return step
        if self.phase is Phase.WAIT_BENCH:
            missing = self._bench_missing(now_s, view)
            if not missing:
                self._make_player()
                if self.record:
                    step.actions.append(Action.START_RECORDER)
                else:
                    self._configure(now_s, step)
            elif elapsed > self.timeouts.bench_s:
                self._abort(f'bench not up within {self.timeouts.bench_s:g} s: '
                            + '; '.join(missing), step)
        elif self.phase is Phase.WAIT_RECORDER:
            # our publishers must be matched with the recorder before the plan's first
            # (look-ahead burst of) messages: volatile samples sent earlier are lost
            if all(view.matched.get(k, 0) > n for k, n in self._matched_before.items()):
                self._configure(now_s, step)
            elif elapsed > self.timeouts.recorder_match_s:
                step.warnings.append('recorder not matched on every input topic after '
                                     f'{self.timeouts.recorder_match_s:g} s; starting anyway')
                self._configure(now_s, step)
        elif self.phase is Phase.CONFIGURING:
            if self.reset_fault and not self.reset_sent and view.answers is not None \
                    and not view.answers and self._controller_configured():
                self._send_reset(step)
            reset_ok = not self.reset_fault or (view.reset is not None and view.reset[0])
            if view.answers is not None and view.answers:
                self._abort(f'controller refused the settings: {view.answers[0]}', step)
            elif self.reset_fault and view.reset is not None and not view.reset[0]:
                self._abort(f'driver refused the fault reset: {view.reset[1] or "no reason"}'
                            f' (fault: {self.driver_fault or "?"})', step)
            elif view.answers is not None and self._controller_configured() and reset_ok \
                    and not self.driver_fault:
                recorded = view.recorder is None or view.recorder.descriptions_recorded
                if recorded or elapsed > self.timeouts.configure_s:
                    if not recorded:
                        step.warnings.append(
                            'the recorder has not received the controller\'s new description '
                            f'within {self.timeouts.configure_s:g} s; starting anyway (the '
                            'metadata holds it)')
                    self.phase = Phase.RUNNING
            elif elapsed > self.timeouts.configure_s:
                if view.answers is None or (self.reset_sent and view.reset is None):
                    what = 'did not answer'
                elif not self._controller_configured():  # (closed loop: no reset sent yet)
                    what = 'did not describe the requested settings'
                else:
                    what = f'still reports the fault after the reset ({self.driver_fault})'
                self._abort(f'controller or driver {what} within '
                            f'{self.timeouts.configure_s:g} s', step)
        return step

    def _recorder_lost(self, now_s: float, health: RecorderHealth) -> str:
        """Why the recorder counts as lost ('' while it is healthy)."""
        stall_s = self.timeouts.recorder_stall_s
        if not health.alive:
            return f'the bag_recorder process ended (exit status {health.exit_status})'
        if health.heartbeat_s is not None and now_s - health.heartbeat_s > stall_s:
            return f'no heartbeat for {now_s - health.heartbeat_s:.1f} s'
        if self.phase is not Phase.RUNNING:
            return ''
        if health.written != self._written:  # it is writing
            self._written, self._written_s = health.written, now_s
            self._written_tick_ns = self.last_tick_ns
        elif now_s - self._written_s > stall_s and self.last_tick_ns is not None and (
                self._written_tick_ns is None or self.last_tick_ns > self._written_tick_ns):
            return (f'it wrote nothing for {now_s - self._written_s:.1f} s while the bench '
                    'ran')
        return ''

    def _bench_missing(self, now_s: float, view: BenchView) -> list[str]:
        missing = []
        if not self.measured:
            missing.append('no measurements from hw_driver')
        if DRIVER not in self.descriptions:
            missing.append('no driver description')
        if not self.driver_state_known:
            missing.append('no driver status on /diagnostics')
        discovered = now_s - self._start_s > self.timeouts.discovery_s
        described = CONTROLLER in self.descriptions
        if not (view.controller_present and described) and not (
                not self.closed_loop and not view.controller_present and discovered):
            missing.append('torque_controller not up' if not view.controller_present
                           else 'no controller description')
        if PLANT not in self.descriptions and (self.lockstep or view.plant_announced
                                               or not discovered):
            missing.append('no plant description')
        return missing

    def _make_player(self) -> None:
        plant = self.descriptions.get(PLANT)
        rate = float(plant['control_rate_hz']) if plant and plant.get('control_rate_hz') \
            else self.control_rate_hz
        self.player = PlanPlayer(self.plan, control_rate_hz=rate, duration_s=self.duration_s,
                                 lookahead_periods=self.lookahead_periods)

    def recorder_started(self, now_s: float, matched: Mapping[str, int]) -> None:
        """The recorder is up; ``matched``: the subscription counts before it was."""
        self.phase = Phase.WAIT_RECORDER
        self._phase_s = now_s
        self._matched_before = dict(matched)

    def recorder_failed(self, reason: str) -> Step:
        step = Step()
        self._abort(reason, step)
        return step

    def _configure(self, now_s: float, step: Step) -> None:
        self.phase = Phase.CONFIGURING
        self._phase_s = now_s
        self.reset_fault = bool(self.driver_fault)
        step.actions.append(Action.CONFIGURE)
        if self.reset_fault and not self.closed_loop:
            self._send_reset(step)

    def _send_reset(self, step: Step) -> None:
        self.reset_sent = True
        step.warnings.append(f'driver fault latched ({self.driver_fault}): resetting')
        step.actions.append(Action.RESET_DRIVER)

    def _controller_configured(self) -> bool:
        """Closed loop: the controller describes the settings asked for."""
        if not self.closed_loop:
            return True
        described = self.descriptions.get(CONTROLLER) or {}
        return all(described.get(k) == v for k, v in self.settings().items())

    # ---------------------------------------------------------------- ticks
    def tick(self, now_ns: int) -> Step:
        """A control tick at bench time ``now_ns`` (``/clock`` or the wall clock)."""
        step = Step()
        if self.finished:
            return step
        self.last_tick_ns = now_ns
        player = self.player
        next_ns = now_ns + self.period_ns  # the sample the bench plays next
        if self.phase is Phase.CONFIGURING and not self.closed_loop:
            # the controller is being silenced: keep the driver fed (zero command)
            step.inputs = player.zero_inputs(next_ns)
            return step
        if self.phase is not Phase.RUNNING:
            return step
        if not player.started:  # plan time 0 is the next sample
            step.events.append(player.start(next_ns, controller=self.controller_in_force()))
        step.events += player.tick(next_ns, output_angle_rad=self.output_angle_rad,
                                   driver_fault=self.driver_fault)
        if player.finished:
            step.inputs = player.zero_inputs(next_ns)
            self._done(step)
        else:
            step.inputs = player.due(now_ns)
        return step

    # ------------------------------------------------------------------ end
    def abort(self, reason: str) -> Step:
        """Stop from outside (Ctrl-C): zero inputs from the next sample, aborted."""
        step = Step()
        if self.finished:
            return step
        if self.player is not None and self.player.started and self.last_tick_ns is not None:
            step.inputs = self.player.zero_inputs(self.last_tick_ns + self.period_ns)
        self._abort(reason, step)
        return step

    def _abort(self, reason: str, step: Step) -> None:
        end_ns = (self.last_tick_ns or 0) + self.period_ns
        if self.player is None:
            self._make_player()
        event = self.player.stop(reason, end_ns)
        if event is not None:
            step.events.append(event)
        self._done(step)

    def _done(self, step: Step) -> None:
        self.phase = Phase.DONE
        self.status, self.reason = self.player.status or STATUS_ABORTED, self.player.reason
        if self.player.late_inputs:
            step.warnings.append(f'{self.player.late_inputs} inputs were published after their '
                                 'sample: the run is not exactly the plan there')
        if not self.closed_loop:
            step.actions.append(Action.RESTORE_CONTROLLER)
