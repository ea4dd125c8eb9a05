"""
Tests of the plant, the mixer and the rotor allocation (docs/MODEL.md 1).

Given / When / Then on the numbers: hover equilibrium, free fall, torque signs, the
hand-derived linearisation about hover as an oracle, Euler's equation re-implemented with
numpy, saturation limits, motor lag and the divergence check.
"""

import dataclasses
import functools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from quad_bsmc import closed_loop, metrics
from quad_bsmc.controllers import default_params
from quad_bsmc.mixer import ALLOC_CLIP, ALLOC_PRIORITIZED, allocate, mix_inverse
from quad_sim.rotors import mix
from quad_sim import model as qm
from quad_sim.config import defaults, PLANT_SPECS, VEHICLE_SPECS
from quad_sim.scenarios import get_scenario

DT = 1e-3
FORMS = ('full', 'paper')
ZERO_D = np.zeros(6)


@functools.lru_cache(maxsize=None)
def _vehicle_defaults():
    return tuple(defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',)).items())


def vehicle_dict():
    """Return the 'vehicle.*' defaults from config/vehicle.yaml (a fresh dict)."""
    return dict(_vehicle_defaults())


def vehicle(**changes):
    """Return VehicleParams from the config defaults with some fields changed."""
    vp = qm.VehicleParams(**{k.split('.', 1)[1]: v for k, v in vehicle_dict().items()})
    return dataclasses.replace(vp, **changes)


def mixer_matrix(vp):
    """Return the 4x4 mixer matrix of docs/MODEL.md 1.6, typed in from the document."""
    k, b, lk = vp.k_thrust, vp.b_drag, vp.arm_length * vp.k_thrust
    return np.array([[k, k, k, k],
                     [0.0, -lk, 0.0, lk],
                     [-lk, 0.0, lk, 0.0],
                     [-b, b, -b, b]])


def u_scales(vp):
    """Return the natural size of (U1, U2, U3, U4) at full rotor speed."""
    w2 = vp.omega_max ** 2
    lk = vp.arm_length * vp.k_thrust
    return np.array([4.0 * vp.k_thrust * w2, lk * w2, lk * w2, 2.0 * vp.b_drag * w2])


def hover_speeds(vp):
    """Return the rotor speeds of mix_inverse(m g, 0, 0, 0), square-rooted."""
    w_sq = np.empty(4)
    mix_inverse(vp.k_thrust, vp.b_drag, vp.arm_length,
                np.array([vp.mass * vp.g, 0.0, 0.0, 0.0]), w_sq)
    return np.sqrt(w_sq)


def run_open_loop(p, s, w_cmd, n, dt=DT):
    """Step the plant n times with a held command, in place."""
    for _ in range(n):
        qm.step(p, s, w_cmd, ZERO_D, dt, 1)
    return s


def deriv(p, s, d=ZERO_D):
    """Return the 16-state derivative with the rotor state as the applied speed."""
    out = np.empty(qm.N_EXT)
    qm.derivative(p, s, s[qm.W1:].copy(), d, out)
    return out


# --- hover and free fall -------------------------------------------------------------------------


@pytest.mark.parametrize('form', FORMS)
def test_hover_equilibrium_holds_for_1000_steps(form):
    """Hover speeds from the inverse mixer keep a level vehicle (with drag) at rest."""
    # Given the default vehicle (drag 0.25 kg/s on) at rest, level, rotors at hover speed
    vp = vehicle()
    assert vp.drag_x > 0.0 and vp.drag_z > 0.0
    w = hover_speeds(vp)
    assert np.allclose(w, vp.hover_speed(), rtol=1e-12, atol=0.0)
    s = qm.initial_state()
    # When 1000 RK4 steps of 1 ms run
    run_open_loop(vp.pack(form), s, w, 1000)
    # Then position, velocity, angles and rates stay below 1e-12
    assert np.max(np.abs(s[:qm.N_STATE])) < 1e-12
    assert np.array_equal(s[qm.W1:], w)


@pytest.mark.parametrize('form', FORMS)
def test_free_fall_without_drag_is_exact_parabola(form):
    """With rotors off and no drag, z(t) = -g t^2 / 2 (RK4 is exact on polynomials)."""
    # Given a vehicle without drag at rest, rotors off
    vp = vehicle(drag_x=0.0, drag_y=0.0, drag_z=0.0)
    p = vp.pack(form)
    s = qm.initial_state()
    for n in range(1, 1001):
        # When it falls for n steps
        qm.step(p, s, np.zeros(4), ZERO_D, DT, 1)
        t = n * DT
        # Then z and vz are the parabola to rounding, nothing else moves
        assert abs(s[qm.Z] + 0.5 * vp.g * t * t) < 1e-12
        assert abs(s[qm.VZ] + vp.g * t) < 1e-12
    assert np.max(np.abs(np.delete(s[:qm.N_STATE], [qm.Z, qm.VZ]))) == 0.0


def test_free_fall_with_drag_matches_analytic_solution():
    """With drag, z'' = -g - (A/m) z' has z = -(g/a) t + (g/a^2)(1 - exp(-a t)), a = A/m."""
    # Given the default vehicle (A_z = 0.25 kg/s, m = 1.5 kg), rotors off
    vp = vehicle()
    a = vp.drag_z / vp.mass
    p = vp.pack('full')
    s = qm.initial_state()
    worst = 0.0
    for n in range(1, 1001):
        # When it falls for n steps
        qm.step(p, s, np.zeros(4), ZERO_D, DT, 1)
        t = n * DT
        z = -(vp.g / a) * t + vp.g / a ** 2 * (1.0 - math.exp(-a * t))
        vz = -(vp.g / a) * (1.0 - math.exp(-a * t))
        worst = max(worst, abs(s[qm.Z] - z), abs(s[qm.VZ] - vz))
    # Then the RK4 error is below 1e-12 (truncation (a h)^5 / 120 per step is ~1e-18,
    # so what is left is rounding)
    assert worst < 1e-12
    assert abs(s[qm.Z] - (-4.905)) > 0.2  # the drag visibly slowed the fall


# --- torque and force signs ----------------------------------------------------------------------


@pytest.mark.parametrize('form', FORMS)
@pytest.mark.parametrize('axis, raised, lowered', [
    (qm.WX, (3,), (1,)),         # rotor 4 over rotor 2 -> +roll
    (qm.WY, (2,), (0,)),         # rotor 3 over rotor 1 -> +pitch
    (qm.WZ, (1, 3), (0, 2)),     # rotors 2 + 4 over 1 + 3 -> +yaw
])
def test_rotor_differential_turns_the_documented_way(form, axis, raised, lowered):
    """Raise the documented rotors: the vehicle turns positively about that axis."""
    # Given a hovering vehicle and a 5 rad/s speed differential
    vp = vehicle()
    w = hover_speeds(vp)
    w[list(raised)] += 5.0
    w[list(lowered)] -= 5.0
    s = qm.initial_state()
    # When 100 ms pass
    run_open_loop(vp.pack(form), s, w, 100)
    # Then the chosen rate and its angle are positive and dominate the other two
    angle = axis - (qm.WX - qm.PHI)
    others = [i for i in (qm.WX, qm.WY, qm.WZ) if i != axis]
    assert s[axis] > 1e-3 and s[angle] > 1e-5
    assert np.max(np.abs(s[others])) < 1e-3 * s[axis]


def test_positive_roll_and_pitch_tilt_thrust_to_minus_y_and_plus_x():
    """Thrust tilted by +roll pushes towards -y, by +pitch towards +x (ENU/FLU)."""
    # Given hover thrust at phi = 0.1 (then theta = 0.1) rad
    vp = vehicle()
    for idx, acc_axis, sign in ((qm.PHI, qm.VY, -1.0), (qm.THETA, qm.VX, 1.0)):
        x0 = np.zeros(qm.N_STATE)
        x0[idx] = 0.1
        s = qm.initial_state(x0)
        s[qm.W1:] = hover_speeds(vp)
        # When the derivative is evaluated
        out = deriv(vp.pack('full'), s)
        # Then the horizontal acceleration is sign * g sin(0.1)
        assert out[acc_axis] == pytest.approx(sign * vp.g * math.sin(0.1), rel=1e-12)


@given(st.lists(st.floats(0.0, 4300.0 ** 2), min_size=4, max_size=4))
@settings(max_examples=200, deadline=None)
def test_mixer_rows_match_model_md(w_sq):
    """mix() equals the docs/MODEL.md 1.6 matrix: U2 = l k (w4^2 - w2^2), U3 = l k (w3^2 - w1^2)."""
    vp = vehicle()
    w_sq = np.array(w_sq)
    u = np.empty(4)
    mix(vp.k_thrust, vp.b_drag, vp.arm_length, w_sq, u)
    lk = vp.arm_length * vp.k_thrust
    assert u[1] == pytest.approx(lk * (w_sq[3] - w_sq[1]), rel=1e-12, abs=1e-12)
    assert u[2] == pytest.approx(lk * (w_sq[2] - w_sq[0]), rel=1e-12, abs=1e-12)
    assert np.allclose(u, mixer_matrix(vp) @ w_sq, rtol=0.0, atol=1e-12 * u_scales(vp))


# --- Euler's equation and the paper form as oracles ----------------------------------------------


def rot_zyx(phi, theta, psi):
    """Return Rz(psi) Ry(theta) Rx(phi) from the elementary rotations."""
    cf, sf, ct, st_, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta),
                               math.sin(theta), math.cos(psi), math.sin(psi))
    rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    ry = np.array([[ct, 0, st_], [0, 1, 0], [-st_, 0, ct]])
    rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    return rz @ ry @ rx


def w_eta(phi, theta):
    """Return W_eta of docs/MODEL.md 1.3 (body rates = W_eta * Euler rates)."""
    cf, sf, ct, st_ = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    return np.array([[1, 0, -st_], [0, cf, ct * sf], [0, -sf, ct * cf]])


STATES = st.tuples(
    st.lists(st.floats(-5.0, 5.0), min_size=6, max_size=6),      # position, velocity
    st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),      # angles
    st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),      # rates
    st.lists(st.floats(0.0, 4300.0), min_size=4, max_size=4),    # rotor speeds
    st.lists(st.floats(-5.0, 5.0), min_size=6, max_size=6),      # disturbances
)


@given(STATES)
@settings(max_examples=200, deadline=None)
def test_full_form_is_newton_euler_with_gyroscopic_moment(state):
    """The 'full' derivative equals R e3 U1/m - g e3 - A v/m + d and Euler's equation."""
    pv, eta, omega, w, d = (np.array(v) for v in state)
    vp = vehicle()
    s = np.concatenate([pv, eta, omega, w])
    out = deriv(vp.pack('full'), s, d)
    # independent re-implementation (numpy cross products, matrix inverse)
    u = mixer_matrix(vp) @ (w * w)
    m = vp.mass
    acc = (rot_zyx(*eta) @ np.array([0.0, 0.0, u[0]]) / m - np.array([0.0, 0.0, vp.g])
           - np.array([vp.drag_x, vp.drag_y, vp.drag_z]) * pv[3:] / m + d[:3])
    inertia = np.diag([vp.ixx, vp.iyy, vp.izz])
    h = np.array([0.0, 0.0, vp.j_rotor * (w[0] - w[1] + w[2] - w[3])])
    torque = -np.cross(omega, inertia @ omega) - np.cross(omega, h) + u[1:]
    omega_dot = np.linalg.solve(inertia, torque) + d[3:]
    eta_dot = np.linalg.solve(w_eta(eta[0], eta[1]), omega)
    assert np.allclose(out[qm.X:qm.Z + 1], pv[3:], rtol=0.0, atol=0.0)
    assert np.allclose(out[qm.VX:qm.VZ + 1], acc, rtol=1e-12, atol=1e-11)
    assert np.allclose(out[qm.PHI:qm.PSI + 1], eta_dot, rtol=1e-12, atol=1e-11)
    assert np.allclose(out[qm.WX:qm.WZ + 1], omega_dot, rtol=1e-12, atol=1e-9)


@given(STATES)
@settings(max_examples=200, deadline=None)
def test_paper_form_is_model_md_eq25(state):
    """The 'paper' derivative equals docs/MODEL.md 1.5 (Euler rates with a1..a5, b1..b3)."""
    pv, eta, rates, w, d = (np.array(v) for v in state)
    vp = vehicle()
    s = np.concatenate([pv, eta, rates, w])
    out = deriv(vp.pack('paper'), s, d)
    ixx, iyy, izz, jr = vp.ixx, vp.iyy, vp.izz, vp.j_rotor
    a1, a2, a3, a4, a5 = ((iyy - izz) / ixx, jr / ixx, (izz - ixx) / iyy, jr / iyy,
                          (ixx - iyy) / izz)
    u = mixer_matrix(vp) @ (w * w)
    om_r = w[0] - w[1] + w[2] - w[3]
    x8, x10, x12 = rates
    expect = np.array([a1 * x10 * x12 - a2 * x10 * om_r + u[1] / ixx + d[3],
                       a3 * x8 * x12 + a4 * x8 * om_r + u[2] / iyy + d[4],
                       a5 * x8 * x10 + u[3] / izz + d[5]])
    assert np.array_equal(out[qm.PHI:qm.PSI + 1], rates)
    assert np.allclose(out[qm.WX:qm.WZ + 1], expect, rtol=1e-12, atol=1e-9)
    phi, theta, psi = eta
    ux = math.cos(phi) * math.sin(theta) * math.cos(psi) + math.sin(phi) * math.sin(psi)
    assert out[qm.VX] == pytest.approx(u[0] / vp.mass * ux - vp.drag_x / vp.mass * pv[3]
                                       + d[0], rel=1e-12, abs=1e-11)


# --- linearisation about hover -------------------------------------------------------------------


def hover_linearisation(vp, psi0):
    """
    Return (A, B) of the plant about hover at yaw psi0, derived by hand.

    State deviation (12,), input deviation = rotor speed deviation dw (4,) about w0:
    x'' = g (theta cos psi0 + phi sin psi0) - Ax/m vx, y'' = g (theta sin psi0 - phi cos psi0)
    - Ay/m vy, z'' = 2 k w0 sum(dw) / m - Az/m vz, eta' = omega (W_eta = I at level),
    p' = 2 l k w0 (dw4 - dw2) / Ixx, q' = 2 l k w0 (dw3 - dw1) / Iyy,
    r' = 2 b w0 (-dw1 + dw2 - dw3 + dw4) / Izz. Gyroscopic terms are second order
    (Omega_r = 0 at hover).
    """
    m, g, k, b, arm = vp.mass, vp.g, vp.k_thrust, vp.b_drag, vp.arm_length
    w0 = math.sqrt(m * g / (4.0 * k))
    a = np.zeros((12, 12))
    bm = np.zeros((12, 4))
    a[qm.X, qm.VX] = a[qm.Y, qm.VY] = a[qm.Z, qm.VZ] = 1.0
    a[qm.VX, qm.THETA] = g * math.cos(psi0)
    a[qm.VX, qm.PHI] = g * math.sin(psi0)
    a[qm.VY, qm.THETA] = g * math.sin(psi0)
    a[qm.VY, qm.PHI] = -g * math.cos(psi0)
    a[qm.VX, qm.VX] = -vp.drag_x / m
    a[qm.VY, qm.VY] = -vp.drag_y / m
    a[qm.VZ, qm.VZ] = -vp.drag_z / m
    a[qm.PHI, qm.WX] = a[qm.THETA, qm.WY] = a[qm.PSI, qm.WZ] = 1.0
    bm[qm.VZ] = 2.0 * k * w0 / m
    bm[qm.WX] = 2.0 * arm * k * w0 * np.array([0.0, -1.0, 0.0, 1.0]) / vp.ixx
    bm[qm.WY] = 2.0 * arm * k * w0 * np.array([-1.0, 0.0, 1.0, 0.0]) / vp.iyy
    bm[qm.WZ] = 2.0 * b * w0 * np.array([-1.0, 1.0, -1.0, 1.0]) / vp.izz
    return a, bm, w0


def hover_state(w0, psi0):
    """Return the extended hover state (16,) at yaw psi0."""
    s = qm.initial_state()
    s[qm.PSI] = psi0
    s[qm.W1:] = w0
    return s


@pytest.mark.parametrize('form', FORMS)
@pytest.mark.parametrize('psi0', [0.0, 0.7])
def test_nonlinear_deviation_equals_linearisation_to_second_order(form, psi0):
    """f(x0 + e v) - f(x0) - e (A dx + B du) shrinks ~4x each time e halves."""
    # Given hover, the hand-derived (A, B) and a fixed random direction (states [SI],
    # rotor deviations scaled by w0)
    vp = vehicle()
    a, bm, w0 = hover_linearisation(vp, psi0)
    p = vp.pack(form)
    s0 = hover_state(w0, psi0)
    f0 = deriv(p, s0)[:12]
    assert np.max(np.abs(f0)) < 1e-12
    rng = np.random.default_rng(20251)
    dx = rng.uniform(-1.0, 1.0, 12)
    du = rng.uniform(-1.0, 1.0, 4) * w0
    errs = []
    for eps in (1e-3, 5e-4, 2.5e-4, 1.25e-4):
        # When the state and the rotor speeds are perturbed by eps * (dx, du)
        s = s0.copy()
        s[:12] += eps * dx
        s[qm.W1:] += eps * du
        lin = eps * (a @ dx + bm @ du)
        err = np.linalg.norm(deriv(p, s)[:12] - f0 - lin)
        # Then the linear part is right to well under 1 % ...
        assert err < 1e-2 * np.linalg.norm(lin)
        errs.append(err)
    # ... and the remainder is second order: it drops by 4 when eps halves
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 3.8) & (ratios < 4.2)), ratios


@pytest.mark.parametrize('form', FORMS)
@pytest.mark.parametrize('psi0', [0.0, 0.7])
def test_finite_difference_jacobian_matches_hand_linearisation(form, psi0):
    """Central differences of derivative() at hover reproduce the hand-derived A and B."""
    vp = vehicle()
    a, bm, w0 = hover_linearisation(vp, psi0)
    p = vp.pack(form)
    s0 = hover_state(w0, psi0)
    jac = np.zeros((12, 16))
    for j in range(16):
        h = 1e-6 if j < 12 else 1e-3   # [SI] for states, [rad/s] for rotor speeds
        sp, sm = s0.copy(), s0.copy()
        sp[j] += h
        sm[j] -= h
        jac[:, j] = (deriv(p, sp)[:12] - deriv(p, sm)[:12]) / (2.0 * h)
    # truncation h^2 f'''/6 < 1e-11, rounding ~eps |f| / h ~ 1e-9
    assert np.allclose(jac[:, :12], a, rtol=0.0, atol=1e-8)
    assert np.allclose(jac[:, 12:], bm, rtol=1e-8, atol=1e-10)


# --- full and paper forms agree near hover -------------------------------------------------------


def _euler_rates(form, s):
    if form == 'paper':
        return s[qm.WX:qm.WZ + 1].copy()
    return np.linalg.solve(w_eta(s[qm.PHI], s[qm.THETA]), s[qm.WX:qm.WZ + 1])


def _form_difference(eps):
    """Fly both forms for 1 s from a small attitude motion; return (max diff, bound)."""
    vp = vehicle()
    u = np.array([vp.mass * vp.g, 1.0 * eps * vp.ixx, -1.5 * eps * vp.iyy, 1.0 * eps * vp.izz])
    w_sq = np.empty(4)
    mix_inverse(vp.k_thrust, vp.b_drag, vp.arm_length, u, w_sq)
    w = np.sqrt(w_sq)
    traj = {}
    for form in FORMS:
        x0 = np.zeros(qm.N_STATE)
        x0[qm.PHI:qm.PSI + 1] = (eps, -eps, 0.0)
        x0[qm.WX:qm.WZ + 1] = (2.0 * eps, eps, -eps)
        s = qm.initial_state(x0)
        p = vp.pack(form)
        rows = []
        for _ in range(1000):
            qm.step(p, s, w, ZERO_D, DT, 1)
            rows.append(np.concatenate([s[:9], _euler_rates(form, s)]))
        traj[form] = np.array(rows)
    diff = np.abs(traj['full'] - traj['paper']).max(axis=0)
    full = traj['full']
    # the forms differ by (W_eta^-1 - I) omega = O(|phi| + |theta|) |omega| in the Euler
    # rates; over T = 1 s that bounds the angle gap, and g T^2 / 2 times it the position gap
    tilt = np.max(np.abs(full[:, qm.PHI]) + np.abs(full[:, qm.THETA]))
    rate = np.max(np.abs(full[:, 9:12]))
    bound_eta = 1.0 * tilt * rate
    return diff, bound_eta, vp.g


def test_full_and_paper_forms_agree_to_second_order_near_hover():
    """Open loop for 1 s: the forms differ by O(eps^2) in angles, rates and x/y."""
    # Given the same rotor command and initial angles/rates of size eps
    d1, bound, g = _form_difference(0.01)
    d2, _, _ = _form_difference(0.005)
    # Then angles and Euler rates differ by less than T max(|phi|+|theta|) max|omega|,
    # positions by less than g T^2 / 2 times that
    assert np.all(d1[qm.PHI:qm.PSI + 1] < bound)
    assert np.all(d1[9:12] < bound)
    assert np.all(d1[:3] < 0.5 * g * bound)
    # and the gap is second order in eps: halving eps divides it by ~4 (x, y, angles, rates)
    idx = [qm.X, qm.Y, qm.VX, qm.VY, qm.PHI, qm.THETA, qm.PSI, 9, 10, 11]
    ratio = d1[idx] / d2[idx]
    assert np.all((ratio > 3.7) & (ratio < 4.3)), ratio


def test_full_and_paper_forms_give_same_circle_iae_within_1_percent():
    """Closed-loop circle (BSMC defaults): total IAE of the two forms differs < 1 %."""
    veh = vehicle_dict()
    plant = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
    cp = default_params()
    sc = get_scenario('circle')
    totals = {}
    for form in FORMS:
        log = closed_loop.run(sc, veh, dict(plant, **{'plant.model': form}), cp)
        assert log.diverged_at is None
        assert len(log.t) == 50000
        m = metrics.from_log(log, dict(veh, **{'vehicle.mass': sc.mass}))
        totals[form] = m['iae']['total']
    assert totals['full'] != totals['paper']   # two different plants really ran
    assert abs(totals['full'] - totals['paper']) < 0.01 * totals['full']


# --- inverse mixer and allocation ----------------------------------------------------------------

WMAX = 4300.0
INTERIOR = st.lists(st.floats(0.001 * WMAX ** 2, 0.999 * WMAX ** 2), min_size=4, max_size=4)


@given(INTERIOR)
@settings(max_examples=300, deadline=None)
def test_mix_inverse_is_exact_inside_the_feasible_set(w_sq):
    """mix(mix_inverse(U)) == U and mix_inverse(U) == w^2 for U = M w^2, w inside limits."""
    vp = vehicle()
    assert vp.omega_max == WMAX
    w_sq = np.array(w_sq)
    u = mixer_matrix(vp) @ w_sq
    back = np.empty(4)
    mix_inverse(vp.k_thrust, vp.b_drag, vp.arm_length, u, back)
    again = np.empty(4)
    mix(vp.k_thrust, vp.b_drag, vp.arm_length, back, again)
    assert np.allclose(back, w_sq, rtol=0.0, atol=1e-12 * WMAX ** 2)
    assert np.allclose(again, u, rtol=0.0, atol=1e-12 * u_scales(vp))


@given(INTERIOR)
@settings(max_examples=300, deadline=None)
def test_clip_allocation_is_exact_and_unsaturated_inside_the_feasible_set(w_sq):
    """alloc=clip returns sqrt(w^2) unchanged and saturated False for feasible U."""
    vp = vehicle()
    w_sq = np.array(w_sq)
    u = mixer_matrix(vp) @ w_sq
    w = np.empty(4)
    sat = allocate(vp.k_thrust, vp.b_drag, vp.arm_length, WMAX, ALLOC_CLIP, u, w)
    assert not sat
    assert np.allclose(w * w, w_sq, rtol=0.0, atol=1e-12 * WMAX ** 2)


def _stage_fits(vp, u):
    """Return True if no stage of docs/MODEL.md 1.6 prioritized allocation has to act on u."""
    k, arm, w2 = vp.k_thrust, vp.arm_length, WMAX ** 2
    c = u[0] / (4.0 * k)
    rp = max(abs(u[1]), abs(u[2])) / (2.0 * arm * k)
    y = abs(u[3]) / (4.0 * vp.b_drag)
    return 0.0 <= u[0] <= 4.0 * k * w2 and rp <= c <= w2 - rp and rp + y <= min(c, w2 - c)


@given(INTERIOR)
@settings(max_examples=300, deadline=None)
def test_prioritized_allocation_is_exact_where_no_stage_acts(w_sq):
    """alloc=prioritized is exact and unsaturated where thrust, roll/pitch and yaw all fit."""
    vp = vehicle()
    w_sq = np.array(w_sq)
    u = mixer_matrix(vp) @ w_sq
    # strict margin so that rounding cannot trip a stage at its boundary
    assume(_stage_fits(vp, u * (1.0 + 1e-9)) and _stage_fits(vp, u * (1.0 - 1e-9)))
    w = np.empty(4)
    sat = allocate(vp.k_thrust, vp.b_drag, vp.arm_length, WMAX, ALLOC_PRIORITIZED, u, w)
    assert not sat
    assert np.allclose(w * w, w_sq, rtol=0.0, atol=1e-12 * WMAX ** 2)


@pytest.mark.xfail(strict=True, reason='docs/MODEL.md 1.6 prioritized shifts the collective by the '
                   'roll/pitch span alone; a feasible U whose yaw part makes room is altered')
def test_prioritized_allocation_is_exact_for_every_feasible_command():
    """Known gap: w^2 = (0.1, 0.1, 0.1, 0.9) w_max^2 is feasible but gets U1 raised by 1/3."""
    vp = vehicle()
    w_sq = np.array([0.1, 0.1, 0.1, 0.9]) * WMAX ** 2
    u = mixer_matrix(vp) @ w_sq
    w = np.empty(4)
    sat = allocate(vp.k_thrust, vp.b_drag, vp.arm_length, WMAX, ALLOC_PRIORITIZED, u, w)
    assert not sat
    assert np.allclose(w * w, w_sq, rtol=0.0, atol=1e-12 * WMAX ** 2)


BIG_U = st.tuples(st.floats(-2000.0, 2000.0), st.floats(-200.0, 200.0),
                  st.floats(-200.0, 200.0), st.floats(-20.0, 20.0))


@pytest.mark.parametrize('mode', [ALLOC_CLIP, ALLOC_PRIORITIZED])
@given(u=BIG_U)
@settings(max_examples=500, deadline=None)
def test_allocation_never_leaves_the_rotor_limits(mode, u):
    """Any U (up to ~10x the vehicle's authority) gives 0 <= w <= omega_max, flagged."""
    vp = vehicle()
    u = np.array(u)
    w = np.empty(4)
    sat = allocate(vp.k_thrust, vp.b_drag, vp.arm_length, WMAX, mode, u, w)
    assert np.all(np.isfinite(w))
    assert np.all((w >= 0.0) & (w <= WMAX))
    inv = np.empty(4)
    mix_inverse(vp.k_thrust, vp.b_drag, vp.arm_length, u, inv)
    outside = bool(np.any((inv < 0.0) | (inv > WMAX ** 2)))
    if outside:
        assert sat
    if mode == ALLOC_CLIP:
        assert sat == outside
        assert np.array_equal(w, np.sqrt(np.clip(inv, 0.0, WMAX ** 2)))


@given(u1=st.floats(1.0001 * 4.0 * 2.98e-6 * WMAX ** 2, 2000.0), r=st.floats(-0.5, 0.5),
       pt=st.floats(-0.5, 0.5), y=st.floats(-20.0, 20.0))
@settings(max_examples=300, deadline=None)
def test_prioritized_keeps_roll_pitch_when_thrust_is_over_the_limit(u1, r, pt, y):
    """Over-limit thrust with a roll/pitch that fits: U2, U3 applied exactly, flag set."""
    # Given U1 >= 4 k w_max^2 and |U2|, |U3| <= l k w_max^2 (span <= w_max^2)
    vp = vehicle()
    lk_w2 = vp.arm_length * vp.k_thrust * WMAX ** 2
    u = np.array([u1, 2.0 * r * lk_w2, 2.0 * pt * lk_w2, y])
    w = np.empty(4)
    # When allocated in prioritized mode
    sat = allocate(vp.k_thrust, vp.b_drag, vp.arm_length, WMAX, ALLOC_PRIORITIZED, u, w)
    applied = np.empty(4)
    mix(vp.k_thrust, vp.b_drag, vp.arm_length, w * w, applied)
    # Then roll/pitch torques are exact, thrust is the most the roll/pitch part leaves room
    # for: 4 k (w_max^2 - max|delta_rp|), and the step is flagged saturated
    assert sat
    assert np.allclose(applied[1:3], u[1:3], rtol=0.0, atol=1e-12 * lk_w2)
    rp = max(abs(r), abs(pt)) * WMAX ** 2
    assert applied[0] == pytest.approx(4.0 * vp.k_thrust * (WMAX ** 2 - rp), rel=1e-12)
    assert np.all(w <= WMAX)


def test_clip_command_maps_bad_values_into_limits():
    """NaN, +-inf and negative commands become 0, too fast becomes omega_max."""
    vp = vehicle()
    out = np.full(4, -7.0)
    n = qm.clip_command(vp.pack(), np.array([np.nan, -1.0, 5000.0, 100.0]), out)
    assert np.array_equal(out, [0.0, 0.0, WMAX, 100.0]) and n == 3
    n = qm.clip_command(vp.pack(), np.array([np.inf, -np.inf, WMAX, 0.0]), out)
    assert np.array_equal(out, [0.0, 0.0, WMAX, 0.0]) and n == 2


# --- motor lag -----------------------------------------------------------------------------------


def test_motor_lag_follows_first_order_step_response():
    """tau_m = 20 ms: w_n = wc (1 - r^n) (RK4 of the lag), within n |r - e^-h/tau| wc of exact."""
    tau, wc = 0.02, 2000.0
    vp = vehicle(tau_m=tau)
    p = vp.pack()
    s = qm.initial_state()
    z = DT / tau
    r = 1.0 - z + z ** 2 / 2.0 - z ** 3 / 6.0 + z ** 4 / 24.0
    for n in range(1, 201):
        qm.step(p, s, np.full(4, wc), ZERO_D, DT, 1)
        t = n * DT
        assert np.allclose(s[qm.W1:], wc * (1.0 - r ** n), rtol=1e-12, atol=0.0)
        exact = wc * (1.0 - math.exp(-t / tau))
        assert np.all(np.abs(s[qm.W1:] - exact) <= n * abs(r - math.exp(-z)) * wc + 1e-9)
    applied = np.empty(4)
    qm.applied_speeds(p, s, np.full(4, wc), applied)
    assert np.array_equal(applied, s[qm.W1:])
    assert abs(s[qm.W1] - wc) < 1e-3 * wc   # 10 time constants: settled


def test_motor_lag_off_applies_command_at_once():
    """tau_m = 0: the rotor speeds equal the clipped command within the same step."""
    vp = vehicle(tau_m=0.0)
    w = hover_speeds(vp)
    s = qm.initial_state()
    qm.step(vp.pack(), s, w, ZERO_D, DT, 1)
    assert np.array_equal(s[qm.W1:], w)
    assert abs(s[qm.VZ]) < 1e-15          # hover thrust acted during the whole first step
    qm.step(vp.pack(), s, np.array([1e5, -3.0, 10.0, np.nan]), ZERO_D, DT, 1)
    assert np.array_equal(s[qm.W1:], [WMAX, 0.0, 10.0, 0.0])
    lagged = qm.initial_state()
    qm.step(vehicle(tau_m=0.02).pack(), lagged, w, ZERO_D, DT, 1)
    assert lagged[qm.VZ] < -1e-3          # with lag the rotors were still spinning up


# --- divergence ----------------------------------------------------------------------------------


def test_diverged_flags_nan_and_limits_only():
    """diverged() is True for NaN/inf, |phi| or |theta| > limit, |position| > limit."""
    s = qm.initial_state()
    s[qm.PHI] = 1.49
    s[qm.Z] = 999.0
    assert not qm.diverged(s, 1.5, 1000.0)
    for idx, val in ((qm.VX, np.nan), (qm.W1 + 2, np.nan), (qm.WZ, np.inf), (qm.PHI, -1.51),
                     (qm.THETA, 1.51), (qm.Y, -1000.5)):
        bad = s.copy()
        bad[idx] = val
        assert qm.diverged(bad, 1.5, 1000.0), (idx, val)
