"""Timing of the whole ROS 2 graph: realtime at the control rate, lockstep cycles/s.

Measured in one run, on this machine, with whatever else it is doing:

* **realtime** (``--rate-hz``, default 1000, for ``--duration-s``, default 60): the
  simulated bench (``plant_sim`` sampling on the wall clock, ``hw_driver``,
  ``torque_controller``) under the ``sequencer`` running ``--experiment`` with its
  bag recorder.  From ``plant_sim``'s ``/diagnostics`` (measured at the hardware
  boundary): samples/s, late samples and overruns, the share of samples answered
  within one period, sample -> raw command latency median / p99 / max, late and
  missing answers; from ``hw_driver``'s: missed periods and faults (watchdog trips);
  from ``/proc``: the CPU time per control period of each bench process, and the CPU time
  a hypervisor took from the machine during the run (``steal``; 0 on bare metal).
* **lockstep**: cycles/s (control periods per wall second while the plan runs) of
  the same graph with the recorder and without it (``record:=false``);
* **floor**: an empty 4-hop cycle through three processes (stand-ins for plant,
  driver and controller that only relay a JointState), in the same run: what rclpy
  and the DDS allow here before any work is done.
* ``--levers``: the same realtime and lockstep figures with one change each
  (``events``: EventsExecutor in every node; ``single``: rclpy's
  SingleThreadedExecutor instead of the default ``LeanExecutor``; ``no_truth``:
  ``publish_truth:=false``; ``composite``: the three bench nodes in one process;
  ``pinned``: plant pinned to CPU 1, the rest on CPU 0; ``normal_sched``: no
  SCHED_FIFO; ``no_record``: no recorder; ``sync_pub``: Fast DDS's synchronous
  publication, no sender thread), for ``--lever-duration-s`` each; ``a+b`` joins
  levers.  SCHED_FIFO is never applied to lockstep, whose graph never sleeps.

The machine's load average is printed first: on a shared machine the figures are
noisy.  The headline (realtime samples/s, in-time share, latency p99, lockstep
cycles/s against the floor) is the last line.

Run from the repository root after ``source scripts/env.sh``:
``python benchmarks/bench_graph.py`` (about 3 min), ``--duration-s 10`` for a quick
look, ``--levers events no_truth composite`` to compare levers.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from sea_experiments import bench
from sea_experiments.graph import Graph, isolated_env, ros_args
from sea_experiments.launch_bench import start_simulated_bench
from sea_experiments.sched import REALTIME_PRIORITY
from sea_msgs_py import contract, messages
from sea_msgs_py.node import CONTROL_QOS, DIAGNOSTICS_QOS, EVENTS_QOS

EXPERIMENT = 'large_force_bandwidth'
LEVERS = {
    'events': {'env': {'SEA_EXECUTOR': 'events'}},
    'single': {'env': {'SEA_EXECUTOR': 'single'}},
    'no_truth': {'plant_node': {'publish_truth': False}},
    'composite': {'composite': True},
    'pinned': {'plant_node': {'cpu': 1}},
    'normal_sched': {'rt_priority': 0},
    'no_record': {'record': False},
    'sync_pub': {'env': {'RMW_FASTRTPS_PUBLICATION_MODE': 'SYNCHRONOUS'}},
}
"""One change each; ``a+b`` on the command line applies several at once."""
FLOOR_TOPICS = ('/bench_floor/a', '/bench_floor/b', '/bench_floor/c', '/bench_floor/d')


class Watcher(Node):
    """Keeps the newest /diagnostics values per status, /clock, and the run events."""

    def __init__(self) -> None:
        super().__init__('bench_graph_watcher')
        self.status: dict[str, dict[str, str]] = {}
        self.clock: list[tuple[float, int]] = []
        self.events: list[dict[str, Any]] = []
        self.create_subscription(DiagnosticArray, contract.TOPIC_DIAGNOSTICS, self._on_diag,
                                 DIAGNOSTICS_QOS)
        self.create_subscription(Clock, contract.TOPIC_CLOCK, self._on_clock,
                                 QoSProfile(depth=1))
        self.create_subscription(String, contract.TOPIC_EXPERIMENT_EVENT, self._on_event,
                                 EVENTS_QOS)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            self.status[s.name] = {kv.key: kv.value for kv in s.values}

    def _on_clock(self, msg: Clock) -> None:
        self.clock.append((time.monotonic(), messages.stamp_ns(msg.clock)))

    def _on_event(self, msg: String) -> None:
        try:
            self.events.append(json.loads(msg.data))
        except json.JSONDecodeError:
            pass

    def spin_for(self, seconds: float, until=None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            rclpy.spin_once(self, timeout_sec=0.05)


@dataclass
class Variant:
    """One configuration of the graph (a lever applied, or none)."""

    name: str = 'baseline'
    env: dict[str, str] = field(default_factory=dict)
    plant_node: dict[str, Any] = field(default_factory=dict)
    composite: bool = False
    rt_priority: int = REALTIME_PRIORITY
    """SCHED_FIFO priority of the bench's nodes on the wall clock, as ``bench_run
    --realtime`` starts them (where the OS allows it; 0: normal scheduling)."""
    record: bool = True

    @classmethod
    def lever(cls, name: str) -> Variant:
        """The variant of lever ``name``, or of ``a+b+...``: all of them at once."""
        variant = cls(name)
        for part in name.split('+'):
            spec = LEVERS[part]
            variant.env.update(spec.get('env', {}))
            variant.plant_node.update(spec.get('plant_node', {}))
            variant.composite |= bool(spec.get('composite', False))
            variant.rt_priority = int(spec.get('rt_priority', variant.rt_priority))
            variant.record &= bool(spec.get('record', True))
        return variant


def _start(graph: Graph, variant: Variant, clock_mode: str, rate_hz: float,
           experiment: str, duration_s: float, record: bool, bag_dir: Path):
    plant = bench.bench_plant('thesis_sim')
    graph.env.update(variant.env)
    pinned = 'cpu' in variant.plant_node
    # SCHED_FIFO only on the wall clock: a lockstep graph never sleeps and would hold the CPU
    start_simulated_bench(graph, plant, clock_mode=clock_mode, control_rate_hz=rate_hz,
                          plant_node=variant.plant_node, composite=variant.composite,
                          armed=clock_mode == 'lockstep',
                          rt_priority=variant.rt_priority if clock_mode == 'realtime' else 0)
    if pinned:  # the rest of the bench on the other CPU
        for name, node in graph.nodes.items():
            if name != 'plant_sim':
                os.sched_setaffinity(node.process.pid, {0})
    return graph.start_bench('sequencer', ros_args({
        'experiment': experiment, 'use_sim_time': clock_mode == 'lockstep',
        'control_rate_hz': float(rate_hz), 'duration_s': float(duration_s),
        'record': record, 'bag_dir': str(bag_dir)}))


def _cpu_s(pid: int) -> float:
    """CPU time (user + system) of process ``pid`` so far, s; NaN once it is gone."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return float('nan')
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _steal_s() -> float:
    """CPU time the hypervisor took from this machine's CPUs so far (``steal`` of
    ``/proc/stat``), s: a virtual machine's vCPUs that did not run while they had work."""
    try:
        fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()
    except OSError:
        return float('nan')
    return int(fields[8]) / os.sysconf('SC_CLK_TCK') if len(fields) > 8 else float('nan')


def _bench_cpu(graph: Graph) -> dict[str, float]:
    """CPU time so far of each bench process (not the sequencer), s."""
    return {name: _cpu_s(node.process.pid) for name, node in graph.nodes.items()
            if name != 'sequencer'}


def _number(values: Mapping[str, str], key: str) -> float:
    try:
        return float(values.get(key, 'nan'))
    except ValueError:
        return float('nan')


def run_realtime(variant: Variant, rate_hz: float, duration_s: float,
                 experiment: str, work: Path) -> dict[str, float]:
    """Realtime under the sequencer (with its recorder unless the variant has none) for
    ``duration_s`` of plan."""
    with Graph(log_dir=work / f'rt_{variant.name}', env=isolated_env()) as graph:
        os.environ['ROS_DOMAIN_ID'] = graph.env['ROS_DOMAIN_ID']
        watcher = _restart_watcher()
        seq = _start(graph, variant, 'realtime', rate_hz, experiment, duration_s,
                     variant.record, work / 'bags')
        t0 = time.monotonic()
        # from the plant's first sampling report on (discovery and start-up not counted)
        watcher.spin_for(30.0, until=lambda: 'samples' in watcher.status.get(
            'sea/plant_sim', {}))
        cpu0, samples0 = _bench_cpu(graph), _number(
            watcher.status.get('sea/plant_sim', {}), 'samples')
        steal0 = _steal_s()
        watcher.spin_for(duration_s + 60.0, until=lambda: not seq.alive())
        cpu1, steal1 = _bench_cpu(graph), _steal_s()
        wall = time.monotonic() - t0
        plant = dict(watcher.status.get('sea/plant_sim', {}))
        driver = dict(watcher.status.get('sea/hw_driver', {}))
        result = [json.loads(ln) for ln in seq.log().splitlines() if ln.startswith('{')]
    status = result[-1]['status'] if result else 'no result'
    periods = _number(plant, 'samples') - samples0
    cpu_us = {f'cpu_us_per_period_{name}': (cpu1[name] - cpu0[name]) / periods * 1e6
              for name in cpu0} if periods > 0 else {}
    return {
        **cpu_us,
        'wall_s': wall,
        'steal_ms': (steal1 - steal0) * 1e3,
        'status': status,
        'samples_per_s': _number(plant, 'sample_rate_hz'),
        'samples': _number(plant, 'samples'),
        'answered': _number(plant, 'answered'),
        'samples_late': _number(plant, 'samples_late'),
        'overruns': _number(plant, 'overruns'),
        'in_time_share': _number(plant, 'in_time_share'),
        'answers_late': _number(plant, 'answers_late'),
        'answers_missing': _number(plant, 'answers_missing'),
        'latency_p50_ms': _number(plant, 'latency_p50_ms'),
        'latency_p99_ms': _number(plant, 'latency_p99_ms'),
        'latency_max_ms': _number(plant, 'latency_max_ms'),
        'driver_missed': _number(driver, 'missed_periods_total'),
        'driver_late': _number(driver, 'late_commands'),
        'watchdog_trips': _number(driver, 'faults_total'),
    }


def run_lockstep(variant: Variant, sim_s: float, record: bool,
                 experiment: str, work: Path) -> float:
    """Control periods per wall second while a lockstep plan of ``sim_s`` runs."""
    tag = f"ls_{variant.name}_{'rec' if record else 'norec'}"
    with Graph(log_dir=work / tag, env=isolated_env()) as graph:
        os.environ['ROS_DOMAIN_ID'] = graph.env['ROS_DOMAIN_ID']
        watcher = _restart_watcher()
        seq = _start(graph, variant, 'lockstep', contract.CONTROL_RATE_HZ_DEFAULT, experiment,
                     sim_s, record, work / 'bags')
        watcher.spin_for(sim_s * 20 + 120.0, until=lambda: not seq.alive())
        starts = [e['stamp_ns'] for e in watcher.events if e.get('event') == 'plan_start']
        ends = [e['stamp_ns'] for e in watcher.events if e.get('event') == 'run_end']
    if not starts or not ends or len(watcher.clock) < 2:
        return float('nan')
    inside = [(w, s) for w, s in watcher.clock if starts[0] <= s <= ends[-1]]
    if len(inside) < 2:
        return float('nan')
    (w0, s0), (w1, s1) = inside[0], inside[-1]
    period_ns = 1e9 / contract.CONTROL_RATE_HZ_DEFAULT
    return (s1 - s0) / period_ns / (w1 - w0)


# ------------------------------------------------------------------- floor
class _FloorOrigin(Node):
    def __init__(self) -> None:
        super().__init__('bench_floor_origin')
        self.count = 0
        self.pub = self.create_publisher(JointState, FLOOR_TOPICS[0], CONTROL_QOS)
        self.create_subscription(JointState, FLOOR_TOPICS[3], self._back, CONTROL_QOS)

    def _back(self, msg: JointState) -> None:
        self.count += 1
        self.send(messages.stamp_ns(msg.header.stamp) + 1)

    def send(self, k: int) -> None:
        self.pub.publish(messages.make_joint_state(k, ['a'], position=[0.0]))


def floor_role(role: str) -> int:
    """A relay process of the floor cycle: ``relay`` (a->b, c->d) or ``echo`` (b->c)."""
    rclpy.init()
    node = Node(f'bench_floor_{role}')
    pairs = [(0, 1), (2, 3)] if role == 'relay' else [(1, 2)]
    for src, dst in pairs:
        pub = node.create_publisher(JointState, FLOOR_TOPICS[dst], CONTROL_QOS)
        node.create_subscription(JointState, FLOOR_TOPICS[src],
                                 lambda m, p=pub: p.publish(m), CONTROL_QOS)
    from sea_msgs_py.node import make_executor

    executor = make_executor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    return 0


def run_floor(seconds: float, env_extra: Mapping[str, str]) -> float:
    """Empty 4-hop cycles per second through three processes."""
    env = {**isolated_env(), **env_extra}
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    procs = [subprocess.Popen([sys.executable, __file__, '--role', role], env=env)
             for role in ('relay', 'echo')]
    _shutdown_watcher()
    rclpy.init()
    node = _FloorOrigin()
    from sea_msgs_py.node import make_executor

    saved = os.environ.get('SEA_EXECUTOR')
    os.environ.update(env_extra)  # the origin spins the same executor as the relays
    executor = make_executor()
    if saved is None:
        os.environ.pop('SEA_EXECUTOR', None)
    else:
        os.environ['SEA_EXECUTOR'] = saved
    executor.add_node(node)
    try:
        end = time.monotonic() + 20.0  # discovery: until a cycle closes
        while node.count == 0 and time.monotonic() < end:
            node.send(0)
            for _ in range(10):
                executor.spin_once(timeout_sec=0.01)
        start_count, t0 = node.count, time.monotonic()
        while time.monotonic() - t0 < seconds:
            executor.spin_once(timeout_sec=0.1)
        rate = (node.count - start_count) / (time.monotonic() - t0)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()
        for p in procs:
            p.send_signal(2)
        for p in procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
    return rate


# --------------------------------------------------------------- watcher
_WATCHER: list[Watcher] = []


def _shutdown_watcher() -> None:
    while _WATCHER:
        _WATCHER.pop().destroy_node()
    if rclpy.ok():
        rclpy.shutdown()


def _restart_watcher() -> Watcher:
    """A fresh rclpy context on the current ROS_DOMAIN_ID with a new watcher."""
    _shutdown_watcher()
    rclpy.init()
    _WATCHER.append(Watcher())
    return _WATCHER[0]


def _show_realtime(name: str, r: Mapping[str, Any]) -> None:
    cpu = {k.removeprefix('cpu_us_per_period_'): v for k, v in r.items()
           if k.startswith('cpu_us_per_period_')}
    if cpu:
        print(f'realtime {name:10s} CPU per period: ' + ', '.join(
            f'{k} {v:.0f} us' for k, v in cpu.items())
            + f"; VM steal {r['steal_ms']:.0f} ms over the run", flush=True)
    if not r['answered'] > 0:  # plant_sim counts answers within 100 periods only
        print(f"realtime {name:10s} {r['samples_per_s']:8.1f} samples/s  NO sample answered "
              f"within 100 periods; late samples {r['samples_late']:.0f}, overruns "
              f"{r['overruns']:.0f}; watchdog trips {r['watchdog_trips']:.0f} "
              f"({r['status']})", flush=True)
        return
    print(f"realtime {name:10s} {r['samples_per_s']:8.1f} samples/s  in time "
          f"{100 * r['in_time_share']:6.2f} %  latency p50 {r['latency_p50_ms']:.2f} / p99 "
          f"{r['latency_p99_ms']:.2f} / max {r['latency_max_ms']:.1f} ms  late answers "
          f"{r['answers_late']:.0f}, missing {r['answers_missing']:.0f}; late samples "
          f"{r['samples_late']:.0f}, overruns {r['overruns']:.0f}; driver missed "
          f"{r['driver_missed']:.0f}, watchdog trips {r['watchdog_trips']:.0f} "
          f"({r['status']})", flush=True)


def _lever_name(text: str) -> str:
    unknown = [part for part in text.split('+') if part not in LEVERS]
    if unknown:
        raise argparse.ArgumentTypeError(
            f"unknown lever {', '.join(map(repr, unknown))} (one of {', '.join(sorted(LEVERS))})")
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--role', choices=('relay', 'echo'), help=argparse.SUPPRESS)
    parser.add_argument('--duration-s', type=float, default=60.0,
                        help='realtime run length, s (default 60)')
    parser.add_argument('--rate-hz', type=float, default=1000.0)
    parser.add_argument('--lockstep-s', type=float, default=5.0,
                        help='simulated seconds of each lockstep run (default 5)')
    parser.add_argument('--floor-s', type=float, default=10.0)
    parser.add_argument('--experiment', default=EXPERIMENT)
    parser.add_argument('--levers', nargs='*', default=[], type=_lever_name,
                        help=f"levers to compare, each alone or joined by '+' "
                             f"({', '.join(sorted(LEVERS))})")
    parser.add_argument('--lever-duration-s', type=float, default=20.0)
    parser.add_argument('--json', type=Path, help='also write the figures here')
    parser.add_argument('--keep', type=Path, help='keep the node logs and bags here')
    args = parser.parse_args(argv)
    if args.role:
        return floor_role(args.role)
    print(f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs; '
          f'rate {args.rate_hz:g} Hz; {args.experiment}', flush=True)
    out: dict[str, Any] = {'load_average': os.getloadavg()[0]}
    with tempfile.TemporaryDirectory(prefix='bench_graph_') as tmp:
        work = args.keep or Path(tmp)
        floor = run_floor(args.floor_s, {})
        print(f'floor    empty 4-hop cycle {floor:8.1f} cycles/s', flush=True)
        out['floor_cycles_per_s'] = floor
        base = Variant()
        rt = run_realtime(base, args.rate_hz, args.duration_s, args.experiment, work)
        _show_realtime('baseline', rt)
        out['realtime'] = {'baseline': rt}
        out['lockstep'] = {}
        for record in (True, False):
            rate = run_lockstep(base, args.lockstep_s, record, args.experiment, work)
            label = 'with recorder' if record else 'no recorder'
            print(f'lockstep baseline   {label:14s} {rate:8.1f} cycles/s '
                  f'({rate / contract.CONTROL_RATE_HZ_DEFAULT:.2f} x real time at 1 kHz)',
                  flush=True)
            out['lockstep'][f"baseline_{'rec' if record else 'norec'}"] = rate
        for name in args.levers:
            variant = Variant.lever(name)
            if 'SEA_EXECUTOR' in variant.env:
                f = run_floor(args.floor_s, variant.env)
                print(f'floor    {name:10s} {f:8.1f} cycles/s', flush=True)
                out[f'floor_cycles_per_s_{name}'] = f
            r = run_realtime(variant, args.rate_hz, args.lever_duration_s,
                             args.experiment, work)
            _show_realtime(name, r)
            out['realtime'][name] = r
            if not (variant.env or variant.plant_node or variant.composite
                    or not variant.record):
                continue  # lockstep has no SCHED_FIFO: the baseline's figure
            rate = run_lockstep(variant, args.lockstep_s, variant.record, args.experiment,
                                work)
            label = 'with recorder' if variant.record else 'no recorder'
            print(f'lockstep {name:10s} {label:14s} {rate:8.1f} cycles/s', flush=True)
            out['lockstep'][f"{name}_{'rec' if variant.record else 'norec'}"] = rate
        _shutdown_watcher()
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=str))
    ls = out['lockstep']
    print(f"headline: realtime {args.rate_hz:g} Hz {rt['samples_per_s']:.1f} samples/s, "
          f"{100 * rt['in_time_share']:.2f} % answered in time, latency p50 "
          f"{rt['latency_p50_ms']:.2f} ms p99 {rt['latency_p99_ms']:.2f} ms, watchdog trips "
          f"{rt['watchdog_trips']:.0f}; lockstep {ls['baseline_rec']:.0f} cycles/s with "
          f"recorder, {ls['baseline_norec']:.0f} without, floor {floor:.0f} cycles/s "
          f"(load {out['load_average']:.1f})")
    return 0


if __name__ == '__main__':
    sys.exit(main())
