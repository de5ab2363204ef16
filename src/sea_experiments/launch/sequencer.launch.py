"""One experiment against the bench that is up: the ``sequencer`` node.

``ros2 launch sea_experiments sequencer.launch.py experiment:=spring_calibration``

Start the bench first (``bench.launch.py``, same ``clock_mode``; or the hardware
bench with ``clock_mode:=realtime``).  The sequencer gets the parameters the main
job (``bench_run``) gives it (:func:`sea_experiments.bench.sequencer_parameters`),
records the run's bag under ``bag_dir`` and prints its status; the launch ends
with the run.

Arguments
---------
experiment
    Name of the experiment (``ros2 run sea_experiments run_experiment --help`` lists
    them).
params
    The experiment's parameters as a YAML mapping, for example
    ``params:='{n_sines: 6, n_cycles: 10}'`` (default: the experiment's defaults).
clock_mode
    ``lockstep`` or ``realtime``, as the bench was launched.
bag_dir
    Directory for the run bag (relative to the directory ``ros2 launch`` runs in).
"""

from __future__ import annotations

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    'experiment': (None, 'experiment name (required)'),
    'params': ('{}', "experiment parameters as a YAML mapping, e.g. '{n_cycles: 10}'"),
    'clock_mode': ('lockstep', 'lockstep (simulated /clock) or realtime (wall clock)'),
    'bag_dir': ('bags', 'directory for the run bag'),
}


def sequencer_node(context) -> list:
    """The sequencer with its parameters, for the launch arguments."""
    import yaml

    from sea_experiments import bench
    from sea_experiments.experiments import build_plan

    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    params = yaml.safe_load(value['params']) or {}
    if not isinstance(params, dict):
        raise ValueError(f"params:={value['params']!r}: expected a YAML mapping")
    plan = build_plan(value['experiment'], params)  # refuses bad parameters here
    return [Node(package='sea_experiments', executable='sequencer', name='sequencer',
                 parameters=[bench.sequencer_parameters(
                     plan.name, params, clock_mode=value['clock_mode'],
                     bag_dir=value['bag_dir'])],
                 output='screen', on_exit=Shutdown(reason='the run ended'))]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        *(DeclareLaunchArgument(name, description=text, **(
            {} if default is None else {'default_value': default}))
          for name, (default, text) in ARGUMENTS.items()),
        OpaqueFunction(function=sequencer_node),
    ])
