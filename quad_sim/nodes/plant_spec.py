"""
plant_sim's interface without ROS: its parameter specs and defaults, its topics and its
--help text (quad_sim.cli.node_help). The node (quad_sim.nodes.plant) declares exactly these;
quad_sim.nodes.launch answers --help from here without importing rclpy.
"""

from quad_sim.cli import EXIT_DIVERGED, EXIT_OK, EXIT_SILENT, EXIT_USAGE, node_help, Topic
from quad_sim.config import (config_path, defaults, load_yaml, ParamSpec, PLANT_SPECS,
                             VEHICLE_SPECS)
from quad_sim.model import MASS_RANGE, MAX_MASS_CHANGES
from quad_sim.readiness import READY_SUB

NODE_NAME = 'plant_sim'
MATCH_TIMEOUT = 10.0  # [s] default match_timeout: the plant started by hand, its peers running
RUN_SPECS = (
    ParamSpec('duration', 'float', 'simulated time to run, 0 = until stopped', 's', 0.0, 1e7),
    ParamSpec('lockstep', 'bool', 'wait for the rotor command of every step'),
    ParamSpec('realtime_factor', 'float', 'pace of the real-time mode (1 = wall clock)', '-',
              0.01, 100.0),
    ParamSpec('command_timeout', 'float', 'lockstep: wall time to wait for a command', 's',
              0.01, 3600.0),
    ParamSpec('match_timeout', 'float', 'wall time for the graph to match before step 0 '
              '(quad_bringup: its own start-up timeout)', 's', 0.1, 3600.0),
    ParamSpec('failsafe_stale', 'float', 'real-time: a rotor_cmd older than this is not applied',
              's', 0.0, 60.0),
    ParamSpec('failsafe_grace', 'float', 'real-time: hover thrust until this long after the '
              'last rotor_cmd, then descend', 's', 0.0, 60.0),
    ParamSpec('failsafe_thrust', 'float', 'real-time: thrust after the grace, x m g', '-',
              0.0, 1.0),
    ParamSpec('wait_subscribers', 'int', 'odom subscribers to wait for before step 0', '-',
              0, 100),
    ParamSpec('wind.scale', 'float', 'wind magnitude factor, 0 = calm', '-', 0.0, 10.0),
    ParamSpec('wind.amplitude', 'floats', 'wind amplitudes x, y, z', 'm/s^2', 0.0, 100.0, size=3),
    ParamSpec('wind.frequency', 'floats', 'wind frequencies x, y, z', 'Hz', 0.0, 100.0, size=3),
    ParamSpec('wind.phase', 'floats', 'wind phases x, y, z', 'rad', -10.0, 10.0, size=3),
    ParamSpec('wind.gust_width', 'float', 'gust edge width', 's', 1e-3, 100.0),
    ParamSpec('wind.gust_x', 'floats', 'x gust +start, +end, -start, -end', 's', 0.0, 1e7,
              size=4),
    ParamSpec('wind.gust_y', 'floats', 'y gust +start, +end, -start, -end', 's', 0.0, 1e7,
              size=4),
    ParamSpec('wind.gust_z', 'floats', 'z gust +start, +end, -start, -end', 's', 0.0, 1e7,
              size=4),
    ParamSpec('odom_noise.pos_std', 'float', 'odometry position noise std dev (world ENU)', 'm',
              0.0, 100.0),
    ParamSpec('odom_noise.att_std', 'float', 'odometry Euler-angle noise std dev', 'rad',
              0.0, 3.2),
    ParamSpec('odom_noise.vel_std', 'float', 'odometry velocity noise std dev (world ENU)',
              'm/s', 0.0, 100.0),
    ParamSpec('odom_noise.rate_std', 'float', 'odometry body-rate noise std dev (body FLU)',
              'rad/s', 0.0, 100.0),
    ParamSpec('odom_noise.seed', 'int', 'seed of the odometry noise generator', '-', 0,
              2**31 - 1),
    ParamSpec('odom_delay', 'float', 'transport delay of odom (rounded to whole steps)', 's',
              0.0, 1.0),
    ParamSpec('mass_changes.count', 'int', 'scheduled payload changes in use', '-', 0,
              MAX_MASS_CHANGES),
    ParamSpec('mass_changes.times', 'floats', 'times of the payload changes (increasing)', 's',
              0.0, 1e7, size=MAX_MASS_CHANGES),
    ParamSpec('mass_changes.masses', 'floats', 'mass from each change on (unused entries: '
              'any value)', 'kg', 0.0, MASS_RANGE[1], size=MAX_MASS_CHANGES),
)
RUN_DEFAULTS = {'duration': 0.0, 'lockstep': True, 'realtime_factor': 1.0,
                'command_timeout': 5.0, 'match_timeout': MATCH_TIMEOUT, 'failsafe_stale': 0.05,
                'failsafe_grace': 0.5, 'failsafe_thrust': 0.9,
                'wait_subscribers': 1, 'odom_noise.pos_std': 0.0, 'odom_noise.att_std': 0.0,
                'odom_noise.vel_std': 0.0, 'odom_noise.rate_std': 0.0, 'odom_noise.seed': 1,
                'odom_delay': 0.0, 'mass_changes.count': 0,
                'mass_changes.times': [0.0] * MAX_MASS_CHANGES,
                'mass_changes.masses': [0.0] * MAX_MASS_CHANGES}
LIVE = ('vehicle.mass',)   # the parameters that may change during a run
PLANT_NODE_SPECS = VEHICLE_SPECS + PLANT_SPECS + RUN_SPECS


def plant_defaults():
    """Return the default parameters of plant_sim from config/."""
    vals = defaults(VEHICLE_SPECS + PLANT_SPECS, ('vehicle.yaml',), (NODE_NAME,))
    vals.update(RUN_DEFAULTS)
    wm = load_yaml(config_path('scenarios.yaml')).get('wind_model', {})
    vals['wind.scale'] = 0.0
    for key in ('amplitude', 'frequency', 'phase', 'gust_width', 'gust_x', 'gust_y', 'gust_z'):
        vals['wind.' + key] = wm.get(key)
    return vals


TOPICS = (
    Topic('odom', 'nav_msgs/msg/Odometry', 'DATA', 'publishes',
          'state of step k: pose [m; world ENU], twist [m/s, rad/s; body FLU]'),
    Topic('ground_truth', 'nav_msgs/msg/Odometry', 'DATA', 'publishes',
          'true state, only with odom_noise or odom_delay on'),
    Topic('rotor_speeds', 'sensor_msgs/msg/JointState', 'DATA', 'publishes',
          'applied rotor speeds [rad/s], effort b w^2 [N m]'),
    Topic('disturbance', 'geometry_msgs/msg/AccelStamped', 'DATA', 'publishes',
          'wind [m/s^2; world]'),
    Topic('/clock', 'rosgraph_msgs/msg/Clock', 'DATA', 'publishes', 'simulation time t_k'),
    Topic('rotor_cmd', 'sensor_msgs/msg/JointState', 'DATA', 'subscribes',
          'commanded rotor speeds [rad/s], stamped with the state they answer'),
    READY_SUB,
)
SUMMARY = """\
The quadrotor plant. Lockstep (default): publish the state of step k, wait for the rotor_cmd
stamped t_k (at most command_timeout), integrate to k+1. Real time (lockstep:=false): paced by
the wall clock, the latest fresh command applied, failsafe thrust when commands stop."""
EXITS = (f'{EXIT_OK} done or stopped, {EXIT_USAGE} bad parameters, {EXIT_SILENT} a peer went '
         f'silent (lockstep timeout, or no peers within the discovery timeout), '
         f'{EXIT_DIVERGED} diverged')


def help_text():
    """Return plant_sim --help."""
    return node_help(NODE_NAME, SUMMARY, TOPICS, PLANT_NODE_SPECS, plant_defaults(),
                     [s.name for s in PLANT_NODE_SPECS if s.name not in LIVE], EXITS)
