"""
Adaptive BSMC (law absmc, docs/MODEL.md 2.10): BSMC (docs/MODEL.md 2.1, the same channel
kernel, gains and rule under its own parameter names absmc.<channel>.<gain>) whose model mass
m_hat is estimated online by its update hook, ADAPT (an Estimator of quad_bsmc.laws.base).

Height channel with the true mass m (docs/MODEL.md 2.10):

    s_dot = -k1 sgn(s) - k2 s + (m - m_hat) / m * w - d,    w = F / m_hat,

F = allocated U1 cos(phi) cos(theta) [- A_z vz with compensate_drag] [N], w the vertical
specific force the law believes it commands [m/s^2]. With

    V = s^2 / 2 + W(m_hat / m) / gamma_s,    W(rho) = rho - 1 - ln rho,

the law (projection Proj into [mass_min, mass_max], dead zone s_dz = s - clip(s, +-s0))

    d m_hat / dt = Proj(gamma_s m_hat s_dz w + beta (f_f / y_f - m_hat)),
    beta = gamma_p clip(y_f / y0 - 1, 0, 1)

gives V_dot <= -k1 |s| - k2 s^2 - beta (m - m_hat)^2 / (gamma_s m m_hat) + (terms in d and
in the dead zone). The first term is the tracking (Lyapunov) adaptation, the second the
prediction error of the force model f = m (z_ddot + g) (quad_bsmc.laws.force_model), f and
y = z_ddot + g (differenced vertical velocity) low-passed alike (bandwidth filter_omega), so
that f_f = m y_f holds exactly for a constant mass.

Discrete form, one call per control step after the allocation (adapt_step):
    1. the interval that just ended: y = (vz - vz_prev) / dt + g paired with the force of the
       previous step's command; both low-passed (alpha = 1 - exp(-filter_omega dt)); m_hat
       relaxes towards f_f / y_f exactly for one step of the linear ODE;
    2. tracking term, exact for s and w held: m_hat *= exp(gamma_s s_dz w dt) (exponent
       clipped to +-LIM_X);
    3. projection: m_hat = clip(m_hat, mass_min, mass_max).
The estimate is used from the next control step on. Non-finite inputs skip the part they
feed (a non-finite vz, U1 or tilt also invalidates the pairing of the next call); the
estimate is always finite and inside [mass_min, mass_max].
"""

import numpy as np

from quad_bsmc.laws import bsmc
from quad_bsmc.laws.base import Estimator, Knob, Law, pack_knobs
from quad_bsmc.laws.force_model import (clip, DT_MAX, DT_MIN, interval_force, LIM_S, LIM_U1,
                                        LIM_VZ, LIM_Y, start_state)
from quad_sim.jit import njit

# state (offset i)
A_MHAT = 0    # estimate [kg] (base.ESTIMATE)
A_VALID = 1   # 1: the previous step's sample is valid; 0: just reset; -1: it was invalid
A_U1 = 2      # U1 delivered at the previous step [N]
A_TILT = 3    # cos(phi) cos(theta) at the previous step [-]
A_U1A = 4     # modelled applied thrust after the motor lag [N] (0 after a reset: rotors
              # stopped, docs/MODEL.md 5; the command after an invalid sample)
A_VZ = 5      # vertical velocity at the previous step [m/s; world ENU z]
A_FF = 6      # low-passed vertical force f_f [N]
A_YF = 7      # low-passed measured specific force y_f = LPF(z_ddot + g) [m/s^2]
N_ADAPT = 8

# parameters (offset j): the knobs, then what pack() adds
P_GS, P_GP, P_WF, P_Y0, P_DZ = 0, 1, 2, 3, 4
P_MMIN = 5    # mass_min [kg]
P_MMAX = 6    # mass_max [kg]
P_G = 7       # gravity g [m/s^2] (vehicle.g)
P_AZ = 8      # linear vertical drag A_z of the force model [kg/s] (vehicle.drag_z)
P_TAUM = 9    # motor time constant of the force model [s] (vehicle.tau_m, 0 = ideal)
N_ADAPT_P = 10

LIM_X = 1.0   # largest |ln m_hat| change of the tracking term in one step [-]

KNOBS = (
    Knob('gamma_s', P_GS, 's^2/m^2', 'tracking (Lyapunov) adaptation gain (docs/MODEL.md 2.10)',
         0.0, 10.0),
    Knob('gamma_p', P_GP, '1/s', 'prediction-error gain, identifier bandwidth '
         '(docs/MODEL.md 2.10)', 0.0, 1000.0),
    Knob('filter_omega', P_WF, 'rad/s', 'low-pass of the force and the measured specific '
         'force (docs/MODEL.md 2.10)', 0.1, 5000.0),
    Knob('accel_floor', P_Y0, 'm/s^2', 'prediction term off below y0, full from 2 y0 '
         '(docs/MODEL.md 2.10)', 0.01, 100.0),
    Knob('dead_zone', P_DZ, 'm/s', 'dead zone s0 of s_z in the tracking term '
         '(docs/MODEL.md 2.10)', 0.0, 100.0),
)


@njit(cache=True, error_model='numpy', inline='always')
def adapt_reset(st, i, p, j, m0):
    """Start the estimate at m0 [kg] (projected; mass_min if non-finite), filters empty."""
    start_state(st, i, N_ADAPT, m0, p[j + P_MMIN], p[j + P_MMAX])


@njit(cache=True, error_model='numpy', inline='always')
def dead_zone(s, width):
    """Return s - clip(s, -width, width): zero inside the band, continuous outside."""
    if s > width:
        return s - width
    if s < -width:
        return s + width
    return 0.0


@njit(cache=True, error_model='numpy', inline='always')
def prediction_rate(gp, yf, y0):
    """
    Return beta = gp clip(yf / y0 - 1, 0, 1) [1/s], the rate of the prediction term.

    Zero while the filtered specific force yf is below y0 (thrust near zero, free fall: there
    drag and disturbances dominate and f / y carries no mass information).
    """
    r = yf / y0 - 1.0
    if not r > 0.0:
        return 0.0
    return gp * min(r, 1.0)


@njit(cache=True, error_model='numpy', inline='always')
def prediction_update(m, ff, yf, gp, y0, dt):
    """Return m advanced by dt along d m/dt = beta (ff / yf - m), exactly (beta held)."""
    beta = prediction_rate(gp, yf, y0)
    if beta == 0.0:
        return m
    return m + -np.expm1(-beta * dt) * (ff / yf - m)


@njit(cache=True, error_model='numpy', inline='always')
def tracking_factor(gs, s, w, dz, dt):
    """Return exp(gs s_dz w dt) (s_dz: dead zone of s), exact for s and w held over dt."""
    return np.exp(clip(gs * dead_zone(s, dz) * w * dt, -LIM_X, LIM_X))


@njit(cache=True, error_model='numpy', inline='always')
def adapt_step(st, i, p, j, s, w, u1, tilt, vz, dt):
    """
    Advance the estimate by one control step and return it [kg] (module docstring).

    :param st: state array, this estimator at st[i:i + N_ADAPT] (set by adapt_reset)
    :param p: parameter array, at p[j:j + N_ADAPT_P]
    :param s: height sliding variable s_z of this step [m/s] (docs/MODEL.md 2.1)
    :param w: vertical specific force the height law delivers under its model [m/s^2]
    :param u1: collective thrust allocated this step [N]
    :param tilt: cos(phi) cos(theta) measured this step [-]
    :param vz: measured vertical velocity this step [m/s; world ENU z]
    :param dt: control period [s]
    """
    m = st[i + A_MHAT]
    if not DT_MIN <= dt < DT_MAX:
        return m
    ok_now = np.isfinite(u1) and np.isfinite(tilt) and np.isfinite(vz)
    u1c = clip(u1, -LIM_U1, LIM_U1) if ok_now else 0.0
    tc = clip(tilt, -1.0, 1.0) if ok_now else 0.0
    vzc = clip(vz, -LIM_VZ, LIM_VZ) if ok_now else 0.0

    # 1. prediction error of the interval that just ended
    m1 = m
    if st[i + A_VALID] > 0.5 and ok_now:
        f_prev, st[i + A_U1A] = interval_force(st[i + A_U1], st[i + A_U1A], st[i + A_TILT],
                                               st[i + A_VZ], tc, vzc, p[j + P_AZ],
                                               p[j + P_TAUM], dt)
        y = clip((vzc - st[i + A_VZ]) / dt + p[j + P_G], -LIM_Y, LIM_Y)
        wf = p[j + P_WF]
        alpha = -np.expm1(-wf * dt) if wf * dt < 50.0 else 1.0
        st[i + A_FF] += alpha * (f_prev - st[i + A_FF])
        st[i + A_YF] += alpha * (y - st[i + A_YF])
        m1 = prediction_update(m, st[i + A_FF], st[i + A_YF], p[j + P_GP], p[j + P_Y0], dt)

    # 2. tracking (Lyapunov) term with its dead zone
    if np.isfinite(s) and np.isfinite(w) and p[j + P_GS] > 0.0:
        m1 *= tracking_factor(p[j + P_GS], clip(s, -LIM_S, LIM_S), clip(w, -LIM_Y, LIM_Y),
                              p[j + P_DZ], dt)

    # 3. projection
    m1 = clip(m1, p[j + P_MMIN], p[j + P_MMAX]) if np.isfinite(m1) else m
    st[i + A_MHAT] = m1
    if ok_now:
        if st[i + A_VALID] < -0.5:
            st[i + A_U1A] = u1c
        st[i + A_U1] = u1c
        st[i + A_TILT] = tc
        st[i + A_VZ] = vzc
        st[i + A_VALID] = 1.0
    else:
        st[i + A_VALID] = -1.0
    return m1


SHARED = ((P_MMIN, 'mass_min'), (P_MMAX, 'mass_max'), (P_G, 'vehicle.g'),
          (P_AZ, 'vehicle.drag_z'), (P_TAUM, 'vehicle.tau_m'))


def pack_params(params):
    """Return the parameter array (N_ADAPT_P,) of adapt_step from flat typed parameters."""
    return pack_knobs('absmc', KNOBS, N_ADAPT_P, SHARED, params)


ADAPT = Estimator(name='absmc', title='ABSMC adaptation', doc='docs/MODEL.md 2.10',
                  n_state=N_ADAPT, n_params=N_ADAPT_P, knobs=KNOBS, reset=adapt_reset,
                  step=adapt_step, pack=pack_params)

LAW = Law(name='absmc', title='ABSMC', doc='docs/MODEL.md 2.10', gains=bsmc.GAINS,
          channel=bsmc.channel, rule=bsmc.rule,
          rule_text='{p}: c1 + lam must be > 0 (surface slope)', estimator=ADAPT)
