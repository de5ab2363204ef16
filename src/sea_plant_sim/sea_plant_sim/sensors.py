"""Raw sensor channels and the counter-based sensor noise (numba).

Channels, in the order of ``contract.RAW_SENSOR_CHANNELS``:

* motor encoder: ``round(N theta_pump cpr_m / 2 pi)`` counts (motor shaft);
* spring rotation sensor: ``round(db(r) cpr_s / 2 pi)`` counts, ``r`` the reading of the
  deflection ``theta_v - theta_o`` through the sensor's play (:func:`play`, a hysteretic
  dead band), ``db`` its dead band about zero (:func:`deadband`); both off by default;
* output encoder: ``round(theta_o cpr_o / 2 pi)`` counts from hanging;
* load cell: ``offset + sensitivity * torque / lever + noise`` V;
* pressures A, B: ``offset + sensitivity * p_abs + noise`` V;
* current monitor: ``gain * i + noise`` V.

The play makes the sensor stateful: its reading is kept between samples in the sensor
memory ``mem`` (length :data:`NMEM`), which :func:`reset_memory` sets to the deflection of
a state (the reset, a replaced state) and :func:`raw_sample` updates.  The reading moves at
the samples only, as a sampled sensor's does.

Counts are float-valued integers (round half up).  Noise is Gaussian from a
counter-based generator: splitmix64 of (seed, sample index, channel) gives two
uniforms, Box-Muller gives the normal.  A sample's noise depends only on those
three numbers, so a step-by-step run and a batch run give bit-identical samples,
whatever the call order.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from sea_plant_sim.dynamics import X_I, X_THO, X_THP, X_THV, X_YA, X_YB, load_cell_torque
from sea_plant_sim.params import (
    K_CM_NOISE,
    K_CM_SENS,
    K_DEADBAND,
    K_ENC_M,
    K_ENC_O,
    K_ENC_S,
    K_LC_LEVER,
    K_LC_NOISE,
    K_LC_OFF,
    K_LC_SENS,
    K_N,
    K_PLAY,
    K_PR_NOISE,
    K_PR_OFF,
    K_PR_SENS,
)

__all__ = ['MEM_SPRING_READING', 'NMEM', 'NRAW', 'deadband', 'gaussian', 'play', 'quantise',
           'raw_sample', 'reset_memory', 'splitmix64']

NRAW = 7
NMEM = 1
"""Length of the sensor memory (what the sensors keep between samples)."""
MEM_SPRING_READING = 0
"""Index in the sensor memory: the spring rotation sensor's reading through its play, rad."""
CH_LOAD_CELL, CH_PRESSURE_A, CH_PRESSURE_B, CH_CURRENT = 0, 1, 2, 3
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_TWO_M53 = 1.0 / 9007199254740992.0


@nb.njit(cache=True, inline='always', error_model='numpy')
def splitmix64(z: np.uint64) -> np.uint64:
    """One splitmix64 output for the 64-bit input ``z`` (a bijective mixer)."""
    z = z + _GOLDEN
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@nb.njit(cache=True, error_model='numpy')
def gaussian(seed: int, index: int, channel: int) -> float:
    """Standard normal number keyed by (seed, sample index, channel)."""
    h = splitmix64(np.uint64(seed))
    h = splitmix64(h ^ np.uint64(index))
    h = splitmix64(h ^ np.uint64(channel))
    h1 = splitmix64(h)
    h2 = splitmix64(h1)
    u1 = (float(h1 >> _S11) + 0.5) * _TWO_M53
    u2 = (float(h2 >> _S11) + 0.5) * _TWO_M53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@nb.njit(cache=True, inline='always', error_model='numpy')
def quantise(angle_rad: float, counts_per_rev: float) -> float:
    """Angle to the nearest whole count (round half up), as a float."""
    return math.floor(angle_rad * counts_per_rev / (2.0 * math.pi) + 0.5)


@nb.njit(cache=True, inline='always', error_model='numpy')
def deadband(angle_rad: float, width_rad: float) -> float:
    """Sensor dead band: 0 within ``+-width``, else ``sign(a)(|a| - width)``."""
    if width_rad <= 0.0:
        return angle_rad
    if angle_rad > width_rad:
        return angle_rad - width_rad
    if angle_rad < -width_rad:
        return angle_rad + width_rad
    return 0.0


@nb.njit(cache=True, inline='always', error_model='numpy')
def play(angle_rad: float, reading_rad: float, width_rad: float) -> float:
    """Play operator (hysteretic dead band of total width ``width``): the new reading.

    The reading stays put while ``angle`` is within ``width/2`` of it and is dragged along
    at ``angle -+ width/2`` once it leaves: rising it reads ``angle - width/2``, falling
    ``angle + width/2``, flat for ``width`` of travel after each reversal.  Width 0 reads
    ``angle`` exactly.
    """
    half = 0.5 * width_rad
    if angle_rad - reading_rad > half:
        return angle_rad - half
    if reading_rad - angle_rad > half:
        return angle_rad + half
    return reading_rad


@nb.njit(cache=True, error_model='numpy')
def reset_memory(x: np.ndarray, mem: np.ndarray) -> None:
    """Sensor memory settled on state ``x``: the play's reading at the deflection."""
    mem[MEM_SPRING_READING] = x[X_THV] - x[X_THO]


@nb.njit(cache=True, error_model='numpy')
def raw_sample(x: np.ndarray, mem: np.ndarray, u: np.ndarray, k: np.ndarray, seed: int,
               index: int, out: np.ndarray) -> None:
    """Raw channels of state ``x`` (inputs ``u``) for sample ``index``, into ``out``;
    the sensor memory ``mem`` is updated (sampling one state twice reads the same)."""
    out[0] = quantise(k[K_N] * x[X_THP], k[K_ENC_M])
    reading = play(x[X_THV] - x[X_THO], mem[MEM_SPRING_READING], k[K_PLAY])
    mem[MEM_SPRING_READING] = reading
    out[1] = quantise(deadband(reading, k[K_DEADBAND]), k[K_ENC_S])
    out[2] = quantise(x[X_THO], k[K_ENC_O])
    force_n = load_cell_torque(x, u, k) / k[K_LC_LEVER]
    out[3] = (k[K_LC_OFF] + k[K_LC_SENS] * force_n
              + k[K_LC_NOISE] * gaussian(seed, index, CH_LOAD_CELL))
    out[4] = (k[K_PR_OFF] + k[K_PR_SENS] * math.exp(x[X_YA])
              + k[K_PR_NOISE] * gaussian(seed, index, CH_PRESSURE_A))
    out[5] = (k[K_PR_OFF] + k[K_PR_SENS] * math.exp(x[X_YB])
              + k[K_PR_NOISE] * gaussian(seed, index, CH_PRESSURE_B))
    out[6] = k[K_CM_SENS] * x[X_I] + k[K_CM_NOISE] * gaussian(seed, index, CH_CURRENT)
