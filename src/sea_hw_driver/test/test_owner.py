"""The driver's exclusive command claim (pure): owner, declared open loop, second writers."""

from sea_hw_driver.core import DriverCore, DriverState
from sea_hw_driver.owner import CONTROLLER, OPEN_LOOP, CommandClaim, node_matches

CONTROLLER_NODE = ('torque_controller', '/')
SEQUENCER_NODE = ('sequencer', '/')


def test_node_names_match_with_or_without_namespace():
    assert node_matches('torque_controller', 'torque_controller', '/bench')
    assert node_matches('/bench/torque_controller', 'torque_controller', '/bench')
    assert not node_matches('/torque_controller', 'torque_controller', '/bench')
    assert node_matches('/torque_controller', 'torque_controller', '/')


def test_look_ahead_only_once_the_owner_has_released_the_interface():
    claim = CommandClaim('torque_controller', 'sequencer')
    claim.update_graph([CONTROLLER_NODE, SEQUENCER_NODE])
    assert claim.mode == CONTROLLER
    assert claim.accepts(ahead=False)
    assert not claim.accepts(ahead=True)  # the 50 ms-ahead writer of issue 12
    assert claim.refused_ahead == 1 and 'look-ahead' in claim.last_refusal
    claim.owner_described(enabled=False)  # the sequencer silenced it: open loop declared
    assert claim.mode == OPEN_LOOP and claim.accepts(ahead=True)
    claim.owner_described(enabled=True)
    assert claim.mode == CONTROLLER and not claim.accepts(ahead=True)
    claim.update_graph([SEQUENCER_NODE])  # no controller on the graph: open loop
    assert claim.mode == OPEN_LOOP and claim.accepts(ahead=True)
    claim.update_graph([CONTROLLER_NODE, SEQUENCER_NODE])  # it came back: not described
    assert claim.owner_enabled is None and claim.mode == CONTROLLER


def test_second_writer_is_refused_latches_and_blocks_the_reset_until_gone():
    claim = CommandClaim('torque_controller', 'sequencer')
    core = DriverCore()
    core.process_sample([0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0], 0.0)
    core.command(0.1)
    assert claim.update_graph([CONTROLLER_NODE, ('intruder', '/lab')]) == ['/lab/intruder']
    assert claim.update_graph([CONTROLLER_NODE, ('intruder', '/lab')]) == []  # logged once
    core.owner_condition(claim.second_writer())
    assert core.state is DriverState.FAULTED and '/lab/intruder' in core.fault
    assert not claim.accepts(ahead=False) and claim.refused_second_writer == 1
    ok, msg = core.reset()
    assert not ok and 'second writer' in msg
    claim.update_graph([CONTROLLER_NODE])
    core.owner_condition(claim.second_writer())
    assert claim.accepts(ahead=False)
    core.process_sample([0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0], 0.001)
    core.command(0.1)
    ok, msg = core.reset()
    assert ok, msg
    assert claim.seen_foreign == {'/lab/intruder'}


UNNAMED = ('_NODE_NAME_UNKNOWN_', '_NODE_NAMESPACE_UNKNOWN_')


def test_an_unnamed_endpoint_without_the_owner_is_a_second_writer_only_if_it_stays():
    claim = CommandClaim('torque_controller', 'sequencer', unknown_grace_s=2.0)
    starting = [SEQUENCER_NODE, UNNAMED]
    assert claim.update_graph(starting, now_s=10.0) == []
    assert claim.update_graph(starting, now_s=11.9) == []
    assert claim.update_graph([SEQUENCER_NODE, CONTROLLER_NODE], now_s=12.0) == []
    assert claim.update_graph(starting, now_s=13.0) == []  # a new grace period
    assert claim.second_writer() is None
    assert claim.update_graph(starting, now_s=15.0) == ['(an endpoint of no identified ROS node)']
    assert 'no identified ROS node' in claim.second_writer()
    assert not claim.accepts(ahead=True)


def test_unnamed_endpoints_are_tolerated_while_the_owner_is_on_the_graph():
    """A killed controller's endpoint lingers for its 20 s lease, named or not (measured
    with Fast DDS), while the restarted one's is briefly unnamed: no false fault."""
    claim = CommandClaim('torque_controller', 'sequencer', unknown_grace_s=2.0)
    for now_s in (0.0, 5.0, 19.0, 25.0):  # dead owner unnamed, restarted owner named
        assert claim.update_graph([UNNAMED, CONTROLLER_NODE, SEQUENCER_NODE], now_s) == []
        assert claim.second_writer() is None and claim.unknown_tolerated == 1
    assert claim.accepts(ahead=False)
    # the owner's endpoint vanishes, the unnamed one stays: a grace period from now
    assert claim.update_graph([UNNAMED], now_s=26.0) == []
    assert claim.update_graph([UNNAMED], now_s=28.0) == ['(an endpoint of no identified ROS node)']
    # a named intruder is never tolerated, owner present or not
    claim = CommandClaim('torque_controller', 'sequencer')
    assert claim.update_graph([UNNAMED, CONTROLLER_NODE, ('intruder', '/')]) == ['/intruder']
    assert not claim.accepts(ahead=False)


def test_two_different_commands_for_one_sample_prove_a_second_source():
    claim = CommandClaim('torque_controller', 'sequencer', conflict_clear_commands=5)
    claim.update_graph([CONTROLLER_NODE, UNNAMED])  # e.g. a plain DDS writer, unnamed
    core = DriverCore()
    core.process_sample([0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0], 0.0)
    core.command(0.1)
    ms = 1_000_000
    assert not claim.observe(1 * ms, 2.0, ahead=False)
    assert not claim.observe(1 * ms, 2.0, ahead=False)  # a re-sent sample, same answer
    assert not claim.observe(2 * ms, float('nan'), ahead=False)
    assert not claim.observe(2 * ms, float('nan'), ahead=False)  # NaN is the same answer
    assert claim.second_writer() is None and claim.accepts(ahead=False)
    assert claim.observe(1 * ms, 40.0, ahead=False)  # a second answer to the sample at 1 ms
    reason = claim.second_writer()
    assert '2 and 40 N·m' in reason and 'sample at 0.001 s' in reason
    core.owner_condition(reason)
    assert core.state is DriverState.FAULTED and 'second source' in core.fault
    assert not claim.accepts(ahead=False) and claim.refused_second_writer == 1
    assert not core.reset()[0]
    # the writers keep disagreeing: the condition holds
    for k in range(3, 7):
        claim.observe(k * ms, 2.0, ahead=False)
        claim.observe(k * ms, 40.0, ahead=False)
    assert claim.conflict is not None and claim.conflicts_total == 5
    # the second source stops: five agreeing commands in a row clear the condition
    changed = [claim.observe(k * ms, 2.0, ahead=False) for k in range(7, 12)]
    assert changed == [False] * 4 + [True] and claim.second_writer() is None
    core.owner_condition(claim.second_writer())
    core.process_sample([0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0], 0.001)
    core.command(0.1)
    assert core.reset()[0]


def test_look_ahead_and_open_loop_commands_are_not_checked_for_conflicts():
    claim = CommandClaim('torque_controller', 'sequencer')
    claim.update_graph([CONTROLLER_NODE, SEQUENCER_NODE])
    assert not claim.observe(5, 1.0, ahead=True)
    assert not claim.observe(5, 2.0, ahead=False)  # the look-ahead one was not kept
    claim.owner_described(enabled=False)  # open loop: the sequencer zeroes what it sent
    assert not claim.observe(7, 3.0, ahead=False)
    assert not claim.observe(7, 0.0, ahead=False)
    assert claim.conflict is None and claim.conflicts_total == 0
