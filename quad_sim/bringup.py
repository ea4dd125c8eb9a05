"""
quad_bringup: start plant_sim, bsmc_controller, trajectory_generator and bag_recorder as four
processes, fly a scenario, stop them all, print the metrics read back from the bag.

Everything is checked before anything starts (bad input: one line, exit 2). If a process dies,
quad_bringup names it, stops the others and exits 1; no process is left behind.
"""

import argparse
import datetime
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

import yaml

from quad_sim.config import ConfigError, defaults, nest, PLANT_SPECS, validate, VEHICLE_SPECS

NODES = ('bag_recorder', 'bsmc_controller', 'trajectory_generator', 'plant_sim')
MODULES = {
    'plant_sim': 'quad_sim.plant_node',
    'bsmc_controller': 'quad_bsmc.controller_node',
    'trajectory_generator': 'quad_sim.trajectory_node',
    'bag_recorder': 'quad_sim.recorder_node',
}
EXIT_MEANING = {2: 'bad parameters', 3: 'a peer went silent', 4: 'the vehicle diverged'}


def parse_args(argv):
    """Parse the command line."""
    ap = argparse.ArgumentParser(
        prog='quad_bringup',
        description='Fly a scenario through the four-node ROS 2 graph, record it, print metrics.')
    ap.add_argument('--scenario', default='circle', help='scenario name (config/scenarios.yaml)')
    ap.add_argument('--law', choices=('bsmc', 'smc', 'bsc'), help='control law (default: the '
                    "scenario's)")
    ap.add_argument('--mass', type=float, help='vehicle mass incl. payload [kg]')
    ap.add_argument('--wind', type=float, help='wind scale [-] (0 = calm, 1 = the paper bounds)')
    ap.add_argument('--duration', type=float, help='simulated time [s]')
    ap.add_argument('--realtime', action='store_true',
                    help='pace the plant by the wall clock instead of lockstep')
    ap.add_argument('--params-file', help='extra ROS parameter YAML for bsmc_controller '
                    '(e.g. quad_tune output)')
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
    ap.add_argument('--no-figures', action='store_true', help='with --suite: skip the figures')
    return ap.parse_args(argv)


def build_run(args):
    """
    Check every input and return (scenario, per-node parameter dict).

    :raises ConfigError: one line naming the file or option and the problem
    """
    from quad_bsmc.controllers import (check_consistency, CONTROLLER_SPECS, default_params)
    from quad_sim.config import load_param_file
    from quad_sim.scenarios import get_scenario
    scn = get_scenario(args.scenario)
    for opt, val, lo, hi in (('--mass', args.mass, 0.05, 100.0),
                             ('--wind', args.wind, 0.0, 10.0),
                             ('--duration', args.duration, 1e-3, 1e6),
                             ('--timeout', args.timeout, 0.01, 3600.0)):
        if val is not None and not (lo <= val <= hi):
            raise ConfigError(f'{opt}: {val!r} is outside [{lo:g}, {hi:g}]')
    scn = scn.with_(law=args.law, mass=args.mass, wind_scale=args.wind,
                    duration=args.duration)
    veh = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
    veh['vehicle.mass'] = scn.mass
    veh['vehicle.tau_m'] = scn.tau_m
    plant = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
    ctrl = default_params()
    ctrl.update(veh)
    ctrl['law'] = scn.law
    if args.params_file:
        extra = load_param_file(args.params_file, ('bsmc_controller',))
        typed = validate(CONTROLLER_SPECS, extra, args.params_file, require_all=False)
        ctrl.update(typed)
        if args.law:
            ctrl['law'] = args.law
    ctrl = validate(CONTROLLER_SPECS, ctrl, 'controller parameters')
    why = check_consistency(ctrl)
    if why:
        raise ConfigError(f'controller parameters: {why}')
    kind, _ = scn.trajectory_arrays()
    scn.wind_arrays()
    wm = scn.wind_model
    plant_run = dict(veh, **plant)
    plant_run.update({
        'duration': scn.duration, 'lockstep': not args.realtime,
        'command_timeout': args.timeout, 'wait_subscribers': 2,
        'wind.scale': scn.wind_scale,
        'odom_delay': scn.odom_delay,
    })
    for k, v in scn.odom_noise.items():
        plant_run['odom_noise.' + k] = int(v) if k == 'seed' else float(v)
    for k in ('amplitude', 'frequency', 'phase', 'gust_width', 'gust_x', 'gust_y', 'gust_z'):
        plant_run['wind.' + k] = wm[k]
    traj = {'trajectory.kind': scn.kind, 'duration': scn.duration,
            'plant.dt': plant['plant.dt']}
    for k, v in scn.shape.items():
        traj['trajectory.' + k] = v
    ctrl_run = dict(ctrl)
    ctrl_run['plant.dt'] = plant['plant.dt']
    return scn, {'plant_sim': plant_run, 'bsmc_controller': ctrl_run,
                 'trajectory_generator': traj}


def write_params(path, node_params, bag_path):
    """Write one ROS parameter YAML holding every node's parameters (use_sim_time on)."""
    doc = {}
    for node, flat in node_params.items():
        body = nest(flat)
        body['use_sim_time'] = True
        doc[node] = {'ros__parameters': body}
    doc['bag_recorder'] = {'ros__parameters': {'bag_path': bag_path, 'use_sim_time': True}}
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(doc, f, sort_keys=False)


class Graph:
    """The four processes, started and stopped together."""

    def __init__(self, params_path, env, quiet):
        """Prepare (nothing starts yet)."""
        self.params_path = params_path
        self.env = env
        self.quiet = quiet
        self.procs = {}
        self.logs = {n: [] for n in NODES}
        self.peak_rss_kib = {}

    def start(self, name):
        """Start one node process."""
        cmd = [sys.executable, '-m', MODULES[name], '--ros-args', '--params-file',
               self.params_path]
        p = subprocess.Popen(cmd, env=self.env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, start_new_session=True, text=True,
                             bufsize=1)
        self.procs[name] = p
        th = threading.Thread(target=self._pump, args=(name, p), daemon=True)
        th.start()
        return p

    def _pump(self, name, p):
        for line in p.stdout:
            line = line.rstrip('\n')
            self.logs[name].append(line)
            if not self.quiet:
                print(f'[{name}] {line}', file=sys.stderr, flush=True)

    def poll(self, name):
        """Return the exit code of a node (None while it runs), keeping its peak memory."""
        p = self.procs[name]
        if p.returncode is None:
            pid, status, ru = os.wait4(p.pid, os.WNOHANG)
            if pid == p.pid:
                p.returncode = os.waitstatus_to_exitcode(status)
                self.peak_rss_kib[name] = ru.ru_maxrss
        return p.returncode

    def wait_line(self, name, text, timeout):
        """Wait until a node printed a line containing text; False if it died or timed out."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(text in ln for ln in self.logs[name]):
                return True
            if self.poll(name) is not None:
                return False
            time.sleep(0.02)
        return False

    def failed(self):
        """Return (name, code) of a process that exited non-zero, or None."""
        for n in self.procs:
            rc = self.poll(n)
            if rc is not None and rc != 0:
                return n, rc
        return None

    def stop(self, names, timeout=15.0):
        """SIGINT the named processes, wait, SIGKILL what is still there."""
        names = [n for n in names if n in self.procs]
        for n in names:
            if self.poll(n) is None:
                os.killpg(self.procs[n].pid, signal.SIGINT)
        end = time.monotonic() + timeout
        for n in names:
            while self.poll(n) is None and time.monotonic() < end:
                time.sleep(0.02)
            if self.poll(n) is None:
                os.killpg(self.procs[n].pid, signal.SIGKILL)
                while self.poll(n) is None:
                    time.sleep(0.01)

    def stop_all(self):
        """Stop every process: producers first, the recorder last (so it drains)."""
        self.stop([n for n in ('plant_sim', 'bsmc_controller', 'trajectory_generator')])
        self.stop(['bag_recorder'])

    def last_lines(self, name, n=3):
        """Return the last lines a node printed."""
        return ' | '.join(self.logs[name][-n:])


def node_env(domain_id=None):
    """Return the environment of the node processes."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    if 'HOME' not in env and 'ROS_LOG_DIR' not in env:
        env['ROS_LOG_DIR'] = os.path.join(tempfile.gettempdir(), 'quad_bsmc_ros_log')
    prefix = sys.prefix
    amt = env.get('AMENT_PREFIX_PATH', '')
    if prefix not in amt.split(os.pathsep):
        env['AMENT_PREFIX_PATH'] = prefix + (os.pathsep + amt if amt else '')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def run_graph(args, scn, node_params, bag_path):
    """
    Run the graph; return (exit code, message).

    The bag directory holds run_params.yaml (every node's parameters) and run_info.yaml.
    """
    parent = os.path.dirname(os.path.abspath(bag_path))
    os.makedirs(parent, exist_ok=True)
    params_path = os.path.join(parent, f'.{os.path.basename(bag_path)}.params.yaml')
    write_params(params_path, node_params, bag_path)
    graph = Graph(params_path, node_env(args.domain_id), args.quiet)
    stopping = {'sig': None}

    def on_signal(signum, frame):
        stopping['sig'] = signum
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    code, message = 0, ''
    info = {'scenario': scn.name, 'law': node_params['bsmc_controller']['law'],
            'mass': scn.mass, 'wind_scale': scn.wind_scale, 'duration': scn.duration,
            'diverged': False}
    try:
        graph.start('bag_recorder')
        if not graph.wait_line('bag_recorder', 'recording to', 30.0):
            graph.stop(['bag_recorder'], timeout=5.0)
            return 2, f'bag_recorder failed: {graph.last_lines("bag_recorder")}', info
        for n in ('bsmc_controller', 'trajectory_generator', 'plant_sim'):
            graph.start(n)
        while True:
            if stopping['sig'] is not None:
                code, message = 130, 'interrupted: stopping every node, the bag is kept'
                break
            rc = graph.poll('plant_sim')
            bad = graph.failed()
            if rc is not None:
                if rc == 4:
                    info['diverged'] = True
                    line = [ln for ln in graph.logs['plant_sim'] if 'diverged at' in ln]
                    message = line[-1].split('plant_sim: ')[-1] if line else 'diverged'
                    try:
                        info['diverged_at'] = float(message.split('t = ')[1].split(' ')[0])
                    except (IndexError, ValueError):
                        pass
                    code = 4
                elif rc != 0:
                    code = 1
                    message = (f'plant_sim exited with code {rc} '
                               f'({EXIT_MEANING.get(rc, "error")}): '
                               f'{graph.last_lines("plant_sim", 1)}')
                break
            if bad is not None:
                name, brc = bad
                code = 1
                message = (f'{name} exited with code {brc} ({EXIT_MEANING.get(brc, "error")}):'
                           f' {graph.last_lines(name, 2)}')
                break
            time.sleep(0.05)
    finally:
        graph.stop_all()
        info['peak_rss_mib'] = {n: round(v / 1024.0, 1) for n, v in graph.peak_rss_kib.items()}
        for s, h in old.items():
            signal.signal(s, h)
        if os.path.isdir(bag_path):
            os.replace(params_path, os.path.join(bag_path, 'run_params.yaml'))
            with open(os.path.join(bag_path, 'run_info.yaml'), 'w', encoding='utf-8') as f:
                yaml.safe_dump(info, f, sort_keys=False)
        elif os.path.exists(params_path):
            os.remove(params_path)
    return code, message, info


def print_metrics(m, as_json):
    """Print the metrics as a table (or JSON)."""
    if as_json:
        print(json.dumps(m, indent=2))
        return
    axes = ('x', 'y', 'z', 'phi', 'theta', 'psi', 'total')
    print('IAE  ' + ' '.join(f'{a:>9}' for a in axes))
    print('     ' + ' '.join(f'{m["iae"][a]:9.4f}' for a in axes))
    print(f'chattering index {m["chattering_index"]:.4g} (dt {m["dt"] * 1e3:g} ms), '
          f'saturation fraction {m["saturation_fraction"]:.4f}, '
          f'max rotor speed {m["max_rotor_speed"]:.1f} rad/s, '
          f'duration {m["duration_s"]:.3f} s, diverged {m["diverged"]}')


def main(argv=None):
    """Run quad_bringup."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if args.suite or args.in_process:
        from quad_bsmc.suite import main_from_bringup
        return main_from_bringup(args)
    try:
        scn, node_params = build_run(args)
    except ConfigError as exc:
        print(f'quad_bringup: {exc}', file=sys.stderr)
        return 2
    stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
    name = args.bag_name or f'{scn.name}_{node_params["bsmc_controller"]["law"]}_{stamp}'
    bag_path = os.path.abspath(os.path.join(args.bag_dir, name))
    if os.path.exists(bag_path):
        print(f'quad_bringup: {bag_path}: bag already exists', file=sys.stderr)
        return 2
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print('quad_bringup: --domain-id: must be in 0..232', file=sys.stderr)
        return 2
    t0 = time.monotonic()
    code, message, info = run_graph(args, scn, node_params, bag_path)
    wall = time.monotonic() - t0
    if message:
        print(f'quad_bringup: {message}', file=sys.stderr)
    if not os.path.isdir(bag_path):
        return code or 1
    print(f'bag: {bag_path}')
    from quad_bsmc.analysis import bag_metrics
    try:
        m = bag_metrics(bag_path, step_axes=(0, 1, 2) if scn.kind == 'setpoint' else (2,))
    except (ValueError, OSError) as exc:
        print(f'quad_bringup: cannot analyse {bag_path}: {exc}', file=sys.stderr)
        return code or 1
    m['wall_time_s'] = wall
    print(f'scenario {scn.name}, law {node_params["bsmc_controller"]["law"]}, mass '
          f'{scn.mass:g} kg, wind {scn.wind_scale:g}: {m["duration_s"]:.3f} s simulated in '
          f'{wall:.1f} s wall')
    m['peak_rss_mib'] = info.get('peak_rss_mib', {})
    if not args.json:
        print('peak memory [MiB]: ' + ', '.join(f'{n} {v:g}' for n, v in
                                                m['peak_rss_mib'].items()))
    print_metrics(m, args.json)
    return code


if __name__ == '__main__':
    sys.exit(main())
