"""
trajectory_generator: publishes the reference of docs/MODEL.md 5 ahead of simulation time.

reference (trajectory_msgs/MultiDOFJointTrajectory, transient-local): chunks of `horizon`
points, one per step (plant.dt apart), header.stamp = time of the first point. A chunk is
published when /clock passes the middle of the previous one, so the controller always has the
point of the step it answers. reference_path (nav_msgs/Path, transient-local): the whole
desired path for viewers. Parameters trajectory.kind and its shape parameters
trajectory.<name> (units in the descriptors).
"""


import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_sim.cdr import stamp, stamp_ns
from quad_sim.cli import EXIT_USAGE
from quad_sim.config import ConfigError, validate
from quad_sim.frames import euler_to_quat, step_time, steps_of
from quad_sim.messages import reference_msg, WORLD_FRAME
from quad_sim.nodes.trajectory_spec import NODE_NAME, TRAJ_SPECS, trajectory_defaults
from quad_sim.readiness import Announcer
from quad_sim.ros_common import (CdrTemplate, current_values, declare_specs,
                                 flush_publishers, LATCHED_QOS, recent_qos, run_node, set_stamp,
                                 SimTime, spin_taking, Taker, Takers)
from quad_sim.trajectories import N_REF, R_A, R_DDPSI, R_DPSI, R_P, R_PSI, R_V, TRAJ_PARAMS, \
    traj_eval, trajectory_array

# [s] wall time between bursts of taking /clock; a chunk is half a chunk ahead, so at 1 ms
# steps this leaves 50 steps of slack for 5 ms of latency even at 10x real time
BATCH_PERIOD = 0.005


# the float64 fields of a reference point that messages.reference_msg sets, in chunk_values order
POINT_FIELDS = tuple([f'transforms.0.translation.{a}' for a in 'xyz']
                     + [f'transforms.0.rotation.{a}' for a in 'xyzw']
                     + [f'velocities.0.linear.{a}' for a in 'xyz'] + ['velocities.0.angular.z']
                     + [f'accelerations.0.linear.{a}' for a in 'xyz']
                     + ['accelerations.0.angular.z'])
TEMPLATE_MAX_POINTS = 2000  # longer chunks are built as messages (template set-up grows as n^2)


def chunk_values(rows):
    """Return the POINT_FIELDS values of every reference row, as messages.reference_msg sets."""
    v = np.empty((len(rows), len(POINT_FIELDS)))
    v[:, 0:3] = rows[:, R_P:R_P + 3]
    q = np.empty(4)
    for i in range(len(rows)):
        euler_to_quat(0.0, 0.0, rows[i, R_PSI], q)
        v[i, 3:7] = q
    v[:, 7:10] = rows[:, R_V:R_V + 3]
    v[:, 10] = rows[:, R_DPSI]
    v[:, 11:14] = rows[:, R_A:R_A + 3]
    v[:, 14] = rows[:, R_DDPSI]
    return v.ravel().tolist()


class TrajectoryNode(Node):
    """Reference generator; the math is quad_sim.trajectories.traj_eval."""

    def __init__(self, **kwargs):
        """Declare parameters and publish the first chunk and the path."""
        super().__init__(NODE_NAME, **kwargs)
        declare_specs(self, TRAJ_SPECS, trajectory_defaults(),
                      read_only=[s.name for s in TRAJ_SPECS])
        v = validate(TRAJ_SPECS, current_values(self, TRAJ_SPECS), 'parameters')
        kind = v['trajectory.kind']
        try:
            self.kind, self.tp = trajectory_array(
                kind, {n: v[f'trajectory.{n}'] for n in TRAJ_PARAMS[kind]})
        except ValueError as exc:
            raise ConfigError(f'parameters: trajectory: {exc}') from None
        self.dt_ns = int(round(v['plant.dt'] * 1e9))
        self.horizon = v['horizon']
        self.duration = v['duration']
        # steps of the flight, as the plant counts them: no chunk starts after the last one,
        # so the bag ends with the flight
        self.n_steps = steps_of(v['duration'], v['plant.dt'])
        self.pub_ref = self.create_publisher(MultiDOFJointTrajectory, 'reference', LATCHED_QOS)
        self.pub_path = self.create_publisher(Path, 'reference_path', LATCHED_QOS)
        # only the newest /clock, taken once per burst (BATCH_PERIOD; ros_common.Taker): the
        # ones between two bursts are overwritten in the middleware instead of each taken
        # into a Python callback; measured (real-time 20 s circle): this process used 98-104
        # us of CPU a step taking every /clock through the executor, 58-82 us so (most of it
        # now the middleware receiving each /clock, which keep-last 1 does not spare)
        self.takers = Takers()
        clock = self.takers.add(Taker(self, Clock, '/clock', recent_qos(1)), self._on_clock)
        self.sim_time = SimTime(self)  # use_sim_time: fed from the subscription above
        self.next_k = 0
        self.chunks = 0
        self.clocks = 0
        self._publish_path(v['path_period'])
        self._chunk = self._chunk_template()
        self._publish_chunk()
        # readiness (quad_sim.readiness): no minimum of its own, until the first /clock
        self.announcer = Announcer(self, {}, lambda: self.clocks > 0, [clock])

    def destroy_node(self):
        """Destroy the /clock subscription, then the node."""
        self.takers.destroy()
        return super().destroy_node()

    def _rows(self, k0, n):
        rows = np.empty((n, N_REF))
        for i in range(n):
            traj_eval(self.kind, self.tp, step_time(k0 + i, self.dt_ns), rows[i])
        return rows

    def _chunk_template(self):
        """
        Return a CdrTemplate of a reference chunk (only the stamp and the values change from
        one chunk to the next), or None to build messages: when the bytes it packs differ
        from reference_msg's for the first chunk, or for very long chunks.
        """
        from rclpy.serialization import deserialize_message
        if self.horizon > TEMPLATE_MAX_POINTS:
            return None
        rows = self._rows(0, self.horizon)
        tpl = CdrTemplate(reference_msg(rows, 0, self.dt_ns), 'header.stamp',
                          [f'points.{i}.{f}' for i in range(self.horizon) for f in POINT_FIELDS])
        if not tpl.raw:
            return None
        data = tpl.pack(0, chunk_values(rows))
        if deserialize_message(data, MultiDOFJointTrajectory) != reference_msg(rows, 0,
                                                                              self.dt_ns):
            return None
        return tpl

    def _publish_chunk(self):
        """Publish the chunk starting at next_k; return False if the flight ends before it."""
        k0 = self.next_k
        if self.n_steps is not None and k0 >= self.n_steps and k0 > 0:
            return False
        rows = self._rows(k0, self.horizon)
        if self._chunk is not None:
            self.pub_ref.publish(self._chunk.pack(k0 * self.dt_ns, chunk_values(rows)))
        else:
            self.pub_ref.publish(reference_msg(rows, k0 * self.dt_ns, self.dt_ns))
        self.next_k = k0 + self.horizon
        self.chunks += 1
        return True

    def _publish_path(self, period):
        horizon = self.duration if self.duration > 0 else 60.0
        path = Path()
        path.header.frame_id = WORLD_FRAME
        ref = np.empty(N_REF)
        q = np.empty(4)
        for t in np.arange(0.0, horizon + 1e-9, period):
            traj_eval(self.kind, self.tp, float(t), ref)
            ps = PoseStamped()
            ps.header.frame_id = WORLD_FRAME
            set_stamp(ps.header.stamp, int(round(t * 1e9)))
            ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (
                float(ref[0]), float(ref[1]), float(ref[2]))
            euler_to_quat(0.0, 0.0, ref[R_PSI], q)
            o = ps.pose.orientation
            o.x, o.y, o.z, o.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
            path.poses.append(ps)
        self.pub_path.publish(path)

    def _on_clock(self, data):
        try:
            t = stamp(data)
        except ValueError:
            t = stamp_ns(deserialize_message(data, Clock).clock)
        self.clocks += 1
        self.sim_time.set(t)
        k = t // self.dt_ns
        # keep at least half a chunk ahead of the plant
        while k + self.horizon // 2 >= self.next_k:
            if not self._publish_chunk():
                break

    def flush(self, timeout=5.0):
        """Wait until every subscriber acknowledged what was published."""
        flush_publishers((self.pub_ref, self.pub_path), timeout)


def _run(node, executor, stop):
    spin_taking(executor, stop, node.takers.take, BATCH_PERIOD)


def _finish(node, code):
    if rclpy.ok():
        node.flush()
    return code


def main(args=None):
    """Run trajectory_generator."""
    return run_node(NODE_NAME, lambda stop: TrajectoryNode(), _run, {ConfigError: EXIT_USAGE},
                    _finish, args)


if __name__ == '__main__':
    from quad_sim.ros_common import exit_process
    exit_process(main())
