"""Bench against model, sample by sample: band-limited residuals, noise floor, gap figures.

Every comparison is made in the *analysis band* ``0 .. f_c``: both signals pass the same
zero-phase low-pass (4th-order Butterworth, forwards and backwards).  Sensor noise
and quantisation steps spread over the whole 0..fs/2 band while every effect the
diagnosis looks for acts at the excited frequencies and their first harmonics, so the
band keeps the physics and drops most of the noise.  ``f_c`` defaults to three times
the highest excited frequency, at least 20 Hz (below 0.4 fs).

Figures of one signal (``y`` bench, ``m`` model, both band-limited):

* ``nrmse = rms(y - m) / s`` with ``s`` the standard deviation of the bench signal, or
  of the nominal model's when that is larger (a bench that barely moves would make every
  figure explode; fixed at the nominal so that every model is on one scale); MATLAB
  ``compare``'s fit is ``100 (1 - nrmse)`` when ``s = std(y)``;
* ``noise_var``: the bench's sensor-noise variance in the band, from the record's
  settle segment (the bench at rest: everything but noise is constant) scaled by the
  filter's noise bandwidth, or, without a settle segment, from the content above
  ``max(150 Hz, 5 f_c)`` assumed white;
* ``excess = max(0, mse - noise_var) / s^2``: the part of the residual that noise
  cannot explain, normalised; ``sqrt(excess)`` is the *excess NRMSE* (the gap);
* ``n_eff = 2 (sum P)^2 / sum P^2`` over the residual's periodogram ``P``: its
  time-bandwidth product, the number of independent values it holds (2 for a pure
  sine, N for white noise).  It weighs the likelihood in the information criterion and
  the curvature in the parameter uncertainty.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import signal as sp_signal

from .data import BenchRun

__all__ = [
    'CHAIN', 'OBJECTIVE_WEIGHTS', 'PRIMARY', 'SIGNALS', 'BenchReference', 'SignalGap',
    'RunComparison', 'analysis_band_hz', 'band_limit', 'compare_run', 'effective_samples',
    'model_signal', 'excited_frequencies_hz', 'noise_variance',
]

CHAIN: tuple[tuple[str, str, str], ...] = (
    ('motor_command_nm', 'motor command', 'N·m'),
    ('motor_current_a', 'motor current', 'A'),
    ('dp_pa', 'line pressure difference ΔP', 'Pa'),
    ('actuator_angle_rad', 'actuator angle', 'rad'),
    ('spring_torque_nm', 'spring torque (deflection sensor)', 'N·m'),
    ('load_cell_torque_nm', 'load-cell torque', 'N·m'),
)
"""The causal chain, in order: (signal, name, unit)."""

SIGNALS: list[str] = [c[0] for c in CHAIN]
"""The signals every comparison is made on (those of :data:`CHAIN`)."""

OBJECTIVE_WEIGHTS: dict[str, float] = {
    'load_cell_torque_nm': 1.0,
    'spring_torque_nm': 1.0,
    'dp_pa': 0.5,
    'actuator_angle_rad': 0.5,
    'motor_current_a': 0.5,
}
"""Weights of the normalised squared residuals in the fit objective.  The two torques
(what the bench is for, and what the controller sees) count fully; pressure, angle and
current help to tell apart effects that give the same torque."""

PRIMARY = 'load_cell_torque_nm'


def excited_frequencies_hz(run: BenchRun) -> list[float]:
    """Frequencies the plan excites (sine lines and multisine lines), Hz."""
    freqs: list[float] = []
    for seg in run.plan.segments:
        meta = seg.meta
        if seg.kind == 'sine' and 'frequency_hz' in meta:
            freqs.append(float(meta['frequency_hz']))
        elif seg.kind == 'multisine' and 'frequencies_hz' in meta:
            freqs.extend(float(f) for f in meta['frequencies_hz'])
        elif seg.kind == 'noise' and 'band_high_hz' in meta:
            freqs.append(float(meta['band_high_hz']))
    return sorted(set(freqs))


def analysis_band_hz(runs: Sequence[BenchRun], f_c_hz: float | None = None) -> float:
    """Upper edge of the analysis band: 3 x the highest excited line, >= 20 Hz, < 0.4 fs."""
    fs = 1.0 / runs[0].setup.control_period_s
    if f_c_hz is None:
        top = max((max(excited_frequencies_hz(r), default=0.0) for r in runs), default=0.0)
        f_c_hz = max(20.0, 3.0 * top)
    return float(min(f_c_hz, 0.4 * fs))


@functools.lru_cache(maxsize=16)
def _sos(f_c_hz: float, fs_hz: float) -> np.ndarray:
    return sp_signal.butter(4, f_c_hz, fs=fs_hz, output='sos')


@functools.lru_cache(maxsize=16)
def _noise_gain(f_c_hz: float, fs_hz: float) -> float:
    """Variance ratio of white noise through the zero-phase band filter."""
    rng = np.random.default_rng(12345)
    white = rng.standard_normal(1 << 16)
    filtered = sp_signal.sosfiltfilt(_sos(f_c_hz, fs_hz), white)
    return float(np.var(filtered[1000:-1000]) / np.var(white))


def band_limit(x: np.ndarray, f_c_hz: float, fs_hz: float) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass of ``x`` (the analysis band)."""
    if x.size < 30:
        return np.asarray(x, dtype=float)
    return sp_signal.sosfiltfilt(_sos(float(f_c_hz), float(fs_hz)), x)


def noise_variance(run: BenchRun, name: str, f_c_hz: float) -> float:
    """Sensor-noise variance of the bench signal ``name`` inside the analysis band."""
    x = run.signals[name]
    fs = 1.0 / run.setup.control_period_s
    settle = [s for s in run.plan.segments if s.role == 'settle']
    n_settle = int(settle[0].end_s * fs) - 5 if settle and settle[0].start_s == 0.0 else 0
    if n_settle >= 100:
        raw_var = float(np.var(x[5:n_settle]))
        return raw_var * _noise_gain(float(f_c_hz), fs)
    f_hp = min(max(150.0, 5.0 * f_c_hz), 0.45 * fs)
    hp = sp_signal.sosfiltfilt(sp_signal.butter(4, f_hp, btype='high', fs=fs, output='sos'), x)
    # white noise keeps the share (fs/2 - f_hp)/(fs/2) of its power above f_hp
    white_var = float(np.var(hp)) * (fs / 2.0) / (fs / 2.0 - f_hp)
    return white_var * _noise_gain(float(f_c_hz), fs)


def effective_samples(residual: np.ndarray) -> float:
    """Time-bandwidth product of ``residual``: ``2 (sum P)^2 / sum P^2``, in [2, N]."""
    r = residual - np.mean(residual)
    power = np.abs(np.fft.rfft(r)) ** 2
    total = float(np.sum(power))
    if total <= 0.0:
        return float(residual.size)
    return float(np.clip(2.0 * total ** 2 / float(np.sum(power ** 2)), 2.0, residual.size))


@dataclass(frozen=True)
class SignalGap:
    """Bench against model on one signal of one run (band-limited)."""

    signal: str
    nrmse: float
    excess: float
    noise_nrmse: float
    mean_error: float
    bench_std: float
    n_eff: float

    @property
    def excess_nrmse(self) -> float:
        """sqrt(excess): the gap that noise does not explain."""
        return float(np.sqrt(self.excess))

    def to_dict(self) -> dict:
        return {'signal': self.signal, 'nrmse': self.nrmse, 'excess_nrmse': self.excess_nrmse,
                'noise_nrmse': self.noise_nrmse, 'mean_error': self.mean_error,
                'bench_std': self.bench_std, 'n_eff': self.n_eff}


@dataclass(frozen=True)
class RunComparison:
    """All signals of one run; ``cost`` is the weighted normalised MSE."""

    label: str
    gaps: dict[str, SignalGap]
    cost: float
    excess_cost: float

    def to_dict(self) -> dict:
        return {'label': self.label, 'cost': self.cost, 'excess_cost': self.excess_cost,
                'signals': {k: g.to_dict() for k, g in self.gaps.items()}}


class BenchReference:
    """The bench side of one run, band-limited once: filtered signals, variances, noise."""

    def __init__(self, run: BenchRun, f_c_hz: float, signals: Sequence[str]) -> None:
        self.run = run
        self.f_c_hz = float(f_c_hz)
        self.fs_hz = 1.0 / run.setup.control_period_s
        self.names = tuple(signals)
        self.filtered = {s: band_limit(run.signals[s], f_c_hz, self.fs_hz) for s in signals}
        self.bench_var = {s: float(np.var(self.filtered[s])) for s in signals}
        self.noise = {s: noise_variance(run, s, f_c_hz) for s in signals}
        self.var = {s: max(self.bench_var[s], self.noise[s], 1e-30) for s in signals}

    def anchor(self, nominal: Mapping[str, np.ndarray]) -> None:
        """Normalise by ``max(var(bench), var(nominal model))`` from now on.

        A bench that barely moves (13 x less torque, a stuck vane) would otherwise make
        every NRMSE explode; the larger of the two spreads keeps the figures on the scale
        of the signal, and fixing it at the nominal keeps every model on one scale.
        """
        n = self.run.setup.n
        for s in self.names:
            m = model_signal(nominal, s, n)
            var_m = float(np.var(band_limit(m, self.f_c_hz, self.fs_hz)))
            self.var[s] = max(self.bench_var[s], var_m, self.noise[s], 1e-30)

    def compare(self, model: Mapping[str, np.ndarray],
                weights: Mapping[str, float] = OBJECTIVE_WEIGHTS,
                with_n_eff: bool = False) -> RunComparison:
        """Compare the model's signals (same grid, unfiltered) with the bench.

        ``with_n_eff`` also computes the residuals' effective sample counts (else NaN).
        """
        gaps: dict[str, SignalGap] = {}
        cost = excess_cost = wsum = 0.0
        n = self.run.setup.n
        for s in self.names:
            m = band_limit(model_signal(model, s, n), self.f_c_hz, self.fs_hz)
            r = self.filtered[s] - m
            mse = float(np.mean(r * r))
            var = self.var[s]
            excess = max(0.0, mse - self.noise[s]) / var
            ne = effective_samples(r) if with_n_eff else float('nan')
            gaps[s] = SignalGap(s, float(np.sqrt(mse / var)), excess,
                                float(np.sqrt(self.noise[s] / var)), float(np.mean(r)),
                                float(np.sqrt(var)), ne)
            w = weights.get(s, 0.0)
            if w > 0.0:
                cost += w * mse / var
                excess_cost += w * excess
                wsum += w
        return RunComparison(self.run.label, gaps, cost / max(wsum, 1e-30),
                             excess_cost / max(wsum, 1e-30))

    def difference(self, model_a: Mapping[str, np.ndarray], model_b: Mapping[str, np.ndarray],
                   weights: Mapping[str, float] = OBJECTIVE_WEIGHTS) -> float:
        """How far two simulations of this run lie apart, on the excess-NRMSE scale.

        The weighted mean of the band-limited squared differences, each normalised as in
        :meth:`compare` (so an effect that moves a model by this much adds about this much
        excess NRMSE to its gap), square-rooted.  No bench and no noise enter it.
        """
        n = self.run.setup.n
        total = wsum = 0.0
        for s in self.names:
            w = weights.get(s, 0.0)
            if w <= 0.0:
                continue
            d = band_limit(model_signal(model_a, s, n) - model_signal(model_b, s, n),
                           self.f_c_hz, self.fs_hz)
            total += w * float(np.mean(d * d)) / self.var[s]
            wsum += w
        return float(np.sqrt(total / max(wsum, 1e-30)))


def model_signal(model: Mapping[str, np.ndarray], name: str, n: int) -> np.ndarray:
    """Signal ``name`` of a simulation (``dp_pa`` = A - B), first ``n`` samples."""
    if name == 'dp_pa':
        return np.asarray(model['pressure_a_pa'][:n] - model['pressure_b_pa'][:n], dtype=float)
    return np.asarray(model[name][:n], dtype=float)


def compare_run(run: BenchRun, model: Mapping[str, np.ndarray], f_c_hz: float,
                signals: Sequence[str] | None = None) -> RunComparison:
    """One-off comparison (builds the :class:`BenchReference`)."""
    names = signals or [c[0] for c in CHAIN]
    return BenchReference(run, f_c_hz, names).compare(model, with_n_eff=True)
