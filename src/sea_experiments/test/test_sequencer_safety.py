"""The sequencer acts on a refused fault reset and on a lost recorder (issue 12).

A reset the driver answers with ``success: false`` must abort the run with the
driver's message (before, any answer counted as done); an accepted reset must not
start the plan until the driver reports the fault cleared.  A recorder that dies,
stops sending heartbeats, or stops writing while the bench runs must abort the run
at once with ``recorder lost`` and zero inputs from the next sample.
"""

from __future__ import annotations

from sea_bag.run_metadata import STATUS_ABORTED
from sea_experiments.experiments import build_plan
from sea_experiments.sequencer import (
    CONTROLLER,
    DRIVER,
    PLANT,
    RECORDER_LOST,
    Action,
    BenchView,
    Phase,
    RecorderHealth,
    Sequencer,
    Timeouts,
)

P = 1_000_000  # ns
SINES = ('large_force_bandwidth', {'n_sines': 1, 'f_min_hz': 4.0, 'n_cycles': 2,
                                   'settling_s': 0.0, 'rest_s': 0.1, 'settle_s': 0.1})
CONTROLLER_DEFAULTS = {'law': 'pi', 'mode': 'robot_in_control', 'feedback': 'spring',
                       'kp': 1.3, 'ki_per_s': 0.3, 'kd_s': 0.0, 'feedforward_scale': 1.0,
                       'enabled': True}


def _described(plan=SINES, record: bool = False, **timeouts: float) -> Sequencer:
    """A sequencer for ``plan`` that has seen the bench measure and describe itself
    (the driver's state not yet reported)."""
    seq = Sequencer(build_plan(*plan), control_rate_hz=1000.0, duration_s=None,
                    lookahead_periods=5, record=record, lockstep=True,
                    timeouts=Timeouts(**timeouts), now_s=0.0)
    seq.on_measurement(0.0)
    seq.on_description(DRIVER, {})
    seq.on_description(PLANT, {'profile': 'thesis_sim', 'control_rate_hz': 1000.0})
    seq.on_description(CONTROLLER, dict(CONTROLLER_DEFAULTS))
    return seq


def _configuring(fault: str = '', record: bool = False) -> Sequencer:
    seq = _described(record=record, configure_s=5.0, recorder_stall_s=1.0)
    seq.on_driver_fault(fault)
    seq.supervise(0.1, BenchView(True, True))
    if record:
        seq.recorder_started(0.1, {})
        seq.supervise(0.2, BenchView(True, True))
    assert seq.phase is Phase.CONFIGURING
    seq.on_description(CONTROLLER, {**CONTROLLER_DEFAULTS, **seq.settings()})
    return seq


def test_a_refused_reset_aborts_with_the_drivers_message():
    seq = _configuring('watchdog: no command for 20 periods')
    assert seq.reset_fault
    step = seq.supervise(0.3, BenchView(True, True, answers=(),
                                        reset=(False, 'no motor command is arriving')))
    (end,) = step.events
    assert seq.finished and seq.status == STATUS_ABORTED
    assert end['reason'].startswith('driver refused the fault reset: no motor command')
    assert 'watchdog' in end['reason']


def test_an_accepted_reset_waits_for_the_fault_to_clear():
    seq = _configuring('spring torque 85.3 N·m beyond the 85.0 N·m limit')
    accepted = BenchView(True, True, answers=(), reset=(True, 'reset'))
    seq.supervise(0.3, BenchView(True, True, answers=()))  # reset still pending
    assert seq.phase is Phase.CONFIGURING
    seq.supervise(0.4, accepted)
    assert seq.phase is Phase.CONFIGURING  # diagnostics still show the fault
    seq.on_driver_fault('')
    seq.supervise(0.5, accepted)
    assert seq.phase is Phase.RUNNING
    # a fault that never clears ends the wait with the reason
    seq = _configuring('pressure 1.2e7 Pa beyond the limit')
    (end,) = seq.supervise(6.0, accepted).events
    assert 'still reports the fault after the reset' in end['reason']


def test_a_closed_loop_reset_waits_until_the_controller_runs_the_settings():
    # after a watchdog fault the controller is restarted; the driver accepts a reset only
    # once valid commands arrive again, so the reset goes out once the controller answers
    # and describes the settings (a fresh clone's run was refused when sent before)
    seq = _described(configure_s=5.0)
    seq.on_driver_fault('command watchdog: no valid motor command for 20 periods')
    step = seq.supervise(0.1, BenchView(True, True))
    assert step.actions == [Action.CONFIGURE] and seq.reset_fault
    assert Action.RESET_DRIVER not in seq.supervise(0.2, BenchView(True, True)).actions
    # answered, but not yet describing the settings: still no reset
    assert Action.RESET_DRIVER not in seq.supervise(
        0.3, BenchView(True, True, answers=())).actions
    seq.on_description(CONTROLLER, {**CONTROLLER_DEFAULTS, **seq.settings()})
    step = seq.supervise(0.4, BenchView(True, True, answers=()))
    assert step.actions == [Action.RESET_DRIVER] and 'resetting' in step.warnings[0]
    assert Action.RESET_DRIVER not in seq.supervise(
        0.5, BenchView(True, True, answers=())).actions  # once
    seq.on_driver_fault('')
    seq.supervise(0.6, BenchView(True, True, answers=(), reset=(True, 'reset')))
    assert seq.phase is Phase.RUNNING
    # a controller that answers but never runs the settings: no reset is sent, and the
    # run ends after configure_s saying what is missing
    seq = _described(configure_s=5.0)
    seq.on_driver_fault('command watchdog: no valid motor command for 20 periods')
    seq.supervise(0.1, BenchView(True, True))
    (end,) = seq.supervise(5.5, BenchView(True, True, answers=())).events
    assert not seq.reset_sent
    assert 'did not describe the requested settings' in end['reason'], end['reason']


def test_an_open_loop_reset_goes_out_with_the_settings():
    # open loop: the sequencer itself sends the commands once the plan runs; nothing to
    # wait for
    seq = _described(('open_loop_sines', {'n_sines': 1, 'min_cycles': 1}), configure_s=5.0)
    seq.on_driver_fault('spring torque 85.3 N·m beyond the 85.0 N·m limit')
    step = seq.supervise(0.1, BenchView(True, True))
    assert not seq.closed_loop
    assert step.actions == [Action.CONFIGURE, Action.RESET_DRIVER]


def test_no_reset_needed_no_reset_waited_for():
    seq = _configuring()
    assert not seq.reset_fault
    seq.supervise(0.3, BenchView(True, True, answers=()))
    assert seq.phase is Phase.RUNNING


def test_the_plan_waits_until_the_bag_holds_the_controllers_new_settings():
    # the recorder logs a description when it arrives: had the plan started first, the
    # bag would show the old settings in force at the plan start
    seq = _configuring(record=True)
    behind = RecorderHealth(True, None, 0.3, 10, descriptions_recorded=False)
    step = seq.supervise(0.3, BenchView(True, True, answers=(), recorder=behind))
    assert seq.phase is Phase.CONFIGURING and not step.warnings
    seq.supervise(0.4, BenchView(True, True, answers=(),
                                 recorder=RecorderHealth(True, None, 0.4, 12)))
    assert seq.phase is Phase.RUNNING
    # a recorder that never confirms delays the start by configure_s at most, and says so
    seq = _configuring(record=True)
    seq.supervise(0.3, BenchView(True, True, answers=(), recorder=behind))
    step = seq.supervise(5.3, BenchView(True, True, answers=(), recorder=RecorderHealth(
        True, None, 5.3, 10, descriptions_recorded=False)))
    assert seq.phase is Phase.RUNNING
    assert any('has not received the controller' in w for w in step.warnings)


def _running(record: bool = True) -> Sequencer:
    seq = _configuring(record=record)
    seq.supervise(0.3, BenchView(True, True, answers=(),
                                 recorder=RecorderHealth(True, None, 0.3, 10)))
    assert seq.phase is Phase.RUNNING
    seq.tick(0)
    seq.tick(P)
    return seq


def test_a_dead_recorder_aborts_at_once_with_zero_inputs():
    seq = _running()
    step = seq.supervise(0.4, BenchView(True, True, answers=(),
                                        recorder=RecorderHealth(False, -9, 0.3, 10)))
    assert seq.finished and seq.status == STATUS_ABORTED
    assert seq.reason.startswith(f'{RECORDER_LOST}: the bag_recorder process ended')
    assert '-9' in seq.reason
    assert step.inputs.reference_nm.tolist() == [0.0]
    assert step.inputs.stamps_ns.tolist() == [2 * P]


def test_a_silent_or_idle_recorder_counts_as_lost():
    seq = _running()
    healthy = RecorderHealth(True, None, 1.2, 10)
    seq.supervise(0.5, BenchView(True, True, recorder=healthy))
    assert not seq.finished  # heartbeat 0 s old; writes counted from here
    seq.supervise(1.3, BenchView(True, True, recorder=RecorderHealth(True, None, 1.3, 50)))
    seq.supervise(2.2, BenchView(True, True, recorder=RecorderHealth(True, None, 2.2, 90)))
    assert not seq.finished
    step = seq.supervise(3.5, BenchView(True, True, recorder=RecorderHealth(True, None, 2.2, 90)))
    assert seq.finished and 'no heartbeat for 1.3 s' in seq.reason and step.events

    seq = _running()
    beat = 0.4
    for now in (0.4, 0.9, 1.5):  # heartbeats go on, the count does not move
        seq.supervise(now, BenchView(True, True, recorder=RecorderHealth(True, None, now, 10)))
        beat = now
    assert not seq.finished  # the bench did not advance either: nothing to write
    seq.tick(2 * P)
    seq.supervise(beat + 0.1, BenchView(True, True, recorder=RecorderHealth(True, None,
                                                                           beat + 0.1, 10)))
    assert seq.finished and 'wrote nothing for' in seq.reason


def test_the_plan_waits_for_the_drivers_state():
    """Until the driver's /diagnostics status is in, a latched fault would go unseen:
    the bench is not up, and no configure (hence no reset) is decided."""
    seq = _described(bench_s=2.0)
    assert not seq.supervise(0.1, BenchView(True, True)).actions
    assert seq.phase is Phase.WAIT_BENCH
    seq.on_driver_fault('sensor pressure_a_v out of range: 0.834 V')
    seq.supervise(0.2, BenchView(True, True))
    assert seq.phase is Phase.CONFIGURING and seq.reset_fault
    # a driver that never reports its state ends the wait with the reason
    seq = Sequencer(build_plan(*SINES), control_rate_hz=1000.0, duration_s=None,
                    lookahead_periods=5, record=False, lockstep=True,
                    timeouts=Timeouts(bench_s=2.0), now_s=0.0)
    seq.on_measurement(0.0)
    (end,) = seq.supervise(2.5, BenchView(True, True)).events
    assert 'no driver status on /diagnostics' in end['reason']
