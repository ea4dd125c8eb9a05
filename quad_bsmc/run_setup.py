"""
One run set up for the graph: a scenario and the controller's parameters turned into every
node's parameters (plant_sim, bsmc_controller, trajectory_generator), as quad_bringup and the
suite's graph runs give them to quad_sim.graph.run_graph.
"""

from quad_bsmc.controllers import check_consistency, CONTROLLER_SPECS, default_params
from quad_sim.config import ConfigError, defaults, PLANT_SPECS, validate, VEHICLE_SPECS
from quad_sim.model import MAX_MASS_CHANGES

WAIT_SUBSCRIBERS = 2  # odom subscribers plant_sim waits for: the controller and the recorder


def run_of(scn, params):
    """Return what run_info.yaml records of a run (quad_sim.graph.run_graph's run)."""
    return {'scenario': scn.name, 'law': params['bsmc_controller']['law'],
            'mass': scn.mass, 'wind_scale': scn.wind_scale, 'duration': scn.duration,
            'mass_changes': [list(c) for c in scn.mass_changes]}


def node_params(scn, overrides=None, source='', law=None, lockstep=True, realtime_factor=1.0,
                command_timeout=5.0):
    """
    Return node name -> flat parameters of a run of scenario scn.

    :param overrides: controller parameters over the defaults (a --params-file's), checked
    :param source: where the overrides come from (named in errors)
    :param law: the law to fly whatever the overrides say (quad_bringup --law)
    :param lockstep: lockstep (True) or real time
    :param realtime_factor: real time: simulated seconds per wall second
    :param command_timeout: lockstep: wall seconds without a command before the run stops
    :raises ConfigError: one line naming the source, the key and the problem
    """
    veh = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
    veh['vehicle.mass'] = scn.mass
    veh['vehicle.tau_m'] = scn.tau_m
    plant = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
    ctrl = default_params()
    ctrl.update(veh)
    ctrl['law'] = scn.law
    if overrides:
        ctrl.update(validate(CONTROLLER_SPECS, overrides, source or 'controller overrides',
                             require_all=False))
        if law:
            ctrl['law'] = law
    ctrl = validate(CONTROLLER_SPECS, ctrl, 'controller parameters')
    why = check_consistency(ctrl)
    if why:
        raise ConfigError(f'controller parameters: {why}')
    scn.trajectory_arrays()
    scn.wind_arrays()
    wm = scn.wind_model
    plant_run = dict(veh, **plant)
    plant_run.update({
        'duration': scn.duration, 'lockstep': lockstep, 'realtime_factor': realtime_factor,
        'command_timeout': command_timeout, 'wait_subscribers': WAIT_SUBSCRIBERS,
        'wind.scale': scn.wind_scale, 'odom_delay': scn.odom_delay,
    })
    for k, v in scn.odom_noise.items():
        plant_run['odom_noise.' + k] = int(v) if k == 'seed' else float(v)
    pad = [(0.0, 0.0)] * (MAX_MASS_CHANGES - len(scn.mass_changes))
    plant_run['mass_changes.count'] = len(scn.mass_changes)
    plant_run['mass_changes.times'] = [t for t, _ in list(scn.mass_changes) + pad]
    plant_run['mass_changes.masses'] = [m for _, m in list(scn.mass_changes) + pad]
    for k in ('amplitude', 'frequency', 'phase', 'gust_width', 'gust_x', 'gust_y', 'gust_z'):
        plant_run['wind.' + k] = wm[k]
    traj = {'trajectory.kind': scn.kind, 'duration': scn.duration,
            'plant.dt': plant['plant.dt']}
    for k, v in scn.shape.items():
        traj['trajectory.' + k] = v
    ctrl_run = dict(ctrl)
    ctrl_run['plant.dt'] = plant['plant.dt']
    return {'plant_sim': plant_run, 'bsmc_controller': ctrl_run,
            'trajectory_generator': traj}
