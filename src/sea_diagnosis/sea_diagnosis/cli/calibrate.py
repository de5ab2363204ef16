"""``calibrate``: fit the model to the healthy bench once, then diagnose against it.

Examples
--------
``ros2 run sea_diagnosis calibrate bags/healthy_ol* bags/healthy_lf* --held-out
bags/healthy_sf* bags/healthy_ms* --model as_built --out calibrated.yaml``

``ros2 run sea_diagnosis diagnose bags/today_* --model calibrated.yaml --out diagnosis``

Fits a broad grey-box parameter set (friction level and Stribeck velocity per side,
pump mechanical efficiency, laminar and turbulent leakage, air fraction and polytropic
index, hose compliance, spring stiffness, damping and hysteresis, amplifier gain error
and current-loop bandwidth, set-point delay) jointly on the reference bags, and writes a
plant profile YAML with the fitted values, their uncertainties, the gap left and the
provenance (bags, date, software version), and the *floor*: the gap the calibrated model leaves on
the ``--held-out`` healthy bags (not fitted; without them: on the fitted bags,
flagged in-sample), per run and signal, which ``diagnose`` judges the change since the
calibration against.  The profile is usable as ``--model`` by ``diagnose``
and as the profile of the plant simulator.  Method: ``docs/diagnosis.md``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from sea_diagnosis.calibrate import calibrate
from sea_diagnosis.data import load_bag
from sea_diagnosis.engine import default_progress
from sea_diagnosis.errors import DiagnosisError
from sea_diagnosis.recorded_range import leakage_text
from sea_msgs_py.cli import CliError, fail, parse_assignments
from sea_msgs_py.params import ParameterError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='calibrate', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split('\n\n', 1)[1])
    parser.add_argument('bags', nargs='+', metavar='BAG', help='healthy reference bags')
    parser.add_argument('--held-out', nargs='+', default=[], metavar='BAG',
                        help='healthy bags not fitted: the floor is measured on them (same '
                             'experiments as the bags to be diagnosed later)')
    parser.add_argument('--model', default='as_built',
                        help='plant to start from: profile name or YAML path (default as_built)')
    parser.add_argument('--model-set', action='extend', nargs='+', metavar='KEY=VALUE',
                        help='plant overrides on top of --model (repeatable)')
    parser.add_argument('--out', default='calibrated.yaml',
                        help='profile YAML to write (default calibrated.yaml)')
    parser.add_argument('--jobs', type=int, default=2, help='worker processes (default 2)')
    parser.add_argument('--band', type=float, default=None, metavar='HZ',
                        help='upper edge of the analysis band (default as diagnose)')
    parser.add_argument('--max-iterations', type=int, default=30,
                        help='largest number of least-squares iterations (default 30)')
    parser.add_argument('--no-delay', action='store_true',
                        help='do not scan the set-point delay')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.jobs < 1:
            raise CliError(f'--jobs: must be >= 1, got {args.jobs}')
        say = (lambda msg: None) if args.quiet else default_progress('calibrate')
        runs = []
        for path in args.bags:
            say(f'reading {path}')
            runs.append(load_bag(path))
        held_out = []
        for path in args.held_out:
            say(f'reading {path} (held out)')
            held_out.append(load_bag(path))
        overrides = parse_assignments(args.model_set, '--model-set')
        result = calibrate(runs, args.model, jobs=args.jobs, f_c_hz=args.band,
                           max_nfev=args.max_iterations, fit_delay=not args.no_delay,
                           model_overrides=overrides, held_out=held_out, progress=say)
        path = result.write(args.out)
    except (CliError, DiagnosisError, ParameterError) as exc:
        return fail(str(exc))
    worst = max(g['overall_excess_nrmse'] for g in result.gap_before.values())
    after = max(g['overall_excess_nrmse'] for g in result.gap_after.values())
    print(f'model {result.model} vs healthy bench: worst excess NRMSE {worst:.3f} -> '
          f'{after:.3f} after calibration ({len(runs)} runs, {result.wall_s:.0f} s)')
    for e in result.estimates:
        print(f'  {e.name}: {e.text()}')
    if result.floor is not None:
        print(f'floor (model vs healthy bench): {result.floor.text()}')
    if result.delay_periods:
        print(f'  set-point delay: {result.delay_periods} control period(s)')
    if result.leakage is not None:
        print(f'pump leakage where the runs saw it: {leakage_text(result.leakage)}')
    print(f'profile: {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
