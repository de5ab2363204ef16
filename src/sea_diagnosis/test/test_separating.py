"""The slow triangle separates backlash from a wrong spring stiffness and from the
rotation sensor's play or dead band.

Both make the load cell disagree with the spring torque the driver computes from the
deflection.  Through zero deflection, backlash takes off a constant ``k play / 2`` of
each sign (the sensor sees the play, the spring does not load), a wrong stiffness a
constant ratio.  A least-squares fit ``T_lc = a T_s + b sign(T_s)`` on the triangle
returns ``a = 1, b = -k play / 2`` for the first and ``a = k_true / k_cal, b = 0`` for
the second: the two are told apart by one run.

The sensor's play shifts the reading by ``w/2`` against the motion, whatever the sign of
the torque (rising it reads ``k (d - w/2)``): ``T_lc - T_s = +k w/2`` on the way up,
``-k w/2`` on the way down.  Backlash shifts it by the sign of the torque, the zero-zone
dead band by the opposite sign: the four quadrants (sign of the torque x direction of
the motion) tell the three apart.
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


def _triangle(overrides: dict) -> tuple[np.ndarray, np.ndarray, float]:
    """Spring-torque reading and load cell on the slow triangle; the spring stiffness."""
    plan = build_plan('slow_triangle', {'law': 'pd_ff', 'kp': 0.2, 'kd_s': 0.02,
                                        'period_s': 4.0, 'cycles': 1, 'amplitude_nm': 15.0})
    nominal = bench.bench_plant('as_built', plan)
    params = bench.bench_plant('as_built', plan, overrides)
    settings = plan.controller.to_config()
    setup = setup_from_plan(plan, bench.driver_config(nominal),
                            bench.controller_config(nominal, settings))
    sig = simulate(setup, params).signals
    return (np.asarray(sig['spring_torque_nm']), np.asarray(sig['load_cell_torque_nm']),
            float(nominal['spring.stiffness_nm_per_rad']))


def _triangle_fit(overrides: dict) -> tuple[float, float, float]:
    t_s, t_lc, k = _triangle(overrides)
    use = np.abs(t_s) > 3.0  # outside the play and the friction breakaway
    a, b = np.linalg.lstsq(np.stack([t_s[use], np.sign(t_s[use])], axis=1), t_lc[use],
                           rcond=None)[0]
    return float(a), float(b), k


def _quadrant_offsets(overrides: dict) -> tuple[dict[tuple[int, int], float], float]:
    """Median of ``T_lc - T_s`` by (sign of the torque, direction of the motion), over
    3-12 N·m of the reading (away from zero and from the reversals at 15 N·m)."""
    t_s, t_lc, k = _triangle(overrides)
    direction = np.sign(np.gradient(np.convolve(t_lc, np.ones(101) / 101, 'same')))
    mid = (np.abs(t_s) > 3.0) & (np.abs(t_s) < 12.0)
    out = {}
    for sign in (1, -1):
        for motion in (1, -1):
            m = mid & (np.sign(t_s) == sign) & (direction == motion)
            assert m.sum() > 200
            out[(sign, motion)] = float(np.median((t_lc - t_s)[m]))
    return out, k


def test_backlash_is_an_offset_of_each_sign_on_the_triangle() -> None:
    a, b, k = _triangle_fit({'spring.backlash_rad': PLAY_RAD})
    assert a == pytest.approx(1.0, abs=0.03)
    assert b == pytest.approx(-k * PLAY_RAD / 2, rel=0.1)


def test_wrong_stiffness_is_a_ratio_on_the_triangle() -> None:
    k_nom = load_profile('as_built')['spring.stiffness_nm_per_rad']
    a, b, k = _triangle_fit({'spring.stiffness_nm_per_rad': 0.8 * k_nom})
    assert a == pytest.approx(0.8, abs=0.03)
    assert abs(b) < 0.1 * k * PLAY_RAD / 2


def test_sensor_play_is_an_offset_against_the_motion_on_the_triangle() -> None:
    """Play of width w: +k w/2 on the way up and -k w/2 on the way down at either sign
    of the torque; backlash of the same width: -k w/2 x the sign of the torque in either
    direction; a zero-zone dead band of w/2: +k w/2 x the sign of the torque."""
    play, k = _quadrant_offsets({'sensors.spring_encoder_play_rad': PLAY_RAD})
    half = k * PLAY_RAD / 2
    for (_, motion), off in play.items():
        assert off == pytest.approx(motion * half, rel=0.1)
    backlash, _ = _quadrant_offsets({'spring.backlash_rad': PLAY_RAD})
    zero_zone, _ = _quadrant_offsets({'sensors.spring_encoder_deadband_rad': PLAY_RAD / 2})
    for (sign, _), off in backlash.items():
        assert off == pytest.approx(-sign * half, rel=0.1)
    for (sign, _), off in zero_zone.items():
        assert off == pytest.approx(sign * half, rel=0.1)
