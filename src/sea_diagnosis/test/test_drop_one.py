"""The drop-one check of the final set: a named term must earn its place beside the others.

Short simulated runs of the as-built plant with withheld effects (sensor noise on), the
open-loop and large-force runs fitted, the small-force run held out (as in
``test_diagnosis_identification``).
"""

from __future__ import annotations

import pytest
from test_diagnosis_identification import PLANS

from sea_diagnosis import DiagnosisOptions
from sea_diagnosis.engine import drop_one_check
from sea_diagnosis.validation import Case, TrueEffect, generate_runs

ETA_V = 0.62
ETA_M = 0.80 / 0.92  # the as-built mechanical efficiency, kept
LEAKAGE = {'pump.volumetric_efficiency': ETA_V, 'pump.total_efficiency': ETA_V * ETA_M}
VANE_FRICTION = 6.0
VANE = {f'actuator.friction.{k}': v * VANE_FRICTION for k, v in (
    ('breakaway_nm', 3.1), ('coulomb_nm', 1.3), ('viscous_nm_s_per_rad', 1.0))}
OPTIONS = DiagnosisOptions(candidates=('pump_leakage', 'actuator_friction',
                                       'spring_stiffness'), jobs=2)


def _check(case: Case, terms):
    runs = generate_runs(case, plans=PLANS)
    return drop_one_check(runs, 'as_built', terms, train=[runs[0].label, runs[1].label],
                          options=OPTIONS)


def test_a_term_that_adds_nothing_beside_the_true_one_is_dropped() -> None:
    """Leakage on the bench; the set names it plus a spring 0.5 % softer (no effect of
    its own): the spring removes less than min_step_gain of the held-out gap given the
    leakage and does not pay its BIC penalty, so it is dropped; the leakage, refitted
    alone, stays with its efficiency."""
    case = Case('leak', 'single', (TrueEffect('pump_leakage', ETA_V),), LEAKAGE,
                noise_seed=21)
    kept, record = _check(case, [('pump_leakage', (ETA_V,)), ('spring_stiffness', (0.995,))])
    first = {r['name']: r for r in record[0]['checks']}
    assert not first['spring_stiffness']['passes']
    assert first['spring_stiffness']['delta_bic_without'] < OPTIONS.bic_threshold
    assert first['pump_leakage']['passes']
    assert first['pump_leakage']['gap_removed_given_others'] > 0.7
    assert record[0]['dropped'] == 'spring_stiffness'
    assert [n for n, _ in kept] == ['pump_leakage']
    assert kept[0][1][0] == pytest.approx(ETA_V, rel=0.05)
    assert record[-1]['dropped'] is None and record[-1]['checks'][0]['passes']


def test_two_true_effects_each_earn_their_place() -> None:
    """Leakage and 6 x vane friction on the bench, both named at their true values:
    each removes well over min_step_gain of the gap left without it, nothing is
    dropped."""
    case = Case('leak+vane', 'combination', (TrueEffect('pump_leakage', ETA_V),
                                             TrueEffect('actuator_friction', VANE_FRICTION)),
                {**LEAKAGE, **VANE}, noise_seed=22)
    kept, record = _check(case, [('actuator_friction', (VANE_FRICTION,)),
                                 ('pump_leakage', (ETA_V,))])
    assert len(record) == 1 and record[0]['dropped'] is None
    assert [n for n, _ in kept] == ['actuator_friction', 'pump_leakage']
    for row in record[0]['checks']:
        assert row['passes']
        assert row['gap_removed_given_others'] > 2 * OPTIONS.min_step_gain
        assert row['delta_bic_without'] > OPTIONS.bic_threshold
