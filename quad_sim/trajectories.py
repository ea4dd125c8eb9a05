"""
Reference trajectories of docs/MODEL.md 5 with analytic derivatives.

A trajectory is a kind (TRAJ_*) and a parameter array; traj_eval writes the reference array
(18,), index constants R_*:
    R_P position [m; world ENU] (3), R_V velocity [m/s] (3), R_A acceleration [m/s^2] (3),
    R_PSI yaw [rad], R_DPSI yaw rate [rad/s], R_DDPSI yaw acceleration [rad/s^2],
    R_J jerk [m/s^3] (3), R_S snap [m/s^4] (3).
The controllers use the first 12 entries. Shape parameters (config/scenarios.yaml):
    setpoint: (x, y, z, yaw)                 constant, a step at t = 0
    circle:   (radius, omega, z, yaw)        x = R sin wt, y = R cos wt
    figure8:  (ax, ay, omega, z, yaw)        x = ax sin wt, y = ay sin 2wt
    helix:    (radius, omega, vz, yaw)       x = R sin wt, y = R (1 - cos wt), z = vz t
"""

import numpy as np
from numba import njit

TRAJ_SETPOINT, TRAJ_CIRCLE, TRAJ_FIGURE8, TRAJ_HELIX = range(4)
TRAJ_KINDS = {'setpoint': TRAJ_SETPOINT, 'circle': TRAJ_CIRCLE, 'figure8': TRAJ_FIGURE8,
              'helix': TRAJ_HELIX}
TRAJ_PARAMS = {
    'setpoint': ('x', 'y', 'z', 'yaw'),
    'circle': ('radius', 'omega', 'z', 'yaw'),
    'figure8': ('ax', 'ay', 'omega', 'z', 'yaw'),
    'helix': ('radius', 'omega', 'vz', 'yaw'),
}
R_P, R_V, R_A, R_PSI, R_DPSI, R_DDPSI, R_J, R_S = 0, 3, 6, 9, 10, 11, 12, 15
N_REF = 18
N_REF_CTRL = 12
# |shape parameter| bound (as trajectory_generator's parameter ranges): keeps the reference and
# its derivatives up to amp omega^4 finite
SHAPE_LIMIT = 1e6


@njit(cache=True, error_model='numpy', inline='always')
def _sin_derivs(amp, w, t, phase, out, axis):
    """Write amp*sin(w t + phase) and its four derivatives into the reference array."""
    s = np.sin(w * t + phase)
    c = np.cos(w * t + phase)
    out[R_P + axis] = amp * s
    out[R_V + axis] = amp * w * c
    out[R_A + axis] = -amp * w * w * s
    out[R_J + axis] = -amp * w * w * w * c
    out[R_S + axis] = amp * w * w * w * w * s


@njit(cache=True, error_model='numpy', inline='always')
def traj_eval(kind, tp, t, out):
    """
    Write the reference at time t [s] into out (N_REF,).

    :param kind: TRAJ_* constant
    :param tp: shape parameters (see module docstring)
    """
    for i in range(N_REF):
        out[i] = 0.0
    if kind == TRAJ_SETPOINT:
        out[R_P] = tp[0]
        out[R_P + 1] = tp[1]
        out[R_P + 2] = tp[2]
        out[R_PSI] = tp[3]
    elif kind == TRAJ_CIRCLE:
        _sin_derivs(tp[0], tp[1], t, 0.0, out, 0)
        _sin_derivs(tp[0], tp[1], t, 0.5 * np.pi, out, 1)
        out[R_P + 2] = tp[2]
        out[R_PSI] = tp[3]
    elif kind == TRAJ_FIGURE8:
        _sin_derivs(tp[0], tp[2], t, 0.0, out, 0)
        _sin_derivs(tp[1], 2.0 * tp[2], t, 0.0, out, 1)
        out[R_P + 2] = tp[3]
        out[R_PSI] = tp[4]
    else:
        _sin_derivs(tp[0], tp[1], t, 0.0, out, 0)
        # y = R (1 - cos wt) = R - R sin(wt + pi/2)
        _sin_derivs(-tp[0], tp[1], t, 0.5 * np.pi, out, 1)
        out[R_P + 1] += tp[0]
        out[R_P + 2] = tp[2] * t
        out[R_V + 2] = tp[2]
        out[R_PSI] = tp[3]


def trajectory_array(kind, shape):
    """
    Return (kind id, parameter array) from a kind name and a dict of shape parameters.

    :raises ValueError: unknown kind, missing or extra parameter, or one that is not a finite
        number within +-SHAPE_LIMIT
    """
    if not isinstance(kind, str) or kind not in TRAJ_KINDS:
        raise ValueError(f'unknown trajectory kind {kind!r} (one of {", ".join(TRAJ_KINDS)})')
    names = TRAJ_PARAMS[kind]
    extra = sorted(set(shape) - set(names), key=str)
    if extra:
        raise ValueError(f'unknown parameter {extra[0]!r} for trajectory {kind!r}')
    vals = []
    for n in names:
        if n not in shape:
            raise ValueError(f'missing parameter {n!r} for trajectory {kind!r}')
        v = shape[n]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                -SHAPE_LIMIT <= v <= SHAPE_LIMIT):
            raise ValueError(f'parameter {n!r} of trajectory {kind!r} must be a finite number '
                             f'in [{-SHAPE_LIMIT:g}, {SHAPE_LIMIT:g}]')
        vals.append(float(v))
    return TRAJ_KINDS[kind], np.array(vals)
