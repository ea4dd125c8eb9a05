"""
bsmc_controller's interface without ROS: its parameter specs and defaults, its topics and its
--help text (quad_sim.cli.node_help, the generator the quad_sim nodes use); the node
(quad_bsmc.nodes.controller) declares exactly these.
"""

from quad_bsmc.controllers import CONTROLLER_NODE, CONTROLLER_SPECS, default_params
from quad_sim.cli import EXIT_OK, EXIT_USAGE, node_help, Topic
from quad_sim.config import defaults, PLANT_SPECS
from quad_sim.nodes.plant_spec import RUN_DEFAULTS, RUN_SPECS
from quad_sim.readiness import READY_PUB

# the plant's: plant.dt, the control period; lockstep and failsafe_stale, its mode and (real
# time) the age of a state whose answer it no longer applies
PLANT_SHARED = ('lockstep', 'failsafe_stale')
NODE_SPECS = CONTROLLER_SPECS + (PLANT_SPECS[1],) + tuple(s for s in RUN_SPECS
                                                          if s.name in PLANT_SHARED)
READ_ONLY = ('plant.dt',) + PLANT_SHARED
TOPICS = (
    Topic('rotor_cmd', 'sensor_msgs/msg/JointState', 'DATA', 'publishes',
          'rotor speeds [rad/s] in [0, omega_max], stamped with the state they answer'),
    Topic('attitude_reference', 'geometry_msgs/msg/Vector3Stamped', 'DATA', 'publishes',
          'desired roll, pitch (raw), reference yaw [rad]'),
    Topic('controller_state', 'std_msgs/msg/Float64MultiArray', 'DATA', 'publishes',
          'stamp_s, U1..U4, commands, angles, sliding variables, saturation (labels in '
          'layout.dim[0].label)'),
    Topic('odom', 'nav_msgs/msg/Odometry', 'DATA', 'subscribes',
          'the state to answer: pose [m; world ENU], twist [m/s, rad/s; body FLU]'),
    Topic('reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory', 'LATCHED', 'subscribes',
          'reference points, one per step (header.stamp + time_from_start)'),
    READY_PUB,
)
SUMMARY = """\
BSMC, SMC or BSC (parameter law): answers each odometry message with the rotor_cmd stamped
with the state's time, using the reference point of that same time; in real time
(lockstep:=false) states older than failsafe_stale behind the newest are not answered. A
parameter set is validated whole (rejected with a reason) and applied at the next step."""
EXITS = f'{EXIT_OK} stopped, {EXIT_USAGE} bad parameters'


def node_defaults():
    """Return the default parameters of bsmc_controller from config/."""
    vals = default_params()
    vals.update(defaults(PLANT_SPECS[1:2], ('vehicle.yaml',), (CONTROLLER_NODE,)))
    vals.update({k: RUN_DEFAULTS[k] for k in PLANT_SHARED})
    return vals


def help_text():
    """Return bsmc_controller --help."""
    return node_help(CONTROLLER_NODE, SUMMARY, TOPICS, NODE_SPECS, node_defaults(), READ_ONLY,
                     EXITS)
