"""Issue 3: named experiments through the full graph, recorded, and re-simulated offline.

Four processes in lockstep (plant_sim, hw_driver, torque_controller,
sequencer, plus the sequencer's bag recorder) run short versions of two
thesis experiments.  The bag alone must be enough to re-simulate the run: the
offline runner, fed only the bag's metadata, must reproduce the recorded
spring torque (NRMSE below 2 %; the graph is deterministic, so in practice
it is exact).  An interrupted run must still leave a readable bag that says
why it ended.
"""

from __future__ import annotations

import json
import signal
import time
from datetime import datetime, timedelta, timezone

import numpy as np
import pytest

from sea_bag.reader import read_bag
from sea_bag.run_metadata import (
    CLOCK_LOCKSTEP,
    RUNNER_GRAPH,
    STATUS_ABORTED,
    STATUS_COMPLETED,
    RunMetadata,
)
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_experiments.graph import ros_args
from sea_experiments.launch_bench import start_simulated_bench
from sea_experiments.resim import resimulate
from sea_msgs_py import contract

SHORT = {
    'large_force_bandwidth': {'n_sines': 2, 'f_min_hz': 2.0, 'n_cycles': 4,
                              'settling_s': 0.25, 'rest_s': 0.2, 'settle_s': 0.2},
    # 4 and 6 Hz at half the thesis amplitude: at 2 Hz the full law drives the
    # lightly damped spring mode past the driver's 85 N·m spring limit
    'open_loop_sines': {'n_sines': 2, 'f_min_hz': 4.0, 'amplitude_law_nm_hz': 12.0,
                        'sine_duration_s': 1.0, 'rest_s': 0.2, 'settle_s': 0.2},
}


def run_through_graph(graph, tmp_path, experiment, params, timeout_s=240):
    plan = build_plan(experiment, params)
    plant = bench.bench_plant('thesis_sim', plan)
    start_simulated_bench(graph, plant)
    seq = graph.start_bench('sequencer', ros_args({
        'experiment': experiment, 'use_sim_time': True, 'bag_dir': str(tmp_path / 'bags'),
        **params}))
    rc = seq.process.wait(timeout_s)
    lines = [ln for ln in seq.log().splitlines() if ln.startswith('{')]
    assert lines, seq.log()[-2000:]
    return rc, json.loads(lines[-1]), seq


def plan_duration(meta):
    return float(meta['plan']['duration_s'])


def nrmse(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / (np.max(b) - np.min(b)))


@pytest.mark.parametrize('experiment', sorted(SHORT))
def test_graph_run_recorded_and_reproduced_offline(graph, tmp_path, experiment):
    params = SHORT[experiment]
    rc, result, seq = run_through_graph(graph, tmp_path, experiment, params)
    assert rc == 0 and result['status'] == STATUS_COMPLETED, seq.log()[-2000:]
    assert 'segment' in seq.log() and '%]' in seq.log()  # progress reported
    assert 'elapsed, about' in seq.log() and 's left' in seq.log()
    bag = read_bag(result['bag'])
    meta = RunMetadata.from_dict(bag.metadata)
    assert meta.end_status == STATUS_COMPLETED
    for key in ('experiment', 'plan', 'controller', 'driver', 'plant', 'start_time_utc',
                'software', 'plan_start_ns'):
        assert meta.get(key) not in (None, ''), key
    assert meta.plant['profile'] == 'thesis_sim'
    assert meta.driver['spring_torque_limit_nm'] > 0
    assert (meta.runner, meta.clock_mode) == (RUNNER_GRAPH, CLOCK_LOCKSTEP)
    # the bag clock is simulated; the metadata still says when the run started
    assert meta.start_time_ns < 10**12
    started = datetime.strptime(meta.start_time_utc, '%Y%m%dT%H%M%S.%fZ')
    assert abs(started.replace(tzinfo=timezone.utc) - datetime.now(timezone.utc)) < timedelta(
        minutes=30)
    # the controller configuration in the metadata is the one the bag shows in force
    described = bag.series(contract.TOPIC_CONTROLLER_DESCRIPTION)
    at_start = json.loads(described.texts[np.flatnonzero(
        described.log_ns <= meta.plan_start_ns)[-1]])
    assert meta.controller == at_start
    if meta.closed_loop:
        assert meta.controller == json.loads(described.texts[-1])
        assert {k: meta.controller[k] for k in meta.controller_requested} == \
            meta.controller_requested
        assert meta.controller['feedforward_scale'] == 0.0  # the PI law has none
    else:
        assert meta.controller['enabled'] is False  # silenced while the plan plays
    # every contract topic at full rate over the plan, no gaps
    t0 = meta['plan_start_ns']
    n_plan = int(round(plan_duration(meta) * 1000))
    wanted = t0 + 1_000_000 * np.arange(n_plan)
    for topic in (contract.TOPIC_SPRING_WRENCH, contract.TOPIC_JOINT_STATES,
                  contract.TOPIC_LOAD_CELL_WRENCH, contract.TOPIC_PRESSURE_A,
                  contract.TOPIC_PRESSURE_B, contract.TOPIC_MOTOR_COMMAND,
                  contract.TOPIC_RAW_SENSORS, contract.TOPIC_RAW_COMMAND,
                  contract.TOPIC_MOTOR_CURRENT, contract.TOPIC_PLANT_TRUTH):
        stamps = bag.series(topic).stamp_ns
        missing = np.setdiff1d(wanted, stamps)
        first_ms, last_ms = (missing[:3] - t0) // 10**6, (missing[-3:] - t0) // 10**6
        assert missing.size == 0, (f'{topic}: {missing.size} samples of the plan missing, '
                                   f'{first_ms} ... {last_ms} ms of {n_plan}')
    spring = bag.series(contract.TOPIC_SPRING_WRENCH)
    # re-simulate from the bag's metadata alone
    record = resimulate(meta)
    k_graph = (spring.stamp_ns - t0) // 1_000_000
    inside = (k_graph >= 0) & (k_graph < len(record.t_s))
    offline = record['spring_torque_nm'][k_graph[inside]]
    measured = spring['torque_z'][inside]
    assert inside.sum() > 0.95 * len(record.t_s)
    assert nrmse(measured, offline) < 0.02
    assert np.ptp(offline) > 5.0  # a real response, not two flat lines


def test_pendulum_inputs_act_at_their_stamps(graph, tmp_path):
    """The sequencer publishes the pendulum's external torque and ground reaction
    ``lookahead_periods`` (0.9 s) ahead; the plant must apply each at its own sample, as
    the offline runner does.  Stance on the pendulum with Winter's ground reaction
    tips the pendulum to its angle limit, so the run ends there, offline as in the graph:
    until then the graph's output angle is the offline run's.  (Applied on arrival, the
    inputs moved the pendulum 0.9 s early: 0.16 rad off 0.6 s into the plan.)"""
    params = {'output_mode': 'pendulum', 'repetitions': 1, 'moment_scale': 0.2}
    rc, result, seq = run_through_graph(graph, tmp_path, 'stance_torque_tracking', params)
    bag = read_bag(result['bag'])
    meta = RunMetadata.from_dict(bag.metadata)
    assert meta.end_status == STATUS_ABORTED and 'pendulum angle' in meta.end_reason, \
        seq.log()[-2000:]
    record = resimulate(meta)
    joints = bag.series(contract.TOPIC_JOINT_STATES)
    k_graph = (joints.stamp_ns - meta['plan_start_ns']) // 1_000_000
    inside = (k_graph >= 0) & (k_graph < len(record.t_s))
    offline = record['output_angle_rad'][k_graph[inside]]
    measured = joints.joint(contract.JOINT_OUTPUT)['position'][inside]
    assert inside.sum() > 0.95 * len(record.t_s)
    assert np.ptp(offline) > 0.2  # the pendulum swung
    assert nrmse(measured, offline) < 0.02


def test_interrupted_run_leaves_a_readable_bag(graph, tmp_path):
    params = {'n_sines': 3, 'f_min_hz': 2.0, 'n_cycles': 20, 'settling_s': 0.5}
    plan = build_plan('large_force_bandwidth', params)
    start_simulated_bench(graph, bench.bench_plant('thesis_sim', plan))
    seq = graph.start_bench('sequencer', ros_args({
        'experiment': 'large_force_bandwidth', 'use_sim_time': True,
        'bag_dir': str(tmp_path / 'bags'), **params}))
    deadline = time.monotonic() + 120
    while 'segment 2/' not in seq.log() and time.monotonic() < deadline:
        time.sleep(0.2)
    seq.process.send_signal(signal.SIGINT)
    rc = seq.process.wait(60)
    assert rc == 1
    result = json.loads([ln for ln in seq.log().splitlines() if ln.startswith('{')][-1])
    bag = read_bag(result['bag'])
    assert bag.metadata['end_status'] == STATUS_ABORTED
    assert 'SIGINT' in bag.metadata['end_reason']
    assert len(bag.series(contract.TOPIC_SPRING_WRENCH)) > 500


def test_unknown_experiment_parameter_is_refused(graph, tmp_path):
    seq = graph.start_bench('sequencer', ros_args({
        'experiment': 'open_loop_sines', 'amplitude_nm': 5.0}))
    assert seq.process.wait(60) == 2
    assert 'amplitude_nm' in seq.log() and 'Traceback' not in seq.log()
