"""Cost of one control period's messages: message objects against CDR bytes.

Every control period the bench publishes eleven messages on the control path (the
plant's ``/clock`` in lockstep, raw sample and truth; the driver's six contract topics
and its raw command; the controller's motor command) and takes five (the driver the raw
sample and the motor command, the plant the raw command, the controller the fed-back
torque and the reference).  rclpy converts a message object field by field to C and
serialises it on each ``publish``, and builds a message object on each take; the nodes
instead publish the bytes :mod:`sea_msgs_py.cdr` packs and take their inputs as bytes
(raw subscriptions) that it reads, falling back to the full message for any other
layout.  This times both ways in one process, each topic with one subscriber in the same
process (so the DDS write and read are included, as in the graph), for the same values,
the rounds of the two ways alternating:

* ``objects``: published from a reused message object whose stamp and values are set
  (as the nodes did before); taken as a message object and read;
* ``bytes``: packed and published as bytes; taken as bytes and decoded (what the nodes
  do now).

Figures are the best of ``--repeats`` rounds, in µs per period and per node.  The last
line is the headline: the saving per period across the graph, and the ratio.

Run (after ``source scripts/env.sh``): ``python benchmarks/bench_messages.py``
"""

from __future__ import annotations

import argparse
import os
import time
from array import array
from collections.abc import Callable
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from sea_msgs_py import cdr, contract, messages
from sea_msgs_py.node import CONTROL_QOS, read_wrench


def _object_period(pubs: dict, node: str) -> Callable[[int, float], None]:
    """One period of ``node``'s publications from reused message objects."""
    stamp_obj = Time()
    if node == 'plant':
        clock = messages.make_clock(0)
        clock.clock = stamp_obj
        raw = messages.make_joint_state(0, contract.RAW_SENSOR_CHANNELS)
        truth = messages.make_joint_state(0, contract.PLANT_TRUTH_NAMES)
        raw.header.stamp = truth.header.stamp = stamp_obj
        n_raw, n_truth = len(contract.RAW_SENSOR_CHANNELS), len(contract.PLANT_TRUTH_NAMES)

        def period(stamp: int, x: float) -> None:
            stamp_obj.sec, stamp_obj.nanosec = divmod(stamp, messages.NS_PER_S)
            pubs['clock'].publish(clock)
            raw.position = array('d', (x,) * n_raw)
            pubs['raw'].publish(raw)
            truth.position = array('d', (x,) * n_truth)
            pubs['truth'].publish(truth)
        return period
    if node == 'driver':
        joint = messages.make_joint_state(0, contract.JOINT_NAMES)
        spring = messages.make_torque(0, 0.0, contract.FRAME_SPRING)
        load_cell = messages.make_torque(0, 0.0, contract.FRAME_LOAD_CELL)
        pa = messages.make_pressure(0, 0.0, 'line_a')
        pb = messages.make_pressure(0, 0.0, 'line_b')
        current = messages.make_joint_state(0, [contract.JOINT_MOTOR])
        command = messages.make_joint_state(0, contract.RAW_COMMAND_RECORD_CHANNELS)
        for msg in (joint, spring, load_cell, pa, pb, current):
            msg.header.stamp = stamp_obj

        def period(stamp: int, x: float) -> None:
            stamp_obj.sec, stamp_obj.nanosec = divmod(stamp, messages.NS_PER_S)
            joint.position = array('d', (x, x, x))
            joint.velocity = array('d', (x, x, x))
            joint.effort = array('d', (x, x, x))
            pubs['joint'].publish(joint)
            spring.wrench.torque.z = x
            pubs['spring'].publish(spring)
            load_cell.wrench.torque.z = x
            load_cell.wrench.force.y = x
            pubs['load_cell'].publish(load_cell)
            pa.fluid_pressure = x
            pubs['pa'].publish(pa)
            pb.fluid_pressure = x
            pubs['pb'].publish(pb)
            current.effort = array('d', (x,))
            pubs['current'].publish(current)
            command.header.stamp = messages.time_msg(stamp)
            command.position = array('d', (x, 1.0, 0.0))
            pubs['command'].publish(command)
        return period
    motor = messages.make_motor_command(0, 0.0)

    def period(stamp: int, x: float) -> None:
        motor.header.stamp = messages.time_msg(stamp)
        motor.effort = array('d', (x,))
        pubs['motor'].publish(motor)
    return period


def _bytes_period(pubs: dict, node: str) -> Callable[[int, float], None]:
    """One period of ``node``'s publications as CDR bytes (what the nodes do)."""
    joint, torque, fluid = cdr.encode_joint_state, cdr.encode_torque, cdr.encode_fluid_pressure
    if node == 'plant':
        n_raw, n_truth = len(contract.RAW_SENSOR_CHANNELS), len(contract.PLANT_TRUTH_NAMES)

        def period(stamp: int, x: float) -> None:
            pubs['clock'].publish(cdr.encode_clock(stamp))
            pubs['raw'].publish(joint(stamp, contract.RAW_SENSOR_CHANNELS, (x,) * n_raw))
            pubs['truth'].publish(joint(stamp, contract.PLANT_TRUTH_NAMES, [x] * n_truth))
        return period
    if node == 'driver':
        def period(stamp: int, x: float) -> None:
            pubs['joint'].publish(joint(stamp, contract.JOINT_NAMES, (x, x, x), (x, x, x),
                                        (x, x, x)))
            pubs['spring'].publish(torque(stamp, x, contract.FRAME_SPRING))
            pubs['load_cell'].publish(torque(stamp, x, contract.FRAME_LOAD_CELL, (0.0, x, 0.0)))
            pubs['pa'].publish(fluid(stamp, x, 0.0, 'line_a'))
            pubs['pb'].publish(fluid(stamp, x, 0.0, 'line_b'))
            pubs['current'].publish(joint(stamp, (contract.JOINT_MOTOR,), (), (), (x,)))
            pubs['command'].publish(joint(stamp, contract.RAW_COMMAND_RECORD_CHANNELS,
                                          (x, 1.0, 0.0)))
        return period

    def period(stamp: int, x: float) -> None:
        pubs['motor'].publish(cdr.encode_motor_command(stamp, x))
    return period


TOPICS = {
    'plant': {'clock': Clock, 'raw': JointState, 'truth': JointState},
    'driver': {'joint': JointState, 'spring': WrenchStamped, 'load_cell': WrenchStamped,
               'pa': FluidPressure, 'pb': FluidPressure, 'current': JointState,
               'command': JointState},
    'controller': {'motor': JointState},
}


# the per-period inputs: (node, topic type, its bytes, read as bytes, read as object)
def _inputs() -> list[tuple[str, type, bytes, Callable, Callable]]:
    raw = cdr.encode_joint_state(5, contract.RAW_SENSOR_CHANNELS,
                                 [0.1] * len(contract.RAW_SENSOR_CHANNELS))
    motor = cdr.encode_motor_command(5, 0.2)
    command = cdr.encode_joint_state(5, contract.RAW_COMMAND_RECORD_CHANNELS, (1.0, 1.0, 0.0))
    spring = cdr.encode_torque(5, 3.0, contract.FRAME_SPRING)
    reference = cdr.encode_torque(5, 4.0)
    n_raw, n_cmd = len(contract.RAW_SENSOR_CHANNELS), len(contract.RAW_COMMAND_RECORD_CHANNELS)
    return [
        ('driver', JointState, raw,
         lambda d: cdr.decode_joint_state(d, contract.RAW_SENSOR_CHANNELS, n_raw),
         lambda m: (messages.stamp_ns(m.header.stamp), list(m.position))),
        ('driver', JointState, motor,
         cdr.decode_motor_command,
         lambda m: (messages.stamp_ns(m.header.stamp), messages.read_motor_command(m))),
        ('plant', JointState, command,
         lambda d: cdr.decode_joint_state(d, contract.RAW_COMMAND_RECORD_CHANNELS, n_cmd),
         lambda m: (messages.stamp_ns(m.header.stamp),
                    messages.read_raw(m, contract.RAW_COMMAND_CHANNELS))),
        ('controller', WrenchStamped, spring,
         lambda d: read_wrench(d, contract.FRAME_SPRING),
         lambda m: (messages.stamp_ns(m.header.stamp), messages.read_torque(m))),
        ('controller', WrenchStamped, reference,
         read_wrench,
         lambda m: (messages.stamp_ns(m.header.stamp), messages.read_torque(m))),
    ]


def _take_all(sub: Any, read: Callable) -> int:
    """Take and read every queued message of ``sub``; how many there were."""
    count = 0
    while True:
        with sub.handle:
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
        if taken is None:
            return count
        read(taken[0])
        count += 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--periods', type=int, default=5000, help='periods per round')
    ap.add_argument('--repeats', type=int, default=5, help='rounds; the best is kept')
    args = ap.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', str(60 + os.getpid() % 40))
    rclpy.init()
    node = Node('bench_messages')
    try:
        ways = (('objects', _object_period), ('bytes', _bytes_period))
        periods, keep = {}, []
        for way, make in ways:
            for name, topics in TOPICS.items():
                pubs = {t: node.create_publisher(kind, f'/bench/{way}/{name}/{t}',
                                                 CONTROL_QOS)
                        for t, kind in topics.items()}
                keep += [node.create_subscription(kind, f'/bench/{way}/{name}/{t}',
                                                  lambda _m: None, CONTROL_QOS)
                         for t, kind in topics.items()]
                periods[(way, name)] = make(pubs, name)
        # the inputs: one writer, a raw and an object subscription each, deep enough for
        # a round
        deep = QoSProfile(depth=args.periods, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST)
        inputs = []
        for k, (name, kind, data, read_bytes, read_object) in enumerate(_inputs()):
            topic = f'/bench/in/input_{k}'
            inputs.append((name, data, node.create_publisher(kind, topic, deep), {
                'bytes': (node.create_subscription(kind, topic, lambda _m: None, deep,
                                                   raw=True), read_bytes),
                'objects': (node.create_subscription(kind, topic, lambda _m: None, deep),
                            read_object)}))
        time.sleep(0.5)  # let the subscriptions match
        best = {key: float('inf') for key in periods}
        take = {(way, name): float('inf') for way in ('objects', 'bytes')
                for name in TOPICS}
        for _ in range(args.repeats):  # the two ways alternate: the machine's drift hits both
            for key, period in periods.items():
                t0 = time.perf_counter()
                for k in range(args.periods):
                    period(k * 1_000_000, 0.001 * k)
                best[key] = min(best[key], (time.perf_counter() - t0) / args.periods)
            spent = {key: 0.0 for key in take}
            for name, data, pub, subs in inputs:
                for _k in range(args.periods):
                    pub.publish(data)
                time.sleep(0.05)
                for way, (sub, read) in subs.items():
                    t0 = time.perf_counter()
                    n = _take_all(sub, read)
                    if n != args.periods:
                        raise SystemExit(f'took {n} of {args.periods} {name} inputs ({way})')
                    spent[(way, name)] += (time.perf_counter() - t0) / n
            for key, value in spent.items():
                take[key] = min(take[key], value)
        cost = {key: best[key] + take[key] for key in best}
        total = {w: sum(cost[(w, n)] for n in TOPICS) for w in ('objects', 'bytes')}
        for name, topics in TOPICS.items():
            n_in = sum(1 for i in inputs if i[0] == name)
            print(f'{name:10s} publish {len(topics)}: objects {best[("objects", name)] * 1e6:6.1f}'
                  f' / bytes {best[("bytes", name)] * 1e6:6.1f} µs; take {n_in}: objects '
                  f'{take[("objects", name)] * 1e6:5.1f} / bytes '
                  f'{take[("bytes", name)] * 1e6:5.1f} µs per period')
        print(f'graph: {total["objects"] * 1e6:.1f} µs/period as objects, '
              f'{total["bytes"] * 1e6:.1f} µs/period as bytes: '
              f'{(total["objects"] - total["bytes"]) * 1e6:.1f} µs saved per period, '
              f'{total["objects"] / total["bytes"]:.2f} x')
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == '__main__':
    main()
