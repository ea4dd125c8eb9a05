"""
Live reconfiguration: rejection of bad parameter sets (fuzzed), quad_param against a live node.

The fuzz tests drive ControllerNode in-process (private context) through its parameter
services, as quad_param does; the CLI tests talk to a bsmc_controller in another process.
"""

import math
import os
import string
import subprocess
import sys
import time

import pytest
import rclpy
import yaml
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
from rclpy.executors import SingleThreadedExecutor

from quad_sim import param_services as param_cli
from quad_sim.apps import param as param_app
from quad_bsmc.nodes.controller import ControllerNode
from quad_bsmc.controllers import CONTROLLER_SPECS, default_params
from recorded_run import fresh_domain, quad_param_process, served_node, stop

FLOAT_SPECS = [s for s in CONTROLLER_SPECS if s.kind == 'float']
STR_SPECS = [s for s in CONTROLLER_SPECS if s.kind == 'str']
BOOL_SPECS = [s for s in CONTROLLER_SPECS if s.kind == 'bool']
ALL_NAMES = [s.name for s in CONTROLLER_SPECS]


# --------------------------------------------------------------------------- in-process
@pytest.fixture(scope='module')
def served():
    """A ControllerNode and a ParamClient to its services, on one executor, private context."""
    # a domain of its own: the live tests below have another /bsmc_controller in the
    # session's domain, and two nodes of one name would share the service names
    yield from served_node(ControllerNode, '/bsmc_controller', 'fuzzer')


def _snapshot(ctrl):
    return ({n: ctrl.get_parameter(n).value for n in ALL_NAMES}, dict(ctrl.ctrl.params),
            ctrl.ctrl.c.copy(), ctrl.ctrl.g.copy())


def _assert_unchanged(ctrl, before):
    now = _snapshot(ctrl)
    assert now[0] == before[0]
    assert now[1] == before[1]
    assert (now[2] == before[2]).all() and (now[3] == before[3]).all()


@st.composite
def bad_change(draw):
    """One invalid (name, python value): non-finite, outside range, wrong type, bad choice."""
    kind = draw(st.sampled_from(['nonfinite', 'below', 'above', 'type', 'choice', 'bool']))
    if kind in ('nonfinite', 'below', 'above'):
        spec = draw(st.sampled_from(FLOAT_SPECS))
        if kind == 'nonfinite':
            return spec.name, draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        if kind == 'below':
            return spec.name, draw(st.floats(max_value=spec.lo, exclude_max=True,
                                             allow_nan=False, allow_infinity=False))
        hi = spec.hi if math.isfinite(spec.hi) else 1e300
        return spec.name, draw(st.floats(min_value=hi, exclude_min=True, allow_nan=False,
                                         allow_infinity=False))
    if kind == 'type':
        spec = draw(st.sampled_from(FLOAT_SPECS))
        return spec.name, draw(st.one_of(st.text(max_size=8), st.booleans(),
                                         st.integers(min_value=0, max_value=10),
                                         st.lists(st.floats(0.0, 1.0), min_size=1,
                                                  max_size=3)))
    if kind == 'choice':
        spec = draw(st.sampled_from(STR_SPECS))
        return spec.name, draw(st.text(string.ascii_letters, min_size=1, max_size=8)
                               .filter(lambda v: v not in spec.choices))
    spec = draw(st.sampled_from(BOOL_SPECS))
    return spec.name, draw(st.one_of(st.floats(allow_nan=False), st.text(max_size=4)))


def _send(client, changes):
    """Send changes {name: python value} atomically; return (ok, reason)."""
    from rcl_interfaces.msg import ParameterValue
    values = {}
    for name, v in changes.items():
        try:
            values[name] = param_cli.to_value(v)
        except param_cli.UsageError:
            values[name] = ParameterValue(type=param_cli.STRING, string_value=str(v))
    return client.set_atomically(values)


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(bad=bad_change(), good_too=st.booleans())
def test_rejected_sets_change_nothing(served, bad, good_too):
    """Given any invalid value (alone, or with a valid change in the same set), when it is
    set through the parameter services, then the set is rejected with a reason and every
    parameter, the controller's gains and its packed constants keep their old values."""
    ctrl, client = served
    before = _snapshot(ctrl)
    changes = {bad[0]: bad[1]}
    if good_too and bad[0] != 'bsmc.z.k1':
        changes['bsmc.z.k1'] = before[0]['bsmc.z.k1'] + 0.25
    ok, reason = _send(client, changes)
    assert not ok
    assert reason
    _assert_unchanged(ctrl, before)


@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.text(string.ascii_lowercase + '._', min_size=1, max_size=12)
       .filter(lambda n: n not in ALL_NAMES and n != 'use_sim_time'))
def test_unknown_names_are_rejected(served, name):
    """An undeclared name is rejected (the node has no undeclared parameters) and nothing
    changes; quad_param names the parameter."""
    ctrl, client = served
    before = _snapshot(ctrl)
    ok, reason = _send(client, {name: 1.0})
    assert not ok and reason
    _assert_unchanged(ctrl, before)
    with pytest.raises(param_cli.UsageError, match='has no parameter'):
        client.describe([name])


@settings(max_examples=15, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_valid_sets_are_applied(served, data):
    """The positive control: a value inside its range is accepted and reaches the
    controller at once (so the rejection tests above can fail)."""
    ctrl, client = served
    spec = data.draw(st.sampled_from([s for s in FLOAT_SPECS if s.name.startswith(
        ('bsmc.', 'smc.', 'bsc.'))]))
    value = data.draw(st.floats(0.5, 50.0))
    old = ctrl.get_parameter(spec.name).value
    ok, reason = _send(client, {spec.name: value})
    assert ok, reason
    assert ctrl.ctrl.params[spec.name] == value
    assert _send(client, {spec.name: old})[0]


def test_inconsistent_set_rejected_whole(served):
    """c1 = lam = 0 passes each range but not the consistency check: the set is rejected
    with the reason and neither value changes."""
    ctrl, client = served
    before = _snapshot(ctrl)
    ok, reason = _send(client, {'bsmc.x.c1': 0.0, 'bsmc.x.lam': 0.0})
    assert not ok and 'c1 + lam' in reason
    _assert_unchanged(ctrl, before)


def test_value_conversion_and_yaml():
    """VALUE is YAML (as ros2 param set); ints become doubles for a double parameter; the
    dump nests names and reads back through the params-file reader."""
    assert param_cli.parse_value('4') == 4 and param_cli.parse_value('.nan') != 0
    assert param_cli.parse_value('smc') == 'smc' and param_cli.parse_value('') == ''
    assert param_cli.parse_value('[1, 2.5]') == [1, 2.5]
    with pytest.raises(param_cli.UsageError):
        param_cli.parse_value('{a: 1}')
    assert param_cli.to_value(4, param_cli.DOUBLE).double_value == 4.0
    assert param_cli.to_value(4).type == param_cli.INTEGER
    assert param_cli.to_value([1, 2.5]).type == param_cli.DOUBLE_ARRAY
    with pytest.raises(param_cli.UsageError):
        param_cli.to_value([1, 'a'])
    assert yaml.safe_load(param_cli.params_yaml('/n', {'d': 3, 'a.c': 2, 'a.b': 1})) == {
        '/n': {'ros__parameters': {'a': {'b': 1, 'c': 2}, 'd': 3}}}
    for v in (0.1, 1e-06, True, 'bsmc', [1.0, 2.0], 7):
        assert yaml.safe_load(param_cli.yaml_text(v)) == v


def test_values_read_like_the_config_files():
    """1e-3 and 2e-2 are doubles (as in a params file), nan/inf in any spelling are floats
    (refused later as not finite), and negative numbers are VALUEs, not options."""
    assert param_cli.parse_value('1e-3') == 0.001 and param_cli.parse_value('2E-2') == 0.02
    assert param_cli.parse_value('[1e-3, 2]') == [0.001, 2]
    assert param_cli.parse_value('-0.5') == -0.5
    for text, want in (('nan', 'nan'), ('NaN', 'nan'), ('.nan', 'nan'), ('inf', 'inf'),
                       ('-inf', '-inf'), ('-.inf', '-inf'), ('+Infinity', 'inf')):
        assert repr(param_cli.parse_value(text)) == want, text
    assert param_cli.parse_value('info') == 'info' and param_cli.parse_value('-x') == '-x'
    for word in ('-0.5', '-1e-3', '-inf', '-.inf', '-nan', '-2', '-.5', '-1.5E+3'):
        args = param_app.parse_args(['set', 'bsmc_controller', 'bsmc.z.k1', word,
                                     '--timeout', '2'])
        assert (args.value, args.timeout) == (word, 2.0)
    with pytest.raises(SystemExit):          # an unknown option is still one
        param_app.parse_args(['set', 'bsmc_controller', 'bsmc.z.k1', '-x'])


# --------------------------------------------------------------------------- live process
@pytest.fixture(scope='module')
def live(tmp_path_factory):
    """
    A bsmc_controller in its own process (session's ROS domain), and a probe client.

    The probe (one long-lived ParamClient in this process) checks values between the
    quad_param invocations under test, so only those pay for a new node's discovery.
    """
    log = tmp_path_factory.mktemp('live') / 'controller.log'
    with open(log, 'w') as f:
        proc = subprocess.Popen([sys.executable, '-m', 'quad_bsmc.nodes.controller'],
                                env=dict(os.environ), stdout=f, stderr=subprocess.STDOUT,
                                start_new_session=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('probe', context=ctx, start_parameter_services=False)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    probe = param_cli.ParamClient(node, ex, '/bsmc_controller', timeout=60.0)
    try:
        probe.wait(param_cli.ParamClient.SERVICES)
        # the services exist from the node's start, but are served only once it spins,
        # after compiling its kernels (long with an empty numba cache)
        probe.list_names()
    except (param_cli.UsageError, param_cli.ServiceError):
        stop(proc)
        raise AssertionError(log.read_text()[-2000:]) from None
    probe.timeout = 10.0
    yield probe
    stop(proc)
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def _cli(*argv):
    """Run quad_param in this process (its own context and node); return (rc, out, err)."""
    import contextlib
    import io
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = param_app.main(list(argv))
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def _get(probe, name):
    return param_cli.from_value(probe.get([name])[name])


def _all(probe):
    names = probe.list_names()
    return {n: param_cli.from_value(v) for n, v in probe.get(names).items()}


def test_list_get_set_against_live_node(live):
    """list shows types and descriptions with units and ranges; set then get round-trips
    (an int given for a double is sent as a double)."""
    rc, out, err = _cli('list', 'bsmc_controller', 'bsmc.z')
    assert rc == 0, err
    lines = out.splitlines()
    assert [ln.split()[0] for ln in lines] == ['bsmc.z.c1', 'bsmc.z.k1', 'bsmc.z.k2',
                                               'bsmc.z.lam']
    assert 'double' in lines[1] and '[m/s^2]' in lines[1] and 'range 0 .. 1000' in lines[1]
    assert _get(live, 'bsmc.z.k1') == default_params()['bsmc.z.k1']
    rc, out, err = _cli('set', 'bsmc_controller', 'bsmc.z.k1', '4')
    assert rc == 0 and out.strip() == 'set bsmc.z.k1 = 4.0', err
    assert _get(live, 'bsmc.z.k1') == 4.0


@pytest.mark.parametrize('argv, text', [
    (('set', 'bsmc_controller', 'bsmc.z.k2', '-1'), 'out of range'),
    (('set', 'bsmc_controller', 'bsmc.z.k2', '.nan'), 'bsmc.z.k2: must be finite, got nan'),
    (('set', 'bsmc_controller', 'bsmc.z.k2', 'nan'), 'bsmc.z.k2: must be finite, got nan'),
    (('set', 'bsmc_controller', 'bsmc.z.k2', 'inf'), 'bsmc.z.k2: must be finite, got inf'),
    (('set', 'bsmc_controller', 'bsmc.z.k2', '-inf'), 'bsmc.z.k2: must be finite, got -inf'),
    (('set', 'bsmc_controller', 'bsmc.z.k2', '-0.5'), 'rejected bsmc.z.k2 = -0.5'),
    (('set', 'bsmc_controller', 'bsmc.z.k2', '-1e-3'), 'rejected bsmc.z.k2 = -0.001'),
    (('set', 'bsmc_controller', 'bsmc.z.k2', 'big'), 'wrong type'),
    (('set', 'bsmc_controller', 'bsmc.z.kk', '1.0'),
     "no parameter 'bsmc.z.kk' (did you mean 'bsmc.z.k2'?)"),
    (('set', 'bsmc_controller', 'law', 'pid'), 'not one of'),
    (('set', 'bsmc_controller', 'plant.dt', '0.002'), 'read-only'),
    (('get', 'bsmc_controller', 'nope'), "no parameter 'nope'"),
    (('get', '/nope', 'x', '--timeout', '1'), 'node /nope not found'),
    (('get', 'bad name', 'x'), 'not a valid node name'),
])
def test_bad_input_exit_2_one_line(live, argv, text):
    """Bad names, types and values: exit 2, one line naming the problem, nothing changed."""
    before = _all(live)
    rc, out, err = _cli(*argv)
    assert rc == 2
    assert text in err
    assert len(err.strip().splitlines()) == 1 and 'Traceback' not in err
    assert _all(live) == before


def test_exponent_value_is_a_double(live):
    """set ... bsmc.z.k1 1e-3 sets the double 0.001 (it was refused as the string '1e-3')."""
    try:
        rc, out, err = _cli('set', 'bsmc_controller', 'bsmc.z.k1', '1e-3')
        assert rc == 0 and out.strip() == 'set bsmc.z.k1 = 0.001', err
        assert _get(live, 'bsmc.z.k1') == 0.001
    finally:
        _cli('set', 'bsmc_controller', 'bsmc.z.k1', repr(default_params()['bsmc.z.k1']))


def _quad_param():
    return os.path.join(os.path.dirname(sys.executable), 'quad_param')


def test_closed_pipe_ends_quietly(live):
    """quad_param list bsmc_controller into a pipe whose reader has quit (| head): exit 0,
    nothing on stderr (it was a BrokenPipeError traceback); --help likewise, with stdout
    buffered (PYTHONUNBUFFERED unset, as in a clean environment: the help's flush at exit
    failed there)."""
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONUNBUFFERED'}
    for argv in (['list', 'bsmc_controller'], ['--help']):
        r, w = os.pipe()
        os.close(r)
        try:
            res = subprocess.run([_quad_param(), *argv], stdout=w, stderr=subprocess.PIPE,
                                 text=True, timeout=60, env=env)
        finally:
            os.close(w)
        assert (res.returncode, res.stderr) == (0, ''), argv


def test_missing_node_reported_within_the_timeout_it_states():
    """quad_param get /nobody x --timeout 4 in an empty domain: its one line, naming the
    timeout, arrives within 4 s of wall time from the process start (it took 10.5 s for a
    10 s timeout), after waiting at least 4 - REPORT_RESERVE - 1 s; exit 2. The line's arrival
    is timed, not the process's end: the interpreter's teardown after the report is not part
    of the promise (timing the exit failed at 4.35 s on a machine loaded by a second test run)."""
    timeout = 4.0  # [s]
    env = dict(os.environ, ROS_DOMAIN_ID=str(fresh_domain()))
    t0 = time.monotonic()
    p = subprocess.Popen([_quad_param(), 'get', '/nobody', 'x', '--timeout', f'{timeout:g}'],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = p.stderr.readline()
        wall = time.monotonic() - t0
        rest = p.stderr.read()
        assert p.wait(timeout=60) == 2
    finally:
        p.kill()
        p.stdout.close()
        p.stderr.close()
    assert line.startswith('quad_param: node /nobody not found within the discovery '
                           'timeout of 4 s (--timeout; nodes seen: none;')
    assert rest == ''
    assert timeout - param_cli.REPORT_RESERVE - 1.0 <= wall < timeout, wall


def test_dump_load_round_trip_and_params_file(live, tmp_path):
    """dump writes node: ros__parameters: (nested); load sets an edited copy atomically;
    a file with one bad value changes nothing; the dump starts a node with --params-file."""
    dump = tmp_path / 'dump.yaml'
    rc, out, err = _cli('dump', 'bsmc_controller', '--output', str(dump))
    assert rc == 0, err
    doc = yaml.safe_load(dump.read_text())
    body = doc['/bsmc_controller']['ros__parameters']
    assert body['bsmc']['z']['c1'] == _get(live, 'bsmc.z.c1')
    assert body['law'] == 'bsmc' and body['plant']['dt'] == 0.001
    body['bsmc']['z']['c1'] = 5.5
    body['law'] = 'smc'
    edited = tmp_path / 'edited.yaml'
    edited.write_text(yaml.safe_dump(doc))
    rc, out, err = _cli('load', 'bsmc_controller', str(edited))
    assert rc == 0, err
    assert _get(live, 'bsmc.z.c1') == 5.5 and _get(live, 'law') == 'smc'
    body['bsmc']['z']['c1'] = 6.5
    body['bsmc']['x']['lam'] = -3.0
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(doc))
    rc, out, err = _cli('load', 'bsmc_controller', str(bad))
    assert rc == 2 and 'nothing changed' in err and len(err.strip().splitlines()) == 1
    assert _get(live, 'bsmc.z.c1') == 5.5
    # the file dump wrote (edited) is a valid --ros-args --params-file for a fresh node
    ctx = rclpy.Context()
    rclpy.init(args=['x', '--ros-args', '--params-file', str(edited)], context=ctx)
    try:
        node = ControllerNode(context=ctx)
        assert node.get_parameter('bsmc.z.c1').value == 5.5
        assert node.ctrl.params['law'] == 'smc'
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_executable_help_and_rejection_exit_codes(live):
    """As a process: --help exits 0; a rejected set exits 2 with one line, no traceback."""
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, '-m', 'quad_sim.apps.param', '--help'],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and 'dump' in res.stdout
    res = subprocess.run([sys.executable, '-m', 'quad_sim.apps.param', 'set',
                          'bsmc_controller', 'bsmc.phi.k1', '-2.0'],
                         capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and 'Traceback' not in res.stderr
    assert 'bsmc.phi.k1' in res.stderr
    res = subprocess.run([sys.executable, '-m', 'quad_sim.apps.param', 'frob', 'x'],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    assert time.monotonic() - t0 < 60


# --------------------------------------------------------------------------- the relay
@pytest.fixture(scope='module')
def relay(live):
    """A parameter relay for the session's ROS domain, in a private context of this process
    (as bag_recorder serves it in a graph), beside the live bsmc_controller."""
    from quad_sim.param_relay import ParamRelay
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    r = ParamRelay(ctx, nodes=['/bsmc_controller'])
    yield r
    r.close()
    rclpy.shutdown(context=ctx)


def test_relay_sets_without_ros_in_the_caller(live, relay):
    """With a relay serving the domain, quad_param set and get go through it: the caller loads
    no rclpy (it starts no DDS participant beside the running graph), the node's value
    changes, and the output is the direct call's; --direct makes the calls itself. The
    services of the node it was given at start are matched before any call."""
    client = relay.clients['/bsmc_controller']
    end = time.monotonic() + 10.0
    while not all(c.service_is_ready() for c in client.clients.values()):
        assert time.monotonic() < end, 'the relay never matched the services it was given'
        time.sleep(0.05)
    served = relay.served
    try:
        rc, out, err, ros = quad_param_process('set', 'bsmc_controller', 'bsmc.z.k1', '4.5')
        assert (rc, out, err, ros) == (0, 'set bsmc.z.k1 = 4.5\n', [], 'loaded none')
        assert _get(live, 'bsmc.z.k1') == 4.5
        rc, out, err, ros = quad_param_process('get', 'bsmc_controller', 'bsmc.z.k1')
        assert (rc, out, ros) == (0, '4.5\n', 'loaded none')
        assert relay.served == served + 2
        rc, out, err, ros = quad_param_process('set', 'bsmc_controller', 'bsmc.z.k1', '4.25',
                                         '--direct')
        assert (rc, out, ros) == (0, 'set bsmc.z.k1 = 4.25\n', 'loaded rclpy,yaml'), err
        assert relay.served == served + 2 and _get(live, 'bsmc.z.k1') == 4.25
    finally:
        _cli('set', 'bsmc_controller', 'bsmc.z.k1', repr(default_params()['bsmc.z.k1']),
             '--direct')


@pytest.mark.parametrize('argv, text', [
    (('set', 'bsmc_controller', 'bsmc.z.k2', '-1'), 'out of range'),
    (('set', 'bsmc_controller', 'bsmc.z.k2', 'nan'), 'bsmc.z.k2: must be finite, got nan'),
    (('set', 'bsmc_controller', 'plant.dt', '0.002'), 'read-only'),
    (('set', 'bsmc_controller', 'bsmc.z.kk', '1.0'),
     "no parameter 'bsmc.z.kk' (did you mean 'bsmc.z.k2'?)"),
    (('get', '/nope', 'x', '--timeout', '2'),
     'node /nope not found within the discovery timeout of 2 s'),
])
def test_relay_reports_bad_input_as_the_direct_call_does(live, relay, argv, text):
    """Through the relay, bad input exits 2 with the same one line, and nothing changes."""
    before = _all(live)
    served = relay.served
    rc, out, err, ros = quad_param_process(*argv)
    assert (rc, ros, relay.served) == (2, 'loaded none', served + 1)
    assert len(err) == 1 and err[0].startswith('quad_param: ') and text in err[0], err
    assert _all(live) == before


def test_relay_dump_and_load_use_the_callers_folder(live, relay, tmp_path):
    """dump -o and load take paths relative to the caller's working folder, not the
    relay's."""
    rc, out, err, ros = quad_param_process('dump', 'bsmc_controller', '-o', 'gains.yaml',
                                     cwd=tmp_path)
    assert (rc, ros) == (0, 'loaded none'), err
    doc = yaml.safe_load((tmp_path / 'gains.yaml').read_text())
    assert doc['/bsmc_controller']['ros__parameters']['bsmc']['z']['c1'] == _get(live,
                                                                              'bsmc.z.c1')
    rc, out, err, ros = quad_param_process('load', 'bsmc_controller', 'gains.yaml', cwd=tmp_path)
    assert (rc, ros) == (0, 'loaded none') and 'parameters on /bsmc_controller' in out, err


def test_relay_survives_bad_callers_and_turns_strangers_away(live, relay):
    """A caller that sends garbage or hangs up gets dropped and the relay serves the next;
    a caller of another protocol or other discovery settings is turned away (it then makes
    the calls itself); a second relay for the same domain is refused while the first
    lives."""
    import json
    import socket
    from quad_sim import param_relay
    for junk in (b'not json\n', b'{"protocol": 1', b''):
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(param_relay.address())
        s.sendall(junk)
        s.close()
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.connect(param_relay.address())
    s.sendall(json.dumps({'protocol': 99}).encode() + b'\n')
    assert json.loads(param_relay._read_line(s)) == {'refused': 'protocol 1 expected'}
    s.close()
    env = {k: os.environ.get(k, '') for k in param_relay.DISCOVERY_ENV}
    assert relay.handle({'protocol': 1, 'env': dict(env, ROS_STATIC_PEERS='10.0.0.1')}) == {
        'refused': 'discovery settings differ'}
    answer = relay.handle({'protocol': 1, 'env': env, 'command': 'frob', 'node': 'x',
                           'timeout': 1.0, 'elapsed': 0.0})
    assert answer['code'] == 2 and 'frob' in answer['error']
    with pytest.raises(param_relay.RelayBusy, match='another parameter relay serves'):
        param_relay.ParamRelay(None)
    rc, out, err, ros = quad_param_process('get', 'bsmc_controller', 'law')
    assert (rc, out, ros) == (0, _get(live, 'law') + '\n', 'loaded none'), err


def test_relay_and_recorder_refuse_bad_node_names(tmp_path):
    """A relay given a name that is no node name raises at once and leaves its address free;
    bag_recorder's relay_nodes parameter is checked with the others (exit 2, one line)."""
    from rclpy.parameter import Parameter
    from quad_sim.config import ConfigError
    from quad_sim.nodes.recorder import RecorderNode
    from quad_sim.param_relay import ParamRelay
    ctx = rclpy.Context()
    dom = fresh_domain()
    rclpy.init(context=ctx, domain_id=dom)
    try:
        with pytest.raises(param_cli.UsageError, match="'bad name' is not a valid node name"):
            ParamRelay(ctx, domain=dom, nodes=['/ok', 'bad name'])
        ParamRelay(ctx, domain=dom).close()     # the address was not kept
        with pytest.raises(ConfigError, match="relay_nodes: 'a/b' is not a node name"):
            RecorderNode(context=ctx, parameter_overrides=[
                Parameter('bag_path', value=str(tmp_path / 'bag')),
                Parameter('relay_nodes', value='plant_sim, a/b')])
    finally:
        rclpy.shutdown(context=ctx)


def test_the_front_end_knows_every_command():
    """quad_param's command names (kept in the front end, so that a call through the relay
    does not import the services module) are the commands the services module runs."""
    assert param_app.COMMAND_NAMES == tuple(param_cli.COMMANDS)


def test_without_a_relay_quad_param_makes_the_calls_itself():
    """In a domain no relay serves, quad_param starts a node of its own."""
    import socket
    from quad_sim import param_relay
    dom = fresh_domain()
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        with pytest.raises(ConnectionRefusedError):
            s.connect(param_relay.address(dom))
    rc, out, err, ros = quad_param_process('get', '/nobody', 'x', '--timeout', '1',
                                           env=dict(os.environ, ROS_DOMAIN_ID=str(dom)))
    assert (rc, ros) == (2, 'loaded rclpy,yaml')
