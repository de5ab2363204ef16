"""Honest ambiguity: look-alike candidates and the experiment that would separate them.

When candidates explain the same held-out residual about equally (entrained air, hose
compliance and friction all slow the pressure build-up; backlash, a softer spring and a
sensor dead band or play all change the spring-torque reading against the load cell),
the diagnosis reports the *set* and proposes an experiment from
:mod:`sea_experiments.experiments.separating` that the sequencer can run.  What the
experiments show is documented there.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ['SEPARATING', 'experiments_that_excite', 'separating_experiments']

HYDRAULIC = frozenset({'entrained_air', 'hose_compliance', 'actuator_friction', 'pump_friction',
                       'friction_stribeck', 'pump_leakage', 'orifice_leakage',
                       'pump_mechanical_efficiency', 'pump_displacement',
                       'actuator_displacement'})
NEAR_ZERO = frozenset({'spring_backlash', 'spring_stiffness', 'sensor_deadband', 'sensor_play',
                       'sensor_resolution', 'spring_softening', 'spring_hysteresis'})
DYNAMIC = frozenset({'transport_delay', 'current_loop_lag', 'amplifier_gain'})

SEPARATING: tuple[tuple[frozenset[str], str, dict, str], ...] = (
    (HYDRAULIC, 'pressure_step_hold', {'step_nm': 10.0, 'n_steps': 4, 'hold_s': 2.0},
     'held torque steps up and down: air stiffens with pressure (slow low steps, fast high '
     'ones), hose compliance does not; leakage keeps the motor turning while a level is '
     'held, friction does not; pump friction shows between current and ΔP, vane friction '
     'between ΔP and the spring'),
    (NEAR_ZERO, 'slow_triangle', {'amplitude_nm': 15.0, 'period_s': 8.0, 'cycles': 2},
     'a slow triangle through zero deflection: backlash is a flat of the load cell around '
     'zero, a dead band a flat of the spring-torque reading only, around zero; a sensor '
     'play a flat of the spring-torque reading after every reversal, wherever it happens '
     '(the load cell moves by k x width meanwhile: a loop of constant width with vertical '
     'ends), a wrong stiffness a constant ratio everywhere, hysteresis a loop that widens '
     'with deflection and has sloped ends'),
    (DYNAMIC, 'multisine', {'f_min_hz': 0.5, 'f_max_hz': 20.0, 'n_lines': 20},
     'a broad multisine: a delay gives a phase lag growing linearly with frequency and no '
     'gain change, a current-loop lag a first-order phase and gain roll-off, a gain error '
     'a constant gain ratio'),
)
"""(candidates it separates, experiment, parameters, what it shows)."""


def separating_experiments(members: Sequence[str],
                           controller: dict | None = None) -> list[dict]:
    """The experiments that separate ``members`` (one per group they touch, most first).

    Each entry: ``experiment``, ``params`` (with the ``controller`` settings, e.g. the
    law and gains of the runs diagnosed), ``separates`` (the members it covers), ``why``
    and ``command`` (a sequencer invocation).
    """
    members = list(members)
    return _entries(members, controller,
                    lambda hit: len(hit) >= 2 or len(members) > len(hit))


def experiments_that_excite(names: Sequence[str], controller: dict | None = None
                            ) -> list[dict]:
    """The experiments of the groups ``names`` belong to (entries as
    :func:`separating_experiments`): what to run when the diagnosed runs cannot see a
    candidate at all (the blind spots of a diagnosis)."""
    return _entries(list(names), controller, lambda hit: True)


def _entries(members: list[str], controller: dict | None, wanted) -> list[dict]:
    out = []
    for group, name, params, why in SEPARATING:
        hit = [m for m in members if m in group]
        if hit and wanted(hit):
            out.append({'experiment': name, 'params': {**params, **(controller or {})},
                        'separates': hit, 'why': why,
                        'command': 'ros2 run sea_experiments sequencer --ros-args '
                                   f'-p experiment:={name}'})
    out.sort(key=lambda e: -len(e['separates']))
    return out
