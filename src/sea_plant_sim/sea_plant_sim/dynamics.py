"""Numba kernels of the plant: right-hand side with analytic Jacobian, ROS2 integrator.

State vector ``x`` (float64, length :data:`NX`), indices ``X_*``:

====  ==================  =======================================================
 0    ``X_I``             motor current, A
 1    ``X_THP``           pump angle, rad (motor angle = N x pump angle)
 2    ``X_WP``            pump speed, rad/s
 3    ``X_YA``            ln(p_A / Pa): line A absolute pressure, logarithm
 4    ``X_YB``            ln(p_B / Pa)
 5    ``X_THV``           vane (actuator) angle, rad, 0 = mid travel
 6    ``X_WV``            vane speed, rad/s
 7    ``X_THO``           output angle, rad (0 = hanging / load cell unloaded)
 8    ``X_WO``            output speed, rad/s
 9    ``X_VACC``          liquid volume in the accumulator, m^3
10    ``X_Z``             spring hysteresis (Dahl) torque, N m
11    ``X_FV``            vane friction: Stribeck-hump part after the frictional
                          memory lag, N m
12    ``X_ZV``            vane friction: Coulomb part as a Dahl bristle (presliding),
                          N m; 0 when presliding is off
====  ==================  =======================================================

The pressures are integrated as logarithms: ``d ln p/dt = beta(p)/(p V) (Q_in - dV/dt)``,
which keeps every absolute pressure positive for any step; a vapour-pressure floor is
applied after each step as a last guard.

Input vector ``u`` (length :data:`NU`): ``U_ICMD`` current command after the
amplifier's clip and enable (A), ``U_EN`` enable (0/1), ``U_TEXT`` external torque on
the output (N m), ``U_FH`` / ``U_FV`` ground reaction forces at the shank tip (N).

Integrator: the two-stage Rosenbrock method ROS2 of Verwer et al. (1999),
``gamma = 1 + 1/sqrt(2)``::

    W = I - gamma h J
    W k1 = f(x)
    W k2 = f(x + h k1) - 2 k1
    x+ = x + 1.5 h k1 + 0.5 h k2

second order for any ``J`` (a W-method), L-stable with the exact Jacobian, which
is evaluated analytically at every step.  Inputs are held over the control period
(zero-order hold) and ``substeps`` steps make one period.

Kernel-level API for a compiled closed loop: :func:`initial_state`,
:func:`make_workspace`, :func:`amplifier_command`, :func:`advance_period`, :func:`truth`,
with :func:`sea_plant_sim.sensors.raw_sample` and, combining them,
:func:`sea_plant_sim.plant.period_kernel` / :func:`sea_plant_sim.plant.run_kernel`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from sea_plant_sim.fluid import (
    accumulator_pressure,
    bulk_modulus,
    check_valve_flow,
    orifice_flow,
)
from sea_plant_sim.friction import dahl, damping_slope, stribeck_split
from sea_plant_sim.params import (
    K_ACC_N,
    K_AF_A,
    K_AF_F,
    K_AF_SIGMA,
    K_AF_TAU,
    K_AF_TC,
    K_AF_WC,
    K_AF_WST,
    K_AIR_N,
    K_AIR_PSOL,
    K_AIR_R,
    K_B_KNEE,
    K_BACKLASH,
    K_BETA_L,
    K_BO,
    K_CS,
    K_CV_G,
    K_CV_PCR,
    K_CV_W,
    K_DA,
    K_DP,
    K_GAIN,
    K_GEAR_LOSS,
    K_HYS_SIGMA,
    K_HYS_ZMAX,
    K_ILIM,
    K_J_PS,
    K_JO,
    K_JV,
    K_K_CROSS,
    K_K_EXT,
    K_K_INT,
    K_K_KNEE,
    K_K_LC,
    K_K_ORIF,
    K_K_TP,
    K_KS,
    K_KT,
    K_L,
    K_L_GRF,
    K_LN_P_VAP,
    K_MGL,
    K_MODE_FIXED,
    K_N,
    K_P0,
    K_P_CASE,
    K_P_CHARGE,
    K_P_ORIF,
    K_P_PRE,
    K_PF_A,
    K_PF_F,
    K_PF_TC,
    K_PF_WC,
    K_PF_WST,
    K_R,
    K_SOFT,
    K_STOP_C,
    K_STOP_K,
    K_STOP_W,
    K_TAU_OFF,
    K_THALF,
    K_THETA_O0,
    K_V_ACC0,
    K_V_GAS,
    K_V_LINE,
    K_VS,
    K_WC,
)

__all__ = [
    'NX', 'NU', 'NTRUTH', 'GAMMA', 'amplifier_command', 'advance_period', 'initial_state',
    'make_workspace', 'rhs', 'ros2_step', 'truth', 'X_I', 'X_THP', 'X_WP', 'X_YA', 'X_YB',
    'X_THV', 'X_WV', 'X_THO', 'X_WO', 'X_VACC', 'X_Z', 'X_FV', 'X_ZV', 'U_ICMD', 'U_EN',
    'U_TEXT', 'U_FH', 'U_FV',
]

X_I, X_THP, X_WP, X_YA, X_YB, X_THV, X_WV, X_THO, X_WO, X_VACC, X_Z, X_FV, X_ZV = range(13)
NX = 13
NRED = 9
"""Size of the reduced linear system solved at each stage (see :func:`_factor`)."""
U_ICMD, U_EN, U_TEXT, U_FH, U_FV = range(5)
NU = 5
NTRUTH = 13
GAMMA = 1.0 + 1.0 / math.sqrt(2.0)


@nb.njit(cache=True, error_model='numpy')
def amplifier_command(setpoint_v: float, enable: float, k: np.ndarray) -> float:
    """Current command of the amplifier: ``clip(gain V_set, +-I_lim)`` if enabled, else 0."""
    if enable < 0.5:
        return 0.0
    i_cmd = k[K_GAIN] * setpoint_v
    lim = k[K_ILIM]
    if i_cmd > lim:
        return lim
    if i_cmd < -lim:
        return -lim
    return i_cmd


@nb.njit(cache=True, inline='always', error_model='numpy')
def _engaged(defl: float, half_play: float) -> float:
    """Deflection that loads the spring: dead zone of +-``half_play`` (backlash)."""
    if half_play <= 0.0:
        return defl
    if defl > half_play:
        return defl - half_play
    if defl < -half_play:
        return defl + half_play
    return 0.0


@nb.njit(cache=True, error_model='numpy')
def rhs(x: np.ndarray, u: np.ndarray, k: np.ndarray, f: np.ndarray, jm: np.ndarray,
        want_jac: bool) -> None:
    """State derivative ``f`` and, if ``want_jac``, the Jacobian ``jm`` (df/dx)."""
    cur = x[X_I]
    wp = x[X_WP]
    pa = math.exp(x[X_YA])
    pb = math.exp(x[X_YB])
    thv = x[X_THV]
    wv = x[X_WV]
    tho = x[X_THO]
    wo = x[X_WO]
    vacc = x[X_VACC]
    z = x[X_Z]
    if want_jac:
        jm[:, :] = 0.0
    n_gear = k[K_N]
    kt = k[K_KT]

    # ---- amplifier current loop + armature: first order at w_c unless the voltage clips
    if u[U_EN] > 0.5:
        w_motor = n_gear * wp
        v_cmd = k[K_R] * cur + kt * w_motor + k[K_L] * k[K_WC] * (u[U_ICMD] - cur)
        if v_cmd > k[K_VS] or v_cmd < -k[K_VS]:
            v_arm = k[K_VS] if v_cmd > 0.0 else -k[K_VS]
            f[X_I] = (v_arm - k[K_R] * cur - kt * w_motor) / k[K_L]
            if want_jac:
                jm[X_I, X_I] = -k[K_R] / k[K_L]
                jm[X_I, X_WP] = -kt * n_gear / k[K_L]
        else:
            f[X_I] = k[K_WC] * (u[U_ICMD] - cur)
            if want_jac:
                jm[X_I, X_I] = -k[K_WC]
    else:
        f[X_I] = -cur / k[K_TAU_OFF]
        if want_jac:
            jm[X_I, X_I] = -1.0 / k[K_TAU_OFF]

    # ---- pump shaft (motor + gearbox + pump rotor at the pump shaft)
    dp = pa - pb
    hump_p, dhump_p, th_c = stribeck_split(wp, k[K_PF_A], k[K_PF_WST], k[K_PF_WC])
    dth_c = (1.0 - th_c * th_c) / k[K_PF_WC]
    tf_p = hump_p + k[K_PF_TC] * th_c + k[K_PF_F] * wp
    dtf_p = dhump_p + k[K_PF_TC] * dth_c + k[K_PF_F]
    adp = abs(dp)
    sdp = 1.0 if dp > 0.0 else (-1.0 if dp < 0.0 else 0.0)
    acur = abs(cur)
    scur = 1.0 if cur > 0.0 else (-1.0 if cur < 0.0 else 0.0)
    gear = k[K_GEAR_LOSS] * n_gear * kt
    t_net = (n_gear * kt * cur - k[K_DP] * dp - tf_p - (k[K_K_TP] * adp + gear * acur) * th_c)
    jps = k[K_J_PS]
    f[X_THP] = wp
    f[X_WP] = t_net / jps
    if want_jac:
        jm[X_THP, X_WP] = 1.0
        jm[X_WP, X_I] = (n_gear * kt - gear * scur * th_c) / jps
        t_c = (k[K_K_TP] * adp + gear * acur) * th_c
        slope_p = damping_slope(wp, tf_p + t_c,
                                dtf_p + (k[K_K_TP] * adp + gear * acur) * dth_c)
        jm[X_WP, X_WP] = -slope_p / jps
        dtdp = -(k[K_DP] + k[K_K_TP] * sdp * th_c) / jps
        jm[X_WP, X_YA] = dtdp * pa
        jm[X_WP, X_YB] = -dtdp * pb

    # ---- hydraulics: two lumped lines, check valves from the accumulator
    p_acc, dpacc = accumulator_pressure(vacc, k[K_P_PRE], k[K_V_GAS], k[K_ACC_N])
    q_cva, g_a = check_valve_flow(p_acc - k[K_CV_PCR] - pa, k[K_CV_G], k[K_CV_W])
    q_cvb, g_b = check_valve_flow(p_acc - k[K_CV_PCR] - pb, k[K_CV_G], k[K_CV_W])
    k_ab = k[K_K_INT] + k[K_K_CROSS]
    k_ext = k[K_K_EXT]
    d_p = k[K_DP]
    d_a = k[K_DA]
    q_ab = k_ab * dp
    g_orif = 0.0
    k_orif = k[K_K_ORIF]
    if k_orif > 0.0:
        q_orif, g_orif = orifice_flow(dp, k_orif, k[K_P_ORIF])
        q_ab += q_orif
    q_a = d_p * wp - q_ab - k_ext * (pa - k[K_P_CASE]) + q_cva - d_a * wv
    q_b = -d_p * wp + q_ab - k_ext * (pb - k[K_P_CASE]) + q_cvb + d_a * wv
    s_a = k[K_THALF] + thv
    s_b = k[K_THALF] - thv
    vol_a = k[K_V_LINE] + d_a * (s_a if s_a > 0.0 else 0.0)
    vol_b = k[K_V_LINE] + d_a * (s_b if s_b > 0.0 else 0.0)
    beta_a, dbeta_a = bulk_modulus(pa, k[K_BETA_L], k[K_AIR_R], k[K_AIR_N], k[K_P0],
                                   k[K_AIR_PSOL])
    beta_b, dbeta_b = bulk_modulus(pb, k[K_BETA_L], k[K_AIR_R], k[K_AIR_N], k[K_P0],
                                   k[K_AIR_PSOL])
    h_a = beta_a / (pa * vol_a)
    h_b = beta_b / (pb * vol_b)
    f[X_YA] = h_a * q_a
    f[X_YB] = h_b * q_b
    f[X_VACC] = -(q_cva + q_cvb)
    if want_jac:
        dh_a = (dbeta_a * pa - beta_a) / (pa * pa * vol_a)
        dh_b = (dbeta_b * pb - beta_b) / (pb * pb * vol_b)
        jm[X_YA, X_YA] = pa * (dh_a * q_a + h_a * (-k_ab - g_orif - k_ext - g_a))
        jm[X_YA, X_YB] = h_a * (k_ab + g_orif) * pb
        jm[X_YA, X_WP] = h_a * d_p
        jm[X_YA, X_WV] = -h_a * d_a
        jm[X_YA, X_VACC] = h_a * g_a * dpacc
        if s_a > 0.0:
            jm[X_YA, X_THV] = -h_a * q_a * d_a / vol_a
        jm[X_YB, X_YB] = pb * (dh_b * q_b + h_b * (-k_ab - g_orif - k_ext - g_b))
        jm[X_YB, X_YA] = h_b * (k_ab + g_orif) * pa
        jm[X_YB, X_WP] = -h_b * d_p
        jm[X_YB, X_WV] = h_b * d_a
        jm[X_YB, X_VACC] = h_b * g_b * dpacc
        if s_b > 0.0:
            jm[X_YB, X_THV] = h_b * q_b * d_a / vol_b
        jm[X_VACC, X_YA] = g_a * pa
        jm[X_VACC, X_YB] = g_b * pb
        jm[X_VACC, X_VACC] = -(g_a + g_b) * dpacc

    # ---- series spring (optionally softening, Dahl hysteresis) and vane
    defl = _engaged(thv - tho, k[K_BACKLASH])
    rate = wv - wo
    adefl = abs(defl)
    k_s = k[K_KS]
    t_el = k_s * defl * (1.0 - k[K_SOFT] * adefl)
    k_tan = k_s * (1.0 - 2.0 * k[K_SOFT] * adefl)
    c_s = k[K_CS]
    engaged = 1.0
    if k[K_BACKLASH] > 0.0 and defl == 0.0:
        # inside the play the spring is not loaded: it does not deform, so it carries no
        # elastic, hysteresis or damping torque, and its hysteresis state holds
        k_tan = 0.0
        c_s = 0.0
        rate = 0.0
        engaged = 0.0
    t_spring = t_el + engaged * z + c_s * rate
    hump, dhump, th_v = stribeck_split(wv, k[K_AF_A], k[K_AF_WST], k[K_AF_WC])
    sigma_v = k[K_AF_SIGMA]
    if sigma_v > 0.0:
        # Presliding: the Coulomb part is a Dahl bristle, dz/dt = sigma (w - |w| z / T_C):
        # elastic (stiffness sigma) at a reversal, T_C sgn(w) once it slides.  It enters
        # the Jacobian through its state, so the slope below holds the viscous part only.
        tc_v = k[K_AF_TC]
        zv = x[X_ZV]
        tf_i = zv + k[K_AF_F] * wv
        dtf_i = k[K_AF_F]
        f[X_ZV], dz_dw, dz_dz = dahl(wv, zv, sigma_v, tc_v)
        if want_jac:
            jm[X_ZV, X_WV] = dz_dw
            jm[X_ZV, X_ZV] = dz_dz
            jm[X_WV, X_ZV] = -1.0 / k[K_JV]
        t_slope = k[K_AF_F] * wv
    else:
        tf_i = k[K_AF_TC] * th_v + k[K_AF_F] * wv
        dtf_i = k[K_AF_TC] * (1.0 - th_v * th_v) / k[K_AF_WC] + k[K_AF_F]
        f[X_ZV] = 0.0
        t_slope = tf_i
    tau_m = k[K_AF_TAU]
    if tau_m > 0.0:
        # Frictional memory: the Stribeck hump follows the speed with a lag tau_m, the
        # Coulomb and viscous parts act at once.
        tf_v = tf_i + x[X_FV]
        slope_v = damping_slope(wv, t_slope, dtf_i)
        f[X_FV] = (hump - x[X_FV]) / tau_m
        if want_jac:
            # With the bristle the vane's diagonal holds the viscous slope only, so the
            # hump's negative tangent would give W a positive eigenvalue (met at
            # 1/(gamma h)): its secant is used instead, as for the diagonal.
            d_fv = damping_slope(wv, hump, dhump) if sigma_v > 0.0 else dhump
            jm[X_FV, X_WV] = d_fv / tau_m
            jm[X_FV, X_FV] = -1.0 / tau_m
            jm[X_WV, X_FV] = -1.0 / k[K_JV]
    else:
        tf_v = tf_i + hump
        slope_v = damping_slope(wv, t_slope + hump, dtf_i + dhump)
        f[X_FV] = 0.0
    t_stop = 0.0
    dstop_th = 0.0
    dstop_w = 0.0
    half = k[K_THALF]
    if thv > half or thv < -half:
        sgn = 1.0 if thv > half else -1.0
        pen = sgn * thv - half
        w_in = sgn * wv
        width = k[K_STOP_W]
        ramp = pen / width if pen < width else 1.0
        push = k[K_STOP_K] * pen + k[K_STOP_C] * ramp * w_in
        if push > 0.0:
            t_stop = -sgn * push
            dpush_dpen = k[K_STOP_K] + (k[K_STOP_C] * w_in / width if pen < width else 0.0)
            dstop_th = -dpush_dpen
            dstop_w = -k[K_STOP_C] * ramp
    jv = k[K_JV]
    f[X_THV] = wv
    f[X_WV] = (d_a * dp - t_spring - tf_v + t_stop) / jv
    if want_jac:
        jm[X_THV, X_WV] = 1.0
        jm[X_WV, X_YA] = d_a * pa / jv
        jm[X_WV, X_YB] = -d_a * pb / jv
        jm[X_WV, X_THV] = (-k_tan + dstop_th) / jv
        jm[X_WV, X_THO] = k_tan / jv
        jm[X_WV, X_WV] = (-c_s - slope_v + dstop_w) / jv
        jm[X_WV, X_WO] = c_s / jv
        jm[X_WV, X_Z] = -engaged / jv

    # ---- output: load cell (fixed) or free pendulum; gravity, knee, external, GRF
    mode_fixed = k[K_MODE_FIXED]
    sin_o = math.sin(tho)
    cos_o = math.cos(tho)
    l_grf = k[K_L_GRF]
    damp_o = k[K_BO] + k[K_B_KNEE]
    t_out = (t_spring - mode_fixed * k[K_K_LC] * tho - damp_o * wo - k[K_MGL] * sin_o
             - k[K_K_KNEE] * tho + u[U_TEXT] + l_grf * (cos_o * u[U_FH] - sin_o * u[U_FV]))
    jo = k[K_JO]
    f[X_THO] = wo
    f[X_WO] = t_out / jo
    if want_jac:
        jm[X_THO, X_WO] = 1.0
        jm[X_WO, X_THV] = k_tan / jo
        jm[X_WO, X_THO] = (-k_tan - mode_fixed * k[K_K_LC] - k[K_MGL] * cos_o - k[K_K_KNEE]
                           - l_grf * (sin_o * u[U_FH] + cos_o * u[U_FV])) / jo
        jm[X_WO, X_WV] = c_s / jo
        jm[X_WO, X_WO] = (-c_s - damp_o) / jo
        jm[X_WO, X_Z] = engaged / jo

    # ---- Dahl hysteresis of the printed spring: dz/dt = sigma (rate - |rate| z / z_max)
    sigma = k[K_HYS_SIGMA]
    z_max = k[K_HYS_ZMAX]
    if sigma > 0.0 and z_max > 0.0:
        f[X_Z], dz_dr, dz_dz = dahl(rate, z, sigma, z_max)
        if want_jac:
            jm[X_Z, X_WV] = engaged * dz_dr
            jm[X_Z, X_WO] = -engaged * dz_dr
            jm[X_Z, X_Z] = dz_dz
    else:
        f[X_Z] = 0.0


@nb.njit(cache=True, error_model='numpy')
def _lu_factor(a: np.ndarray, piv: np.ndarray) -> None:
    """In-place LU with partial pivoting of the NRED x NRED step matrix."""
    n = NRED
    for col in range(n):
        best = col
        big = abs(a[col, col])
        for row in range(col + 1, n):
            val = abs(a[row, col])
            if val > big:
                big = val
                best = row
        piv[col] = best
        if best != col:
            for j in range(n):
                tmp = a[col, j]
                a[col, j] = a[best, j]
                a[best, j] = tmp
        inv = 1.0 / a[col, col]
        for row in range(col + 1, n):
            fac = a[row, col] * inv
            if fac != 0.0:
                a[row, col] = fac
                for j in range(col + 1, n):
                    a[row, j] -= fac * a[col, j]
            else:
                a[row, col] = 0.0


@nb.njit(cache=True, error_model='numpy')
def _lu_solve(a: np.ndarray, piv: np.ndarray, b: np.ndarray) -> None:
    """Solve ``A x = b`` in place with the factors of :func:`_lu_factor`."""
    n = NRED
    for i in range(n):
        p = piv[i]
        if p != i:
            tmp = b[i]
            b[i] = b[p]
            b[p] = tmp
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= a[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= a[i, j] * b[j]
        b[i] = acc / a[i, i]


# Reduced linear system of the step matrix: the kinematic rows (theta' = w) and the
# current row are eliminated by substitution, a 9x9 dense LU handles the rest.
_RED = np.array((X_WP, X_YA, X_YB, X_WV, X_WO, X_VACC, X_Z, X_FV, X_ZV), dtype=np.int64)
_KIN_TH = np.array((X_THP, X_THV, X_THO), dtype=np.int64)   # angle rows ...
_KIN_W = np.array((X_WP, X_WV, X_WO), dtype=np.int64)       # ... and their speeds
_KIN_RED = np.array((0, 3, 4), dtype=np.int64)              # the speeds' places in _RED


def make_workspace() -> tuple[np.ndarray, np.ndarray]:
    """Scratch arrays for :func:`ros2_step` / :func:`advance_period`: (work, piv)."""
    return np.zeros(NX * NX + NRED * NRED + 3 * NX + NRED), np.zeros(NRED, dtype=np.int64)


@nb.njit(cache=True, error_model='numpy')
def _factor(jm: np.ndarray, m: np.ndarray, piv: np.ndarray, gh: float) -> None:
    """Reduce ``W = I - gh J`` to the NRED x NRED matrix ``m`` and LU-factor it.

    Kinematic rows read ``k_theta - gh k_w = b_theta`` and the current row couples only
    the current and the pump speed, so both are substituted into the other rows.
    """
    w_ii = 1.0 - gh * jm[X_I, X_I]
    w_ip = -gh * jm[X_I, X_WP]
    for a in range(NRED):
        r = _RED[a]
        for b in range(NRED):
            m[a, b] = -gh * jm[r, _RED[b]]
        m[a, a] += 1.0
        for t in range(3):
            m[a, _KIN_RED[t]] -= gh * gh * jm[r, _KIN_TH[t]]
        w_ri = -gh * jm[r, X_I]
        if w_ri != 0.0:
            m[a, 0] -= w_ri * w_ip / w_ii
    _lu_factor(m, piv)


@nb.njit(cache=True, error_model='numpy')
def _solve(jm: np.ndarray, m: np.ndarray, piv: np.ndarray, gh: float, b: np.ndarray,
           y: np.ndarray) -> None:
    """Solve ``(I - gh J) k = b`` in place in ``b`` with the factors of :func:`_factor`."""
    w_ii = 1.0 - gh * jm[X_I, X_I]
    for a in range(NRED):
        r = _RED[a]
        acc = b[r]
        for t in range(3):
            acc += gh * jm[r, _KIN_TH[t]] * b[_KIN_TH[t]]
        acc += gh * jm[r, X_I] * b[X_I] / w_ii
        y[a] = acc
    _lu_solve(m, piv, y)
    for a in range(NRED):
        b[_RED[a]] = y[a]
    b[X_I] = (b[X_I] + gh * jm[X_I, X_WP] * b[X_WP]) / w_ii
    for t in range(3):
        b[_KIN_TH[t]] += gh * b[_KIN_W[t]]


@nb.njit(cache=True, error_model='numpy')
def ros2_step(x: np.ndarray, u: np.ndarray, k: np.ndarray, h: float, work: np.ndarray,
              piv: np.ndarray) -> None:
    """One ROS2 step of length ``h`` in place (inputs ``u`` held)."""
    nn = NX * NX
    jm = work[:nn].reshape((NX, NX))
    o = nn
    m = work[o:o + NRED * NRED].reshape((NRED, NRED))
    o += NRED * NRED
    k1 = work[o:o + NX]
    k2 = work[o + NX:o + 2 * NX]
    xs = work[o + 2 * NX:o + 3 * NX]
    y = work[o + 3 * NX:o + 3 * NX + NRED]
    rhs(x, u, k, k1, jm, True)
    gh = GAMMA * h
    _factor(jm, m, piv, gh)
    _solve(jm, m, piv, gh, k1, y)
    for i in range(NX):
        xs[i] = x[i] + h * k1[i]
    rhs(xs, u, k, k2, jm, False)
    for i in range(NX):
        k2[i] -= 2.0 * k1[i]
    _solve(jm, m, piv, gh, k2, y)
    for i in range(NX):
        x[i] += h * (1.5 * k1[i] + 0.5 * k2[i])
    floor = k[K_LN_P_VAP]
    if x[X_YA] < floor:
        x[X_YA] = floor
    if x[X_YB] < floor:
        x[X_YB] = floor
    # The exact bristle keeps |z_v| <= T_C; a step across a reversal of a very stiff
    # bristle can overshoot it, and beyond T_C the law would drive it further out.
    t_c = k[K_AF_TC]
    if x[X_ZV] > t_c:
        x[X_ZV] = t_c
    elif x[X_ZV] < -t_c:
        x[X_ZV] = -t_c


@nb.njit(cache=True, error_model='numpy')
def advance_period(x: np.ndarray, u: np.ndarray, k: np.ndarray, period_s: float,
                   substeps: int, work: np.ndarray, piv: np.ndarray) -> None:
    """Advance one control period with ``substeps`` ROS2 steps, inputs held (ZOH)."""
    h = period_s / substeps
    for _ in range(substeps):
        ros2_step(x, u, k, h, work, piv)


@nb.njit(cache=True, error_model='numpy')
def initial_state(k: np.ndarray, x: np.ndarray) -> None:
    """At rest: lines at the charge pressure, spring unloaded, accumulator charged.

    In pendulum mode the output (and the vane with it) starts at the initial angle.
    """
    x[:] = 0.0
    y0 = math.log(k[K_P_CHARGE])
    x[X_YA] = y0
    x[X_YB] = y0
    x[X_VACC] = k[K_V_ACC0]
    if k[K_MODE_FIXED] < 0.5:
        x[X_THO] = k[K_THETA_O0]
        x[X_THV] = k[K_THETA_O0]


@nb.njit(cache=True, error_model='numpy')
def spring_torque(x: np.ndarray, k: np.ndarray) -> float:
    """Torque transmitted by the spring (elastic + hysteresis + damping), N m."""
    defl = _engaged(x[X_THV] - x[X_THO], k[K_BACKLASH])
    if k[K_BACKLASH] > 0.0 and defl == 0.0:
        return 0.0  # inside the play the spring is not loaded
    return (k[K_KS] * defl * (1.0 - k[K_SOFT] * abs(defl)) + x[X_Z]
            + k[K_CS] * (x[X_WV] - x[X_WO]))


@nb.njit(cache=True, error_model='numpy')
def load_cell_torque(x: np.ndarray, u: np.ndarray, k: np.ndarray) -> float:
    """Torque the output passes through the load cell, N m.

    Fixed mode: the load-cell spring torque ``k_lc theta_o`` (positive when the
    output pushes in the positive sense).  Pendulum mode: the load cell carries the
    external (patient) torque into the pendulum; the reading has the same sense as in
    fixed mode, i.e. ``-external_torque`` (0 when nothing is attached).
    """
    if k[K_MODE_FIXED] > 0.5:
        return k[K_K_LC] * x[X_THO]
    return -u[U_TEXT]


@nb.njit(cache=True, error_model='numpy')
def truth(x: np.ndarray, u: np.ndarray, k: np.ndarray, out: np.ndarray) -> None:
    """True state in the order of ``contract.PLANT_TRUTH_NAMES``."""
    pa = math.exp(x[X_YA])
    pb = math.exp(x[X_YB])
    p_acc, _ = accumulator_pressure(x[X_VACC], k[K_P_PRE], k[K_V_GAS], k[K_ACC_N])
    out[0] = x[X_I]
    out[1] = x[X_THP]
    out[2] = x[X_WP]
    out[3] = pa
    out[4] = pb
    out[5] = x[X_THV]
    out[6] = x[X_WV]
    out[7] = x[X_THO]
    out[8] = x[X_WO]
    out[9] = spring_torque(x, k)
    out[10] = load_cell_torque(x, u, k)
    out[11] = p_acc
    out[12] = k[K_DA] * (pa - pb)
