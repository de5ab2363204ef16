"""``bench_nodes``: the simulated bench's three nodes in one process and one executor.

``plant_sim``, ``hw_driver`` and ``torque_controller`` stay separate nodes with
their own names, parameters (one ``--params-file`` each, keyed by node name) and
topics; only the process and the executor are shared, which saves the
inter-process hops of a control period.  Started by
``start_simulated_bench(..., composite=True)``; ``SEA_EXECUTOR`` picks the
executor as for the single-node executables.
"""

from __future__ import annotations

from sea_controller.controller_node import TorqueControllerNode
from sea_hw_driver.driver_node import HardwareDriverNode
from sea_msgs_py.node import run_nodes
from sea_plant_sim.plant_node import PlantSimNode


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run sea_bench bench_nodes``."""
    return run_nodes([PlantSimNode, HardwareDriverNode, TorqueControllerNode], args)


if __name__ == '__main__':
    raise SystemExit(main())
