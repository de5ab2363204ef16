"""Start the bench's nodes as separate processes, found the way ``ros2 run`` finds them.

There is no ``ros2`` CLI or launch on PyPI, so tests and the main job locate
each executable through the ament index (``<prefix>/lib/<package>/<exe>``,
exactly the lookup of ``ros2 run``) and start it with ``subprocess``.  No
rclpy here: the processes are plain children with their own DDS participants.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_prefix

from sea_experiments.sched import try_fifo

BENCH_EXECUTABLES = {
    'plant_sim': ('sea_plant_sim', 'plant_sim'),
    'hw_driver': ('sea_hw_driver', 'hw_driver'),
    'torque_controller': ('sea_controller', 'torque_controller'),
    'sequencer': ('sea_experiments', 'sequencer'),
}


class ExecutableNotFoundError(RuntimeError):
    """The package is not in the ament index, or has no such executable."""


def find_executable(package: str, executable: str) -> Path:
    """Path of ``executable`` of ``package`` as ``ros2 run`` resolves it.

    Raises
    ------
    ExecutableNotFoundError
        If the package is not registered in the ament index or the file is not
        an executable under ``<prefix>/lib/<package>/``.
    """
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise ExecutableNotFoundError(
            f"package '{package}' is not in the ament index (AMENT_PREFIX_PATH="
            f"{os.environ.get('AMENT_PREFIX_PATH', '')!r}); source install/setup.bash"
        ) from None
    path = Path(prefix) / 'lib' / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise ExecutableNotFoundError(f"no executable '{executable}' in {path.parent}")
    return path


def ros_args(params: Mapping[str, object] | None = None,
             params_file: str | os.PathLike | None = None) -> list[str]:
    """``--ros-args`` for ``-p name:=value`` pairs and an optional ``--params-file``."""
    args = ['--ros-args']
    if params_file is not None:
        args += ['--params-file', str(params_file)]
    for name, value in (params or {}).items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, float):
            text = repr(value)
        else:
            text = str(value)
        args += ['-p', f'{name}:={text}']
    return args


@dataclass
class NodeProcess:
    """A started node process with its log file."""

    name: str
    process: subprocess.Popen
    log_path: Path

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGINT, then SIGKILL after ``timeout_s``; return the exit code."""
        if self.alive():
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode

    def kill(self) -> None:
        """SIGKILL (a crash, for fault tests)."""
        if self.alive():
            self.process.kill()
            self.process.wait()

    def log(self) -> str:
        return self.log_path.read_text(errors='replace') if self.log_path.exists() else ''

    def realtime(self) -> bool:
        """True if the process runs under SCHED_FIFO (see :attr:`Graph.rt_priority`)."""
        try:
            return os.sched_getscheduler(self.process.pid) == os.SCHED_FIFO
        except OSError:
            return False


@dataclass
class Graph:
    """A set of node processes, stopped together."""

    log_dir: Path
    env: dict[str, str] = field(default_factory=lambda: dict(os.environ))
    nodes: dict[str, NodeProcess] = field(default_factory=dict)
    rt_priority: int = 0
    """SCHED_FIFO priority (1-99) for the processes started from now on, 0: normal
    scheduling.  Set in the child before it runs, so every thread (DDS's too)
    inherits it; where the OS refuses (no CAP_SYS_NICE, no rtprio limit) the
    process runs with normal scheduling (:meth:`NodeProcess.realtime` says which)."""

    def start(self, name: str, package: str, executable: str,
              args: Sequence[str] = ()) -> NodeProcess:
        """Start ``executable`` of ``package`` with ``args``; output goes to a log file."""
        path = find_executable(package, executable)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f'{name}.log'
        log = open(log_path, 'wb')  # noqa: SIM115 - owned by the process record
        priority = self.rt_priority
        proc = subprocess.Popen([str(path), *args], stdout=log, stderr=subprocess.STDOUT,
                                env=self.env, start_new_session=True,
                                preexec_fn=(lambda: try_fifo(priority)) if priority else None)
        node = NodeProcess(name, proc, log_path)
        self.nodes[name] = node
        return node

    def start_bench(self, name: str, args: Sequence[str] = ()) -> NodeProcess:
        """Start one of :data:`BENCH_EXECUTABLES` by its short name."""
        package, executable = BENCH_EXECUTABLES[name]
        return self.start(name, package, executable, args)

    def stop(self) -> None:
        for node in reversed(list(self.nodes.values())):
            node.stop()

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def check_alive(self, ignore: tuple[str, ...] = ()) -> None:
        """Raise with the log tail of the first node (not in ``ignore``) that died."""
        for node in self.nodes.values():
            if node.name not in ignore and not node.alive():
                tail = '\n'.join(node.log().splitlines()[-15:])
                raise RuntimeError(f'{node.name} exited with {node.process.returncode}:\n{tail}')


DOMAIN_IDS = range(1, 101)
"""ROS_DOMAIN_IDs handed out by :func:`claim_domain_id` (valid on every RMW and OS)."""
_claims: dict[int, int] = {}  # domain id -> lock file descriptor held by this process


def claim_domain_id() -> int:
    """A ROS_DOMAIN_ID no other process on this machine has claimed, held until exit.

    Each claim is an exclusive ``flock`` on ``<tmp>/sea_ros_domain_<id>.lock``: the
    kernel drops it when the claiming process ends, however it ends, so there is
    nothing to clean up.  Several graphs on one machine (parallel test runs, two
    users of a lab PC) then never share a domain by accident.

    Raises
    ------
    RuntimeError
        Every id of :data:`DOMAIN_IDS` is taken.
    """
    lock_dir = Path(tempfile.gettempdir())
    start = os.getpid() % len(DOMAIN_IDS)  # spread the first tries over the range
    for i in range(len(DOMAIN_IDS)):
        domain = DOMAIN_IDS[(start + i) % len(DOMAIN_IDS)]
        if domain in _claims:
            continue
        fd = os.open(lock_dir / f'sea_ros_domain_{domain}.lock', os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        _claims[domain] = fd
        return domain
    raise RuntimeError(f'every ROS_DOMAIN_ID in {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} is '
                       'claimed by another process on this machine')


def isolated_env(domain_id: int | None = None) -> dict[str, str]:
    """Environment for an isolated graph: own ROS_DOMAIN_ID, localhost discovery only.

    Without ``domain_id`` a free one is claimed (:func:`claim_domain_id`).
    """
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id if domain_id is not None else claim_domain_id())
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def wait_for(predicate, timeout_s: float, poll_s: float = 0.05) -> bool:
    """Poll ``predicate`` until true or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())


__all__ = ['find_executable', 'ros_args', 'Graph', 'NodeProcess', 'claim_domain_id',
           'isolated_env',
           'ExecutableNotFoundError', 'BENCH_EXECUTABLES', 'wait_for']
