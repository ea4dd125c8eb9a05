"""
The inverse of the rotor map and the rotor-speed allocation of the controller (docs/MODEL.md
1.6). The forward map, rotor speeds to (U1, U2, U3, U4), is plant physics:
quad_sim.rotors, which also gives the rotor layout and signs.

All functions are numba-compiled and take the vehicle constants as scalars, so the plant and
every controller call the same code. The *_scalar forms take and return scalars (no
array traffic); the array forms call them. Kernel conventions: see quad_sim.model.
"""

import numpy as np

from quad_sim.jit import njit

ALLOC_CLIP = 0
ALLOC_PRIORITIZED = 1
ALLOC_MODES = {'clip': ALLOC_CLIP, 'prioritized': ALLOC_PRIORITIZED}


@njit(cache=True, error_model='numpy', inline='always')
def mix_inverse_scalar(k, b, arm, u1, u2, u3, u4):
    """
    Map (U1 [N], U2..U4 [N m]) to squared rotor speeds [rad^2/s^2] exactly, scalar form.

    :return: tuple of the four squared rotor speeds
    """
    c = u1 / (4.0 * k)
    r = u2 / (2.0 * arm * k)
    p = u3 / (2.0 * arm * k)
    y = u4 / (4.0 * b)
    return c - p - y, c - r + y, c + p - y, c + r + y


@njit(cache=True, error_model='numpy', inline='always')
def mix_inverse(k, b, arm, u, w_sq_out):
    """
    Map (U1..U4) to squared rotor speeds exactly (no saturation).

    :param u: (U1 [N], U2, U3, U4 [N m]), shape (4,)
    :param w_sq_out: output squared rotor speeds [rad^2/s^2], shape (4,)
    """
    w0, w1, w2, w3 = mix_inverse_scalar(k, b, arm, u[0], u[1], u[2], u[3])
    w_sq_out[0] = w0
    w_sq_out[1] = w1
    w_sq_out[2] = w2
    w_sq_out[3] = w3


@njit(cache=True, error_model='numpy', inline='always')
def _clip_sq(v, wmax_sq):
    """Return (speed [rad/s], changed) of a squared speed clipped into [0, wmax_sq]."""
    if v < 0.0:
        return 0.0, True
    if v > wmax_sq:
        return np.sqrt(wmax_sq), True
    return np.sqrt(v), False


@njit(cache=True, error_model='numpy', inline='always')
def allocate_scalar(k, b, arm, omega_max, mode, u1, u2, u3, u4):
    """
    Turn desired (U1..U4) into rotor speeds inside [0, omega_max], scalar form.

    Same arithmetic as allocate() (which calls this), without array traffic.

    :param omega_max: rotor speed limit [rad/s]
    :param mode: ALLOC_CLIP or ALLOC_PRIORITIZED
    :param u1: desired thrust U1 [N]; u2, u3, u4 desired torques [N m]
    :return: tuple (w1, w2, w3, w4 [rad/s], saturated)
    """
    wmax_sq = omega_max * omega_max
    if mode == ALLOC_CLIP:
        v0, v1, v2, v3 = mix_inverse_scalar(k, b, arm, u1, u2, u3, u4)
        w0, s0 = _clip_sq(v0, wmax_sq)
        w1, s1 = _clip_sq(v1, wmax_sq)
        w2, s2 = _clip_sq(v2, wmax_sq)
        w3, s3 = _clip_sq(v3, wmax_sq)
        return w0, w1, w2, w3, s0 or s1 or s2 or s3
    sat = False
    if u1 < 0.0:
        u1 = 0.0
        sat = True
    elif u1 > 4.0 * k * wmax_sq:
        u1 = 4.0 * k * wmax_sq
        sat = True
    c = u1 / (4.0 * k)
    r = u2 / (2.0 * arm * k)
    p = u3 / (2.0 * arm * k)
    # roll/pitch part per rotor: (-p, -r, +p, +r)
    d_min = min(min(-p, -r), min(p, r))
    d_max = max(max(-p, -r), max(p, r))
    span = d_max - d_min
    if span > wmax_sq:
        scale = wmax_sq / span
        p *= scale
        r *= scale
        d_min *= scale
        d_max *= scale
        sat = True
    lo = -d_min
    hi = wmax_sq - d_max
    if c < lo:
        c = lo
        sat = True
    elif c > hi:
        c = hi
        sat = True
    base0 = c - p
    base1 = c - r
    base2 = c + p
    base3 = c + r
    y = u4 / (4.0 * b)
    # yaw part per rotor: (-y, +y, -y, +y); largest alpha in [0, 1] keeping all inside
    alpha = 1.0
    alpha = _yaw_alpha(alpha, base0, -y, wmax_sq)
    alpha = _yaw_alpha(alpha, base1, y, wmax_sq)
    alpha = _yaw_alpha(alpha, base2, -y, wmax_sq)
    alpha = _yaw_alpha(alpha, base3, y, wmax_sq)
    if alpha < 1.0:
        sat = True
        if alpha < 0.0:
            alpha = 0.0
    # rounding can leave a sum one ulp outside [0, wmax_sq]: the bounds are exact
    return (np.sqrt(min(max(base0 - alpha * y, 0.0), wmax_sq)),
            np.sqrt(min(max(base1 + alpha * y, 0.0), wmax_sq)),
            np.sqrt(min(max(base2 - alpha * y, 0.0), wmax_sq)),
            np.sqrt(min(max(base3 + alpha * y, 0.0), wmax_sq)), sat)


@njit(cache=True, error_model='numpy', inline='always')
def _yaw_alpha(alpha, base, dy, wmax_sq):
    """Return min(alpha, largest a keeping base + a dy inside [0, wmax_sq])."""
    if dy > 0.0 and base + dy > wmax_sq:
        a = (wmax_sq - base) / dy
        if a < alpha:
            return a
    elif dy < 0.0 and base + dy < 0.0:
        a = -base / dy
        if a < alpha:
            return a
    return alpha


@njit(cache=True, error_model='numpy', inline='always')
def allocate(k, b, arm, omega_max, mode, u, w_out):
    """
    Turn desired (U1..U4) into rotor speeds inside [0, omega_max].

    mode ALLOC_CLIP clips each squared speed; ALLOC_PRIORITIZED keeps roll/pitch first, then
    thrust, then yaw (docs/MODEL.md 1.6).

    :param omega_max: rotor speed limit [rad/s]
    :param mode: ALLOC_CLIP or ALLOC_PRIORITIZED
    :param u: desired (U1 [N], U2, U3, U4 [N m]), shape (4,)
    :param w_out: output rotor speeds [rad/s], shape (4,)
    :return: True if any clipping, scaling or shifting happened (saturated step)
    """
    w0, w1, w2, w3, sat = allocate_scalar(k, b, arm, omega_max, mode, u[0], u[1], u[2], u[3])
    w_out[0] = w0
    w_out[1] = w1
    w_out[2] = w2
    w_out[3] = w3
    return sat
