"""Start and stop the ``bag_recorder`` process of a run (no rclpy: a plain child process).

The sequencer records each run with its own recorder process so that writing some
fifteen topics at the full control rate never slows the sequencer's timing.  The
protocol with :mod:`sea_bag.recorder_node`:

* the run metadata goes in a JSON file (``metadata_file``);
* the recorder prints one JSON line ``{"bag": PATH, "ready": true}`` once its bag is
  open and its subscriptions are up (:meth:`RecorderProcess.start` blocks until then);
* then, every ``heartbeat_s`` (0.1 s) after flushing the bag, one heartbeat line
  ``{"heartbeat": true, "written": N, "flushed_ns": T}`` (messages written, newest
  header stamp made durable); a reader thread keeps the newest
  (:attr:`RecorderProcess.heartbeat_s`, :attr:`RecorderProcess.written`) so that the
  sequencer can tell a dead or stalled recorder from a working one;
* it closes the bag when the run's ``run_end`` event and the data up to its stamp have
  arrived, or when the parent process disappears, and then exits
  (:meth:`RecorderProcess.wait`).

The recorder runs in its own session, so a terminal Ctrl-C reaches only the sequencer,
which ends the run and lets the recorder close the bag.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .errors import BagError
from .run_metadata import to_json


class RecorderProcess:
    """One ``bag_recorder`` child process.

    Parameters
    ----------
    executable
        Path of the ``bag_recorder`` executable (as ``ros2 run sea_bag bag_recorder``
        finds it).
    bag_dir, experiment, storage
        Where the bag goes, the experiment name in its directory name, mcap or sqlite3.
    use_sim_time
        Stamp with ``/clock`` (lockstep benches).
    """

    def __init__(self, executable: str | Path, *, bag_dir: str | Path, experiment: str,
                 storage: str = 'mcap', use_sim_time: bool = False,
                 expect_topics: Sequence[str] = ()) -> None:
        self.executable = Path(executable)
        self.bag_dir = Path(bag_dir).resolve()
        self.experiment = experiment
        self.storage = storage
        self.use_sim_time = use_sim_time
        self.expect_topics = tuple(expect_topics)
        """Topics whose data the recorder must have received before it reports ready."""
        self.process: subprocess.Popen | None = None
        self.bag_path: str | None = None
        self._metadata_path: Path | None = None
        self.heartbeat_s: float | None = None
        """Monotonic wall time of the last heartbeat (or of the ready line)."""
        self.written = 0
        """Messages written into the bag, as of the last heartbeat."""
        self.flushed_ns: int | None = None
        """Newest header stamp the recorder had made durable, as of the last heartbeat."""
        self.latched_crc: dict[str, int] = {}
        """CRC-32 of the newest description text per latched topic in the bag, as of the
        last heartbeat (:func:`sea_bag.recorded_topics.text_crc`)."""

    def start(self, metadata: Mapping[str, Any]) -> str:
        """Start the recorder with ``metadata`` and wait until its bag is open.

        Returns
        -------
        str
            The bag's path.

        Raises
        ------
        BagError
            The metadata is not valid JSON, or the recorder failed to start (its exit
            status).
        """
        text = to_json(dict(metadata))
        fd, meta_path = tempfile.mkstemp(prefix='sea_run_', suffix='.json')
        with os.fdopen(fd, 'w') as fh:
            fh.write(text)
        self._metadata_path = Path(meta_path)
        args = [str(self.executable), '--ros-args',
                '-p', f'bag_dir:={self.bag_dir}',
                '-p', f'experiment:={self.experiment}',
                '-p', f'storage:={self.storage}',
                '-p', f'metadata_file:={meta_path}',
                '-p', f'parent_pid:={os.getpid()}',
                '-p', f'use_sim_time:={str(self.use_sim_time).lower()}']
        if self.expect_topics:
            args += ['-p', f'expect_topics:={",".join(self.expect_topics)}']
        self.process = subprocess.Popen(args, stdout=subprocess.PIPE, text=True,
                                        start_new_session=True)
        line = self.process.stdout.readline()  # blocks until the bag is open and ready
        try:
            self.bag_path = str(json.loads(line)['bag'])
        except (json.JSONDecodeError, KeyError, TypeError):
            self.process.wait(10)
            self._forget_metadata()
            raise BagError(f'bag recorder failed to start (exit {self.process.returncode})'
                           ) from None
        self.heartbeat_s = time.monotonic()
        threading.Thread(target=self._read_heartbeats, name='recorder-heartbeat',
                         daemon=True).start()
        return self.bag_path

    def _read_heartbeats(self) -> None:
        """Keep the newest heartbeat (also drains the pipe, which must never fill)."""
        for line in self.process.stdout:
            try:
                beat = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(beat, dict) and beat.get('heartbeat'):
                self.written = int(beat.get('written', 0))
                self.flushed_ns = beat.get('flushed_ns')
                crc = beat.get('latched_crc')
                if isinstance(crc, dict):
                    self.latched_crc = {str(k): int(v) for k, v in crc.items()}
                self.heartbeat_s = time.monotonic()

    def alive(self) -> bool:
        """Whether the recorder process is running."""
        return self.process is not None and self.process.poll() is None

    def wait(self, timeout_s: float) -> int | None:
        """Wait for the recorder to close the bag and exit (it drains the run's data
        first); after ``timeout_s`` interrupt it (it then closes the bag as aborted).

        Returns the exit status (None if it was never started).
        """
        if self.process is None:
            return None
        try:
            self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.stop()
        self._forget_metadata()
        return self.process.returncode

    def stop(self, timeout_s: float = 10.0) -> None:
        """Interrupt the recorder (SIGINT: the bag is closed as aborted), then wait."""
        if not self.alive():
            return
        self.process.send_signal(signal.SIGINT)
        try:
            self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout_s)

    def _forget_metadata(self) -> None:
        if self._metadata_path is not None:
            self._metadata_path.unlink(missing_ok=True)
            self._metadata_path = None
