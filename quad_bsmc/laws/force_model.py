"""
The vertical force model shared by the mass estimators (docs/MODEL.md 2.10): what the
controller knows of the force that accelerated the vehicle over one control step.

    f = mean applied thrust x mean tilt - A_z x mean vertical speed        [N]

the applied thrust being the allocated U1 through a first-order motor lag tau_m (the lag of
the rotor speeds of docs/MODEL.md 1.6 taken on the thrust, exact for small changes), tilt
cos(phi) cos(theta) and the vertical speed averaged over the step's two ends (trapezoid).

Limits LIM_* clip finite inputs so that no product of the estimators overflows; a step
outside [DT_MIN, DT_MAX) changes nothing. Kernel conventions (njit, error_model='numpy',
inline='always', no allocation): see quad_sim.model.
"""

import numpy as np

from quad_sim.jit import njit

LIM_S = 1.0e4      # |s| clip [m/s]
LIM_U1 = 1.0e6     # |U1| clip [N]
LIM_VZ = 1.0e4     # |vz| clip [m/s]
LIM_Y = 1.0e6      # |z_ddot + g| and |w| clip [m/s^2]
DT_MIN = 1.0e-6    # shortest step an estimator takes [s]
DT_MAX = 1.0       # a step this long or longer (or NaN) changes nothing [s]


@njit(cache=True, error_model='numpy', inline='always')
def clip(x, lo, hi):
    """Return x clipped to [lo, hi] (x finite)."""
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


@njit(cache=True, error_model='numpy', inline='always')
def start_state(st, i, n, m0, mass_min, mass_max):
    """Zero an estimator's state st[i:i + n] and start its estimate st[i] at m0 [kg],
    projected into [mass_min, mass_max] (mass_min if m0 is not finite)."""
    for q in range(n):
        st[i + q] = 0.0
    st[i] = clip(m0, mass_min, mass_max) if np.isfinite(m0) else mass_min


@njit(cache=True, error_model='numpy', inline='always')
def thrust_interval(u1, u1a, tau, dt):
    """
    Return (mean, end) of the applied thrust [N] over one step of first-order motor lag.

    The command u1 [N] is held for dt [s] from the applied value u1a [N]: the applied thrust
    is u1 + (u1a - u1) exp(-t / tau). tau <= 0: ideal motors, (u1, u1).
    """
    if not tau > 0.0:
        return u1, u1
    x = dt / tau
    decay = np.exp(-x)
    mean_frac = -np.expm1(-x) / x if x > 1e-12 else 1.0
    return u1 + (u1a - u1) * mean_frac, u1 + (u1a - u1) * decay


@njit(cache=True, error_model='numpy', inline='always')
def interval_force(u1, u1a, tilt0, vz0, tilt1, vz1, drag_z, tau, dt):
    """
    Return (f, u1a_end): the mean vertical force besides gravity over one step [N] and the
    applied thrust at its end [N] (module docstring).

    :param u1: thrust command held over the step [N]; u1a: applied thrust at its start [N]
    :param tilt0, tilt1: cos(phi) cos(theta) at the start and the end [-]
    :param vz0, vz1: vertical speed at the start and the end [m/s; world ENU z]
    :param drag_z: linear vertical drag A_z [kg/s]; tau: motor time constant [s]
    """
    u1_mean, u1a_end = thrust_interval(u1, u1a, tau, dt)
    return u1_mean * 0.5 * (tilt0 + tilt1) - drag_z * 0.5 * (vz0 + vz1), u1a_end
