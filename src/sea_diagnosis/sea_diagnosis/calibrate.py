"""Calibration: a joint grey-box fit of a broad parameter set on the lab's healthy runs.

A diagnosis names what changed between a model and the bench.  Against the design
model (``as_built``) a real bench never matches: its friction law, leakage law and air
differ in form, and that form gap stays in every later diagnosis.  The workflow is
therefore *calibrate, then diagnose*: the healthy bench's reference runs fix a
calibrated profile once; later runs are diagnosed against it, so the diagnosis names
what changed since the calibration (``docs/diagnosis.md``).

:func:`calibrate` fits the parameters of :func:`default_parameters` (friction level and
Stribeck velocity per side, the vane friction's presliding, pump mechanical efficiency,
laminar and turbulent leakage, air fraction and polytropic index, extra line volume (hose
compliance), spring stiffness, damping and Dahl hysteresis, amplifier gain error and
current-loop bandwidth)
*jointly* on every given run, after a scan of the set-point delay in whole control periods:

* objective: the mean over runs of the weighted, normalised, band-limited squared
  residual of :mod:`.compare` (the diagnosis's own objective), as a residual vector;
* search: bounded trust-region least squares (``scipy.optimize.least_squares``,
  ``trf``) in each parameter's unit coordinate (linear or logarithmic), with a
  forward-difference Jacobian computed in parallel over runs and columns; a parameter
  that refines another's law (``CalParam.refines``: the vane presliding) is released
  only from the optimum of the others, from the best point of a scan of its range
  (:data:`RELEASE_SCAN_U`, the others' optimum among them), so the finer law never ends
  worse on the fitted runs than the simpler one;
* uncertainty: with ``-2 ln L = sum_b n_b ln J_b`` (``n_b`` effective samples of run
  ``b``'s fitted residual, :func:`.compare.effective_samples`), the Gauss-Newton
  covariance ``C_u = (sum_b n_b / J_b  A_b^T A_b)^-1`` (``A_b`` the Jacobian of run
  ``b``'s residual), one sigma mapped back to the parameter's unit (an interval,
  asymmetric on a log scale); singular directions are judged on the matrix in
  correlation form (:func:`gauss_newton_covariance`), and the free parameters'
  covariance is conditional on those held at a bound; a parameter the runs do not
  determine (singular direction) gets no interval and is reported as such;
* a value on a bound is flagged ``at_bound``: the true value may lie beyond it; except
  a value on a lower bound of 0, the physical "off" of an additive effect (orifice
  leakage 0): reported as ``not present (0)`` (``absent``), a finding, not a clipped fit.

The calibration also measures its **floor** (:mod:`.floor`): the residual the calibrated
model leaves on healthy runs it was *not* fitted to (``held_out``; ``calibrate
--held-out``), per run and signal.  It is stored in the profile's ``calibration.floor``
and is what a later diagnosis judges "no change since calibration" and "explained"
against.  Without held-out runs the fitted runs give it, flagged in-sample (optimistic).

The result, :class:`CalibratedProfile`, writes a profile YAML (``base`` + the fitted
overrides + a ``calibration`` section with provenance, estimates and the gap left) that
:func:`sea_plant_sim.params.load_profile` reads like any other profile, so it is usable
as ``--model`` by ``diagnose`` and as the profile of the plant simulator.
"""

from __future__ import annotations

import datetime as _dt
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy import optimize

from sea_plant_sim.params import PROFILE_DIR, PlantParams, load_profile

from .candidates import (
    PUMP_FRICTION_LEVELS,
    VANE_FRICTION_LEVELS,
    ParamDef,
    hysteresis_overrides,
    spring_stiffness_overrides,
)
from .compare import (
    OBJECTIVE_WEIGHTS,
    BenchReference,
    analysis_band_hz,
    band_limit,
    effective_samples,
    model_signal,
)
from .data import BenchRun, model_for
from .errors import DiagnosisError
from .fitting import ParamEstimate
from .floor import FLOOR_KEY, TRAINING_FLOOR_KEY, Floor, measure_floor
from .recorded_range import LEAKAGE_KEYS, leakage_in_range
from .runner import simulate

__all__ = ['CalEstimate', 'CalParam', 'CalibratedProfile', 'calibrate', 'default_parameters',
           'gauss_newton_covariance']

DECIMATE = 4
"""Every 4th band-limited residual sample enters the least-squares vector (the analysis
band, a few tens of Hz, lies far below fs / 8: the decimated residual keeps its content)."""
FD_STEP_U = 0.02
"""Forward-difference step of the Jacobian, in the unit coordinate."""
MAX_DELAY_PERIODS = 4
RELEASE_SCAN_U = (0.0, 0.125, 0.25, 0.5, 0.75)
"""Unit coordinates a refining parameter is tried at when it is released."""
ETA_M = 'pump.mechanical_efficiency'
"""Pseudo key: pump mechanical efficiency, eta_m = total / volumetric efficiency."""


@dataclass(frozen=True)
class CalParam:
    """One calibrated parameter.

    ``mode='scale'``: the value is a factor on the base model's values of ``keys``;
    ``mode='value'``: the value is set on every key (``keys`` may hold the pseudo key
    :data:`ETA_M`, which sets ``pump.total_efficiency`` = eta_m x eta_v).
    ``refines``: released only after the others have converged (a law that refines
    another's shape, fitted from the simpler model's optimum: the refined fit then never
    ends worse on the runs than the simpler one).
    """

    pdef: ParamDef
    keys: tuple[str, ...]
    mode: str = 'value'
    refines: bool = False

    @property
    def name(self) -> str:
        return self.pdef.name

    def to_dict(self) -> dict:
        return {**self.pdef.to_dict(), 'keys': list(self.keys), 'mode': self.mode,
                'refines': self.refines}


def default_parameters(base: PlantParams) -> tuple[CalParam, ...]:
    """The broad grey-box set, with bounds around ``base`` (see the module docstring)."""
    eta_v = float(base['pump.volumetric_efficiency'])
    eta_m = float(base['pump.total_efficiency']) / eta_v
    v_line = float(base.line_volume_m3)
    p = ParamDef
    return (
        CalParam(p('actuator_friction', 'x', 0.1, 30.0, 'log', 1.0,
                   'factor on the vane breakaway, Coulomb and viscous friction'),
                 VANE_FRICTION_LEVELS, 'scale'),
        CalParam(p('actuator_stribeck_velocity', 'x', 0.1, 10.0, 'log', 1.0,
                   'factor on the vane Stribeck (breakaway) velocity: the width of the '
                   'breakaway hump'),
                 ('actuator.friction.breakaway_velocity_rad_s',), 'scale'),
        CalParam(p('actuator_presliding_deflection_rad', 'rad', 0.0, 1.0e-3, 'linear', 0.0,
                   'vane presliding: deflection over which the Coulomb part builds up '
                   '(a Dahl bristle of stiffness T_C / this; 0 = none)'),
                 ('actuator.friction.presliding_deflection_rad',), refines=True),
        CalParam(p('pump_friction', 'x', 0.1, 30.0, 'log', 1.0,
                   'factor on the pump breakaway, Coulomb and viscous friction'),
                 PUMP_FRICTION_LEVELS, 'scale'),
        CalParam(p('pump_stribeck_velocity', 'x', 0.1, 10.0, 'log', 1.0,
                   'factor on the pump Stribeck (breakaway) velocity: the width of the '
                   'breakaway hump'),
                 ('pump.friction.breakaway_velocity_rad_s',), 'scale'),
        CalParam(p('pump_mechanical_efficiency', '-', 0.30, 1.0, 'linear', eta_m,
                   'pump mechanical efficiency at the nominal point (pressure-dependent '
                   'friction k_tp |dp|)'), (ETA_M,)),
        CalParam(p('pump_volumetric_efficiency', '-', 0.30, 0.995, 'linear', eta_v,
                   'laminar leakage: volumetric efficiency at the nominal point'),
                 ('pump.volumetric_efficiency',)),
        CalParam(p('orifice_leakage_fraction', '-', 0.0, 0.30, 'linear', 0.0,
                   'turbulent (sqrt dp) leakage: share of the nominal flow at the nominal '
                   'pressure'), ('pump.orifice_leakage_fraction',)),
        CalParam(p('air_fraction', '-', 1e-5, 0.10, 'log', float(base['fluid.air_fraction']),
                   'free-air volume fraction at the reference pressure'),
                 ('fluid.air_fraction',)),
        CalParam(p('air_polytropic_index', '-', 1.0, 1.4, 'linear',
                   float(base['fluid.air_polytropic_index']),
                   'air polytropic index (1 isothermal, 1.4 adiabatic)'),
                 ('fluid.air_polytropic_index',)),
        CalParam(p('extra_line_volume_m3', 'm^3', -0.5 * v_line, 2.0 * v_line, 'linear', 0.0,
                   'hose compliance as an equivalent extra volume per line'),
                 ('lines.extra_volume_m3',)),
        CalParam(p('spring_stiffness', 'x', 0.6, 1.4, 'linear', 1.0,
                   'true spring stiffness / the model\'s'),
                 ('spring.stiffness_nm_per_rad',), 'scale'),
        CalParam(p('spring_damping', 'N m s/rad', 0.0, 5.0, 'linear',
                   float(base['spring.damping_nm_s_per_rad']),
                   'spring structural damping: the load cell leads the deflection sensor'),
                 ('spring.damping_nm_s_per_rad',)),
        CalParam(p('spring_hysteresis', 'N m', 0.0, 1.0, 'linear',
                   float(base['spring.hysteresis_torque_nm']),
                   'spring Dahl hysteresis half-width z_max (0 = none)'),
                 ('spring.hysteresis_torque_nm',)),
        CalParam(p('amplifier_gain_error', '-', 0.7, 1.3, 'linear',
                   float(base['amplifier.gain_error']),
                   'true amplifier gain / the datasheet gain'), ('amplifier.gain_error',)),
        CalParam(p('current_loop_bandwidth_hz', 'Hz', 30.0, 5000.0, 'log',
                   float(base['amplifier.current_loop_bandwidth_hz']),
                   'closed current-loop bandwidth (lag 1/(2 pi f))'),
                 ('amplifier.current_loop_bandwidth_hz',)),
    )


def overrides_for(base: PlantParams, params: Sequence[CalParam], values: Sequence[float]
                  ) -> dict[str, Any]:
    """Plant overrides that ``values`` of ``params`` make on top of ``base``."""
    out: dict[str, Any] = {}
    eta_m = None
    for cp, v in zip(params, values):
        for key in cp.keys:
            if key == ETA_M:
                eta_m = float(v)
            elif cp.mode == 'scale':
                out[key] = float(base[key]) * float(v)
            else:
                out[key] = float(v)
    if eta_m is not None or 'pump.volumetric_efficiency' in out:
        eta_v0 = float(base['pump.volumetric_efficiency'])
        eta_v = float(out.get('pump.volumetric_efficiency', eta_v0))
        if eta_m is None:
            eta_m = float(base['pump.total_efficiency']) / eta_v0
        out['pump.total_efficiency'] = eta_m * eta_v
    # the spring as the candidates change it (one rule for the Dahl loop's stiffness)
    k_factor = (out['spring.stiffness_nm_per_rad'] / float(base['spring.stiffness_nm_per_rad'])
                if 'spring.stiffness_nm_per_rad' in out else 1.0)
    if 'spring.hysteresis_torque_nm' in out:
        out.update(hysteresis_overrides(base, out['spring.hysteresis_torque_nm'], k_factor))
    elif 'spring.stiffness_nm_per_rad' in out:
        out.update(spring_stiffness_overrides(base, k_factor))
    return out


@dataclass(frozen=True)
class CalEstimate(ParamEstimate):
    """A calibrated value: a :class:`ParamEstimate` with the bounds it was fitted within.

    ``absent``: on a lower bound of 0, the effect's physical "off": not present, not
    clipped.
    """

    lower: float = -math.inf
    upper: float = math.inf

    def text(self) -> str:
        unit = '' if self.unit in ('-', '') else f' {self.unit}'
        if self.absent:
            fit = f': fit {self.value:.4g}' if self.value != 0.0 else ''
            up = f', 1σ up to {self.high:.4g}{unit}' if self.high is not None else ''
            return f'not present (0{fit}{up})'
        s = f'{self.value:.4g}{unit}'
        s += (f' (1σ {self.low:.4g} … {self.high:.4g})' if self.low is not None
              and self.high is not None else ' (not determined by these runs)')
        if self.at_bound:
            s += f' AT BOUND [{self.lower:.4g}, {self.upper:.4g}]'
        return s

    def to_dict(self) -> dict:
        return {**super().to_dict(), 'bounds': [self.lower, self.upper]}


@dataclass
class CalibratedProfile:
    """The result of :func:`calibrate`: the calibrated plant and how it was obtained."""

    model: str
    base_values: dict[str, Any] | None
    params: PlantParams
    overrides: dict[str, Any]
    estimates: list[CalEstimate]
    delay_periods: int
    runs: list[dict]
    gap_before: dict[str, dict]
    gap_after: dict[str, dict]
    f_c_hz: float
    n_evaluations: int
    wall_s: float
    provenance: dict[str, Any] = field(default_factory=dict)
    floor: Floor | None = None
    training_floor: Floor | None = None
    leakage: dict | None = None
    """The pump leakage before and after where the runs saw it
    (:func:`~sea_diagnosis.recorded_range.leakage_in_range`)."""

    def estimate(self, name: str) -> CalEstimate:
        """The estimate of parameter ``name``."""
        for e in self.estimates:
            if e.name == name:
                return e
        raise DiagnosisError(f'no calibrated parameter {name!r}')

    def calibration_section(self) -> dict[str, Any]:
        """The ``calibration`` section of the profile YAML (plain types)."""
        return _plain({
            **self.provenance, 'model': self.model, 'runs': self.runs,
            'analysis_band_hz': self.f_c_hz, 'delay_periods': self.delay_periods,
            'estimates': [e.to_dict() for e in self.estimates],
            'at_bound': [e.name for e in self.estimates if e.at_bound],
            'not_present': [e.name for e in self.estimates if e.absent],
            'gap_model_vs_healthy_bench': {'before': self.gap_before, 'after': self.gap_after},
            'n_evaluations': self.n_evaluations, 'wall_s': self.wall_s,
            **({'leakage_in_recorded_range': self.leakage} if self.leakage else {}),
            **({FLOOR_KEY: self.floor.to_dict()} if self.floor is not None else {}),
            **({TRAINING_FLOOR_KEY: self.training_floor.to_dict()}
               if self.training_floor is not None else {}),
        })

    def to_yaml_dict(self) -> dict[str, Any]:
        """The profile: ``base`` (a shipped profile) or the base's values inlined, the
        fitted overrides, and the ``calibration`` section."""
        data: dict[str, Any] = {}
        if self.base_values is None:
            data['base'] = self.model
            data.update(_plain(self.overrides))
        else:
            data.update(_plain({**self.base_values, **self.overrides}))
        data['calibration'] = self.calibration_section()
        return data

    def write(self, path: str | Path) -> Path:
        """Write the profile YAML to ``path`` (parents created)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        text = ('# Calibrated plant profile written by `calibrate` (docs/diagnosis.md).\n'
                '# Parameters: the base profile plus the fitted overrides below; the\n'
                '# calibration section (provenance, uncertainties, gap) sets nothing.\n')
        text += yaml.safe_dump(self.to_yaml_dict(), sort_keys=False, allow_unicode=True)
        path.write_text(text, encoding='utf-8')
        return path


def _plain(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(float(obj)) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


# --------------------------------------------------------------------------
# Worker context (module global: inherited by forked workers)
# --------------------------------------------------------------------------
class _Ctx:
    def __init__(self, runs: Sequence[BenchRun], base: PlantParams, params: Sequence[CalParam],
                 f_c_hz: float) -> None:
        self.runs = list(runs)
        self.base = base
        self.params = tuple(params)
        self.f_c_hz = f_c_hz
        self.names = tuple(OBJECTIVE_WEIGHTS)
        self.refs = [BenchReference(r, f_c_hz, self.names) for r in runs]
        self.delay = 0
        wsum = sum(OBJECTIVE_WEIGHTS.values())
        self.w = {s: OBJECTIVE_WEIGHTS[s] / wsum for s in self.names}

    def plant(self, u: Sequence[float]) -> PlantParams:
        values = [cp.pdef.from_unit(x) for cp, x in zip(self.params, u)]
        over = overrides_for(self.base, self.params, values)
        over['amplifier.transport_delay_s'] = self.delay * self.runs[0].setup.control_period_s
        return self.base.with_overrides(over)

    def signals(self, i: int, plant: PlantParams) -> dict[str, np.ndarray]:
        run = self.runs[i]
        return simulate(run.setup, model_for(run, plant)).signals

    def residual(self, i: int, sig: Mapping[str, np.ndarray]) -> np.ndarray:
        """Run ``i``'s weighted residual: its sum of squares is the run's cost."""
        ref = self.refs[i]
        n = self.runs[i].setup.n
        parts = []
        for s in self.names:
            m = band_limit(model_signal(sig, s, n), ref.f_c_hz, ref.fs_hz)
            r = (ref.filtered[s] - m)[::DECIMATE]
            parts.append(r * math.sqrt(self.w[s] / (ref.var[s] * r.size)))
        out = np.concatenate(parts)
        return np.where(np.isfinite(out), out, 1e3)

    def n_eff(self, i: int, sig: Mapping[str, np.ndarray]) -> float:
        ref = self.refs[i]
        n = self.runs[i].setup.n
        vals = [effective_samples(ref.filtered[s] - band_limit(model_signal(sig, s, n),
                                                               ref.f_c_hz, ref.fs_hz))
                for s in self.names]
        return float(np.median(vals))


_CTX: _Ctx | None = None


def _task(args: tuple[tuple[float, ...], int, int]) -> np.ndarray:
    u, i, delay = args
    ctx = _CTX
    assert ctx is not None
    ctx.delay = delay
    try:
        return ctx.residual(i, ctx.signals(i, ctx.plant(u)))
    except (ValueError, FloatingPointError, ArithmeticError):
        n = sum(ctx.refs[i].filtered[s][::DECIMATE].size for s in ctx.names)
        return np.full(n, 1e3)


def _versions() -> dict[str, str]:
    out = {}
    for pkg in ('sea_diagnosis', 'sea_plant_sim'):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = 'unknown'
    return out


def calibrate(runs: Sequence[BenchRun], model: str | Path | PlantParams = 'as_built', *,
              parameters: Sequence[CalParam] | None = None, jobs: int = 2,
              f_c_hz: float | None = None, max_nfev: int = 30, fit_delay: bool = True,
              model_overrides: Mapping[str, Any] | None = None,
              held_out: Sequence[BenchRun] = (),
              progress: Callable[[str], None] | None = None) -> CalibratedProfile:
    """Fit ``parameters`` (default :func:`default_parameters`) jointly on ``runs``.

    Parameters
    ----------
    runs
        The healthy bench's reference runs (:func:`~sea_diagnosis.data.load_bag`).
    model
        Plant profile name, profile YAML path or :class:`PlantParams` to start from.
    parameters
        The parameters to fit (default the broad set).
    jobs
        Worker processes (fork).
    f_c_hz
        Upper edge of the analysis band (default as the diagnosis).
    max_nfev
        Largest number of least-squares iterations (each one Jacobian).
    fit_delay
        Scan the set-point delay 0..4 control periods first.
    model_overrides
        Plant overrides on top of ``model``.
    held_out
        Healthy runs *not* fitted: the floor (:mod:`.floor`) is measured on them (else on
        ``runs``, flagged in-sample).
    progress
        Called with progress lines.
    """
    global _CTX
    from .engine import _Pool  # the diagnosis's fork pool

    t0 = time.perf_counter()
    say = progress or (lambda msg: None)
    runs = list(runs)
    if not runs:
        raise DiagnosisError('calibrate: no runs given')
    periods = {round(r.setup.control_period_s, 12) for r in runs}
    if len(periods) != 1:
        raise DiagnosisError(f'runs have different control periods: {sorted(periods)}')
    if isinstance(model, PlantParams):
        base = model.with_overrides(model_overrides) if model_overrides else model
        model_name, base_values = base.profile, dict(base.values)
    else:
        base = load_profile(model, dict(model_overrides or {}))
        shipped = (PROFILE_DIR / f'{model}.yaml').is_file() and '/' not in str(model)
        model_name = str(model)
        base_values = None if shipped and not model_overrides else dict(base.values)
    params = tuple(parameters) if parameters is not None else default_parameters(base)
    f_c = analysis_band_hz(runs, f_c_hz)
    ctx = _Ctx(runs, base, params, f_c)
    _CTX = ctx
    u0 = np.array([cp.pdef.to_unit(min(max(cp.pdef.nominal, cp.pdef.lower), cp.pdef.upper))
                   for cp in params])
    nominal = [ctx.signals(i, base) for i in range(len(runs))]
    for i, sig in enumerate(nominal):
        ctx.refs[i].anchor(sig)
    gap_before = _gaps(ctx, nominal)
    say(f'{len(runs)} runs, {len(params)} parameters, band 0-{f_c:.0f} Hz; model {model_name}: '
        f'worst excess NRMSE {max(g["overall_excess_nrmse"] for g in gap_before.values()):.3f}')
    pool = _Pool(jobs)
    n_eval = [0]
    cache: dict[bytes, np.ndarray] = {}

    def residuals(points: Sequence[np.ndarray]) -> list[np.ndarray]:
        todo = [p for p in points if p.tobytes() not in cache]
        tasks = [(tuple(float(x) for x in p), i, ctx.delay) for p in todo
                 for i in range(len(runs))]
        res = pool.map(_task, tasks)
        n_eval[0] += len(todo)
        for j, p in enumerate(todo):
            cache[p.tobytes()] = np.concatenate(res[j * len(runs):(j + 1) * len(runs)])
        return [cache[p.tobytes()] for p in points]

    try:
        if fit_delay:
            best = None
            for d in range(MAX_DELAY_PERIODS + 1):
                ctx.delay = d
                cache.clear()
                cost = float(np.sum(residuals([u0])[0] ** 2))
                say(f'delay {d} period(s): cost {cost:.4g}')
                if best is None or cost < best[0] - 1e-9:
                    best = (cost, d)
            ctx.delay = best[1]
            cache.clear()

        def fun(u: np.ndarray) -> np.ndarray:
            return residuals([np.clip(u, 0.0, 1.0)])[0]

        def jac(u: np.ndarray, cols: Sequence[int] | None = None) -> np.ndarray:
            u = np.clip(u, 0.0, 1.0)
            cols = range(u.size) if cols is None else cols
            steps = [FD_STEP_U if u[j] + FD_STEP_U <= 1.0 else -FD_STEP_U for j in cols]
            pts = [u]
            for j, h in zip(cols, steps):
                p = u.copy()
                p[j] += h
                pts.append(p)
            res = residuals(pts)
            return np.stack([(res[n + 1] - res[0]) / h for n, h in enumerate(steps)], axis=1)

        it = [0]

        def fun_logged(u: np.ndarray) -> np.ndarray:
            r = fun(u)
            it[0] += 1
            say(f'iteration {it[0]}: cost {float(np.sum(r ** 2)):.4g} '
                f'({n_eval[0]} model evaluations)')
            return r

        def solve(u_start: np.ndarray, free: np.ndarray) -> np.ndarray:
            def full(v: np.ndarray) -> np.ndarray:
                u = u_start.copy()
                u[free] = v
                return u

            sol = optimize.least_squares(
                lambda v: fun_logged(full(v)), u_start[free],
                jac=lambda v: jac(full(v), free), bounds=(0.0, 1.0), method='trf',
                x_scale=1.0, max_nfev=max_nfev, xtol=1e-3, ftol=1e-3)
            return np.clip(full(sol.x), 0.0, 1.0)

        refines = np.array([cp.refines for cp in params], dtype=bool)
        u_best = u0
        if refines.any() and not refines.all():
            u_best = solve(u_best, np.flatnonzero(~refines))
            # the finer law's cost is not convex in its parameter (a bristle of 0 and one
            # of a quarter of its range can lie in different basins): start the joint fit
            # from the best of a scan, the simpler law's optimum among the points
            for j in np.flatnonzero(refines):
                points = [u_best]
                for x in RELEASE_SCAN_U:
                    p = u_best.copy()
                    p[j] = x
                    points.append(p)
                costs = [float(np.sum(r ** 2)) for r in residuals(points)]
                u_best = points[int(np.argmin(costs))]
                say(f'released: {params[j].name}, start '
                    f'{params[j].pdef.from_unit(float(u_best[j])):.4g} {params[j].pdef.unit} '
                    f'(cost {min(costs):.4g}, at the others\' optimum {costs[0]:.4g})')
        u_best = solve(u_best, np.arange(u0.size))
        a_full = jac(u_best)
    finally:
        pool.close()
    plant = ctx.plant(u_best)
    final = [ctx.signals(i, plant) for i in range(len(runs))]
    gap_after = _gaps(ctx, final)
    estimates = _estimates(ctx, u_best, a_full, final)
    values = [e.value for e in estimates]
    overrides = overrides_for(base, params, values)
    if ctx.delay:
        overrides['amplifier.transport_delay_s'] = ctx.delay * runs[0].setup.control_period_s
    run_info = [{'label': r.label, 'experiment': r.experiment, 'source': Path(r.source).name
                 if r.source != 'memory' else 'memory', 'duration_s': float(r.t_s[-1])}
                for r in runs]
    provenance = {'date_utc': _dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds'),
                  'software': _versions(), 'method': 'joint least squares (trf), '
                  'Gauss-Newton uncertainty; sea_diagnosis.calibrate'}
    calibrated = base.with_overrides(overrides)
    judged = list(held_out) or runs
    floor = measure_floor(judged, calibrated, held_out=bool(held_out),
                          f_c_hz=analysis_band_hz(runs + list(held_out), f_c_hz),
                          provenance={'model': f'{model_name} calibrated',
                                      'date_utc': provenance['date_utc'],
                                      'how': 'calibrate: the healthy runs '
                                      + ('held out from the fit' if held_out
                                         else 'it was fitted to (in-sample)')})
    say(f'floor: {floor.text()}')
    training_floor = floor if not held_out else measure_floor(
        runs, calibrated, held_out=False, f_c_hz=floor.analysis_band_hz,
        provenance={'model': f'{model_name} calibrated', 'date_utc': provenance['date_utc'],
                    'how': 'calibrate: the healthy runs it was fitted to (in-sample)'})
    wall = time.perf_counter() - t0
    say(f'done: worst excess NRMSE '
        f'{max(g["overall_excess_nrmse"] for g in gap_after.values()):.3f} '
        f'({n_eval[0]} model evaluations, {wall:.0f} s)')
    leakage = (leakage_in_range(runs + list(held_out), base, calibrated)
               if LEAKAGE_KEYS & overrides.keys() else None)
    return CalibratedProfile(model_name, base_values, calibrated, overrides,
                             estimates, ctx.delay, run_info, gap_before, gap_after, f_c,
                             n_eval[0], wall, provenance, floor, training_floor, leakage)


def _gaps(ctx: _Ctx, sims: Sequence[Mapping[str, np.ndarray]]) -> dict[str, dict]:
    out = {}
    for i, sig in enumerate(sims):
        comp = ctx.refs[i].compare(sig, OBJECTIVE_WEIGHTS)
        out[ctx.runs[i].label] = {
            'overall_excess_nrmse': math.sqrt(comp.excess_cost),
            'load_cell_excess_nrmse': comp.gaps['load_cell_torque_nm'].excess_nrmse,
            'signals_excess_nrmse': {s: g.excess_nrmse for s, g in comp.gaps.items()}}
    return out


def _estimates(ctx: _Ctx, u: np.ndarray, a_full: np.ndarray,
               sims: Sequence[Mapping[str, np.ndarray]]) -> list[CalEstimate]:
    """Values and one-sigma intervals from the Gauss-Newton covariance (module docstring)."""
    sizes = [ctx.residual(i, s).size for i, s in enumerate(sims)]
    info = np.zeros((u.size, u.size))
    start = 0
    for i, sig in enumerate(sims):
        r = ctx.residual(i, sig)
        a = a_full[start:start + sizes[i]]
        start += sizes[i]
        cost = max(float(np.sum(r ** 2)), 1e-30)
        info += ctx.n_eff(i, sig) / cost * (a.T @ a)
    absent = np.array([cp.pdef.lower == 0.0 and u[j] <= 1e-3
                       for j, cp in enumerate(ctx.params)], dtype=bool)
    at_bound = ~absent & ((u <= 1e-3) | (u >= 1.0 - 1e-3))
    cov, undetermined = gauss_newton_covariance(info, held=absent | at_bound)
    out = []
    for j, cp in enumerate(ctx.params):
        d = cp.pdef
        s = math.sqrt(max(cov[j, j], 0.0))
        if undetermined[j] or s >= 1.0:
            lo = hi = None
        else:
            lo, hi = _from_unit_open(d, u[j] - s), _from_unit_open(d, u[j] + s)
        out.append(CalEstimate(d.name, d.unit, float(d.from_unit(u[j])), lo, hi,
                               bool(at_bound[j]), absent=bool(absent[j]), lower=d.lower,
                               upper=d.upper))
    return out


def gauss_newton_covariance(info: np.ndarray, held: np.ndarray | None = None,
                            rcond: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Covariance from an information matrix, and which parameters it does not determine.

    Scale-free: the matrix is taken in correlation form (each parameter by the square root
    of its own information) before its small eigenvalues are dropped, so a parameter whose
    residual moves enormously (a stiff bristle switched on by the difference step) cannot
    make every other direction look singular.  A direction is dropped when its eigenvalue
    is below ``rcond`` of the largest; a parameter with a share above 0.3 in a dropped
    direction, or with no information at all, is undetermined.

    ``held``: parameters on a bound (an active constraint).  The others' covariance is
    conditional on them (their rows and columns left out); a held parameter gets its own
    conditional variance ``1 / I_jj``.
    """
    n = info.shape[0]
    held = np.zeros(n, bool) if held is None else np.asarray(held, bool)
    cov = np.zeros((n, n))
    diag = np.diag(info).astype(float)
    undetermined = ~(diag > 0.0) | ~np.isfinite(diag)
    free = np.flatnonzero(~held & ~undetermined)
    if free.size:
        scale = 1.0 / np.sqrt(diag[free])
        corr = info[np.ix_(free, free)] * np.outer(scale, scale)
        w, v = np.linalg.eigh(0.5 * (corr + corr.T))
        keep = w > rcond * max(float(np.max(w)), 1e-300)
        inv = (v[:, keep] / w[keep]) @ v[:, keep].T
        cov[np.ix_(free, free)] = inv * np.outer(scale, scale)
        if np.any(~keep):
            undetermined[free] |= np.abs(v[:, ~keep]).max(axis=1) > 0.3
    for j in np.flatnonzero(held & ~undetermined):
        cov[j, j] = 1.0 / diag[j]
    return cov, undetermined


def _from_unit_open(d: ParamDef, u: float) -> float:
    """:meth:`ParamDef.from_unit` without the clip to the bounds (an interval may reach past
    a bound)."""
    if d.scale == 'log':
        return math.exp(math.log(d.lower) + u * (math.log(d.upper) - math.log(d.lower)))
    return d.lower + u * (d.upper - d.lower)
