"""The simulated bench: ``plant_sim``, ``hw_driver`` and ``torque_controller``.

``ros2 launch sea_experiments bench.launch.py profile:=thesis_sim clock_mode:=lockstep``

The nodes get the parameter files the main job (``bench_run``) gives them, derived
from the plant profile by :func:`sea_experiments.bench.node_parameters` and written
to a fresh directory that the launch log names.  Run an experiment against it with
``sequencer.launch.py`` (same ``clock_mode``).

Arguments
---------
profile
    Plant profile name (``as_built``, ``thesis_bench``, ``thesis_sim``) or the path of
    a profile YAML.
clock_mode
    ``lockstep`` (simulated ``/clock`` from the plant, nodes on sim time; the main
    job's mode) or ``realtime`` (the wall clock).
experiment
    Optional: set the plant up as this experiment needs it (output mode, pendulum
    body), as the main job does for the experiment it runs.
control_rate_hz
    Control rate of plant and controller, Hz.
rt_priority
    SCHED_FIFO priority of the three nodes (1-99; 0: normal scheduling). Default: 40
    on the wall clock (what ``bench_run --realtime`` gives them), none in lockstep
    (refused there: a lockstep graph never sleeps). Each node starts through
    ``python3 -m sea_experiments.sched``, which runs it under normal scheduling, with
    one line on stderr, where the OS refuses the priority.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from sea_msgs_py import contract

ARGUMENTS = {
    'profile': ('thesis_sim', 'plant profile name, or the path of a profile YAML'),
    'clock_mode': ('lockstep', 'lockstep (simulated /clock) or realtime (wall clock)'),
    'experiment': ('', 'optional: set the plant up for this experiment (output mode, body)'),
    'control_rate_hz': (f'{contract.CONTROL_RATE_HZ_DEFAULT:g}',
                        'control rate of plant and controller, Hz'),
    'rt_priority': ('', 'SCHED_FIFO priority 1-99 of the nodes, 0: none (default: 40 on '
                        'the wall clock, none in lockstep)'),
}


def bench_nodes(context) -> list:
    """The three nodes with their parameter files, for the launch arguments."""
    from sea_experiments import bench
    from sea_experiments.experiments import build_plan
    from sea_experiments.launch_bench import write_params_file
    from sea_experiments.sched import rt_priority_for

    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    plan = build_plan(value['experiment'], {}) if value['experiment'] else None
    plant = bench.bench_plant(value['profile'], plan)
    parameters = bench.node_parameters(plant, clock_mode=value['clock_mode'],
                                       control_rate_hz=float(value['control_rate_hz']))
    requested = value['rt_priority'].strip()
    try:
        priority = rt_priority_for(value['clock_mode'], int(requested) if requested else None)
    except ValueError as exc:
        raise ValueError(f'rt_priority:={requested}: {exc}') from None
    # the priority is set in the node's own process before it starts, so that every
    # thread (DDS's too) inherits it
    prefix = {'prefix': f'{sys.executable} -m sea_experiments.sched {priority} --'
              } if priority else {}
    directory = Path(tempfile.mkdtemp(prefix='sea_bench_params_'))
    actions: list = [LogInfo(msg=f'sea bench: profile {plant.profile}, clock mode '
                                 f"{value['clock_mode']}, "
                                 f"{f'SCHED_FIFO {priority}' if priority else 'normal scheduling'}"
                                 f'; parameter files in {directory}')]
    for name, values in parameters.items():
        package, executable = bench.SIMULATED_BENCH_NODES[name]
        path = write_params_file(directory / f'{name}.yaml', name, values)
        actions.append(Node(package=package, executable=executable, name=name,
                            parameters=[str(path)], output='screen', **prefix))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in ARGUMENTS.items()),
        OpaqueFunction(function=bench_nodes),
    ])
