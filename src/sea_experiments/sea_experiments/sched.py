"""SCHED_FIFO for the bench's node processes, where the OS allows it.

The one place for the bench's real-time priority and for how a process gets it
(``docs/real-bench.md``, "Priority and affinity"):

* :class:`sea_experiments.graph.Graph` (``bench_run``, the benchmark, the tests) applies
  it in the child before ``exec``, so every thread, DDS's too, inherits it;
* ``bench.launch.py`` and a shell start a node through this module, which does the same
  and then runs the command::

      python3 -m sea_experiments.sched 40 -- ros2 run sea_hw_driver hw_driver

Where the OS refuses (no ``CAP_SYS_NICE``, no ``rtprio`` limit) the command runs under
normal scheduling and one line on stderr says so: a bench that cannot get the priority
still runs, slower to answer, and its ``/diagnostics`` show the late answers.
"""

from __future__ import annotations

import os
import sys

REALTIME_PRIORITY = 40
"""SCHED_FIFO priority of the bench's nodes in a realtime run: above every normally
scheduled process, below the interrupt threads of a PREEMPT_RT kernel (50), so the
DAQ's and the network's interrupts still get through."""

USAGE = 'usage: python3 -m sea_experiments.sched PRIORITY -- COMMAND [ARGS...]'


def rt_priority_for(clock_mode: str, requested: int | None = None) -> int:
    """The SCHED_FIFO priority of the bench's nodes for a run in ``clock_mode``.

    Parameters
    ----------
    clock_mode
        ``realtime`` (the wall clock) or ``lockstep``.
    requested
        The priority asked for (1-99; 0: normal scheduling), or None for the default:
        :data:`REALTIME_PRIORITY` on the wall clock, 0 in lockstep.

    Raises
    ------
    ValueError
        A priority outside 0-99, or a non-zero one for lockstep: a lockstep graph never
        sleeps, and under SCHED_FIFO it would hold the CPU.
    """
    if requested is not None and not 0 <= requested <= 99:
        raise ValueError(f'rt priority {requested}: 0 (normal scheduling) or 1-99')
    if clock_mode != 'realtime':
        if requested:
            raise ValueError('an rt priority is for the wall clock (realtime): a lockstep '
                             'graph never sleeps, and under SCHED_FIFO it would hold the CPU')
        return 0
    return REALTIME_PRIORITY if requested is None else requested


def try_fifo(priority: int) -> str | None:
    """Put the calling process under SCHED_FIFO ``priority``; the OS's refusal, or None."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def main(argv: list[str] | None = None) -> int:
    """``PRIORITY -- COMMAND...``: SCHED_FIFO where allowed, then exec the command."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) < 3 or args[1] != '--':
        print(USAGE, file=sys.stderr)
        return 2
    try:
        priority = int(args[0])
        rt_priority_for('realtime', priority)
    except ValueError as exc:
        print(f'sea_experiments.sched: {exc}\n{USAGE}', file=sys.stderr)
        return 2
    command = args[2:]
    if priority:
        refused = try_fifo(priority)
        if refused:
            print(f'sea_experiments.sched: SCHED_FIFO {priority} refused ({refused}; needs '
                  'CAP_SYS_NICE or an rtprio limit): normal scheduling', file=sys.stderr,
                  flush=True)
    try:
        os.execvp(command[0], command)
    except OSError as exc:
        print(f'sea_experiments.sched: cannot run {command[0]!r}: {exc}', file=sys.stderr)
        return 127
    return 0  # not reached: exec replaced the process


if __name__ == '__main__':
    sys.exit(main())
