"""Physics of the effect forms that are off in every shipped profile (issue 11.2):
orifice leakage, spring backlash, rotation-sensor dead band and play, hose compliance,
amplifier gain error, the vane friction's presliding.  Analytic laws, the analytic
Jacobian against finite differences, and the all-off plant unchanged."""

import math

import numpy as np
import pytest

from sea_plant_sim.dynamics import (
    NU,
    NX,
    U_EN,
    U_ICMD,
    X_THO,
    X_THV,
    X_WO,
    X_WP,
    X_WV,
    X_YA,
    X_YB,
    X_Z,
    X_ZV,
    amplifier_command,
    initial_state,
    rhs,
    spring_torque,
)
from sea_plant_sim.params import K_AF_TC, K_V_LINE, load_profile
from sea_plant_sim.plant import Plant
from sea_plant_sim.sensors import NMEM, NRAW, play, raw_sample

BAR = 1e5


def _state(p, pa_pa: float, pb_pa: float) -> np.ndarray:
    x = np.zeros(NX)
    initial_state(p.kernel, x)
    x[X_YA] = math.log(pa_pa)
    x[X_YB] = math.log(pb_pa)
    return x


def _line_a_flow(p, pa_pa: float, pb_pa: float) -> float:
    """Net flow into line A (m^3/s) at rest, from d ln p_A/dt = beta/(p V) q_A."""
    x = _state(p, pa_pa, pb_pa)
    f = np.zeros(NX)
    jm = np.zeros((NX, NX))
    rhs(x, np.zeros(NU), p.kernel, f, jm, False)
    return f[X_YA]


def _orifice_flow(p_on, p_off, pa_pa: float, pb_pa: float) -> float:
    """Orifice leakage from A to B: the rate difference of the same state, times p V/beta."""
    from sea_plant_sim.fluid import bulk_modulus
    from sea_plant_sim.params import K_AIR_N, K_AIR_R, K_BETA_L, K_DA, K_P0, K_THALF

    k = p_on.kernel
    beta, _ = bulk_modulus(pa_pa, k[K_BETA_L], k[K_AIR_R], k[K_AIR_N], k[K_P0], 0.0)
    vol = k[K_V_LINE] + k[K_DA] * k[K_THALF]
    rate = _line_a_flow(p_off, pa_pa, pb_pa) - _line_a_flow(p_on, pa_pa, pb_pa)
    return rate * pa_pa * vol / beta


def test_orifice_leakage_follows_the_square_root_law() -> None:
    """q = k_o dp / sqrt(|dp| + p_t): at the nominal pressure it loses the stated share of
    the nominal flow; four times the pressure doubles the flow (turbulent), while the
    laminar leakage would quadruple; below p_t it is laminar (linear)."""
    base = load_profile('as_built')
    on = base.with_overrides({'pump.orifice_leakage_fraction': 0.1,
                              'pump.orifice_transition_pa': 1e3})
    dp_nom = base['pump.nominal_pressure_pa']
    q_nom_flow = base['pump.displacement_m3_per_rad'] * base['pump.nominal_speed_rad_s']
    p_b = 5 * BAR
    q = _orifice_flow(on, base, p_b + dp_nom, p_b)
    assert q == pytest.approx(0.1 * q_nom_flow, rel=2e-3)
    q4 = _orifice_flow(on, base, p_b + 0.16 * dp_nom, p_b)
    q1 = _orifice_flow(on, base, p_b + 0.04 * dp_nom, p_b)
    assert q4 / q1 == pytest.approx(2.0, rel=0.01)
    # far below the transition: linear in dp, k_o / sqrt(p_t)
    q_a = _orifice_flow(on, base, p_b + 10.0, p_b)
    q_b = _orifice_flow(on, base, p_b + 20.0, p_b)
    assert q_b / q_a == pytest.approx(2.0, rel=0.01)
    # odd in dp
    assert _orifice_flow(on, base, p_b, p_b + 0.04 * dp_nom) == pytest.approx(
        -_orifice_flow(on, base, p_b + 0.04 * dp_nom, p_b), rel=1e-6)


def test_steady_pump_leakage_is_the_plants_own_flow() -> None:
    """``PlantParams.pump_leakage_m3_per_s`` (what a diagnosis reports of a fitted leak)
    is the flow the plant loses at rest: laminar plus orifice leakage from A to B, read
    from the state's rates with the external leak off (it drains to the case, not across
    the pump), at pressures of the bench's runs and at the nominal point."""
    base = load_profile('as_built').with_overrides({'pump.external_leakage_fraction': 0.0})
    leaky = base.with_overrides({'pump.volumetric_efficiency': 0.8,
                                 'pump.total_efficiency': 0.8 * 0.9,
                                 'pump.orifice_leakage_fraction': 0.05})
    tight = base.with_overrides({'pump.volumetric_efficiency': 1.0,
                                 'pump.total_efficiency': 0.9})
    p_b = 5 * BAR
    for dp in (0.05 * BAR, 1.0 * BAR, 2.5 * BAR, base['pump.nominal_pressure_pa']):
        q_plant = _orifice_flow(leaky, tight, p_b + dp, p_b)
        assert leaky.pump_leakage_m3_per_s(dp) == pytest.approx(q_plant, rel=2e-3)
    # at the nominal point: the two shares of the nominal flow, less the orifice's
    # smoothing (p_t = 0.1 bar against 40 bar)
    q_nom = base['pump.displacement_m3_per_rad'] * base['pump.nominal_speed_rad_s']
    assert leaky.pump_leakage_m3_per_s(base['pump.nominal_pressure_pa']) == pytest.approx(
        0.25 * q_nom, rel=1e-3)


def test_backlash_is_a_dead_zone_of_the_spring() -> None:
    """No elastic torque within +-play/2, then k (|d| - play/2)."""
    play = 0.02
    p = load_profile('as_built', {'spring.backlash_rad': play, 'spring.damping_nm_s_per_rad': 0.0})
    k_s = p['spring.stiffness_nm_per_rad']
    x = np.zeros(NX)
    initial_state(p.kernel, x)
    for defl in (-0.009, 0.0, 0.004, 0.0099):
        x[X_THV] = defl
        assert spring_torque(x, p.kernel) == 0.0
    for defl in (0.03, -0.05):
        x[X_THV] = defl
        expect = k_s * (defl - math.copysign(play / 2, defl))
        assert spring_torque(x, p.kernel) == pytest.approx(expect, rel=1e-12)


def test_inside_the_play_the_spring_carries_no_damping_or_hysteresis_and_its_loop_holds(
) -> None:
    """A coupling with play in front of a damped spring with a Dahl loop: inside the
    play the spring is not loaded, so it does not deform: no elastic, damping or
    hysteresis torque reaches the output, and the loop's state holds; once engaged all
    three act, k (|d| - play/2) + z + c rate."""
    play = 0.02
    p = load_profile('as_built', {'spring.backlash_rad': play,
                                  'spring.damping_nm_s_per_rad': 0.8,
                                  'spring.hysteresis_torque_nm': 0.1,
                                  'spring.hysteresis_stiffness_nm_per_rad': 640.0})
    k = p.kernel
    x = np.zeros(NX)
    initial_state(k, x)
    x[X_Z] = 0.05
    x[X_WV] = 0.3
    u = np.zeros(NU)
    f = np.zeros(NX)
    for defl, inside in ((0.004, True), (-0.0099, True), (0.03, False)):
        x[X_THV] = defl
        rhs(x, u, k, f, np.zeros((NX, NX)), False)
        if inside:
            assert spring_torque(x, k) == 0.0
            assert f[X_Z] == 0.0
        else:
            elastic = p['spring.stiffness_nm_per_rad'] * (defl - play / 2)
            assert spring_torque(x, k) == pytest.approx(elastic + 0.05 + 0.8 * 0.3, rel=1e-12)
            assert f[X_Z] != 0.0


def test_deadband_sensor_reads_zero_inside_and_offset_outside() -> None:
    """Counts of the spring sensor: 0 within +-deadband, then of |d| - deadband."""
    db = 0.004
    p = load_profile('as_built', {'sensors.spring_encoder_deadband_rad': db,
                                  'sensors.spring_encoder_counts_per_rev': 4096})
    x = np.zeros(NX)
    initial_state(p.kernel, x)
    out = np.zeros(NRAW)
    cpr = 4096.0
    for defl in (-0.0039, 0.0, 0.002, 0.0039):
        x[X_THV] = defl
        raw_sample(x, np.zeros(NMEM), np.zeros(NU), p.kernel, 0, 1, out)
        assert out[1] == 0.0
    for defl in (0.02, -0.03):
        x[X_THV] = defl
        raw_sample(x, np.zeros(NMEM), np.zeros(NU), p.kernel, 0, 1, out)
        expect = math.floor((defl - math.copysign(db, defl)) * cpr / (2 * math.pi) + 0.5)
        assert out[1] == expect
        assert abs(out[1]) < abs(math.floor(defl * cpr / (2 * math.pi) + 0.5))


def _triangle(amplitude_rad: float, step_rad: float, legs: int) -> np.ndarray:
    """0 -> +A -> -A -> +A ...: ``legs`` half-periods after the first rise."""
    rise = np.arange(0.0, amplitude_rad, step_rad)
    down = np.arange(amplitude_rad, -amplitude_rad, -step_rad)
    parts = [rise] + [down if i % 2 == 0 else -down for i in range(legs)]
    return np.concatenate(parts)


def test_play_sensor_lags_by_half_the_width_and_is_flat_at_reversals() -> None:
    """A triangle of deflection through the spring sensor's play of width w (fine counts):
    rising it reads d - w/2, falling d + w/2; after each reversal the reading stays flat
    for w of travel; the zero-zone dead band off."""
    w, amp = 0.01, 0.04
    cpr = 2.0 ** 24
    p = load_profile('as_built', {'sensors.spring_encoder_play_rad': w,
                                  'sensors.spring_encoder_counts_per_rev': int(cpr)})
    defl = _triangle(amp, 1e-4, 3)
    x = np.zeros(NX)
    initial_state(p.kernel, x)
    mem = np.zeros(NMEM)
    out = np.zeros(NRAW)
    reading = np.empty_like(defl)
    for n, d in enumerate(defl):
        x[X_THV] = d
        raw_sample(x, mem, np.zeros(NU), p.kernel, 0, n, out)
        reading[n] = out[1] * 2.0 * math.pi / cpr
    count = 2.0 * math.pi / cpr
    rising = np.diff(defl, prepend=-1.0) > 0.0
    # first rise from rest: 0 until d = w/2, then d - w/2
    first = np.arange(defl.size) < int(round(amp / 1e-4))
    assert np.all(np.abs(reading[first & (defl <= w / 2)]) <= count)
    assert np.allclose(reading[first & (defl > w / 2)], defl[first & (defl > w / 2)] - w / 2,
                       atol=count)
    # later legs, away from the reversals: the lag is w/2 against the motion
    later = ~first & (np.abs(defl) < amp - w - 1e-9)
    expect = np.where(rising, defl - w / 2, defl + w / 2)
    assert np.allclose(reading[later], expect[later], atol=count)
    # at the reversal from +A: flat at A - w/2 until the deflection has fallen by w
    top = int(np.argmax(defl))
    flat = (np.arange(defl.size) >= top) & (np.arange(defl.size) < top + int(0.0099 / 1e-4))
    assert np.allclose(reading[flat], amp - w / 2, atol=count)
    assert reading[top + int(0.0101 / 1e-4) + 1] < amp - w / 2 - 0.5e-4


def test_play_of_zero_width_reads_the_deflection_exactly() -> None:
    for d, r in ((0.013, -0.2), (-0.4, 0.0), (0.0, 0.3)):
        assert play(d, r, 0.0) == d
    assert play(0.004, 0.0, 0.01) == 0.0
    assert play(0.006, 0.0, 0.01) == pytest.approx(0.001, abs=1e-15)
    assert play(-0.006, 0.0, 0.01) == pytest.approx(-0.001, abs=1e-15)


def test_reset_and_set_state_settle_the_play_reading() -> None:
    """Reset clears the play's reading: a plant whose reading sat at 0.05 rad reads 0
    counts after reset (a stale reading would read 0.05 - w/2 = 0.04 rad at zero
    deflection); a replaced state reads its own deflection, not the old reading."""
    w = 0.02
    p = load_profile('as_built', {'sensors.spring_encoder_play_rad': w})
    cpr = p['sensors.spring_encoder_counts_per_rev']

    def counts(angle_rad: float) -> float:
        return math.floor(angle_rad * cpr / (2 * math.pi) + 0.5)

    plant = Plant(p)
    x = plant.state
    x[X_THV] = x[X_THO] + 0.05
    plant.set_state(x)
    assert plant.sample().spring_encoder_counts == counts(0.05)
    x[X_THV] = x[X_THO] + 0.045  # within w/2 of the old reading, which set_state drops
    plant.set_state(x)
    assert plant.sample().spring_encoder_counts == counts(0.045) != counts(0.05)
    plant.reset()
    assert plant.sample().spring_encoder_counts == 0.0
    assert counts(w / 2) != 0.0  # what a stale reading of 0.045 rad would read


def test_play_batch_run_equals_stepping() -> None:
    """With the play on, a batch run and the same inputs stepped one period at a time give
    the same spring counts (the sensor memory is carried by both paths)."""
    p = load_profile('as_built', {'sensors.spring_encoder_play_rad': 0.004,
                                  'output.mode': 'pendulum'})
    sp = 0.6 * np.sin(np.linspace(0.0, 6.0 * math.pi, 600))
    a = Plant(p)
    raw, _ = a.run(sp)
    b = Plant(p)
    stepped = np.array([b.step(v, True) for v in sp])
    assert np.array_equal(raw, stepped)
    c = Plant(p.with_overrides({'sensors.spring_encoder_play_rad': 0.0}))
    raw0, _ = c.run(sp)
    assert np.any(raw0[:, 1] != raw[:, 1])
    assert np.array_equal(np.delete(raw0, 1, axis=1), np.delete(raw, 1, axis=1))


def test_extra_line_volume_and_gain_error_enter_the_kernel() -> None:
    base = load_profile('as_built')
    more = base.with_overrides({'lines.extra_volume_m3': 2e-5})
    assert more.kernel[K_V_LINE] == pytest.approx(base.line_volume_m3 + 2e-5, rel=1e-12)
    gain = base.with_overrides({'amplifier.gain_error': 0.8})
    assert amplifier_command(1.0, 1.0, gain.kernel) == pytest.approx(
        0.8 * amplifier_command(1.0, 1.0, base.kernel), rel=1e-12)


def test_all_off_kernel_is_unchanged_by_the_new_entries() -> None:
    """The effect forms off: the profile's kernel vector equals one with the new
    parameters given explicitly at their off values, bit for bit."""
    base = load_profile('thesis_bench')
    off = base.with_overrides({'pump.orifice_leakage_fraction': 0.0, 'spring.backlash_rad': 0.0,
                               'sensors.spring_encoder_deadband_rad': 0.0,
                               'sensors.spring_encoder_play_rad': 0.0,
                               'lines.extra_volume_m3': 0.0, 'amplifier.gain_error': 1.0,
                               'amplifier.transport_delay_s': 0.0,
                               'actuator.friction.presliding_deflection_rad': 0.0})
    assert np.array_equal(base.kernel, off.kernel)
    assert base.kernel[K_V_LINE] == base.line_volume_m3


@pytest.mark.parametrize('defl', [0.03, -0.002])
def test_jacobian_with_backlash_and_orifice_matches_finite_differences(defl: float) -> None:
    p = load_profile('as_built', {'pump.orifice_leakage_fraction': 0.2,
                                  'spring.backlash_rad': 0.01,
                                  'spring.hysteresis_torque_nm': 0.1,
                                  'spring.hysteresis_stiffness_nm_per_rad': 640.0})
    k = p.kernel
    x = _state(p, 12 * BAR, 6 * BAR)
    x[X_Z] = 0.03
    x[X_WP] = 3.0
    x[X_THV] = defl
    x[X_THO] = 0.001
    x[X_WV] = 0.2
    x[X_WO] = -0.1
    u = np.zeros(NU)
    u[U_ICMD] = 2.0
    u[U_EN] = 1.0
    f0 = np.zeros(NX)
    jm = np.zeros((NX, NX))
    rhs(x, u, k, f0, jm, True)
    # the vane's own row holds its friction's secant in the X_WV column, by design
    for col in (X_YA, X_YB, X_THV, X_THO, X_WV, X_WO, X_Z):
        h = 1e-7 * max(1.0, abs(x[col]))
        xp = x.copy()
        xp[col] += h
        xm = x.copy()
        xm[col] -= h
        fp = np.zeros(NX)
        fm = np.zeros(NX)
        rhs(xp, u, k, fp, np.zeros((NX, NX)), False)
        rhs(xm, u, k, fm, np.zeros((NX, NX)), False)
        fd = (fp - fm) / (2 * h)
        for row in (X_YA, X_YB, X_WV, X_WO, X_Z):
            if (row, col) == (X_WV, X_WV):
                continue
            assert jm[row, col] == pytest.approx(fd[row], rel=1e-4, abs=1e-6 * (
                1.0 + abs(fd[row])))


def test_transport_delay_shifts_the_set_point_by_whole_periods() -> None:
    """amplifier.transport_delay_s = 3 periods: the current of the delayed plant is the
    undelayed one three periods later, in step and in batch mode alike."""
    from sea_plant_sim.plant import Plant

    base = load_profile('as_built')
    late = base.with_overrides({'amplifier.transport_delay_s': 3e-3})
    sp = np.zeros(40)
    sp[5:] = 1.0
    _, t0 = Plant(base).run(sp)
    _, t1 = Plant(late).run(sp)
    assert np.array_equal(t1[3:, 0], t0[:-3, 0])
    stepped = Plant(late)
    cur = []
    for v in sp:
        stepped.step(float(v), True)
        cur.append(stepped.truth_vector()[0])
    assert np.array_equal(np.array(cur), t1[:, 0])


PRESLIDING_RAD = 2e-4


def _bristle_rate(p, zv_nm: float, wv_rad_s: float) -> tuple[float, float]:
    """(dz/dt of the vane bristle, vane acceleration) at rest but for the vane speed."""
    x = _state(p, 5 * BAR, 5 * BAR)
    x[X_WV] = wv_rad_s
    x[X_ZV] = zv_nm
    f = np.zeros(NX)
    rhs(x, np.zeros(NU), p.kernel, f, np.zeros((NX, NX)), False)
    return f[X_ZV], f[X_WV]


def test_presliding_bristle_follows_the_dahl_law() -> None:
    """From rest the Coulomb part loads along the angle as T_C (1 - exp(-theta/theta_p));
    after a reversal from full sliding it crosses zero at theta_p ln 2 (Dahl's loop)."""
    from scipy.integrate import solve_ivp

    p = load_profile('as_built', {'actuator.friction.presliding_deflection_rad': PRESLIDING_RAD})
    t_c = p.kernel[K_AF_TC]
    w = 0.003  # slow: the angle, not the time, sets the bristle

    def along(sign: float, z0: float, theta_end: float) -> np.ndarray:
        def dz(_theta, z):
            return [_bristle_rate(p, z[0], sign * w)[0] / w]
        return solve_ivp(dz, (0.0, theta_end), [z0], rtol=1e-10, atol=1e-12,
                         dense_output=True).sol

    load = along(1.0, 0.0, 5 * PRESLIDING_RAD)
    for n in (0.5, 1.0, 3.0):
        assert load(n * PRESLIDING_RAD)[0] == pytest.approx(t_c * (1 - math.exp(-n)), rel=1e-6)
    back = along(-1.0, t_c, 2 * PRESLIDING_RAD)
    assert back(PRESLIDING_RAD * math.log(2.0))[0] == pytest.approx(0.0, abs=1e-6 * t_c)
    # the initial stiffness is T_C / theta_p
    assert _bristle_rate(p, 0.0, w)[0] / w == pytest.approx(t_c / PRESLIDING_RAD, rel=1e-12)


def test_presliding_sliding_friction_equals_the_stateless_law() -> None:
    """Once sliding (z = T_C sgn w, the bristle's steady state) the vane feels the same
    friction as without presliding, where tanh(w / w_Coul) has reached 1."""
    off = load_profile('as_built')
    on = off.with_overrides({'actuator.friction.presliding_deflection_rad': PRESLIDING_RAD})
    t_c = on.kernel[K_AF_TC]
    for w in (-0.8, 0.4):
        dz, acc_on = _bristle_rate(on, math.copysign(t_c, w), w)
        _, acc_off = _bristle_rate(off, 0.0, w)
        assert dz == pytest.approx(0.0, abs=1e-9)
        assert acc_on == pytest.approx(acc_off, rel=1e-9)


def test_presliding_run_converges_with_the_substeps() -> None:
    """An open-loop 2 Hz run against the load cell: the bristle changes the load-cell torque
    by more than 2 % of its swing, and four substeps per period agree with sixteen to
    0.2 % of it (the stiff bristle is resolved, not merely kept stable)."""
    t = np.arange(2000) * 1e-3
    sp = 0.4 * np.sin(2 * math.pi * 2.0 * t)
    runs = {}
    for presliding in (0.0, PRESLIDING_RAD):
        for sub in (4, 16):
            plant = Plant(load_profile('as_built', {
                'actuator.friction.presliding_deflection_rad': presliding,
                'integrator.substeps': sub}))
            runs[presliding, sub] = plant.run(sp)[1][:, 10]
    fine = runs[PRESLIDING_RAD, 16]
    swing = np.ptp(fine)
    assert swing > 1.0
    assert np.max(np.abs(fine - runs[0.0, 16])) > 0.02 * swing
    assert np.max(np.abs(runs[PRESLIDING_RAD, 4] - fine)) < 0.002 * swing


def test_presliding_with_a_narrow_hump_and_frictional_memory_converges() -> None:
    """A breakaway hump 30 x narrower than as_built's on the bristle, with the frictional
    memory on: the lagged hump's negative tangent once gave the step matrix a positive
    eigenvalue (4 and 16 substeps then differed by 8 % of the swing); with its secant
    in the Jacobian they agree to 0.5 %."""
    t = np.arange(6000) * 1e-3
    sp = 0.3 * np.sin(2 * math.pi * 1.0 * t) + 0.1 * np.sin(2 * math.pi * 7.0 * t)
    runs = []
    for sub in (4, 16):
        plant = Plant(load_profile('as_built', {
            'actuator.friction.presliding_deflection_rad': 1e-4,
            'actuator.friction.breakaway_velocity_rad_s': 0.003, 'integrator.substeps': sub}))
        runs.append(plant.run(sp)[1][:, 10])
    assert all(np.isfinite(r).all() for r in runs)
    swing = np.ptp(runs[1])
    assert swing > 2.0
    assert np.max(np.abs(runs[0] - runs[1])) < 0.005 * swing


def test_presliding_below_a_micro_radian_is_none() -> None:
    """A bristle stiffer than T_C per µrad is no presliding: the kernel is the off one bit
    for bit (an optimiser's start just inside the bound 0 must not put a 1e-13 rad bristle,
    1e13 N m/rad, in the model); at the threshold it is a bristle of T_C / 1 µrad."""
    from sea_plant_sim.params import K_AF_SIGMA, PRESLIDING_MIN_RAD

    off = load_profile('as_built')
    tiny = off.with_overrides({'actuator.friction.presliding_deflection_rad': 1e-13})
    assert np.array_equal(off.kernel, tiny.kernel)
    at = off.with_overrides({'actuator.friction.presliding_deflection_rad': PRESLIDING_MIN_RAD})
    assert at.kernel[K_AF_SIGMA] == pytest.approx(at.kernel[K_AF_TC] / 1e-6, rel=1e-12)
