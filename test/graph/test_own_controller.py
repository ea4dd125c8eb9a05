"""
A controller of one's own in the loop (issue 14): quad_bringup --controller-cmd starts the
template examples/pd_controller.py in place of bsmc_controller, supervises, records and stops
it; its bag analyses from odom, reference and rotor_speeds alone.
"""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import domains

from quad_bsmc import analysis

EXAMPLE = Path(__file__).resolve().parents[2] / 'examples' / 'pd_controller.py'
DURATION = 3.0
COMMAND = f'{sys.executable} {EXAMPLE}'
UNAVAILABLE = [f'{k}.{p}' for k in ('iae', 'ise', 'itae') for p in ('phi', 'theta', 'total')]


def _bringup(tmp_path, *extra, timeout=300):
    cmd = [sys.executable, '-m', 'quad_bsmc.apps.bringup', '--bag-dir', str(tmp_path),
           '--bag-name', 'mine', '--quiet', '--domain-id', str(domains.take()), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope='module')
def own_run(tmp_path_factory):
    """The circle for DURATION s with the example controller, lockstep."""
    tmp = tmp_path_factory.mktemp('own')
    res = _bringup(tmp, '--controller-cmd', COMMAND, '--scenario', 'circle', '--duration',
                   str(DURATION), '--json')
    return tmp / 'mine', res


def test_own_controller_flies_the_circle_and_is_stopped(own_run):
    """The example flies the 3 s circle in lockstep: exit 0, every step answered, the position
    error falls below 0.15 m by the end (0.077 m measured) after the take-off from the
    ground; run_info.yaml names the command, run_params.yaml gives every node use_sim_time
    and the run's vehicle ('/**') and has no bsmc_controller section; no process is left."""
    bag, res = own_run
    assert res.returncode == 0, res.stderr[-3000:]
    info = yaml.safe_load((bag / 'run_info.yaml').read_text())
    assert info['law'] == 'controller_cmd' and info['controller_cmd'] == COMMAND
    assert info['steps'] == int(DURATION * 1000)
    assert 'controller command pd_controller.py' in info['peak_rss_mib']
    params = yaml.safe_load((bag / 'run_params.yaml').read_text())
    assert list(params)[0] == '/**' and 'bsmc_controller' not in params
    shared = params['/**']['ros__parameters']
    assert shared['use_sim_time'] is True and shared['vehicle']['mass'] == 1.5
    run = analysis.load_run(str(bag))
    assert len(run.t) == int(DURATION * 1000) and run.missing == ('attitude_reference',
                                                                  'controller_state')
    err = np.linalg.norm(run.state[:, 0:3] - run.ref[:, 0:3], axis=1)
    assert err[-1] < 0.15 and np.all(err[run.t >= 2.5] < 0.25), err[-1]
    assert float(np.abs(run.state[:, 6:8]).max()) < 0.5
    ps = subprocess.run(['ps', '-eo', 'args'], capture_output=True, text=True).stdout
    assert [ln for ln in ps.splitlines() if str(EXAMPLE) in ln and 'ps -eo' not in ln] == []


def test_own_controller_bag_has_null_attitude_and_saturation(own_run):
    """quad_bringup's and quad_analyze's --json: the attitude errors and totals and the
    saturation fractions are null with their reasons; the position errors are numbers."""
    bag, res = own_run
    assert res.returncode == 0, res.stderr[-3000:]
    printed = json.loads(res.stdout[res.stdout.index('{'):])
    out = subprocess.run([sys.executable, '-m', 'quad_bsmc.apps.analyze', str(bag), '--json'],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    for m in (printed, json.loads(out.stdout)):
        for key in UNAVAILABLE:
            part, axis = key.split('.')
            assert m[part][axis] is None, key
            assert m['not_available'][key].startswith('no attitude_reference in the bag')
        for key in ('saturation_fraction', 'saturation_upper', 'saturation_lower'):
            assert m[key] is None
            assert m['not_available'][key].startswith('no controller_state in the bag')
        assert 0.0 < m['iae']['x'] + m['iae']['y'] + m['iae']['z'] < 6.0
        assert 0.0 < m['max_rotor_speed'] < 4300.0 and m['duration_s'] == DURATION


@pytest.mark.parametrize('extra, text', [
    (('--controller-cmd', ''), '--controller-cmd: empty command'),
    (('--controller-cmd', 'no_such_program_x1 --flag'), "'no_such_program_x1': no such program"),
    (('--controller-cmd', 'python3 "unclosed'), '--controller-cmd: No closing quotation'),
    (('--controller-cmd', 'python3', '--law', 'smc'), '--law: not with --controller-cmd'),
])
def test_controller_cmd_bad_input_exit_2_before_starting(tmp_path, extra, text):
    """A bad command or an option of bsmc_controller's: one line, exit 2, nothing written."""
    res = _bringup(tmp_path, *extra, timeout=120)
    assert res.returncode == 2, res.stderr
    assert text in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert list(tmp_path.iterdir()) == []


WALL_STAMPER = '''
import sys, time
import rclpy
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

rclpy.init(args=sys.argv)
node = rclpy.create_node('wall_stamper')
qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
pub = node.create_publisher(JointState, 'rotor_cmd', qos)


def answer(msg):
    cmd = JointState(name=[f'rotor_{i}' for i in range(1, 5)], velocity=[1000.0] * 4)
    cmd.header.stamp.sec, cmd.header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
    pub.publish(cmd)


node.create_subscription(Odometry, 'odom', answer, qos)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
'''


@pytest.mark.bag_contract(skip='the run ends at step 0: no command matched a state')
def test_wall_clock_stamps_are_named_not_called_silence(tmp_path):
    """A controller that answers every state but stamps rotor_cmd with the wall clock (the
    issue's case) ends the lockstep run with the count of commands whose stamps matched no
    state, the latest and the expected stamp, and the stamping rule; not 'silent node'."""
    script = tmp_path / 'wall_stamper.py'
    script.write_text(WALL_STAMPER)
    res = _bringup(tmp_path / 'bags', '--controller-cmd', f'{sys.executable} {script}',
                   '--scenario', 'setpoint', '--duration', '1', '--timeout', '1')
    assert res.returncode == 1, res.stderr[-3000:]
    line = [ln for ln in res.stderr.splitlines() if ln.startswith('quad_bringup: plant_sim')]
    assert len(line) == 1, res.stderr[-3000:]
    assert re.fullmatch(
        r'quad_bringup: plant_sim exited with code 3 \(timed out waiting for a peer\): no '
        r'rotor_cmd for t = 0\.000 s within 1 s: 1 rotor_cmd with stamps matching no state: '
        r'latest \d{10}\.\d+ s, expected 0\.000 s; stamp with the odometry\'s header\.stamp '
        r'\(from wall_stamper\); stopped every node', line[0]), line[0]
    assert 'silent node' not in res.stderr
