"""Fault-injection campaign (issue 12.6): every fault class, one table.

Run from the repo root after ``source scripts/env.sh``::

    python benchmarks/fault_campaign.py

The driver faults (and the command claim's second writer) run in-process on the
simulated bench ``thesis_sim`` (fixed end), with the same pure cores the nodes run
(``Plant``, ``DriverCore``, ``TorqueController``, ``CommandClaim``),
one control period at a time as in the lockstep graph: the controller tracks 10 N·m,
a fault is injected at 0.5 s, the condition is removed after ``CLEAR_S``, and a reset is
asked for every 10 periods from the injection on (the operator, or the sequencer, pressing
the button).  The recorder kill runs a real recorder writer (``BagRecorder``, the 0.1 s
flush of ``bag_recorder``) in a child process at 1 kHz of wall time, SIGKILLs it, repairs
the bag with ``repair_bag`` and counts what is missing.  The system tests
(``test/test_driver_reset.py``, ``test/test_recorder_supervision.py``) run the same
faults through real processes and services.

Columns
-------
fault
    The class.
detected in periods
    Control periods from the fault's onset (the injection; for the spring limit, the
    first sample beyond it) to the first cut output (0: that same sample).
output safe
    ``yes`` when, over the whole run, no set point was non-finite or beyond the
    amplifier range, and from detection to the accepted reset every output was cut
    (0 V, amplifier disabled).
recovered
    ``yes (N refused)`` when the resets asked while the condition lasted were refused
    (N), one was accepted once it had cleared, the output resumed from 0 A (the restart
    ramp) and the spring was back within 3 N·m of the reference 1 s later.
data lost
    Driver faults: samples not measured (the driver measures and publishes every sample
    it receives, cut or not).  Recorder kill: samples of the run missing from the
    repaired bag, and the bench time they span.

The last line is the headline.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sea_bag.reader import read_bag
from sea_bag.repair import repair_bag
from sea_controller.law import TorqueController
from sea_experiments import bench
from sea_hw_driver.core import DriverCore, DriverState
from sea_hw_driver.owner import CommandClaim
from sea_msgs_py import contract
from sea_plant_sim.plant import Plant

PERIOD_S = 1e-3
INJECT_K = 500           # 0.5 s
CLEAR_S = 0.3            # the condition lasts this long
RUN_S = 3.0
RESET_EVERY = 10         # periods between reset requests
TRACK_NM = 10.0
SPRING_LIMIT_NM = 25.0   # lowered for the spring-limit class (85 N·m on the bench)
CHANNEL = {name: i for i, name in enumerate(contract.RAW_SENSOR_CHANNELS)}


@dataclass
class Injection:
    """How one fault class disturbs a period (defaults: not at all)."""

    name: str
    reference_nm: Callable[[int], float] = lambda k: TRACK_NM
    command: Callable[[int, float], float | None] = lambda k, u: u  # None: no command
    raw: Callable[[int, list[float]], list[float] | None] = lambda k, r: r  # None: stale
    driver: dict = field(default_factory=dict)
    onset_spring_nm: float | None = None  # the fault starts when the spring passes this
    second_writer: bool = False  # a foreign node publishes 40 N·m on the command topic


def _during(k: int) -> bool:
    return INJECT_K <= k < INJECT_K + int(CLEAR_S / PERIOD_S)


def _set(raw: list[float], channel: str, value: float) -> list[float]:
    out = list(raw)
    out[CHANNEL[channel]] = value
    return out


def injections(pressure_v_at_limit: float) -> list[Injection]:
    """The driver fault classes."""
    return [
        Injection('watchdog (controller stops)',
                  command=lambda k, u: None if _during(k) else u),
        Injection('NaN command', command=lambda k, u: math.nan if k == INJECT_K else u),
        Injection('sensor fault (load cell 12 V)',
                  raw=lambda k, r: _set(r, 'load_cell_v', 12.0) if _during(k) else r),
        Injection('spring limit (40 N·m asked, 25 N·m limit)',
                  reference_nm=lambda k: 40.0 if _during(k) else TRACK_NM,
                  driver={'spring_torque_limit_nm': SPRING_LIMIT_NM},
                  onset_spring_nm=SPRING_LIMIT_NM),
        Injection('pressure limit (transducer A at 45 bar)',
                  raw=lambda k, r: _set(r, 'pressure_a_v', pressure_v_at_limit * 1.1)
                  if _during(k) else r),
        Injection('stale sensors (no raw sample)',
                  raw=lambda k, r: None if _during(k) else r),
        Injection('second writer (40 N·m on /sea/motor/command)', second_writer=True),
    ]


def run_driver_fault(inj: Injection) -> dict[str, str]:
    """One closed-loop run with one injected fault; the table row."""
    plant_params = bench.bench_plant('thesis_sim', overrides={'output.mode': 'fixed'})
    driver = DriverCore(bench.driver_config(plant_params, **inj.driver))
    controller = TorqueController(bench.controller_config(
        plant_params, {'kp': 1.3, 'ki_per_s': 0.3, 'feedback': 'spring'}))
    plant = Plant(plant_params, control_period_s=PERIOD_S)
    plant.reset()
    sample = plant.sample()
    limit_v = driver.config['setpoint_limit_v']
    n = int(RUN_S / PERIOD_S)
    detected = reset_k = None
    refused = 0
    unsafe = []
    spring = np.full(n, np.nan)
    first_after_reset_a = None
    measured = 0
    claim = CommandClaim('torque_controller', 'sequencer')
    claim.owner_described(True)
    onset = None if inj.onset_spring_nm is not None else INJECT_K
    for k in range(n):
        stamp_s = k * PERIOD_S
        if inj.second_writer:  # the node's graph check (every graph_check_s; here each period)
            writers = [('torque_controller', '/')] + ([('intruder', '/')] if _during(k) else [])
            claim.update_graph(writers)
            driver.owner_condition(claim.second_writer())
        raw = inj.raw(k, list(sample))
        if raw is None:  # the node's wall-clock deadline: no sample for a while
            driver.sensors_stale((k - INJECT_K + 1) * PERIOD_S)
            act = driver.missed_period()
        else:
            m = driver.process_sample(raw, stamp_s)
            measured += 1
            spring[k] = m.spring_torque_nm
            u = controller.update(inj.reference_nm(k), m.spring_torque_nm, PERIOD_S,
                                  m.output_angle_rad)
            u = inj.command(k, u)
            if inj.second_writer and _during(k):  # the intruder's command arrives too
                claim.accepts(ahead=True)
            if u is not None and not claim.accepts(ahead=False):
                u = None  # refused by the claim: the node never hands it to the core
            act = driver.missed_period() if u is None else driver.command(u)
        if not math.isfinite(act.setpoint_v) or abs(act.setpoint_v) > limit_v + 1e-9:
            unsafe.append(f'set point {act.setpoint_v} V at {k}')
        if onset is None and k >= INJECT_K and abs(spring[k]) > inj.onset_spring_nm:
            onset = k
        if detected is None and onset is not None and driver.state is DriverState.FAULTED:
            detected = k - onset
        if detected is not None and reset_k is None:
            if act.enable or act.setpoint_v != 0.0:
                unsafe.append(f'output not cut at {k}')
            if (k - INJECT_K) % RESET_EVERY == 0:
                ok, _ = driver.reset()
                if ok:
                    reset_k = k
                else:
                    refused += 1
        elif reset_k is not None and first_after_reset_a is None and act.enable:
            first_after_reset_a = abs(act.current_a)
        sample = plant.step(act.setpoint_v, act.enable)
    recovered = 'no'
    if reset_k is not None:
        late = spring[reset_k + 900:reset_k + 1100]
        back = bool(np.isfinite(late).all() and abs(np.mean(late) - TRACK_NM) < 3.0)
        ramped = first_after_reset_a is not None and first_after_reset_a < 0.1 * \
            driver.config['current_limit_a']
        if back and ramped:
            recovered = f'yes ({refused} refused)'
        else:
            recovered = f'reset, but {"not back on track" if not back else "no soft restart"}'
    clear_k = int(CLEAR_S / PERIOD_S)
    stale_periods = clear_k if inj.raw(INJECT_K, [0.0] * len(CHANNEL)) is None else 0
    return {
        'fault': inj.name,
        'detected': 'never' if detected is None else str(detected),
        'safe': 'yes' if not unsafe else 'NO: ' + unsafe[0],
        'recovered': recovered,
        'lost': f'{n - measured - stale_periods} samples',
    }


_WRITER = r'''
import sys, time
from sea_bag.writer import BagRecorder
from sea_msgs_py import contract
rec = BagRecorder.create(sys.argv[1], 'fault_campaign', flush_interval_s=0.1)
print('ready', flush=True)
t0 = last_flush = time.monotonic()
k = 0
while True:
    stamp_ns = k * 1_000_000
    rec.write_wrench(contract.TOPIC_SPRING_WRENCH, stamp_ns, torque_z=float(k))
    print(k, flush=True)
    k += 1
    if time.monotonic() - last_flush >= 0.1:  # bag_recorder's heartbeat: flush every 0.1 s
        rec.flush()
        last_flush = time.monotonic()
    time.sleep(max(0.0, t0 + k * 1e-3 - time.monotonic()))
'''


def run_recorder_kill(run_s: float = 2.0) -> dict[str, str]:
    """Write at 1 kHz, SIGKILL after ``run_s``, repair, count the samples missing."""
    with tempfile.TemporaryDirectory() as tmp:
        child = subprocess.Popen([sys.executable, '-c', _WRITER, tmp], stdout=subprocess.PIPE,
                                 text=True)
        if child.stdout.readline().strip() != 'ready':
            raise RuntimeError('the recorder child did not start')
        time.sleep(run_s)
        os.kill(child.pid, signal.SIGKILL)
        written = [int(w) for w in child.stdout.read().split() if w.isdigit()]
        child.wait()
        bag_dir = next(Path(tmp).iterdir())
        repair_bag(bag_dir)
        kept = read_bag(bag_dir).series(contract.TOPIC_SPRING_WRENCH).stamp_ns
    n = (max(written) + 1) if written else 0
    gapless = kept.size == 0 or np.array_equal(kept, np.arange(kept.size) * 1_000_000)
    lost = n - kept.size
    return {
        'fault': 'recorder SIGKILL (writer at 1 kHz)',
        'detected': 'n/a (sequencer: 1 step)',
        'safe': 'yes (run aborts)',
        'recovered': 'bag repaired' + ('' if gapless else ', WITH GAPS'),
        'lost': f'{lost} samples = {lost:.0f} ms (flush 100 ms)',
    }


def main() -> int:
    wall0 = time.perf_counter()
    probe = DriverCore(bench.driver_config(bench.bench_plant('thesis_sim')))
    c = probe.config
    pressure_v = c['pressure_limit_pa'] * c['pressure_sensitivity_v_per_pa'] + \
        c['pressure_offset_v']
    rows = [run_driver_fault(inj) for inj in injections(pressure_v)]
    rows.append(run_recorder_kill())
    cols = [('fault', 'fault'), ('detected', 'detected in periods'), ('safe', 'output safe'),
            ('recovered', 'recovered'), ('lost', 'data lost')]
    widths = [max(len(title), *(len(r[key]) for r in rows)) for key, title in cols]
    print(' | '.join(title.ljust(w) for (_, title), w in zip(cols, widths)))
    print('-|-'.join('-' * w for w in widths))
    for r in rows:
        print(' | '.join(r[key].ljust(w) for (key, _), w in zip(cols, widths)))
    driver_rows = rows[:-1]
    safe = sum(r['safe'] == 'yes' for r in driver_rows)
    recovered = sum(r['recovered'].startswith('yes') for r in driver_rows)
    worst = max(int(r['detected']) for r in driver_rows if r['detected'].isdigit())
    print(f'campaign: {len(driver_rows)} driver fault classes, output safe in {safe}, '
          f'recovered in {recovered}, detected within {worst} periods (≤ {worst} ms); '
          f'recorder kill lost {rows[-1]["lost"].split(" =")[0]} '
          f'({time.perf_counter() - wall0:.1f} s wall)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
