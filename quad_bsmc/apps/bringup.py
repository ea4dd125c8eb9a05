"""
quad_bringup: start plant_sim, bsmc_controller, trajectory_generator and bag_recorder as four
processes, fly a scenario, stop them all, print the metrics read back from the bag; the last
line says whether the real-time failsafe took over (and the stale commands), also in --json.
--controller-cmd COMMAND starts a controller of one's own in place of bsmc_controller (README
"Your own controller"; the template is examples/pd_controller.py).

This is the command line: it checks every input, turns the scenario into each node's
parameters (build_run) and hands them to the process supervisor, quad_sim.graph.run_graph
(which documents the faults and exit codes); --suite runs quad_bsmc.apps.suite.

Exit codes: 0 done, 1 a node failed (named on stderr), 2 bad input or an unusable bag folder,
4 the vehicle diverged, 128 + N when stopped by signal N (130 SIGINT, 143 SIGTERM); --suite:
quad_bsmc.apps.suite.
"""

import datetime
import os
import signal
import sys
import threading
import time

from quad_sim.cli import about, EXIT_FAIL, EXIT_USAGE, help_requested, json_text, \
    signal_name, UsageError, UsageParser
from quad_sim.config import ConfigError
from quad_sim.graph import check_command, EXIT_SIGNAL_BASE, prestart, run_graph

# What needs numba (the laws, the scenarios, the parameter building: 0.45 s of CPU to import
# numba here), the metrics (quad_bsmc.analysis, metrics_table, quad_sim.bag) and the suites
# (quad_bsmc.apps.suite) are imported where they are used, once the nodes are starting
# (quad_sim.graph.prestart): step 0 waits for the nodes, and this process's imports kept the
# second core idle before they started (measured 2026-12-24 and 25).


def parse_args(argv, laws=True):
    """
    Parse the command line.

    :param laws: check --law against the registry (which imports the laws' kernels); False:
        any name, for main()'s first look before the nodes start (it parses again after)
    """
    if laws:
        from quad_bsmc.laws import LAWS
    ap = UsageParser(
        prog='quad_bringup',
        description='Fly a scenario through the four-node ROS 2 graph, record it, print metrics.')
    ap.add_argument('--scenario', default='circle', help='scenario name (config/scenarios.yaml)')
    ap.add_argument('--law', choices=tuple(LAWS) if laws else None,
                    help="control law (default: the scenario's)")
    ap.add_argument('--mass', type=float, help='vehicle mass incl. payload [kg]')
    ap.add_argument('--wind', type=float, help='wind scale [-] (0 = calm, 1 = the paper bounds)')
    ap.add_argument('--duration', type=float, help='simulated time [s]')
    ap.add_argument('--realtime', action='store_true',
                    help='pace the plant by the wall clock instead of lockstep')
    ap.add_argument('--realtime-factor', type=float, default=1.0, metavar='F',
                    help='with --realtime: simulated seconds per wall second (below 1 for '
                    'a machine that cannot keep up)')
    ap.add_argument('--params-file', help='extra ROS parameter YAML for bsmc_controller '
                    '(e.g. quad_tune output)')
    ap.add_argument('--controller-cmd', metavar='COMMAND',
                    help='start COMMAND (shell words) in place of bsmc_controller, with the '
                    'same ROS arguments appended (--ros-args --params-file FILE); see the '
                    'README, "Your own controller"')
    ap.add_argument('--bag-dir', default='bags', help='folder in which the bag is created')
    ap.add_argument('--bag-name', help='bag directory name (default: scenario_law_time)')
    ap.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or 0)')
    ap.add_argument('--timeout', type=float, default=5.0,
                    help='lockstep: wall seconds without a command before the run stops')
    ap.add_argument('--json', action='store_true', help='print the metrics as JSON')
    ap.add_argument('--quiet', action='store_true', help="don't echo the nodes' logs")
    ap.add_argument('--suite', metavar='NAME', help='run a whole suite of config/scenarios.yaml '
                    "(e.g. 'paper') through the graph and write a report to --out")
    ap.add_argument('--in-process', action='store_true',
                    help='with --suite: fly the runs on the cores, without ROS (fast)')
    ap.add_argument('--out', default=os.path.join('docs', 'results'),
                    help='with --suite: report folder (README.md, results.json, figures/)')
    ap.add_argument('--only', metavar='NAMES', help='with --suite: comma-separated runs, '
                    'scenarios or groups to run (default: all)')
    ap.add_argument('--scheduler', metavar='ADDRESS',
                    help='with --suite: fly the graph runs on the workers of a Dask cluster '
                    '(tcp://HOST:8786), each in a free ROS domain of its worker, the bags back '
                    'here; with --in-process: the robustness map there')
    ap.add_argument('--no-figures', action='store_true', help='with --suite: skip the figures')
    ap.add_argument('--summary-figures', action='store_true',
                    help="with --suite: only the cross-run figures, not each run's")
    return ap.parse_args(argv)


def build_run(args):
    """
    Check every input and return (scenario, per-node parameter dict).

    :raises ConfigError: one line naming the file or option and the problem
    """
    from quad_bsmc.run_setup import node_params
    from quad_sim.config import load_param_file
    from quad_sim.scenarios import get_scenario
    scn = get_scenario(args.scenario)
    for opt, val, lo, hi in (('--mass', args.mass, 0.05, 100.0),
                             ('--wind', args.wind, 0.0, 10.0),
                             ('--duration', args.duration, 1e-3, 1e6),
                             ('--timeout', args.timeout, 0.01, 3600.0),
                             ('--realtime-factor', args.realtime_factor, 0.01, 100.0)):
        if val is not None and not (lo <= val <= hi):
            raise ConfigError(f'{opt}: {val!r} is outside [{lo:g}, {hi:g}]')
    scn = scn.with_(law=args.law, mass=args.mass, wind_scale=args.wind,
                    duration=args.duration)
    overrides = {}
    if args.params_file:
        overrides = load_param_file(args.params_file, ('bsmc_controller',))
    return scn, node_params(scn, overrides, args.params_file or '', law=args.law,
                            lockstep=not args.realtime, realtime_factor=args.realtime_factor,
                            command_timeout=args.timeout)



OWN_LAW = 'controller_cmd'   # the law run_info.yaml and the bag name give a --controller-cmd run


def own_controller(args, node_params):
    """
    Return (commands, shared parameters) of quad_sim.graph.run_graph for --controller-cmd:
    the command in bsmc_controller's place, and what every node gets from the params file's
    '/**' section (use_sim_time, the run's vehicle.* and plant.dt), or (None, None) without it.

    :raises UsageError: a bad command, or an option that is bsmc_controller's
    """
    from quad_sim.config import VEHICLE_SPECS
    if args.controller_cmd is None:
        return None, None
    for opt, val, why in (
            ('--law', args.law, "a parameter of bsmc_controller's"),
            ('--params-file', args.params_file, "bsmc_controller's parameters"),
            ('--suite', args.suite, 'the suites fly bsmc_controller'),
            ('--in-process', args.in_process or None, 'in-process runs fly the package\'s laws')):
        if val is not None:
            raise UsageError(f'{opt}: not with --controller-cmd ({why})')
    ctrl = node_params['bsmc_controller']
    shared = {s.name: ctrl[s.name] for s in VEHICLE_SPECS}
    shared['plant.dt'] = ctrl['plant.dt']
    return {'bsmc_controller': check_command(args.controller_cmd)}, shared


def _load_kernels():
    """Import the metrics and load their kernels (run_graph's flying: while the graph flies)."""
    from quad_bsmc.analysis import load_kernels
    load_kernels()


def _bad(text):
    print(f'quad_bringup: {text}', file=sys.stderr)
    return EXIT_USAGE


class _Stopped(BaseException):
    """SIGINT or SIGTERM while the nodes wait for their parameters (args[0]: the signal)."""


def _on_signal(signum, frame):
    raise _Stopped(signum)


def main(argv=None):
    """Run quad_bringup."""
    argv = sys.argv[1:] if argv is None else argv
    # --help lists the laws; otherwise --law is checked once the nodes are starting
    args = parse_args(argv, laws=help_requested(['quad_bringup'] + list(argv)))
    if args.scheduler is not None and not args.suite:
        return _bad('--scheduler: needs --suite NAME (a single run flies here)')
    if (args.suite or args.in_process) and args.controller_cmd is None:
        from quad_bsmc.apps.suite import main_from_bringup
        return main_from_bringup(parse_args(argv))
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        return _bad('--domain-id: must be in 0..232')
    if args.bag_name is not None and os.path.exists(os.path.join(args.bag_dir, args.bag_name)):
        return _bad(f'{os.path.abspath(os.path.join(args.bag_dir, args.bag_name))}: bag '
                    'already exists')
    t0 = time.monotonic()
    graph = None
    # Until run_graph takes them over, SIGINT and SIGTERM end the nodes waiting at their gate
    # and this process, with one line (the default would leave a traceback, or nodes that
    # end only when they see their stdin close).
    handlers = ({s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
                if threading.current_thread() is threading.main_thread() else {})
    try:
        if args.controller_cmd is None:   # a user's command may read its params file at once
            try:
                graph = prestart(args.bag_dir, not args.realtime, args.domain_id, args.quiet)
            except ConfigError as exc:
                return _bad(exc)
        return _run(argv, graph, t0, handlers)
    except _Stopped as exc:   # raised only before run_graph took the signals over
        if graph is not None:
            graph.abort()
        print(f'quad_bringup: interrupted by {signal_name(exc.args[0])} before the flight: '
              'stopped every node before any read its parameters, nothing was written',
              file=sys.stderr)
        return EXIT_SIGNAL_BASE + exc.args[0]
    finally:   # any way out with the gate still closed: nothing flew, the nodes go
        if graph is not None and graph.gated:
            graph.abort()
        for s, h in handlers.items():
            signal.signal(s, h)


def _run(argv, graph, t0, handlers):
    """main() once the nodes are starting (graph: prestart's, or None; main() aborts it if
    this returns or raises with its gate closed; handlers: the signal handlers main()
    replaced, given back once run_graph has returned)."""
    from quad_bsmc.run_setup import run_of
    args = parse_args(argv)
    try:
        scn, node_params = build_run(args)
        commands, shared = own_controller(args, node_params)
    except (ConfigError, UsageError) as exc:
        return _bad(exc)
    law = OWN_LAW if commands else node_params['bsmc_controller']['law']
    stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
    name = args.bag_name or f'{scn.name}_{law}_{stamp}'
    bag_path = os.path.abspath(os.path.join(args.bag_dir, name))
    if os.path.exists(bag_path):
        return _bad(f'{bag_path}: bag already exists')
    run = run_of(scn, node_params)
    if commands:
        run.update(law=OWN_LAW, controller_cmd=args.controller_cmd)
    started = {n: p for n, p in node_params.items() if n not in (commands or {})}
    code, message, info = run_graph(run, started, bag_path, args.domain_id, args.quiet,
                                    commands, shared, flying=_load_kernels, graph=graph)
    for s, h in handlers.items():   # run_graph gave back main()'s: the analysis has the caller's
        signal.signal(s, h)
    wall = time.monotonic() - t0
    if message:
        print(f'quad_bringup: {message}', file=sys.stderr, flush=True)
    if not os.path.isdir(bag_path):
        return code or EXIT_FAIL
    print(f'bag: {bag_path}', flush=True)
    from quad_bsmc.analysis import bag_metrics, failsafe_of
    from quad_bsmc.metrics_table import failsafe_text, table
    from quad_sim.bag import BagError
    try:
        m = bag_metrics(bag_path)
    except (BagError, ValueError, OSError) as exc:
        print(f'quad_bringup: cannot analyse {about(bag_path, exc)}', file=sys.stderr)
        return code or EXIT_FAIL
    m['wall_time_s'] = wall
    print(f'scenario {scn.name}, law {law}, mass '
          f'{scn.mass:g} kg, wind {scn.wind_scale:g}: {m["duration_s"]:.3f} s simulated in '
          f'{wall:.1f} s wall')
    m['peak_rss_mib'] = info.get('peak_rss_mib', {})
    m.update(failsafe_of(info))
    if args.json:
        print(json_text(m), flush=True)
        if m['failsafe_events'] or m['stale_commands']:
            print(f'quad_bringup: {failsafe_text(m)}', file=sys.stderr)
    else:
        print('peak memory [MiB]: ' + ', '.join(f'{n} {v:g}' for n, v in
                                                m['peak_rss_mib'].items()))
        print(table([('', m)]), end='')
        print(failsafe_text(m))   # the last line: a run flown on the failsafe says so
    return code


def run():
    """
    The quad_bringup command: main(), then the process ends without the interpreter's
    teardown of its modules (numba's, numpy's: 0.43-0.45 s here after the metrics were
    printed, a third of the time from a 1 s run's last step to exit). Every file is closed
    by then and no thread is left with work; this process runs no ROS node (rclpy is not
    imported), so nothing is owed to peers.
    """
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == '__main__':
    run()
