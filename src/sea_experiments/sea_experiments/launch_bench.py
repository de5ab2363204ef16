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
                          control_rate_hz: float = contract.CONTROL_RATE_HZ_DEFAULT
                          ) -> dict[str, Path]:
    """Start plant_sim, hw_driver and torque_controller for ``plant``.

    Returns the parameter files written (in ``graph.log_dir``).
    """
    parameters = bench.node_parameters(plant, clock_mode=clock_mode, controller=controller,
                                       driver=driver, control_rate_hz=control_rate_hz)
    files = {name: write_params_file(graph.log_dir / f'{name}.yaml', name, values)
             for name, values in parameters.items()}
    for name, path in files.items():
        graph.start_bench(name, ros_args(params_file=path))
    return files
