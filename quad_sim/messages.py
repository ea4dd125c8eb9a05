"""
Conversions between ROS messages and the core arrays (no node, no executor).

Odometry: pose in the world frame (ENU, frame_id 'odom'), twist in the body frame (FLU,
child_frame_id 'base_link'), see quad_sim.frames for the array layout.
Reference: trajectory_msgs/MultiDOFJointTrajectory, one point per step: transform translation
= position [m; ENU], rotation = yaw [rad] as a quaternion, velocities linear [m/s], angular.z
yaw rate [rad/s], accelerations linear [m/s^2], angular.z yaw acceleration [rad/s^2];
header.stamp = time of the first point, time_from_start of each point relative to it.
"""

import math

import numpy as np
from geometry_msgs.msg import Transform, Twist
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quad_sim.frames import euler_to_quat, N_ODOM, O_POS, O_QUAT, O_RATE, O_VEL, quat_to_euler
from quad_sim.ros_common import set_stamp, stamp_ns
from quad_sim.trajectories import N_REF_CTRL, R_A, R_DDPSI, R_DPSI, R_P, R_PSI, R_V

WORLD_FRAME = 'odom'
BODY_FRAME = 'base_link'
# [SI] a field beyond this magnitude is absurd and refused: the controller's arithmetic on it
# would overflow to inf/NaN and spoil its filter memory for good (1e308 does). Far above any
# reference trajectory_generator makes (shape parameters within 1e6: amp (2 omega)^2 = 4e18).
FIELD_LIMIT = 1e20


def odom_msg(o, t_ns, msg=None):
    """Fill (or create) an Odometry message from an Odometry array (13,) at t_ns."""
    msg = msg or Odometry()
    set_stamp(msg.header.stamp, t_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = BODY_FRAME
    p = msg.pose.pose.position
    p.x, p.y, p.z = float(o[O_POS]), float(o[O_POS + 1]), float(o[O_POS + 2])
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = (float(o[O_QUAT]), float(o[O_QUAT + 1]), float(o[O_QUAT + 2]),
                          float(o[O_QUAT + 3]))
    v = msg.twist.twist.linear
    v.x, v.y, v.z = float(o[O_VEL]), float(o[O_VEL + 1]), float(o[O_VEL + 2])
    w = msg.twist.twist.angular
    w.x, w.y, w.z = float(o[O_RATE]), float(o[O_RATE + 1]), float(o[O_RATE + 2])
    return msg


def odom_array(msg):
    """Return the Odometry array (13,) of an Odometry message."""
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    v = msg.twist.twist.linear
    w = msg.twist.twist.angular
    o = np.empty(N_ODOM)
    o[:] = (p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.x, v.y, v.z, w.x, w.y, w.z)
    return o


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


def reference_msg(refs, t0_ns, dt_ns):
    """
    Build a MultiDOFJointTrajectory from reference rows (M, 12+) at t0_ns + i dt_ns.

    :param refs: rows in the quad_sim.trajectories layout
    """
    msg = MultiDOFJointTrajectory()
    set_stamp(msg.header.stamp, t0_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.joint_names = [BODY_FRAME]
    q = np.empty(4)
    pts = []
    for i, r in enumerate(refs):
        tr = Transform()
        tr.translation.x, tr.translation.y, tr.translation.z = (float(r[R_P]), float(r[R_P + 1]),
                                                                float(r[R_P + 2]))
        euler_to_quat(0.0, 0.0, r[R_PSI], q)
        tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w = (float(q[0]), float(q[1]),
                                                                      float(q[2]), float(q[3]))
        vel = Twist()
        vel.linear.x, vel.linear.y, vel.linear.z = (float(r[R_V]), float(r[R_V + 1]),
                                                    float(r[R_V + 2]))
        vel.angular.z = float(r[R_DPSI])
        acc = Twist()
        acc.linear.x, acc.linear.y, acc.linear.z = (float(r[R_A]), float(r[R_A + 1]),
                                                    float(r[R_A + 2]))
        acc.angular.z = float(r[R_DDPSI])
        pt = MultiDOFJointTrajectoryPoint(transforms=[tr], velocities=[vel], accelerations=[acc])
        set_stamp(pt.time_from_start, i * dt_ns)
        pts.append(pt)
    msg.points = pts
    return msg


def reference_rows(msg):
    """
    Return [(t_ns, ref (12,))] of a MultiDOFJointTrajectory.

    :raises ValueError: a point without transform, a rotation that is not a unit quaternion,
        a non-finite field or one beyond FIELD_LIMIT
    """
    t0 = stamp_ns(msg.header.stamp)
    out = []
    e = np.empty(3)
    for pt in msg.points:
        if not pt.transforms:
            raise ValueError('reference point without a transform')
        tr = pt.transforms[0]
        r = np.zeros(N_REF_CTRL)
        r[R_P:R_P + 3] = (tr.translation.x, tr.translation.y, tr.translation.z)
        q = tr.rotation
        quat_to_euler(q.x, q.y, q.z, q.w, e)
        r[R_PSI] = e[2]
        if pt.velocities:
            v = pt.velocities[0]
            r[R_V:R_V + 3] = (v.linear.x, v.linear.y, v.linear.z)
            r[R_DPSI] = v.angular.z
        if pt.accelerations:
            a = pt.accelerations[0]
            r[R_A:R_A + 3] = (a.linear.x, a.linear.y, a.linear.z)
            r[R_DDPSI] = a.angular.z
        qn = math.hypot(q.x, q.y, q.z, q.w)   # no overflow for large finite components
        if math.isfinite(qn) and abs(qn - 1.0) > 1e-3:
            raise ValueError(f'reference rotation not a unit quaternion (norm {qn:.6g})')
        if not np.all(np.isfinite(r)) or not math.isfinite(qn):
            raise ValueError('non-finite field in a reference point')
        if np.max(np.abs(r)) > FIELD_LIMIT:
            raise ValueError(f'reference field beyond {FIELD_LIMIT:g} in magnitude')
        out.append((t0 + stamp_ns(pt.time_from_start), r))
    return out
