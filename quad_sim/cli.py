"""
Command-line conventions shared by the package's executables (no rclpy).

Exit codes: 0 success, 1 other failure, 2 bad usage or bad input (one line, no traceback);
plant_sim also 3 a peer went silent (lockstep timeout) and 4 the vehicle diverged.
"""

import argparse
import signal

EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2
EXIT_SILENT, EXIT_DIVERGED = 3, 4
# the nodes of a quad_bringup graph (docs/INTERFACES.md), in the order quad_sim.graph starts them
GRAPH_NODES = ('bag_recorder', 'bsmc_controller', 'trajectory_generator', 'plant_sim')


class UsageError(Exception):
    """Bad input: str() is the one line to print; exit 2."""


class UsageParser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line and exit EXIT_USAGE."""

    def error(self, message):
        """Print one line pointing at --help and exit 2."""
        self.exit(EXIT_USAGE, f'{self.prog}: {message} (see --help)\n')


def plain(obj):
    """
    Return obj as plain JSON data: numpy scalars and arrays become numbers and lists, and
    non-finite floats (a metric that is undefined, e.g. a chattering index of a run shorter
    than its window) become None, so that the text is strict JSON (RFC 8259 has no NaN).
    """
    import math
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if hasattr(obj, 'tolist'):
        return plain(obj.tolist())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    return str(obj)


def json_text(obj, indent=2):
    """Return obj (see plain()) as strict JSON text."""
    import json
    return json.dumps(plain(obj), indent=indent, allow_nan=False)


def signal_name(signum):
    """Return the name of a signal number ('SIGTERM'), or 'signal N' if it has none."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f'signal {signum}'


def split_ros_args(argv):
    """Return (our arguments, ['--ros-args', ...] or []) of a command line."""
    argv = list(argv)
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i:]
    return argv, []


def ready_line(node):
    """Return the line a node prints on stdout once it is set up and spinning (its kernels
    compiled, its publishers and subscriptions created): quad_sim.graph waits for it."""
    return f'{node}: ready'


def without_path(path, why):
    """Return the error text why without a leading 'PATH: ' (the bag reader's errors name
    the bag already)."""
    why = str(why)
    return why[len(path) + 2:] if why.startswith(f'{path}: ') else why


def about(path, why):
    """Return the one line 'PATH: WHY', naming the path once."""
    return f'{path}: {without_path(path, why)}'
