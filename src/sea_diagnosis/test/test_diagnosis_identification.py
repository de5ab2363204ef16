"""Blind identification on short simulated bench runs (a seeded subset of the harness).

The bench is the as-built plant with one withheld effect (sensor noise on); the diagnosis
sees only the recorded runs.  Three short experiments: open loop and closed-loop large
force are fitted, the small-force run is held out.
"""

from __future__ import annotations

import json

import pytest

from sea_diagnosis import DiagnosisOptions, diagnose, load_bag
from sea_diagnosis.cli.diagnose import main as diagnose_main
from sea_diagnosis.engine import NO_GAP
from sea_diagnosis.validation import (
    CONTROLLER,
    Case,
    TrueEffect,
    generate_runs,
    score_case,
)
from sea_experiments.experiments import build_plan

PLANS = {
    'open_loop': build_plan('open_loop_sines', {
        'n_sines': 3, 'sine_duration_s': 1.5, 'rest_s': 0.3, 'settle_s': 0.3,
        'amplitude_law_nm_hz': 2.0}),
    'large_force': build_plan('large_force_bandwidth', {
        'n_cycles': 6, 'settling_s': 0.0, 'n_sines': 3, 'f_min_hz': 2.0, 'f_step_hz': 2.0,
        'rest_s': 0.3, 'settle_s': 0.3, **CONTROLLER}),
    'small_force': build_plan('small_force_bandwidth', {
        'n_cycles': 6, 'settling_s': 0.0, 'n_sines': 3, 'amplitude_law_nm_hz': 4.0,
        'rest_s': 0.3, 'settle_s': 0.3, **CONTROLLER}),
}
CANDIDATES = ('pump_leakage', 'entrained_air', 'actuator_friction', 'pump_friction',
              'sensor_resolution', 'spring_stiffness')
OPTIONS = DiagnosisOptions(candidates=CANDIDATES, jobs=2, max_terms=2)


def _diagnose(case: Case):
    runs = generate_runs(case, plans=PLANS)
    dg = diagnose(runs, 'as_built', train=[runs[0].label, runs[1].label], options=OPTIONS,
                  keep_signals=False)
    return dg, score_case(case, dg)


def test_withheld_leakage_is_named_first_with_its_efficiency() -> None:
    """eta_v 0.62 on the bench: pump leakage ranked and selected first, eta_v within
    25 %, and it removes most of the held-out gap."""
    eta_m = 0.80 / 0.92
    case = Case('leak', 'single', (TrueEffect('pump_leakage', 0.62),),
                {'pump.volumetric_efficiency': 0.62, 'pump.total_efficiency': 0.62 * eta_m},
                noise_seed=11)
    dg, scores = _diagnose(case)
    assert dg.ranking[0].name == 'pump_leakage'
    assert dg.selected_names()[0] == 'pump_leakage'
    assert abs(scores['param_error']['pump_leakage']) < 0.25
    assert scores['held_gap_removed_true'] >= 0.7
    est = dg.ranking[0].estimates[0]
    assert est.low is not None and est.low < est.value < est.high


def test_control_reports_no_significant_gap() -> None:
    """The bench is the nominal plant (other noise seed): no gap, no claim."""
    dg, scores = _diagnose(Case('control', 'control', (), {}, noise_seed=12))
    assert dg.verdict == NO_GAP
    assert not scores['false_claim']
    assert dg.gap_before['held_out']['overall_excess_nrmse'] < OPTIONS.gap_tol


def test_cli_on_bags_names_actuator_friction(tmp_path) -> None:
    """Bags of a bench with 6 x vane friction, through the CLI: report files, verdict,
    the friction scale within 25 %."""
    over = {f'actuator.friction.{k}': v * 6.0 for k, v in (
        ('breakaway_nm', 3.1), ('coulomb_nm', 1.3), ('viscous_nm_s_per_rad', 1.0))}
    case = Case('friction', 'single', (TrueEffect('actuator_friction', 6.0),), over,
                noise_seed=13)
    runs = generate_runs(case, plans=PLANS, bag_dir=tmp_path / 'bags')
    bags = sorted(str(p) for p in (tmp_path / 'bags').iterdir())
    assert len(bags) == 3
    # a bag read back equals what was recorded (the adapter)
    assert load_bag(runs[0].source).signals['load_cell_torque_nm'].shape == (
        runs[0].setup.n,)
    by_experiment = {load_bag(b).experiment: b for b in bags}
    order = [by_experiment[p.name] for p in PLANS.values()]
    status = diagnose_main(order + ['--model', 'as_built', '--out', str(tmp_path / 'report'),
                                    '--train', '0', '1', '--jobs', '2', '--max-terms', '2',
                                    '--quiet', '--candidates', *CANDIDATES])
    assert status == 0
    report = json.loads((tmp_path / 'report' / 'diagnosis.json').read_text())
    md = (tmp_path / 'report' / 'diagnosis.md').read_text()
    assert report['selected'][0]['name'] == 'actuator_friction'
    assert report['selected'][0]['values'][0] == pytest.approx(6.0, rel=0.25)
    assert 'Where the gap lies' in md and 'actuator' in md
    assert (tmp_path / 'report' / report['figures'][0]).is_file()


SENSOR_CANDIDATES = ('sensor_play', 'sensor_deadband', 'spring_backlash', 'spring_hysteresis',
                     'spring_stiffness', 'actuator_friction')


def test_withheld_sensor_play_is_named_before_its_look_alikes_with_its_width() -> None:
    """A spring rotation sensor with a play of 0.01 rad (1.6 N·m at the spring): the play
    is ranked and selected first among the sensor and spring look-alikes (zero-zone dead
    band, coupling backlash, hysteresis, stiffness), its width within 25 %, and it removes
    most of the held-out gap."""
    case = Case('play', 'single', (TrueEffect('sensor_play', 0.01),),
                {'sensors.spring_encoder_play_rad': 0.01}, noise_seed=14)
    runs = generate_runs(case, plans=PLANS)
    options = DiagnosisOptions(candidates=SENSOR_CANDIDATES, jobs=2, max_terms=2)
    dg = diagnose(runs, 'as_built', train=[runs[0].label, runs[1].label], options=options,
                  keep_signals=False)
    scores = score_case(case, dg)
    assert dg.ranking[0].name == 'sensor_play'
    assert dg.selected_names()[0] == 'sensor_play'
    assert abs(scores['param_error']['sensor_play']) < 0.25
    assert scores['held_gap_removed_true'] >= 0.7
    assert 'sensor_deadband' not in dg.selected_names()
    assert 'spring_backlash' not in dg.selected_names()
