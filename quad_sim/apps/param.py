"""
quad_param: list, get, set, dump and load the parameters of a running node, like ros2 param.

It calls the node's parameter services (rcl_interfaces ListParameters, DescribeParameters,
GetParameters, SetParameters, SetParametersAtomically; quad_sim.param_services). Where a graph's
bag_recorder runs in our ROS domain, its parameter relay (quad_sim.param_relay) makes the
calls, and quad_param starts no ROS at all: a participant joining a running graph stalled its
real-time loop (README Benchmarks). Elsewhere, with ROS arguments or with --direct, every
invocation creates its own short-lived node with a unique name in a private context.

    quad_param list bsmc_controller [PREFIX]        names, types, descriptions with units
    quad_param get bsmc_controller bsmc.z.k1        the value, as YAML (usable by set)
    quad_param set bsmc_controller bsmc.z.k1 4.0    VALUE is parsed as a YAML scalar or list
    quad_param dump bsmc_controller [--output F]    a params YAML (node: ros__parameters: ...)
    quad_param load bsmc_controller F               set the file's values, all or none

VALUE is read as the config files are (1e-3 is a double, -0.5 and -inf are values, not
options); nan and inf (any spelling) are refused as not finite. An integer VALUE for a double
parameter is sent as a double (``set ... k1 4`` works), and a string parameter takes VALUE as
it is written. --timeout counts from the start of quad_param, so a missing node is reported
within it. Output into a closed pipe (``| head``) ends quietly. A set the node rejects prints the node's
reason. Bad input (node not found within --timeout, unknown parameter, wrong type, rejected
value, bad file) prints one line on stderr and exits 2; a service that stops answering
exits 1.
"""

import argparse
import math
import re
import sys
import time

from quad_sim.cli import (EXIT_FAIL, EXIT_OK, EXIT_USAGE, process_age, quiet_closed_stdout,
                          ServiceError, split_ros_args, UsageError, UsageParser)

# quad_sim.param_services.COMMANDS, named here so that a call through the relay imports no
# more than quad_sim.param_relay: measured, the services module's imports (yaml,
# quad_sim.config) were 61 of the 80 ms quad_param spent importing, on a core a real-time
# flight needs (test_param_cli checks the two agree)
COMMAND_NAMES = ('list', 'get', 'set', 'dump', 'load')

# a command-line word that is a negative number (-0.5, -1e-3, -inf, -.inf) is a VALUE,
# not an option (argparse alone takes only -1 and -0.5 as numbers)
_NEGATIVE_NUMBER = re.compile(r'^-(\d[\d_]*\.?\d*([eE][-+]?\d+)?|\.\d+([eE][-+]?\d+)?'
                              r'|\.?inf|\.?infinity|\.?nan)$', re.I)
# [s] wall time the relay may take per --timeout of quad_param: a set makes three calls, each
# within --timeout, and a call unanswered at first is sent again
RELAY_WAIT = 4.0


def parse_args(argv):
    """Parse the command line (ROS arguments already removed)."""
    ap = UsageParser(
        prog='quad_param',
        description='List, get, set, dump or load the parameters of a running ROS 2 node '
                    'through its parameter services (like ros2 param).',
        epilog='examples:\n'
               '  quad_param list bsmc_controller bsmc.z\n'
               '  quad_param get bsmc_controller bsmc.z.k1\n'
               '  quad_param set bsmc_controller bsmc.z.k1 4.0\n'
               '  quad_param set bsmc_controller law smc\n'
               '  quad_param dump bsmc_controller --output gains.yaml\n'
               '  quad_param load bsmc_controller gains.yaml\n'
               'exit status: 0 success, 2 bad input or a rejected value, 1 other failures',
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap._negative_number_matcher = _NEGATIVE_NUMBER   # argparse's own test, widened
    ap.add_argument('command', choices=COMMAND_NAMES, help='what to do')
    ap.add_argument('node', help='node name, e.g. bsmc_controller or /ns/bsmc_controller')
    ap.add_argument('name', nargs='?', help='parameter name (list: a prefix; load: the FILE)')
    ap.add_argument('value', nargs='?', help='set: the new value, read as YAML')
    ap.add_argument('--output', '-o', help='dump: write to this file instead of stdout')
    ap.add_argument('--timeout', type=float, default=10.0,
                    help='seconds to find the node (counted from the start of quad_param) '
                         'and to wait for each answer (default 10)')
    ap.add_argument('--direct', action='store_true',
                    help='make the calls from a DDS participant of our own even where a '
                         "graph's parameter relay (bag_recorder) serves the domain")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.timeout) and args.timeout > 0.0):
        ap.error('--timeout: must be > 0')
    if args.command != 'set' and args.value is not None:
        ap.error(f'{args.command}: unexpected argument {args.value!r}')
    if args.output and args.command != 'dump':
        ap.error('--output goes with dump')
    return args


def run(args, ros_args=(), out=None, started=None):
    """
    Run one command and return the exit code: through the graph's parameter relay
    (quad_sim.param_relay, served by bag_recorder) when one serves our ROS domain, else in a
    private context with a uniquely named node of our own.

    :param started: time.monotonic() that --timeout counts from (default now)

    :raises UsageError, ServiceError: as the commands do
    """
    started = time.monotonic() if started is None else started
    out = out or sys.stdout
    if not (ros_args or args.direct):
        from quad_sim.param_relay import ask
        answer = ask(args, started, RELAY_WAIT * args.timeout)
        if answer is not None:
            out.write(answer.get('out') or '')
            if answer.get('error'):
                raise (UsageError if answer['code'] == EXIT_USAGE else ServiceError)(
                    answer['error'])
            return answer['code']
    from quad_sim.param_services import COMMANDS, full_node_name, ParamClient
    from quad_sim.ros_common import ToolNode
    fqn = full_node_name(args.node)
    with ToolNode('quad_param', ros_args) as (node, executor):
        client = ParamClient(node, executor, fqn, args.timeout, started)
        return COMMANDS[args.command](client, args, out)


def main(argv=None):
    """Run quad_param."""
    started = time.monotonic() - (process_age() if argv is None else 0.0)
    argv, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    try:
        args = parse_args(argv)
        code = run(args, ros_args, started=started)
        sys.stdout.flush()   # a closed pipe shows here, not at exit
        return code
    except BrokenPipeError:   # | head has quit: what it read is all it wanted
        quiet_closed_stdout()
        return EXIT_OK
    except UsageError as exc:
        print(f'quad_param: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except ServiceError as exc:
        print(f'quad_param: {exc}', file=sys.stderr)
        return EXIT_FAIL
    except KeyboardInterrupt:
        print('quad_param: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
