"""A realtime run's answer delays, recorded in its bag, are replayed by the re-simulation.

The run: ``run_plan`` with a known random answer-delay schedule (late answers of 1-3
periods, some never applied), as the realtime driver would have applied them, written
to a bag.  ``resimulate(RunBag.open(bag))`` reads the schedule back from
``/sea/raw/command`` and reproduces the run sample for sample; the same run re-simulated
as lockstep (the schedule ignored) differs measurably.  No ROS graph.
"""

from __future__ import annotations

import numpy as np

from sea_bag.record_bag import RunBag, from_bag, to_bag
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_experiments.offline import run_plan
from sea_experiments.resim import answer_schedule, resimulate
from sea_hw_driver.timing import acting_answers

SINES = ('large_force_bandwidth', {'n_sines': 2, 'f_min_hz': 4.0, 'n_cycles': 2,
                                   'settling_s': 0.0, 'rest_s': 0.1, 'settle_s': 0.1})


def _schedule(n: int, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    delays = rng.choice([0, 1, 2, 3], size=n, p=[0.55, 0.25, 0.12, 0.08])
    delays[rng.random(n) < 0.05] = -1  # never applied
    return delays


def test_acting_answers_follow_the_driver_law():
    # answer 0 late by 2, answer 1 never applied, answer 2 in time, answer 3 late by 1
    acting = acting_answers([2, -1, 0, 1, 0])
    np.testing.assert_array_equal(acting, [-1, -1, 2, 2, 4])
    np.testing.assert_array_equal(acting_answers([0, 0, 0]), [0, 1, 2])


def test_realtime_run_is_reproduced_from_its_bag_delay_included(tmp_path):
    plan = build_plan(*SINES)
    params = bench.bench_plant('thesis_sim', plan)
    n = int(round(plan.duration_s * 1000.0)) + 10
    delays = _schedule(n)
    run = run_plan(plan, params, answer_delay_periods=delays, pre_roll_s=0.05)
    bag = to_bag(run, path=tmp_path / 'realtime_run')

    # the bag carries the schedule, exactly (missed answers included)
    opened = RunBag.open(bag)
    np.testing.assert_array_equal(answer_schedule(opened), delays[:run.n])
    read = from_bag(bag)
    np.testing.assert_array_equal(read.signals['answer_delay_periods'], delays[:run.n])

    again = resimulate(RunBag.open(bag))
    assert again.n == run.n
    np.testing.assert_allclose(again.signals['spring_torque_nm'],
                               run.signals['spring_torque_nm'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(again.signals['motor_torque_nm'],
                               run.signals['motor_torque_nm'], rtol=0, atol=1e-9)

    lockstep = resimulate(opened.metadata)  # the schedule ignored
    np.testing.assert_array_equal(lockstep.signals['answer_delay_periods'], 0)
    diff = lockstep.signals['spring_torque_nm'] - run.signals['spring_torque_nm']
    rms = float(np.sqrt(np.mean(diff ** 2)))
    spread = float(np.std(run.signals['spring_torque_nm']))
    assert rms > 0.01 * spread, (rms, spread)


def test_lockstep_records_have_zero_delays_and_a_record_without_them_writes_zeros(tmp_path):
    plan = build_plan(*SINES)
    run = run_plan(plan, bench.bench_plant('thesis_sim', plan), duration_s=0.2)
    np.testing.assert_array_equal(run.signals['answer_delay_periods'], 0)
    record = dict(run.signals)
    del record['answer_delay_periods']  # a record made before the field existed
    old = type(run)(run.t_s, record, run.raw, run.truth, run.metadata, status=run.status,
                    reason=run.reason, events=run.events, origin_ns=run.origin_ns)
    bag = to_bag(old, path=tmp_path / 'lockstep_run')
    np.testing.assert_array_equal(from_bag(bag).signals['answer_delay_periods'], 0)


def test_diagnosis_runner_replays_the_recorded_answer_schedule_as_run_plan_does():
    from sea_diagnosis.data import from_record, model_for
    from sea_diagnosis.runner import simulate
    from sea_plant_sim.params import load_profile

    plan = build_plan('large_force_bandwidth', {'n_cycles': 4, 'settling_s': 0.0,
                                                'n_sines': 2, 'f_min_hz': 2.0,
                                                'f_step_hz': 2.0, 'rest_s': 0.3,
                                                'settle_s': 0.2})
    plant = bench.bench_plant('thesis_bench', plan)
    n = int(round(plan.duration_s * 1000.0)) + 10
    record = run_plan(plan, plant, answer_delay_periods=_schedule(n, seed=3))
    run = from_record(record)
    model = model_for(run, load_profile('thesis_bench'))
    sim = simulate(run.setup, model, noise=True)  # the diagnosis' setup carries the schedule
    ignored = simulate(run.setup, model, noise=True,
                       answer_delay_periods=np.zeros(run.setup.n))
    for sig in ('spring_torque_nm', 'load_cell_torque_nm', 'motor_torque_nm',
                'pressure_a_pa'):
        scale = max(1.0, float(np.max(np.abs(record[sig]))))
        assert np.max(np.abs(sim[sig] - record[sig])) <= 1e-9 * scale, sig
    diff = ignored['spring_torque_nm'] - record['spring_torque_nm']
    assert np.sqrt(np.mean(diff ** 2)) > 0.01 * np.std(record['spring_torque_nm'])


def test_a_period_without_an_answer_reads_as_never_applied_not_held(tmp_path):
    plan = build_plan(*SINES)
    run = run_plan(plan, bench.bench_plant('thesis_sim', plan), duration_s=0.2,
                   answer_delay_periods=np.full(200, 2))
    signals = dict(run.signals)
    delays = signals['answer_delay_periods'].copy()
    delays[[0, 50, 51, 120]] = np.nan  # no answer recorded for these samples
    signals['answer_delay_periods'] = delays
    gappy = type(run)(run.t_s, signals, run.raw, run.truth, run.metadata, status=run.status,
                      reason=run.reason, events=run.events, origin_ns=run.origin_ns)
    read = answer_schedule(RunBag.open(to_bag(gappy, path=tmp_path / 'gappy_run')))
    expected = np.full(run.n, 2)
    expected[[0, 50, 51, 120]] = -1
    np.testing.assert_array_equal(read, expected)
