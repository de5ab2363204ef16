"""Thesis figures of the experiments (chapter 6), reproduced offline on the simulated bench.

Each ``fig_*`` function runs the offline experiment(s) it needs (through
:func:`sea_experiments.offline.run_plan`, parameters in :data:`RUN_PARAMETERS` and the
``runs`` of its result) on one plant profile and returns the numbers as a
:class:`FigureValue`.  Runs are cached in a :class:`FigureSession`, so figures that
share an experiment run it once.  ``docs/thesis-comparison.md`` ("Experiments") sets the
values beside the thesis's; the physics-fixed ones are pinned by
``test/test_thesis_figures.py``.

``ros2 run sea_bench thesis_figures [--profile P ...] [--quick]`` (or
``python -m sea_bench.cli.thesis_figures``) prints them as a Markdown table (default:
the profiles thesis_sim, thesis_bench and as_built).

Conventions
-----------
* Output torque = the load-cell torque (the thesis's "true torque placed on the fixed
  world"); the spring estimate (rotation sensor x stiffness) is reported beside it where
  the thesis compares both.
* Line gain = fundamental of the output / fundamental of the *commanded* input (the
  closed-loop reference, or the open-loop ``U`` of eq. 6.8 at the pump shaft), from
  :func:`sea_analysis.analyze_stepped_sine`; open loop also against the
  input the driver actually applied (after its 12 A clip).
* Bandwidth verdicts are the library's (:func:`sea_analysis.requirements.verdict_bandwidth`
  on the load-cell lines, drive saturation from the applied motor torque against the
  driver's limit); :func:`classic_verdict` gives the old reading (first -3 dB crossing)
  beside them.
* A line *responds* when its load-cell fundamental is at least
  :data:`RESPONSE_THRESHOLD_NM` (about the bench's rotation-sensor resolution, and what
  the thesis could tell from its time plots); a closed-loop output is *negligible* below
  :data:`NEGLIGIBLE_GAIN_DB`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sea_analysis import (
    BandwidthCriteria,
    analyze_stepped_sine,
    at_drive_limit,
    step_response_metrics,
)
from sea_analysis.playback.stepped import drive_limit_nm
from sea_analysis.requirements import (
    LARGE_FORCE_BANDWIDTH_HZ,
    PASS,
    SMALL_FORCE_BANDWIDTH_HZ,
    Verdict,
    verdict_bandwidth,
)
from sea_analysis.stepped_sine import SteppedSineResult
from sea_bag.run_record import RunRecord
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_experiments.offline import run_plan
from sea_hw_driver.core import DRIVER_SCHEMA
from sea_plant_sim.figures import (
    natural_frequency_analytic,
    output_per_amp_nm,
    static_holding_current,
)
from sea_plant_sim.params import PlantParams

__all__ = [
    'FIGURES', 'NEGLIGIBLE_GAIN_DB', 'PROFILES', 'RESPONSE_THRESHOLD_NM', 'RUN_PARAMETERS',
    'THESIS_LIKE_DAMPING', 'UNLIMITED_DRIVER', 'UNLIMITED_PLANT', 'UNPROTECTED_DRIVER',
    'CalibrationFigures', 'FigureSession', 'FigureSpec', 'FigureValue', 'RunSpec', 'Sweep',
    'SweepLine', 'analyze_calibration', 'analyze_sweep', 'classic_verdict', 'figure_table',
    'first_below', 'last_downward_crossing', 'run_specs', 'static_output_ratio',
    'sweep_verdict',
]

PROFILES = ('thesis_sim', 'thesis_bench', 'as_built')
RESPONSE_THRESHOLD_NM = 1.0
"""Load-cell fundamental (N·m) from which a line counts as responding."""
NEGLIGIBLE_GAIN_DB = -20.0
"""Closed-loop gain below which the output counts as negligible (10 % of the reference)."""
UNPROTECTED_DRIVER = {'spring_torque_limit_nm': 500.0}
"""Driver override that lifts the 85 N·m spring-torque cut-off (unprotected physics)."""
MIN_SNR_DB = 6.0
"""Lines whose load-cell SNR (fundamental over the rest) is below this have no usable phase."""
UNLIMITED_PLANT = {'amplifier.current_limit_a': 100.0, 'sensors.current_monitor_v_per_a': 0.1}
"""Diagnostic: the amplifier's 12 A limit lifted (the monitor scaled to stay in its 10 V)."""
UNLIMITED_DRIVER = {'setpoint_limit_v': 100.0, 'pressure_limit_pa': 1.0e8}
"""Diagnostic: the driver's 10 V set-point clip (12 A) and 40 bar cut-off lifted."""
THESIS_LIKE_DAMPING = 210.0
"""Diagnostic vane damping, N·m·s/rad: the first-order corner that the thesis's open-loop
phase implies (−67° at 2.5 rad/s: k / B = 2.5 / tan 67° = 1.06 rad/s, B = 225 / 1.06)."""
CURRENT_LIMITED_FRACTION = 0.98
"""A sample is current-limited when |i| reaches this fraction of the amplifier limit."""


# ---------------------------------------------------------------------------- runs
@dataclass(frozen=True)
class RunSpec:
    """One offline run: experiment, its parameters, controller and driver overrides."""

    experiment: str
    params: tuple[tuple[str, Any], ...] = ()
    controller: tuple[tuple[str, Any], ...] = ()
    driver: tuple[tuple[str, Any], ...] = ()
    plant: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def make(cls, experiment: str, params: Mapping[str, Any] | None = None,
             controller: Mapping[str, Any] | None = None,
             driver: Mapping[str, Any] | None = None,
             plant: Mapping[str, Any] | None = None) -> RunSpec:
        """Build a spec from mappings (sorted, hashable)."""
        def items(m: Mapping[str, Any] | None) -> tuple[tuple[str, Any], ...]:
            return tuple(sorted((m or {}).items()))
        return cls(experiment, items(params), items(controller), items(driver), items(plant))

    def describe(self) -> str:
        """The run as ``run_experiment`` arguments (driver overrides: ``run_plan`` only)."""
        def value(v: Any) -> str:
            return format(v, 'g') if isinstance(v, (int, float)) and not isinstance(v, bool) \
                else str(v)
        parts = [self.experiment]
        parts += [f'--set {k}={value(v)}' for k, v in self.params]
        parts += [f'--controller-set {k}={value(v)}' for k, v in self.controller]
        parts += [f'--plant-set {k}={value(v)}' for k, v in self.plant]
        if self.driver:
            parts.append('[driver_overrides '
                         + ', '.join(f'{k}={value(v)}' for k, v in self.driver) + ']')
        return ' '.join(parts)


def run_specs(quick: bool = False) -> dict[str, RunSpec]:
    """The runs behind the figures (``quick``: shorter variants of the same signals).

    * ``calibration``: the thesis's signal, sudden 5 N·m steps every 10 s to 75 N·m
      (``ramp_s = 0``), no unload ramp; PI P = 1.3, I = 0.3, load cell fed back.
    * ``calibration_ramped``: the same with the default 0.5 s raised-cosine ramps.
    * ``calibration_p_only``: sudden steps, proportional only (P = 1.1, I = 0).
    * ``open_loop``: the nine sines 2-18 Hz, U = 24/f N·m at the pump shaft, with the
      driver's spring-torque cut-off lifted to 500 N·m (unprotected physics).
    * ``open_loop_protected``: the same with the default driver (85 N·m cut-off); run only
      when the unprotected run exceeds 85 N·m.
    * ``large_force`` / ``small_force``: eq. 6.9 lengths with n = 15 cycles and no settling
      allowance (the thesis's simulation lengths: 15 s at 1 Hz, 7.5 s at 2 Hz).
    * ``large_force_linear``: 1-12 Hz at a tenth of the amplitude law (A_m = 2.4 N·m·Hz).
    * ``large_force_unlimited`` (diagnostic): ``large_force`` with the 12 A drive limit
      lifted to :data:`UNLIMITED_PLANT` / :data:`UNLIMITED_DRIVER`.
    * ``large_force_thesis_like`` (diagnostic): the same plus :data:`THESIS_LIKE_DAMPING`
      of viscous friction at the vane.
    """
    cal = {'ramp_s': 0.0, 'unload_s': 0.0}
    ol: dict[str, Any] = {'amplitude_law_nm_hz': 24.0}  # the thesis's (default: 5)
    sweep: dict[str, Any] = {'n_cycles': 15, 'settling_s': 0.0}
    if quick:
        cal['step_interval_s'] = 4.0
        ol = {**ol, 'sine_duration_s': 3.0, 'rest_s': 1.0}
        sweep = {'n_cycles': 6, 'settling_s': 0.0, 'rest_s': 1.0}
    return {
        'calibration': RunSpec.make('spring_calibration', cal),
        'calibration_ramped': RunSpec.make('spring_calibration', {**cal, 'ramp_s': 0.5}),
        'calibration_p_only': RunSpec.make('spring_calibration', cal,
                                           {'kp': 1.1, 'ki_per_s': 0.0}),
        'open_loop': RunSpec.make('open_loop_sines', ol, driver=UNPROTECTED_DRIVER),
        'open_loop_protected': RunSpec.make('open_loop_sines', ol),
        'large_force': RunSpec.make('large_force_bandwidth', sweep),
        'large_force_linear': RunSpec.make('large_force_bandwidth', {
            **sweep, 'amplitude_law_nm_hz': 2.4, 'n_sines': 12}),
        'small_force': RunSpec.make('small_force_bandwidth', sweep),
        'large_force_unlimited': RunSpec.make('large_force_bandwidth', sweep,
                                              driver=UNLIMITED_DRIVER, plant=UNLIMITED_PLANT),
        'large_force_thesis_like': RunSpec.make(
            'large_force_bandwidth', sweep, driver=UNLIMITED_DRIVER,
            plant={**UNLIMITED_PLANT,
                   'actuator.friction.viscous_nm_s_per_rad': THESIS_LIKE_DAMPING}),
    }


RUN_PARAMETERS = run_specs(quick=False)
"""The full-length runs (see :func:`run_specs`)."""


# ---------------------------------------------------------------------------- analysis
@dataclass(frozen=True)
class SweepLine:
    """One stepped-sine line (amplitudes are fundamentals, N·m)."""

    frequency_hz: float
    input_nm: float
    applied_nm: float
    load_cell_nm: float
    spring_nm: float
    gain_db: float
    phase_deg: float
    spring_gain_db: float
    snr_db: float
    applied_gain: float
    current_limited_pct: float
    """Share of the whole line with the plant's motor current at the amplifier limit, %."""
    peak_spring_nm: float
    peak_current_a: float


@dataclass(frozen=True)
class Sweep:
    """Figures of a stepped-sine run (open or closed loop)."""

    spec: RunSpec
    status: str
    reason: str
    lines: tuple[SweepLine, ...]
    phase_unwrapped_deg: np.ndarray
    peak_spring_nm: float
    peak_pressure_pa: float
    end_s: float
    result: SteppedSineResult | None = None
    """The library's analysis (load cell, spring as output 2; drive saturation per line)."""

    def line(self, frequency_hz: float) -> SweepLine | None:
        """The line at ``frequency_hz`` (None when it is not in the record)."""
        for ln in self.lines:
            if abs(ln.frequency_hz - frequency_hz) < 1e-9:
                return ln
        return None

    def gains_db(self) -> tuple[np.ndarray, np.ndarray]:
        """(frequencies, load-cell gains in dB) of all lines."""
        return (np.array([ln.frequency_hz for ln in self.lines]),
                np.array([ln.gain_db for ln in self.lines]))

    def responding_hz(self, threshold_nm: float = RESPONSE_THRESHOLD_NM) -> list[float]:
        """Lines whose load-cell fundamental reaches ``threshold_nm``."""
        return [ln.frequency_hz for ln in self.lines if ln.load_cell_nm >= threshold_nm]


def _log_cross(f_a: float, f_b: float, g_a: float, g_b: float, level: float) -> float:
    frac = (level - g_a) / (g_b - g_a)
    return float(10 ** (math.log10(f_a) + frac * (math.log10(f_b) - math.log10(f_a))))


def first_below(freqs: np.ndarray, gains_db: np.ndarray, level_db: float) -> float | None:
    """First frequency where the gain falls below ``level_db`` (log-interpolated)."""
    below = np.nonzero(gains_db < level_db)[0]
    if below.size == 0:
        return None
    i = int(below[0])
    if i == 0:
        return float(freqs[0])
    return _log_cross(freqs[i - 1], freqs[i], gains_db[i - 1], gains_db[i], level_db)


def last_downward_crossing(freqs: np.ndarray, gains_db: np.ndarray,
                           level_db: float = 0.0) -> float | None:
    """Highest frequency where the gain crosses ``level_db`` downwards (None if never)."""
    idx = [i for i in range(len(freqs) - 1)
           if gains_db[i] >= level_db > gains_db[i + 1]]
    if not idx:
        return None
    i = idx[-1]
    return _log_cross(freqs[i], freqs[i + 1], gains_db[i], gains_db[i + 1], level_db)


def analyze_sweep(record: RunRecord, plan: Any, plant: PlantParams, spec: RunSpec) -> Sweep:
    """Per-line gains of a stepped-sine record (lines cut short by an abort are left out)."""
    t = record.t_s
    end_s = float(t[-1]) if len(t) else 0.0
    open_loop = plan.control == 'open_loop'
    if open_loop:
        commanded = plan.pump_torque_nm(t)
        applied = record['motor_torque_nm'] * plan.gear_ratio
    else:
        commanded = applied = record['reference_nm']
    covered_s = end_s + record.control_period_s + 1e-9   # the last sample's period
    segs = [(s.start_s, s.end_s, float(s.meta['frequency_hz']))
            for s in plan.measure_segments() if s.kind == 'sine' and s.end_s <= covered_s]
    load_cell, spring = record['load_cell_torque_nm'], record['spring_torque_nm']
    current = np.abs(record['motor_current_a'])
    i_lim = plant['amplifier.current_limit_a']
    lines: list[SweepLine] = []
    # The driver's clip, as the report sees it: applied motor torque at the driver's limit.
    at_limit = at_drive_limit(record['motor_torque_nm'], record['motor_command_nm'],
                              drive_limit_nm(record.metadata))
    res = None
    if segs:
        res = analyze_stepped_sine(t, commanded, load_cell, segs, y2=spring, at_limit=at_limit)
        res_applied = (analyze_stepped_sine(t, applied, load_cell, segs) if open_loop
                       else res)
        for (start, stop, f), ln, la in zip(segs, res.lines, res_applied.lines):
            sl = slice(*np.searchsorted(t, [start, stop]))
            lines.append(SweepLine(
                frequency_hz=f, input_nm=ln.input_amplitude, applied_nm=la.input_amplitude,
                load_cell_nm=ln.output_amplitude, spring_nm=float(ln.output2_amplitude or 0.0),
                gain_db=ln.gain_db, phase_deg=ln.phase_deg,
                spring_gain_db=float(ln.gain2_db) if ln.gain2_db is not None else -np.inf,
                snr_db=ln.snr_output_db, applied_gain=la.gain,
                current_limited_pct=100.0 * float(np.mean(
                    current[sl] >= CURRENT_LIMITED_FRACTION * i_lim)),
                peak_spring_nm=float(np.max(np.abs(spring[sl]))),
                peak_current_a=float(np.max(current[sl]))))
    phases = np.array([ln.phase_deg for ln in lines])
    unwrapped = np.degrees(np.unwrap(np.radians(phases))) if lines else phases
    return Sweep(spec=spec, status=record.status, reason=record.reason, lines=tuple(lines),
                 phase_unwrapped_deg=unwrapped,
                 peak_spring_nm=float(np.nanmax(np.abs(spring))) if len(t) else 0.0,
                 peak_pressure_pa=float(np.nanmax(record['pressure_a_pa'])) if len(t) else 0.0,
                 end_s=end_s, result=res)


@dataclass(frozen=True)
class CalibrationFigures:
    """Figures of a spring-calibration staircase (load-cell torque, N·m)."""

    spec: RunSpec
    status: str
    reason: str
    levels_nm: np.ndarray
    settled_nm: np.ndarray
    errors_nm: np.ndarray
    overshoot_nm: np.ndarray
    peak_pressure_a_pa: float
    holding_dp_pa: float
    holding_current_a: float
    peak_current_a: float
    peak_spring_nm: float

    @property
    def end_value_nm(self) -> float:
        """Settled load-cell torque of the last step."""
        return float(self.settled_nm[-1])

    @property
    def growth_nm_per_step(self) -> float:
        """Least-squares slope of the steady-state error over steps 2..N, N·m per step."""
        k = np.arange(len(self.errors_nm))
        return float(np.polyfit(k[1:], self.errors_nm[1:], 1)[0])


def analyze_calibration(record: RunRecord, plan: Any, spec: RunSpec) -> CalibrationFigures:
    """Settled values (mean of the last 20 % of each step), errors, peaks, holding point."""
    t = record.t_s
    covered_s = float(t[-1]) + record.control_period_s + 1e-9   # the last sample's period
    steps = [s for s in plan.measure_segments() if s.kind == 'step' and s.end_s <= covered_s]
    if not steps:
        raise ValueError(f'{spec.describe()}: the run ended before the first calibration '
                         f'step was complete ({record.status}: {record.reason})')
    sel = t < steps[-1].end_s
    lc = record['load_cell_torque_nm']
    metrics = step_response_metrics(t[sel], lc[sel], [s.start_s for s in steps],
                                    [float(s.meta['level_nm']) for s in steps],
                                    initial_output=0.0)
    last = steps[-1]
    hold = (t >= last.end_s - 0.2 * (last.end_s - last.start_s)) & sel
    levels = np.array([m.level for m in metrics])
    return CalibrationFigures(
        spec=spec, status=record.status, reason=record.reason, levels_nm=levels,
        settled_nm=np.array([m.settled_value for m in metrics]),
        errors_nm=np.array([m.steady_state_error for m in metrics]),
        overshoot_nm=np.array([m.peak_value - m.settled_value for m in metrics]),
        peak_pressure_a_pa=float(np.max(record['pressure_a_pa'][sel])),
        holding_dp_pa=float(np.mean(record['pressure_a_pa'][hold]
                                    - record['pressure_b_pa'][hold])),
        holding_current_a=float(np.mean(record['motor_current_a'][hold])),
        peak_current_a=float(np.max(np.abs(record['motor_current_a'][sel]))),
        peak_spring_nm=float(np.max(np.abs(record['spring_torque_nm'][sel]))))


def static_output_ratio(plant: PlantParams) -> float:
    """Static output torque per pump-shaft N·m, ``r D_p / (D_p + k_tp)`` (R)."""
    v = plant.values
    return output_per_amp_nm(plant) / (v['gearbox.ratio'] * plant.torque_constant_nm_per_a
                                       * v['gearbox.efficiency'])


# ---------------------------------------------------------------------------- session
class FigureSession:
    """Runs and caches the offline experiments behind the figures.

    Parameters
    ----------
    quick
        Use the shorter variants of :func:`run_specs`.
    progress
        Called with a line of text before each run.
    """

    def __init__(self, quick: bool = False,
                 progress: Callable[[str], None] | None = None) -> None:
        self.quick = quick
        self.specs = run_specs(quick)
        self.progress = progress
        self.wall_s: dict[tuple[str, RunSpec], float] = {}
        self._records: dict[tuple[str, RunSpec], tuple[RunRecord, Any, PlantParams]] = {}
        self._cache: dict[tuple[str, str, RunSpec], Any] = {}

    def plant(self, profile: str, spec: RunSpec | None = None) -> PlantParams:
        """Plant parameters of ``profile`` for the run ``spec`` (default: calibration)."""
        spec = spec or self.specs['calibration']
        plan = build_plan(spec.experiment, dict(spec.params))
        return bench.bench_plant(profile, plan, dict(spec.plant))

    def record(self, profile: str, spec: RunSpec) -> tuple[RunRecord, Any, PlantParams]:
        """(record, plan, plant) of ``spec`` on ``profile``, run once."""
        key = (profile, spec)
        if key not in self._records:
            plan = build_plan(spec.experiment, dict(spec.params))
            plant = bench.bench_plant(profile, plan, dict(spec.plant))
            if self.progress is not None:
                self.progress(f'[{profile}] {spec.describe()}: {plan.duration_s:.0f} s')
            t0 = time.perf_counter()
            rec = run_plan(plan, plant, controller_overrides=dict(spec.controller),
                           driver_overrides=dict(spec.driver))
            self.wall_s[key] = time.perf_counter() - t0
            self._records[key] = (rec, plan, plant)
        return self._records[key]

    def sweep(self, profile: str, name: str) -> Sweep:
        """Stepped-sine figures of the run ``name`` of :func:`run_specs`."""
        spec = self.specs[name]
        key = ('sweep', profile, spec)
        if key not in self._cache:
            rec, plan, plant = self.record(profile, spec)
            self._cache[key] = analyze_sweep(rec, plan, plant, spec)
        return self._cache[key]

    def calibration(self, profile: str, name: str = 'calibration') -> CalibrationFigures:
        """Calibration figures of the run ``name`` of :func:`run_specs`."""
        spec = self.specs[name]
        key = ('calibration', profile, spec)
        if key not in self._cache:
            rec, plan, _ = self.record(profile, spec)
            self._cache[key] = analyze_calibration(rec, plan, spec)
        return self._cache[key]


# ---------------------------------------------------------------------------- figures
@dataclass(frozen=True)
class FigureValue:
    """One figure on one profile: headline value, a table cell, details, runs used."""

    value: float | None
    unit: str
    text: str
    details: dict[str, Any] = field(default_factory=dict)
    runs: tuple[str, ...] = ()


def _f(x: float | None, fmt: str = '.3g', unit: str = '') -> str:
    if x is None or not np.isfinite(x):
        return '—' if x is None else ('−∞' if x < 0 else '∞')
    s = format(x, fmt).replace('-', '−')
    return f'{s} {unit}'.strip()


def _md(text: str) -> str:
    """Text for a Markdown table cell (``|`` escaped)."""
    return text.replace('|', '\\|')


def _hz_list(freqs: list[float]) -> str:
    return ', '.join(f'{f:g}' for f in freqs) + ' Hz' if freqs else 'none'


def fig_calibration_end_value(s: FigureSession, profile: str) -> FigureValue:
    """Settled load-cell torque of the 75 N·m step (thesis 71.67 N·m)."""
    c = s.calibration(profile)
    r = s.calibration(profile, 'calibration_ramped')
    return FigureValue(c.end_value_nm, 'N·m',
                       f'{c.end_value_nm:.2f} N·m (0.5 s ramps: {r.end_value_nm:.2f})',
                       {'sudden': c.end_value_nm, 'ramped': r.end_value_nm},
                       (c.spec.describe(), r.spec.describe()))


def fig_calibration_error_growth(s: FigureSession, profile: str) -> FigureValue:
    """First-step error and the error growth per step (thesis 0.38 N·m, 0.22 N·m/step)."""
    c = s.calibration(profile)
    return FigureValue(c.growth_nm_per_step, 'N·m/step',
                       f'first {c.errors_nm[0]:.3f} N·m; {_f(c.growth_nm_per_step, "+.3f")} '
                       'N·m per step',
                       {'errors_nm': c.errors_nm.tolist()}, (c.spec.describe(),))


def fig_calibration_p_only(s: FigureSession, profile: str) -> FigureValue:
    """The staircase with a proportional loop (P = 1.1, I = 0): end value, first error,
    growth, against ``step / (1 + kp R)`` per step."""
    c = s.calibration(profile, 'calibration_p_only')
    kp = _kp(c.spec)
    big_r = static_output_ratio(s.plant(profile))
    step = float(c.levels_nm[1] - c.levels_nm[0])
    predicted = step / (1.0 + kp * big_r)
    return FigureValue(c.end_value_nm, 'N·m',
                       f'end {c.end_value_nm:.2f} N·m; first {c.errors_nm[0]:.2f}; '
                       f'{_f(c.growth_nm_per_step, "+.3f")} per step (5/(1+P R) = '
                       f'{predicted:.3f})',
                       {'growth_predicted_nm': predicted, 'R': big_r,
                        'errors_nm': c.errors_nm.tolist()}, (c.spec.describe(),))


def fig_calibration_peak_pressure(s: FigureSession, profile: str) -> FigureValue:
    """Peak line-A pressure in the calibration (thesis about 21 bar)."""
    c = s.calibration(profile)
    r = s.calibration(profile, 'calibration_ramped')
    plant = s.plant(profile)
    dp_static = 75.0 / plant['actuator.displacement_m3_per_rad']
    return FigureValue(c.peak_pressure_a_pa, 'Pa',
                       f'{c.peak_pressure_a_pa / 1e5:.1f} bar abs '
                       f'({(c.peak_pressure_a_pa - 101325.0) / 1e5:.1f} gauge; ramps '
                       f'{r.peak_pressure_a_pa / 1e5:.1f} abs); Δp held '
                       f'{c.holding_dp_pa / 1e5:.2f} bar (75/D_a = {dp_static / 1e5:.2f})',
                       {'peak_ramped_pa': r.peak_pressure_a_pa, 'holding_dp_pa': c.holding_dp_pa,
                        'dp_static_pa': dp_static}, (c.spec.describe(), r.spec.describe()))


def fig_calibration_peak_current(s: FigureSession, profile: str) -> FigureValue:
    """Peak motor current in the calibration (thesis below 11 A) and the holding current."""
    c = s.calibration(profile)
    r = s.calibration(profile, 'calibration_ramped')
    hold = static_holding_current(s.plant(profile), 75.0)['current_a']
    return FigureValue(c.peak_current_a, 'A',
                       f'{c.peak_current_a:.2f} A (ramps {r.peak_current_a:.2f} A); holding '
                       f'{c.holding_current_a:.2f} A (static balance {hold:.2f} A)',
                       {'peak_ramped_a': r.peak_current_a, 'holding_a': c.holding_current_a,
                        'holding_static_a': hold}, (c.spec.describe(), r.spec.describe()))


def fig_calibration_overshoot(s: FigureSession, profile: str) -> FigureValue:
    """Largest overshoot of the sudden steps and the peak spring torque (bench: the
    overshoot broke the printed spring)."""
    c = s.calibration(profile)
    i = int(np.argmax(c.overshoot_nm))
    return FigureValue(float(c.overshoot_nm[i]), 'N·m',
                       f'{c.overshoot_nm[i]:.1f} N·m over the {c.levels_nm[i]:g} N·m step; '
                       f'peak spring torque {c.peak_spring_nm:.1f} N·m',
                       {'overshoot_nm': c.overshoot_nm.tolist()}, (c.spec.describe(),))


def fig_open_loop_gain_2hz(s: FigureSession, profile: str) -> FigureValue:
    """Open-loop gain at 2 Hz, output torque / commanded U (thesis 3.83)."""
    sw = s.sweep(profile, 'open_loop')
    ln = sw.line(2.0)
    if ln is None:
        return FigureValue(None, '', f'2 Hz line not recorded ({sw.reason})')
    g = 10 ** (ln.gain_db / 20)
    return FigureValue(g, '', f'{g:.2f} (per applied U: {ln.applied_gain:.1f}; U applied '
                       f'{ln.applied_nm:.2f} of {ln.input_nm:.0f} N·m, '
                       f'{ln.current_limited_pct:.0f} % of the line at 12 A)',
                       {'applied_gain': ln.applied_gain, 'applied_nm': ln.applied_nm,
                        'load_cell_nm': ln.load_cell_nm}, (sw.spec.describe(),))


def fig_open_loop_crossover(s: FigureSession, profile: str) -> FigureValue:
    """Open-loop 0 dB crossover, output torque / U (thesis near 8 Hz)."""
    sw = s.sweep(profile, 'open_loop')
    f, g = sw.gains_db()
    fc = last_downward_crossing(f, g)
    text = (f'{fc:.1f} Hz' if fc is not None else
            ('below 0 dB at every line' if np.all(g < 0) else 'above 0 dB at every line'))
    return FigureValue(fc, 'Hz', text, {'gains_db': g.tolist()}, (sw.spec.describe(),))


def fig_open_loop_resonance(s: FigureSession, profile: str) -> FigureValue:
    """Open-loop resonance: line of the highest gain, and the analytic spring mode."""
    sw = s.sweep(profile, 'open_loop')
    f, g = sw.gains_db()
    mode = natural_frequency_analytic(s.plant(profile, sw.spec))['omega_rad_s'] / (2 * math.pi)
    i = int(np.argmax(g))
    where = ('at the lowest line: the peak lies below it' if i == 0
             else f'at {f[i]:g} Hz')
    return FigureValue(mode, 'Hz', f'highest gain {where}; spring mode {mode:.2f} Hz '
                       f'({2 * math.pi * mode:.1f} rad/s)',
                       {'max_gain_hz': float(f[i])}, (sw.spec.describe(),))


def fig_open_loop_phase(s: FigureSession, profile: str) -> FigureValue:
    """Open-loop phase (unwrapped) at the first and the last line that responds or has an
    output SNR of at least 6 dB (thesis −67° → −112°)."""
    sw = s.sweep(profile, 'open_loop')
    keep = [i for i, ln in enumerate(sw.lines)
            if ln.snr_db >= MIN_SNR_DB or ln.load_cell_nm >= RESPONSE_THRESHOLD_NM]
    if not keep:
        return FigureValue(None, 'deg', 'no line responds')
    ph = np.degrees(np.unwrap(np.radians([sw.lines[i].phase_deg for i in keep])))
    return FigureValue(float(ph[0]), 'deg', f'{_f(ph[0], ".0f")}° → {_f(ph[-1], ".0f")}° '
                       f'({sw.lines[keep[0]].frequency_hz:g} → '
                       f'{sw.lines[keep[-1]].frequency_hz:g} Hz)',
                       {'phase_deg': ph.tolist()}, (sw.spec.describe(),))


def fig_open_loop_trip(s: FigureSession, profile: str) -> FigureValue:
    """Peak spring torque of the unprotected open loop and what the default driver does."""
    sw = s.sweep(profile, 'open_loop')
    spec = s.specs['open_loop_protected']
    limit = DRIVER_SCHEMA.resolve({})['spring_torque_limit_nm']
    runs = [sw.spec.describe()]
    if sw.peak_spring_nm > limit:
        rec, _, _ = s.record(profile, spec)
        runs.append(spec.describe())
        trip = f'default driver: {rec.status} at {rec.t_s[-1]:.2f} s ({rec.reason})'
    else:
        trip = f'below the {limit:g} N·m cut-off'
    return FigureValue(sw.peak_spring_nm, 'N·m', f'peak {sw.peak_spring_nm:.0f} N·m; {trip}',
                       {}, tuple(runs))


def fig_open_loop_responding(s: FigureSession, profile: str) -> FigureValue:
    """Open-loop lines whose load-cell torque reaches 1 N·m (bench: only 2 and 4 Hz)."""
    sw = s.sweep(profile, 'open_loop')
    resp = sw.responding_hz()
    amps = ', '.join(f'{ln.load_cell_nm:.2g}' for ln in sw.lines[:4])
    return FigureValue(float(len(resp)), 'lines', f'{_hz_list(resp)} (2–8 Hz: {amps} N·m)',
                       {'responding_hz': resp}, (sw.spec.describe(),))


def fig_open_loop_ratio(s: FigureSession, profile: str) -> FigureValue:
    """2 Hz open-loop output of thesis_sim over this profile's (bench: 13 × lower)."""
    ref = s.sweep('thesis_sim', 'open_loop').line(2.0)
    ln = s.sweep(profile, 'open_loop').line(2.0)
    if ref is None or ln is None or ln.load_cell_nm <= 0:
        return FigureValue(None, '', '—')
    ratio = ref.load_cell_nm / ln.load_cell_nm
    return FigureValue(ratio, '', f'{ratio:.2g} × ({ln.load_cell_nm:.1f} N·m)',
                       {}, (s.specs['open_loop'].describe(),))


def fig_large_force_low_gain(s: FigureSession, profile: str) -> FigureValue:
    """Closed-loop gain at 1 Hz against the static ``P R / (1 + P R)``."""
    sw = s.sweep(profile, 'large_force')
    ln = sw.line(1.0)
    kp = _kp(sw.spec)
    big_r = static_output_ratio(s.plant(profile, sw.spec))
    static_db = 20 * math.log10(kp * big_r / (1 + kp * big_r))
    if ln is None:
        return FigureValue(None, 'dB', '—')
    return FigureValue(ln.gain_db, 'dB', f'{_f(ln.gain_db, "+.2f")} dB, '
                       f'{_f(ln.phase_deg, ".0f")}° (P-only static {_f(static_db, "+.2f")} dB)',
                       {'static_db': static_db}, (sw.spec.describe(),))


def fig_large_force_peak(s: FigureSession, profile: str) -> FigureValue:
    """Highest closed-loop line gain and its frequency (thesis −0.345 dB, no peak), and
    where the analysis places the resonance."""
    sw = s.sweep(profile, 'large_force')
    f, g = sw.gains_db()
    i = int(np.argmax(g))
    res = sw.result.summary.peak_frequency_hz.text('.3g') if sw.result else '—'
    return FigureValue(float(g[i]), 'dB', f'{_f(g[i], "+.2f")} dB at {f[i]:g} Hz; resonance '
                       f'{res}', {'gains_db': g.tolist()}, (sw.spec.describe(),))


def classic_verdict(sw: Sweep, required_hz: float) -> str:
    """The bandwidth verdict as the analysis gave it before the line criteria: PASS when
    the first -3 dB crossing (re 0 dB) of the load-cell gain is at or above ``required_hz``
    (kept only to set the old verdicts beside the new ones)."""
    if sw.result is None:
        return 'NOT MEASURED'
    bw = sw.result.summary.bandwidth_unit_hz
    if bw.value is not None:
        return PASS if bw.value >= required_hz else 'FAIL'
    if bw.status == 'above_range' and bw.bound is not None:
        return PASS if bw.bound >= required_hz else 'NOT MEASURED'
    if bw.status == 'below_range' and bw.bound is not None:
        return 'FAIL' if bw.bound <= required_hz else 'NOT MEASURED'
    return 'NOT MEASURED'


def sweep_verdict(sw: Sweep, kind: str) -> Verdict | None:
    """The library's bandwidth verdict (``'large'`` or ``'small'``) on the load-cell lines."""
    if sw.result is None:
        return None
    return verdict_bandwidth(sw.result, kind, sw.spec.describe())


def _verdict_why(v: Verdict) -> str:
    """The deciding numbers of a verdict, short."""
    sat = [c for c in v.checks if c.saturated]
    bad = [c for c in v.checks if not c.ok and not c.saturated]
    if v.reason == 'saturated':
        return ', '.join(f'{c.frequency_hz:g} Hz {c.saturated_pct:.0f} %' for c in sat) + \
            ' of the steady samples at the drive limit'
    if bad:
        sat_text = (f'{_hz_list([c.frequency_hz for c in sat])} at the drive limit; '
                    if sat else '')
        return sat_text + bad[0].describe(BandwidthCriteria())
    return f'{len(v.checks)} lines up to {v.checks[-1].frequency_hz:g} Hz within the criteria' \
        if v.checks else v.detail


def _verdict_figure(s: FigureSession, profile: str, name: str, kind: str) -> FigureValue:
    sw = s.sweep(profile, name)
    required = LARGE_FORCE_BANDWIDTH_HZ if kind == 'large' else SMALL_FORCE_BANDWIDTH_HZ
    v = sweep_verdict(sw, kind)
    before = classic_verdict(sw, required)
    if v is None:
        return FigureValue(None, 'Hz', '—')
    bw = sw.result.summary.bandwidth_criteria_hz
    classic = sw.result.summary.bandwidth_unit_hz
    return FigureValue(bw.value, 'Hz', f'**{v.label}** ({_md(_verdict_why(v))}); before '
                       f'{before} (-3 dB {classic.text(".3g")}); criteria bandwidth '
                       f'{bw.text(".2g")}',
                       {'status': v.status, 'reason': v.reason, 'before': before,
                        'detail': v.detail}, (sw.spec.describe(),))


def fig_large_force_verdict(s: FigureSession, profile: str) -> FigureValue:
    """Large-force bandwidth verdict (>= 4 Hz) by the line criteria, beside the old one
    (first -3 dB crossing only)."""
    return _verdict_figure(s, profile, 'large_force', 'large')


def fig_small_force_verdict(s: FigureSession, profile: str) -> FigureValue:
    """Small-force bandwidth verdict (>= 12 Hz) by the line criteria, beside the old one."""
    return _verdict_figure(s, profile, 'small_force', 'small')


def _kp(spec: RunSpec) -> float:
    """Proportional gain of a closed-loop run (override, else the plan's)."""
    return float(dict(spec.controller).get(
        'kp', build_plan(spec.experiment, dict(spec.params)).controller.kp))


def _bandwidths(sw: Sweep) -> tuple[float | None, float | None, str]:
    f, g = sw.gains_db()
    bw = first_below(f, g, -3.0)
    fc = last_downward_crossing(f, g)
    text = (f'−3 dB at {_f(bw, ".1f", "Hz")}; 0 dB crossed downwards at '
            f'{_f(fc, ".1f", "Hz") if fc is not None else "— (below 0 dB throughout)"}')
    return bw, fc, text


def fig_large_force_bandwidth(s: FigureSession, profile: str) -> FigureValue:
    """Closed-loop −3 dB bandwidth (re unit gain) and 0 dB crossover (thesis ~6 Hz)."""
    sw = s.sweep(profile, 'large_force')
    bw, fc, text = _bandwidths(sw)
    return FigureValue(bw, 'Hz', text, {'crossover_hz': fc}, (sw.spec.describe(),))


def fig_large_force_saturation(s: FigureSession, profile: str) -> FigureValue:
    """Closed-loop lines in which the motor current reaches the 12 A limit."""
    sw = s.sweep(profile, 'large_force')
    sat = [ln.frequency_hz for ln in sw.lines if ln.current_limited_pct >= 1.0]
    worst = max(sw.lines, key=lambda ln: ln.current_limited_pct)
    return FigureValue(float(len(sat)), 'lines', f'{_hz_list(sat)} (worst {worst.frequency_hz:g} '
                       f'Hz: {worst.current_limited_pct:.0f} % of the samples)',
                       {'saturated_hz': sat}, (sw.spec.describe(),))


def fig_large_force_linear_mode(s: FigureSession, profile: str) -> FigureValue:
    """Closed-loop spring mode at a tenth of the amplitude, against
    ``sqrt(k_eff (1 + P r) / J_eff)``."""
    sw = s.sweep(profile, 'large_force_linear')
    f, g = sw.gains_db()
    i = int(np.argmax(g))
    plant = s.plant(profile, sw.spec)
    nf = natural_frequency_analytic(plant)
    kp = _kp(sw.spec)
    fc = math.sqrt(nf['k_eff_nm_per_rad'] * (1 + kp * plant.hydraulic_ratio)
                   / nf['j_eff_kgm2']) / (2 * math.pi)
    v = sweep_verdict(sw, 'large')
    return FigureValue(float(f[i]), 'Hz', f'peak {_f(g[i], "+.1f")} dB at {f[i]:g} Hz '
                       f'(analytic {fc:.2f} Hz); 1 Hz {_f(g[0], "+.2f")} dB; >= 4 Hz: '
                       f'**{v.label if v else "—"}**',
                       {'analytic_hz': fc, 'peak_db': float(g[i])}, (sw.spec.describe(),))


def _diagnostic(s: FigureSession, profile: str, name: str) -> FigureValue:
    sw = s.sweep(profile, name)
    f, g = sw.gains_db()
    i = int(np.argmax(g))
    bw, fc, _ = _bandwidths(sw)
    i_pk = max(ln.peak_current_a for ln in sw.lines)
    v = sweep_verdict(sw, 'large')
    why = f' ({_md(_verdict_why(v))})' if v and v.status != PASS else ''
    return FigureValue(float(g[i]), 'dB', f'peak {_f(g[i], "+.1f")} dB at {f[i]:g} Hz; −3 dB '
                       f'at {_f(bw, ".1f", "Hz")}; current up to {i_pk:.0f} A; >= 4 Hz: '
                       f'**{v.label if v else "—"}**{why}',
                       {'bandwidth_hz': bw, 'crossover_hz': fc, 'peak_current_a': i_pk},
                       (sw.spec.describe(),))


def fig_large_force_unlimited(s: FigureSession, profile: str) -> FigureValue:
    """Diagnostic: the large-force sweep with the 12 A drive limit lifted."""
    return _diagnostic(s, profile, 'large_force_unlimited')


def fig_large_force_thesis_like(s: FigureSession, profile: str) -> FigureValue:
    """Diagnostic: limit lifted and 210 N·m·s/rad at the vane: the thesis's closed loop."""
    return _diagnostic(s, profile, 'large_force_thesis_like')


def fig_large_force_responding(s: FigureSession, profile: str) -> FigureValue:
    """Closed-loop lines with at least 1 N·m of load-cell torque (bench: up to 6 Hz)."""
    sw = s.sweep(profile, 'large_force')
    resp = sw.responding_hz()
    top = max(resp) if resp else None
    return FigureValue(top, 'Hz', f'{_hz_list(resp)}' if len(resp) < 6 else
                       f'{resp[0]:g}–{top:g} Hz ({len(resp)} lines)',
                       {'responding_hz': resp}, (sw.spec.describe(),))


def fig_large_force_low_bench(s: FigureSession, profile: str) -> FigureValue:
    """Closed loop at 1 and 2 Hz: gains, phase and peak spring torque (bench: 1-2 Hz so
    strong that the spring cracked; a quarter-period lag)."""
    sw = s.sweep(profile, 'large_force')
    a, b = sw.line(1.0), sw.line(2.0)
    if a is None or b is None:
        return FigureValue(None, 'N·m', '—')
    return FigureValue(max(a.peak_spring_nm, b.peak_spring_nm), 'N·m',
                       f'1 Hz {_f(a.gain_db, "+.1f")} dB {_f(a.phase_deg, ".0f")}°, '
                       f'2 Hz {_f(b.gain_db, "+.1f")} dB {_f(b.phase_deg, ".0f")}°; peak '
                       f'{a.peak_spring_nm:.0f} / {b.peak_spring_nm:.0f} N·m',
                       {}, (sw.spec.describe(),))


def fig_small_force_negligible(s: FigureSession, profile: str) -> FigureValue:
    """First small-force line whose gain is below −20 dB (thesis: negligible from 8 Hz)."""
    sw = s.sweep(profile, 'small_force')
    f, g = sw.gains_db()
    below = [float(x) for x, y in zip(f, g) if y < NEGLIGIBLE_GAIN_DB]
    first = below[0] if below else None
    return FigureValue(first, 'Hz', f'from {first:g} Hz' if first is not None
                       else 'never below −20 dB', {'gains_db': g.tolist()},
                       (sw.spec.describe(),))


def fig_small_force_bandwidth(s: FigureSession, profile: str) -> FigureValue:
    """Small-force −3 dB bandwidth and 0 dB crossover (thesis ~6 Hz with the tuned PI)."""
    sw = s.sweep(profile, 'small_force')
    bw, fc, text = _bandwidths(sw)
    return FigureValue(bw, 'Hz', text, {'crossover_hz': fc}, (sw.spec.describe(),))


def fig_small_force_responding(s: FigureSession, profile: str) -> FigureValue:
    """Small-force lines with at least 1 N·m of load-cell torque (bench: only 2 Hz)."""
    sw = s.sweep(profile, 'small_force')
    resp = sw.responding_hz()
    return FigureValue(float(len(resp)), 'lines', _hz_list(resp), {'responding_hz': resp},
                       (sw.spec.describe(),))


def fig_small_force_2hz(s: FigureSession, profile: str) -> FigureValue:
    """Small force at 2 Hz: spring-estimate and load-cell gains (bench −4 dB / −21 dB)."""
    ln = s.sweep(profile, 'small_force').line(2.0)
    if ln is None:
        return FigureValue(None, 'dB', '—')
    return FigureValue(ln.spring_gain_db, 'dB', f'spring {_f(ln.spring_gain_db, "+.1f")} dB, '
                       f'load cell {_f(ln.gain_db, "+.1f")} dB', {'load_cell_db': ln.gain_db},
                       (s.specs['small_force'].describe(),))


@dataclass(frozen=True)
class FigureSpec:
    """A figure: key, title, the thesis's simulation and bench values, its function."""

    key: str
    title: str
    thesis_sim: str
    thesis_bench: str
    compute: Callable[[FigureSession, str], FigureValue]
    profiles: tuple[str, ...] | None = None
    """Profiles the figure is computed for (None: every profile asked for)."""


FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec('cal_end', 'calibration: settled torque at the 75 N·m step', '71.67 N·m',
               '— (spring broke)', fig_calibration_end_value),
    FigureSpec('cal_growth', 'calibration: steady-state error, first step and growth',
               '0.38 N·m; +0.22 N·m per step', '—', fig_calibration_error_growth),
    FigureSpec('cal_p_only', 'calibration with P = 1.1, I = 0 (proportional only)',
               '71.67; 0.38; +0.22 per step', '—', fig_calibration_p_only),
    FigureSpec('cal_pressure', 'calibration: peak line pressure', '≈ 21 bar (2.1e6 Pa)', '—',
               fig_calibration_peak_pressure),
    FigureSpec('cal_current', 'calibration: peak motor current', '< 11 A (rated 12 A)', '—',
               fig_calibration_peak_current),
    FigureSpec('cal_overshoot', 'calibration: largest overshoot (sudden steps)', '—',
               'overshoot broke the spring', fig_calibration_overshoot),
    FigureSpec('ol_gain', 'open loop: gain at 2 Hz (output / U)', '3.83', '—',
               fig_open_loop_gain_2hz),
    FigureSpec('ol_crossover', 'open loop: 0 dB crossover', '≈ 8 Hz (50 rad/s)', '—',
               fig_open_loop_crossover),
    FigureSpec('ol_resonance', 'open loop: resonance', '≈ 2 Hz (12.3 rad/s)', '—',
               fig_open_loop_resonance),
    FigureSpec('ol_phase', 'open loop: phase, first → last line', '−67° → −112°', '—',
               fig_open_loop_phase),
    FigureSpec('ol_trip', 'open loop: peak spring torque, driver cut-off', '—',
               '2 Hz input scaled down (would fracture the spring)', fig_open_loop_trip),
    FigureSpec('ol_responding', 'open loop: lines with ≥ 1 N·m output', 'all nine',
               'only 2 and 4 Hz', fig_open_loop_responding),
    FigureSpec('ol_ratio', 'open loop: 2 Hz output, thesis_sim / profile', '1', '13 ×',
               fig_open_loop_ratio),
    FigureSpec('lf_low', 'large force (P 1.3, I 0.3): gain at 1 Hz', '≈ −0.345 dB', '—',
               fig_large_force_low_gain),
    FigureSpec('lf_peak', 'large force: highest line gain', '−0.345 dB (no peak)',
               'below 0 dB, no spike', fig_large_force_peak),
    FigureSpec('lf_bandwidth', 'large force: bandwidth / crossover',
               'crossover ≈ 6 Hz (first PI ≈ 5 Hz)', 'bend at 4.8 Hz', fig_large_force_bandwidth),
    FigureSpec('lf_saturation', 'large force: lines at the 12 A limit', 'not reported', '—',
               fig_large_force_saturation),
    FigureSpec('lf_verdict', 'large force: bandwidth verdict (>= 4 Hz), now / before',
               'crossover ≈ 6 Hz: meets 4 Hz', 'bend at 4.8 Hz', fig_large_force_verdict),
    FigureSpec('lf_linear', 'closed loop at A_m = 2.4 (1/10): spring mode', '—', '—',
               fig_large_force_linear_mode),
    FigureSpec('lf_unlimited', 'large force, 12 A limit lifted (diagnostic)', '—', '—',
               fig_large_force_unlimited, ('thesis_sim',)),
    FigureSpec('lf_thesis_like', 'large force, limit lifted + 210 N·m·s/rad at the vane '
               '(diagnostic)', '−0.345 dB max, crossover ≈ 6 Hz', '—',
               fig_large_force_thesis_like, ('thesis_sim',)),
    FigureSpec('lf_responding', 'large force: lines with ≥ 1 N·m output', 'all',
               'up to 6 Hz; none above ≈ 7 Hz', fig_large_force_responding),
    FigureSpec('lf_low_bench', 'large force: 1 and 2 Hz', 'slight delay, amplitude slightly low',
               'so strong the spring cracked; quarter-period lag', fig_large_force_low_bench),
    FigureSpec('sf_negligible', 'small force: output below −20 dB', 'negligible from 8 Hz', '—',
               fig_small_force_negligible),
    FigureSpec('sf_bandwidth', 'small force: bandwidth / crossover', 'crossover ≈ 6 Hz (tuned)',
               '≈ 3.2 Hz mode, then steep drop', fig_small_force_bandwidth),
    FigureSpec('sf_verdict', 'small force: bandwidth verdict (>= 12 Hz), now / before',
               'crossover ≈ 6 Hz: misses 12 Hz', 'only 2 Hz responds', fig_small_force_verdict),
    FigureSpec('sf_responding', 'small force: lines with ≥ 1 N·m output', '—',
               'only 2 Hz (small response at 4 Hz)', fig_small_force_responding),
    FigureSpec('sf_2hz', 'small force at 2 Hz: spring estimate / load cell', '—',
               '−4 dB / −21 dB', fig_small_force_2hz),
)


def figure_table(session: FigureSession, profiles: tuple[str, ...] = PROFILES,
                 keys: tuple[str, ...] | None = None) -> tuple[str, dict[str, dict[str, Any]]]:
    """Compute the figures and format them as a Markdown table.

    Returns
    -------
    (markdown, values)
        ``values[key][profile]`` is the :class:`FigureValue`.
    """
    header = ['#', 'figure', 'thesis (simulation)', 'thesis (bench)', *profiles]
    rows = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    values: dict[str, dict[str, Any]] = {}
    for n, spec in enumerate(FIGURES, start=1):
        if keys is not None and spec.key not in keys:
            continue
        values[spec.key] = {p: spec.compute(session, p) for p in profiles
                            if spec.profiles is None or p in spec.profiles}
        cells = [str(n), spec.title, spec.thesis_sim, spec.thesis_bench,
                 *(values[spec.key][p].text if p in values[spec.key] else 'not run'
                   for p in profiles)]
        rows.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(rows), values
