"""``bag_recorder`` node: records every bench topic of one run into a rosbag2 bag.

The sequencer starts one recorder process per run, so that writing some
fifteen topics at the full control rate never slows the sequencer's own
timing.  Messages are subscribed raw (serialised CDR) and written unchanged.

Protocol (all on ``/sea/experiment/event``, JSON in std_msgs/String)
--------------------------------------------------------------------
(started and stopped by :class:`sea_bag.recorder_process.RecorderProcess`; event
names from :mod:`sea_bag.run_metadata`)

* at start the recorder creates a uniquely named bag in ``bag_dir`` with the
  run metadata read from ``metadata_file``, prints one JSON line
  ``{"bag": PATH, "ready": true}`` on stdout once the bench's data flows and it has
  discovered the sequencer's publishers (:func:`_not_ready`);
* ``segment`` and ``plan_start`` events from the sequencer are written as bag
  events; ``plan_start`` also puts ``plan_start_ns`` and the controller
  configuration in force at the plan start into the metadata (the metadata
  file was written before the sequencer configured the controller);
* every ``heartbeat_s`` of wall time (steady clock, also under sim time) the bag is
  flushed (at most that much data is at risk if the recorder is killed:
  :func:`sea_bag.repair.repair_bag` recovers the rest) and one heartbeat line
  ``{"heartbeat": true, "written": N, "flushed_ns": T, "latched_crc": {TOPIC: CRC}}``
  goes to stdout: the sequencer aborts the run when the heartbeats stop, and starts the
  plan only once the bag holds the descriptions it acts on (``latched_crc``: CRC-32 of
  the newest text received per description topic, :func:`text_crc`);
* ``run_end`` (``status``, ``reason``) closes the bag with that status once the
  data up to the end stamp has arrived, then the process exits (``late_inputs`` and
  ``duration_s`` go into the metadata).  Nothing stamped after the end is written.
  A topic that stays silent for ``quiet_s`` (its publisher died: the controller of an
  aborted run) is not waited for; an aborted run waits at most ``abort_drain_s``, a
  completed one at most ``drain_s``;
* SIGINT/SIGTERM, or the sequencer process disappearing, closes the bag as
  aborted with the reason: nothing recorded is lost.
"""

from __future__ import annotations

import json
import os
import struct
import sys
import time
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import String

from sea_bag import STORAGES, BagRecorder
from sea_bag.cdr_decode import decode_string
from sea_bag.recorded_topics import LATCHED, RECORDED, text_crc
from sea_bag.run_metadata import (
    EVENT_PLAN_START,
    EVENT_RUN_END,
    EVENT_SEGMENT,
    STATUS_ABORTED,
)
from sea_msgs_py import contract
from sea_msgs_py.cli import node_help, wants_help
from sea_msgs_py.node import EVENTS_QOS, builtin, run_node_own_signals
from sea_msgs_py.params import ParamSchema, ParamSpec

NODE_SCHEMA = ParamSchema([
    ParamSpec('bag_dir', 'bags', 'directory for the bag'),
    ParamSpec('experiment', 'run', 'experiment name (part of the bag name)'),
    ParamSpec('storage', 'mcap', 'bag storage: mcap (zstd-compressed chunks), '
              'mcap_uncompressed or sqlite3', choices=tuple(STORAGES)),
    ParamSpec('metadata_file', '', 'JSON file with the run metadata'),
    ParamSpec('parent_pid', 0, 'close the bag as aborted if this process disappears',
              lower=0),
    ParamSpec('drain_s', 60.0, 'longest wall time to wait for the data of a completed run '
              'after run_end (a loaded machine can leave seconds of messages queued), s',
              lower=0.0),
    ParamSpec('abort_drain_s', 1.0, 'longest wall time to wait for the data of an aborted '
              'run after run_end, s', lower=0.0),
    ParamSpec('quiet_s', 1.0, 'after run_end, a topic silent this long is not waited for '
              '(its publisher is gone), s', lower=0.0),
    ParamSpec('heartbeat_s', 0.1, 'flush the bag and send a heartbeat this often (the data '
              'at risk if the recorder is killed), s', lower=0.01),
    ParamSpec('expect_topics', '', 'comma-separated topics whose data must have arrived '
              'before the recorder reports ready (the sequencer names the bench nodes\' '
              'descriptions it has received)'),
])

_STAMP = struct.Struct('<iI')
STAMPED = (contract.TOPIC_SPRING_WRENCH, contract.TOPIC_LOAD_CELL_WRENCH,
           contract.TOPIC_JOINT_STATES, contract.TOPIC_MOTOR_COMMAND,
           contract.TOPIC_RAW_SENSORS, contract.TOPIC_RAW_COMMAND,
           contract.TOPIC_PRESSURE_A, contract.TOPIC_PRESSURE_B,
           contract.TOPIC_MOTOR_CURRENT, contract.TOPIC_PLANT_TRUTH)
"""Topics with a header stamp the recorder watches to know the run's data has arrived."""
DRAIN_TOPICS = STAMPED


class RecorderNode(Node):
    """Writes raw messages of :data:`RECORDED` and the run events into one bag."""

    def __init__(self) -> None:
        super().__init__('bag_recorder', automatically_declare_parameters_from_overrides=True)
        given = {n: p.value for n, p in self.get_parameters_by_prefix('').items()
                 if not builtin(n)}
        self.options = NODE_SCHEMA.resolve(given)
        metadata = {}
        if self.options['metadata_file']:
            metadata = json.loads(Path(self.options['metadata_file']).read_text())
        self.recorder = BagRecorder.create(
            self.options['bag_dir'], self.options['experiment'],
            storage=self.options['storage'], metadata=metadata,
            start_ns=max(0, self.get_clock().now().nanoseconds),
            flush_interval_s=self.options['heartbeat_s'])
        self.done = False
        self.ready = False  # the ready line is out: heartbeats may follow
        self.end: tuple[str, str | None, int] | None = None
        self.end_wall = 0.0
        self.last_stamp_ns = 0
        self.received: set[str] = set()
        self.latest_stamp_ns: dict[str, int] = {}
        self.last_wall: dict[str, float] = {}  # monotonic time of the last message per topic
        self.written = 0
        self.dropped_after_end = 0
        # CRC-32 of the newest text per latched topic: the heartbeat tells the sequencer
        # which configuration the bag holds before it starts the plan
        self.latched_crc: dict[str, int] = {}
        # received, written at the next heartbeat: the bench runs a few periods ahead of
        # the sequencer, so samples stamped past a run's end can arrive just before the
        # run_end event; held here, they are dropped with the rest (what a kill loses is
        # still bounded by the heartbeat period: unflushed data was lost before as well)
        self._pending: list[tuple[str, int, int, bytes]] = []
        deep = QoSProfile(depth=contract.QOS_DEPTH_RECORDER)  # reliable, volatile
        for topic, msg_type in RECORDED.items():
            self.create_subscription(msg_type, topic, self._writer(topic), deep, raw=True)
        for topic in LATCHED:
            self.create_subscription(String, topic, self._writer(topic), EVENTS_QOS, raw=True)
        self.create_subscription(String, contract.TOPIC_EXPERIMENT_EVENT, self._on_event,
                                 EVENTS_QOS)
        # wall (steady) time, never the simulated clock: a lockstep bench runs its clock
        # at a fraction of real time, which would space the heartbeats (and the
        # flushes) by seconds and make a working recorder look stalled
        self.create_timer(self.options['heartbeat_s'], self._beat,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _now_ns(self) -> int:
        return max(0, self.get_clock().now().nanoseconds)

    def _writer(self, topic: str):
        recorder = self.recorder

        stamped = topic in STAMPED
        latched = topic in LATCHED
        latest = self.latest_stamp_ns
        last_wall = self.last_wall
        pending = self._pending

        def callback(data: bytes) -> None:
            if recorder.closed:
                return
            now_ns = self._now_ns()
            last_wall[topic] = time.monotonic()
            self.received.add(topic)
            stamp_ns = now_ns
            if stamped:  # header.stamp follows the 4-byte CDR encapsulation
                sec, nsec = _STAMP.unpack_from(data, 4)
                stamp_ns = latest[topic] = sec * 1_000_000_000 + nsec
            pending.append((topic, now_ns, stamp_ns, data))
            if latched:
                self.latched_crc[topic] = text_crc(decode_string((data,)).texts[0])
        return callback

    def _write_pending(self) -> None:
        """Write what was received since the last heartbeat (nothing past a known end)."""
        pending, self._pending[:] = list(self._pending), []
        end = self.end[2] if self.end is not None else None
        write = self.recorder.write_cdr
        for topic, now_ns, stamp_ns, data in pending:
            if end is not None and stamp_ns > end:
                self.dropped_after_end += 1  # past the end of the run: not part of it
                continue
            write(topic, now_ns, data)
            self.written += 1

    def _beat(self) -> None:
        """Write and flush (bounds the data a kill loses); tell the sequencer we are alive."""
        self._supervise()
        if self.done:
            return
        self._write_pending()
        if not self.ready:
            return
        self.recorder.flush()
        beat = {'heartbeat': True, 'written': self.written,
                'flushed_ns': self.latest_stamp_ns.get(contract.TOPIC_SPRING_WRENCH),
                'latched_crc': self.latched_crc}
        try:
            print(json.dumps(beat), flush=True)
        except (BrokenPipeError, OSError):
            pass  # the sequencer is gone: _supervise closes the bag as aborted

    def _on_event(self, msg: String) -> None:
        try:
            event = json.loads(msg.data)
        except json.JSONDecodeError:
            return
        kind = event.get('event')
        stamp = int(event.get('stamp_ns', self._now_ns()))
        fields = {k: v for k, v in event.items() if k not in ('event', 'stamp_ns')}
        metadata = self.recorder.metadata
        if kind == EVENT_PLAN_START:
            metadata['plan_start_ns'] = int(event['plan_start_ns'])
            if isinstance(event.get('controller'), dict):
                metadata['controller'] = event['controller']
            self.recorder.event(stamp, EVENT_PLAN_START, **fields)
        elif kind == EVENT_SEGMENT:
            name = fields.pop('name', '')
            self.recorder.segment(stamp, name, **fields)
        elif kind == EVENT_RUN_END:
            for key in ('late_inputs', 'duration_s'):
                if key in event:
                    metadata[key] = event[key]
            self.end = (event.get('status', STATUS_ABORTED), event.get('reason') or None,
                        stamp)
            self.end_wall = time.monotonic()

    def _supervise(self) -> None:
        if self.done:
            return
        if self.end is not None:
            status, reason, stamp = self.end
            now = time.monotonic()
            quiet = now - self.options['quiet_s']
            # drained once the last sample of the run has arrived on every data topic
            # whose publisher is still sending
            drained = all(self.latest_stamp_ns.get(t, -1) >= stamp
                          or self.last_wall.get(t, 0.0) < quiet
                          for t in DRAIN_TOPICS if t in self.received)
            limit = self.options['drain_s' if status != STATUS_ABORTED else 'abort_drain_s']
            if drained or now - self.end_wall > limit:
                self.close(status, reason, stamp)
            return
        parent = self.options['parent_pid']
        if parent and not _alive(parent):
            self.close(STATUS_ABORTED, 'the sequencer process disappeared', None)

    def close(self, status: str, reason: str | None, stamp_ns: int | None) -> None:
        if self.done:
            return
        self.done = True
        if not self.recorder.closed:
            started = time.monotonic()
            self._write_pending()
            self.recorder.close(status, reason, stamp_ns=stamp_ns)
            after = f'{started - self.end_wall:.2f} s after run_end, ' if self.end else ''
            self.get_logger().info(
                f'bag closed ({status}): {after}closing took {time.monotonic() - started:.2f} s'
                f', {self.written} messages, {self.dropped_after_end} past the end dropped')


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run sea_bag bag_recorder`` (started by the sequencer)."""
    if wants_help(args):
        sys.stdout.write(node_help('sea_bag', 'bag_recorder', __doc__, NODE_SCHEMA))
        return 0
    return run_node_own_signals(
        RecorderNode, _record, args,
        on_exit=lambda node: node.close(STATUS_ABORTED, 'recorder stopped', None))


READY_WAIT_S = 10.0
"""Longest wall time the recorder waits for the bench and the sequencer before it
reports ready (then it says what is missing), s."""
READY_GRACE_S = 1.0
"""Once the required data is in, how long it still waits for the other discovered
streams (some are silent until the plan starts: ``/sea/raw/command`` and ``/clock`` of
a realtime bench whose controller starts silent), s."""


def _not_ready(node: RecorderNode) -> tuple[list[str], list[str]]:
    """What the recorder still waits for: (required, other); both empty: ready.

    Required:

    * data on the spring torque, and on every ``expect_topics`` entry: the sequencer
      names the bench nodes' descriptions it has received, so the recorder has
      discovered the same nodes (a node discovered late is otherwise not waited for,
      and its first data is missing from the bag; its latched description, stamped
      with the time it arrived, would postdate the plan start);
    * under a sequencer (``parent_pid``), its publishers known *here*: the sequencer
      can see our subscriptions matched before we have discovered its writers (DDS
      discovery is not symmetric: seconds apart, measured), and what it sends
      meanwhile is lost to a volatile subscription and reaches a transient-local one
      only once matched: the plan's events and inputs.

    Other: data on every discovered stream that only bench nodes publish (a
    discovered publisher is not yet a matched one), waited for :data:`READY_GRACE_S`
    at most. The sequencer's own inputs flow only once the plan starts, so topics it
    publishes are not waited for.
    """
    def nodes(topic: str) -> set[tuple[str, str]]:
        return {(i.node_namespace, i.node_name)
                for i in node.get_publishers_info_by_topic(topic)}

    expected = {contract.TOPIC_SPRING_WRENCH,
                *filter(None, node.options['expect_topics'].split(','))}
    required = [f'data on {t}' for t in sorted(expected) if t not in node.received]
    sequencer = nodes(contract.TOPIC_EXPERIMENT_EVENT)
    if node.options['parent_pid'] and not sequencer:
        required.append('the sequencer\'s events')
    other = []
    for topic in (*RECORDED, *LATCHED):
        if topic in expected or topic in node.received or topic == contract.TOPIC_DIAGNOSTICS:
            continue
        publishers = nodes(topic)
        if publishers and not publishers & sequencer:
            other.append(f'data on {topic}')
    return required, other


def _record(node: RecorderNode, executor: Executor, stop: list[str]) -> int:
    """Spin the recorder until its run ends or a signal stops it (closing the bag)."""
    import rclpy

    # ready once the required data is in (and the other streams, or READY_GRACE_S
    # after it), at most READY_WAIT_S
    started = time.monotonic()
    required, other = _not_ready(node)
    required_in = None if required else started
    while (required or other) and not stop:
        now = time.monotonic()
        if now - started > READY_WAIT_S or (required_in and now - required_in > READY_GRACE_S):
            break
        executor.spin_once(timeout_sec=0.02)
        required, other = _not_ready(node)
        if required_in is None and not required:
            required_in = time.monotonic()
    if required and not stop:
        node.get_logger().warn(f'recording without {"; ".join(required)} after '
                               f'{READY_WAIT_S:g} s: what they send before they are '
                               'matched is not in the bag')
    print(json.dumps({'bag': str(node.recorder.path), 'ready': True}), flush=True)
    node.ready = True
    while rclpy.ok() and not node.done:
        executor.spin_once(timeout_sec=0.05)
        if stop and not node.done:
            # an end event may already be waiting: prefer its status
            node._supervise()
            node.close(STATUS_ABORTED, f'recorder interrupted by {stop[0]}', None)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
