"""Who may write ``/sea/motor/command``: the driver's exclusive command claim (pure Python).

In the spirit of ros2_control's exclusive command-interface claim, the motor command
has one owner at a time:

``controller``
    The owning controller (parameter ``command_owner``, default ``torque_controller``)
    answers each raw sample with a command stamped like the sample.  A command stamped
    *ahead* of the newest sample (look-ahead) is refused: only open-loop runs send those.
``open_loop``
    The owner has released the interface: its latched description
    (``/sea/controller/description``) says ``enabled: false`` (the sequencer silences it
    for the open-loop runs it declares), or no owner node is on the graph.  The sequencer
    (parameter ``open_loop_owner``) then drives the motor, and may stamp ahead.

A publisher on ``/sea/motor/command`` from any other node is a *second writer*.  rclpy
(Jazzy) does not tell a subscriber which publisher sent a message, so its messages cannot
be told from the owner's: while a second writer is on the graph the driver refuses every
command and latches a fault (output cut); a reset is refused until it has gone.  It is
logged once per writer and counted in ``/diagnostics``.

Two checks find it:

graph
    The command topic's publishers, by node name.  A named node that is neither owner
    is a second writer at once.  An endpoint the graph cannot name
    (:data:`UNKNOWN_NODE`) is *tolerated while the owner is on the graph*: Fast DDS
    keeps a killed process's endpoint for its participant's lease (20 s, measured; it
    kept its name in the runs measured, an unnamed one was seen in the system tests),
    and a starting node's endpoint is unnamed until its node information arrives.
    Without the owner on the graph, an unnamed endpoint is a second writer once it has
    stayed unnamed for ``unknown_grace_s``.
messages
    While the controller owns the interface it answers each sample once (a re-sent
    sample gets the same answer).  Two *different* commands for the same sample stamp
    are proof of a second source, named on the graph or not (a plain DDS writer):
    :meth:`CommandClaim.observe`.  The condition holds until ``conflict_clear_commands``
    commands in a row have come without a conflict.

The graph is public, so a deliberate impostor can still take the owner's name and stamp
commands the owner never sends: on a lab machine, SROS2 access control (``security/``,
``docs/driver.md``) keeps other processes off the topic.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Iterable

CONTROLLER, OPEN_LOOP = 'controller', 'open_loop'
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
"""The node name the ROS graph reports for an endpoint whose node it has not identified
yet (discovery in progress), or never will (a plain DDS writer)."""


def node_matches(claim: str, node_name: str, node_namespace: str) -> bool:
    """Whether a node is the one a claim names (``name``, or ``/ns/name`` with namespace)."""
    if claim.startswith('/'):
        return claim == f"{node_namespace.rstrip('/')}/{node_name}"
    return claim == node_name


class CommandClaim:
    """The command claim of one driver.

    Parameters
    ----------
    command_owner
        Node name of the owning controller (``name`` or ``/namespace/name``).
    open_loop_owner
        Node name of the sequencer, the only writer in declared open-loop runs.
    unknown_grace_s
        How long (s) an endpoint the graph cannot name may stay unnamed while the owner
        is *not* on the graph before it counts as a second writer.
    conflict_clear_commands
        Commands in a row without a conflicting one that clear a message-level second
        source (at 1 kHz: 0.5 s of commands).
    stamp_memory
        Sample stamps whose command is remembered for the message-level check.
    """

    def __init__(self, command_owner: str, open_loop_owner: str,
                 unknown_grace_s: float = 2.0, conflict_clear_commands: int = 500,
                 stamp_memory: int = 256) -> None:
        self.command_owner = command_owner
        self.unknown_grace_s = unknown_grace_s
        self.conflict_clear_commands = conflict_clear_commands
        self.stamp_memory = stamp_memory
        self._unknown_since_s: float | None = None
        self.unknown_tolerated = 0
        """Unnamed endpoints on the graph at the last check, tolerated (owner present)."""
        self._commands: OrderedDict[int, float] = OrderedDict()
        self._clean_commands = 0
        self.conflict: str | None = None
        """The message-level second source while it holds (two commands for one stamp)."""
        self.conflicts_total = 0
        self.open_loop_owner = open_loop_owner
        self.owner_present = False
        self.owner_enabled: bool | None = None
        """The owner's last described ``enabled`` (None: not described yet)."""
        self.foreign: tuple[str, ...] = ()
        """Nodes other than the two owners publishing on the command topic."""
        self.seen_foreign: set[str] = set()
        self.refused_total = 0
        self.refused_ahead = 0
        self.refused_second_writer = 0
        self.last_refusal = ''

    def update_graph(self, publishers: Iterable[tuple[str, str]], now_s: float = 0.0
                     ) -> list[str]:
        """The command topic's publishers, as (node name, namespace); returns new writers.

        An endpoint whose node the graph has not identified (:data:`UNKNOWN_NODE`) is
        tolerated while the owner is on the graph (a killed owner's lingering endpoint, a
        restarted owner being discovered; the message-level check of :meth:`observe`
        still applies).  Without the owner it counts as a second writer once it has
        stayed unidentified for ``unknown_grace_s`` (``now_s``: a monotonic clock, s).
        """
        foreign, owner, unknown = [], False, 0
        for name, namespace in publishers:
            if name == UNKNOWN_NODE:
                unknown += 1
                continue
            if node_matches(self.command_owner, name, namespace):
                owner = True
            elif not node_matches(self.open_loop_owner, name, namespace):
                foreign.append(f"{namespace.rstrip('/')}/{name}")
        self.unknown_tolerated = unknown if owner else 0
        if not unknown or owner:
            self._unknown_since_s = None
        else:
            if self._unknown_since_s is None:
                self._unknown_since_s = now_s
            if now_s - self._unknown_since_s >= self.unknown_grace_s:
                foreign.append('(an endpoint of no identified ROS node)')
        self.owner_present = owner
        if not owner:
            self.owner_enabled = None  # a restarted owner describes itself again
        self.foreign = tuple(sorted(set(foreign)))
        new = [f for f in self.foreign if f not in self.seen_foreign]
        self.seen_foreign.update(new)
        return new

    def owner_described(self, enabled: bool) -> None:
        """The owner's latched description said ``enabled``."""
        self.owner_enabled = bool(enabled)

    @property
    def mode(self) -> str:
        """:data:`CONTROLLER` or :data:`OPEN_LOOP` (see the module docstring)."""
        if self.owner_present and self.owner_enabled is not False:
            return CONTROLLER
        return OPEN_LOOP

    def observe(self, stamp_ns: int, torque_nm: float, ahead: bool) -> bool:
        """The message-level check of one motor command; returns whether it changed.

        While the controller owns the interface, a command for a sample stamp that
        already had a *different* command (NaN equals NaN) proves a second source: the
        condition (:attr:`conflict`) is set, and cleared by ``conflict_clear_commands``
        commands in a row without a conflict.  Look-ahead commands (refused in this
        mode anyway) and open-loop runs (the sequencer zeroes the commands it sent
        ahead when it stops) are not checked.

        Returns
        -------
        bool
            Whether :meth:`second_writer` changed with this command (set or cleared).
        """
        if ahead or self.mode != CONTROLLER:
            return False
        previous = self._commands.get(stamp_ns)
        if previous is None:
            self._commands[stamp_ns] = torque_nm
            while len(self._commands) > self.stamp_memory:
                self._commands.popitem(last=False)
        elif previous != torque_nm and not (math.isnan(previous) and math.isnan(torque_nm)):
            self.conflicts_total += 1
            self._clean_commands = 0
            new = self.conflict is None
            self.conflict = (f'two different motor commands ({previous:.6g} and '
                             f'{torque_nm:.6g} N·m) for the sample at '
                             f'{stamp_ns * 1e-9:.3f} s: a second source')
            return new
        if self.conflict is None:
            return False
        self._clean_commands += 1
        if self._clean_commands < self.conflict_clear_commands:
            return False
        self.conflict = None
        return True

    def second_writer(self) -> str | None:
        """The fault condition while a second writer is on the graph or shows in the
        commands (:meth:`observe`), else None."""
        if not self.foreign and self.conflict is None:
            return None
        found = list(self.foreign) + ([self.conflict] if self.conflict else [])
        return ('second writer on /sea/motor/command: ' + ', '.join(found)
                + f' (owner {self.command_owner}, open loop {self.open_loop_owner})')

    def accepts(self, ahead: bool) -> bool:
        """Whether a command is accepted; ``ahead``: stamped after the newest sample.

        A refusal is counted, and :attr:`last_refusal` says why.
        """
        reason = self.second_writer()
        if reason is not None:
            self.refused_second_writer += 1
        elif ahead and self.mode == CONTROLLER:
            self.refused_ahead += 1
            reason = ('look-ahead motor command while the controller owns the interface '
                      '(only the sequencer, in a declared open-loop run, stamps ahead)')
        if reason is None:
            return True
        self.refused_total += 1
        self.last_refusal = reason
        return False
