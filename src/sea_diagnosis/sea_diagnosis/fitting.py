"""Fit a candidate's parameters on the training runs: bounded search, uncertainty, BIC.

The objective of a model on a set of runs is the mean over runs of the weighted,
normalised, band-limited squared residual (:mod:`.compare`).  Its likelihood reading,
with ``n_b`` effective samples in run ``b`` (the time-bandwidth product of the nominal
residual, fixed for every model so that models compare on one scale):

    -2 ln L = sum_b n_b ln J_b            BIC = -2 ln L + p ln(sum_b n_b)

Search (in the parameter's unit coordinate ``u`` in [0, 1], linear or logarithmic):

* 1-D: a grid of ``grid_points`` values plus the no-effect value, then a bounded Brent
  search between the neighbours of the best grid point (``xatol`` 0.004 in ``u``);
* whole numbers (transport delay): the grid, then every integer between the neighbours
  of the best grid point;
* 2-D: a 5 x 5 grid, then Nelder-Mead from the best point;
* values a candidate reads directly off the data (``Candidate.hints``, e.g. the step of
  a quantised sensor) are evaluated too, and taken when their ``-2 ln L`` is within
  ``HINT_TOLERANCE`` (4, two standard deviations) of the search's best: they are
  measurements, the search's best among nearly equal values is chance.

Uncertainty: a quadratic fitted to ``-2 ln L`` over the evaluated points nearest the
optimum gives the curvature; one standard deviation is where ``-2 ln L`` rises by 1
(``sigma_u = sqrt(2 / F''(u))``), mapped back to the parameter (an interval, asymmetric on
a log scale).  A flat or non-convex objective gives no uncertainty (reported as such).

A value on a bound is flagged ``at_bound`` (the true value may lie beyond it), except on
a lower bound that is the candidate's no-effect value (spring softening, backlash or a
delay of 0): that is reported as ``not present (0)``, a finding, not a clipped fit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from .candidates import Candidate, CandidateContext, ParamDef, nominal_values

__all__ = ['FitOutcome', 'ParamEstimate', 'fit_parameters', 'neg2_log_likelihood']

XATOL_U = 0.004
HINT_TOLERANCE = 4.0
"""-2 ln L by which a value read off the data may trail the search's best and still win."""


def neg2_log_likelihood(costs: Sequence[float], n_eff: Sequence[float]) -> float:
    """``sum_b n_b ln J_b`` (constant terms dropped)."""
    return float(sum(n * math.log(max(c, 1e-300)) for c, n in zip(costs, n_eff)))


@dataclass(frozen=True)
class ParamEstimate:
    """A fitted parameter with its one-sigma interval (None when not determined)."""

    name: str
    unit: str
    value: float
    low: float | None
    high: float | None
    at_bound: bool
    absent: bool = False
    """The value is the lower bound *and* the candidate's no-effect value (a leakage or
    a delay of 0): the effect is not present, which is a finding, not a clipped fit."""

    @property
    def sigma(self) -> float | None:
        """Half width of the one-sigma interval, parameter units."""
        if self.low is None or self.high is None:
            return None
        return 0.5 * (self.high - self.low)

    def text(self) -> str:
        unit = '' if self.unit in ('-', '') else f' {self.unit}'
        if self.unit == 'x':
            unit = ' x'
        if self.absent:
            return f'not present ({self.value:.4g})'
        if self.sigma is None:
            return f'{self.value:.4g}{unit} (uncertainty not determined)'
        return f'{self.value:.4g}{unit} (1σ {self.low:.4g} … {self.high:.4g})'

    def to_dict(self) -> dict:
        return {'name': self.name, 'unit': self.unit, 'value': self.value, 'low': self.low,
                'high': self.high, 'sigma': self.sigma, 'at_bound': self.at_bound,
                'absent': self.absent}


@dataclass
class FitOutcome:
    """Result of one search: best values, their -2 ln L, every evaluation."""

    values: tuple[float, ...]
    units: tuple[float, ...]
    neg2ll: float
    costs: tuple[float, ...]
    estimates: tuple[ParamEstimate, ...]
    evaluations: list[tuple[tuple[float, ...], float]] = field(default_factory=list)

    @property
    def n_evaluations(self) -> int:
        return len(self.evaluations)


Evaluator = Callable[[tuple[float, ...]], tuple[float, tuple[float, ...]]]
"""values -> (-2 ln L, per-run costs)."""


class _Memo:
    """Caches evaluations by parameter values (the search revisits some)."""

    def __init__(self, evaluate: Evaluator, defs: Sequence[ParamDef]) -> None:
        self.evaluate = evaluate
        self.defs = defs
        self.seen: dict[tuple[float, ...], tuple[float, tuple[float, ...]]] = {}

    def values_of(self, units: Sequence[float]) -> tuple[float, ...]:
        return tuple(d.from_unit(u) for d, u in zip(self.defs, units))

    def __call__(self, units: Sequence[float]) -> float:
        return self.at_values(self.values_of(units))[0]

    def at_values(self, values: tuple[float, ...]) -> tuple[float, tuple[float, ...]]:
        key = tuple(round(v, 12) for v in values)
        if key not in self.seen:
            self.seen[key] = self.evaluate(values)
        return self.seen[key]

    def best(self) -> tuple[tuple[float, ...], float, tuple[float, ...]]:
        key = min(self.seen, key=lambda k: self.seen[k][0])
        return key, self.seen[key][0], self.seen[key][1]


def _search_1d(memo: _Memo, d: ParamDef, grid_points: int) -> None:
    grid = np.linspace(0.0, 1.0, grid_points)
    scores = [memo([u]) for u in grid]
    i = int(np.argmin(scores))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    if d.scale == 'int':
        v_lo, v_hi = d.from_unit(lo), d.from_unit(hi)
        step = (d.upper - d.lower) / max(1.0, round(d.upper - d.lower))
        n = int(round((v_hi - v_lo) / step)) if step > 0 else 0
        for j in range(n + 1):
            memo.at_values((v_lo + j * step,))
        return
    optimize.minimize_scalar(lambda u: memo([u]), bounds=(lo, hi), method='bounded',
                             options={'xatol': XATOL_U, 'maxiter': 12})


def _search_2d(memo: _Memo, grid_points: int) -> None:
    grid = np.linspace(0.0, 1.0, max(3, min(grid_points, 5)))
    best, best_s = (0.5, 0.5), math.inf
    for a in grid:
        for b in grid:
            s = memo([a, b])
            if s < best_s:
                best, best_s = (a, b), s
    optimize.minimize(lambda z: memo(np.clip(z, 0.0, 1.0)), np.array(best), method='Nelder-Mead',
                      options={'xatol': 2 * XATOL_U, 'fatol': 0.05, 'maxfev': 30,
                               'initial_simplex': np.array([best, (best[0] + 0.08, best[1]),
                                                            (best[0], best[1] + 0.08)])})


def _interval_1d(memo: _Memo, d: ParamDef, value: float, scale_f: float
                 ) -> tuple[float | None, float | None]:
    """One-sigma interval from a parabola through the points nearest the optimum."""
    if d.scale == 'int':
        # whole values within -2 ln L + 1 of the best (all neighbours were evaluated)
        pts = sorted((k[0], s * scale_f) for k, (s, _) in memo.seen.items())
        f_min = min(f for _, f in pts)
        inside = [v for v, f in pts if f - f_min < 1.0]
        return min(inside), max(inside)
    u_best = d.to_unit(value)
    pts = sorted(((d.to_unit(k[0]), s) for k, (s, _) in memo.seen.items()),
                 key=lambda p: abs(p[0] - u_best))[:5]
    if len(pts) < 3:
        return None, None
    us = np.array([p[0] for p in pts])
    fs = np.array([p[1] for p in pts]) * scale_f
    if np.ptp(us) <= 0:
        return None, None
    try:
        c2, _, _ = np.polyfit(us - u_best, fs, 2)
    except (np.linalg.LinAlgError, ValueError):
        return None, None
    if not c2 > 0:
        return None, None
    sigma_u = math.sqrt(1.0 / c2)
    return d.from_unit(u_best - sigma_u), d.from_unit(u_best + sigma_u)


def _interval_2d(memo: _Memo, defs: Sequence[ParamDef], values: Sequence[float],
                 scale_f: float) -> list[tuple[float | None, float | None]]:
    u0 = np.array([d.to_unit(v) for d, v in zip(defs, values)])
    pts = sorted(((np.array([d.to_unit(x) for d, x in zip(defs, k)]), s)
                  for k, (s, _) in memo.seen.items()),
                 key=lambda p: float(np.sum((p[0] - u0) ** 2)))[:10]
    if len(pts) < 6:
        return [(None, None)] * 2
    a = []
    f = []
    for u, s in pts:
        x, y = u - u0
        a.append([x * x, y * y, x * y, x, y, 1.0])
        f.append(s * scale_f)
    try:
        coef, *_ = np.linalg.lstsq(np.array(a), np.array(f), rcond=None)
    except np.linalg.LinAlgError:
        return [(None, None)] * 2
    hess = np.array([[2 * coef[0], coef[2]], [coef[2], 2 * coef[1]]])
    try:
        if np.any(np.linalg.eigvalsh(hess) <= 0):
            return [(None, None)] * 2
        cov = 2.0 * np.linalg.inv(hess)
    except np.linalg.LinAlgError:
        return [(None, None)] * 2
    out = []
    for i, d in enumerate(defs):
        s = math.sqrt(cov[i, i])
        out.append((d.from_unit(u0[i] - s), d.from_unit(u0[i] + s)))
    return out


def fit_parameters(candidate: Candidate, ctx: CandidateContext, base_params: object,
                   evaluate: Evaluator, *, grid_points: int = 11,
                   hints: Sequence[tuple[float, ...]] = (),
                   likelihood_scale: float | Callable[[tuple[float, ...]], float] = 1.0,
                   seen: dict[tuple[float, ...], tuple[float, tuple[float, ...]]] | None = None
                   ) -> FitOutcome:
    """Bounded search of ``candidate``'s parameters (see the module docstring).

    Parameters
    ----------
    candidate, ctx
        The candidate and the data context of its bounds.
    base_params
        The model the candidate is added to (for the no-effect values).
    evaluate
        ``values -> (-2 ln L, per-run costs)`` on the training runs.
    grid_points
        Points of the first grid (1-D).
    likelihood_scale
        Factor from the search's ``-2 ln L`` (nominal effective samples) to the one the
        uncertainty uses (effective samples of the fitted residual), or a function of
        the best values that returns it.
    seen
        Evaluations already made (values rounded to 12 digits -> the evaluator's
        result, e.g. a screening's), reused instead of simulated again.
    """
    defs = candidate.param_defs(ctx)
    memo = _Memo(evaluate, defs)
    if seen:
        memo.seen.update(seen)
    none_values = nominal_values(candidate, base_params, ctx)  # type: ignore[arg-type]
    if all(math.isfinite(v) and d.lower <= v <= d.upper for v, d in zip(none_values, defs)):
        memo.at_values(tuple(float(v) for v in none_values))
    hinted = [tuple(float(x) for x in h) for h in hints
              if all(d.lower <= x <= d.upper for d, x in zip(defs, h))]
    for h in hinted:
        memo.at_values(h)
    if len(defs) == 1:
        _search_1d(memo, defs[0], grid_points)
    else:
        _search_2d(memo, grid_points)
    values, score, costs = memo.best()
    # a value read off the data wins when the search cannot tell it from its best point
    # (-2 ln L within HINT_TOLERANCE): the lattice step of a sensor is a measurement
    scored_hints = [(memo.at_values(h), h) for h in hinted]
    if scored_hints:
        (h_score, h_costs), h_values = min(scored_hints, key=lambda x: x[0][0])
        if h_score <= score + HINT_TOLERANCE:
            values, score, costs = h_values, h_score, h_costs
    units = tuple(d.to_unit(v) for d, v in zip(defs, values))
    if callable(likelihood_scale):
        likelihood_scale = float(likelihood_scale(values))
    on_hint = any(all(abs(a - b) <= 1e-12 * max(1.0, abs(b)) for a, b in zip(values, h))
                  for h in hinted)
    if on_hint and candidate.exact_interval is not None:
        intervals = candidate.exact_interval(values, ctx)
    elif len(defs) == 1:
        intervals = [_interval_1d(memo, defs[0], values[0], likelihood_scale)]
    else:
        intervals = _interval_2d(memo, defs, values, likelihood_scale)
    estimates = []
    for d, v, v_none, (lo, hi) in zip(defs, values, none_values, intervals):
        tol = 1e-6 * (d.upper - d.lower)
        absent = abs(v - d.lower) <= tol and math.isfinite(v_none) and abs(v_none - d.lower) <= tol
        at_bound = not absent and (abs(v - d.lower) <= tol or abs(v - d.upper) <= tol)
        estimates.append(ParamEstimate(d.name, d.unit, float(v), lo, hi, at_bound, absent))
    evaluations = [(k, s) for k, (s, _) in memo.seen.items()]
    return FitOutcome(tuple(float(v) for v in values), units, float(score), tuple(costs),
                      tuple(estimates), evaluations)
