"""Zero-impedance test (thesis sec. 6.8): patient in control, reference 0 N·m, a
band-limited white-noise external torque on the free pendulum.

Readings
--------
* "The input of signal of this test will be an external torque, applied to the pendulum
  setup. This external torque can be viewed as white noise signal ... Next to the input
  signal a reference torque of zero will be given to the controller": the controller runs
  in ``patient_in_control`` (reference 0 N·m) and :meth:`ExperimentPlan.external_torque_nm`
  is the noise torque the plant applies to the pendulum.
* The thesis gives no level or band. White noise is taken band-limited, exactly: Gaussian
  Fourier coefficients on the bins of the record inside the band, none outside (default
  2 N·m RMS, 0.5–20 Hz, which covers the gait band and the 12 Hz small-force
  requirement), generated on the ``sample_rate_hz`` grid and interpolated linearly in
  between; seeded, so a run can be replayed.
* "It will be applied for a similar time frame as the sine input signal of the fixed
  closedloop test": default 60 s (30 cycles of the lowest band frequency).
* The noise fades in and out over ``fade_s`` (raised cosine) so it does not start with a
  step; the RMS is that of the unfaded noise.
* The pendulum leaves its range → the sequencer stops (``angle_limits_rad``, as for swing).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .definition import ExperimentDefinition
from .gait import angle_limit_spec, body_specs, check_angle_limits, pendulum_info
from .params import (
    ParamSpec,
    check_below_nyquist,
    check_peak,
    common_specs,
    controller_specs,
    refuse,
    resolve_controller_gains,
)
from .plan import ControllerSettings, ExperimentPlan, PlanBuilder
from .waveforms import bandlimited_noise, interpolating_evaluator, smoothstep

NAME = 'zero_impedance'

SPECS = common_specs() + controller_specs(feedback='spring') + body_specs() + (
    # 2 N·m RMS took the pendulum of as_built past -0.5 rad (to -0.62); 1 N·m: +/-0.24 rad
    ParamSpec('noise_rms_nm', 1.0, 'RMS of the external noise torque', unit='N·m', lower=0.0,
              exclusive_lower=True),
    ParamSpec('band_low_hz', 0.5, 'lower edge of the noise band', unit='Hz', lower=0.0),
    ParamSpec('band_high_hz', 20.0, 'upper edge of the noise band', unit='Hz', lower=0.0,
              exclusive_lower=True),
    ParamSpec('duration_s', 60.0, 'length of the noise segment', unit='s', lower=0.0,
              exclusive_lower=True),
    ParamSpec('seed', 0, 'seed of the noise (numpy PCG64)', unit='-', lower=0),
    ParamSpec('fade_s', 0.5, 'raised-cosine fade in and out of the noise', unit='s', lower=0.0),
    angle_limit_spec(),
)


def build(params: dict[str, Any], given: Mapping[str, Any]) -> ExperimentPlan:
    """Build the zero-impedance plan from resolved parameters."""
    resolve_controller_gains(NAME, params, given)
    low_hz, high_hz = params['band_low_hz'], params['band_high_hz']
    duration_s, rate_hz = params['duration_s'], params['sample_rate_hz']
    if low_hz >= high_hz:
        refuse(NAME, 'band_high_hz', f'{high_hz:g} Hz is not above band_low_hz {low_hz:g} Hz')
    check_below_nyquist(NAME, 'band_high_hz', high_hz, rate_hz)
    resolution_hz = 1.0 / duration_s
    if np.floor(high_hz / resolution_hz) < max(1.0, np.ceil(low_hz / resolution_hz)):
        refuse(NAME, 'duration_s', f'{duration_s:g} s gives a frequency resolution of '
               f'{resolution_hz:g} Hz: no line falls in the band {low_hz:g}–{high_hz:g} Hz')
    if 2.0 * params['fade_s'] > duration_s:
        refuse(NAME, 'fade_s', f'fading in and out over {params["fade_s"]:g} s each does not '
               f'fit in duration_s {duration_s:g} s')
    if int(round(duration_s * rate_hz)) < 4:
        refuse(NAME, 'duration_s', f'{duration_s:g} s is under 4 samples at {rate_hz:g} Hz')
    limits = check_angle_limits(NAME, params['angle_limits_rad'])

    samples = bandlimited_noise(duration_s, rate_hz, low_hz, high_hz, params['noise_rms_nm'],
                                params['seed'])
    fade_s = params['fade_s']
    if fade_s > 0.0:
        t_s = np.arange(samples.size) / rate_hz
        samples = samples * smoothstep(t_s / fade_s) * smoothstep((duration_s - t_s) / fade_s)
    peak_nm = float(np.max(np.abs(samples)))
    check_peak(NAME, 'noise_rms_nm', peak_nm)

    plan = PlanBuilder()
    plan.add('settle', params['settle_s'], 'zero', 'settle')
    plan.add('noise', duration_s, 'noise', 'measure',
             {'rms_nm': params['noise_rms_nm'], 'peak_nm': peak_nm,
              'band_low_hz': low_hz, 'band_high_hz': high_hz, 'seed': params['seed'],
              'fade_s': fade_s, 'samples': int(samples.size),
              'sum_of_squares_nm2': float(np.sum(samples**2))},
             external_torque_nm=interpolating_evaluator(plan.t_s, rate_hz, samples))
    return plan.build(name=NAME, params=params, output_mode='pendulum', control='closed_loop',
                      controller=ControllerSettings.from_params('patient_in_control', params),
                      settle_s=params['settle_s'], angle_limits_rad=limits,
                      pendulum=pendulum_info(params))


DEFINITION = ExperimentDefinition(
    name=NAME,
    summary='patient in control, reference 0, band-limited white-noise torque on the '
            'pendulum (thesis 6.8)',
    specs=SPECS,
    build=build,
)
