"""Configure a simulated bench consistently: plant profile -> driver and controller.

On a real bench the driver's calibration comes from its own YAML (the lab's
calibration sheet).  For the simulated bench the "hardware" is a plant
profile, so the driver's calibration and limits and the controller's drive
constants are derived from it here, once, for the graph and offline runs
alike.  (The driver's and controller's own defaults are the nominal bench of
:mod:`sea_msgs_py.datasheet`, which is also the default profile ``thesis_sim``:
for that profile this derivation changes nothing.)
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sea_controller.law import drive_limit_nm
from sea_msgs_py import contract
from sea_plant_sim.params import PlantParams, load_profile

CLOCK_MODES = ('lockstep', 'realtime')
"""How a simulated bench keeps time: ``lockstep`` (the plant's simulated ``/clock``,
the nodes on sim time) or ``realtime`` (the wall clock)."""

SIMULATED_BENCH_NODES = {
    'plant_sim': ('sea_plant_sim', 'plant_sim'),
    'hw_driver': ('sea_hw_driver', 'hw_driver'),
    'torque_controller': ('sea_controller', 'torque_controller'),
}
"""The simulated bench's nodes, in start order: node name -> (package, executable)."""


def driver_config(plant: PlantParams, **overrides: Any) -> dict[str, Any]:
    """Driver calibration and limits matching the simulated hardware of ``plant``."""
    v = plant.values
    config = {
        'torque_constant_nm_per_a': plant.torque_constant_nm_per_a,
        'amplifier_gain_a_per_v': v['amplifier.gain_a_per_v'],
        'current_limit_a': v['amplifier.current_limit_a'],
        'motor_encoder_counts_per_rev': float(v['sensors.motor_encoder_counts_per_rev']),
        'spring_encoder_counts_per_rev': float(v['sensors.spring_encoder_counts_per_rev']),
        'output_encoder_counts_per_rev': float(v['sensors.output_encoder_counts_per_rev']),
        'spring_stiffness_nm_per_rad': v['spring.stiffness_nm_per_rad'],
        'load_cell_sensitivity_v_per_n': v['sensors.load_cell_sensitivity_v_per_n'],
        'load_cell_offset_v': v['sensors.load_cell_offset_v'],
        'load_cell_lever_m': v['output.load_cell_lever_m'],
        'pressure_sensitivity_v_per_pa': v['sensors.pressure_sensitivity_v_per_pa'],
        'pressure_offset_v': v['sensors.pressure_offset_v'],
        'current_monitor_v_per_a': v['sensors.current_monitor_v_per_a'],
    }
    config.update(overrides)
    return config


def pendulum_gravity_torque_nm(plant: PlantParams) -> float:
    """m g l_c of the pendulum (shank from Winter's table plus the hardware), N·m."""
    return plant.output_mass_properties()[1]


def controller_config(plant: PlantParams, settings: Mapping[str, Any] | None = None
                      ) -> dict[str, Any]:
    """Controller drive constants of ``plant`` plus the experiment's ``settings``."""
    v = plant.values
    config = {
        'gear_ratio': v['gearbox.ratio'],
        'transmission_ratio': plant.hydraulic_ratio,
        'output_limit_nm': drive_limit_nm(v['amplifier.current_limit_a'],
                                          plant.torque_constant_nm_per_a, v['gearbox.ratio']),
        'pendulum_gravity_torque_nm': pendulum_gravity_torque_nm(plant),
    }
    config.update(settings or {})
    return config


def plant_overrides_for(plan: Any) -> dict[str, Any]:
    """Plant overrides an experiment plan implies (output mode, pendulum body)."""
    overrides: dict[str, Any] = {'output.mode': plan.output_mode}
    params = plan.params
    if plan.output_mode == 'pendulum':
        if 'body_mass_kg' in params:
            overrides['output.body_mass_kg'] = params['body_mass_kg']
        if 'body_height_m' in params:
            overrides['output.body_height_m'] = params['body_height_m']
    return overrides


def bench_plant(profile: str | PlantParams, plan: Any = None,
                overrides: Mapping[str, Any] | None = None) -> PlantParams:
    """Plant parameters of ``profile`` with ``overrides`` and what ``plan`` implies."""
    merged: dict[str, Any] = {}
    if plan is not None:
        merged.update(plant_overrides_for(plan))
    merged.update(overrides or {})
    if isinstance(profile, PlantParams):
        return profile.with_overrides(merged) if merged else profile
    return load_profile(profile, merged or None)


def node_parameters(plant: PlantParams, *, clock_mode: str = 'lockstep',
                    controller: Mapping[str, Any] | None = None,
                    driver: Mapping[str, Any] | None = None,
                    control_rate_hz: float = contract.CONTROL_RATE_HZ_DEFAULT
                    ) -> dict[str, dict[str, Any]]:
    """The parameters of each node of :data:`SIMULATED_BENCH_NODES` for ``plant``.

    The one derivation behind the main job's parameter files, ``bench.launch.py``
    and the installed ``config/<profile>_<clock_mode>.yaml``.  Names are flat
    (``plant.fluid.air_fraction``); a parameter file nests them by dots.

    Parameters
    ----------
    plant
        The simulated hardware (profile and overrides).
    clock_mode
        One of :data:`CLOCK_MODES`.
    controller, driver
        Settings over the derived controller and driver configuration.
    control_rate_hz
        Control rate of plant and controller, Hz.

    Raises
    ------
    ValueError
        An unknown ``clock_mode`` or a rate that is not positive.
    """
    if clock_mode not in CLOCK_MODES:
        raise ValueError(f'clock_mode {clock_mode!r}: must be one of {", ".join(CLOCK_MODES)}')
    if not control_rate_hz > 0.0:
        raise ValueError(f'control_rate_hz {control_rate_hz!r}: must be > 0')
    sim_time = clock_mode == 'lockstep'
    return {
        'plant_sim': {'profile': plant.profile, 'clock_mode': clock_mode,
                      'control_rate_hz': float(control_rate_hz),
                      **{f'plant.{k}': v for k, v in plant.overrides.items()}},
        'hw_driver': {**driver_config(plant, **(driver or {})), 'use_sim_time': sim_time},
        'torque_controller': {**controller_config(plant, controller), 'use_sim_time': sim_time,
                              'control_rate_hz': float(control_rate_hz)},
    }


def sequencer_parameters(experiment: str, experiment_params: Mapping[str, Any], *,
                         clock_mode: str = 'lockstep', bag_dir: str | Path = 'bags'
                         ) -> dict[str, Any]:
    """The ``sequencer`` node's parameters for one run on a simulated bench.

    The experiment's own parameters go beside the node's (the node tells them
    apart); ``bag_dir`` is made absolute, so the bag lands where the caller meant
    whatever the node's working directory.
    """
    if clock_mode not in CLOCK_MODES:
        raise ValueError(f'clock_mode {clock_mode!r}: must be one of {", ".join(CLOCK_MODES)}')
    return {'experiment': experiment, 'use_sim_time': clock_mode == 'lockstep',
            'bag_dir': str(Path(bag_dir).resolve()), **experiment_params}


def nest_parameters(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{'a.b': 1.0}`` -> ``{'a': {'b': 1.0}}``, the nesting of a ROS parameter file.

    numpy scalars become Python numbers (a parameter file is plain YAML).
    """
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        parts = key.split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value.item() if hasattr(value, 'item') else value
    return out


def params_document(parameters: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """``{node: {name: value}}`` as a ``--params-file`` document
    (``node: {ros__parameters: {...}}``)."""
    return {node: {'ros__parameters': nest_parameters(values)}
            for node, values in parameters.items()}


def config_file_name(profile: str, clock_mode: str) -> str:
    """Name of the installed parameter file of ``profile`` in ``clock_mode``."""
    return f'{profile}_{clock_mode}.yaml'


def config_text(profile: str, clock_mode: str) -> str:
    """The parameter file of the simulated bench for ``profile`` in ``clock_mode``.

    One ``--params-file`` for all three nodes (each reads its own section), as
    :func:`node_parameters` derives them for the profile as shipped (the
    profile's own output mode, no overrides).
    """
    import yaml

    document = params_document(node_parameters(bench_plant(profile), clock_mode=clock_mode))
    name = config_file_name(profile, clock_mode)
    header = (
        f'# Simulated bench, plant profile {profile}, clock mode {clock_mode}: the parameters\n'
        '# of plant_sim, hw_driver and torque_controller as the main job derives them\n'
        '# (generated when the package is built, by sea_experiments.bench.node_parameters).\n'
        '# Use with any of the three, for example\n'
        '#   ros2 run sea_plant_sim plant_sim --ros-args --params-file \\\n'
        f'#     "$(ros2 pkg prefix sea_experiments)/share/sea_experiments/config/{name}"\n')
    return header + yaml.safe_dump(document, sort_keys=True)


def write_config_files(directory: Path) -> list[Path]:
    """Write :func:`config_text` for every shipped profile and clock mode into ``directory``."""
    from sea_plant_sim.params import available_profiles

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for profile in available_profiles():
        for clock_mode in CLOCK_MODES:
            path = directory / config_file_name(profile, clock_mode)
            path.write_text(config_text(profile, clock_mode))
            paths.append(path)
    return paths
