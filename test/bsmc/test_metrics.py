"""
Tests of the performance metrics (docs/MODEL.md 4.2, 5 and 6) on signals with known answers.

IAE/ISE/ITAE of constant errors, yaw wrapping, step metrics of first- and second-order
responses, and the chattering index of a sample-rate square wave and of a slow sine.
"""

import math

import numpy as np
import pytest

from quad_bsmc import metrics
from quad_sim.rotors import mix

DT = 1e-3


def times(duration, dt=DT):
    """Return the sample times k dt, k = 0 .. duration/dt - 1."""
    return np.arange(int(round(duration / dt))) * dt


# --- integral errors -----------------------------------------------------------------------------

PAPER_CIRCLE_IAE = (0.2785, 0.3222, 1.9418, 0.0078, 0.0052, 0.0386)   # docs/MODEL.md 5.2


def test_iae_of_constant_error_is_error_times_duration():
    """Constant error 0.1 for 10 s at 1 ms: IAE 1.0, ISE 0.1, ITAE 0.1 dt^2 N (N - 1) / 2."""
    t = times(10.0)
    n = len(t)
    assert n == 10000
    e = np.full((n, 6), 0.1)
    iae, ise, itae = metrics.integral_errors(t, e, DT)
    for ax in metrics.AXES:
        assert iae[ax] == pytest.approx(1.0, abs=1e-12)
        assert ise[ax] == pytest.approx(0.1, abs=1e-12)
        assert itae[ax] == pytest.approx(0.1 * DT * DT * n * (n - 1) / 2.0, abs=1e-9)
    assert iae['total'] == pytest.approx(6.0, abs=1e-11)


def test_total_iae_is_the_plain_sum_of_the_six():
    """Per-axis IAEs equal to the paper's circle values sum to its total 2.5941."""
    t = times(10.0)
    e = np.tile(np.array(PAPER_CIRCLE_IAE) / 10.0, (len(t), 1))
    e[::2] *= -1.0                                  # |e| counts, not e
    iae, _, _ = metrics.integral_errors(t, e, DT)
    for ax, v in zip(metrics.AXES, PAPER_CIRCLE_IAE):
        assert iae[ax] == pytest.approx(v, abs=1e-12)
    assert iae['total'] == sum(iae[ax] for ax in metrics.AXES)
    assert iae['total'] == pytest.approx(2.5941, abs=1e-12)


def test_tracking_errors_wrap_yaw_and_use_raw_attitude_reference():
    """Yaw error pi - 0.1 vs -pi + 0.1 is -0.2, not 2 pi - 0.2; roll/pitch use att_ref."""
    meas = np.zeros((2, 12))
    ref = np.zeros((2, 12))
    ref[:, 0:3] = (1.0, 2.0, 3.0)
    meas[:, 0:3] = (0.5, 2.5, 3.0)
    ref[:, 9] = math.pi - 0.1
    meas[:, 8] = -math.pi + 0.1
    meas[:, 6:8] = (0.05, -0.02)
    att = np.array([[0.1, 0.1], [0.1, 0.1]])
    e = metrics.tracking_errors(meas, ref, att)
    assert np.allclose(e[0], [0.5, -0.5, 0.0, 0.05, 0.12, -0.2], rtol=0.0, atol=1e-14)
    ref[:, 9] = -math.pi + 0.1
    meas[:, 8] = math.pi - 0.1
    assert metrics.tracking_errors(meas, ref, att)[0, 5] == pytest.approx(0.2, abs=1e-14)


# --- step metrics --------------------------------------------------------------------------------


@pytest.mark.parametrize('y0, yf', [(0.0, 1.0), (2.0, -1.0), (0.0, 4.0)])
def test_first_order_step_metrics(y0, yf):
    """y = y0 + (yf - y0)(1 - exp(-t/tau)): rise tau ln 9, settling tau ln 50, no overshoot."""
    tau = 0.5
    t = times(10.0)
    y = y0 + (yf - y0) * (1.0 - np.exp(-t / tau))
    m = metrics.step_metrics(t, y, y0, yf)
    assert abs(m['rise_time'] - tau * math.log(9.0)) <= DT
    assert abs(m['settling_time'] - tau * math.log(50.0)) <= DT
    assert m['overshoot'] == 0.0


@pytest.mark.parametrize('zeta', [0.2, 0.5, 0.7])
def test_second_order_overshoot_matches_exp_formula(zeta):
    """Underdamped step: overshoot = exp(-zeta pi / sqrt(1 - zeta^2))."""
    wn = 4.0
    wd = wn * math.sqrt(1.0 - zeta ** 2)
    t = times(20.0)
    y = 1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t)
                                        + zeta / math.sqrt(1.0 - zeta ** 2) * np.sin(wd * t))
    m = metrics.step_metrics(t, y, 0.0, 1.0)
    # the sampled peak misses the true one by at most |y''| (dt/2)^2 / 2 < wn^2 dt^2 / 8
    assert m['overshoot'] == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)),
                                           abs=wn ** 2 * DT ** 2)
    assert m['rise_time'] > 0.0 and m['settling_time'] > m['rise_time']


def test_step_metrics_without_step_or_never_settling_are_none():
    """No step gives None everywhere; a response still outside the band gives settling None."""
    t = times(1.0)
    none = metrics.step_metrics(t, np.ones_like(t), 1.0, 1.0)
    assert none == {'rise_time': None, 'settling_time': None, 'overshoot': None}
    slow = metrics.step_metrics(t, 1.0 - np.exp(-t / 5.0), 0.0, 1.0)
    assert slow['settling_time'] is None and slow['rise_time'] is None
    inside = metrics.step_metrics(t, np.full_like(t, 0.99), 0.0, 1.0)
    assert inside['settling_time'] == 0.0


# --- chattering ----------------------------------------------------------------------------------

SCALES = metrics.chattering_scales(1.5, 9.81, 0.225, 2.98e-6, 1.14e-7, 4300.0)


def test_chattering_scales_are_model_md_6():
    """S = (m g, l k w_max^2, l k w_max^2, 2 b w_max^2)."""
    w2 = 4300.0 ** 2
    assert SCALES == pytest.approx((1.5 * 9.81, 0.225 * 2.98e-6 * w2, 0.225 * 2.98e-6 * w2,
                                    2.0 * 1.14e-7 * w2), rel=1e-14)


def test_sample_rate_square_wave_has_tv_2a_over_s_dt():
    """+-A switching every sample from t0 = 5 s: TV = (N-1)/N 2A/(S dt) exactly, HFR ~ 1."""
    t = times(10.0)
    amp = np.array([0.5, 0.01, 0.02, 0.001])
    u = np.where(np.arange(len(t)) % 2 == 0, 1.0, -1.0)[:, None] * amp + 14.7
    u[:100] = 1e6                     # before t0: must be ignored
    ci, tv, hfr = metrics.chattering(t, u, DT, SCALES)
    n = int(np.sum(t >= 5.0))
    assert n == 5000
    expect = (n - 1) / n * 2.0 * amp / (np.array(SCALES) * DT)
    assert np.allclose(tv, expect, rtol=1e-12, atol=0.0)
    assert np.allclose(tv, 2.0 * amp / (np.array(SCALES) * DT), rtol=1.0 / n)
    assert ci == pytest.approx(np.mean(expect), rel=1e-12)
    assert min(hfr) > 0.999


def test_slow_sine_has_tv_4fa_over_s_and_no_high_frequency():
    """A sin(2 pi f t), f = 0.1 Hz over [5, 25) s: TV = sum of |swings| / (T_w S) ~ 4 f A / S."""
    f, amp = 0.1, np.array([2.0, 0.05, 0.08, 0.003])
    t = times(25.0)
    u = np.sin(2.0 * math.pi * f * t)[:, None] * amp
    ci, tv, hfr = metrics.chattering(t, u, DT, SCALES)
    # the sampled sine is monotone between its extrema at 7.5, 12.5, 17.5, 22.5 s (sampled
    # exactly), so its total variation is the sum of the swings between them
    knots = [5.0, 7.5, 12.5, 17.5, 22.5, t[-1]]
    vals = [math.sin(2.0 * math.pi * f * k) for k in knots]
    swing = sum(abs(b - a) for a, b in zip(vals, vals[1:]))
    tw = 20000 * DT
    expect = swing * amp / (tw * np.array(SCALES))
    assert np.allclose(tv, expect, rtol=1e-9, atol=0.0)
    # continuous limit 4 f A / S, one missing sample of slope 2 pi f A dt short
    assert np.allclose(tv, 4.0 * f * amp / np.array(SCALES), rtol=1e-3)
    assert max(hfr) < 1e-6
    assert ci == pytest.approx(np.mean(expect), rel=1e-9)


@pytest.mark.parametrize('freq, high', [(2.0, False), (4.0, False), (6.0, True), (20.0, True)])
def test_hfr_splits_at_5_hz(freq, high):
    """A pure sine below f_c = 5 Hz has HFR ~ 0, above it HFR ~ 1 (Hann leakage < 1e-3)."""
    t = times(15.0)
    u = np.tile(np.sin(2.0 * math.pi * freq * t)[:, None], (1, 4))
    _, _, hfr = metrics.chattering(t, u, DT, SCALES)
    if high:
        assert min(hfr) > 1.0 - 1e-3
    else:
        assert max(hfr) < 1e-3


def test_chattering_with_too_short_window_is_nan():
    """Fewer than 4 samples after t0 gives NaN (no number from nothing)."""
    t = times(5.002)
    ci, tv, hfr = metrics.chattering(t, np.zeros((len(t), 4)), DT, SCALES)
    assert math.isnan(ci) and all(math.isnan(v) for v in tv + hfr)


def test_remix_equals_mixer():
    """metrics.remix (numpy) gives the same U as mixer.mix for random rotor speeds."""
    rng = np.random.default_rng(3)
    w = rng.uniform(0.0, 4300.0, (50, 4))
    veh = {'vehicle.k_thrust': 2.98e-6, 'vehicle.b_drag': 1.14e-7, 'vehicle.arm_length': 0.225}
    got = metrics.remix(w, veh)
    for row, u in zip(w, got):
        ref = np.empty(4)
        mix(2.98e-6, 1.14e-7, 0.225, row * row, ref)
        assert np.allclose(u, ref, rtol=1e-14, atol=1e-15)


# --- which axes have step metrics ---------------------------------------------------------------

@pytest.mark.parametrize('name, axes', [('setpoint', (0, 1, 2)), ('circle', (2,)),
                                        ('figure8', (2,)), ('helix', ())])
def test_step_axes_are_those_of_model_md_5(name, axes):
    """The reference of each trajectory of config/scenarios.yaml gives the axes docs/MODEL.md
    5.1-5.4 reports step metrics for: set-point x, y, z; circle and figure-of-eight z; the
    helix none (its altitude is a ramp)."""
    from quad_sim.scenarios import get_scenario
    from quad_sim.trajectories import N_REF, traj_eval
    kind, tp = get_scenario(name).trajectory_arrays()
    t = times(2.0)
    ref = np.zeros((len(t), N_REF))
    for k, tk in enumerate(t):
        traj_eval(kind, tp, tk, ref[k])
    assert metrics.step_axes(ref[:, :12]) == axes
    assert metrics.step_axes(ref[:1, :12]) == ()      # one step: no step to measure


def test_step_axes_see_a_ramp_of_one_micrometre():
    """A reference moving by 1e-6 m over the run is not a step; a constant one is."""
    ref = np.zeros((1000, 12))
    ref[:, 0] = 1.0
    ref[:, 1] = np.linspace(0.0, 1e-6, 1000)
    assert metrics.step_axes(ref) == (0, 2)


def test_saturation_splits_into_the_upper_and_the_lower_limit():
    """Of 10 steps, 3 saturated: one with a rotor at omega_max, one with a rotor at 0, one with
    both; an unsaturated step with a rotor at 0 is not counted: fraction 0.3, upper 0.2, lower
    0.2; without the rotor commands (compute()) the split is None."""
    rec = _record(n=10, perfect=True)
    from quad_bsmc import control_core as cc
    w_max = rec.vehicle['vehicle.omega_max']
    rec.out[2, cc.O_W] = w_max
    rec.out[5, cc.O_W + 3] = 0.0
    rec.out[7, cc.O_W:cc.O_W + 2] = (0.0, w_max)
    rec.out[[2, 5, 7], cc.O_SAT] = 1.0
    rec.out[9, cc.O_W + 1] = 0.0
    m = metrics.from_log(rec)
    assert (m['saturation_fraction'], m['saturation_upper'], m['saturation_lower']) == (
        0.3, 0.2, 0.2)
    r = metrics.Run.of_record(rec)
    plain = metrics.compute(r.t, r.state, r.ref, r.att_ref, r.u_applied, r.rotor_speeds,
                            r.saturated, r.dt, r.scales)
    assert plain['saturation_fraction'] == 0.3
    assert plain['saturation_upper'] is None and plain['saturation_lower'] is None


# --- the registry: every entry of metrics.METRICS gets these at once ------------------------------

def _record(n=8000, perfect=False):
    """A Record of n steps: a hover at 1 m with constant rotor speeds (perfect: the state is the
    reference, no saturation, constant inputs), or the same with errors, a saturated step and
    rotor commands that move."""
    from quad_bsmc import control_core as cc
    from quad_bsmc.record import Record
    from quad_sim.config import defaults, VEHICLE_SPECS
    from quad_sim.model import hover_speed
    veh = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
    t = times(n * DT)
    ref = np.zeros((n, 12))
    ref[:, 2] = 1.0
    meas = ref.copy()
    w = np.full((n, 4), hover_speed(veh['vehicle.mass'], veh['vehicle.g'],
                                    veh['vehicle.k_thrust']))
    out = np.zeros((n, cc.N_OUT))
    out[:, cc.O_W:cc.O_W + 4] = w
    if not perfect:
        rng = np.random.default_rng(3)
        meas[:, 0:3] += 0.01 * rng.standard_normal((n, 3))
        meas[:, 6:9] += 0.001 * rng.standard_normal((n, 3))
        out[:, cc.O_S:cc.O_S + 6] = rng.standard_normal((n, 6))
        out[n // 2, cc.O_SAT] = 1.0
        w = w * (1.0 + 0.01 * np.sin(2 * np.pi * 20.0 * t))[:, None]
        out[:, cc.O_W:cc.O_W + 4] = w
        out[n // 2, cc.O_W:cc.O_W + 2] = (veh['vehicle.omega_max'], 0.0)  # both limits
    return Record(t=t, meas=meas, ref=ref, att_ref=meas[:, 6:8] if perfect else ref[:, 6:8],
                  out=out, rotor_speeds=w, dt=DT, vehicle=veh)


@pytest.fixture(scope='module')
def extended_of():
    return {'moving': metrics.extended(_record()), 'perfect': metrics.extended(_record(
        perfect=True)), 'short': metrics.extended(_record(n=3))}


@pytest.mark.parametrize('x', metrics.METRICS, ids=lambda x: x.key)
def test_metric_has_its_declared_form_and_strict_json(x, extended_of):
    """Every entry is in extended()'s dict (and in from_log()'s unless extended), a dict of
    exactly its parts if it declares parts, and writes as strict JSON, also on a run too short
    for its window."""
    from quad_sim.cli import json_text
    for name, m in extended_of.items():
        if x.when is not None and not x.when(metrics.Run.of_record(_record(n=3)), True):
            continue
        assert x.key in m, (name, x.key)
        if x.parts:
            assert set(m[x.key]) == set(x.parts), (name, x.key)
        json_text({x.key: m[x.key]})
    base = metrics.from_log(_record())
    assert (x.key in base) == (not x.extended and (x.when is None or x.key == 'step'))


@pytest.mark.parametrize('x', [x for x in metrics.METRICS if x.error], ids=lambda x: x.key)
def test_error_metric_is_zero_on_perfect_tracking_and_positive_otherwise(x, extended_of):
    """An error metric is 0 where the state is the reference, inputs are constant and nothing
    saturates, and positive on the run with errors, a saturated step and moving inputs."""
    def parts(v):
        return list(v.values()) if isinstance(v, dict) else [v]
    assert all(v == 0.0 for v in parts(extended_of['perfect'][x.key])), x.key
    assert all(v > 0.0 for v in parts(extended_of['moving'][x.key])), x.key


@pytest.mark.parametrize('x', metrics.METRICS, ids=lambda x: x.key)
def test_metric_is_documented_with_a_unit(x):
    """docs/INTERFACES.md names every key of the metrics dict; each entry states a unit and a
    definition."""
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[2] / 'docs' / 'INTERFACES.md').read_text()
    assert f'`{x.key}`' in doc, x.key
    assert x.unit and x.definition


@pytest.mark.parametrize('x', [x for x in metrics.METRICS if x.shown], ids=lambda x: x.key)
def test_shown_metric_is_in_the_table_and_hidden_when_diverged(x, extended_of):
    """A shown entry has its row(s) in the one table; an error metric reads 'diverged' for a
    diverged run, any other keeps its value (a row: metric, unit, value)."""
    from quad_bsmc.metrics_table import table
    m = metrics.from_log(_record())
    heads = [f'{x.key}.{p}' for p in x.parts] or [x.key]
    lines = table([('', m)]).splitlines()
    good = {}
    for h in heads:
        row = [ln for ln in lines if ln.split()[:1] == [h]]
        assert len(row) == 1, h
        good[h] = row[0].split()[-1]
    bad = table([('', dict(m, diverged=True))]).splitlines()
    for h in heads:
        row = [ln for ln in bad if ln.split()[:1] == [h]][0]
        assert row.split()[-1] == ('diverged' if x.error else good[h]), row
