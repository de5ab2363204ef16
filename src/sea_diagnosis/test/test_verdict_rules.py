"""Verdict rules of issue 11: a value on a bound never counts as explained; candidates
that tie give an ambiguity set and a separating experiment, not one name; against a
calibrated model the change since the calibration is judged, relative to its floor."""

from __future__ import annotations

from sea_diagnosis.ambiguity import separating_experiments
from sea_diagnosis.compare import RunComparison
from sea_diagnosis.engine import (
    AMBIGUOUS,
    EXPLAINED,
    NO_CHANGE,
    PARTIAL,
    UNEXPLAINED,
    DiagnosisOptions,
    Evaluation,
    _verdict,
    change_left,
    gap_left,
    ranks_on_held,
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
    amb = [{'term': 'entrained_air', 'members': members, 'gap_removed': 0.8,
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


# --------------------------------------------------------------------------
# Verdicts against the calibration's floor (issue 11.1): the other-form bench's figures
# --------------------------------------------------------------------------
FLOOR = {'excess_nrmse': 0.056, 'tolerance': 0.013}


def _gap(nrmse: float) -> Evaluation:
    """Both runs at held-out excess NRMSE ``nrmse`` (all compared signals)."""
    return _ev(nrmse ** 2)


def _floor_verdict(before: float, after: float, selected: list[dict],
                   ambiguity: tuple = ()) -> tuple[str, str]:
    return _verdict(DiagnosisOptions(), _gap(before), _gap(after), ['b'], ['a'], selected,
                    RESIDUAL, False, ambiguity, FLOOR)


def test_control_at_the_floor_is_no_change_since_calibration() -> None:
    """Nothing changed: today's gap is the floor (0.056 -> 0.056), nothing named."""
    verdict, summary = _floor_verdict(0.056, 0.056, [])
    assert verdict == NO_CHANGE
    assert '0.056' in summary and 'nothing is named' in summary
    # a control a little above the floor, within its tolerance, too
    assert _floor_verdict(0.066, 0.066, [])[0] == NO_CHANGE


def test_a_change_nothing_explains_is_unexplained() -> None:
    verdict, _ = _floor_verdict(0.10, 0.10, [])
    assert verdict == UNEXPLAINED


def test_effect_removed_down_to_the_floor_is_explained() -> None:
    """0.171 -> 0.046 against a 0.056 floor (the large leakage): the absolute rule said
    'partially explained'; the change since calibration is all removed."""
    verdict, summary = _floor_verdict(0.171, 0.046, [_term('orifice_leakage', False)])
    assert verdict == EXPLAINED
    assert '109 % of the change removed' in summary
    # and the old, absolute rule on the same figures: partially explained
    old, _ = _verdict(DiagnosisOptions(), _gap(0.171), _gap(0.046), ['b'], ['a'],
                      [_term('orifice_leakage', False)], RESIDUAL, False)
    assert old == PARTIAL


def test_effect_at_the_floor_with_a_value_at_its_bound_is_not_explained() -> None:
    verdict, summary = _floor_verdict(0.171, 0.046, [_term('orifice_leakage', True)])
    assert verdict == PARTIAL
    assert 'bound' in summary and 'orifice_leakage' in summary


def test_fit_leaving_twice_the_floor_is_partially_explained() -> None:
    """0.30 -> 0.112 (twice the floor): 77 % of the change removed, but the gap left
    lies above the floor's tolerance."""
    verdict, summary = _floor_verdict(0.30, 0.112, [_term('actuator_friction', False)])
    assert verdict == PARTIAL
    assert 'above the floor' in summary


def test_too_small_a_share_of_the_change_is_partially_explained() -> None:
    """The gap left is at the floor's edge, but the change was barely above it: 0.080 ->
    0.068 removes 50 % of a 0.024 change."""
    verdict, summary = _floor_verdict(0.080, 0.068, [_term('entrained_air', False)])
    assert verdict == PARTIAL
    assert 'less than 70 %' in summary


def test_a_held_out_gap_at_the_floor_is_no_gap_left_to_rank_by() -> None:
    """0.058 on the held-out runs: above the absolute 0.03, but within a 0.056 ± 0.013
    floor, the form gap the calibration leaves; a forward step then ranks by the training
    runs, where an effect the held-out experiments barely excite shows."""
    held = _ev(0.058 ** 2)   # the comparisons hold excess costs (NRMSE squared)
    assert gap_left(held, ['a', 'b'], 0.03)
    assert not gap_left(held, ['a', 'b'], 0.03, (0.056, 0.013))
    assert gap_left(_ev(0.075 ** 2), ['a', 'b'], 0.03, (0.056, 0.013))
    assert not gap_left(_ev(0.02 ** 2), ['a', 'b'], 0.03)


def _split(held: float, train: float) -> Evaluation:
    """Held-out run 'b' and training run 'a' with these overall excess NRMSE."""
    return Evaluation({'a': RunComparison('a', {}, train ** 2, train ** 2),
                       'b': RunComparison('b', {}, held ** 2, held ** 2)}, {})


def test_training_runs_rank_only_where_they_changed_since_calibration() -> None:
    """The other bench's figures: held-out floor 0.056 ± 0.013, training floor (in-sample)
    0.030 ± 0.008.  A held-out gap above its floor ranks there; at its floor, the
    training runs rank when they changed (0.073, a pump whose efficiency fell), not when
    they sit at their own floor (a control: mending that form gap would name a term on a
    bench that did not change), nor when no training floor is known."""
    held_f, train_f = (0.056, 0.013), (0.030, 0.008)
    assert ranks_on_held(_split(0.090, 0.030), ['b'], ['a'], 0.03, held_f, train_f)
    assert not ranks_on_held(_split(0.059, 0.073), ['b'], ['a'], 0.03, held_f, train_f)
    assert ranks_on_held(_split(0.056, 0.032), ['b'], ['a'], 0.03, held_f, train_f)
    assert ranks_on_held(_split(0.059, 0.073), ['b'], ['a'], 0.03, held_f, None)
    # without a floor (exact form): the held-out runs within gap_tol hand over to training
    assert not ranks_on_held(_split(0.02, 0.05), ['b'], ['a'], 0.03)
    assert ranks_on_held(_split(0.05, 0.05), ['b'], ['a'], 0.03)


def test_nothing_is_named_where_no_run_changed_beyond_its_floor() -> None:
    """Another lab's healthy bench (floor 0.097 ± 0.025, training floor 0.058 ± 0.013): a
    healthy repeat at both floors leaves no change to explain, so no step is taken (a
    term mending a tenth of that form gap had been named on a control); a change on
    either side is one; without both floors the steps' own tests decide."""
    held_f, train_f = (0.097, 0.025), (0.058, 0.013)
    assert not change_left(_split(0.097, 0.058), ['b'], ['a'], 0.03, held_f, train_f)
    assert not change_left(_split(0.120, 0.070), ['b'], ['a'], 0.03, held_f, train_f)
    assert change_left(_split(0.097, 0.080), ['b'], ['a'], 0.03, held_f, train_f)
    assert change_left(_split(0.130, 0.058), ['b'], ['a'], 0.03, held_f, train_f)
    assert change_left(_split(0.097, 0.058), ['b'], ['a'], 0.03, held_f, None)
    assert change_left(_split(0.01, 0.01), ['b'], ['a'], 0.03)
