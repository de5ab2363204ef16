"""Detection limits: what a diagnosis that found nothing could have seen.

A bench a little beyond a candidate's detection limit must show a gap against the model
(the diagnosis would have searched), one well inside it must not; a candidate the runs
cannot excite is reported blind, with the experiment that would show it."""

from __future__ import annotations

import math

import pytest

from sea_diagnosis.candidates import Model, build_model
from sea_diagnosis.compare import OBJECTIVE_WEIGHTS, BenchReference, analysis_band_hz
from sea_diagnosis.data import model_for
from sea_diagnosis.engine import NO_GAP, DiagnosisOptions, _Context, detection_limits, diagnose
from sea_diagnosis.report import diagnosis_markdown
from sea_diagnosis.runner import simulate
from sea_diagnosis.validation import Case, generate_runs
from sea_experiments.experiments import build_plan
from sea_plant_sim.params import load_profile

PLANS = {'open_loop': build_plan('open_loop_sines', {
    'n_sines': 2, 'sine_duration_s': 1.5, 'rest_s': 0.3, 'settle_s': 0.3,
    'amplitude_law_nm_hz': 2.0})}
CANDIDATES = ('spring_stiffness', 'transport_delay', 'current_loop_lag')
K_KEY = 'spring.stiffness_nm_per_rad'


def _gap(overrides: dict) -> float:
    """Worst excess NRMSE (all compared signals) of a bench with ``overrides`` against the
    nominal model, as the diagnosis's first look computes it."""
    (run,) = generate_runs(Case('bench', 'control', (), overrides, 0, 3), nominal='as_built',
                           plans=PLANS)
    ref = BenchReference(run, analysis_band_hz([run]), list(OBJECTIVE_WEIGHTS))
    sig = simulate(run.setup, model_for(run, load_profile('as_built'))).signals
    ref.anchor(sig)
    return math.sqrt(ref.compare(sig).excess_cost)


@pytest.fixture(scope='module')
def healthy_diagnosis():
    runs = generate_runs(Case('healthy', 'control', (), {}, 0, 2), nominal='as_built',
                         plans=PLANS)
    return diagnose(runs, 'as_built', options=DiagnosisOptions(
        jobs=1, candidates=CANDIDATES), keep_signals=False)


def test_a_healthy_bench_reports_its_limits_per_direction(healthy_diagnosis) -> None:
    dg = healthy_diagnosis
    assert dg.verdict == NO_GAP
    limits = {e['name']: e for e in dg.detection_limits}
    assert set(limits) == set(CANDIDATES)
    k = limits['spring_stiffness']
    assert k['no_effect'] == 1.0 and [lim['end'] for lim in k['limits']] == [0.4, 1.6]
    softer, stiffer = (lim['limit'] for lim in k['limits'])
    assert 0.4 < softer < 1.0 < stiffer < 1.6
    # the delay is whole periods: its limit is a whole number of milliseconds at 1 kHz
    (delay,) = limits['transport_delay']['limits']
    assert delay['limit'] >= 1.0 and delay['limit'] == round(delay['limit'])


def test_beyond_the_limit_the_bench_shows_a_gap_and_well_inside_it_none(
        healthy_diagnosis) -> None:
    """The stiffer-spring limit, on a bench of another noise seed: 1.5 times as far from
    the model shows a gap above the diagnosis's 0.03 tolerance, half as far stays below."""
    k = next(e for e in healthy_diagnosis.detection_limits if e['name'] == 'spring_stiffness')
    stiffer = k['limits'][1]['limit']
    k0 = load_profile('as_built')[K_KEY]
    tol = healthy_diagnosis.options['gap_tol']
    assert _gap({K_KEY: k0 * stiffer ** 1.5}) > tol   # log scale: 1.5 x the distance
    assert _gap({K_KEY: k0 * stiffer ** 0.5}) < tol


def test_a_direction_the_runs_cannot_excite_has_no_limit(healthy_diagnosis) -> None:
    """A faster current loop than the model's changes nothing the open-loop run can see
    (the loop is already far above the excited band): no limit that way."""
    lag = next(e for e in healthy_diagnosis.detection_limits if e['name'] == 'current_loop_lag')
    faster = [lim for lim in lag['limits'] if lim['end'] > lag['no_effect']]
    slower = [lim for lim in lag['limits'] if lim['end'] < lag['no_effect']]
    assert faster and faster[0]['limit'] is None and faster[0]['change_at_end'] < 0.03
    assert slower and slower[0]['limit'] is not None
    assert not lag['blind']


def test_a_blind_candidate_is_named_with_an_experiment_that_sees_it() -> None:
    """Open-loop sines at 2 N·m/Hz barely pressurise the lines: an extra hose volume of up
    to three line volumes moves them by less than the tolerance, so the summary says the
    runs cannot see it and proposes the pressure step-and-hold, on whose run the same
    candidate has a detection limit well inside its range."""
    runs = generate_runs(Case('healthy', 'control', (), {}, 0, 2), nominal='as_built',
                         plans=PLANS)
    dg = diagnose(runs, 'as_built', options=DiagnosisOptions(
        jobs=1, candidates=('hose_compliance',)), keep_signals=False)
    (hose,) = dg.detection_limits
    assert hose['blind'] and hose['limits'][0]['change_at_end'] < 0.03
    (exp,) = hose['experiments']
    assert exp['experiment'] == 'pressure_step_hold'
    assert 'hose_compliance' in dg.summary and 'pressure_step_hold' in dg.summary
    report = diagnosis_markdown(dg)
    assert 'What these runs could have seen' in report and 'pressure_step_hold' in report
    plan = {'hold': build_plan(exp['experiment'], {
        k: v for k, v in exp['params'].items() if k in ('step_nm', 'n_steps', 'hold_s')})}
    held = generate_runs(Case('healthy', 'control', (), {}, 0, 2), nominal='as_built',
                         plans=plan)
    check = diagnose(held, 'as_built', options=DiagnosisOptions(
        jobs=1, candidates=('hose_compliance',)), keep_signals=False)
    (seen,) = check.detection_limits
    assert not seen['blind'] and seen['limits'][0]['limit'] < 1.5


def test_against_a_floor_a_change_must_lift_it_above_its_tolerance() -> None:
    """Against a model with a floor F ± tol, a change adds to today's held-out gap B in
    quadrature: it shows once it exceeds sqrt((F + tol)^2 - B^2), 0.040 for the other
    bench's 0.056 ± 0.013 at B = F, not the 0.03 of a model without one.  At the larger
    threshold the stiffer-spring limit lies farther out, and it moves the run by that
    threshold."""
    runs = generate_runs(Case('healthy', 'control', (), {}, 0, 2), nominal='as_built',
                         plans=PLANS)
    opts = DiagnosisOptions(jobs=1, candidates=('spring_stiffness',))
    ctx = _Context(runs, load_profile('as_built'), analysis_band_hz(runs), [0], [0], opts)
    ctx.anchor_nominal()
    assert ctx.detection_threshold() == 0.03
    ctx.held_floor = (0.056, 0.013)
    assert ctx.detection_threshold(0.056) == pytest.approx(0.0403, abs=5e-4)
    assert ctx.detection_threshold(0.068) == 0.03   # nearly over already: gap_tol
    assert ctx.detection_threshold() == 0.03        # no gap measured: gap_tol
    (plain,) = detection_limits(ctx, ['spring_stiffness'], 0.03)
    (floored,) = detection_limits(ctx, ['spring_stiffness'], 0.0403)
    assert floored['limits'][1]['limit'] > plain['limits'][1]['limit'] > 1.0
    k = floored['limits'][1]['limit']
    model = build_model(ctx.nominal, [('spring_stiffness', (k,))], ctx.cand_ctx)
    moved = ctx.refs[0].difference(ctx.simulate(0, model), ctx.simulate(0, Model(ctx.nominal)))
    assert 0.0403 < moved < 0.0403 * 1.25   # six halvings: within a step of the threshold
