"""Fitting: a value on a bound is a clipped fit, except on a lower bound that is the
candidate's no-effect value, which means 'not present'."""

from __future__ import annotations

import pytest

from sea_diagnosis.candidates import context_from, get_candidate
from sea_diagnosis.fitting import fit_parameters
from sea_plant_sim.params import load_profile

CTX = context_from([150.0], [0.05], 0.001)
BASE = load_profile('as_built')


def _quadratic(best: float):
    """-2 ln L of a parabola in the value with its minimum at ``best`` (may lie outside)."""
    def evaluate(values):
        j = 1.0 + (values[0] - best) ** 2
        return 100.0 * j, (j,)
    return evaluate


def test_lower_bound_at_the_no_effect_value_is_not_present():
    """Softening 0 is the spring without the effect: a minimum below 0 ends at 0 and
    reads 'not present (0)', not 'at bound'."""
    assert float(BASE['spring.softening_per_rad']) == 0.0
    out = fit_parameters(get_candidate('spring_softening'), CTX, BASE, _quadratic(-0.3))
    (e,) = out.estimates
    assert e.value == 0.0
    assert e.absent and not e.at_bound
    assert e.text() == 'not present (0)'


def test_lower_bound_away_from_the_no_effect_value_is_at_bound():
    """A gain factor's lower bound 0.5 is not 'no effect' (1.0 is): a minimum below it
    is a clipped fit, flagged at the bound."""
    out = fit_parameters(get_candidate('amplifier_gain'), CTX, BASE, _quadratic(0.2))
    (e,) = out.estimates
    assert abs(e.value - 0.5) < 1e-3
    assert e.at_bound and not e.absent


def test_a_fit_inside_the_range_is_neither():
    out = fit_parameters(get_candidate('amplifier_gain'), CTX, BASE, _quadratic(0.8))
    (e,) = out.estimates
    assert abs(e.value - 0.8) < 0.01
    assert not e.at_bound and not e.absent


def test_vane_friction_factor_keeps_the_bristle_stiffness() -> None:
    """``actuator_friction`` x 4 on a model with a presliding bristle: every level x 4,
    and the bristle's stiffness T_C / presliding (the kernel's sigma) as it was, so the
    presliding deflection grows with the level, as in a LuGre or Dahl law of fixed sigma;
    without presliding it stays off."""
    from sea_plant_sim.params import K_AF_SIGMA

    soft = BASE.with_overrides({'actuator.friction.presliding_deflection_rad': 4e-4})
    over, _ = get_candidate('actuator_friction').overrides(soft, (4.0,), CTX)
    scaled = soft.with_overrides(over)
    for key in ('actuator.friction.coulomb_nm', 'actuator.friction.breakaway_nm',
                'actuator.friction.viscous_nm_s_per_rad'):
        assert scaled[key] == 4.0 * soft[key]
    assert scaled.kernel[K_AF_SIGMA] == soft.kernel[K_AF_SIGMA] > 0.0
    assert scaled['actuator.friction.presliding_deflection_rad'] == 1.6e-3
    off, _ = get_candidate('actuator_friction').overrides(BASE, (4.0,), CTX)
    assert BASE.with_overrides(off).kernel[K_AF_SIGMA] == 0.0


def test_pump_friction_factor_keeps_the_pressure_dependent_friction() -> None:
    """``pump_friction`` x 6 scales the pump's levels and leaves its pressure-dependent
    friction ``k_tp |dp|`` (the mechanical efficiency's own effect) where it was; holding
    the mechanical efficiency instead would have taken almost half of it away.  The
    mechanical-efficiency candidate moves ``k_tp`` alone."""
    from sea_diagnosis.candidates import PUMP_FRICTION_LEVELS

    k_tp = BASE.pressure_friction_coefficient_nm_per_pa
    assert k_tp > 0.0
    over, _ = get_candidate('pump_friction').overrides(BASE, (6.0,), CTX)
    scaled = BASE.with_overrides(over)
    for key in PUMP_FRICTION_LEVELS:
        assert scaled[key] == 6.0 * BASE[key]
    assert scaled.pressure_friction_coefficient_nm_per_pa == pytest.approx(k_tp, rel=1e-9)
    held = BASE.with_overrides({k: 6.0 * BASE[k] for k in PUMP_FRICTION_LEVELS})
    assert held.pressure_friction_coefficient_nm_per_pa < 0.6 * k_tp
    over, _ = get_candidate('pump_mechanical_efficiency').overrides(BASE, (0.7,), CTX)
    lower = BASE.with_overrides(over)
    assert lower.pressure_friction_coefficient_nm_per_pa > 2.0 * k_tp
    assert lower.pump_friction_at_shaft == BASE.pump_friction_at_shaft
