"""The written diagnosis: Markdown read top to bottom, JSON of every figure, plots.

``write_diagnosis_report(dg, runs, out_dir)`` writes

* ``diagnosis.md``: verdict first, then the gap, where it lies (chain, links,
  frequency, regimes), which candidates explain it (ranking, forward selection, the
  selected terms with uncertainties), how far it shrinks, and what is left;
* ``diagnosis.json``: everything in :meth:`Diagnosis.to_dict` (every number of the
  Markdown and more);
* ``figures/<run>_time.png``: bench, nominal and corrected model in time (load-cell
  torque, ΔP, spring torque) and ``figures/<run>_bode.png``: the same at the excited
  lines (load-cell torque against the input), Agg backend.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sea_analysis.frequency import FrequencyResponse, build_response
from sea_analysis.plots import bode_plot
from sea_analysis.report import markdown_table, to_jsonable

from .candidates import get_candidate
from .compare import CHAIN, PRIMARY
from .data import BenchRun
from .engine import AMBIGUOUS, EXPLAINED, NO_CHANGE, NO_GAP, PARTIAL, UNEXPLAINED, Diagnosis
from .lines import Line, run_lines
from .recorded_range import BAR_PA, L_PER_MIN

__all__ = ['write_diagnosis_report', 'diagnosis_markdown']

_VERDICT_TEXT = {
    NO_GAP: 'no significant gap',
    EXPLAINED: 'gap explained',
    PARTIAL: 'gap partly explained — a significant residual remains',
    UNEXPLAINED: 'gap not explained by any candidate',
    AMBIGUOUS: 'gap explained, but candidates tie: an ambiguity set, not one name',
    NO_CHANGE: 'no change since calibration',
}


def _f(value: Any, fmt: str = '.3g') -> str:
    if value is None:
        return '—'
    if isinstance(value, float) and not math.isfinite(value):
        return '—'
    if isinstance(value, (int, float)):
        return f'{value:{fmt}}'
    return str(value)


def _pct(value: float | None) -> str:
    return '—' if value is None or not math.isfinite(value) else f'{100 * value:.0f} %'


def _headline_rows(before: Mapping[str, Any], after: Mapping[str, Any]) -> list[list[str]]:
    rows = []
    for key, label, fmt in (('load_cell_nrmse', 'load-cell NRMSE', '.3f'),
                            ('load_cell_excess_nrmse', 'load-cell excess NRMSE (noise removed)',
                             '.3f'),
                            ('overall_excess_nrmse', 'excess NRMSE, all compared signals', '.3f'),
                            ('rms_gain_error_db', 'RMS gain error over the excited band, dB',
                             '.2f'),
                            ('rms_phase_error_deg', 'RMS phase error, deg', '.1f')):
        rows.append([label, _f(before.get(key), fmt), _f(after.get(key), fmt)])
    return rows


def diagnosis_markdown(dg: Diagnosis, figures: Sequence[str] = ()) -> str:
    """The Markdown report of ``dg`` (figures: relative paths to list)."""
    md: list[str] = ['# Sim-to-real gap diagnosis', '',
                     f'**Verdict: {_VERDICT_TEXT[dg.verdict]}.** {dg.summary}', '',
                     f'Model: `{dg.model}`. Analysis band 0–{dg.f_c_hz:.0f} Hz (bench and model '
                     f'low-passed alike); gap tolerance {dg.options["gap_tol"]} excess NRMSE. '
                     f'Time {dg.wall_s:.0f} s.', '']
    apart = dg.gaps_apart()
    mvh = apart['model_vs_healthy_bench']
    fit = apart.get('calibration_fit')
    hvt = apart['healthy_bench_vs_today']
    md += ['## Two gaps, apart', '']
    if mvh is None:
        md += ['The model has no floor (no calibration measured on held-out healthy runs): '
               'the gap below mixes **model vs healthy bench** (form and parameter '
               'differences the bench always had) with **healthy bench vs today** (what '
               'changed). Calibrate on healthy reference runs first, with some held out '
               '(`calibrate ... --held-out ...`, docs/diagnosis.md), to tell them apart.', '']
    rows = []
    if fit is not None:
        rows += [['model vs healthy bench, before calibration (fitted runs, worst)',
                  _f(fit['before_calibration_worst_excess_nrmse'], '.3f'),
                  f'base model `{fit["base_model"]}`'],
                 ['model vs healthy bench, left after calibration (fitted runs, worst)',
                  _f(fit['after_calibration_worst_excess_nrmse'], '.3f'),
                  f'calibrated {fit["date_utc"]} on {", ".join(map(str, fit["calibrated_on"]))}']]
    if mvh is not None:
        where = 'held-out' if mvh['held_out'] else 'in-sample (optimistic)'
        rows += [['**model vs healthy bench: the floor** (mean)',
                  f'{mvh["excess_nrmse"]:.3f} ± {mvh["tolerance"]:.3f}',
                  f'{where} healthy runs of {", ".join(mvh["judged_experiments"])}; '
                  'tolerance: two standard deviations of their own scatter'
                  + ('; **no healthy run of today\'s held-out experiments** ({}): a rough '
                     'stand-in'.format(', '.join(mvh['other_experiments']))
                     if mvh.get('other_experiments') else '')
                  + ('; **measured in another analysis band** ({:.0f} Hz against {:.0f} Hz: '
                     'give `--band`)'.format(*mvh['band_mismatch_hz'])
                     if mvh.get('band_mismatch_hz') else '')]]
    rows += [['today vs model, held-out (mean), before the diagnosis',
              _f(hvt['gap_nominal'], '.3f'), ''],
             ['today vs model, held-out (mean), after the selected terms',
              _f(hvt['gap_after_diagnosis'], '.3f'), '']]
    if mvh is not None:
        rows += [['**healthy bench vs today: the change since calibration**',
                  _f(hvt['change_since_calibration'], '+.3f'),
                  'significant' if hvt['change_significant'] else
                  "within the floor's tolerance"],
                 ['change left after the selected terms', _f(hvt['change_left'], '+.3f'), ''],
                 ['share of the change removed', _pct(hvt['share_of_change_removed']),
                  'explained needs ≥ '
                  f'{100 * dg.options.get("explained_change", 0.7):.0f} % and the gap left '
                  'at the floor']]
    md += [markdown_table(['gap', 'excess NRMSE, all compared signals', 'note'], rows), '']
    if dg.ambiguity:
        md += ['## Ambiguity', '',
               'These candidates explain the same residual about equally (BIC within '
               f'{dg.options["bic_threshold"]:g}, gap removed within 10 points: held-out, or '
               'training where the step that took the term ranked by the training runs): the '
               'runs cannot tell them apart, so no single one is named.', '']
        for a in dg.ambiguity:
            on = a.get('judged_on', 'held-out')
            md += [f'- **{{{", ".join(a["members"])}}}** (selected term {a["term"]}, '
                   f'{_pct(a["gap_removed"])} of its {on} gap removed); rivals: '
                   + '; '.join(f'{r["name"]} {r["estimate_text"]} (ΔBIC '
                               f'{r["delta_bic_vs_selected"]:+.1f}, {_pct(r["gap_removed"])})'
                               for r in a['rivals'])]
            for e in a['experiments']:
                md += [f'  - separating experiment **{e["experiment"]}** '
                       f'({", ".join(e["separates"])}): {e["why"]}. Run: `{e["command"]}` '
                       f'with parameters {e["params"]}.']
        # fitted on all that is known, judged on the experiment that tells them apart, in
        # the band the floor was measured in (as the validation harness does)
        indices = ' '.join(str(i) for i in range(len(dg.runs)))
        band_hz = mvh['analysis_band_hz'] if mvh is not None else dg.f_c_hz
        md += ['', 'Then diagnose again with the new bag after these, fitted on these and '
               f'judged on the new one: `diagnose BAGS... NEW_BAG --model {dg.model} '
               f'--train {indices} --band {band_hz:g}` (the bags in the order given here'
               '; the band the floor was measured in, so that it compares alike).']
        md += ['']
    if dg.detection_limits:
        md += ['## What these runs could have seen', '',
               'Nothing was found, which rules out only changes these runs would show. Per '
               'candidate, from its value in the model towards each end of its range: the '
               'smallest change that moves some run\'s simulation by more than '
               f'{dg.detection_limits[0]["threshold"]:.3f} excess NRMSE (the gap tolerance; '
               'against a floor, the change that lifts the floor above its tolerance). A '
               'smaller change may be on the bench unseen; "none": even the end of the range '
               'stays below it.', '',
               markdown_table(['candidate', 'unit', 'in the model', 'smallest change seen'], [
                   [e['name'], e['unit'], _f(e['no_effect'], '.4g'), '; '.join(
                       f'towards {lim["end"]:.4g}: '
                       + ('none' if lim['limit'] is None else f'{lim["limit"]:.4g}')
                       for lim in e['limits'])] for e in dg.detection_limits]), '']
        for e in dg.detection_limits:
            for x in e.get('experiments', []):
                md += [f'- **{e["name"]}** is invisible in these runs at any size; '
                       f'**{x["experiment"]}** excites it: {x["why"]}. Run: '
                       f'`{x["command"]}` with parameters {x["params"]}.']
        md += ['']
    bounded = [s for s in dg.selected if s.get('at_bound')]
    if bounded:
        md += ['> Fitted at a bound, **not counted as explained** (the true value may lie '
               'beyond the bound, or the form differs): ' + '; '.join(
                   f'{s["name"]} {s["estimate_text"]}' for s in bounded), '']
    if dg.in_sample:
        md += ['> Only one run (or every run fitted): the ranking is **in-sample** '
               '(information criterion only); give more runs to hold some out.', '']
    md += ['## Runs', '', markdown_table(
        ['run', 'experiment', 'loop', 'role', 'duration s', 'status', 'effective samples'],
        [[r['label'], r['experiment'], r['control'].replace('_', ' '), r['role'],
          _f(r['duration_s'], '.1f'), r['status'], _f(r['n_eff'], '.0f')] for r in dg.runs]),
        '']

    # ---- 1. the gap
    md += ['## 1. The gap (nominal model)', '',
           'Per run and signal: excess NRMSE = the part of the band-limited residual that '
           'the bench\'s sensor noise does not explain, relative to the standard deviation '
           'of the bench signal (or of the nominal model\'s, when larger).', '']
    rows = []
    for r in dg.runs:
        comp = dg.nominal.comparisons[r['label']]
        ls = dg.nominal.lines.get(r['label'])
        rows.append([r['label'], _f(comp.gaps[PRIMARY].nrmse, '.3f'),
                     _f(comp.gaps[PRIMARY].excess_nrmse, '.3f'),
                     _f(math.sqrt(comp.excess_cost), '.3f'),
                     _f(ls.rms_gain_error_db if ls else None, '.2f'),
                     _f(ls.rms_phase_error_deg if ls else None, '.1f')])
    md += [markdown_table(['run', 'load-cell NRMSE', 'load-cell excess', 'all signals excess',
                           'RMS gain error dB', 'RMS phase error deg'], rows), '']

    # ---- 2. where
    md += ['## 2. Where the gap lies', '', '### Along the causal chain', '']
    titles = {c[0]: c[1] for c in CHAIN}
    md += ['The first stage whose excess NRMSE exceeds the tolerance, and the first link '
           '(a stage\'s response against the previous stage, bench against bench, model '
           'against model) whose response differs. In closed loop the loop carries a '
           'downstream difference back to the command, so the link is the sharper answer. '
           'Gain error at the lowest line of a link, as a static ratio: current → ΔP ~ '
           'N K_t / D_p (pump), ΔP → angle ~ D_a / k_s (vane, spring), spring torque → load '
           'cell ~ k_true / k_calibrated.', '']
    for loc in dg.nominal_locations:
        first = titles.get(loc.first_divergent or '', loc.first_divergent or 'none')
        md += [f'**{loc.label}** — first stage that diverges: **{first}**; first link whose '
               f'response differs: **{loc.first_link or "none"}**.', '']
        md += [markdown_table(['stage', 'excess NRMSE', 'noise NRMSE', 'mean error', 'diverges'],
                              [[c['title'], _f(c['excess_nrmse'], '.3f'),
                                _f(c['noise_nrmse'], '.3f'), _f(c['mean_error'], '.3g'),
                                'yes' if c['diverges'] else 'no'] for c in loc.chain]), '']
        if loc.links:
            md += [markdown_table(
                ['link (stage against the previous)', 'lines', 'RMS gain error dB',
                 'RMS phase error deg', 'significant lines', 'gain error at the lowest line dB'],
                [[lk.link, lk.summary.n_lines, _f(lk.summary.rms_gain_error_db, '.2f'),
                  _f(lk.summary.rms_phase_error_deg, '.1f'), lk.summary.n_significant,
                  _f(lk.errors[0].gain_error_db if lk.errors else None, '+.2f')]
                 for lk in loc.links]), '']
    md += ['### Along frequency (load-cell torque against the input)', '',
           'Gain error = bench / model in dB (negative: the bench gives less); phase error '
           'negative: the bench lags. ± = 95 % bound from the bench\'s standard error. Input '
           'amplitude: N·m of reference (closed loop) or of motor command (open loop). '
           '"no response": the line\'s output SNR is below 6 dB on bench or model (a stuck '
           'output, or a response made of harmonics).', '']
    for loc in dg.nominal_locations:
        if not loc.lines:
            continue
        md += [f'**{loc.label}**', '', markdown_table(
            ['f Hz', 'input amplitude', 'bench dB', 'model dB', 'gain error dB',
             'phase error deg', 'significant', 'build-up bench / model s'],
            [[_f(e.frequency_hz, '.3g'), _f(e.input_amplitude, '.3g'),
              _f(e.bench_gain_db, '.2f'), _f(e.model_gain_db, '.2f'),
              f'{e.gain_error_db:+.2f} ± {e.ci_db:.2f}',
              (f'{e.phase_error_deg:+.1f} ± {e.ci_deg:.1f}'
               if e.bench_responded and e.model_responded else 'no response'),
              'yes' if e.significant else 'no',
              f'{_f(e.bench_build_up_s, ".2f")} / {_f(e.model_build_up_s, ".2f")}']
             for e in loc.lines]), '']
    md += ['### By regime', '']
    rows = []
    for loc in dg.nominal_locations:
        for rg in loc.regimes:
            extra = ''
            if 'bench_peak_asymmetry' in rg.detail:
                extra = (f'peak asymmetry bench {_f(rg.detail["bench_peak_asymmetry"], ".2f")}'
                         f', model {_f(rg.detail["model_peak_asymmetry"], ".2f")}')
            rows.append([loc.label, rg.name, f'{rg.first}: {_f(rg.first_value, ".3f")}',
                         f'{rg.second}: {_f(rg.second_value, ".3f")}', rg.unit, extra])
    md += [markdown_table(['run', 'regime', 'first', 'second', 'measure', 'note'], rows), '']

    # ---- 3. which
    md += ['## 3. Which effect: candidates', '']
    if dg.verdict == NO_GAP:
        md += ['No candidate was fitted: there is no significant gap to explain.', '']
    else:
        md += ['Each candidate alone, fitted on the training runs and judged on the held-out '
               'runs (ranked by the share of the held-out gap it removes, on the NRMSE '
               'scale). ΔBIC < −10 on the training runs is needed to earn a place.', '']
        rows = []
        for k, fit in enumerate(dg.ranking, 1):
            held = fit.held.headline(dg.held)
            on_top = ' + '.join(t[0] for t in fit.base_terms) or 'nominal'
            rows.append([k, get_candidate(fit.name).title, fit.kind, on_top,
                         '; '.join(e.text() for e in fit.estimates), _f(fit.delta_bic, '+.1f'),
                         _pct(fit.held_gap_removed), _f(held.get('load_cell_nrmse'), '.3f'),
                         _f(held.get('rms_gain_error_db'), '.2f'),
                         _f(held.get('rms_phase_error_deg'), '.1f')])
        md += [markdown_table(['rank', 'candidate', 'kind', 'on top of', 'fitted parameter (1σ)',
                               'ΔBIC train', 'held-out gap removed', 'held-out load-cell NRMSE',
                               'held-out RMS gain error dB', 'held-out RMS phase error deg'],
                              rows), '']
        out = dg.steps[0].get('screened_out', []) if dg.steps else []
        if out:
            md += ['Screened out before the full fit (best screened ΔBIC of a few points, '
                   'docs/diagnosis.md §6): ' + ', '.join(
                       f'{r["name"]} ({r["delta_bic"]:+.0f})' for r in out) + '.', '']
        md += ['### Forward selection', '']
        for st in dg.steps:
            base = ' + '.join(t[0] for t in st['base']) or 'nominal'
            best = sorted(st['fits'], key=lambda r: -r['held_gap_removed'])[:4]
            tried = ', '.join(f'{r["name"]} (ΔBIC {r["delta_bic"]:+.0f}, '
                              f'{_pct(r["held_gap_removed"])})' for r in best)
            md += [f'- step {st["step"]} on top of *{base}* (ranked by {st["ranked_by"]} '
                   f'gap): **{st["accepted"] or "nothing accepted"}**; best tried: {tried}']
        for entry in dg.drop_one:
            checks = '; '.join(
                f'{r["name"]} {_pct(r["gap_removed_given_others"])} of the {r["ranked_by"]} '
                f'gap, ΔBIC without it {r["delta_bic_without"]:+.1f}' for r in entry['checks'])
            md += [f'- drop-one check of *{" + ".join(entry["terms"])}* (each term given the '
                   f'others): {checks}: **' + (f'{entry["dropped"]} dropped' if entry['dropped']
                                               else 'all kept') + '**']
        md += ['']
        if dg.selected:
            md += ['### Selected', '',
                   'Final values (joint fit). "After": the model with this and the terms above '
                   'it; "without": the final model without this term (what it is worth). '
                   'Held-out means.', '', markdown_table(
                       ['step', 'term', 'parameter (1σ)', 'plant parameters',
                        'load-cell NRMSE after', 'excess after (all signals)',
                        'excess without it'],
                       [[s['step'], s['title'], s['estimate_text'],
                         ', '.join(f'{k} = {_f(v, ".4g")}' for k, v in s['plant_changes'].items()),
                         _f(s['gap_after_held_out'].get('load_cell_nrmse'), '.3f'),
                         _f(s['gap_after_held_out'].get('overall_excess_nrmse'), '.3f'),
                         _f(s['gap_without_held_out'].get('overall_excess_nrmse'), '.3f')]
                        for s in dg.selected]), '']

        if dg.leakage is not None:
            md += _leakage_lines(dg.leakage)

    # ---- 4. how far
    md += ['## 4. How far the gap shrinks', '']
    for part, label in (('held_out', 'held-out runs'), ('training', 'training runs')):
        if dg.gap_before.get(part):
            md += [f'**{label}**', '', markdown_table(
                ['figure', 'nominal', 'corrected'],
                _headline_rows(dg.gap_before[part], dg.gap_after.get(part, {}))), '']
    if dg.verdict in (PARTIAL, UNEXPLAINED, AMBIGUOUS):
        md += ['### What is left unexplained', '', markdown_table(
            ['run', 'load-cell excess NRMSE', 'worst signal', 'residual band Hz', 'peak Hz',
             'mean residual N·m'],
            [[r['label'], _f(r['excess_nrmse'], '.3f'), r['worst_signal'],
              '—' if not r.get('band_hz') else f'{r["band_hz"][0]:.1f}–{r["band_hz"][1]:.1f}',
              _f(r.get('peak_hz'), '.2f'), _f(r.get('mean'), '.3g')] for r in dg.residual]),
            '']
    if figures:
        md += ['## Figures', ''] + [f'![{Path(f).stem}]({f})' for f in figures] + ['']
    return '\n'.join(md)


def _leakage_lines(leak: Mapping[str, Any]) -> list[str]:
    """The fitted pump leakage where the runs saw it, and at the nominal point."""
    dp, before, after = leak['dp_pa'], leak['before_m3_per_s'], leak['after_m3_per_s']
    names = {'rms': 'RMS of the runs', 'max': 'largest in the runs',
             'nominal': 'nominal point' + (' (extrapolated)' if leak['extrapolated'] else '')}
    rows = [[names[k], _f(dp[k] / BAR_PA, '.3g'), _f(before[k] * L_PER_MIN, '.3g'),
             _f(after[k] * L_PER_MIN, '.3g'),
             _f(after[k] / before[k], '.2f') if before[k] > 0 else '—'] for k in names]
    md = ['**The pump leakage where the runs saw it.** A leak is fitted on the pressures the '
          'runs reached; beyond them the laws part (a laminar and an orifice leak equal at '
          '1 bar differ by a factor of six at 40 bar).']
    if leak['extrapolated']:
        md[0] += (' The nominal point of the volumetric efficiency lies beyond the largest '
                  'recorded |ΔP|: its figure is the fitted law\'s extrapolation, not a '
                  'measurement.')
    return md + ['', markdown_table(['|ΔP|', 'bar', 'model L/min', 'diagnosed L/min',
                                     'ratio'], rows), '']


def _response(lines: Sequence[Line]) -> FrequencyResponse | None:
    if not lines:
        return None
    f = np.array([ln.frequency_hz for ln in lines])
    h = np.array([ln.response for ln in lines])
    rel = np.array([ln.rel_std if math.isfinite(ln.rel_std) else np.inf for ln in lines])
    snr = np.array([10 ** (min(ln.snr_db, 200.0) / 10) for ln in lines])
    return build_response(f, h, snr / (1 + snr), float('nan'), 'stepped_sine', rel_error=rel)


def _time_plot(run: BenchRun, sims: Mapping[str, Mapping[str, np.ndarray]], path: Path) -> None:
    fig = Figure(figsize=(11.0, 8.0), layout='constrained')
    axes = fig.subplots(3, 1, sharex=True)
    t = run.t_s
    step = max(1, t.size // 8000)
    rows = ((PRIMARY, 'Load-cell torque [N·m]', 1.0), ('dp_pa', 'ΔP [bar]', 1e-5),
            ('spring_torque_nm', 'Spring torque [N·m]', 1.0))
    styles = {'bench': dict(color='k', lw=0.9), 'nominal': dict(color='C0', lw=0.8, ls='--'),
              'corrected': dict(color='C3', lw=0.8)}
    for ax, (name, label, scale) in zip(axes, rows):
        ax.plot(t[::step], run.signals[name][::step] * scale, label='bench', **styles['bench'])
        for key, sig in sims.items():
            y = sig['pressure_a_pa'] - sig['pressure_b_pa'] if name == 'dp_pa' else sig[name]
            ax.plot(t[::step], y[:t.size][::step] * scale, label=f'{key} model', **styles[key])
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc='upper right', fontsize=8)
    axes[-1].set_xlabel('Time [s]')
    fig.suptitle(f'{run.label}: bench vs nominal vs corrected model')
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)


def write_diagnosis_report(dg: Diagnosis, runs: Sequence[BenchRun], out_dir: str | Path,
                           *, plots: bool = True) -> dict[str, Path]:
    """Write ``diagnosis.md``, ``diagnosis.json`` and the figures into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures: list[str] = []
    if plots:
        for run in runs:
            sims = dg.signals.get(run.label, {})
            if not sims:
                continue
            safe = ''.join(c if c.isalnum() or c in '-_.' else '_' for c in run.label)
            p = out / 'figures' / f'{safe}_time.png'
            _time_plot(run, sims, p)
            figures.append(str(p.relative_to(out)))
            bench_fr = _response(run_lines(run, run.signals[PRIMARY]))
            if bench_fr is None:
                continue
            responses = [('bench', bench_fr)]
            for key, sig in sims.items():
                fr = _response(run_lines(run, np.asarray(sig[PRIMARY][:run.setup.n])))
                if fr is not None:
                    responses.append((f'{key} model', fr))
            p = out / 'figures' / f'{safe}_bode.png'
            bode_plot(responses, p, title=f'{run.label}: load-cell torque / input',
                      show_coherence=False)
            figures.append(str(p.relative_to(out)))
    md_path = out / 'diagnosis.md'
    md_path.write_text(diagnosis_markdown(dg, figures), encoding='utf-8')
    json_path = out / 'diagnosis.json'
    data = to_jsonable(dg.to_dict())
    data['figures'] = figures
    json_path.write_text(json.dumps(data, indent=1, allow_nan=False), encoding='utf-8')
    return {'markdown': md_path, 'json': json_path}
