"""Issue 12.1, the sequencer's side: it acts on the driver's answer to a fault reset.

Real processes in lockstep (plant_sim, hw_driver, torque_controller, sequencer) and the
real ``/sea/driver/reset`` service; the sequencer finds a latched driver fault when it
starts and asks for a reset before it plays anything.

* **refused**: the driver's analog-input range is set below the pressure transducers'
  reading at atmosphere (0.17 V), a miswired sensor that never clears.  The driver
  refuses the reset, and the sequencer must abort with the driver's message and exit
  non-zero, without playing the plan (it used to take any answer as a success).
* **accepted**: the controller is killed (the watchdog latches) and restarted; the
  reset succeeds, and the run then plays and completes.
"""

from __future__ import annotations

import json
import time

from sea_bag.run_metadata import STATUS_ABORTED, STATUS_COMPLETED
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_experiments.graph import ros_args, wait_for
from sea_experiments.launch_bench import start_simulated_bench

PARAMS = {'n_sines': 1, 'f_min_hz': 4.0, 'n_cycles': 2, 'settling_s': 0.0,
          'rest_s': 0.1, 'settle_s': 0.2}


def _sequencer(graph, **extra):
    return graph.start_bench('sequencer', ros_args({
        'experiment': 'large_force_bandwidth', 'use_sim_time': True, 'record': False,
        **PARAMS, **extra}))


def _result(seq) -> dict:
    lines = [ln for ln in seq.log().splitlines() if ln.startswith('{')]
    assert lines, seq.log()[-3000:]
    return json.loads(lines[-1])


def _plant(graph, **driver):
    plan = build_plan('large_force_bandwidth', PARAMS)
    return start_simulated_bench(graph, bench.bench_plant('thesis_sim', plan), driver=driver)


def test_a_refused_reset_aborts_the_run_before_it_plays(graph):
    _plant(graph, signal_limit_v=0.1)
    driver = graph.nodes['hw_driver']
    assert wait_for(lambda: 'FAULT latched' in driver.log(), 120), driver.log()[-2000:]
    seq = _sequencer(graph)
    rc = seq.process.wait(120)
    result = _result(seq)
    assert rc == 1 and result['status'] == STATUS_ABORTED, seq.log()[-3000:]
    assert result['reason'].startswith('driver refused the fault reset: fault condition '
                                       'still present'), result
    assert 'out of range' in result['reason'], result
    assert 'segment 2/' not in seq.log()  # nothing played
    assert 'reset refused' in driver.log()


def test_an_accepted_reset_lets_the_run_play_to_the_end(graph):
    files = _plant(graph, watchdog_periods=20, answer_timeout_s=0.05)
    driver = graph.nodes['hw_driver']
    assert wait_for(lambda: 'law pi' in graph.nodes['torque_controller'].log(), 120)
    time.sleep(15.0)  # the controller drives the bench (the driver is ACTIVE)
    graph.nodes['torque_controller'].kill()
    assert wait_for(lambda: 'FAULT latched' in driver.log(), 120), driver.log()[-2000:]
    graph.start_bench('torque_controller', ros_args(params_file=files['torque_controller']))
    seq = _sequencer(graph)
    rc = seq.process.wait(240)
    result = _result(seq)
    log = seq.log()
    assert 'resetting' in log, log[-3000:]
    assert rc == 0 and result['status'] == STATUS_COMPLETED, log[-3000:]
    assert 'reset: fault cleared' in driver.log()
