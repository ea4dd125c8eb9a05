"""
In-process closed loop: plant + controller + trajectory + wind on the same cores the ROS
nodes call, step for step as the lockstep graph runs them (no rclpy).

run() returns a quad_bsmc.record.Record, the type quad_bsmc.analysis.load_run makes of a bag,
so that metrics computed on either agree.
The scenario's odometry noise and transport delay (quad_sim.sensors) act between the plant
and the controller; both off, the loop is bit-identical to the ideal one.
"""

import numpy as np

from quad_bsmc import control_core as cc
from quad_bsmc.record import Record
from quad_bsmc.run_setup import arrays
from quad_sim import model as qm
from quad_sim import sensors
from quad_sim.disturbances import wind_eval
from quad_sim.frames import N_ODOM, odom_to_state, state_to_odom, step_time, yaw_roundtrip
from quad_sim.jit import njit
from quad_sim.trajectories import N_REF, R_PSI, traj_eval


@njit(cache=True)
def run_loop_sensed(p, dt, dt_ns, substeps, c, g, kind, tp, wp, n_steps, s0, div_angle,
                    div_pos, std, dbuf, log_t, log_meas, log_ref, log_out, log_w, log_d,
                    log_truth):
    """
    Run n_steps control/plant steps with the odometry sensor model; return the steps done.

    The controller sees the noisy (std (12,)) and delayed (ring buffer dbuf, D + 1 rows)
    odometry of quad_sim.sensors; log_meas records it, log_truth (N, 12) the true state in
    the same layout (skipped if log_truth has no rows). With std all zero and D = 0 this is
    step for step the plain loop (bit-identical). A return value below n_steps means the
    state diverged at that step (it is not logged).
    """
    s = s0.copy()
    pw = p.copy()   # the plant's constants with the scheduled mass changes applied
    jm = 0
    mem = np.zeros(cc.N_MEM)
    out = np.zeros(cc.N_OUT)
    o = np.zeros(N_ODOM)
    od = np.zeros(N_ODOM)
    ot = np.zeros(N_ODOM)
    meas = np.zeros(12)
    truth = np.zeros(12)
    ref = np.zeros(N_REF)
    d = np.zeros(6)
    w = np.zeros(4)
    model = int(p[qm.P_MODEL])
    sensed = sensors.noisy(std) or dbuf.shape[0] > 1
    keep_truth = log_truth.shape[0] > 0
    for k in range(n_steps):
        if qm.diverged(s, div_angle, div_pos):
            return k
        t = step_time(k, dt_ns)
        jm = qm.mass_schedule(pw, jm, t)
        wind_eval(wp, t, d)
        sensors.measure(s, model, std, o)
        sensors.delay_odom(dbuf, k, o, od)
        odom_to_state(od, meas)
        traj_eval(kind, tp, t, ref)
        ref[R_PSI] = yaw_roundtrip(ref[R_PSI])
        cc.control_step(c, g, mem, meas, ref, out)
        qm.applied_speeds(pw, s, out[cc.O_W:cc.O_W + 4], w)
        log_t[k] = t
        log_meas[k] = meas
        if keep_truth:
            if sensed:
                state_to_odom(s, model, ot)
                odom_to_state(ot, truth)
                log_truth[k] = truth
            else:
                log_truth[k] = meas
        log_ref[k] = ref[:12]
        log_out[k] = out
        log_w[k] = w
        log_d[k] = d
        qm.step(pw, s, out[cc.O_W:cc.O_W + 4], d, dt, substeps)
    return n_steps


@njit(cache=True)
def run_loop(p, dt, dt_ns, substeps, c, g, kind, tp, wp, n_steps, s0, div_angle, div_pos,
             log_t, log_meas, log_ref, log_out, log_w, log_d):
    """
    Run n_steps control/plant steps with ideal odometry and fill the logs; return the number
    of steps done.

    A return value below n_steps means the state diverged at that step (it is not logged).
    """
    return run_loop_sensed(p, dt, dt_ns, substeps, c, g, kind, tp, wp, n_steps, s0,
                           div_angle, div_pos, np.zeros(12), np.zeros((1, N_ODOM)), log_t,
                           log_meas, log_ref, log_out, log_w, log_d, np.zeros((0, 12)))


def run(scenario, vehicle, plant_opts, ctrl_params, x0=None):
    """
    Run a scenario in-process, set up by quad_bsmc.run_setup.arrays().

    :param scenario: quad_sim.scenarios.Scenario (its mass, mass_changes, law, tau_m,
        odom_noise and odom_delay apply; the noise generator is seeded with odom_noise.seed
        at the start)
    :param vehicle: dict of 'vehicle.*' parameters
    :param plant_opts: dict of 'plant.*' parameters
    :param ctrl_params: dict of controller parameters (law and vehicle.* are overridden)
    :return: quad_bsmc.record.Record (vehicle: the run's, with the scenario's mass and tau_m)
    """
    su = arrays(scenario, vehicle, plant_opts, ctrl_params, x0)
    if sensors.noisy(su.std):
        sensors.seed(su.seed)
    n = su.n_steps
    logs = (np.zeros(n), np.zeros((n, 12)), np.zeros((n, 12)), np.zeros((n, cc.N_OUT)),
            np.zeros((n, 4)), np.zeros((n, 6)), np.zeros((n, 12)))
    done = run_loop_sensed(su.p, su.dt, su.dt_ns, su.substeps, su.c, su.g, su.kind, su.tp,
                           su.wp, n, su.s0, su.div_angle, su.div_pos, su.std,
                           sensors.delay_buffer(su.n_delay), *logs)
    t, meas, ref, out, w, d, truth = (a[:done] for a in logs)
    return Record(t=t, meas=meas, ref=ref, att_ref=out[:, [cc.O_PHID, cc.O_THETAD]], out=out,
                  rotor_speeds=w, dt=su.dt, vehicle=su.vehicle, truth=truth, disturbance=d,
                  diverged=done < n,
                  diverged_at=step_time(done, su.dt_ns) if done < n else None)
