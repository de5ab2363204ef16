"""Wall-clock pacing of the simulated bench (pure Python, no ROS).

A DAQ samples on its own clock: sample ``k`` is taken at ``t0 + k T`` whatever
the software above it does.  :class:`DeadlineSchedule` gives ``plant_sim`` the
same behaviour: deadlines are absolute (``start + k period`` on a monotonic
clock, so a late wake-up never shifts the ones after it), and when the loop
wakes up behind it catches up by stepping every period that is due, so the
simulated time stays locked to the wall clock.  When it is more than
``max_catch_up`` periods behind, the older periods are stepped without being
published (an *overrun*: the samples a real DAQ would have dropped) and counted.

:class:`AnswerStats` measures, at the hardware boundary, what a real-time loop
must deliver: for every published sample, the wall time until the raw command
stamped with it arrives.  An answer that arrives before the next sample is
taken is *in time*; later ones are *late*; samples never answered within
``horizon`` periods are *missing* (counted once the loop has closed: the
first answer).  Latencies go into a fixed 10 µs histogram
(percentiles of a 10-minute run at 1 kHz without keeping 600 000 values).
In ``plant_sim`` the sampling thread reports samples and the executor thread
the answers, so :class:`AnswerStats` holds a lock.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

HISTOGRAM_BIN_NS = 10_000
HISTOGRAM_MAX_NS = 500_000_000


@dataclass
class Due:
    """What the loop must do at one wake-up."""

    first_index: int
    """Index of the first period to step."""
    skipped: int
    """Periods stepped without publishing (overrun), before the published ones."""
    published: int
    """Periods stepped and published, in order (the last one is the newest sample)."""


class DeadlineSchedule:
    """Absolute deadlines ``start_ns + k period_ns`` (sample ``k``), with catch-up.

    Parameters
    ----------
    period_ns
        Control period, ns.
    start_ns
        Monotonic time of sample 0, ns.
    max_catch_up
        Most periods published at one wake-up; more due periods are overruns.
    """

    def __init__(self, period_ns: int, start_ns: int, max_catch_up: int = 5) -> None:
        if period_ns <= 0 or max_catch_up < 1:
            raise ValueError('period_ns must be > 0 and max_catch_up >= 1')
        self.period_ns = int(period_ns)
        self.start_ns = int(start_ns)
        self.max_catch_up = int(max_catch_up)
        self.next_index = 0
        self.published = 0
        self.overruns = 0
        self.late = 0
        """Samples published more than one period after their deadline."""
        self.max_lateness_ns = 0

    def deadline_ns(self, index: int) -> int:
        """Monotonic time at which sample ``index`` is taken."""
        return self.start_ns + index * self.period_ns

    @property
    def next_deadline_ns(self) -> int:
        return self.deadline_ns(self.next_index)

    def due(self, now_ns: int) -> Due:
        """Periods due at ``now_ns`` (none before the next deadline); advances the schedule."""
        first = self.next_index
        if now_ns < self.deadline_ns(first):
            return Due(first, 0, 0)
        last = (now_ns - self.start_ns) // self.period_ns  # newest deadline passed
        count = last - first + 1
        skipped = max(0, count - self.max_catch_up)
        published = count - skipped
        self.next_index = last + 1
        self.overruns += skipped
        self.published += published
        # lateness of each published sample: now - its deadline (the oldest is the latest)
        oldest = first + skipped
        lateness = now_ns - self.deadline_ns(oldest)
        self.max_lateness_ns = max(self.max_lateness_ns, lateness)
        self.late += sum(1 for k in range(oldest, last + 1)
                         if now_ns - self.deadline_ns(k) > self.period_ns)
        return Due(first, skipped, published)

    def rate_hz(self, now_ns: int) -> float:
        """Published samples per second of wall time since sample 0."""
        elapsed = now_ns - self.start_ns
        return self.published / (elapsed * 1e-9) if elapsed > 0 else 0.0


class AnswerStats:
    """Sample -> raw command latencies at the hardware boundary (see the module doc).

    Parameters
    ----------
    period_ns
        Control period, ns: an answer within one period of its sample is in time.
    horizon
        A sample not answered this many periods after it was published is missing.

    Notes
    -----
    Thread-safe: :meth:`sent` and :meth:`answer` may come from different threads;
    both change the dict of unanswered samples.
    """

    def __init__(self, period_ns: int, horizon: int = 100) -> None:
        self.period_ns = int(period_ns)
        self.horizon = int(horizon)
        self._lock = threading.Lock()
        self._sent: dict[int, int] = {}  # index -> publish time (monotonic ns), unanswered
        self.samples = 0
        self.answered = 0
        self.in_time = 0
        self.late = 0
        self.missing = 0
        self.max_ns = 0
        self.first_answered: int | None = None
        self._histogram = np.zeros(HISTOGRAM_MAX_NS // HISTOGRAM_BIN_NS + 1, dtype=np.int64)

    def sent(self, index: int, now_ns: int) -> None:
        """Sample ``index`` was published at ``now_ns``."""
        with self._lock:
            self._sent[index] = now_ns
            self.samples += 1
            stale = index - self.horizon
            while self._sent:  # insertion order = index order: the oldest first
                oldest = next(iter(self._sent))
                if oldest > stale:
                    break
                del self._sent[oldest]
                # before the loop first closed (nodes starting) a silence is no miss
                if self.first_answered is not None and oldest > self.first_answered:
                    self.missing += 1

    def answer(self, index: int, now_ns: int) -> float | None:
        """The raw command for sample ``index`` arrived at ``now_ns``; its latency, s.

        ``None`` for a repeated answer or one for a sample not (or no longer) waiting.
        """
        with self._lock:
            sent_ns = self._sent.pop(index, None)
            if sent_ns is None:
                return None
            if self.first_answered is None:
                self.first_answered = index
            latency = max(0, now_ns - sent_ns)
            self.answered += 1
            if latency <= self.period_ns:
                self.in_time += 1
            else:
                self.late += 1
            self.max_ns = max(self.max_ns, latency)
            self._histogram[min(latency // HISTOGRAM_BIN_NS, len(self._histogram) - 1)] += 1
            return latency * 1e-9

    def percentile_s(self, q: float) -> float:
        """Latency percentile ``q`` (0-100) of the answered samples, s (bin upper edge)."""
        if self.answered == 0:
            return float('nan')
        cumulative = np.cumsum(self._histogram)
        k = int(np.searchsorted(cumulative, q / 100.0 * self.answered))
        return min((k + 1) * HISTOGRAM_BIN_NS, max(self.max_ns, 1)) * 1e-9

    @property
    def in_time_share(self) -> float:
        """In-time answers over the samples that are past waiting (answered or missing)."""
        settled = self.answered + self.missing
        return self.in_time / settled if settled else float('nan')

    def summary(self) -> dict[str, float | int]:
        """The figures ``plant_sim`` shows on ``/diagnostics``."""
        with self._lock:
            return {'answered': self.answered, 'answered_in_time': self.in_time,
                    'answers_late': self.late, 'answers_missing': self.missing,
                    'in_time_share': self.in_time_share,
                    'latency_p50_ms': self.percentile_s(50) * 1e3,
                    'latency_p99_ms': self.percentile_s(99) * 1e3,
                    'latency_max_ms': self.max_ns * 1e-6}
