"""The installed launch files and parameter files give the nodes what the main job gives them.

``launch`` and ``launch_ros`` are not on PyPI, so the launch files are evaluated
here with a minimal stand-in of the few classes they use (recording their
arguments), the way ``ros2 launch`` evaluates them: declared arguments with
their defaults, overridden by ``name:=value``, then the opaque function.
"""

from __future__ import annotations

import importlib.util
import os
import shlex
import subprocess
import sys
import types
from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory

from sea_experiments import bench
from sea_experiments.graph import BENCH_EXECUTABLES
from sea_experiments.launch_bench import start_simulated_bench
from sea_experiments.sched import REALTIME_PRIORITY
from sea_plant_sim.params import available_profiles, load_profile

SHARE = Path(get_package_share_directory('sea_experiments'))


class _Recorded:
    """A launch entity: its positional and keyword arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


def _shim() -> dict[str, types.ModuleType]:
    names = {
        'launch': {'LaunchDescription': _Recorded},
        'launch.actions': {name: type(name, (_Recorded,), {}) for name in (
            'DeclareLaunchArgument', 'OpaqueFunction', 'LogInfo', 'Shutdown')},
        'launch.substitutions': {'LaunchConfiguration': _LaunchConfiguration},
        'launch_ros': {},
        'launch_ros.actions': {'Node': type('Node', (_Recorded,), {})},
    }
    modules = {}
    for name, attributes in names.items():
        module = types.ModuleType(name)
        module.__dict__.update(attributes)
        modules[name] = module
    return modules


def evaluate(launch_file: str, monkeypatch, **arguments: str) -> list[_Recorded]:
    """The entities ``ros2 launch sea_experiments <launch_file> k:=v ...`` would run."""
    for name, module in _shim().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('launch_file', SHARE / 'launch' / launch_file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    context = {}
    entities = []
    for entity in description.args[0]:
        kind = type(entity).__name__
        if kind == 'DeclareLaunchArgument':
            name = entity.args[0]
            if name in arguments:
                context[name] = arguments.pop(name)
            elif 'default_value' in entity.kwargs:
                context[name] = entity.kwargs['default_value']
            else:
                raise ValueError(f'required launch argument {name!r} not given')
        elif kind == 'OpaqueFunction':
            entities += entity.kwargs['function'](context)
    assert not arguments, f'not declared by {launch_file}: {sorted(arguments)}'
    return entities


def nodes(entities) -> list[_Recorded]:
    return [e for e in entities if type(e).__name__ == 'Node']


class _MainJobGraph:
    """What the main job's :func:`start_simulated_bench` starts, without starting it."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.rt_priority = 0  # Graph's: the scheduling of what starts next
        self.started: list[tuple[str, list[str]]] = []

    def start_bench(self, name, args=()):
        self.started.append((name, list(args)))


def _params_file(args: list[str]) -> dict:
    return yaml.safe_load(Path(args[args.index('--params-file') + 1]).read_text())


@pytest.mark.parametrize('clock_mode', bench.CLOCK_MODES)
@pytest.mark.parametrize('profile', available_profiles())
def test_bench_launch_starts_the_main_jobs_nodes_with_its_parameters(
        profile, clock_mode, monkeypatch, tmp_path):
    launched = nodes(evaluate('bench.launch.py', monkeypatch, profile=profile,
                              clock_mode=clock_mode))
    main_job = _MainJobGraph(tmp_path)
    start_simulated_bench(main_job, load_profile(profile), clock_mode=clock_mode)

    assert [(n.kwargs['package'], n.kwargs['executable']) for n in launched] == \
        [BENCH_EXECUTABLES[name] for name, _ in main_job.started]
    for node, (name, args) in zip(launched, main_job.started):
        assert node.kwargs['name'] == name
        (path,) = node.kwargs['parameters']
        assert yaml.safe_load(Path(path).read_text()) == _params_file(args)
    # and the installed parameter file holds the same values for all three nodes
    installed = yaml.safe_load(
        (SHARE / 'config' / bench.config_file_name(profile, clock_mode)).read_text())
    assert installed == {name: _params_file(args)[name] for name, args in main_job.started}


def test_bench_launch_parameters_are_the_profiles_hardware(monkeypatch):
    launched = {n.kwargs['name']: yaml.safe_load(Path(n.kwargs['parameters'][0]).read_text())
                for n in nodes(evaluate('bench.launch.py', monkeypatch, profile='as_built',
                                        clock_mode='realtime'))}
    driver = launched['hw_driver']['hw_driver']['ros__parameters']
    controller = launched['torque_controller']['torque_controller']['ros__parameters']
    plant = launched['plant_sim']['plant_sim']['ros__parameters']
    profile = load_profile('as_built').values
    assert driver['spring_stiffness_nm_per_rad'] == profile['spring.stiffness_nm_per_rad']
    assert controller['gear_ratio'] == profile['gearbox.ratio']
    # the drive limit is the amplifier's current limit through the motor and gearbox
    assert controller['output_limit_nm'] == pytest.approx(
        profile['amplifier.current_limit_a'] * driver['torque_constant_nm_per_a']
        * profile['gearbox.ratio'], rel=1e-12)
    assert (plant['clock_mode'], driver['use_sim_time'], controller['use_sim_time']) == \
        ('realtime', False, False)


def test_bench_launch_sets_the_plant_up_for_an_experiment(monkeypatch):
    launched = {n.kwargs['name']: n for n in nodes(evaluate(
        'bench.launch.py', monkeypatch, experiment='swing_torque_tracking'))}
    plant = yaml.safe_load(Path(launched['plant_sim'].kwargs['parameters'][0]).read_text())
    assert plant['plant_sim']['ros__parameters']['plant']['output']['mode'] == 'pendulum'


def test_bench_launch_starts_the_nodes_under_sched_fifo_on_the_wall_clock_only(monkeypatch):
    def prefixes(**arguments):
        return {n.kwargs.get('prefix') for n in nodes(evaluate('bench.launch.py', monkeypatch,
                                                               **arguments))}

    (realtime,) = prefixes(clock_mode='realtime')
    assert realtime.endswith(f'-m sea_experiments.sched {REALTIME_PRIORITY} --')
    assert prefixes(clock_mode='realtime', rt_priority='55') == {realtime.replace(
        f' {REALTIME_PRIORITY} --', ' 55 --')}
    assert prefixes(clock_mode='realtime', rt_priority='0') == {None}
    assert prefixes(clock_mode='lockstep') == {None}
    # what ros2 launch runs: the prefix, then the node's command; the node's process
    # runs under the priority where the OS allows it, else under normal scheduling
    report = 'import os; print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)'
    proc = subprocess.run([*shlex.split(realtime), sys.executable, '-c', report],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    policy, priority = map(int, proc.stdout.split())
    assert (policy, priority) in ((os.SCHED_FIFO, REALTIME_PRIORITY), (os.SCHED_OTHER, 0))
    assert (policy == os.SCHED_OTHER) == ('refused' in proc.stderr), proc.stderr


@pytest.mark.parametrize('arguments, match', [
    ({'clock_mode': 'lockstep', 'rt_priority': '40'}, 'never sleeps'),
    ({'clock_mode': 'realtime', 'rt_priority': '120'}, '1-99'),
    ({'clock_mode': 'realtime', 'rt_priority': 'high'}, 'rt_priority:=high'),
])
def test_bench_launch_refuses_a_bad_rt_priority(arguments, match, monkeypatch):
    with pytest.raises(ValueError, match=match):
        evaluate('bench.launch.py', monkeypatch, **arguments)


def test_bench_launch_refuses_an_unknown_clock_mode(monkeypatch):
    with pytest.raises(ValueError, match='clock_mode'):
        evaluate('bench.launch.py', monkeypatch, clock_mode='fast')


def test_sequencer_launch_runs_the_experiment_on_the_benchs_clock(monkeypatch, tmp_path):
    for clock_mode, sim_time in (('lockstep', True), ('realtime', False)):
        (node,) = nodes(evaluate('sequencer.launch.py', monkeypatch,
                                 experiment='small_force_bandwidth', clock_mode=clock_mode,
                                 params='{n_sines: 5, n_cycles: 20}',
                                 bag_dir=str(tmp_path / 'bags')))
        assert (node.kwargs['package'], node.kwargs['executable']) == \
            BENCH_EXECUTABLES['sequencer']
        (params,) = node.kwargs['parameters']
        assert params == {'experiment': 'small_force_bandwidth', 'use_sim_time': sim_time,
                          'bag_dir': str(tmp_path / 'bags'), 'n_sines': 5, 'n_cycles': 20}
        assert type(node.kwargs['on_exit']).__name__ == 'Shutdown'


@pytest.mark.parametrize('arguments, match', [
    ({}, 'experiment'),
    ({'experiment': 'no_such_experiment'}, 'no_such_experiment'),
    ({'experiment': 'small_force_bandwidth', 'params': '{no_such_parameter: 1}'},
     'no_such_parameter'),
    ({'experiment': 'small_force_bandwidth', 'params': '[1, 2]'}, 'YAML mapping'),
])
def test_sequencer_launch_refuses_bad_arguments(arguments, match, monkeypatch):
    with pytest.raises(ValueError, match=match):
        evaluate('sequencer.launch.py', monkeypatch, **arguments)


def test_launched_bench_runs_in_lockstep_and_holds_a_step(graph, monkeypatch):
    """The nodes as ``ros2 launch`` starts them (renamed, with the launch's parameter
    files) form a lockstep bench whose closed loop holds a torque step."""
    import rclpy
    from bench_probe import BenchProbe, series

    from sea_controller.law import CONTROLLER_SCHEMA

    # times from the reference's start: a fast lockstep bench runs on before the probe
    # (which plays the reference) is discovered
    step_at_s, end_s, step_nm = 0.5, 2.0, 10.0
    launched = nodes(evaluate('bench.launch.py', monkeypatch, profile='thesis_sim',
                              clock_mode='lockstep', experiment='large_force_bandwidth'))
    for node in launched:
        (path,) = node.kwargs['parameters']
        graph.start(node.kwargs['name'], node.kwargs['package'], node.kwargs['executable'],
                    ['--ros-args', '-r', f"__node:={node.kwargs['name']}",
                     '--params-file', path])
    rclpy.init()
    def start_s() -> float:
        return probe.reference_start_ns * 1e-9

    probe = BenchProbe(lambda t: step_nm if t >= start_s() + step_at_s else 0.0)
    try:
        assert probe.spin_until(lambda: probe.reference_start_ns >= 0
                                and probe.sim_time_s >= start_s() + end_s,
                                timeout_s=150), f'lockstep stalled at {probe.sim_time_s:.3f} s'
        graph.check_alive()
    finally:
        probe.destroy_node()
        rclpy.shutdown()
    t, spring = series(probe.spring)
    ratio = load_profile('thesis_sim').hydraulic_ratio
    kp = CONTROLLER_SCHEMA.resolve({})['kp']
    settled = spring[(t > start_s() + end_s - 0.3) & (t < start_s() + end_s)]
    # a PI loop: at most the P-only steady-state error, step / (1 + kp r)
    error = step_nm - settled.mean()
    assert -0.3 <= error <= step_nm / (1 + kp * ratio) + 0.3, error
    assert not any(fault for _, _, fault in probe.driver_status)
