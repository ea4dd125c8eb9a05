"""
The forward rotor map of the vehicle (docs/MODEL.md 1.6): squared rotor speeds to total
thrust and body torques. Plant physics: the plant integrates it, the controller's allocation
(quad_bsmc.mixer) inverts it.

Rotor layout ('+' frame, body FLU): rotor 1 on +x_B, rotor 2 on -y_B, rotor 3 on -x_B,
rotor 4 on +y_B, all at arm length l. Rotors 1 and 3 spin counter-clockwise seen from above
(angular velocity along +z_B), rotors 2 and 4 clockwise.

    U1 = k (w1^2 + w2^2 + w3^2 + w4^2)          total thrust [N; body +z]
    U2 = l k (w4^2 - w2^2)                      roll torque [N m; body +x]
    U3 = l k (w3^2 - w1^2)                      pitch torque [N m; body +y]
    U4 = b (-w1^2 + w2^2 - w3^2 + w4^2)         yaw torque [N m; body +z]

numba-compiled, vehicle constants as scalars; kernel conventions: see quad_sim.model.
"""

from quad_sim.jit import njit


@njit(cache=True, error_model='numpy', inline='always')
def mix_scalar(k, b, arm, w0, w1, w2, w3):
    """
    Map squared rotor speeds to (U1, U2, U3, U4), scalar form (no array traffic).

    :param k: thrust coefficient [N s^2]
    :param b: drag-torque coefficient [N m s^2]
    :param arm: arm length [m]
    :param w0: squared speed of rotor 1 [rad^2/s^2] (w1..w3 likewise for rotors 2..4)
    :return: tuple (U1 [N], U2, U3, U4 [N m])
    """
    return (k * (w0 + w1 + w2 + w3), arm * k * (w3 - w1), arm * k * (w2 - w0),
            b * (-w0 + w1 - w2 + w3))


@njit(cache=True, error_model='numpy', inline='always')
def mix(k, b, arm, w_sq, u_out):
    """
    Map squared rotor speeds to (U1, U2, U3, U4).

    :param k: thrust coefficient [N s^2]
    :param b: drag-torque coefficient [N m s^2]
    :param arm: arm length [m]
    :param w_sq: squared rotor speeds, shape (4,) [rad^2/s^2]
    :param u_out: output (U1 [N], U2, U3, U4 [N m]), shape (4,)
    """
    u1, u2, u3, u4 = mix_scalar(k, b, arm, w_sq[0], w_sq[1], w_sq[2], w_sq[3])
    u_out[0] = u1
    u_out[1] = u2
    u_out[2] = u3
    u_out[3] = u4
