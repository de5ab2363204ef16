"""``source scripts/env.sh`` leaves the user's shell alone and builds only when sources change.

Most cases run the real script against a throw-away workspace whose virtual
environment is a stand-in: its ``python`` is this interpreter, its ``colcon``
counts its calls and writes an install tree.  One case sources the script of
this checkout itself (``SEA_SKIP_BUILD=1``, so it cannot rebuild under the
running tests).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV_SH = ROOT / 'scripts' / 'env.sh'
OPTIONS = 'set -o | grep -E "^(errexit|nounset|pipefail|xtrace|noclobber)[[:space:]]"'


def _bash(script: str, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(['bash', '-c', script], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture
def workspace(tmp_path):
    """A workspace with the real env.sh, one source package, and a stand-in venv and colcon."""
    repo = tmp_path / 'repo'
    (repo / 'scripts').mkdir(parents=True)
    shutil.copy(ENV_SH, repo / 'scripts' / 'env.sh')
    shutil.copy(ROOT / 'requirements.txt', repo / 'requirements.txt')  # same venv stamp
    (repo / 'src' / 'pkg').mkdir(parents=True)
    (repo / 'src' / 'pkg' / 'module.py').write_text('X = 1\n')
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    scripts = {
        'activate': f'export VIRTUAL_ENV={venv}\nexport PATH="{venv}/bin:$PATH"\n',
        'python': f'#!/bin/sh\nexec {sys.executable} "$@"\n',
        # counts its calls; fails on request; writes the install tree colcon would
        'colcon': textwrap.dedent(f'''\
            #!/bin/sh
            echo build >> {tmp_path}/colcon_calls
            [ -f {tmp_path}/colcon_fails ] && {{ echo "pkg: syntax error" >&2; exit 1; }}
            mkdir -p install
            echo 'export SEA_TEST_INSTALL_SOURCED=1' > install/setup.bash
            '''),
    }
    for name, text in scripts.items():
        (venv / 'bin' / name).write_text(text)
        (venv / 'bin' / name).chmod(0o755)
    subprocess.run(['git', 'init', '-q', str(repo)], check=True)
    subprocess.run(['git', '-C', str(repo), 'add', '-A'], check=True)
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(('SEA_', 'VIRTUAL_ENV', 'COLCON', 'BASH_ENV'))}
    env.update(SEA_VENV=str(venv), HOME=str(tmp_path))
    return repo, elsewhere, env, tmp_path / 'colcon_calls'


def _calls(counter: Path) -> int:
    return len(counter.read_text().split()) if counter.exists() else 0


def test_a_failing_command_after_sourcing_does_not_end_the_shell(workspace):
    repo, elsewhere, env, _ = workspace
    result = _bash(f'source {repo}/scripts/env.sh; echo "status $?"; false; '
                   'echo "alive in $PWD"; echo "installed $SEA_TEST_INSTALL_SOURCED"',
                   elsewhere, env)
    assert result.returncode == 0, result.stderr
    assert 'status 0' in result.stdout
    assert f'alive in {elsewhere}' in result.stdout
    assert 'installed 1' in result.stdout


def test_the_callers_options_and_directory_come_back_unchanged(workspace):
    repo, elsewhere, env, _ = workspace
    for options in ('', 'set -euo pipefail', 'set -o noclobber -x'):
        script = (f'{options}\n{OPTIONS} > before\nsource {repo}/scripts/env.sh\n'
                  f'{OPTIONS} > after\necho "dir $PWD"\nfalse\necho "after false"\n')
        result = _bash(script, elsewhere, env)
        before = (elsewhere / 'before').read_text()
        assert (elsewhere / 'after').read_text() == before, (options, result.stderr)
        assert f'dir {elsewhere}' in result.stdout
        errexit = any(line.split() == ['errexit', 'on'] for line in before.splitlines())
        # with the caller's own set -e, its own failing command ends its script, as it should
        assert ('after false' in result.stdout) is not errexit, (options, result.stdout)
        assert result.returncode == (1 if errexit else 0)
        for name in ('before', 'after'):
            (elsewhere / name).unlink()


def test_it_builds_only_when_the_sources_change(workspace):
    repo, elsewhere, env, counter = workspace
    source = f'source {repo}/scripts/env.sh'
    assert _bash(source, elsewhere, env).returncode == 0
    assert _calls(counter) == 1  # first time: no install tree
    assert _bash(source, elsewhere, env).returncode == 0
    assert _calls(counter) == 1  # unchanged: no build
    (repo / 'src' / 'pkg' / 'module.py').write_text('X = 2\n')  # edited, not committed
    assert _bash(source, elsewhere, env).returncode == 0
    assert _calls(counter) == 2
    (repo / 'src' / 'pkg' / 'new_module.py').write_text('Y = 1\n')  # new, untracked
    assert _bash(source, elsewhere, env).returncode == 0
    assert _calls(counter) == 3
    os.utime(repo / 'src' / 'pkg' / 'module.py', (1, 1))  # touched only: same content
    assert _bash(source, elsewhere, env).returncode == 0
    assert _calls(counter) == 3
    env_force = dict(env, SEA_FORCE_BUILD='1')
    assert _bash(source, elsewhere, env_force).returncode == 0
    assert _calls(counter) == 4


def test_a_failed_build_returns_an_error_and_leaves_the_shell_running(workspace):
    repo, elsewhere, env, counter = workspace
    (counter.parent / 'colcon_fails').touch()
    result = _bash(f'set -u; source {repo}/scripts/env.sh; echo "status $?"; '
                   'echo "alive in $PWD"', elsewhere, env)
    assert 'status 1' in result.stdout and f'alive in {elsewhere}' in result.stdout
    assert 'colcon build failed' in result.stderr and 'pkg: syntax error' in result.stderr
    (counter.parent / 'colcon_fails').unlink()
    assert _bash(f'source {repo}/scripts/env.sh', elsewhere, env).returncode == 0
    assert _calls(counter) == 2  # the failed build left no stamp: built again


def test_running_instead_of_sourcing_says_how_to_use_it(workspace):
    repo, elsewhere, env, counter = workspace
    result = _bash(f'bash {repo}/scripts/env.sh', elsewhere, env)
    assert result.returncode == 2 and 'must be sourced' in result.stderr
    assert _calls(counter) == 0


def test_this_checkouts_env_sh_keeps_the_shell(tmp_path):
    env = dict(os.environ, SEA_SKIP_BUILD='1')
    script = (f'set -u\nsource {ENV_SH}; echo "status $?"\nfalse\necho "alive in $PWD"\n'
              'echo "root $SEA_ROOT"\necho "prefix $AMENT_PREFIX_PATH"\n'
              f'{OPTIONS}\n')
    result = _bash(script, tmp_path, env)
    assert 'status 0' in result.stdout, result.stderr
    assert f'alive in {tmp_path}' in result.stdout
    assert f'root {ROOT}' in result.stdout
    assert str(ROOT / 'install') in result.stdout
    options = {line.split()[0]: line.split()[1] for line in result.stdout.splitlines()
               if line.split() and line.split()[0] in ('errexit', 'nounset', 'pipefail')}
    assert options == {'errexit': 'off', 'nounset': 'on', 'pipefail': 'off'}


_PARTICIPANT = ('import rclpy; from std_msgs.msg import String; rclpy.init(); '
                'n = rclpy.create_node("profile_check"); n.create_publisher(String, "/x", 1); '
                'n.destroy_node(); rclpy.shutdown()')


def test_it_selects_the_bench_dds_profile_which_fast_dds_accepts(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != 'FASTRTPS_DEFAULT_PROFILES_FILE'}
    env['SEA_SKIP_BUILD'] = '1'
    result = _bash(f'source {ENV_SH}; echo "profile $FASTRTPS_DEFAULT_PROFILES_FILE"',
                   tmp_path, env)
    profile = ROOT / 'config' / 'fastdds_profile.xml'
    assert f'profile {profile}' in result.stdout, result.stderr
    # Fast DDS reads the file when the first participant is created, and reports a
    # profile it cannot parse (shown with a broken copy) in its log
    broken = tmp_path / 'broken.xml'
    broken.write_text(profile.read_text().replace('heartbeatPeriod', 'heartbeatPeriodX'))
    for path, errors in ((profile, False), (broken, True)):
        run = subprocess.run([sys.executable, '-c', _PARTICIPANT], capture_output=True,
                             text=True, timeout=60,
                             env=dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(path),
                                      ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '0')))
        assert run.returncode == 0, run.stderr
        assert ('XMLPARSER' in run.stdout + run.stderr) is errors, run.stdout + run.stderr


_THREAD_POLICIES = (
    'import json, os, time, rclpy; from std_msgs.msg import String; rclpy.init(); '
    'n = rclpy.create_node("policy_check"); p = n.create_publisher(String, "/x", 1); '
    'p.publish(String(data="x")); time.sleep(0.2); pid = os.getpid(); '
    'print(json.dumps({open(f"/proc/{pid}/task/{t}/comm").read().strip(): '
    'os.sched_getscheduler(int(t)) for t in os.listdir(f"/proc/{pid}/task")})); '
    'n.destroy_node(); rclpy.shutdown()')


def _fifo() -> None:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))


def test_the_profile_keeps_the_dds_sender_thread_out_of_sched_fifo(tmp_path):
    """A realtime bench starts its nodes under SCHED_FIFO and every thread inherits it,
    except Fast DDS's asynchronous sender (``dds.asyn.*``), which the profile keeps
    under normal scheduling: under SCHED_FIFO it was seen spinning at 94 % of a core
    for minutes after an aborted run, leaving the machine 5 % of its CPU."""
    profile = ROOT / 'config' / 'fastdds_profile.xml'
    policies = {}
    for path in (profile, None):
        env = {k: v for k, v in os.environ.items() if k != 'FASTRTPS_DEFAULT_PROFILES_FILE'}
        if path is not None:
            env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)
        try:
            run = subprocess.run([sys.executable, '-c', _THREAD_POLICIES], capture_output=True,
                                 text=True, timeout=60, env=env, preexec_fn=_fifo)
        except subprocess.SubprocessError as exc:
            pytest.skip(f'SCHED_FIFO not allowed here ({exc})')
        assert run.returncode == 0, run.stderr
        policies[path] = json.loads(run.stdout.strip().splitlines()[-1])
    sender = [name for name in policies[profile] if name.startswith('dds.asyn')]
    assert sender, policies[profile]
    assert all(policies[profile][name] == os.SCHED_OTHER for name in sender), policies
    assert policies[profile]['python'] == os.SCHED_FIFO  # the node's own threads keep it
    # without the profile the sender inherits SCHED_FIFO (the check can fail)
    assert all(policies[None][name] == os.SCHED_FIFO for name in sender), policies
