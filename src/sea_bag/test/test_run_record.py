"""Run record and metadata: schema checks, the time grid, to_bag/from_bag, old bags.

The two fixtures in ``data/`` are bags written by the software before the run record
(schema 1, commit a683bfe): a lockstep graph run through the sequencer and its
recorder (``large_force_bandwidth``, one 4 Hz sine, shortened to 0.25 s with
``duration_s``) and an offline run of the same plan cut at 0.3 s (sqlite3).
"""

from __future__ import annotations

import json
import shutil
import tarfile
from pathlib import Path

import numpy as np
import pytest

from sea_bag import BagError, BagRecorder, RunBag, RunMetadata, RunRecord, from_bag, to_bag
from sea_bag.grid import TimeGrid, periods_in, plan_time_s
from sea_bag.reader import read_bag
from sea_bag.run_metadata import (
    CLOCK_LOCKSTEP,
    CLOCK_OFFLINE,
    CUSTOM_DATA_KEY,
    EVENT_PLAN_START,
    EVENT_SEGMENT,
    RUNNER_GRAPH,
    RUNNER_OFFLINE,
    SCHEMA_VERSION,
    STATUS_ABORTED,
    STATUS_COMPLETED,
)
from sea_bag.signals import COMMAND_FIELDS, MEASUREMENT_FIELDS, NAMES, SIGNALS, signal
from sea_msgs_py import contract as c

DATA = Path(__file__).parent / 'data'
PERIOD_NS = 1_000_000


def _unpack(name: str, tmp_path: Path) -> Path:
    with tarfile.open(DATA / f'{name}.tar.xz') as tar:
        tar.extractall(tmp_path / name, filter='data')
    (bag,) = (tmp_path / name).iterdir()
    return bag


def _plan(duration_s: float = 0.5, control: str = 'closed_loop',
          output_mode: str = 'fixed') -> dict:
    half = duration_s / 2
    return {'name': 'step', 'control': control, 'output_mode': output_mode,
            'duration_s': duration_s,
            'segments': [{'name': 'settle', 'start_s': 0.0, 'end_s': half, 'kind': 'zero',
                          'meta': {'role': 'settle'}},
                         {'name': 'step_01', 'start_s': half, 'end_s': duration_s,
                          'kind': 'step', 'meta': {'role': 'measure', 'level_nm': 5.0}}]}


def _metadata(**changes) -> RunMetadata:
    values = dict(experiment='step', plan=_plan(), runner=RUNNER_OFFLINE,
                  clock_mode=CLOCK_OFFLINE, bench='simulated', control_rate_hz=1000.0,
                  duration_s=0.5, controller={'law': 'pi', 'kp': 1.3, 'enabled': True},
                  driver={'spring_stiffness_nm_per_rad': 150.0}, plant={'profile': 'x'},
                  plan_start_ns=0, start_time_utc='20250101T000000.000Z')
    values.update(changes)
    return RunMetadata(**values)


# --------------------------------------------------------------------------
# Metadata schema
# --------------------------------------------------------------------------
def test_metadata_is_a_checked_mapping_that_round_trips_through_json():
    meta = _metadata(extra={'operator': 'kim'})
    stored = json.loads(json.dumps(meta.to_dict()))
    assert list(stored)[0] == 'experiment' and stored['schema_version'] == SCHEMA_VERSION
    assert stored['operator'] == 'kim' and 'extra' not in stored
    again = RunMetadata.from_dict(stored)
    assert again == meta and again['driver'] == meta.driver and again.get('nope') is None
    assert meta.period_ns == PERIOD_NS and meta.closed_loop and not meta.pendulum


@pytest.mark.parametrize('change, words', [
    ({'control_rate_hz': 0.0}, 'control_rate_hz=0.0'),
    ({'control_rate_hz': float('nan')}, 'control_rate_hz=nan'),
    ({'runner': 'cloud'}, "runner='cloud'"),
    ({'clock_mode': 'sundial'}, "clock_mode='sundial'"),
    ({'plan': {'name': 'step'}}, 'plan'),
    ({'plan_start_ns': -5}, 'plan_start_ns=-5'),
    ({'controller': [1, 2]}, 'controller'),
    ({'end_status': 'finished'}, "end_status='finished'"),
    ({'experiment': ''}, "experiment=''"),
])
def test_metadata_refuses_invalid_fields_naming_them(change, words):
    with pytest.raises(BagError, match='run metadata') as info:
        _metadata(**change)
    assert words in str(info.value)
    with pytest.raises(BagError) as info:
        RunMetadata.from_dict({**_metadata().to_dict(), **change}, where='bag X')
    assert words in str(info.value) and 'bag X (schema version 2)' in str(info.value)


def test_metadata_refuses_a_newer_or_unknown_schema_naming_the_version():
    stored = {**_metadata().to_dict(), 'schema_version': SCHEMA_VERSION + 1}
    with pytest.raises(BagError, match=f'schema version {SCHEMA_VERSION + 1} is newer than '
                       'this software reads'):
        RunMetadata.from_dict(stored)
    with pytest.raises(BagError, match="schema version 'two' is not a version number"):
        RunMetadata.from_dict({**stored, 'schema_version': 'two'})
    with pytest.raises(BagError, match="no 'duration_s'"):
        RunMetadata.from_dict({k: v for k, v in _metadata().to_dict().items()
                               if k != 'duration_s'})


def test_schema_1_dicts_are_migrated():
    offline = {'experiment': 'step', 'plan': _plan(), 'controller': {'kp': 1.0}, 'driver': {},
               'plant': {'profile': 'thesis_sim'}, 'bench': 'simulated', 'runner': 'offline',
               'control_rate_hz': 1000.0, 'plan_start_ns': 0,
               'start_time_utc': '2025-01-01T10:00:00Z', 'software_version': '0.1.0',
               'start_time_ns': 0, 'software': {'numpy': '2.0'}, 'end_status': 'completed'}
    meta = RunMetadata.from_dict(offline)
    assert (meta.clock_mode, meta.duration_s) == (CLOCK_OFFLINE, 0.5)
    assert meta.software == {'numpy': '2.0', 'sea_experiments': '0.1.0'}
    assert meta.start_time_utc == '2025-01-01T10:00:00Z'
    graph = {**offline, 'runner': 'graph', 'start_time_utc': '19700101T000000.000Z',
             'duration_s': 0.3, 'plant': {'profile': 'withheld', 'values': {}}}
    meta = RunMetadata.from_dict(graph)
    assert meta.clock_mode == CLOCK_LOCKSTEP and meta.start_time_utc is None
    assert meta.duration_s == 0.3 and meta.plant is None
    realtime = RunMetadata.from_dict({**graph, 'start_time_ns': 1_700_000_000 * 10**9})
    assert realtime.clock_mode == 'realtime'


# --------------------------------------------------------------------------
# Signals and grid
# --------------------------------------------------------------------------
def test_one_table_of_signals():
    assert len(set(NAMES)) == len(SIGNALS) == len(MEASUREMENT_FIELDS) + len(COMMAND_FIELDS)
    assert signal('motor_torque_nm').shift_periods == 1  # applied over the period before
    with pytest.raises(BagError, match="unknown signal 'torque_spring_nm'"):
        signal('torque_spring_nm')  # one name per signal: the table's
    assert all(s.held for s in SIGNALS if s.name in COMMAND_FIELDS)
    topics = {t.name for t in c.TOPICS}
    assert all(s.topic in topics for s in SIGNALS if not s.derived)
    with pytest.raises(BagError, match="unknown signal 'torque'"):
        signal('torque')


def test_grid_on_grid_gaps_and_shift():
    grid = TimeGrid(5 * PERIOD_NS, PERIOD_NS, 10)
    assert grid.t_s[3] == 0.003 and grid.stamps_ns[0] == 5 * PERIOD_NS
    k = np.arange(-2, 12)          # samples before and after the run are ignored
    values = 2.0 * k
    placed = grid.place(grid.origin_ns + k * PERIOD_NS, values)
    assert placed.exact and np.array_equal(placed.values, 2.0 * np.arange(10))
    keep = ~np.isin(k, [3, 4, 7])  # three lost samples in two gaps
    lin = grid.place(grid.origin_ns + k[keep] * PERIOD_NS, values[keep])
    held = grid.place(grid.origin_ns + k[keep] * PERIOD_NS, values[keep], held=True)
    assert (lin.missing_periods, lin.gaps) == (3, 2)
    assert np.array_equal(lin.values, 2.0 * np.arange(10))     # a ramp: linear is exact
    assert list(held.values[2:9]) == [4.0, 4.0, 4.0, 10.0, 12.0, 12.0, 16.0]
    assert any('2 gaps' in n and 'resampled linearly' in n for n in lin.describe('x', grid))
    shifted = grid.place(grid.origin_ns + k * PERIOD_NS, values, shift_periods=1)
    assert np.array_equal(shifted.values[:-1], 2.0 * np.arange(1, 10))  # one period earlier
    assert grid.place(np.array([grid.origin_ns + 50 * PERIOD_NS]), np.ones(1)) is None


def test_grid_jitter_is_interpolated_at_the_grid_times_and_commands_held():
    grid = TimeGrid(0, PERIOD_NS, 200)
    rng = np.random.default_rng(3)
    stamps = np.arange(200) * PERIOD_NS + rng.integers(-300_000, 300_000, 200)
    slope = 7.0  # per s
    placed = grid.place(stamps, slope * stamps / 1e9)
    inner = slice(1, -1)
    assert placed.off_grid_ns > 0.1 * PERIOD_NS
    np.testing.assert_allclose(placed.values[inner], slope * grid.t_s[inner], atol=1e-12)
    held = grid.place(stamps, np.arange(200.0), held=True)
    # at each grid time: the last command stamped at or before it
    last = np.searchsorted(stamps, grid.stamps_ns + PERIOD_NS // 1000, side='right') - 1
    assert np.array_equal(held.values[inner], np.arange(200.0)[last[inner]])
    assert 'jitter' in held.describe('cmd', grid)[0]


# --------------------------------------------------------------------------
# to_bag / from_bag
# --------------------------------------------------------------------------
def _record(n: int, origin_ns: int = 0, **meta) -> RunRecord:
    rng = np.random.default_rng(1)
    signals = {name: rng.normal(size=n) for name in NAMES}
    signals['spring_deflection_rad'] = signals['actuator_angle_rad'] - signals['output_angle_rad']
    events = [{'event': EVENT_SEGMENT, 't_s': 0.25, 'index': 1, 'name': 'step_01',
               'kind': 'step', 'meta': {'role': 'measure'}}]
    return RunRecord(plan_time_s(np.arange(n), PERIOD_NS), signals,
                     rng.normal(size=(n, len(c.RAW_SENSOR_CHANNELS))),
                     rng.normal(size=(n, len(c.PLANT_TRUTH_NAMES))),
                     _metadata(plan_start_ns=origin_ns, **meta), events=events)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_record_round_trips_through_a_bag(tmp_path, storage):
    record = _record(500, origin_ns=37 * PERIOD_NS,
                     plan=_plan(output_mode='pendulum'), controller_requested={'kp': 1.3})
    path = to_bag(record, tmp_path, storage=storage)
    back = from_bag(path, raw=True, truth=True)
    assert back.n == record.n and np.array_equal(back.t_s, record.t_s)
    for name, values in record.signals.items():
        if name == 'motor_torque_nm':  # published with the next sample: the last is held
            assert np.array_equal(back[name][:-1], values[:-1])
            assert back[name][-1] == values[-2]
            continue
        assert np.array_equal(back[name], values), name
    assert np.array_equal(back.raw, record.raw) and np.array_equal(back.truth, record.truth)
    assert back.notes == [] and back.span_s == (0.0, 0.499)
    meta = back.metadata
    assert {k: meta[k] for k in record.metadata if k not in ('start_time_ns', 'end_status',
                                                             'end_time_ns', 'message_counts')
            } == {k: v for k, v in record.metadata.items()
                  if k not in ('start_time_ns', 'end_status', 'end_time_ns', 'message_counts')}
    assert meta.end_status == back.status == STATUS_COMPLETED
    bag = read_bag(path)
    assert json.loads(bag.series(c.TOPIC_CONTROLLER_DESCRIPTION).texts[-1]) == meta.controller
    kinds = [(e['event'], t) for e, t in zip(bag.events, bag.event_log_ns)]
    assert (EVENT_PLAN_START, 37 * PERIOD_NS) in kinds
    assert (EVENT_SEGMENT, (37 + 250) * PERIOD_NS) in kinds
    spring = bag.series(c.TOPIC_SPRING_WRENCH)
    assert spring.frame_id == c.FRAME_SPRING
    assert np.array_equal(spring.stamp_ns, (37 + np.arange(500)) * PERIOD_NS)
    # the applied motor torque of period k is published with sample k + 1
    effort = bag.series(c.TOPIC_JOINT_STATES).joint(c.JOINT_MOTOR)['effort']
    assert effort[0] == 0.0 and np.array_equal(effort[1:], record['motor_torque_nm'][:-1])


def test_topics_a_run_does_not_publish_are_not_written(tmp_path):
    record = _record(50, plan=_plan(control='open_loop'))
    bag = read_bag(to_bag(record, tmp_path))
    for topic in (c.TOPIC_TORQUE_REFERENCE, c.TOPIC_EXTERNAL_TORQUE, c.TOPIC_GROUND_REACTION):
        assert topic not in bag.topics
    back = RunBag.open(bag.path).record(['reference_nm', 'motor_command_nm'])
    assert list(back.signals) == ['motor_command_nm']
    assert 'is missing' in RunBag.open(bag.path).topic_problem('reference_nm')


def test_aborted_record_and_withheld_plant(tmp_path):
    record = _record(40)
    record.status, record.reason = STATUS_ABORTED, 'driver fault: spring torque 91 N·m'
    record.metadata = {**dict(record.metadata), 'plant': {'profile': 'withheld'}}
    bag = read_bag(to_bag(record, tmp_path))
    assert bag.metadata['end_status'] == STATUS_ABORTED and bag.metadata['plant'] is None
    assert c.TOPIC_PLANT_DESCRIPTION not in bag.topics
    assert 'FAULT' in bag.series(c.TOPIC_DIAGNOSTICS).messages[-1].status[0].message


def test_realtime_bag_with_jitter_and_lost_samples(tmp_path):
    """A wall-clock bench: stamps jitter about the grid and some messages are lost."""
    n, origin = 400, 1_700_000_000 * 10**9
    rng = np.random.default_rng(5)
    stamps = origin + np.arange(n) * PERIOD_NS + rng.integers(-200_000, 200_000, n)
    lost = rng.random(n) < 0.05
    lost[[0, -1]] = False
    meta = _metadata(runner=RUNNER_GRAPH, clock_mode='realtime', plan_start_ns=origin,
                     duration_s=0.4, plan=_plan(0.4))
    f_hz = 3.0
    with BagRecorder(tmp_path / 'rt', metadata=meta.to_dict(), start_ns=origin) as rec:
        for k in range(n):  # the sequencer stamps its inputs on the grid
            rec.write_wrench(c.TOPIC_TORQUE_REFERENCE, origin + k * PERIOD_NS, float(k))
        for k in np.flatnonzero(~lost):
            st = int(stamps[k])
            rec.write_wrench(c.TOPIC_SPRING_WRENCH, st,
                             np.sin(2 * np.pi * f_hz * (st - origin) / 1e9))
    back = from_bag(tmp_path / 'rt', ['spring_torque_nm', 'reference_nm'])
    assert back.n == n and back.resampled == ['spring_torque_nm']
    expected = np.sin(2 * np.pi * f_hz * back.t_s)
    assert np.max(np.abs(back['spring_torque_nm'] - expected)) < 2e-3  # no timing error
    assert np.array_equal(back['reference_nm'], np.arange(n, dtype=float))  # on the grid
    assert any('jitter' in note for note in back.notes)


# --------------------------------------------------------------------------
# Bags written before the run record (schema 1)
# --------------------------------------------------------------------------
def test_schema_1_graph_bag_reads_with_the_controller_in_force(tmp_path):
    path = _unpack('schema1_graph_lockstep', tmp_path)
    stored = read_bag(path).metadata
    assert 'schema_version' not in stored and stored['controller']['feedforward_scale'] == 1.0
    bag = RunBag.open(path)
    meta = bag.metadata
    assert (meta.runner, meta.clock_mode, meta.duration_s) == (RUNNER_GRAPH, CLOCK_LOCKSTEP,
                                                               0.25)
    assert meta.start_time_utc == path.name.split('_')[0]   # the wall clock, not 1970
    # the v1 metadata held the controller before the sequencer configured it
    assert meta.controller['feedforward_scale'] == 0.0 == meta.controller_requested[
        'feedforward_scale']
    assert any('schema-1 graph bag' in n for n in bag.notes)
    record = bag.record()
    assert record.n == periods_in(0.25, PERIOD_NS) == 250
    raw = read_bag(path)
    spring = raw.series(c.TOPIC_SPRING_WRENCH)
    k = (spring.stamp_ns - meta.plan_start_ns) // PERIOD_NS
    inside = (k >= 0) & (k < 250)
    assert np.array_equal(record['spring_torque_nm'][k[inside]], spring.torque_z[inside])
    assert record.status == STATUS_COMPLETED and record.span_s == (0.0, 0.249)


def test_schema_1_offline_bag_reads(tmp_path):
    path = _unpack('schema1_offline', tmp_path)
    record = from_bag(path)
    assert record.metadata.clock_mode == CLOCK_OFFLINE and record.n == 300
    assert record.metadata.software['sea_experiments'] == '0.1.0'
    spring = read_bag(path).series(c.TOPIC_SPRING_WRENCH)
    assert np.array_equal(record['spring_torque_nm'], spring.torque_z)
    applied = read_bag(path).series(c.TOPIC_JOINT_STATES).joint(c.JOINT_MOTOR)['effort']
    assert np.array_equal(record['motor_torque_nm'][:-1], applied[1:])


def test_bag_of_a_newer_schema_is_refused_naming_its_version(tmp_path):
    path = _unpack('schema1_offline', tmp_path)
    copy = tmp_path / 'newer'
    shutil.copytree(path, copy)
    meta_file = copy / 'metadata.yaml'
    text = meta_file.read_text()
    assert '{"experiment":' in text and CUSTOM_DATA_KEY in text
    meta_file.write_text(text.replace('{"experiment":', '{"schema_version":7,"experiment":'))
    with pytest.raises(BagError, match=r"bag 'newer': run metadata: schema version 7 is newer"):
        from_bag(copy)


def test_plan_start_event_gives_the_configuration_in_force(tmp_path):
    """The recorder's metadata is written before the controller is configured; the
    plan_start event carries what was in force (a repaired bag has only the former)."""
    early = _metadata(runner=RUNNER_GRAPH, clock_mode=CLOCK_LOCKSTEP, plan_start_ns=None,
                      controller={'law': 'pi', 'feedforward_scale': 1.0})
    with BagRecorder(tmp_path / 'g', metadata=early.to_dict(), start_ns=0) as rec:
        rec.event(5 * PERIOD_NS, EVENT_PLAN_START, plan_start_ns=5 * PERIOD_NS,
                  controller={'law': 'pi', 'feedforward_scale': 0.0})
        for k in range(5, 505):
            rec.write_wrench(c.TOPIC_SPRING_WRENCH, k * PERIOD_NS, 1.0)
    assert read_bag(tmp_path / 'g').metadata['plan_start_ns'] is None
    meta = RunBag.open(tmp_path / 'g').metadata
    assert meta.plan_start_ns == 5 * PERIOD_NS and meta.controller['feedforward_scale'] == 0.0
    assert from_bag(tmp_path / 'g', ['spring_torque_nm']).n == 500
