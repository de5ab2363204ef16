"""Validation harness: bench runs with a withheld effect, diagnosed blind, scored.

Each *case* draws (seeded) one effect, a combination, nothing (a control) or an effect
outside the candidate library, with magnitudes across the thesis's range; builds the
bench as the nominal plant with that change; plays the experiment set on it with the
offline runner (sensor noise on, the case's own noise seed); writes the bags as the
graph would (``write_record_bag``; the plant description is withheld and the true
state blanked, as on a real bench) and reads them back; diagnoses them against the
nominal model; and scores the answer against what was drawn.

The bench's driver is calibrated as the lab believes (the nominal spring stiffness;
the encoders' true counts per revolution, which a driver must be told), and its
controller uses the nominal transmission ratio: an unmodelled effect does not
announce itself in the calibration.

Other-form benches (:func:`other_cases`): the independent emulator
:mod:`sea_diagnosis.other_bench` (other friction, leakage, air and spring laws, a sensor
dead band, backlash, hose compliance, amplifier faults, delay) behind the same driver and
controller; its healthy runs are calibrated first (:func:`calibrate_on_healthy`) and each
case is diagnosed against the calibrated model (:func:`run_other_case`).

Run (documented in ``docs/diagnosis-validation.md``)::

    python -m sea_diagnosis.cli.diagnose_validation --out validation_out --jobs 2
    python -m sea_diagnosis.cli.diagnose_validation --bench other --out validation_other

Scores: top-1 identification (the first term selected is the drawn effect), all true
effects of a combination in the selected set, parameter error of the true effect (on the
other-form benches of its change since the calibration: :func:`change_errors`),
held-out gap reduction once the true effect is fitted, false claims on controls (any
term selected) and on out-of-library cases (verdict ``explained``), false terms in effect
cases (a selected term that is not a true effect, unless the diagnosis reports it in an
ambiguity set together with a true effect: ``ambiguous_terms``). On the other-form
benches an ambiguity set is followed up with the experiment the report proposes
(:func:`follow_up_ambiguity`), scored apart.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from sea_bag.run_metadata import EVENT_SEGMENT, RunMetadata
from sea_bag.run_record import RunRecord
from sea_experiments import bench
from sea_experiments.experiments import build_plan
from sea_experiments.experiments.plan import ExperimentPlan
from sea_experiments.offline import run_plan
from sea_experiments.player import run_metadata
from sea_hw_driver.core import DriverCore
from sea_msgs_py import contract
from sea_plant_sim.params import PlantParams, load_profile

from .calibrate import calibrate
from .candidates import EFFECTS, get_candidate, keep_pressure_friction, nominal_values
from .compare import SIGNALS, BenchReference, analysis_band_hz
from .data import BenchRun, from_record, load_bag, setup_from_plan
from .engine import (
    EXPLAINED,
    NO_GAP,
    Diagnosis,
    DiagnosisOptions,
    default_progress,
    diagnose,
    floor_verdict,
)
from .floor import Floor, floor_of_profile, measure_floor
from .other_bench import HEALTHY_DEFAULT, OtherBench, healthy_spec, steady_leakage_m3_per_s
from .runner import simulate

__all__ = ['EXPERIMENT_SET', 'Calibration', 'Case', 'TrueEffect', 'calibrate_on_healthy',
           'healthy_floor', 'leakage_error', 'rescore', 'rescore_markdown',
           'draw_cases', 'follow_up_ambiguity', 'generate_other_runs', 'generate_runs',
           'other_cases', 'run_case',
           'run_other_case', 'score_case']

NOMINAL = 'as_built'
CONTROLLER = {'law': 'pd_ff', 'kp': 0.2, 'kd_s': 0.02}
"""A stable loop on the as-built bench (the thesis's PI P = 1.3, I = 0.3 limit-cycles
against the 0.5 Hz motor-inertia resonance the large vane gives: see the docs)."""

EXPERIMENT_SET: dict[str, tuple[str, dict[str, Any]]] = {
    'open_loop': ('open_loop_sines', {'n_sines': 4, 'sine_duration_s': 2.0, 'rest_s': 0.5,
                                      'settle_s': 0.3, 'amplitude_law_nm_hz': 2.0}),
    'large_force': ('large_force_bandwidth', {'n_cycles': 8, 'settling_s': 0.0, 'n_sines': 5,
                                              'f_min_hz': 2.0, 'f_step_hz': 2.0, 'rest_s': 0.5,
                                              'settle_s': 0.3, **CONTROLLER}),
    'small_force': ('small_force_bandwidth', {'n_cycles': 8, 'settling_s': 0.0, 'n_sines': 4,
                                              'amplitude_law_nm_hz': 4.0, 'rest_s': 0.5,
                                              'settle_s': 0.3, **CONTROLLER}),
    'multisine': ('multisine', {'f_min_hz': 0.5, 'f_max_hz': 12.0, 'n_lines': 14,
                                'period_s': 2.0, 'periods': 4, 'peak_nm': 20.0,
                                'amplitude_law': 'inverse_f', 'settle_s': 0.3, **CONTROLLER}),
}
"""Short versions of the thesis's three sine experiments: open loop (2-8 Hz), closed-loop
large force (2-10 Hz, 24/f N·m) and small force (2-8 Hz, 4/f N·m), plus a closed-loop
multisine (11 lines 0.5-12 Hz, peak 20 N·m, 1/f amplitudes); 50 s together."""
TRAIN = ('open_loop', 'large_force')
"""Fitted on the open-loop and large-force runs; the small-force and multisine runs (other
amplitudes, another kind of excitation) are held out."""
THREE = ('open_loop', 'large_force', 'small_force')
"""The three-experiment set of the speed budget (the benchmark)."""


def experiment_plans(names: Sequence[str] | None = None) -> dict[str, ExperimentPlan]:
    """The plans of :data:`EXPERIMENT_SET` (labels -> plans)."""
    return {label: build_plan(exp, params) for label, (exp, params) in EXPERIMENT_SET.items()
            if names is None or label in names}


# --------------------------------------------------------------------------
# Cases
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class TrueEffect:
    """One drawn effect: the candidate it belongs to and its value in that candidate's
    parameter (NaN when the form differs so much that no single value is 'true').

    ``alternatives``: other candidates that name the same physical change in another of
    the library's laws (the emulator's leakage is laminar *and* sqrt(dp): ``pump_leakage``
    and ``orifice_leakage`` are both true names of it).  Naming one of them counts as
    naming the effect; the parameter error is of ``candidate`` only (the value is in its
    parameter)."""

    candidate: str
    value: float
    exact_form: bool = True
    alternatives: tuple[str, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        """The candidate and its alternatives."""
        return (self.candidate, *self.alternatives)


@dataclass(frozen=True)
class Case:
    """One validation case."""

    name: str
    category: str
    effects: tuple[TrueEffect, ...]
    overrides: dict[str, Any]
    delay_periods: int = 0
    noise_seed: int = 1
    note: str = ''
    bench: str = 'exact'
    """``'exact'``: the nominal plant plus the change (``overrides`` are plant
    parameters); ``'other'``: the independent emulator (:mod:`sea_diagnosis.other_bench`,
    ``overrides`` are :class:`~sea_diagnosis.other_bench.BenchSpec` fields)."""

    def to_dict(self) -> dict:
        return {'name': self.name, 'category': self.category,
                'effects': [e.__dict__ for e in self.effects], 'overrides': self.overrides,
                'delay_periods': self.delay_periods, 'noise_seed': self.noise_seed,
                'note': self.note, 'bench': self.bench}


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _draw_effect(name: str, rng: np.random.Generator, nominal: PlantParams, form: bool
                 ) -> tuple[TrueEffect, dict[str, Any], int, str]:
    """Bench overrides of one effect of candidate ``name``; ``form``: a law unlike the
    candidate's."""
    v = nominal.values
    k_cal = v['spring.stiffness_nm_per_rad']
    if name == 'pump_leakage':
        eta_v = rng.uniform(0.5, 0.9)
        if form:
            over = {'pump.volumetric_efficiency': eta_v,
                    'pump.total_efficiency': eta_v * rng.uniform(0.85, 0.97),
                    'pump.external_leakage_fraction': rng.uniform(0.02, 0.1)}
            return TrueEffect(name, eta_v, False), over, 0, 'other mechanical efficiency and ' \
                'external leakage share'
        eta_m = v['pump.total_efficiency'] / v['pump.volumetric_efficiency']
        return (TrueEffect(name, eta_v), {'pump.volumetric_efficiency': eta_v,
                                         'pump.total_efficiency': eta_m * eta_v}, 0, '')
    if name == 'entrained_air':
        air = _log_uniform(rng, 0.01, 0.03)
        over = {'fluid.air_fraction': air}
        if form:
            over['fluid.air_polytropic_index'] = 1.4
            return TrueEffect(name, air, False), over, 0, 'adiabatic air (n = 1.4)'
        return TrueEffect(name, air), over, 0, ''
    if name in ('actuator_friction', 'pump_friction'):
        part = 'actuator' if name == 'actuator_friction' else 'pump'
        lo, hi = (2.0, 15.0) if part == 'actuator' else (2.0, 10.0)
        s = _log_uniform(rng, lo, hi)
        keys = [f'{part}.friction.{k}' for k in ('breakaway_nm', 'coulomb_nm',
                                                 'viscous_nm_s_per_rad')]

        def levels(over: dict[str, Any]) -> dict[str, Any]:
            # the pump's pressure-dependent friction is another effect: kept, as the
            # candidate keeps it
            return keep_pressure_friction(nominal, over) if part == 'pump' else over

        if form:
            f = [s * _log_uniform(rng, 0.6, 1.6) for _ in range(3)]
            f[0] = max(f[0], f[1] * v[keys[1]] / v[keys[0]] * 1.05)  # breakaway >= Coulomb
            over = {k: v[k] * x for k, x in zip(keys, f)}
            over[f'{part}.friction.breakaway_velocity_rad_s'] = (
                v[f'{part}.friction.breakaway_velocity_rad_s'] * _log_uniform(rng, 0.4, 3.0))
            geo = float(np.exp(np.mean(np.log(f))))
            return TrueEffect(name, geo, False), levels(over), 0, (
                f'factors {f[0]:.2f}/{f[1]:.2f}/{f[2]:.2f} (breakaway/Coulomb/viscous), other '
                'Stribeck velocity; value = geometric mean')
        return TrueEffect(name, s), levels({k: v[k] * s for k in keys}), 0, ''
    if name == 'spring_stiffness':
        s = rng.uniform(0.7, 0.95)
        over = {'spring.stiffness_nm_per_rad': k_cal * s}
        if form:
            over['spring.damping_nm_s_per_rad'] = v['spring.damping_nm_s_per_rad'] * 3.0
            return TrueEffect(name, s, False), over, 0, 'and 3 x structural damping'
        return TrueEffect(name, s), over, 0, ''
    if name == 'spring_softening':
        c = rng.uniform(0.6, 2.0)
        return TrueEffect(name, c), {'spring.softening_per_rad': c}, 0, ''
    if name == 'spring_hysteresis':
        z = _log_uniform(rng, 0.3, 3.0)
        sigma = 4.0 * k_cal
        if form:
            sigma = k_cal * _log_uniform(rng, 1.5, 12.0)
        over = {'spring.hysteresis_torque_nm': z, 'spring.hysteresis_stiffness_nm_per_rad': sigma}
        return (TrueEffect(name, z, not form), over, 0,
                f'Dahl stiffness {sigma / k_cal:.1f} k' if form else '')
    if name == 'sensor_resolution':
        res = _log_uniform(rng, 0.5, 2.0)
        counts = int(round(2 * math.pi * k_cal / res))
        return (TrueEffect(name, 2 * math.pi * k_cal / counts),
                {'sensors.spring_encoder_counts_per_rev': counts}, 0, f'{counts} counts/rev')
    if name == 'transport_delay':
        periods = int(rng.integers(2, 9))
        return TrueEffect(name, float(periods)), {}, periods, ''
    # the effect forms added beyond the first library (issue 11.2), in their own laws
    if name == 'orifice_leakage':
        share = _log_uniform(rng, 0.02, 0.15)
        return TrueEffect(name, share), {'pump.orifice_leakage_fraction': share}, 0, ''
    if name == 'hose_compliance':
        ratio = rng.uniform(0.3, 1.5)
        over = {'lines.extra_volume_m3': v['lines.extra_volume_m3']
                + ratio * nominal.line_volume_m3}
        return TrueEffect(name, ratio), over, 0, ''
    if name == 'spring_backlash':
        play = _log_uniform(rng, 0.002, 0.01)
        return TrueEffect(name, play), {'spring.backlash_rad': play}, 0, ''
    if name == 'sensor_deadband':
        band = _log_uniform(rng, 0.002, 0.01)
        return TrueEffect(name, band), {'sensors.spring_encoder_deadband_rad': band}, 0, ''
    if name == 'sensor_play':
        width = _log_uniform(rng, 0.004, 0.02)
        return TrueEffect(name, width), {'sensors.spring_encoder_play_rad': width}, 0, ''
    if name == 'amplifier_gain':
        gain = rng.uniform(0.75, 0.92) if rng.random() < 0.5 else rng.uniform(1.08, 1.25)
        return (TrueEffect(name, gain), {'amplifier.gain_error': v['amplifier.gain_error'] * gain},
                0, '')
    if name == 'current_loop_lag':
        hz = rng.uniform(8.0, 15.0)
        return TrueEffect(name, hz), {'amplifier.current_loop_bandwidth_hz': hz}, 0, ''
    if name == 'pump_mechanical_efficiency':
        eta_m = rng.uniform(0.6, 0.85)
        over = {'pump.total_efficiency': eta_m * v['pump.volumetric_efficiency']}
        return TrueEffect(name, eta_m), over, 0, ''
    if name == 'friction_stribeck':
        scale = _log_uniform(rng, 0.2, 0.5) if rng.random() < 0.5 else _log_uniform(rng, 2.0, 5.0)
        key = 'actuator.friction.breakaway_velocity_rad_s'
        return TrueEffect(name, scale), {key: v[key] * scale}, 0, ''
    raise ValueError(f'no generator for candidate {name!r}')


OUT_OF_LIBRARY: dict[str, Callable[[np.random.Generator], tuple[dict[str, Any], str]]] = {
    'current_saturation': lambda rng: (
        {'amplifier.current_limit_a': float(rng.uniform(2.5, 4.0))},
        'amplifier clips the current below the driver\'s 12 A limit'),
    'supply_voltage': lambda rng: (
        {'amplifier.supply_voltage_v': float(rng.uniform(2.0, 4.0))},
        'low bridge supply: back-EMF limits the motor speed'),
}


def draw_cases(seed: int = 2024, nominal: str = NOMINAL) -> list[Case]:
    """The validation cases (deterministic for a seed): every effect twice, five with a
    different form, five combinations, three controls, three outside the library."""
    rng = np.random.default_rng(seed)
    nom = load_profile(nominal)
    cases: list[Case] = []
    noise = iter(range(101, 1000))

    def add(name: str, category: str, names: Sequence[str], form: bool = False) -> None:
        effects, over, delay, notes = [], {}, 0, []
        for n in names:
            eff, o, d, note = _draw_effect(n, rng, nom, form)
            effects.append(eff)
            over.update(o)
            delay += d
            if note:
                notes.append(f'{n}: {note}')
        if 'spring.hysteresis_stiffness_nm_per_rad' in over and all(
                e.exact_form for e in effects if e.candidate == 'spring_hysteresis'):
            # the Dahl stiffness follows the bench's spring, as the candidate assumes
            over['spring.hysteresis_stiffness_nm_per_rad'] = 4.0 * over.get(
                'spring.stiffness_nm_per_rad', nom['spring.stiffness_nm_per_rad'])
        cases.append(Case(name, category, tuple(effects), over, delay, next(noise),
                          '; '.join(notes)))

    for rep in (1, 2):
        for n in EFFECTS:
            add(f'{n}_{rep}', 'single', [n])
    for n in ('pump_leakage', 'entrained_air', 'actuator_friction', 'pump_friction',
              'spring_hysteresis'):
        add(f'{n}_form', 'form', [n], form=True)
    for combo in (('pump_leakage', 'actuator_friction'), ('entrained_air', 'pump_leakage'),
                  ('actuator_friction', 'sensor_resolution'),
                  ('spring_stiffness', 'spring_hysteresis'),
                  ('pump_friction', 'transport_delay')):
        add('+'.join(combo), 'combination', combo)
    for i in (1, 2, 3):
        cases.append(Case(f'control_{i}', 'control', (), {}, 0, next(noise), 'no effect'))
    for name, gen in OUT_OF_LIBRARY.items():
        over, note = gen(rng)
        cases.append(Case(name, 'out_of_library', (), over, 0, next(noise), note))
    return cases


# --------------------------------------------------------------------------
# Generation
# --------------------------------------------------------------------------
def _lab_configs(nominal: PlantParams, bench_params: PlantParams, plan: ExperimentPlan
                 ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Driver and controller configuration as the lab sets them up (nominal beliefs)."""
    nom = bench.bench_plant(nominal, plan)
    driver = bench.driver_config(nom)
    driver['spring_encoder_counts_per_rev'] = float(
        bench_params['sensors.spring_encoder_counts_per_rev'])
    settings = plan.controller.to_config() if plan.controller is not None else {}
    ctl = bench.controller_config(nom, settings)
    return driver, {k: ctl[k] for k in ('gear_ratio', 'transmission_ratio', 'output_limit_nm',
                                        'pendulum_gravity_torque_nm')}


def _delayed_record(plan: ExperimentPlan, params: PlantParams, driver: dict, controller: dict,
                    delay_periods: int) -> RunRecord:
    """A bench record with a set-point delay (the offline runner has none): the compiled
    loop with noise on, calibrated sample by sample through the real DriverCore."""
    settings = dict(plan.controller.to_config()) if plan.controller is not None else {}
    settings.update(controller)
    ctl_cfg = bench.controller_config(params, settings)
    drv = DriverCore(bench.driver_config(params, **driver))
    setup = setup_from_plan(plan, drv.config, ctl_cfg)
    sim = simulate(setup, params, delay_periods=delay_periods, noise=True, keep_raw=True)
    n = setup.n
    from sea_bag.signals import COMMAND_FIELDS, MEASUREMENT_FIELDS

    sig = {name: np.full(n, np.nan) for name in MEASUREMENT_FIELDS + COMMAND_FIELDS}
    for k in range(n):
        m = drv.process_sample(sim.raw[k], float(setup.t_s[k]))
        for name in MEASUREMENT_FIELDS:
            sig[name][k] = getattr(m, name)
    sig['reference_nm'] = setup.reference_nm.copy()
    sig['motor_command_nm'] = sim['motor_command_nm'].copy()
    sig['motor_torque_nm'] = sim['motor_torque_nm'].copy()
    sig['setpoint_v'] = sim['setpoint_v'].copy()
    sig['enable'] = np.ones(n)
    # each answer acted in its own period (the delay is the plant's, after the driver):
    # left NaN, a replay would read every period as unanswered and apply no command
    sig['answer_delay_periods'] = np.zeros(n)
    sig['external_torque_nm'] = setup.external_torque_nm.copy()
    sig['grf_horizontal_n'] = setup.grf_horizontal_n.copy()
    sig['grf_vertical_n'] = setup.grf_vertical_n.copy()
    events = [{'event': EVENT_SEGMENT, 't_s': s.start_s, 'index': i, 'name': s.name,
               'kind': s.kind, 'meta': s.meta} for i, s in enumerate(plan.segments)]
    meta = run_metadata(plan, params, drv.config, ctl_cfg, contract.CONTROL_RATE_HZ_DEFAULT,
                        mode='offline')
    return RunRecord(setup.t_s, sig, sim.raw, sim.truth, meta, events=events)


def _withhold(record: RunRecord) -> RunRecord:
    """Hide what a real bench would not tell: the plant parameters and the true state."""
    meta = record.metadata
    if not isinstance(meta, RunMetadata):
        meta = RunMetadata.from_dict(meta)
    record.metadata = meta.replace(plant=None, bench='validation (effect withheld)')
    record.truth = np.full_like(record.truth, np.nan)
    return record


def generate_runs(case: Case, *, nominal: str = NOMINAL, bag_dir: str | Path | None = None,
                  plans: Mapping[str, ExperimentPlan] | None = None,
                  bench_profile: str | None = None) -> list[BenchRun]:
    """Play the experiment set (default :data:`EXPERIMENT_SET`) on the case's bench; with
    ``bag_dir`` the runs are written as bags and read back.

    The bench is ``bench_profile`` (default ``nominal``) plus the case's overrides; the
    lab's calibration is the nominal one.
    """
    from sea_experiments.recording import write_record_bag

    nom = load_profile(nominal)
    runs = []
    for label, plan in (plans or experiment_plans()).items():
        over = {**case.overrides, 'sensors.seed': case.noise_seed}
        params = bench.bench_plant(bench_profile or nominal, plan, over)
        driver, controller = _lab_configs(nom, params, plan)
        if case.delay_periods:
            record = _delayed_record(plan, params, driver, controller, case.delay_periods)
        else:
            record = run_plan(plan, params, driver_overrides=driver,
                              controller_overrides=controller)
        record = _withhold(record)
        if bag_dir is not None:
            path = write_record_bag(record, Path(bag_dir))
            run = load_bag(path)
        else:
            run = from_record(record, label)
        runs.append(run)
    return runs


# --------------------------------------------------------------------------
# Scoring
# --------------------------------------------------------------------------
@dataclass
class CaseResult:
    """A case, what the diagnosis said, and the scores."""

    case: Case
    verdict: str
    selected: list[str]
    top1: str | None
    scores: dict[str, Any]
    wall_s: float
    diagnosis: Diagnosis | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        out = {'case': self.case.to_dict(), 'verdict': self.verdict,
               'selected': self.selected, 'top1': self.top1, 'scores': self.scores,
               'wall_s': self.wall_s}
        if self.diagnosis is not None:
            # enough of the diagnosis to score the case again under other rules
            dg = self.diagnosis
            out['summary'] = dg.summary
            out['ranking'] = [
                {'name': f.name, 'values': list(f.values), 'delta_bic': f.delta_bic,
                 'held_gap_removed': f.held_gap_removed,
                 'at_bound': any(e.at_bound for e in f.estimates)} for f in dg.ranking]
            out['ambiguity'] = [{'term': a['term'], 'members': a['members'],
                                 'experiments': [e['experiment'] for e in a['experiments']]}
                                for a in dg.ambiguity]
        return out


def _fit_value(dg: Diagnosis, name: str) -> float | None:
    for s in dg.selected:
        if s['name'] == name:
            return float(s['values'][0])
    for f in dg.ranking:
        if f.name == name:
            return float(f.values[0])
    return None


def _param_error(effect: TrueEffect, fitted: float | None, period_ms: float) -> float | None:
    if fitted is None or not math.isfinite(effect.value):
        return None
    true = effect.value * period_ms if effect.candidate == 'transport_delay' else effect.value
    if true == 0:
        return None
    return float(fitted / true - 1.0)


def _ambiguity(dg: Diagnosis) -> list:
    """The diagnosis's ambiguity sets, when it reports them (else empty)."""
    sets = getattr(dg, 'ambiguity', None) or getattr(dg, 'ambiguity_sets', None) or []
    return [list(a) if not isinstance(a, dict) else a for a in sets]


def score_case(case: Case, dg: Diagnosis, period_ms: float = 1.0) -> dict[str, Any]:
    """Scores of one case (see the module docstring)."""
    selected = dg.selected_names()
    true = [e.candidate for e in case.effects]
    true_names = {n for e in case.effects for n in e.names}
    out: dict[str, Any] = {'category': case.category, 'true': true}
    out['at_bound_terms'] = [s['name'] for s in dg.selected
                             if any(e.get('at_bound') for e in s['estimates'])]
    out['held_gap_before'] = _held_gap(dg, after=False)
    out['held_gap_after_final'] = _held_gap(dg, after=True)
    if case.category == 'control':
        out['false_claim'] = bool(selected)
        out['no_gap_reported'] = dg.verdict == NO_GAP
        return out
    if case.category == 'out_of_library':
        # exact-form harness: claiming the gap explained; other-form: any term named
        out['false_claim'] = bool(selected) if case.bench == 'other' else dg.verdict == EXPLAINED
        out['false_terms'] = list(selected)
        out['reported_unexplained'] = dg.verdict != EXPLAINED
        out['ambiguity'] = _ambiguity(dg)
        return out
    out['top1_correct'] = bool(selected) and selected[0] in true_names
    out['all_true_selected'] = all(any(n in selected for n in e.names) for e in case.effects)
    out['extra_terms'] = [s for s in selected if s not in true_names]
    out['ambiguity'] = _ambiguity(dg)
    # a term the diagnosis reports in an ambiguity set with a true effect is not claimed:
    # it says the runs cannot tell them apart (and which experiment would); top-1 stays a
    # miss
    out['ambiguous_terms'] = [s for s in out['extra_terms'] if any(
        isinstance(a, dict) and a.get('term') == s and true_names & set(a.get('members', ()))
        for a in out['ambiguity'])]
    out['false_terms'] = [s for s in out['extra_terms'] if s not in out['ambiguous_terms']]
    errors = {e.candidate: _param_error(e, _fit_value(dg, e.candidate), period_ms)
              for e in case.effects}
    out['param_error'] = errors
    out['exact_form'] = all(e.exact_form for e in case.effects)
    before = dg.gap_before['held_out'].get('overall_excess_nrmse') or 0.0
    out['held_gap_significant'] = before > dg.options['gap_tol']
    if not out['held_gap_significant']:
        out['held_gap_removed_true'] = None   # the held-out runs do not show the effect
    elif len(true) == 1:
        # the true effect fitted alone, in the best of its names (laws) the library has
        fits = [f for f in dg.ranking if f.name in case.effects[0].names]
        out['held_gap_removed_true'] = (max(f.held_gap_removed for f in fits) if fits
                                        else None)
    elif out['all_true_selected']:
        after = dg.gap_after['held_out'].get('overall_excess_nrmse') or 0.0
        out['held_gap_removed_true'] = 1.0 - after / before if before > 0 else None
    else:
        out['held_gap_removed_true'] = None
    after_final = dg.gap_after['held_out'].get('overall_excess_nrmse') or 0.0
    out['held_gap_removed_final'] = 1.0 - after_final / before if before > 0 else None
    return out


def run_case(case: Case, *, options: DiagnosisOptions | None = None,
             bag_root: str | Path | None = None, nominal: str = NOMINAL,
             plans: Mapping[str, ExperimentPlan] | None = None,
             train_labels: Sequence[str] = TRAIN) -> CaseResult:
    """Generate, diagnose (blind) and score one case."""
    t0 = time.perf_counter()
    bag_dir = None if bag_root is None else Path(bag_root) / case.name
    plans = plans or experiment_plans()
    runs = generate_runs(case, nominal=nominal, bag_dir=bag_dir, plans=plans)
    train = [r.label for r, lab in zip(runs, plans) if lab in train_labels]
    dg = diagnose(runs, nominal, train=train, options=options)
    scores = score_case(case, dg, runs[0].setup.control_period_s * 1e3)
    return CaseResult(case, dg.verdict, dg.selected_names(),
                      dg.selected_names()[0] if dg.selected else None, scores,
                      time.perf_counter() - t0, dg)


def aggregate(results: Sequence[CaseResult]) -> dict[str, Any]:
    """The headline figures over all cases."""
    ident = [r for r in results if r.case.category in ('single', 'form')]
    combos = [r for r in results if r.case.category == 'combination']
    effect_cases = ident + combos
    exact = [r for r in effect_cases if r.scores.get('exact_form')]
    perr = [abs(v) for r in exact for v in r.scores['param_error'].values() if v is not None]
    perr_all = [abs(v) for r in effect_cases for v in r.scores['param_error'].values()
                if v is not None]
    perr_abs = [abs(v) for r in effect_cases for v in r.scores.get(
        'param_error_absolute', r.scores['param_error']).values() if v is not None]
    removed = [r.scores['held_gap_removed_true'] for r in effect_cases
               if r.scores.get('held_gap_removed_true') is not None]
    controls = [r for r in results if r.case.category == 'control']
    ool = [r for r in results if r.case.category == 'out_of_library']

    def rate(xs: Sequence[bool]) -> float | None:
        return float(np.mean(xs)) if xs else None

    visible = [r for r in ident if r.scores.get('bench_change_visible', True)]
    follow = [r.scores['follow_up'] for r in results if r.scores.get('follow_up')]
    return {
        'cases': len(results),
        'top1_rate': rate([r.scores['top1_correct'] for r in ident]),
        'top1_rate_visible': rate([r.scores['top1_correct'] for r in visible]),
        'change_not_visible': [r.case.name for r in ident if r not in visible],
        'top1_rate_single': rate([r.scores['top1_correct'] for r in ident
                                  if r.case.category == 'single']),
        'top1_rate_form': rate([r.scores['top1_correct'] for r in ident
                                if r.case.category == 'form']),
        'combination_all_true_selected': rate([r.scores['all_true_selected'] for r in combos]),
        'combination_top1_in_true': rate([r.scores['top1_correct'] for r in combos]),
        'param_error_within_25pct': rate([e <= 0.25 for e in perr]),
        'param_error_median_abs': float(np.median(perr)) if perr else None,
        'param_error_within_25pct_comparable': rate([e <= 0.25 for e in perr_all]),
        'param_error_comparable_values': len(perr_all),
        'param_error_within_25pct_absolute': rate([e <= 0.25 for e in perr_abs]),
        'effect_cases_false_terms': sum(len(r.scores.get('false_terms', []))
                                        for r in effect_cases),
        'effect_cases_with_false_terms': sum(bool(r.scores.get('false_terms'))
                                             for r in effect_cases),
        'ambiguity_sets_reported': sum(bool(r.scores.get('ambiguity')) for r in results),
        'follow_ups': len(follow),
        'follow_ups_resolved_true': sum(bool(f['resolved'] and f['top1_correct'])
                                        for f in follow),
        'follow_ups_top1_true': sum(bool(f['top1_correct']) for f in follow),
        'follow_ups_false_terms': sum(len(f['false_terms']) for f in follow),
        'held_gap_removed_true_median': float(np.median(removed)) if removed else None,
        'held_gap_removed_true_ge_70pct': rate([x >= 0.70 for x in removed]),
        'held_gap_not_significant': sum(not r.scores.get('held_gap_significant', True)
                                        for r in effect_cases),
        'control_false_claims': sum(r.scores['false_claim'] for r in controls),
        'controls': len(controls),
        'out_of_library_reported_unexplained': rate(
            [r.scores['reported_unexplained'] for r in ool]),
        'out_of_library_false_claims': sum(r.scores['false_claim'] for r in ool),
        'out_of_library': len(ool),
        'mean_case_wall_s': float(np.mean([r.wall_s for r in results])) if results else None,
        'verdict_counts': _verdict_counts((r.case.category, r.verdict) for r in results),
    }


def _verdict_counts(pairs: Any) -> dict[str, dict[str, int]]:
    """Number of cases of each verdict, per case category."""
    out: dict[str, dict[str, int]] = {}
    for category, verdict in pairs:
        c = out.setdefault(category, {})
        c[verdict] = c.get(verdict, 0) + 1
    return out


# --------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------
def _pct(x: float | None) -> str:
    return '—' if x is None else f'{100 * x:.0f} %'


def _param_error_text(errors: Mapping[str, float | None],
                      absolute: Mapping[str, float | None]) -> str:
    """The scored errors, each with its absolute figure where that differs."""
    def one(name: str, v: float | None) -> str:
        if v is None:
            return '—'
        a = absolute.get(name)
        return f'{100 * v:+.1f} %' + (f' (absolute {100 * a:+.1f} %)' if a is not None
                                       and abs(a - v) > 5e-4 else '')

    return ', '.join(one(k, v) for k, v in errors.items()) or '—'


def results_markdown(results: Sequence[CaseResult], agg: Mapping[str, Any], command: str,
                     calibration: Calibration | None = None) -> str:
    """Markdown table of every case plus the headline figures (with the calibration the
    other-bench cases were diagnosed against, when given)."""
    head = ['# Diagnosis validation results', '', f'Command: `{command}`', '']
    if calibration is not None:
        g0, g1 = calibration.healthy_gap_nominal, calibration.healthy_gap_calibrated
        head += [f'Calibration: {calibration.method} ({calibration.wall_s:.0f} s).',
                 f'Healthy bench vs nominal model: {calibration.healthy_verdict}, held-out '
                 f'excess NRMSE {g0:.3f}' if g0 is not None else '',
                 f'Healthy bench vs calibrated model: held-out excess NRMSE {g1:.3f}'
                 if g1 is not None else '',
                 f'Floor the verdicts are judged against: {calibration.floor.text()}.'
                 if calibration.floor is not None else '', '',
                 f'False terms named in effect cases: {agg["effect_cases_false_terms"]} in '
                 f'{agg["effect_cases_with_false_terms"]} cases; ambiguity sets reported: '
                 f'{agg["ambiguity_sets_reported"]}; parameter error within ±25 % where '
                 f'comparable: {_pct(agg["param_error_within_25pct_comparable"])} of '
                 f'{agg["param_error_comparable_values"]} (additive amounts as their change '
                 f'since calibration; as absolute values '
                 f'{_pct(agg.get("param_error_within_25pct_absolute"))}); out-of-library '
                 f'false claims: '
                 f'{agg["out_of_library_false_claims"]} of {agg["out_of_library"]}.', '']
    lines = [*head,
             '| figure | value | goal |', '|---|---|---|',
             f'| cases | {agg["cases"]} | ≥ 24 |',
             f'| top-1 identification (single + form) | {_pct(agg["top1_rate"])} | ≥ 90 % |',
             f'| … of the cases whose runs show the change (bench vs healthy bench > '
             f'gap tolerance on a run) | {_pct(agg.get("top1_rate_visible"))} | |',
             f'| … single effects | {_pct(agg["top1_rate_single"])} | |',
             f'| … effect of another form | {_pct(agg["top1_rate_form"])} | |',
             f'| combinations: every true effect selected | '
             f'{_pct(agg["combination_all_true_selected"])} | |',
             f'| parameter error within ±25 % (exact-form effects) | '
             f'{_pct(agg["param_error_within_25pct"])} | all |',
             f'| median parameter error | {_pct(agg["param_error_median_abs"])} | |',
             f'| held-out gap removed by the true effect ≥ 70 % | '
             f'{_pct(agg["held_gap_removed_true_ge_70pct"])} | all |',
             f'| median held-out gap removed by the true effect | '
             f'{_pct(agg["held_gap_removed_true_median"])} | ≥ 70 % |',
             f'| effect cases whose held-out runs show no significant gap | '
             f'{agg["held_gap_not_significant"]} | |',
             f'| false claims on controls | {agg["control_false_claims"]} of {agg["controls"]} '
             '| none |',
             f'| out-of-library reported unexplained | '
             f'{_pct(agg["out_of_library_reported_unexplained"])} | all |',
             f'| mean time per case | {agg["mean_case_wall_s"]:.0f} s | |', '',
             'Verdicts per case class: ' + '; '.join(
                 f'{cat}: ' + ', '.join(f'{n} {v}' for v, n in sorted(c.items()))
                 for cat, c in agg.get('verdict_counts', {}).items()) + '.', '',
             '| case | category | drawn | verdict | selected | param. error | held-out gap '
             'removed (true) | at bound | bench vs healthy bench (largest run) | note |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for r in results:
        drawn = ', '.join(f'{e.candidate} {e.value:.4g}' for e in r.case.effects) or (
            ', '.join(f'{k}={v:.4g}' for k, v in r.case.overrides.items()) or '—')
        perr_txt = _param_error_text(r.scores.get('param_error') or {},
                                     r.scores.get('param_error_absolute') or {})
        rem = r.scores.get('held_gap_removed_true')
        change = r.scores.get('bench_change')
        change_txt = (f'{max(change.values()):.3f}' + (
            '' if r.scores.get('bench_change_visible') else ' (not visible)')
            if change else '—')
        lines.append(f'| {r.case.name} | {r.case.category} | {drawn} | {r.verdict} | '
                     f'{" + ".join(r.selected) or "—"} | {perr_txt} | {_pct(rem)} | '
                     f'{", ".join(r.scores.get("at_bound_terms", [])) or "—"} | '
                     f'{change_txt} | {r.case.note} |')
    lines += _follow_up_lines(results, agg)
    return '\n'.join(lines) + '\n'


def _follow_up_lines(results: Sequence[CaseResult], agg: Mapping[str, Any]) -> list[str]:
    """The follow-ups of the ambiguity sets (:func:`follow_up_ambiguity`), as a table."""
    rows = [r for r in results if r.scores.get('follow_up')]
    if not rows:
        return []
    out = ['', '## Ambiguity sets followed up', '',
           f'The proposed experiment run on the same bench, the case diagnosed again '
           f'(fitted on every earlier run, judged on the new one): '
           f'{agg["follow_ups_resolved_true"]} of '
           f'{agg["follow_ups"]} sets resolved to a true effect, the true effect first in '
           f'{agg["follow_ups_top1_true"]}, {agg["follow_ups_false_terms"]} false terms.', '',
           '| case | set | experiment | verdict after | selected after | sets left |',
           '|---|---|---|---|---|---|']
    for r in rows:
        f = r.scores['follow_up']
        left = '; '.join('{' + ', '.join(m) + '}' for m in f['ambiguity']) or '—'
        out.append(f'| {r.case.name} | {", ".join(f["set"])} | {f["experiment"]} | '
                   f'{f["verdict"]} | {" + ".join(f["selected"]) or "—"} | {left} |')
    return out


def thesis_case(out_dir: str | Path, *, jobs: int = 2, models: Sequence[str] = (
        'as_built', 'thesis_sim'), progress: bool = True) -> dict[str, Diagnosis]:
    """The thesis case: bags from ``thesis_bench`` diagnosed against each model.

    The bench is the thesis's realised test bed with the effects the thesis suspected
    (``profiles/thesis_bench.yaml``); the lab calibrates it as built.  The bags are written
    once into ``out_dir/bags`` and each model's report goes to ``out_dir/vs_<model>``.
    """
    from .report import write_diagnosis_report

    out = Path(out_dir)
    case = Case('thesis_bench', 'thesis', (), {}, 0, 7, 'profile thesis_bench')
    runs = generate_runs(case, nominal='as_built', bench_profile='thesis_bench',
                         bag_dir=out / 'bags')
    train = [r.label for r, lab in zip(runs, experiment_plans()) if lab in TRAIN]
    results = {}
    for model in models:
        prog = default_progress(f'thesis vs {model}') if progress else None
        dg = diagnose(runs, model, train=train, options=DiagnosisOptions(jobs=jobs,
                                                                         progress=prog))
        write_diagnosis_report(dg, runs, out / f'vs_{model}')
        results[model] = dg
    return results


# --------------------------------------------------------------------------
# Other-form benches: the independent emulator, calibrated first
# --------------------------------------------------------------------------
HEALTHY_SEED = 9
"""Noise seed of the other bench's healthy reference runs (the calibration's bags)."""


REPEAT_SEED = 10
"""Noise seed of a second healthy run set: the scatter of a repeat (:func:`bench_change`)."""


def bench_change(runs: Sequence[BenchRun], healthy: Sequence[BenchRun],
                 repeat: Sequence[BenchRun], f_c_hz: float) -> dict[str, float]:
    """How far a case's runs lie from the healthy bench's, experiment by experiment.

    The harness's measure of what the experiments can see, with no model in it: each run
    is compared with the healthy run of the same experiment as if that were the model
    (the diagnosis's figures, :mod:`.compare`), and a healthy repeat (another noise
    seed) gives what noise alone leaves.  The change is ``sqrt(max(0, E^2 - E_rep^2))``
    of the overall excess NRMSE; the exact-form harness's counterpart is the gap against
    the true model ("no significant gap on any run").
    """
    def one(run: BenchRun, ref_run: BenchRun) -> float:
        ref = BenchReference(run, f_c_hz, SIGNALS)
        # the healthy run in the form of a simulation (which carries both line pressures)
        model = {s: np.asarray(ref_run.signals[s], dtype=float) for s in SIGNALS
                 if s != 'dp_pa'}
        model['pressure_a_pa'] = np.asarray(ref_run.signals['dp_pa'], dtype=float)
        model['pressure_b_pa'] = np.zeros_like(model['pressure_a_pa'])
        ref.anchor(model)
        return ref.compare(model).excess_cost

    by_exp = {r.experiment: r for r in healthy}
    rep = {r.experiment: r for r in repeat}
    out = {}
    for run in runs:
        base = by_exp.get(run.experiment)
        if base is None or run.experiment not in rep:
            continue
        out[run.experiment] = math.sqrt(max(0.0, one(run, base) - one(rep[run.experiment],
                                                                      base)))
    return out


_HEALTHY_SETS: dict[tuple[str, ...], tuple[list[BenchRun], list[BenchRun]]] = {}


def healthy_and_repeat(plans: Mapping[str, ExperimentPlan], variant: str = HEALTHY_DEFAULT
                       ) -> tuple[list[BenchRun], list[BenchRun]]:
    """The other bench's healthy runs (:data:`HEALTHY_SEED`) and a healthy repeat
    (:data:`REPEAT_SEED`) of the healthy ``variant``, generated once per process
    (deterministic)."""
    key = (variant, *plans)
    if key not in _HEALTHY_SETS:
        _HEALTHY_SETS[key] = tuple(generate_other_runs(
            Case(f'o_healthy_{seed}', 'control', (), {}, 0, seed, 'healthy', 'other'),
            plans=plans, variant=variant) for seed in (HEALTHY_SEED, REPEAT_SEED))
    return _HEALTHY_SETS[key]


def _scaled(prefix: str, factor: float) -> dict[str, float]:

    h = healthy_spec()
    keys = [f'{prefix}_coulomb_nm', f'{prefix}_static_nm', f'{prefix}_viscous_nm_s_per_rad']
    return {k: getattr(h, k) * factor for k in keys}


def _leak(factor: float) -> dict[str, float]:

    h = healthy_spec()
    return {'leak_laminar_m3_per_s_pa': h.leak_laminar_m3_per_s_pa * factor,
            'leak_turbulent_m3_per_s_sqrtpa': h.leak_turbulent_m3_per_s_sqrtpa * factor}


def _leak_effect() -> TrueEffect:
    """The emulator's leakage (laminar and sqrt(dp) alike): true names ``pump_leakage``
    and ``orifice_leakage`` (the library's sqrt(dp) law).  No parameter value is
    comparable (the laws differ, and the volumetric efficiency is defined at 40 bar, far
    beyond the runs' pressures): the leak flow is compared where the runs saw it
    (:func:`leakage_error`)."""
    alternatives = ('orifice_leakage',) if 'orifice_leakage' in EFFECTS else ()
    return TrueEffect('pump_leakage', float('nan'), False, alternatives)


def leakage_error(case: Case, dg: Diagnosis, variant: str = HEALTHY_DEFAULT) -> float | None:
    """Error of the diagnosed pump leakage on the other bench, compared where the runs saw
    it: the diagnosed model's steady leak at the runs' RMS ``|dp|``
    (:attr:`~sea_diagnosis.engine.Diagnosis.leakage`) against the emulator's own law at
    that ``dp``, as ``fitted / true - 1``; None when the case has no leakage or the
    diagnosis named no leakage term."""
    if dg.leakage is None or not any(e.candidate == 'pump_leakage' for e in case.effects):
        return None
    dp_pa = dg.leakage['dp_pa']['rms']
    true = steady_leakage_m3_per_s(healthy_spec(variant=variant, **case.overrides), dp_pa)
    return float(dg.leakage['after_m3_per_s']['rms'] / true - 1.0)


ADDITIVE_EFFECTS: dict[str, str] = {
    'entrained_air': 'air_fraction',
    'spring_hysteresis': 'spring_dahl_max_nm',
}
"""Effects whose candidate parameter is an absolute amount the healthy bench has some of:
the emulator's field of it (in the candidate's unit; the model's value is the candidate's
:func:`~sea_diagnosis.candidates.nominal_values`)."""


def change_errors(case: Case, dg: Diagnosis, model: PlantParams,
                  variant: str = HEALTHY_DEFAULT) -> dict[str, float | None]:
    """Errors of the diagnosed *change since calibration* of the case's additive effects
    (:data:`ADDITIVE_EFFECTS` and the pump leakage), as ``fitted / true - 1`` of the changes.

    A calibration against a bench of other laws sets an additive parameter to whatever
    stands in best for the healthy bench (on bench a the calibrated free air is 1 %, the
    emulator's 0.4 %: the model's air also carries compliance of other forms), so the
    diagnosed absolute carries that offset.  What the diagnosis claims is the change:
    ``fitted - calibrated`` against ``true - healthy`` (the emulator's own values), as the
    friction and stiffness factors are already compared.  The leakage is compared where
    the runs saw it (:func:`leakage_error`'s ``dp``): the diagnosed model's leak minus the
    calibrated model's, against the emulator's case leak minus its healthy leak.  None
    where the diagnosis named no term of the effect or the true change is zero.
    """
    out: dict[str, float | None] = {}
    case_spec = healthy_spec(variant=variant, **case.overrides)
    healthy = healthy_spec(variant=variant)
    for e in case.effects:
        if e.candidate == 'pump_leakage':
            if dg.leakage is None:
                out[e.candidate] = None
                continue
            dp_pa = dg.leakage['dp_pa']['rms']
            true = (steady_leakage_m3_per_s(case_spec, dp_pa)
                    - steady_leakage_m3_per_s(healthy, dp_pa))
            fitted = dg.leakage['after_m3_per_s']['rms'] - dg.leakage['before_m3_per_s']['rms']
        elif e.candidate in ADDITIVE_EFFECTS:
            field_name = ADDITIVE_EFFECTS[e.candidate]
            value = _fit_value(dg, e.candidate)
            if value is None:
                out[e.candidate] = None
                continue
            true = getattr(case_spec, field_name) - getattr(healthy, field_name)
            fitted = value - nominal_values(get_candidate(e.candidate), model)[0]
        else:
            continue
        out[e.candidate] = float(fitted / true - 1.0) if true != 0.0 else None
    return out


def other_cases() -> list[Case]:
    """Cases on the independent bench (:mod:`sea_diagnosis.other_bench`), the same on
    every healthy variant (:data:`~sea_diagnosis.other_bench.HEALTHY_VARIANTS`; the notes
    give bench ``a``'s constants).

    Every effect has a law unlike the candidate's; the healthy bench itself differs from
    ``as_built`` in form (LuGre friction, laminar + sqrt leakage, dissolving polytropic
    air, Dahl softening spring).  A true value is given where one is comparable with the
    candidate's parameter (friction: the factor on every level; air: the free fraction at
    1 atm; stiffness: true / calibrated; hysteresis: the Dahl band, N·m; delay: periods;
    backlash: the total play, rad; sensor dead band: the total width of its play, rad;
    amplifier gain: the factor; current loop: its bandwidth, Hz).  The leakage has no
    comparable parameter; its flow is compared where the runs saw it
    (:func:`leakage_error`).  The leakage is named truly by either leakage law of the
    library (:attr:`TrueEffect.alternatives`).
    An effect whose candidate (by the name given here) is not in the library is out of
    library: the current clip always (no candidate has a clip); dead band, hose
    compliance, backlash, amplifier gain, current loop and pump mechanical efficiency only
    while the library lacks their candidates.
    """
    k_cal = 160.0
    nan = float('nan')
    singles: list[tuple[str, dict[str, Any], tuple[TrueEffect, ...], int, str]] = [
        ('o_leakage_large', _leak(4.0), (_leak_effect(),), 0,
         'laminar + sqrt leakage x 4'),
        ('o_leakage_small', _leak(2.0), (_leak_effect(),), 0,
         'laminar + sqrt leakage x 2'),
        ('o_air_2pct', {'air_fraction': 0.02}, (TrueEffect('entrained_air', 0.02, False),), 0,
         'polytropic n 1.2, dissolving above 30 bar'),
        ('o_air_3pct', {'air_fraction': 0.03}, (TrueEffect('entrained_air', 0.03, False),), 0,
         'polytropic n 1.2, dissolving above 30 bar'),
        ('o_vane_friction_4', _scaled('vane', 4.0),
         (TrueEffect('actuator_friction', 4.0, False),), 0, 'LuGre levels and viscous x 4'),
        ('o_vane_friction_10', _scaled('vane', 10.0),
         (TrueEffect('actuator_friction', 10.0, False),), 0, 'LuGre levels and viscous x 10'),
        ('o_pump_friction_6', _scaled('pump', 6.0),
         (TrueEffect('pump_friction', 6.0, False),), 0, 'LuGre levels and viscous x 6'),
        ('o_stiffness_085', {'spring_stiffness_nm_per_rad': 0.85 * k_cal},
         (TrueEffect('spring_stiffness', 0.85, False),), 0, 'softening tanh spring, k x 0.85'),
        ('o_hysteresis', {'spring_dahl_max_nm': 1.0},
         (TrueEffect('spring_hysteresis', 1.0, False),), 0, 'Dahl band 1 N·m'),
        ('o_delay_5ms', {}, (TrueEffect('transport_delay', 5.0, False),), 5,
         'set point 5 ms late'),
    ]
    ool: list[tuple[str, dict[str, Any], str, str]] = [
        ('o_deadband', {'spring_deadband_rad': 1.0 / k_cal}, 'sensor_play',
         'rotation-sensor dead band (a play) of 1 N·m of spring torque'),
        ('o_hose_compliance', {'hose_bulk_modulus_pa': 3.0e8}, 'hose_compliance',
         'rubber hose: line compliance about doubled'),
        ('o_backlash', {'backlash_rad': 0.01}, 'spring_backlash',
         'spring-coupling backlash 0.57 deg'),
        ('o_amplifier_gain', {'amplifier_gain_factor': 0.85}, 'amplifier_gain',
         'amplifier gives 85 % of the commanded current'),
        ('o_current_loop', {'current_loop_bandwidth_hz': 12.0}, 'current_loop_lag',
         'current loop 12 Hz (a lag)'),
        ('o_pump_mech_eff', {'pump_pressure_friction': 0.2}, 'pump_mechanical_efficiency',
         'pump friction grows with the pressure (mechanical efficiency 0.83 at 40 bar)'),
        ('o_current_clip', {'current_limit_a': 3.0}, 'current_limit',
         'amplifier clips the current at 3 A (driver limit 12 A): no candidate has a clip'),
    ]
    cases: list[Case] = []
    seeds = iter(range(301, 1000))
    for i in (1, 2):
        cases.append(Case(f'o_control_{i}', 'control', (), {}, 0, next(seeds),
                          'healthy bench, other noise seed', 'other'))
    for name, over, effects, delay, note in singles:
        cases.append(Case(name, 'single', effects, over, delay, next(seeds), note, 'other'))
    # comparable true values of the effects the library has a candidate for (else NaN):
    # backlash as total play (the emulator's dead zone of backlash_rad, as the candidate's);
    # amplifier gain as the factor on the healthy gain; current loop as its bandwidth; the
    # sensor's dead band as the total width of its play (the emulator's band is one),
    # truly named by the zero-zone dead band too (the same sensor fault in the other law)
    comparable = {'spring_backlash': 0.01, 'amplifier_gain': 0.85, 'current_loop_lag': 12.0,
                  'sensor_play': 1.0 / k_cal}
    also = {'sensor_play': tuple(n for n in ('sensor_deadband',) if n in EFFECTS)}
    for name, over, cand, note in ool:
        in_lib = cand in EFFECTS
        effects = ((TrueEffect(cand, comparable.get(cand, nan), False, also.get(cand, ())),)
                   if in_lib else ())
        cases.append(Case(name, 'single' if in_lib else 'out_of_library', effects, over, 0,
                          next(seeds), note, 'other'))
    leak_air = {**_leak(4.0), 'air_fraction': 0.02}
    cases.append(Case('o_leakage+air', 'combination',
                      (_leak_effect(), TrueEffect('entrained_air', 0.02, False)),
                      leak_air, 0, next(seeds),
                      'leakage x 4, air 2 %', 'other'))
    thesis = {**_leak(5.0), 'air_fraction': 0.02, **_scaled('vane', 10.0),
              'spring_deadband_rad': 1.0 / k_cal}
    effects = [_leak_effect(),
               TrueEffect('entrained_air', 0.02, False),
               TrueEffect('actuator_friction', 10.0, False)]
    if 'sensor_play' in EFFECTS:
        effects.append(TrueEffect('sensor_play', 1.0 / k_cal, False, also['sensor_play']))
    cases.append(Case('o_thesis_like', 'combination', tuple(effects), thesis, 0, next(seeds),
                      'leakage x 5, air 2 %, vane friction x 10, sensor dead band 1 N·m',
                      'other'))
    # a run cut short has covered every kind of effect first
    first = ('o_control_1', 'o_leakage_large', 'o_air_3pct', 'o_vane_friction_4',
             'o_delay_5ms', 'o_stiffness_085', 'o_backlash', 'o_hose_compliance',
             'o_deadband', 'o_pump_friction_6')
    return sorted(cases, key=lambda c: first.index(c.name) if c.name in first else len(first))


def generate_other_runs(case: Case, *, nominal: str = NOMINAL,
                        bag_dir: str | Path | None = None,
                        plans: Mapping[str, ExperimentPlan] | None = None,
                        variant: str = HEALTHY_DEFAULT) -> list[BenchRun]:
    """Play the experiment set on the independent bench (healthy ``variant``,
    :data:`~sea_diagnosis.other_bench.HEALTHY_VARIANTS`) with the case's changes, behind
    the lab's driver and controller (nominal beliefs), written as bags and read back."""
    from sea_experiments.recording import write_record_bag


    nom = load_profile(nominal)
    runs = []
    for label, plan in (plans or experiment_plans()).items():
        params = bench.bench_plant(nominal, plan, {'sensors.seed': case.noise_seed})
        driver, controller = _lab_configs(nom, params, plan)
        spec = healthy_spec(params, variant, seed=case.noise_seed, **case.overrides)
        emulated = OtherBench(spec, 1.0 / contract.CONTROL_RATE_HZ_DEFAULT,
                              delay_periods=case.delay_periods)
        record = run_plan(plan, params, driver_overrides=driver,
                          controller_overrides=controller, plant=emulated)
        record = _withhold(record)
        if bag_dir is not None:
            run = load_bag(write_record_bag(record, Path(bag_dir)))
        else:
            run = from_record(record, label)
        runs.append(run)
    return runs


@dataclass(frozen=True)
class Calibration:
    """The model the other-bench cases are diagnosed against and how it was obtained.

    Attributes
    ----------
    model
        Profile name or :class:`PlantParams` given to :func:`diagnose` as ``model``.
    method
        How it was obtained (one line, for the report).
    wall_s
        Wall time of the calibration, s.
    healthy_verdict
        Verdict of the healthy runs against the nominal model (the form gap).
    healthy_gap_nominal
        Held-out excess NRMSE (all signals) of the healthy runs against the nominal model.
    healthy_gap_calibrated
        The same against the calibrated model ("model vs healthy bench" left over).
    terms
        What the calibration changed (candidate names with their fitted text).
    floor
        The calibrated model's residual on the healthy held-out runs (:mod:`.floor`):
        the cases' verdicts are judged against it.
    training_floor
        The same on the healthy training runs (the calibration's in-sample figures).
    variant
        The healthy bench calibrated on (:data:`~sea_diagnosis.other_bench.HEALTHY_VARIANTS`):
        the cases are played on it.
    """

    model: Any
    method: str
    wall_s: float = 0.0
    healthy_verdict: str = ''
    healthy_gap_nominal: float | None = None
    healthy_gap_calibrated: float | None = None
    terms: tuple[str, ...] = ()
    floor: Floor | None = None
    training_floor: Floor | None = None
    variant: str = HEALTHY_DEFAULT

    def to_dict(self) -> dict[str, Any]:
        model = self.model if isinstance(self.model, str) else (
            f'{self.model.profile} + {len(self.model.overrides)} calibrated values')
        return {'model': model,
                'method': self.method, 'wall_s': self.wall_s,
                'healthy_verdict': self.healthy_verdict,
                'healthy_gap_nominal': self.healthy_gap_nominal,
                'healthy_gap_calibrated': self.healthy_gap_calibrated,
                'terms': list(self.terms), 'healthy_bench': self.variant,
                'floor': self.floor.to_dict() if self.floor is not None else None}


def _held_gap(dg: Diagnosis, after: bool) -> float:
    gap = dg.gap_after if after else dg.gap_before
    return float(gap['held_out'].get('overall_excess_nrmse') or 0.0)


def model_from_diagnosis(dg: Diagnosis, nominal: str | PlantParams = NOMINAL) -> PlantParams:
    """The nominal model with the diagnosis's selected terms folded in (their plant
    changes in selection order; a fitted set-point delay is not a plant parameter and is
    left out)."""
    params = nominal if isinstance(nominal, PlantParams) else load_profile(nominal)
    for term in dg.selected:
        over = {k: v for k, v in term['plant_changes'].items() if k != 'delay_periods'}
        if over:
            params = params.with_overrides(over)
    return params


def write_profile(params: PlantParams, path: str | Path, base: str = NOMINAL,
                  comment: str = '') -> Path:
    """``params`` as a profile YAML: ``base`` plus its overrides (usable as ``--model``)."""
    import yaml

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    body = {'base': base, **{k: (float(v) if isinstance(v, (int, float, np.floating))
                                 and not isinstance(v, bool) else v)
                             for k, v in sorted(params.overrides.items())}}
    head = ''.join(f'# {line}\n' for line in comment.splitlines())
    path.write_text(head + yaml.safe_dump(body, sort_keys=False))
    return path


CALIBRATION_METHODS = ('calibrate', 'diagnose', 'none')
"""``calibrate``: :func:`sea_diagnosis.calibrate.calibrate` (the joint grey-box fit);
``diagnose``: the stand-in of before the calibration, kept for comparison: the healthy runs
diagnosed against the nominal model with its selected terms folded in; ``none``: the
nominal model."""


def calibrate_on_healthy(*, nominal: str = NOMINAL, bag_dir: str | Path | None = None,
                         out_dir: str | Path | None = None, method: str = 'calibrate',
                         jobs: int = 2, plans: Mapping[str, ExperimentPlan] | None = None,
                         progress: Callable[[str], None] | None = None,
                         variant: str = HEALTHY_DEFAULT) -> Calibration:
    """Calibrate the model on the other bench's healthy runs (:data:`HEALTHY_SEED`) of the
    healthy ``variant``.

    The healthy runs are always diagnosed against ``nominal`` first: that is the gap
    "model vs healthy bench" before calibration.  ``method``: see
    :data:`CALIBRATION_METHODS`.
    """
    if method not in CALIBRATION_METHODS:
        raise ValueError(f'calibration method {method!r}: one of {CALIBRATION_METHODS}')
    t0 = time.perf_counter()
    plans = plans or experiment_plans()
    healthy = Case('o_healthy', 'control', (), {}, 0, HEALTHY_SEED, 'healthy', 'other')
    runs = generate_other_runs(healthy, nominal=nominal, bag_dir=bag_dir, plans=plans,
                               variant=variant)
    train = [r.label for r, lab in zip(runs, plans) if lab in TRAIN]
    dg = diagnose(runs, nominal, train=train,
                  options=DiagnosisOptions(jobs=jobs, progress=progress))
    if out_dir is not None:
        from .report import write_diagnosis_report

        write_diagnosis_report(dg, runs, Path(out_dir) / 'healthy_vs_nominal')
    gap_nominal = _held_gap(dg, after=False)
    if method == 'calibrate':
        # fitted on the training runs only: the held-out runs judge the calibration
        calibrated = calibrate([r for r in runs if r.label in train], nominal, jobs=jobs,
                               progress=progress,
                               held_out=[r for r in runs if r.label not in train])
        if out_dir is not None:
            calibrated.write(Path(out_dir) / 'calibrated.yaml')
        model = calibrated.params
        how = (f'calibrate on the healthy training runs (healthy bench {variant}, seed '
               f'{HEALTHY_SEED})')
        terms: tuple[str, ...] = tuple(
            f'{e.name} at bound' for e in calibrated.estimates if e.at_bound)
        floor, training_floor = calibrated.floor, calibrated.training_floor
    else:
        if method == 'none':
            model, how, terms = load_profile(nominal), f'none: diagnosed against {nominal}', ()
        else:
            model = model_from_diagnosis(dg, nominal)
            terms = tuple(f'{t["name"]} {t["estimate_text"]}' for t in dg.selected)
            how = (f'interim: the healthy runs (seed {HEALTHY_SEED}) diagnosed against '
                   f'{nominal}, selected terms folded in' + (
                       f' ({"; ".join(terms)})' if terms else ' (none selected)'))
        if out_dir is not None:
            write_profile(model, Path(out_dir) / 'calibrated.yaml', nominal, how)
        # the same measurements calibrate makes, on the held-out and the fitted runs
        floor = measure_floor([r for r in runs if r.label not in train], model,
                              f_c_hz=analysis_band_hz(runs), provenance={'how': how})
        training_floor = measure_floor([r for r in runs if r.label in train], model,
                                       held_out=False, f_c_hz=analysis_band_hz(runs),
                                       provenance={'how': how})
    return Calibration(model, how, time.perf_counter() - t0, dg.verdict, gap_nominal,
                       floor.excess_nrmse, terms, floor, training_floor, variant)


def run_other_case(case: Case, calibration: Calibration, *,
                   options: DiagnosisOptions | None = None,
                   bag_root: str | Path | None = None,
                   plans: Mapping[str, ExperimentPlan] | None = None,
                   follow_up: bool = True) -> CaseResult:
    """Generate a case on the other bench, diagnose it (blind) against the calibrated
    model, score it; with ``follow_up``, an ambiguity set is followed up
    (:func:`follow_up_ambiguity`, ``scores['follow_up']``)."""
    t0 = time.perf_counter()
    bag_dir = None if bag_root is None else Path(bag_root) / case.name
    plans = plans or experiment_plans()
    runs = generate_other_runs(case, bag_dir=bag_dir, plans=plans, variant=calibration.variant)
    train = [r.label for r, lab in zip(runs, plans) if lab in TRAIN]
    dg = diagnose(runs, calibration.model, train=train, options=options,
                  floor=calibration.floor, training_floor=calibration.training_floor)
    scores = score_case(case, dg, runs[0].setup.control_period_s * 1e3)
    if 'pump_leakage' in scores.get('param_error', {}):
        scores['param_error']['pump_leakage'] = leakage_error(case, dg, calibration.variant)
    # the absolute figures kept; the change since calibration is what is scored
    model = (load_profile(calibration.model) if isinstance(calibration.model, (str, Path))
             else calibration.model)
    scores['param_error_absolute'] = dict(scores.get('param_error', {}))
    scores.setdefault('param_error', {}).update(
        change_errors(case, dg, model, calibration.variant))
    change = bench_change(runs, *healthy_and_repeat(plans, calibration.variant),
                          analysis_band_hz(runs))
    scores['bench_change'] = change
    # what the experiments can see at all (not the diagnosis's doing): a change no
    # larger than the diagnosis's gap tolerance on every run is not scored as a miss
    scores['bench_change_visible'] = max(change.values(), default=0.0) > dg.options['gap_tol']
    before = scores['held_gap_before']
    removed = scores.get('held_gap_removed_true')
    if dg.floor is not None:
        floor, tol = dg.floor['excess_nrmse'], dg.floor['tolerance']
    else:
        floor, tol = calibration.healthy_gap_calibrated, dg.options['gap_tol']
    if floor is not None and removed is not None and before - floor > tol:
        # of the change since the healthy bench only (the form gap left by the
        # calibration is not the case's effect); not scored when the change itself is
        # within the floor's tolerance (the ratio of two small numbers says nothing)
        scores['held_change_removed_true'] = removed * before / (before - floor)
    if follow_up and dg.ambiguity and case.category != 'control':
        scores['follow_up'] = follow_up_ambiguity(case, calibration, dg, runs,
                                                  options=options, bag_dir=bag_dir)
    return CaseResult(case, dg.verdict, dg.selected_names(),
                      dg.selected_names()[0] if dg.selected else None, scores,
                      time.perf_counter() - t0, dg)


def follow_up_ambiguity(case: Case, calibration: Calibration, dg: Diagnosis,
                        runs: Sequence[BenchRun], *,
                        options: DiagnosisOptions | None = None,
                        bag_dir: str | Path | None = None) -> dict[str, Any]:
    """What the lab does with an ambiguity set: run the experiment the report proposes.

    The first proposal of the first set (its experiment and parameters, with the
    controller of the runs diagnosed) is played on the same bench, with the case's
    changes, and the case is diagnosed again: fitted on every run so far, judged on the
    new one alone (held out), as a lab tests the set's members on the experiment that
    tells them apart. The scores say whether the proposal resolved the set, and to
    what: ``resolved`` (no ambiguity set left), ``top1_correct``, ``false_terms``.
    """
    proposal = dg.ambiguity[0]['experiments'][0]
    label = f"follow_up_{proposal['experiment']}"
    plan = build_plan(proposal['experiment'], proposal['params'])
    extra = generate_other_runs(case, bag_dir=bag_dir, plans={label: plan},
                                variant=calibration.variant)
    # fitted on every run so far, judged on the new one (the floor's band, so that its
    # figures compare alike)
    if calibration.floor is not None:
        options = replace(options or DiagnosisOptions(),
                          f_c_hz=calibration.floor.analysis_band_hz)
    dg2 = diagnose([*runs, *extra], calibration.model, train=[r.label for r in runs],
                   options=options, floor=calibration.floor,
                   training_floor=calibration.training_floor)
    after = score_case(case, dg2, runs[0].setup.control_period_s * 1e3)
    return {'experiment': proposal['experiment'], 'params': dict(proposal['params']),
            'set': list(dg.ambiguity[0]['members']), 'verdict': dg2.verdict,
            'selected': dg2.selected_names(),
            'ambiguity': [list(a['members']) for a in dg2.ambiguity],
            'resolved': not dg2.ambiguity, 'top1_correct': after.get('top1_correct'),
            'false_terms': after.get('false_terms', []), 'summary': dg2.summary}


def healthy_floor(model: str | Path | PlantParams, *,
                  plans: Mapping[str, ExperimentPlan] | None = None,
                  variant: str = HEALTHY_DEFAULT) -> Floor:
    """The floor of ``model`` on the other bench's healthy held-out runs: the one stored
    in the profile when it has one, else measured on the healthy runs of ``variant`` (seed
    :data:`HEALTHY_SEED`, regenerated: deterministic) the way ``calibrate`` does."""
    if isinstance(model, (str, Path)):
        stored = floor_of_profile(model)
        if stored is not None:
            return stored
        params = load_profile(model)
    else:
        params = model
    plans = plans or experiment_plans()
    healthy = Case('o_healthy', 'control', (), {}, 0, HEALTHY_SEED, 'healthy', 'other')
    runs = generate_other_runs(healthy, plans=plans, variant=variant)
    held = [r for r, lab in zip(runs, plans) if lab not in TRAIN]
    return measure_floor(held, params, f_c_hz=analysis_band_hz(runs), provenance={
        'how': f'the healthy runs (seed {HEALTHY_SEED}) held out of the calibration, '
               'regenerated'})


def rescore(results: Mapping[str, Any], floor: Floor | None, *,
            explained_change: float = 0.70) -> dict[str, Any]:
    """The stored cases' verdicts under the floor rule (:func:`.engine.floor_verdict`).

    The fits are the stored ones; only the verdict rule changes.  Per case: the stored
    verdict, the new one, the change since calibration and the share of it removed.
    Without a floor (the exact-form benches: no calibration) the absolute rule stands and
    the verdicts are the stored ones.  Counts of each verdict per case category, before
    and after.
    """
    known = {c.name: c.category for c in other_cases()} if results.get('bench') == 'other' \
        else {}
    rows = []
    for r in results['cases']:
        s = r['scores']
        name = r['case']['name']
        cat = known.get(name, r['case']['category'])
        before, after = s.get('held_gap_before'), s.get('held_gap_after_final')
        row = {'case': name, 'category': cat, 'selected': r['selected'],
               'at_bound': s.get('at_bound_terms', []),
               'ambiguity': [a['members'] if isinstance(a, dict) else a
                             for a in s.get('ambiguity', [])],
               'held_gap_before': before, 'held_gap_after': after,
               'verdict_before': r['verdict'], 'verdict_after': r['verdict']}
        if floor is not None and before is not None and after is not None \
                and r['verdict'] != NO_GAP:
            f, tol = floor.judge()
            row['change_since_calibration'] = before - f
            row['share_of_change_removed'] = (
                (before - after) / (before - f) if before - f > tol else None)
            row['verdict_after'] = floor_verdict(
                before, after, f, tol, named=bool(r['selected']),
                at_bound=bool(row['at_bound']), ambiguous=bool(row['ambiguity']),
                explained_change=explained_change)
        rows.append(row)
    counts: dict[str, dict[str, dict[str, int]]] = {}
    for row in rows:
        for when in ('before', 'after'):
            c = counts.setdefault(row['category'], {}).setdefault(when, {})
            c[row[f'verdict_{when}']] = c.get(row[f'verdict_{when}'], 0) + 1
    out: dict[str, Any] = {'bench': results.get('bench'), 'command': results.get('command'),
                           'rule': 'floor' if floor is not None else 'absolute (no floor)',
                           'explained_change': explained_change, 'cases': rows,
                           'counts': counts}
    if floor is not None:
        f, tol = floor.judge()
        out['floor'] = {**floor.to_dict(), 'judged': f, 'judged_tolerance': tol}
    return out


def rescore_markdown(res: Mapping[str, Any]) -> str:
    """The rescoring as Markdown: counts per category before and after, then per case."""
    lines = ['# Verdicts rescored', '', f'Results of: `{res.get("command")}`', '',
             f'Rule: {res["rule"]}. The fits are the stored ones; only the verdict rule '
             'changed.', '']
    if res.get('floor'):
        fl = res['floor']
        where = 'held-out' if fl['held_out'] else 'in-sample'
        lines += [f'Floor (model vs healthy bench, {where} '
                  f'healthy runs): {fl["judged"]:.3f} ± {fl["judged_tolerance"]:.3f} excess '
                  'NRMSE of all compared signals (mean of the runs; tolerance: two standard '
                  'deviations of their own scatter).', '']
    verdicts = sorted({v for c in res['counts'].values() for w in c.values() for v in w})
    lines += ['| category | rule | ' + ' | '.join(verdicts) + ' |',
              '|---|---|' + '---|' * len(verdicts)]
    for cat, c in res['counts'].items():
        for when in ('before', 'after'):
            lines.append(f'| {cat} | {when} | ' + ' | '.join(
                str(c[when].get(v, 0)) for v in verdicts) + ' |')
    lines += ['', '| case | category | selected | held-out gap before → after | change since '
              'calibration | share removed | verdict before | verdict after |',
              '|---|---|---|---|---|---|---|---|']
    for r in res['cases']:
        ch = r.get('change_since_calibration')
        sh = r.get('share_of_change_removed')
        gap = (f'{r["held_gap_before"]:.3f} → {r["held_gap_after"]:.3f}'
               if r['held_gap_before'] is not None and r['held_gap_after'] is not None else '—')
        lines.append(f'| {r["case"]} | {r["category"]} | {" + ".join(r["selected"]) or "—"} | '
                     f'{gap} | {"—" if ch is None else f"{ch:+.3f}"} | '
                     f'{"—" if sh is None else f"{100 * sh:.0f} %"} | {r["verdict_before"]} | '
                     f'{r["verdict_after"]} |')
    return '\n'.join(lines) + '\n'


QUICK_EXACT = ('pump_leakage_1', 'control_1', 'current_saturation')
"""The quick exact-form set: one effect, a control, one effect outside the library."""
QUICK_OTHER = ('o_control_1', 'o_delay_5ms', 'o_current_clip')
"""The quick other-bench set (tests, a first look): a control, a single effect the library
has a candidate for, an effect outside it."""
