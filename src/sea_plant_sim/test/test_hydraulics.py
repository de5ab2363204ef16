"""Hydraulic statics and balances: holding torque, leakage, check valves, accumulator."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from sea_plant_sim.dynamics import X_VACC
from sea_plant_sim.figures import holding_point, static_holding_current
from sea_plant_sim.fluid import (
    bulk_modulus,
    free_air_share,
    hose_loss_figures,
    specific_volume,
)
from sea_plant_sim.friction import stribeck_torque
from sea_plant_sim.params import load_profile
from sea_plant_sim.plant import Plant

BAR = 1e5


def test_thesis_figure_holding_75nm():
    """Calibration test (sec. 6.3): 75 N m on the fixed end takes about 20 bar above
    the charge pressure (thesis: peak about 21 bar) and a current below 11 A."""
    p = load_profile('thesis_sim')
    hold = holding_point(p, 75.0, settle_s=25.0)
    assert hold['spring_torque_nm'] == pytest.approx(75.0, abs=0.1)
    assert hold['load_cell_torque_nm'] == pytest.approx(hold['spring_torque_nm'], rel=1e-3)
    # static torque = D_a dp: the vane is at rest, so its friction is zero
    assert hold['dp_pa'] * 3.75e-5 == pytest.approx(hold['spring_torque_nm'], rel=2e-3)
    assert hold['dp_pa'] / BAR == pytest.approx(20.0, rel=5e-3)
    above_charge = (hold['p_a_pa'] - p['accumulator.charge_pressure_pa']) / BAR
    assert 19.0 < above_charge < 21.0
    analytic = static_holding_current(p, 75.0)
    assert hold['current_a'] == pytest.approx(analytic['current_a'], rel=1e-6)
    assert 9.0 < hold['current_a'] < 11.0  # thesis: peak below 11 A, rated 12 A
    # ideal transmission alone would need 75 / (N Kt r) = 8.46 A; pump losses add ~10 %
    ideal = 75.0 / (8 * p.torque_constant_nm_per_a * p.hydraulic_ratio)
    assert ideal == pytest.approx(8.46, abs=0.01)
    assert hold['current_a'] / ideal == pytest.approx(1.10, abs=0.02)


@pytest.mark.parametrize('profile', ['thesis_sim', 'as_built'])
def test_steady_flow_balance_pump_feeds_the_leakage(profile):
    """Holding: the vane stands still, so the pump's displacement flow equals the
    internal plus external leakage out of line A."""
    p = load_profile(profile)
    hold = holding_point(p, 40.0, settle_s=25.0)
    k_leak = p.leakage_coefficient_m3_per_s_pa
    x_ext = p['pump.external_leakage_fraction']
    q_leak = ((1 - x_ext) * k_leak * hold['dp_pa']
              + x_ext * k_leak * (hold['p_a_pa'] - p['pump.case_pressure_pa']))
    q_pump = p['pump.displacement_m3_per_rad'] * hold['pump_speed_rad_s']
    assert q_pump == pytest.approx(q_leak, rel=2e-3)
    assert hold['spring_torque_nm'] == pytest.approx(40.0, abs=0.2)


def _literal_static_torque(p, current_a):
    """Fixed-end output with the pump friction taken literally at the pump shaft:
    N Kt i = D_p dp + T_f(w_p), and the pump turns at w_p = leakage / D_p."""
    k_leak = p.leakage_coefficient_m3_per_s_pa
    x_ext = p['pump.external_leakage_fraction']
    d_p, d_a = p['pump.displacement_m3_per_rad'], p['actuator.displacement_m3_per_rad']
    p_low = p['accumulator.charge_pressure_pa'] - p['check_valve.cracking_pressure_pa']
    drive = 8 * p.torque_constant_nm_per_a * current_a

    def balance(dp):
        w_p = (k_leak * (1 - x_ext) * dp
               + k_leak * x_ext * (p_low + dp - p['pump.case_pressure_pa'])) / d_p
        return drive - d_p * dp - stribeck_torque(w_p, 3.1, 1.3, 1.0, 0.1)

    return d_a * brentq(balance, 1.0, 1e7)


def test_leakage_lowers_the_steady_output_as_predicted():
    """With the thesis's pump friction read literally at the pump shaft (1 N m s/rad),
    the pump must spin to feed the leakage and its viscous torque eats the drive:
    the static output falls with the volumetric efficiency exactly as the balance says.
    (At 6 A, 2.57 N m at the pump, it would not even break away from 3.1 N m.)"""
    outputs = {}
    for eta_v in (0.99, 0.92):
        p = load_profile('thesis_sim', {'pump.friction.referred_to': 'pump_shaft',
                                        'pump.volumetric_efficiency': eta_v,
                                        'pump.total_efficiency': 0.8 * eta_v / 0.92})
        plant = Plant(p)
        _, truth = plant.run(np.full(30000, 10.0 / 1.2))  # 10 A
        outputs[eta_v] = truth[-1, 9]
        assert truth[-1, 9] == pytest.approx(_literal_static_torque(p, 10.0), rel=3e-3)
    assert outputs[0.92] < 0.5 * outputs[0.99]


def _violent_reversal(params, cycles=3):
    plant = Plant(params)
    n = 400
    sp = np.concatenate([np.full(n, 10.0), np.full(n, -10.0)] * cycles)
    _, truth = plant.run(sp)
    return plant, truth


@pytest.mark.parametrize('profile', ['thesis_sim', 'thesis_bench'])
def test_check_valves_keep_lines_above_charge_under_reversal(profile):
    p = load_profile(profile)
    plant, truth = _violent_reversal(p)
    p_low = truth[:, [3, 4]].min()
    # the low line is refilled at the accumulator pressure minus the cracking pressure
    assert p_low > truth[:, 11].min() - p['check_valve.cracking_pressure_pa'] - 0.5 * BAR
    assert truth[:, [3, 4]].max() > 15 * BAR  # the reversal really loads the lines
    assert plant.state[X_VACC] < p.accumulator_initial_fluid_m3()


def test_pressures_stay_positive_without_check_valves():
    """Check valves disabled: the suction side falls toward vacuum, the air swells,
    and every absolute pressure stays above the vapour-pressure floor."""
    p = load_profile('thesis_sim', {'check_valve.cracking_pressure_pa': 1e7})
    _, truth = _violent_reversal(p)
    p_min = truth[:, [3, 4]].min()
    assert p_min >= p['fluid.vapour_pressure_pa']
    assert p_min < 1.0 * BAR  # it did cavitate toward the floor
    assert np.all(np.isfinite(truth))


def test_accumulator_empties_through_the_external_leakage():
    p = load_profile('thesis_sim')
    plant = Plant(p)
    _, truth = plant.run(np.full(15000, 5.0))
    v0 = plant.state[X_VACC]
    _, truth = plant.run(np.full(10000, 5.0))
    lost = v0 - plant.state[X_VACC]
    k_ext = p['pump.external_leakage_fraction'] * p.leakage_coefficient_m3_per_s_pa
    case = p['pump.case_pressure_pa']
    expected = (k_ext * (truth[:, 3] + truth[:, 4] - 2 * case)).sum() * 1e-3
    assert lost == pytest.approx(expected, rel=0.02)
    assert np.all(np.diff(truth[:, 11]) <= 0.0)  # the charge pressure only falls
    sealed = load_profile('thesis_sim', {'pump.external_leakage_fraction': 0.0})
    plant = Plant(sealed)
    plant.run(np.full(15000, 5.0))
    v0 = plant.state[X_VACC]
    plant.run(np.full(10000, 5.0))
    assert abs(v0 - plant.state[X_VACC]) < 1e-10


def test_bulk_modulus_law():
    beta_l, p0 = 3e9, 101325.0
    beta, dbeta = bulk_modulus(2e6, beta_l, 0.0, 1.0, p0, 0.0)
    assert beta == pytest.approx(beta_l) and dbeta == pytest.approx(0.0, abs=1e-9)
    ratio = 0.005 / 0.995
    beta0, _ = bulk_modulus(p0, beta_l, ratio, 1.0, p0, 0.0)
    assert beta0 == pytest.approx((1 + ratio) / (1 / beta_l + ratio / p0))
    for p in (1e3, 1e5, 5e5, 3e6):
        b, db = bulk_modulus(p, beta_l, ratio, 1.0, p0, 0.0)
        h = p * 1e-6
        num = (bulk_modulus(p + h, beta_l, ratio, 1.0, p0, 0.0)[0]
               - bulk_modulus(p - h, beta_l, ratio, 1.0, p0, 0.0)[0]) / (2 * h)
        assert db == pytest.approx(num, rel=1e-5)
    low, _ = bulk_modulus(1.0, beta_l, ratio, 1.0, p0, 0.0)
    assert low / 1.0 == pytest.approx(1.0, rel=3e-3)  # beta -> n p as p -> 0


def test_hose_loss_is_negligible_but_not_laminar_at_gait_speed():
    """Table 3.1 flow (6.19 rad/s x 3.75e-5) in a 6 mm, 600 mm hose of 1.657 mm^2/s:
    Re ~ 3e4 (the thesis's laminar check used 1.657e-4 m^2/s), drop below 1 bar."""
    fig = hose_loss_figures(6.19 * 3.75e-5, 0.006, 0.6, 1070.0, 1.657e-6)
    assert fig['reynolds'] == pytest.approx(4 * 6.19 * 3.75e-5 / (math.pi * 0.006 * 1.657e-6))
    assert fig['reynolds'] > 2300
    assert fig['laminar_resistance_pa_s_per_m3'] == pytest.approx(
        128 * 1070 * 1.657e-6 * 0.6 / (math.pi * 0.006 ** 4))
    assert fig['drop_pa'] < 1.0 * BAR
    assert fig['laminar_drop_pa'] < 0.1 * BAR


def test_dissolving_air_softens_the_mixture_below_p_sol_and_vanishes_above():
    """Air that goes into solution as the pressure rises (all of it at 30 bar): the
    bulk modulus is -v / (dv/dp) of the mixture's own specific volume, its derivative
    is exact, the mixture is softer below 30 bar than its free air alone would make it
    (dissolving air is volume lost), continuous at 30 bar and pure liquid above."""
    beta_l, p0, p_sol, n = 3e9, 101325.0, 30e5, 1.2
    ratio = 0.02 / 0.98
    for p in (2e5, 8e5, 15e5, 25e5, 29.9e5, 40e5):
        b, db = bulk_modulus(p, beta_l, ratio, n, p0, p_sol)
        h = p * 1e-6
        dv = (specific_volume(p + h, beta_l, ratio, n, p0, p_sol)
              - specific_volume(p - h, beta_l, ratio, n, p0, p_sol)) / (2 * h)
        assert b == pytest.approx(-specific_volume(p, beta_l, ratio, n, p0, p_sol) / dv,
                                  rel=1e-5)
        num = (bulk_modulus(p + h, beta_l, ratio, n, p0, p_sol)[0]
               - bulk_modulus(p - h, beta_l, ratio, n, p0, p_sol)[0]) / (2 * h)
        assert db == pytest.approx(num, rel=1e-4, abs=1e-3)
        if p < p_sol:   # softer than its free air alone, held undissolved
            free = ratio * free_air_share(p, p0, p_sol)[0]
            assert b < bulk_modulus(p, beta_l, free, n, p0, 0.0)[0]
    below = bulk_modulus(p_sol * (1 - 1e-9), beta_l, ratio, n, p0, p_sol)[0]
    above = bulk_modulus(p_sol * (1 + 1e-9), beta_l, ratio, n, p0, p_sol)[0]
    assert below == pytest.approx(above, rel=1e-6)
    assert bulk_modulus(40e5, beta_l, ratio, n, p0, p_sol)[0] == pytest.approx(beta_l, rel=1e-3)
