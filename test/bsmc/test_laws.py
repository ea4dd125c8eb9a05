"""
Every law of the registry (quad_bsmc.laws), one parametrised test each: a law registered there
is covered at once (docs/EXTENDING.md).

The registry itself: stable ids, the generated kernel dispatch calls each law's own kernel,
every law has its block in config/controller.yaml, the command lines offer exactly the
registered laws. Per law: hover equilibrium, exact saturation at omega_max, refusal of
non-finite gains, the controller's and the tuner's consistency rule agree, the batch
evaluator equals closed_loop.run bit for bit, the four-process graph equals the in-process
run.
"""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import domains

from quad_bsmc import batch, closed_loop, laws, metrics
from quad_bsmc import control_core as cc
from quad_bsmc.apps import bringup, tune
from quad_bsmc.controllers import Controller, default_params, gain_array
from quad_bsmc.laws.base import CHANNELS
from quad_sim import scenarios
from quad_sim import trajectories as tr
from quad_sim.config import ConfigError, defaults, PLANT_SPECS, VEHICLE_SPECS
from quad_sim.scenarios import get_scenario

LAWS = tuple(laws.LAWS)
DT = 1e-3
VEH = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
PLANT = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
PARAMS = default_params()
GRAPH_DURATION = 0.5   # [s] per law: the graph test costs its process start-ups, not the flight


def params(**changes):
    """Return the controller defaults with some values changed (a fresh dict)."""
    p = dict(PARAMS)
    p.update(changes)
    return p


def setpoint_ref(x, y, z, yaw):
    """Return the reference array of a set-point (zero derivatives)."""
    ref = np.zeros(tr.N_REF)
    kind, tp = tr.trajectory_array('setpoint', {'x': x, 'y': y, 'z': z, 'yaw': yaw})
    tr.traj_eval(kind, tp, 0.0, ref)
    return ref


def level_state(x, y, z, yaw, vz=0.0):
    """Return a level measured state at the pose, at rest but for a vertical speed."""
    m = np.zeros(12)
    m[0:3] = (x, y, z)
    m[5] = vz
    m[8] = yaw
    return m


# --- the registry --------------------------------------------------------------------------------


def test_ids_are_stable_and_distinct():
    """The kernel ids of the three laws of docs/MODEL.md never change (packed constants and
    bags carry them); every id is distinct; REPORT_ORDER lists every law once."""
    ids = {name: law.id for name, law in laws.LAWS.items()}
    assert {k: ids[k] for k in ('bsmc', 'smc', 'bsc')} == {'bsmc': 0, 'smc': 1, 'bsc': 2}
    assert len(set(ids.values())) == len(ids) and list(ids.values()) == sorted(ids.values())
    assert sorted(laws.REPORT_ORDER) == sorted(LAWS)
    assert laws.REPORT_ORDER[:3] == ('bsc', 'smc', 'bsmc')
    assert laws.GAIN_SHAPE == (6, 1 + max(max(v.columns) for v in laws.LAWS.values()))


@pytest.mark.parametrize('law', LAWS)
def test_generated_dispatch_calls_the_laws_own_kernel(law):
    """channel_law(id, ...) is the law's kernel, bit for bit, on random rows (eps, cross
    included); an id no law has gives NaN, not another law."""
    spec = laws.LAWS[law]
    rng = np.random.default_rng(spec.id)
    for _ in range(200):
        g = rng.uniform(0.0, 50.0, laws.GAIN_SHAPE)
        i = int(rng.integers(0, 6))
        e1, e1d, dd = rng.normal(0.0, 3.0, 3)
        eps = float(rng.choice([0.0, 0.5]))
        cross = bool(rng.integers(0, 2))
        got = laws.channel_law(spec.id, g, i, e1, e1d, dd, eps, cross)
        assert got == spec.channel(g, i, e1, e1d, dd, eps, cross)
        assert all(math.isfinite(v) for v in got)
    unknown = max(v.id for v in laws.LAWS.values()) + 1
    assert all(math.isnan(v) for v in laws.channel_law(unknown, g, 0, 1.0, 1.0, 1.0, 0.0,
                                                       False))
    src = laws.channel_law.py_func.dispatch_source
    assert src.count('key ==') == len(LAWS) and f'key == {spec.id}:' in src


def test_every_law_has_its_config_block_and_nothing_else():
    """config/controller.yaml has a block per registered law with exactly its gains (the
    defaults), and quad_sim's scenarios accept exactly these laws."""
    gains = {k for k in PARAMS if k.count('.') == 2 and not k.startswith('vehicle.')}
    expect = {f'{n}.{ch}.{g}' for n, v in laws.LAWS.items() for ch in CHANNELS
              for g in v.gain_names}
    assert gains == expect
    assert scenarios.law_names() == LAWS
    with pytest.raises(ConfigError, match=f"is not one of {', '.join(LAWS)}"):
        Controller(params(law='no_such_law'), DT)


def test_command_lines_offer_the_registered_laws():
    """quad_bringup --law and quad_tune --law take every registered law, and only those."""
    for name in LAWS:
        assert bringup.parse_args(['--law', name]).law == name
        assert tune.build_parser().parse_args(['--law', name]).law == name
    (act,) = [a for a in tune.build_parser()._actions if '--law' in a.option_strings]
    assert tuple(act.choices) == LAWS
    with pytest.raises(SystemExit):
        bringup.parse_args(['--law', 'no_such_law'])


# --- per law -------------------------------------------------------------------------------------


@pytest.mark.parametrize('law', LAWS)
def test_hover_equilibrium(law):
    """Zero error, level, at rest: U1 = m g, zero torques, zero sliding variables, four equal
    rotor speeds sqrt(m g / 4 k), every step."""
    ctrl = Controller(params(law=law), DT)
    mg = PARAMS['vehicle.mass'] * PARAMS['vehicle.g']
    w_hover = math.sqrt(mg / (4.0 * PARAMS['vehicle.k_thrust']))
    for _ in range(5):
        out = ctrl.update(0.0, level_state(1.0, -2.0, 3.0, 0.5), setpoint_ref(1.0, -2.0, 3.0, 0.5))
        assert out.raw[cc.O_U] == pytest.approx(mg, rel=1e-15)
        assert np.array_equal(out.raw[cc.O_U + 1:cc.O_U + 4], np.zeros(3))
        assert np.array_equal(out.raw[cc.O_S:cc.O_S + 6], np.zeros(6))
        assert out.rotor_speeds == pytest.approx(np.full(4, w_hover), rel=1e-12)
        assert len(set(out.rotor_speeds)) == 1 and not out.saturated


@pytest.mark.parametrize('law', LAWS)
@pytest.mark.parametrize('alloc', ['prioritized', 'clip'])
def test_saturation_is_exactly_omega_max(law, alloc):
    """A huge climb error asks more than 4 k omega_max^2: U1 is clipped to it and every rotor
    gets omega_max exactly; a huge sink error gives 0; with tilt, rates and a lateral error
    on top the allocation acts (flagged) and no rotor leaves [0, omega_max] (with 'clip'
    one sits on the limit; 'prioritized' gives up thrust for the torques)."""
    p = params(law=law, alloc=alloc)
    wmax = p['vehicle.omega_max']
    ctrl = Controller(p, DT)
    up = ctrl.update(0.0, level_state(0.0, 0.0, 0.0, 0.0, vz=-1e3), setpoint_ref(0, 0, 1e4, 0))
    assert up.raw[cc.O_U] == 4.0 * p['vehicle.k_thrust'] * wmax * wmax
    assert np.array_equal(up.rotor_speeds, np.full(4, wmax))
    ctrl.reset()
    down = ctrl.update(0.0, level_state(0.0, 0.0, 0.0, 0.0, vz=1e3), setpoint_ref(0, 0, -1e4, 0))
    assert down.raw[cc.O_U] == 0.0 and np.array_equal(down.rotor_speeds, np.zeros(4))
    ctrl.reset()
    meas = level_state(0.0, 0.0, 0.0, 0.0, vz=-1e3)
    meas[6:9] = (0.3, -0.2, 0.4)
    meas[9:12] = (5.0, -4.0, 3.0)
    side = ctrl.update(0.0, meas, setpoint_ref(1e3, -1e3, 1e4, 1.0))
    assert np.all((side.rotor_speeds >= 0.0) & (side.rotor_speeds <= wmax))
    assert side.saturated and (alloc == 'prioritized' or side.rotor_speeds.max() == wmax)


@pytest.mark.parametrize('law', LAWS)
@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_non_finite_gains_are_refused_naming_the_gain(law, value):
    """Each gain of the law, non-finite on any channel, is refused by name; a controller
    handed such a set keeps computing exactly what it did."""
    meas, ref = level_state(0.1, -0.2, 2.5, 0.3), setpoint_ref(0.0, 0.0, 3.0, 0.5)
    ctrl = Controller(params(law=law), DT)
    before = ctrl.update(0.0, meas, ref).raw
    for ch in CHANNELS:
        for g in laws.LAWS[law].gain_names:
            key = f'{law}.{ch}.{g}'
            with pytest.raises(ConfigError, match=rf'{key}: must be finite'):
                Controller(params(law=law, **{key: value}), DT)
            with pytest.raises(ConfigError, match=key):
                ctrl.set_params(params(law=law, **{key: value}))
    ctrl.reset()
    assert np.array_equal(ctrl.update(0.0, meas, ref).raw, before)


@pytest.mark.parametrize('law', LAWS)
def test_controller_and_tuner_apply_the_same_rule(law):
    """On random gain sets with zeros in them, Controller refuses a set exactly when the
    tuner's consistent() says no; the default gains pass and lie in the GA box."""
    spec = laws.LAWS[law]
    rng = np.random.default_rng(len(law))
    n = len(tune.gene_names(law))
    x0 = tune.gains_to_genes(law, gain_array(law, PARAMS))
    lower, upper = spec.gene_box()
    assert lower.shape == upper.shape == (n,) and np.all((lower <= x0) & (x0 <= upper))
    assert tune.consistent(law, x0)[0] and spec.check(PARAMS) is None
    for _ in range(60):
        x = x0 * rng.uniform(0.5, 2.0, n)
        x[rng.random(n) < 0.1] = 0.0
        p = params(law=law, **tune.gains_params(law, x))
        try:
            Controller(p, DT)
            accepted = True
        except ConfigError:
            accepted = False
        assert accepted == bool(tune.consistent(law, x[None])[0]), x
    assert np.array_equal(tune.genes_to_gains(law, x0)[0], gain_array(law, PARAMS))


def _batch_sums(log):
    """Return what batch._simulate_core sums, computed from a closed_loop.Log in step order:
    IAE x..psi (yaw wrapped as the kernel wraps it), saturated steps, largest rotor speed."""
    sums = [0.0] * 6
    for k in range(len(log.t)):
        r, m, o = log.ref[k], log.meas[k], log.out[k]
        for j, e in enumerate((r[0] - m[0], r[1] - m[1], r[2] - m[2], o[cc.O_PHID] - m[6],
                               o[cc.O_THETAD] - m[7], cc.wrap_angle(r[tr.R_PSI] - m[8]))):
            sums[j] += abs(e)
    n_sat = int(np.count_nonzero(log.out[:, cc.O_SAT] > 0.5))
    return np.array(sums) * log.dt, n_sat, float(log.rotor_speeds.max())


@pytest.mark.parametrize('law', LAWS)
def test_batch_equals_closed_loop_bit_for_bit(law):
    """Full wind at 12 kg (take-off saturates), 1.5 s: the batch evaluator, serial and
    parallel, gives the IAE sums, the saturated steps, the largest rotor speed and the steps
    of closed_loop.run exactly (same step sequence, same sums in the same order)."""
    sc = get_scenario('wind_m12_1.0').with_(law=law, duration=1.5)
    log = closed_loop.run(sc, VEH, PLANT, PARAMS)
    iae, n_sat, wmax = _batch_sums(log)
    su = batch.setup(sc, VEH, PLANT, PARAMS)
    g = gain_array(law, PARAMS)
    res = batch.simulate_one(g, su)
    assert np.array_equal(res[batch.R_IAE:batch.R_IAE + 6], iae)
    assert (res[batch.R_NSAT], res[batch.R_WMAX], res[batch.R_DONE]) == (n_sat, wmax, len(log.t))
    par = batch.evaluate_setups(np.array([g, g]), su)
    assert np.array_equal(par.iae, np.array([iae, iae]))
    assert np.array_equal(par.max_rotor_speed, [wmax, wmax])
    assert np.array_equal(par.saturation_fraction, [n_sat / len(log.t)] * 2)
    assert not par.diverged.any() and n_sat > 0


@pytest.mark.parametrize('law', [n for n in LAWS if n != PARAMS['law']])
def test_graph_equals_in_process(law, tmp_path):
    """One short circle per law through the four processes (quad_bringup --law): the
    controller saw the odometry of the in-process run bit for bit and the metrics agree to
    1e-6 relative (the suite's graph check). The default law is flown by test_graph.py
    (test_graph_metrics_equal_in_process_run); a graph run costs some 15 s of process
    start-ups, so it is not flown twice."""
    from quad_bsmc.analysis import load_run
    scn = get_scenario('circle').with_(law=law, duration=GRAPH_DURATION)
    log = closed_loop.run(scn, VEH, PLANT, PARAMS)
    # the in-process runs leave the kernels in numba's cache, so that bsmc_controller need
    # not compile control_step within plant_sim's wait for its peers
    Controller(params(law=law), DT).update(0.0, log.meas[0], log.ref[0])
    cmd = [sys.executable, '-m', 'quad_bsmc.apps.bringup', '--scenario', 'circle', '--law',
           law, '--duration', str(GRAPH_DURATION), '--bag-dir', str(tmp_path), '--bag-name',
           'run', '--json', '--quiet', '--domain-id', str(domains.take())]
    res = subprocess.run(cmd, env=dict(os.environ), capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    m_graph = json.loads(res.stdout[res.stdout.index('{'):])
    run = load_run(str(tmp_path / 'run'))
    assert run.meas.shape == log.meas.shape and (run.meas == log.meas).all()
    m_core = metrics.from_log(log, dict(VEH, **{'vehicle.mass': scn.mass}))
    for key in ('iae', 'ise', 'itae'):
        for axis, val in m_core[key].items():
            assert m_graph[key][axis] == pytest.approx(val, rel=1e-6, abs=0.0), (key, axis)
    assert m_graph['max_rotor_speed'] == m_core['max_rotor_speed']


def test_unknown_law_names_the_closest():
    """laws.law('bsmcc'): ConfigError listing the laws, with the closest one (difflib)."""
    from quad_sim.config import ConfigError
    with pytest.raises(ConfigError) as err:
        laws.law('bsmcc')
    assert str(err.value) == (f"law: 'bsmcc' is not one of {', '.join(laws.LAWS)} "
                              "(did you mean 'bsmc'?)")
    with pytest.raises(ConfigError) as err:
        laws.law('pid')
    assert 'did you mean' not in str(err.value)
