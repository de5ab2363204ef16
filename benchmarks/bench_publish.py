"""Cost of one control period's publications: message objects against CDR bytes.

Every control period the bench publishes eleven messages on the control path: the
plant's ``/clock`` (lockstep), raw sample and truth; the driver's six contract topics and
its raw command; the controller's motor command.  rclpy converts a message object field
by field to C and serialises it on each ``publish``; the nodes instead hand it the bytes
that :mod:`sea_msgs_py.cdr` packs (``Publisher.publish`` takes bytes as they are).  This
times both ways in one process, each on its own publishers with one subscriber each in the
same process (so the DDS write is included, as in the graph), for the same values, the
rounds of the two ways alternating:

* ``objects``: the message built once and reused, its stamp and values set, then
  published, as the nodes did before;
* ``bytes``: the values packed into CDR and the bytes published, as the nodes do now.

Figures are the best of ``--repeats`` rounds of ``--periods`` periods each, in µs per
period and per node.  The last line is the headline: the saving per period across the
graph, and the ratio of the two.

Run (after ``source scripts/env.sh``): ``python benchmarks/bench_publish.py``
"""

from __future__ import annotations

import argparse
import os
import time
from array import array
from collections.abc import Callable

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from sea_msgs_py import cdr, contract, messages
from sea_msgs_py.node import CONTROL_QOS

_ZERO3 = (0.0, 0.0, 0.0)
_MOTOR = (contract.JOINT_MOTOR,)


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
    joint, wrench, fluid = (cdr.encode_joint_state, cdr.encode_wrench_stamped,
                            cdr.encode_fluid_pressure)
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
            pubs['spring'].publish(wrench(stamp, _ZERO3, (0.0, 0.0, x), contract.FRAME_SPRING))
            pubs['load_cell'].publish(wrench(stamp, (0.0, x, 0.0), (0.0, 0.0, x),
                                             contract.FRAME_LOAD_CELL))
            pubs['pa'].publish(fluid(stamp, x, 0.0, 'line_a'))
            pubs['pb'].publish(fluid(stamp, x, 0.0, 'line_b'))
            pubs['current'].publish(joint(stamp, _MOTOR, (), (), (x,)))
            pubs['command'].publish(joint(stamp, contract.RAW_COMMAND_RECORD_CHANNELS,
                                          (x, 1.0, 0.0)))
        return period

    def period(stamp: int, x: float) -> None:
        pubs['motor'].publish(joint(stamp, _MOTOR, (), (), (x,)))
    return period


TOPICS = {
    'plant': {'clock': Clock, 'raw': JointState, 'truth': JointState},
    'driver': {'joint': JointState, 'spring': WrenchStamped, 'load_cell': WrenchStamped,
               'pa': FluidPressure, 'pb': FluidPressure, 'current': JointState,
               'command': JointState},
    'controller': {'motor': JointState},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--periods', type=int, default=5000, help='periods per round')
    ap.add_argument('--repeats', type=int, default=5, help='rounds; the best is kept')
    args = ap.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', str(60 + os.getpid() % 40))
    rclpy.init()
    node = Node('bench_publish')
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
        time.sleep(0.5)  # let the subscriptions match
        best = {key: float('inf') for key in periods}
        for _ in range(args.repeats):  # the two ways alternate: the machine's drift hits both
            for key, period in periods.items():
                t0 = time.perf_counter()
                for k in range(args.periods):
                    period(k * 1_000_000, 0.001 * k)
                best[key] = min(best[key], (time.perf_counter() - t0) / args.periods)
        total = {w: sum(best[(w, n)] for n in TOPICS) for w in ('objects', 'bytes')}
        for name, topics in TOPICS.items():
            print(f'{name:10s} ({len(topics)} messages): objects '
                  f'{best[("objects", name)] * 1e6:6.1f} µs/period, bytes '
                  f'{best[("bytes", name)] * 1e6:6.1f} µs/period')
        print(f'graph: {total["objects"] * 1e6:.1f} µs/period as objects, '
              f'{total["bytes"] * 1e6:.1f} µs/period as bytes: '
              f'{(total["objects"] - total["bytes"]) * 1e6:.1f} µs saved per period, '
              f'{total["objects"] / total["bytes"]:.2f} x')
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == '__main__':
    main()
