"""``diagnose``: where the bench departs from the model, which effect, how far it shrinks.

Examples
--------
  ``ros2 run sea_diagnosis diagnose bags/*_open_loop_sines_* bags/*_large_force_* \
      bags/*_small_force_* --model as_built --out diagnosis``
  ``ros2 run sea_diagnosis diagnose BAG1 BAG2 BAG3 --model thesis_sim --train 0 1 --jobs 2``

Re-simulates every bag's experiment with the nominal model and the recorded inputs,
locates the gap (causal chain, frequency, regimes), fits the candidate effects on the
training bags, ranks them on the held-out bags, selects a combination by forward
selection and writes ``diagnosis.md``, ``diagnosis.json`` and figures into ``--out``.
Plain Python: no ROS graph is needed.  Method: ``docs/diagnosis.md``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from sea_diagnosis.candidates import CANDIDATES, candidate_names
from sea_diagnosis.data import load_bag
from sea_diagnosis.engine import DiagnosisOptions, default_progress, diagnose
from sea_diagnosis.errors import DiagnosisError
from sea_diagnosis.report import write_diagnosis_report
from sea_msgs_py.cli import (
    ArgumentParser,
    CliError,
    fail,
    non_negative_float,
    parse_assignments,
    positive_float,
    positive_int,
)
from sea_msgs_py.params import ParameterError
from sea_plant_sim.params import load_profile


def build_parser() -> argparse.ArgumentParser:
    doc = __doc__.split('\n\n', 1)
    parser = ArgumentParser(prog='diagnose', description=doc[0], epilog=doc[1])
    parser.add_argument('bags', nargs='+', metavar='BAG', help='recorded bench bags')
    parser.add_argument('--model', default='thesis_sim',
                        help='nominal plant: profile name or YAML path (default thesis_sim)')
    parser.add_argument('--model-set', action='extend', nargs='+', metavar='KEY=VALUE',
                        help='plant overrides on top of --model, e.g. '
                             'fluid.air_fraction=0.02 (repeatable)')
    parser.add_argument('--train', nargs='+', metavar='RUN', default=None,
                        help='training bags by index (0-based), bag name or experiment; the '
                             'rest are held out (default: the last experiment is held out)')
    parser.add_argument('--out', default='diagnosis', help='report directory (default diagnosis)')
    parser.add_argument('--jobs', type=positive_int, default=2,
                        help='worker processes (default 2)')
    parser.add_argument('--candidates', nargs='+', default=None, metavar='NAME',
                        help=f'candidates to try (default all: {", ".join(CANDIDATES)})')
    parser.add_argument('--effects-only', action='store_true',
                        help='leave out the component-mismatch candidates')
    parser.add_argument('--components-first', action='store_true',
                        help='first match the component sizes (pump and vane displacement, '
                             'spring stiffness), then seek effects: for a model of another '
                             'design')
    parser.add_argument('--max-terms', type=positive_int, default=4,
                        help='largest number of selected terms (default 4)')
    parser.add_argument('--gap-tol', type=non_negative_float, default=0.03,
                        help='excess NRMSE below which there is no gap (default 0.03)')
    parser.add_argument('--band', type=positive_float, default=None, metavar='HZ',
                        help='upper edge of the analysis band (default 3 x the highest line)')
    parser.add_argument('--no-limits', action='store_true',
                        help='when nothing is found, skip the detection limits (about 7 '
                             're-simulations per candidate and run)')
    parser.add_argument('--no-plots', action='store_true', help='skip the figures')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        names = tuple(args.candidates) if args.candidates else (
            candidate_names(('effect',)) if args.effects_only else candidate_names())
        options = DiagnosisOptions(
            candidates=names, jobs=args.jobs, f_c_hz=args.band, max_terms=args.max_terms,
            gap_tol=args.gap_tol, components_first=args.components_first,
            detection_limits=not args.no_limits,
            progress=None if args.quiet else default_progress())
        # refuse what can be refused before any progress line or work
        overrides = parse_assignments(args.model_set, '--model-set')
        load_profile(args.model, overrides or None)
        missing = [path for path in args.bags if not Path(path).is_dir()]
        if missing:
            raise CliError(f'{missing[0]}: no such bag directory')
        say = options.progress or (lambda msg: None)
        runs = []
        for path in args.bags:
            runs.append(load_bag(path))
            say(f'read {path}')
        result = diagnose(runs, args.model, train=args.train, options=options,
                          model_overrides=overrides)
        paths = write_diagnosis_report(result, runs, args.out, plots=not args.no_plots)
    except (CliError, DiagnosisError, ParameterError) as exc:
        return fail(str(exc))
    print(f'{result.verdict}: {result.summary}')
    print(f'report: {paths["markdown"]}')
    print(f'every figure as JSON: {paths["json"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
