"""Bring up the simulated bench as separate node processes (no ``ros2 launch`` here).

:func:`start_simulated_bench` starts ``plant_sim``, ``hw_driver`` and
``torque_controller`` from their ament-index paths with parameter files
derived consistently from one plant profile (:mod:`sea_experiments.bench`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from sea_experiments import bench
from sea_experiments.graph import Graph, ros_args
from sea_msgs_py import contract
from sea_plant_sim.params import PlantParams


def _nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{'a.b': 1}`` -> ``{'a': {'b': 1}}`` (ROS parameter files nest by dots)."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        parts = key.split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


def write_params_file(path: Path, node_name: str, params: Mapping[str, Any]) -> Path:
    """Write a ``--params-file`` YAML for ``node_name``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    plain = {k: (float(v) if isinstance(v, float) else v) for k, v in params.items()}
    path.write_text(yaml.safe_dump({node_name: {'ros__parameters': _nest(plain)}},
                                   sort_keys=True))
    return path


def start_simulated_bench(graph: Graph, plant: PlantParams, *, clock_mode: str = 'lockstep',
                          controller: Mapping[str, Any] | None = None,
                          driver: Mapping[str, Any] | None = None,
                          control_rate_hz: float = contract.CONTROL_RATE_HZ_DEFAULT,
                          plant_node: Mapping[str, Any] | None = None,
                          composite: bool = False, armed: bool = True) -> dict[str, Path]:
    """Start plant_sim, hw_driver and torque_controller for ``plant``.

    ``plant_node`` adds ``plant_sim``'s own parameters (``publish_truth``,
    ``realtime_priority``, ``cpu`` ...).  ``composite`` runs the three nodes in one
    process (``sea_bench bench_nodes``: separate nodes on the same topics, one
    executor) instead of three.  ``armed=False`` starts the controller silent
    (``enabled:=false``): the driver then stays INACTIVE, output cut, until the
    sequencer enables the controller when the run starts, so nothing the start-up
    does (discovery, the recorder's subscriptions) can starve a closed realtime
    loop into a watchdog trip before the run.  Returns the parameter files
    written (in ``graph.log_dir``).
    """
    if not armed:
        controller = {**(controller or {}), 'enabled': False}
    sim_time = clock_mode == 'lockstep'
    files = {
        'plant_sim': write_params_file(
            graph.log_dir / 'plant_sim.yaml', 'plant_sim',
            {'profile': plant.profile, 'clock_mode': clock_mode,
             'control_rate_hz': float(control_rate_hz), **(plant_node or {}),
             **{f'plant.{k}': v for k, v in plant.overrides.items()}}),
        'hw_driver': write_params_file(
            graph.log_dir / 'hw_driver.yaml', 'hw_driver',
            {**bench.driver_config(plant, **(driver or {})), 'use_sim_time': sim_time}),
        'torque_controller': write_params_file(
            graph.log_dir / 'torque_controller.yaml', 'torque_controller',
            {**bench.controller_config(plant, controller), 'use_sim_time': sim_time,
             'control_rate_hz': float(control_rate_hz)}),
    }
    if composite:
        args = ['--ros-args']
        for path in files.values():
            args += ['--params-file', str(path)]
        graph.start('bench_nodes', 'sea_bench', 'bench_nodes', args)
        return files
    for name, path in files.items():
        graph.start_bench(name, ros_args(params_file=path))
    return files
