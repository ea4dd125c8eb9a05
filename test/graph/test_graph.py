"""Whole-graph tests: the four real processes against the in-process cores."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

import domains
from procs import processes_of_run

from quad_bsmc import closed_loop, metrics
from quad_bsmc.controllers import default_params
from quad_bsmc.record import Record
from quad_sim.cli import PARAMS_GATE_ENV
from quad_sim.config import defaults, PLANT_SPECS, VEHICLE_SPECS
from quad_sim.scenarios import get_scenario

DURATION = 3.0
STEP_TOPICS = ('/odom', '/rotor_cmd', '/rotor_speeds', '/disturbance', '/attitude_reference',
               '/controller_state', '/clock')


def _bringup(tmp_path, *extra, name='run'):
    env = dict(os.environ)
    cmd = [sys.executable, '-m', 'quad_bsmc.apps.bringup', '--scenario', 'circle', '--duration',
           str(DURATION), '--bag-dir', str(tmp_path), '--bag-name', name, '--json', '--quiet',
           '--domain-id', str(domains.take()), *extra]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)


def _json_of(stdout):
    """Return the JSON object printed after the bag line, parsed strictly (no NaN)."""
    def no_constants(name):
        raise AssertionError(f'{name} is not JSON')
    return json.loads(stdout[stdout.index('{'):], parse_constant=no_constants)


def _our_processes(marker):
    out = subprocess.run(['ps', '-eo', 'args'], capture_output=True, text=True).stdout
    return [ln for ln in out.splitlines() if marker in ln and 'ps -eo' not in ln]


@pytest.fixture(scope='module')
def graph_run(tmp_path_factory):
    """Fly the circle for DURATION s through the four processes."""
    tmp = tmp_path_factory.mktemp('graph')
    res = _bringup(tmp)
    return tmp, res


def test_graph_run_succeeds_and_leaves_nothing_running(graph_run):
    """Given a short circle, when quad_bringup runs it, then it exits 0, prints the bag
    path and no node process of that run is left."""
    tmp, res = graph_run
    assert res.returncode == 0, res.stderr[-2000:]
    assert f'bag: {tmp / "run"}' in res.stdout
    assert _our_processes(str(tmp)) == []


def test_graph_metrics_equal_in_process_run(graph_run):
    """The metrics read back from the bag equal the in-process core run to 1e-6 relative
    (in fact exactly: both see the same bits)."""
    tmp, res = graph_run
    m_graph = _json_of(res.stdout)
    veh = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
    pl = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
    scn = get_scenario('circle').with_(duration=DURATION)
    log = closed_loop.run(scn, veh, pl, default_params())
    m_core = metrics.from_log(log, dict(veh, **{'vehicle.mass': scn.mass}))
    for axis, val in m_core['iae'].items():
        assert m_graph['iae'][axis] == pytest.approx(val, rel=1e-6, abs=0.0), axis
        assert m_graph['ise'][axis] == pytest.approx(m_core['ise'][axis], rel=1e-6)
    assert m_graph['max_rotor_speed'] == pytest.approx(m_core['max_rotor_speed'], rel=1e-9)
    assert m_graph['duration_s'] == pytest.approx(DURATION)
    assert m_graph['diverged'] is False
    # a run under the 5 s chattering window has no chattering index: null, not NaN
    assert DURATION < metrics.CHATTER_T0 and m_graph['chattering_index'] is None
    assert np.isnan(m_core['chattering_index'])


def test_graph_bag_counts_and_types(graph_run):
    """The bag holds exactly one message per step on every per-step topic, with the
    types of docs/INTERFACES.md, read by the rosbags library (a reader we did not write)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    tmp, _ = graph_run
    n = int(round(DURATION / 0.001))
    with Reader(tmp / 'run') as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        assert reader.start_time == 0
        # the rotor JointStates decode with rosbags too: effort = b w^2 [N m]
        conns = [c for c in reader.connections if c.topic in ('/rotor_cmd', '/rotor_speeds')]
        seen = 0
        for conn, t, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            assert list(msg.name) == ['rotor_1', 'rotor_2', 'rotor_3', 'rotor_4']
            b = 1.14e-07
            assert list(msg.effort) == pytest.approx([b * w * w for w in msg.velocity])
            seen += 1
            if seen >= 20:
                break
        assert seen == 20
    for topic in STEP_TOPICS:
        assert counts[topic] == n, topic
    assert counts['/reference'] >= n // 100
    assert types['/odom'] == 'nav_msgs/msg/Odometry'
    assert types['/reference'] == 'trajectory_msgs/msg/MultiDOFJointTrajectory'
    assert types['/rotor_cmd'] == 'sensor_msgs/msg/JointState'
    assert types['/controller_state'] == 'std_msgs/msg/Float64MultiArray'
    info = yaml.safe_load((tmp / 'run' / 'run_info.yaml').read_text())
    assert info['scenario'] == 'circle' and info['diverged'] is False


def test_graph_two_runs_identical(graph_run, tmp_path):
    """Two runs of the same scenario give identical metrics (lockstep is deterministic)."""
    _, res1 = graph_run
    res2 = _bringup(tmp_path, name='again')
    assert res2.returncode == 0, res2.stderr[-2000:]
    m1, m2 = _json_of(res1.stdout), _json_of(res2.stdout)
    assert m1['iae'] == m2['iae']
    assert m1['chattering_index'] == m2['chattering_index'] or (
        m1['chattering_index'] != m1['chattering_index'])


def test_bringup_rejects_bad_input_before_starting(tmp_path):
    """Bad options give one line and exit 2, and nothing is written: an option checked only
    once the nodes were starting (quad_sim.graph.prestart: the scenario, the mass, the params
    file, the law) ends them before their gate opened, and none is left."""
    for extra, text in ((('--scenario', 'nope'), 'unknown scenario'),
                        (('--mass', '-1'), '--mass'),
                        (('--params-file', str(tmp_path / 'missing.yaml')), 'file not found'),
                        (('--law', 'nope'), "--law: unknown law 'nope'"),
                        (('--domain-id', '300'), '--domain-id')):
        res = subprocess.run([sys.executable, '-m', 'quad_bsmc.apps.bringup', '--bag-dir',
                              str(tmp_path), *extra], capture_output=True, text=True,
                             timeout=120)
        assert res.returncode == 2, res.stderr
        assert text in res.stderr
        assert 'Traceback' not in res.stderr
        assert len(res.stderr.strip().splitlines()) == 1
        assert processes_of_run(None, str(tmp_path)) == []
    assert list(tmp_path.iterdir()) == []


def test_bringup_reaches_the_start_of_its_nodes_without_numpy():
    """quad_bringup starts its nodes (quad_sim.graph.prestart) with only its own module and
    what it imports loaded: none of numpy, numba, SciPy or rclpy, whose imports would come
    before every node's start (numpy alone 0.14 s here)."""
    code = ('import sys\n'
            'import quad_bsmc.apps.bringup\n'
            'from quad_sim.graph import prestart\n'
            'print(sorted(m for m in ("numpy", "numba", "scipy", "rclpy") if m in sys.modules))\n')
    res = subprocess.run([sys.executable, '-P', '-c', code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip() == '[]'


def test_gated_node_without_its_line_ends_before_ros(tmp_path):
    """A node started to wait for its parameters (PARAMS_GATE_ENV) whose supervisor ended
    first (end of file on stdin, or another line) exits 2 without a word and without having
    made a ROS context: no log file is written."""
    for stdin in ('', 'something else\n'):
        env = dict(os.environ, **{PARAMS_GATE_ENV: '1', 'ROS_LOG_DIR': str(tmp_path / 'log')})
        res = subprocess.run([sys.executable, '-m', 'quad_sim.nodes.trajectory'], input=stdin,
                             env=env, capture_output=True, text=True, timeout=120)
        assert (res.returncode, res.stdout, res.stderr) == (2, '', '')
    assert not (tmp_path / 'log').exists()


def test_graph_with_noise_delay_and_lag_equals_in_process(tmp_path):
    """Given the scenario with motor lag, odometry noise and delay (all_bsmc), the graph
    gives, bit for bit, the odometry and true state of the in-process loop: plant_sim seeds
    the same generator, draws in the same order and delays by the same steps; ground_truth
    holds one message per step and the metrics (on the true state) agree to 1e-6."""
    from rosbags.rosbag2 import Reader
    from quad_bsmc.analysis import bag_metrics, load_run
    dur = 2.0
    env = dict(os.environ)
    res = subprocess.run([sys.executable, '-m', 'quad_bsmc.apps.bringup', '--scenario', 'all_bsmc',
                          '--duration', str(dur), '--bag-dir', str(tmp_path), '--bag-name',
                          'sensed', '--quiet'], env=env, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    bag = tmp_path / 'sensed'
    run = load_run(str(bag))
    veh = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
    pl = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
    scn = get_scenario('all_bsmc').with_(duration=dur)
    assert scn.odom_delay > 0 and scn.odom_noise['pos_std'] > 0 and scn.tau_m > 0
    log = closed_loop.run(scn, veh, pl, default_params())
    assert run.truth is not None and run.truth.shape == log.truth.shape
    assert (run.meas == log.meas).all()
    assert (run.truth == log.truth).all()
    assert abs(run.meas[:, 0:3] - run.truth[:, 0:3]).max() > 3 * scn.odom_noise['pos_std']
    m_core = metrics.from_log(log, dict(veh, **{'vehicle.mass': scn.mass,
                                                'vehicle.tau_m': scn.tau_m}))
    m_bag = bag_metrics(str(bag))
    for axis, val in m_core['iae'].items():
        assert m_bag['iae'][axis] == pytest.approx(val, rel=1e-6, abs=0.0), axis
    # one record type from both: the same per-step arrays under the same names
    assert type(run) is type(log) is Record
    for name in ('t', 'ref', 'att_ref', 'rotor_speeds', 'saturated', 'rotor_cmd', 'sliding'):
        np.testing.assert_array_equal(getattr(run, name), getattr(log, name), err_msg=name)
    assert metrics.max_rel_diff(m_bag, metrics.from_log(log)) <= 1e-6
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/ground_truth'] == counts['/odom'] == int(round(dur / 0.001))


def test_quad_param_during_a_flight_goes_through_the_recorders_relay(tmp_path):
    """Given a lockstep flight under way, when quad_param sets a gain, then bag_recorder's
    parameter relay makes the call (quad_param loads no rclpy: no participant joins the
    running graph), the controller takes the value and the bag holds the change."""
    from quad_bsmc.analysis import load_run
    from recorded_run import quad_param_process
    dom = domains.take()
    env = dict(os.environ, ROS_DOMAIN_ID=str(dom))
    cmd = [sys.executable, '-m', 'quad_bsmc.apps.bringup', '--scenario', 'circle', '--duration',
           '10', '--bag-dir', str(tmp_path), '--bag-name', 'run', '--domain-id', str(dom)]
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True)
    seen = []
    try:
        for line in p.stdout:
            seen.append(line)
            if 'step 0 now' in line:
                break
        assert 'step 0 now' in seen[-1], ''.join(seen[-20:])
        rc, out, err, ros = quad_param_process('set', 'bsmc_controller', 'bsmc.z.k1', '4.5',
                                               env=env)
        rest = p.stdout.read()
        code = p.wait(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        p.stdout.close()
    assert (rc, out, ros) == (0, 'set bsmc.z.k1 = 4.5\n', 'loaded none'), err
    assert code == 0, rest[-3000:]
    changes = [(node, name, value) for _, node, name, value in
               load_run(str(tmp_path / 'run')).param_events]
    assert ('/bsmc_controller', 'bsmc.z.k1', 4.5) in changes, changes
