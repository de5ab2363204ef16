"""Verdict rules of issue 11.3: a value on a bound never counts as explained; candidates
that tie give an ambiguity set and a separating experiment, not one name."""

from __future__ import annotations

from sea_diagnosis.ambiguity import separating_experiments
from sea_diagnosis.compare import RunComparison
from sea_diagnosis.engine import (
    AMBIGUOUS,
    EXPLAINED,
    PARTIAL,
    DiagnosisOptions,
    Evaluation,
    _verdict,
)


def _ev(excess: float) -> Evaluation:
    return Evaluation({lab: RunComparison(lab, {}, excess, excess) for lab in ('a', 'b')}, {})


def _term(name: str, at_bound: bool) -> dict:
    return {'name': name, 'at_bound': at_bound,
            'estimate_text': f'{name} 50 x' + (' AT BOUND' if at_bound else '')}


RESIDUAL = [{'label': 'b', 'excess_nrmse': 0.01, 'worst_signal': 'dp_pa', 'band_hz': None}]


def test_gap_removed_by_a_term_inside_its_bounds_is_explained() -> None:
    verdict, _ = _verdict(DiagnosisOptions(), _ev(0.04), _ev(1e-5), ['b'], ['a'],
                          [_term('actuator_friction', False)], RESIDUAL, False)
    assert verdict == EXPLAINED


def test_term_at_its_bound_is_never_explained() -> None:
    verdict, summary = _verdict(DiagnosisOptions(), _ev(0.04), _ev(1e-5), ['b'], ['a'],
                                [_term('pump_friction', True)], RESIDUAL, False)
    assert verdict == PARTIAL
    assert 'bound' in summary and 'pump_friction' in summary


def test_tied_candidates_give_an_ambiguity_set_with_a_separating_experiment() -> None:
    members = ['entrained_air', 'hose_compliance', 'actuator_friction']
    amb = [{'term': 'entrained_air', 'members': members, 'held_gap_removed': 0.8,
            'rivals': [], 'experiments': separating_experiments(members)}]
    verdict, summary = _verdict(DiagnosisOptions(), _ev(0.04), _ev(1e-5), ['b'], ['a'],
                                [_term('entrained_air', False)], RESIDUAL, False, amb)
    assert verdict == AMBIGUOUS
    assert all(m in summary for m in members)
    assert 'pressure_step_hold' in summary


def test_separating_experiment_follows_the_look_alikes() -> None:
    near_zero = separating_experiments(['spring_backlash', 'spring_stiffness'])
    assert [e['experiment'] for e in near_zero] == ['slow_triangle']
    mixed = separating_experiments(['spring_stiffness', 'entrained_air'],
                                   {'law': 'pd_ff', 'kp': 0.2})
    assert {e['experiment'] for e in mixed} == {'slow_triangle', 'pressure_step_hold'}
    assert all(e['params']['kp'] == 0.2 for e in mixed)
