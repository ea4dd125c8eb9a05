"""
The scheduling of a real-time flight's loop (config/realtime.yaml): plant_sim and the
controller under SCHED_FIFO, above every normal process, where the system permits it.

Why, measured (2026-12-24, README Benchmarks): on two cores a real-time flight needs about 1.3
of them, and whatever starts beside it (a quad_param call, a test) made the loop wait for a
core: odometry reached the controller up to 33-64 ms late, and a steady 30 ms of lag was
enough for the attitude loop to diverge with no command stale. Both processes wait on DDS
between steps (the plant on its step deadline, the controller on odometry), so a FIFO
priority takes the cores only while they work; what they leave runs the rest (the recorder's
messages queue in DDS). A user's --controller-cmd keeps the normal scheduler: a busy loop of
its own at a FIFO priority would hold a core for everyone.
"""

import os

from quad_sim.config import config_path, flatten, load_yaml, ParamSpec, validate

REALTIME_CONFIG = 'realtime.yaml'
REALTIME_SPECS = (
    ParamSpec('scheduling.fifo_priority', 'int', 'SCHED_FIFO priority of the loop in real '
              'time, 0 = the normal scheduler', '-', 0, 99),
)
LOOP_NODES = ('plant_sim', 'bsmc_controller')   # the processes on the odom -> rotor_cmd path


def fifo_priority():
    """
    Return the SCHED_FIFO priority of config/realtime.yaml (0: off).

    :raises ConfigError: the file is missing or the value is wrong (one line naming it)
    """
    path = config_path(REALTIME_CONFIG)
    return validate(REALTIME_SPECS, flatten(load_yaml(path)), path)['scheduling.fifo_priority']


def raise_priority(pid, priority):
    """
    Put process pid under SCHED_FIFO at priority; return None, or why the system refused
    (e.g. 'Operation not permitted': no CAP_SYS_NICE and no rtprio limit).

    The policy is set on the process's main thread; the threads it creates afterwards (rclpy's,
    Fast DDS's) inherit it, so call this before it starts ROS: right after it was started, when
    the interpreter is still importing (quad_sim.graph.Graph.start).
    """
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return exc.strerror or str(exc)
    return None
