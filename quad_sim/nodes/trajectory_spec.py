"""
trajectory_generator's interface without ROS: its parameter specs and defaults, its topics and
its --help text (quad_sim.cli.node_help); the node (quad_sim.nodes.trajectory) declares these.
"""

from quad_sim.cli import EXIT_OK, EXIT_USAGE, node_help, Topic
from quad_sim.config import config_path, defaults, ParamSpec, PLANT_SPECS
from quad_sim.readiness import READY_PUB
from quad_sim.scenarios import load_scenarios
from quad_sim.trajectories import SHAPES, TRAJ_KINDS

NODE_NAME = 'trajectory_generator'
SHAPE_NAMES = tuple(sorted(SHAPES))   # every kind's shape parameters (quad_sim.trajectories)
TRAJ_SPECS = (
    ParamSpec('trajectory.kind', 'str', 'reference kind', choices=tuple(TRAJ_KINDS)),
    ParamSpec('duration', 'float', 'length of the published path, 0 = 60 s', 's', 0.0, 1e7),
    ParamSpec('horizon', 'int', 'points per reference message', '-', 1, 100000),
    ParamSpec('path_period', 'float', 'spacing of reference_path poses', 's', 1e-3, 100.0),
) + tuple(ParamSpec(f'trajectory.{n}', 'float', f'shape parameter {n}', SHAPES[n].unit,
                    SHAPES[n].lo, SHAPES[n].hi) for n in SHAPE_NAMES) + (PLANT_SPECS[1],)
TOPICS = (
    Topic('reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory', 'LATCHED', 'publishes',
          'chunks of horizon points, one per step: position [m], yaw, their derivatives'),
    Topic('reference_path', 'nav_msgs/msg/Path', 'LATCHED', 'publishes',
          'the whole path, one pose every path_period [s]'),
    Topic('/clock', 'rosgraph_msgs/msg/Clock', 'DATA', 'subscribes',
          'simulation time: a chunk goes out when it passes the middle of the previous one'),
    READY_PUB,
)
SUMMARY = """\
Publishes the reference of docs/MODEL.md 5 ahead of simulation time: chunks of `horizon`
points (one per plant.dt step), each when /clock passes the middle of the previous chunk."""
EXITS = f'{EXIT_OK} stopped, {EXIT_USAGE} bad parameters'


def trajectory_defaults():
    """Return the defaults: the circle of config/scenarios.yaml."""
    _, data = load_scenarios(config_path('scenarios.yaml'))
    vals = {f'trajectory.{n}': 0.0 for n in SHAPE_NAMES}
    circle = data['trajectories']['circle']
    vals['trajectory.kind'] = circle['kind']
    for k, v in circle.items():
        if k != 'kind':
            vals[f'trajectory.{k}'] = float(v)
    vals.update({'duration': 0.0, 'horizon': 100, 'path_period': 0.05})
    vals.update(defaults(PLANT_SPECS[1:2], ('vehicle.yaml',), (NODE_NAME,)))
    return vals


def help_text():
    """Return trajectory_generator --help."""
    return node_help(NODE_NAME, SUMMARY, TOPICS, TRAJ_SPECS, trajectory_defaults(),
                     [s.name for s in TRAJ_SPECS], EXITS)
