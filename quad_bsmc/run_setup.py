"""
The one set-up of a run: a scenario applied to the vehicle and controller parameters
(scenario_vehicle, scenario_controller), then turned either into the kernels' arrays
(arrays(): closed_loop.run, the batch evaluator, the benchmarks) or into every node's
parameters (node_params(): plant_sim, bsmc_controller, trajectory_generator, as quad_bringup and
the suite's graph runs give them to quad_sim.graph.run_graph). What the scenario sets (mass,
tau_m, law, trajectory, wind, odometry sensor model) is applied here and nowhere else.
"""

from dataclasses import dataclass

import numpy as np

from quad_bsmc.controllers import check_consistency, Controller, CONTROLLER_SPECS, default_params
from quad_sim import model as qm
from quad_sim import sensors
from quad_sim.config import ConfigError, defaults, PLANT_SPECS, validate, VEHICLE_SPECS
from quad_sim.model import MAX_MASS_CHANGES
from quad_sim.trajectories import N_TRAJ_PARAMS

WAIT_SUBSCRIBERS = 2  # odom subscribers plant_sim waits for: the controller and the recorder


def scenario_vehicle(scn, vehicle):
    """Return a copy of the 'vehicle.*' parameters with the scenario's mass [kg] and motor
    time constant tau_m [s]."""
    veh = dict(vehicle)
    veh['vehicle.mass'] = scn.mass
    veh['vehicle.tau_m'] = scn.tau_m
    return veh


def scenario_controller(scn, ctrl_params, veh):
    """Return a copy of the controller parameters with the run's vehicle (scenario_vehicle())
    and the scenario's law."""
    cp = dict(ctrl_params)
    cp.update(veh)
    cp['law'] = scn.law
    return cp


@dataclass
class RunSetup:
    """
    The kernels' arrays of one in-process run (arrays()).

    :param p: packed vehicle constants (N_P,)
    :param c: packed controller constants (N_C,)
    :param g: the controller's gain array (laws.GAIN_SHAPE)
    :param law: control law name of the run
    :param kind: trajectory kind id
    :param tp: trajectory parameters (N_TRAJ_PARAMS,), zero padded
    :param wp: packed wind parameters (N_WIND,)
    :param n_steps: steps of the run
    :param dt: step [s]
    :param dt_ns: step [ns] (quad_sim.frames.step_time)
    :param substeps: RK4 substeps per step
    :param div_angle: divergence roll/pitch limit [rad]
    :param div_pos: divergence position limit [m]
    :param s0: initial extended state (N_EXT,)
    :param vehicle: the run's 'vehicle.*' parameters (scenario_vehicle())
    :param std: odometry noise standard deviations (12,), quad_sim.sensors.sensor_config
    :param n_delay: odometry transport delay [steps]
    :param seed: seed of the odometry noise generator
    """

    p: np.ndarray
    c: np.ndarray
    g: np.ndarray
    law: str
    kind: int
    tp: np.ndarray
    wp: np.ndarray
    n_steps: int
    dt: float
    dt_ns: int
    substeps: int
    div_angle: float
    div_pos: float
    s0: np.ndarray
    vehicle: dict
    std: np.ndarray
    n_delay: int
    seed: int

    @property
    def sensed(self):
        """True if the odometry is noisy or delayed (the batch evaluator has neither)."""
        return bool(sensors.noisy(self.std)) or self.n_delay > 0


def arrays(scn, vehicle, plant_opts, ctrl_params, x0=None, duration=None):
    """
    Return the RunSetup of scenario scn: its mass, scheduled mass changes, tau_m, law,
    trajectory, wind and odometry sensor model applied.

    :param vehicle: dict of 'vehicle.*' parameters
    :param plant_opts: dict of 'plant.*' parameters
    :param ctrl_params: dict of controller parameters (law and vehicle.* are overridden)
    :param x0: optional initial rigid-body state (12,)
    :param duration: simulated time [s] overriding the scenario's
    :raises ConfigError: invalid controller parameters
    :raises ValueError: an invalid sensor model (quad_sim.sensors.sensor_config)
    """
    veh = scenario_vehicle(scn, vehicle)
    vp = qm.VehicleParams(**{k.split('.', 1)[1]: v for k, v in veh.items()})
    dt = float(plant_opts['plant.dt'])
    substeps = int(plant_opts['plant.substeps'])
    ctrl = Controller(scenario_controller(scn, ctrl_params, veh), dt)
    kind, tp = scn.trajectory_arrays()
    tpad = np.zeros(N_TRAJ_PARAMS)
    tpad[:len(tp)] = tp
    std, n_delay, seed = sensors.sensor_config(scn.odom_noise, scn.odom_delay, dt)
    dur = scn.duration if duration is None else duration
    return RunSetup(p=vp.pack(plant_opts['plant.model'], plant_opts['plant.dt'] / substeps,
                              scn.mass_changes),
                    c=ctrl.c, g=ctrl.g, law=scn.law, kind=int(kind), tp=tpad,
                    wp=scn.wind_arrays(), n_steps=int(round(dur / dt)), dt=dt,
                    dt_ns=int(round(dt * 1e9)), substeps=substeps,
                    div_angle=float(plant_opts['plant.diverge_angle']),
                    div_pos=float(plant_opts['plant.diverge_position']),
                    s0=qm.initial_state(x0), vehicle=veh, std=std, n_delay=int(n_delay),
                    seed=seed)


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
    veh = scenario_vehicle(scn, defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',)))
    plant = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
    ctrl = scenario_controller(scn, default_params(), veh)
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
    ctrl_run['lockstep'] = lockstep
    return {'plant_sim': plant_run, 'bsmc_controller': ctrl_run,
            'trajectory_generator': traj}
