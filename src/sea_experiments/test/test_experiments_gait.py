"""Winter knee-moment tracking: stance on the fixed end (thesis 6.6), swing on the
pendulum (6.7)."""

from __future__ import annotations

import numpy as np
import pytest

from sea_experiments.experiments import build_plan
from sea_plant_sim import winter

CYCLE_S = 1.1396
THESIS = {'moment_scale': 1.0}  # Winter's full moment (the default plays a fraction)


def test_stance_profile_is_winter_heel_strike_to_toe_off():
    plan = build_plan('stance_torque_tracking', THESIS)
    stances = [s for s in plan.segments if s.name.startswith('stance_')]
    assert len(stances) == 10
    toe_off = winter.toe_off_percent()
    assert plan.params['toe_off_pct'] == pytest.approx(toe_off)
    for seg in stances:
        assert seg.duration_s == pytest.approx(toe_off / 100 * CYCLE_S)  # 0.701 s
        # the 14 % sample: 0.615 N·m/kg × 120 kg = 73.8 N·m
        assert float(plan.reference_nm(seg.start_s + 0.14 * CYCLE_S)) == pytest.approx(73.8)
        assert float(plan.reference_nm(seg.start_s)) == pytest.approx(-0.196 * 120)
        t_s = seg.start_s + data_time()
        inside = t_s < seg.end_s
        np.testing.assert_allclose(plan.reference_nm(t_s[inside]),
                                   120 * winter.default_gait_data().knee_moment_nm_per_kg[
                                       : np.count_nonzero(inside)], atol=1e-9)
    assert plan.output_mode == 'fixed' and plan.angle_limits_rad is None
    f_h, f_v = plan.ground_reaction_n(np.linspace(0, plan.duration_s, 5000))
    np.testing.assert_array_equal(f_h, 0.0)
    np.testing.assert_array_equal(f_v, 0.0)


def data_time():
    return winter.default_gait_data().time_s


def test_ramps_and_rests_around_each_repetition():
    plan = build_plan('stance_torque_tracking', {'repetitions': 2, 'ramp_s': 0.4,
                                                 'rest_s': 0.5, **THESIS})
    names = [s.name for s in plan.segments]
    assert names == ['settle', 'ramp_in_01', 'stance_01', 'ramp_out_01', 'rest_01',
                     'ramp_in_02', 'stance_02', 'ramp_out_02', 'rest_02']
    ramp_in = plan.segments[1]
    assert float(plan.reference_nm(ramp_in.start_s)) == pytest.approx(0.0)
    assert float(plan.reference_nm(ramp_in.start_s + 0.2)) == pytest.approx(-0.5 * 23.52)
    # continuous through every boundary (no step): slope of the profile < 2000 N·m/s
    eps_s = 1e-7
    for seg in plan.segments[1:]:
        before = float(plan.reference_nm(seg.start_s - eps_s))
        after = float(plan.reference_nm(seg.start_s + eps_s))
        assert after == pytest.approx(before, abs=2000.0 * 2 * eps_s), seg.name
    rest = plan.segments[4]
    np.testing.assert_array_equal(plan.reference_nm(np.linspace(rest.start_s, rest.end_s, 20,
                                                                endpoint=False)), 0.0)


def test_stance_on_the_pendulum_applies_the_ground_reaction():
    plan = build_plan('stance_torque_tracking', {'output_mode': 'pendulum',
                                                 'repetitions': 2})
    assert plan.output_mode == 'pendulum'
    assert plan.angle_limits_rad == (-0.5, 2.0)
    seg = plan.segments[2]
    assert seg.meta['ground_reaction']
    t_local = np.array([0.0, 0.16, 0.5])
    f_h, f_v = plan.ground_reaction_n(seg.start_s + t_local)
    exp_h, exp_v = winter.ground_reaction_n(120.0, t_local)
    np.testing.assert_allclose(f_h, exp_h)
    np.testing.assert_allclose(f_v, exp_v)
    assert float(f_v[1]) > 1200.0  # about 10.8 N/kg × 120 kg at 14 %
    rest = plan.segments[4]
    assert plan.ground_reaction_n(0.5 * (rest.start_s + rest.end_s))[1] == 0.0
    # the pendulum is Winter's shank of the 120 kg, 1.80 m person
    assert plan.pendulum['mass_kg'] == pytest.approx(5.58)
    assert plan.pendulum['inertia_about_knee_kgm2'] == pytest.approx(
        winter.shank_parameters(120.0, 1.8).inertia_about_knee_kgm2)


def test_swing_profile_toe_off_to_heel_strike_with_angle_limits():
    plan = build_plan('swing_torque_tracking', {'angle_limits_rad': [-0.3, 1.5], **THESIS})
    assert plan.output_mode == 'pendulum'
    assert tuple(plan.angle_limits_rad) == (-0.3, 1.5)
    swings = [s for s in plan.segments if s.name.startswith('swing_')]
    assert len(swings) == 10
    toe_off = winter.toe_off_percent()
    seg = swings[0]
    assert seg.duration_s == pytest.approx((100 - toe_off) / 100 * CYCLE_S)  # 0.438 s
    assert float(plan.reference_nm(seg.start_s)) == pytest.approx(
        float(winter.knee_moment_nm(120.0, toe_off)))
    # 90 % of the cycle: knee moment -0.158 N·m/kg
    t_90 = seg.start_s + (90.0 - toe_off) / 100 * CYCLE_S
    assert float(plan.reference_nm(t_90)) == pytest.approx(-0.158 * 120)
    f_h, f_v = plan.ground_reaction_n(np.linspace(0, plan.duration_s, 999))
    assert not f_h.any() and not f_v.any()


def test_body_mass_scales_and_peak_limit():
    light = build_plan('stance_torque_tracking', {'body_mass_kg': 60.0, 'repetitions': 1,
                                                  **THESIS})
    seg = light.segments[2]
    assert float(light.reference_nm(seg.start_s + 0.14 * CYCLE_S)) == pytest.approx(36.9)
    assert build_plan('stance_torque_tracking', {'body_mass_kg': 121.0, **THESIS})  # 74.7 N·m peak
