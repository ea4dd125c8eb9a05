"""
One clock in every bag (quad_sim.log_time): a tool on the wall clock that sets parameters
during a run no longer stretches the bag to 57 years, and a bag whose log times run outside
its simulated span is refused in one line by the reader, quad_bag_play and quad_analyze.
"""

import os
import subprocess
import sys
import time

import pytest
import yaml

from quad_sim.bag import BagError, BagReader, BagWriter
from quad_sim.log_time import MAX_LEAD_NS

from test_faults_process import BRINGUP, domain, DT, START_TIMEOUT, STOP_TIMEOUT

BIN = os.path.dirname(sys.executable)
WALL = 1_797_589_177_506_000_000  # [ns] a wall-clock stamp of 2026
FLIGHT_S = 30.0  # [s] simulated: the tool acts within the first seconds of it


def _metadata(bag):
    with open(os.path.join(bag, 'metadata.yaml'), encoding='utf-8') as f:
        return yaml.safe_load(f)['rosbag2_bagfile_information']


def test_wall_clock_tool_setting_parameters_mid_run_keeps_the_bag_on_sim_time(tmp_path):
    """Given a lockstep circle under way, when a node on the wall clock (use_sim_time false)
    sets one of its parameters three times, then its /parameter_events are in the bag at the
    simulation time they arrived, metadata.yaml spans the flight, quad_analyze lists the
    changes inside it, and quad_bag_play --start beyond the flight is refused."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    dom = domain(12)
    env = dict(os.environ, ROS_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen([BRINGUP, '--scenario', 'circle', '--duration', str(FLIGHT_S),
                             '--bag-dir', str(tmp_path), '--bag-name', 'run', '--domain-id',
                             str(dom), '--quiet', '--json'], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    bag = str(tmp_path / 'run')
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=dom)
    try:
        node = rclpy.create_node('wall_clock_tool', context=ctx)
        node.declare_parameter('gain', 1.0)
        clocks = []
        node.create_subscription(Clock, '/clock', clocks.append, 10)
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        # events: the flight is under way (a /clock), the recorder listens to our events
        end = time.monotonic() + START_TIMEOUT
        while ((not clocks or node.count_subscribers('/parameter_events') < 1)
               and time.monotonic() < end and proc.poll() is None):
            executor.spin_once(timeout_sec=0.1)
        assert clocks and node.count_subscribers('/parameter_events') >= 1, proc.poll()
        for value in (2.0, 3.0, 4.0):
            assert node.set_parameters([Parameter('gain', value=value)])[0].successful
        # the event: the recorder has every change (a publisher destroyed before that would
        # lose what is not delivered yet)
        assert node._parameter_event_publisher.wait_for_all_acked(Duration(seconds=30))
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    out, err = proc.communicate(timeout=STOP_TIMEOUT + FLIGHT_S * 2)
    assert proc.returncode == 0, err[-2000:]
    info = _metadata(bag)
    n = int(round(FLIGHT_S / DT))
    assert info['starting_time']['nanoseconds_since_epoch'] == 0
    assert info['duration']['nanoseconds'] == (n - 1) * int(round(DT * 1e9))
    reader = BagReader(bag)
    assert reader.end_ns == (n - 1) * int(round(DT * 1e9))
    # the three changes, at simulation times inside the flight, in order
    res = subprocess.run([os.path.join(BIN, 'quad_analyze'), bag, '--json'], env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    import json
    m = json.loads(res.stdout[res.stdout.index('{'):])
    mine = [c for c in m['parameter_changes'] if c['node'] == '/wall_clock_tool']
    assert [c['value'] for c in mine] == [2.0, 3.0, 4.0]
    ts = [c['t'] for c in mine]
    assert ts == sorted(ts) and 0.0 <= ts[0] and ts[-1] <= (n - 1) * DT
    res = subprocess.run([os.path.join(BIN, 'quad_bag_play'), bag, '--start',
                          str(FLIGHT_S), '--topics', '/odom'], env=env, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2 and 'beyond the end' in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def _bag_with_a_wall_clock_message(path):
    """Write what the old recorder wrote: 1 s of /clock and /odom, and one
    /parameter_events logged at its wall-clock stamp."""
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    with BagWriter(str(path)) as w:
        c = w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        p = w.add_topic('/parameter_events', 'rcl_interfaces/msg/ParameterEvent')
        for k in range(1000):
            msg = Clock()
            msg.clock.nanosec = k * 1_000_000
            w.write(c, k * 1_000_000, serialize_message(msg))
        w.write(p, WALL, serialize_message(ParameterEvent(node='/tool')))
    return str(path)


@pytest.mark.bag_contract(skip='a bag with a wall-clock log time, on purpose')
def test_bag_outside_its_simulated_span_is_refused_in_one_line(tmp_path):
    bag = _bag_with_a_wall_clock_message(tmp_path / 'old')
    with pytest.raises(BagError) as exc:
        BagReader(bag)
    why = str(exc.value)
    assert why == (f'{bag}: log times run outside the simulated span: /parameter_events has '
                   'messages up to t = 1797589177.506 s, the last /clock is at t = 0.999 s '
                   '(written by a recorder that logged a stamp that was not simulation time)')
    # still readable on request (recovery, inspection)
    assert BagReader(bag, check_span=False).end_ns == WALL
    for tool, extra in (('quad_bag_play', ['--topics', '/clock']), ('quad_analyze', [])):
        res = subprocess.run([os.path.join(BIN, tool), bag, *extra], capture_output=True,
                             text=True, timeout=60)
        assert res.returncode == 2, (tool, res.stderr)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and 'outside the simulated span' in lines[0], (tool, lines)
        assert 'Traceback' not in res.stderr


@pytest.mark.bag_contract(skip='one of its bags runs 1 ns past the span, on purpose')
def test_reference_lead_is_inside_the_span(tmp_path):
    """A bag whose last message is MAX_LEAD_NS after its last /clock (a reference chunk) is
    read; one nanosecond more is refused."""
    from rosgraph_msgs.msg import Clock
    from rclpy.serialization import serialize_message
    for extra, ok in ((0, True), (1, False)):
        path = tmp_path / f'lead{extra}'
        with BagWriter(str(path)) as w:
            c = w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
            o = w.add_topic('/x', 'rosgraph_msgs/msg/Clock')
            w.write(c, 0, serialize_message(Clock()))
            w.write(o, MAX_LEAD_NS + extra, serialize_message(Clock()))
        if ok:
            assert BagReader(str(path)).end_ns == MAX_LEAD_NS
        else:
            with pytest.raises(BagError):
                BagReader(str(path))
