"""The slow triangle separates backlash from a wrong spring stiffness.

Both make the load cell disagree with the spring torque the driver computes from the
deflection.  Through zero deflection, backlash takes off a constant ``k play / 2`` of
each sign (the sensor sees the play, the spring does not load), a wrong stiffness a
constant ratio.  A least-squares fit ``T_lc = a T_s + b sign(T_s)`` on the triangle
returns ``a = 1, b = -k play / 2`` for the first and ``a = k_true / k_cal, b = 0`` for
the second: the two are told apart by one run.
"""

from __future__ import annotations

import numpy as np
import pytest

from sea_diagnosis.data import setup_from_plan
from sea_diagnosis.runner import simulate
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_plant_sim.params import load_profile

PLAY_RAD = 0.02


def _triangle_fit(overrides: dict) -> tuple[float, float, float]:
    plan = build_plan('slow_triangle', {'law': 'pd_ff', 'kp': 0.2, 'kd_s': 0.02,
                                        'period_s': 4.0, 'cycles': 1, 'amplitude_nm': 15.0})
    nominal = bench.bench_plant('as_built', plan)
    params = bench.bench_plant('as_built', plan, overrides)
    settings = plan.controller.to_config()
    setup = setup_from_plan(plan, bench.driver_config(nominal),
                            bench.controller_config(nominal, settings))
    sig = simulate(setup, params).signals
    t_s = np.asarray(sig['spring_torque_nm'])
    t_lc = np.asarray(sig['load_cell_torque_nm'])
    use = np.abs(t_s) > 3.0  # outside the play and the friction breakaway
    a, b = np.linalg.lstsq(np.stack([t_s[use], np.sign(t_s[use])], axis=1), t_lc[use],
                           rcond=None)[0]
    return float(a), float(b), float(nominal['spring.stiffness_nm_per_rad'])


def test_backlash_is_an_offset_of_each_sign_on_the_triangle() -> None:
    a, b, k = _triangle_fit({'spring.backlash_rad': PLAY_RAD})
    assert a == pytest.approx(1.0, abs=0.03)
    assert b == pytest.approx(-k * PLAY_RAD / 2, rel=0.1)


def test_wrong_stiffness_is_a_ratio_on_the_triangle() -> None:
    k_nom = load_profile('as_built')['spring.stiffness_nm_per_rad']
    a, b, k = _triangle_fit({'spring.stiffness_nm_per_rad': 0.8 * k_nom})
    assert a == pytest.approx(0.8, abs=0.03)
    assert abs(b) < 0.1 * k * PLAY_RAD / 2
