"""The calibration's floor: its tolerance comes from the healthy runs' own scatter, it is
judged per experiment, and it survives the profile YAML."""

from __future__ import annotations

import math

import pytest

from sea_diagnosis.errors import DiagnosisError
from sea_diagnosis.floor import Floor


def _run(exp: str, nrmse: float, n_eff: float) -> dict:
    return {'experiment': exp, 'overall_excess_nrmse': nrmse, 'load_cell_excess_nrmse': nrmse,
            'signals_excess_nrmse': {'load_cell_torque_nm': nrmse, 'dp_pa': 2 * nrmse},
            'n_eff': n_eff}


def test_one_run_per_experiment_uses_the_sampling_scatter_of_each() -> None:
    """The other-form bench's held-out healthy runs: 0.099 (n_eff 63) and 0.012 (n_eff 10).
    Each RMS scatters by 1/sqrt(2 n_eff) of itself; today's run and the floor's both do."""
    fl = Floor({'sf': _run('small_force', 0.0994, 62.9), 'ms': _run('multisine', 0.0121, 10.1)},
               True, 30.0)
    f, tol = fl.judge(['small_force', 'multisine'])
    assert f == pytest.approx((0.0994 + 0.0121) / 2)
    s2 = 0.0994 ** 2 / (2 * 62.9) + 0.0121 ** 2 / (2 * 10.1)
    assert tol == pytest.approx(2.0 * math.sqrt(2.0 * s2) / 2.0)
    assert 0.012 < tol < 0.014   # not the 0.12 the spread *between* experiments would give


def test_repeats_of_an_experiment_give_their_spread() -> None:
    fl = Floor({'a': _run('x', 0.050, 1e6), 'b': _run('x', 0.060, 1e6)}, True, 30.0)
    f, tol = fl.judge(['x'])
    assert f == pytest.approx(0.055)
    # sample variance 5e-5, today's run plus the mean of two: x (1 + 1/2)
    assert tol == pytest.approx(2.0 * math.sqrt(5e-5 * 1.5))


def test_judged_on_the_experiments_of_todays_held_out_runs() -> None:
    fl = Floor({'sf': _run('small_force', 0.10, 50.0), 'ms': _run('multisine', 0.02, 50.0)},
               True, 30.0)
    assert fl.judge(['multisine'])[0] == pytest.approx(0.02)
    assert fl.judge(['unknown'])[0] == pytest.approx(0.06)   # none known: every run
    assert fl.excess_nrmse == pytest.approx(0.06)


def test_round_trip_and_per_signal() -> None:
    fl = Floor({'sf': _run('small_force', 0.10, 50.0), 'ms': _run('multisine', 0.02, 9.0)},
               False, 25.0, {'how': 'test'})
    back = Floor.from_dict(fl.to_dict())
    assert back == fl
    assert back.to_dict()['tolerance'] == pytest.approx(fl.tolerance)
    assert fl.per_signal()['dp_pa'] == pytest.approx(0.12)
    assert 'in-sample' in fl.text()
    with pytest.raises(DiagnosisError):
        Floor.from_dict({'runs': {}})


def _stored(name: str, category: str, verdict: str, before: float, after: float,
            selected: list[str], at_bound: list[str] | None = None) -> dict:
    return {'case': {'name': name, 'category': category}, 'verdict': verdict,
            'selected': selected, 'scores': {'held_gap_before': before,
                                             'held_gap_after_final': after,
                                             'at_bound_terms': at_bound or []}}


def test_rescoring_stored_results_changes_only_the_verdict_rule() -> None:
    """Stored other-form figures: the control (0.056 -> 0.056) lands on 'no change', the
    large leakage (0.171 -> 0.046) on 'explained', the thesis-like set with a value at
    its bound stays partial; without a floor (exact form) nothing changes."""
    from sea_diagnosis.validation import rescore

    fl = Floor({'sf': _run('small_force', 0.0994, 62.9), 'ms': _run('multisine', 0.0121, 10.1)},
               True, 30.0)
    cases = [_stored('c', 'control', 'unexplained', 0.0557, 0.0557, []),
             _stored('l', 'single', 'partially_explained', 0.171, 0.046, ['orifice_leakage']),
             _stored('t', 'combination', 'partially_explained', 0.604, 0.256,
                     ['orifice_leakage', 'actuator_friction'], ['orifice_leakage'])]
    res = rescore({'bench': 'other', 'cases': cases}, fl)
    assert [r['verdict_after'] for r in res['cases']] == [
        'no_change_since_calibration', 'explained', 'partially_explained']
    assert res['cases'][1]['share_of_change_removed'] == pytest.approx(
        (0.171 - 0.046) / (0.171 - fl.excess_nrmse))
    assert res['counts']['control'] == {'before': {'unexplained': 1},
                                        'after': {'no_change_since_calibration': 1}}
    same = rescore({'bench': 'exact', 'cases': cases}, None)
    assert all(r['verdict_after'] == r['verdict_before'] for r in same['cases'])


def test_tolerance_of_a_nearly_exact_calibration_is_the_resolution() -> None:
    """A floor of 0.001 (the model's own form): 2 sigma of its sampling scatter is about
    1e-4, so the tolerance is the resolution, 0.005, and a left-over 0.002 is at the
    floor."""
    from sea_diagnosis.floor import RESOLUTION

    fl = Floor({'r': _run('x', 0.001, 50.0)}, True, 30.0)
    f, tol = fl.judge(['x'])
    assert f == pytest.approx(0.001)
    assert tol == RESOLUTION == 0.005
    assert 0.002 <= f + tol
