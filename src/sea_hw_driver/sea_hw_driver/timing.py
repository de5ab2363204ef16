"""Which controller command answers which raw sample, on the wall clock (pure Python).

In **realtime** mode the bench does not wait for the controller: the DAQ (or
``plant_sim``) samples on its own clock and holds the last set point it was sent.
The command computed from sample ``k`` (stamped ``t_k``) is therefore applied when it
arrives:

* before sample ``k + 1``: in time, ``delay_periods`` = 0 (it acts over the period
  that starts at ``t_k``, as in lockstep);
* after sample ``k + d`` (and before ``k + d + 1``): late by ``d`` periods, still
  applied (it is the newest information), counted, not a fault.  It acts over the
  periods from ``t_{k+d}`` on.  One period of computation delay is normal in digital
  control;
* never (the controller skipped sample ``k``, or its answer to a later sample came
  first): missed, counted; the bench holds the last set point meanwhile.

The watchdog, not this bookkeeping, cuts the output: after ``watchdog_periods``
consecutive samples without a valid command (:meth:`DriverCore.process_sample`) and
when the last valid command is older than ``watchdog_timeout_s`` of wall time
(:meth:`DriverCore.check_command_age`).

Every answer the driver sends carries its ``delay_periods``
(``contract.RAW_ANSWER_DELAY`` in ``/sea/raw/command``), so a bag says which command
acted over which period; :func:`applied_schedule` turns that back into the set point
of every period, which is what a re-simulation of a realtime run must apply.

**Lockstep** keeps its exact same-stamp semantics (in the node): the simulated bench
waits for the answer to each sample, so every answer has ``delay_periods`` = 0.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sea_hw_driver.core import Actuation, DriverCore, DriverState
from sea_msgs_py.stamped import StampedBuffer

APPLY, STALE, AHEAD = 'apply', 'stale', 'ahead'


@dataclass(frozen=True)
class Answer:
    """What to do with one controller command."""

    kind: str
    """:data:`APPLY` (answers a waiting sample), :data:`STALE` (for a sample already
    answered, or older than the last answer) or :data:`AHEAD` (stamped for a sample
    still to come: keep it until then)."""
    delay_periods: int = 0
    """For :data:`APPLY`: samples that arrived after the answered one, before the answer."""


class RealtimeAnswers:
    """Match commands to samples by stamp; count in-time, late and missed answers.

    Parameters
    ----------
    max_waiting
        Unanswered samples kept (older ones count as missed when they drop out).
    """

    def __init__(self, max_waiting: int = 1000) -> None:
        self._waiting: deque[int] = deque()
        self._max_waiting = max_waiting
        self.latest_sample_ns: int | None = None
        self.last_answered_ns: int | None = None
        self.samples = 0
        self.in_time = 0
        self.late = 0
        self.missed = 0
        self.stale = 0
        self.max_delay_periods = 0
        self.last_delay_periods = 0

    def on_sample(self, stamp_ns: int, *, expect_answer: bool = True) -> None:
        """A raw sample stamped ``stamp_ns`` arrived (stamps advance).

        ``expect_answer=False``: the driver answers it itself (the output is cut); it
        does not wait for the controller.
        """
        self.samples += 1
        self.latest_sample_ns = stamp_ns
        if not expect_answer:
            return
        self._waiting.append(stamp_ns)
        while len(self._waiting) > self._max_waiting:
            self._waiting.popleft()
            self.missed += 1

    def on_command(self, stamp_ns: int, *, count_missed: bool = True) -> Answer:
        """A command stamped ``stamp_ns`` (the stamp of the sample it was computed from).

        ``count_missed=False``: older samples it leaves unanswered were not due (the
        first command of a run).
        """
        if self.latest_sample_ns is None or stamp_ns > self.latest_sample_ns:
            return Answer(AHEAD)
        waiting = self._waiting
        if not waiting or stamp_ns < waiting[0]:
            self.stale += 1
            return Answer(STALE)
        while waiting and waiting[0] < stamp_ns:  # older samples will never be answered
            waiting.popleft()
            self.missed += count_missed
        if waiting and waiting[0] == stamp_ns:
            waiting.popleft()
        delay = len(waiting)  # samples newer than the answered one, already here
        if delay:
            self.late += 1
        else:
            self.in_time += 1
        self.last_delay_periods = delay
        self.max_delay_periods = max(self.max_delay_periods, delay)
        self.last_answered_ns = stamp_ns
        return Answer(APPLY, delay)

    def drop_waiting(self, keep: int = 0) -> None:
        """Forget the samples waiting for an answer but the newest ``keep``, uncounted.

        For samples the controller was never due to answer: before its first command
        (``INACTIVE``) and while the output is cut (``FAULTED``).
        """
        while len(self._waiting) > keep:
            self._waiting.popleft()

    @property
    def waiting(self) -> int:
        """Samples received and not answered yet."""
        return len(self._waiting)

    def answered_share(self) -> float:
        """Share answered in time of the samples the controller had to answer.

        Late, missed (and still waiting) samples count against it; samples the driver
        answered itself (output cut) do not count.  NaN before the first one.
        """
        due = self.in_time + self.late + self.missed + len(self._waiting)
        return self.in_time / due if due else float('nan')


@dataclass(frozen=True)
class Send:
    """One ``/sea/raw/command`` to send: the answer to the sample stamped ``stamp_ns``."""

    stamp_ns: int
    actuation: Actuation
    delay_periods: int = 0


class RealtimeDriver:
    """The driver on the wall clock: samples and commands in, answers out.

    The node calls :meth:`on_sample`, :meth:`on_command` and :meth:`on_timer` from its
    callbacks and sends what they return; all the timing semantics are here.

    Parameters
    ----------
    core
        The driver core (calibration, limits, lifecycle).
    max_waiting
        Unanswered samples kept (see :class:`RealtimeAnswers`).
    """

    def __init__(self, core: DriverCore, max_waiting: int = 1000) -> None:
        self.core = core
        self.answers = RealtimeAnswers(max_waiting)
        self._early = StampedBuffer()  # look-ahead commands (open-loop sequencer)
        self._cut_sent_ns: int | None = None

    def on_sample(self, raw: Sequence[float], stamp_ns: int, wall_s: float,
                  problem: str | None = None) -> Send | None:
        """Process one raw sample; the answer to send now, if any.

        While ``ACTIVE`` the answer normally comes later, with the controller's command
        (the bench holds the last set point).  A sample while ``FAULTED`` (or one that
        latches) is answered at once with the cut output.
        """
        core, answers = self.core, self.answers
        latest = answers.latest_sample_ns
        m_stamp_s = stamp_ns * 1e-9
        if latest is not None and stamp_ns <= latest:  # stale stamp: the core latches
            core.process_sample(raw, m_stamp_s, problem)
            return Send(stamp_ns, core.missed_period())
        core.process_sample(raw, m_stamp_s, problem)
        core.check_command_age(wall_s)
        if core.state is DriverState.FAULTED:
            answers.drop_waiting()
            answers.on_sample(stamp_ns, expect_answer=False)
            return self._cut(stamp_ns)
        inactive = core.state is DriverState.INACTIVE
        if inactive:  # no controller yet: nothing is missed
            answers.drop_waiting(keep=core.config['watchdog_periods'])
        answers.on_sample(stamp_ns)
        if self._early.has(stamp_ns):  # commanded ahead (open loop)
            answers.on_command(stamp_ns, count_missed=not inactive)
            return Send(stamp_ns, core.command(self._early.at(stamp_ns), wall_s))
        return None

    def on_command(self, stamp_ns: int, torque_nm: float, wall_s: float) -> Send | None:
        """One controller command, stamped with the sample it was computed from."""
        core = self.core
        answer = self.answers.on_command(
            stamp_ns, count_missed=core.state is not DriverState.INACTIVE)
        if answer.kind == AHEAD:
            self._early.push(stamp_ns, torque_nm)
            return None
        if answer.kind == APPLY:  # now: in time, or late by delay_periods
            send = Send(stamp_ns, core.command(torque_nm, wall_s), answer.delay_periods)
            if core.state is DriverState.FAULTED:  # a non-finite command latched
                return self._cut(stamp_ns)
            return send
        if core.state is DriverState.FAULTED:  # STALE, but the controller's sign of life
            core.command(torque_nm, wall_s)
        return None

    def on_timer(self, wall_s: float) -> Send | None:
        """Between samples: the wall-time watchdog cuts at once (not at the next sample)."""
        core = self.core
        if core.state is not DriverState.ACTIVE:
            return None
        core.check_command_age(wall_s)
        latest = self.answers.latest_sample_ns
        if core.state is DriverState.FAULTED and latest is not None:
            return self._cut(latest)
        return None

    def _cut(self, stamp_ns: int) -> Send | None:
        """The cut output, answered once per sample."""
        if self._cut_sent_ns == stamp_ns:
            return None
        self._cut_sent_ns = stamp_ns
        return Send(stamp_ns, self.core.missed_period())


def applied_schedule(sample_stamps_ns: Sequence[int], answer_stamps_ns: Sequence[int],
                     delay_periods: Sequence[int], setpoints_v: Sequence[float],
                     enables: Sequence[float], initial_v: float = 0.0,
                     initial_enable: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Set point and enable acting over each sample period of a recorded run.

    What a re-simulation of a realtime run applies, delay included.  An answer stamped
    ``t_k`` with ``delay_periods`` = d acts from sample ``k + d`` on, until a later
    answer takes over (zero-order hold; a lockstep run has d = 0 everywhere, so each
    period gets the answer to its own sample).

    Parameters
    ----------
    sample_stamps_ns
        Stamps of the raw samples, increasing (``/sea/raw/sensors``).
    answer_stamps_ns, delay_periods, setpoints_v, enables
        The ``/sea/raw/command`` messages in arrival order: header stamp,
        ``contract.RAW_ANSWER_DELAY``, ``contract.RAW_SETPOINT``, ``contract.RAW_ENABLE``.
    initial_v, initial_enable
        Held before the first answer.

    Returns
    -------
    setpoint_v, enable
        One value per sample: what acts over the period starting at that sample.
    """
    samples = np.asarray(sample_stamps_ns, dtype=np.int64)
    n = samples.size
    k = np.searchsorted(samples, np.asarray(answer_stamps_ns, dtype=np.int64))
    start = k + np.asarray(delay_periods, dtype=np.int64)
    setpoints = np.asarray(setpoints_v, dtype=float)
    enable_values = np.asarray(enables, dtype=float)
    # drop answers to unknown samples, answers superseded by one to a newer sample
    # (older than an earlier arrival) and answers that act after the end
    known = k < n
    known[known] &= samples[k[known]] == np.asarray(answer_stamps_ns, dtype=np.int64)[known]
    newest_before = np.maximum.accumulate(np.where(known, k, -1))
    keep = known & (k >= newest_before) & (start < n)
    start = np.maximum.accumulate(start[keep]) if keep.any() else start[keep]
    acting = np.searchsorted(start, np.arange(n), side='right') - 1
    has = acting >= 0
    setpoint = np.full(n, float(initial_v))
    enable = np.full(n, float(initial_enable))
    setpoint[has] = setpoints[keep][acting[has]]
    enable[has] = enable_values[keep][acting[has]]
    return setpoint, enable
