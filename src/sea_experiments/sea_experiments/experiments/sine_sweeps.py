"""Series of sines: the open-loop test (thesis sec. 6.4) and the closed-loop large- and
small-force bandwidth tests (sec. 6.5), all on the fixed end.

Amplitude law (eq. 6.8): ``U(t, f) = A_m / f · sin(2π f t)`` with ``A_m = 24`` (N·m·Hz),
"the sines have an equal peak velocity". Every sine starts at phase 0 and lasts a whole
number of cycles, so it starts and ends at zero; zero-input rests separate the sines so
that an analysis can cut them apart and the plant returns to rest in between.

Open loop: reading fixed by the lead
------------------------------------
``U`` is the torque at the **pump shaft** (gearbox output): the thesis's Simulink torque
source drives the pump. The motor-shaft command is ``U / gear_ratio`` (default 8), which
:meth:`ExperimentPlan.motor_torque_nm` returns; ``pump_torque_nm`` returns ``U``. At 2 Hz:
12 N·m at the pump, 1.5 N·m at the motor. The thesis says "between one and 20 Hertz, with
a two Hertz interval" and "nine sinuses"; its figures and text start at 2 Hz, so the nine
sines are 2, 4, …, 18 Hz.

Open-loop sine length: the thesis only shows "the first few seconds" and describes an
initial overshoot that "dampens out" (fig. 6.16). Default 6 s per sine: at the thesis's
open-loop resonance near 2 Hz (12.3 rad/s) that is 12 cycles, so the transient of the
first 1–2 s is followed by at least 4 s of steady state; ``min_cycles`` can demand more
cycles at low frequency.

Closed loop: eq. 6.9 as read here
---------------------------------
Printed: ``T_end(f) = n/(2 f_base) + 0.5 (n/(f η) + Δt_m)`` with n the number of cycles
(at least 150), η "the variation between each sine" (frequency step), Δt_m "the estimated
settling time", f_base the base frequency. As printed ``n/(fη)`` is in s², so η is taken
relative to f_base (η / f_base, dimensionless; it is 1 for both thesis sweeps, which
start at one step: 1 Hz in 1 Hz steps, 2 Hz in 2 Hz steps):

``T_end(f) = n/(2 f_base) + 0.5 (n f_base/(f η) + Δt_m)``

the mean of the time n cycles take at f_base and at f, plus half the settling time. At
f = f_base this leaves n − f_base Δt_m / 2 cycles after settling, fewer than n, so each
sine lasts ``max(T_end(f), Δt_m + n/f)`` rounded up to whole cycles: at least n = 150
cycles after the settling time, as the thesis requires. Δt_m defaults to 10 s, the
settling time the thesis states for its closed loop in the calibration test (sec. 6.3).
After T_end the signal is zero ("the input signal will equal zero after T_end"): a rest of
``rest_s``; with ``equal_slots`` every sine's slot is padded with zeros to the longest
(the thesis's "to ensure a similar length of the time signals").

The thesis's simulation used much shorter sines (1 Hz for 15 s, the small-force sweep
7.5 s): set ``n_cycles`` lower to reproduce those runs quickly.

Small force: "The maximum amplitude of the signal will be 10Nm": the same law capped,
``min(A_m / f, 10 N·m)``: 10 N·m at 2 Hz (uncapped 12), 6 N·m at 4 Hz, 0.48 N·m at 50 Hz.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .definition import ExperimentDefinition
from .params import (
    PEAK_TORQUE_NM,
    ParamSpec,
    check_peak,
    common_specs,
    controller_specs,
    gear_ratio_spec,
    refuse,
    resolve_controller_gains,
)
from .plan import ControllerSettings, ExperimentPlan, PlanBuilder
from .waveforms import eq69_end_s, sine_amplitude_nm, sine_evaluator, whole_cycles

OPEN_LOOP = 'open_loop_sines'
LARGE_FORCE = 'large_force_bandwidth'
SMALL_FORCE = 'small_force_bandwidth'


OPEN_LOOP_AMPLITUDE_LAW_NM_HZ = 5.0
"""Default ``A_m`` of the open-loop sines.  The thesis's 24 N·m·Hz (1.5 N·m at the motor at
2 Hz) is clipped by the 0.64 N·m current limit and still rings the open-loop resonance
near 2 Hz to 127 N·m of spring torque on ``thesis_sim`` (tripping the 85 N·m limit in
0.2 s); 5 N·m·Hz peaks at 61 N·m there.  The closed-loop sweeps keep the thesis's 24."""


def _sweep_specs(f_min_hz: float, f_step_hz: float, n_sines: int,
                 amplitude_law_nm_hz: float = 24.0) -> tuple[ParamSpec, ...]:
    return (
        ParamSpec('amplitude_law_nm_hz', amplitude_law_nm_hz,
                  'A_m of eq. 6.8: amplitude A_m / f (thesis: 24)',
                  unit='N·m·Hz', lower=0.0, exclusive_lower=True),
        ParamSpec('f_min_hz', f_min_hz, 'first frequency', unit='Hz', lower=0.0,
                  exclusive_lower=True, kind='float'),
        ParamSpec('f_step_hz', f_step_hz, 'frequency step η', unit='Hz', lower=0.0,
                  exclusive_lower=True, kind='float'),
        ParamSpec('n_sines', n_sines, 'number of sines', unit='-', lower=1, kind='int'),
        ParamSpec('rest_s', 2.0, 'zero input after each sine', unit='s', lower=0.0),
    )


OPEN_LOOP_SPECS = common_specs() + _sweep_specs(2.0, 2.0, 9, OPEN_LOOP_AMPLITUDE_LAW_NM_HZ) + (
    ParamSpec('sine_duration_s', 6.0, 'minimum length of each sine (rounded up to whole cycles)',
              unit='s', lower=0.0, exclusive_lower=True),
    ParamSpec('min_cycles', 0, 'minimum number of cycles of each sine', unit='-', lower=0),
    gear_ratio_spec('motor turns per pump turn: motor torque = U / gear_ratio'),
)


def _closed_specs(f_min_hz: float, f_step_hz: float, n_sines: int,
                  max_amplitude_nm: float | None) -> tuple[ParamSpec, ...]:
    return common_specs() + controller_specs(feedback='spring') + _sweep_specs(
        f_min_hz, f_step_hz, n_sines) + (
        ParamSpec('max_amplitude_nm', max_amplitude_nm, 'cap of the amplitude law (None = no cap)',
                  unit='N·m', lower=0.0, exclusive_lower=True, upper=PEAK_TORQUE_NM, optional=True,
                  kind='float'),
        ParamSpec('n_cycles', 150,
                  'n of eq. 6.9; every sine runs at least n cycles after settling_s '
                  '(thesis: at least 150)', unit='-', lower=1),
        ParamSpec('settling_s', 10.0,
                  'Δt_m of eq. 6.9, settling time (thesis sec. 6.3: about 10 s)', unit='s',
                  lower=0.0),
        ParamSpec('base_frequency_hz', None, 'f_base of eq. 6.9 (None = f_min_hz)', unit='Hz',
                  lower=0.0, exclusive_lower=True, optional=True, kind='float'),
        ParamSpec('equal_slots', False, 'pad every sine with zeros to the length of the longest'),
    )


LARGE_FORCE_SPECS = _closed_specs(1.0, 1.0, 20, None)
SMALL_FORCE_SPECS = _closed_specs(2.0, 2.0, 25, 10.0)


def _frequencies(name: str, params: dict[str, Any]) -> list[float]:
    frequencies = [params['f_min_hz'] + k * params['f_step_hz']
                   for k in range(params['n_sines'])]
    nyquist_hz = 0.5 * params['sample_rate_hz']
    if frequencies[-1] >= nyquist_hz:
        which = 'f_min_hz' if params['n_sines'] == 1 else 'n_sines'
        refuse(name, which, f'the highest sine, f_min_hz + (n_sines - 1) f_step_hz = '
               f'{frequencies[-1]:g} Hz, is at or above the Nyquist frequency {nyquist_hz:g} Hz '
               f"of sample_rate_hz {params['sample_rate_hz']:g}")
    return frequencies


def _amplitudes(name: str, params: dict[str, Any], frequencies: list[float],
                cap_nm: float | None) -> list[float]:
    law = params['amplitude_law_nm_hz']
    amplitudes = [sine_amplitude_nm(law, f, cap_nm) for f in frequencies]
    check_peak(name, 'amplitude_law_nm_hz', max(amplitudes))
    return amplitudes


def build_open_loop(params: dict[str, Any], given: Mapping[str, Any]) -> ExperimentPlan:
    """Open-loop series of sines (thesis 6.4); input at the pump shaft."""
    frequencies = _frequencies(OPEN_LOOP, params)
    amplitudes = _amplitudes(OPEN_LOOP, params, frequencies, None)
    gear_ratio = params['gear_ratio']
    plan = PlanBuilder()
    plan.add('settle', params['settle_s'], 'zero', 'settle')
    for k, (f_hz, amp_nm) in enumerate(zip(frequencies, amplitudes, strict=True), start=1):
        min_s = max(params['sine_duration_s'], params['min_cycles'] / f_hz)
        cycles, duration_s = whole_cycles(f_hz, min_s)
        plan.add(f'sine_{k:02d}', duration_s, 'sine', 'measure',
                 {'index': k, 'frequency_hz': f_hz, 'amplitude_nm': amp_nm,
                  'pump_amplitude_nm': amp_nm, 'motor_amplitude_nm': amp_nm / gear_ratio,
                  'cycles': cycles, 'input': 'pump_shaft_torque'},
                 pump_torque_nm=sine_evaluator(plan.t_s, f_hz, amp_nm))
        plan.add(f'rest_{k:02d}', params['rest_s'], 'zero', 'rest', {'index': k})
    return plan.build(name=OPEN_LOOP, params=params, output_mode='fixed',
                      control='open_loop', controller=None, settle_s=params['settle_s'],
                      gear_ratio=gear_ratio)


def _build_closed(name: str, params: dict[str, Any], given: Mapping[str, Any]) -> ExperimentPlan:
    resolve_controller_gains(name, params, given)
    if params['base_frequency_hz'] is None:
        params['base_frequency_hz'] = params['f_min_hz']
    frequencies = _frequencies(name, params)
    amplitudes = _amplitudes(name, params, frequencies, params['max_amplitude_nm'])
    n_cycles, settling_s = params['n_cycles'], params['settling_s']
    sines = []
    for f_hz in frequencies:
        t_end_s = eq69_end_s(f_hz, n_cycles, params['base_frequency_hz'],
                             params['f_step_hz'], settling_s)
        cycles, duration_s = whole_cycles(f_hz, max(t_end_s, settling_s + n_cycles / f_hz))
        sines.append((f_hz, t_end_s, cycles, duration_s))
    slot_s = max(s[3] for s in sines) if params['equal_slots'] else 0.0

    plan = PlanBuilder()
    plan.add('settle', params['settle_s'], 'zero', 'settle')
    for k, ((f_hz, t_end_s, cycles, duration_s), amp_nm) in enumerate(
            zip(sines, amplitudes, strict=True), start=1):
        uncapped_nm = params['amplitude_law_nm_hz'] / f_hz
        plan.add(f'sine_{k:02d}', duration_s, 'sine', 'measure',
                 {'index': k, 'frequency_hz': f_hz, 'amplitude_nm': amp_nm,
                  'capped': amp_nm < uncapped_nm, 'cycles': cycles,
                  't_end_eq69_s': t_end_s, 'settling_s': settling_s,
                  'cycles_after_settling': f_hz * (duration_s - settling_s)},
                 reference_nm=sine_evaluator(plan.t_s, f_hz, amp_nm))
        rest_s = params['rest_s'] + max(0.0, slot_s - duration_s)
        plan.add(f'rest_{k:02d}', rest_s, 'zero', 'rest', {'index': k})
    return plan.build(name=name, params=params, output_mode='fixed', control='closed_loop',
                      controller=ControllerSettings.from_params('robot_in_control', params),
                      settle_s=params['settle_s'])


def build_large_force(params: dict[str, Any], given: Mapping[str, Any]) -> ExperimentPlan:
    """Closed-loop large-force bandwidth sweep (thesis 6.5): 1–20 Hz in 1 Hz steps."""
    return _build_closed(LARGE_FORCE, params, given)


def build_small_force(params: dict[str, Any], given: Mapping[str, Any]) -> ExperimentPlan:
    """Closed-loop small-force bandwidth sweep (thesis 6.5): 2–50 Hz, at most 10 N·m."""
    return _build_closed(SMALL_FORCE, params, given)


OPEN_LOOP_DEFINITION = ExperimentDefinition(
    name=OPEN_LOOP,
    summary='9 sines 2–18 Hz, U = 24/f N·m at the pump shaft, no feedback (thesis 6.4)',
    specs=OPEN_LOOP_SPECS,
    build=build_open_loop,
)
LARGE_FORCE_DEFINITION = ExperimentDefinition(
    name=LARGE_FORCE,
    summary='closed loop, 20 sines 1–20 Hz, 24/f N·m, ≥150 cycles each (thesis 6.5, eq. 6.9)',
    specs=LARGE_FORCE_SPECS,
    build=build_large_force,
)
SMALL_FORCE_DEFINITION = ExperimentDefinition(
    name=SMALL_FORCE,
    summary='closed loop, 25 sines 2–50 Hz, min(24/f, 10) N·m (thesis 6.5)',
    specs=SMALL_FORCE_SPECS,
    build=build_small_force,
)
