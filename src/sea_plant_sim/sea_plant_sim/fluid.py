"""Fluid laws: aerated-liquid bulk modulus, accumulator gas, check valves, orifice leakage,
hose losses.

The numba functions return a value and its derivative, because the implicit
integrator needs the Jacobian.  Pressures are absolute (Pa).

Mixture bulk modulus (Simscape isothermal-liquid law): per unit liquid volume at
the reference pressure ``p0`` the liquid occupies ``e = exp(-(p - p0)/beta_L)`` and
the free air ``g = R theta(p) (p0/p)^(1/n)``, with ``R = alpha/(1 - alpha)`` the
air-to-liquid volume ratio at ``p0``.  Without dissolution ``theta = 1`` and

    beta = (e + g) / (e/beta_L + g/(n p))

which tends to ``n p`` as ``p -> 0``: the pressure equation slows down as the
pressure falls, and the air swells.  With dissolution (Simscape's "entrained air as a
function of pressure": all of it dissolved at ``p_sol``) the free share ``theta``
falls from 1 at ``p0`` to 0 at ``p_sol``; here as ``((p_sol - p)/(p_sol - p0))^2``
rather than Simscape's straight line, so that the bulk modulus stays continuous at
``p_sol``.  Air going into solution as the pressure rises is volume lost, so the
mixture is *softer* than the free air alone between ``p0`` and ``p_sol``
(``-dv/dp`` gains ``-R (p0/p)^(1/n) theta'``) and as stiff as the liquid above it.
The solution is in equilibrium at every instant (no dissolution time constant).
"""

from __future__ import annotations

import math

import numba as nb

__all__ = [
    'accumulator_pressure', 'bulk_modulus', 'check_valve_flow', 'free_air_share',
    'hose_loss_figures', 'orifice_flow', 'specific_volume',
]


@nb.njit(cache=True, inline='always', error_model='numpy')
def free_air_share(p_pa: float, p0_pa: float, p_sol_pa: float
                   ) -> tuple[float, float, float]:
    """Share of the entrained air still free at ``p_pa`` and its first two pressure
    derivatives (``theta``, ``theta'``, ``theta''``); ``p_sol_pa <= p0_pa``: no
    dissolution (1, 0, 0)."""
    if p_sol_pa <= p0_pa or p_pa <= p0_pa:
        return 1.0, 0.0, 0.0
    if p_pa >= p_sol_pa:
        return 0.0, 0.0, 0.0
    span = p_sol_pa - p0_pa
    x = (p_sol_pa - p_pa) / span
    return x * x, -2.0 * x / span, 2.0 / (span * span)


@nb.njit(cache=True, inline='always', error_model='numpy')
def bulk_modulus(p_pa: float, beta_l_pa: float, air_ratio: float, n_air: float,
                 p0_pa: float, p_sol_pa: float) -> tuple[float, float]:
    """Mixture bulk modulus and its pressure derivative (``p_sol_pa``: the pressure at
    which all entrained air is dissolved, 0 for no dissolution).

    Returns
    -------
    (beta_pa, dbeta_dp)
    """
    e = math.exp(-(p_pa - p0_pa) / beta_l_pa)
    if n_air == 1.0:
        g0 = air_ratio * p0_pa / p_pa
    else:
        g0 = air_ratio * math.exp(math.log(p0_pa / p_pa) / n_air)
    th, dth, ddth = free_air_share(p_pa, p0_pa, p_sol_pa)
    g = g0 * th
    num = e + g
    # -dv/dp and its derivative, with d(g0)/dp = -g0 / (n p)
    den = e / beta_l_pa + g / (n_air * p_pa) - g0 * dth
    dden = (-e / (beta_l_pa * beta_l_pa) - g * (1.0 + n_air) / (n_air * n_air * p_pa * p_pa)
            + 2.0 * g0 * dth / (n_air * p_pa) - g0 * ddth)
    beta = num / den
    dbeta = -1.0 - beta * dden / den
    return beta, dbeta


@nb.njit(cache=True, error_model='numpy')
def specific_volume(p_pa: float, beta_l_pa: float, air_ratio: float, n_air: float,
                    p0_pa: float, p_sol_pa: float) -> float:
    """Volume of the mixture per unit liquid volume at ``p0`` (``e + g``)."""
    th, _, _ = free_air_share(p_pa, p0_pa, p_sol_pa)
    return (math.exp(-(p_pa - p0_pa) / beta_l_pa)
            + air_ratio * th * math.exp(math.log(p0_pa / p_pa) / n_air))


@nb.njit(cache=True, inline='always', error_model='numpy')
def accumulator_pressure(fluid_m3: float, p_pre_pa: float, gas_m3: float,
                         n_gas: float) -> tuple[float, float]:
    """Gas-charged accumulator: pressure and d(pressure)/d(fluid volume).

    ``p = p_pre (V_g/(V_g - V_f))^n`` while liquid is left; when it is empty
    (``V_f < 0``) the poppet closes the port: the pressure falls steeply
    (``p_pre exp(V_f/(1e-3 V_g))``), so the check valves stop delivering.
    """
    if fluid_m3 >= 0.0:
        gas = gas_m3 - fluid_m3
        if n_gas == 1.0:
            p = p_pre_pa * gas_m3 / gas
        else:
            p = p_pre_pa * math.exp(n_gas * math.log(gas_m3 / gas))
        return p, n_gas * p / gas
    v_eps = 1e-3 * gas_m3
    p = p_pre_pa * math.exp(fluid_m3 / v_eps)
    return p, p / v_eps


@nb.njit(cache=True, inline='always', error_model='numpy')
def check_valve_flow(opening_pa: float, conductance: float,
                     transition_pa: float) -> tuple[float, float]:
    """Flow into the line and its derivative versus ``opening = p_acc - p_crack - p_line``.

    Closed for ``opening <= 0``; a quadratic blend over ``transition_pa``; then
    linear, ``G (opening - w/2)`` (C1 everywhere).
    """
    if opening_pa <= 0.0:
        return 0.0, 0.0
    if opening_pa < transition_pa:
        return (conductance * opening_pa * opening_pa / (2.0 * transition_pa),
                conductance * opening_pa / transition_pa)
    return conductance * (opening_pa - 0.5 * transition_pa), conductance


@nb.njit(cache=True, inline='always', error_model='numpy')
def orifice_flow(dp_pa: float, k_orifice: float, transition_pa: float) -> tuple[float, float]:
    """Turbulent (orifice) leakage across the pump and its derivative versus ``dp``.

    ``q = k_o dp / sqrt(|dp| + p_t)``: ``q ~ sqrt(dp)`` well above ``p_t``, laminar
    (``q ~ dp / sqrt(p_t)``) near ``dp = 0``, so that the derivative stays finite.
    """
    adp = abs(dp_pa) + transition_pa
    s = math.sqrt(adp)
    return (k_orifice * dp_pa / s,
            k_orifice * (0.5 * abs(dp_pa) + transition_pa) / (adp * s))


def hose_loss_figures(flow_m3_s: float, bore_m: float, length_m: float,
                      density_kg_m3: float, viscosity_m2_s: float) -> dict[str, float]:
    """Reynolds number and pressure drop of one hose (for the model's documentation).

    Returns
    -------
    dict
        ``reynolds``, ``laminar_resistance_pa_s_per_m3`` (Hagen-Poiseuille,
        ``128 mu L / (pi d^4)``), ``laminar_drop_pa`` and ``drop_pa`` (laminar below
        Re 2300, Blasius ``f = 0.316 Re^-0.25`` above).
    """
    area = math.pi * bore_m ** 2 / 4.0
    speed = abs(flow_m3_s) / area
    reynolds = speed * bore_m / viscosity_m2_s
    mu = density_kg_m3 * viscosity_m2_s
    r_lam = 128.0 * mu * length_m / (math.pi * bore_m ** 4)
    lam = r_lam * abs(flow_m3_s)
    if reynolds < 2300.0:
        drop = lam
    else:
        friction = 0.316 * reynolds ** -0.25
        drop = friction * length_m / bore_m * 0.5 * density_kg_m3 * speed ** 2
    return {'reynolds': reynolds, 'laminar_resistance_pa_s_per_m3': r_lam,
            'laminar_drop_pa': lam, 'drop_pa': drop, 'speed_m_s': speed}
