"""
Benchmark of the lockstep simulation, printed in one run:

    python -m quad_bsmc.apps.bench                 # core loop, then a 10 s graph run
    python -m quad_bsmc.apps.bench --duration 20 --repeat 3
    python -m quad_bsmc.apps.bench --part step       # only (2) against its floor
    python -m quad_bsmc.apps.bench --part startstop  # only (4)
    python -m quad_bsmc.apps.bench --part retune     # only (5)
    python -m quad_bsmc.apps.bench --part help       # only (6)
    python -m quad_bsmc.apps.bench --part cpu        # only (7)

Figures: (1) the core closed loop (plant + BSMC at 1 kHz, quad_bsmc.closed_loop.run_loop) on
the 50 s circle, in steps/s and us/step, numba compilation excluded (warmed up first); (2)
the ROS graph in lockstep at 1 kHz (quad_bringup: plant_sim, bsmc_controller,
trajectory_generator and bag_recorder as four processes), as the plant's real-time factor of
its stepping phase (its 'real-time factor' log line) and ms/step; (3) their ratio, i.e. how
many times slower a step through the graph is than in-process, and the graph's step against
the floor a step can approach, the round trip between two processes over DDS measured in the
same run (quad_bsmc.apps.bench_pingpong); (4) start and stop of a short
run, `quad_bringup --scenario circle --duration 1`: command to exit, command to step 0, the
last step to the bag closed, to every process gone and to exit (wall, read from the lines the
command prints as they come and from plant_sim's log stamps), each as a share of the whole and
against the floor of one node process (python started, rclpy imported and initialised, a node
created and destroyed) measured in the same run; (5) retuning in real time
(quad_bsmc.apps.bench_retune): the stale commands and failsafe changes of a 30 s real-time
circle without and with ten `quad_param set` calls during the flight, through the graph's
parameter relay and with --direct (each call a DDS participant of its own), the loop under
SCHED_FIFO (config/realtime.yaml) and then under the normal scheduler; (6) every node's
`--help` as a process (target: under 2 s), against a bare interpreter started in the same run
(`python -c pass`); (7) the CPU of every node during a 30 s circle in lockstep and in real
time (quad_bsmc.apps.bench_cpu): each one's share of a core and CPU time per step, and the
share of the machine's cores left idle.

The graph runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the caller set it, on its
own ROS_DOMAIN_ID (--domain-id, default 100 + pid % 100), with the bag in a temporary
folder. Timings are wall clock (best of --repeat); other processes on the machine slow them,
so the process CPU time of the core loop is printed too. Nothing is asserted.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from quad_bsmc import closed_loop
from quad_bsmc.apps.bench_cpu import graph_cpu, print_cpu
from quad_bsmc.apps.bench_pingpong import round_trip
from quad_bsmc.apps.bench_retune import print_retune, retune_run
from quad_bsmc import control_core as cc
from quad_bsmc.controllers import default_params
from quad_bsmc.run_setup import arrays
from quad_sim.cli import GRAPH_NODES
from quad_sim.config import defaults, PLANT_SPECS, VEHICLE_SPECS
from quad_sim.scenarios import get_scenario

SCENARIO = 'circle'
PING_PONGS = 5000   # round trips of the floor (quad_bsmc.apps.bench_pingpong)
HELP_TARGET = 2.0   # [s] a node's --help, command to exit
_RTF = re.compile(r'done: (\d+) steps \(([\d.]+) s simulated\) in ([\d.]+) s wall, '
                  r'real-time factor ([\d.]+)')


def core_inputs(scenario):
    """
    Return (run_loop arguments, dt) of a scenario as closed_loop.run sets it up
    (quad_bsmc.run_setup.arrays(), ideal odometry), with fresh log arrays.
    """
    veh = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
    pl = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
    su = arrays(scenario, veh, pl, default_params())
    n = su.n_steps
    logs = (np.zeros(n), np.zeros((n, 12)), np.zeros((n, 12)), np.zeros((n, cc.N_OUT)),
            np.zeros((n, 4)), np.zeros((n, 6)))
    args = (su.p, su.dt, su.dt_ns, su.substeps, su.c, su.g, su.kind, su.tp, su.wp, n, su.s0,
            su.div_angle, su.div_pos)
    return args + logs, su.dt


def bench_core(repeat):
    """Return (steps/s, process CPU s per run, steps) of run_loop on the 50 s circle."""
    scn = get_scenario(SCENARIO)
    warm, _ = core_inputs(scn.with_(duration=0.01))
    closed_loop.run_loop(*warm)                      # compile / load the numba cache
    best, cpu = None, None
    for _ in range(repeat):
        args, _ = core_inputs(scn)
        t0, c0 = time.perf_counter(), time.process_time()
        done = closed_loop.run_loop(*args)
        wall, used = time.perf_counter() - t0, time.process_time() - c0
        if best is None or wall < best:
            best, cpu = wall, used
    return done / best, cpu, done


def bench_graph(duration, domain_id, repeat):
    """
    Run quad_bringup in lockstep for duration [s] of simulation; return the best run's
    (real-time factor, steps, stepping wall time [s], whole run wall time [s]) or raise
    RuntimeError with the end of its output.
    """
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    best = None
    for i in range(repeat):
        tmp = tempfile.mkdtemp(prefix='quad_bench_')
        try:
            cmd = [sys.executable, '-m', 'quad_bsmc.apps.bringup', '--scenario', SCENARIO,
                   '--duration', f'{duration:g}', '--bag-dir', tmp, '--bag-name', f'run{i}',
                   '--domain-id', str(domain_id)]
            t0 = time.perf_counter()
            res = subprocess.run(cmd, env=env, capture_output=True, text=True,
                                 stdin=subprocess.DEVNULL, timeout=600 + 20 * duration)
            total = time.perf_counter() - t0
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        m = _RTF.search(res.stderr)
        if res.returncode != 0 or m is None:
            tail = (res.stderr or res.stdout).strip().splitlines()[-3:]
            raise RuntimeError(f'quad_bringup exited {res.returncode}: {" | ".join(tail)}')
        rtf = float(m.group(4))
        if best is None or rtf > best[0]:
            best = (rtf, int(m.group(1)), float(m.group(3)), total)
    return best


# plant_sim's log lines (rcutils' default format: [SEVERITY] [epoch seconds] [name]: message)
_PLANT_LOG = r'\[INFO\] \[(\d+\.\d+)\] \[plant_sim\]: '
_DONE_AT = re.compile(_PLANT_LOG + r'done: \d+ steps \([\d.]+ s simulated\) in ([\d.]+) s wall')
_STEP0_AT = re.compile(_PLANT_LOG + r'step 0 ')
# what the run prints, as (name, text the line starts with after its node's prefix)
_MARKS = (('recorder recording', 'bag_recorder: recording to'),
          ('controller ready', 'bsmc_controller: ready'),
          ('generator ready', 'trajectory_generator: ready'),
          ('plant ready', 'plant_sim: ready'),
          ('bag closed', 'bag_recorder: wrote'))
FLOOR_CODE = ('import rclpy; rclpy.init(); n = rclpy.create_node("bench_floor"); '
              'n.destroy_node(); rclpy.shutdown()')


def _timed_lines(stream, out):
    """Append (time.time(), line) for every line of stream."""
    for line in stream:
        out.append((time.time(), line.rstrip('\n')))


def node_floor(env):
    """Return the wall time [s] of one bare node process (FLOOR_CODE)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, '-P', '-c', FLOOR_CODE], env=env, check=True,
                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def bench_startstop(domain_id, duration=1.0):
    """
    Run quad_bringup --scenario circle --duration <duration> once and return {event: wall time
    [s] after the command started} for: the _MARKS lines, 'step 0' and 'last step' (plant_sim's
    log stamps: its step-0 line, or, from a plant that prints none, its done line's stamp less
    the stepping wall time it reports), 'graph stopped' (quad_bringup's bag line: every process
    is gone) and 'exit'; raise RuntimeError with the end of its output if it failed.
    """
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    tmp = tempfile.mkdtemp(prefix='quad_bench_')
    err, out = [], []
    try:
        cmd = [sys.executable, '-m', 'quad_bsmc.apps.bringup', '--scenario', SCENARIO,
               '--duration', f'{duration:g}', '--bag-dir', tmp, '--bag-name', 'startstop',
               '--domain-id', str(domain_id)]
        t0 = time.time()
        p = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, bufsize=1)
        readers = [threading.Thread(target=_timed_lines, args=(p.stdout, out)),
                   threading.Thread(target=_timed_lines, args=(p.stderr, err))]
        for th in readers:
            th.start()
        rc = p.wait(timeout=600)
        t_exit = time.time()
        for th in readers:
            th.join()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    text = '\n'.join(ln for _, ln in err)
    done = _DONE_AT.search(text)
    if rc != 0 or done is None:
        tail = [ln for _, ln in err + out][-3:]
        raise RuntimeError(f'quad_bringup exited {rc}: {" | ".join(tail)}')
    ev = {'exit': t_exit - t0}
    step0 = _STEP0_AT.search(text)
    stepping = float(done.group(2))
    ev['step 0'] = (float(step0.group(1)) if step0 else float(done.group(1)) - stepping) - t0
    ev['last step'] = ev['step 0'] + stepping
    for name, start in _MARKS:
        hit = [t for t, ln in err if ln.split('] ', 1)[-1].startswith(start)]
        if hit:
            ev[name] = hit[0] - t0
    hit = [t for t, ln in out if ln.startswith('bag: ')]
    if hit:
        ev['graph stopped'] = hit[0] - t0
    ev['step 0 line'] = step0 is not None
    return ev


def print_startstop(ev, floor):
    """Print the start and stop figures of bench_startstop (ev) against the node floor [s]."""
    total = ev['exit']
    print(f'start and stop (quad_bringup --scenario {SCENARIO} --duration 1, '
          f'{"plant step-0 line" if ev["step 0 line"] else "plant done line less stepping"}): '
          f'command to exit {total:.2f} s; one bare node process {floor:.2f} s')
    order = sorted((t, n) for n, t in ev.items() if n not in ('exit', 'step 0 line'))
    print('  ' + ', '.join(f'{n} {t:.2f}' for t, n in order) + ' s after the command')
    last = ev['last step']
    print(f'  command to step 0: {ev["step 0"]:.2f} s ({ev["step 0"] / total:.0%} of the run, '
          f'{ev["step 0"] / floor:.1f}x the node floor); flight {last - ev["step 0"]:.2f} s')
    stops = [(n, ev[n] - last) for n in ('bag closed', 'graph stopped', 'exit') if n in ev]
    print('  last step to ' + ', '.join(f'{n} {d:.2f} s' for n, d in stops)
          + f' ({(total - last) / total:.0%} of the run)')


def main(argv=None):
    """Print the figures."""
    ap = argparse.ArgumentParser(prog='python -m quad_bsmc.apps.bench', description=__doc__.split(
        '\n\n')[0].strip(), formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--duration', type=float, default=10.0,
                    help='simulated time of the graph run [s] (default 10)')
    ap.add_argument('--repeat', type=int, default=1,
                    help='runs of each part; the best is printed (default 1)')
    ap.add_argument('--domain-id', type=int, default=100 + os.getpid() % 100,
                    help='ROS_DOMAIN_ID of the graph run (default 100 + pid %% 100)')
    ap.add_argument('--part', choices=('all', 'step', 'startstop', 'retune', 'help', 'cpu'),
                    default='all',
                    help='all figures (default), only the graph step against the ping-pong '
                    'floor, only the start and stop of a short run, only the real-time '
                    "flight with and without quad_param calls, only the nodes' --help, or "
                    "only the nodes' CPU")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    if not 0 <= args.domain_id <= 232 or args.duration <= 0 or args.repeat < 1:
        ap.error('need 0 <= --domain-id <= 232, --duration > 0 and --repeat >= 1')
    dt = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))['plant.dt']
    if args.part == 'startstop':
        return startstop_part(args.domain_id)
    if args.part == 'retune':
        return retune_part(args.domain_id)
    if args.part == 'help':
        return help_part(args.repeat)
    if args.part == 'cpu':
        return cpu_part(args.domain_id, dt)
    if args.part == 'all':
        core_rate, core_cpu, core_steps = bench_core(args.repeat)
        print(f'core closed loop (plant + BSMC, {1 / dt:g} Hz, {SCENARIO} '
              f'{core_steps * dt:g} s, run_loop): {core_rate:,.0f} steps/s, '
              f'{1e6 / core_rate:.2f} us/step ({core_cpu:.3f} s CPU for {core_steps} steps)',
              flush=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain_id))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    try:
        floor = round_trip(PING_PONGS, env)
    except (RuntimeError, subprocess.SubprocessError) as exc:
        print(f'ping-pong: failed: {exc}', file=sys.stderr)
        return 1
    print(f'ping-pong floor (two processes, Odometry -> JointState, DATA_QOS, EventsExecutor, '
          f'{PING_PONGS} round trips): {floor * 1e3:.3f} ms', flush=True)
    try:
        rtf, steps, wall, total = bench_graph(args.duration, args.domain_id, args.repeat)
    except (RuntimeError, subprocess.TimeoutExpired) as exc:
        print(f'ROS graph: failed: {exc}', file=sys.stderr)
        return 1
    graph_rate = steps / wall
    print(f'ROS graph lockstep ({SCENARIO} {steps * dt:g} s, 4 processes, ROS_DOMAIN_ID '
          f'{args.domain_id}): real-time factor {rtf:.2f}, {1e3 / graph_rate:.3f} ms/step, '
          f'{graph_rate:,.0f} steps/s ({wall:.2f} s stepping, {total:.1f} s with start-up '
          f'and shutdown)')
    print(f'ratio graph step / ping-pong floor: {1 / graph_rate / floor:.2f}')
    if args.part != 'all':
        return 0
    print(f'ratio core / graph: {core_rate / graph_rate:,.0f}x (a step through the graph '
          f'takes {core_rate / graph_rate:,.0f} times the in-process step)')
    return (startstop_part(args.domain_id) or retune_part(args.domain_id)
            or help_part(args.repeat) or cpu_part(args.domain_id, dt))


def cpu_part(domain_id, dt, duration=30.0):
    """Print every node's CPU in a lockstep and in a real-time circle; return the exit code."""
    for realtime in (False, True):
        try:
            rtf, wall, steps, used = graph_cpu(duration, domain_id, dt, realtime)
        except (RuntimeError, subprocess.SubprocessError) as exc:
            print(f'CPU: failed: {exc}', file=sys.stderr)
            return 1
        print_cpu('real time' if realtime else 'lockstep', rtf, wall, steps, used)
    return 0


def help_part(repeat):
    """Print each node's --help wall time (best of repeat) against a bare interpreter's."""
    def best(cmd):
        walls = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
            walls.append(time.perf_counter() - t0)
        return min(walls)
    bare = best([sys.executable, '-c', 'pass'])
    bindir = os.path.dirname(sys.executable)
    cells = [f'{n} {best([os.path.join(bindir, n), "--help"]):.2f} s' for n in GRAPH_NODES]
    print(f'--help of each node (target under {HELP_TARGET:g} s): {", ".join(cells)}; a bare '
          f'interpreter {bare:.3f} s')
    return 0


def startstop_part(domain_id):
    """Measure and print the start and stop of a short run; return the exit code."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    try:
        floor = node_floor(env)
        ev = bench_startstop(domain_id)
    except (RuntimeError, subprocess.SubprocessError) as exc:
        print(f'start and stop: failed: {exc}', file=sys.stderr)
        return 1
    print_startstop(ev, floor)
    return 0


def retune_part(domain_id, duration=30.0, calls=10):
    """Fly the real-time circle without quad_param calls, with calls through the relay and
    with --direct calls, the loop under SCHED_FIFO; then both kinds of calls again under the
    normal scheduler; print the five; return the exit code."""
    for n, direct, fifo in ((0, False, True), (calls, False, True), (calls, True, True),
                            (calls, False, False), (calls, True, False)):
        try:
            res = retune_run(duration, n, domain_id, direct=direct, fifo=fifo)
        except (RuntimeError, subprocess.SubprocessError) as exc:
            print(f'retune: failed: {exc}', file=sys.stderr)
            return 1
        print_retune(res, duration, n)
    return 0


if __name__ == '__main__':
    sys.exit(main())
