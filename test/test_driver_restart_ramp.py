"""The driver's restart ramp and the controller's anti-windup, on the pure cores.

No ROS: the simulated plant (thesis_sim, fixed output), :class:`DriverCore` and the
:class:`TorqueController` in one loop at 1 kHz, as the offline runner runs them.  A fault
is latched and reset at rest, and the controller, started afresh like a restarted
controller process, steps to 10 N·m.  The driver's restart ramp (the current limit from
0 A over ``restart_ramp_s``) clips the first 0.16 s of commands.

What is asserted, and why: a 10 N·m error asks 13 pump-shaft N·m of the proportional
term alone, more than the drive delivers, so the controller is saturated and its
conditional integration holds the integral (under 0.1 N·m).  The clipped ramp therefore
does not wind the controller up: the restart overshoots *less* than the same step
without the ramp (spring peak 14.7 against 17.5 N·m), and both settle on the reference.
"""

from __future__ import annotations

import numpy as np
import pytest

from sea_controller.law import TorqueController
from sea_experiments import bench
from sea_hw_driver.core import DriverCore
from sea_plant_sim.plant import Plant

PERIOD_S = 1e-3
STEP_NM = 10.0
CONTROLLER = {'kp': 1.3, 'ki_per_s': 0.3, 'feedback': 'spring'}


def restart_step(restart_ramp_s: float, hold_faulted_s: float = 0.5) -> dict[str, float]:
    """A latched fault at rest, a reset, then a fresh controller's step to ``STEP_NM``.

    The controller runs while the driver is ``FAULTED`` (its commands observed, the output
    cut) for ``hold_faulted_s``, as a restarted controller does before the reset.
    """
    plant_params = bench.bench_plant('thesis_sim', overrides={'output.mode': 'fixed'})
    driver = DriverCore(bench.driver_config(plant_params, restart_ramp_s=restart_ramp_s))
    controller = TorqueController(bench.controller_config(plant_params, CONTROLLER))
    plant = Plant(plant_params, control_period_s=PERIOD_S)
    plant.reset()
    sample, t_s = plant.sample(), 0.0

    def period(command_of) -> tuple:
        nonlocal sample, t_s
        m = driver.process_sample(sample, t_s)
        act = driver.command(command_of(m))
        sample = plant.step(act.setpoint_v, act.enable)
        t_s += PERIOD_S
        return m, act

    for _ in range(200):  # at rest, driven with 0 N·m
        period(lambda m: 0.0)
    driver.latch('test fault', t_s)
    for _ in range(int(hold_faulted_s / PERIOD_S)):
        period(lambda m: controller.update(STEP_NM, m.spring_torque_nm, PERIOD_S))
    ok, message = driver.reset()
    assert ok, message
    spring, pressure, integral, clipped = [], [], [], 0
    for _ in range(1500):
        m, act = period(lambda m: controller.update(STEP_NM, m.spring_torque_nm, PERIOD_S))
        spring.append(m.spring_torque_nm)
        pressure.append(max(m.pressure_a_pa, m.pressure_b_pa))
        integral.append(abs(controller.state.integrator_nm))
        clipped += act.saturated
    spring_nm = np.array(spring)
    return {'spring_peak_nm': float(spring_nm.max()),
            'spring_final_nm': float(spring_nm[-300:].mean()),
            'pressure_peak_bar': max(pressure) / 1e5,
            'integral_max_nm': max(integral), 'clipped': clipped}


def test_the_restart_ramp_lowers_the_overshoot_and_does_not_wind_the_controller_up():
    ramped = restart_step(restart_ramp_s=0.2)
    unramped = restart_step(restart_ramp_s=0.001)
    print(f'restart step to {STEP_NM} N·m: ramp 0.2 s {ramped}; no ramp {unramped}')
    assert ramped['clipped'] > 100 and unramped['clipped'] == 0
    assert ramped['integral_max_nm'] < 0.1  # conditional integration held it
    assert ramped['spring_peak_nm'] < unramped['spring_peak_nm'] - 1.0
    assert ramped['pressure_peak_bar'] <= unramped['pressure_peak_bar']
    for run in (ramped, unramped):
        assert run['spring_final_nm'] == pytest.approx(STEP_NM, abs=0.6)
