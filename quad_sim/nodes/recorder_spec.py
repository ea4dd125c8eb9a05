"""
bag_recorder's interface without ROS: its parameter specs and defaults, the topics it records
(with the rule that gives each its log time, quad_sim.log_time) and its --help text
(quad_sim.cli.node_help); the node (quad_sim.nodes.recorder) declares and subscribes these.
"""

from quad_sim.cli import EXIT_FAIL, EXIT_OK, EXIT_USAGE, node_help, Topic
from quad_sim.readiness import READY_PUB
from quad_sim.config import ParamSpec

NODE_NAME = 'bag_recorder'
REC_SPECS = (
    ParamSpec('bag_path', 'str', 'bag directory to create (must not exist or be empty); '
              'required'),
    ParamSpec('compression', 'str', 'MCAP chunk compression', choices=('zstd', 'lz4', 'none')),
    ParamSpec('drain_time', 'float', 'on stop, wait this long for late messages', 's', 0.0,
              60.0),
    ParamSpec('drain_max', 'float', 'on stop, take late messages for at most this long', 's',
              0.0, 3600.0),
    ParamSpec('relay_nodes', 'str', "comma-separated nodes (in the recorder's namespace) whose "
              "parameter services quad_param's relay (quad_sim.param_relay) matches at start, "
              'before the flight; another node is matched at its first call'),
)
REC_DEFAULTS = {'bag_path': '', 'compression': 'zstd', 'drain_time': 0.5, 'drain_max': 10.0,
                'relay_nodes': 'plant_sim,bsmc_controller,trajectory_generator'}
# how a topic's log time is chosen (quad_sim.log_time): at its simulation-time stamp (the
# first builtin_interfaces/Time of the message, or controller_state's stamp_s), /clock (which
# also advances the recorder's clock), or at receipt (the latest /clock)
STAMP, STATE_STAMP, CLOCK, RECEIPT = 'stamp', 'state_stamp', 'clock', 'receipt'
# topic (relative names resolve in the node's namespace), type, QoS, log time rule
_RULES = (
    ('odom', 'nav_msgs/msg/Odometry', 'DATA', STAMP),
    ('ground_truth', 'nav_msgs/msg/Odometry', 'DATA', STAMP),
    ('reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory', 'LATCHED', STAMP),
    ('reference_path', 'nav_msgs/msg/Path', 'LATCHED', STAMP),
    ('rotor_cmd', 'sensor_msgs/msg/JointState', 'DATA', STAMP),
    ('rotor_speeds', 'sensor_msgs/msg/JointState', 'DATA', STAMP),
    ('disturbance', 'geometry_msgs/msg/AccelStamped', 'DATA', STAMP),
    ('attitude_reference', 'geometry_msgs/msg/Vector3Stamped', 'DATA', STAMP),
    ('controller_state', 'std_msgs/msg/Float64MultiArray', 'DATA', STATE_STAMP),
    ('/clock', 'rosgraph_msgs/msg/Clock', 'DATA', CLOCK),
    ('/parameter_events', 'rcl_interfaces/msg/ParameterEvent', 'EVENTS', RECEIPT),
)
_AT = {STAMP: 'header.stamp', STATE_STAMP: 'data[0] (stamp_s)', CLOCK: 'its clock field',
       RECEIPT: 'the latest /clock'}
RECORDED = tuple(Topic(name, mtype, qos, 'subscribes', f'logged at {_AT[rule]}')
                 for name, mtype, qos, rule in _RULES)
LOG_TIME = {name: rule for name, _, _, rule in _RULES}
TOPICS = RECORDED + (READY_PUB,)   # what --help lists: the recorded topics and readiness
SUMMARY = """\
Records the package's topics to a rosbag2 bag directory (MCAP storage), every log time in
simulation time. SIGINT/SIGTERM: drain late messages (drain_time, at most drain_max), then
close the bag (summary, metadata.yaml). A killed recorder's bag is recovered up to its last
complete chunk. QoS EVENTS: reliable, keep-all, volatile."""
EXITS = (f'{EXIT_OK} bag closed, {EXIT_FAIL} a disk write or closing failed (bag left for '
         f'recovery), {EXIT_USAGE} bad parameters or the bag cannot be created')


def help_text():
    """Return bag_recorder --help."""
    return node_help(NODE_NAME, SUMMARY, TOPICS, REC_SPECS, REC_DEFAULTS,
                     [s.name for s in REC_SPECS], EXITS)
