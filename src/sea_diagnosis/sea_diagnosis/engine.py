"""The diagnosis: re-simulate, locate, fit candidates, select, and say how far it got.

:func:`diagnose` takes bench runs (:mod:`.data`) and a nominal model (a plant profile or
YAML plus overrides) and returns a :class:`Diagnosis`:

1. **Split.**  Training runs fit the parameters; held-out runs judge them.  Default:
   the runs of the experiment listed last are held out (or, when every run is of one
   experiment, the last run, a repeat); one run alone is both (flagged in-sample).
2. **Nominal.**  Every run is re-simulated with the nominal model and the recorded
   inputs; the comparison gives the gap per signal and run, its effective sample count
   and the where-analysis (:mod:`.locate`).  No significant gap -> stop and say so.
3. **Candidates, one at a time** (in parallel).  First a *screening*: every candidate
   scored on the training runs at a few points of its range (:data:`SCREEN_U_1D`,
   :data:`SCREEN_U_2D`, its no-effect value, for one parameter the grid points next to
   it (:data:`SCREEN_NEAR_U`) and the values read off the data: 3 to 7 simulations per
   run instead of about 25).  The ``screen_keep`` best by screened
   ΔBIC are fitted fully, plus every other one whose screened ΔBIC is negative and within
   ``screen_margin`` of the last one kept (the coarse scan cannot tell those apart).  The
   screened points seed the full fit (none is simulated twice).  Each candidate kept is
   fitted on the training runs (:mod:`.fitting`), then evaluated on the held-out runs:
   gap before/after (excess cost, load-cell NRMSE, RMS gain error, phase error).
   Ranked by the share of the held-out gap they remove, or of the training gap when
   the held-out runs show no gap left to explain (:func:`ranks_on_held`): the worst
   within ``gap_tol``, or, against a model with a floor, their mean within the floor's
   tolerance (the form gap the calibration leaves is no change of the bench; an effect
   that the held-out experiments barely excite is then judged where it shows), provided
   the training runs changed beyond their own floor.
4. **Forward selection.**  The best candidate that earns its place is added: ``ΔBIC <=
   -bic_threshold`` on the training runs *and* at least ``min_step_gain`` of the
   current gap removed (held-out, or training as in the ranking).  The remaining
   candidates are refitted on top of the new model, and so on (at most
   ``max_terms``).  Against a model with a floor and a training floor, no step is taken
   while neither the held-out nor the training runs lie beyond their floor's tolerance
   (:func:`change_left`): what is left then is the calibration's form gap.  After each
   addition all selected terms are refitted together (one Jacobi pass).  When no
   single candidate earns its place, *pairs* are tried
   (complementary effects: one mends the training runs, the other the held-out ones,
   and neither passes both tests alone).  When nothing more is added, a *swap pass*
   tries the plausible candidates in the place of each selected term (a look-alike
   taken first while another effect still hid the difference is replaced), and the
   forward steps resume after a swap (at most three rounds).
   With ``components_first`` (a model of another design), a first selection over the
   component sizes (pump and vane displacement, spring stiffness) runs before the
   effects are sought on top of it.
   **Drop-one check** of the final set: every named term must still earn its place
   given the others, as a forward step would (``min_step_gain`` of the gap of the final
   model without it: held-out, or training when the held-out runs show no significant
   gap without it, and ``ΔBIC >= bic_threshold`` between the model without it and the
   final one; against both floors, some run beyond its floor without it).  A pair is
   accepted on its joint gain, and a term refitted beside later ones can lose its work
   to them; such a term is dropped (the weakest first, the rest
   refitted, the check repeated), and the summary names it.  What it had taken is left
   to the verdict as residual.
5. **Verdict.**  ``no_significant_gap`` (the nominal model reproduces every run within
   ``gap_tol``: nothing searched).  Against a model with a known *floor*
   (:mod:`.floor`: the residual the calibrated model leaves on healthy held-out runs,
   stored by ``calibrate`` in the profile, or given), the verdict judges the *change
   since the calibration*.  With ``B`` today's held-out gap against the model (mean over
   the held-out runs of the excess NRMSE of all compared signals), ``A`` the same after
   the named terms, ``F`` and ``tol`` the floor and its tolerance for the same
   experiments (:meth:`.floor.Floor.judge`: two standard deviations of the healthy
   runs' own scatter), the change is ``B - F`` and the share of it removed
   ``(B - A) / (B - F)``:

   * ``no_change_since_calibration``: ``B <= F + tol`` and nothing named (a control);
   * ``explained``: terms named, the share removed ``>= explained_change`` (0.70), the
     remaining gap ``A <= F + tol``, and no fitted value at a bound;
   * ``ambiguous``: as explained, but rival candidates explain the same residual about
     equally (an ambiguity set, with the experiment that separates them);
   * ``partially_explained``: terms named, but not all of the above (the residual's
     signal and band, the values at a bound, or a change within the floor's tolerance
     are reported);
   * ``unexplained``: nothing named and ``B > F + tol``.

   Without a floor (an uncalibrated model) the old absolute rule holds: ``explained``
   when the held-out gap left (worst run) is within ``gap_tol`` or below ``1 -
   explained_fraction`` of where it started, on the held-out and on all runs; a value
   at a bound is never explained there either.  The report gives both gaps apart
   (:meth:`Diagnosis.gaps_apart`): model vs healthy bench (the floor) and healthy bench
   vs today (the change, the remaining gap, the share removed).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import sys
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sea_msgs_py.params import ParameterError
from sea_plant_sim.params import PlantParams, load_profile, profile_calibration

from . import candidates as cand_lib
from .ambiguity import experiments_that_excite, separating_experiments
from .candidates import Model, build_model, get_candidate, nominal_values
from .compare import (
    OBJECTIVE_WEIGHTS,
    PRIMARY,
    SIGNALS,
    BenchReference,
    RunComparison,
    analysis_band_hz,
)
from .data import BenchRun, model_for
from .errors import DiagnosisError
from .fitting import FitOutcome, ParamEstimate, fit_parameters, neg2_log_likelihood
from .floor import TRAINING_FLOOR_KEY, Floor, floor_of_profile
from .lines import LineSummary, compare_lines, run_lines, summarize
from .locate import RunLocation, locate_run, residual_band
from .recorded_range import LEAKAGE_KEYS, leakage_in_range
from .runner import simulate

__all__ = ['AMBIGUOUS', 'EXPLAINED', 'NO_CHANGE', 'NO_GAP', 'PARTIAL', 'UNEXPLAINED',
           'CandidateFit', 'floor_verdict', 'Diagnosis', 'DiagnosisOptions', 'detection_limits',
           'change_left', 'diagnose', 'drop_one_check', 'gap_left', 'ranks_on_held',
           'split_runs']

COMPONENT_STAGE = cand_lib.COMPONENTS + ('spring_stiffness',)
"""Candidates of the first stage with ``components_first``: the sizes a model of another
design gets wrong (pump and vane displacement, spring stiffness)."""

NO_GAP = 'no_significant_gap'
EXPLAINED = 'explained'
PARTIAL = 'partially_explained'
UNEXPLAINED = 'unexplained'
AMBIGUOUS = 'ambiguous'
NO_CHANGE = 'no_change_since_calibration'
SCREEN_U_1D = (0.2, 0.5, 0.8)
"""Unit coordinates of a one-parameter candidate's screening (points of the default
11-point grid of the full fit, so they are reused there)."""
SCREEN_NEAR_U = 0.1
"""A one-parameter candidate is also screened one grid step (of the 11-point grid) on
each side of its no-effect value, then at the minimum of the parabola through those
three points when it lies between them: a moderate change next to the no-effect value (a
spring 15 % or 5 % softer, whose no-effect value 1.0 sits at u = 0.5 of [0.4, 1.6]) is
otherwise screened only at the far points, overshoots there and is screened out."""
SCREEN_U_2D = ((0.25, 0.25), (0.25, 0.75), (0.75, 0.25), (0.75, 0.75), (0.5, 0.5))
"""Unit coordinates of a two-parameter candidate's screening (points of the 5 x 5 grid)."""
AMBIGUITY_GAIN = 0.10
"""Two candidates explain a residual 'about equally' when their held-out gap removed
differs by less than this (NRMSE scale) and their BIC by less than ``bic_threshold``."""


@dataclass(frozen=True)
class DiagnosisOptions:
    """Settings of a diagnosis (defaults are the documented method)."""

    candidates: tuple[str, ...] = cand_lib.candidate_names()
    jobs: int = 2
    f_c_hz: float | None = None
    max_terms: int = 4
    bic_threshold: float = 10.0
    min_step_gain: float = 0.10
    gap_tol: float = 0.03
    explained_fraction: float = 0.90
    explained_change: float = 0.70
    grid_points: int = 11
    screen_keep: int = 6
    screen_margin: float = 20.0
    refit: bool = True
    components_first: bool = False
    ambiguity: bool = True
    detection_limits: bool = True
    progress: Callable[[str], None] | None = None

    def __post_init__(self) -> None:
        cand_lib.check_names(self.candidates)
        if self.jobs < 1:
            raise DiagnosisError(f'jobs: must be >= 1, got {self.jobs}')
        if self.max_terms < 1:
            raise DiagnosisError(f'max_terms: must be >= 1, got {self.max_terms}')
        if not 0.0 < self.explained_change <= 1.0:
            raise DiagnosisError(f'explained_change: must lie in (0, 1], got '
                                 f'{self.explained_change}')
        if not 0.0 < self.gap_tol < 1.0:
            raise DiagnosisError(f'gap_tol: must lie in (0, 1), got {self.gap_tol}')
        if self.screen_keep < 0:
            raise DiagnosisError(f'screen_keep: must be >= 0 (0: no screening), got '
                                 f'{self.screen_keep}')
        if self.grid_points < 3:
            raise DiagnosisError(f'grid_points: must be >= 3, got {self.grid_points}')


@dataclass
class Evaluation:
    """A model on a set of runs: comparisons and line summaries."""

    comparisons: dict[str, RunComparison]
    lines: dict[str, LineSummary]

    def excess(self, labels: Sequence[str]) -> float:
        """Mean excess cost over ``labels``."""
        return float(np.mean([self.comparisons[k].excess_cost for k in labels])) if labels else 0.0

    def primary_excess_nrmse(self, labels: Sequence[str]) -> float:
        """Largest excess NRMSE of the load-cell torque over ``labels``."""
        vals = [self.comparisons[k].gaps[PRIMARY].excess_nrmse for k in labels]
        return float(max(vals)) if vals else 0.0

    def overall_excess_nrmse(self, labels: Sequence[str]) -> float:
        """Largest sqrt(excess cost) over ``labels`` (all weighted signals)."""
        vals = [math.sqrt(self.comparisons[k].excess_cost) for k in labels]
        return float(max(vals)) if vals else 0.0

    def mean_overall_excess_nrmse(self, labels: Sequence[str]) -> float:
        """Mean sqrt(excess cost) over ``labels`` (the headline's figure; the floor's)."""
        vals = [math.sqrt(self.comparisons[k].excess_cost) for k in labels]
        return float(np.mean(vals)) if vals else 0.0

    def headline(self, labels: Sequence[str]) -> dict:
        """Load-cell NRMSE, excess NRMSE, RMS gain error dB and phase error deg (means)."""
        if not labels:
            return {}
        g = [self.comparisons[k].gaps[PRIMARY] for k in labels]
        ls = [self.lines[k] for k in labels if k in self.lines and self.lines[k].n_lines]
        return {
            'load_cell_nrmse': float(np.mean([x.nrmse for x in g])),
            'load_cell_excess_nrmse': float(np.mean([x.excess_nrmse for x in g])),
            'overall_excess_nrmse': self.mean_overall_excess_nrmse(labels),
            'rms_gain_error_db': (float(np.sqrt(np.mean([s.rms_gain_error_db ** 2 for s in ls])))
                                  if ls else None),
            'rms_phase_error_deg': (float(np.sqrt(np.nanmean(
                [s.rms_phase_error_deg ** 2 for s in ls]))) if ls and any(
                    math.isfinite(s.rms_phase_error_deg) for s in ls) else None),
        }

    def to_dict(self) -> dict:
        return {'comparisons': {k: c.to_dict() for k, c in self.comparisons.items()},
                'lines': {k: s.to_dict() for k, s in self.lines.items()}}


@dataclass
class CandidateFit:
    """One candidate fitted on top of a base model."""

    name: str
    kind: str
    base_terms: tuple[tuple[str, tuple[float, ...]], ...]
    values: tuple[float, ...]
    estimates: tuple[ParamEstimate, ...]
    plant_changes: dict[str, Any]
    neg2ll: float
    bic: float
    delta_bic: float
    train: Evaluation
    held: Evaluation
    held_gap_removed: float
    train_gap_removed: float
    n_evaluations: int
    wall_s: float

    def to_dict(self) -> dict:
        return {'name': self.name, 'kind': self.kind, 'title': get_candidate(self.name).title,
                'base': [list(t) for t in self.base_terms], 'values': list(self.values),
                'estimates': [e.to_dict() for e in self.estimates],
                'plant_changes': self.plant_changes, 'neg2ll': self.neg2ll, 'bic': self.bic,
                'delta_bic': self.delta_bic, 'held_gap_removed': self.held_gap_removed,
                'train_gap_removed': self.train_gap_removed,
                'n_evaluations': self.n_evaluations, 'wall_s': self.wall_s,
                'train': self.train.to_dict(), 'held': self.held.to_dict()}


@dataclass
class Diagnosis:
    """Everything the diagnosis found (see :mod:`.report` for the written form)."""

    verdict: str
    summary: str
    model: str
    runs: list[dict]
    train: list[str]
    held: list[str]
    in_sample: bool
    f_c_hz: float
    options: dict
    nominal: Evaluation
    nominal_locations: list[RunLocation]
    ranking: list[CandidateFit]
    steps: list[dict]
    selected: list[dict]
    final: Evaluation | None
    final_locations: list[RunLocation]
    residual: list[dict]
    gap_before: dict
    gap_after: dict
    wall_s: float
    signals: dict[str, dict[str, np.ndarray]] = field(default_factory=dict, repr=False)
    ambiguity: list[dict] = field(default_factory=list)
    calibration: dict | None = None
    floor: dict | None = None
    drop_one: list[dict] = field(default_factory=list)
    detection_limits: list[dict] = field(default_factory=list)
    leakage: dict | None = None

    def selected_names(self) -> list[str]:
        return [s['name'] for s in self.selected]

    def to_dict(self) -> dict:
        return {
            'verdict': self.verdict, 'summary': self.summary, 'model': self.model,
            'runs': self.runs, 'train': self.train, 'held_out': self.held,
            'in_sample': self.in_sample, 'analysis_band_hz': self.f_c_hz,
            'options': self.options, 'gap_before': self.gap_before,
            'gap_after': self.gap_after, 'selected': self.selected,
            'ranking': [f.to_dict() for f in self.ranking], 'steps': self.steps,
            'nominal': self.nominal.to_dict(),
            'nominal_locations': [loc.to_dict() for loc in self.nominal_locations],
            'final': self.final.to_dict() if self.final is not None else None,
            'final_locations': [loc.to_dict() for loc in self.final_locations],
            'residual': self.residual, 'wall_s': self.wall_s,
            'ambiguity': self.ambiguity, 'calibration': self.calibration,
            'floor': self.floor, 'gaps_apart': self.gaps_apart(),
            'drop_one': self.drop_one, 'detection_limits': self.detection_limits,
            'leakage': self.leakage,
        }

    def gaps_apart(self) -> dict:
        """The gap 'model vs healthy bench' (the floor: what the model in use leaves on
        the healthy bench's held-out runs; None without one) and 'healthy bench vs
        today' (this diagnosis: the change since the calibration, what the named terms
        leave of it and the share they remove), on one scale: the mean over the held-out
        runs of the excess NRMSE of all compared signals."""
        before = self.gap_before.get('held_out', {}).get('overall_excess_nrmse')
        after = self.gap_after.get('held_out', {}).get('overall_excess_nrmse')
        today = {'gap_nominal': before, 'gap_after_diagnosis': after}
        fitted = None
        if self.calibration:  # the calibration's own runs (in-sample), for the record
            gap = self.calibration.get('gap_model_vs_healthy_bench') or {}
            fitted = {
                'base_model': self.calibration.get('model'),
                'before_calibration_worst_excess_nrmse': max(
                    (g['overall_excess_nrmse'] for g in (gap.get('before') or {}).values()),
                    default=None),
                'after_calibration_worst_excess_nrmse': max(
                    (g['overall_excess_nrmse'] for g in (gap.get('after') or {}).values()),
                    default=None),
                'calibrated_on': [r.get('source') for r in self.calibration.get('runs', [])],
                'date_utc': self.calibration.get('date_utc')}
        if not self.floor:
            return {'model_vs_healthy_bench': None, 'calibration_fit': fitted,
                    'healthy_bench_vs_today': today}
        f, tol = self.floor['excess_nrmse'], self.floor['tolerance']
        change = None if before is None else before - f
        left = None if after is None else after - f
        today.update({
            'change_since_calibration': change,
            'change_left': left,
            'change_significant': change is not None and change > tol,
            'share_of_change_removed': _share(before, after, f, tol)})
        return {'model_vs_healthy_bench': self.floor, 'calibration_fit': fitted,
                'healthy_bench_vs_today': today}


def gap_left(evaluation: Evaluation, labels: Sequence[str], gap_tol: float,
             floor: tuple[float, float] | None = None) -> bool:
    """Whether the runs ``labels`` show a gap left to explain under ``evaluation``.

    Against a floor ``(floor, tolerance)``: their mean overall excess NRMSE above
    ``floor + tolerance`` (the change since the calibration; the form gap the
    calibration leaves is no gap of today's bench).  Without one: the worst run above
    ``gap_tol``.
    """
    if floor is not None:
        return evaluation.mean_overall_excess_nrmse(labels) > floor[0] + floor[1]
    return evaluation.overall_excess_nrmse(labels) > gap_tol


def ranks_on_held(evaluation: Evaluation, held: Sequence[str], train: Sequence[str],
                  gap_tol: float, held_floor: tuple[float, float] | None = None,
                  train_floor: tuple[float, float] | None = None) -> bool:
    """Whether a step ranks candidates by the held-out runs (else by the training runs).

    By the held-out runs while they show a gap left to explain (:func:`gap_left`).  When
    they do not, by the training runs: without a floor always (the exact-form rule);
    against a floor only when the training runs changed since the calibration, their
    mean above the training floor + tolerance.  A training gap at its floor is the form
    gap of the calibration's own experiments, there on a healthy repeat too, and a
    candidate that mends it would be named on a bench that did not change; so with no
    training floor known, or none crossed, the held-out runs rank (a candidate must then
    remove ``min_step_gain`` of their gap to be named).
    """
    if gap_left(evaluation, held, gap_tol, held_floor):
        return True
    if held_floor is None:
        return False
    if train_floor is None:
        return True
    return not gap_left(evaluation, train, gap_tol, train_floor)


def change_left(evaluation: Evaluation, held: Sequence[str], train: Sequence[str],
                gap_tol: float, held_floor: tuple[float, float] | None = None,
                train_floor: tuple[float, float] | None = None) -> bool:
    """Whether any run shows a change left to explain under ``evaluation``.

    Against a floor and a training floor both known: the held-out runs' mean beyond the
    floor's tolerance, or the training runs' mean beyond the training floor's
    (:func:`gap_left`).  When neither is, what is left is the form gap the calibration
    leaves on the healthy bench itself, there on a healthy repeat too: a term that mends
    part of it names a change the bench did not make, so no step is taken and no term
    kept on it.  Without both floors always True (the steps' own tests decide).
    """
    if held_floor is None or train_floor is None:
        return True
    return (gap_left(evaluation, held, gap_tol, held_floor)
            or gap_left(evaluation, train, gap_tol, train_floor))


def _share(before: float | None, after: float | None, floor: float, tol: float
           ) -> float | None:
    """Share of the change since calibration removed, ``(B - A) / (B - F)``; None when
    the change is within the floor's tolerance (a ratio of two small numbers)."""
    if before is None or after is None or before - floor <= tol:
        return None
    return float((before - after) / (before - floor))


# --------------------------------------------------------------------------
# Split
# --------------------------------------------------------------------------
def split_runs(runs: Sequence[BenchRun], train: Sequence[str] | None = None
               ) -> tuple[list[int], list[int], bool]:
    """Indices of the training and held-out runs, and whether the fit is in-sample.

    ``train`` selects training runs by label, experiment name or 0-based index; the
    rest are held out.  Default: see the module docstring.
    """
    n = len(runs)
    if n == 0:
        raise DiagnosisError('no runs given')
    if train:
        chosen = set()
        for item in train:
            hits = [i for i, r in enumerate(runs) if item in (r.label, r.experiment)
                    or (str(item).isdigit() and int(item) == i)]
            if not hits:
                raise DiagnosisError(f'--train {item!r}: no run has that label, experiment '
                                     'or index')
            chosen.update(hits)
        tr = sorted(chosen)
        held = [i for i in range(n) if i not in chosen]
        if not held:
            return tr, tr, True
        return tr, held, False
    if n == 1:
        return [0], [0], True
    last = runs[-1].experiment
    held = [i for i, r in enumerate(runs) if r.experiment == last]
    if len(held) == n:
        held = [n - 1]
    tr = [i for i in range(n) if i not in held]
    return tr, held, False


# --------------------------------------------------------------------------
# Worker context (module global: inherited by forked workers)
# --------------------------------------------------------------------------
class _Context:
    def __init__(self, runs: Sequence[BenchRun], nominal: PlantParams, f_c_hz: float,
                 train: Sequence[int], held: Sequence[int], options: DiagnosisOptions) -> None:
        self.runs = list(runs)
        self.nominal = nominal
        self.f_c_hz = f_c_hz
        self.train = list(train)
        self.held = list(held)
        self.options = options
        self.refs = [BenchReference(r, f_c_hz, SIGNALS) for r in runs]
        self.bench_lines = [run_lines(r, r.signals[PRIMARY]) for r in runs]
        cal = [r.setup.driver['spring_stiffness_nm_per_rad'] for r in runs]
        defl = [float(np.max(np.abs(r.signals['spring_torque_nm']))) / c
                for r, c in zip(runs, cal)]
        self.cand_ctx = cand_lib.context_from(cal, defl, runs[0].setup.control_period_s)
        self.n_eff: list[float] = [1.0] * len(runs)
        self.held_floor: tuple[float, float] | None = None
        """``(floor, tolerance)`` of the held-out runs' experiments, when the model has a
        floor (:meth:`rank_on_held`)."""
        self.train_floor: tuple[float, float] | None = None
        """The same of the training runs' experiments, from the calibration's fitted runs
        (:meth:`rank_on_held`)."""
        self._nominal_sims: dict[tuple, dict] = {}
        self._recent: OrderedDict[tuple, dict] = OrderedDict()

    def rank_on_held(self, evaluation: Evaluation) -> bool:
        """Whether a step ranks candidates by the held-out runs under ``evaluation``
        (:func:`ranks_on_held`)."""
        return ranks_on_held(evaluation, self.labels(self.held), self.labels(self.train),
                             self.options.gap_tol, self.held_floor, self.train_floor)

    def change_left(self, evaluation: Evaluation) -> bool:
        """Whether any run shows a change beyond its floor under ``evaluation``
        (:func:`change_left`)."""
        return change_left(evaluation, self.labels(self.held), self.labels(self.train),
                           self.options.gap_tol, self.held_floor, self.train_floor)

    def detection_threshold(self, before: float | None = None) -> float:
        """The change a run must show to be seen (:func:`detection_limits`).

        ``gap_tol``; against a floor ``F ± tol`` with today's held-out gap ``before``
        (``B``), the change that lifts ``B`` above ``F + tol`` when it adds in quadrature
        (orthogonal to the residual already there, the usual case),
        ``sqrt((F + tol)^2 - B^2)``, when that is larger: 0.030 at ``B = F`` on the
        other bench a's 0.046 ± 0.009.
        """
        if self.held_floor is None or before is None:
            return self.options.gap_tol
        f, tol = self.held_floor
        return max(self.options.gap_tol, math.sqrt(max(0.0, (f + tol) ** 2 - before ** 2)))

    def anchor_nominal(self) -> Evaluation:
        """Anchor every run's comparison on the nominal model, set the effective sample
        counts (of the nominal residual) and return the nominal evaluation."""
        nom_model = Model(self.nominal)
        all_idx = list(range(len(self.runs)))
        for i in all_idx:
            self.refs[i].anchor(self.simulate(i, nom_model))
        nominal_eval = self.evaluate(nom_model, all_idx, with_n_eff=True)
        for i in all_idx:
            comp = nominal_eval.comparisons[self.runs[i].label]
            self.n_eff[i] = float(np.median([comp.gaps[s].n_eff for s in OBJECTIVE_WEIGHTS]))
        return nominal_eval

    def simulate(self, i: int, model: Model) -> dict[str, np.ndarray]:
        """Signals of run ``i`` on ``model``: nominal ones kept, the last 32 others too."""
        key = (i, model.params.kernel.tobytes(), model.delay_periods)
        hit = self._nominal_sims.get(key) or self._recent.get(key)
        if hit is not None:
            return hit
        run = self.runs[i]
        sim = simulate(run.setup, model_for(run, model.params), delay_periods=model.delay_periods)
        signals = finite_signals(sim.signals)
        if not model.terms:
            self._nominal_sims[key] = signals
        else:  # base models and best points are asked for again by the next fits
            self._recent[key] = signals
            while len(self._recent) > 32:
                self._recent.popitem(last=False)
        return signals

    def compare(self, i: int, model: Model) -> RunComparison:
        return self.refs[i].compare(self.simulate(i, model), OBJECTIVE_WEIGHTS)

    def evaluate(self, model: Model, indices: Sequence[int], lines: bool = True,
                 with_n_eff: bool = False) -> Evaluation:
        comps: dict[str, RunComparison] = {}
        summ: dict[str, LineSummary] = {}
        for i in indices:
            sig = self.simulate(i, model)
            run = self.runs[i]
            comps[run.label] = self.refs[i].compare(sig, OBJECTIVE_WEIGHTS, with_n_eff)
            if lines and self.bench_lines[i]:
                m_lines = run_lines(run, _model_lc(sig, run.setup.n))
                summ[run.label] = summarize(compare_lines(self.bench_lines[i], m_lines))
        return Evaluation(comps, summ)

    def neg2ll(self, model: Model, indices: Sequence[int]) -> tuple[float, tuple[float, ...]]:
        costs = tuple(self.compare(i, model).cost for i in indices)
        return neg2_log_likelihood(costs, [self.n_eff[i] for i in indices]), costs

    def labels(self, indices: Sequence[int]) -> list[str]:
        return [self.runs[i].label for i in indices]


def finite_signals(signals: Mapping[str, np.ndarray]) -> Mapping[str, np.ndarray]:
    """``signals``, or, when a model diverged, the same with its non-finite samples at 0.

    A model that diverges predicts nothing from there on: it then scores as badly as one
    that predicts silence (a residual as large as the bench's signal), and a fit steps
    away from it, instead of the whole diagnosis stopping on a NaN.
    """
    if all(np.all(np.isfinite(v)) for v in signals.values()):
        return signals
    return {k: np.nan_to_num(np.asarray(v, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
            for k, v in signals.items()}


def _model_lc(sig: Mapping[str, np.ndarray], n: int) -> np.ndarray:
    return np.asarray(sig[PRIMARY][:n])


_CTX: _Context | None = None


@dataclass
class Screening:
    """A candidate's cheap score: the best of a few points on the training runs."""

    name: str
    values: tuple[float, ...]
    delta_bic: float
    seen: dict[tuple[float, ...], tuple[float, tuple[float, ...]]]
    wall_s: float

    def to_dict(self) -> dict:
        return {'name': self.name, 'values': list(self.values), 'delta_bic': self.delta_bic,
                'n_evaluations': len(self.seen), 'wall_s': self.wall_s}


def _screen_task(args: tuple[str, tuple, int]) -> Screening:
    """Score candidate ``name`` at its screening points (module docstring, step 3)."""
    name, base_terms, position = args
    ctx = _CTX
    assert ctx is not None
    t0 = time.perf_counter()
    cand = get_candidate(name)
    terms = list(base_terms)
    before = build_model(ctx.nominal, terms[:position], ctx.cand_ctx).params
    defs = cand.param_defs(ctx.cand_ctx)
    points: list[tuple[float, ...]] = []
    none_values = nominal_values(cand, before, ctx.cand_ctx)
    grid = [(u,) for u in SCREEN_U_1D] if len(defs) == 1 else list(SCREEN_U_2D)
    near: list[float] = []
    if all(math.isfinite(v) and d.lower <= v <= d.upper for v, d in zip(none_values, defs)):
        points.append(tuple(float(v) for v in none_values))
        if len(defs) == 1:
            # the grid points next to the no-effect value, on each side
            u0 = round(defs[0].to_unit(none_values[0]) / SCREEN_NEAR_U) * SCREEN_NEAR_U
            near = [round(u, 10) for u in (u0 - SCREEN_NEAR_U, u0 + SCREEN_NEAR_U)
                    if 0.0 <= u <= 1.0]
            grid += [(u,) for u in near if all(abs(u - g) > 1e-9 for g in SCREEN_U_1D)]
    points += [tuple(d.from_unit(u) for d, u in zip(defs, us)) for us in grid]
    points += [tuple(float(x) for x in h)
               for h in cand.hints([ctx.runs[i] for i in ctx.train], ctx.cand_ctx)
               if all(d.lower <= x <= d.upper for d, x in zip(defs, h))]
    seen: dict[tuple[float, ...], tuple[float, tuple[float, ...]]] = {}
    for values in points:
        key = tuple(round(v, 12) for v in values)
        if key not in seen:
            new = terms[:position] + [(name, values)] + terms[position:]
            seen[key] = ctx.neg2ll(build_model(ctx.nominal, new, ctx.cand_ctx), ctx.train)
    if len(near) == 2 and defs[0].scale != 'int':
        # a small change next to the no-effect value: one parabolic step through the
        # no-effect value and its two near points (a point of the full fit, too)
        d = defs[0]
        us = [d.to_unit(none_values[0])] + near
        js = [seen[(round(d.from_unit(u), 12),) if u in near
                   else tuple(round(float(v), 12) for v in none_values)][0] for u in us]
        u_star = _parabola_vertex(us, js)
        if u_star is not None and min(near) < u_star < max(near) and all(
                abs(u_star - u) > 1e-3 for u in us):
            value = (float(d.from_unit(u_star)),)
            new = terms[:position] + [(name, value)] + terms[position:]
            seen[(round(value[0], 12),)] = ctx.neg2ll(
                build_model(ctx.nominal, new, ctx.cand_ctx), ctx.train)
    best = min(seen, key=lambda k: seen[k][0])
    base_score, _ = ctx.neg2ll(build_model(ctx.nominal, terms, ctx.cand_ctx), ctx.train)
    log_n = math.log(max(sum(ctx.n_eff[i] for i in ctx.train), 2.0))
    delta = seen[best][0] - base_score + len(defs) * log_n
    return Screening(name, best, float(delta), seen, time.perf_counter() - t0)


def _parabola_vertex(us: Sequence[float], js: Sequence[float]) -> float | None:
    """Abscissa of the minimum of the parabola through three points (None when it has
    no minimum)."""
    (u1, u2, u3), (j1, j2, j3) = us, js
    den = (u1 - u2) * (u1 - u3) * (u2 - u3)
    if den == 0.0:
        return None
    a = (u3 * (j2 - j1) + u2 * (j1 - j3) + u1 * (j3 - j2)) / den
    b = (u3 ** 2 * (j1 - j2) + u2 ** 2 * (j3 - j1) + u1 ** 2 * (j2 - j3)) / den
    if not a > 0.0:
        return None
    return -b / (2.0 * a)


def _screen(pool: _Pool, ctx: _Context, opts: DiagnosisOptions, terms: Terms,
            names: Sequence[str], say: Callable[[str], None]
            ) -> tuple[list[str], dict[str, Screening]]:
    """The candidates worth a full fit on top of ``terms`` and every screening.

    All of ``names`` when there are no more than ``screen_keep`` (or screening is off).
    """
    if opts.screen_keep == 0 or len(names) <= opts.screen_keep:
        return list(names), {}
    screens = pool.map(_screen_task, [(n, tuple(terms), len(terms)) for n in names])
    screens.sort(key=lambda sc: sc.delta_bic)
    cut = screens[opts.screen_keep - 1].delta_bic
    keep = [sc.name for k, sc in enumerate(screens) if k < opts.screen_keep
            or (sc.delta_bic < 0.0 and sc.delta_bic <= cut + opts.screen_margin)]
    say(f'  screening: {len(keep)} of {len(names)} kept for the full fit (' + ', '.join(
        f'{sc.name} {sc.delta_bic:+.0f}' for sc in screens) + ')')
    return [n for n in names if n in keep], {sc.name: sc for sc in screens}


def _fit_task(args: tuple) -> CandidateFit:
    name, base_terms, position = args[:3]
    seen = args[3] if len(args) > 3 else None
    ctx = _CTX
    assert ctx is not None
    t0 = time.perf_counter()
    cand = get_candidate(name)
    terms = list(base_terms)
    base_model = build_model(ctx.nominal, terms, ctx.cand_ctx)
    # terms before the candidate's place define what its scale factors multiply
    before = build_model(ctx.nominal, terms[:position], ctx.cand_ctx).params

    def with_values(values: Sequence[float]) -> Model:
        new = terms[:position] + [(name, tuple(values))] + terms[position:]
        return build_model(ctx.nominal, new, ctx.cand_ctx)

    def evaluate(values: tuple[float, ...]) -> tuple[float, tuple[float, ...]]:
        return ctx.neg2ll(with_values(values), ctx.train)

    def scale_at(values: Sequence[float]) -> float:
        # effective samples of the fitted residual over those of the nominal one
        model = with_values(values)
        n_fit = 0.0
        for i in ctx.train:
            gaps = ctx.refs[i].compare(ctx.simulate(i, model), with_n_eff=True).gaps
            n_fit += float(np.median([gaps[s].n_eff for s in OBJECTIVE_WEIGHTS]))
        return n_fit / max(sum(ctx.n_eff[i] for i in ctx.train), 1e-9)

    hints = cand.hints([ctx.runs[i] for i in ctx.train], ctx.cand_ctx)
    outcome: FitOutcome = fit_parameters(cand, ctx.cand_ctx, before, evaluate,
                                         grid_points=ctx.options.grid_points, hints=hints,
                                         likelihood_scale=scale_at, seen=seen)
    model = with_values(outcome.values)
    base_score, _ = ctx.neg2ll(base_model, ctx.train)
    n_total = sum(ctx.n_eff[i] for i in ctx.train)
    k_base = sum(len(get_candidate(n).params) for n, _ in terms)
    k_new = k_base + len(cand.params)
    bic = outcome.neg2ll + k_new * math.log(max(n_total, 2.0))
    bic_base = base_score + k_base * math.log(max(n_total, 2.0))
    train_eval = ctx.evaluate(model, ctx.train)
    held_eval = ctx.evaluate(model, ctx.held)
    base_train = ctx.evaluate(base_model, ctx.train, lines=False)
    base_held = ctx.evaluate(base_model, ctx.held, lines=False)
    held_lab, train_lab = ctx.labels(ctx.held), ctx.labels(ctx.train)
    changes = cand_lib.describe_values(name, outcome.values, before, ctx.cand_ctx)
    return CandidateFit(
        name, cand.kind, tuple(base_terms), outcome.values, outcome.estimates, changes,
        outcome.neg2ll, bic, bic - bic_base, train_eval, held_eval,
        _removed(base_held.excess(held_lab), held_eval.excess(held_lab)),
        _removed(base_train.excess(train_lab), train_eval.excess(train_lab)),
        outcome.n_evaluations, time.perf_counter() - t0)


def _removed(before: float, after: float) -> float:
    """Share of a gap (excess cost) removed, on the NRMSE scale: 1 - sqrt(after/before)."""
    if before <= 0.0:
        return 0.0
    return float(1.0 - math.sqrt(max(after, 0.0) / before))


# --------------------------------------------------------------------------
# Parallel map
# --------------------------------------------------------------------------
class _Pool:
    """Fork-based process pool sharing the context; serial when jobs == 1."""

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs
        self.executor: ProcessPoolExecutor | None = None
        if jobs > 1 and 'fork' in mp.get_all_start_methods():
            self.executor = ProcessPoolExecutor(jobs, mp_context=mp.get_context('fork'))

    def map(self, fn: Callable, items: Sequence, on_done: Callable[[Any], None] | None = None
            ) -> list:
        if self.executor is None:
            out = []
            for it in items:
                res = fn(it)
                if on_done:
                    on_done(res)
                out.append(res)
            return out
        futures = [self.executor.submit(fn, it) for it in items]
        results = []
        for fut in futures:
            res = fut.result()
            if on_done:
                on_done(res)
            results.append(res)
        return results

    def close(self) -> None:
        if self.executor is not None:  # also on an error or Ctrl-C: drop what is queued
            self.executor.shutdown(cancel_futures=True)


# --------------------------------------------------------------------------
# The diagnosis
# --------------------------------------------------------------------------
def load_model(model: str | Path | PlantParams, overrides: Mapping[str, Any] | None = None
               ) -> PlantParams:
    """The nominal model: a profile name, a YAML path or ready parameters."""
    if isinstance(model, PlantParams):
        return model.with_overrides(overrides) if overrides else model
    return load_profile(model, dict(overrides or {}))


def diagnose(runs: Sequence[BenchRun], model: str | Path | PlantParams, *,
             train: Sequence[str] | None = None, options: DiagnosisOptions | None = None,
             model_overrides: Mapping[str, Any] | None = None,
             keep_signals: bool = True, floor: Floor | None = None,
             training_floor: Floor | None = None) -> Diagnosis:
    """Diagnose the gap between the bench ``runs`` and the nominal ``model``.

    Parameters
    ----------
    runs
        Bench runs (:func:`~sea_diagnosis.data.load_bag` or
        :func:`~sea_diagnosis.data.from_record`).
    model
        Plant profile name, profile YAML path, or :class:`PlantParams`.
    train
        Training runs by label, experiment or index (default: see :func:`split_runs`).
    options
        :class:`DiagnosisOptions`.
    model_overrides
        Plant overrides on top of ``model``.
    keep_signals
        Keep the nominal and final simulated signals for the plots.
    floor
        The residual of the model on the healthy bench (:mod:`.floor`); default the one
        stored in the profile YAML ``model`` (``calibrate``), else none (the absolute
        rule of the verdict).
    training_floor
        The same on the runs the calibration was fitted to (in-sample); default the one
        stored in the profile.  With it, a step whose held-out runs show no change ranks
        by the training runs when those changed (:meth:`_Context.rank_on_held`).
    """
    global _CTX
    opts = options or DiagnosisOptions()
    t_start = time.perf_counter()
    say = opts.progress or (lambda msg: None)
    runs = list(runs)
    labels = [r.label for r in runs]
    if len(set(labels)) != len(labels):
        raise DiagnosisError(f'run labels must be unique, got {labels}')
    periods = {round(r.setup.control_period_s, 12) for r in runs}
    if len(periods) != 1:
        raise DiagnosisError(f'runs have different control periods: {sorted(periods)}')
    nominal = load_model(model, model_overrides)
    model_name = model if isinstance(model, (str, Path)) else nominal.profile
    tr, held, in_sample = split_runs(runs, train)
    f_c = analysis_band_hz(runs, opts.f_c_hz)
    ctx = _Context(runs, nominal, f_c, tr, held, opts)
    _CTX = ctx
    say(f'{len(runs)} runs ({len(tr)} training, {len(held)} held out'
        f'{", in-sample" if in_sample else ""}); analysis band 0-{f_c:.0f} Hz; model '
        f'{model_name}')

    # ---- nominal
    nom_model = Model(nominal)
    all_idx = list(range(len(runs)))
    nominal_eval = ctx.anchor_nominal()
    nominal_locs = [locate_run(runs[i], ctx.refs[i], ctx.simulate(i, nom_model), opts.gap_tol,
                               {f'input->{PRIMARY}': ctx.bench_lines[i]}) for i in all_idx]
    tr_lab, held_lab = ctx.labels(tr), ctx.labels(held)
    gap_before = {'held_out': nominal_eval.headline(held_lab),
                  'training': nominal_eval.headline(tr_lab)}
    overall = nominal_eval.overall_excess_nrmse(labels)
    say(f'nominal: largest excess NRMSE {overall:.3f} (all signals), load cell '
        f'{nominal_eval.primary_excess_nrmse(labels):.3f}')
    run_info = [{'label': r.label, 'experiment': r.experiment, 'source': r.source,
                 'status': r.status, 'reason': r.reason, 'duration_s': float(r.t_s[-1]),
                 'control': 'closed_loop' if r.closed_loop else 'open_loop',
                 'role': 'training' if i in tr and i not in held else
                 ('held_out' if i in held and i not in tr else 'training + held_out'),
                 'n_eff': ctx.n_eff[i]} for i, r in enumerate(runs)]
    calibration = None
    if isinstance(model, (str, Path)):
        try:
            calibration = profile_calibration(model)
        except (OSError, ValueError, ParameterError):
            calibration = None
    if floor is None and isinstance(model, (str, Path)) and calibration:
        try:
            floor = floor_of_profile(model)
        except DiagnosisError as exc:
            say(f'floor of {model}: {exc}; judged without it')
            floor = None
    if floor is not None and training_floor is None and isinstance(model, (str, Path)):
        try:
            training_floor = floor_of_profile(model, TRAINING_FLOOR_KEY)
        except (DiagnosisError, OSError, ValueError, ParameterError):
            training_floor = None
    floor_info = None
    if floor is not None:
        held_exps = [runs[i].experiment for i in held]
        f_val, f_tol = floor.judge(held_exps)
        alike = sorted(set(held_exps) & set(floor.experiments()))
        floor_info = {**floor.to_dict(), 'excess_nrmse_all_runs': floor.excess_nrmse,
                      'excess_nrmse': f_val, 'tolerance': f_tol,
                      'judged_experiments': alike or sorted(floor.experiments())}
        if not alike:
            # the floor differs several-fold between experiments: a mean over others is a
            # rough stand-in, and the report says so
            floor_info['other_experiments'] = sorted(set(held_exps))
            say(f'the floor has no healthy run of {", ".join(sorted(set(held_exps)))}: judged '
                f'against its mean over {", ".join(sorted(floor.experiments()))}; calibrate '
                'with --held-out bags of the experiments you diagnose')
        if abs(floor.analysis_band_hz - f_c) > 1e-6:
            # the floor's figures are of another band: comparable only roughly
            floor_info['band_mismatch_hz'] = [floor.analysis_band_hz, f_c]
            say(f'floor measured in 0-{floor.analysis_band_hz:.0f} Hz, this diagnosis in '
                f'0-{f_c:.0f} Hz: give --band {floor.analysis_band_hz:g} to compare alike')
        ctx.held_floor = (f_val, f_tol)
        say(f'floor (model vs healthy bench): {f_val:.3f} ± {f_tol:.3f}')
        train_exps = [runs[i].experiment for i in tr]
        if training_floor is not None and set(train_exps) & set(training_floor.experiments()):
            ctx.train_floor = training_floor.judge(train_exps)
            floor_info['training'] = {'excess_nrmse': ctx.train_floor[0],
                                      'tolerance': ctx.train_floor[1]}
            say(f'training floor (in-sample): {ctx.train_floor[0]:.3f} ± '
                f'{ctx.train_floor[1]:.3f}')
    base = dict(model=str(model_name), calibration=calibration, floor=floor_info,
                runs=run_info, train=tr_lab,
                held=held_lab, in_sample=in_sample, f_c_hz=f_c, options=_options_dict(opts),
                nominal=nominal_eval, nominal_locations=nominal_locs)
    signals: dict[str, dict[str, np.ndarray]] = {}
    if keep_signals:
        for i, r in enumerate(runs):
            signals[r.label] = {'nominal': ctx.simulate(i, nom_model)}

    if overall <= opts.gap_tol:
        summary = (f'No significant gap: the nominal model reproduces every run within the '
                   f'tolerance (largest excess NRMSE {overall:.3f} <= {opts.gap_tol}).')
        limits = (detection_limits(ctx, opts.candidates, ctx.detection_threshold(), say,
                                   opts.jobs) if opts.detection_limits else [])
        summary += _blind_text(limits)
        say(summary)
        return Diagnosis(NO_GAP, summary, ranking=[], steps=[], selected=[], final=None,
                         final_locations=[], residual=[], gap_before=gap_before,
                         gap_after=gap_before, wall_s=time.perf_counter() - t_start,
                         signals=signals, detection_limits=limits, **base)

    # ---- candidates and forward selection
    pool = _Pool(opts.jobs)
    try:
        if opts.components_first:
            comp = [n for n in opts.candidates if n in COMPONENT_STAGE]
            say(f'stage 1: component sizes ({", ".join(comp)})')
            terms, ranking, steps, latest = _forward_selection(
                pool, ctx, opts, nominal_eval, say, comp, [], len(comp))
            rest = [n for n in opts.candidates if n not in {t[0] for t in terms}
                    and n not in COMPONENT_STAGE]
            start = ctx.evaluate(build_model(nominal, terms, ctx.cand_ctx), all_idx)
            say('stage 2: unmodelled effects on top of ' + (
                ' + '.join(t[0] for t in terms) or 'nominal'))
            terms, ranking2, steps2, latest2 = _forward_selection(
                pool, ctx, opts, start, say, rest, terms, opts.max_terms + len(terms))
            ranking += ranking2
            steps += [dict(st, stage=2) for st in steps2]
            latest.update(latest2)
        else:
            terms, ranking, steps, latest = _forward_selection(
                pool, ctx, opts, nominal_eval, say, list(opts.candidates), [], opts.max_terms)
        terms, drop_one = _drop_one_check(pool, ctx, opts, terms, latest, say)
        ambiguity = (_ambiguity(pool, ctx, opts, terms, ranking, say)
                     if opts.ambiguity and terms else [])
    finally:
        pool.close()

    # ---- final model
    final_model = build_model(nominal, terms, ctx.cand_ctx)
    final_eval = ctx.evaluate(final_model, all_idx) if terms else nominal_eval
    final_locs = ([locate_run(runs[i], ctx.refs[i], ctx.simulate(i, final_model), opts.gap_tol,
                              {f'input->{PRIMARY}': ctx.bench_lines[i]}) for i in all_idx]
                  if terms else nominal_locs)
    selected = _selected_terms(ctx, terms, latest)
    leakage = (leakage_in_range(runs, nominal, final_model.params)
               if any(LEAKAGE_KEYS & s['plant_changes'].keys() for s in selected) else None)
    gap_after = {'held_out': final_eval.headline(held_lab),
                 'training': final_eval.headline(tr_lab)}
    residual = []
    for i in all_idx:
        comp = final_eval.comparisons[runs[i].label]
        residual.append(residual_band(runs[i], ctx.refs[i], ctx.simulate(i, final_model))
                        | {'label': runs[i].label, 'worst_signal': _worst_signal(comp),
                           'excess_nrmse': comp.gaps[PRIMARY].excess_nrmse})
    if keep_signals:
        for i, r in enumerate(runs):
            signals[r.label]['corrected'] = ctx.simulate(i, final_model)
    verdict, summary = _verdict(opts, nominal_eval, final_eval, held_lab, tr_lab, selected,
                                residual, in_sample, ambiguity, floor_info)
    summary += _dropped_text(drop_one)
    limits = (detection_limits(ctx, opts.candidates, ctx.detection_threshold(
        nominal_eval.mean_overall_excess_nrmse(held_lab)), say, opts.jobs)
        if verdict == NO_CHANGE and opts.detection_limits else [])
    summary += _blind_text(limits)
    say(summary)
    return Diagnosis(verdict, summary, ranking=ranking, steps=steps, selected=selected,
                     final=final_eval, final_locations=final_locs, residual=residual,
                     gap_before=gap_before, gap_after=gap_after,
                     wall_s=time.perf_counter() - t_start, signals=signals,
                     ambiguity=ambiguity, drop_one=drop_one, detection_limits=limits,
                     leakage=leakage, **base)


def detection_limits(ctx: _Context, candidates: Sequence[str], threshold: float,
                     say: Callable[[str], None] = lambda msg: None, jobs: int = 1,
                     steps: int = 6) -> list[dict]:
    """What these runs could have seen: each candidate's detection limits.

    For each candidate, from its no-effect value towards each end of its range (both
    ends when the no-effect value lies inside it: a spring may be softer or stiffer), the
    smallest change that would move some run's simulation by more than ``threshold``
    (:meth:`_Context.detection_threshold`: ``gap_tol``, more against a floor;
    :meth:`.compare.BenchReference.difference`, the excess-NRMSE scale), by bisection
    in the parameter's search scale (``steps`` halvings).  A verdict of *no change* or *no
    gap* rules out only changes beyond these limits; a candidate with no limit in any
    direction (``blind``) could be on the bench at any size.  ``jobs`` worker processes
    share the candidates.

    Each entry: ``name``, ``unit``, ``no_effect`` (its value), ``threshold``, ``limits``
    (per direction: ``end``, ``limit``, None when even the end stays within the
    threshold, and ``change_at_end``), ``blind`` and, for the blind, ``experiments`` (what
    excites its group, :func:`.ambiguity.experiments_that_excite`).
    """
    global _CTX
    _CTX = ctx   # the workers fork with it
    pool = _Pool(jobs)
    try:
        out = [e for e in pool.map(_limit_task, [(n, steps, threshold) for n in candidates])
               if e is not None]
    finally:
        pool.close()
    controller = _controller_of(ctx.runs)
    for entry in out:
        if entry['blind']:
            entry['experiments'] = experiments_that_excite([entry['name']], controller)
    say('detection limits: ' + '; '.join(
        f'{e["name"]} ' + ', '.join('none' if lim['limit'] is None else f'{lim["limit"]:.4g}'
                                    for lim in e['limits']) for e in out))
    return out


def _limit_task(args: tuple) -> dict | None:
    """One candidate's detection limits (:func:`detection_limits`) on the context."""
    name, steps, tol = args
    ctx = _CTX
    assert ctx is not None
    cand = get_candidate(name)
    defs = cand.param_defs(ctx.cand_ctx)
    if len(defs) != 1:
        return None
    (d,) = defs
    base = [ctx.simulate(i, Model(ctx.nominal)) for i in range(len(ctx.runs))]

    def change(value: float) -> float:
        model = build_model(ctx.nominal, [(name, (value,))], ctx.cand_ctx)
        return max(ctx.refs[i].difference(ctx.simulate(i, model), base[i])
                   for i in range(len(ctx.runs)))

    (v0,) = nominal_values(cand, ctx.nominal, ctx.cand_ctx)
    start = min(max(v0, d.lower), d.upper) if math.isfinite(v0) else d.lower
    ends = ([d.lower, d.upper] if d.lower < start < d.upper
            else [d.upper if abs(d.upper - start) >= abs(d.lower - start) else d.lower])
    limits = []
    for end in ends:
        at_end = change(end)
        limit = None
        if at_end > tol:
            lo, hi = 0.0, 1.0   # fraction of the way from start to end, in the scale
            for _ in range(steps):
                mid = 0.5 * (lo + hi)
                if change(_along(d.scale, start, end, mid)) > tol:
                    hi = mid
                else:
                    lo = mid
            limit = _along(d.scale, start, end, hi)
        limits.append({'end': float(end), 'limit': limit, 'change_at_end': at_end})
    return {'name': name, 'unit': d.unit, 'no_effect': float(v0), 'threshold': tol,
            'limits': limits, 'blind': all(lim['limit'] is None for lim in limits)}


def _along(scale: str, start: float, end: float, t: float) -> float:
    """The value a fraction ``t`` of the way from ``start`` to ``end`` in ``scale``."""
    if scale == 'log' and start > 0.0 and end > 0.0:
        return float(math.exp((1.0 - t) * math.log(start) + t * math.log(end)))
    value = (1.0 - t) * start + t * end
    return float(round(value)) if scale == 'int' else float(value)


def _blind_text(limits: Sequence[dict]) -> str:
    """The summary's sentence on the candidates these runs cannot see at any size."""
    parts, exps = [], set()
    for e in limits:
        if not e['blind']:
            continue
        ends = ', '.join(f'{lim["end"]:.4g}' for lim in e['limits'])
        moved = max(lim['change_at_end'] for lim in e['limits'])
        parts.append(f'{e["name"]} (even at {ends} {e["unit"]} it moves them by '
                     f'{moved:.3f} at most)')
        if e.get('experiments'):
            exps.add(e['experiments'][0]['experiment'])
    if not parts:
        return ''
    return (' These runs cannot see ' + ', '.join(parts)
            + (f': to check, run {" or ".join(sorted(exps))}.' if exps else '.'))


Terms = list[tuple[str, tuple[float, ...]]]


def _bic(ctx: _Context, terms: Terms) -> float:
    """BIC of a model on the training runs (nominal effective samples)."""
    model = build_model(ctx.nominal, terms, ctx.cand_ctx)
    score, _ = ctx.neg2ll(model, ctx.train)
    k = sum(len(get_candidate(n).params) for n, _ in terms)
    return score + k * math.log(max(sum(ctx.n_eff[i] for i in ctx.train), 2.0))


def _forward_selection(pool: _Pool, ctx: _Context, opts: DiagnosisOptions,
                       start_eval: Evaluation, say: Callable[[str], None],
                       candidates: Sequence[str], initial: Terms, max_terms: int
                       ) -> tuple[Terms, list[CandidateFit], list[dict], dict[str, CandidateFit]]:
    """Greedy forward selection with a pair step and a final swap pass (module docstring),
    from the terms ``initial`` (kept, refitted with the rest) over ``candidates``."""
    held_lab, tr_lab = ctx.labels(ctx.held), ctx.labels(ctx.train)
    all_idx = list(range(len(ctx.runs)))
    terms: Terms = list(initial)
    remaining = [n for n in candidates if n not in {t[0] for t in terms}]
    steps: list[dict] = []
    ranking: list[CandidateFit] = []
    latest: dict[str, CandidateFit] = {}
    current_eval = start_eval
    pruned: set[str] = set()
    plausible: list[str] = []
    step = 0
    within_tol = False
    for _round in range(3):  # forward steps, then swaps; again while a swap changed the set
        while len(terms) < max_terms and remaining:
            if not ctx.change_left(current_eval):
                say(f'step {step + 1}: no run shows a change beyond its floor '
                    f'({Model(ctx.nominal, 0, tuple(terms)).label}): nothing to name')
                break
            step += 1
            say(f'step {step}: fitting {len(remaining)} candidate(s) on top of '
                f'{Model(ctx.nominal, 0, tuple(terms)).label}')
            to_fit, screens = _screen(pool, ctx, opts, terms, remaining, say)
            fits = pool.map(_fit_task, [(n, tuple(terms), len(terms),
                                         screens[n].seen if n in screens else None)
                                        for n in to_fit],
                            _reporter(say, len(to_fit)))
            held_significant = ctx.rank_on_held(current_eval)

            def gain(f: CandidateFit, sig: bool = held_significant) -> float:
                return f.held_gap_removed if sig else f.train_gap_removed

            fits.sort(key=lambda f: (gain(f), -f.delta_bic), reverse=True)
            if step == 1:
                ranking = list(fits)
                # not retried: candidates that explain nothing alone, unless the data hint at
                # them (a quantised sensor shows only once the rest of the model is right)
                pruned = {f.name for f in fits if f.delta_bic >= 0.0 and f.train_gap_removed <= 0.0
                          and get_candidate(f.name).hint is None}
                plausible = [f.name for f in sorted(fits, key=lambda f: f.delta_bic)
                             if f.delta_bic < 0.0][:5]
            eligible = [f for f in fits if f.delta_bic <= -opts.bic_threshold
                        and gain(f) >= opts.min_step_gain]
            record = {'step': step, 'base': [list(t) for t in terms],
                      'held_gap_before': current_eval.excess(held_lab),
                      'ranked_by': 'held-out' if held_significant else 'training',
                      'fits': [_fit_row(f) for f in fits],
                      'screened_out': [screens[n].to_dict() for n in remaining
                                       if n not in to_fit],
                      'accepted': eligible[0].name if eligible else None}
            steps.append(record)
            if eligible:
                best = eligible[0]
                latest[best.name] = best
                terms.append((best.name, best.values))
                say(f'step {step}: selected {best.name} ('
                    f'{", ".join(e.text() for e in best.estimates)})')
            else:
                pair = (_pair_step(pool, ctx, opts, terms, fits, current_eval,
                                   held_significant, say)
                        if len(terms) + 2 <= max_terms else None)
                if pair is None:
                    say(f'step {step}: no candidate earns its place, alone or in a pair')
                    break
                first, second = pair
                latest[first.name] = first
                latest[second.name] = second
                terms += [(first.name, first.values), (second.name, second.values)]
                record['accepted'] = f'{first.name} + {second.name} (pair)'
                say(f'step {step}: selected the pair {first.name} + {second.name}')
            if opts.refit and len(terms) > 1:
                terms = _refit(pool, terms, latest, say)
            current_eval = ctx.evaluate(build_model(ctx.nominal, terms, ctx.cand_ctx), all_idx)
            if current_eval.overall_excess_nrmse(held_lab + tr_lab) <= opts.gap_tol:
                say('remaining gap within the tolerance: stop')
                within_tol = True
                break
            chosen = {n for n, _ in terms}
            remaining = [n for n in remaining if n not in chosen and n not in pruned]
        if within_tol or not (len(terms) - len(initial) >= 2
                              or (initial and len(terms) > len(initial))):
            break
        swapped = _swap_pass(pool, ctx, opts, terms, latest, plausible, say, len(initial))
        if [t[0] for t in swapped] == [t[0] for t in terms]:
            terms = swapped
            break
        terms = swapped
        current_eval = ctx.evaluate(build_model(ctx.nominal, terms, ctx.cand_ctx), all_idx)
        if current_eval.overall_excess_nrmse(held_lab + tr_lab) <= opts.gap_tol:
            break
        chosen = {n for n, _ in terms}
        remaining = [n for n in candidates if n not in chosen and n not in pruned]
    return terms, ranking, steps, latest


def _reporter(say: Callable[[str], None], n_all: int) -> Callable[[CandidateFit], None]:
    done = [0]

    def report(fit: CandidateFit) -> None:
        done[0] += 1
        est = ', '.join(e.text() for e in fit.estimates)
        say(f'  [{done[0]}/{n_all}] {fit.name}: {est}; ΔBIC {fit.delta_bic:+.1f}; '
            f'held-out gap removed {100 * fit.held_gap_removed:.0f} % '
            f'({fit.wall_s:.1f} s, {fit.n_evaluations} sims/run)')
    return report


def _pair_step(pool: _Pool, ctx: _Context, opts: DiagnosisOptions, terms: Terms,
               fits: Sequence[CandidateFit], current_eval: Evaluation, held_significant: bool,
               say: Callable[[str], None]) -> tuple[CandidateFit, CandidateFit] | None:
    """Complementary effects: one helps the training runs, the other the held-out ones.

    Pairs of the three best candidates by training ΔBIC and the three best by held-out
    gap removed; the second of each pair is fitted on top of the first.  A pair earns its
    place with ``ΔBIC <= -2 bic_threshold`` and ``min_step_gain`` of the held-out gap.
    """
    by_bic = [f for f in sorted(fits, key=lambda f: f.delta_bic) if f.delta_bic < 0][:3]
    by_gain = [f for f in sorted(fits, key=lambda f: -f.held_gap_removed)
               if f.held_gap_removed > 0][:3]
    pairs = []
    for a in by_bic + by_gain:
        for b in by_bic + by_gain:
            if a.name != b.name and (a.name, b.name) not in pairs and (
                    b.name, a.name) not in pairs:
                pairs.append((a.name, b.name) if a.delta_bic <= b.delta_bic
                             else (b.name, a.name))
    if not pairs:
        return None
    first_fit = {f.name: f for f in fits}
    say(f'  trying {len(pairs)} pair(s): ' + ', '.join(f'{a}+{b}' for a, b in pairs))
    tasks = [(b, tuple(terms) + ((a, first_fit[a].values),), len(terms) + 1) for a, b in pairs]
    results = pool.map(_fit_task, tasks)
    held_lab = ctx.labels(ctx.held)
    bic_now = _bic(ctx, terms)
    best = None
    for (a, _), fit in zip(pairs, results):
        removed = _removed(current_eval.excess(held_lab), fit.held.excess(held_lab))
        if not held_significant:
            removed = fit.train_gap_removed
        d_bic = fit.bic - bic_now
        say(f'  pair {a}+{fit.name}: ΔBIC {d_bic:+.1f}, held-out gap removed '
            f'{100 * removed:.0f} %')
        if d_bic <= -2.0 * opts.bic_threshold and removed >= opts.min_step_gain and (
                best is None or removed > best[0]):
            best = (removed, first_fit[a], fit)
    return None if best is None else (best[1], best[2])


def drop_one_figures(ctx: _Context, opts: DiagnosisOptions, terms: Terms) -> list[dict]:
    """What each term of ``terms`` is worth given the others (the drop-one check).

    For each term: the gap of the model without it (its other terms kept at their joint
    values) against the model with all, on the held-out runs (on the training runs when
    a forward step would rank by them without it, :meth:`_Context.rank_on_held`), as the
    share removed (:func:`_removed`), and the BIC of the model without it minus the
    final BIC.  ``passes``: share ``>= min_step_gain`` and ``ΔBIC >= bic_threshold``, and
    some run shows a change beyond its floor without it (:func:`change_left`: else it
    mends only the form gap of the calibration).
    """
    held_lab, tr_lab = ctx.labels(ctx.held), ctx.labels(ctx.train)
    all_idx = list(range(len(ctx.runs)))
    full = ctx.evaluate(build_model(ctx.nominal, terms, ctx.cand_ctx), all_idx, lines=False)
    bic_full = _bic(ctx, terms)
    rows = []
    for i, (name, values) in enumerate(terms):
        others = list(terms[:i]) + list(terms[i + 1:])
        without = ctx.evaluate(build_model(ctx.nominal, others, ctx.cand_ctx), all_idx,
                               lines=False)
        on_held = ctx.rank_on_held(without)
        lab = held_lab if on_held else tr_lab
        gain = _removed(without.excess(lab), full.excess(lab))
        d_bic = _bic(ctx, others) - bic_full
        change = ctx.change_left(without)
        rows.append({'name': name, 'values': list(values),
                     'ranked_by': 'held-out' if on_held else 'training',
                     'gap_removed_given_others': gain, 'delta_bic_without': d_bic,
                     'change_left_without': change,
                     'passes': bool(change and gain >= opts.min_step_gain
                                    and d_bic >= opts.bic_threshold)})
    return rows


def drop_one_check(runs: Sequence[BenchRun], model: str | Path | PlantParams,
                   terms: Sequence[tuple[str, Sequence[float]]], *,
                   train: Sequence[str] | None = None,
                   options: DiagnosisOptions | None = None,
                   model_overrides: Mapping[str, Any] | None = None
                   ) -> tuple[Terms, list[dict]]:
    """The drop-one check (module docstring, step 4) of a given set of ``terms`` (names
    and values) on ``runs`` against ``model``: the terms kept (refitted after a drop,
    with ``options.refit``) and the record of each check (:func:`drop_one_figures`).

    The same check :func:`diagnose` applies to its final set; on its own it re-checks a
    set of terms named elsewhere (another diagnosis, an earlier report).
    """
    global _CTX
    opts = options or DiagnosisOptions()
    runs = list(runs)
    nominal = load_model(model, model_overrides)
    tr, held, _ = split_runs(runs, train)
    ctx = _Context(runs, nominal, analysis_band_hz(runs, opts.f_c_hz), tr, held, opts)
    _CTX = ctx
    ctx.anchor_nominal()
    clean = [(n, tuple(float(v) for v in vals)) for n, vals in terms]
    latest: dict[str, CandidateFit] = {}
    pool = _Pool(opts.jobs)
    try:
        return _drop_one_check(pool, ctx, opts, clean, latest, opts.progress or (
            lambda msg: None))
    finally:
        pool.close()


def _drop_one_check(pool: _Pool, ctx: _Context, opts: DiagnosisOptions, terms: Terms,
                    latest: dict[str, CandidateFit], say: Callable[[str], None]
                    ) -> tuple[Terms, list[dict]]:
    """The final set with every term that does not earn its place given the others
    dropped (module docstring, step 4), and the record of each check.

    The weakest failing term (least gap removed, then least ΔBIC) goes first; the rest
    are refitted (with ``refit``) and checked again, since a term's worth changes once
    a look-alike beside it is gone.
    """
    terms = list(terms)
    record: list[dict] = []
    while terms:
        rows = drop_one_figures(ctx, opts, terms)
        failing = [r for r in rows if not r['passes']]
        entry: dict[str, Any] = {'terms': [n for n, _ in terms], 'checks': rows,
                                 'dropped': None}
        record.append(entry)
        say('drop-one check: ' + '; '.join(
            f'{r["name"]} {100 * r["gap_removed_given_others"]:.0f} % of the '
            f'{r["ranked_by"]} gap, ΔBIC without it {r["delta_bic_without"]:+.1f}'
            + ('' if r['change_left_without'] else ', no change beyond the floors without it')
            + ('' if r['passes'] else ' (fails)') for r in rows))
        if not failing:
            break
        weakest = min(failing, key=lambda r: (r['gap_removed_given_others'],
                                              r['delta_bic_without']))
        entry['dropped'] = weakest['name']
        say(f'drop-one check: {weakest["name"]} dropped (does not earn its place beside '
            'the others)')
        terms = [t for t in terms if t[0] != weakest['name']]
        if opts.refit and terms:
            terms = _refit(pool, terms, latest, say)
    return terms, record


def _dropped_text(record: Sequence[dict]) -> str:
    """The summary's sentence on the terms the drop-one check removed ('' if none)."""
    parts = []
    for entry in record:
        if entry['dropped'] is None:
            continue
        row = next(r for r in entry['checks'] if r['name'] == entry['dropped'])
        parts.append(f'{row["name"]} ({100 * row["gap_removed_given_others"]:.0f} % of the '
                     f'{row["ranked_by"]} gap given the others, ΔBIC without it '
                     f'{row["delta_bic_without"]:+.1f})')
    if not parts:
        return ''
    return (' Dropped, not earning its place beside the other terms (drop-one check): '
            + '; '.join(parts) + '.')


def _swap_pass(pool: _Pool, ctx: _Context, opts: DiagnosisOptions, terms: Terms,
               latest: dict[str, CandidateFit], plausible: Sequence[str],
               say: Callable[[str], None], first: int = 0) -> Terms:
    """Try the other plausible candidates in the place of each selected term.

    Greedy selection can take a look-alike first (pump for vane friction) when a second
    effect still hides the difference; once that effect is in, the right one fits far
    better.  Plausible: the five that lowered the BIC most on their own in step 1.  A swap
    is kept when it lowers the BIC by ``bic_threshold`` without a larger held-out gap.
    """
    held_lab = ctx.labels(ctx.held)
    for i in range(first, len(terms)):
        chosen = {n for n, _ in terms}
        others = tuple(terms[:i] + terms[i + 1:])
        names = [n for n in plausible if n not in chosen]
        if not names:
            break
        bic_now = _bic(ctx, terms)
        held_now = ctx.evaluate(build_model(ctx.nominal, terms, ctx.cand_ctx), ctx.held,
                                lines=False).excess(held_lab)
        fits = pool.map(_fit_task, [(n, others, i) for n in names])
        good = [f for f in fits if f.bic <= bic_now - opts.bic_threshold
                and f.held.excess(held_lab) <= held_now * 1.05]
        if good:
            best = min(good, key=lambda f: f.bic)
            say(f'  swap: {terms[i][0]} -> {best.name} (ΔBIC {best.bic - bic_now:+.1f})')
            latest[best.name] = best
            terms = list(terms[:i]) + [(best.name, best.values)] + list(terms[i + 1:])
            if opts.refit:
                terms = _refit(pool, terms, latest, say)
    return terms


def _options_dict(opts: DiagnosisOptions) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in opts.__dict__.items()
            if k != 'progress'}


def _fit_row(f: CandidateFit) -> dict:
    return {'name': f.name, 'values': list(f.values), 'delta_bic': f.delta_bic,
            'held_gap_removed': f.held_gap_removed, 'train_gap_removed': f.train_gap_removed,
            'estimates': [e.to_dict() for e in f.estimates]}


def _refit(pool: _Pool, terms: list[tuple[str, tuple[float, ...]]],
           latest: dict[str, CandidateFit], say: Callable[[str], None]
           ) -> list[tuple[str, tuple[float, ...]]]:
    """One Jacobi pass: every term refitted with the others held at their values."""
    tasks = []
    for i, (name, _) in enumerate(terms):
        others = tuple(terms[:i] + terms[i + 1:])
        tasks.append((name, others, i))
    fits = pool.map(_fit_task, tasks)
    latest.update({f.name: f for f in fits})
    new = [(f.name, f.values) for f in fits]
    say('  refit: ' + '; '.join(f'{f.name} ' + ', '.join(e.text() for e in f.estimates)
                                for f in fits))
    return new


def _selected_terms(ctx: _Context, terms: Sequence[tuple[str, tuple[float, ...]]],
                    latest: Mapping[str, CandidateFit]) -> list[dict]:
    """Selected terms with their final values, estimates, the gap after each (cumulative,
    final values: not necessarily monotone, the values are the joint fit) and the gap of
    the final model without it."""
    out = []
    held_lab = ctx.labels(ctx.held)
    all_idx = list(range(len(ctx.runs)))
    for k, (name, values) in enumerate(terms):
        ev = ctx.evaluate(build_model(ctx.nominal, list(terms[:k + 1]), ctx.cand_ctx), all_idx)
        # what the term is worth in the final model: the gap without it
        without = ctx.evaluate(build_model(ctx.nominal, list(terms[:k]) + list(terms[k + 1:]),
                                           ctx.cand_ctx), ctx.held)
        before = build_model(ctx.nominal, list(terms[:k]), ctx.cand_ctx).params
        estimates = latest[name].estimates
        out.append({'name': name, 'kind': get_candidate(name).kind,
                    'title': get_candidate(name).title, 'values': list(values),
                    'estimates': [e.to_dict() for e in estimates],
                    'estimate_text': ', '.join(e.text() + (' AT BOUND' if e.at_bound else '')
                                               for e in estimates),
                    'at_bound': any(e.at_bound for e in estimates),
                    'plant_changes': cand_lib.describe_values(name, values, before,
                                                              ctx.cand_ctx),
                    'gap_after_held_out': ev.headline(held_lab),
                    'gap_without_held_out': without.headline(held_lab),
                    'gap_after_training': ev.headline(ctx.labels(ctx.train)),
                    'step': k + 1})
    return out


def _ambiguity(pool: _Pool, ctx: _Context, opts: DiagnosisOptions, terms: Terms,
               ranking: Sequence[CandidateFit], say: Callable[[str], None]) -> list[dict]:
    """Candidates that explain a selected term's residual about equally (module docstring
    of :mod:`.ambiguity`): fitted in the term's place with the other terms kept, each
    within ``bic_threshold`` of the final BIC and within :data:`AMBIGUITY_GAIN` of its
    gap removed: held-out, or training where a step without the term ranks by the
    training runs (:meth:`_Context.rank_on_held`, as the step that took it ranked)."""
    held_lab, tr_lab = ctx.labels(ctx.held), ctx.labels(ctx.train)
    all_idx = list(range(len(ctx.runs)))
    chosen = {n for n, _ in terms}
    plausible = [f.name for f in sorted(ranking, key=lambda f: f.delta_bic)
                 if f.delta_bic < 0.0 and f.name not in chosen][:6]
    if not plausible:
        return []
    bic_final = _bic(ctx, terms)
    final_eval = ctx.evaluate(build_model(ctx.nominal, terms, ctx.cand_ctx), all_idx,
                              lines=False)
    controller = _controller_of(ctx.runs)
    out = []
    for i, (name, _) in enumerate(terms):
        others = tuple(terms[:i] + terms[i + 1:])
        base = ctx.evaluate(build_model(ctx.nominal, list(others), ctx.cand_ctx), all_idx,
                            lines=False)
        on_held = ctx.rank_on_held(base)
        lab = held_lab if on_held else tr_lab
        removed_final = _removed(base.excess(lab), final_eval.excess(lab))
        if not others:
            fits = [f for f in ranking if f.name in plausible]
        else:
            say(f'ambiguity: {len(plausible)} candidate(s) in the place of {name}')
            fits = pool.map(_fit_task, [(n, others, i) for n in plausible])
        rivals = []
        for f in fits:
            removed = (_removed(base.excess(held_lab), f.held.excess(held_lab)) if on_held
                       else f.train_gap_removed)
            if (f.bic - bic_final < opts.bic_threshold and removed >= opts.min_step_gain
                    and removed >= removed_final - AMBIGUITY_GAIN):
                rivals.append({'name': f.name, 'delta_bic_vs_selected': f.bic - bic_final,
                               'gap_removed': removed,
                               'estimate_text': ', '.join(e.text() for e in f.estimates),
                               'at_bound': any(e.at_bound for e in f.estimates)})
        if rivals:
            members = [name] + [r['name'] for r in rivals]
            say(f'ambiguity: {", ".join(members)} explain the residual about equally')
            out.append({'term': name, 'members': members, 'gap_removed': removed_final,
                        'judged_on': 'held-out' if on_held else 'training',
                        'rivals': rivals,
                        'experiments': separating_experiments(members, controller)})
    return out


def _controller_of(runs: Sequence[BenchRun]) -> dict:
    """The controller settings of the first closed-loop run (for proposed experiments)."""
    for r in runs:
        if r.setup.closed_loop:
            return {k: r.setup.controller[k] for k in ('law', 'kp', 'kd_s', 'ki_per_s')
                    if k in r.setup.controller}
    return {}


def _worst_signal(comp: RunComparison) -> str:
    name = max(OBJECTIVE_WEIGHTS, key=lambda s: comp.gaps[s].excess_nrmse)
    return name


def _verdict(opts: DiagnosisOptions, nominal: Evaluation, final: Evaluation,
             held: Sequence[str], train: Sequence[str], selected: Sequence[dict],
             residual: Sequence[dict], in_sample: bool,
             ambiguity: Sequence[dict] = (), floor: Mapping[str, Any] | None = None
             ) -> tuple[str, str]:
    """The verdict and its summary (module docstring, step 5); ``floor``: the judged
    floor (``excess_nrmse`` and ``tolerance`` for the held-out runs' experiments), or
    None for the absolute rule."""
    if floor is not None:
        return _verdict_vs_floor(opts, nominal, final, held, selected, residual, in_sample,
                                 ambiguity, floor)
    judge = list(held)
    before = nominal.overall_excess_nrmse(judge)
    after = final.overall_excess_nrmse(judge)
    after_all = final.overall_excess_nrmse(list(held) + list(train))
    where = 'held-out' if not in_sample else 'in-sample'
    if not selected:
        worst = max(residual, key=lambda r: r['excess_nrmse'])
        return UNEXPLAINED, (
            f'Unexplained: no candidate earns its place. The gap stays at excess NRMSE '
            f'{after_all:.3f}; largest on {worst["worst_signal"]} of {worst["label"]}, '
            f'load-cell residual concentrated at {_band_text(worst)}.')
    names = ' + '.join(s['name'] for s in selected)
    small_enough = after <= opts.gap_tol or after <= (1.0 - opts.explained_fraction) * before
    bounded = [s for s in selected if s.get('at_bound')]
    bound_text = (' Fitted at a bound (the true value may lie beyond it; not counted as '
                  'explained): ' + '; '.join(f'{s["name"]} {s["estimate_text"]}'
                                             for s in bounded) + '.') if bounded else ''
    amb_text = ''
    if ambiguity:
        amb_text = ' Ambiguous: ' + '; '.join(
            '{' + ', '.join(a['members']) + '} explain the same residual about equally'
            + (f' (separate with {a["experiments"][0]["experiment"]})' if a['experiments']
               else '') for a in ambiguity) + '.'
    if small_enough and after_all <= max(opts.gap_tol, (1.0 - opts.explained_fraction)
                                         * nominal.overall_excess_nrmse(list(held) + list(train))):
        if bounded:
            return PARTIAL, (f'Partially explained by {names}: {where} gap {before:.3f} -> '
                             f'{after:.3f}.' + bound_text + amb_text)
        if ambiguity:
            return AMBIGUOUS, (f'The {where} gap {before:.3f} -> {after:.3f} is explained, '
                               'but not by one name.' + amb_text)
        return EXPLAINED, (
            f'Explained by {names}: {where} gap (excess NRMSE of all compared signals, worst '
            f'run) {before:.3f} -> {after:.3f}.')
    worst = max(residual, key=lambda r: r['excess_nrmse'])
    return PARTIAL, (
        f'Partially explained by {names}: {where} gap (excess NRMSE, worst run) '
        f'{before:.3f} -> {after:.3f}, but a '
        f'significant gap remains (largest on {worst["worst_signal"]} of {worst["label"]}, '
        f'load-cell residual at {_band_text(worst)}): an effect outside the library, or a '
        'candidate whose form differs from the bench.' + bound_text + amb_text)


def _ambiguity_text(ambiguity: Sequence[dict]) -> str:
    if not ambiguity:
        return ''
    return ' Ambiguous: ' + '; '.join(
        '{' + ', '.join(a['members']) + '} explain the same residual about equally'
        + (f' (separate with {a["experiments"][0]["experiment"]})' if a['experiments']
           else '') for a in ambiguity) + '.'


def floor_verdict(before: float, after: float, floor: float, tolerance: float, *,
                  named: bool, at_bound: bool = False, ambiguous: bool = False,
                  explained_change: float = 0.70) -> str:
    """The verdict against a floor from the figures alone (module docstring, step 5).

    Parameters
    ----------
    before, after
        Today's held-out gap against the model in use, before and after the named terms
        (mean over the held-out runs of the excess NRMSE of all compared signals).
    floor, tolerance
        The floor for the same experiments and its tolerance (:meth:`.floor.Floor.judge`).
    named
        Whether any term is named.
    at_bound
        Whether any named term's fitted value sits at a bound.
    ambiguous
        Whether rival candidates explain a named term's residual about equally.
    explained_change
        Least share of the change since calibration removed for "explained".
    """
    if not named:
        return NO_CHANGE if before <= floor + tolerance else UNEXPLAINED
    share = _share(before, after, floor, tolerance)
    if share is None or at_bound or share < explained_change or after > floor + tolerance:
        return PARTIAL
    return AMBIGUOUS if ambiguous else EXPLAINED


def _verdict_vs_floor(opts: DiagnosisOptions, nominal: Evaluation, final: Evaluation,
                      held: Sequence[str], selected: Sequence[dict],
                      residual: Sequence[dict], in_sample: bool, ambiguity: Sequence[dict],
                      floor: Mapping[str, Any]) -> tuple[str, str]:
    """The verdict judged against the calibration's floor (:func:`floor_verdict`) and
    its summary."""
    f, tol = float(floor['excess_nrmse']), float(floor['tolerance'])
    before = nominal.mean_overall_excess_nrmse(held)
    after = final.mean_overall_excess_nrmse(held)
    where = 'held-out' if not in_sample else 'in-sample'
    share = _share(before, after, f, tol)
    bounded = [s for s in selected if s.get('at_bound')]
    verdict = floor_verdict(before, after, f, tol, named=bool(selected),
                            at_bound=bool(bounded), ambiguous=bool(ambiguity),
                            explained_change=opts.explained_change)
    gaps = (f'model vs healthy bench (the floor) {f:.3f} ± {tol:.3f}; healthy bench vs today '
            f'{before - f:+.3f} ({where} gap {before:.3f}')
    gaps += (f' -> {after:.3f}, {100 * share:.0f} % of the change removed)' if selected
             and share is not None else ')')
    worst = max(residual, key=lambda r: r['excess_nrmse']) if residual else None
    where_text = (f'largest on {worst["worst_signal"]} of {worst["label"]}, load-cell residual '
                  f'at {_band_text(worst)}' if worst else 'no residual located')
    if verdict == NO_CHANGE:
        return verdict, (f'No change since calibration: the {where} gap {before:.3f} lies '
                         f'within the floor\'s tolerance ({f:.3f} + {tol:.3f}); nothing is '
                         'named. ' + gaps + '.')
    if verdict == UNEXPLAINED:
        return verdict, ('Unexplained: the bench changed since the calibration, and no '
                         'candidate earns its place. ' + gaps + '; ' + where_text + '.')
    names = ' + '.join(s['name'] for s in selected)
    bound_text = (' Fitted at a bound (the true value may lie beyond it; not counted as '
                  'explained): ' + '; '.join(f'{s["name"]} {s["estimate_text"]}'
                                             for s in bounded) + '.') if bounded else ''
    amb_text = _ambiguity_text(ambiguity)
    if verdict == AMBIGUOUS:
        return verdict, ('The change since calibration is explained, but not by one name. '
                         + gaps + '.' + amb_text)
    if verdict == EXPLAINED:
        return verdict, f'Explained by {names}: ' + gaps + '; the gap left is at the floor.'
    if share is None:
        return verdict, (
            f'Partially explained by {names}: terms are named, but the change since the '
            'calibration is within the floor\'s tolerance (not counted as explained). '
            + gaps + '.' + bound_text + amb_text)
    short = []
    if share < opts.explained_change:
        short.append(f'less than {100 * opts.explained_change:.0f} % of the change removed')
    if after > f + tol:
        short.append(f'the gap left is above the floor ({after:.3f} > {f + tol:.3f}: '
                     + where_text + ')')
    if bounded:
        short.append('a value at a bound')
    return verdict, (f'Partially explained by {names}: ' + gaps + '; ' + '; '.join(short)
                     + '.' + bound_text + amb_text)


def _band_text(res: Mapping[str, Any]) -> str:
    band = res.get('band_hz')
    if not band:
        return 'no band'
    return f'{band[0]:.1f}-{band[1]:.1f} Hz (peak {res["peak_hz"]:.1f} Hz)'


def default_progress(prefix: str = 'diagnose') -> Callable[[str], None]:
    """A progress printer: ``[prefix  12.3 s] message`` on stderr."""
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        print(f'[{prefix} {time.perf_counter() - t0:6.1f} s] {msg}', file=sys.stderr, flush=True)
    return say
