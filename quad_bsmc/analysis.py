"""
Bag analysis: the per-step Record (quad_bsmc.record) and metrics of a recorded bag (no rclpy
needed).

Steps are aligned on the odometry stamps; every other topic is matched by stamp. The same
Record type and the same quad_bsmc.metrics serve bags and in-process runs.
"""

import os

import numpy as np

from quad_bsmc import control_core as cc
from quad_bsmc import metrics
from quad_bsmc.record import Record
from quad_sim import cdr
from quad_sim.bag import BagReader
from quad_sim.config import (defaults, load_param_file, validate, VEHICLE_SPECS)
from quad_sim.frames import odom_to_state, quat_to_euler
from quad_sim import yaml_io

RUN_PARAMS = 'run_params.yaml'
RUN_INFO = 'run_info.yaml'


def _decoder():
    """Return a function (type name, bytes) -> message, using rclpy if it is there."""
    try:
        from rclpy.serialization import deserialize_message
        from rosidl_runtime_py.utilities import get_message
    except ImportError:
        get_message = None
    if get_message is not None:
        cache = {}

        def dec(mtype, data):
            cls = cache.get(mtype)
            if cls is None:
                cls = cache[mtype] = get_message(mtype)
            return deserialize_message(data, cls)
        return dec
    return None


def _param_value(v):
    """Return the Python value of a decoded rcl_interfaces/ParameterValue."""
    fields = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
              5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
              8: 'double_array_value', 9: 'string_array_value'}
    name = fields.get(int(v.type))
    if name is None:
        return None
    val = getattr(v, name)
    if isinstance(val, (str, bool, int, float)):
        return val
    return [x for x in val]


def _vehicle_of(bag_dir):
    """Return (vehicle parameters, where they came from)."""
    path = os.path.join(bag_dir, RUN_PARAMS) if bag_dir else None
    if path and os.path.isfile(path):
        flat = load_param_file(path, ('plant_sim',))
        names = {s.name for s in VEHICLE_SPECS}
        return (validate(VEHICLE_SPECS, {k: v for k, v in flat.items() if k in names}, path),
                path)
    return defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',)), ''


def _info_of(bag_dir):
    path = os.path.join(bag_dir, RUN_INFO) if bag_dir else None
    if path and os.path.isfile(path):
        with open(path, encoding='utf-8') as f:
            return yaml_io.parse(f) or {}
    return {}


class _Steps:
    """Per-stamp values collected from the messages of a bag."""

    def __init__(self):
        self.odom, self.att, self.speeds, self.state, self.refs = {}, {}, {}, {}, {}
        self.truth = {}
        self.events = []

    def add(self, kind, value):
        """Store what quad_sim.cdr read from one message of a topic kind (_TYPES)."""
        if kind in ('odom', 'ground_truth'):
            t, o = value
            m = np.empty(12)
            odom_to_state(o, m)
            (self.odom if kind == 'odom' else self.truth)[t] = m
        elif kind == 'rotor_speeds':
            t, v = value
            self.speeds[t] = v
        elif kind == 'controller_state':
            if len(value):
                self.state[int(round(value[0] * 1e9))] = value[1:]
        elif kind == 'attitude_reference':
            t, x, y, _ = value
            self.att[t] = (x, y)
        elif kind == 'reference':
            t0, points = value
            points = [p for p in points if p[1] is not None]   # no transform: no point
            for p, r in zip(points, cdr.reference_array(points)):
                self.refs[t0 + p[0]] = r


# the topics analysed (by their last name) and the type each has in our bags
_TYPES = {
    'odom': 'nav_msgs/msg/Odometry',
    'ground_truth': 'nav_msgs/msg/Odometry',
    'attitude_reference': 'geometry_msgs/msg/Vector3Stamped',
    'rotor_speeds': 'sensor_msgs/msg/JointState',
    'controller_state': 'std_msgs/msg/Float64MultiArray',
    'reference': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
}
_EVENTS = 'parameter_events'


def _collect_fast(reader, topics, steps, tick):
    """Fill steps from the raw CDR bytes (quad_sim.cdr); raise cdr.CdrError if not."""
    kinds = {}
    for t in topics:
        name = t.rsplit('/', 1)[-1]
        if name != _EVENTS and _TYPES.get(name) != reader.topics[t]:
            raise cdr.CdrError(f'{t} has type {reader.topics[t]}')
        kinds[t] = name
    events = [t for t, k in kinds.items() if k == _EVENTS]
    data_topics = [t for t in topics if t not in events]
    for i, (topic, _, data) in enumerate(reader.messages(data_topics)):
        tick(i)
        kind = kinds[topic]
        steps.add(kind, cdr.BY_TYPE[_TYPES[kind]][0](data))
    if events:
        for _, log_ns, msg in reader.decode(events):
            _add_events(steps, log_ns, msg)


def _add_events(steps, log_ns, msg):
    # at its log time, the simulation time the recorder received it (quad_sim.log_time): the
    # event's own stamp is the publishing node's clock, wall time for a tool without sim time
    ts = log_ns * 1e-9
    for p in msg.changed_parameters:
        steps.events.append((ts, msg.node, p.name, _param_value(p.value)))


def _collect_generic(reader, topics, steps, tick):
    """Fill steps from fully decoded messages (rclpy if there, else mcap_ros2), read by the
    same quad_sim.cdr conversions (their *_msg twins)."""
    dec = _decoder()
    if dec is not None:
        items = ((tp, tns, dec(reader.topics[tp], data))
                 for tp, tns, data in reader.messages(topics))
    else:
        items = reader.decode(topics)
    for i, (topic, log_ns, msg) in enumerate(items):
        tick(i)
        name = topic.rsplit('/', 1)[-1]
        if name == _EVENTS:
            _add_events(steps, log_ns, msg)
        elif name in _TYPES:
            steps.add(name, cdr.BY_TYPE[_TYPES[name]][1](msg))


def load_run(bag, progress=None, decode_progress=None):
    """
    Read a bag into a quad_bsmc.record.Record.

    The messages are read straight from their CDR bytes (quad_sim.cdr); a bag in
    another form (other types or encoding) is decoded in full instead, with the same result.
    Parameter changes (changed_parameters of /parameter_events, at their log time: the
    simulation time the recorder received them) become Record.param_events, a list of
    (t [s], node, parameter name, new value).

    :param bag: bag directory or .mcap file
    :param progress: callable(bytes_done, bytes_total) while the bag is scanned
    :param decode_progress: callable(messages_done, messages_total) while it is decoded
    :raises quad_sim.bag.BagError: unreadable bag; ValueError: no odometry in it
    """
    reader = BagReader(bag, recover=True, progress=progress)
    bag_dir = bag if os.path.isdir(bag) else None
    want = {'/odom', '/ground_truth', '/attitude_reference', '/rotor_speeds',
            '/controller_state', '/reference', '/parameter_events'}
    topics = [t for t in reader.topics if t in want or t.rsplit('/', 1)[-1] in
              {w[1:] for w in want}]
    n_total = sum(reader.counts.get(t, 0) for t in topics)

    def tick(i):
        if decode_progress is not None and i % 2000 == 0:
            decode_progress(i, n_total)
    steps = _Steps()
    try:
        _collect_fast(reader, topics, steps, tick)
    except cdr.CdrError:
        steps = _Steps()
        _collect_generic(reader, topics, steps, tick)
    if decode_progress is not None:
        decode_progress(n_total, n_total)
    odom, att, speeds, state, refs = (steps.odom, steps.att, steps.speeds, steps.state,
                                      steps.refs)
    if not odom:
        raise ValueError(f'{bag}: no odometry messages')
    # a controller of one's own (quad_bringup --controller-cmd) may publish only rotor_cmd:
    # without attitude_reference or controller_state, what needs them is not available
    missing = tuple(name for name, got in (('attitude_reference', att),
                                           ('controller_state', state)) if not got)
    keys = sorted(k for k in odom if k in speeds and k in refs and (not att or k in att)
                  and (not steps.truth or k in steps.truth))
    if not keys:
        raise ValueError(f'{bag}: no step has odometry, reference and rotor_speeds (and '
                         'attitude_reference and ground_truth, if recorded) together')
    n = len(keys)
    dt_ns = keys[1] - keys[0] if n > 1 else 1_000_000
    warning = reader.warning
    unanswered = len(odom) - n
    if unanswered:
        # e.g. a controller killed mid-flight: the plant's last states got no answer
        late = sum(1 for k in odom if k > keys[-1])
        note = (f'{unanswered} odometry steps without the controller topics of the same stamp '
                f'are not analysed ({late} after t = {keys[-1] * 1e-9:.3f} s)')
        warning = f'{warning}; {note}' if warning else note
    out = np.array([state.get(k, np.full(cc.N_OUT, np.nan)) for k in keys])
    vehicle, vehicle_source = _vehicle_of(bag_dir)
    info = _info_of(bag_dir)
    events = sorted(steps.events, key=lambda ev: ev[0])
    diverged = bool(info.get('diverged', False))
    return Record(
        t=np.array([k * 1e-9 for k in keys]),
        meas=np.array([odom[k] for k in keys]),
        ref=np.array([refs[k] for k in keys]),
        att_ref=np.array([att[k] for k in keys]) if att else np.full((n, 2), np.nan),
        out=out,
        rotor_speeds=np.array([speeds[k] for k in keys]),
        dt=dt_ns * 1e-9, vehicle=vehicle,
        truth=np.array([steps.truth[k] for k in keys]) if steps.truth else None,
        diverged=diverged, diverged_at=info.get('diverged_at') if diverged else None,
        info=info, warning=warning, param_events=events, vehicle_source=vehicle_source,
        missing=missing)


def load_kernels():
    """
    Load the numba kernels of the analysis. The first kernel called in a process pays
    numba's own set-up with its cache read (0.7-0.8 s here, then bag_metrics of a 1 s run
    took 0.13-0.21 s instead of 1.0-1.8 s): quad_bringup pays it while the run flies.
    """
    quat_to_euler(1.0, 0.0, 0.0, 0.0, np.empty(3))


def bag_metrics(bag):
    """Return the metrics dict of a bag (quad_bsmc.metrics.from_log of load_run(bag))."""
    return metrics.from_log(load_run(bag))


def failsafe_of(info):
    """
    Return {'failsafe_events': [{'t' [s], 'phase'}], 'stale_commands': int} of a run's
    run_info.yaml dict (quad_sim.failsafe.failsafe_of), each None where it is not recorded (a
    bag without run_info.yaml, a plant killed before its last line).
    """
    return {'failsafe_events': info.get('failsafe_events'),
            'stale_commands': info.get('stale_commands')}
