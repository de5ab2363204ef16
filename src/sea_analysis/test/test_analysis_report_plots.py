"""Figures and the Markdown/JSON report from a small end-to-end synthetic run."""

import json

import numpy as np
import pytest

from sea_analysis import (
    analyze_stepped_sine,
    bucket_test_table,
    evaluate_requirements,
    output_impedance,
    plots,
    step_response_metrics,
    tracking_metrics,
    welch_h1,
)
from sea_analysis import synthetic as syn
from sea_analysis.report import to_jsonable, write_report

FS_HZ = 1000.0
PNG_MAGIC = b'\x89PNG'


@pytest.fixture(scope='module')
def results():
    num, den = syn.second_order_tf(6.0, 0.3)
    t, u, segs = syn.stepped_sine_input([1.0, 2.0, 4.0, 6.0, 8.0, 10.0, 14.0], FS_HZ,
                                        n_cycles=10, min_duration_s=1.0)
    rng = np.random.default_rng(0)
    y = syn.simulate(num, den, u, FS_HZ, 'zoh')
    y_spring = y + 0.05 * rng.standard_normal(y.size)
    y_cell = 0.8 * y + 0.05 * rng.standard_normal(y.size)
    ss = analyze_stepped_sine(t, u, y_spring, segs, y2=y_cell)
    noise = rng.standard_normal(30_000)
    wl = welch_h1(noise, syn.simulate(num, den, noise, FS_HZ, 'zoh'), FS_HZ, nperseg=2000,
                  f_max_hz=60.0)
    track = tracking_metrics(t, u, y_spring, windows=[(s.start_s, s.end_s) for s in segs[:3]])
    bucket = bucket_test_table([2, 3, 4, 5, 6, 7, 8, 9],
                               torques_nm=[0, 2.18, 5.23, 7.54, 10.19, 12.97, 16.10, 19.35])
    tt = np.arange(0, 20.0, 1e-3)
    steps = step_response_metrics(tt, 5.0 * (tt >= 10) * (1 - np.exp(-(tt - 10) / 0.2)),
                                  [0.0, 10.0], [0.0, 5.0])
    theta = syn.band_limited_noise(20_000, FS_HZ, 0.5, 15.0, rng, rms=0.05)
    imp = output_impedance(theta, 3.4 * theta + 0.01 * rng.standard_normal(theta.size),
                           FS_HZ, nperseg=2000, f_max_hz=40.0)
    return dict(t=t, u=u, y_spring=y_spring, y_cell=y_cell, ss=ss, welch=wl, track=track,
                bucket=bucket, steps=steps, impedance=imp)


def test_plots_write_files(results, tmp_path):
    r = results
    paths = [
        plots.bode_plot({'stepped sine (spring)': r['ss'].to_frequency_response(),
                         'stepped sine (load cell)': r['ss'].to_frequency_response(output=2),
                         'Welch H1 (white noise)': r['welch']}, tmp_path / 'bode.png',
                        title='Closed loop'),
        plots.time_traces_plot(r['t'], tmp_path / 'traces.png', reference_nm=r['u'],
                               spring_torque_nm=r['y_spring'], load_cell_torque_nm=r['y_cell'],
                               pressure_pa={'A': 1e5 * r['u'], 'B': -1e5 * r['u']},
                               windows=[(0.0, 1.0), (5.0, 6.0)]),
        plots.spectra_plot({'reference': r['u'], 'spring': r['y_spring']}, FS_HZ,
                           tmp_path / 'spectra.png', f_max_hz=30.0),
        plots.spring_plot({'table 6.6': r['bucket']}, tmp_path / 'sub' / 'spring.svg'),
    ]
    for p in paths:
        assert p.exists() and p.stat().st_size > 1000
    assert paths[0].read_bytes()[:4] == PNG_MAGIC
    assert paths[3].read_text().lstrip().startswith('<?xml')


def test_report_markdown_order_and_strict_json(results, tmp_path):
    r = results
    fig = plots.bode_plot({'bench': r['ss'].to_frequency_response()}, tmp_path / 'bode.png')
    verdicts = evaluate_requirements(torque_nm=r['y_spring'], torque_source='synthetic',
                                     large_force=r['ss'], large_force_source='synthetic',
                                     tracking=r['track'], tracking_source='synthetic')
    paths = write_report(tmp_path, title='Synthetic bench', verdicts=verdicts,
                         results={'Closed loop, large force': r['ss'],
                                  'White-noise Welch H1': r['welch'],
                                  'Tracking': r['track'], 'Bucket test 6.6': r['bucket'],
                                  'Calibration steps': r['steps'],
                                  'Output impedance': r['impedance'],
                                  'Extra': {'k_nm_per_rad': 160.0, 'nan_value': float('nan')}},
                         figures={'Bode plot': fig}, metadata={'record': 'synthetic'},
                         notes=['synthetic data'])
    md = paths.markdown.read_text()
    order = [md.index(h) for h in ('# Synthetic bench', '## Requirement verdicts',
                                   '## Closed loop, large force', '## Tracking',
                                   '## Figures', '## Notes')]
    assert order == sorted(order)
    assert '](bode.png)' in md
    assert '**PASS**' in md or '**FAIL**' in md
    assert '| 159.9 |' in md   # thesis stiffness in the bucket-test table

    def no_nan(_):
        raise AssertionError('NaN in JSON')

    data = json.loads(paths.json.read_text(), parse_constant=no_nan)
    assert data['verdicts'][0]['name'] == 'peak torque'
    assert data['results']['Extra']['nan_value'] is None
    ss = data['results']['Closed loop, large force']
    assert ss['summary']['bandwidth_unit_hz']['unit'] == 'Hz'
    assert ss['lines'][0]['frequency_hz'] == 1.0
    assert data['results']['Bucket test 6.6']['verdict'] == 'linear'
    assert data['figures']['Bode plot'] == 'bode.png'


def test_to_jsonable_handles_numpy_and_complex():
    out = to_jsonable({'a': np.array([1.0, np.nan]), 'b': np.float32(2.5), 'c': 1 + 2j,
                       'd': np.int64(3), 'e': np.bool_(True), 'f': (np.inf,)})
    assert out == {'a': [1.0, None], 'b': 2.5, 'c': {'real': 1.0, 'imag': 2.0}, 'd': 3,
                   'e': True, 'f': [None]}
