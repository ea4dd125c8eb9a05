"""
quad_bag_play: selection and timing (no ROS), and replay into live nodes (fresh ROS domain).

The equivalence test feeds a bsmc_controller process with the odometry and reference of a
recorded graph run (open loop) and compares its rotor commands, stamp for stamp, with the
ones the controller of the original run published.
"""

import os
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from quad_sim.apps import bag_play
from quad_sim.bag import BagReader, BagWriter
from quad_sim.cdr import joint_velocity, stamp_ns
from quad_sim.ros_common import DATA_QOS
from recorded_run import fresh_domain, recorded_run, stop

PLAY = [sys.executable, '-m', 'quad_sim.apps.bag_play']


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory):
    """The shared recorded graph run."""
    return recorded_run(tmp_path_factory)


def _env(domain):
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    return env


class Listener:
    """A node in a private context (given domain) collecting messages by topic."""

    def __init__(self, domain, topics):
        """Subscribe {topic: type} with the data QoS."""
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node('listener', context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.got = {t: [] for t in topics}
        self.subs = [self.node.create_subscription(
            cls, t, lambda m, t=t: self.got[t].append((time.monotonic(), m)), DATA_QOS)
            for t, cls in topics.items()]

    def spin_until(self, cond, timeout):
        """Spin in bounded steps until cond() or the timeout; return cond()."""
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.05)
        return cond()

    def close(self):
        """Destroy the node and the context."""
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


# --------------------------------------------------------------------------- no ROS
def test_selection_qos_and_schedule():
    """Default selection leaves out /clock and /parameter_events; --clock adds the bag's
    /clock or makes one; QoS follows the recorded offers; the schedule honours start,
    duration and rate; clock ticks cover the span."""
    topics = ['/odom', '/reference', '/clock', '/parameter_events']
    assert bag_play.select_topics(topics, None, False) == (['/odom', '/reference'], False)
    assert bag_play.select_topics(topics, ['odom'], True) == (['/odom', '/clock'], False)
    assert bag_play.select_topics(['/odom'], None, True) == (['/odom'], True)
    with pytest.raises(bag_play.UsageError, match='not in the bag'):
        bag_play.select_topics(topics, ['/nope'], False)
    latched = '- history: 1\n  depth: 100\n  reliability: 1\n  durability: 1\n'
    keep_all = '- history: 2\n  depth: 10\n  reliability: 1\n  durability: 2\n'
    assert bag_play.qos_of('/reference', latched) == (True, True, False, 100)
    assert bag_play.qos_of('/odom', keep_all) == (True, False, True, 10)
    assert bag_play.qos_of('/reference', '') == (True, True, False, 100)
    msgs = [('/odom', 10_000 + k * 1_000_000, b'') for k in range(10)]
    sched = list(bag_play.schedule(msgs, 10_000, 2.0, start_ns=2_000_000,
                                   duration_ns=5_000_000))
    assert [m[2] for m in sched] == [10_000 + k * 1_000_000 for k in range(2, 7)]
    assert [m[0] for m in sched] == pytest.approx([k * 0.5e-3 for k in range(5)])
    ticks = bag_play.clock_ticks(0, 50_000_000, 0.5, 100.0)
    assert [t for _, t in ticks] == [0, 10_000_000, 20_000_000, 30_000_000, 40_000_000,
                                     50_000_000]
    assert ticks[-1][0] == pytest.approx(0.1)


def test_recorded_qos_reads_back_with_rosbags_and_quad_bag_play(run_bag):
    """The recorder stores each topic's offered QoS as quad_sim.bag.qos_profile_yaml writes
    it (rosbag2's names): rosbags parses it, and quad_bag_play's qos_of (on what BagReader
    gives) gets the recorded profile back: reference and reference_path reliable,
    transient-local, keep-last 100; the data topics reliable, volatile, keep-all."""
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability
    from rosbags.rosbag2 import Reader
    with Reader(run_bag) as reader:
        offered = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    ours = BagReader(str(run_bag)).topic_metadata
    for topic in ('/reference', '/reference_path', '/odom', '/rotor_cmd', '/controller_state',
                  '/clock', '/parameter_events'):
        latched = topic in ('/reference', '/reference_path')
        (qos,) = offered[topic]
        assert qos.reliability == QosReliability.RELIABLE, topic
        assert qos.durability == (QosDurability.TRANSIENT_LOCAL if latched
                                  else QosDurability.VOLATILE), topic
        assert qos.history == (QosHistory.KEEP_LAST if latched else QosHistory.KEEP_ALL), topic
        assert qos.depth == 100 or not latched, topic   # keep-all: the depth is unused
        assert bag_play.qos_of(topic, ours[topic]['offered_qos_profiles']) == (
            True, latched, not latched, qos.depth), topic


@pytest.mark.parametrize('argv, text', [
    (['/no/such/bag'], 'no such bag'),
    (['BAG', '--topics', '/nope'], 'not in the bag'),
    (['BAG', '--rate', '0'], '--rate'),
    (['BAG', '--start', '99'], 'beyond the end'),
])
def test_bad_input_exit_2(run_bag, argv, text):
    """Bad input: exit 2 and one line, before anything touches ROS."""
    argv = [str(run_bag) if a == 'BAG' else a for a in argv]
    res = subprocess.run(PLAY + argv, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert text in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert 'Traceback' not in res.stderr


# --------------------------------------------------------------------------- replay
def _recorded_commands(bag):
    out = {}
    for _, _, data in BagReader(bag).messages(['/rotor_cmd']):
        t, v = joint_velocity(data)
        out[t] = v
    return out


def test_replay_reproduces_rotor_commands(run_bag, tmp_path):
    """Given the odometry and reference of a graph run replayed (with /clock) into a fresh
    domain, when a new bsmc_controller process with the run's parameters answers them,
    then its rotor commands equal the original run's, stamp for stamp, to 1e-9."""
    domain = fresh_domain()
    env = _env(domain)
    log = open(tmp_path / 'controller.log', 'w')
    ctrl = subprocess.Popen([sys.executable, '-m', 'quad_bsmc.nodes.controller', '--ros-args',
                             '--params-file', str(run_bag / 'run_params.yaml')],
                            env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    lis = Listener(domain, {'rotor_cmd': JointState})
    player = None
    try:
        assert lis.spin_until(lambda: lis.subs[0].get_publisher_count() >= 1, 60.0)
        player = subprocess.Popen(PLAY + [str(run_bag), '--topics', '/odom', '/reference',
                                          '--clock', '--wait-subscribers', '20', '--quiet'],
                                  env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True, start_new_session=True)
        expect = _recorded_commands(run_bag)
        got = lis.got['rotor_cmd']
        lis.spin_until(lambda: len(got) >= len(expect) or player.poll() not in (None, 0),
                       90.0)
        _, perr = player.communicate(timeout=30)
        assert player.returncode == 0, perr
    finally:
        if player is not None:
            stop(player)
        stop(ctrl)
        lis.close()
        log.close()
    replay = {stamp_ns(m.header.stamp): np.array(m.velocity) for _, m in got}
    assert sorted(replay) == sorted(expect), (len(replay), len(expect))
    worst = max(float(np.max(np.abs(replay[t] - expect[t]))) for t in expect)
    assert worst <= 1e-9


def test_start_duration_rate_clock_and_loop(run_bag, tmp_path):
    """--start 0.5 --duration 0.2 --rate 2 --clock plays exactly the odometry of
    [0.5, 0.7) s of the bag and its own /clock, paced (about 0.1 s of wall time); a bag
    without /clock gets one made from its log times; --loop plays again until Ctrl-C, which
    ends the player with exit 0."""
    domain = fresh_domain()
    env = _env(domain)
    lis = Listener(domain, {'/odom': Odometry, '/clock': Clock})
    try:
        res = subprocess.run(PLAY + [str(run_bag), '--topics', 'odom', '--start', '0.5',
                                     '--duration', '0.2', '--rate', '2', '--clock',
                                     '--wait-subscribers', '20', '--quiet'],
                             env=env, capture_output=True, text=True, timeout=90)
        assert res.returncode == 0, res.stderr
        odom, clock = lis.got['/odom'], lis.got['/clock']
        assert lis.spin_until(lambda: len(odom) >= 200 and len(clock) >= 200, 10.0)
        stamps = [stamp_ns(m.header.stamp) for _, m in odom]
        assert stamps == [500_000_000 + k * 1_000_000 for k in range(200)]
        assert [stamp_ns(m.clock) for _, m in clock] == stamps
        # 198 steps of 1 ms at rate 2 after the first (handshake) message: 0.099 s of wall
        # time. Receive times bunch up when the machine is loaded (a full test run), so the
        # bound only separates pacing from 'as fast as possible' (~2 ms for 200 messages)
        assert odom[-1][0] - odom[1][0] >= 0.2 * 0.198 / 2
        # a short bag without /clock, looped, with a /clock made at 100 Hz of bag time
        small = tmp_path / 'small'
        with BagWriter(str(small)) as w:
            cid = w.add_topic('/odom', 'nav_msgs/msg/Odometry')
            for _, t, data in BagReader(run_bag).messages(['/odom']):
                if t < 50_000_000:
                    w.write(cid, t, data)
        odom.clear()
        clock.clear()
        player = subprocess.Popen(PLAY + [str(small), '--clock', '--loop',
                                          '--wait-subscribers', '20', '--quiet'],
                                  env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True, start_new_session=True)
        try:
            assert lis.spin_until(lambda: len(odom) >= 120, 60.0)
        finally:
            rc = stop(player)
        assert rc == 0, player.stderr.read()
        stamps = [stamp_ns(m.header.stamp) for _, m in odom]
        assert stamps[:100] == [k * 1_000_000 for k in range(50)] * 2
        ticks = [stamp_ns(m.clock) for _, m in clock]
        assert ticks[:6] == [0, 10_000_000, 20_000_000, 30_000_000, 40_000_000, 49_000_000]
    finally:
        lis.close()


def test_by_default_a_subscriber_started_first_gets_the_whole_span(run_bag):
    """No waiting flag: quad_bag_play waits for the subscriber (default --wait-subscribers
    10 s) and its acknowledgement of the first messages, so a listener started first gets
    every odometry message of [0.5, 0.8) s (without it one got 7,439 of 8,000)."""
    domain = fresh_domain()
    lis = Listener(domain, {'/odom': Odometry})
    try:
        res = subprocess.run(PLAY + [str(run_bag), '--topics', 'odom', '--start', '0.5',
                                     '--duration', '0.3', '--quiet'],
                             env=_env(domain), capture_output=True, text=True, timeout=90)
        assert res.returncode == 0, res.stderr
        odom = lis.got['/odom']
        assert lis.spin_until(lambda: len(odom) >= 300, 10.0)
        assert [stamp_ns(m.header.stamp) for _, m in odom] == [
            500_000_000 + k * 1_000_000 for k in range(300)]
    finally:
        lis.close()


def test_no_wait_plays_at_once_and_a_missing_subscriber_is_named(run_bag):
    """--no-wait into an empty domain ends well within the default wait; without it (1 s) the
    topic without a subscriber is named; --no-wait with --wait-subscribers is bad usage."""
    env = _env(fresh_domain())
    t0 = time.monotonic()
    res = subprocess.run(PLAY + [str(run_bag), '--topics', 'odom', '--duration', '0.1',
                                 '--no-wait'], env=env, capture_output=True, text=True,
                         timeout=90)
    assert res.returncode == 0, res.stderr
    assert time.monotonic() - t0 < bag_play.DEFAULT_WAIT and 'no subscriber' not in res.stderr
    assert 'published 100 messages in 1 pass' in res.stderr
    res = subprocess.run(PLAY + [str(run_bag), '--topics', 'odom', '--duration', '0.1',
                                 '--wait-subscribers', '1'], env=env, capture_output=True,
                         text=True, timeout=90)
    assert res.returncode == 0, res.stderr
    assert 'quad_bag_play: no subscriber after 1 s on /odom; playing anyway\n' in res.stderr
    res = subprocess.run(PLAY + [str(run_bag), '--no-wait', '--wait-subscribers', '1'],
                         env=env, capture_output=True, text=True, timeout=90)
    assert res.returncode == 2 and res.stderr == (
        'quad_bag_play: --no-wait and --wait-subscribers exclude each other (see --help)\n')


def test_a_late_start_reads_no_chunk_before_it(run_bag, monkeypatch):
    """messages(start_ns=...) yields exactly the messages from that log time on, and does not
    read the chunks that end before it (so --start never delays the first message)."""
    reader = BagReader(run_bag)
    loaded = []
    real = reader._load_segment
    monkeypatch.setattr(reader, '_load_segment',
                        lambda *a: loaded.append(a[2]) or real(*a))
    every = list(reader.messages(['/odom']))
    n_all = len(loaded)
    loaded.clear()
    begin = reader.start_ns + reader.duration_ns - 300_000_000   # the last 0.3 s
    late = list(reader.messages(['/odom'], start_ns=begin))
    assert late == [m for m in every if m[1] >= begin]
    assert [m[1] for m in late] == list(range(begin, reader.end_ns + 1, 1_000_000))
    assert all(seg.end >= begin for seg in loaded) and len(loaded) < n_all, (loaded, n_all)
