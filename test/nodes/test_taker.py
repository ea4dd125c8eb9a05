"""ros_common.Taker and spin_taking in-process (a private context, bounded spins): a Taker
returns every message in order without a callback, its node's graph shows it, readiness
counts it, the executor does not dispatch it, and spin_taking serves services between bursts."""

import time

import rclpy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from quad_sim.cdr import stamp
from quad_sim.readiness import matches
from quad_sim.ros_common import DATA_QOS, make_executor, recent_qos, spin_taking, Taker


def _pair():
    """Return (context, taking node, publishing node)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    return ctx, rclpy.create_node('taking', context=ctx), rclpy.create_node('pub', context=ctx)


def _clock(k):
    m = Clock()
    m.clock.sec, m.clock.nanosec = divmod(k * 1_000_000, 10**9)
    return m


def _until(cond, timeout=10.0):
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        time.sleep(0.01)
    return cond()


def _close(ctx, *nodes_and_takers):
    for x in nodes_and_takers:
        if isinstance(x, Taker):
            x.destroy()
        else:
            x.destroy_node()
    rclpy.shutdown(context=ctx)


def test_taker_returns_every_message_in_order_without_the_executor():
    """500 /clock messages published keep-all come back from take() as the same bytes, in
    order; an executor holding the node runs no callback for them; the node's graph lists
    the subscription, readiness.matches() reports the publisher as its peer."""
    ctx, node, pub_node = _pair()
    taker = Taker(node, Clock, 'clock_t', DATA_QOS)
    pub = pub_node.create_publisher(Clock, 'clock_t', DATA_QOS)
    ex = make_executor(node)
    try:
        assert taker.topic_name == '/clock_t'
        assert _until(lambda: taker.get_publisher_count() == 1
                      and pub.get_subscription_count() == 1)
        subs = dict(node.get_subscriber_names_and_types_by_node('taking', '/'))
        assert subs['/clock_t'] == ['rosgraph_msgs/msg/Clock']
        assert _until(lambda: matches(node, [taker]).get('sub /clock_t') == ('pub',))
        assert 'sub /clock_t' not in matches(node)   # not in node.subscriptions
        sent = [serialize_message(_clock(k)) for k in range(500)]
        for data in sent:
            pub.publish(data)
        got = []
        end = time.monotonic() + 10.0
        while len(got) < len(sent) and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)   # nothing of the taker's is dispatched here
            got += taker.take()
        assert got == sent
        assert taker.take() == []
    finally:
        _close(ctx, taker, node, pub_node)


def test_keep_last_one_taker_holds_only_the_newest():
    """With recent_qos(1), a burst of 50 messages taken after they all arrived is one: the
    newest (what trajectory_generator's /clock needs)."""
    ctx, node, pub_node = _pair()
    taker = Taker(node, Clock, 'clock_k', recent_qos(1))
    pub = pub_node.create_publisher(Clock, 'clock_k', DATA_QOS)
    try:
        assert _until(lambda: taker.get_publisher_count() == 1)
        for k in range(50):
            pub.publish(_clock(k))
        got = []
        end = time.monotonic() + 10.0
        while not got and time.monotonic() < end:
            time.sleep(0.05)   # let all 50 arrive, then take once
            got = taker.take()
        assert [stamp(d) for d in got] == [49 * 1_000_000]
    finally:
        _close(ctx, taker, node, pub_node)


def test_spin_taking_takes_in_bursts_and_serves_services_at_once():
    """spin_taking calls take() once per period and, in between, serves a service request
    while it comes: a request sent in the first burst is answered before the second (the
    executor's events are not held back to the bursts) and well within the period."""
    from rcl_interfaces.srv import GetParameters
    ctx, node, client_node = _pair()
    served = []

    def serve(request, response):
        served.append(time.monotonic())
        return response
    node.create_service(GetParameters, 'probe', serve)
    client = client_node.create_client(GetParameters, '/probe')
    client_ex = make_executor(client_node)
    ex = make_executor(node)
    calls, futures = [], []
    period = 1.0

    class Stop:
        is_set = False

    def take():
        calls.append(time.monotonic())
        client_ex.spin_once(timeout_sec=0.0)
        if len(calls) == 1:
            futures.append(client.call_async(GetParameters.Request()))
            client_ex.spin_once(timeout_sec=0.0)
        if len(calls) == 2:
            Stop.is_set = True
    try:
        assert client.wait_for_service(timeout_sec=10.0)
        spin_taking(ex, Stop, take, period)
        assert len(calls) == 2 and len(served) == 1
        assert calls[1] - calls[0] >= period
        # served during the wait, not at the next burst: a loop that slept through the
        # period would serve it a whole period after the request
        assert served[0] - calls[0] < 0.9 * period
    finally:
        _close(ctx, node, client_node)
