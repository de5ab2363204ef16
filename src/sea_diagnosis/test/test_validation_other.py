"""The other-bench harness: runs of the independent emulator behind the lab's driver,
written as bags with the bench withheld, and the delay case's physics in them."""

from __future__ import annotations

import numpy as np
import pytest

from sea_bag.record_bag import from_bag
from sea_diagnosis.compare import analysis_band_hz
from sea_diagnosis.validation import (
    Case,
    TrueEffect,
    bench_change,
    generate_other_runs,
    healthy_and_repeat,
    other_cases,
    score_case,
)
from sea_experiments.experiments import build_plan

PLANS = {'open_loop': build_plan('open_loop_sines', {
    'n_sines': 1, 'sine_duration_s': 1.0, 'rest_s': 0.2, 'settle_s': 0.2,
    'amplitude_law_nm_hz': 2.0})}


def test_delay_case_shifts_the_recorded_run_and_hides_the_bench(tmp_path) -> None:
    """Open loop, same noise seed: the 5-period delay case's motor angle is the healthy
    run's, 5 periods later; the bags carry neither the bench description nor its state."""
    delay = next(c for c in other_cases() if c.name == 'o_delay_5ms')
    healthy = Case('healthy', 'control', (), {}, 0, delay.noise_seed, '', 'other')
    runs = {}
    for case in (healthy, delay):
        (run,) = generate_other_runs(case, bag_dir=tmp_path / case.name, plans=PLANS)
        runs[case.name] = run
        record = from_bag(run.source)
        assert record.metadata.plant is None
        assert record.truth is None or np.isnan(record.truth).all()
    base = runs['healthy'].signals['actuator_angle_rad']
    late = runs['o_delay_5ms'].signals['actuator_angle_rad']
    assert np.ptp(base) > 0.01                        # the sines moved the vane
    misfit = [float(np.sqrt(np.mean((late[lag:] - base[:base.size - lag]) ** 2)))
              for lag in range(10)]
    assert int(np.argmin(misfit)) == delay.delay_periods
    assert misfit[delay.delay_periods] < 0.02 * np.ptp(base)


def test_calibrated_profile_round_trips(tmp_path) -> None:
    """A calibrated model written as a profile YAML loads back with the same values (the
    form ``--model`` and ``--calibrated`` take)."""
    from sea_diagnosis.validation import write_profile
    from sea_plant_sim.params import load_profile

    model = load_profile('as_built').with_overrides({'pump.volumetric_efficiency': 0.71,
                                                     'pump.total_efficiency': 0.6,
                                                     'fluid.air_fraction': 0.013})
    path = write_profile(model, tmp_path / 'calibrated.yaml', comment='test\ncalibration')
    back = load_profile(path)
    assert back.values == model.values
    assert back['pump.volumetric_efficiency'] == 0.71
    assert back.values != load_profile('as_built').values


def test_an_exact_form_delay_case_replays_on_its_true_model() -> None:
    """The exact-form delay bench (its record built apart from the offline runner) is
    reproduced by the re-simulation with the true delay, and misfits without it: the
    record says every answer acted in its own period, so a replay applies the commands."""
    from sea_diagnosis.runner import simulate
    from sea_diagnosis.validation import NOMINAL, generate_runs
    from sea_experiments import bench

    case = Case('delay_4', 'single', (), {}, 4, 7)
    (run,) = generate_runs(case, plans=PLANS)
    assert run.setup.answer_delay_periods is None  # no period unanswered, none late
    params = bench.bench_plant(NOMINAL, PLANS['open_loop'], {'sensors.seed': case.noise_seed})
    bench_angle = np.asarray(run.signals['actuator_angle_rad'])
    assert np.ptp(bench_angle) > 0.01  # the sines moved the vane
    misfit = {}
    for delay in (0, 4):
        sim = simulate(run.setup, params, delay_periods=delay)
        misfit[delay] = float(np.sqrt(np.mean((sim['actuator_angle_rad'] - bench_angle) ** 2)))
    # the same model and noise seed: exact with the true delay; 4 ms off shows
    assert misfit[4] < 1e-6 * np.ptp(bench_angle), misfit
    assert misfit[0] > 2e-3 * np.ptp(bench_angle), misfit


def test_bench_change_sees_a_stiffer_spring_and_not_a_third_healthy_seed() -> None:
    """Bench against healthy bench, no model: the softening spring at 0.85 of its
    stiffness changes the run far beyond the diagnosis's 0.03 tolerance; a healthy run of a
    third noise seed stays within it (the healthy repeat takes the noise out)."""
    healthy, repeat = healthy_and_repeat(PLANS)
    soft = next(c for c in other_cases() if c.name == 'o_stiffness_085')
    third = Case('healthy_3', 'control', (), {}, 0, 33, '', 'other')
    f_c = analysis_band_hz(healthy)
    changed = bench_change(generate_other_runs(soft, plans=PLANS), healthy, repeat, f_c)
    noise = bench_change(generate_other_runs(third, plans=PLANS), healthy, repeat, f_c)
    assert set(changed) == {healthy[0].experiment}
    assert changed[healthy[0].experiment] > 0.1
    assert noise[healthy[0].experiment] < 0.03


def test_another_labs_healthy_bench_differs_beyond_noise_and_refuses_a_clash() -> None:
    """Healthy bench b (other constants in the same laws) is another bench: its open-loop
    run differs from bench a beyond the 0.03 tolerance, where a third noise seed of a does
    not (test above); a case that sets one of b's own constants is refused (its value
    would not mean what its true effect says)."""
    healthy, repeat = healthy_and_repeat(PLANS)
    f_c = analysis_band_hz(healthy)
    lab_b = Case('healthy_b', 'control', (), {}, 0, 33, '', 'other')
    change = bench_change(generate_other_runs(lab_b, plans=PLANS, variant='b'), healthy,
                          repeat, f_c)
    assert change[healthy[0].experiment] > 0.03, change   # a third seed of a: < 0.03
    clash = Case('clash', 'single', (), {'spring_softening_rad': 0.5}, 0, 33, '', 'other')
    with pytest.raises(ValueError, match='spring_softening_rad'):
        generate_other_runs(clash, plans=PLANS, variant='b')
    with pytest.raises(ValueError, match='unknown healthy bench'):
        generate_other_runs(lab_b, plans=PLANS, variant='z')


def test_leakage_is_reported_and_scored_where_the_runs_saw_it() -> None:
    """A leak fitted at 1-2 bar is given at the runs' RMS and largest |dp| and at the
    nominal point (flagged as extrapolated), and the harness compares it with the
    emulator's law at the RMS |dp|: an orifice model matched to the emulator's x 4 leak
    there scores near zero, though its volumetric efficiency at 40 bar differs by far
    more (the laws part beyond the runs)."""
    from types import SimpleNamespace

    from sea_diagnosis.other_bench import healthy_spec, steady_leakage_m3_per_s
    from sea_diagnosis.recorded_range import leakage_in_range
    from sea_diagnosis.validation import leakage_error
    from sea_plant_sim.params import load_profile

    t = np.linspace(0.0, 10.0, 10001)
    run = SimpleNamespace(signals={'dp_pa': 2.0e5 * np.sin(2 * np.pi * t)})
    case = next(c for c in other_cases() if c.name == 'o_leakage_large')
    spec = healthy_spec(**case.overrides)
    model = load_profile('as_built')
    rms = 2.0e5 / np.sqrt(2.0)
    # the orifice share that gives the emulator's leak at the RMS |dp|
    unit = model.with_overrides({'pump.orifice_leakage_fraction': 0.1})
    base_q = model.pump_leakage_m3_per_s(rms)
    share = 0.1 * (steady_leakage_m3_per_s(spec, rms) - base_q) / (
        unit.pump_leakage_m3_per_s(rms) - base_q)
    fitted = model.with_overrides({'pump.orifice_leakage_fraction': share})
    leak = leakage_in_range([run], model, fitted)
    assert leak['dp_pa']['rms'] == pytest.approx(rms, rel=1e-3)
    assert leak['dp_pa']['max'] == pytest.approx(2.0e5, rel=1e-6)
    assert leak['extrapolated']
    for point, dp in leak['dp_pa'].items():
        assert leak['after_m3_per_s'][point] == pytest.approx(
            fitted.pump_leakage_m3_per_s(dp))
        assert leak['before_m3_per_s'][point] == pytest.approx(model.pump_leakage_m3_per_s(dp))
    dg = SimpleNamespace(leakage=leak)
    assert leakage_error(case, dg) == pytest.approx(0.0, abs=2e-3)
    nominal = model['pump.nominal_pressure_pa']
    at_40_bar = (leak['after_m3_per_s']['nominal']
                 / steady_leakage_m3_per_s(spec, nominal) - 1.0)
    assert abs(at_40_bar) > 0.15
    # the healthy model's leak is compared with the x 4 bench (the case's change applies)
    unchanged = SimpleNamespace(leakage=leakage_in_range([run], model, model))
    healthy_q = steady_leakage_m3_per_s(healthy_spec(), rms)
    assert leakage_error(case, unchanged) == pytest.approx(
        base_q / (4.0 * healthy_q) - 1.0, rel=0.02)


def test_a_term_reported_ambiguous_with_the_true_effect_is_no_false_claim() -> None:
    """A 5 ms delay diagnosed as 'current-loop lag, ambiguous with the delay': the runs
    cannot tell the two apart and the diagnosis says so (issue: report the set, do not
    name one), so the lag is an ambiguous term, not a false one, while top-1 stays a miss;
    a lag named with no such set is a false term."""
    from types import SimpleNamespace

    case = Case('o_delay_5ms', 'single', (TrueEffect('transport_delay', 5.0, False),), {},
                5, 3, 'delay', 'other')
    lag = {'name': 'current_loop_lag', 'values': [40.0], 'estimates': [{'at_bound': False}]}

    def diagnosis(ambiguity):
        return SimpleNamespace(
            selected=[lag], selected_names=lambda: ['current_loop_lag'], ranking=[],
            gap_before={'held_out': {'overall_excess_nrmse': 0.09}},
            gap_after={'held_out': {'overall_excess_nrmse': 0.05}},
            options={'gap_tol': 0.03}, ambiguity=ambiguity, verdict='ambiguous')

    tied = score_case(case, diagnosis([{'term': 'current_loop_lag',
                                        'members': ['current_loop_lag', 'transport_delay']}]))
    assert not tied['top1_correct']
    assert tied['ambiguous_terms'] == ['current_loop_lag'] and tied['false_terms'] == []
    alone = score_case(case, diagnosis([]))
    assert alone['false_terms'] == ['current_loop_lag'] and alone['ambiguous_terms'] == []
    other = score_case(case, diagnosis([{'term': 'current_loop_lag',
                                         'members': ['current_loop_lag', 'amplifier_gain']}]))
    assert other['false_terms'] == ['current_loop_lag']


def test_additive_effects_are_scored_by_their_change_since_calibration() -> None:
    """A calibration that set the free air to 1 % where the emulator has 0.4 % (the
    model's air standing in for compliance of other laws), then a diagnosis that adds
    exactly the case's 2.6 points: the change scores 0, the absolute +20 %.  The same
    for a leak whose calibrated healthy part is 20 % high: the x 4 case's added leak is
    matched exactly, so the change scores 0 where the absolute reads +5 %."""
    from types import SimpleNamespace

    from sea_diagnosis.other_bench import healthy_spec, steady_leakage_m3_per_s
    from sea_diagnosis.validation import change_errors, leakage_error
    from sea_plant_sim.params import load_profile

    model = load_profile('as_built').with_overrides({'fluid.air_fraction': 0.01})
    air = next(c for c in other_cases() if c.name == 'o_air_3pct')
    added = 0.03 - healthy_spec().air_fraction
    dg = SimpleNamespace(selected=[{'name': 'entrained_air', 'values': [0.01 + added],
                                    'estimates': [{'at_bound': False}]}],
                         ranking=[], leakage=None)
    assert change_errors(air, dg, model)['entrained_air'] == pytest.approx(0.0, abs=1e-12)
    assert score_case(air, SimpleNamespace(
        **vars(dg), selected_names=lambda: ['entrained_air'],
        gap_before={'held_out': {'overall_excess_nrmse': 0.1}},
        gap_after={'held_out': {'overall_excess_nrmse': 0.05}}, options={'gap_tol': 0.03},
        ambiguity=[], verdict='explained'))['param_error']['entrained_air'] == pytest.approx(
            (0.01 + added) / 0.03 - 1.0)
    # a diagnosis that named no air: no figure
    assert change_errors(air, SimpleNamespace(selected=[], ranking=[], leakage=None),
                         model)['entrained_air'] is None

    leak_case = next(c for c in other_cases() if c.name == 'o_leakage_large')
    dp = 1.5e5
    healthy_q = steady_leakage_m3_per_s(healthy_spec(), dp)
    case_q = steady_leakage_m3_per_s(healthy_spec(**leak_case.overrides), dp)
    assert case_q == pytest.approx(4.0 * healthy_q)
    before = 1.2 * healthy_q
    leak = {'dp_pa': {'rms': dp}, 'before_m3_per_s': {'rms': before},
            'after_m3_per_s': {'rms': before + case_q - healthy_q}}
    dg = SimpleNamespace(selected=[], ranking=[], leakage=leak)
    assert change_errors(leak_case, dg, model)['pump_leakage'] == pytest.approx(0.0, abs=1e-12)
    assert leakage_error(leak_case, dg) == pytest.approx(0.05, rel=1e-9)
