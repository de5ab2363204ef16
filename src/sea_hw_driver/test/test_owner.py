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


def test_an_endpoint_of_an_unidentified_node_is_a_second_writer_only_if_it_stays():
    claim = CommandClaim('torque_controller', 'sequencer', unknown_grace_s=2.0)
    starting = [CONTROLLER_NODE, ('_NODE_NAME_UNKNOWN_', '_NODE_NAMESPACE_UNKNOWN_')]
    assert claim.update_graph(starting, now_s=10.0) == []
    assert claim.update_graph(starting, now_s=11.9) == []
    assert claim.update_graph([CONTROLLER_NODE, SEQUENCER_NODE], now_s=12.0) == []
    assert claim.update_graph(starting, now_s=13.0) == []  # a new grace period
    assert claim.second_writer() is None
    assert claim.update_graph(starting, now_s=15.0) == ['(an endpoint of no identified ROS node)']
    assert 'no identified ROS node' in claim.second_writer()
