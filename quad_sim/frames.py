"""
Conversions between the plant state and what nav_msgs/Odometry carries (REP 103).

Odometry array, shape (13,), index constants O_*:
    position [m; world ENU] (3), orientation quaternion (x, y, z, w) body->world (4),
    linear velocity [m/s; body FLU] (3), angular velocity [rad/s; body FLU] (3).

The ROS nodes and the in-process runs both go through these functions, so a run through the
ROS graph and the same run in-process see bit-identical measurements.

The *_scalar forms return tuples (no allocation); the array forms call them. Kernel
conventions: see quad_sim.model.
"""

import math

from quad_sim.jit import njit
from quad_sim.model import MODEL_FULL, PHI, PSI, THETA, VX, WX

from quad_sim.layout import N_ODOM, O_POS, O_QUAT, O_RATE, O_VEL  # noqa: F401 (the layout)


@njit(cache=True, error_model='numpy', inline='always')
def rotation_scalar(phi, theta, psi):
    """Return R = Rz(psi) Ry(theta) Rx(phi) as a row-major 9-tuple (r00, r01, ..., r22)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return (cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,
            sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf,
            -st, ct * sf, ct * cf)


@njit(cache=True, error_model='numpy', inline='always')
def rotation(phi, theta, psi, r_out):
    """Write R = Rz(psi) Ry(theta) Rx(phi), body FLU -> world ENU, into r_out (3, 3)."""
    r = rotation_scalar(phi, theta, psi)
    r_out[0, 0] = r[0]
    r_out[0, 1] = r[1]
    r_out[0, 2] = r[2]
    r_out[1, 0] = r[3]
    r_out[1, 1] = r[4]
    r_out[1, 2] = r[5]
    r_out[2, 0] = r[6]
    r_out[2, 1] = r[7]
    r_out[2, 2] = r[8]


@njit(cache=True, error_model='numpy', inline='always')
def _quat_terms(cr, sr, cp, sp, cy, sy):
    """Return the quaternion (x, y, z, w) from the half-angle cosines and sines."""
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


@njit(cache=True, error_model='numpy', inline='always')
def euler_to_quat_scalar(phi, theta, psi):
    """Return the quaternion (x, y, z, w) of ZYX Euler angles [rad] as a tuple."""
    return _quat_terms(math.cos(0.5 * phi), math.sin(0.5 * phi), math.cos(0.5 * theta),
                       math.sin(0.5 * theta), math.cos(0.5 * psi), math.sin(0.5 * psi))


@njit(cache=True, error_model='numpy', inline='always')
def euler_to_quat(phi, theta, psi, q_out):
    """Write the quaternion (x, y, z, w) of ZYX Euler angles [rad] into q_out (4,)."""
    q = euler_to_quat_scalar(phi, theta, psi)
    q_out[0] = q[0]
    q_out[1] = q[1]
    q_out[2] = q[2]
    q_out[3] = q[3]


@njit(cache=True, error_model='numpy', inline='always')
def _yaw_of_quat(qx, qy, qz, qw):
    """Return the ZYX yaw [rad] of a unit quaternion."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@njit(cache=True, error_model='numpy', inline='always')
def quat_to_euler_scalar(qx, qy, qz, qw):
    """Return the ZYX Euler angles (roll, pitch, yaw) [rad] of a unit quaternion."""
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    sp = 2.0 * (qw * qy - qz * qx)
    if sp > 1.0:
        sp = 1.0
    elif sp < -1.0:
        sp = -1.0
    return roll, math.asin(sp), _yaw_of_quat(qx, qy, qz, qw)


@njit(cache=True, error_model='numpy', inline='always')
def quat_to_euler(qx, qy, qz, qw, e_out):
    """Write ZYX Euler angles (roll, pitch, yaw) [rad] of a unit quaternion into e_out (3,)."""
    e = quat_to_euler_scalar(qx, qy, qz, qw)
    e_out[0] = e[0]
    e_out[1] = e[1]
    e_out[2] = e[2]


@njit(cache=True, error_model='numpy', inline='always')
def state_to_odom(x, model, o_out):
    """
    Write the Odometry array (13,) of a plant state x (12+,).

    In the 'paper' form the rate states are Euler rates; they are published as the body
    rates W_eta * eta_dot, so that odom_to_state recovers them.

    :param model: MODEL_FULL or MODEL_PAPER
    """
    phi, theta, psi = x[PHI], x[THETA], x[PSI]
    r = rotation_scalar(phi, theta, psi)
    for i in range(3):
        o_out[O_POS + i] = x[i]
    q = euler_to_quat_scalar(phi, theta, psi)
    o_out[O_QUAT] = q[0]
    o_out[O_QUAT + 1] = q[1]
    o_out[O_QUAT + 2] = q[2]
    o_out[O_QUAT + 3] = q[3]
    vx, vy, vz = x[VX], x[VX + 1], x[VX + 2]
    # body velocity = R^T v (columns of R)
    o_out[O_VEL] = r[0] * vx + r[3] * vy + r[6] * vz
    o_out[O_VEL + 1] = r[1] * vx + r[4] * vy + r[7] * vz
    o_out[O_VEL + 2] = r[2] * vx + r[5] * vy + r[8] * vz
    if model == MODEL_FULL:
        for i in range(3):
            o_out[O_RATE + i] = x[WX + i]
    else:
        # cos/sin of phi and theta as in rotation_scalar (same calls, same values)
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        o_out[O_RATE] = x[WX] - st * x[WX + 2]
        o_out[O_RATE + 1] = cf * x[WX + 1] + ct * sf * x[WX + 2]
        o_out[O_RATE + 2] = -sf * x[WX + 1] + ct * cf * x[WX + 2]


@njit(cache=True, error_model='numpy', inline='always')
def odom_to_state(o, m_out):
    """
    Write the measured state (12,) of an Odometry array: position, world velocity, ZYX Euler
    angles and body rates [rad/s; body FLU] (the controller converts them to Euler rates).
    """
    e0, e1, e2 = quat_to_euler_scalar(o[O_QUAT], o[O_QUAT + 1], o[O_QUAT + 2], o[O_QUAT + 3])
    r = rotation_scalar(e0, e1, e2)
    bx, by, bz = o[O_VEL], o[O_VEL + 1], o[O_VEL + 2]
    for i in range(3):
        m_out[i] = o[O_POS + i]
    # world velocity = R v_body (rows of R)
    m_out[VX] = r[0] * bx + r[1] * by + r[2] * bz
    m_out[VX + 1] = r[3] * bx + r[4] * by + r[5] * bz
    m_out[VX + 2] = r[6] * bx + r[7] * by + r[8] * bz
    m_out[PHI] = e0
    m_out[PHI + 1] = e1
    m_out[PHI + 2] = e2
    for i in range(3):
        m_out[WX + i] = o[O_RATE + i]


@njit(cache=True, error_model='numpy', inline='always')
def yaw_roundtrip(psi):
    """Return yaw [rad] as recovered from its quaternion (what the reference message carries)."""
    # euler_to_quat(0, 0, psi) then the yaw of quat_to_euler, with cos(0) = 1 and sin(0) = 0
    # written out (exact), so only the yaw half-angle needs trigonometry
    q = _quat_terms(1.0, 0.0, 1.0, 0.0, math.cos(0.5 * psi), math.sin(0.5 * psi))
    return _yaw_of_quat(q[0], q[1], q[2], q[3])


def steps_of(duration, dt):
    """Return the number of steps of a flight of duration [s] at step dt [s], or None for
    duration 0 (until stopped): the plant flies them, the generator publishes no reference
    beyond them."""
    return int(round(duration / dt)) if duration > 0 else None


@njit(cache=True, error_model='numpy', inline='always')
def step_time(k, dt_ns):
    """Return the simulation time [s] of step k (dt_ns [ns] a step): the one rule of every
    loop and node, so all of them get the same bits from the same stamps."""
    return (k * dt_ns) * 1e-9
