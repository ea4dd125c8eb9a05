"""
Benchmark of the batch simulator and the GA protocol (issue 4), printed in one run:

    python -m quad_bsmc.apps.bench_ga            # figures + one GA run (about 1-2 min)
    python -m quad_bsmc.apps.bench_ga --full     # + the 20-run protocol -> config/tuned_bsmc.yaml

Figures: single-vehicle closed-loop steps/s (the serial core of quad_bsmc.batch, and the
logging reference loop closed_loop.run for comparison); batch vehicle-steps/s with 50 and
1000 vehicles on 2 threads; the same model integrated step by step with
scipy.integrate.solve_ivp (RK45 over each 1 ms step, controller in between) and the ratio;
the wall time of one GA run (population 50, 100 generations, 20 s circle at 1 kHz) and the
estimate of the 20-run protocol; the tuned BSMC circle total IAE against the defaults and
the paper's 2.5941. Timings are the best of a few repetitions (wall clock); the process CPU
time is printed too, since other processes on the machine slow the wall clock. Nothing is
asserted.
"""

import argparse
import os
import sys
import time

import numpy as np

from quad_bsmc import batch, closed_loop
from quad_bsmc.apps import tune
from quad_bsmc import control_core as cc
from quad_bsmc import ga as G
from quad_bsmc.controllers import default_params, gain_array
from quad_bsmc.laws import LAWS
from quad_sim import model as qm
from quad_sim.config import config_path, defaults, PLANT_SPECS, VEHICLE_SPECS
from quad_sim.disturbances import wind_eval
from quad_sim.frames import N_ODOM, odom_to_state, state_to_odom, step_time, yaw_roundtrip
from quad_sim.scenarios import get_scenario
from quad_sim.trajectories import N_REF, R_PSI, traj_eval

PAPER_CIRCLE_IAE = 2.5941   # total IAE of BSMC on the circle, paper Table 5 (docs/MODEL.md 5.2)


def best_of(fn, reps):
    """Return (min wall [s], CPU [s] of that repetition, last result) of fn() over reps."""
    best = (np.inf, np.inf, None)
    for _ in range(reps):
        c0, t0 = time.process_time(), time.perf_counter()
        r = fn()
        w, c = time.perf_counter() - t0, time.process_time() - c0
        if w < best[0]:
            best = (w, c, r)
    return best


def solve_ivp_loop(su, g, n_steps):
    """
    Run the closed loop with scipy's RK45 over every step instead of the fixed RK4.

    The controller, odometry, reference and wind are the same numba kernels as the core,
    called from Python; the plant right-hand side is quad_sim.model.derivative.

    :return: (total IAE, steps done)
    """
    from scipy.integrate import solve_ivp
    s = su.s0.copy()
    mem, out = np.zeros(cc.N_MEM), np.zeros(cc.N_OUT)
    o, meas, ref = np.zeros(N_ODOM), np.zeros(12), np.zeros(N_REF)
    d, wc, der = np.zeros(6), np.zeros(4), np.zeros(qm.N_EXT)
    model = int(su.p[qm.P_MODEL])
    dt_ns = int(round(su.dt * 1e9))
    iae = 0.0

    def rhs(_t, y):
        qm.derivative(su.p, y, wc, d, der)
        return der.copy()

    for k in range(n_steps):
        if qm.diverged(s, su.div_angle, su.div_pos):
            return iae, k
        t = step_time(k, dt_ns)
        wind_eval(su.wp, t, d)
        state_to_odom(s, model, o)
        odom_to_state(o, meas)
        traj_eval(su.kind, su.tp, t, ref)
        ref[R_PSI] = yaw_roundtrip(ref[R_PSI])
        cc.control_step(su.c, g, mem, meas, ref, out)
        qm.clip_command(su.p, out[cc.O_W:cc.O_W + 4], wc)
        if su.p[qm.P_TAUM] <= 0.0:
            s[qm.W1:] = wc
        iae += (abs(ref[0] - meas[0]) + abs(ref[1] - meas[1]) + abs(ref[2] - meas[2]) +
                abs(out[cc.O_PHID] - meas[6]) + abs(out[cc.O_THETAD] - meas[7]) +
                abs(cc.wrap_angle(ref[R_PSI] - meas[8]))) * su.dt
        # inputs held over the step and the plant is autonomous: integrate over (0, dt)
        sol = solve_ivp(rhs, (0.0, su.dt), s, method='RK45', first_step=su.dt)
        s = sol.y[:, -1].copy()
    return iae, n_steps


def one_ga_run(problem, seed, population=50, generations=100):
    """Run one GA run on a TuneProblem; return (GAResult, wall [s], CPU [s])."""
    opts = G.GAOptions(population=population, generations=generations)
    lower, upper = LAWS[problem.law].gene_box()
    ga = G.GA(problem.objective, lower, upper, opts, seed=[seed, 0],
              initial=problem.default_genes[None])
    c0, t0 = time.process_time(), time.perf_counter()
    res = ga.run()
    return res, time.perf_counter() - t0, time.process_time() - c0


def circle_iae(problem, x, duration):
    """Return the total IAE of gene vector x on the circle for a duration [s]."""
    su = problem.setup('circle', duration)
    return float(problem.evaluate(np.atleast_2d(x), [su])[0].total_iae[0])


def main(argv=None):
    """Print the figures; with --full also run the 20-run protocol."""
    ap = argparse.ArgumentParser(prog='python -m quad_bsmc.apps.bench_ga', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--full', action='store_true',
                    help='run the 20-run protocol and write config/tuned_bsmc.yaml')
    ap.add_argument('--threads', type=int, default=2, help='batch threads (2)')
    ap.add_argument('--ivp-duration', type=float, default=2.0,
                    help='simulated time of the solve_ivp comparison [s] (2)')
    ap.add_argument('--skip-ga', action='store_true', help='skip the GA run')
    args = ap.parse_args(argv)
    threads = args.threads
    say = print
    say(f'machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} '
        '(other processes slow the wall-clock figures)')
    veh = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
    plant = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
    params = default_params()
    g0 = gain_array('bsmc', params)
    circle = get_scenario('circle')
    su20 = batch.setup(circle, veh, plant, params, duration=20.0)

    t0 = time.perf_counter()
    batch.simulate_one(g0, batch.setup(circle, veh, plant, params, duration=0.01))
    batch.evaluate_setups(g0[None], batch.setup(circle, veh, plant, params, duration=0.01))
    say(f'compile / cache load: {time.perf_counter() - t0:.1f} s')

    # 1. single vehicle, one core
    w, c, _ = best_of(lambda: batch.simulate_one(g0, su20), 5)
    single = su20.n_steps / w
    say(f'single vehicle (batch core, 1 thread): {single:,.0f} steps/s '
        f'({su20.n_steps / max(c, 1e-9):,.0f} per CPU second)  [target 2,000,000]')
    sc20 = circle.with_(duration=20.0)
    closed_loop.run(sc20.with_(duration=0.01), veh, plant, params)
    w, c, _ = best_of(lambda: closed_loop.run(sc20, veh, plant, params), 3)
    say(f'  reference closed_loop.run (logs every step, Python set-up): '
        f'{su20.n_steps / w:,.0f} steps/s')

    # 2. batch, 2 threads
    rng = np.random.default_rng(0)
    for n, dur in ((50, 20.0), (1000, 5.0)):
        su = batch.setup(circle, veh, plant, params, duration=dur)
        gs = g0 * rng.uniform(0.8, 1.25, (n,) + g0.shape)
        w, c, r = best_of(lambda: batch.evaluate_setups(gs, su, threads=threads), 3)
        steps = int(r.steps.sum())
        say(f'batch {n:4d} vehicles x {dur:g} s, {threads} threads: {steps / w:,.0f} '
            f'vehicle-steps/s wall ({threads * steps / max(c, 1e-9):,.0f} with {threads} '
            f'fully available cores, from CPU time; {int(r.diverged.sum())} diverged)  '
            '[target 5,000,000]')

    # 3. solve_ivp, step by step
    n_ivp = int(round(args.ivp_duration / su20.dt))
    su_ivp = batch.setup(circle, veh, plant, params, duration=args.ivp_duration)
    solve_ivp_loop(su_ivp, g0, 5)
    t0 = time.perf_counter()
    iae_ivp, done = solve_ivp_loop(su_ivp, g0, n_ivp)
    w = time.perf_counter() - t0
    ivp = done / w
    core = batch.simulate_one(g0, su_ivp)
    say(f'solve_ivp (RK45 over each 1 ms step, controller in between), {args.ivp_duration:g} '
        f's: {ivp:,.0f} steps/s; core / solve_ivp = {single / ivp:,.0f}x  (total IAE '
        f'{iae_ivp:.6f} vs RK4 core {core[:6].sum():.6f})')

    problem = tune.TuneProblem('bsmc', [('circle', 1.0)], 20.0, threads)
    iae_def50 = circle_iae(problem, problem.default_genes, None)
    iae_def20 = circle_iae(problem, problem.default_genes, 20.0)
    tuned = None

    # 4. one GA run and the protocol estimate
    j_def = float(problem.objective(problem.default_genes[None])[0])
    if not args.skip_ga:
        ev0 = problem.evaluations
        res, w, c = one_ga_run(problem, 0)
        ev = problem.evaluations - ev0
        say(f'one GA run (pop 50, {res.generations} generations, 20 s circle, 1 kHz): '
            f'{w:.1f} s wall ({c:.1f} s CPU), {ev} evaluations = {ev * su20.n_steps:.3g} '
            f'vehicle-steps at most; best J {res.f:.5f} (defaults {j_def:.5f})')
        say(f'20-run protocol estimate: 20 x {w:.1f} s = {20 * w / 60:.1f} min (runs one '
            f'after the other; quad_tune batches all 20 together, which keeps both cores '
            f'busier)  [target 15 min]')
        tuned = res.x

    # 5. the full protocol
    if args.full:
        out = config_path('tuned_bsmc.yaml')
        st = tune.settings_from_args(tune.build_parser().parse_args(
            ['--law', 'bsmc', '--scenario', 'circle', '--out', out]))
        t0 = time.perf_counter()
        hist = tune.tune(st, threads=threads)
        w = time.perf_counter() - t0
        os.remove(st['checkpoint'])     # finished: the checkpoint is not needed any more
        say(f'20-run protocol: {w / 60:.1f} min wall; best J {hist["best_j"]:.5f}, runs J '
            f'{hist["runs_mean_j"]:.5f} +- {hist["runs_std_j"]:.5f}; wrote {out}, '
            f'{st["history"]}, {st["plot"]}')
        tuned = np.array([hist['best_genes'][n] for n in hist['gene_order']])

    # 6. tuned IAE
    if tuned is not None:
        say(f'BSMC circle total IAE, 50 s: tuned {circle_iae(problem, tuned, None):.4f}, '
            f'defaults {iae_def50:.4f}, paper {PAPER_CIRCLE_IAE}; 20 s (the tuning run): '
            f'tuned {circle_iae(problem, tuned, 20.0):.4f}, defaults {iae_def20:.4f}')
    else:
        say(f'BSMC circle total IAE, 50 s: defaults {iae_def50:.4f}, paper '
            f'{PAPER_CIRCLE_IAE} (no GA run)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
