"""What the runs saw of a fitted law: figures at the operating points they reached.

A parameter fitted on runs is determined only where the runs went.  Its nominal
figure may lie far outside: the pump's volumetric efficiency is defined at the
datasheet's nominal pressure (40 bar), while a bench's runs may stay below a few bar,
where laminar and orifice leakage laws of the same fit agree and beyond which they part.
The diagnosis and the calibration report such a law where the runs saw it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sea_plant_sim.params import PlantParams

from .data import BenchRun

__all__ = ['BAR_PA', 'LEAKAGE_KEYS', 'L_PER_MIN', 'leakage_in_range', 'leakage_text']

BAR_PA = 1.0e5
L_PER_MIN = 6.0e4
"""L/min per m^3/s (the leak is reported in L/min)."""
LEAKAGE_KEYS = frozenset({'pump.volumetric_efficiency', 'pump.orifice_leakage_fraction'})
"""The plant parameters of the pump's leakage laws (laminar and orifice)."""


def leakage_in_range(runs: Sequence[BenchRun], before: PlantParams,
                     after: PlantParams) -> dict | None:
    """The pump leakage of the model ``before`` and ``after`` a diagnosis (or a
    calibration) where the runs saw it, m^3/s, with the points' ``dp_pa`` (None when no
    run recorded the pressure difference).

    A leak is fitted on the pressures the runs reached; the nominal point that defines
    the volumetric efficiency (the pump's datasheet pressure) may lie far beyond them,
    where the fitted law only extrapolates (a laminar and an orifice leak equal at 1 bar
    differ by a factor of sqrt(40), about six, at 40 bar).  So the leak is given at the
    runs' RMS and largest ``|dp|`` as well as at the nominal point, with ``extrapolated``
    true when the nominal point lies beyond the largest recorded ``|dp|``.
    """
    dps = [np.abs(np.asarray(r.signals['dp_pa'], dtype=float)) for r in runs
           if 'dp_pa' in r.signals]
    dp = np.concatenate(dps) if dps else np.zeros(0)
    dp = dp[np.isfinite(dp)]
    if dp.size == 0:
        return None
    points = {'rms': float(np.sqrt(np.mean(dp * dp))), 'max': float(dp.max()),
              'nominal': float(after['pump.nominal_pressure_pa'])}
    return {'dp_pa': points,
            'before_m3_per_s': {k: before.pump_leakage_m3_per_s(v) for k, v in points.items()},
            'after_m3_per_s': {k: after.pump_leakage_m3_per_s(v)
                                   for k, v in points.items()},
            'extrapolated': points['nominal'] > points['max']}


def leakage_text(leak: dict) -> str:
    """One line of :func:`leakage_in_range`'s figures after the fit."""
    dp, q = leak['dp_pa'], leak['after_m3_per_s']
    return (f'{q["rms"] * L_PER_MIN:.3g} L/min at {dp["rms"] / BAR_PA:.3g} bar (RMS of the '
            f'runs), {q["max"] * L_PER_MIN:.3g} L/min at {dp["max"] / BAR_PA:.3g} bar '
            f'(largest); {q["nominal"] * L_PER_MIN:.3g} L/min at the nominal '
            f'{dp["nominal"] / BAR_PA:.3g} bar' + (' (extrapolated)' if leak['extrapolated']
                                                   else ''))
