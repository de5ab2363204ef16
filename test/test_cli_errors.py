"""Bad input to any command or node: one line on stderr, exit status 2, nothing written."""

from __future__ import annotations

import subprocess

import pytest

from sea_experiments.graph import find_executable, isolated_env

NODES = [
    ('sea_plant_sim', 'plant_sim'),
    ('sea_hw_driver', 'hw_driver'),
    ('sea_controller', 'torque_controller'),
    ('sea_experiments', 'sequencer'),
    ('sea_bag', 'bag_recorder'),
]


def _run(package: str, executable: str, args: list[str], cwd, timeout: float = 120):
    return subprocess.run([str(find_executable(package, executable)), *args],
                          env=isolated_env(), capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def _refused(proc, *words: str) -> str:
    """The single stderr line of a refused run (after checking status and stdout)."""
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert len(lines) == 1, proc.stderr
    assert proc.stdout == ''
    for word in words:
        assert word in lines[0]
    return lines[0]


def _entries(root) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob('*')}


@pytest.mark.parametrize('package, executable', NODES)
def test_node_refuses_params_file_with_yaml_syntax_error(package, executable, tmp_path):
    params = tmp_path / 'broken.yaml'
    params.write_text(f'{executable}:\n  ros__parameters:\n    a: 1\n\tb: 2\n')  # a tab
    before = _entries(tmp_path)
    proc = _run(package, executable, ['--ros-args', '--params-file', str(params)], tmp_path)
    line = _refused(proc, str(params), 'YAML syntax error at line 4')
    assert line.startswith('error: ')
    assert _entries(tmp_path) == before


@pytest.mark.parametrize('package, executable', NODES)
def test_node_refuses_missing_params_file(package, executable, tmp_path):
    proc = _run(package, executable,
                ['--ros-args', '--params-file', str(tmp_path / 'nowhere.yaml')], tmp_path)
    _refused(proc, 'nowhere.yaml', 'no such file')
    assert _entries(tmp_path) == set()


def test_node_refuses_params_rcl_cannot_use(tmp_path):
    # valid YAML, but a list of mixed types: only rcl's parser refuses it
    params = tmp_path / 'mixed.yaml'
    params.write_text('hw_driver:\n  ros__parameters:\n    a: [1, "x"]\n')
    proc = _run('sea_hw_driver', 'hw_driver', ['--ros-args', '--params-file', str(params)],
                tmp_path)
    line = _refused(proc, 'mixed.yaml', 'same type')
    assert '.c:' not in line  # no C source locations


def test_node_refuses_unknown_ros_argument(tmp_path):
    proc = _run('sea_controller', 'torque_controller', ['--ros-args', '--no-such-flag'],
                tmp_path)
    _refused(proc, '--no-such-flag')


@pytest.mark.parametrize('args, words', [
    (['--rate', '0'], ['--rate', 'must be > 0']),
    (['--rate', 'nan'], ['--rate', 'finite']),
    (['--duration', '-1'], ['--duration', 'must be > 0']),
    (['--duration', 'abc'], ['--duration', "expected a number, got 'abc'"]),
    (['--set', 'no_such_parameter=1'], ['no_such_parameter']),
    (['--profile', 'no_such_profile'], ['no_such_profile']),
])
def test_run_experiment_refuses_bad_options(args, words, tmp_path):
    proc = _run('sea_experiments', 'run_experiment',
                ['spring_calibration', '--bag-dir', str(tmp_path / 'bags'), *args], tmp_path)
    _refused(proc, *words)
    assert _entries(tmp_path) == set()


def test_run_experiment_refuses_unknown_experiment(tmp_path):
    proc = _run('sea_experiments', 'run_experiment', ['no_such_experiment'], tmp_path)
    _refused(proc, 'no_such_experiment')
    assert _entries(tmp_path) == set()


@pytest.mark.parametrize('args, words', [
    (['--domain-id', '-3'], ['--domain-id']),
    (['--profile', 'no_such_profile'], ['no_such_profile']),
    (['no_such_experiment'], ['no_such_experiment']),
    (['--rt-priority', '40'], ['--rt-priority', 'lockstep']),
    (['--realtime', '--rt-priority', '120'], ['--rt-priority', '1-99']),
])
def test_bench_run_refuses_bad_options(args, words, tmp_path):
    proc = _run('sea_bench', 'bench_run', ['--bag-dir', str(tmp_path / 'bags'),
                                           '--log-dir', str(tmp_path / 'log'), *args],
                tmp_path)
    _refused(proc, *words)
    assert _entries(tmp_path) == set()


def _broken_yaml(path):
    path.write_text('spring:\n  stiffness_nm_per_rad: [1,\n\tb: 2\n')  # a tab at line 3
    return path


def test_run_commands_refuse_a_broken_profile_yaml(tmp_path):
    profile = _broken_yaml(tmp_path / 'broken.yaml')
    before = _entries(tmp_path)
    for package, executable, args in (
            ('sea_experiments', 'run_experiment', ['spring_calibration']),
            ('sea_bench', 'bench_run', ['--log-dir', str(tmp_path / 'log')]),
            ('sea_bench', 'thesis_figures', [])):
        proc = _run(package, executable, [*args, '--profile', str(profile),
                                          '--bag-dir', str(tmp_path / 'bags')]
                    if executable != 'thesis_figures' else ['--profile', str(profile)],
                    tmp_path)
        _refused(proc, 'broken.yaml', 'YAML syntax error at line 3')
        assert _entries(tmp_path) == before, executable


def test_plant_node_refuses_a_broken_profile_yaml(tmp_path):
    profile = _broken_yaml(tmp_path / 'broken.yaml')
    proc = _run('sea_plant_sim', 'plant_sim', ['--ros-args', '-p', f'profile:={profile}'],
                tmp_path)
    _refused(proc, 'broken.yaml', 'YAML syntax error at line 3')


def test_thesis_figures_refuses_an_unknown_profile(tmp_path):
    proc = _run('sea_bench', 'thesis_figures', ['--profile', 'no_such_profile'], tmp_path)
    _refused(proc, 'no_such_profile')
    assert _entries(tmp_path) == set()


@pytest.mark.parametrize('make, args, words', [
    (None, ['nowhere'], ['nowhere', 'does not exist']),
    ('broken_metadata', ['bag'], ['metadata.yaml']),
    (None, ['nowhere', '--window', '5:1'], ['--window', 'END must be after START']),
    (None, ['nowhere', '--experiment', 'no_such_experiment'], ['no_such_experiment']),
])
def test_analyze_refuses_bad_input(make, args, words, tmp_path):
    if make == 'broken_metadata':
        (tmp_path / 'bag').mkdir()
        _broken_yaml(tmp_path / 'bag' / 'metadata.yaml')
    before = _entries(tmp_path)
    proc = _run('sea_analysis', 'analyze', args, tmp_path)
    _refused(proc, *words)
    assert _entries(tmp_path) == before


@pytest.mark.parametrize('make, args, words', [
    (None, ['nowhere'], ['nowhere', 'no such bag directory']),
    ('broken_metadata', ['bag'], ['metadata.yaml']),
    ('broken_metadata', ['bag', '--model', 'no_such_profile'], ['no_such_profile']),
    (None, ['nowhere', '--jobs', '0'], ['--jobs', 'must be >= 1']),
    (None, ['nowhere', '--band', '-5'], ['--band', 'must be > 0']),
])
def test_diagnose_refuses_bad_input(make, args, words, tmp_path):
    if make == 'broken_metadata':
        (tmp_path / 'bag').mkdir()
        _broken_yaml(tmp_path / 'bag' / 'metadata.yaml')
    before = _entries(tmp_path)
    proc = _run('sea_diagnosis', 'diagnose', [*args, '--out', str(tmp_path / 'out')], tmp_path)
    _refused(proc, *words)
    assert _entries(tmp_path) == before


@pytest.mark.parametrize('args, words', [
    (['--cases', 'no_such_case'], ['no_such_case']),
    (['--jobs', '0'], ['--jobs', 'must be >= 1']),
    (['--bench', 'other', '--calibrated', 'nowhere.yaml'], ['nowhere.yaml']),
    (['--bench', 'other', '--quick', '--cases', 'no_such_case'], ['no_such_case']),
    (['--bench', 'other', '--healthy-bench', 'z'], ['--healthy-bench', 'z']),
    (['--healthy-bench', 'b'], ['--healthy-bench', '--bench other']),
    (['--healthy-bench', 'a'], ['--healthy-bench', '--bench other']),
])
def test_diagnose_validation_refuses_bad_input(args, words, tmp_path):
    proc = _run('sea_diagnosis', 'diagnose_validation',
                [*args, '--out', str(tmp_path / 'out')], tmp_path)
    _refused(proc, *words)
    assert _entries(tmp_path) == set()
