"""Waveform building blocks of the experiments (pure numpy, no ROS).

Every ``*_evaluator`` returns a function of absolute time (s, array) for one segment;
:func:`add_staircase` appends a staircase of held, ramped torque levels to a plan (the
spring calibration's and the pressure step-hold's one builder).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .params import check_peak, refuse

if TYPE_CHECKING:
    from .plan import PlanBuilder

__all__ = [
    'MultisineDesign',
    'add_staircase',
    'bandlimited_noise',
    'constant_evaluator',
    'design_multisine',
    'eq69_end_s',
    'interpolating_evaluator',
    'ramp_evaluator',
    'sine_amplitude_nm',
    'sine_evaluator',
    'smoothstep',
    'staircase_levels_nm',
    'whole_cycles',
]

Evaluator = Callable[[np.ndarray], np.ndarray]


def smoothstep(x: np.ndarray) -> np.ndarray:
    """Raised-cosine ramp 0 → 1 over ``x`` in [0, 1] (continuous slope at both ends)."""
    return 0.5 * (1.0 - np.cos(np.pi * np.clip(x, 0.0, 1.0)))


def constant_evaluator(value: float) -> Evaluator:
    """A constant level (N·m or N)."""
    return lambda t: np.full(np.shape(t), float(value))


def ramp_evaluator(start_s: float, duration_s: float, from_value: float,
                   to_value: float) -> Evaluator:
    """Raised-cosine transition from ``from_value`` at ``start_s`` to ``to_value`` after
    ``duration_s`` (held afterwards). ``duration_s = 0`` is a sudden step."""
    if duration_s <= 0.0:
        return constant_evaluator(to_value)
    delta = to_value - from_value
    return lambda t: from_value + delta * smoothstep((np.asarray(t) - start_s) / duration_s)


def staircase_levels_nm(step_nm: float, n_steps: int, down: bool = False) -> list[float]:
    """Levels ``step_nm, 2 step_nm, ..., n_steps step_nm`` (N·m); with ``down`` the same
    levels back down, ending at zero."""
    levels = [k * step_nm for k in range(1, n_steps + 1)]
    if down:
        levels += levels[-2::-1] + [0.0]
    return levels


def add_staircase(plan: PlanBuilder, experiment: str, params: Mapping[str, Any], *,
                  hold_param: str, segment: str, index_key: str, down: bool = False) -> float:
    """Append a staircase of held torque levels to ``plan`` and return the last level.

    The levels are :func:`staircase_levels_nm` of ``params['step_nm']`` and
    ``params['n_steps']``; each is a ``step``/``measure`` segment named
    ``f'{segment}_{k:02d}'`` of ``params[hold_param]`` seconds (ramp included), its
    reference a raised-cosine ramp of ``params['ramp_s']`` from the previous level
    (:func:`ramp_evaluator`).  Segment metadata: ``index_key`` (k from 1), ``level_nm``,
    ``previous_nm``, ``ramp_s``, with ``down`` also ``direction`` (``up``/``down``), and
    ``settled_from_s`` (the end of the ramp).

    Refuses (``ExperimentParameterError`` of ``experiment``) a top level above the bench's
    peak torque (parameter ``n_steps``) and a ramp not shorter than the hold (``ramp_s``).
    """
    step_nm, n_steps = params['step_nm'], params['n_steps']
    hold_s, ramp_s = params[hold_param], params['ramp_s']
    check_peak(experiment, 'n_steps', n_steps * step_nm)
    if ramp_s >= hold_s:
        refuse(experiment, 'ramp_s', f'{ramp_s:g} s is not shorter than {hold_param} '
               f'{hold_s:g} s: the level would never be held')
    previous_nm = 0.0
    for k, level_nm in enumerate(staircase_levels_nm(step_nm, n_steps, down), start=1):
        start_s = plan.t_s
        meta: dict[str, Any] = {index_key: k, 'level_nm': level_nm, 'previous_nm': previous_nm,
                                'ramp_s': ramp_s}
        if down:
            meta['direction'] = 'up' if level_nm > previous_nm else 'down'
        meta['settled_from_s'] = start_s + ramp_s
        plan.add(f'{segment}_{k:02d}', hold_s, 'step', 'measure', meta,
                 reference_nm=ramp_evaluator(start_s, ramp_s, previous_nm, level_nm))
        previous_nm = level_nm
    return previous_nm


def sine_evaluator(start_s: float, frequency_hz: float, amplitude_nm: float) -> Evaluator:
    """``amplitude_nm · sin(2π f (t − start_s))``: starts at zero with phase 0."""
    omega = 2.0 * math.pi * frequency_hz
    return lambda t: amplitude_nm * np.sin(omega * (np.asarray(t) - start_s))


def interpolating_evaluator(start_s: float, sample_rate_hz: float,
                            samples: np.ndarray) -> Evaluator:
    """Linear interpolation of ``samples`` taken at ``start_s + k / sample_rate_hz``; the
    record is treated as periodic (the sample after the last is the first)."""
    values = np.append(np.asarray(samples, dtype=float), float(samples[0]))
    grid_s = np.arange(values.size) / sample_rate_hz
    return lambda t: np.interp(np.asarray(t) - start_s, grid_s, values)


def sine_amplitude_nm(amplitude_law_nm_hz: float, frequency_hz: float,
                      cap_nm: float | None = None) -> float:
    """Thesis eq. 6.8 amplitude ``A_m / f`` (equal peak velocity), optionally capped."""
    amplitude = amplitude_law_nm_hz / frequency_hz
    return amplitude if cap_nm is None else min(amplitude, cap_nm)


def whole_cycles(frequency_hz: float, min_duration_s: float) -> tuple[int, float]:
    """Smallest whole number of cycles lasting at least ``min_duration_s``.

    Returns
    -------
    cycles : int
    duration_s : float
        ``cycles / frequency_hz``: a sine that starts at phase 0 ends at phase 0.
    """
    cycles = max(1, int(math.ceil(frequency_hz * min_duration_s - 1e-9)))
    return cycles, cycles / frequency_hz


def eq69_end_s(frequency_hz: float, n_cycles: int, base_frequency_hz: float,
               frequency_step_hz: float, settling_s: float) -> float:
    """End time of one sine of a closed-loop sweep, thesis eq. 6.9, as read here.

    Printed: ``T_end(f) = n/(2 f_base) + 0.5 (n/(f η) + Δt_m)``. As printed ``n/(f η)``
    has units of s², so η is taken relative to the base frequency (``η/f_base``,
    dimensionless, 1 for both of the thesis's sweeps, which start at one step):

    ``T_end(f) = n/(2 f_base) + 0.5 (n f_base/(f η) + Δt_m)``

    i.e. the mean of the time n cycles take at the base frequency and at f, plus half
    the settling time. The sweeps additionally guarantee n cycles after settling.
    """
    return (n_cycles / (2.0 * base_frequency_hz)
            + 0.5 * (n_cycles * base_frequency_hz / (frequency_hz * frequency_step_hz)
                     + settling_s))


def bandlimited_noise(duration_s: float, sample_rate_hz: float, band_low_hz: float,
                      band_high_hz: float, rms: float, seed: int) -> np.ndarray:
    """Gaussian white noise limited to a band, exactly, on a periodic record.

    Complex Gaussian Fourier coefficients on the bins ``k / duration`` inside
    ``[band_low_hz, band_high_hz]`` (DC excluded), zero elsewhere, inverse FFT; scaled to
    the RMS. Reproducible for a seed (numpy PCG64).

    Returns
    -------
    np.ndarray
        ``round(duration_s · sample_rate_hz)`` samples at ``k / sample_rate_hz``.
    """
    count = int(round(duration_s * sample_rate_hz))
    freqs_hz = np.fft.rfftfreq(count, d=1.0 / sample_rate_hz)
    in_band = (freqs_hz >= band_low_hz) & (freqs_hz <= band_high_hz) & (freqs_hz > 0.0)
    if count % 2 == 0:
        in_band[-1] = False  # the Nyquist bin cannot carry a random phase
    n_bins = int(np.count_nonzero(in_band))
    if n_bins == 0:
        raise ValueError('no FFT bin inside the noise band')
    rng = np.random.default_rng(seed)
    spectrum = np.zeros(freqs_hz.size, dtype=complex)
    spectrum[in_band] = rng.standard_normal(n_bins) + 1j * rng.standard_normal(n_bins)
    samples = np.fft.irfft(spectrum, n=count)
    return samples * (rms / np.sqrt(np.mean(samples**2)))


@dataclass(frozen=True)
class MultisineDesign:
    """A periodic multisine ``x(t) = Σ a_i cos(2π f_i t + φ_i)``.

    Attributes
    ----------
    period_s : float
    frequencies_hz, amplitudes, phases_rad : np.ndarray
        Lines (on the grid ``k / period_s``), amplitudes (signal units) and phases.
    crest_factor : float
        Peak over RMS.
    peak : float
        Peak of |x| (evaluated on a grid of at least 64 points per shortest period).
    rms : float
        ``sqrt(Σ a_i² / 2)``.
    """

    period_s: float
    frequencies_hz: np.ndarray
    amplitudes: np.ndarray
    phases_rad: np.ndarray
    crest_factor: float
    peak: float
    rms: float

    def evaluate(self, t_s: np.ndarray) -> np.ndarray:
        """The signal at times ``t_s`` (exact sum of the lines)."""
        t = np.asarray(t_s, dtype=float)
        out = np.zeros(t.shape)
        for f_hz, amp, phase in zip(self.frequencies_hz, self.amplitudes, self.phases_rad,
                                    strict=True):
            out += amp * np.cos(2.0 * np.pi * f_hz * t + phase)
        return out


def _grid_size(max_line: int) -> int:
    return int(2 ** math.ceil(math.log2(max(64 * max_line, 256))))


def _synthesise(lines: np.ndarray, amplitudes: np.ndarray, phases: np.ndarray,
                size: int) -> np.ndarray:
    spectrum = np.zeros(size // 2 + 1, dtype=complex)
    spectrum[lines] = 0.5 * size * amplitudes * np.exp(1j * phases)
    return np.fft.irfft(spectrum, n=size)


def _schroeder_phases(amplitudes: np.ndarray) -> np.ndarray:
    power = amplitudes**2 / np.sum(amplitudes**2)
    count = amplitudes.size
    phases = np.zeros(count)
    for k in range(1, count):
        phases[k] = phases[k - 1] - 2.0 * np.pi * np.sum(power[:k])
    return np.mod(phases, 2.0 * np.pi)


def design_multisine(lines: np.ndarray, amplitudes: np.ndarray, period_s: float,
                     phase_method: str, seed: int, clip_iterations: int) -> MultisineDesign:
    """Phases of a multisine with a low crest factor.

    Start phases are Schroeder's (for arbitrary line powers) or uniform random; then
    ``clip_iterations`` rounds of the clipping algorithm (Van der Ouderaa, Schoukens and
    Renneboog 1988): clip the time signal at a level below its peak (80 % of it in the
    first round, rising linearly towards 100 %), take the phases of its spectrum at the
    lines, keep the amplitudes. The best phases seen are kept, and the
    signal is finally shifted in time so that it starts at a zero crossing (no step at the
    start or the end of a whole number of periods).

    Parameters
    ----------
    lines : np.ndarray
        Line indices ``k`` (frequencies ``k / period_s``), distinct and positive.
    amplitudes : np.ndarray
        Amplitude per line (the result is later scaled).
    period_s : float
        Period.
    phase_method : {'schroeder', 'random'}
    seed : int
        Seed of the random start phases (and nothing else).
    clip_iterations : int
        Number of clipping rounds (0 keeps the start phases).
    """
    lines = np.asarray(lines, dtype=int)
    amplitudes = np.asarray(amplitudes, dtype=float)
    size = _grid_size(int(lines.max()))
    if phase_method == 'schroeder':
        phases = _schroeder_phases(amplitudes)
    elif phase_method == 'random':
        phases = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, lines.size)
    else:
        raise ValueError(f'unknown phase_method {phase_method!r}')
    rms = math.sqrt(float(np.sum(amplitudes**2)) / 2.0)

    def peak_of(ph: np.ndarray) -> float:
        return float(np.max(np.abs(_synthesise(lines, amplitudes, ph, size))))

    best_phases, best_peak = phases, peak_of(phases)
    for iteration in range(clip_iterations):
        x = _synthesise(lines, amplitudes, phases, size)
        # clip hard at first (80 % of the peak), gently at the end
        level = 1.0 - 0.2 * (1.0 - iteration / clip_iterations)
        clip = level * float(np.max(np.abs(x)))
        spectrum = np.fft.rfft(np.clip(x, -clip, clip))
        phases = np.angle(spectrum[lines])
        peak = peak_of(phases)
        if peak < best_peak:
            best_phases, best_peak = phases, peak
    phases = _start_at_zero_crossing(lines, amplitudes, best_phases, size)
    frequencies_hz = lines / period_s
    return MultisineDesign(period_s=period_s, frequencies_hz=frequencies_hz,
                           amplitudes=amplitudes, phases_rad=phases,
                           crest_factor=best_peak / rms, peak=best_peak, rms=rms)


def _start_at_zero_crossing(lines: np.ndarray, amplitudes: np.ndarray, phases: np.ndarray,
                            size: int) -> np.ndarray:
    """Shift the period so that it starts where the signal crosses zero most gently."""
    x = _synthesise(lines, amplitudes, phases, size)
    nxt = np.roll(x, -1)
    crossings = np.nonzero((x <= 0.0) & (nxt > 0.0) | (x >= 0.0) & (nxt < 0.0))[0]
    slopes = np.abs(nxt[crossings] - x[crossings])
    k = int(crossings[np.argmin(slopes)])
    # fractional position by linear interpolation, then Newton on the exact sum
    u = k + x[k] / (x[k] - nxt[k]) if x[k] != nxt[k] else float(k)
    omega = 2.0 * np.pi * lines / size
    for _ in range(4):
        value = np.sum(amplitudes * np.cos(omega * u + phases))
        slope = -np.sum(amplitudes * omega * np.sin(omega * u + phases))
        if slope == 0.0:
            break
        u -= value / slope
    return np.mod(phases + omega * u, 2.0 * np.pi)
