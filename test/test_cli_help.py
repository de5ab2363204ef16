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
    if executable == 'analyze':  # every experiment it has an analysis for
        from sea_analysis.playback.dispatch import known_experiments

        assert all(name in text for name in known_experiments())
    if COMMANDS[(package, executable)]:
        lines = text.splitlines()
        for name, definition in EXPERIMENTS.items():  # one line each, with its summary
            assert any(line.split()[:1] == [name] and definition.summary.split()[0] in line
                       for line in lines), name
        for profile in available_profiles():
            assert any(line.split()[:1] == [profile] for line in lines), profile
    assert list(tmp_path.iterdir()) == []  # --help writes nothing


NODES = {
    ('sea_plant_sim', 'plant_sim'): 'sea_plant_sim.plant_node',
    ('sea_hw_driver', 'hw_driver'): 'sea_hw_driver.driver_node',
    ('sea_controller', 'torque_controller'): 'sea_controller.controller_node',
    ('sea_experiments', 'sequencer'): 'sea_experiments.sequencer_node',
    ('sea_bag', 'bag_recorder'): 'sea_bag.recorder_node',
}


@pytest.mark.parametrize('package, executable', sorted(NODES))
def test_node_help_lists_its_parameters(package, executable, tmp_path):
    import importlib

    schema = importlib.import_module(NODES[(package, executable)]).NODE_SCHEMA
    proc = subprocess.run([str(find_executable(package, executable)), '--help'],
                          env=isolated_env(), capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr == '', proc.stderr
    text = proc.stdout
    assert text.startswith(f'usage: ros2 run {package} {executable}')
    assert '``' not in text and ':class:' not in text
    raw = text.splitlines()
    for spec in schema:  # every parameter, with its default and unit
        assert f'  {spec.name}' in raw, spec.name
        block = []
        for line in raw[raw.index(f'  {spec.name}') + 1:]:
            if not line.startswith(' ' * 6):
                break
            block.append(line.strip())
        about = ' '.join(block)
        assert f'default {spec.default!r}' in about and spec.unit in about, spec.name
    if executable == 'sequencer':
        firsts = [line.split()[0] for line in raw if line.startswith('  ') and line.strip()]
        assert set(EXPERIMENTS) <= set(firsts)
    assert list(tmp_path.iterdir()) == []
