"""Friction laws: Stribeck friction (Simscape form) and its velocity derivative, and Dahl's law.

    T_f(w) = sqrt(2e) (T_brk - T_C) exp(-(w/w_st)^2) (w/w_st)
             + T_C tanh(w/w_Coul) + f w

with ``w_st = w_brk sqrt(2)`` and ``w_Coul = w_brk/10`` (Simscape's Rotational
Friction).  The peak ``T_brk + f w_brk`` is reached near ``w_brk``.  The thesis
prints (3.16) ``exp(-w/w_st)`` without the ``w/w_st`` factor, which is odd in
neither sense and jumps at ``w = 0``; the Simscape form used here is odd and
smooth.  The kernels receive ``a = sqrt(2e) (T_brk - T_C)`` precomputed.
"""

from __future__ import annotations

import math

import numba as nb

__all__ = ['dahl', 'damping_slope', 'stribeck', 'stribeck_split', 'stribeck_torque']


@nb.njit(cache=True, inline='always', error_model='numpy')
def dahl(rate: float, z: float, sigma: float, z_max: float) -> tuple[float, float, float]:
    """Dahl's law ``dz/dt = sigma (rate - |rate| z / z_max)`` and its derivatives
    ``d/d rate`` and ``d/dz`` (the spring's hysteresis and the vane's presliding bristle)."""
    srate = 1.0 if rate > 0.0 else (-1.0 if rate < 0.0 else 0.0)
    return (sigma * (rate - abs(rate) * z / z_max), sigma * (1.0 - srate * z / z_max),
            -sigma * abs(rate) / z_max)


@nb.njit(cache=True, inline='always', error_model='numpy')
def damping_slope(w: float, torque: float, tangent: float) -> float:
    """Slope of an odd dissipative torque that the implicit integrator uses.

    ``max(dT/dw, T/w)``: the tangent where the torque rises faster than its secant
    (near zero speed they are equal), else the secant ``T/w``, which stays positive
    across the Stribeck hump where the tangent is negative.  The ROS2 scheme is a
    W-method (second order for any Jacobian), so this keeps the order while the step
    matrix never meets the (physical, very fast) negative-damping instability of the
    hump at ``1/(gamma h)``.
    """
    if abs(w) < 1e-12:
        return tangent
    sec = torque / w
    return sec if sec > tangent else tangent


@nb.njit(cache=True, inline='always', error_model='numpy')
def stribeck(w: float, a_nm: float, coulomb_nm: float, viscous: float, w_st: float,
             w_coul: float) -> tuple[float, float]:
    """Friction torque (opposing ``w``) and ``dT/dw``.

    Parameters
    ----------
    w : float
        Relative angular velocity, rad/s.
    a_nm : float
        ``sqrt(2 e) (T_brk - T_C)``, N m.
    coulomb_nm, viscous : float
        ``T_C`` (N m) and ``f`` (N m s/rad).
    w_st, w_coul : float
        Stribeck and Coulomb velocity thresholds, rad/s.
    """
    u = w / w_st
    ex = math.exp(-u * u)
    th = math.tanh(w / w_coul)
    torque = a_nm * ex * u + coulomb_nm * th + viscous * w
    slope = (a_nm * ex * (1.0 - 2.0 * u * u) / w_st + coulomb_nm * (1.0 - th * th) / w_coul
             + viscous)
    return torque, slope


@nb.njit(cache=True, inline='always', error_model='numpy')
def stribeck_split(w: float, a_nm: float, w_st: float,
                   w_coul: float) -> tuple[float, float, float]:
    """The Stribeck hump ``a exp(-u^2) u`` (u = w/w_st), its slope, and ``tanh(w/w_Coul)``,
    so that a kernel can assemble the Coulomb and viscous parts without a second tanh."""
    u = w / w_st
    ex = math.exp(-u * u)
    return a_nm * ex * u, a_nm * ex * (1.0 - 2.0 * u * u) / w_st, math.tanh(w / w_coul)


def stribeck_torque(w: float, breakaway_nm: float, coulomb_nm: float, viscous: float,
                    breakaway_velocity: float) -> float:
    """Friction torque from the table values (Python convenience for tests and docs)."""
    a = math.sqrt(2.0 * math.e) * (breakaway_nm - coulomb_nm)
    torque, _ = stribeck(w, a, coulomb_nm, viscous, breakaway_velocity * math.sqrt(2.0),
                         breakaway_velocity / 10.0)
    return torque
