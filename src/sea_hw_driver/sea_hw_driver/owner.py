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
logged once per writer and counted in ``/diagnostics``.  The graph is public, so a
deliberate impostor can still take the owner's name: on a lab machine, SROS2 access
control (``security/``, ``docs/driver.md``) keeps other processes off the topic.
"""

from __future__ import annotations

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
    """

    def __init__(self, command_owner: str, open_loop_owner: str,
                 unknown_grace_s: float = 2.0) -> None:
        self.command_owner = command_owner
        self.unknown_grace_s = unknown_grace_s
        self._unknown_since_s: float | None = None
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

        An endpoint whose node the graph has not identified (:data:`UNKNOWN_NODE`) counts
        as a second writer only once it has stayed unidentified for ``unknown_grace_s``
        (``now_s``: a monotonic clock, s): discovery of a starting node takes a moment.
        """
        foreign, owner, unknown = [], False, False
        for name, namespace in publishers:
            if name == UNKNOWN_NODE:
                unknown = True
                continue
            if node_matches(self.command_owner, name, namespace):
                owner = True
            elif not node_matches(self.open_loop_owner, name, namespace):
                foreign.append(f"{namespace.rstrip('/')}/{name}")
        if not unknown:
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

    def second_writer(self) -> str | None:
        """The fault condition while a second writer is on the graph, else None."""
        if not self.foreign:
            return None
        return ('second writer on /sea/motor/command: ' + ', '.join(self.foreign)
                + f' (owner {self.command_owner}, open loop {self.open_loop_owner})')

    def accepts(self, ahead: bool) -> bool:
        """Whether a command is accepted; ``ahead``: stamped after the newest sample.

        A refusal is counted, and :attr:`last_refusal` says why.
        """
        reason = None
        if self.foreign:
            self.refused_second_writer += 1
            reason = self.second_writer()
        elif ahead and self.mode == CONTROLLER:
            self.refused_ahead += 1
            reason = ('look-ahead motor command while the controller owns the interface '
                      '(only the sequencer, in a declared open-loop run, stamps ahead)')
        if reason is None:
            return True
        self.refused_total += 1
        self.last_refusal = reason
        return False
