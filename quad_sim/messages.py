"""
ROS messages built from the core arrays (no node, no executor); the other way, arrays of
messages, is quad_sim.cdr (one conversion per type, from bytes or a decoded message).

Odometry: pose in the world frame (ENU, frame_id 'odom'), twist in the body frame (FLU,
child_frame_id 'base_link'), see quad_sim.frames for the array layout.
Reference: trajectory_msgs/MultiDOFJointTrajectory, one point per step: transform translation
= position [m; ENU], rotation = yaw [rad] as a quaternion, velocities linear [m/s], angular.z
yaw rate [rad/s], accelerations linear [m/s^2], angular.z yaw acceleration [rad/s^2];
header.stamp = time of the first point, time_from_start of each point relative to it.
"""

from operator import attrgetter

import numpy as np
from geometry_msgs.msg import Transform, Twist
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quad_sim import cdr
from quad_sim.cdr import ODOM_FIELDS
from quad_sim.frames import euler_to_quat
from quad_sim.ros_common import set_stamp
from quad_sim.trajectories import R_A, R_DDPSI, R_DPSI, R_P, R_PSI, R_V

WORLD_FRAME = 'odom'
BODY_FRAME = 'base_link'
# (parent of the field, field name) of each ODOM_FIELDS entry
_ODOM_SLOTS = tuple((attrgetter(path.rpartition('.')[0]), path.rpartition('.')[2])
                    for path in ODOM_FIELDS)


def odom_msg(o, t_ns, msg=None):
    """Fill (or create) an Odometry message from an Odometry array (13,) at t_ns."""
    msg = msg or Odometry()
    set_stamp(msg.header.stamp, t_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = BODY_FRAME
    for (parent, name), v in zip(_ODOM_SLOTS, o):
        setattr(parent(msg), name, float(v))
    return msg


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
    Return [(t_ns, ref (12,))] of a MultiDOFJointTrajectory (quad_sim.cdr.reference_rows).

    :raises ValueError: a point without transform, a rotation that is not a unit quaternion,
        a non-finite field or one beyond quad_sim.cdr.FIELD_LIMIT
    """
    return cdr.reference_rows(*cdr.trajectory_points_msg(msg))
