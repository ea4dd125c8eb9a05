"""
Quadrotor plant: 12-state rigid body, rotors, optional motor lag, RK4 (docs/MODEL.md 1).

Conventions (REP 103): world frame ENU [m], z up, gravity -g e3; body frame FLU.
Euler angles ZYX (yaw psi about z, then pitch theta about y, then roll phi about x) [rad].
Rotor numbering and spin directions: see quad_sim.rotors.

State vector, shape (12,), named by the index constants below:
    X, Y, Z        position [m; world ENU]
    VX, VY, VZ     velocity [m/s; world ENU]
    PHI, THETA, PSI  roll, pitch, yaw [rad; ZYX]
    WX, WY, WZ     angular rate [rad/s]: body rates (p, q, r) [body FLU] for the 'full' form;
                   Euler rates (phi_dot, theta_dot, psi_dot) for the 'paper' form
                   (docs/MODEL.md 1.5)

The integrator state appends the four rotor speeds [rad/s] (index W1..W4), shape (16,).
Disturbances, shape (6,): d_x, d_y, d_z [m/s^2; world], d_phi, d_theta, d_psi [rad/s^2].

Vehicle constants travel as one float array (index constants P_*) built by
VehicleParams.pack(), so that numba kernels and batches take them as data.

Kernel conventions (here and in frames, trajectories, disturbances, mixer, control_core):
error_model='numpy' (a division by zero gives inf/nan instead of raising, so the loops have
no exception paths; every divisor is nonzero in normal use) and inline='always' (numba
inlines the kernel into the jitted caller: no call overhead, no reference counting per
call; called from Python they are ordinary compiled functions). Hot kernels allocate
nothing (scalars and tuples instead of small arrays; step_work() takes its scratch). None of
this changes a result bit. No fastmath anywhere.
"""

from dataclasses import dataclass, fields

import numpy as np

from quad_sim.jit import njit
from quad_sim.rotors import mix_scalar

X, Y, Z, VX, VY, VZ, PHI, THETA, PSI, WX, WY, WZ = range(12)
W1 = 12
N_STATE = 12
N_EXT = 16
N_WORK = 6  # rows of the step_work scratch array (N_WORK, N_EXT): k1..k4, stage, command
# RK4 substep / tau_m above which the motors count as ideal: the lag has settled within the
# substep, and RK4 on it would be unstable beyond h / tau_m = 2.785 (rotor speeds growing
# without bound, negative ones first)
LAG_RK4_LIMIT = 2.5
STATE_NAMES = ('x', 'y', 'z', 'vx', 'vy', 'vz', 'phi', 'theta', 'psi', 'wx', 'wy', 'wz')

MODEL_FULL = 0
MODEL_PAPER = 1
PLANT_MODELS = {'full': MODEL_FULL, 'paper': MODEL_PAPER}

(P_M, P_G, P_L, P_K, P_B, P_JR, P_IXX, P_IYY, P_IZZ, P_AX, P_AY, P_AZ, P_WMAX, P_TAUM,
 P_MODEL) = range(15)
# scheduled payload changes (docs/MODEL.md 5.8): their number, then (time [s], mass [kg])
# pairs in time order; the mass holds from that time on, the inertia is unchanged
P_NMC = 15
P_MC = 16
MAX_MASS_CHANGES = 4
N_P = P_MC + 2 * MAX_MASS_CHANGES
MASS_RANGE = (0.05, 100.0)   # [kg] range of a mass (vehicle.mass's, quad_sim.config)


@dataclass(frozen=True)
class VehicleParams:
    """
    Physical constants of the vehicle (values and sources in config/vehicle.yaml).

    Field names are the ROS parameter names under 'vehicle.'.
    """

    mass: float        # [kg]
    g: float           # [m/s^2]
    arm_length: float  # [m]
    k_thrust: float    # [N s^2]
    b_drag: float      # [N m s^2]
    j_rotor: float     # [kg m^2]
    ixx: float         # [kg m^2]
    iyy: float         # [kg m^2]
    izz: float         # [kg m^2]
    drag_x: float      # [kg/s]
    drag_y: float      # [kg/s]
    drag_z: float      # [kg/s]
    omega_max: float   # [rad/s]
    tau_m: float       # [s], 0 = ideal motors

    @classmethod
    def names(cls):
        """Return the field names in packing order."""
        return tuple(f.name for f in fields(cls))

    def pack(self, model='full', substep=None, mass_changes=()):
        """
        Return the float array the numba kernels take.

        :param model: 'full' or 'paper' plant form
        :param mass_changes: scheduled payload changes, (time [s], mass [kg]) pairs
            (check_mass_changes; applied by mass_schedule)
        :param substep: the RK4 substep [s] it will be integrated with (plant.dt /
            plant.substeps); a motor lag tau_m shorter than substep / LAG_RK4_LIMIT is then
            packed as 0 (ideal motors): it has settled within the substep, and RK4 on it
            would be unstable (rotor speeds growing without bound)
        :return: array of shape (N_P,)
        """
        p = np.zeros(N_P)
        p[:P_MODEL] = [getattr(self, n) for n in self.names()]
        p[P_MODEL] = PLANT_MODELS[model]
        changes = check_mass_changes(mass_changes)
        p[P_NMC] = len(changes)
        for i, (t, m) in enumerate(changes):
            p[P_MC + 2 * i] = t
            p[P_MC + 2 * i + 1] = m
        if substep is not None and substep > LAG_RK4_LIMIT * p[P_TAUM]:
            p[P_TAUM] = 0.0
        return p

    def hover_speed(self):
        """Return the rotor speed [rad/s] that holds a level vehicle still."""
        return hover_speed(self.mass, self.g, self.k_thrust)


def check_mass_changes(changes, where='mass_changes'):
    """
    Return scheduled payload changes as a tuple of (time [s], mass [kg]) float pairs.

    :raises ValueError: more than MAX_MASS_CHANGES, a non-finite or negative time, times not
        increasing, a mass outside MASS_RANGE
    """
    out = []
    for i, pair in enumerate(changes):
        try:
            if any(isinstance(v, bool) for v in pair):
                raise TypeError
            t, m = (float(v) for v in pair)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f'{where}[{i}]: expected (time [s], mass [kg])') from None
        if not (np.isfinite(t) and t >= 0.0):
            raise ValueError(f'{where}[{i}]: time {t!r} must be finite and >= 0 s')
        if out and not t > out[-1][0]:
            raise ValueError(f'{where}[{i}]: times must increase ({t:g} s after '
                             f'{out[-1][0]:g} s)')
        if not MASS_RANGE[0] <= m <= MASS_RANGE[1]:
            raise ValueError(f'{where}[{i}]: mass {m!r} is outside [{MASS_RANGE[0]:g}, '
                             f'{MASS_RANGE[1]:g}] kg')
        out.append((t, m))
    if len(out) > MAX_MASS_CHANGES:
        raise ValueError(f'{where}: at most {MAX_MASS_CHANGES} changes, got {len(out)}')
    return tuple(out)


@njit(cache=True, error_model='numpy', inline='always')
def mass_schedule(p, j, t):
    """
    Apply to p[P_M] the scheduled mass changes due at time t [s] from entry j on and return
    the next entry not yet due (start with j = 0, call once per step before qm.step).

    p is changed in place: run on a copy of the packed constants (the schedule stays in it).
    """
    n = int(p[P_NMC])
    while j < n and p[P_MC + 2 * j] <= t:
        p[P_M] = p[P_MC + 2 * j + 1]
        j += 1
    return j


def hover_speed(mass, g, k_thrust):
    """
    Return the rotor speed [rad/s] that holds a level vehicle still: the exact inverse of the
    mixer at U_1 = m g, U_2 = U_3 = U_4 = 0, w^2 = m g / (4 k) on every rotor (docs/MODEL.md
    1.6). The plant's failsafe and the controller's hold (MODEL 2.9) both use it.

    :param mass: [kg]; g: [m/s^2]; k_thrust: [N s^2]
    """
    return float(np.sqrt(mass * g / (4.0 * k_thrust)))


@njit(cache=True, error_model='numpy', inline='always')
def plant_constants(p):
    """
    Return the per-vehicle constants derivative_c() takes, computed once from p (N_P,).

    Tuple: (m [kg], k [N s^2], b [N m s^2], l [m], g [m/s^2], A_x/m, A_y/m, A_z/m [1/s],
    Ixx, Iyy, Izz, J_r [kg m^2], Iyy - Izz, Izz - Ixx, Ixx - Iyy [kg m^2], full form?,
    tau_m [s]). The values are the very expressions derivative() used inline, so hoisting
    them out of the RK4 stages changes no bit.
    """
    m = p[P_M]
    ixx = p[P_IXX]
    iyy = p[P_IYY]
    izz = p[P_IZZ]
    return (m, p[P_K], p[P_B], p[P_L], p[P_G], p[P_AX] / m, p[P_AY] / m, p[P_AZ] / m,
            ixx, iyy, izz, p[P_JR], iyy - izz, izz - ixx, ixx - iyy,
            p[P_MODEL] == MODEL_FULL, p[P_TAUM])


@njit(cache=True, error_model='numpy', inline='always')
def derivative_c(pc, s, w_cmd, d, out):
    """
    Write ds/dt of the extended state s (16,) into out (16,), constants from plant_constants.

    :param pc: tuple of plant_constants(p)
    """
    (m, k, b, arm, grav, ax_m, ay_m, az_m, ixx, iyy, izz, jr, iyy_izz, izz_ixx, ixx_iyy,
     full, tau) = pc
    u0, u1, u2, u3 = mix_scalar(k, b, arm, s[W1] * s[W1], s[W1 + 1] * s[W1 + 1],
                                s[W1 + 2] * s[W1 + 2], s[W1 + 3] * s[W1 + 3])
    omega_r = s[W1] - s[W1 + 1] + s[W1 + 2] - s[W1 + 3]
    phi = s[PHI]
    theta = s[THETA]
    psi = s[PSI]
    cphi = np.cos(phi)
    sphi = np.sin(phi)
    cth = np.cos(theta)
    sth = np.sin(theta)
    cpsi = np.cos(psi)
    spsi = np.sin(psi)
    out[X] = s[VX]
    out[Y] = s[VY]
    out[Z] = s[VZ]
    out[VX] = u0 / m * (cphi * sth * cpsi + sphi * spsi) - ax_m * s[VX] + d[0]
    out[VY] = u0 / m * (cphi * sth * spsi - sphi * cpsi) - ay_m * s[VY] + d[1]
    out[VZ] = u0 / m * cphi * cth - grav - az_m * s[VZ] + d[2]
    a = s[WX]
    bq = s[WY]
    c = s[WZ]
    # rate dynamics: Euler's equation with the rotor gyroscopic moment; in the 'paper' form
    # the same right-hand side drives the Euler rates (docs/MODEL.md 1.5, W_eta ~ I)
    out[WX] = (iyy_izz * bq * c - jr * bq * omega_r + u1) / ixx + d[3]
    out[WY] = (izz_ixx * a * c + jr * a * omega_r + u2) / iyy + d[4]
    out[WZ] = (ixx_iyy * a * bq + u3) / izz + d[5]
    if full:
        # body rates (p, q, r) -> Euler rates through W_eta^-1 (docs/MODEL.md 1.3)
        tth = sth / cth
        out[PHI] = a + sphi * tth * bq + cphi * tth * c
        out[THETA] = cphi * bq - sphi * c
        out[PSI] = (sphi * bq + cphi * c) / cth
    else:
        out[PHI] = a
        out[THETA] = bq
        out[PSI] = c
    if tau > 0.0:
        for i in range(4):
            out[W1 + i] = (w_cmd[i] - s[W1 + i]) / tau
    else:
        for i in range(4):
            out[W1 + i] = 0.0


@njit(cache=True, error_model='numpy', inline='always')
def derivative(p, s, w_cmd, d, out):
    """
    Write ds/dt of the extended state s (16,) into out (16,).

    :param p: packed vehicle constants (N_P,)
    :param s: extended state: 12 rigid-body states then 4 rotor speeds [rad/s]
    :param w_cmd: commanded rotor speeds [rad/s], already inside [0, omega_max]
    :param d: disturbances (6,) [m/s^2; world], [rad/s^2]
    :param out: output derivative (16,)
    """
    derivative_c(plant_constants(p), s, w_cmd, d, out)


@njit(cache=True, error_model='numpy', inline='always')
def clip_command(p, w_cmd, w_out):
    """
    Clip commanded rotor speeds into [0, omega_max]; a non-finite entry becomes 0.

    :return: number of entries that were changed
    """
    n = 0
    wmax = p[P_WMAX]
    for i in range(4):
        v = w_cmd[i]
        if not np.isfinite(v) or v < 0.0:
            w_out[i] = 0.0
            n += 1
        elif v > wmax:
            w_out[i] = wmax
            n += 1
        else:
            w_out[i] = v
    return n


@njit(cache=True, error_model='numpy', inline='always')
def step_work(p, s, w_cmd, d, dt, substeps, work):
    """
    Advance s (16,) in place by dt like step(), with caller-provided scratch (no allocation).

    :param work: scratch (N_WORK, N_EXT), contents ignored and overwritten
    """
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    wc = work[5]
    clip_command(p, w_cmd, wc)
    if p[P_TAUM] <= 0.0:
        for i in range(4):
            s[W1 + i] = wc[i]
    h = dt / substeps
    pc = plant_constants(p)
    for _ in range(substeps):
        derivative_c(pc, s, wc, d, k1)
        for i in range(N_EXT):
            tmp[i] = s[i] + 0.5 * h * k1[i]
        derivative_c(pc, tmp, wc, d, k2)
        for i in range(N_EXT):
            tmp[i] = s[i] + 0.5 * h * k2[i]
        derivative_c(pc, tmp, wc, d, k3)
        for i in range(N_EXT):
            tmp[i] = s[i] + h * k3[i]
        derivative_c(pc, tmp, wc, d, k4)
        for i in range(N_EXT):
            s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, error_model='numpy')
def step(p, s, w_cmd, d, dt, substeps):
    """
    Advance the extended state s (16,) in place by dt with inputs held (zero-order hold).

    Classical RK4 with `substeps` equal substeps. With tau_m = 0 the rotor speeds are set to
    the (clipped) command at once; otherwise they follow the first-order lag inside RK4, which
    is unstable for tau_m below substep / 2.785 (pack(substep=...) turns such a lag off).

    :param dt: step [s]
    :param substeps: RK4 substeps per step
    """
    step_work(p, s, w_cmd, d, dt, substeps, np.empty((N_WORK, N_EXT)))


@njit(cache=True, error_model='numpy', inline='always')
def diverged(s, angle_limit, position_limit):
    """
    Return True if the state is non-finite or beyond the documented limits.

    :param angle_limit: |roll| or |pitch| above this [rad] is divergence (docs/MODEL.md 2.8)
    :param position_limit: |x|, |y| or |z| above this [m] is divergence
    """
    for i in range(N_EXT):
        if not np.isfinite(s[i]):
            return True
    if abs(s[PHI]) > angle_limit or abs(s[THETA]) > angle_limit:
        return True
    for i in range(3):
        if abs(s[i]) > position_limit:
            return True
    return False


def initial_state(x0=None):
    """
    Return an extended state (16,) at rest, level, rotors stopped, optionally from x0 (12,).

    :param x0: optional rigid-body state (12,)
    """
    s = np.zeros(N_EXT)
    if x0 is not None:
        s[:N_STATE] = x0
    return s


@njit(cache=True, error_model='numpy', inline='always')
def applied_speeds(p, s, w_cmd, w_out):
    """
    Write the rotor speeds [rad/s] that act at the start of the step into w_out (4,).

    Ideal motors: the clipped command. With motor lag: the current motor state.
    """
    if p[P_TAUM] <= 0.0:
        clip_command(p, w_cmd, w_out)
    else:
        for i in range(4):
            w_out[i] = s[W1 + i]

