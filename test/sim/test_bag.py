"""Tests of quad_sim.bag: rosbag2-compatible MCAP bags, crash recovery and bad input.

Readers we did not write (rosbags, mcap + mcap_ros2) check what BagWriter produces; rclpy is
imported only inside the tests, to serialize real messages.
"""

import math
import os
import select
import shutil
import signal
import subprocess
import sys
import textwrap
import time

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import breakup_chunk, StreamReader
from mcap_ros2.decoder import DecoderFactory
import pytest
from quad_sim.bag import BagError
from quad_sim.bag import BagReader
from quad_sim.bag import BagWriter
from quad_sim.bag import message_definition
from quad_sim.bag import qos_profile_yaml
from quad_sim.bag import recover_bag
from quad_sim.bag import type_description_hash
from quad_sim.bag import write_metadata
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MS = 1_000_000
SEC = 1_000_000_000


def _stamp(msg, t_ns):
    """Set msg.header.stamp (or a Time message) to t_ns.

    :param msg: a message with header.stamp, or a builtin_interfaces/Time
    :param t_ns: time in nanoseconds
    """
    stamp = msg.header.stamp if hasattr(msg, 'header') else msg
    stamp.sec, stamp.nanosec = divmod(t_ns, SEC)


def _t(stamp):
    """Return a stamp (any reader's Time object) in nanoseconds.

    :param stamp: object with sec and nanosec
    """
    return int(stamp.sec) * SEC + int(stamp.nanosec)


def _close(a, b):
    """Assert two float sequences are equal to 1e-12.

    :param a: first sequence
    :param b: second sequence
    """
    a, b = [float(x) for x in a], [float(x) for x in b]
    assert len(a) == len(b)
    assert all(math.isclose(x, y, abs_tol=1e-12) for x, y in zip(a, b)), (a, b)


# --------------------------------------------------------------------------------------------
# Nine real message types: builders (rclpy) and checkers (any reader's decoded objects)
# --------------------------------------------------------------------------------------------

def _build_odom(i, t):
    from nav_msgs.msg import Odometry
    msg = Odometry()
    _stamp(msg, t)
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(i), 2.0 * i
    msg.pose.pose.position.z = 0.5
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(i), math.cos(i)
    cov = [0.0] * 36
    cov[0], cov[35] = float(i), -float(i)
    msg.pose.covariance = cov
    msg.twist.twist.linear.x = 0.1 * i
    return msg


def _check_odom(msg, i, t):
    assert _t(msg.header.stamp) == t
    assert msg.header.frame_id == 'odom' and msg.child_frame_id == 'base_link'
    p = msg.pose.pose.position
    _close([p.x, p.y, p.z], [i, 2.0 * i, 0.5])
    _close([msg.pose.pose.orientation.z, msg.pose.pose.orientation.w],
           [math.sin(i), math.cos(i)])
    cov = list(msg.pose.covariance)
    assert len(cov) == 36 and cov[0] == i and cov[35] == -i and cov[1] == 0.0
    _close([msg.twist.twist.linear.x], [0.1 * i])


def _build_joint_state(i, t):
    from sensor_msgs.msg import JointState
    msg = JointState()
    _stamp(msg, t)
    msg.name = [f'rotor_{k}' for k in range(1, 5)]
    msg.velocity = [400.0 + i + k for k in range(4)]
    return msg


def _check_joint_state(msg, i, t):
    assert _t(msg.header.stamp) == t
    assert list(msg.name) == ['rotor_1', 'rotor_2', 'rotor_3', 'rotor_4']
    _close(msg.velocity, [400.0 + i + k for k in range(4)])
    assert len(msg.position) == 0 and len(msg.effort) == 0


def _build_clock(i, t):
    from rosgraph_msgs.msg import Clock
    msg = Clock()
    _stamp(msg.clock, t)
    return msg


def _check_clock(msg, i, t):
    assert _t(msg.clock) == t


def _build_reference(i, t):
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    from geometry_msgs.msg import Transform, Twist
    msg = MultiDOFJointTrajectory()
    _stamp(msg, t)
    msg.joint_names = ['base_link']
    for k in range(2):
        point = MultiDOFJointTrajectoryPoint()
        tf = Transform()
        tf.translation.x, tf.translation.y, tf.translation.z = float(i), -float(i), 1.0 + k
        tf.rotation.w = 1.0
        vel, acc = Twist(), Twist()
        vel.linear.x = 0.5
        acc.angular.z = 0.25 * k
        point.transforms, point.velocities, point.accelerations = [tf], [vel], [acc]
        point.time_from_start.nanosec = 10 * MS * k
        msg.points.append(point)
    return msg


def _check_reference(msg, i, t):
    assert _t(msg.header.stamp) == t
    assert list(msg.joint_names) == ['base_link']
    assert len(msg.points) == 2
    for k, point in enumerate(msg.points):
        tr = point.transforms[0].translation
        _close([tr.x, tr.y, tr.z, point.transforms[0].rotation.w], [i, -i, 1.0 + k, 1.0])
        _close([point.velocities[0].linear.x, point.accelerations[0].angular.z],
               [0.5, 0.25 * k])
        assert point.time_from_start.nanosec == 10 * MS * k


def _build_controller_state(i, t):
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='U', size=4, stride=4)]
    msg.data = [float(i), i + 0.5, i + 0.25, -float(i)]
    return msg


def _check_controller_state(msg, i, t):
    dim = msg.layout.dim[0]
    assert (dim.label, dim.size, dim.stride) == ('U', 4, 4)
    _close(msg.data, [i, i + 0.5, i + 0.25, -i])


def _build_disturbance(i, t):
    from geometry_msgs.msg import AccelStamped
    msg = AccelStamped()
    _stamp(msg, t)
    msg.accel.linear.z, msg.accel.angular.x = -0.1 * i, 0.01 * i
    return msg


def _check_disturbance(msg, i, t):
    assert _t(msg.header.stamp) == t
    _close([msg.accel.linear.z, msg.accel.angular.x, msg.accel.linear.x],
           [-0.1 * i, 0.01 * i, 0.0])


def _build_attitude(i, t):
    from geometry_msgs.msg import Vector3Stamped
    msg = Vector3Stamped()
    _stamp(msg, t)
    msg.vector.x, msg.vector.y, msg.vector.z = 0.01 * i, -0.01 * i, 0.5
    return msg


def _check_attitude(msg, i, t):
    assert _t(msg.header.stamp) == t
    _close([msg.vector.x, msg.vector.y, msg.vector.z], [0.01 * i, -0.01 * i, 0.5])


def _build_path(i, t):
    from nav_msgs.msg import Path
    from geometry_msgs.msg import PoseStamped
    msg = Path()
    _stamp(msg, t)
    msg.header.frame_id = 'odom'
    for k in range(3):
        pose = PoseStamped()
        pose.header.frame_id = 'odom'
        pose.pose.position.x = float(k + i)
        msg.poses.append(pose)
    return msg


def _check_path(msg, i, t):
    assert _t(msg.header.stamp) == t and msg.header.frame_id == 'odom'
    _close([p.pose.position.x for p in msg.poses], [i, i + 1, i + 2])


def _build_param_event(i, t):
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterValue
    msg = ParameterEvent()
    _stamp(msg.stamp, t)
    msg.node = '/bsmc_controller'
    msg.new_parameters = [Parameter(name='bsmc.z.c1',
                                    value=ParameterValue(type=3, double_value=i + 0.5))]
    msg.changed_parameters = [Parameter(name='law',
                                        value=ParameterValue(type=4, string_value='bsmc'))]
    return msg


def _check_param_event(msg, i, t):
    assert _t(msg.stamp) == t and msg.node == '/bsmc_controller'
    new = msg.new_parameters[0]
    assert new.name == 'bsmc.z.c1' and new.value.type == 3
    _close([new.value.double_value], [i + 0.5])
    changed = msg.changed_parameters[0]
    assert changed.name == 'law' and changed.value.string_value == 'bsmc'
    assert len(msg.deleted_parameters) == 0


# topic -> (type, builder, checker, messages written, QoS)
TOPICS = {
    '/odom': ('nav_msgs/msg/Odometry', _build_odom, _check_odom, 20, None),
    '/rotor_cmd': ('sensor_msgs/msg/JointState', _build_joint_state, _check_joint_state, 20,
                   None),
    '/clock': ('rosgraph_msgs/msg/Clock', _build_clock, _check_clock, 20, None),
    '/reference': ('trajectory_msgs/msg/MultiDOFJointTrajectory', _build_reference,
                   _check_reference, 10, None),
    '/controller_state': ('std_msgs/msg/Float64MultiArray', _build_controller_state,
                          _check_controller_state, 20, None),
    '/disturbance': ('geometry_msgs/msg/AccelStamped', _build_disturbance,
                     _check_disturbance, 20, None),
    '/attitude_reference': ('geometry_msgs/msg/Vector3Stamped', _build_attitude,
                            _check_attitude, 20, None),
    '/reference_path': ('nav_msgs/msg/Path', _build_path, _check_path, 2,
                        'transient_local'),
    '/parameter_events': ('rcl_interfaces/msg/ParameterEvent', _build_param_event,
                          _check_param_event, 3, None),
}


# rclpy's Fast-CDR 2 pads after empty trailing sequences of these types (alignment for
# elements that are not there, eProsima/Fast-CDR#299), leaving more than 3 bytes after the
# last field; rosbags' strict size check rejects that. The bytes are rclpy's, stored verbatim.
FAST_CDR_PADDED = {'sensor_msgs/msg/JointState', 'rcl_interfaces/msg/ParameterEvent'}


def _rosbags_deserialize(store, raw, msg_type):
    """Deserialize with rosbags, tolerating Fast-CDR's trailing padding on the known types.

    :param store: rosbags typestore
    :param raw: CDR bytes as stored in the bag
    :param msg_type: message type name
    """
    from rosbags.serde import SerdeError
    try:
        return store.deserialize_cdr(raw, msg_type)
    except SerdeError as exc:
        if 'size mismatch' not in str(exc) or msg_type not in FAST_CDR_PADDED:
            raise
    for cut in range(1, 16):
        try:
            return store.deserialize_cdr(raw[:-cut], msg_type)
        except SerdeError:
            continue
    raise AssertionError(f'rosbags cannot deserialize {msg_type} even without padding')


def _log_time(topic_index, i):
    """Return the log time of message i of the topic_index-th topic (distinct, interleaved).

    :param topic_index: position of the topic in TOPICS
    :param i: message index
    """
    return 1 * SEC + i * MS + topic_index * 10_000


def _write_all_types(bag_dir, **writer_args):
    """Write the TOPICS messages to a new bag; return {topic: [(i, t, raw)]} written.

    :param bag_dir: bag directory to create
    :param writer_args: BagWriter keyword arguments
    """
    from rclpy.serialization import serialize_message
    written = {}
    with BagWriter(str(bag_dir), **writer_args) as writer:
        ids = {}
        for topic, (msg_type, _, _, _, durability) in TOPICS.items():
            qos = qos_profile_yaml(depth=1 if durability else 10,
                                   durability=durability or 'volatile')
            ids[topic] = writer.add_topic(topic, msg_type, qos)
            written[topic] = []
        for i in range(20):
            for k, (topic, (_, build, _, count, _)) in enumerate(TOPICS.items()):
                if i < count:
                    t = _log_time(k, i)
                    raw = serialize_message(build(i, t))
                    writer.write(ids[topic], t, raw)
                    written[topic].append((i, t, raw))
        assert writer.counts == {tp: v[3] for tp, v in TOPICS.items()}
    return written


def _chunks(path):
    """Return [(offset, end_offset, Chunk)] of an MCAP file, read with mcap's StreamReader.

    :param path: the .mcap file
    """
    out = []
    with open(path, 'rb') as stream:
        reader = StreamReader(stream, emit_chunks=True)
        start = 8
        for record in reader.records:
            end = stream.tell()
            if isinstance(record, Chunk):
                out.append((start, end, record))
            start = end
    return out


def _write_odom(bag_dir, seconds=5.0, rate=1000, kill_after=None, **writer_args):
    """Write Odometry at `rate` Hz for `seconds` of sim time; return the raw messages.

    :param bag_dir: bag directory to create
    :param seconds: simulated duration
    :param rate: messages per simulated second
    :param kill_after: if set, return the open writer after this many messages
    :param writer_args: BagWriter keyword arguments
    """
    from rclpy.serialization import serialize_message
    writer = BagWriter(str(bag_dir), **writer_args)
    cid = writer.add_topic('/odom', 'nav_msgs/msg/Odometry', qos_profile_yaml())
    raws = []
    for i in range(int(seconds * rate)):
        t = i * SEC // rate
        raw = serialize_message(_build_odom(i, t))
        writer.write(cid, t, raw)
        raws.append(raw)
        if kill_after is not None and i + 1 == kill_after:
            return writer, raws
    writer.close()
    return writer, raws


# --------------------------------------------------------------------------------------------
# 1. Round trip
# --------------------------------------------------------------------------------------------

def test_message_definition_matches_rosbag2_format():
    """The definition is the .msg text plus each dependency once, in rosbag2's DFS order."""
    text = message_definition('nav_msgs/msg/Odometry')
    assert message_definition('nav_msgs/Odometry') == text
    sections = text.split('\n' + '=' * 80 + '\nMSG: ')
    names = [s.split('\n', 1)[0] for s in sections[1:]]
    # rosbag2 walks dependencies depth first, each file's dependencies sorted, each type once.
    assert names == [
        'geometry_msgs/PoseWithCovariance', 'geometry_msgs/Pose', 'geometry_msgs/Point',
        'geometry_msgs/Quaternion', 'geometry_msgs/TwistWithCovariance', 'geometry_msgs/Twist',
        'geometry_msgs/Vector3', 'std_msgs/Header', 'builtin_interfaces/Time']
    share = os.path.join(sys.prefix, 'share')
    with open(os.path.join(share, 'nav_msgs', 'msg', 'Odometry.msg')) as stream:
        assert sections[0] == stream.read()
    for section in sections[1:]:
        name, body = section.split('\n', 1)
        pkg, base = name.split('/')
        with open(os.path.join(share, pkg, 'msg', base + '.msg')) as stream:
            assert body == stream.read()


@pytest.mark.parametrize('msg_type', [v[0] for v in TOPICS.values()])
def test_definition_parses_in_rosbags_with_the_official_hash(msg_type):
    """Rosbags parses our definition text into types whose RIHS01 hash is the installed one."""
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(message_definition(msg_type), msg_type))
    expected = type_description_hash(msg_type)
    assert expected.startswith('RIHS01_')
    assert store.hash_rihs01(msg_type) == expected
    assert get_typestore(Stores.ROS2_JAZZY).hash_rihs01(msg_type) == expected


def test_round_trip_rosbags_reader(tmp_path):
    """All nine types written by BagWriter read back with rosbags, values intact."""
    from rosbags.interfaces import QosDurability
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    bag = tmp_path / 'run'
    written = _write_all_types(bag)
    assert sorted(os.listdir(bag)) == ['metadata.yaml', 'run_0.mcap']
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    own = get_typestore(Stores.EMPTY)   # built only from the definitions inside the bag
    with Reader(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == {t: v[0] for t, v in TOPICS.items()}
        assert {t: c.msgcount for t, c in conns.items()} == {t: v[3] for t, v in TOPICS.items()}
        assert reader.message_count == sum(v[3] for v in TOPICS.values())
        first = min(t for v in written.values() for _, t, _ in v)
        last = max(t for v in written.values() for _, t, _ in v)
        assert reader.start_time == first and reader.end_time == last + 1
        for topic, conn in conns.items():
            assert conn.digest == type_description_hash(conn.msgtype)
            assert conn.msgdef.data == message_definition(conn.msgtype)
            own.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            qos = conn.ext.offered_qos_profiles
            assert len(qos) == 1
            want = (QosDurability.TRANSIENT_LOCAL if topic == '/reference_path'
                    else QosDurability.VOLATILE)
            assert qos[0].durability == want
        seen = {t: [] for t in TOPICS}
        times = []
        for conn, t, raw in reader.messages():
            times.append(t)
            seen[conn.topic].append((t, raw))
            for store in (jazzy, own):
                msg = _rosbags_deserialize(store, raw, conn.msgtype)
                i = len(seen[conn.topic]) - 1
                TOPICS[conn.topic][2](msg, i, t)
        assert times == sorted(times)
    for topic, items in written.items():
        assert [(t, raw) for _, t, raw in items] == seen[topic]


def test_round_trip_mcap_reader_and_our_reader(tmp_path):
    """The same bag reads with mcap + mcap_ros2 and with BagReader, values intact."""
    bag = tmp_path / 'run'
    written = _write_all_types(bag)
    path = bag / 'run_0.mcap'
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2' and 'quad_sim.bag' in header.library
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(v[3] for v in TOPICS.values())
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == 'cdr' and schema.encoding == 'ros2msg'
            assert schema.name == TOPICS[channel.topic][0]
            assert schema.data.decode() == message_definition(schema.name)
            assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['depth'] in (1, 10)
            assert channel.metadata['topic_type_hash'] == type_description_hash(schema.name)
        index = dict.fromkeys(TOPICS, 0)
        for schema, channel, message, msg in reader.iter_decoded_messages():
            i = index[channel.topic]
            TOPICS[channel.topic][2](msg, i, message.log_time)
            assert message.data == written[channel.topic][i][2]
            index[channel.topic] += 1
        assert index == {t: v[3] for t, v in TOPICS.items()}
    ours = BagReader(str(bag))
    assert not ours.recovered and ours.warning is None and ours.lost_bytes == 0
    assert ours.topics == {t: v[0] for t, v in TOPICS.items()}
    assert ours.counts == {t: v[3] for t, v in TOPICS.items()}
    all_times = [t for v in written.values() for _, t, _ in v]
    assert (ours.start_ns, ours.end_ns) == (min(all_times), max(all_times))
    got = list(ours.messages())
    assert [t for _, t, _ in got] == sorted(all_times)
    for topic, items in written.items():
        assert [(t, d) for tp, t, d in got if tp == topic] == [(t, r) for _, t, r in items]
    index = dict.fromkeys(TOPICS, 0)
    for topic, t, msg in ours.decode():
        TOPICS[topic][2](msg, index[topic], t)
        index[topic] += 1
    assert index == ours.counts
    only = list(ours.messages(topics=['/clock', '/odom']))
    assert {tp for tp, _, _ in only} == {'/clock', '/odom'} and len(only) == 40
    assert [t for _, t, _ in BagReader(str(path)).messages('/clock')] == [
        t for _, t, _ in written['/clock']]


def test_metadata_yaml_is_rosbag2_version_9(tmp_path):
    """metadata.yaml has the keys, types and values rosbag2 (Jazzy) writes."""
    bag = tmp_path / 'meta'
    _write_all_types(bag)
    with open(bag / 'metadata.yaml') as stream:
        doc = yaml.safe_load(stream)
    info = doc['rosbag2_bagfile_information']
    assert list(info) == [
        'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
        'topics_with_message_count', 'compression_format', 'compression_mode',
        'relative_file_paths', 'files', 'custom_data', 'ros_distro']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy' and info['relative_file_paths'] == ['meta_0.mcap']
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    total = sum(v[3] for v in TOPICS.values())
    assert info['message_count'] == total and info['files'][0]['message_count'] == total
    assert info['starting_time']['nanoseconds_since_epoch'] == SEC
    assert info['duration'] == info['files'][0]['duration']
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        assert entry['message_count'] == TOPICS[meta['name']][3]
        assert meta['serialization_format'] == 'cdr'
        assert meta['type_description_hash'] == type_description_hash(meta['type'])
        profile = meta['offered_qos_profiles'][0]
        assert profile['history'] == 'keep_last' and profile['reliability'] == 'reliable'
        assert profile['deadline'] == {'sec': 9223372036, 'nsec': 854775807}


@pytest.mark.bag_contract(skip='writes log times out of order on purpose')
def test_out_of_order_writes_read_back_in_log_time_order(tmp_path):
    """Messages written slightly out of order come back sorted by log time."""
    from rosbags.rosbag2 import Reader
    times = [5, 3, 4, 1, 2, 9, 7, 8, 6, 0]
    with BagWriter(str(tmp_path / 'ooo'), flush_period_ns=3) as writer:
        cid = writer.add_topic('/x', 'std_msgs/msg/Float64MultiArray')
        for t in times:
            writer.write(cid, t * MS, bytes([0, 1, 0, 0]) + bytes(12) + bytes([t]))
    reader = BagReader(str(tmp_path / 'ooo'))
    got = [(t, d[-1]) for _, t, d in reader.messages()]
    assert got == [(t * MS, t) for t in range(10)]
    with Reader(tmp_path / 'ooo') as rosbags_reader:
        assert [t for _, t, _ in rosbags_reader.messages()] == [t * MS for t in range(10)]


@pytest.mark.bag_contract(skip='files whose log times overlap, on purpose')
def test_multi_file_bag_and_write_metadata(tmp_path):
    """Two storage files merge in log-time order; write_metadata describes both."""
    from rosbags.rosbag2 import Reader
    for name, offset in (('a', 0), ('b', 1)):
        with BagWriter(str(tmp_path / name)) as writer:
            cid = writer.add_topic('/n', 'std_msgs/msg/Float64MultiArray')
            for k in range(5):
                writer.write(cid, (2 * k + offset) * MS, bytes(16) + bytes([2 * k + offset]))
    shutil.move(str(tmp_path / 'b' / 'b_0.mcap'), str(tmp_path / 'a' / 'a_1.mcap'))
    metadata = write_metadata(str(tmp_path / 'a'))
    info = metadata['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == ['a_0.mcap', 'a_1.mcap']
    assert info['message_count'] == 10 and [f['message_count'] for f in info['files']] == [5, 5]
    reader = BagReader(str(tmp_path / 'a'))
    assert [d[-1] for _, _, d in reader.messages()] == list(range(10))
    assert reader.counts == {'/n': 10} and reader.end_ns == 9 * MS
    with Reader(tmp_path / 'a') as rosbags_reader:   # rosbags reads file after file
        assert rosbags_reader.message_count == 10
        assert sorted(t for _, t, _ in rosbags_reader.messages()) == [k * MS for k in range(10)]


def test_writer_lifecycle(tmp_path):
    """Close is idempotent, writes after close fail, bytes_written tracks the file."""
    writer = BagWriter(str(tmp_path / 'life'))
    cid = writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
    assert writer.add_topic('/odom', 'nav_msgs/msg/Odometry') == cid
    with pytest.raises(BagError, match='already added'):
        writer.add_topic('/odom', 'sensor_msgs/msg/JointState')
    before = writer.bytes_written
    for i in range(10):
        writer.write(cid, i, bytes(100))
    writer.flush()
    assert writer.bytes_written > before
    writer.close()
    writer.close()
    assert writer.bytes_written == os.path.getsize(writer.path)
    with pytest.raises(BagError, match='closed'):
        writer.write(cid, 11, bytes(100))
    assert BagReader(str(tmp_path / 'life')).counts == {'/odom': 10}
    # recover_bag on an intact bag only restores metadata.yaml.
    os.remove(tmp_path / 'life' / 'metadata.yaml')
    report = recover_bag(str(tmp_path / 'life'))
    assert not report.damaged and report.rewritten == [] and report.messages == 10
    assert os.path.exists(tmp_path / 'life' / 'metadata.yaml')


def test_empty_bag(tmp_path):
    """A bag with topics but no messages is valid for rosbags and for BagReader."""
    from rosbags.rosbag2 import Reader
    with BagWriter(str(tmp_path / 'empty')) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    reader = BagReader(str(tmp_path / 'empty'), recover=False)
    assert reader.topics == {'/clock': 'rosgraph_msgs/msg/Clock'}
    assert reader.counts == {'/clock': 0} and (reader.start_ns, reader.end_ns) == (0, 0)
    assert list(reader.messages()) == []
    with Reader(tmp_path / 'empty') as rosbags_reader:
        assert rosbags_reader.message_count == 0
        assert [c.topic for c in rosbags_reader.connections] == ['/clock']


def test_write_is_cheap(tmp_path):
    """Report the cost of one write() call (printed, not asserted on time)."""
    with BagWriter(str(tmp_path / 'perf')) as writer:
        cid = writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        data = bytes(720)
        n = 20000
        start = time.perf_counter()
        for i in range(n):
            writer.write(cid, i * MS, data)
        per_call = (time.perf_counter() - start) / n
    print(f'\nBagWriter.write: {per_call * 1e6:.1f} us per call ({n} x 720-byte messages)')
    assert BagReader(str(tmp_path / 'perf')).counts == {'/odom': n}


# --------------------------------------------------------------------------------------------
# 2. Chunking bound, SIGKILL and recovery
# --------------------------------------------------------------------------------------------

def test_chunks_close_on_time_and_size(tmp_path):
    """A chunk spans at most flush_period_ns of log time and about chunk_size bytes."""
    writer, raws = _write_odom(tmp_path / 'time')
    chunks = _chunks(writer.path)
    assert len(chunks) == 5
    for _, _, chunk in chunks:
        assert chunk.message_end_time - chunk.message_start_time <= SEC
        assert chunk.compression == 'zstd'
    assert sum(len([r for r in breakup_chunk(c) if hasattr(r, 'log_time')])
               for _, _, c in chunks) == 5000
    size_limit = 16 * 1024
    writer, raws = _write_odom(tmp_path / 'size', seconds=0.5, chunk_size=size_limit)
    chunks = _chunks(writer.path)
    largest_record = 31 + max(len(r) for r in raws)
    assert len(chunks) >= 500 * (31 + len(raws[0])) // (size_limit + largest_record)
    for k, (_, _, chunk) in enumerate(chunks):
        extra = 4096 if k == 0 else 0     # first chunk also holds the schema and channel
        assert chunk.uncompressed_size <= size_limit + largest_record + extra


def _run_killed_writer(bag_dir, kill_after):
    """Run a writer in a subprocess, SIGKILL it after kill_after messages; return it.

    :param bag_dir: bag directory the child creates
    :param kill_after: number of 1 kHz Odometry messages written before the kill
    """
    script = textwrap.dedent("""
        import sys, time
        from rclpy.serialization import serialize_message
        from nav_msgs.msg import Odometry
        from quad_sim.bag import BagWriter, qos_profile_yaml
        bag_dir, kill_after = sys.argv[1], int(sys.argv[2])
        writer = BagWriter(bag_dir)
        cid = writer.add_topic('/odom', 'nav_msgs/msg/Odometry', qos_profile_yaml())
        msg = Odometry()
        for i in range(5000):
            t = i * 1000000
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1000000000)
            msg.pose.pose.position.x = float(i)
            writer.write(cid, t, serialize_message(msg))
            if i + 1 == kill_after:
                print('WROTE', i + 1, flush=True)
                time.sleep(120)
        writer.close()
    """)
    env = dict(os.environ)
    env['PYTHONPATH'] = REPO + os.pathsep + env.get('PYTHONPATH', '')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', '150')
    env.setdefault('HOME', str(bag_dir.parent))
    proc = subprocess.Popen([sys.executable, '-c', script, str(bag_dir), str(kill_after)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 60)
        line = proc.stdout.readline().decode() if ready else ''
        assert line.split() == ['WROTE', str(kill_after)], (line, proc.stderr.read1(4096))
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    return proc


def test_sigkilled_writer_loses_at_most_one_second(tmp_path):
    """A SIGKILLed writer's bag is refused by others, recovered by us, repaired for all."""
    from rosbags.rosbag2 import Reader, ReaderError
    from rosbags.typesys import get_typestore, Stores
    bag = tmp_path / 'killed'
    written = 3500                       # 3.5 s of sim time at 1 kHz, then SIGKILL
    _run_killed_writer(bag, written)
    mcap_path = bag / 'killed_0.mcap'
    assert sorted(os.listdir(bag)) == ['killed_0.mcap']     # no metadata.yaml
    # Readers we did not write refuse the unrecovered bag.
    with pytest.raises(FileNotFoundError):
        Reader(bag).open()
    with pytest.raises(ReaderError):
        Reader(mcap_path).open()
    with open(mcap_path, 'rb') as stream:
        with pytest.raises(McapError):
            make_reader(stream).get_summary()
    # Strict reading names the file and the offset.
    with pytest.raises(BagError, match=r'killed_0\.mcap: .* at offset \d+'):
        BagReader(str(bag), recover=False)
    reader = BagReader(str(bag))
    assert reader.recovered and reader.lost_bytes == 0     # killed between chunks
    assert reader.warning.startswith('bag truncated (writer killed?): recovered ')
    recovered = reader.counts['/odom']
    lost = written - recovered
    print(f'\nSIGKILL after {written} messages (3.5 s): recovered {recovered}, lost {lost} '
          f'({lost / 1000:.3f} s of sim time); warning: {reader.warning}')
    assert 0 < recovered <= written
    assert lost <= 1001                      # at most one flush period (1 s at 1 kHz)
    assert reader.end_ns >= (written - 1) * MS - SEC
    assert f'{recovered} messages up to t={reader.end_ns / 1e9:.2f} s' in reader.warning
    for i, (topic, t, msg) in enumerate(reader.decode()):
        assert (topic, t, _t(msg.header.stamp), msg.pose.pose.position.x) == (
            '/odom', i * MS, i * MS, float(i))
    # recover_bag makes it a complete bag that rosbags and mcap open.
    report = recover_bag(str(bag))
    assert report.damaged and report.messages == recovered
    assert report.rewritten == [str(mcap_path)]
    assert sorted(os.listdir(bag)) == ['killed_0.mcap', 'metadata.yaml']
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as rosbags_reader:
        assert rosbags_reader.message_count == recovered
        times = []
        for conn, t, raw in rosbags_reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            assert msg.pose.pose.position.x == t // MS
            times.append(t)
        assert times == [i * MS for i in range(recovered)]
    with open(mcap_path, 'rb') as stream:
        assert make_reader(stream).get_summary().statistics.message_count == recovered
    again = BagReader(str(bag), recover=False)
    assert not again.recovered and again.warning is None and again.counts == reader.counts


@pytest.mark.parametrize('where', ['mid_chunk', 'record_boundary', 'mid_header'])
def test_truncated_file_recovers_every_complete_chunk(tmp_path, where):
    """A file cut anywhere yields exactly the messages of the chunks before the cut."""
    from rosbags.rosbag2 import Reader, ReaderError
    writer, raws = _write_odom(tmp_path / 'full')
    chunks = _chunks(writer.path)
    per_chunk = [len([r for r in breakup_chunk(c) if hasattr(r, 'log_time')])
                 for _, _, c in chunks]
    start, end, _ = chunks[3]
    cut = {'mid_chunk': (start + end) // 2, 'record_boundary': start,
           'mid_header': start + 5}[where]
    bag = tmp_path / 'cut'
    bag.mkdir()
    with open(writer.path, 'rb') as src, open(bag / 'cut_0.mcap', 'wb') as dst:
        dst.write(src.read(cut))
    with pytest.raises(ReaderError):
        Reader(bag / 'cut_0.mcap').open()
    reader = BagReader(str(bag))
    expected = sum(per_chunk[:3])
    assert reader.recovered and reader.counts == {'/odom': expected}
    assert reader.lost_bytes == cut - start
    assert f'{cut - start} trailing bytes lost' in reader.warning
    got = list(reader.messages())
    assert [d for _, _, d in got] == raws[:expected]
    assert [t for _, t, _ in got] == [i * MS for i in range(expected)]
    report = recover_bag(str(bag), backup=True)
    assert report.messages == expected and os.path.exists(bag / 'cut_0.mcap.damaged')
    with Reader(bag) as rosbags_reader:
        assert rosbags_reader.message_count == expected


@pytest.mark.bag_contract(skip='a chunk corrupted on purpose')
def test_corrupted_chunk_in_the_middle_is_never_misread(tmp_path):
    """A flipped byte inside a chunk is an error naming file and offset, or a stop point."""
    writer, raws = _write_odom(tmp_path / 'bad')
    chunks = _chunks(writer.path)
    start, end, _ = chunks[2]
    with open(writer.path, 'r+b') as stream:
        stream.seek((start + end) // 2)
        byte = stream.read(1)
        stream.seek((start + end) // 2)
        stream.write(bytes([byte[0] ^ 0x5A]))
    with pytest.raises(BagError, match=rf'bad_0\.mcap: .*at offset {start}$'):
        BagReader(str(tmp_path / 'bad'), recover=False)
    reader = BagReader(str(tmp_path / 'bad'), recover=True)
    per_chunk = [len([r for r in breakup_chunk(c) if hasattr(r, 'log_time')])
                 for _, _, c in chunks[:2]]
    assert reader.recovered and reader.counts == {'/odom': sum(per_chunk)}
    assert reader.warning.startswith('bag damaged: ')
    assert f'bad_0.mcap at offset {start}' in reader.warning
    assert [d for _, _, d in reader.messages()] == raws[:sum(per_chunk)]


def test_unfinished_writer_file_copy_is_readable(tmp_path):
    """A copy of the file taken while the writer is open holds all flushed chunks."""
    writer, raws = _write_odom(tmp_path / 'open', kill_after=2500)
    bag = tmp_path / 'snapshot'
    bag.mkdir()
    shutil.copy(writer.path, bag / 'snapshot_0.mcap')
    writer.close()
    reader = BagReader(str(bag))
    assert reader.recovered
    assert 2500 - 1001 <= reader.counts['/odom'] < 2500
    assert [d for _, _, d in reader.messages()] == raws[:reader.counts['/odom']]


def test_progress_callback(tmp_path):
    """The progress callback reaches the total size."""
    writer, _ = _write_odom(tmp_path / 'prog', seconds=2.0)
    calls = []
    BagReader(str(tmp_path / 'prog'), progress=lambda done, total: calls.append((done, total)))
    assert calls and calls[-1][0] == calls[-1][1] == os.path.getsize(writer.path)
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)


# --------------------------------------------------------------------------------------------
# 3. Bad input
# --------------------------------------------------------------------------------------------

def _one_line(exc_info):
    text = str(exc_info.value)
    assert text and '\n' not in text
    return text


def test_unwritable_bag_dirs(tmp_path):
    """Paths under a regular file or on /proc, and existing non-empty dirs, are refused."""
    afile = tmp_path / 'afile'
    afile.write_text('x')
    with pytest.raises(BagError, match='cannot create bag directory') as err:
        BagWriter(str(afile / 'bag'))
    assert 'Not a directory' in _one_line(err)
    with pytest.raises(BagError, match='cannot create bag directory'):
        BagWriter('/proc/nope/bag')
    with pytest.raises(BagError, match='a file of that name exists'):
        BagWriter(str(afile))
    full = tmp_path / 'full'
    full.mkdir()
    (full / 'old.txt').write_text('x')
    with pytest.raises(BagError, match='already exists and is not empty') as err:
        BagWriter(str(full))
    _one_line(err)
    assert os.listdir(full) == ['old.txt']
    empty = tmp_path / 'empty'
    empty.mkdir()
    with BagWriter(str(empty)) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    assert sorted(os.listdir(empty)) == ['empty_0.mcap', 'metadata.yaml']


def test_bad_types_and_arguments(tmp_path):
    """Unknown types, malformed names, bad compression and bad writes raise BagError."""
    with pytest.raises(BagError, match="no message definition for 'nope_msgs/msg/Nope'") as err:
        message_definition('nope_msgs/msg/Nope')
    _one_line(err)
    with pytest.raises(BagError, match='invalid message type'):
        message_definition('Odometry')
    assert type_description_hash('nope_msgs/msg/Nope') == ''
    with pytest.raises(BagError, match='unknown compression'):
        BagWriter(str(tmp_path / 'c'), compression='gzip')
    assert not os.path.exists(tmp_path / 'c')
    with BagWriter(str(tmp_path / 'w')) as writer:
        with pytest.raises(BagError, match='no message definition'):
            writer.add_topic('/x', 'nope_msgs/msg/Nope')
        with pytest.raises(BagError, match='YAML list'):
            writer.add_topic('/y', 'rosgraph_msgs/msg/Clock', 'depth: 3')
        cid = writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        with pytest.raises(BagError, match='unknown channel id'):
            writer.write(cid + 7, 0, b'\x00\x01\x00\x00' + bytes(8))
        with pytest.raises(BagError, match='must be ints'):
            writer.write(cid, 1.5, b'\x00\x01\x00\x00' + bytes(8))
        with pytest.raises(BagError, match='negative'):
            writer.write(cid, -1, b'\x00\x01\x00\x00' + bytes(8))
        with pytest.raises(BagError, match='must be bytes'):
            writer.write(cid, 1, 'text')
        writer.write(cid, 2, b'\x00\x01\x00\x00' + bytes(8))
    reader = BagReader(str(tmp_path / 'w'), recover=False)   # rejected writes left no trace
    assert reader.counts == {'/clock': 1} and reader.topics == {
        '/clock': 'rosgraph_msgs/msg/Clock'}


def test_reader_bad_input(tmp_path):
    """Missing paths, non-MCAP files and empty directories raise one-line BagErrors."""
    with pytest.raises(BagError, match='no bag at'):
        BagReader(str(tmp_path / 'missing'))
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='not an MCAP file') as err:
        BagReader(str(junk))
    _one_line(err)
    (tmp_path / 'emptydir').mkdir()
    with pytest.raises(BagError, match='no .mcap file'):
        BagReader(str(tmp_path / 'emptydir'))
    with pytest.raises(BagError, match='no .mcap file'):
        recover_bag(str(tmp_path / 'emptydir'))


# --------------------------------------------------------------------------------------------
# 4. Compression
# --------------------------------------------------------------------------------------------

def _write_mix(bag_dir, seconds, compression):
    """Write a realistic topic mix for `seconds` of sim time; return the writer.

    :param bag_dir: bag directory to create
    :param seconds: simulated duration
    :param compression: BagWriter compression
    """
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    rates = {'/odom': 1000, '/rotor_cmd': 1000, '/rotor_speeds': 1000, '/disturbance': 1000,
             '/attitude_reference': 1000, '/controller_state': 1000, '/clock': 1000,
             '/reference': 100}
    types = {'/odom': 'nav_msgs/msg/Odometry', '/rotor_cmd': 'sensor_msgs/msg/JointState',
             '/rotor_speeds': 'sensor_msgs/msg/JointState',
             '/disturbance': 'geometry_msgs/msg/AccelStamped',
             '/attitude_reference': 'geometry_msgs/msg/Vector3Stamped',
             '/controller_state': 'std_msgs/msg/Float64MultiArray',
             '/clock': 'rosgraph_msgs/msg/Clock',
             '/reference': 'trajectory_msgs/msg/MultiDOFJointTrajectory'}
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    writer = BagWriter(str(bag_dir), compression=compression)
    ids = {tp: writer.add_topic(tp, types[tp], qos_profile_yaml()) for tp in types}
    for i in range(int(seconds * 1000)):
        t = i * MS
        phase = 2 * math.pi * 0.2 * t / SEC
        odom = _build_odom(i, t)
        odom.pose.pose.position.x = 2.0 * math.cos(phase) + 1e-3 * math.sin(7.1 * i)
        odom.pose.pose.position.y = 2.0 * math.sin(phase) + 1e-3 * math.cos(5.3 * i)
        writer.write(ids['/odom'], t, serialize_message(odom))
        for topic in ('/rotor_cmd', '/rotor_speeds'):
            msg = _build_joint_state(i, t)
            msg.velocity = [400.0 + 30 * math.sin(phase + k + 1e-2 * i) for k in range(4)]
            writer.write(ids[topic], t, serialize_message(msg))
        writer.write(ids['/disturbance'], t, serialize_message(_build_disturbance(i, t)))
        writer.write(ids['/attitude_reference'], t, serialize_message(_build_attitude(i, t)))
        state = Float64MultiArray()
        state.layout.dim = [MultiArrayDimension(label='U', size=4, stride=10),
                            MultiArrayDimension(label='s', size=6, stride=6)]
        state.data = [math.sin(phase * (k + 1) + 1e-3 * i) for k in range(10)]
        writer.write(ids['/controller_state'], t, serialize_message(state))
        clock = Clock()
        _stamp(clock.clock, t)
        writer.write(ids['/clock'], t, serialize_message(clock))
        if i % 10 == 0:
            writer.write(ids['/reference'], t, serialize_message(_build_reference(i, t)))
    writer.close()
    return writer, rates


def test_zstd_compression_and_bytes_per_sim_second(tmp_path):
    """Chunks are zstd-compressed; report the bag size per simulated second."""
    seconds = 5.0
    sizes = {}
    for compression in ('zstd', 'lz4', 'none'):
        writer, rates = _write_mix(tmp_path / compression, seconds, compression)
        chunks = _chunks(writer.path)
        assert {c.compression for _, _, c in chunks} == {'' if compression == 'none'
                                                         else compression}
        sizes[compression] = os.path.getsize(writer.path)
        reader = BagReader(str(tmp_path / compression), recover=False)
        assert reader.counts == {tp: int(r * seconds) for tp, r in rates.items()}
    odom_writer, _ = _write_odom(tmp_path / 'odom_only', seconds=seconds)
    odom_size = os.path.getsize(odom_writer.path)
    total_rate = sum(rates.values())
    print(f'\nbag size per simulated second ({len(rates)} topics, {total_rate} msg/s): '
          f'zstd {sizes["zstd"] / seconds / 1024:.1f} KiB/s, '
          f'lz4 {sizes["lz4"] / seconds / 1024:.1f} KiB/s, '
          f'uncompressed {sizes["none"] / seconds / 1024:.1f} KiB/s '
          f'(zstd ratio {sizes["none"] / sizes["zstd"]:.1f}x); '
          f'odom only at 1 kHz, zstd: {odom_size / seconds / 1024:.1f} KiB/s')
    assert sizes['zstd'] < sizes['none'] / 2
    assert sizes['lz4'] < sizes['none']
