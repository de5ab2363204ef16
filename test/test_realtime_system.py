"""Issue 9: a realtime run at 250 Hz under the sequencer, on the wall clock.

``plant_sim`` samples on the wall clock like a DAQ (it does not wait for the
controller); ``hw_driver`` applies each answer when it arrives and counts late
ones; the sequencer records the run.  The run must end completed (no driver
fault: no watchdog trip), at least 99 % of the plan's samples must have been
answered within their period, as the bag itself shows (the answer delay the
driver stamps on every ``/sea/raw/command``), and ``analyze`` must read the bag.

Robust on a loaded 2-core CI machine: the three bench nodes run in one process
(``bench_nodes``, the composite executable: no inter-process hop inside the
loop), under SCHED_FIFO
where the OS allows it (``Graph.rt_priority``; otherwise normal scheduling),
250 Hz leaves 4 ms per period, and the in-time share is counted over the plan
only.  The controller starts silent (``armed=False``): the driver keeps the
output cut until the sequencer enables the controller at the run's start, as
on a real bench, so the start-up's discovery never meets a closed loop.
"""

from __future__ import annotations

import json

import numpy as np

from sea_bag.reader import read_bag
from sea_bag.run_metadata import STATUS_COMPLETED, RunMetadata
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_experiments.graph import ros_args
from sea_experiments.launch_bench import start_simulated_bench
from sea_experiments.sched import REALTIME_PRIORITY
from sea_msgs_py import contract

RATE_HZ = 250.0
EXPERIMENT = 'large_force_bandwidth'
# two sines, 2 and 4 Hz class, about 10 s of plan
PARAMS = {'n_sines': 2, 'f_min_hz': 2.0, 'n_cycles': 8, 'settling_s': 0.5,
          'rest_s': 0.2, 'settle_s': 0.5}


def test_realtime_run_at_250_hz_answers_in_time_and_analyses(graph, tmp_path):
    plan = build_plan(EXPERIMENT, PARAMS)
    assert 8.0 <= plan.duration_s <= 14.0, plan.duration_s
    # the sequencer and its recorder start later: normal scheduling, below the loop
    start_simulated_bench(graph, bench.bench_plant('thesis_sim', plan), clock_mode='realtime',
                          control_rate_hz=RATE_HZ, armed=False, composite=True,
                          rt_priority=REALTIME_PRIORITY)
    seq = graph.start_bench('sequencer', ros_args({
        'experiment': EXPERIMENT, 'use_sim_time': False, 'control_rate_hz': RATE_HZ,
        'bag_dir': str(tmp_path / 'bags'), **PARAMS}))
    rc = seq.process.wait(plan.duration_s + 180)
    lines = [ln for ln in seq.log().splitlines() if ln.startswith('{')]
    assert lines, seq.log()[-2000:]
    result = json.loads(lines[-1])
    logs = {n: p.log()[-1500:] for n, p in graph.nodes.items()}
    assert rc == 0 and result['status'] == STATUS_COMPLETED, (result, logs)

    bag = read_bag(result['bag'])
    meta = RunMetadata.from_dict(bag.metadata)
    period_ns = int(round(1e9 / RATE_HZ))
    t0 = meta['plan_start_ns']
    t1 = t0 + int(round(plan.duration_s * 1e9))
    sensors = bag.series(contract.TOPIC_RAW_SENSORS).stamp_ns
    in_plan = sensors[(sensors >= t0) & (sensors < t1)]
    # the bench held the wall-clock rate: one sample per period over the plan
    expected = (t1 - t0) // period_ns
    assert in_plan.size >= 0.99 * expected, (in_plan.size, expected)
    assert np.all(np.diff(in_plan) % period_ns == 0)

    commands = bag.series(contract.TOPIC_RAW_COMMAND)
    delay = commands.joint(contract.RAW_ANSWER_DELAY)['position']
    on_time = set(commands.stamp_ns[delay == 0].tolist())
    answered_in_time = sum(1 for s in in_plan.tolist() if s in on_time)
    share = answered_in_time / in_plan.size
    print(f'{100 * share:.2f} % of {in_plan.size} plan samples answered in time')
    assert share >= 0.99, f'{100 * share:.2f} % of {in_plan.size} samples answered in time'

    from sea_analysis.playback.options import AnalysisOptions
    from sea_analysis.playback.pipeline import run_analysis

    _, outcomes = run_analysis([bag.path], AnalysisOptions(), out=tmp_path / 'analysis',
                               plots=False)
    assert outcomes and outcomes[0].analysis.results
