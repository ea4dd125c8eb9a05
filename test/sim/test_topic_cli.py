"""quad_topic list | echo | hz as processes, against a small publisher in this process (a ROS
domain of its own, discovery on localhost)."""

import os
import re
import subprocess
import sys
import threading

import pytest
import rclpy
import yaml
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

import domains
from quad_sim.apps import topic as topic_cli

NS = '/quad_topic_test'
RATE = 50.0   # [Hz] wall rate of the test publisher
STAMP_STEP_NS = 1_000_000   # the publisher's clock advances 1 ms per message


class Publisher:
    """A node publishing odom (volatile) and clock (stamped 1 ms apart) at RATE, and a
    latched odometry published once, spun in a thread."""

    def __init__(self, domain):
        """Start it in its own context on domain."""
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node('pub', namespace=NS, context=self.ctx)
        data = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.odom = self.node.create_publisher(Odometry, 'odom', data)
        self.clock = self.node.create_publisher(Clock, 'clock', data)
        once = self.node.create_publisher(Odometry, 'latched', latched)
        # a topic with a subscriber and no publisher
        self.node.create_subscription(Clock, 'no_publisher', lambda m: None, data)
        msg = Odometry()
        msg.header.frame_id = 'earlier'
        msg.pose.pose.position.z = 9.5
        once.publish(msg)
        self.k = 0
        self.node.create_timer(1.0 / RATE, self._tick)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while self.ctx.ok():
            try:
                self.ex.spin_once(timeout_sec=0.05)
            except Exception:   # the context shut down under the spin
                return

    def _tick(self):
        msg = Odometry()
        msg.header.stamp.sec, msg.header.stamp.nanosec = 7, 250_000_000
        msg.header.frame_id, msg.child_frame_id = 'odom', 'base_link'
        p = msg.pose.pose.position
        p.x, p.y, p.z = 1.5, -2.0, 3.25
        msg.twist.twist.angular.z = -0.125
        self.odom.publish(msg)
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(self.k * STAMP_STEP_NS, 1_000_000_000)
        self.clock.publish(c)
        self.k += 1

    def close(self):
        """Stop the thread and the context."""
        self.ex.shutdown(timeout_sec=1.0)
        rclpy.shutdown(context=self.ctx)
        self.thread.join(timeout=5.0)
        self.node.destroy_node()


@pytest.fixture(scope='module')
def publisher():
    """The publisher, and the environment of a quad_topic process that meets it."""
    domain = domains.take()
    pub = Publisher(domain)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    yield env
    pub.close()


def _quad_topic(env, *argv, timeout=60):
    exe = os.path.join(os.path.dirname(sys.executable), 'quad_topic')
    return subprocess.run([exe, *argv], env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_list_names_and_types(publisher):
    """list: one line per topic, name and type; the publisher's three topics are there."""
    res = _quad_topic(publisher, 'list', '--timeout', '10')
    assert res.returncode == 0, res.stderr
    got = dict(re.split(r'\s{2,}', line.strip()) for line in res.stdout.splitlines())
    assert got[f'{NS}/odom'] == 'nav_msgs/msg/Odometry'
    assert got[f'{NS}/clock'] == 'rosgraph_msgs/msg/Clock'
    assert got[f'{NS}/latched'] == 'nav_msgs/msg/Odometry'
    assert list(got) == sorted(got)


def test_echo_once_count_field_and_latched(publisher):
    """echo --once: the whole message as YAML ending in '---'; --count 3 --field: exactly
    three values; a transient-local topic published before echo started is received."""
    res = _quad_topic(publisher, 'echo', f'{NS}/odom', '--once', '--timeout', '10')
    assert res.returncode == 0, res.stderr
    assert res.stdout.endswith('\n---\n') and res.stdout.count('---\n') == 1
    msg = yaml.safe_load(res.stdout[:-4])
    assert msg['header'] == {'stamp': {'sec': 7, 'nanosec': 250000000}, 'frame_id': 'odom'}
    assert msg['child_frame_id'] == 'base_link'
    assert msg['pose']['pose']['position'] == {'x': 1.5, 'y': -2.0, 'z': 3.25}
    assert msg['pose']['covariance'] == [0.0] * 36
    assert msg['twist']['twist']['angular'] == {'x': 0.0, 'y': 0.0, 'z': -0.125}
    res = _quad_topic(publisher, 'echo', f'{NS}/odom', '--count', '3', '--field',
                      'pose.pose.position.x', '--timeout', '10')
    assert (res.returncode, res.stdout) == (0, '1.5\n---\n1.5\n---\n1.5\n---\n'), res.stderr
    res = _quad_topic(publisher, 'echo', f'{NS}/latched', '--once', '--field',
                      'pose.pose.position', '--timeout', '10')
    assert (res.returncode, res.stdout) == (0, 'x: 0.0\ny: 0.0\nz: 9.5\n---\n'), res.stderr
    res = _quad_topic(publisher, 'echo', f'{NS}/odom', '--once', '--field', 'pose.nope',
                      '--timeout', '10')
    assert res.returncode == 2
    assert res.stderr == ("quad_topic: --field pose.nope: no 'nope' (fields there: pose, "
                          "covariance)\n")


def test_hz_stamps_exact_and_wall_rate(publisher):
    """hz --stamps: 1 ms between stamps is exactly 1000 Hz, every gap 1 ms; hz on the wall
    clock: RATE within 30 % (a loaded machine delays the publisher's timer)."""
    res = _quad_topic(publisher, 'hz', f'{NS}/clock', '--stamps', '--window', '20',
                      '--duration', '3', '--timeout', '10')
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines and lines[-1] == ('average rate: 1000.000 Hz  min 0.001000 s  max 0.001000 s'
                                   '  std dev 0.000000 s  window 20')
    res = _quad_topic(publisher, 'hz', f'{NS}/odom', '--window', '50', '--duration', '3',
                      '--timeout', '10')
    assert res.returncode == 0, res.stderr
    rate = float(re.match(r'average rate: (\S+) Hz', res.stdout.splitlines()[-1]).group(1))
    assert 0.7 * RATE < rate < 1.3 * RATE


def test_missing_topic_and_bad_usage_one_line(publisher):
    """A topic that is not there, or has no publisher: exit 2 after --timeout, naming the
    timeout; usage errors exit 2 with one line."""
    res = _quad_topic(publisher, 'echo', '/nope', '--timeout', '1')
    assert res.returncode == 2
    assert res.stderr.startswith('quad_topic: topic /nope not in the graph within 1 s '
                                 '(--timeout; topics seen: ')
    assert len(res.stderr.splitlines()) == 1
    # 6 s: the new process must first discover the test node's subscriber (usually 0.1-0.3 s,
    # sometimes about 3 s here; a CI run with 2 s saw the topic missing from the graph)
    res = _quad_topic(publisher, 'hz', f'{NS}/no_publisher', '--timeout', '6')
    assert (res.returncode, res.stderr) == (
        2, f'quad_topic: topic {NS}/no_publisher: no publisher matched within 6 s (--timeout)\n')
    for argv in (['hz', '/x', '--window', '1'], ['list', '/x'], ['echo'],
                 ['hz', '/x', '--once']):
        res = _quad_topic(publisher, *argv)
        assert res.returncode == 2 and len(res.stderr.splitlines()) == 1, argv


def test_message_dict_and_field_without_ros_graph():
    """message_dict keeps field order and turns arrays into lists; field_of indexes lists."""
    from sensor_msgs.msg import JointState
    msg = JointState(name=['a', 'b'], velocity=[1.0, 2.5])
    data = topic_cli.message_dict(msg)
    assert list(data) == ['header', 'name', 'position', 'velocity', 'effort']
    assert data['velocity'] == [1.0, 2.5] and data['position'] == []
    assert topic_cli.field_of(data, 'velocity.1') == 2.5
    assert topic_cli.yaml_message(2.5) == '2.5\n---\n'
    with pytest.raises(topic_cli.UsageError):
        topic_cli.field_of(data, 'velocity.2')
