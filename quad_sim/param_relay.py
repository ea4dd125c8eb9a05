"""
The graph's parameter relay: quad_param's calls made through a DDS participant that is
already in the domain, so that retuning a running graph adds none.

bag_recorder serves it (ParamRelay) on a local socket named after the user and the ROS
domain; quad_param asks it (ask) before it would start ROS itself, and the relay runs the same
command (quad_sim.param_services) on the same parameter services, from a node of its own in
the recorder's context. A caller imports no more than this module (no rclpy, no yaml: the
relay's side imports quad_sim.param_services where it serves). A node of one's own with parameter services (a --controller-cmd) is
served too: the relay is a client of the services, not a part of the nodes.

Why, measured (2026-12-24, README Benchmarks, a real-time 30 s circle with ten quad_param set
calls): each quad_param that started a participant of its own during the flight made a
publish of plant_sim or bsmc_controller block for 117-336 ms with under 1 ms of CPU (Fast DDS
2.14's shared-memory port health check when a participant joins, eProsima/Fast-DDS issue
6535; the wheels ship 2.14.5) in about half of the flights, and took 0.44-0.55 s of CPU on a
two-core machine on which the flight needs about 1.3 cores; the failsafe took over in 1 to 2
of 4 flights. The relay's calls take 6-50 ms, and its caller loads no rclpy.

Only the machine's own user reaches the socket's name (it is in the abstract namespace, gone
with the process: a killed recorder leaves nothing behind); it carries one JSON line each way.
A caller whose discovery settings differ from the relay's (ROS_AUTOMATIC_DISCOVERY_RANGE,
ROS_STATIC_PEERS) is turned away and goes on with a participant of its own, as it does when
no relay serves the domain.
"""

import io
import json
import os
import selectors
import socket
import threading
import time
import types

from quad_sim.cli import EXIT_FAIL, EXIT_USAGE, ServiceError, UsageError

PROTOCOL = 1
MAX_LINE = 1 << 20    # [bytes] longest request or answer (a dump of a node: about 10 kB)
READ_TIMEOUT = 5.0    # [s] wall time for a caller to send its request once connected
# the discovery settings a caller and the relay must share (the domain is in the address)
DISCOVERY_ENV = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS')
CLIENT_TIMEOUT = 10.0  # [s] a client's timeout until a call sets the caller's --timeout
CLOSE_WAIT = 1.0     # [s] wall time close() gives a call in progress
FIELDS = ('command', 'node', 'name', 'value', 'output', 'timeout', 'elapsed')


class RelayBusy(Exception):
    """Another relay already serves this user's ROS domain."""


def domain_id():
    """Return the ROS domain of this process's environment (ROS_DOMAIN_ID, empty = 0)."""
    return int(os.environ.get('ROS_DOMAIN_ID') or 0)


def address(domain=None):
    """Return the abstract Unix socket name of the relay of a ROS domain (default: ours)."""
    return f'\0quad_bsmc.param_relay.{os.getuid()}.{domain_id() if domain is None else domain}'


def _discovery_env():
    return {k: os.environ.get(k, '') for k in DISCOVERY_ENV}


def _read_line(conn):
    """Return the bytes of one line from conn (without the newline); ValueError if too long
    or cut."""
    buf = bytearray()
    while not buf.endswith(b'\n'):
        chunk = conn.recv(65536)
        if not chunk:
            raise ValueError('connection closed before the end of the line')
        buf += chunk
        if len(buf) > MAX_LINE:
            raise ValueError(f'line longer than {MAX_LINE} bytes')
    return bytes(buf[:-1])


# --------------------------------------------------------------------------- the caller
def ask(args, started, wait):
    """
    Run a quad_param command through the relay of our ROS domain; return its answer
    {'code': exit code, 'out': what the command printed, 'error': the one-line reason or
    None}, or None when no relay can take it (none serves the domain, it turned us away, or it
    speaks another protocol): then the caller makes the calls itself.

    :param args: quad_param's parsed arguments (command, node, name, value, output, timeout)
    :param started: time.monotonic() that args.timeout counts from
    :param wait: [s] wall time to wait for the answer once the request is sent
    :raises ServiceError: the relay took the request but gave no answer within wait
    """
    request = {f: getattr(args, f, None) for f in FIELDS[:-1]}
    if args.command == 'load' and args.name:
        request['name'] = os.path.abspath(args.name)     # the relay runs elsewhere
    if args.output:
        request['output'] = os.path.abspath(args.output)
    request.update(protocol=PROTOCOL, elapsed=time.monotonic() - started,
                   env=_discovery_env())
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        try:
            sock.connect(address())
        except OSError:
            return None          # no relay serves this domain
        sock.settimeout(wait)
        try:
            sock.sendall(json.dumps(request).encode() + b'\n')
            answer = json.loads(_read_line(sock))
        except socket.timeout:
            raise ServiceError(f'the parameter relay of ROS domain {domain_id()} '
                               f'(bag_recorder) gave no answer within {wait:g} s') from None
        except (OSError, ValueError):
            return None          # it went away (the recorder stopped): ask the node ourselves
    finally:
        sock.close()
    if not isinstance(answer, dict) or answer.get('refused'):
        return None
    return answer


# --------------------------------------------------------------------------- the relay
class ParamRelay:
    """
    Serve quad_param's commands for this ROS domain from a node in an existing context, on
    a thread of its own (one request at a time; quad_param's calls are seconds apart).

        relay = ParamRelay(node.context)     # RelayBusy if another serves the domain
        ...
        relay.close()
    """

    def __init__(self, context, domain=None, nodes=()):
        """
        Bind the domain's address, create the relay's node (no parameter services, no
        rosout) and executor in context, and start serving.

        :param nodes: fully qualified names of the nodes whose parameter services are matched
            now (a client each), so that a call during the flight makes no endpoint known
            (measured: one of the first flights through the relay held hover 88 ms at the
            first call, when the clients were made at it); any other node at its first call
        :raises RelayBusy: the address is taken
        :raises UsageError: a name in nodes is not a node name
        """
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from quad_sim import param_services
        self.services = param_services
        fqns = [param_services.full_node_name(n) for n in nodes]
        self.domain = domain_id() if domain is None else domain
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self.sock.bind(address(self.domain))
        except OSError:
            self.sock.close()
            raise RelayBusy(f'another parameter relay serves ROS domain {self.domain}') from None
        self.sock.listen(8)
        self.node = rclpy.create_node(f'quad_param_relay_{os.getpid()}', context=context,
                                      start_parameter_services=False, enable_rosout=False)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.clients = {}     # fully qualified node name -> ParamClient (endpoints matched once)
        for fqn in fqns:
            self._client(fqn, CLIENT_TIMEOUT)
        self.served = 0
        self._wake_r, self._wake_w = os.pipe()
        self.thread = threading.Thread(target=self._serve, name='param_relay', daemon=True)
        self.thread.start()

    def _serve(self):
        with selectors.DefaultSelector() as sel:
            sel.register(self.sock, selectors.EVENT_READ)
            sel.register(self._wake_r, selectors.EVENT_READ)
            while True:
                for key, _ in sel.select():
                    if key.fileobj == self._wake_r:
                        return
                    try:
                        conn, _ = self.sock.accept()
                    except OSError:
                        continue
                    with conn:
                        self._answer(conn)

    def _answer(self, conn):
        """Read one request from conn, run it, write the answer; a broken caller is dropped."""
        try:
            conn.settimeout(READ_TIMEOUT)
            request = json.loads(_read_line(conn))
            conn.settimeout(None)
            answer = self.handle(request)
            conn.sendall(json.dumps(answer).encode() + b'\n')
        except (OSError, ValueError):
            pass

    def handle(self, request):
        """Return the answer to one request (a dict, as ask() describes)."""
        if not isinstance(request, dict) or request.get('protocol') != PROTOCOL:
            return {'refused': f'protocol {PROTOCOL} expected'}
        if request.get('env') != _discovery_env():
            return {'refused': 'discovery settings differ'}
        out = io.StringIO()
        ps = self.services
        try:
            args = types.SimpleNamespace(**{f: request.get(f) for f in FIELDS})
            if args.command not in ps.COMMANDS:
                raise UsageError(f'unknown command {args.command!r}')
            timeout, elapsed = float(args.timeout), float(args.elapsed)
            client = self._client(ps.full_node_name(str(args.node)), timeout)
            client.timeout = timeout
            client.started = time.monotonic() - elapsed
            code, error = ps.COMMANDS[args.command](client, args, out), None
        except UsageError as exc:
            code, error = EXIT_USAGE, str(exc)
        except ServiceError as exc:
            code, error = EXIT_FAIL, str(exc)
        except Exception as exc:     # noqa: BLE001 - the caller gets the reason, the relay lives
            code, error = EXIT_FAIL, f'parameter relay: {type(exc).__name__}: {exc}'
        self.served += 1
        return {'code': code, 'out': out.getvalue(), 'error': error}

    def _client(self, fqn, timeout):
        """Return the ParamClient of a node, made at the first need."""
        if fqn not in self.clients:
            self.clients[fqn] = self.services.ParamClient(self.node, self.executor, fqn, timeout)
        return self.clients[fqn]

    def close(self):
        """
        Stop serving (the address is free again) and destroy the relay's node; a call still
        waiting for an answer is left to the context's shutdown (at most --timeout).
        """
        os.write(self._wake_w, b'x')
        self.thread.join(timeout=CLOSE_WAIT)
        self.sock.close()
        if self.thread.is_alive():
            return
        os.close(self._wake_r)
        os.close(self._wake_w)
        self.executor.shutdown(timeout_sec=CLOSE_WAIT)
        self.node.destroy_node()
