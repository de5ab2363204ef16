"""Gap figures, line errors, lattice detection and the parameter search on known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sea_diagnosis.candidates import (
    CandidateContext,
    ParamDef,
    build_model,
    get_candidate,
    torque_quantum,
)
from sea_diagnosis.compare import BenchReference, band_limit, effective_samples
from sea_diagnosis.data import BenchRun, setup_from_plan
from sea_diagnosis.engine import finite_signals
from sea_diagnosis.fitting import fit_parameters
from sea_diagnosis.lines import compare_lines, run_lines
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_plant_sim.params import load_profile

FS = 1000.0


def _sine_run(signals: dict[str, np.ndarray]) -> BenchRun:
    """A bench run of the open-loop sine plan carrying the given signals."""
    plan = build_plan('open_loop_sines', {'n_sines': 3, 'sine_duration_s': 2.0, 'rest_s': 0.3,
                                          'settle_s': 0.5, 'amplitude_law_nm_hz': 2.0})
    plant = bench.bench_plant('as_built', plan)
    setup = setup_from_plan(plan, bench.driver_config(plant), bench.controller_config(plant))
    n = setup.n
    full = {k: np.zeros(n) for k in ('motor_command_nm', 'motor_current_a', 'pressure_a_pa',
                                     'pressure_b_pa', 'actuator_angle_rad', 'spring_torque_nm',
                                     'load_cell_torque_nm', 'output_angle_rad')}
    full['motor_command_nm'] = setup.motor_open_nm.copy()
    for k, v in signals.items():
        full[k] = v(setup) if callable(v) else v
    full['dp_pa'] = full['pressure_a_pa'] - full['pressure_b_pa']
    return BenchRun('synthetic', plan.name, plan, setup, full)


def test_noise_floor_and_excess_of_a_perfect_model() -> None:
    """Bench = model + white noise of known sigma: the band noise floor is found from the
    settle segment and the excess (the unexplained gap) is ~0; a 5 % gain error is seen."""
    rng = np.random.default_rng(3)
    sigma = 0.04

    def clean(setup):
        return 20.0 * setup.motor_open_nm

    run0 = _sine_run({'load_cell_torque_nm': clean})
    truth = run0.signals['load_cell_torque_nm'].copy()
    noisy = truth + sigma * rng.standard_normal(truth.size)
    run = _sine_run({'load_cell_torque_nm': noisy})
    ref = BenchReference(run, 20.0, ['load_cell_torque_nm'])
    white_in_band = np.var(band_limit(sigma * rng.standard_normal(200000), 20.0, FS))
    assert ref.noise['load_cell_torque_nm'] == pytest.approx(white_in_band, rel=0.35)
    model = {'load_cell_torque_nm': truth}
    gap = ref.compare(model, {'load_cell_torque_nm': 1.0}).gaps['load_cell_torque_nm']
    assert gap.excess_nrmse < 0.01
    assert gap.nrmse == pytest.approx(gap.noise_nrmse, rel=0.3)
    off = ref.compare({'load_cell_torque_nm': 0.95 * truth}, {'load_cell_torque_nm': 1.0})
    assert off.gaps['load_cell_torque_nm'].excess_nrmse == pytest.approx(0.05 / 0.95, rel=0.1)


def test_a_diverged_model_scores_as_silence_from_where_it_diverged() -> None:
    """A model whose simulation turned NaN halfway: its signals read 0 from there, so the
    comparison is finite (with n_eff) and its gap is that of silence over the second half
    (the first half fitted exactly); finite signals pass through unchanged."""
    def clean(setup):
        return 20.0 * setup.motor_open_nm

    run = _sine_run({'load_cell_torque_nm': clean})
    truth = run.signals['load_cell_torque_nm']
    assert finite_signals({'load_cell_torque_nm': truth})['load_cell_torque_nm'] is truth
    half = truth.size // 2
    diverged = truth.copy()
    diverged[half:] = np.nan
    fixed = finite_signals({'load_cell_torque_nm': diverged})['load_cell_torque_nm']
    assert np.array_equal(fixed[:half], truth[:half]) and not np.any(fixed[half:])
    ref = BenchReference(run, 20.0, ['load_cell_torque_nm'])
    gap = ref.compare({'load_cell_torque_nm': fixed}, {'load_cell_torque_nm': 1.0},
                      with_n_eff=True).gaps['load_cell_torque_nm']
    silent = truth.copy()
    silent[half:] = 0.0
    expected = ref.compare({'load_cell_torque_nm': silent}, {'load_cell_torque_nm': 1.0}
                           ).gaps['load_cell_torque_nm']
    assert math.isfinite(gap.n_eff) and gap.nrmse == pytest.approx(expected.nrmse, rel=1e-12)
    assert gap.nrmse > 0.3  # far beyond any calibrated floor (0.05-0.1)


def test_effective_samples_of_a_sine_and_of_white_noise() -> None:
    """Time-bandwidth product: 2 for a pure whole-period sine, ~N/1.5 for white noise."""
    t = np.arange(4000) / FS
    assert effective_samples(np.sin(2 * np.pi * 5.0 * t)) == pytest.approx(2.0, rel=1e-6)
    white = np.random.default_rng(1).standard_normal(4000)
    assert 0.4 * 4000 < effective_samples(white) < 4000


def test_line_errors_of_a_known_gain_and_delay() -> None:
    """Bench = 0.8 x model delayed 5 ms: -1.94 dB and -360 f 5 ms deg at every line."""
    def model_y(setup):
        return 10.0 * setup.motor_open_nm

    def bench_y(setup):
        y = 10.0 * setup.motor_open_nm
        return 0.8 * np.concatenate((np.zeros(5), y[:-5]))

    bench_run = _sine_run({'load_cell_torque_nm': bench_y})
    model_run = _sine_run({'load_cell_torque_nm': model_y})
    errs = compare_lines(run_lines(bench_run, bench_run.signals['load_cell_torque_nm']),
                         run_lines(model_run, model_run.signals['load_cell_torque_nm']))
    assert [e.frequency_hz for e in errs] == [2.0, 4.0, 6.0]
    for e in errs:
        assert e.gain_error_db == pytest.approx(20 * math.log10(0.8), abs=0.02)
        assert e.phase_error_deg == pytest.approx(-360.0 * e.frequency_hz * 0.005, abs=0.2)
        assert e.significant


def test_torque_quantum_finds_the_sensor_step() -> None:
    """A staircase of 0.75 N·m steps is found; a smooth noisy signal is not a lattice."""
    t = np.arange(5000) / FS
    smooth = 10.0 * np.sin(2 * np.pi * 1.3 * t)
    assert torque_quantum(0.75 * np.round(smooth / 0.75)) == pytest.approx(0.75, rel=1e-9)
    noisy = smooth + 0.01 * np.random.default_rng(0).standard_normal(t.size)
    assert torque_quantum(noisy) is None


def test_search_recovers_a_known_minimum_and_its_curvature() -> None:
    """-2 ln L = ((ln s - ln 3.7) / 0.05)^2: s = 3.7 with 1 sigma = x exp(+-0.05)."""
    cand = get_candidate('actuator_friction')
    ctx = CandidateContext(160.0, 0.2, 1e-3)
    nominal = load_profile('as_built')

    def evaluate(values):
        score = ((math.log(values[0]) - math.log(3.7)) / 0.05) ** 2
        return score, (score,)

    out = fit_parameters(cand, ctx, nominal, evaluate, grid_points=11)
    est = out.estimates[0]
    assert est.value == pytest.approx(3.7, rel=2e-3)
    assert est.low == pytest.approx(3.7 * math.exp(-0.05), rel=0.02)
    assert est.high == pytest.approx(3.7 * math.exp(0.05), rel=0.02)
    assert out.n_evaluations < 30


def test_whole_number_search_and_scale_candidates_compose() -> None:
    """The delay search visits whole periods and finds 6; friction scales multiply."""
    cand = get_candidate('transport_delay')
    ctx = CandidateContext(160.0, 0.2, 1e-3)
    defs = cand.param_defs(ctx)
    assert defs[0].upper == pytest.approx(40.0)

    def evaluate(values):
        assert values[0] == round(values[0])
        return (values[0] - 6.0) ** 2 * 10.0, (0.0,)

    out = fit_parameters(cand, ctx, load_profile('as_built'), evaluate)
    assert out.values == (6.0,)
    assert (out.estimates[0].low, out.estimates[0].high) == (6.0, 6.0)
    nominal = load_profile('as_built')
    model = build_model(nominal, [('actuator_friction', (4.0,)), ('actuator_friction', (2.5,)),
                                  ('transport_delay', (3.0,))], ctx)
    assert model.params['actuator.friction.coulomb_nm'] == pytest.approx(
        10.0 * nominal['actuator.friction.coulomb_nm'])
    assert model.delay_periods == 3


def test_param_def_scales_round_trip() -> None:
    d = ParamDef('x', '-', 0.01, 10.0, 'log', 1.0, '')
    assert d.from_unit(d.to_unit(0.37)) == pytest.approx(0.37)
    assert d.from_unit(0.5) == pytest.approx(math.sqrt(0.1))


def test_default_split_holds_out_the_last_experiment() -> None:
    """Held out: the runs of the experiment listed last, or the last repeat; --train wins."""
    from types import SimpleNamespace

    from sea_diagnosis.engine import split_runs
    from sea_diagnosis.errors import DiagnosisError

    def runs(*names: str) -> list:
        return [SimpleNamespace(label=f'{n}_{i}', experiment=n) for i, n in enumerate(names)]

    assert split_runs(runs('ol', 'lf', 'sf')) == ([0, 1], [2], False)
    assert split_runs(runs('ol', 'sf', 'lf', 'sf')) == ([0, 2], [1, 3], False)
    assert split_runs(runs('lf', 'lf', 'lf')) == ([0, 1], [2], False)
    assert split_runs(runs('lf')) == ([0], [0], True)
    assert split_runs(runs('ol', 'lf', 'sf'), ['sf', '0']) == ([0, 2], [1], False)
    with pytest.raises(DiagnosisError, match='no run'):
        split_runs(runs('ol', 'lf'), ['xx'])
