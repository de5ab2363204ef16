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
  ``{"bag": PATH, "ready": true}`` on stdout once its subscriptions are up;
* ``segment`` and ``plan_start`` events from the sequencer are written as bag
  events; ``plan_start`` also puts ``plan_start_ns`` and the controller
  configuration in force at the plan start into the metadata (the metadata
  file was written before the sequencer configured the controller);
* ``run_end`` (``status``, ``reason``) closes the bag with that status once the
  data up to the end stamp has arrived (or after ``drain_s``), then the process
  exits (``late_inputs`` and ``duration_s`` go into the metadata);
* SIGINT/SIGTERM, or the sequencer process disappearing, closes the bag as
  aborted with the reason: nothing recorded is lost.
"""

from __future__ import annotations

import json
import os
import signal
import struct
import sys
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import String

from sea_bag import STORAGES, BagRecorder
from sea_bag.recorded_topics import LATCHED, RECORDED
from sea_bag.run_metadata import (
    EVENT_PLAN_START,
    EVENT_RUN_END,
    EVENT_SEGMENT,
    STATUS_ABORTED,
)
from sea_msgs_py import contract
from sea_msgs_py.node import EVENTS_QOS, builtin, init_rclpy
from sea_msgs_py.params import ParamSchema, ParamSpec

NODE_SCHEMA = ParamSchema([
    ParamSpec('bag_dir', 'bags', 'directory for the bag'),
    ParamSpec('experiment', 'run', 'experiment name (part of the bag name)'),
    ParamSpec('storage', 'mcap', 'bag storage: mcap (zstd-compressed chunks), '
              'mcap_uncompressed or sqlite3', choices=tuple(STORAGES)),
    ParamSpec('metadata_file', '', 'JSON file with the run metadata'),
    ParamSpec('parent_pid', 0, 'close the bag as aborted if this process disappears',
              lower=0),
    ParamSpec('drain_s', 60.0, 'longest wall time to wait for the data of the run after '
              'run_end (a loaded machine can leave seconds of messages queued), s',
              lower=0.0),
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
            start_ns=max(0, self.get_clock().now().nanoseconds))
        self.done = False
        self.end: tuple[str, str | None, int] | None = None
        self.end_wall = 0.0
        self.last_stamp_ns = 0
        self.received: set[str] = set()
        self.latest_stamp_ns: dict[str, int] = {}
        deep = QoSProfile(depth=contract.QOS_DEPTH_RECORDER)  # reliable, volatile
        for topic, msg_type in RECORDED.items():
            self.create_subscription(msg_type, topic, self._writer(topic), deep, raw=True)
        for topic in LATCHED:
            self.create_subscription(String, topic, self._writer(topic), EVENTS_QOS, raw=True)
        self.create_subscription(String, contract.TOPIC_EXPERIMENT_EVENT, self._on_event,
                                 EVENTS_QOS)
        self.create_timer(0.1, self._supervise)

    def _now_ns(self) -> int:
        return max(0, self.get_clock().now().nanoseconds)

    def _writer(self, topic: str):
        recorder = self.recorder

        stamped = topic in STAMPED
        latest = self.latest_stamp_ns

        def callback(data: bytes) -> None:
            if not recorder.closed:
                recorder.write_cdr(topic, self._now_ns(), data)
                self.received.add(topic)
                if stamped:  # header.stamp follows the 4-byte CDR encapsulation
                    sec, nsec = _STAMP.unpack_from(data, 4)
                    latest[topic] = sec * 1_000_000_000 + nsec
        return callback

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
            # drained once the last sample of the run has arrived on the data topics
            drained = all(self.latest_stamp_ns.get(t, -1) >= stamp for t in DRAIN_TOPICS
                          if t in self.received)
            if drained or time.monotonic() - self.end_wall > self.options['drain_s']:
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
            self.recorder.close(status, reason, stamp_ns=stamp_ns)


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
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    try:  # a missing or broken --params-file: one line, exit 2
        init_rclpy(args, signal_handler_options=SignalHandlerOptions.NO)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr, flush=True)
        return 2
    stop: list[str] = []
    signal.signal(signal.SIGINT, lambda *_: stop.append('SIGINT (Ctrl-C)'))
    signal.signal(signal.SIGTERM, lambda *_: stop.append('SIGTERM'))
    node = None
    try:
        try:
            node = RecorderNode()
        except ValueError as exc:
            print(f'error: {exc}', file=sys.stderr, flush=True)
            return 2
        # ready once data flows on every streamed topic that has a publisher (a
        # discovered publisher is not yet a matched one); at most 5 s
        end = time.monotonic() + 5.0
        while time.monotonic() < end and not stop:
            rclpy.spin_once(node, timeout_sec=0.02)
            live = {t for t in RECORDED if t != contract.TOPIC_DIAGNOSTICS
                    and node.count_publishers(t) > 0}
            if contract.TOPIC_SPRING_WRENCH in live and live <= node.received:
                break
        print(json.dumps({'bag': str(node.recorder.path), 'ready': True}), flush=True)
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.05)
            if stop and not node.done:
                # an end event may already be waiting: prefer its status
                node._supervise()
                node.close(STATUS_ABORTED, f'recorder interrupted by {stop[0]}', None)
        return 0
    finally:
        if node is not None:
            node.close(STATUS_ABORTED, 'recorder stopped', None)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == '__main__':
    raise SystemExit(main())
