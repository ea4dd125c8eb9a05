"""
Batch closed-loop evaluator: N vehicles simulated at once on all cores (numba prange).

Each vehicle runs exactly the step sequence of quad_bsmc.closed_loop.run_loop with ideal
odometry (no noise, no delay), on the same numba kernels (quad_sim.model, quad_sim.frames,
quad_sim.trajectories, quad_sim.disturbances, quad_bsmc.control_core), per step k:

    diverged? -> stop;  t = k dt;  mass_schedule;  wind_eval;  state_to_odom -> odom_to_state;
    traj_eval + yaw_roundtrip;  control_step;  applied_speeds;  (accumulate);  RK4 step

Nothing is logged: per vehicle only the running sums of the metrics of quad_bsmc.metrics
are kept (docs/MODEL.md 4.2):
    IAE per axis x, y, z [m s], phi, theta, psi [rad s] (errors as
    metrics.tracking_errors: position vs reference, roll/pitch vs the raw desired angles
    out[O_PHID], out[O_THETAD], yaw wrapped), the fraction of saturated steps [-], the
    largest applied rotor speed [rad/s], and the step at which the run diverged.

Vehicles are independent, so the results do not depend on the number of threads.
"""

from dataclasses import dataclass

import numba
import numpy as np
from numba import prange

from quad_bsmc import control_core as cc
from quad_bsmc.laws import GAIN_SHAPE
from quad_bsmc.run_setup import arrays, RunSetup
from quad_sim import model as qm
from quad_sim.disturbances import N_WIND, wind_eval
from quad_sim.frames import N_ODOM, odom_to_state, state_to_odom, step_time, yaw_roundtrip
from quad_sim.jit import njit
from quad_sim.trajectories import N_REF, N_TRAJ_PARAMS, R_PSI, traj_eval

# per-vehicle result row
R_IAE = 0        # IAE x, y, z [m s], phi, theta, psi [rad s] (6)
R_NSAT = 6       # number of saturated steps
R_WMAX = 7       # largest applied rotor speed [rad/s]
R_DONE = 8       # steps done (= n_steps unless diverged)
N_RES = 9
N_TP = N_TRAJ_PARAMS  # trajectory parameter slots

DIVERGED_J = 1e6     # objective of a diverged run (docs/MODEL.md 4.2)
SAT_WEIGHT = 1e3     # rho: weight of the saturated-step fraction (docs/MODEL.md 4.2)


# The core runs without numba's reference counting (_nrt=False): it allocates nothing (all
# scratch comes in from simulate()), and skipping the atomic increments and decrements on
# every array handed to the inlined kernels is worth about 20 % of the step time.
@njit(cache=True, error_model='numpy', _nrt=False)
def _simulate_core(p, c, g, kind, tp, wp, dt, dt_ns, substeps, n_steps, s, div_angle,
                   div_pos, res, mem, out, o, meas, ref, d, w, w_cmd, work):
    """
    Run the steps of simulate() on caller-provided state s and scratch arrays; p is a copy
    (the scheduled mass changes are applied to it).
    """
    model = int(p[qm.P_MODEL])
    jm = 0
    e_x = e_y = e_z = e_phi = e_theta = e_psi = 0.0
    n_sat = 0
    w_max = 0.0
    done = n_steps
    for k in range(n_steps):
        if qm.diverged(s, div_angle, div_pos):
            done = k
            break
        t = step_time(k, dt_ns)
        jm = qm.mass_schedule(p, jm, t)
        wind_eval(wp, t, d)
        state_to_odom(s, model, o)
        odom_to_state(o, meas)
        traj_eval(kind, tp, t, ref)
        ref[R_PSI] = yaw_roundtrip(ref[R_PSI])
        cc.control_step(c, g, mem, meas, ref, out)
        for i in range(4):
            w_cmd[i] = out[cc.O_W + i]
        qm.applied_speeds(p, s, w_cmd, w)
        # metrics.tracking_errors, summed as they come
        e_x += abs(ref[0] - meas[0])
        e_y += abs(ref[1] - meas[1])
        e_z += abs(ref[2] - meas[2])
        e_phi += abs(out[cc.O_PHID] - meas[6])
        e_theta += abs(out[cc.O_THETAD] - meas[7])
        e_psi += abs(cc.wrap_angle(ref[R_PSI] - meas[8]))
        if out[cc.O_SAT] > 0.5:
            n_sat += 1
        for i in range(4):
            if w[i] > w_max:
                w_max = w[i]
        qm.step_work(p, s, w_cmd, d, dt, substeps, work)
    res[R_IAE] = e_x * dt
    res[R_IAE + 1] = e_y * dt
    res[R_IAE + 2] = e_z * dt
    res[R_IAE + 3] = e_phi * dt
    res[R_IAE + 4] = e_theta * dt
    res[R_IAE + 5] = e_psi * dt
    res[R_NSAT] = n_sat
    res[R_WMAX] = w_max
    res[R_DONE] = done


@njit(cache=True, error_model='numpy')
def simulate(p, c, g, kind, tp, wp, dt, dt_ns, substeps, n_steps, s0, div_angle, div_pos,
             res):
    """
    Run one vehicle for up to n_steps steps and write its metric sums into res (N_RES,).

    The step sequence is that of closed_loop.run_loop (ideal odometry); the run stops at the
    first step whose state is diverged (qm.diverged), which is not counted.

    :param p: packed vehicle constants (N_P,)
    :param c: packed controller constants (N_C,)
    :param g: gain array (laws.GAIN_SHAPE) of control_core
    :param kind: trajectory kind id (quad_sim.trajectories.TRAJ_KINDS)
    :param tp: trajectory shape parameters (N_TP,)
    :param wp: packed wind parameters (N_WIND,)
    :param dt: step [s]
    :param dt_ns: step [ns] (the time of step k is (k dt_ns) 1e-9 s, as every node has it)
    :param substeps: RK4 substeps per step
    :param n_steps: number of steps
    :param s0: initial extended state (N_EXT,)
    :param div_angle: roll/pitch limit [rad] of qm.diverged
    :param div_pos: position limit [m] of qm.diverged
    :param res: output row (N_RES,), see R_*
    """
    _simulate_core(p.copy(), c, g, kind, tp, wp, dt, dt_ns, substeps, n_steps, s0.copy(),
                   div_angle, div_pos, res, np.zeros(cc.N_MEM), np.zeros(cc.N_OUT),
                   np.zeros(N_ODOM), np.zeros(12), np.zeros(N_REF), np.zeros(6), np.zeros(4),
                   np.zeros(4), np.zeros((qm.N_WORK, qm.N_EXT)))


@njit(cache=True, error_model='numpy', parallel=True)
def _batch(p, c, g, kind, tp, wp, dt, dt_ns, substeps, n_steps, s0, div_angle, div_pos, res):
    """Run simulate() for every row of the (N, ...) inputs, rows in parallel."""
    for i in prange(g.shape[0]):
        simulate(p[i], c[i], g[i], kind[i], tp[i], wp[i], dt, dt_ns, substeps, n_steps[i],
                 s0[i], div_angle, div_pos, res[i])


@dataclass
class BatchResult:
    """
    Metrics of N closed-loop runs (quad_bsmc.metrics definitions, docs/MODEL.md 4.2).

    :param iae: IAE per axis (N, 6): x, y, z [m s], phi, theta, psi [rad s]
    :param saturation_fraction: fraction of the steps done with a saturated allocation (N,)
    :param max_rotor_speed: largest applied rotor speed [rad/s] (N,)
    :param steps: steps done (N,); below n_steps the run diverged at that step
    :param n_steps: steps requested (N,)
    """

    iae: np.ndarray
    saturation_fraction: np.ndarray
    max_rotor_speed: np.ndarray
    steps: np.ndarray
    n_steps: np.ndarray

    @property
    def total_iae(self):
        """Return the plain sum of the six IAEs (N,) (docs/MODEL.md: 'total IAE')."""
        return self.iae.sum(axis=1)

    @property
    def diverged(self):
        """Return (N,) bool: the run stopped before n_steps."""
        return self.steps < self.n_steps

    def objective(self, sat_weight=SAT_WEIGHT, diverged_j=DIVERGED_J):
        """
        Return the GA objective J (N,) of docs/MODEL.md 4.2.

        J = total IAE + sat_weight * saturation fraction, or diverged_j for a diverged run.
        """
        j = self.total_iae + sat_weight * self.saturation_fraction
        j = np.where(np.isfinite(j), j, diverged_j)
        return np.where(self.diverged, diverged_j, j)


def setup(scenario, vehicle, plant_opts, ctrl_params, x0=None, duration=None):
    """
    Return the RunSetup (quad_bsmc.run_setup.arrays()) of a scenario for the batch.

    :param scenario: quad_sim.scenarios.Scenario (odometry noise and delay must be off)
    :param vehicle: dict of 'vehicle.*' parameters
    :param plant_opts: dict of 'plant.*' parameters
    :param ctrl_params: dict of controller parameters (law and vehicle.* are overridden)
    :param x0: optional initial rigid-body state (12,)
    :param duration: simulated time [s] overriding the scenario's
    :raises ValueError: the scenario has odometry noise or delay (not in the batch)
    :raises ConfigError: invalid controller parameters
    """
    su = arrays(scenario, vehicle, plant_opts, ctrl_params, x0, duration)
    if su.sensed:
        raise ValueError(f'scenario {scenario.name!r}: odometry noise and delay are not '
                         'supported by the batch evaluator')
    return su


def _rows(a, n, width, dtype=float):
    """Return a contiguous (n, width...) array: a per-vehicle array or one row repeated."""
    a = np.asarray(a, dtype=dtype)
    if a.shape == width:
        return np.ascontiguousarray(np.broadcast_to(a, (n,) + width))
    if a.shape != (n,) + width:
        raise ValueError(f'expected shape {width} or {(n,) + width}, got {a.shape}')
    return np.ascontiguousarray(a)


def evaluate_batch(g, p, c, kind, tp, wp, n_steps, dt, substeps=1, div_angle=1.5,
                   div_pos=1e3, s0=None, threads=None):
    """
    Simulate N vehicles in parallel and return their metrics.

    Every per-vehicle input is either one row (shared by all vehicles) or N rows.

    :param g: gain arrays (N,) + laws.GAIN_SHAPE (control_core layout; a single
        GAIN_SHAPE array means N = 1)
    :param p: packed vehicle constants (N_P,) or (N, N_P), e.g. per-vehicle mass
    :param c: packed controller constants (N_C,) or (N, N_C); the law is c[C_LAW]
    :param kind: trajectory kind id, scalar or (N,)
    :param tp: trajectory parameters (<= N_TP,) or (N, N_TP)
    :param wp: packed wind parameters (N_WIND,) or (N, N_WIND)
    :param n_steps: steps, scalar or (N,)
    :param dt: step [s] (shared)
    :param substeps: RK4 substeps per step (shared)
    :param div_angle: divergence roll/pitch limit [rad] (shared)
    :param div_pos: divergence position limit [m] (shared)
    :param s0: initial extended states (N_EXT,) or (N, N_EXT); default at rest at the origin
    :param threads: number of threads (default: numba's current setting; at most the
        number numba started with)
    :return: BatchResult
    """
    g = np.asarray(g, dtype=float)
    if g.ndim == 2:
        g = g[None]
    if g.ndim != 3 or g.shape[1:] != GAIN_SHAPE:
        raise ValueError(f'gains: expected shape (N, {GAIN_SHAPE[0]}, {GAIN_SHAPE[1]}), got '
                         f'{g.shape}')
    n = g.shape[0]
    g = np.ascontiguousarray(g)
    tp = np.asarray(tp, dtype=float)
    if tp.shape[-1] < N_TP:
        pad = np.zeros(tp.shape[:-1] + (N_TP,))
        pad[..., :tp.shape[-1]] = tp
        tp = pad
    p = _rows(p, n, (qm.N_P,))
    c = _rows(c, n, (cc.N_C,))
    tp = _rows(tp, n, (N_TP,))
    wp = _rows(wp, n, (N_WIND,))
    kind = _rows(kind, n, (), np.int64)
    steps = _rows(n_steps, n, (), np.int64)
    s0 = _rows(qm.initial_state() if s0 is None else s0, n, (qm.N_EXT,))
    dt = float(dt)
    dt_ns = int(round(dt * 1e9))
    res = np.zeros((n, N_RES))
    old = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    try:
        # hand out one vehicle at a time: diverging vehicles finish early
        with numba.parallel_chunksize(1):
            _batch(p, c, g, kind, tp, wp, dt, dt_ns, int(substeps), steps, s0,
                   float(div_angle), float(div_pos), res)
    finally:
        numba.set_num_threads(old)
    done = res[:, R_DONE].astype(np.int64)
    frac = np.where(done > 0, res[:, R_NSAT] / np.maximum(done, 1), 0.0)
    return BatchResult(iae=res[:, R_IAE:R_IAE + 6].copy(), saturation_fraction=frac,
                       max_rotor_speed=res[:, R_WMAX].copy(), steps=done, n_steps=steps)


def evaluate_setups(g, setups, threads=None):
    """
    Evaluate gain arrays on run setups: one setup for all, or one setup per vehicle.

    :param g: gain arrays (N,) + laws.GAIN_SHAPE
    :param setups: a RunSetup or a sequence of N RunSetups (dt, substeps and the divergence
        limits must agree)
    :return: BatchResult
    """
    if isinstance(setups, RunSetup):
        su = setups
        return evaluate_batch(g, su.p, su.c, su.kind, su.tp, su.wp, su.n_steps, su.dt,
                              su.substeps, su.div_angle, su.div_pos, su.s0, threads)
    setups = list(setups)
    first = setups[0]
    for su in setups:
        if (su.dt, su.substeps, su.div_angle, su.div_pos) != (
                first.dt, first.substeps, first.div_angle, first.div_pos):
            raise ValueError('setups: dt, substeps and divergence limits must agree')
    return evaluate_batch(g, np.array([su.p for su in setups]),
                          np.array([su.c for su in setups]),
                          np.array([su.kind for su in setups]),
                          np.array([su.tp for su in setups]),
                          np.array([su.wp for su in setups]),
                          np.array([su.n_steps for su in setups]), first.dt, first.substeps,
                          first.div_angle, first.div_pos,
                          np.array([su.s0 for su in setups]), threads)


def simulate_one(g, su):
    """
    Run one vehicle serially on this thread (the single-vehicle core loop) and return res.

    :param g: gain array (laws.GAIN_SHAPE)
    :param su: RunSetup
    :return: result row (N_RES,), see R_*
    """
    res = np.zeros(N_RES)
    simulate(su.p, su.c, np.ascontiguousarray(g, dtype=float), su.kind, su.tp, su.wp, su.dt,
             int(round(su.dt * 1e9)), su.substeps, su.n_steps, su.s0, su.div_angle,
             su.div_pos, res)
    return res
