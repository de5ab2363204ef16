r"""``run_experiment``: run named experiments offline (no ROS graph) and record bags.

Examples
--------
  ``ros2 run sea_experiments run_experiment large_force_bandwidth --profile thesis_sim``
  ``ros2 run sea_experiments run_experiment all --profile thesis_bench --bag-dir bags``
  ``ros2 run sea_experiments run_experiment open_loop_sines --set amplitude_nm=12 \
      --plant-set fluid.air_fraction=0.02``

Same signal code, controller class, driver core and plant model as the graph;
much faster than real time.  Each run writes one bag (mcap by default) and
prints its path and headline figures.
"""

from __future__ import annotations

import argparse
import sys
import time

from sea_bag.run_metadata import STATUS_COMPLETED
from sea_bag.writer import STORAGES
from sea_experiments import bench
from sea_experiments.cli import catalogue
from sea_experiments.experiments import EXPERIMENTS, build_plan
from sea_experiments.offline import run_plan
from sea_experiments.player import RunEvent
from sea_experiments.recording import write_record_bag
from sea_msgs_py import contract
from sea_msgs_py.cli import ArgumentParser, CliError, fail, parse_assignments, positive_float


def build_parser() -> argparse.ArgumentParser:
    doc = __doc__.split('\n\n', 1)
    parser = ArgumentParser(prog='run_experiment', description=doc[0],
                            epilog=doc[1] + '\n' + catalogue())
    parser.add_argument('experiment', help='experiment name (listed below), or all')
    parser.add_argument('--profile', default='thesis_sim',
                        help='plant profile name or YAML path (default thesis_sim)')
    parser.add_argument('--set', action='append', metavar='KEY=VALUE',
                        help='experiment parameter override (repeatable)')
    parser.add_argument('--plant-set', action='append', metavar='KEY=VALUE',
                        help='plant parameter override, e.g. fluid.air_fraction=0.02')
    parser.add_argument('--controller-set', action='append', metavar='KEY=VALUE',
                        help='controller parameter override, e.g. kp=2.0')
    parser.add_argument('--driver-set', action='append', metavar='KEY=VALUE',
                        help='driver parameter override, e.g. spring_torque_limit_nm=500 '
                        '(the unprotected physics)')
    parser.add_argument('--bag-dir', default='bags', help='directory for the bags')
    parser.add_argument('--storage', default='mcap', choices=tuple(STORAGES),
                        help='bag storage (default mcap: zstd-compressed chunks)')
    parser.add_argument('--duration', type=positive_float, default=None, metavar='S',
                        help='stop after this many seconds of the run (default: whole plan)')
    parser.add_argument('--rate', type=positive_float, metavar='HZ',
                        default=contract.CONTROL_RATE_HZ_DEFAULT,
                        help=f'control rate, Hz (default {contract.CONTROL_RATE_HZ_DEFAULT:g})')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    return parser


def run_one(name: str, args: argparse.Namespace) -> tuple[str, str]:
    exp_params = parse_assignments(args.set, '--set') if args.experiment != 'all' else {}
    plan = build_plan(name, exp_params)
    plant = bench.bench_plant(args.profile, plan, parse_assignments(args.plant_set,
                                                                    '--plant-set'))
    controller = parse_assignments(args.controller_set, '--controller-set')
    driver = parse_assignments(args.driver_set, '--driver-set')

    def progress(event: RunEvent) -> None:
        if not args.quiet:
            print(f'[{name}] {event.text}', flush=True)

    t0 = time.perf_counter()
    record = run_plan(plan, plant, control_rate_hz=args.rate, duration_s=args.duration,
                      controller_overrides=controller, driver_overrides=driver,
                      progress=progress)
    sim_s = float(record.t_s[-1]) if len(record.t_s) else 0.0
    path = write_record_bag(record, args.bag_dir, storage=args.storage)
    wall = time.perf_counter() - t0
    print(f'[{name}] {record.status}{": " + record.reason if record.reason else ""}; '
          f'{sim_s:.1f} s simulated in {record.wall_time_s:.1f} s '
          f'({sim_s / max(record.wall_time_s, 1e-9):.0f}x real time), bag written in '
          f'{wall - record.wall_time_s:.1f} s', flush=True)
    print(f'[{name}] bag: {path}', flush=True)
    return record.status, str(path)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    names = sorted(EXPERIMENTS) if args.experiment == 'all' else [args.experiment]
    if args.experiment == 'all' and args.set:
        return fail('--set cannot be used with all (parameters differ per experiment)')
    try:
        results = [run_one(name, args) for name in names]
    except (CliError, ValueError) as exc:
        return fail(str(exc))
    except KeyboardInterrupt:
        return fail('interrupted', 130)
    if len(results) > 1:
        print('\nsummary:')
        for name, (status, path) in zip(names, results):
            print(f'  {name:28s} {status:10s} {path}')
    return 0 if all(status == STATUS_COMPLETED for status, _ in results) else 1


if __name__ == '__main__':
    sys.exit(main())
