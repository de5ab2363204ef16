"""The bench's SCHED_FIFO priority: which runs get it, and what a started command gets.

The command's own scheduling is read back in the command itself (``os.sched_getscheduler``
of the exec'd process): where this machine allows SCHED_FIFO it must run under it at the
priority asked for, where it refuses the command must still run, under normal
scheduling, with the refusal on stderr.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from sea_experiments.sched import REALTIME_PRIORITY, rt_priority_for

REPORT = 'import os, sys; print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority, ' \
         'sys.argv[1:])'


def _fifo_allowed() -> bool:
    probe = subprocess.run([sys.executable, '-c', 'import os; os.sched_setscheduler('
                            '0, os.SCHED_FIFO, os.sched_param(1))'], capture_output=True)
    return probe.returncode == 0


def _sched(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'sea_experiments.sched', *args],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize('clock_mode, requested, expected', [
    ('realtime', None, REALTIME_PRIORITY), ('realtime', 0, 0), ('realtime', 70, 70),
    ('lockstep', None, 0), ('lockstep', 0, 0),
])
def test_the_wall_clock_gets_the_priority_and_lockstep_none(clock_mode, requested, expected):
    assert rt_priority_for(clock_mode, requested) == expected


@pytest.mark.parametrize('clock_mode, requested, words', [
    ('lockstep', 40, 'never sleeps'), ('realtime', 100, '1-99'), ('realtime', -1, '1-99'),
])
def test_a_priority_out_of_range_or_for_lockstep_is_refused(clock_mode, requested, words):
    with pytest.raises(ValueError, match=words):
        rt_priority_for(clock_mode, requested)


def test_the_command_runs_under_the_priority_where_the_os_allows_it():
    proc = _sched('37', '--', sys.executable, '-c', REPORT, 'a b', '--c')
    assert proc.returncode == 0, proc.stderr
    policy, priority, argv = proc.stdout.split(' ', 2)
    assert argv.strip() == "['a b', '--c']"  # the arguments reach the command unchanged
    if _fifo_allowed():
        assert (int(policy), int(priority)) == (os.SCHED_FIFO, 37)
        assert proc.stderr == ''
    else:
        assert (int(policy), int(priority)) == (os.SCHED_OTHER, 0)
        assert 'SCHED_FIFO 37 refused' in proc.stderr and 'normal scheduling' in proc.stderr


def test_priority_zero_leaves_normal_scheduling():
    proc = _sched('0', '--', sys.executable, '-c', REPORT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[:2] == [str(os.SCHED_OTHER), '0']


@pytest.mark.parametrize('args, code, words', [
    (['40', sys.executable], 2, 'usage'),
    (['high', '--', 'true'], 2, 'usage'),
    (['120', '--', 'true'], 2, '1-99'),
    (['0', '--', 'no_such_command_here'], 127, 'cannot run'),
])
def test_bad_usage_says_why(args, code, words):
    proc = _sched(*args)
    assert proc.returncode == code and words in proc.stderr, (proc.returncode, proc.stderr)
