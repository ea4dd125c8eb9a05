"""
Reference trajectories of docs/MODEL.md 5 with analytic derivatives, and their registry.

A trajectory is a kind and a parameter array; traj_eval writes the reference array (18,),
index constants R_*:
    R_P position [m; world ENU] (3), R_V velocity [m/s] (3), R_A acceleration [m/s^2] (3),
    R_PSI yaw [rad], R_DPSI yaw rate [rad/s], R_DDPSI yaw acceleration [rad/s^2],
    R_J jerk [m/s^3] (3), R_S snap [m/s^4] (3).
The controllers use the first 12 entries. KINDS (below) registers each kind with its integer
id, its shape parameters (units, ranges; the values are in config/scenarios.yaml and the
trajectory_generator parameters trajectory.<name>) and its kernel:
    setpoint: (x, y, z, yaw)                 constant, a step at t = 0
    circle:   (radius, omega, z, yaw)        x = R sin wt, y = R cos wt
    figure8:  (ax, ay, omega, z, yaw)        x = ax sin wt, y = ay sin 2wt
    helix:    (radius, omega, vz, yaw)       x = R sin wt, y = R (1 - cos wt), z = vz t
An unknown kind name is an error naming the known ones; an id no kind has gives NaN.
"""

import math
from dataclasses import dataclass

import numpy as np

from quad_sim.dispatch import int_dispatch
from quad_sim.jit import njit

from quad_sim.layout import (N_REF, N_REF_CTRL, R_A, R_DDPSI, R_DPSI, R_J,  # noqa: F401
                             R_P, R_PSI, R_S, R_V)
# |shape parameter| bound (as trajectory_generator's parameter ranges): keeps the reference and
# its derivatives up to amp omega^4 finite
SHAPE_LIMIT = 1e6


@njit(cache=True, error_model='numpy', inline='always')
def _sin_derivs(amp, w, t, phase, out, axis):
    """Write amp*sin(w t + phase) and its four derivatives into the reference array."""
    s = math.sin(w * t + phase)
    c = math.cos(w * t + phase)
    out[R_P + axis] = amp * s
    out[R_V + axis] = amp * w * c
    out[R_A + axis] = -amp * w * w * s
    out[R_J + axis] = -amp * w * w * w * c
    out[R_S + axis] = amp * w * w * w * w * s


@njit(cache=True, error_model='numpy', inline='always')
def _setpoint(tp, t, out):
    """Constant (x, y, z, yaw): a step at t = 0."""
    out[R_P] = tp[0]
    out[R_P + 1] = tp[1]
    out[R_P + 2] = tp[2]
    out[R_PSI] = tp[3]


@njit(cache=True, error_model='numpy', inline='always')
def _circle(tp, t, out):
    """x = R sin wt, y = R cos wt at height z, yaw constant: (radius, omega, z, yaw)."""
    _sin_derivs(tp[0], tp[1], t, 0.0, out, 0)
    _sin_derivs(tp[0], tp[1], t, 0.5 * math.pi, out, 1)
    out[R_P + 2] = tp[2]
    out[R_PSI] = tp[3]


@njit(cache=True, error_model='numpy', inline='always')
def _figure8(tp, t, out):
    """x = ax sin wt, y = ay sin 2wt at height z, yaw constant: (ax, ay, omega, z, yaw)."""
    _sin_derivs(tp[0], tp[2], t, 0.0, out, 0)
    _sin_derivs(tp[1], 2.0 * tp[2], t, 0.0, out, 1)
    out[R_P + 2] = tp[3]
    out[R_PSI] = tp[4]


@njit(cache=True, error_model='numpy', inline='always')
def _helix(tp, t, out):
    """x = R sin wt, y = R (1 - cos wt), z = vz t, yaw constant: (radius, omega, vz, yaw)."""
    _sin_derivs(tp[0], tp[1], t, 0.0, out, 0)
    # y = R (1 - cos wt) = R - R sin(wt + pi/2)
    _sin_derivs(-tp[0], tp[1], t, 0.5 * math.pi, out, 1)
    out[R_P + 1] += tp[0]
    out[R_P + 2] = tp[2] * t
    out[R_V + 2] = tp[2]
    out[R_PSI] = tp[3]


@njit(cache=True, error_model='numpy', inline='always')
def _unknown_kind(tp, t, out):
    """An id no kind has: a NaN reference, which the run's divergence test catches."""
    for i in range(N_REF):
        out[i] = math.nan


@dataclass(frozen=True)
class Shape:
    """
    One shape parameter of a trajectory kind.

    :param name: key in config/scenarios.yaml and parameter trajectory.<name>
    :param unit: SI unit
    :param meaning: what it sets
    :param lo: lower bound
    :param hi: upper bound
    """

    name: str
    unit: str
    meaning: str
    lo: float = -SHAPE_LIMIT
    hi: float = SHAPE_LIMIT


@dataclass(frozen=True)
class Kind:
    """
    A trajectory kind: id, shape parameters (in the order of the parameter array), kernel.

    :param id: integer id in the kernels (never renumber or reuse one)
    :param name: the 'kind' of config/scenarios.yaml and trajectory.kind
    :param params: tuple of Shape, in parameter array order
    :param kernel: numba kernel(tp, t, out) writing its entries of the reference (out is
        zero on entry)
    :param formula: the reference, as docs/MODEL.md 5 gives it
    """

    id: int
    name: str
    params: tuple
    kernel: object
    formula: str


_X = Shape('x', 'm', 'position x (east)')
_Y = Shape('y', 'm', 'position y (north)')
_Z = Shape('z', 'm', 'height')
_YAW = Shape('yaw', 'rad', 'desired yaw, constant')
_R = Shape('radius', 'm', 'radius R')
_W = Shape('omega', 'rad/s', 'angular rate w')

# the registry of the trajectory kinds (docs/MODEL.md 5)
KINDS = (
    Kind(0, 'setpoint', (_X, _Y, _Z, _YAW), _setpoint, 'constant, a step at t = 0'),
    Kind(1, 'circle', (_R, _W, _Z, _YAW), _circle, 'x = R sin wt, y = R cos wt'),
    Kind(2, 'figure8', (Shape('ax', 'm', 'x amplitude'), Shape('ay', 'm', 'y amplitude'), _W,
                        _Z, _YAW), _figure8, 'x = ax sin wt, y = ay sin 2wt'),
    Kind(3, 'helix', (_R, _W, Shape('vz', 'm/s', 'climb rate'), _YAW), _helix,
         'x = R sin wt, y = R (1 - cos wt), z = vz t'),
)
BY_NAME = {k.name: k for k in KINDS}
TRAJ_KINDS = {k.name: k.id for k in KINDS}
TRAJ_PARAMS = {k.name: tuple(p.name for p in k.params) for k in KINDS}
TRAJ_SETPOINT, TRAJ_CIRCLE, TRAJ_FIGURE8, TRAJ_HELIX = (
    TRAJ_KINDS[n] for n in ('setpoint', 'circle', 'figure8', 'helix'))


def _shapes():
    """Return name -> Shape over every kind; a name shared by kinds has one unit and range."""
    out = {}
    for k in KINDS:
        for p in k.params:
            if out.setdefault(p.name, p) != p:
                raise ValueError(f'trajectories: shape parameter {p.name!r} differs between '
                                 'kinds')
    return out


SHAPES = _shapes()
N_TRAJ_PARAMS = max(len(k.params) for k in KINDS)   # longest parameter array

# numba cannot look a kernel up in KINDS at run time: the if-chain on the id is generated once
# from the registry (quad_sim.dispatch), so a kind registered above is dispatched as it is.
_traj_dispatch = int_dispatch('traj_dispatch', ('tp', 't', 'out'),
                              [(k.id, k.kernel) for k in KINDS], _unknown_kind)


@njit(cache=True, error_model='numpy', inline='always')
def traj_eval(kind, tp, t, out):
    """
    Write the reference at time t [s] into out (N_REF,).

    :param kind: kind id (TRAJ_KINDS)
    :param tp: shape parameters (the kind's, in KINDS order)
    """
    for i in range(N_REF):
        out[i] = 0.0
    _traj_dispatch(kind, tp, t, out)


def trajectory_array(kind, shape):
    """
    Return (kind id, parameter array) from a kind name and a dict of shape parameters.

    :raises ValueError: unknown kind (naming the known ones), missing or extra parameter, or
        one that is not a finite number within its range
    """
    if not isinstance(kind, str) or kind not in BY_NAME:
        raise ValueError(f'unknown trajectory kind {kind!r} (one of {", ".join(BY_NAME)})')
    spec = BY_NAME[kind]
    names = TRAJ_PARAMS[kind]
    extra = sorted(set(shape) - set(names), key=str)
    if extra:
        raise ValueError(f'unknown parameter {extra[0]!r} for trajectory {kind!r}')
    vals = []
    for p in spec.params:
        if p.name not in shape:
            raise ValueError(f'missing parameter {p.name!r} for trajectory {kind!r}')
        v = shape[p.name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (p.lo <= v <= p.hi):
            raise ValueError(f'parameter {p.name!r} of trajectory {kind!r} must be a finite '
                             f'number in [{p.lo:g}, {p.hi:g}]')
        vals.append(float(v))
    return spec.id, np.array(vals)
