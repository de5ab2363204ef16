"""Bring up the simulated bench as separate node processes (no ``ros2 launch`` here).

:func:`start_simulated_bench` starts ``plant_sim``, ``hw_driver`` and
``torque_controller`` from their ament-index paths with parameter files
derived from one plant profile by :func:`sea_experiments.bench.node_parameters`
(as ``ros2 launch sea_experiments bench.launch.py`` does).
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


def write_params_file(path: Path, node_name: str, params: Mapping[str, Any]) -> Path:
    """Write a ``--params-file`` YAML for ``node_name`` (flat ``params``, nested by dots)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(bench.params_document({node_name: params}),
                                   sort_keys=True))
    return path


def start_simulated_bench(graph: Graph, plant: PlantParams, *, clock_mode: str = 'lockstep',
                          controller: Mapping[str, Any] | None = None,
                          driver: Mapping[str, Any] | None = None,
                          control_rate_hz: float = contract.CONTROL_RATE_HZ_DEFAULT,
                          plant_node: Mapping[str, Any] | None = None,
                          composite: bool = False, armed: bool = True,
                          rt_priority: int = 0) -> dict[str, Path]:
    """Start plant_sim, hw_driver and torque_controller for ``plant``.

    ``plant_node`` adds ``plant_sim``'s own parameters (``publish_truth``,
    ``realtime_priority``, ``cpu`` ...).  ``composite`` runs the three nodes in one
    process (``sea_bench bench_nodes``: separate nodes on the same topics, one
    executor) instead of three.  ``armed=False`` starts the controller silent
    (``enabled:=false``): the driver then stays INACTIVE, output cut, until the
    sequencer enables the controller when the run starts, so nothing the start-up
    does (discovery, the recorder's subscriptions) can starve a closed realtime
    loop into a watchdog trip before the run.  ``rt_priority``: SCHED_FIFO priority
    of these processes where the OS allows it (:attr:`Graph.rt_priority` while they
    start; the graph's own setting, for what starts later, is restored), 0: normal
    scheduling.  Returns the parameter files written (in ``graph.log_dir``).
    """
    if not armed:
        controller = {**(controller or {}), 'enabled': False}
    parameters = bench.node_parameters(plant, clock_mode=clock_mode, controller=controller,
                                       driver=driver, control_rate_hz=control_rate_hz)
    parameters['plant_sim'].update(plant_node or {})
    files = {name: write_params_file(graph.log_dir / f'{name}.yaml', name, values)
             for name, values in parameters.items()}
    outer, graph.rt_priority = graph.rt_priority, rt_priority
    try:
        if composite:
            args = ['--ros-args']
            for path in files.values():
                args += ['--params-file', str(path)]
            graph.start('bench_nodes', 'sea_bench', 'bench_nodes', args)
        else:
            for name, path in files.items():
                graph.start_bench(name, ros_args(params_file=path))
    finally:
        graph.rt_priority = outer
    return files
