"""PlanPlayer and the sequencer's state machine, without ROS.

The player must give every consumer the same inputs (the plan's signals on the
control-period grid), publish each look-ahead sample exactly once, announce segments
where the plan has them, report progress with an honest estimate of the time left, and
stop on the plan's angle range and on a driver fault.  The state machine must not start
the plan before the controller describes the settings it was sent: the configuration
it records with the plan start is the one in force (issue: metadata said
``feedforward_scale`` 1.0 while the bag's last controller description said 0.0).
"""

from __future__ import annotations

import numpy as np
import pytest

from sea_bag.grid import plan_time_s
from sea_bag.run_metadata import (
    CLOCK_LOCKSTEP,
    EVENT_PLAN_START,
    EVENT_PROGRESS,
    EVENT_RUN_END,
    EVENT_SEGMENT,
    STATUS_ABORTED,
    STATUS_COMPLETED,
)
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_experiments.offline import run_plan
from sea_experiments.player import BLOCK_PERIODS, PlanPlayer
from sea_experiments.sequencer import (
    CONTROLLER,
    DRIVER,
    PLANT,
    Action,
    BenchView,
    Phase,
    Sequencer,
    Timeouts,
)

P = 1_000_000  # ns
SINES = ('large_force_bandwidth', {'n_sines': 2, 'f_min_hz': 4.0, 'n_cycles': 2,
                                   'settling_s': 0.0, 'rest_s': 0.1, 'settle_s': 0.1})
SWING = ('swing_torque_tracking', {'repetitions': 1, 'rest_s': 0.2, 'ramp_s': 0.1,
                                   'settle_s': 0.1, 'body_mass_kg': 60.0,
                                   'angle_limits_rad': [-0.05, 0.05]})


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_inputs_are_the_plan_on_the_grid_and_zero_past_a_shortened_run():
    plan = build_plan(*SINES)
    player = PlanPlayer(plan, control_rate_hz=1000.0, duration_s=1.0)
    assert player.n_periods == 1000 and player.duration_s == 1.0
    inputs = player.inputs(-5, 3 * BLOCK_PERIODS)
    k = np.arange(-5, 3 * BLOCK_PERIODS)
    expected = plan.reference_nm(plan_time_s(k, P))
    expected[k >= 1000] = 0.0
    assert np.array_equal(inputs.reference_nm, expected)
    assert np.all(inputs.reference_nm[:5] == 0.0) and np.ptp(inputs.reference_nm) > 5.0
    # block by block or all at once: the same numbers to the bit
    pieces = np.concatenate([player.inputs(a, a + 7).reference_nm for a in range(0, 700, 7)])
    assert np.array_equal(pieces, inputs.reference_nm[5:705])


def test_lookahead_publishes_every_sample_once_and_counts_late_ones():
    player = PlanPlayer(build_plan(*SINES), control_rate_hz=1000.0, lookahead_periods=10)
    origin = 50 * P
    player.start(origin)
    first = player.due(origin - P)       # the tick before sample 0
    assert list(first.stamps_ns) == [origin + k * P for k in range(10)]
    assert player.due(origin - P) is None
    second = player.due(origin)
    assert list(second.stamps_ns) == [origin + 10 * P]
    later = player.due(origin + 30 * P)  # 29 ticks missed: nothing skipped, 20 late
    assert list(later.stamps_ns) == [origin + k * P for k in range(11, 41)]
    assert player.late_inputs == 20


def test_events_segments_progress_with_time_left_and_the_end():
    plan = build_plan(*SINES)
    clock = Clock()
    player = PlanPlayer(plan, control_rate_hz=1000.0, wall_clock=clock)
    start = player.start(0, controller={'kp': 1.3})
    assert start.kind == EVENT_PLAN_START and start['controller'] == {'kp': 1.3}
    events = []
    for k in range(player.n_periods + 1):
        clock.t = 0.002 * k              # the run goes at half real time
        events += player.tick(k * P)
    segments = [e for e in events if e.kind == EVENT_SEGMENT]
    assert [e['name'] for e in segments] == [s.name for s in plan.segments]
    for event, segment in zip(segments, plan.segments):
        k = round(event.stamp_ns / P)
        assert plan_time_s(k, P) >= segment.start_s > plan_time_s(k - 1, P)
        assert event['t_s'] == segment.start_s and 'segment' in event.text
    progress = [e for e in events if e.kind == EVENT_PROGRESS]
    assert [round(e['percent'] / 10) for e in progress] == list(range(1, 10))
    for e in progress:  # at half real time the rest takes twice the plan time left
        assert e['elapsed_wall_s'] == pytest.approx(2 * e['plan_time_s'])
        assert e['remaining_wall_s'] == pytest.approx(2 * (plan.duration_s - e['plan_time_s']),
                                                      rel=0.01)
        assert 'elapsed, about' in e.text and 'left' in e.text
    end = events[-1]
    assert end.kind == EVENT_RUN_END and end['status'] == STATUS_COMPLETED
    assert end.stamp_ns == player.n_periods * P and player.finished
    assert player.tick((player.n_periods + 1) * P) == []


def test_angle_range_and_driver_fault_stop_the_run():
    plan = build_plan(*SWING)
    player = PlanPlayer(plan, control_rate_hz=1000.0)
    player.start(0)
    assert all(e.kind != EVENT_RUN_END for e in player.tick(0, output_angle_rad=0.04))
    (end,) = [e for e in player.tick(P, output_angle_rad=0.06) if e.kind == EVENT_RUN_END]
    assert end['status'] == STATUS_ABORTED and 'left the range' in end['reason']
    player = PlanPlayer(plan, control_rate_hz=1000.0)
    player.start(0)
    end = player.tick(0, driver_fault='spring torque 90 N·m')[-1]
    assert player.status == STATUS_ABORTED and end.kind == EVENT_RUN_END
    assert end['reason'] == 'driver fault: spring torque 90 N·m'


def test_offline_runner_plays_the_player():
    plan = build_plan(*SINES)
    record = run_plan(plan, bench.bench_plant('thesis_sim', plan))
    player = PlanPlayer(plan, control_rate_hz=1000.0)
    assert np.array_equal(record['reference_nm'], player.inputs(0, player.n_periods).reference_nm)
    assert np.array_equal(record.t_s, plan_time_s(np.arange(player.n_periods), P))
    kinds = [e['event'] for e in record.events]
    assert kinds == [EVENT_PLAN_START] + [EVENT_SEGMENT] * len(plan.segments) + [EVENT_RUN_END]
    meta = record.metadata
    assert meta.controller['feedforward_scale'] == 0.0 == meta.controller_requested[
        'feedforward_scale']
    assert record.events[0]['controller'] == meta.controller


def test_offline_runner_stops_on_the_angle_range():
    plan = build_plan(*SWING)
    record = run_plan(plan, bench.bench_plant('thesis_sim', plan))
    assert record.status == STATUS_ABORTED and 'left the range' in record.reason
    assert abs(record['output_angle_rad'][-1]) > 0.05 >= np.max(np.abs(
        record['output_angle_rad'][:-1]))


# --------------------------------------------------------------------------
# The sequencer's state machine
# --------------------------------------------------------------------------
CONTROLLER_DEFAULTS = {'law': 'pi', 'mode': 'robot_in_control', 'feedback': 'spring',
                       'kp': 1.3, 'ki_per_s': 0.3, 'kd_s': 0.0, 'feedforward_scale': 1.0,
                       'enabled': True}


def _sequencer(plan, record=True, lockstep=True, **timeouts) -> Sequencer:
    return Sequencer(plan, control_rate_hz=1000.0, duration_s=None, lookahead_periods=5,
                     record=record, lockstep=lockstep, timeouts=Timeouts(**timeouts),
                     now_s=0.0)


def _bring_up(seq: Sequencer) -> None:
    seq.on_measurement(0.0)
    seq.on_description(DRIVER, {'spring_stiffness_nm_per_rad': 150.0})
    seq.on_driver_fault('')  # its /diagnostics status: no fault
    seq.on_description(PLANT, {'profile': 'thesis_sim', 'control_rate_hz': 500.0})
    seq.on_description(CONTROLLER, dict(CONTROLLER_DEFAULTS))


def test_sequencer_records_the_controller_configuration_in_force():
    plan = build_plan(*SINES)
    seq = _sequencer(plan)
    view = BenchView(controller_present=True, plant_announced=True, matched={'input': 0})
    assert seq.supervise(0.1, view).actions == [] and seq.phase is Phase.WAIT_BENCH
    _bring_up(seq)
    assert seq.supervise(0.2, view).actions == [Action.START_RECORDER]
    assert seq.period_ns == 2 * P  # the plant's rate
    early = seq.metadata()  # written when the recorder starts: before configuring
    assert early.controller['feedforward_scale'] == 1.0 and early.plan_start_ns is None
    assert early.clock_mode == CLOCK_LOCKSTEP and early.control_rate_hz == 500.0
    seq.recorder_started(0.3, {'input': 0})
    assert seq.supervise(0.4, view).actions == []  # recorder not matched yet
    step = seq.supervise(0.5, BenchView(True, True, {'input': 1}))
    assert step.actions == [Action.CONFIGURE] and seq.phase is Phase.CONFIGURING
    assert seq.settings()['feedforward_scale'] == 0.0  # PI: no feedforward
    seq.supervise(0.6, BenchView(True, True, {'input': 1}, answers=()))
    assert seq.phase is Phase.CONFIGURING  # answered, but the description is the old one
    assert seq.tick(10 * P).events == []
    seq.on_description(CONTROLLER, {**CONTROLLER_DEFAULTS, **seq.settings()})
    seq.supervise(0.7, BenchView(True, True, {'input': 1}, answers=()))
    assert seq.phase is Phase.RUNNING
    step = seq.tick(10 * P)
    start = step.events[0]
    assert start.kind == EVENT_PLAN_START and start['plan_start_ns'] == 12 * P
    assert start['controller']['feedforward_scale'] == 0.0
    assert start['controller'] == seq.descriptions[CONTROLLER]
    assert list(step.inputs.stamps_ns) == [12 * P + k * 2 * P for k in range(5)]


def test_sequencer_timeouts_refusals_and_abort():
    plan = build_plan(*SINES)
    seq = _sequencer(plan, bench_s=5.0)
    step = seq.supervise(6.0, BenchView(controller_present=False))
    (end,) = step.events
    assert seq.finished and end['status'] == STATUS_ABORTED
    assert 'bench not up within 5 s' in end['reason']
    assert 'no measurements from hw_driver' in end['reason']
    assert 'torque_controller not up' in end['reason']

    seq = _sequencer(plan, record=False, configure_s=2.0)
    _bring_up(seq)
    assert seq.supervise(0.1, BenchView(True, True)).actions == [Action.CONFIGURE]
    (end,) = seq.supervise(0.2, BenchView(True, True, answers=("kp: must be >= 0",))).events
    assert end['reason'] == 'controller refused the settings: kp: must be >= 0'

    seq = _sequencer(plan, record=False, configure_s=2.0)
    _bring_up(seq)
    seq.supervise(0.1, BenchView(True, True))
    (end,) = seq.supervise(2.5, BenchView(True, True, answers=())).events
    assert 'did not describe the requested settings within 2 s' in end['reason']

    seq = _sequencer(plan, record=False)
    _bring_up(seq)
    seq.supervise(0.1, BenchView(True, True))
    seq.on_description(CONTROLLER, {**CONTROLLER_DEFAULTS, **seq.settings()})
    seq.supervise(0.2, BenchView(True, True, answers=()))
    seq.tick(0)
    seq.tick(2 * P)
    step = seq.abort('interrupted by SIGINT (Ctrl-C)')
    assert seq.finished and seq.status == STATUS_ABORTED
    assert list(step.inputs.stamps_ns) == [4 * P] and step.inputs.reference_nm[0] == 0.0
    assert step.events[-1].stamp_ns == 4 * P


def test_open_loop_silences_the_controller_and_feeds_the_driver_zeros():
    plan = build_plan('open_loop_sines', {'n_sines': 1, 'f_min_hz': 4.0,
                                          'sine_duration_s': 0.2, 'rest_s': 0.1,
                                          'settle_s': 0.1})
    lockstep = _sequencer(plan, record=False, discovery_s=1.0)
    lockstep.on_measurement(0.0)
    lockstep.on_description(DRIVER, {})
    lockstep.on_driver_fault('')
    assert lockstep.supervise(1.5, BenchView()).actions == []  # a lockstep plant describes
    assert lockstep._bench_missing(1.5, BenchView()) == ['no plant description']
    seq = _sequencer(plan, record=False, lockstep=False, discovery_s=1.0)  # e.g. hardware
    seq.on_measurement(0.0)
    seq.on_description(DRIVER, {})
    seq.on_driver_fault('')
    assert seq.supervise(0.5, BenchView()).actions == []       # maybe a controller comes
    assert seq.supervise(1.5, BenchView()).actions == [Action.CONFIGURE]
    assert seq.settings() == {'enabled': False}
    step = seq.tick(0)
    assert step.inputs.motor_command_nm.tolist() == [0.0] and step.events == []
    seq.supervise(1.6, BenchView(answers=()))
    assert seq.phase is Phase.RUNNING
    steps = [seq.tick(k * P) for k in range(seq.player.n_periods + 1)]
    assert seq.finished and seq.status == STATUS_COMPLETED
    assert Action.RESTORE_CONTROLLER in steps[-1].actions
    published = np.concatenate([s.inputs.motor_command_nm for s in steps[:-1] if s.inputs])
    assert np.ptp(published) > 0.1
