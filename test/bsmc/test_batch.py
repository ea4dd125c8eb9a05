"""
Tests of quad_bsmc.batch against the reference single-vehicle loop.

Oracle: metrics.from_log(closed_loop.run(...)) (the logged run_loop plus the metrics
module) for IAE per axis, saturation fraction, largest rotor speed and the divergence step.
The batch must agree to 1e-9 relative (in fact it agrees to rounding: the step sequence is
the same, only the IAE sums are accumulated in another order).
"""

import numpy as np
import pytest

from quad_bsmc import batch, closed_loop, metrics
from quad_bsmc import control_core as cc
from quad_bsmc.controllers import default_params, gain_array, GAIN_NAMES
from quad_sim.config import defaults, PLANT_SPECS, VEHICLE_SPECS
from quad_sim.scenarios import get_scenario
from quad_sim.trajectories import TRAJ_PARAMS

VEH = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
PLANT = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
PARAMS = default_params()
CHANNELS = ('x', 'y', 'z', 'phi', 'theta', 'psi')
RTOL = 1e-9


def law_params(law, g):
    """Return the controller parameters with the gains of a law set from g (6, 4)."""
    p = dict(PARAMS)
    cols = {'bsmc': (0, 1, 2, 3), 'smc': (1, 2), 'bsc': (0, 1)}[law]
    for i, ch in enumerate(CHANNELS):
        for name, col in zip(GAIN_NAMES[law], cols):
            p[f'{law}.{ch}.{name}'] = float(g[i, col])
    return p


def reference(scenario, law, g):
    """Return (metrics dict, log) of closed_loop.run with the gains g of a law."""
    sc = scenario.with_(law=law)
    log = closed_loop.run(sc, VEH, PLANT, law_params(law, g))
    veh = dict(VEH)
    veh['vehicle.mass'] = sc.mass
    return metrics.from_log(log, veh), log


def check_equal(res, i, ref, log, n_steps):
    """Assert row i of a BatchResult equals the reference metrics."""
    want = np.array([ref['iae'][a] for a in metrics.AXES])
    assert np.allclose(res.iae[i], want, rtol=RTOL, atol=0.0)
    assert res.total_iae[i] == pytest.approx(ref['iae']['total'], rel=RTOL)
    assert res.saturation_fraction[i] == pytest.approx(ref['saturation_fraction'], rel=RTOL,
                                                       abs=1e-15)
    assert res.max_rotor_speed[i] == ref['max_rotor_speed']
    assert res.steps[i] == len(log.t)
    assert bool(res.diverged[i]) == (log.diverged_at is not None)
    assert res.n_steps[i] == n_steps


def gain_sets(law, n, seed):
    """Return n gain arrays of a law: the defaults, then random ones around them."""
    g0 = gain_array(law, PARAMS)
    rng = np.random.default_rng(seed)
    return np.array([g0] + [g0 * rng.uniform(0.5, 2.0, g0.shape) for _ in range(n - 1)])


@pytest.mark.parametrize('law', ['bsmc', 'smc', 'bsc'])
@pytest.mark.parametrize('scenario, duration', [('circle', 4.0), ('wind_1.0', 4.0),
                                                ('figure8', 2.0)])
def test_batch_equals_the_logged_reference_loop(law, scenario, duration):
    """Several gain sets of every law, calm and windy: batch metrics == from_log(run)."""
    sc = get_scenario(scenario).with_(duration=duration)
    gs = gain_sets(law, 3, seed=len(scenario))
    su = batch.setup(sc.with_(law=law), VEH, PLANT, PARAMS)
    res = batch.evaluate_setups(gs, su)
    for i, g in enumerate(gs):
        ref, log = reference(sc, law, g)
        check_equal(res, i, ref, log, su.n_steps)


def test_wind_scenario_really_has_wind():
    """The windy case of the test above is not calm (else it would test nothing new)."""
    su = batch.setup(get_scenario('wind_1.0'), VEH, PLANT, PARAMS)
    assert su.wp[0] == 1.0


def test_per_vehicle_mass_motor_lag_and_trajectory_in_one_batch():
    """Mixed scenarios (mass, tau_m, trajectory kind, wind) in one call, each == reference."""
    scs = [get_scenario('circle').with_(duration=3.0, mass=12.0),
           get_scenario('helix').with_(duration=3.0, tau_m=0.02),
           get_scenario('setpoint').with_(duration=3.0, wind_scale=0.5),
           get_scenario('figure8').with_(duration=2.5, mass=0.5)]
    gs = gain_sets('bsmc', 4, seed=7)
    sus = [batch.setup(sc, VEH, PLANT, PARAMS) for sc in scs]
    res = batch.evaluate_setups(gs, sus)
    for i, (sc, g) in enumerate(zip(scs, gs)):
        ref, log = reference(sc, 'bsmc', g)
        check_equal(res, i, ref, log, sus[i].n_steps)


def test_paper_plant_form_with_substeps():
    """The 'paper' plant with 4 RK4 substeps: batch == reference."""
    plant = dict(PLANT, **{'plant.model': 'paper', 'plant.substeps': 4})
    sc = get_scenario('circle').with_(duration=2.0)
    g = gain_sets('bsmc', 2, seed=3)
    su = batch.setup(sc, VEH, plant, PARAMS)
    res = batch.evaluate_setups(g, su)
    for i in range(2):
        log = closed_loop.run(sc, VEH, plant, law_params('bsmc', g[i]))
        check_equal(res, i, metrics.from_log(log, VEH), log, su.n_steps)


def diverging_gains():
    """Return valid gains (inside [0, 100]) that diverge at 0.5 kg in full wind."""
    return np.random.default_rng(0).uniform(0.0, 100.0, (300, 6, 4))[203]


def test_diverging_gain_set_is_flagged_at_the_reference_step():
    """The run stops where run_loop stops; J is the 1e6 penalty; a sane set is not flagged."""
    sc = get_scenario('wind_m0.5_1.0').with_(duration=10.0)
    g = np.array([diverging_gains(), gain_array('bsmc', PARAMS)])
    su = batch.setup(sc, VEH, PLANT, PARAMS)
    res = batch.evaluate_setups(g, su)
    assert list(res.diverged) == [True, False]
    ref, log = reference(sc, 'bsmc', g[0])
    assert log.diverged_at is not None
    check_equal(res, 0, ref, log, su.n_steps)
    assert res.objective()[0] == batch.DIVERGED_J
    assert res.objective()[1] < 1e3  # total IAE + 1e3 sat. fraction, no penalty


def test_unstable_gains_diverge_fast_and_stop_integrating():
    """Negative (positive-feedback) roll gains diverge within a second, as in run_loop."""
    sc = get_scenario('circle').with_(duration=5.0)
    su = batch.setup(sc, VEH, PLANT, PARAMS)
    g = gain_array('bsmc', PARAMS)
    g[3, :2] = -2.0
    res = batch.evaluate_setups(g[None], su)
    n = su.n_steps
    logs = [np.zeros(n), np.zeros((n, 12)), np.zeros((n, 12)),
            np.zeros((n, cc.N_OUT)), np.zeros((n, 4)), np.zeros((n, 6))]
    done = closed_loop.run_loop(su.p, su.dt, int(round(su.dt * 1e9)), su.substeps, su.c, g,
                                su.kind, su.tp[:len(TRAJ_PARAMS['circle'])], su.wp, n,
                                su.s0, su.div_angle, su.div_pos, *logs)
    assert res.steps[0] == done < 1000
    assert res.diverged[0]


def test_results_do_not_depend_on_the_thread_count():
    """One thread and two threads give bit-identical results."""
    sc = get_scenario('circle').with_(duration=1.0)
    su = batch.setup(sc, VEH, PLANT, PARAMS)
    gs = gain_sets('bsmc', 6, seed=11)
    a = batch.evaluate_setups(gs, su, threads=1)
    b = batch.evaluate_setups(gs, su, threads=2)
    assert np.array_equal(a.iae, b.iae) and np.array_equal(a.steps, b.steps)
    assert np.array_equal(a.max_rotor_speed, b.max_rotor_speed)


def test_single_vehicle_core_equals_the_batch_row():
    """simulate_one (the serial core loop) gives the same numbers as the batch."""
    su = batch.setup(get_scenario('circle').with_(duration=1.0), VEH, PLANT, PARAMS)
    g = gain_array('bsmc', PARAMS)
    row = batch.simulate_one(g, su)
    res = batch.evaluate_setups(g[None], su)
    assert np.array_equal(row[batch.R_IAE:batch.R_IAE + 6], res.iae[0])
    assert row[batch.R_DONE] == res.steps[0] == su.n_steps


def test_bad_shapes_and_unsupported_scenarios_are_rejected():
    """Gain arrays of the wrong shape, mismatched rows, and odometry noise raise ValueError."""
    su = batch.setup(get_scenario('circle').with_(duration=0.01), VEH, PLANT, PARAMS)
    with pytest.raises(ValueError, match='gains'):
        batch.evaluate_batch(np.zeros((2, 5, 4)), su.p, su.c, su.kind, su.tp, su.wp, 10,
                             su.dt)
    with pytest.raises(ValueError, match='shape'):
        batch.evaluate_batch(np.zeros((2, 6, 4)), np.zeros((3, su.p.size)), su.c, su.kind,
                             su.tp, su.wp, 10, su.dt)
    noisy = get_scenario('circle').with_(odom_noise={'pos_std': 0.01, 'seed': 1})
    with pytest.raises(ValueError, match='noise'):
        batch.setup(noisy, VEH, PLANT, PARAMS)
