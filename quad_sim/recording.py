"""
What config/recording.yaml says about a run's bag, and its check: the room a bag needs on its
file system, checked before anything starts (quad_sim.graph.run_graph, the graph suites).
"""

import os
import tempfile

from quad_sim.cli import UsageError
from quad_sim.config import config_path, load_yaml, ParamSpec, validate

RECORDING_CONFIG = 'recording.yaml'
RECORDING_SPECS = (
    ParamSpec('bag.bytes_per_sim_second', 'float', 'bag size per simulated second', 'B/s',
              1.0, 1e15),
    ParamSpec('bag.size_margin', 'float', 'factor on the estimated bag size', '-', 1.0, 1e6),
    ParamSpec('bag.min_free', 'float', 'free space needed besides the bag', 'B', 0.0, 1e18),
)


def recording_figures():
    """Return the figures of config/recording.yaml (bag size per simulated second [B/s], ...).

    :raises ConfigError: the file is missing or a value is wrong (one line naming it)
    """
    from quad_sim.config import flatten
    path = config_path(RECORDING_CONFIG)
    return validate(RECORDING_SPECS, flatten(load_yaml(path)), path)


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
