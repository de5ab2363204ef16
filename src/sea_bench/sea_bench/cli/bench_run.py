"""``bench_run``: the main job, one experiment through the full ROS 2 graph.

Starts the simulated bench as separate processes in lockstep (``plant_sim``,
``hw_driver``, ``torque_controller``; ``--composite``: one process) and the
``sequencer`` (which records the run with its ``bag_recorder``), waits for the
run to end, then analyses the bag and prints where it is and the headline
figures.  ``--realtime`` runs the same graph on the wall clock, as a real bench.

Examples
--------
  ``bench_run``   (a shortened large-force bandwidth sweep on thesis_sim)
  ``bench_run spring_calibration --profile thesis_bench``
  ``bench_run small_force_bandwidth --set n_sines=5 --set n_cycles=20``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from sea_bag.run_metadata import STATUS_COMPLETED
from sea_experiments import bench
from sea_experiments.cli import catalogue
from sea_experiments.experiments import build_plan
from sea_experiments.graph import ExecutableNotFoundError, Graph, isolated_env, ros_args
from sea_experiments.launch_bench import start_simulated_bench
from sea_experiments.sched import REALTIME_PRIORITY, rt_priority_for
from sea_msgs_py.cli import ArgumentParser, CliError, fail, parse_assignments

DEFAULT_EXPERIMENT = 'large_force_bandwidth'
MAX_DOMAIN_ID = 232  # the largest ROS_DOMAIN_ID DDS allows on Linux
# The graph makes about 160 lockstep periods per wall second on a 2-core machine (see
# benchmarks/bench_graph.py), so the main job's sweep is cut to 20.6 s of plan to stay
# near 2.5 min: 5 lines (1-5 Hz, one past the 4 Hz requirement), 4 cycles each after a
# 0.5 s settling, 0.5 s rests.  The thesis's sweep runs offline (`run_experiment`).
DEFAULT_PARAMS = {'large_force_bandwidth': {'n_sines': 5, 'n_cycles': 4, 'settling_s': 0.5,
                                            'rest_s': 0.5}}


def _domain_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer, got {text!r}') from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise argparse.ArgumentTypeError(f'must be 0..{MAX_DOMAIN_ID}, got {value}')
    return value


def build_parser() -> argparse.ArgumentParser:
    doc = __doc__.split('\n\n', 1)
    parser = ArgumentParser(prog='bench_run', description=doc[0],
                            epilog=doc[1] + '\n' + catalogue())
    parser.add_argument('experiment', nargs='?', default=DEFAULT_EXPERIMENT,
                        help=f'experiment name, listed below (default {DEFAULT_EXPERIMENT})')
    parser.add_argument('--profile', default='thesis_sim', metavar='PROFILE',
                        help='plant profile of the simulated bench, listed below, or the '
                        'path of a profile YAML (default thesis_sim)')
    parser.add_argument('--set', action='append', metavar='KEY=VALUE',
                        help='experiment parameter (repeatable); without any, the main '
                        'job shortens the default sweep to 5 sines x 4 cycles, 20.6 s of plan')
    parser.add_argument('--plant-set', action='append', metavar='KEY=VALUE',
                        help='plant parameter override (repeatable), e.g. '
                        'fluid.air_fraction=0.02')
    parser.add_argument('--bag-dir', default='bags', metavar='DIR',
                        help='directory for the run bag (default bags)')
    parser.add_argument('--log-dir', default='log/bench_run', metavar='DIR',
                        help='node logs and parameter files go to DIR/<stamp>/ '
                        '(default log/bench_run)')
    parser.add_argument('--domain-id', type=_domain_id, default=None, metavar='ID',
                        help='ROS_DOMAIN_ID of the graph (default: a free one on this '
                        'machine)')
    parser.add_argument('--no-analysis', action='store_true',
                        help='record only; do not analyse the bag')
    parser.add_argument('--realtime', action='store_true',
                        help='run on the wall clock at the control rate, as a real bench '
                        'does (plan time = wall time; needs a machine that holds the '
                        'rate, see docs/real-bench.md), instead of lockstep')
    parser.add_argument('--composite', action='store_true',
                        help="the bench's three nodes in one process (bench_nodes)")
    parser.add_argument('--rt-priority', type=int, default=None, metavar='N',
                        help='with --realtime: SCHED_FIFO priority 1-99 of the bench nodes '
                        f'where the OS allows it (default {REALTIME_PRIORITY}; 0: normal '
                        'scheduling). Not for lockstep, whose graph never sleeps')
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        rt_priority = rt_priority_for('realtime' if args.realtime else 'lockstep',
                                      args.rt_priority)
    except ValueError as exc:
        return fail(f'--rt-priority: {exc}')
    try:
        params = parse_assignments(args.set, '--set') if args.set else dict(
            DEFAULT_PARAMS.get(args.experiment, {}))
        plan = build_plan(args.experiment, params)
        plant = bench.bench_plant(args.profile, plan,
                                  parse_assignments(args.plant_set, '--plant-set'))
    except (CliError, ValueError) as exc:
        return fail(str(exc))
    stamp = time.strftime('%Y%m%dT%H%M%S')
    graph = Graph(log_dir=Path(args.log_dir) / stamp, env=isolated_env(args.domain_id))
    print(f'bench_run: {plan.name} on {args.profile}, {plan.duration_s:.1f} s of plan '
          f'({len(plan.segments)} segments); node logs in {graph.log_dir}', flush=True)
    t0 = time.monotonic()
    try:
        with graph:
            clock_mode = 'realtime' if args.realtime else 'lockstep'
            # the sequencer and its recorder start later: normal scheduling, below the loop
            start_simulated_bench(graph, plant, clock_mode=clock_mode,
                                  composite=args.composite, armed=not args.realtime,
                                  rt_priority=rt_priority)
            if rt_priority:
                fifo = [name for name, node in graph.nodes.items() if node.realtime()]
                where = ', '.join(fifo) or ('refused by the OS (no CAP_SYS_NICE or rtprio '
                                            'limit): normal scheduling')
                print(f'bench_run: SCHED_FIFO {rt_priority}: {where}', flush=True)
            seq = graph.start_bench('sequencer', ros_args(bench.sequencer_parameters(
                plan.name, params, clock_mode=clock_mode, bag_dir=args.bag_dir)))
            shown = 0
            while seq.alive():
                time.sleep(1.0)
                lines = seq.log().splitlines()
                for line in lines[shown:]:
                    if '] [sequencer]:' in line:
                        print('  ' + line.split('] [sequencer]: ', 1)[1], flush=True)
                shown = len(lines)
                graph.check_alive(ignore=('sequencer',))
            lines = seq.log().splitlines()
            for line in lines[shown:]:
                if '] [sequencer]:' in line:
                    print('  ' + line.split('] [sequencer]: ', 1)[1], flush=True)
    except ExecutableNotFoundError as exc:
        return fail(str(exc))
    except RuntimeError as exc:  # a node died
        return fail(str(exc).splitlines()[0] + f' (logs in {graph.log_dir})')
    except KeyboardInterrupt:
        return fail('interrupted', 130)
    results = [json.loads(ln) for ln in seq.log().splitlines() if ln.startswith('{')]
    if not results:
        return fail(f'the sequencer ended without a result (logs in {graph.log_dir})')
    result = results[-1]
    wall = time.monotonic() - t0
    print(f"\nrun {result['status']}{': ' + result['reason'] if result['reason'] else ''} "
          f'in {wall:.0f} s wall ({plan.duration_s / wall:.2f} x real time through the graph)')
    print(f"bag: {result['bag']}")
    if result['bag'] and not args.no_analysis:
        headline(result['bag'])
    return 0 if result['status'] == STATUS_COMPLETED else 1


def headline(bag: str) -> None:
    """Analyse the bag (report next to it) and print its headline figures."""
    from sea_analysis.playback.options import AnalysisOptions
    from sea_analysis.playback.pipeline import run_analysis

    try:
        out_dir, outcomes = run_analysis([Path(bag)], AnalysisOptions(), force=True)
    except ValueError as exc:
        print(f'analysis failed: {exc}')
        return
    print(f'analysis report: {out_dir / "report.md"}')
    for outcome in outcomes:
        analysis = outcome.analysis
        for row in analysis.headline:
            print(f'  {row.label}: {_show(row.value)}')
        for result in analysis.results.values():
            lines = getattr(result, 'lines', None)
            if not lines or not hasattr(lines[0], 'frequency_hz'):
                continue
            print('   f [Hz]  input amp  output amp   gain [dB]  phase [deg]')
            for line in lines:
                print(f'  {line.frequency_hz:6.1f}  {line.input_amplitude:9.2f}  '
                      f'{line.output_amplitude:10.2f}  {line.gain_db:10.2f}  '
                      f'{line.phase_deg:11.1f}')
            break
        for verdict in outcome.verdicts:
            v = verdict.verdict
            why = v.detail.split('; ')[0] if v.status != 'PASS' and v.reason != 'no record' \
                else ''
            print(f'  requirement {v.name}: {v.label}' + (f' ({why})' if why else ''))


def _show(value) -> str:
    """A headline value as text (MeasuredValue: number and unit, or why not)."""
    if hasattr(value, 'status') and hasattr(value, 'unit'):
        return value.text('.3g')
    return str(value)


if __name__ == '__main__':
    sys.exit(main())
