"""Speed of calibrate-then-diagnose on two cores.

Bench: ``as_built`` with a healthy state that differs from the model (vane friction
x 2, 1 % air, volumetric efficiency 0.85 with mechanical efficiency 0.87, amplifier
gain x 0.9), playing the validation's four experiments (open loop, large force, small
force, multisine; 50 s of data), written as bags and read back.

Timed:

1. ``calibrate`` on the four healthy bags against ``as_built`` (16 parameters jointly,
   delay scan, two workers): budget 300 s;
2. ``diagnose`` of two bags of "today" (the healthy bench plus 3 % air instead of 1 %:
   the open-loop run for training, the small-force run held out) against the calibrated
   profile (every candidate, two workers, no plots): budget 60 s.

The last line is the headline: budgets / measured for both.

Measured 2026-12-25 12:22 UTC (2 cores, nothing else running): calibration 41 s, diagnosis
7 s; explained by entrained_air (held-out gap 0.147 -> 0.002); every fitted parameter now
with a 1σ interval (before the covariance was judged in correlation form, 10:21 UTC, 44 s
and 8 s, all sixteen printed "not determined").  The intervals are statistical and
optimistic where parameters trade: the free air reads 0.92 % (1σ 0.91-0.94 %) against
the bench's 1 %, the extra line volume beside it 21 mL (1σ 13-29 mL) against none.
Earlier (16 parameters, the spring's damping and hysteresis and the pump's Stribeck
velocity among them, 10:21 UTC): calibration 44 s, diagnosis 8 s.  Earlier that
day (13 parameters with the vane presliding, released after the others, load average
1.5): calibration 30 s and 35 s, diagnosis 8 s and 7 s; explained by entrained_air
(held-out gap 0.148 -> 0.002, floor 0.001 +- 0.005, the tolerance at its resolution;
before that resolution the same run read *partially explained*, 0.002 above a tolerance
that rounded to 0).  Earlier (12 parameters, load
average 6-9 from other jobs): calibration 118 s and 84 s, diagnosis 44 s and 23 s (161 s
before the candidate screening, at load ~20).

Run: ``python benchmarks/bench_calibrate.py`` after ``source scripts/env.sh``.
"""

from __future__ import annotations

import os

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'
if hasattr(os, 'sched_setaffinity'):
    _cpus = sorted(os.sched_getaffinity(0))[:2]
    os.sched_setaffinity(0, set(_cpus))

import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from sea_diagnosis.cli.calibrate import main as calibrate_main  # noqa: E402
from sea_diagnosis.cli.diagnose import main as diagnose_main  # noqa: E402
from sea_diagnosis.validation import Case, experiment_plans, generate_runs  # noqa: E402

CAL_BUDGET_S = 300.0
DIAG_BUDGET_S = 60.0
HEALTHY = {'actuator.friction.coulomb_nm': 2.6, 'actuator.friction.breakaway_nm': 6.2,
           'actuator.friction.viscous_nm_s_per_rad': 2.0, 'fluid.air_fraction': 0.01,
           'pump.volumetric_efficiency': 0.85, 'pump.total_efficiency': 0.85 * 0.87,
           'amplifier.gain_error': 0.9}


def main() -> None:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else '?'
    print(f'cores used: {cores}')
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        healthy = generate_runs(Case('healthy', 'control', (), HEALTHY, 0, 3),
                                nominal='as_built', bag_dir=Path(tmp) / 'healthy')
        today = generate_runs(Case('today', 'effect', (), {**HEALTHY,
                                                           'fluid.air_fraction': 0.03}, 0, 5),
                              nominal='as_built', bag_dir=Path(tmp) / 'today',
                              plans=experiment_plans(('open_loop', 'small_force')))
        data_s = sum(r.setup.n for r in healthy) * healthy[0].setup.control_period_s
        print(f'bags written and read back: {time.perf_counter() - t0:.1f} s '
              f'({data_s:.1f} s of healthy bench data in {len(healthy)} runs)')
        profile = Path(tmp) / 'calibrated.yaml'
        t0 = time.perf_counter()
        status = calibrate_main([r.source for r in healthy] + [
            '--model', 'as_built', '--out', str(profile), '--jobs', '2', '--quiet'])
        cal_s = time.perf_counter() - t0
        if status != 0:
            raise SystemExit(f'calibrate failed with status {status}')
        print(f'calibration of {len(healthy)} runs (2 workers): {cal_s:.1f} s')
        t0 = time.perf_counter()
        status = diagnose_main([r.source for r in today] + [
            '--model', str(profile), '--jobs', '2', '--no-plots', '--quiet',
            '--out', str(Path(tmp) / 'report')])
        diag_s = time.perf_counter() - t0
        if status != 0:
            raise SystemExit(f'diagnose failed with status {status}')
        print(f'diagnosis of {len(today)} runs after calibration (2 workers): {diag_s:.1f} s')
    print(f'calibration {cal_s:.0f} s (budget {CAL_BUDGET_S:.0f} s, budget/measured '
          f'{CAL_BUDGET_S / cal_s:.2f}); diagnosis {diag_s:.0f} s (budget '
          f'{DIAG_BUDGET_S:.0f} s, budget/measured {DIAG_BUDGET_S / diag_s:.2f})')


if __name__ == '__main__':
    main()
