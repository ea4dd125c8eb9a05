#!/usr/bin/env python3
"""
pd_controller: the template of a controller of one's own, in plain rclpy and numpy.

    quad_bringup --controller-cmd ".venv/bin/python examples/pd_controller.py" --scenario circle

starts it in place of bsmc_controller (README, "Your own controller"). What the loop expects:

* subscribe `odom` (nav_msgs/Odometry: pose [m; world ENU], orientation world <- body
  quaternion; twist in the body frame [m/s, rad/s; FLU]) and `reference`
  (trajectory_msgs/MultiDOFJointTrajectory: chunks of points; a point applies at
  header.stamp + time_from_start; its translation [m; ENU], rotation (yaw only), velocity
  [m/s] and acceleration [m/s^2]); both reliable, `reference` transient-local (its chunks are
  latched: a late subscriber gets them), `odom` keep-all and volatile;
* answer a state only once its reference point has come (on a busy machine a chunk can come
  after the state it covers; waiting keeps a lockstep run the same however busy the machine);
* answer every odom with one `rotor_cmd` (sensor_msgs/JointState: name rotor_1..rotor_4,
  velocity [rad/s] in [0, omega_max]) stamped with that odom's header.stamp: in lockstep the
  plant integrates a step only once the command with its stamp arrives (another stamp is
  counted as matching no state);
* keep running until SIGINT (quad_bringup stops every node so at the end of the run).

Control law (no part of the project's; example only): position PD with the reference's
acceleration fed forward gives the desired acceleration, hence the thrust and the desired roll
and pitch (small-angle inversion of docs/MODEL.md 1.4 for ZYX Euler angles); attitude PD gives
the torques; the inverse of the rotor mix (docs/MODEL.md 1.6) gives the speeds, clipped to
[0, omega_max]. Gains: pd_controller.yaml beside this file (ROS parameters, overridable). The
vehicle (vehicle.*) comes from the run: quad_bringup's params file gives it to every node.

Rotors (docs/MODEL.md 1.6): U1 = k sum w_i^2, U2 = l k (w4^2 - w2^2), U3 = l k (w3^2 - w1^2),
U4 = b (-w1^2 + w2^2 - w3^2 + w4^2).
"""

import math
import os
import sys

import numpy as np
import rclpy
import yaml
from nav_msgs.msg import Odometry
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

GAINS_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'pd_controller.yaml')
VEHICLE = ('mass', 'g', 'k_thrust', 'b_drag', 'arm_length', 'ixx', 'iyy', 'izz', 'omega_max')
ROTORS = ['rotor_1', 'rotor_2', 'rotor_3', 'rotor_4']
ODOM_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
REFERENCE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp_ns(stamp):
    """Return a builtin_interfaces/Time in integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def euler_of(q):
    """Return ZYX roll, pitch, yaw [rad] and the rotation matrix world <- body of a quaternion."""
    x, y, z, w = q.x, q.y, q.z, q.w
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    roll = math.atan2(r[2, 1], r[2, 2])
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    yaw = math.atan2(r[1, 0], r[0, 0])
    return roll, pitch, yaw, r


def wrap(a):
    """Return an angle wrapped into [-pi, pi) [rad]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PdController(Node):
    """Answer each odom with rotor speeds from a PD law (module docstring)."""

    def __init__(self):
        """Declare the gains (defaults from GAINS_FILE) and the vehicle, subscribe, publish."""
        super().__init__('pd_controller')
        with open(GAINS_FILE, encoding='utf-8') as f:
            gains = yaml.safe_load(f)['pd_controller']['ros__parameters']
        flat = {f'{group}.{k}': v for group, vals in gains.items() if isinstance(vals, dict)
                for k, v in vals.items()}
        flat['max_tilt'] = gains['max_tilt']
        self.g = {name: self.declare_parameter(name, float(v)).value for name, v in flat.items()}
        self.v = {}
        for name in VEHICLE:   # typed, without a default: the run must give it
            self.declare_parameter(f'vehicle.{name}', Parameter.Type.DOUBLE)
            try:
                self.v[name] = self.get_parameter(f'vehicle.{name}').value
            except ParameterUninitializedException:
                raise ValueError(f'parameter vehicle.{name} not given (quad_bringup '
                                 "--controller-cmd gives the run's vehicle to every node)"
                                 ) from None
        self.points = {}     # [ns] -> (position, velocity, acceleration (3,), yaw [rad])
        self.waiting = None  # the newest odom not answered yet: its reference point is to come
        self.pub = self.create_publisher(JointState, 'rotor_cmd', ODOM_QOS)
        self.create_subscription(MultiDOFJointTrajectory, 'reference', self.on_reference,
                                 REFERENCE_QOS)
        self.create_subscription(Odometry, 'odom', self.on_odom, ODOM_QOS)

    def on_reference(self, msg):
        """Keep every point of a chunk by the time it applies to [ns of simulation time]."""
        t0 = stamp_ns(msg.header.stamp)
        for p in msg.points:
            tr = p.transforms[0]
            q = tr.rotation
            yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
            vel = p.velocities[0].linear if p.velocities else None
            acc = p.accelerations[0].linear if p.accelerations else None
            self.points[t0 + stamp_ns(p.time_from_start)] = (
                np.array([tr.translation.x, tr.translation.y, tr.translation.z]),
                np.array([vel.x, vel.y, vel.z]) if vel else np.zeros(3),
                np.array([acc.x, acc.y, acc.z]) if acc else np.zeros(3), yaw)
        if self.waiting is not None:
            self.answer()

    def on_odom(self, msg):
        """Take the state; answer it now if its reference point is here, else once it is."""
        self.waiting = msg   # an older state still unanswered is of no use any more
        self.answer()

    def answer(self):
        """
        Answer the waiting state with rotor speeds stamped with its stamp, if its reference
        point has arrived. The generator publishes the chunks ahead of the plant, but on a busy
        machine a chunk can come after the state it covers: waiting for it (in lockstep the
        plant waits for this answer) keeps the run the same however busy the machine is;
        guessing (holding the last point) flew another run then.
        """
        msg = self.waiting
        t = stamp_ns(msg.header.stamp)
        ref = self.points.pop(t, None)
        if ref is None:
            return
        self.waiting = None
        pos = np.array([msg.pose.pose.position.x, msg.pose.pose.position.y,
                        msg.pose.pose.position.z])
        roll, pitch, yaw, r = euler_of(msg.pose.pose.orientation)
        lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
        vel = r @ np.array([lin.x, lin.y, lin.z])        # body FLU -> world ENU
        if len(self.points) > 4000:   # forget the points of steps gone by
            self.points = {k: p for k, p in self.points.items() if k > t}
        w = self.control(pos, vel, (roll, pitch, yaw), (ang.x, ang.y, ang.z), ref)
        cmd = JointState(name=ROTORS, velocity=[float(x) for x in w])
        cmd.header.stamp = msg.header.stamp        # the stamping rule: the state's own stamp
        self.pub.publish(cmd)

    def control(self, pos, vel, euler, rates, ref):
        """Return rotor speeds [rad/s] (4,) for a state and a reference point."""
        g, v = self.g, self.v
        p_ref, v_ref, a_ref, yaw_ref = ref
        roll, pitch, yaw = euler
        a = a_ref + g['pos.kp'] * (p_ref - pos) + g['pos.kd'] * (v_ref - vel)
        tilt = g['max_tilt']
        roll_d = max(-tilt, min(tilt, (a[0] * math.sin(yaw) - a[1] * math.cos(yaw)) / v['g']))
        pitch_d = max(-tilt, min(tilt, (a[0] * math.cos(yaw) + a[1] * math.sin(yaw)) / v['g']))
        u1 = v['mass'] * (v['g'] + a[2]) / max(math.cos(roll) * math.cos(pitch), 0.5)
        u2 = v['ixx'] * (g['att.kp'] * (roll_d - roll) - g['att.kd'] * rates[0])
        u3 = v['iyy'] * (g['att.kp'] * (pitch_d - pitch) - g['att.kd'] * rates[1])
        u4 = v['izz'] * (g['yaw.kp'] * wrap(yaw_ref - yaw) - g['yaw.kd'] * rates[2])
        k, b, arm = v['k_thrust'], v['b_drag'], v['arm_length']
        c, r_, p_, y_ = u1 / (4 * k), u2 / (2 * arm * k), u3 / (2 * arm * k), u4 / (4 * b)
        w2 = np.array([c - p_ - y_, c - r_ + y_, c + p_ - y_, c + r_ + y_])
        return np.sqrt(np.clip(w2, 0.0, v['omega_max'] ** 2))


def main(args=None):
    """Run pd_controller until SIGINT (the Jazzy main() shape)."""
    rclpy.init(args=args)
    node = None
    try:
        node = PdController()
        rclpy.spin(node)
    except ValueError as exc:
        print(f'pd_controller: {exc}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
