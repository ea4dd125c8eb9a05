"""
Payload changes of the plant (docs/MODEL.md 5.8): a scenario's scheduled mass changes
in-process, in the batch evaluator and through the graph (bit for bit the same), the two
scenarios of issue 11, refusal of bad schedules, and a live vehicle.mass on plant_sim (the
plant changes, the controller does not; out of range refused).
"""

import math

import numpy as np
import pytest

from recorded_run import fresh_domain, served_node

from quad_bsmc import batch, closed_loop
from quad_bsmc import control_core as cc
from quad_bsmc.controllers import default_params, gain_array
from quad_sim import model as qm
from quad_sim import param_services as param_cli
from quad_sim.config import ConfigError, defaults, PLANT_SPECS, VEHICLE_SPECS
from quad_sim.scenarios import get_scenario, load_scenarios

VEH = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
PLANT = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
PARAMS = default_params()
DT = PLANT['plant.dt']


def test_the_two_scenarios_of_issue_11():
    drop, pickup = get_scenario('payload_drop'), get_scenario('payload_pickup')
    assert (drop.kind, drop.duration, drop.mass, drop.mass_changes) == (
        'circle', 50.0, 12.0, ((20.0, 1.5),))
    assert (pickup.kind, pickup.duration, pickup.mass, pickup.mass_changes) == (
        'circle', 50.0, 1.5, ((20.0, 10.0),))


@pytest.mark.parametrize('changes, text', [
    ([{'t': 5.0, 'mass': 0.01}], 'outside'),
    ([{'t': 5.0, 'mass': 2.0}, {'t': 5.0, 'mass': 3.0}], 'times must increase'),
    ([{'t': -1.0, 'mass': 2.0}], '>= 0 s'),
    ([{'t': '.nan', 'mass': 2.0}], 'expected'),
    ([{'t': 1.0}], 'expected a list'),
    ([{'t': float(i + 1), 'mass': 2.0} for i in range(5)], 'at most 4'),
    ({'t': 1.0, 'mass': 2.0}, 'expected a list'),
])
def test_bad_schedules_are_refused_naming_the_scenario(tmp_path, changes, text):
    import yaml
    from quad_sim.config import config_path
    data = yaml.safe_load(open(config_path('scenarios.yaml'), encoding='utf-8'))
    data['scenarios']['bad'] = {'trajectory': 'circle', 'mass_changes': changes}
    path = tmp_path / 'scenarios.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=rf'scenarios\.bad\.mass_changes.*{text}'):
        load_scenarios(str(path))


def _hover(changes, duration=1.0):
    scn = get_scenario('setpoint').with_(duration=duration, mass=1.5, mass_changes=changes)
    return closed_loop.run(scn, VEH, PLANT, PARAMS)


def test_the_plant_mass_changes_at_the_scheduled_step_and_only_the_plant():
    """Before the change the run is bit for bit the unchanged one. Step k, the first at or
    after t = 0.5 s, starts from the same state with the same command in both runs, and the
    plant's force besides gravity (thrust, drag) is divided by the mass: m (a_z + g) is the
    same with 1.5 kg and with the new 3 kg (to 1e-4: drag and tilt inside the step differ a
    little), while the old mass would explain only half of it. The controller still uses its
    take-off mass."""
    base, log = _hover(()), _hover(((0.5, 3.0),))
    k = int(np.searchsorted(base.t, 0.5))
    assert base.t[k] == pytest.approx(0.5, abs=1e-12)
    assert np.array_equal(base.meas[:k + 1], log.meas[:k + 1])
    assert np.array_equal(base.out[k], log.out[k])
    assert not np.array_equal(base.meas[k + 1], log.meas[k + 1])
    grav = VEH['vehicle.g']
    f_base = 1.5 * ((base.truth[k + 1, 5] - base.truth[k, 5]) / DT + grav)
    f_new = 3.0 * ((log.truth[k + 1, 5] - log.truth[k, 5]) / DT + grav)
    assert f_new == pytest.approx(f_base, rel=1e-4)
    f_old = 1.5 * ((log.truth[k + 1, 5] - log.truth[k, 5]) / DT + grav)
    assert abs(f_old / f_base - 1.0) > 0.4
    assert np.all(log.out[:, cc.O_MHAT] == 1.5)


def test_batch_equals_closed_loop_with_a_mass_change():
    """The batch evaluator applies the schedule as closed_loop does: IAE sums bit for bit,
    and a second evaluation on the same setup (whose packed constants the core copies) gives
    the same again."""
    scn = get_scenario('payload_drop').with_(duration=1.5, mass_changes=((0.7, 1.5),),
                                             law='absmc')
    log = closed_loop.run(scn, VEH, PLANT, dict(PARAMS, ctrl_mass=False))
    su = batch.setup(scn, VEH, PLANT, dict(PARAMS, ctrl_mass=False))
    g = gain_array('absmc', PARAMS)
    p0 = su.p.copy()
    res = batch.simulate_one(g, su)
    e = np.abs(log.ref[:, :3] - log.meas[:, :3]).sum(axis=0) * log.dt
    assert np.array_equal(res[batch.R_IAE:batch.R_IAE + 3], e)
    assert np.array_equal(su.p, p0)
    again = batch.evaluate_setups(np.array([g, g]), su)
    assert np.array_equal(again.iae[0, :3], e) and np.array_equal(again.iae[1, :3], e)


def test_graph_applies_the_schedule_as_in_process(tmp_path):
    """plant_sim applies a scheduled change at the same step: the controller's odometry of
    the graph run equals that of the in-process run bit for bit, absmc's estimate included."""
    from quad_bsmc.analysis import load_run
    from quad_bsmc.run_setup import node_params, run_of
    from quad_sim.graph import run_graph
    scn = get_scenario('payload_pickup').with_(duration=0.8, mass_changes=((0.4, 4.0),),
                                               law='absmc')
    over = {'ctrl_mass': False}
    log = closed_loop.run(scn, VEH, PLANT, dict(PARAMS, **over))
    params = node_params(scn, over, 'test')
    assert params['plant_sim']['mass_changes.count'] == 1
    code, message, _ = run_graph(run_of(scn, params), params, str(tmp_path / 'run'),
                                 fresh_domain(), quiet=True)
    assert code == 0, message
    run = load_run(str(tmp_path / 'run'))
    assert run.meas.shape == log.meas.shape and (run.meas == log.meas).all()
    assert np.array_equal(run.out[:, cc.O_MHAT], log.out[:, cc.O_MHAT])
    assert log.out[-1, cc.O_MHAT] > 3.0


@pytest.fixture()
def plant_node():
    """A PlantNode and a ParamClient to its services, on one executor, private context."""
    from quad_sim.nodes.plant import PlantNode
    yield from served_node(PlantNode, '/plant_sim', 'setter')


def test_live_vehicle_mass_changes_the_plant_only(plant_node):
    """quad_param's set of vehicle.mass = 10 reaches the plant's packed constants (the next
    step integrates with it); out of range, non-finite, or another vehicle constant is
    refused with a reason and nothing changes."""
    node, client = plant_node
    assert node.p[qm.P_M] == VEH['vehicle.mass']
    ok, reason = client.set_atomically({'vehicle.mass': param_cli.to_value(10.0)})
    assert ok, reason
    assert node.p[qm.P_M] == 10.0 and node.get_parameter('vehicle.mass').value == 10.0
    for name, bad in (('vehicle.mass', 200.0), ('vehicle.mass', 0.0), ('vehicle.mass', math.nan),
                      ('vehicle.g', 9.0), ('plant.dt', 0.002)):
        p_before = node.p.copy()
        ok, reason = client.set_atomically({name: param_cli.to_value(bad)})
        assert not ok and reason, (name, bad)
        assert np.array_equal(node.p, p_before, equal_nan=True)
    assert node.get_parameter('vehicle.mass').value == 10.0
    # the next step falls as a 10 kg vehicle under 1.5 kg hover thrust
    w = np.full(4, qm.hover_speed(VEH['vehicle.mass'], VEH['vehicle.g'], VEH['vehicle.k_thrust']))
    node._d[:] = 0.0
    node.apply(w)
    assert node.s[5] == pytest.approx((1.5 / 10.0 - 1.0) * VEH["vehicle.g"] * DT, rel=1e-4)


def test_suite_items_may_replace_law_and_mass():
    """The suite beyond: an item's law: and mass: lists give one run per pair, labelled
    scenario@mass/law+params; every variant of issue 11 is there for every case."""
    from quad_bsmc.suite import beyond
    from quad_sim.scenarios import load_suite
    items = load_suite('beyond')
    labels = [i.label for i in items]
    assert len(labels) == len(set(labels))
    circle = [i for i in items if i.group == 'mass_circle']
    assert sorted({i.scenario.mass for i in circle}) == [0.5, 1.5, 3.0, 6.0, 10.0, 12.0, 15.0,
                                                          18.0]
    assert 'circle@3kg/absmc+ctrl_mass=false' in labels
    one = {i.label: i for i in items}['circle@3kg/absmc+ctrl_mass=false']
    assert (one.scenario.law, one.scenario.mass, one.params) == ('absmc', 3.0,
                                                                  {'ctrl_mass': False})

    class R:   # what beyond.variant reads of a result
        def __init__(self, it):
            self.scenario, self.params = it.scenario, it.params
    for group in beyond.GROUPS:
        cases = {}
        for it in items:
            if it.group == group:
                cases.setdefault((it.scenario.name, it.scenario.mass), set()).add(
                    beyond.variant(R(it)))
        assert cases and all(v == set(beyond.VARIANTS) for v in cases.values()), group


def test_beyond_measures_the_estimate_and_the_recovery_of_a_change():
    """mass_estimate.estimate on a payload_pickup shortened to 22 s with absmc (not told): the
    true mass steps at 20 s; the times it reports are the last times over the tolerances,
    recomputed here from the record."""
    from quad_bsmc import mass_estimate as me
    scn = get_scenario('payload_pickup').with_(duration=22.0, law='absmc')
    log = closed_loop.run(scn, VEH, PLANT, dict(PARAMS, ctrl_mass=False))
    e = me.estimate(log, scn)
    mt = me.true_mass(log.t, scn)
    assert mt[log.t < 20.0].max() == 1.5 and mt[log.t >= 20.0].min() == 10.0
    off = np.abs(log.out[:, cc.O_MHAT] / mt - 1.0) > me.EST_TOL
    assert e['t_est'] == pytest.approx(log.t[off & (log.t >= 20.0)][-1] - 20.0)
    assert 0.0 < e['t_est'] < 1.5 and e['t_change'] == 20.0
    err = np.linalg.norm(log.ref[:, :3] - log.truth[:, :3], axis=1)
    assert e['max_err_after'] == err[log.t >= 20.0].max()
    assert e['iae_xyz'] == pytest.approx(np.abs(log.ref[:, :3] - log.truth[:, :3]).sum() * DT)
    assert me.last_time_over(np.arange(5.0), np.array([1, 0, 1, 0, 0], bool), 1.0) == 1.0
    assert math.isnan(me.last_time_over(np.arange(3.0), np.array([0, 0, 1], bool), 0.0))
