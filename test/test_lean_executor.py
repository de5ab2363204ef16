"""The nodes' default executor (``LeanExecutor``) delivers what rclpy's own would.

Every message in order, timers, a service answered to a client's future, a coroutine
callback, and an entity created while it spins (its wait set is planned again).
"""

from __future__ import annotations

import time

import pytest
import rclpy
from rclpy.node import Node
from std_msgs.msg import Int64
from std_srvs.srv import Trigger

from sea_msgs_py.node import CONTROL_QOS, LeanExecutor


@pytest.fixture
def nodes():
    rclpy.init()
    a, b = Node('lean_executor_a'), Node('lean_executor_b')
    executor = LeanExecutor()
    executor.add_node(a)
    executor.add_node(b)
    yield a, b, executor
    executor.shutdown()
    a.destroy_node()
    b.destroy_node()
    rclpy.shutdown()


def _spin_until(executor: LeanExecutor, done, timeout_s: float = 20.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not done():
        executor.spin_once(timeout_sec=0.05)
    return done()


def test_messages_timers_services_and_late_entities(nodes):
    a, b, executor = nodes
    received: list[int] = []
    coroutine_received: list[int] = []
    late_received: list[int] = []
    ticks: list[float] = []

    async def on_coroutine(msg: Int64) -> None:
        coroutine_received.append(msg.data)

    pub = a.create_publisher(Int64, '/lean_executor/data', CONTROL_QOS)
    b.create_subscription(Int64, '/lean_executor/data', lambda m: received.append(m.data),
                          CONTROL_QOS)
    b.create_subscription(Int64, '/lean_executor/data', on_coroutine, CONTROL_QOS)
    a.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    b.create_service(Trigger, '/lean_executor/trigger',
                     lambda req, resp: setattr(resp, 'success', True) or resp)
    client = a.create_client(Trigger, '/lean_executor/trigger')
    assert _spin_until(executor, lambda: pub.get_subscription_count() == 2
                       and client.service_is_ready())

    for k in range(300):
        pub.publish(Int64(data=k))
    assert _spin_until(executor, lambda: len(received) == 300
                       and len(coroutine_received) == 300)
    assert received == list(range(300))
    assert sorted(coroutine_received) == list(range(300))

    future = client.call_async(Trigger.Request())
    assert _spin_until(executor, future.done)
    assert future.result().success

    # a subscription created while the executor runs is waited on from then on
    b.create_subscription(Int64, '/lean_executor/data', lambda m: late_received.append(m.data),
                          CONTROL_QOS)
    assert _spin_until(executor, lambda: pub.get_subscription_count() == 3)
    pub.publish(Int64(data=1000))
    assert _spin_until(executor, lambda: late_received == [1000])

    # the 10 ms timer kept firing throughout (about 100 per second of spinning)
    first = len(ticks)
    t0 = time.monotonic()
    _spin_until(executor, lambda: time.monotonic() - t0 > 0.5)
    assert len(ticks) - first >= 10


def test_a_qos_event_reaches_its_handler():
    """The QoS-event handlers stay out of the hot wait; their own pass still serves them:
    a reliable subscription to a best-effort publisher gets its incompatible-QoS event."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    try:
        node = Node('lean_executor_events')
        executor = LeanExecutor(generic_period_s=0.05)
        executor.add_node(node)
        events = []
        node.create_subscription(
            Int64, '/lean_executor/qos', lambda m: None,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE),
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=events.append))
        node.create_publisher(Int64, '/lean_executor/qos',
                              QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        assert _spin_until(executor, lambda: events, timeout_s=10.0)
        assert events[0].total_count >= 1
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown()
