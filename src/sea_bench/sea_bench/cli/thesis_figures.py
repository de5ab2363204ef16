"""The thesis's experiments run offline, their figures beside the thesis's numbers.

  ``ros2 run sea_bench thesis_figures [--profile P ...] [--quick]``
  ``python -m sea_bench.cli.thesis_figures`` (without ros2cli)

The figures are defined in :mod:`sea_bench.thesis_figures`.
"""

from __future__ import annotations

import sys
import time

from sea_bench.thesis_figures import PROFILES, FigureSession, figure_table
from sea_experiments.cli import catalogue
from sea_msgs_py.cli import ArgumentParser, fail
from sea_plant_sim.params import load_profile


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run sea_bench thesis_figures``."""
    doc = __doc__.split('\n\n', 1)
    parser = ArgumentParser(prog='thesis_figures', description=doc[0],
                            epilog=doc[1] + '\n' + catalogue())
    parser.add_argument('--profile', action='append', help='plant profile (repeatable; '
                        f'default {", ".join(PROFILES)})')
    parser.add_argument('--quick', action='store_true',
                        help='shorter variants of the runs (fewer cycles, 4 s steps)')
    parser.add_argument('--quiet', action='store_true', help='no progress lines on stderr')
    args = parser.parse_args(argv)
    profiles = tuple(args.profile or PROFILES)
    try:  # refused before any run
        for profile in profiles:
            load_profile(profile)
    except ValueError as exc:
        return fail(str(exc))

    def progress(text: str) -> None:
        if not args.quiet:
            print(text, file=sys.stderr, flush=True)

    session = FigureSession(quick=args.quick, progress=progress)
    t0 = time.perf_counter()
    try:
        table, _ = figure_table(session, profiles)
    except ValueError as exc:
        return fail(str(exc))
    print(table)
    print()
    print('Runs (`run_experiment` arguments; driver overrides only through `run_plan`):')
    for name, spec in session.specs.items():
        print(f'- {name}: `{spec.describe()}`')
    wall = sum(session.wall_s.values())
    print(f'\n{len(session.wall_s)} offline runs, {wall:.0f} s of simulation wall time, '
          f'{time.perf_counter() - t0:.0f} s in all'
          f'{" (quick variants)" if args.quick else ""}.')
    return 0



if __name__ == '__main__':
    sys.exit(main())
