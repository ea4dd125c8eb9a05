"""
Tests of the paper suite (issue 3): the claims of the paper on the full 50 s runs (in-process,
~0.1 s each), every scenario of config/scenarios.yaml, the odometry sensor model
(quad_sim.sensors) inside the in-process loop, and graph = in-process on one short run.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from quad_bsmc import closed_loop, metrics
from quad_bsmc.suite import runner
from quad_bsmc import control_core as cc
from quad_bsmc.controllers import Controller, default_params
from quad_sim import model as qm
from quad_sim import sensors
from quad_sim.config import ConfigError, defaults, PLANT_SPECS, VEHICLE_SPECS
from quad_sim.disturbances import wind_eval
from quad_sim.frames import N_ODOM, odom_to_state, state_to_odom, yaw_roundtrip
from quad_sim.scenarios import get_scenario, load_scenarios, load_suite
from quad_sim.trajectories import N_REF, R_PSI, traj_eval

VEH = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
PLANT = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
WMAX = VEH['vehicle.omega_max']
NOISE = {'pos_std': 0.01, 'att_std': 0.005, 'vel_std': 0.02, 'rate_std': 0.01, 'seed': 7}


def _run(name, **changes):
    scn = get_scenario(name).with_(**changes)
    return scn, closed_loop.run(scn, VEH, PLANT, default_params())


def _metrics(scn, log):
    return metrics.from_log(log, dict(VEH, **{'vehicle.mass': scn.mass}))


@pytest.fixture(scope='module')
def comparison():
    """The three controllers on the full 50 s circle at 1.5 kg (docs/MODEL.md 5.7)."""
    out = {}
    for law in ('bsc', 'smc', 'bsmc'):
        scn, log = _run(f'compare_{law}')
        assert scn.duration == 50.0 and scn.mass == 1.5 and scn.law == law
        out[law] = _metrics(scn, log)
    return out


# -- the paper's claims (full 50 s runs) ----------------------------------------------------

def test_total_iae_on_the_circle_orders_bsmc_bsc_smc(comparison):
    """Given the 50 s circle at 1.5 kg, then total IAE: BSMC < BSC < SMC (Table 5)."""
    tot = {law: m['iae']['total'] for law, m in comparison.items()}
    assert tot['bsmc'] < tot['bsc'] < tot['smc'], tot


def test_bsmc_chatters_at_most_a_fifth_of_smc(comparison):
    """On the same run, the chattering index of BSMC is at most 1/5 of SMC's (dt 1 ms)."""
    ci_b, ci_s = comparison['bsmc']['chattering_index'], comparison['smc']['chattering_index']
    assert np.isfinite(ci_b) and np.isfinite(ci_s) and ci_s > 0.0
    assert ci_b <= ci_s / 5.0, (ci_b, ci_s)


def test_18_kg_circle_neither_diverges_nor_blows_up_the_rotor_commands():
    """Given 18 kg on the 50 s circle, then the run does not diverge, every rotor command
    is finite and inside [0, omega_max], and the vehicle tracks after take-off."""
    scn, log = _run('circle_m18')
    assert scn.mass == 18.0 and scn.duration == 50.0
    assert log.diverged_at is None and len(log.t) == 50000
    cmd = log.out[:, cc.O_W:cc.O_W + 4]
    assert np.all(np.isfinite(cmd)) and cmd.min() >= 0.0 and cmd.max() <= WMAX
    assert np.all(np.isfinite(log.rotor_speeds)) and log.rotor_speeds.max() <= WMAX
    err = np.linalg.norm(log.truth[:, :3] - log.ref[:, :3], axis=1)
    assert err[log.t >= 10.0].max() < 0.05


def test_12_kg_with_the_full_wind_stays_bounded():
    """Given 12 kg and wind scale 1.0 on the 50 s circle, then the run is bounded as the
    report defines it (metrics.bounded): no divergence, rotor commands finite in
    [0, omega_max], |p - p_d| <= 0.5 m for t >= 5 s; and the tilt stays below 0.7 rad."""
    scn, log = _run('wind_m12_1.0')
    assert scn.mass == 12.0 and scn.wind_scale == 1.0 and scn.duration == 50.0
    rec = runner.run_in_process(load_item('wind_m12_1.0'))
    m = metrics.extended(rec)
    assert m['bounded'] and not m['diverged'] and m['rotor_cmd_ok']
    assert m['max_pos_error_after_t0'] <= metrics.BOUND_POS
    assert m['max_tilt'] < 0.7
    # the same bound, computed here from the plain log
    err = np.linalg.norm(log.truth[:, :3] - log.ref[:, :3], axis=1)
    assert err[log.t >= metrics.BOUND_T0].max() == pytest.approx(m['max_pos_error_after_t0'])


def test_bounded_rejects_a_large_error_and_bad_commands():
    """The bound itself can fail: a run with a 0.6 m error, or with a command above
    omega_max, is not bounded."""
    m = {'diverged': False, 'rotor_cmd_ok': True, 'max_pos_error_after_t0': 0.6}
    assert not metrics.bounded(m, 50.0)
    m['max_pos_error_after_t0'] = 0.4
    assert metrics.bounded(m, 50.0)
    m['rotor_cmd_ok'] = False
    assert not metrics.bounded(m, 50.0)


def load_item(label):
    """Return the paper suite's item of that label."""
    items = {i.label: i for i in load_suite('paper')}
    return items[label]


# -- the scenario file -------------------------------------------------------------------------

EXPECTED = (['setpoint', 'circle', 'figure8', 'helix']
            + [f'circle_m{m}' for m in ('0.5', '1.5', '6', '10', '12', '15', '18')]
            + [f'wind_{s}' for s in ('0.25', '0.5', '0.75', '1.0')]
            + [f'wind_m{m}_{s}' for m in ('0.5', '6', '12') for s in ('0.25', '0.5', '0.75',
                                                                       '1.0')]
            + [f'compare_{law}{suf}' for suf in ('', '_m12') for law in ('bsc', 'smc', 'bsmc')]
            + [f'{c}_{law}' for c in ('lag', 'noise', 'delay', 'delay40', 'all')
               for law in ('bsc', 'smc', 'bsmc')])


def test_every_experiment_of_the_issue_is_a_named_scenario():
    """Each experiment of docs/MODEL.md 5 (and the limitations) is in the file by name, with
    the mass, wind, law and imperfection its name says."""
    scns, _ = load_scenarios()
    assert set(EXPECTED) <= set(scns)
    assert scns['setpoint'].duration == 20.0 and scns['circle'].duration == 50.0
    assert scns['circle_m15'].mass == 15.0 and scns['circle_m15'].wind_scale == 0.0
    assert scns['wind_0.75'].mass == 1.5 and scns['wind_0.75'].wind_scale == 0.75
    assert scns['wind_m6_0.25'].mass == 6.0 and scns['wind_m6_0.25'].wind_scale == 0.25
    assert scns['compare_smc_m12'].law == 'smc' and scns['compare_smc_m12'].mass == 12.0
    assert scns['lag_bsmc'].tau_m > 0.0 and scns['lag_bsmc'].odom_delay == 0.0
    assert scns['noise_smc'].odom_noise['pos_std'] > 0.0 and scns['noise_smc'].tau_m == 0.0
    assert scns['delay_bsc'].odom_delay > 0.0 and not runner.has_sensor_model(scns['lag_bsc'])
    a = scns['all_bsmc']
    assert a.tau_m > 0.0 and a.odom_delay > 0.0 and a.odom_noise['att_std'] > 0.0


@pytest.mark.parametrize('name', EXPECTED)
def test_every_named_scenario_loads_and_runs(name):
    """Given any named scenario, when it runs for 0.3 s in-process, then it completes
    without divergence and logs every step."""
    scn, log = _run(name, duration=0.3)
    assert len(log.t) == 300 and log.diverged_at is None
    assert np.all(np.isfinite(log.truth)) and np.all(np.isfinite(log.meas))


def test_unknown_scenario_and_suite_raise_config_error():
    """An unknown scenario or suite is a ConfigError naming it."""
    with pytest.raises(ConfigError, match='unknown scenario'):
        get_scenario('circle_m99')
    with pytest.raises(ConfigError, match='unknown suite'):
        load_suite('nope')


def test_paper_suite_holds_every_scenario_once_with_valid_overrides():
    """The paper suite names every experiment; its overrides are controller parameters."""
    items = load_suite('paper')
    labels = [i.label for i in items]
    assert len(labels) == len(set(labels))
    assert set(EXPECTED) <= {i.scenario.name for i in items}
    for it in items:
        runner.controller_params(it)
    nominal = [i for i in items if i.params]
    assert nominal and all(i.params == {'ctrl_mass': False} for i in nominal)


def test_suite_only_rejects_an_unknown_name():
    """--only with a name that is no run, scenario or group is a ConfigError."""
    with pytest.raises(ConfigError, match='--only'):
        runner.select(load_suite('paper'), ['nope'])
    assert [i.label for i in runner.select(load_suite('paper'), ['mass'])] == [
        f'circle_m{m}' for m in ('0.5', '1.5', '6', '10', '12', '15', '18')]


# -- the sensor model --------------------------------------------------------------------------

def _plain_loop(scn, n):
    """The ideal loop written out step by step as the nodes run it (the oracle)."""
    veh = dict(VEH, **{'vehicle.mass': scn.mass, 'vehicle.tau_m': scn.tau_m})
    p = qm.VehicleParams(**{k.split('.', 1)[1]: v for k, v in veh.items()}).pack(
        PLANT['plant.model'])
    model = qm.PLANT_MODELS[PLANT['plant.model']]
    cp = dict(default_params(), **veh)
    cp['law'] = scn.law
    ctrl = Controller(cp, PLANT['plant.dt'])
    kind, tp = scn.trajectory_arrays()
    wp = scn.wind_arrays()
    s = qm.initial_state()
    o, meas, ref, d, w = np.zeros(N_ODOM), np.zeros(12), np.zeros(N_REF), np.zeros(6), np.zeros(4)
    dt_ns = int(round(PLANT['plant.dt'] * 1e9))
    log_meas, log_w = np.zeros((n, 12)), np.zeros((n, 4))
    for k in range(n):
        t = (k * dt_ns) * 1e-9
        wind_eval(wp, t, d)
        state_to_odom(s, model, o)
        odom_to_state(o, meas)
        traj_eval(kind, tp, t, ref)
        ref[R_PSI] = yaw_roundtrip(ref[R_PSI])
        cmd = ctrl.update(t, meas, ref).rotor_speeds
        qm.applied_speeds(p, s, cmd, w)
        log_meas[k], log_w[k] = meas, w
        qm.step(p, s, cmd, d, PLANT['plant.dt'], PLANT['plant.substeps'])
    return log_meas, log_w


@pytest.mark.parametrize('name', ['circle', 'wind_m6_0.5', 'compare_smc', 'lag_bsc'])
def test_noise_and_delay_off_give_exactly_the_plain_loop(name):
    """Given noise and delay off, the in-process loop (through quad_sim.sensors) equals,
    bit for bit, the ideal loop written out step by step; truth equals meas."""
    scn = get_scenario(name).with_(duration=0.4)
    assert not runner.has_sensor_model(scn)
    log = closed_loop.run(scn, VEH, PLANT, default_params())
    meas, w = _plain_loop(scn, 400)
    assert np.array_equal(log.meas, meas)
    assert np.array_equal(log.rotor_speeds, w)
    assert np.array_equal(log.truth, log.meas)


def test_measure_without_noise_is_state_to_odom_and_draws_nothing():
    """measure() with all std devs zero writes state_to_odom's bits and leaves the
    generator untouched (the next draw is the same as without the call)."""
    s = qm.initial_state(np.array([1.0, -2.0, 3.0, 0.1, 0.2, -0.3, 0.05, -0.1, 0.7, 0.3,
                                   -0.2, 0.1]))
    a, b = np.zeros(N_ODOM), np.zeros(N_ODOM)
    sensors.seed(3)
    sensors.measure(s, 0, np.zeros(12), a)
    x1 = _draw()
    sensors.seed(3)
    x2 = _draw()
    state_to_odom(s, 0, b)
    assert np.array_equal(a, b) and x1 == x2


def _draw():
    o = np.zeros(N_ODOM)
    sensors.measure(qm.initial_state(), 0, np.full(12, 1.0), o)
    return o[0]


def test_seeded_noise_is_reproducible_and_has_its_std():
    """Given the same seed twice, two noisy runs are identical; another seed differs; the
    measured-minus-true position has the configured std dev (5 % on 2000 samples) and
    zero mean, and the controller really flew on the noisy measurement."""
    r1 = _run('circle', duration=2.0, odom_noise=NOISE)[1]
    r2 = _run('circle', duration=2.0, odom_noise=NOISE)[1]
    r3 = _run('circle', duration=2.0, odom_noise=dict(NOISE, seed=8))[1]
    assert np.array_equal(r1.meas, r2.meas) and np.array_equal(r1.rotor_speeds,
                                                                 r2.rotor_speeds)
    assert not np.array_equal(r1.meas, r3.meas)
    dpos = r1.meas[:, :3] - r1.truth[:, :3]
    assert dpos.std() == pytest.approx(NOISE['pos_std'], rel=0.05)
    assert abs(dpos.mean()) < 3 * NOISE['pos_std'] / np.sqrt(dpos.size)
    dvel = r1.meas[:, 3:6] - r1.truth[:, 3:6]
    assert dvel.std() == pytest.approx(NOISE['vel_std'], rel=0.05)
    dang = r1.meas[:, 6:9] - r1.truth[:, 6:9]
    assert dang.std() == pytest.approx(NOISE['att_std'], rel=0.05)
    drate = r1.meas[:, 9:12] - r1.truth[:, 9:12]
    assert drate.std() == pytest.approx(NOISE['rate_std'], rel=0.05)
    clean = _run('circle', duration=2.0)[1]
    assert not np.array_equal(clean.rotor_speeds, r1.rotor_speeds)


@pytest.mark.parametrize('delay, steps', [(0.001, 1), (0.0049, 5), (0.012, 12)])
def test_delay_shifts_the_measurement_by_exactly_d_steps(delay, steps):
    """Given a delay, D = round(delay / dt): the controller at step k sees the true state
    of step k - D, bit for bit, and step 0's while k < D."""
    assert sensors.delay_steps(delay, PLANT['plant.dt']) == steps
    log = _run('circle', duration=0.5, odom_delay=delay)[1]
    assert np.array_equal(log.meas[steps:], log.truth[:-steps])
    assert np.array_equal(log.meas[:steps], np.repeat(log.truth[:1], steps, axis=0))
    assert not np.array_equal(log.meas, log.truth)


def test_delay_ring_buffer_on_its_own():
    """delay_odom with D = 3 delivers input k - 3 (input 0 for k < 3); D = 0 passes through."""
    for d in (0, 1, 3):
        buf = sensors.delay_buffer(d)
        got = []
        o = np.zeros(N_ODOM)
        for k in range(10):
            sensors.delay_odom(buf, k, np.full(N_ODOM, float(k)), o)
            assert np.all(o == o[0])
            got.append(o[0])
        assert got == [float(max(k - d, 0)) for k in range(10)]


def test_sensor_config_rejects_bad_values():
    """Negative noise or delay is refused with the key in the message."""
    with pytest.raises(ValueError, match='pos_std'):
        sensors.noise_std({'pos_std': -1.0})
    with pytest.raises(ValueError, match='odom_delay'):
        sensors.delay_steps(-0.01, 0.001)


def test_metrics_use_the_true_state_not_the_noisy_one():
    """With odometry noise, from_log measures IAE on the truth: equal to the metrics of the
    same log with meas replaced by truth, and different from those on meas."""
    scn, log = _run('circle', duration=2.0, odom_noise=NOISE)
    m_truth = _metrics(scn, log)
    log.truth, true = None, log.truth
    m_meas = _metrics(scn, log)
    log.meas = true
    m_again = _metrics(scn, log)
    assert m_truth['iae'] == m_again['iae']
    assert m_truth['iae']['x'] != m_meas['iae']['x']


def test_rotor_tv_of_a_sample_rate_square_wave():
    """rotor_tv of omega alternating by 2a each step is 2a / (omega_max dt)."""
    n, dt, a = 10000, 0.001, 50.0
    t = np.arange(n) * dt
    w = np.tile((1000.0 + a * (-1.0) ** np.arange(n))[:, None], (1, 4))
    mean, each = metrics.rotor_tv(t, w, dt, 4000.0, t0=0.0)
    assert mean == pytest.approx(2 * a / (4000.0 * dt), rel=1e-3)
    assert each == pytest.approx([mean] * 4)


# -- graph = in-process, through the CLI -------------------------------------------------------

def test_suite_graph_and_in_process_agree_on_one_short_run(tmp_path):
    """Given quad_bringup --suite paper --only compare_smc --duration 1.5, run once through
    the ROS graph and once --in-process, then every metric agrees to 1e-6 relative and the
    report names the run. (Own ROS domain, test/domains.py, so that no other graph can answer
    our plant.)"""
    import domains
    domain = str(domains.take())
    out = {}
    for mode in ('graph', 'in-process'):
        d = tmp_path / mode
        cmd = [sys.executable, '-m', 'quad_bsmc.apps.bringup', '--suite', 'paper', '--only',
               'compare_smc', '--duration', '1.5', '--out', str(d), '--bag-dir',
               str(tmp_path / 'bags'), '--no-figures', '--quiet', '--domain-id', domain]
        if mode == 'in-process':
            cmd.append('--in-process')
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                             env=dict(os.environ))
        assert res.returncode == 0, res.stderr[-2000:]
        doc = json.loads((d / 'results.json').read_text())
        assert [r['label'] for r in doc['runs']] == ['compare_smc']
        assert doc['runs'][0]['mode'] == mode
        assert 'compare_smc' in (d / 'README.md').read_text()
        out[mode] = doc['runs'][0]['metrics']
    assert out['graph']['duration_s'] == pytest.approx(1.5)
    assert metrics.max_rel_diff(out['graph'], out['in-process']) <= 1e-6
    assert out['graph']['iae']['total'] == pytest.approx(out['in-process']['iae']['total'],
                                                        rel=1e-6)


def test_suite_json_is_strict_and_the_figures_are_the_plots_set(tmp_path):
    """Given --suite paper --only compare_smc,helix --duration 1.5 --in-process --json, the
    printed results.json is strict JSON (the chattering index of a run shorter than its 5 s
    window is null, not NaN); step metrics follow metrics.step_axes (circle z, helix none);
    each run has the figures of quad_bsmc.plots, linked from the report."""
    from quad_bsmc import plots

    def refuse(name):
        raise AssertionError(f'{name} is not JSON')
    d = tmp_path / 'out'
    res = subprocess.run([sys.executable, '-m', 'quad_bsmc.apps.bringup', '--suite', 'paper',
                          '--only', 'compare_smc,helix', '--duration', '1.5', '--in-process',
                          '--out', str(d), '--json'], capture_output=True, text=True,
                         timeout=300, env=dict(os.environ))
    assert res.returncode == 0, res.stderr[-2000:]
    doc = json.loads(res.stdout[res.stdout.index('{'):], parse_constant=refuse)
    assert json.loads((d / 'results.json').read_text(), parse_constant=refuse) == doc
    runs = {r['label']: r['metrics'] for r in doc['runs']}
    assert set(runs) == {'compare_smc', 'helix'}
    assert runs['compare_smc']['chattering_index'] is None
    assert runs['compare_smc']['duration_s'] == pytest.approx(1.5)
    assert set(runs['compare_smc']['step']) == {'z'} and 'step' not in runs['helix']
    pngs = {p.name for p in (d / 'figures').glob('*.png')}
    readme = (d / 'README.md').read_text()
    for label in runs:
        for name in plots.FIGURES:
            assert f'{label}_{name}.png' in pngs
            assert f'[{name}](figures/{label}_{name}.png)' in readme
    assert {'compare_inputs.png', 'compare_paths.png'} <= pngs


def test_in_process_without_suite_is_bad_usage():
    """--in-process alone, or --suite with --law, exits 2 with one line."""
    for extra in (['--in-process'], ['--suite', 'paper', '--law', 'smc']):
        res = subprocess.run([sys.executable, '-m', 'quad_bsmc.apps.bringup', *extra],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 2
        assert len(res.stderr.strip().splitlines()) == 1 and 'Traceback' not in res.stderr
