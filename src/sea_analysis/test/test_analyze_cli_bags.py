"""The ``analyze`` tool on real bags from the offline runner (thesis_sim and thesis_bench).

Bags are short versions of the thesis experiments, simulated once per session.
The figures are checked against physics (the open-loop transmission, the
plant's spring stiffness) and against the analysis library run on the same
arrays read straight from the bag; bad input must give one line on stderr, a
non-zero exit status and no output directory.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sea_analysis import analyze_stepped_sine, tracking_metrics, welch_h1
from sea_analysis.cli.analyze import main
from sea_analysis.requirements import verdict_bandwidth
from sea_bag import BagRecorder
from sea_bag.reader import read_bag
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_experiments.offline import run_plan
from sea_experiments.recording import write_record_bag
from sea_msgs_py import contract as c

SHORT = {
    'open_loop': ('thesis_sim', 'open_loop_sines', {
        'amplitude_law_nm_hz': 1.0, 'n_sines': 3, 'f_min_hz': 0.5, 'f_step_hz': 1.5,
        'sine_duration_s': 2.0, 'min_cycles': 4, 'rest_s': 0.5, 'settle_s': 0.2}),
    'large_sim': ('thesis_sim', 'large_force_bandwidth', {
        'n_cycles': 8, 'settling_s': 0.0, 'n_sines': 5, 'f_min_hz': 2.0, 'f_step_hz': 3.0,
        'rest_s': 0.5, 'settle_s': 0.2}),
    'large_bench': ('thesis_bench', 'large_force_bandwidth', {
        'n_cycles': 8, 'settling_s': 0.0, 'n_sines': 5, 'f_min_hz': 2.0, 'f_step_hz': 3.0,
        'rest_s': 0.5, 'settle_s': 0.2}),
    'calibration_sim': ('thesis_sim', 'spring_calibration', {
        'n_steps': 4, 'step_nm': 15.0, 'step_interval_s': 2.0, 'ramp_s': 0.3,
        'unload_s': 0.5}),
    'calibration_bench': ('thesis_bench', 'spring_calibration', {
        'n_steps': 4, 'step_nm': 15.0, 'step_interval_s': 2.0, 'ramp_s': 0.3,
        'unload_s': 0.5}),
    'stance': ('thesis_sim', 'stance_torque_tracking', {
        'repetitions': 2, 'rest_s': 0.3, 'ramp_s': 0.2, 'settle_s': 0.2,
        'body_mass_kg': 60.0}),
    'swing': ('thesis_sim', 'swing_torque_tracking', {
        'repetitions': 2, 'rest_s': 0.3, 'ramp_s': 0.2, 'settle_s': 0.2, 'body_mass_kg': 60.0,
        'angle_limits_rad': [-3.0, 3.0]}),
    'zero_impedance': ('thesis_sim', 'zero_impedance', {
        'duration_s': 8.0, 'fade_s': 0.3, 'settle_s': 0.2, 'band_low_hz': 1.0}),
    'multisine': ('thesis_sim', 'multisine', {
        'period_s': 2.0, 'periods': 4, 'f_min_hz': 0.5, 'n_lines': 15, 'settle_s': 0.2}),
}


@pytest.fixture(scope='session')
def bags(tmp_path_factory):
    """Name -> (bag path, plant params); every run completes."""
    root = tmp_path_factory.mktemp('analyze_bags')
    out = {}
    for key, (profile, name, params) in SHORT.items():
        plan = build_plan(name, params)
        plant = bench.bench_plant(profile, plan)
        record = run_plan(plan, plant)
        assert record.status == 'completed', (key, record.reason)
        out[key] = (write_record_bag(record, root / key), plant)
    return out


def _cli(capsys, *args) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def _analysis(out_dir: Path) -> dict:
    return json.loads((out_dir / 'analysis.json').read_text())


def _one_line_error(rc: int, err: str) -> str:
    assert rc != 0
    assert 'Traceback' not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: '), err
    return lines[0]


def _arrays(bag: Path, *topics: str) -> list[np.ndarray]:
    """Plan time (offline bags: plan time 0 = bag time 0) and torque_z of wrench topics,
    straight from the bag."""
    rec = read_bag(bag)
    series = [rec.series(t) for t in topics]
    return [series[0].t_rel_s(0)] + [s.torque_z for s in series]


def md_text(out_dir: Path) -> str:
    return (out_dir / 'report.md').read_text()


def _no_leftovers(parent: Path, stem: str) -> None:
    assert not [p for p in parent.iterdir() if stem in p.name and p.name != stem
                and 'analysis' in p.name], list(parent.iterdir())


# --------------------------------------------------------------------------
# Stepped sines
# --------------------------------------------------------------------------
def test_open_loop_gain_is_the_transmission_below_resonance(bags, tmp_path, capsys):
    bag, plant = bags['open_loop']
    rc, out, err = _cli(capsys, bag, '--out', tmp_path / 'a', '--no-plots')
    assert rc == 0, err
    assert err == ''
    fig = _analysis(tmp_path / 'a')['bags'][0]['figures']
    assert fig['input_signal'] == 'pump_torque_nm'
    assert 'applied by the driver' in fig['input_source']
    lowest = fig['lines'][0]
    assert lowest['frequency_hz'] == 0.5 and lowest['measurable']
    # |U -> T_spring| = r / (1 - (f/fn)^2): hydraulic ratio r = D_a / D_p and the spring
    # against the motor inertia reflected through gearbox and pump (fixed end).
    v = plant.values
    r = plant.hydraulic_ratio
    inertia = ((v['motor.rotor_inertia_kgm2'] * v['gearbox.ratio'] ** 2
                + v['pump.rotor_inertia_kgm2']) * r ** 2 + v['actuator.inertia_kgm2'])
    fn_hz = np.sqrt(v['spring.stiffness_nm_per_rad'] / inertia) / (2 * np.pi)
    expected = r / (1 - (0.5 / fn_hz) ** 2)
    assert 10 ** (lowest['gain_db'] / 20) == pytest.approx(expected, rel=0.08)
    assert lowest['phase_deg'] < 0          # the torque lags the input
    assert lowest['input_amplitude_nm'] == pytest.approx(2.0, rel=0.01)   # A_m / f
    assert lowest['saturated_pct'] == 0.0         # 2 N·m at the pump: far from the limit
    assert abs(lowest['disagreement_db']) < 0.05       # ideal sensors on thesis_sim


def test_closed_loop_bandwidth_matches_the_library_on_the_same_arrays(bags, tmp_path, capsys):
    bag, _ = bags['large_sim']
    rc, out, err = _cli(capsys, bag, '--out', tmp_path / 'lf')
    assert rc == 0, err
    data = _analysis(tmp_path / 'lf')
    entry = data['bags'][0]
    fig = entry['figures']
    t, ref, spring, load_cell = _arrays(bag, c.TOPIC_TORQUE_REFERENCE, c.TOPIC_SPRING_WRENCH,
                                        c.TOPIC_LOAD_CELL_WRENCH)
    plan = build_plan(*SHORT['large_sim'][1:])
    segs = [(s.start_s, s.end_s, s.meta['frequency_hz']) for s in plan.measure_segments()]
    # Drive limit: the driver's 12 A x torque constant, on the motor effort of
    # /sea/joint_states (the torque applied over the period before each stamp).
    effort = read_bag(bag).series(c.TOPIC_JOINT_STATES).joint(c.JOINT_MOTOR)['effort']
    applied = np.append(effort[1:], effort[-1])
    limit_nm = 12.0 * 0.0056 * 60.0 / (2 * np.pi)
    at_limit = np.abs(applied) >= 0.995 * limit_nm
    lib = analyze_stepped_sine(t, ref, spring, segs, y2=load_cell, at_limit=at_limit)
    for key, summary in (('spring', lib.summary), ('load_cell', lib.summary_output2)):
        for name in ('bandwidth_unit_hz', 'bandwidth_low_ref_hz', 'bandwidth_criteria_hz',
                     'unity_crossover_hz', 'peak_frequency_hz', 'resonance_peak_db',
                     'low_frequency_gain_db'):
            got, want = fig[key][name], getattr(summary, name)
            assert got['status'] == want.status, (key, name)
            if want.value is not None:
                assert got['value'] == pytest.approx(want.value, rel=1e-9), (key, name)
    assert [ln['gain_db'] for ln in fig['lines']] == pytest.approx(
        [ln.gain_db for ln in lib.lines])
    # The 24/f N·m sweep drives the EC60 into its current limit above the lowest line.
    assert [ln['saturated_pct'] for ln in fig['lines']] == pytest.approx(
        [ln.saturated_pct for ln in lib.lines], abs=0.5)
    assert fig['lines'][0]['saturated_pct'] == 0.0 and fig['saturated_max_pct'] > 5.0
    # Closed loop at the lowest line tracks within ~1 dB; both torques agree on the fixed end.
    assert abs(fig['lines'][0]['gain_db']) < 1.0
    assert fig['disagreement_max_abs_db'] < 0.2
    # Verdict on the load-cell lines against the criteria, with the amplitude caveat of
    # sec. 6.5.  (Revised: it used to follow the first -3 dB crossing alone.)
    (large,) = [v for v in entry['verdicts'] if v['name'] == 'large-force bandwidth']
    want = verdict_bandwidth(lib, 'large', output=2)
    assert (large['status'], large['reason']) == (want.status, want.reason)
    assert large['label'] in md_text(tmp_path / 'lf')
    if want.measured_value is not None:
        assert large['measured_value'] == pytest.approx(want.measured_value)
    assert [ck['frequency_hz'] for ck in large['checks']] == [2.0, 5.0]   # 2 Hz, stand-in 5
    assert large['amplitude_below_requirement'] is True
    assert large['tested_amplitude_nm'] == pytest.approx(24.0 / 5.0, rel=0.02)
    # Figures written and listed; the report reads top to bottom.
    for key in ('bode', 'time_traces', 'spectra'):
        assert (tmp_path / 'lf' / entry['plots'][key]).stat().st_size > 10_000
    md = (tmp_path / 'lf' / 'report.md').read_text()
    assert md.index('Requirement verdicts') < md.index('Headline figures') < md.index('Figures')
    assert str(tmp_path / 'lf') in out


# --------------------------------------------------------------------------
# Calibration, tracking
# --------------------------------------------------------------------------
@pytest.mark.parametrize('key', ['calibration_sim', 'calibration_bench'])
def test_calibration_stiffness_is_the_plants_spring(bags, tmp_path, capsys, key):
    bag, plant = bags[key]
    rc, _, err = _cli(capsys, bag, '--out', tmp_path / 'cal', '--no-plots')
    assert rc == 0, err
    fig = _analysis(tmp_path / 'cal')['bags'][0]['figures']
    k_plant = plant.values['spring.stiffness_nm_per_rad']
    # thesis_bench: 1005-count spring sensor (~6 mrad steps), still within a few %.
    assert fig['k_intercept_nm_per_rad'] == pytest.approx(k_plant, rel=0.03)
    assert fig['linearity'] == 'linear'
    assert fig['r2_intercept'] > 0.999
    assert len(fig['steps']) == 4
    for step in fig['steps']:
        assert step['settled_load_cell_nm'] == pytest.approx(step['level_nm'], rel=0.05)
        assert step['steady_state_error_nm'] == pytest.approx(
            step['level_nm'] - step['settled_load_cell_nm'])


def test_stance_tracking_matches_the_library(bags, tmp_path, capsys):
    bag, _ = bags['stance']
    rc, _, err = _cli(capsys, bag, '--out', tmp_path / 'st', '--no-plots')
    assert rc == 0, err
    entry = _analysis(tmp_path / 'st')['bags'][0]
    fig = entry['figures']
    t, ref, spring = _arrays(bag, c.TOPIC_TORQUE_REFERENCE, c.TOPIC_SPRING_WRENCH)
    plan = build_plan(*SHORT['stance'][1:])
    windows = [(s.start_s, s.end_s) for s in plan.measure_segments()]
    lib = tracking_metrics(t, ref, spring, windows)
    assert fig['measured_signal'] == 'spring_torque_nm' and fig['repetitions'] == 2
    assert fig['spring']['overall']['fit_pct'] == pytest.approx(lib.overall.fit_pct)
    assert fig['spring']['overall']['rmse_nm'] == pytest.approx(lib.overall.rmse)
    assert [r['vaf_pct'] for r in fig['spring']['repetitions']] == pytest.approx(
        [r.vaf_pct for r in lib.repetitions])
    assert 'load_cell' in fig                     # the other sensor on the fixed end
    (v,) = [v for v in entry['verdicts'] if v['name'] == 'torque tracking']
    assert v['measured_value'] == pytest.approx(lib.overall.fit_pct)
    assert v['status'] == ('PASS' if lib.overall.fit_pct >= 80.0 else 'FAIL')


def test_swing_reports_the_pendulum_angle_range(bags, tmp_path, capsys):
    bag, _ = bags['swing']
    rc, _, err = _cli(capsys, bag, '--out', tmp_path / 'sw')
    assert rc == 0, err
    fig = _analysis(tmp_path / 'sw')['bags'][0]['figures']
    rec = read_bag(bag)
    theta = rec.series(c.TOPIC_JOINT_STATES).joint(c.JOINT_OUTPUT)['position']
    t = np.arange(theta.size) * 1e-3
    plan = build_plan(*SHORT['swing'][1:])
    for seg, rep in zip(plan.measure_segments(), fig['angle_range']['repetitions']):
        sel = (t >= seg.start_s) & (t < seg.end_s)
        assert rep['min_rad'] == pytest.approx(theta[sel].min())
        assert rep['max_rad'] == pytest.approx(theta[sel].max())
    assert fig['angle_range']['range_rad'] > 0.1      # the pendulum does swing
    assert 'load_cell' not in fig                     # no load cell on the pendulum


# --------------------------------------------------------------------------
# Broadband
# --------------------------------------------------------------------------
def test_zero_impedance_torque_and_coherence(bags, tmp_path, capsys):
    bag, _ = bags['zero_impedance']
    rc, _, err = _cli(capsys, bag, '--out', tmp_path / 'zi', '--no-plots')
    assert rc == 0, err
    entry = _analysis(tmp_path / 'zi')['bags'][0]
    fig = entry['figures']
    t, spring = _arrays(bag, c.TOPIC_SPRING_WRENCH)
    sel = (t >= 0.2) & (t < 8.2)
    assert fig['torque_rms_nm'] == pytest.approx(np.sqrt(np.mean(spring[sel] ** 2)))
    z = entry['results']['impedance']['z_angle_nm_per_rad']
    f, coh = np.array(z['freqs_hz']), np.array(z['coherence'], dtype=float)
    # Coherence collapses above the 20 Hz band edge, where the patient puts no power.
    assert np.nanmean(coh[(f > 2.0) & (f < 18.0)]) > 0.6
    assert np.nanmean(coh[f > 24.0]) < 0.4
    assert all(z['low_coherence'][i] for i in np.nonzero(f > 24.0)[0] if coh[i] < 0.5)
    assert fig['lag_size_m'] > 30
    assert any("spa's default M = 30" in n for n in entry['notes'])


def test_multisine_welch_at_lines_and_spa_lag_size(bags, tmp_path, capsys):
    bag, _ = bags['multisine']
    rc, _, err = _cli(capsys, bag, '--out', tmp_path / 'ms', '--no-plots', '--lag-size', 'spa')
    assert rc == 0, err
    fig = _analysis(tmp_path / 'ms')['bags'][0]['figures']
    plan = build_plan(*SHORT['multisine'][1:])
    lines = plan.measure_segments()[0].meta['frequencies_hz']
    assert [row['frequency_hz'] for row in fig['spring']['lines']] == pytest.approx(lines)
    assert fig['lag_size_m'] == 30 and fig['n_periods'] == 3
    _, ref, spring = _arrays(bag, c.TOPIC_TORQUE_REFERENCE, c.TOPIC_SPRING_WRENCH)
    i0 = int(round(plan.measure_segments()[0].start_s * 1000))
    lib = welch_h1(ref[i0:i0 + 6000], spring[i0:i0 + 6000], 1000.0, nperseg=2000,
                   window='boxcar', overlap=0.0)
    for row in fig['spring']['lines']:
        k = int(np.argmin(np.abs(lib.freqs_hz - row['frequency_hz'])))
        assert row['gain_db'] == pytest.approx(lib.magnitude_db[k])
        assert row['coherence'] == pytest.approx(lib.coherence[k])


# --------------------------------------------------------------------------
# Several bags
# --------------------------------------------------------------------------
def test_sim_vs_bench_table_and_overlays(bags, tmp_path, capsys):
    sim, bench_bag = bags['large_sim'][0], bags['large_bench'][0]
    out = tmp_path / 'cmp'
    rc, stdout, err = _cli(capsys, sim, bench_bag, '--out', out, '--label', 'sim',
                           '--label', 'bench')
    assert rc == 0, err
    data = _analysis(out)
    assert [b['label'] for b in data['bags']] == ['sim', 'bench']
    assert [b['bench'] for b in data['bags']] == ['thesis_sim', 'thesis_bench']
    assert [r['label'] for r in data['comparison']] == ['sim', 'bench']
    bw = [b['figures']['spring']['bandwidth_unit_hz'] for b in data['bags']]
    assert bw[0] != bw[1]                              # the two benches differ
    for key in ('compare_spring', 'compare_load_cell', 'compare_traces_large_force_bandwidth'):
        assert (out / data['plots'][key]).is_file()
    large = [v for v in data['verdicts'] if v['name'] == 'large-force bandwidth']
    assert {v['source'] for v in large} == {'sim', 'bench'}
    peak = [v for v in data['verdicts'] if v['name'] == 'peak torque']
    assert {v['bench'] for v in peak} == {'thesis_sim', 'thesis_bench'}
    md = (out / 'report.md').read_text()
    assert 'large_force_bandwidth: side by side' in md
    for b in data['comparison']:
        assert (out / b['subdir'] / 'report.md').is_file()
        assert (out / b['subdir'] / 'analysis.json').is_file()


# --------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------
def _copy_without(src: Path, dst: Path, drop: str, every: int = 1,
                  storage: str = 'mcap') -> Path:
    """Re-record ``src`` without topic ``drop`` -- or, with ``every`` > 1, without every
    ``every``-th message of it (same metadata and segment events)."""
    rec = read_bag(src)
    meta = {k: v for k, v in rec.metadata.items()
            if k not in ('end_status', 'end_reason', 'end_time_ns', 'message_counts')}
    skip = (drop,) if every == 1 else ()
    topics = [t for t in rec.topics if t not in (*skip, c.TOPIC_EXPERIMENT_EVENT)]
    raws = rec.raw_many(topics)
    with BagRecorder(dst, metadata=meta, start_ns=0, storage=storage) as out:
        for event, log_ns in zip(rec.events, rec.event_log_ns):
            if event.get('event') == 'segment':
                out.segment(int(log_ns), event['name'], **{
                    k: v for k, v in event.items() if k not in ('event', 'name')})
        for topic, raw in raws.items():
            out.add_connection(topic, rec.topics[topic].msgtype)
            for i, log_ns in enumerate(raw.log_ns):
                if topic == drop and i % every == every // 2:
                    continue
                out.write_cdr(topic, int(log_ns), raw.payloads[i])
    return dst


def test_gaps_are_resampled_and_sqlite3_bags_read(bags, tmp_path, capsys):
    """A master clock with lost samples is resampled; the figures barely move."""
    src = bags['stance'][0]
    gappy = _copy_without(src, tmp_path / 'gappy', c.TOPIC_SPRING_WRENCH, every=50,
                          storage='sqlite3')
    results = []
    for bag, out in ((src, tmp_path / 'ref'), (gappy, tmp_path / 'gap')):
        rc, _, err = _cli(capsys, bag, '--out', out, '--no-plots')
        assert rc == 0, err
        results.append(_analysis(out)['bags'][0])
    ref, gap = results
    assert gap['resampled'] and not ref['resampled']
    assert any('resampled linearly' in n and '60 gaps' in n for n in gap['notes'])
    assert gap['n_samples'] == ref['n_samples']
    assert gap['figures']['spring']['overall']['rmse_nm'] == pytest.approx(
        ref['figures']['spring']['overall']['rmse_nm'], rel=0.01)


def test_missing_topic_one_line_no_traceback_no_output(bags, tmp_path):
    bag = _copy_without(bags['stance'][0], tmp_path / 'no_ref', c.TOPIC_TORQUE_REFERENCE)
    proc = subprocess.run([sys.executable, '-m', 'sea_analysis.cli.analyze', str(bag)],
                          capture_output=True, text=True, timeout=120)
    line = _one_line_error(proc.returncode, proc.stderr)
    assert proc.returncode == 2
    assert "'/sea/torque_reference' is missing" in line and 'no_ref' in line
    assert 'stance_torque_tracking' in line
    assert not (tmp_path / 'no_ref_analysis').exists()
    _no_leftovers(tmp_path, 'no_ref')


def test_truncated_bag(bags, tmp_path, capsys):
    copy = tmp_path / 'cut'
    shutil.copytree(bags['stance'][0], copy)
    (mcap,) = copy.glob('*.mcap')
    with open(mcap, 'r+b') as f:
        f.truncate(mcap.stat().st_size // 2)
    rc, out, err = _cli(capsys, copy)
    line = _one_line_error(rc, err)
    assert 'truncated or corrupt' in line, line
    assert not (tmp_path / 'cut_analysis').exists()
    _no_leftovers(tmp_path, 'cut')


def test_unknown_experiment_in_bag_and_on_the_command_line(bags, tmp_path, capsys):
    copy = tmp_path / 'odd'
    shutil.copytree(bags['stance'][0], copy)
    meta = copy / 'metadata.yaml'
    text = meta.read_text()
    assert '{"experiment":"stance_torque_tracking"' in text
    meta.write_text(text.replace('{"experiment":"stance_torque_tracking"',
                                 '{"experiment":"warp_drive"'))
    rc, _, err = _cli(capsys, copy)
    line = _one_line_error(rc, err)
    assert "unknown experiment 'warp_drive'" in line and 'odd' in line
    rc, _, err = _cli(capsys, bags['stance'][0], '--experiment', 'warp_drive',
                      '--out', tmp_path / 'x')
    assert "unknown experiment 'warp_drive'" in _one_line_error(rc, err)
    assert not (tmp_path / 'odd_analysis').exists() and not (tmp_path / 'x').exists()


def test_empty_window_and_existing_output(bags, tmp_path, capsys):
    bag = bags['stance'][0]
    rc, _, err = _cli(capsys, bag, '--out', tmp_path / 'w', '--window', '100:200')
    line = _one_line_error(rc, err)
    assert 'empty time window [100, 200) s' in line
    # A window that holds data but no repetition is empty for the analysis too.
    rc, _, err = _cli(capsys, bag, '--out', tmp_path / 'w', '--window', '0:0.3')
    assert 'empty time window' in _one_line_error(rc, err)
    assert not (tmp_path / 'w').exists()
    (tmp_path / 'w').mkdir()
    rc, _, err = _cli(capsys, bag, '--out', tmp_path / 'w')
    assert 'exists already' in _one_line_error(rc, err)
    rc, _, err = _cli(capsys, bag, '--out', tmp_path / 'w', '--force', '--no-plots',
                      '--progress')
    assert rc == 0 and (tmp_path / 'w' / 'analysis.json').is_file()
    assert err.count('[analyze') >= 3 and 'Traceback' not in err
    _no_leftovers(tmp_path, 'w')


def test_window_restricts_the_analysis(bags, tmp_path, capsys):
    bag, _ = bags['large_sim']
    plan = build_plan(*SHORT['large_sim'][1:])
    seg = plan.measure_segments()[1]
    rc, _, err = _cli(capsys, bag, '--out', tmp_path / 'one', '--no-plots', '--window',
                      f'{seg.start_s}:{seg.end_s}')
    assert rc == 0, err
    entry = _analysis(tmp_path / 'one')['bags'][0]
    assert [ln['frequency_hz'] for ln in entry['figures']['lines']] == [
        seg.meta['frequency_hz']]
    assert entry['window_s'][0] == pytest.approx(seg.start_s)
    assert sum('skipped' in n for n in entry['notes']) == 4
