"""``analyze``: analyse recorded bags offline: frequency responses, bandwidth, verdicts.

Examples
--------
  ``ros2 run sea_analysis analyze bags/20250314T093015.123Z_large_force_bandwidth_00``
  ``ros2 run sea_analysis analyze SIM_BAG BENCH_BAG --label sim --label bench --out cmp``
  ``ros2 run sea_analysis analyze BAG --lag-size 2000 --window 10:60``
  ``ros2 run sea_analysis analyze --table table_6_6.csv --zero-first``

Reads the experiment metadata of each bag and applies the matching analysis
(``--experiment`` overrides).  Writes ``report.md``, ``analysis.json`` and PNG
figures into ``<bag>_analysis/`` (or ``--out``); several bags give one
comparison report with each bag's own report in a subdirectory.  Nothing is
written unless the whole analysis succeeds.  Errors are one line on stderr,
exit status 2.
"""

from __future__ import annotations

import argparse
import math
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np

from sea_analysis.bandwidth import (
    DEFAULT_MAX_DROOP_DB,
    DEFAULT_MAX_PEAK_DB,
    DEFAULT_MAX_SATURATED_PCT,
    DEFAULT_MAX_TRACKING_ERROR,
)
from sea_analysis.playback import (
    AnalysisOptions,
    known_experiments,
    run_analysis,
)
from sea_analysis.playback.errors import PlaybackError, one_line
from sea_analysis.playback.options import LAG_SIZE_SPA
from sea_analysis.playback.output_dir import AtomicOutputDir
from sea_analysis.playback.table import analyze_table, read_table, write_table_report
from sea_analysis.requirements import NO_RECORD
from sea_analysis.spring_fit import THESIS_BUCKET_LEVER_M
from sea_msgs_py.cli import ArgumentParser, CliError, fail, parse_assignments

LONG_BAG_BYTES = 100_000_000
"""Bags at least this large (about a minute of a full 1 kHz bag) get progress lines."""


def _lag_size(text: str) -> int | str:
    if text.strip().lower() == LAG_SIZE_SPA:
        return LAG_SIZE_SPA
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer or 'spa', got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {value}')
    return value


def _window(text: str) -> tuple[float, float]:
    if ':' not in text:
        raise argparse.ArgumentTypeError(f'expected START:END in s, got {text!r}')
    a, b = text.split(':', 1)
    try:
        start = float(a) if a.strip() else -math.inf
        end = float(b) if b.strip() else math.inf
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected START:END in s, got {text!r}') from None
    if not end > start:
        raise argparse.ArgumentTypeError(f'END must be after START, got {text!r}')
    return start, end


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    doc = __doc__.split('\n\n', 1)
    p = ArgumentParser(prog='analyze', description=doc[0],
                       epilog=doc[1] + '\n\nexperiments:\n' + textwrap.fill(
                           ', '.join(known_experiments()), 88, initial_indent='  ',
                           subsequent_indent='  ')
                       + '\n(the separating experiments of the diagnosis are read by diagnose)')
    p.add_argument('bags', nargs='*', metavar='BAG', help='bag directories')
    p.add_argument('--out', metavar='DIR',
                   help='output directory (default <bag>_analysis next to the bag)')
    p.add_argument('--force', action='store_true', help='replace an existing output directory')
    p.add_argument('--experiment', metavar='NAME',
                   help="analyse as this experiment instead of the bag's metadata")
    p.add_argument('--set', action='append', metavar='KEY=VALUE',
                   help='experiment parameter to rebuild the time line with (with --experiment '
                        'for bags without a plan); repeatable')
    p.add_argument('--label', action='append', metavar='TEXT',
                   help='label of each bag in tables and legends (once per bag)')
    p.add_argument('--window', type=_window, metavar='START:END',
                   help='analyse only this span of plan time, s (either end may be empty)')
    p.add_argument('--lag-size', type=_lag_size, metavar='M',
                   help="Blackman–Tukey lag size in samples, or 'spa' for MATLAB's default "
                        'min(N/10, 30); default: chosen for the lowest frequency of interest')
    p.add_argument('--welch-segment', type=float, metavar='S',
                   help='Welch segment length, s (default: one multisine period, or 4 s)')
    p.add_argument('--coherence-threshold', type=float, default=0.5, metavar='G2',
                   help='flag frequencies with coherence below this (default 0.5)')
    p.add_argument('--confidence', type=float, default=0.95,
                   help='confidence level of the bounds (default 0.95)')
    p.add_argument('--min-snr', type=float, default=6.0, metavar='DB',
                   help='stepped sines: output SNR below which a line has no response (6 dB)')
    p.add_argument('--tracking-threshold', type=float, default=80.0, metavar='PCT',
                   help='NRMSE fit the tracking verdict requires (default 80 %%)')
    p.add_argument('--max-peak-db', type=float, default=DEFAULT_MAX_PEAK_DB, metavar='DB',
                   help='bandwidth: largest closed-loop gain up to the required frequency '
                        '(default +3 dB)')
    p.add_argument('--max-droop-db', type=float, default=DEFAULT_MAX_DROOP_DB, metavar='DB',
                   help='bandwidth: largest attenuation up to the required frequency '
                        '(default 3 dB)')
    p.add_argument('--max-tracking-error', type=float, default=DEFAULT_MAX_TRACKING_ERROR,
                   metavar='E', help='bandwidth: largest |1 - G| up to the required frequency '
                                     '(default 0.5)')
    p.add_argument('--max-saturated', type=float, default=DEFAULT_MAX_SATURATED_PCT,
                   metavar='PCT', help="share of a line's samples at the drive limit above "
                                       'which it is saturated (default 5 %%)')
    p.add_argument('--no-plots', action='store_true', help='skip the PNG figures')
    p.add_argument('--table', action='append', metavar='FILE.csv',
                   help='spring fit on a CSV of (deflection, torque) pairs instead of bags; '
                        'repeatable')
    p.add_argument('--zero-first', action='store_true',
                   help='tables: the thesis bucket-test convention (zero at the first loaded '
                        'reading, mean secant stiffness)')
    p.add_argument('--lever-m', type=float, default=THESIS_BUCKET_LEVER_M,
                   help='tables with mass_kg: bucket lever, m (default 0.25)')
    g = p.add_mutually_exclusive_group()
    g.add_argument('--quiet', action='store_true', help='no progress lines')
    g.add_argument('--progress', action='store_true',
                   help='progress lines on stderr even for short bags')
    p.add_argument('--debug', action='store_true', help='show the traceback of internal errors')
    return p


class _Progress:
    """Progress lines on stderr, prefixed with the elapsed time."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()

    def __call__(self, text: str) -> None:
        print(f'[analyze {time.monotonic() - self.t0:6.1f} s] {text}', file=sys.stderr,
              flush=True)


def _bag_bytes(bags: list[str]) -> int:
    total = 0
    for bag in bags:
        path = Path(bag)
        if path.is_dir():
            total += sum(f.stat().st_size for f in path.iterdir() if f.is_file())
    return total


def _run_tables(args: argparse.Namespace) -> int:
    if args.bags:
        raise CliError('give either bags or --table, not both')
    tables = [read_table(t, args.lever_m) for t in args.table]
    results = [analyze_table(t, args.zero_first, args.confidence, args.lever_m)
               for t in tables]
    first = Path(args.table[0])
    final = Path(args.out) if args.out else first.with_name(first.stem + '_analysis')
    with AtomicOutputDir(final, args.force) as tmp:
        write_table_report(tmp, tables, results, args.zero_first, args.confidence)
    print(f'analysis written to {final}')
    for tab, res in zip(tables, results):
        fit = getattr(res, 'fit', res)
        k = getattr(res, 'k_thesis_nm_per_rad', fit.k_intercept_nm_per_rad)
        print(f'  {tab.path.name}: k = {k:.1f} N·m/rad, R² = {fit.r2_intercept:.4f}, '
              f'{fit.verdict}')
    return 0


def _run_bags(args: argparse.Namespace) -> int:
    if not args.bags:
        raise CliError('no bag given (or use --table FILE.csv)')
    options = AnalysisOptions(
        lag_size_m=args.lag_size, welch_segment_s=args.welch_segment,
        coherence_threshold=args.coherence_threshold, confidence=args.confidence,
        min_snr_db=args.min_snr, tracking_threshold_pct=args.tracking_threshold,
        max_peak_db=args.max_peak_db, max_droop_db=args.max_droop_db,
        max_tracking_error=args.max_tracking_error, max_saturated_pct=args.max_saturated,
        window_s=args.window)
    if args.experiment and args.experiment not in known_experiments():
        raise CliError(f'unknown experiment {args.experiment!r} (known: '
                       f'{", ".join(known_experiments())})')
    params = parse_assignments(args.set, '--set')
    verbose = not args.quiet and (args.progress or _bag_bytes(args.bags) >= LONG_BAG_BYTES)
    out, outcomes = run_analysis(
        args.bags, options, out=args.out, force=args.force, experiment=args.experiment,
        params=params or None, labels=args.label, plots=not args.no_plots,
        progress=_Progress() if verbose else None)
    print(f'analysis written to {out}')
    print(f'  report: {out / "report.md"}')
    for o in outcomes:
        shown = [v for v in o.verdicts if v.verdict.reason != NO_RECORD]
        text = '; '.join(f'{v.name} {v.label}' + (
            f' ({v.verdict.measured_value:.3g} {v.verdict.unit})'
            if v.verdict.measured_value is not None else '') for v in shown)
        print(f'  {o.run.label}: {o.run.experiment}, {o.run.end_status}'
              + (f'; {text}' if text else ''))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        # Numerical warnings (log of a zero gain...) must not add lines to stderr; those
        # raised during an analysis are kept as notes in the report.
        with warnings.catch_warnings(), np.errstate(all='ignore'):
            warnings.simplefilter('ignore')
            return _run_tables(args) if args.table else _run_bags(args)
    except KeyboardInterrupt:
        return fail('interrupted; nothing written', 130)
    except (CliError, PlaybackError, ValueError) as exc:
        return fail(one_line(str(exc)))
    except OSError as exc:
        where = f'{exc.filename}: ' if exc.filename else ''
        return fail(one_line(f'{where}{exc.strerror or exc}'))
    except Exception as exc:  # a bug: still one line, unless --debug
        if args.debug:
            raise
        return fail(one_line(f'internal error ({type(exc).__name__}: {exc}); run with --debug '
                             'for the traceback'), 3)


if __name__ == '__main__':
    sys.exit(main())
