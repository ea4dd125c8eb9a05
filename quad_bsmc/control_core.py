"""
Numba kernel of the control laws of quad_bsmc.laws: BSMC (docs/MODEL.md 2), SMC and BSC
(docs/MODEL.md 3), and any law registered there.

One step follows docs/MODEL.md 2.8: z -> U1 (and U1_bar), x/y -> Ux, Uy, desired roll/pitch with
clamps, third-order command filter, attitude -> U2..U4, allocation -> rotor speeds.

Data passed as arrays (index constants below) so that a batch of vehicles runs the same code:
    c   controller constants (N_C,), built by quad_bsmc.controllers.pack_config(); the
        mass estimator's parameters at C_EP (quad_bsmc.laws.ESTIMATORS, docs/MODEL.md 2.10)
    g   gains laws.GAIN_SHAPE: rows x, y, z, phi, theta, psi; each law fills the columns of
        its gain table (quad_bsmc.laws.<law>.GAINS), the others are zero
    mem controller memory (N_MEM,): filter states, last rotor command, mass estimator state
    meas measured state (12,): position [m; ENU], velocity [m/s; ENU], ZYX Euler angles [rad],
        body rates [rad/s; FLU]
    ref reference (12+,): see quad_sim.trajectories (R_*)
    out (N_OUT,): see O_* below

Kernel conventions (error_model='numpy', inline='always', no allocation in the step):
see quad_sim.model.
"""

import numpy as np

from quad_bsmc.laws import (channel_law, estimator_reset, estimator_step, N_EST_PARAMS,
                            N_EST_STATE)
from quad_bsmc.mixer import allocate_scalar
from quad_sim.jit import njit
from quad_sim.rotors import mix_scalar

(C_LAW, C_MHAT, C_G, C_L, C_K, C_B, C_JR, C_IXX, C_IYY, C_IZZ, C_AX, C_AY, C_AZ, C_WMAX,
 C_DT, C_TILT, C_COSMIN, C_U1MINF, C_EPS, C_WF, C_REFDER, C_XYTHR, C_DRAG, C_CROSS,
 C_ALLOC) = range(25)
C_EST = 25     # mass estimator id (quad_bsmc.laws.ESTIMATORS; 0: none, m_hat = C_MHAT)
C_EP = 26      # its parameters (N_EST_PARAMS)
N_C = C_EP + N_EST_PARAMS
EST_NONE = 0
REFDER_FILTER, REFDER_ZERO = 0, 1
XYTHR_EQ, XYTHR_ACTUAL = 0, 1

M_INIT = 0
M_FPHI = 1     # filtered phi_d: value, rate, acceleration
M_FTHETA = 4   # filtered theta_d: value, rate, acceleration
M_WPREV = 7    # last rotor command (4) [rad/s]
M_EST_ID = 11  # id of the estimator whose state M_EST holds (0: none started)
M_EST = 12     # mass estimator state (N_EST_STATE), the estimate first [kg]
N_MEM = M_EST + N_EST_STATE

O_U = 0        # desired U1 [N], U2, U3, U4 [N m] (before allocation)
O_W = 4        # rotor speed command [rad/s] (4)
O_PHID = 8     # raw desired roll [rad]
O_THETAD = 9   # raw desired pitch [rad]
O_PHIF = 10    # filtered desired roll [rad]
O_THETAF = 11  # filtered desired pitch [rad]
O_S = 12       # sliding variables s_x..s_psi (6) (BSC: e2)
O_SAT = 18     # 1.0 if the allocation saturated
O_UX = 19      # virtual control Ux [-]
O_UY = 20      # virtual control Uy [-]
O_U1BAR = 21   # U1 used by the x/y laws [N]
O_UA = 22      # allocated U1 [N], U2, U3, U4 [N m] (re-mixed from the rotor command)
O_MHAT = 26    # model mass m_hat used this step [kg] (told, or estimated: docs/MODEL.md 2.10)
N_OUT = 27
OUT_LABELS = ('u1', 'u2', 'u3', 'u4', 'w1_cmd', 'w2_cmd', 'w3_cmd', 'w4_cmd', 'phi_d',
              'theta_d', 'phi_f', 'theta_f', 's_x', 's_y', 's_z', 's_phi', 's_theta', 's_psi',
              'saturated', 'ux', 'uy', 'u1_bar', 'u1_alloc', 'u2_alloc', 'u3_alloc',
              'u4_alloc', 'mass_hat')


@njit(cache=True, error_model='numpy', inline='always')
def _filter_rk4(x0, x1, x2, u, wf, dt):
    """
    Return the filter state (value, rate, acceleration) advanced by dt (RK4, u held).

    Third-order critically damped filter of docs/MODEL.md 2.5, from the state (x0, x1, x2).
    """
    w2 = wf * wf
    w3 = w2 * wf
    a0, a1, a2 = x1, x2, w3 * (u - x0) - 3.0 * w2 * x1 - 3.0 * wf * x2
    y0, y1, y2 = x0 + 0.5 * dt * a0, x1 + 0.5 * dt * a1, x2 + 0.5 * dt * a2
    b0, b1, b2 = y1, y2, w3 * (u - y0) - 3.0 * w2 * y1 - 3.0 * wf * y2
    y0, y1, y2 = x0 + 0.5 * dt * b0, x1 + 0.5 * dt * b1, x2 + 0.5 * dt * b2
    c0, c1, c2 = y1, y2, w3 * (u - y0) - 3.0 * w2 * y1 - 3.0 * wf * y2
    y0, y1, y2 = x0 + dt * c0, x1 + dt * c1, x2 + dt * c2
    d0, d1, d2 = y1, y2, w3 * (u - y0) - 3.0 * w2 * y1 - 3.0 * wf * y2
    return (x0 + dt / 6.0 * (a0 + 2.0 * b0 + 2.0 * c0 + d0),
            x1 + dt / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
            x2 + dt / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2))


@njit(cache=True, error_model='numpy', inline='always')
def _filter_advance(f, u, wf, dt):
    """Advance the third-order critically damped filter state f (3,) by dt (RK4, u held)."""
    f[0], f[1], f[2] = _filter_rk4(f[0], f[1], f[2], u, wf, dt)


@njit(cache=True, error_model='numpy', inline='always')
def _filter_advance_at(m, i, u, wf, dt):
    """Advance the filter state m[i:i + 3] in place (no array view)."""
    m[i], m[i + 1], m[i + 2] = _filter_rk4(m[i], m[i + 1], m[i + 2], u, wf, dt)


@njit(cache=True, error_model='numpy', inline='always')
def wrap_angle(a):
    """Wrap an angle [rad] to (-pi, pi]."""
    w = a + np.pi
    # fmod is exact and returns w itself when |w| < 2 pi: skip the call then (same bits)
    if not -2.0 * np.pi < w < 2.0 * np.pi:
        w = np.fmod(w, 2.0 * np.pi)
    if w <= 0.0:
        w += 2.0 * np.pi
    return w - np.pi


@njit(cache=True, error_model='numpy', inline='always')
def control_step(c, g, mem, meas, ref, out):
    """
    Compute one control step (docs/MODEL.md 2.8) and write the results into out (N_OUT,).

    mem is updated (command filter, last rotor command, mass estimate). With an estimator
    (c[C_EST] > 0) the model mass is its estimate, started at c[C_MHAT] on the first step
    (and after a reset, or a change of estimator) and advanced after the allocation, for the
    next step (docs/MODEL.md 2.10).
    """
    law = int(c[C_LAW])
    eps = c[C_EPS]
    cross = c[C_CROSS] > 0.5
    mhat = c[C_MHAT]
    est = int(c[C_EST])
    if est != EST_NONE:
        if mem[M_EST_ID] != est:
            estimator_reset(est, mem, M_EST, c, C_EP, mhat)
            mem[M_EST_ID] = est
        mhat = mem[M_EST]
    grav = c[C_G]
    k = c[C_K]
    tmax = 4.0 * k * c[C_WMAX] * c[C_WMAX]
    phi, theta, psi = meas[6], meas[7], meas[8]
    p, q, r = meas[9], meas[10], meas[11]
    cphi, sphi = np.cos(phi), np.sin(phi)
    cth = np.cos(theta)
    tth = np.tan(theta)
    dphi = p + sphi * tth * q + cphi * tth * r
    dtheta = cphi * q - sphi * r
    dpsi = (sphi * q + cphi * r) / cth
    drag = c[C_DRAG] > 0.5

    # z -> U1 (docs/MODEL.md 2.2)
    nu_z, s_z, sw_z = channel_law(law, g, 2, ref[2] - meas[2], ref[5] - meas[5], ref[8],
                                  eps, cross)
    acc_z = nu_z + grav
    if drag:
        acc_z += c[C_AZ] / mhat * meas[5]
    tilt = max(cphi * cth, c[C_COSMIN])
    u1 = min(max(mhat * acc_z / tilt, 0.0), tmax)
    if c[C_XYTHR] == XYTHR_EQ:
        u1bar = mhat * (acc_z - sw_z) / tilt
    else:
        u1bar = u1
    u1bar = min(max(u1bar, c[C_U1MINF] * mhat * grav), tmax)

    # x, y -> Ux, Uy (docs/MODEL.md 2.4)
    nu_x, s_x, _ = channel_law(law, g, 0, ref[0] - meas[0], ref[3] - meas[3], ref[6], eps,
                               cross)
    nu_y, s_y, _ = channel_law(law, g, 1, ref[1] - meas[1], ref[4] - meas[4], ref[7], eps,
                               cross)
    if drag:
        nu_x += c[C_AX] / mhat * meas[3]
        nu_y += c[C_AY] / mhat * meas[4]
    ux = mhat * nu_x / u1bar
    uy = mhat * nu_y / u1bar

    # desired roll and pitch with clamps (docs/MODEL.md 2.5)
    psid = ref[9]
    lim = np.sin(c[C_TILT])
    a = ux * np.sin(psid) - uy * np.cos(psid)
    phid = np.arcsin(min(max(a, -lim), lim))
    a = (ux * np.cos(psid) + uy * np.sin(psid)) / np.cos(phid)
    thetad = np.arcsin(min(max(a, -lim), lim))
    if c[C_REFDER] == REFDER_ZERO or mem[M_INIT] == 0.0:
        # no filter (zero derivatives), or its first step: start at the command, at rest
        mem[M_FPHI] = phid
        mem[M_FPHI + 1] = 0.0
        mem[M_FPHI + 2] = 0.0
        mem[M_FTHETA] = thetad
        mem[M_FTHETA + 1] = 0.0
        mem[M_FTHETA + 2] = 0.0
    else:
        _filter_advance_at(mem, M_FPHI, phid, c[C_WF], c[C_DT])
        _filter_advance_at(mem, M_FTHETA, thetad, c[C_WF], c[C_DT])
    mem[M_INIT] = 1.0

    # attitude -> U2, U3, U4 (docs/MODEL.md 2.3)
    ixx, iyy, izz, jr = c[C_IXX], c[C_IYY], c[C_IZZ], c[C_JR]
    omega_r = mem[M_WPREV] - mem[M_WPREV + 1] + mem[M_WPREV + 2] - mem[M_WPREV + 3]
    nu_phi, s_phi, _ = channel_law(law, g, 3, mem[M_FPHI] - phi, mem[M_FPHI + 1] - dphi,
                                   mem[M_FPHI + 2], eps, cross)
    nu_th, s_th, _ = channel_law(law, g, 4, mem[M_FTHETA] - theta, mem[M_FTHETA + 1] - dtheta,
                                 mem[M_FTHETA + 2], eps, cross)
    nu_psi, s_psi, _ = channel_law(law, g, 5, wrap_angle(psid - psi), ref[10] - dpsi, ref[11],
                                   eps, cross)
    u2 = ixx * (nu_phi - (iyy - izz) / ixx * dtheta * dpsi + jr / ixx * dtheta * omega_r)
    u3 = iyy * (nu_th - (izz - ixx) / iyy * dphi * dpsi - jr / iyy * dphi * omega_r)
    u4 = izz * (nu_psi - (ixx - iyy) / izz * dphi * dtheta)

    # allocation (docs/MODEL.md 1.6)
    w0, w1, w2, w3, sat = allocate_scalar(k, c[C_B], c[C_L], c[C_WMAX], int(c[C_ALLOC]),
                                          u1, u2, u3, u4)
    out[O_U] = u1
    out[O_U + 1] = u2
    out[O_U + 2] = u3
    out[O_U + 3] = u4
    out[O_W] = w0
    out[O_W + 1] = w1
    out[O_W + 2] = w2
    out[O_W + 3] = w3
    mem[M_WPREV] = w0
    mem[M_WPREV + 1] = w1
    mem[M_WPREV + 2] = w2
    mem[M_WPREV + 3] = w3
    ua0, ua1, ua2, ua3 = mix_scalar(k, c[C_B], c[C_L], w0 * w0, w1 * w1, w2 * w2, w3 * w3)
    out[O_UA] = ua0
    out[O_UA + 1] = ua1
    out[O_UA + 2] = ua2
    out[O_UA + 3] = ua3
    out[O_PHID] = phid
    out[O_THETAD] = thetad
    out[O_PHIF] = mem[M_FPHI]
    out[O_THETAF] = mem[M_FTHETA]
    out[O_S] = s_x
    out[O_S + 1] = s_y
    out[O_S + 2] = s_z
    out[O_S + 3] = s_phi
    out[O_S + 4] = s_th
    out[O_S + 5] = s_psi
    out[O_SAT] = 1.0 if sat else 0.0
    out[O_UX] = ux
    out[O_UY] = uy
    out[O_U1BAR] = u1bar
    out[O_MHAT] = mhat

    # the model mass of the next step (docs/MODEL.md 2.10)
    if est != EST_NONE:
        tilt_now = cphi * cth
        fdrag = c[C_AZ] * meas[5] if drag else 0.0
        estimator_step(est, mem, M_EST, c, C_EP, s_z, (ua0 * tilt_now - fdrag) / mhat, ua0,
                       tilt_now, meas[5], c[C_DT])
