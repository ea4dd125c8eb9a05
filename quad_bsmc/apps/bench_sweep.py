"""
Benchmark of quad_sweep's engines (issue 13), printed, never asserted:

    python -m quad_bsmc.apps.bench_sweep [--cells N] [--duration S] [--reps R]

Cells are circle runs of --duration simulated seconds (20: the issue's) at masses spread over
0.5..18 kg, flown and measured as quad_sweep flies them (quad_bsmc.sweep.fly). Figures:
cells per second in this process one after the other (no engine); with the local engine on
1 and 2 processes (with the pool start, what a user waits for, and started); on a Dask
cluster on this machine (a scheduler and 1 or 2 workers of one thread,
quad_bsmc.sweep.cluster; started and warmed before the clock runs). Each figure but the ones
with the pool start is the best of --reps repetitions. The overhead per cell of the
scheduler is, with 1 worker, the sweep's wall time less the time the cells took in the worker,
per cell and against a cell's own time, both from the same run so that the load of the
machine cancels (the goal of the issue: under 5 % for 20 s cells). With N machines of W cores
each running W single-thread workers, expect about N x W times the 1-worker rate, less that
overhead.
"""

import argparse
import os
import tempfile
import time

from quad_bsmc.sweep import engine, fly, grid
from quad_bsmc.sweep.cluster import LocalCluster


def _jobs(n, duration):
    masses = ','.join(f'{0.5 + 17.5 * i / max(n - 1, 1):.6g}' for i in range(n))
    return grid.build('circle', None, masses, None, 1, duration)


def _best(fn, reps):
    """Return the least wall time [s] of reps calls of fn (other processes only add)."""
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def _timed(jobs, eng, chunk, reps=1):
    return _best(lambda: engine.run(jobs, eng, lambda done: None, chunk), reps)


def _overhead(jobs, eng, reps):
    """Return the least (wall - the cells' own wall in the worker) / cells [s] of reps runs:
    what the engine adds per cell, measured in the same run (the load cancels)."""
    out = []
    for _ in range(reps):
        walls = []
        t0 = time.perf_counter()
        engine.run(jobs, eng, lambda done: walls.extend(w for *_, w in done), None)
        out.append((time.perf_counter() - t0 - sum(walls)) / len(jobs))
    return min(out), sum(walls) / len(jobs)


def main(argv=None):
    """Print the figures."""
    ap = argparse.ArgumentParser(prog='python -m quad_bsmc.apps.bench_sweep',
                                 description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--cells', type=int, default=48, help='cells per measurement (48)')
    ap.add_argument('--reps', type=int, default=3,
                    help='repetitions; each figure is the best of them (3)')
    ap.add_argument('--duration', type=float, default=20.0,
                    help='simulated seconds per cell (20)')
    args = ap.parse_args(argv)
    print(f'machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} '
          '(other processes slow the wall-clock figures)')
    jobs = _jobs(args.cells, args.duration)
    veh, plant = fly.vehicle_and_plant()
    chunk = {'vehicle': veh, 'plant': plant,
             'cells': [(i, jb.scenario, jb.ctrl_params) for i, jb in enumerate(jobs)]}
    fly.fly_chunk(dict(chunk, cells=chunk['cells'][:1]))   # compile / cache load

    def here():
        return _best(lambda: fly.fly_chunk(chunk), args.reps) / len(jobs)
    direct = here()
    print(f'{len(jobs)} cells of {args.duration:g} s (circle, 0.5..18 kg), flown and measured')
    print(f'  this process, one after the other: {1.0 / direct:.2f} cells/s '
          f'({direct * 1e3:.0f} ms per cell)')
    for n in (1, 2):
        eng = engine.LocalEngine(n)
        try:
            cold = _timed(jobs, eng, None)
            warm = _timed(jobs, eng, None, args.reps)
        finally:
            eng.close()
        print(f'  local engine, {n} process{"es" if n > 1 else ""}: {len(jobs) / cold:.2f} '
              f'cells/s with the pool start, {len(jobs) / warm:.2f} cells/s started')
    with tempfile.TemporaryDirectory(prefix='bench_sweep_') as tmp, LocalCluster(tmp) as c:
        rates = {}
        for n in (1, 2):
            c.worker(f'w{n}')
            eng = engine.DaskEngine(c.address)
            try:
                _timed(jobs[:2 * n], eng, 1)   # every worker loads the numba cache
                wall = _timed(jobs, eng, None, args.reps)
                if n == 1:
                    over, cell = _overhead(jobs, eng, args.reps)
            finally:
                eng.close()
            rates[n] = len(jobs) / wall
            print(f'  Dask, {n} worker{"s" if n > 1 else ""} of one thread on this machine: '
                  f'{rates[n]:.2f} cells/s')
        again = here()
        print(f'  this process again, after the cluster runs: {1.0 / again:.2f} cells/s '
              '(the spread of the two: what the load of the machine does to these figures)')
        print(f'  scheduler overhead per cell (1 worker: the wall time less the cells\' own in '
              f'the worker): {over * 1e3:.2f} ms, {100.0 * over / cell:.2f} % of a '
              f'{cell * 1e3:.0f} ms cell (goal: under 5 %)')
        print(f'  2 workers / 1 worker: x{rates[2] / rates[1]:.2f} (N machines of W cores: '
              f'about N x W x {rates[1]:.2f} cells/s)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
