"""
Command-line conventions shared by the package's executables (no rclpy).

Exit codes: 0 success, 1 other failure, 2 bad usage or bad input (one line, no traceback);
plant_sim also 3 timed out waiting for a peer (lockstep timeout) and 4 the vehicle diverged.
"""

import argparse
import collections
import signal

EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2
EXIT_SILENT, EXIT_DIVERGED = 3, 4
# the nodes of a quad_bringup graph (docs/INTERFACES.md), in the order quad_sim.graph starts them
GRAPH_NODES = ('bag_recorder', 'bsmc_controller', 'trajectory_generator', 'plant_sim')


class UsageError(Exception):
    """Bad input: str() is the one line to print; exit 2."""


class ServiceError(Exception):
    """A node was found but a service call to it did not complete; exit 1."""


def closest(name, known):
    """Return the known name closest to name (difflib, ratio >= 0.6), or None."""
    import difflib
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=1, cutoff=0.6)
    return close[0] if close else None


def did_you_mean(name, known):
    """Return " (did you mean 'X'?)" for the known name closest to name, or ''."""
    close = closest(name, known)
    return f' (did you mean {close!r}?)' if close else ''


def unknown_text(what, name, known):
    """Return "unknown WHAT 'NAME' (did you mean 'X'? known: ...)": the closest known name,
    if one is close, and the known names (the first 60)."""
    known = sorted(str(k) for k in known)
    close = closest(name, known)
    hint = f'did you mean {close!r}? ' if close else ''
    listed = ', '.join(known[:60]) + (f', ... ({len(known)} in all)' if len(known) > 60 else '')
    return f'unknown {what} {name!r} ({hint}known: {listed or "none"})'


class UsageParser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line and exit EXIT_USAGE; a value outside an
    option's choices gets a "did you mean"."""

    def error(self, message):
        """Print one line pointing at --help and exit 2."""
        self.exit(EXIT_USAGE, f'{self.prog}: {message} (see --help)\n')

    def print_help(self, file=None):
        """argparse's help, flushed here: into a closed pipe (| head) it ends quietly. Left to
        the interpreter's exit, a buffered stdout (PYTHONUNBUFFERED unset) failed there with
        "Exception ignored ... BrokenPipeError" and exit 120 (a clean-environment CI run,
        2026-12-25)."""
        import sys
        try:
            super().print_help(file)
            (file or sys.stdout).flush()
        except BrokenPipeError:
            quiet_closed_stdout()

    def _check_value(self, action, value):
        # argparse's own check, with unknown_text's message (its name is stable since 3.2)
        if action.choices is not None and value not in action.choices:
            what = (action.dest if action.option_strings else 'choice').replace('_', ' ')
            raise argparse.ArgumentError(action, unknown_text(what, value, action.choices))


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


def interruptible():
    """
    Make SIGINT raise KeyboardInterrupt in this process, as in an interactive shell. A process
    started with SIGINT ignored (a background job of a non-interactive shell, as CI scripts
    start them) inherits that, and Python then leaves it ignored: a proof run's `kill -INT`
    of quad_sweep flew all 400 cells and exited 0. For the command-line paths that promise
    what Ctrl-C leaves behind.
    """
    import signal
    signal.signal(signal.SIGINT, signal.default_int_handler)


STEP0_LINE = 'step 0 now'   # plant_sim's log line as its first step begins (quad_sim.graph)
# A node process quad_sim.graph starts before its parameters are written (quad_sim.graph.
# prestart) has PARAMS_GATE_ENV=1 in its environment: once its modules are imported, it waits
# for PARAMS_GATE_LINE on its stdin before rclpy reads the params file (ros_common.init_ros).
PARAMS_GATE_ENV = 'QUAD_SIM_PARAMS_GATE'
PARAMS_GATE_LINE = 'parameters written'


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


# -- --help of the nodes: generated from the specs and topics a node declares (no rclpy) ---
HELP_FLAGS = ('-h', '--help')


def help_requested(args=None):
    """Return True if the command line (args as rclpy.init takes them, program name first;
    None: sys.argv) asks for --help before any --ros-args."""
    import sys
    ours, _ = split_ros_args(sys.argv if args is None else args)
    return any(a in HELP_FLAGS for a in ours[1:])


# One topic of a node: name (relative unless it starts with /), 'pkg/msg/Type', the name of
# its QoS profile in quad_sim.ros_common (DATA, LATCHED), 'publishes' or 'subscribes', and
# what it carries (units).
Topic = collections.namedtuple('Topic', 'name type qos direction content')


def spec_type(spec):
    """Return the ROS type of a ParamSpec as a user reads it: double, integer, bool, string,
    double[3]."""
    return {'float': 'double', 'int': 'integer', 'bool': 'bool', 'str': 'string',
            'floats': f'double[{spec.size}]'}[spec.kind]


def spec_range(spec):
    """Return the allowed values of a ParamSpec: [lo, hi], >= lo, the choices, true|false."""
    import math
    if spec.kind == 'bool':
        return 'true|false'
    if spec.kind == 'str':
        return '|'.join(spec.choices) if spec.choices else 'any'
    def num(v):
        return str(int(v)) if spec.kind == 'int' else f'{v:g}'
    lo, hi = math.isfinite(spec.lo), math.isfinite(spec.hi)
    if lo and hi:
        return f'[{num(spec.lo)}, {num(spec.hi)}]'
    if lo:
        return f'>= {num(spec.lo)}'
    if hi:
        return f'<= {num(spec.hi)}'
    return 'any'


def param_text(value):
    """Return a parameter value as a ROS params file spells it (true, 0.001, [1.0, 2.0])."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(param_text(v) for v in value) + ']'
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


def _columns(rows, indent='  '):
    """Return rows of cells as aligned lines (the last cell is not padded)."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    return [indent + '  '.join(c.ljust(w) for c, w in zip(r, widths)) + '  ' + r[-1]
            for r in rows]


def node_help(name, summary, topics, specs, values, read_only=(), exits=''):
    """
    Return a node's --help text: usage, summary, its topics, every parameter with type,
    default, unit and range (from the ParamSpecs the node declares), and the exit codes.

    :param topics: Topic of every topic the node publishes or subscribes
    :param values: {name: default}, as the node declares them
    :param read_only: names that cannot be set after start
    """
    lines = [f'usage: {name} [--help] [--ros-args [-p NAME:=VALUE ...] '
             '[--params-file FILE ...] [-r __ns:=/NAMESPACE]]', '', summary.strip(), '',
             'topics (relative names resolve in the node\'s namespace):']
    lines += _columns([(t.direction, t.name, t.type, t.qos, t.content) for t in topics])
    ro = set(read_only)
    note = ('all read-only after start' if ro >= {s.name for s in specs} else
            'settable at run time unless marked read-only')
    lines += ['', f'parameters ({len(specs)}, with the defaults the node declares; {note}):']
    rows = [('name', 'type', 'default', 'unit', 'range', 'description')]
    for s in specs:
        desc = s.description + (' (read-only)' if s.name in ro and note[0] == 's' else '')
        rows.append((s.name, spec_type(s), param_text(values[s.name]), s.unit, spec_range(s),
                     desc))
    lines += _columns(rows)
    if exits:
        lines += ['', f'exit codes: {exits}']
    return '\n'.join(lines) + '\n'


def quiet_closed_stdout():
    """After a BrokenPipeError on stdout (its reader, e.g. head, has quit): point stdout at
    /dev/null, so that nothing more fails or prints a traceback at exit."""
    import os
    import sys
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def process_age():
    """Return the seconds since this process started (Linux: /proc/self/stat; elsewhere 0.0),
    so that a timeout a user gives can count its start-up too."""
    import os
    import time
    try:
        with open('/proc/self/stat', encoding='ascii') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        start = int(fields[19]) / os.sysconf('SC_CLK_TCK')   # field 22: starttime [ticks]
        return max(time.clock_gettime(time.CLOCK_BOOTTIME) - start, 0.0)
    except (OSError, ValueError, IndexError, AttributeError):
        return 0.0


def answer_help(text, args=None):
    """
    If the command line asks for --help, print text() (a callable, so that nothing is
    loaded otherwise) and return True; a closed stdout (| head) ends it quietly.
    """
    import sys
    if not help_requested(args):
        return False
    try:
        sys.stdout.write(text())
        sys.stdout.flush()
    except BrokenPipeError:
        quiet_closed_stdout()
    return True
