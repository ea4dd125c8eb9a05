"""
Tests of the mass estimators (docs/MODEL.md 2.10): the adaptation law of absmc
(quad_bsmc.laws.absmc) and the hover-thrust Kalman filter baseline
(quad_bsmc.laws.hover_thrust), and their wiring through control_core.

Oracles: the closed-form estimate with the loop held (tracking term on a frozen s, and the
prediction term after a mass step), a scalar height-channel simulation in which the Lyapunov
function decreases, projection exactly at the bounds, bounds and finiteness whatever the
inputs (hypothesis), the dead zone against zero-mean noise in s, the KF's convergence on a
synthetic vertical simulation, its gate and its recovery; through control_core the estimate
reaches the unknown mass, BSMC reports its fixed mass, bad parameters are refused whole.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from quad_bsmc import closed_loop, laws
from quad_bsmc import control_core as cc
from quad_bsmc.controllers import Controller, default_params
from quad_bsmc.laws import absmc as ad
from quad_bsmc.laws import bsmc
from quad_bsmc.laws import hover_thrust as hte
from quad_bsmc.laws.force_model import thrust_interval
from quad_sim.config import ConfigError, defaults, PLANT_SPECS, VEHICLE_SPECS
from quad_sim.scenarios import get_scenario

G = 9.81
DT = 1e-3
MMIN, MMAX = 0.3, 22.0
Z_GAINS = (2.0, 0.5, 0.5, 5.0)   # BSMC z channel defaults (c1, lam, k1, k2), MODEL.md 2.7
PARAMS = default_params()
VEH = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
PLANT = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))


def a_params(gamma_s=0.002, gamma_p=50.0, wf=50.0, y0=0.5, dz=0.1, mmin=MMIN, mmax=MMAX,
             drag=0.0, tau=0.0):
    """Return the adaptation's parameter array (pack_params of flat parameters)."""
    return ad.pack_params({'absmc.gamma_s': gamma_s, 'absmc.gamma_p': gamma_p,
                           'absmc.filter_omega': wf, 'absmc.accel_floor': y0,
                           'absmc.dead_zone': dz, 'mass_min': mmin, 'mass_max': mmax,
                           'vehicle.g': G, 'vehicle.drag_z': drag, 'vehicle.tau_m': tau})


def a_state(p, m0):
    s = np.zeros(ad.N_ADAPT)
    ad.adapt_reset(s, 0, p, 0, m0)
    return s


def k_params(q=1.0, r=32.0, gate=3.0, window=5, sigma0=3.0, drag=0.0, tau=0.0, mmin=MMIN,
             mmax=MMAX, bump=1000.0):
    """Return the KF's parameter array."""
    return hte.pack_params({'kf.process_noise': q, 'kf.accel_noise_var': r, 'kf.gate': gate,
                            'kf.window': window, 'kf.sigma0': sigma0, 'kf.recover_tau': 1.0,
                            'kf.recover_ratio': 0.2, 'kf.recover_bump': bump,
                            'mass_min': mmin, 'mass_max': mmax, 'vehicle.g': G,
                            'vehicle.drag_z': drag, 'vehicle.tau_m': tau})


def k_state(p, m0):
    s = np.zeros(hte.N_HTE)
    hte.hte_reset(s, 0, p, 0, m0)
    return s


# --- 1. closed form with the loop held -------------------------------------------------------

@pytest.mark.parametrize('s0, w0', [(0.4, 9.81), (-0.7, 12.0), (0.05, 9.81)])
def test_tracking_term_on_a_frozen_s_is_the_exponential(s0, w0):
    """gamma_p = 0, s and w frozen: m_hat(t) = m0 exp(gamma_s s_dz w t), s_dz = s - clip(s)."""
    gs, dz, m0 = 0.05, 0.1, 1.5
    p = a_params(gamma_s=gs, gamma_p=0.0, dz=dz)
    x = a_state(p, m0)
    s_dz = s0 - min(max(s0, -dz), dz)
    for n in range(1, 2001):
        m = ad.adapt_step(x, 0, p, 0, s0, w0, 20.0, 1.0, 0.0, DT)
        oracle = min(max(m0 * math.exp(gs * s_dz * w0 * n * DT), MMIN), MMAX)
        assert m == pytest.approx(oracle, rel=1e-12)
    if s0 == 0.05:   # inside the dead zone: not one bit moves
        assert m == m0
    else:
        assert abs(m / m0 - 1.0) > 0.01


def test_prediction_term_after_a_mass_step_is_the_closed_form():
    """
    Loop held at a constant thrust F on a vehicle of true mass m1: the measured specific
    force is y = F / m1 every step, both filters start from zero, so F_f / y_f = m1 from the
    first sample and m_hat - m1 = (m0 - m1) exp(-dt sum beta_k), beta_k = gamma_p clip(y_f,k
    / y0 - 1, 0, 1), y_f,k = y (1 - (1 - alpha)^k), alpha = 1 - exp(-filter_omega dt).
    """
    m0, m1, f = 1.5, 6.0, 90.0
    gp, wf, y0 = 50.0, 50.0, 0.5
    p = a_params(gamma_s=0.0, gamma_p=gp, wf=wf, y0=y0)
    x = a_state(p, m0)
    alpha = -math.expm1(-wf * DT)
    y = f / m1
    vz, acc = 0.0, y - G
    m = ad.adapt_step(x, 0, p, 0, 0.0, f / m0, f, 1.0, vz, DT)   # first call: no interval yet
    assert m == m0
    beta_sum = 0.0
    for k in range(1, 3001):
        vz += acc * DT
        m = ad.adapt_step(x, 0, p, 0, 0.0, f / m, f, 1.0, vz, DT)
        yf = y * (1.0 - (1.0 - alpha) ** k)
        beta_sum += gp * min(max(yf / y0 - 1.0, 0.0), 1.0)
        oracle = m1 + (m0 - m1) * math.exp(-DT * beta_sum)
        assert m == pytest.approx(oracle, rel=1e-9, abs=1e-9)
    assert m == pytest.approx(m1, rel=1e-9)


def test_motor_lag_model_is_exact_for_a_first_order_thrust():
    """thrust_interval: mean and end value of u1 + (u1a - u1) exp(-t / tau) over dt."""
    u1, u1a, tau, dt = 50.0, 10.0, 0.02, 1e-3
    mean, end = thrust_interval(u1, u1a, tau, dt)
    t = np.linspace(0.0, dt, 200001)
    ref = u1 + (u1a - u1) * np.exp(-t / tau)
    assert end == pytest.approx(ref[-1], rel=1e-14)
    assert mean == pytest.approx(np.trapezoid(ref, t) / dt, rel=1e-10)
    assert thrust_interval(u1, u1a, 0.0, dt) == (u1, u1)


# --- 2. Lyapunov function of the height channel ----------------------------------------------

@njit(cache=True)
def _height_sim(p, g, m_true, m0, z_ref, n, log_s, log_m):
    """
    Scalar height channel: m z_ddot = U1 - m g (no drag, level), U1 = clip(m_hat (nu + g)),
    the BSMC z law of docs/MODEL.md 2.1-2.2 (its kernel, row 2 of the gain array g), the
    plant integrated exactly for U1 held over DT.
    """
    x = np.zeros(ad.N_ADAPT)
    ad.adapt_reset(x, 0, p, 0, m0)
    z, v = 0.0, 0.0
    tmax = 220.4
    for k in range(n):
        m_hat = x[ad.A_MHAT]
        nu, s, _ = bsmc.channel(g, 2, z_ref - z, -v, 0.0, 0.0, False)
        u1 = min(max(m_hat * (nu + G), 0.0), tmax)
        log_s[k] = s
        log_m[k] = m_hat
        ad.adapt_step(x, 0, p, 0, s, u1 / m_hat, u1, 1.0, v, DT)
        a = u1 / m_true - G
        z += v * DT + 0.5 * a * DT * DT
        v += a * DT


def _lyapunov(s, m_hat, m_true, gamma_s):
    rho = m_hat / m_true
    return 0.5 * s * s + (rho - 1.0 - np.log(rho)) / gamma_s


@pytest.mark.parametrize('gamma_p', [0.0, 50.0])
@pytest.mark.parametrize('m_true', [0.8, 6.0])
def test_lyapunov_function_decreases_in_the_height_channel(gamma_p, m_true):
    """
    V = s^2 / 2 + (rho - 1 - ln rho) / gamma_s, rho = m_hat / m, along a 0.3 m height step
    from m_hat = 1.5 kg (no saturation, no disturbance, dead zone 0: the setting of the
    proof). In discrete time Delta(s^2 / 2) = s Delta s + (Delta s)^2 / 2 and the proof bounds
    the first part, so V_{k+1} - V_k <= (s_{k+1} - s_k)^2 / 2 at every step (a wrong sign of
    the adaptation would add about 2 |m - m_hat| / m |s| w dt, 1e-2 here).
    Tracking term alone (gamma_p = 0): V falls by two orders and m_hat ends inside the band
    |m / m_hat - 1| <= k1 / g that the switching term absorbs (no parameter convergence);
    composite law: V falls by five orders and m_hat ends at m.
    """
    gamma_s, n = 0.05, 10000
    g = np.zeros(laws.GAIN_SHAPE)
    g[2, :4] = Z_GAINS
    p = a_params(gamma_s=gamma_s, gamma_p=gamma_p, dz=0.0)
    log_s, log_m = np.zeros(n), np.zeros(n)
    _height_sim(p, g, m_true, 1.5, 0.3, n, log_s, log_m)
    v = _lyapunov(log_s, log_m, m_true, gamma_s)
    assert np.all(np.diff(v) <= 0.5 * np.diff(log_s) ** 2 + 1e-12)
    k1 = Z_GAINS[2]
    if gamma_p == 0.0:
        assert v[-1] < 1e-2 * v[0]
        assert abs(m_true / log_m[-1] - 1.0) <= k1 / G + 1e-4   # + the 1 kHz sampling
    else:
        assert v[1000] < 1e-3 * v[0] and v[-1] < 1e-5 * v[0]
        assert log_m[-1] == pytest.approx(m_true, rel=1e-6)


def test_a_wrong_sign_would_make_the_lyapunov_function_rise():
    """The oracle is not vacuous: with the tracking term's sign flipped (gamma_s applied to
    -s) V rises above the discrete bound somewhere."""
    gamma_s, n = 0.05, 3000
    g = np.zeros(laws.GAIN_SHAPE)
    g[2, :4] = Z_GAINS
    p = a_params(gamma_s=gamma_s, gamma_p=0.0, dz=0.0)
    x = a_state(p, 1.5)
    z, v, m_true = 0.0, 0.0, 6.0
    log_s, log_m = np.zeros(n), np.zeros(n)
    for k in range(n):
        m_hat = x[ad.A_MHAT]
        nu, s, _ = bsmc.channel(g, 2, 0.3 - z, -v, 0.0, 0.0, False)
        u1 = min(max(m_hat * (nu + G), 0.0), 220.4)
        log_s[k], log_m[k] = s, m_hat
        ad.adapt_step(x, 0, p, 0, -s, u1 / m_hat, u1, 1.0, v, DT)
        a = u1 / m_true - G
        z += v * DT + 0.5 * a * DT * DT
        v += a * DT
    lv = _lyapunov(log_s, log_m, m_true, gamma_s)
    assert np.any(np.diff(lv) > 0.5 * np.diff(log_s) ** 2 + 1e-12)


# --- 3. projection ---------------------------------------------------------------------------

def test_projection_is_exact_at_both_bounds():
    p = a_params(gamma_s=1.0, gamma_p=0.0, dz=0.0)
    x = a_state(p, 1.5)
    for _ in range(200):
        m = ad.adapt_step(x, 0, p, 0, 50.0, 40.0, 100.0, 1.0, 0.0, DT)
    assert m == MMAX and x[ad.A_MHAT] == MMAX
    for _ in range(200):
        m = ad.adapt_step(x, 0, p, 0, -50.0, 40.0, 100.0, 1.0, 0.0, DT)
    assert m == MMIN
    # the prediction target beyond the bound: F / y = 60 kg
    p = a_params(gamma_s=0.0, gamma_p=1000.0, wf=5000.0)
    x = a_state(p, 10.0)
    ad.adapt_step(x, 0, p, 0, 0.0, 0.0, 600.0, 1.0, 0.0, DT)
    for k in range(1, 100):
        m = ad.adapt_step(x, 0, p, 0, 0.0, 0.0, 600.0, 1.0, k * DT * (10.0 - G), DT)
    assert m == MMAX
    # a start outside the bounds is projected
    assert a_state(p, 40.0)[ad.A_MHAT] == MMAX
    assert a_state(p, 0.01)[ad.A_MHAT] == MMIN
    assert a_state(p, math.nan)[ad.A_MHAT] == MMIN
    assert k_state(k_params(), 40.0)[hte.H_M] == MMAX


# --- 4. whatever the inputs ------------------------------------------------------------------

WILD = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([0.0, -0.0, 1e300, -1e300, 5e-324, math.nan, math.inf,
                                  -math.inf]),
                 st.floats(-50.0, 50.0))
STEP = st.tuples(WILD, WILD, WILD, WILD, WILD, st.one_of(st.just(DT), WILD))


@settings(max_examples=300, deadline=None)
@given(steps=st.lists(STEP, min_size=1, max_size=40),
       gs=st.floats(0.0, 10.0), gp=st.floats(0.0, 1000.0), wf=st.floats(0.1, 5000.0),
       y0=st.floats(0.01, 100.0), dz=st.floats(0.0, 100.0), m0=WILD,
       bounds=st.tuples(st.floats(0.01, 100.0), st.floats(0.01, 100.0)).filter(
           lambda b: b[0] <= b[1]))
def test_estimates_stay_finite_and_inside_the_bounds_whatever_the_inputs(
        steps, gs, gp, wf, y0, dz, m0, bounds):
    """Both estimators, any parameters in their ranges, any inputs (NaN, inf, 1e300,
    subnormals, any dt): the estimate and the whole state stay finite, the estimate inside
    [mass_min, mass_max]."""
    mmin, mmax = bounds
    p = a_params(gs, gp, wf, y0, dz, mmin, mmax, 0.25, 0.02)
    x = np.zeros(ad.N_ADAPT)
    ad.adapt_reset(x, 0, p, 0, m0)
    q = k_params(window=2, drag=0.25, tau=0.02, mmin=mmin, mmax=mmax)
    y = np.zeros(hte.N_HTE)
    hte.hte_reset(y, 0, q, 0, m0)
    for s, w, u1, tilt, vz, dt in steps:
        m = ad.adapt_step(x, 0, p, 0, s, w, u1, tilt, vz, dt)
        assert math.isfinite(m) and mmin <= m <= mmax
        assert np.all(np.isfinite(x))
        k = hte.hte_step(y, 0, q, 0, s, w, u1, tilt, vz, dt)
        assert math.isfinite(k) and mmin <= k <= mmax
        assert np.all(np.isfinite(y))


@settings(max_examples=40, deadline=None)
@given(odom=st.lists(st.tuples(*[WILD] * 12), min_size=1, max_size=30),
       law=st.sampled_from(['absmc', 'bsmc']))
def test_controller_estimate_stays_in_bounds_whatever_the_odometry(odom, law):
    """Through control_core (absmc, and BSMC fed by the KF): whatever the measured state,
    the published mass_hat is finite and inside [mass_min, mass_max] at every step."""
    extra = {'mass_estimator': 'kf'} if law == 'bsmc' else {}
    ctrl = Controller(dict(PARAMS, law=law, ctrl_mass=False, **extra), DT)
    ref = np.zeros(20)
    ref[2] = 1.0
    for meas in odom:
        out = ctrl.update(0.0, np.array(meas), ref)
        m = out.raw[cc.O_MHAT]
        assert math.isfinite(m) and PARAMS['mass_min'] <= m <= PARAMS['mass_max']


# --- 5. the dead zone against zero-mean noise in s -------------------------------------------

@njit(cache=True)
def _held_noise(p, m0, s_noise, w_noise):
    x = np.zeros(ad.N_ADAPT)
    ad.adapt_reset(x, 0, p, 0, m0)
    for k in range(s_noise.shape[0]):
        ad.adapt_step(x, 0, p, 0, s_noise[k], w_noise[k], 0.0, 1.0, 0.0, DT)
    return x[ad.A_MHAT]


def _noise_bsmc_s(n, seed=1):
    """s_z and the w it makes under the odometry noise of noise_bsmc (1 cm, 2 cm/s per 1 ms
    sample) with the z law of MODEL.md 2.1 (slope c1 + lam = 2.5 1/s): w = g + 2.5 e1_dot
    + k1 sgn(s) + k2 s is correlated with s (E[s w] = 0.021 m^2/s^3 > 0)."""
    rng = np.random.default_rng(seed)
    nv, nz = rng.normal(0.0, 0.02, n), rng.normal(0.0, 0.01, n)
    s = -nv - 2.5 * nz
    w = G - 2.5 * nv + Z_GAINS[2] * np.sign(s) + Z_GAINS[3] * s
    return s, w


def test_dead_zone_bounds_the_estimate_under_zero_mean_noise_in_s():
    """
    Loop held (the vehicle at rest on its reference, no identifier information: gamma_p = 0,
    thrust 0), 50 s of noise_bsmc noise in s at gamma_s = 0.1: without the dead zone the
    correlation of w with s drives m_hat up by about 11 %; with the 0.1 m/s dead zone (3.1
    sigma of s) it moves less than 0.01 %; with noise bounded inside the zone not one bit.
    """
    n = 50000
    s, w = _noise_bsmc_s(n)
    assert abs(s.mean()) < 1e-3 and 0.03 < s.std() < 0.034
    bare = _held_noise(a_params(gamma_s=0.1, gamma_p=0.0, dz=0.0), 1.5, s, w)
    dead = _held_noise(a_params(gamma_s=0.1, gamma_p=0.0, dz=0.1), 1.5, s, w)
    assert bare / 1.5 - 1.0 > 0.08
    assert abs(dead / 1.5 - 1.0) < 1e-4
    rng = np.random.default_rng(2)
    sb = rng.uniform(-0.0999, 0.0999, n)
    assert _held_noise(a_params(gamma_s=0.1, gamma_p=0.0, dz=0.1), 1.5, sb,
                       G + Z_GAINS[3] * sb) == 1.5


# --- 6. the hover-thrust Kalman filter -------------------------------------------------------

@njit(cache=True)
def _vertical_sim(q, m_true_a, m_true_b, t_switch, m0, n, vz_std, seed, outlier_k,
                  outlier, log_m, log_p, log_test):
    """
    Vertical dynamics m z_ddot = U1 - m g - A vz (A = 0.25 kg/s), hover at 1 m with a PD
    law on the KF's estimate, U1 = clip(m_hat (g + 4 e + 3 e_dot), 0, 220); the KF sees vz
    with Gaussian noise (std vz_std) and, at step outlier_k, an extra outlier [m/s].
    The true mass is m_true_a before t_switch and m_true_b after.
    """
    np.random.seed(seed)
    x = np.zeros(hte.N_HTE)
    hte.hte_reset(x, 0, q, 0, m0)
    z, v = 0.0, 0.0
    for k in range(n):
        m_true = m_true_a if k * DT < t_switch else m_true_b
        m_hat = x[hte.H_M]
        u1 = min(max(m_hat * (G + 4.0 * (1.0 - z) - 3.0 * v), 0.0), 220.0)
        vz_meas = v + vz_std * np.random.standard_normal()
        if k == outlier_k:
            vz_meas += outlier
        hte.hte_step(x, 0, q, 0, 0.0, 0.0, u1, 1.0, vz_meas, DT)
        log_m[k] = x[hte.H_M]
        log_p[k] = x[hte.H_P]
        log_test[k] = x[hte.H_TEST]
        # exact for U1 held: v_dot = -(A / m) v + (U1 / m - g)
        a_lin = 0.25 / m_true
        b = u1 / m_true - G
        e = math.exp(-a_lin * DT)
        v_new = v * e + b / a_lin * (1.0 - e)
        z += b / a_lin * DT + (v - b / a_lin) * (1.0 - e) / a_lin
        v = v_new


def _run_kf(q, m_a, m_b=None, t_switch=1e9, n=10000, vz_std=0.0, outlier_k=-1, outlier=0.0):
    logs = np.zeros(n), np.zeros(n), np.zeros(n)
    _vertical_sim(q, m_a, m_a if m_b is None else m_b, t_switch, 1.5, n, vz_std, 3,
                  outlier_k, outlier, *logs)
    return logs


@pytest.mark.parametrize('m_true', [0.5, 6.0, 18.0])
def test_kf_converges_to_the_true_mass(m_true):
    """
    From 1.5 kg. Noise-free, default tuning: within 0.1 % after 5 s. With noise_bsmc's
    2 cm/s velocity noise and a PX4-like small process noise (q = 0.05 1/sqrt(s)): mean error
    below 1 % and every error below 4 % over the last 5 s.
    """
    m, _, _ = _run_kf(k_params(drag=0.25), m_true)
    assert abs(m[5000] / m_true - 1.0) < 1e-3
    m, pv, _ = _run_kf(k_params(q=0.05, drag=0.25), m_true, vz_std=0.02)
    e = m[5000:] / m_true - 1.0
    assert abs(e.mean()) < 0.01 and np.max(np.abs(e)) < 0.04
    assert 0.03 < math.sqrt(pv[5000:].mean()) / m_true < 0.06


def test_kf_gate_rejects_an_outlier():
    """
    One velocity sample off by 1 m/s at a window's end sample (fusions every 5 steps) spoils
    that window and the next one: both fail the 3-SD gate and the estimate keeps its value
    to the last bit over them; with the gate opened (100 SD, the top of its range) the first
    of them moves it by more than 5 %.
    """
    q = k_params(drag=0.25)
    k_out = 5005
    m_ref, _, _ = _run_kf(q, 3.0)
    m, _, test = _run_kf(q, 3.0, outlier_k=k_out, outlier=1.0)
    assert np.array_equal(m[:k_out], m_ref[:k_out])
    assert test[k_out] > 1.0 and test[k_out + 5] > 1.0
    assert np.all(m[k_out:k_out + 10] == m[k_out - 1])
    assert abs(m[-1] / 3.0 - 1.0) < 1e-3
    m_open, _, _ = _run_kf(k_params(drag=0.25, gate=100.0), 3.0, outlier_k=k_out, outlier=1.0)
    assert abs(m_open[k_out] / m_open[k_out - 1] - 1.0) > 0.05


def test_kf_recovers_from_a_payload_change_by_inflating_its_variance():
    """
    Pickup from 1.5 to 10 kg at 5 s with a small process noise (q = 0.01 1/sqrt(s)): the
    innovations fail the gate; without the recovery (recover_bump = 0) they always do and
    the estimate stays below 2 kg for 7 s; with it the variance is inflated (more than
    100 x) and the estimate is above 8.5 kg 2 s after the change and within 5 % of 10 kg
    7 s after.
    """
    for bump in (0.0, 1000.0):
        q = k_params(q=0.01, drag=0.25, bump=bump)
        m, pv, test = _run_kf(q, 1.5, 10.0, t_switch=5.0, n=12000)
        after = slice(5000, 12000)
        assert np.sum(test[after] >= 1.0) > 100
        if bump == 0.0:
            assert np.max(m[after]) < 2.0
        else:
            assert np.max(pv[after]) > 100.0 * pv[4999]
            assert m[7000] > 8.5 and abs(m[-1] / 10.0 - 1.0) < 0.05


# --- 7. wiring through control_core (law absmc, option mass_estimator) -----------------------

def _fly(mass, law, told, duration=6.0, scenario='circle', **params):
    cp = dict(PARAMS, ctrl_mass=told, **params)
    scn = get_scenario(scenario).with_(mass=mass, law=law, duration=duration)
    return closed_loop.run(scn, VEH, PLANT, cp)


def _iae(log):
    return np.abs(log.ref[:, 0:3] - log.truth[:, 0:3]).sum() * log.dt


@pytest.mark.parametrize('law, params', [('absmc', {}), ('bsmc', {'mass_estimator': 'kf'})])
def test_closed_loop_estimate_reaches_the_unknown_mass(law, params):
    """Circle, 6 kg, model mass 1.5 kg: the estimate (controller output mass_hat) starts at
    1.5 kg, is within 1 % of 6 kg from 1 s on, and the position IAE over 6 s is within 15 %
    of BSMC told; BSMC not told is far off (the case is not trivial)."""
    told = _fly(6.0, 'bsmc', True)
    log = _fly(6.0, law, False, **params)
    mh = log.out[:, cc.O_MHAT]
    assert mh[0] == 1.5
    assert np.max(np.abs(mh[log.t >= 1.0] / 6.0 - 1.0)) < 0.01
    assert _iae(log) <= 1.15 * _iae(told)
    assert _iae(_fly(6.0, 'bsmc', False)) > 3.0 * _iae(told)
    assert cc.OUT_LABELS[cc.O_MHAT] == 'mass_hat'


def test_ctrl_mass_true_starts_the_estimate_at_the_take_off_mass():
    log = _fly(6.0, 'absmc', True, duration=0.2)
    assert log.out[0, cc.O_MHAT] == 6.0


def test_bsmc_reports_its_fixed_model_mass():
    log = _fly(3.0, 'bsmc', False, duration=0.5)
    assert np.all(log.out[:, cc.O_MHAT] == 1.5)


def test_reset_and_a_change_of_estimator_restart_the_estimate():
    """reset() forgets the estimate; a live switch bsmc + kf -> absmc starts absmc's
    estimator afresh at the model mass; a gain change keeps the estimate."""
    ctrl = Controller(dict(PARAMS, law='bsmc', mass_estimator='kf', ctrl_mass=False), DT)
    meas = np.zeros(12)
    meas[5] = -0.5
    ref = np.zeros(20)
    for k in range(50):
        meas[5] -= 5.0 * DT   # falling faster than the model mass explains
        out = ctrl.update(0.0, meas, ref)
    moved = out.raw[cc.O_MHAT]
    assert moved != 1.5
    ctrl.set_params(dict(ctrl.params, **{'bsmc.z.k2': 6.0}))
    assert ctrl.update(0.0, meas, ref).raw[cc.O_MHAT] != 1.5
    ctrl.set_params(dict(ctrl.params, law='absmc', mass_estimator='none'))
    assert ctrl.update(0.0, meas, ref).raw[cc.O_MHAT] == 1.5
    ctrl.reset()
    assert ctrl.update(0.0, meas, ref).raw[cc.O_MHAT] == 1.5


# --- 8. refusal of bad parameters ------------------------------------------------------------

KNOB_PARAMS = [est.param(k) for est in laws.ESTIMATORS.values() for k in est.knobs]


@pytest.mark.parametrize('name', KNOB_PARAMS + ['mass_min', 'mass_max'])
@pytest.mark.parametrize('bad', [math.nan, math.inf, -1.0, 1e7, 'x'])
def test_bad_estimator_parameters_are_refused_whole_naming_them(name, bad):
    """Each parameter of the estimators, non-finite, out of range or of the wrong type, is
    refused by name with a reason; the controller keeps computing exactly what it did."""
    ctrl = Controller(dict(PARAMS, law='absmc', ctrl_mass=False), DT)
    c0 = ctrl.c.copy()
    with pytest.raises(ConfigError, match=name.replace('.', r'\.')):
        ctrl.set_params(dict(ctrl.params, **{name: bad}))
    with pytest.raises(ConfigError, match=name.replace('.', r'\.')):
        Controller(dict(PARAMS, **{name: bad}), DT)
    assert np.array_equal(ctrl.c, c0) and ctrl.params['law'] == 'absmc'


def test_inconsistent_parameters_are_refused_whole():
    """mass_min > mass_max, and an estimator option on a law that has its own, are refused
    with the reason; nothing changes. mass_min == mass_max (a pinned estimate) is taken."""
    ctrl = Controller(dict(PARAMS, law='absmc'), DT)
    before, params = ctrl.c.copy(), dict(ctrl.params)
    with pytest.raises(ConfigError, match=r'mass_min \(5 kg\) must not exceed mass_max'):
        ctrl.set_params(dict(ctrl.params, mass_min=5.0, mass_max=2.0, **{'absmc.gamma_p': 9.0}))
    with pytest.raises(ConfigError, match="mass_estimator: 'kf' cannot feed law 'absmc'"):
        ctrl.set_params(dict(ctrl.params, mass_estimator='kf'))
    assert np.array_equal(ctrl.c, before) and ctrl.params == params
    ctrl.set_params(dict(ctrl.params, mass_min=3.0, mass_max=3.0))
    assert ctrl.update(0.0, np.zeros(12), np.zeros(20)).raw[cc.O_MHAT] == 3.0


def test_estimator_parameters_are_live_and_typed():
    """A live change of a knob reaches the packed constants at once (no restart); the KF's
    window is an integer parameter."""
    ctrl = Controller(dict(PARAMS, law='absmc'), DT)
    ctrl.set_params(dict(ctrl.params, **{'absmc.gamma_p': 20.0}))
    assert ctrl.c[cc.C_EP + ad.P_GP] == 20.0
    with pytest.raises(ConfigError, match=r'kf\.window: expected an integer'):
        ctrl.set_params(dict(ctrl.params, **{'kf.window': 2.5}))
