"""Shared fixtures of the cross-package system tests.

These tests start the bench's nodes as separate processes, found through the
ament index exactly as ``ros2 run`` finds them, so they need the colcon
install tree sourced (``scripts/run_tests.sh`` does that).  Each test process
talks on its own ROS_DOMAIN_ID (claimed machine-wide, see
``claim_domain_id``) with localhost-only discovery, so parallel runs never
cross-talk.
"""

from __future__ import annotations

import os

import pytest

from sea_experiments.graph import Graph, claim_domain_id, isolated_env

_DOMAIN_ID = claim_domain_id()
_CONFIG: list[pytest.Config] = []


def pytest_configure(config):
    _CONFIG.append(config)
    if 'AMENT_PREFIX_PATH' not in os.environ:
        raise pytest.UsageError(
            'system tests need the colcon install tree: run scripts/run_tests.sh, or '
            'source install/setup.bash first')
    os.environ['ROS_DOMAIN_ID'] = str(_DOMAIN_ID)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture
def graph(tmp_path):
    """A process group on this test process's private DDS domain; stopped after the test."""
    g = Graph(log_dir=tmp_path / 'logs', env=isolated_env(_DOMAIN_ID))
    try:
        yield g
    finally:
        g.stop()


def pytest_runtest_logreport(report):
    """A failure that passes when run again (``--reruns``) is printed, not only named.

    pytest-rerunfailures reports such a test as passed with a rerun; its first failure,
    the only evidence of what the machine's timing did, would otherwise be lost.
    """
    if report.outcome != 'rerun' or not _CONFIG:
        return
    terminal = _CONFIG[0].pluginmanager.get_plugin('terminalreporter')
    if terminal is None:
        return
    terminal.write_line('')
    terminal.write_sep('-', f'first failure of {report.nodeid} (run again)')
    terminal.write_line(report.longreprtext)
    for name, content in report.sections:
        terminal.write_sep('.', name)
        terminal.write_line(content[-4000:])  # a long capture's end holds the failure
