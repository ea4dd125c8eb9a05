"""
The floor of a lockstep step: a round trip between two processes over DDS, the graph's
critical path without the work (quad_bsmc.apps.bench prints it beside the graph's step).

The parent publishes a serialised nav_msgs/Odometry on `bench_ping` and waits for the
sensor_msgs/JointState stamped with it on `bench_pong`, which a child process (this module
run as `python -m quad_bsmc.apps.bench_pingpong pong`) sends back from its callback: the same
message types, QoS (DATA_QOS), serialised templates and executor (rclpy's EventsExecutor) as
plant_sim and bsmc_controller, with no subscriber besides the two. Nothing is asserted.
"""

import os
import subprocess
import sys
import time

PING, PONG = 'bench_ping', 'bench_pong'
WARM_UP = 200      # round trips before the timed ones (first-call costs, DDS buffers)
READY_TIMEOUT = 60.0  # [s] wall time for the child to start and both sides to match


def _odom_template():
    import numpy as np

    from quad_sim.cdr import ODOM_FIELDS
    from quad_sim.frames import N_ODOM
    from quad_sim.messages import odom_msg
    from quad_sim.ros_common import CdrTemplate
    return CdrTemplate(odom_msg(np.zeros(N_ODOM), 0), 'header.stamp', ODOM_FIELDS)


def pong_main():
    """The child: answer every ping with a JointState stamped like it."""
    import rclpy
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    from quad_sim.cdr import stamp
    from quad_sim.ros_common import (DATA_QOS, init_ros, make_executor, rotor_joint_template,
                                     spin_until_stopped)
    stop = init_ros()
    node = rclpy.create_node('bench_pong')
    pub = node.create_publisher(JointState, PONG, DATA_QOS)
    tpl = rotor_joint_template()
    values = [0.0] * 8

    def on_ping(data):
        tpl.publish(pub, stamp(data), values)
    node.create_subscription(Odometry, PING, on_ping, DATA_QOS, raw=True)
    executor = make_executor(node)
    print('bench_pong: ready', flush=True)
    spin_until_stopped(executor, stop)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def round_trip(n, env):
    """Return the wall time [s] of one round trip, the mean over n after WARM_UP."""
    import rclpy
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    from quad_sim.cdr import stamp
    from quad_sim.ros_common import DATA_QOS, ensure_env, make_executor
    ensure_env()
    child = subprocess.Popen([sys.executable, '-m', 'quad_bsmc.apps.bench_pingpong', 'pong'],
                             env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                             text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
    try:
        child.stdout.readline()
        node = rclpy.create_node('bench_ping', context=ctx)
        pub = node.create_publisher(Odometry, PING, DATA_QOS)
        got = []
        node.create_subscription(JointState, PONG, lambda d: got.append(stamp(d)), DATA_QOS,
                                 raw=True)
        executor = make_executor(node)
        end = time.monotonic() + READY_TIMEOUT
        while (pub.get_subscription_count() < 1 or node.count_publishers(PONG) < 1) \
                and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        tpl = _odom_template()
        end = time.monotonic() + READY_TIMEOUT
        values = [0.0] * len(tpl.fields)
        t0 = None
        for k in range(WARM_UP + n):
            if k == WARM_UP:
                t0 = time.perf_counter()
            tpl.publish(pub, k, values)
            while not got or got[-1] != k:
                if time.monotonic() > end:
                    raise RuntimeError(f'no answer to ping {k} within {READY_TIMEOUT:g} s')
                executor.spin_once(timeout_sec=1.0)
        per = (time.perf_counter() - t0) / n
        node.destroy_node()
        return per
    finally:
        rclpy.try_shutdown(context=ctx)
        child.terminate()
        child.wait(timeout=30)


if __name__ == '__main__':
    if sys.argv[1:] == ['pong']:
        from quad_sim.ros_common import exit_process
        exit_process(pong_main())
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '157'))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    print(f'round trip: {round_trip(5000, env) * 1e3:.3f} ms')
