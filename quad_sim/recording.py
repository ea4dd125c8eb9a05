"""
What config/recording.yaml says about a run, and its checks: the room a bag needs on its file
system (checked before anything starts: quad_sim.graph.run_graph, the graph suites) and the
niceness that makes the recorder yield the CPU to the plant-controller loop in real time.
"""

import os
import tempfile

from quad_sim.cli import UsageError
from quad_sim.config import config_path, load_yaml, ParamSpec, validate

RECORDING_CONFIG = 'recording.yaml'
AUTOGROUP = '/proc/{pid}/autogroup'   # a process's autogroup and its niceness (sched(7))
RECORDING_SPECS = (
    ParamSpec('bag.bytes_per_sim_second', 'float', 'bag size per simulated second', 'B/s',
              1.0, 1e15),
    ParamSpec('bag.size_margin', 'float', 'factor on the estimated bag size', '-', 1.0, 1e6),
    ParamSpec('bag.min_free', 'float', 'free space needed besides the bag', 'B', 0.0, 1e18),
    ParamSpec('realtime.recorder_nice', 'int', 'nice increment of bag_recorder in real time',
              '-', 0, 19),
)


def recording_figures():
    """Return the figures of config/recording.yaml (bag size per simulated second [B/s], ...).

    :raises ConfigError: the file is missing or a value is wrong (one line naming it)
    """
    from quad_sim.config import flatten
    path = config_path(RECORDING_CONFIG)
    return validate(RECORDING_SPECS, flatten(load_yaml(path)), path)


def realtime_nice(node_params, figures=None):
    """
    Return {node name: nice increment} for a run: in real time the recorder yields the CPU to
    the plant-controller loop (realtime.recorder_nice), in lockstep nothing changes.

    :raises ConfigError: config/recording.yaml is wrong
    """
    if node_params['plant_sim'].get('lockstep', True):
        return {}
    figures = recording_figures() if figures is None else figures
    return {'bag_recorder': figures['realtime.recorder_nice']}


def lower_priority(pid, inc):
    """
    Make the process pid yield the CPU: its niceness inc above ours, and its autogroup's
    niceness inc.

    The niceness is its only thread's yet: Popen returns once the exec has happened, before the
    interpreter starts rclpy, and every thread the node starts later (DDS's among them)
    inherits it. With sched_autogroup on (Debian's kernels turn it on), a process in a session
    of its own (Graph.start: start_new_session) is weighed by the scheduler as a group of its
    own against the others, whatever its threads' niceness; the group's niceness is the one
    that counts then (sched(7), "The autogroup feature").
    """
    os.setpriority(os.PRIO_PROCESS, pid, min(19, os.getpriority(os.PRIO_PROCESS, 0) + inc))
    try:
        with open(AUTOGROUP.format(pid=pid), 'w', encoding='ascii') as f:
            f.write(str(min(19, inc)))
    except OSError:
        pass   # a kernel without autogroups


def bag_bytes_needed(duration, figures=None):
    """
    Return the free space [B] a run of duration [s] simulated needs on the bag's file system:
    bytes_per_sim_second x duration x size_margin + min_free (config/recording.yaml).
    """
    f = figures or recording_figures()
    return (f['bag.bytes_per_sim_second'] * duration * f['bag.size_margin']
            + f['bag.min_free'])


def _mb(n):
    return f'{n / 1e6:.1f} MB'


def check_bag_folder(folder, duration, statvfs=os.statvfs):
    """
    Check, before anything starts, that a bag of duration [s] can be written in folder: create
    it (and its parents), create and remove a file in it, and compare the free space with
    bag_bytes_needed().

    :param statvfs: os.statvfs (tests pass a fake)
    :raises UsageError: one line naming the folder and the problem
    :raises ConfigError: config/recording.yaml is wrong
    """
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise UsageError(f'{folder}: cannot create the bag folder: '
                         f'{exc.strerror or exc}') from None
    try:
        fd, probe = tempfile.mkstemp(prefix='.quad_bringup_probe_', dir=folder)
        os.close(fd)
        os.remove(probe)
    except OSError as exc:
        raise UsageError(f'{folder}: the bag folder is not writable: '
                         f'{exc.strerror or exc}') from None
    figures = recording_figures()
    need = bag_bytes_needed(duration, figures)
    try:
        st = statvfs(folder)
    except OSError as exc:
        raise UsageError(f'{folder}: cannot read the free space: {exc.strerror}') from None
    free = st.f_bavail * st.f_frsize
    if free < need:
        raise UsageError(
            f'{folder}: not enough free space for the bag: {_mb(free)} free, {_mb(need)} '
            f'needed ({duration:g} s x {figures["bag.bytes_per_sim_second"] / 1e3:g} kB per '
            f'simulated second x {figures["bag.size_margin"]:g} + {_mb(figures["bag.min_free"])}'
            f', {config_path(RECORDING_CONFIG)})')
