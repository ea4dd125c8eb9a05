"""
Hover-thrust (mass) Kalman filter in the manner of PX4's mc_hover_thrust_estimator: the
baseline estimator KF that feeds a law without an estimator of its own (option
mass_estimator: kf; docs/MODEL.md 2.10).

PX4 (ZeroOrderHoverThrustEkf, read for the idea, no code taken) estimates the normalised
hover thrust Th with a one-state Kalman filter: a random walk, the vertical acceleration
against the model of the commanded thrust, the innovation gated by its normalised square,
and a run of rejections (a low-passed signed test ratio above a threshold) inflating the
variance so that the filter recovers from a sudden change. With the thrust in newtons Th is
proportional to the mass, so the state here is the mass m itself:

    state       m [kg], variance P [kg^2]; prediction P += (q m)^2 T_w per fusion
    measurement a = (vz_k - vz_{k-n}) / T_w, the mean vertical acceleration over a window of
                n control steps (T_w = n dt) from differenced odometry velocity (the
                controller has no accelerometer)
    model       h(m) = f / m - g, f the mean vertical force over the window
                (quad_bsmc.laws.force_model); H = dh/dm = -f / m^2
    update      S = H^2 P + R, innovation r = a - h, test ratio r^2 / (gate^2 S); if < 1:
                K = P H / S, m += K r (projected into [mass_min, mass_max]),
                P = (1 - K H) P (clipped to [P_MIN, (mass_max - mass_min)^2]); else if the
                low-passed signed ratio exceeds recover_ratio: P += recover_bump (q m)^2 T_w
    ratio lpf   time constant recover_tau, input sign(r) min(ratio, 1)

Not taken from PX4: its online estimate of R (a parameter here, set from the odometry noise)
and its speed-dependent noise scaling. Non-finite inputs restart the window; the estimate is
always finite and inside [mass_min, mass_max].
"""

import numpy as np

from quad_bsmc.laws.base import Estimator, Knob, pack_knobs
from quad_bsmc.laws.force_model import (clip, DT_MAX, DT_MIN, interval_force, LIM_U1, LIM_VZ,
                                        start_state)
from quad_sim.jit import njit

# state (offset i)
H_M = 0        # mass estimate [kg] (base.ESTIMATE)
H_P = 1        # its variance [kg^2]
H_VALID = 2    # 1: the previous step's sample is valid; 0: just reset; -1: it was invalid
H_U1 = 3       # U1 allocated at the previous step [N]
H_TILT = 4     # cos(phi) cos(theta) at the previous step [-]
H_FSUM = 5     # sum of the interval forces of the current window [N]
H_N = 6        # number of intervals in the current window [-]
H_VZ0 = 7      # vertical velocity at the window start [m/s]
H_RATIO = 8    # low-passed signed innovation test ratio [-]
H_INNOV = 9    # last innovation [m/s^2]
H_TEST = 10    # last innovation test ratio [-] (>= 1: rejected)
H_VZP = 11     # vertical velocity at the previous step [m/s]
H_U1A = 12     # modelled applied thrust after the motor lag [N] (0 after a reset)
N_HTE = 13

# parameters (offset j): the knobs, then what pack() adds
(Q_QREL, Q_R, Q_GATE, Q_NWIN, Q_SIG0, Q_RTAU, Q_RRATIO, Q_RBUMP) = range(8)
Q_MMIN = 8     # mass_min [kg]
Q_MMAX = 9     # mass_max [kg]
Q_G = 10       # gravity g [m/s^2] (vehicle.g)
Q_AZ = 11      # linear vertical drag A_z of the force model [kg/s] (vehicle.drag_z)
Q_TAUM = 12    # motor time constant of the force model [s] (vehicle.tau_m)
N_HTE_P = 13

P_MIN = 1.0e-12   # [kg^2] floor of the variance
S_MIN = 1.0e-12   # [(m/s^2)^2] floor of R (the gate divides by S >= R)

KNOBS = (
    Knob('process_noise', Q_QREL, '1/sqrt(s)', 'relative random walk q of the mass '
         '(docs/MODEL.md 2.10)', 0.0, 10.0),
    Knob('accel_noise_var', Q_R, '(m/s^2)^2', 'measurement noise variance R of the window '
         'mean acceleration (docs/MODEL.md 2.10)', 1e-6, 1e6),
    Knob('gate', Q_GATE, 'SD', 'innovation gate (docs/MODEL.md 2.10)', 1.0, 100.0),
    Knob('window', Q_NWIN, '-', 'control steps per fusion n (docs/MODEL.md 2.10)', 1, 10000,
         kind='int'),
    Knob('sigma0', Q_SIG0, 'kg', 'initial standard deviation of the estimate '
         '(docs/MODEL.md 2.10)', 1e-6, 100.0),
    Knob('recover_tau', Q_RTAU, 's', 'time constant of the test-ratio low-pass '
         '(docs/MODEL.md 2.10)', 1e-3, 100.0),
    Knob('recover_ratio', Q_RRATIO, '-', 'low-passed test ratio that starts the recovery '
         '(docs/MODEL.md 2.10)', 0.0, 1.0),
    Knob('recover_bump', Q_RBUMP, '-', 'variance inflation per rejected fusion, x (q m)^2 T_w '
         '(docs/MODEL.md 2.10)', 0.0, 1e6),
)


@njit(cache=True, error_model='numpy', inline='always')
def _p_max(p, j):
    span = p[j + Q_MMAX] - p[j + Q_MMIN]
    return max(span * span, P_MIN)


@njit(cache=True, error_model='numpy', inline='always')
def hte_reset(st, i, p, j, m0):
    """Start at m0 [kg] (projected; mass_min if non-finite), variance sigma0^2, no window."""
    start_state(st, i, N_HTE, m0, p[j + Q_MMIN], p[j + Q_MMAX])
    st[i + H_P] = clip(p[j + Q_SIG0] * p[j + Q_SIG0], P_MIN, _p_max(p, j))


@njit(cache=True, error_model='numpy', inline='always')
def hte_fuse(st, i, p, j, a, f, t_w):
    """
    Fuse one window: mean vertical acceleration a [m/s^2] against the mean force f [N] over
    t_w [s]. Return True if the measurement passed the gate.
    """
    m = st[i + H_M]
    qm = p[j + Q_QREL] * m
    q_var = qm * qm * t_w
    pv = clip(st[i + H_P] + q_var, P_MIN, _p_max(p, j))
    h = f / m - p[j + Q_G]
    hh = -f / (m * m)
    r_var = max(p[j + Q_R], S_MIN)
    s_var = max(hh * hh * pv + r_var, r_var)
    innov = a - h
    gate = p[j + Q_GATE]
    ratio = innov * innov / (gate * gate * s_var)
    passed = ratio < 1.0
    if passed:
        k = pv * hh / s_var
        st[i + H_M] = clip(m + k * innov, p[j + Q_MMIN], p[j + Q_MMAX])
        pv = clip((1.0 - k * hh) * pv, P_MIN, _p_max(p, j))
    elif abs(st[i + H_RATIO]) > p[j + Q_RRATIO]:
        pv = clip(pv + p[j + Q_RBUMP] * q_var, P_MIN, _p_max(p, j))
    st[i + H_P] = pv
    alpha = t_w / (p[j + Q_RTAU] + t_w)
    signed = min(ratio, 1.0) if innov >= 0.0 else -min(ratio, 1.0)
    st[i + H_RATIO] += alpha * (signed - st[i + H_RATIO])
    st[i + H_INNOV] = innov
    st[i + H_TEST] = ratio
    return passed


@njit(cache=True, error_model='numpy', inline='always')
def hte_step(st, i, p, j, s, w, u1, tilt, vz, dt):
    """
    Advance the filter by one control step and return the mass estimate [kg].

    s and w (the law's sliding variable and specific force) are not used: the estimator
    shape of quad_bsmc.laws.base. u1: allocated collective thrust [N]; tilt: cos(phi)
    cos(theta) [-]; vz: measured vertical velocity [m/s]; dt: control period [s].
    """
    ok = np.isfinite(u1) and np.isfinite(tilt) and np.isfinite(vz) and DT_MIN <= dt < DT_MAX
    if not ok:
        st[i + H_VALID] = -1.0
        return st[i + H_M]
    u1c = clip(u1, -LIM_U1, LIM_U1)
    tc = clip(tilt, -1.0, 1.0)
    vzc = clip(vz, -LIM_VZ, LIM_VZ)
    if st[i + H_VALID] > 0.5:
        f, st[i + H_U1A] = interval_force(st[i + H_U1], st[i + H_U1A], st[i + H_TILT],
                                          st[i + H_VZP], tc, vzc, p[j + Q_AZ],
                                          p[j + Q_TAUM], dt)
        st[i + H_FSUM] += f
        st[i + H_N] += 1.0
        n = st[i + H_N]
        if n >= p[j + Q_NWIN]:
            t_w = n * dt
            hte_fuse(st, i, p, j, (vzc - st[i + H_VZ0]) / t_w, st[i + H_FSUM] / n, t_w)
            st[i + H_FSUM] = 0.0
            st[i + H_N] = 0.0
            st[i + H_VZ0] = vzc
    else:
        st[i + H_FSUM] = 0.0
        st[i + H_N] = 0.0
        st[i + H_VZ0] = vzc
        if st[i + H_VALID] < -0.5:
            st[i + H_U1A] = u1c
    st[i + H_U1] = u1c
    st[i + H_TILT] = tc
    st[i + H_VZP] = vzc
    st[i + H_VALID] = 1.0
    return st[i + H_M]


SHARED = ((Q_MMIN, 'mass_min'), (Q_MMAX, 'mass_max'), (Q_G, 'vehicle.g'),
          (Q_AZ, 'vehicle.drag_z'), (Q_TAUM, 'vehicle.tau_m'))


def pack_params(params):
    """Return the parameter array (N_HTE_P,) of hte_step from flat typed parameters."""
    return pack_knobs('kf', KNOBS, N_HTE_P, SHARED, params)


KF = Estimator(name='kf', title='hover-thrust KF', doc='docs/MODEL.md 2.10', n_state=N_HTE,
               n_params=N_HTE_P, knobs=KNOBS, reset=hte_reset, step=hte_step, pack=pack_params)
