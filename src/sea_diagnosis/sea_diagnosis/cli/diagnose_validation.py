"""``diagnose_validation``: diagnose bench runs with withheld effects and score the answers.

  ``ros2 run sea_diagnosis diagnose_validation --out DIR --jobs 2``
  ``python -m sea_diagnosis.cli.diagnose_validation`` (without ros2cli)

The harness itself is
:mod:`sea_diagnosis.validation`, the method and figures ``docs/diagnosis-validation.md``.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from sea_diagnosis.engine import DiagnosisOptions, default_progress
from sea_diagnosis.validation import (
    aggregate,
    draw_cases,
    results_markdown,
    run_case,
    thesis_case,
)
from sea_msgs_py.cli import ArgumentParser, fail, positive_int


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
    parser.add_argument('--thesis', action='store_true',
                        help='only the thesis case: thesis_bench bags against as_built and '
                             'thesis_sim (reports in OUT/thesis)')
    args = parser.parse_args(argv)
    out = Path(args.out)
    cases = draw_cases(args.seed)
    if args.cases:  # refused before anything is written
        known = {c.name for c in cases}
        unknown = [c for c in args.cases if c not in known]
        if unknown:
            return fail(f'unknown case {unknown[0]!r} (known: {", ".join(sorted(known))})')
        cases = [c for c in cases if c.name in args.cases]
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
    results = []
    t0 = time.perf_counter()
    for i, case in enumerate(cases, 1):
        prog = None if args.quiet else default_progress(f'{case.name}')
        opts = DiagnosisOptions(jobs=args.jobs, progress=prog)
        res = run_case(case, options=opts, bag_root=bag_root)
        results.append(res)
        print(f'[validation {time.perf_counter() - t0:7.1f} s] case {i}/{len(cases)} '
              f'{case.name}: {res.verdict}, selected {res.selected or "nothing"}; '
              f'{json.dumps(res.scores, default=str)}', file=sys.stderr, flush=True)
    agg = aggregate(results)
    command = 'ros2 run sea_diagnosis diagnose_validation ' + ' '.join(
        argv if argv is not None else sys.argv[1:])
    (out / 'results.json').write_text(json.dumps(
        {'aggregate': agg, 'cases': [r.to_dict() for r in results], 'command': command},
        indent=1, default=str))
    (out / 'results.md').write_text(results_markdown(results, agg, command))
    print(json.dumps(agg, indent=1))
    return 0



if __name__ == '__main__':
    sys.exit(main())
