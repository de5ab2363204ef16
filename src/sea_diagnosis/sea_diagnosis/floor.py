"""The calibration's floor: what the model in use leaves on the healthy bench.

A calibrated model never reproduces a real bench exactly: laws of another form (LuGre
instead of Stribeck friction, dissolving air, a Dahl spring) leave a residual that no
later change explains.  A diagnosis against that model must judge *the change since the
calibration*, not the whole gap, or a control (nothing changed) reads "unexplained" and
every found effect "partially explained".  The floor is that residual, measured once:

* **what:** the excess NRMSE (:mod:`.compare`, the diagnosis's own figures) of the healthy
  reference runs against the model in use, per run and per signal, and the weighted
  figure of all compared signals (``overall``, the one the verdict judges);
* **where:** on runs the model was *not* fitted to (``held_out``), the calibration's
  held-out healthy runs (``calibrate --held-out``).  Without them the calibration's own
  runs give it, flagged in-sample (``held_out: false``): an optimistic floor, since the
  fit has adapted to those runs' noise and form;
* **stored:** once, in the profile YAML's ``calibration.floor`` section (with the runs,
  the model and the date), read back by :func:`floor_of_profile`; :func:`measure_floor`
  is the one place that computes it.

**Tolerance** (:meth:`Floor.judge`): the scatter of the floor itself, from the healthy
runs.  Today's held-out gap is the mean over its held-out runs of the overall excess
NRMSE; the floor it is held against is the mean over the healthy runs *of the same
experiments* (the figures differ a lot between experiments: on the other-form bench
0.083 for the small-force run and 0.010 for the multisine, so the spread *between*
experiments says nothing about a repeat).  The scatter of one experiment's figure:

* between healthy repeats of that experiment, when the floor has several (their sample
  variance);
* otherwise its sampling uncertainty: an RMS estimated from ``n_eff`` independent values
  (the residual's time-bandwidth product) has a relative standard deviation
  ``1 / sqrt(2 n_eff)``.

Today's run and the floor's estimate (``m`` runs) both scatter, so the difference of the
two means over ``K`` experiments has the standard deviation
``sigma = sqrt(sum_k s_k^2 (1 + 1 / m_k)) / K``, and ``tolerance = 2 sigma`` (a healthy
repeat lies within it about 95 % of the time when the scatter is normal), and never less
than :data:`RESOLUTION` (0.005).  Today's gap is "at the floor" when it is at most
``floor + tolerance``.  On the other-form bench a: floor
0.046, tolerance 0.009.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sea_plant_sim.params import PlantParams, profile_calibration

from .compare import OBJECTIVE_WEIGHTS, SIGNALS, BenchReference, analysis_band_hz
from .data import BenchRun, model_for
from .errors import DiagnosisError
from .runner import simulate

__all__ = ['FLOOR_KEY', 'TRAINING_FLOOR_KEY', 'Floor', 'floor_of_profile', 'measure_floor']

FLOOR_KEY = 'floor'
"""Key of the floor inside a profile's ``calibration`` section."""
TRAINING_FLOOR_KEY = 'floor_training'
"""Key of the *training floor*: the same figures on the runs the calibration was fitted
to (in-sample).  A diagnosis ranks by its training runs only when they changed since the
calibration beyond it (:func:`sea_diagnosis.engine.ranks_on_held`)."""
COVERAGE_SIGMA = 2.0
"""Standard deviations of the floor's scatter that the tolerance spans (about 95 %)."""
RESOLUTION = 0.005
"""Smallest tolerance (excess NRMSE).  The sampling scatter scales with the floor, so a
calibration that fits its bench almost exactly (floor 0.001) would otherwise count a gap
of 0.002 as a change; differences this small are far below anything the candidates'
detection limits resolve."""


@dataclass(frozen=True)
class Floor:
    """The residual of the healthy reference runs against the model in use.

    Attributes
    ----------
    runs
        Per run label: ``experiment``, ``overall_excess_nrmse`` (weighted, all compared
        signals), ``load_cell_excess_nrmse``, ``signals_excess_nrmse`` (per signal) and
        ``n_eff`` (effective samples of the residual, median over the weighted signals).
    held_out
        True when the model was not fitted to these runs (else in-sample: optimistic).
    analysis_band_hz
        Upper edge of the analysis band the figures were computed in.
    provenance
        Where it comes from (model, bags, date), for the report.
    """

    runs: dict[str, dict[str, Any]]
    held_out: bool
    analysis_band_hz: float
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.runs:
            raise DiagnosisError('floor: no runs')

    @property
    def excess_nrmse(self) -> float:
        """The floor: mean over the runs of the overall excess NRMSE."""
        return float(np.mean([r['overall_excess_nrmse'] for r in self.runs.values()]))

    def experiments(self) -> dict[str, list[dict[str, Any]]]:
        """The runs grouped by experiment."""
        out: dict[str, list[dict[str, Any]]] = {}
        for r in self.runs.values():
            out.setdefault(str(r.get('experiment')), []).append(r)
        return out

    def judge(self, experiments: Sequence[str] | None = None) -> tuple[float, float]:
        """``(floor, tolerance)`` for a gap averaged over runs of ``experiments`` (module
        docstring).  Experiments the floor has no run of are left out; when none is
        known (or ``experiments`` is None) every experiment of the floor counts."""
        groups = self.experiments()
        keys = [e for e in (experiments or []) if e in groups] or list(groups)
        means, var = [], 0.0
        for e in keys:
            vals = [r['overall_excess_nrmse'] for r in groups[e]]
            m = len(vals)
            means.append(float(np.mean(vals)))
            if m > 1:
                s2 = float(np.var(vals, ddof=1))
            else:
                n_eff = max(float(groups[e][0].get('n_eff') or 2.0), 2.0)
                s2 = vals[0] ** 2 / (2.0 * n_eff)
            var += s2 * (1.0 + 1.0 / m)
        k = len(keys)
        return float(np.mean(means)), max(float(COVERAGE_SIGMA * math.sqrt(var) / k),
                                          RESOLUTION)

    @property
    def tolerance(self) -> float:
        """The tolerance over every experiment of the floor (:meth:`judge`)."""
        return self.judge()[1]

    def per_signal(self) -> dict[str, float]:
        """Mean over the runs of each signal's excess NRMSE."""
        names = next(iter(self.runs.values()))['signals_excess_nrmse']
        return {s: float(np.mean([r['signals_excess_nrmse'][s] for r in self.runs.values()]))
                for s in names}

    def to_dict(self) -> dict[str, Any]:
        """Plain types (the profile's ``calibration.floor`` section)."""
        return {'held_out': bool(self.held_out), 'analysis_band_hz': float(self.analysis_band_hz),
                'excess_nrmse': self.excess_nrmse, 'tolerance': self.tolerance,
                'signals_excess_nrmse': self.per_signal(),
                'runs': {k: _plain(v) for k, v in self.runs.items()},
                'provenance': _plain(self.provenance)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Floor:
        """Read back :meth:`to_dict` (the derived figures are recomputed from the runs)."""
        try:
            return cls({str(k): dict(v) for k, v in data['runs'].items()},
                       bool(data['held_out']), float(data['analysis_band_hz']),
                       dict(data.get('provenance') or {}))
        except (KeyError, TypeError, AttributeError) as exc:
            raise DiagnosisError(f'floor section: missing or malformed field ({exc})') from exc

    def text(self) -> str:
        """One line for the reports."""
        where = 'held-out' if self.held_out else 'in-sample (optimistic)'
        return (f'{self.excess_nrmse:.3f} ± {self.tolerance:.3f} (excess NRMSE of all compared '
                f'signals, mean of {len(self.runs)} {where} healthy run(s))')


def measure_floor(runs: Sequence[BenchRun], model: PlantParams, *, held_out: bool = True,
                  f_c_hz: float | None = None, provenance: Mapping[str, Any] | None = None
                  ) -> Floor:
    """The floor of ``model`` on the healthy ``runs`` (one simulation per run).

    Parameters
    ----------
    runs
        Healthy reference runs the model is judged on (held out from its fit).
    model
        The model in use (the calibrated profile's parameters).
    held_out
        Whether ``runs`` were left out of the model's fit.
    f_c_hz
        Upper edge of the analysis band (default as the diagnosis:
        :func:`~sea_diagnosis.compare.analysis_band_hz`).
    provenance
        Recorded with the floor.
    """
    runs = list(runs)
    if not runs:
        raise DiagnosisError('measure_floor: no runs')
    f_c = analysis_band_hz(runs, f_c_hz)
    out: dict[str, dict[str, Any]] = {}
    for run in runs:
        ref = BenchReference(run, f_c, SIGNALS)
        sig = simulate(run.setup, model_for(run, model)).signals
        ref.anchor(sig)  # the model in use is the diagnosis's nominal: same scale
        comp = ref.compare(sig, OBJECTIVE_WEIGHTS, with_n_eff=True)
        out[run.label] = {
            'experiment': run.experiment,
            'overall_excess_nrmse': math.sqrt(comp.excess_cost),
            'load_cell_excess_nrmse': comp.gaps['load_cell_torque_nm'].excess_nrmse,
            'signals_excess_nrmse': {s: g.excess_nrmse for s, g in comp.gaps.items()},
            'n_eff': float(np.median([comp.gaps[s].n_eff for s in OBJECTIVE_WEIGHTS])),
            'source': Path(run.source).name if run.source != 'memory' else 'memory'}
    return Floor(out, held_out, f_c, dict(provenance or {}))


def floor_of_profile(model: str | Path, key: str = FLOOR_KEY) -> Floor | None:
    """The floor stored in a calibrated profile (None when the profile has none);
    ``key`` :data:`TRAINING_FLOOR_KEY` for the training floor."""
    section = profile_calibration(model)
    if not section or not section.get(key):
        return None
    return Floor.from_dict(section[key])


def _plain(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj
