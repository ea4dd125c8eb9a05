"""
The package's messages as arrays: one conversion per message type, from CDR bytes or from a
decoded message, the same numbers either way (no rclpy: the nodes and the bag analysis share
it).

CDR here is what rmw_fastrtps and rosbags write: plain little-endian CDR (XCDR1, encapsulation
0x0001). Offsets count from the start of the payload (after the 4-byte encapsulation header),
since CDR aligns a primitive of n bytes to a multiple of n from there; padding is skipped,
never read. Bytes that are not that (another encapsulation, a length running past the end, a
layout another reader must handle) raise CdrError, a ValueError: the caller then decodes the
message in full (deserialize_message, mcap_ros2) and hands it to the *_msg twin of the reader,
which reads the same fields of the decoded object (rclpy's or mcap_ros2's: attribute access
only). BY_TYPE maps each type name to its (bytes, decoded message) pair.

Why bytes: rclpy's deserialize_message costs 10 to 30 times as much as reading the fields we
need. The figures at each reader are us of CPU per message on the package's own messages
(best of 9 x 5000 calls timed with time.process_time, Python 3.11, the 2-core development
machine); "was" is the faster of the two readers this module replaced for the same use
(quad_sim.ros_common.cdr_* in the nodes, quad_bsmc.cdr_fast in the analysis).

Layouts (SI units, REP 103 frames, as the messages state):
- Odometry array (13,): quad_sim.frames (position [m; world ENU], orientation x, y, z, w,
  linear [m/s] and angular [rad/s] velocity [body FLU]); ODOM_FIELDS names the fields in that
  order (the plant's CdrTemplate writes them, odometry_msg reads them);
- reference points: (time_from_start [ns], transform (7,) translation [m] and rotation x, y,
  z, w, velocity (6,) linear [m/s] and angular [rad/s], acceleration (6,) [m/s^2, rad/s^2]),
  the first of each sequence or None if it is empty; reference_array turns them into
  quad_sim.trajectories rows (yaw from the rotation), reference_rows also checks them.
"""

import functools
import math
import struct
from operator import attrgetter

import numpy as np

from quad_sim.layout import N_REF_CTRL, O_QUAT, R_A, R_DDPSI, R_DPSI, R_P, R_PSI, R_V

CDR_LE = b'\x00\x01'    # encapsulation of plain little-endian CDR
_HEAD = 4               # encapsulation header bytes before the payload
_U32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')    # builtin_interfaces/Time: sec (int32), nanosec (uint32)
_POSE = struct.Struct('<7d')    # geometry_msgs/Pose, Transform: 3 + 4 float64
_TWIST = struct.Struct('<6d')   # geometry_msgs/Twist, Accel: 3 + 3 float64
_VECTOR3 = struct.Struct('<3d')
_COVARIANCE = 36 * 8            # float64[36] of PoseWithCovariance
_POINT_PARTS = (_POSE, _TWIST, _TWIST)   # transforms[], velocities[], accelerations[]
# [SI] a field beyond this magnitude is absurd and refused: the controller's arithmetic on it
# would overflow to inf/NaN and spoil its filter memory for good (1e308 does). Far above any
# reference trajectory_generator makes (shape parameters within 1e6: amp (2 omega)^2 = 4e18).
FIELD_LIMIT = 1e20

ODOM_FIELDS = tuple([f'pose.pose.position.{a}' for a in 'xyz']
                    + [f'pose.pose.orientation.{a}' for a in 'xyzw']
                    + [f'twist.twist.{v}.{a}' for v in ('linear', 'angular') for a in 'xyz'])
TRANSFORM_FIELDS = tuple([f'translation.{a}' for a in 'xyz'] + [f'rotation.{a}' for a in 'xyzw'])
TWIST_FIELDS = tuple(f'{v}.{a}' for v in ('linear', 'angular') for a in 'xyz')
VECTOR3_FIELDS = ('vector.x', 'vector.y', 'vector.z')
_odom_fields = attrgetter(*ODOM_FIELDS)
_transform_fields = attrgetter(*TRANSFORM_FIELDS)
_twist_fields = attrgetter(*TWIST_FIELDS)
_vector3_fields = attrgetter(*VECTOR3_FIELDS)


class CdrError(ValueError):
    """The bytes are not plain little-endian CDR of the layout the reader handles."""


def _not_cdr(what, data):
    """Return the CdrError of bytes a reader of `what` cannot read."""
    if data[:2] != CDR_LE:
        return CdrError(f'{what}: not little-endian plain CDR')
    return CdrError(f'{what}: truncated or another layout')


# The helpers take and return payload offsets, aligned to n bytes as (off + n - 1) & -n
# written out (a call per alignment costs as much as the read on these short messages).
def _u32(data, off):
    """Return (the uint32 at payload offset off aligned to 4, the offset after it)."""
    off = (off + 3) & -4
    return _U32.unpack_from(data, _HEAD + off)[0], off + 4


def _skip_string(data, off):
    """Return the payload offset after the string at off (length, characters, NUL)."""
    off = (off + 3) & -4
    return off + 4 + _U32.unpack_from(data, _HEAD + off)[0]


def _skip_strings(data, off):
    """Return the payload offset after the string sequence at off."""
    n, off = _u32(data, off)
    for _ in range(n):
        off = (off + 3) & -4
        off += 4 + _U32.unpack_from(data, _HEAD + off)[0]
    return off


def _doubles(data, off, most=None):
    """Return (the float64 sequence at payload offset off as a tuple, or its first `most`
    elements, the offset after the sequence)."""
    off = (off + 3) & -4
    n = _U32.unpack_from(data, _HEAD + off)[0]
    if not n:
        return (), off + 4    # no element: no alignment
    off = (off + 11) & -8
    if _HEAD + off + 8 * n > len(data):
        raise struct.error('float64 sequence past the end')   # before building the format
    return _f64s(n if most is None else min(n, most)).unpack_from(data, _HEAD + off), off + 8 * n


@functools.lru_cache(maxsize=64)
def _f64s(n):
    """Return the Struct of n float64 (cached: building the format costs more than reading)."""
    return struct.Struct(f'<{n}d')


def _header(data):
    """Return (header.stamp [ns], the payload offset after the std_msgs/Header at 0)."""
    sec, nsec = _TIME.unpack_from(data, _HEAD)
    return sec * 1_000_000_000 + nsec, 12 + _U32.unpack_from(data, _HEAD + 8)[0]


def stamp_ns(stamp):
    """Return a decoded builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# -- stamp ---------------------------------------------------------------------------------
def stamp(data):
    """
    Return the stamp [ns] a stamped message or a rosgraph_msgs/Clock begins with
    (header.stamp, clock). 0.37 us (was 0.45 us; rclpy 10.6 us for a Clock).
    """
    if data[:2] != CDR_LE:
        raise _not_cdr('stamp', data)
    try:
        sec, nsec = _TIME.unpack_from(data, _HEAD)
        return sec * 1_000_000_000 + nsec
    except struct.error:
        raise _not_cdr('stamp', data) from None


# -- nav_msgs/Odometry ---------------------------------------------------------------------
def odometry(data):
    """
    Return (header.stamp [ns], Odometry array (13,)) of nav_msgs/Odometry bytes: 2.8 us (was
    3.5 us with the array made; rclpy 81 us).
    """
    if data[:2] != CDR_LE:
        raise _not_cdr('Odometry', data)
    try:
        t, off = _header(data)
        off = (_skip_string(data, off) + 7) & -8       # child_frame_id; pose.pose
        pose = _POSE.unpack_from(data, _HEAD + off)
        twist = _TWIST.unpack_from(data, _HEAD + off + _POSE.size + _COVARIANCE)
        return t, np.array(pose + twist)
    except struct.error:
        raise _not_cdr('Odometry', data) from None


def odometry_msg(msg):
    """Return odometry() of a decoded nav_msgs/Odometry."""
    return stamp_ns(msg.header.stamp), np.array(_odom_fields(msg))


def odom_problem(o):
    """Return None if an Odometry array is usable, else a short reason."""
    if not np.all(np.isfinite(o)):
        return 'non-finite field'
    if np.max(np.abs(o)) > FIELD_LIMIT:
        return f'field beyond {FIELD_LIMIT:g} in magnitude'
    n = math.hypot(*o[O_QUAT:O_QUAT + 4])   # no overflow for large finite components
    if abs(n - 1.0) > 1e-3:
        return f'orientation quaternion not unit (norm {n:.6g})'
    return None


# -- sensor_msgs/JointState ----------------------------------------------------------------
def joint_velocity(data):
    """
    Return (header.stamp [ns], velocity[] tuple) of sensor_msgs/JointState bytes: 3.1 us on
    the rotor messages (was 4.3 us; rclpy 23 us).
    """
    if data[:2] != CDR_LE:
        raise _not_cdr('JointState', data)
    try:
        t, off = _header(data)
        off = _skip_strings(data, off)                 # name[]
        _, off = _doubles(data, off)                   # position[]
        return t, _doubles(data, off)[0]
    except struct.error:
        raise _not_cdr('JointState', data) from None


def joint_velocity_msg(msg):
    """Return joint_velocity() of a decoded sensor_msgs/JointState."""
    return stamp_ns(msg.header.stamp), tuple(msg.velocity)


# -- std_msgs/Float64MultiArray ------------------------------------------------------------
def float64_array(data, most=None):
    """
    Return the data[] tuple of std_msgs/Float64MultiArray bytes (its first `most` values if
    given). On controller_state: 2.8 us (was 4.2 us; rclpy 17 us); its first value (most=1,
    the recorder's stamp) 2.5 us (was 2.5 us).
    """
    if data[:2] != CDR_LE:
        raise _not_cdr('Float64MultiArray', data)
    try:
        n, off = _u32(data, 0)                         # layout.dim[]
        for _ in range(n):
            off = ((_skip_string(data, off) + 3) & -4) + 8   # label; size, stride
        return _doubles(data, ((off + 3) & -4) + 4, most)[0]   # after layout.data_offset
    except struct.error:
        raise _not_cdr('Float64MultiArray', data) from None


def float64_array_msg(msg):
    """Return float64_array() of a decoded std_msgs/Float64MultiArray."""
    return tuple(msg.data)


# -- geometry_msgs/Vector3Stamped ----------------------------------------------------------
def vector3_stamped(data):
    """
    Return (header.stamp [ns], x, y, z) of geometry_msgs/Vector3Stamped bytes: 0.9 us (was
    2.7 us; rclpy 22 us).
    """
    if data[:2] != CDR_LE:
        raise _not_cdr('Vector3Stamped', data)
    try:
        t, off = _header(data)
        return (t,) + _VECTOR3.unpack_from(data, _HEAD + ((off + 7) & -8))
    except struct.error:
        raise _not_cdr('Vector3Stamped', data) from None


def vector3_stamped_msg(msg):
    """Return vector3_stamped() of a decoded geometry_msgs/Vector3Stamped."""
    return (stamp_ns(msg.header.stamp),) + _vector3_fields(msg)


# -- trajectory_msgs/MultiDOFJointTrajectory -----------------------------------------------
def trajectory_points(data):
    """
    Return (header.stamp [ns], points) of trajectory_msgs/MultiDOFJointTrajectory bytes;
    points as in the module docstring. 240 us on a 100-point chunk (was 350 us; rclpy
    4.5 ms).
    """
    if data[:2] != CDR_LE:
        raise _not_cdr('MultiDOFJointTrajectory', data)
    try:
        t, off = _header(data)
        off = _skip_strings(data, off)                 # joint_names[]
        n, off = _u32(data, off)
        points = []
        for _ in range(n):
            # each part a sequence of float64 structs (its count on a multiple of 4 already:
            # the part before ends on one of 8 or 4); then time_from_start
            first = []
            for st in _POINT_PARTS:
                k = _U32.unpack_from(data, _HEAD + off)[0]
                if k:
                    off = (off + 11) & -8
                    first.append(st.unpack_from(data, _HEAD + off))
                    off += k * st.size
                else:
                    off += 4
                    first.append(None)
            sec, nsec = _TIME.unpack_from(data, _HEAD + off)
            off += 8
            points.append((sec * 1_000_000_000 + nsec, first[0], first[1], first[2]))
        return t, points
    except struct.error:
        raise _not_cdr('MultiDOFJointTrajectory', data) from None


def trajectory_points_msg(msg):
    """Return trajectory_points() of a decoded trajectory_msgs/MultiDOFJointTrajectory."""
    points = []
    for pt in msg.points:
        tr = _transform_fields(pt.transforms[0]) if len(pt.transforms) else None
        vel = _twist_fields(pt.velocities[0]) if len(pt.velocities) else None
        acc = _twist_fields(pt.accelerations[0]) if len(pt.accelerations) else None
        points.append((stamp_ns(pt.time_from_start), tr, vel, acc))
    return stamp_ns(msg.header.stamp), points


_NO_TWIST = (0.0,) * 6


def reference_array(points):
    """
    Return the reference rows (M, N_REF_CTRL) of M points that all have a transform: position,
    yaw of the rotation, linear velocity and acceleration, angular.z of both as yaw rate and
    yaw acceleration; a point without velocity or acceleration has zeros there.
    """
    a = np.array([tr + (vel or _NO_TWIST) + (acc or _NO_TWIST)
                  for _, tr, vel, acc in points]).reshape(len(points), 19)
    # numba's, imported here (once per reference chunk): a reader of stamps only, as the
    # recorder, does not load numba (quad_sim.layout)
    from quad_sim.frames import quat_to_euler
    r = np.zeros((len(points), N_REF_CTRL))
    r[:, R_P:R_P + 3] = a[:, 0:3]
    e = np.empty(3)
    for i in range(len(points)):
        quat_to_euler(a[i, 3], a[i, 4], a[i, 5], a[i, 6], e)
        r[i, R_PSI] = e[2]
    r[:, R_V:R_V + 3] = a[:, 7:10]
    r[:, R_DPSI] = a[:, 12]
    r[:, R_A:R_A + 3] = a[:, 13:16]
    r[:, R_DDPSI] = a[:, 18]
    return r


def _point_problem(r, qn):
    """Return None if a reference row and its rotation's norm are usable, else the reason."""
    if math.isfinite(qn) and abs(qn - 1.0) > 1e-3:
        return f'reference rotation not a unit quaternion (norm {qn:.6g})'
    if not np.all(np.isfinite(r)) or not math.isfinite(qn):
        return 'non-finite field in a reference point'
    if np.max(np.abs(r)) > FIELD_LIMIT:
        return f'reference field beyond {FIELD_LIMIT:g} in magnitude'
    return None


def reference_rows(t0, points):
    """
    Return [(t [ns], reference row (N_REF_CTRL,))] of trajectory_points() output, all points
    checked; the rows are views of one array. With trajectory_points, 0.64 ms on a 100-point
    chunk (was 0.74 ms).

    :raises ValueError: (not CdrError) on the first point that has no transform, a rotation
        that is not a unit quaternion, a non-finite field or one beyond FIELD_LIMIT
    """
    good = next((i for i, p in enumerate(points) if p[1] is None), len(points))
    r = reference_array(points[:good])
    qn = np.array([math.hypot(*p[1][3:7]) for p in points[:good]])  # no overflow
    if not (np.all(np.abs(r) <= FIELD_LIMIT) and np.all(np.abs(qn - 1.0) <= 1e-3)):
        for i in range(good):            # (NaN fails every comparison above)
            why = _point_problem(r[i], qn[i])
            if why:
                raise ValueError(why)
    if good < len(points):
        raise ValueError('reference point without a transform')
    return [(t0 + p[0], r[i]) for i, p in enumerate(points)]


BY_TYPE = {
    'nav_msgs/msg/Odometry': (odometry, odometry_msg),
    'sensor_msgs/msg/JointState': (joint_velocity, joint_velocity_msg),
    'std_msgs/msg/Float64MultiArray': (float64_array, float64_array_msg),
    'geometry_msgs/msg/Vector3Stamped': (vector3_stamped, vector3_stamped_msg),
    'trajectory_msgs/msg/MultiDOFJointTrajectory': (trajectory_points, trajectory_points_msg),
}
