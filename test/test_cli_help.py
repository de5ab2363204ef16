"""Every command's ``--help`` is plain text; the run commands list experiments and profiles."""

from __future__ import annotations

import subprocess

import pytest

from sea_experiments.experiments import EXPERIMENTS
from sea_experiments.graph import find_executable, isolated_env
from sea_plant_sim.params import available_profiles

COMMANDS = {
    ('sea_experiments', 'run_experiment'): True,
    ('sea_bench', 'bench_run'): True,
    ('sea_bench', 'thesis_figures'): True,
    ('sea_analysis', 'analyze'): False,
    ('sea_diagnosis', 'diagnose'): False,
    ('sea_diagnosis', 'diagnose_validation'): False,
}


@pytest.mark.parametrize('package, executable', sorted(COMMANDS))
def test_help_is_plain_text(package, executable, tmp_path):
    proc = subprocess.run([str(find_executable(package, executable)), '--help'],
                          env=isolated_env(), capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr == '', proc.stderr
    text = proc.stdout
    assert text.startswith(f'usage: {executable}')
    for markup in ('``', ':func:', ':mod:', ':class:', '\n--------'):
        assert markup not in text, markup
    if executable == 'analyze':
        assert all(name in text for name in EXPERIMENTS)
    if COMMANDS[(package, executable)]:
        lines = text.splitlines()
        for name, definition in EXPERIMENTS.items():  # one line each, with its summary
            assert any(line.split()[:1] == [name] and definition.summary.split()[0] in line
                       for line in lines), name
        for profile in available_profiles():
            assert any(line.split()[:1] == [profile] for line in lines), profile
    assert list(tmp_path.iterdir()) == []  # --help writes nothing
