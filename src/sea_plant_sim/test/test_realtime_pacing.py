"""Wall-clock pacing of plant_sim: absolute deadlines, catch-up, overruns, latency figures."""

from __future__ import annotations

import sys
import threading

import pytest

from sea_plant_sim.realtime import AnswerStats, DeadlineSchedule

MS = 1_000_000


def test_deadlines_are_absolute_so_a_late_wakeup_does_not_shift_the_next():
    s = DeadlineSchedule(MS, start_ns=0)
    assert s.due(0).published == 1
    # woken 0.7 ms late for sample 1: the next deadline is still 2 ms, not 2.7 ms
    assert s.due(MS + 700_000).published == 1
    assert s.next_deadline_ns == 2 * MS
    assert s.due(2 * MS - 1).published == 0
    assert s.late == 0 and s.overruns == 0


def test_behind_it_catches_up_then_counts_overruns_and_keeps_the_wall_clock():
    s = DeadlineSchedule(MS, start_ns=0, max_catch_up=5)
    s.due(0)
    due = s.due(3 * MS + 10)  # samples 1, 2, 3 due: all published, 1 and 2 late
    assert (due.first_index, due.skipped, due.published) == (1, 0, 3)
    assert s.late == 2
    due = s.due(20 * MS)  # samples 4..20 due: 12 stepped unpublished, 5 published
    assert (due.first_index, due.skipped, due.published) == (4, 12, 5)
    assert s.overruns == 12
    # simulated time = wall time: every period up to now was stepped
    assert s.next_index == 21
    assert s.published + s.overruns == 21
    assert s.rate_hz(20 * MS) == pytest.approx(s.published / 0.020)


def test_ten_minutes_at_1khz_woken_in_bursts_keep_1000_samples_per_second():
    s = DeadlineSchedule(MS, start_ns=5)
    for k in range(0, 600_000, 3):  # woken every 3 periods, 0.3 ms late
        s.due(5 + k * MS + 300_000)
    assert s.overruns == 0
    assert s.published == 600_000 - 2
    assert s.rate_hz(5 + 600_000 * MS) == pytest.approx(1000.0, rel=1e-3)


def test_answer_latencies_in_time_late_missing():
    a = AnswerStats(MS, horizon=10)
    for k in range(3):  # the loop is not closed yet: unanswered samples are no misses
        a.sent(k, k * MS)
    for k in range(3, 103):
        a.sent(k, k * MS)
        if k % 10 == 0:
            continue  # never answered
        latency = 1_500_000 if k % 25 == 1 else 300_000
        a.answer(k, k * MS + latency)
    assert a.answer(4, 10**12) is None  # answered already
    for k in range(103, 120):
        a.sent(k, k * MS)
        a.answer(k, k * MS + 300_000)
    assert a.missing == 10  # 10, 20, ..., 100
    assert a.late == 4  # 26, 51, 76, 101
    assert a.answered == 107 and a.in_time == 103
    assert a.in_time_share == pytest.approx(103 / 117)
    assert a.percentile_s(50) == pytest.approx(0.31e-3)
    assert a.percentile_s(99) == pytest.approx(1.5e-3, abs=1e-5)
    assert a.max_ns == 1_500_000


def test_answers_from_another_thread_while_samples_are_sent_lose_nothing():
    """plant_sim's sampling thread sends while its executor thread answers.

    Unlocked, the pruning of stale samples iterated the dict the other thread popped
    from ("dictionary changed size during iteration"), which ended the sampling
    thread: the sensors stopped while the process lived on.
    """
    n = 100_000
    a = AnswerStats(MS, horizon=5)
    errors: list[BaseException] = []
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)  # hand the GIL over often, as plant_sim does (0.2 ms)

    def send() -> None:
        try:
            for k in range(n):
                a.sent(k, k * MS)
        except BaseException as exc:  # noqa: BLE001 - reported by the assertion below
            errors.append(exc)

    sender = threading.Thread(target=send)
    try:
        sender.start()
        answered = sum(a.answer(k, k * MS + 1) is not None for k in range(n))
        sender.join()
    finally:
        sys.setswitchinterval(switch)
    assert errors == []
    assert a.samples == n
    # every sample is answered, missing (pruned unanswered) or still waiting
    assert a.answered == answered
    assert a.answered + a.missing + len(a._sent) == n - a.first_answered
