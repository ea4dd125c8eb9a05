"""
Shared ROS 2 plumbing of the nodes: QoS, parameter declaration from ParamSpecs, stamps,
serialized templates of the outgoing messages, and the main() of a node process (run_node).

Of quad_sim, only this module, messages, the nodes and the ROS-facing front ends import rclpy.
"""

import math
import os
import struct
import sys
import time

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from quad_sim.cli import EXIT_USAGE, PARAMS_GATE_ENV, PARAMS_GATE_LINE, ready_line

# Lockstep data: reliable and keep-all, so no message the recorder needs is overwritten.
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def recent_qos(depth):
    """
    Return reliable, volatile QoS that keeps the newest depth messages: a real-time reader of
    a DATA_QOS writer that takes every message while it keeps up, and after a stall only the
    ones still worth an answer (the writer stays keep-all: the recorder gets every one).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


# Reference chunks and the path: late joiners (controller, recorder) still get them.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
ROTOR_NAMES = ['rotor_1', 'rotor_2', 'rotor_3', 'rotor_4']
# [s] wall time an idle node's spin waits before it looks at its StopFlag again: a signal's
# handler runs only when the spin returns to Python, so this is how late a stop begins
# (0.1 s made the graph's stop wait up to 0.1 s per node; an idle wake-up costs microseconds)
STOP_LOOK = 0.02

_TYPES = {
    'float': ParameterType.PARAMETER_DOUBLE,
    'int': ParameterType.PARAMETER_INTEGER,
    'bool': ParameterType.PARAMETER_BOOL,
    'str': ParameterType.PARAMETER_STRING,
    'floats': ParameterType.PARAMETER_DOUBLE_ARRAY,
}


def ensure_env():
    """The package's DDS settings (quad_sim.config.dds_env: discovery on this machine, the Fast
    DDS profile) unless the user chose otherwise; give logs a home."""
    from quad_sim.config import dds_env
    dds_env(os.environ)
    if 'HOME' not in os.environ and 'ROS_LOG_DIR' not in os.environ:
        os.environ['ROS_LOG_DIR'] = os.path.join(os.getcwd(), '.ros_log')


def descriptor(spec, read_only=False):
    """Return the ParameterDescriptor of a ParamSpec (description with unit, range)."""
    d = ParameterDescriptor(name=spec.name, type=_TYPES[spec.kind], read_only=read_only)
    text = f'{spec.description} [{spec.unit}]'
    if spec.choices:
        text += f' one of: {", ".join(spec.choices)}'
    d.description = text
    if spec.kind in ('float', 'floats') and math.isfinite(spec.lo) and math.isfinite(spec.hi):
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                     to_value=float(spec.hi), step=0.0)]
    elif spec.kind == 'int' and math.isfinite(spec.lo) and math.isfinite(spec.hi):
        d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi),
                                        step=1)]
    return d


def declare_specs(node, specs, values, read_only=()):
    """
    Declare every spec as a typed parameter with its descriptor and default value.

    Values given with --ros-args --params-file override the defaults as usual; the
    resulting set is validated by the caller.

    :param values: dict name -> default
    :param read_only: names that cannot change after start
    :raises ConfigError: an override of the wrong type or outside its range
    """
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)

    from quad_sim.config import ConfigError
    for spec in specs:
        default = values[spec.name]
        if spec.kind == 'float':
            default = float(default)
        elif spec.kind == 'floats':
            default = [float(v) for v in default]
        try:
            node.declare_parameter(spec.name, default,
                                   descriptor(spec, read_only=spec.name in read_only))
        except InvalidParameterTypeException:
            raise ConfigError(f'parameters: {spec.name}: wrong type (expected {spec.kind} '
                              f'[{spec.unit}])') from None
        except InvalidParameterValueException:
            raise ConfigError(f'parameters: {spec.name}: value outside '
                              f'[{spec.lo:g}, {spec.hi:g}] {spec.unit}') from None


def current_values(node, specs):
    """Return {name: value} of the declared parameters of specs."""
    return {s.name: node.get_parameter(s.name).value for s in specs}


def deserialize_checked(data, msg_type):
    """
    Return the message of serialized bytes.

    :raises ValueError: not a valid CDR message of that type (rclpy raises RMWError, a
        RuntimeError, which would otherwise kill the node from inside its callback)
    """
    from rclpy.serialization import deserialize_message
    try:
        return deserialize_message(data, msg_type)
    except RuntimeError:
        raise ValueError(f'malformed {msg_type.__name__} message (bad CDR)') from None


def set_stamp(stamp, ns):
    """Set a builtin_interfaces/Time from integer nanoseconds."""
    stamp.sec = ns // 1_000_000_000
    stamp.nanosec = ns % 1_000_000_000


class Throttle:
    """Count refused inputs and allow one warning per period of wall time."""

    def __init__(self, period=1.0):
        """Create a throttle that warns at most once per period [s]."""
        import time
        self._time = time.monotonic
        self.period = period
        self.count = 0
        self._last = -math.inf

    def hit(self):
        """Count one event; return True if a warning should be printed now."""
        self.count += 1
        now = self._time()
        if now - self._last >= self.period:
            self._last = now
            return True
        return False


class NodeLog:
    """
    A node's log lines, through the rcutils logging rclpy's node.get_logger() calls (the line
    goes to the console, the log file and /rosout alike, under the node's logger name), with
    the caller's function, file and line taken from its frame.

    Why not node.get_logger(): rclpy's logger finds its caller with inspect.getframeinfo,
    which reads the caller's source and, the first time in a process, maps every loaded module
    to its file. Measured (2026-12-24, a process with the plant's and the controller's modules
    loaded): the first line cost 72 ms of CPU (130 ms in plant_sim, with numba's compiler
    loaded, paid before step 0; in bsmc_controller as it stops), each later line 0.5-1 ms; this
    costs 0.02 ms. It has no once/throttle options (quad_sim.ros_common.Throttle throttles).
    """

    def __init__(self, node):
        """Log under node's logger name."""
        from rclpy.impl.implementation_singleton import rclpy_implementation
        from rclpy.logging import LoggingSeverity
        self._rclpy = rclpy_implementation
        self._severity = LoggingSeverity
        self.name = node.get_logger().name

    def _log(self, severity, message):
        if self._rclpy.rclpy_logging_logger_is_enabled_for(self.name, severity):
            caller = sys._getframe(2)
            self._rclpy.rclpy_logging_rcutils_log(
                severity, self.name, str(message), caller.f_code.co_name,
                os.path.abspath(caller.f_code.co_filename), caller.f_lineno)

    def info(self, message):
        """Log message at INFO."""
        self._log(self._severity.INFO, message)

    def warning(self, message):
        """Log message at WARN."""
        self._log(self._severity.WARN, message)

    def error(self, message):
        """Log message at ERROR."""
        self._log(self._severity.ERROR, message)


class StopFlag:
    """Set by SIGINT or SIGTERM, so that a node can finish its loop and flush cleanly."""

    def __init__(self):
        """Install the handlers."""
        import signal
        self.is_set = False
        self.signum = None
        signal.signal(signal.SIGINT, self._handler)
        signal.signal(signal.SIGTERM, self._handler)

    def _handler(self, signum, frame):
        self.is_set = True
        self.signum = signum


def init_ros(args=None):
    """
    Initialise rclpy with our own signal handling and return the StopFlag.

    rclpy's handler would shut the context down at once, before the node could flush what
    it published (the recorder would lose the last messages).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    ensure_env()
    wait_for_params()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    return StopFlag()


def wait_for_params():
    """
    In a process quad_sim.graph started before it wrote the parameters (PARAMS_GATE_ENV set:
    quad_sim.graph.prestart), wait for its line on stdin; anything else (the supervisor ended
    first: end of file) ends the process with EXIT_USAGE before any ROS entity exists.
    """
    if os.environ.get(PARAMS_GATE_ENV) != '1':
        return
    line = sys.stdin.readline()
    if line.rstrip('\n') != PARAMS_GATE_LINE:
        raise SystemExit(EXIT_USAGE)


def spin_until_stopped(executor, stop, period=STOP_LOOK):
    """Spin the executor until the StopFlag is set or the context shuts down."""
    import rclpy
    while not stop.is_set and rclpy.ok():
        executor.spin_once(timeout_sec=period)


class Taker:
    """
    A raw subscription that no executor dispatches: take() returns the serialized messages
    it holds, oldest first, without a callback per message.

    For nodes that take a high-rate stream without answering it (the recorder, the
    trajectory generator; spin_taking): the messages wait in the middleware and are taken
    in bursts. Measured (7 topics at 1 kHz from another process, nav_msgs/Odometry): taking
    each through rclpy's EventsExecutor and a callback cost 26-29 us of CPU per message, a
    take() 13-14 us, the middleware's own receiving included. rclpy (Jazzy) has no public
    subscription outside an executor: this is a node's subscription of rclpy's own
    implementation (what Node.create_subscription wraps), on the node, so the graph sees it
    as the node's; it is not in node.subscriptions (readiness.matches takes it apart).
    """

    def __init__(self, node, msg_type, topic, qos):
        """Subscribe node to topic; msg_type is the message class, qos a QoSProfile."""
        from rclpy.impl.implementation_singleton import rclpy_implementation
        from rclpy.type_support import check_is_valid_msg_type
        check_is_valid_msg_type(msg_type)  # loads the type support the handle needs
        with node.handle:
            self.handle = rclpy_implementation.Subscription(
                node.handle, msg_type, topic, qos.get_c_qos_profile())
        self.msg_type = msg_type
        self.topic_name = self.handle.get_topic_name()

    def get_publisher_count(self):
        """Return the number of publishers matched (as rclpy's Subscription)."""
        return self.handle.get_publisher_count()

    def take(self):
        """Return the list of serialized messages held (empty if none)."""
        out = []
        take = self.handle.take_message
        while True:
            got = take(self.msg_type, True)
            if got is None:
                return out
            out.append(got[0])

    def destroy(self):
        """Destroy the subscription (before its node)."""
        self.handle.destroy_when_not_in_use()


class Takers:
    """A node's Takers, each with the callback its messages go to: take() drains them in the
    order they were added, destroy() destroys them (call it before the node's own)."""

    def __init__(self):
        """No Taker yet."""
        self.pairs = []   # (Taker, callback(serialized bytes))

    @property
    def takers(self):
        """Return the Takers, in order."""
        return [t for t, _ in self.pairs]

    def add(self, taker, callback):
        """Add a Taker whose messages go to callback, one call each."""
        self.pairs.append((taker, callback))
        return taker

    def take(self):
        """Hand every message held to its callback, Taker by Taker."""
        for taker, callback in self.pairs:
            for data in taker.take():
                callback(data)

    def destroy(self):
        """Destroy every Taker (idempotent)."""
        for taker, _ in self.pairs:
            taker.destroy()
        self.pairs = []


def spin_taking(executor, stop, take, period):
    """
    Until the StopFlag is set or the executor's context shuts down: call take() (which drains the
    node's Takers), then serve the executor's events (services, timers) as they come for
    period [s] of wall time, so the process wakes up once per burst of messages, not once
    per message, and a service request is answered at once.
    """
    import time
    context = executor.context
    while not stop.is_set and context.ok():
        take()
        end = time.monotonic() + period
        while not stop.is_set:
            left = end - time.monotonic()
            if left <= 0.0:
                break
            executor.spin_once(timeout_sec=left)


def make_executor(node):
    """
    Return the executor of a node process: rclpy's EventsExecutor, with the node added.

    Callbacks are dispatched from the middleware's events (no wait set rebuilt per message),
    which is what keeps a lockstep round trip short; spin_once(timeout_sec) returns after a
    callback ran or the timeout passed. Our StopFlag keeps the signals (it does not install
    handlers of its own).
    """
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    return executor


class SimTime:
    """
    The node's ROS clock under use_sim_time, set from /clock stamps the node receives anyway.

    rclpy's TimeSource subscribes to /clock once more for every node (one more reader of a
    1 kHz topic, and a Python callback per step); a node that has /clock itself (the plant
    publishes it, the trajectory generator and the recorder subscribe) hands the stamps on
    with set() instead, and the controller with the stamp of each odometry message (the
    plant publishes the state of step k with /clock k). The node clock reads the same
    simulation time as with the TimeSource; with use_sim_time false nothing changes.
    """

    def __init__(self, node):
        """Take over the /clock subscription of the node's TimeSource, if it has one."""
        from rclpy.clock import ClockType
        from rclpy.time import Time
        self._time = Time
        self._type = ClockType.ROS_TIME
        self._clock = node.get_clock()
        self.last_ns = None
        ts = getattr(node, '_time_source', None)
        sub = getattr(ts, '_clock_sub', None)
        self.active = sub is not None
        if self.active:
            node.destroy_subscription(sub)
            ts._clock_sub = None

    def set(self, ns):
        """Set the node clock to ns [ns] of simulation time (no-op without use_sim_time)."""
        if self.active and ns != self.last_ns:
            self.last_ns = ns
            self._clock.set_ros_time_override(self._time(nanoseconds=ns,
                                                         clock_type=self._type))


# -- serialized templates (XCDR1, little endian: what rclpy's serialize_message produces) ---
_TIME = struct.Struct('<iI')
_SENTINEL_TIME = (0x5EADBEE1, 0x2EADBEE2)


def _sentinel(i):
    """Return a float64 with a distinctive bit pattern (found again in serialized bytes)."""
    return struct.unpack('<d', struct.pack('<Q', 0x7FE5A5A500000000 + 0x1000 * (i + 1)))[0]


def _resolve(msg, path):
    """Return (container, key) of a dotted field path; integer parts index sequences."""
    parts = path.split('.')
    obj = msg
    for part in parts[:-1]:
        obj = obj[int(part)] if part.isdigit() else getattr(obj, part)
    return obj, parts[-1]


def _get_field(msg, path):
    obj, key = _resolve(msg, path)
    return obj[int(key)] if key.isdigit() else getattr(obj, key)


def _set_field(msg, path, value):
    obj, key = _resolve(msg, path)
    if key.isdigit():
        obj[int(key)] = value
    else:
        setattr(obj, key, value)


def _find_once(data, pattern, what):
    i = data.find(pattern)
    if i < 0 or data.find(pattern, i + 1) >= 0:
        raise ValueError(f'{what} not found exactly once in the serialized prototype')
    return i


class CdrTemplate:
    """
    One message type's serialized bytes, with the stamp and some float64 fields rewritten.

    Publishing bytes skips building a Python message and converting it on every call (the
    largest part of rclpy's publish for small messages). The constant fields come from a
    prototype; the offsets of the stamp and of the float64 fields are found by serializing
    the prototype with sentinel values, so the layout is the RMW's own; the bytes packed with
    test values must deserialize to the prototype filled with them (else publish() falls back
    to filling and publishing the prototype message, with the same result).
    """

    def __init__(self, proto, stamp, fields):
        """
        Build the template.

        :param proto: message with every constant field set and sequences sized
        :param stamp: path of its builtin_interfaces/Time ('header.stamp', 'clock'), None
            for a message without one (the t_ns given to pack() is then ignored)
        :param fields: dotted paths of the float64 fields, in the order of the values given
            to pack() ('pose.pose.position.x', 'velocity.0')
        """
        self.proto = proto
        self.stamp = stamp
        self.fields = tuple(fields)
        self._buf = None
        try:
            self._build()
        except (ValueError, TypeError, IndexError, struct.error):
            self._buf = None

    @property
    def raw(self):
        """Return True if pack() is in use (the layout was verified)."""
        return self._buf is not None

    def _fill(self, t_ns, values):
        if self.stamp is not None:
            set_stamp(_get_field(self.proto, self.stamp), t_ns)
        for path, v in zip(self.fields, values):
            _set_field(self.proto, path, float(v))

    def _build(self):
        from rclpy.serialization import deserialize_message, serialize_message

        # here, not at the top: quad_sim.cdr brings numpy and numba (quad_sim.frames), about
        # 0.3 s of start-up CPU (python -X importtime) that the tools importing this module
        # (quad_param, quad_topic) do not need, and that a real-time flight on two cores
        # feels as a stall while such a tool starts (issue 14, item 4)
        from quad_sim.cdr import CDR_LE
        if self.stamp is not None:
            stamp = _get_field(self.proto, self.stamp)
            stamp.sec, stamp.nanosec = _SENTINEL_TIME
        for i, path in enumerate(self.fields):
            _set_field(self.proto, path, _sentinel(i))
        data = serialize_message(self.proto)
        if data[:2] != CDR_LE:
            raise ValueError('not little-endian CDR')
        self._stamp_off = (None if self.stamp is None else
                           _find_once(data, _TIME.pack(*_SENTINEL_TIME), 'stamp'))
        offs = [_find_once(data, struct.pack('<d', _sentinel(i)), path)
                for i, path in enumerate(self.fields)]
        runs = []
        for i, off in enumerate(offs):
            if runs and runs[-1][0] + 8 * runs[-1][2] == off:
                runs[-1][2] += 1
            else:
                runs.append([off, i, 1])
        self._runs = tuple((off, i, i + n, struct.Struct(f'<{n}d')) for off, i, n in runs)
        self._buf = bytearray(data)
        test = [0.1 + 1.37 * i for i in range(len(self.fields))]
        self._fill(1234567890123, test)
        if deserialize_message(self.pack(1234567890123, test), type(self.proto)) != self.proto:
            raise ValueError('layout check failed')

    def pack(self, t_ns, values):
        """Return the serialized message with stamp t_ns [ns] and the float64 values."""
        buf = self._buf
        if self._stamp_off is not None:
            _TIME.pack_into(buf, self._stamp_off, t_ns // 1_000_000_000, t_ns % 1_000_000_000)
        for off, i, j, st in self._runs:
            st.pack_into(buf, off, *values[i:j])
        return bytes(buf)

    def publish(self, pub, t_ns, values):
        """Publish the message with stamp t_ns [ns] and the float64 values (floats)."""
        if self._buf is not None:
            pub.publish(self.pack(t_ns, values))
        else:
            self._fill(t_ns, values)
            pub.publish(self.proto)


class Stopped(Exception):
    """The process was asked to stop (SIGINT or SIGTERM)."""


def rotor_joint_template():
    """
    Return the CdrTemplate of the rotor JointState messages (rotor_cmd, rotor_speeds).

    velocity[] = rotor speeds [rad/s]; effort[] = the rotors' aerodynamic drag torques
    b w^2 [N m] about their axes. A filled final array also keeps the bytes readable by
    strict CDR readers (rosbags rejects the trailing padding rclpy leaves after an empty
    final sequence, eProsima/Fast-CDR#299).
    """
    from sensor_msgs.msg import JointState
    return CdrTemplate(JointState(name=list(ROTOR_NAMES), velocity=[0.0] * 4, effort=[0.0] * 4),
                       'header.stamp', [f'velocity.{i}' for i in range(4)]
                       + [f'effort.{i}' for i in range(4)])


def rotor_joint_values(w, b_drag):
    """Return the values for rotor_joint_template(): speeds [rad/s] then b w^2 [N m]."""
    w = [float(v) for v in w]
    return w + [b_drag * v * v for v in w]


def flush_publishers(pubs, timeout=5.0):
    """
    Wait until every subscriber of each publisher acknowledged what was published, at most
    timeout [s] wall in all (one deadline shared by the publishers: a subscriber that died
    never acknowledges, and a node should not wait for it once per topic).

    :return: True if everything was acknowledged in time
    """
    from rclpy.duration import Duration
    deadline = time.monotonic() + timeout
    done = True
    for pub in pubs:
        left = max(deadline - time.monotonic(), 0.0)
        done = pub.wait_for_all_acked(Duration(seconds=left)) and done
    return done


def message_class(mtype):
    """Return the rclpy message class of 'pkg/msg/Name', or None if it is not installed."""
    parts = (mtype or '').split('/')
    if len(parts) != 3 or parts[1] != 'msg':
        return None
    try:
        mod = __import__(f'{parts[0]}.msg', fromlist=[parts[2]])
        return getattr(mod, parts[2])
    except (ImportError, AttributeError):
        return None


class ToolNode:
    """
    A command-line tool's node (quad_param, quad_topic): a private context initialised with
    the tool's ROS arguments and our signal handling, a uniquely named node without parameter
    services or rosout, and a single-threaded executor; all torn down on leaving the block.

        with ToolNode('quad_topic', ros_args) as (node, executor): ...
    """

    def __init__(self, prog, ros_args=()):
        """Name the tool (the node is prog_PID_RANDOM) and keep its ROS arguments."""
        self.prog = prog
        self.ros_args = list(ros_args)
        self.ctx = self.node = self.executor = None

    def __enter__(self):
        """Start the context, the node and the executor; return (node, executor)."""
        import uuid

        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        ensure_env()
        self.ctx = rclpy.Context()
        rclpy.init(args=[self.prog, *self.ros_args], context=self.ctx,
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.node = rclpy.create_node(f'{self.prog}_{os.getpid()}_{uuid.uuid4().hex[:8]}',
                                          context=self.ctx, start_parameter_services=False,
                                          enable_rosout=False)
            self.executor = SingleThreadedExecutor(context=self.ctx)
            self.executor.add_node(self.node)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self.node, self.executor

    def __exit__(self, *exc):
        """Shut the executor down, destroy the node, shut the context down."""
        import rclpy
        if self.executor is not None:
            self.executor.shutdown(timeout_sec=1.0)
        if self.node is not None:
            self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        return False


def exit_process(code):
    """
    End a node process with code now that run_node has returned: its node is destroyed (with
    it the DDS participant, which tells the peers it is gone) and rclpy shut down (the log
    flushed), and the files it wrote are closed; what is left is the interpreter's teardown
    of its modules (numba's, rclpy's), which took 0.3 to 1.2 s per process here (measured:
    controller 0.39-1.24 s, trajectory generator 0.29 s from the end of main() to the process
    gone, niced on a loaded 2-core machine) and which the graph's stop waited for. It is
    skipped by the C library's exit() after flushing stdout and stderr (controller 0.11-0.18
    s), which still runs the C++ static destructors: Fast DDS releases its handles on the
    peers' shared-memory ports there, and os._exit, which skips them too (0.02 s), left the
    peers' ports in /dev/shm when the process ended while they ran (test_faults_process:
    the divergence and the disk-write failure).
    """
    import ctypes
    sys.stdout.flush()
    sys.stderr.flush()
    ctypes.CDLL(None).exit(code)


def run_node(name, make_node, run, exits, finish=None, args=None):
    """
    Run a node process and return its exit code: rclpy initialised with our signal handling
    (init_ros), the node created and run, then always destroyed, and rclpy shut down.

    :param name: the executable's name, which begins every line printed
    :param make_node: callable(StopFlag) -> the node
    :param run: callable(node, executor, StopFlag): the node's work (spin until stopped)
    :param exits: {exception class: exit code} of the errors that end the process with the one
        line 'name: error' on stderr; a code may be a callable(node, error) -> exit code,
        called after the line is printed (node None: the error came while creating it)
    :param finish: callable(node, code) -> exit code, run last before the node is destroyed
        if it was created (after an error too)
    :return: 0 after a normal end, SIGINT, SIGTERM or an external shutdown, else the code
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    stop = init_ros(args)
    node = None
    code = 0
    try:
        node = make_node(stop)
        executor = make_executor(node)
        print(ready_line(name), flush=True)   # quad_sim.graph starts the plant on this line
        run(node, executor, stop)
    except tuple(exits) as exc:
        print(f'{name}: {exc}', file=sys.stderr, flush=True)
        code = next(c for cls, c in exits.items() if isinstance(exc, cls))
        if callable(code):
            code = code(node, exc)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            if finish is not None:
                code = finish(node, code)
            node.destroy_node()
        rclpy.try_shutdown()
    return code
