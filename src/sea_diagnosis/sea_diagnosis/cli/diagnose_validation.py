"""``diagnose_validation``: diagnose bench runs with withheld effects and score the answers.

  ``ros2 run sea_diagnosis diagnose_validation --out DIR --jobs 2``
  ``python -m sea_diagnosis.cli.diagnose_validation`` (without ros2cli)

The harness itself is
:mod:`sea_diagnosis.validation`, the method and figures ``docs/diagnosis-validation.md``.

``--bench exact`` (default): benches that are the model plus the drawn change.
``--bench other``: the independent emulator (:mod:`sea_diagnosis.other_bench`), calibrated
first on its healthy runs (``--calibration``), then every case diagnosed against the
calibrated model; ``--healthy-bench b`` (or ``c``) plays it all on another lab's healthy
bench (other constants in the same laws, :data:`sea_diagnosis.other_bench.HEALTHY_VARIANTS`).
``--quick``: a small case set (the tests' and a first look's).

``--rescore DIR``: no diagnosis; the stored results of an earlier run (``DIR/results.json``)
get the verdicts of the floor rule (the fits are the stored ones; only the verdict rule
changes): ``DIR/rescored.json`` and ``DIR/rescored.md``.  The floor: the one in the
results (a run of this tree), else the one in ``--calibrated YAML`` or
``DIR/calibration/calibrated.yaml``, else measured on the healthy held-out runs against it.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sea_diagnosis.engine import DiagnosisOptions, default_progress
from sea_diagnosis.floor import TRAINING_FLOOR_KEY, Floor, floor_of_profile
from sea_diagnosis.other_bench import HEALTHY_DEFAULT, HEALTHY_VARIANTS
from sea_diagnosis.validation import (
    CALIBRATION_METHODS,
    QUICK_EXACT,
    QUICK_OTHER,
    Calibration,
    aggregate,
    calibrate_on_healthy,
    draw_cases,
    healthy_floor,
    other_cases,
    rescore,
    rescore_markdown,
    results_markdown,
    run_case,
    run_other_case,
    thesis_case,
)
from sea_msgs_py.cli import ArgumentParser, fail, positive_int
from sea_plant_sim.params import load_profile


def _write(out: Path, results: Sequence, command: str, bench: str, calibration: Any,
           done: bool) -> None:
    """results.json and results.md after every case (a cut-off run keeps what it did)."""
    agg = aggregate(results)
    (out / 'results.json').write_text(json.dumps(
        {'aggregate': agg, 'cases': [r.to_dict() for r in results], 'command': command,
         'bench': bench, 'complete': done,
         'calibration': calibration.to_dict() if calibration is not None else None},
        indent=1, default=str))
    (out / 'results.md').write_text(results_markdown(results, agg, command, calibration))


def main(argv: Sequence[str] | None = None) -> int:
    doc = __doc__.split('\n\n', 1)
    parser = ArgumentParser(prog='diagnose_validation', description=doc[0], epilog=doc[1])
    parser.add_argument('--out', default='diagnosis_validation',
                        help='output directory (results.json, results.md, bags/)')
    parser.add_argument('--seed', type=int, default=2024,
                        help='seed of the draws (default 2024)')
    parser.add_argument('--cases', nargs='*', default=None,
                        help='only these case names (default: all)')
    parser.add_argument('--jobs', type=positive_int, default=2,
                        help='worker processes (default 2)')
    parser.add_argument('--no-bags', action='store_true',
                        help='keep the runs in memory (skip writing and reading bags)')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    parser.add_argument('--bench', choices=('exact', 'other'), default='exact',
                        help='exact: the model plus the drawn change; other: the independent '
                             'emulator, calibrated on its healthy runs first')
    parser.add_argument('--calibration', choices=CALIBRATION_METHODS, default='calibrate',
                        help='how the other bench is calibrated (default calibrate: the joint '
                             'fit; diagnose: the healthy runs diagnosed and folded in; none)')
    parser.add_argument('--healthy-bench', choices=tuple(HEALTHY_VARIANTS), default=None,
                        help=f'other bench: its healthy state (default {HEALTHY_DEFAULT}; '
                             'b, c: other labs\', other friction, leakage, air and spring '
                             'constants)')
    parser.add_argument('--calibrated', default=None, metavar='YAML',
                        help='other bench: diagnose against this calibrated profile (e.g. '
                             'OUT/calibration/calibrated.yaml of an earlier run) instead of '
                             'calibrating again')
    parser.add_argument('--no-follow-up', action='store_true',
                        help='other bench: do not run the experiment an ambiguity set '
                             'proposes and diagnose again with it (default: do)')
    parser.add_argument('--quick', action='store_true',
                        help='a small case set (control, one effect, one out of library)')
    parser.add_argument('--thesis', action='store_true',
                        help='only the thesis case: thesis_bench bags against as_built and '
                             'thesis_sim (reports in OUT/thesis)')
    parser.add_argument('--rescore', default=None, metavar='DIR',
                        help='rescore the stored results in DIR with the floor rule (no '
                             'diagnosis): DIR/rescored.json and DIR/rescored.md')
    args = parser.parse_args(argv)
    if args.rescore:
        return _rescore(Path(args.rescore), args.calibrated)
    if args.healthy_bench is not None and args.bench != 'other':
        return fail('--healthy-bench: the exact-form benches have no other healthy state '
                    '(give --bench other)')
    args.healthy_bench = args.healthy_bench or HEALTHY_DEFAULT
    out = Path(args.out)
    cases = (other_cases() if args.bench == 'other'
             else draw_cases(args.seed))
    wanted = args.cases or (list(QUICK_OTHER if args.bench == 'other' else QUICK_EXACT)
                            if args.quick else None)
    if wanted:  # refused before anything is written
        known = {c.name for c in cases}
        unknown = [c for c in wanted if c not in known]
        if unknown:
            return fail(f'unknown case {unknown[0]!r} (known: {", ".join(sorted(known))})')
        cases = [c for c in cases if c.name in wanted]
    if args.calibrated:
        try:
            load_profile(args.calibrated)
        except ValueError as exc:
            return fail(str(exc))
    out.mkdir(parents=True, exist_ok=True)
    if args.thesis:
        res = thesis_case(out / 'thesis', jobs=args.jobs, progress=not args.quiet)
        for model, dg in res.items():
            print(f'vs {model}: {dg.verdict}: {dg.summary}')
            before = dg.gap_before['held_out'].get('overall_excess_nrmse', 0.0)
            print(f'  held-out excess NRMSE (mean, all signals) nominal {before:.3f}')
            for s in dg.selected:
                after = s['gap_after_held_out'].get('overall_excess_nrmse', 0.0)
                without = s['gap_without_held_out'].get('overall_excess_nrmse', 0.0)
                print(f'  {s["step"]}. {s["name"]} {s["estimate_text"]}; held-out excess after '
                      f'{after:.3f}, final model without it {without:.3f}')
        return 0
    bag_root = None if args.no_bags else out / 'bags'
    command = 'python -m sea_diagnosis.cli.diagnose_validation ' + ' '.join(
        argv if argv is not None else sys.argv[1:])
    results: list = []
    t0 = time.perf_counter()
    calibration = None
    if args.bench == 'other' and args.calibrated:
        floor = healthy_floor(args.calibrated, variant=args.healthy_bench)
        calibration = Calibration(load_profile(args.calibrated),
                                  f'given: {Path(args.calibrated).name}',
                                  healthy_gap_calibrated=floor.excess_nrmse, floor=floor,
                                  training_floor=floor_of_profile(args.calibrated,
                                                                  TRAINING_FLOOR_KEY),
                                  variant=args.healthy_bench)
        print(f'[validation] diagnosing against {args.calibrated}', file=sys.stderr)
    elif args.bench == 'other':
        calibration = calibrate_on_healthy(
            bag_dir=None if bag_root is None else bag_root / 'o_healthy',
            out_dir=out / 'calibration', method=args.calibration, jobs=args.jobs,
            progress=None if args.quiet else default_progress('calibration'),
            variant=args.healthy_bench)
        print(f'[validation {time.perf_counter() - t0:7.1f} s] calibration: '
              f'{calibration.method}; healthy held-out excess NRMSE vs nominal '
              f'{calibration.healthy_gap_nominal:.3f}, vs calibrated '
              f'{calibration.healthy_gap_calibrated:.3f}', file=sys.stderr, flush=True)
    for i, case in enumerate(cases, 1):
        prog = None if args.quiet else default_progress(f'{case.name}')
        opts = DiagnosisOptions(jobs=args.jobs, progress=prog)
        if calibration is not None:
            res = run_other_case(case, calibration, options=opts, bag_root=bag_root,
                                 follow_up=not args.no_follow_up)
        else:
            res = run_case(case, options=opts, bag_root=bag_root)
        results.append(res)
        print(f'[validation {time.perf_counter() - t0:7.1f} s] case {i}/{len(cases)} '
              f'{case.name}: {res.verdict}, selected {res.selected or "nothing"}; '
              f'{json.dumps(res.scores, default=str)}', file=sys.stderr, flush=True)
        _write(out, results, command, args.bench, calibration, done=i == len(cases))
    print(json.dumps(aggregate(results), indent=1))
    return 0


def _rescore(results_dir: Path, calibrated: str | None) -> int:
    """``--rescore``: the stored results with the floor rule (module docstring)."""
    path = results_dir / 'results.json'
    if not path.is_file():
        return fail(f'--rescore: no {path}')
    results = json.loads(path.read_text())
    floor = None
    if results.get('bench') == 'other':
        stored = (results.get('calibration') or {}).get('floor')
        if stored:
            floor = Floor.from_dict(stored)
        else:
            profile = Path(calibrated) if calibrated else (
                results_dir / 'calibration' / 'calibrated.yaml')
            if not profile.is_file():
                return fail(f'--rescore: the results hold no floor and there is no {profile} '
                            '(give --calibrated YAML)')
            floor = healthy_floor(profile)
    res = rescore(results, floor)
    (results_dir / 'rescored.json').write_text(json.dumps(res, indent=1, default=str))
    (results_dir / 'rescored.md').write_text(rescore_markdown(res))
    print(rescore_markdown(res))
    return 0


if __name__ == '__main__':
    sys.exit(main())
