"""
Tests of the three control laws (BSMC, SMC, BSC) through the one Controller interface.

docs/MODEL.md 2 and 3: channel law formulas re-implemented here, set-point convergence in closed
loop, desired-tilt and thrust clamps, hover equilibrium, parameter validation and rollback,
and what the numeric core does with non-finite input (refusing it is the ROS node's job).
"""

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_bsmc import closed_loop
from quad_bsmc import control_core as cc
from quad_bsmc.controllers import Controller, default_params
from quad_bsmc.laws import LAWS as REGISTRY
from quad_bsmc.laws.base import CHANNELS, switch
from quad_sim import trajectories as tr
from quad_sim.config import ConfigError, defaults, PLANT_SPECS, VEHICLE_SPECS
from quad_sim.scenarios import get_scenario

LAWS = ('bsmc', 'smc', 'bsc')   # the laws of docs/MODEL.md 2 and 3 (per-law oracles below)
DT = 1e-3


@functools.lru_cache(maxsize=None)
def _defaults():
    return tuple(default_params().items())


def params(**changes):
    """Return the controller defaults from config/ with some values changed (a fresh dict)."""
    p = dict(_defaults())
    p.update(changes)
    return p


def controller(**changes):
    """Return a Controller on the defaults with some parameters changed."""
    return Controller(params(**changes), DT)


def setpoint_ref(x, y, z, yaw):
    """Return the reference array of a set-point (zero derivatives)."""
    ref = np.zeros(tr.N_REF)
    tr.traj_eval(tr.TRAJ_SETPOINT, np.array([x, y, z, yaw]), 0.0, ref)
    return ref


def meas_at(x, y, z, yaw):
    """Return a measured state at rest, level, at the given pose."""
    m = np.zeros(12)
    m[0:3] = (x, y, z)
    m[8] = yaw
    return m


# --- closed loop ---------------------------------------------------------------------------------

# bounds for t >= 12 s on |p_d - p| [m], |psi_d - psi| [rad], max |v| [m/s]; measured:
# bsmc 5.2e-5, 1.5e-6, 1.1e-3 (k1 sgn limit cycle); smc 1.6e-3, 1.4e-4, 2.1e-2 (pure sgn,
# chatters); bsc 1e-10, 5e-15, 1.6e-10 (smooth, exponential)
SETTLE_BOUND = {'bsmc': (2e-4, 1e-5, 5e-3), 'smc': (5e-3, 5e-4, 0.1), 'bsc': (1e-6, 1e-9, 1e-6)}


@pytest.mark.parametrize('law', LAWS)
def test_setpoint_converges_and_settles(law):
    """Set-point (2, 2, 4) m, yaw 0.5 rad: after 12 s the errors stay inside the bounds."""
    # Given the 'setpoint' scenario (20 s, 1.5 kg) with this law
    veh = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
    plant = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
    sc = get_scenario('setpoint').with_(law=law)
    # When it runs in closed loop
    log = closed_loop.run(sc, veh, plant, params())
    # Then it does not diverge, starts sqrt(24) m away and stays within the bound from 12 s on
    assert log.diverged_at is None and len(log.t) == 20000
    assert np.array_equal(log.ref[-1, :3], [2.0, 2.0, 4.0])
    err = np.linalg.norm(log.ref[:, :3] - log.meas[:, :3], axis=1)
    assert err[0] == pytest.approx(math.sqrt(24.0))
    late = log.t >= 12.0
    pos, yaw, vel = SETTLE_BOUND[law]
    assert np.max(err[late]) < pos
    assert np.max(np.abs(log.ref[late, 9] - log.meas[late, 8])) < yaw
    assert np.max(np.abs(log.meas[late, 3:6])) < vel


# --- clamps --------------------------------------------------------------------------------------


def moving_meas(x, y, z, vx, vy, vz):
    """Return a level measured state at yaw 0 with a velocity."""
    m = meas_at(x, y, z, 0.0)
    m[3:6] = (vx, vy, vz)
    return m


@pytest.mark.parametrize('law', LAWS)
@pytest.mark.parametrize('tilt', [0.6, 0.25])
def test_desired_tilt_clamps_at_tilt_max(law, tilt):
    """Huge x/y errors (position and velocity, SMC has no e1 term) give +-tilt_max exactly."""
    ctrl = controller(law=law, tilt_max=tilt)
    for big, sign in ((1e4, 1.0), (-1e4, -1.0)):
        ctrl.reset()
        # x ahead and receding, y behind and receding: +theta (nose down), +phi (right)
        out = ctrl.update(0.0, moving_meas(0.0, 0.0, 1.0, -big, big, 0.0),
                          setpoint_ref(big, -big, 1.0, 0.0))
        assert out.raw[cc.O_PHID] == sign * tilt
        assert out.raw[cc.O_THETAD] == sign * tilt
        assert out.attitude_reference == (sign * tilt, sign * tilt)


@pytest.mark.parametrize('law', LAWS)
@given(ex=st.floats(-1e6, 1e6), ey=st.floats(-1e6, 1e6), vx=st.floats(-1e3, 1e3),
       vy=st.floats(-1e3, 1e3), yaw=st.floats(-3.1, 3.1))
@settings(max_examples=200, deadline=None)
def test_desired_tilt_never_exceeds_tilt_max(law, ex, ey, vx, vy, yaw):
    """Any position/velocity error and desired yaw: |phi_d|, |theta_d| <= tilt_max (0.6)."""
    ctrl = _ctrl(law)
    ctrl.reset()
    meas = moving_meas(0.0, 0.0, 0.0, vx, vy, 0.0)
    meas[8] = yaw
    out = ctrl.update(0.0, meas, setpoint_ref(ex, ey, 0.0, yaw)).raw
    assert abs(out[cc.O_PHID]) <= 0.6 and abs(out[cc.O_THETAD]) <= 0.6


@functools.lru_cache(maxsize=None)
def _ctrl(law):
    return controller(law=law)


@pytest.mark.parametrize('law', LAWS)
def test_thrust_command_clips_to_zero_and_max_thrust(law):
    """U1 stays in [0, 4 k w_max^2]: huge climb error gives the maximum, huge sink error 0."""
    p = params(law=law)
    tmax = 4.0 * p['vehicle.k_thrust'] * p['vehicle.omega_max'] * p['vehicle.omega_max']
    ctrl = Controller(p, DT)
    up = ctrl.update(0.0, moving_meas(0, 0, 0, 0, 0, -1e4), setpoint_ref(0, 0, 1e4, 0)).raw
    assert up[cc.O_U] == tmax
    ctrl.reset()
    down = ctrl.update(0.0, moving_meas(0, 0, 0, 0, 0, 1e4), setpoint_ref(0, 0, -1e4, 0))
    assert down.raw[cc.O_U] == 0.0
    assert np.array_equal(down.rotor_speeds, np.zeros(4))


# --- channel law ---------------------------------------------------------------------------------

GAIN4 = st.lists(st.floats(0.0, 100.0), min_size=4, max_size=4)
ERR = st.floats(-10.0, 10.0)


@given(g=GAIN4, e1=ERR, e1d=ERR, dd=ERR, cross=st.booleans())
@settings(max_examples=300, deadline=None)
def test_bsmc_channel_law_is_model_md_2_1(g, e1, e1d, dd, cross):
    """nu = chi_dd + (c1 + lam)(e2 - c1 e1) + k1 sgn(s) + k2 s, s = lam e1 + e2
    (docs/MODEL.md 2.1)."""
    c1, lam, k1, k2 = g
    nu, s, sw = REGISTRY['bsmc'].channel(np.array([g]), 0, e1, e1d, dd, 0.0, cross)
    e2 = e1d + c1 * e1                    # virtual error (step 1)
    s_ref = lam * e1 + e2                 # sliding surface (step 2)
    assert s == pytest.approx(s_ref, rel=1e-12, abs=1e-9)
    assert sw == k1 * np.sign(s)          # sign of the kernel's own s (ties at s ~ 0)
    nu_ref = dd + (c1 + lam) * (e2 - c1 * e1) + sw + k2 * s_ref + (e1 if cross else 0.0)
    assert nu == pytest.approx(nu_ref, rel=1e-12, abs=1e-8)


@given(g=st.lists(st.floats(0.0, 100.0), min_size=2, max_size=2), e1=ERR, e1d=ERR, dd=ERR)
@settings(max_examples=300, deadline=None)
def test_bsc_channel_law_is_model_md_3(g, e1, e1d, dd):
    """BSC: e2 = e1d + c1 e1, nu = chi_dd + c1 e1d + e1 + c2 e2, reported s = e2, no switch."""
    c1, c2 = g
    nu, s, sw = REGISTRY['bsc'].channel(np.array([[c1, c2, 0.0, 0.0]]), 0, e1, e1d, dd, 0.0,
                                        False)
    e2 = e1d + c1 * e1
    assert s == pytest.approx(e2, rel=1e-12, abs=1e-12)
    assert sw == 0.0
    assert nu == pytest.approx(dd + c1 * e1d + e1 + c2 * e2, rel=1e-12, abs=1e-9)


@given(lam=st.floats(0.0, 100.0), k1=st.floats(0.0, 100.0), e1=ERR, e1d=ERR, dd=ERR)
@settings(max_examples=300, deadline=None)
def test_smc_channel_law_is_model_md_3(lam, k1, e1, e1d, dd):
    """SMC: s = e1d + lam e1, nu = chi_dd + lam e1d + k1 sgn(s)."""
    nu, s, sw = REGISTRY['smc'].channel(np.array([[0.0, lam, k1, 0.0]]), 0, e1, e1d, dd, 0.0,
                                        False)
    assert s == pytest.approx(e1d + lam * e1, rel=1e-12, abs=1e-12)
    assert nu == pytest.approx(dd + lam * e1d + k1 * np.sign(s), rel=1e-12, abs=1e-9)


def test_smc_controller_equals_bsmc_with_c1_and_k2_zero():
    """law=smc gives bit-identical outputs to law=bsmc with c1 = k2 = 0 and SMC's lam, k1."""
    p = params(law='smc')
    same = {'law': 'bsmc'}
    for ch in CHANNELS:
        same.update({f'bsmc.{ch}.c1': 0.0, f'bsmc.{ch}.k2': 0.0,
                     f'bsmc.{ch}.lam': p[f'smc.{ch}.lam'], f'bsmc.{ch}.k1': p[f'smc.{ch}.k1']})
    smc, bsmc = Controller(p, DT), Controller(params(**same), DT)
    assert np.array_equal(smc.g[:, [0, 3]], np.zeros((6, 2)))
    rng = np.random.default_rng(7)
    ref = setpoint_ref(1.0, -2.0, 3.0, 0.5)
    for _ in range(50):
        meas = np.concatenate([ref[:3] + rng.normal(0.0, 0.5, 3), rng.normal(0.0, 0.5, 3),
                               rng.normal(0.0, 0.1, 3), rng.normal(0.0, 0.5, 3)])
        assert np.array_equal(smc.update(0.0, meas, ref).raw, bsmc.update(0.0, meas, ref).raw)
    assert not np.array_equal(smc.update(0.0, meas, ref).raw,
                              Controller(params(), DT).update(0.0, meas, ref).raw)


def test_sgn_of_zero_is_zero():
    """sgn(0) = 0 (also -0.0); zero error leaves nu = chi_dd exactly."""
    assert switch(0.0, 0.0) == 0.0
    assert switch(-0.0, 0.0) == 0.0
    assert switch(1e-300, 0.0) == 1.0 and switch(-1e-300, 0.0) == -1.0
    nu, s, sw = REGISTRY['bsmc'].channel(np.array([[2.0, 0.5, 7.0, 5.0]]), 0, 0.0, 0.0, 0.3,
                                         0.0, False)
    assert (nu, s, sw) == (0.3, 0.0, 0.0)


@given(s=st.floats(-10.0, 10.0), eps=st.floats(1e-3, 5.0))
@settings(max_examples=200, deadline=None)
def test_boundary_layer_is_saturation(s, eps):
    """With eps > 0, sgn(s) becomes sat(s / eps) = clip(s / eps, -1, 1)."""
    assert switch(s, eps) == pytest.approx(min(max(s / eps, -1.0), 1.0), rel=1e-15)


# --- hover ---------------------------------------------------------------------------------------


@pytest.mark.parametrize('law', LAWS)
def test_zero_error_gives_hover_rotor_speeds(law):
    """At the set-point, level, at rest: U = (m g, 0, 0, 0) and w = sqrt(m g / 4k) each step."""
    p = params(law=law)
    ctrl = Controller(p, DT)
    w_hover = math.sqrt(p['vehicle.mass'] * p['vehicle.g'] / (4.0 * p['vehicle.k_thrust']))
    for _ in range(5):
        out = ctrl.update(0.0, meas_at(2.0, -1.0, 4.0, 0.5), setpoint_ref(2.0, -1.0, 4.0, 0.5))
        assert np.allclose(out.rotor_speeds, w_hover, rtol=1e-9, atol=0.0)
        assert out.raw[cc.O_U] == pytest.approx(p['vehicle.mass'] * p['vehicle.g'], rel=1e-15)
        assert np.array_equal(out.raw[cc.O_U + 1:cc.O_U + 4], np.zeros(3))
        assert out.attitude_reference == (0.0, 0.0)
        assert not out.saturated


# --- parameters ----------------------------------------------------------------------------------

BAD = [
    ('bsmc.z.k1', math.nan, 'finite'),
    ('bsmc.x.c1', -1.0, 'outside'),
    ('smc.phi.k1', math.inf, 'finite'),
    ('bsmc.x.gain', 1.0, 'unknown key'),
    ('tilt_max', '0.6', 'expected a number'),
    ('ctrl_mass', 1, 'expected a bool'),
    ('eps', None, 'expected a number'),
    ('law', 'foo', 'not one of'),
    ('alloc', 'greedy', 'not one of'),
    ('vehicle.mass', -1.5, 'outside'),
]


@pytest.mark.parametrize('key, value, why', BAD)
def test_invalid_parameter_is_refused_naming_the_key(key, value, why):
    """Controller(...) raises ConfigError whose message names the key and the reason."""
    with pytest.raises(ConfigError) as err:
        Controller(params(**{key: value}), DT)
    assert key in str(err.value) and why in str(err.value)


@pytest.mark.parametrize('changes, names', [
    ({'bsmc.z.c1': 0.0, 'bsmc.z.lam': 0.0}, ('bsmc.z', 'c1 + lam')),
    ({'smc.theta.lam': 0.0}, ('smc.theta.lam', '> 0')),
    ({'bsc.psi.c2': 0.0}, ('bsc.psi', 'c2')),
])
def test_inconsistent_gains_are_refused(changes, names):
    """A zero surface slope (c1 + lam = 0, SMC lam = 0, BSC c2 = 0) is refused."""
    with pytest.raises(ConfigError) as err:
        Controller(params(**changes), DT)
    assert all(n in str(err.value) for n in names)


def test_missing_parameter_and_bad_dt_are_refused():
    """A missing gain and a non-finite or non-positive dt are refused by name."""
    p = params()
    del p['bsmc.z.k2']
    with pytest.raises(ConfigError, match=r'bsmc\.z\.k2: missing'):
        Controller(p, DT)
    for dt in (math.nan, 0.0, -1e-3):
        with pytest.raises(ConfigError, match='dt'):
            Controller(params(), dt)


def test_rejected_set_params_keeps_the_old_parameters():
    """After a refused set_params the controller computes exactly what it did before."""
    meas, ref = meas_at(0.1, -0.2, 3.5, 0.4), setpoint_ref(0.0, 0.0, 4.0, 0.5)
    ctrl = controller()
    before = ctrl.update(0.0, meas, ref).raw
    # the valid part of the rejected set would change the output if it were applied
    changed = controller(**{'bsmc.z.k2': 50.0}).update(0.0, meas, ref).raw
    assert not np.array_equal(changed, before)
    bad = params(**{'bsmc.z.k2': 50.0, 'bsmc.x.c1': math.nan})
    with pytest.raises(ConfigError, match=r'bsmc\.x\.c1'):
        ctrl.set_params(bad)
    assert ctrl.params['bsmc.z.k2'] == 5.0
    ctrl.reset()
    assert np.array_equal(ctrl.update(0.0, meas, ref).raw, before)


def test_accepted_set_params_takes_effect_and_keeps_memory():
    """A valid set_params changes the gains at once and does not reset the command filter."""
    meas, ref = meas_at(0.1, -0.2, 3.5, 0.4), setpoint_ref(0.0, 0.0, 4.0, 0.5)
    ctrl = controller()
    ctrl.update(0.0, meas, ref)
    mem = ctrl.mem.copy()
    ctrl.set_params(params(**{'bsmc.z.k2': 50.0}))
    assert np.array_equal(ctrl.mem, mem)
    ctrl.reset()
    expect = controller(**{'bsmc.z.k2': 50.0}).update(0.0, meas, ref).raw
    assert np.array_equal(ctrl.update(0.0, meas, ref).raw, expect)


# --- non-finite input ----------------------------------------------------------------------------


@pytest.mark.parametrize('law', LAWS)
@pytest.mark.parametrize('index', [0, 2, 5, 6, 8, 11])
def test_nan_measurement_poisons_the_core_until_reset(law, index):
    """
    Document the core: a NaN measurement gives NaN rotor speeds and NaN memory.

    The kernel has no NaN checks by design: the ROS node must refuse non-finite messages.
    If one gets through, the plant's clip_command turns the NaN speeds into 0 (rotors off),
    the last rotor command (and for x, y, z, roll, pitch the command filter) stays NaN, so
    later finite input still gives NaN until reset().
    """
    ctrl = controller(law=law)
    meas, ref = meas_at(2.0, -1.0, 4.0, 0.5), setpoint_ref(2.0, -1.0, 4.0, 0.5)
    hover = ctrl.update(0.0, meas, ref).rotor_speeds
    bad = meas.copy()
    bad[index] = math.nan
    out = ctrl.update(0.0, bad, ref)   # no exception
    assert np.all(np.isnan(out.rotor_speeds))
    assert np.all(np.isnan(ctrl.mem[cc.M_WPREV:cc.M_WPREV + 4]))
    assert np.all(np.isnan(ctrl.update(0.0, meas, ref).rotor_speeds))
    ctrl.reset()
    assert np.array_equal(ctrl.update(0.0, meas, ref).rotor_speeds, hover)


# --- wrap_angle ----------------------------------------------------------------------------------


@given(st.floats(-1e3, 1e3))
@settings(max_examples=500, deadline=None)
def test_wrap_angle_maps_into_minus_pi_exclusive_pi_inclusive(a):
    """wrap_angle(a) lies in (-pi, pi] and differs from a by a multiple of 2 pi."""
    w = cc.wrap_angle(a)
    assert -math.pi < w <= math.pi
    k = (a - w) / (2.0 * math.pi)
    assert abs(k - round(k)) < 1e-12 * max(1.0, abs(a))


def test_wrap_angle_edges():
    """pi and -pi both map to +pi, 0 stays 0, -pi/2 stays -pi/2."""
    assert cc.wrap_angle(math.pi) == math.pi
    assert cc.wrap_angle(-math.pi) == math.pi
    assert cc.wrap_angle(0.0) == 0.0
    assert cc.wrap_angle(-0.5 * math.pi) == pytest.approx(-0.5 * math.pi, abs=1e-15)
    assert cc.wrap_angle(2.0 * math.pi) == pytest.approx(0.0, abs=1e-15)


# --- one control step against docs/MODEL.md 2.2 - 2.5 ----------------------------------


def model_md_step(p, meas, ref, w_prev):
    """Return (U1..U4, phi_d, theta_d, Ux, Uy, U1_bar) of docs/MODEL.md 2.2-2.5 (ref_derivs
    zero)."""
    law = p['law']
    mhat, grav = p['vehicle.mass'], p['vehicle.g']
    k, wmax = p['vehicle.k_thrust'], p['vehicle.omega_max']
    ixx, iyy, izz, jr = (p['vehicle.ixx'], p['vehicle.iyy'], p['vehicle.izz'],
                         p['vehicle.j_rotor'])
    tmax = 4.0 * k * wmax ** 2

    def nu(ch, e1, e1d, dd):
        """Return (nu, k1 sgn(s)) of docs/MODEL.md 3's table."""
        g = {n: p[f'{law}.{ch}.{n}'] for n in ('c1', 'lam', 'k1', 'k2', 'c2')
             if f'{law}.{ch}.{n}' in p}
        if law == 'bsc':
            e2 = e1d + g['c1'] * e1
            return dd + g['c1'] * e1d + e1 + g['c2'] * e2, 0.0
        c1, k2 = g.get('c1', 0.0), g.get('k2', 0.0)
        s = e1d + (c1 + g['lam']) * e1
        sw = g['k1'] * np.sign(s)
        return dd + (c1 + g['lam']) * e1d + sw + k2 * s, sw

    phi, theta, psi = meas[6:9]
    w_eta = np.array([[1.0, 0.0, -math.sin(theta)],
                      [0.0, math.cos(phi), math.cos(theta) * math.sin(phi)],
                      [0.0, -math.sin(phi), math.cos(theta) * math.cos(phi)]])
    dphi, dtheta, dpsi = np.linalg.solve(w_eta, meas[9:12])
    nu_z, sw_z = nu('z', ref[2] - meas[2], ref[5] - meas[5], ref[8])
    tilt = max(math.cos(phi) * math.cos(theta), 0.2)
    u1 = min(max(mhat * (nu_z + grav) / tilt, 0.0), tmax)
    u1bar = min(max(mhat * (nu_z + grav - sw_z) / tilt, 0.5 * mhat * grav), tmax)
    ux = mhat * nu('x', ref[0] - meas[0], ref[3] - meas[3], ref[6])[0] / u1bar
    uy = mhat * nu('y', ref[1] - meas[1], ref[4] - meas[4], ref[7])[0] / u1bar
    psid, lim = ref[9], math.sin(p['tilt_max'])
    phid = math.asin(min(max(ux * math.sin(psid) - uy * math.cos(psid), -lim), lim))
    a = (ux * math.cos(psid) + uy * math.sin(psid)) / math.cos(phid)
    thetad = math.asin(min(max(a, -lim), lim))
    om_r = w_prev[0] - w_prev[1] + w_prev[2] - w_prev[3]
    e_psi = math.remainder(psid - psi, 2.0 * math.pi)
    nu_phi = nu('phi', phid - phi, -dphi, 0.0)[0]
    nu_th = nu('theta', thetad - theta, -dtheta, 0.0)[0]
    nu_psi = nu('psi', e_psi, ref[10] - dpsi, ref[11])[0]
    a1, a2, a3, a4, a5 = ((iyy - izz) / ixx, jr / ixx, (izz - ixx) / iyy, jr / iyy,
                          (ixx - iyy) / izz)
    u2 = ixx * (nu_phi - a1 * dtheta * dpsi + a2 * dtheta * om_r)
    u3 = iyy * (nu_th - a3 * dphi * dpsi - a4 * dphi * om_r)
    u4 = izz * (nu_psi - a5 * dphi * dtheta)
    return np.array([u1, u2, u3, u4, phid, thetad, ux, uy, u1bar])


@pytest.mark.parametrize('law', LAWS)
def test_control_step_equals_model_md_2_2_to_2_5(law):
    """U1 (2.2), Ux, Uy, U1_bar (2.4), phi_d, theta_d (2.5), U2..U4 (2.3) for random states."""
    p = params(law=law, ref_derivs='zero')
    ctrl = Controller(p, DT)
    rng = np.random.default_rng(2025)
    for i in range(200):
        # every fourth state tilted up to 1.4 rad, so the cos(phi)cos(theta) >= 0.2 guard acts
        tilt = 1.4 if i % 4 == 0 else 0.4
        meas = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-2, 2, 3),
                               rng.uniform(-tilt, tilt, 2), rng.uniform(-3, 3, 1),
                               rng.uniform(-1, 1, 3)])
        ref = np.concatenate([rng.uniform(-3, 3, 9), rng.uniform(-3, 3, 1),
                              rng.uniform(-1, 1, 2)])
        w_prev = rng.uniform(500.0, 2000.0, 4)
        ctrl.mem[cc.M_WPREV:cc.M_WPREV + 4] = w_prev     # Omega_r of the previous step
        out = ctrl.update(0.0, meas, ref).raw
        got = np.concatenate([out[cc.O_U:cc.O_U + 4], [out[cc.O_PHID], out[cc.O_THETAD],
                                                       out[cc.O_UX], out[cc.O_UY],
                                                       out[cc.O_U1BAR]]])
        expect = model_md_step(p, meas, ref, w_prev)
        assert np.allclose(got, expect, rtol=1e-9, atol=1e-12), (got, expect)


def test_command_filter_is_critically_damped_third_order():
    """Step into the filter: x = 1 - e^-wt (1 + wt + (wt)^2/2), rates its derivatives."""
    wf, dt = 40.0, DT
    f = np.zeros(3)
    worst = 0.0
    for n in range(1, 301):
        cc._filter_advance(f, 1.0, wf, dt)
        a = wf * n * dt
        x = 1.0 - math.exp(-a) * (1.0 + a + a * a / 2.0)
        xd = wf * math.exp(-a) * a * a / 2.0
        xdd = wf * wf * math.exp(-a) * (a - a * a / 2.0)
        worst = max(worst, abs(f[0] - x), abs(f[1] - xd) / wf, abs(f[2] - xdd) / wf ** 2)
    # RK4 global error ~ (wf dt)^4 = 2.6e-6 of the signal scale
    assert worst < 3e-6
    assert f[0] == pytest.approx(1.0, abs=1e-3)
