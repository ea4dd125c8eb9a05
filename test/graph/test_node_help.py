"""Every node answers --help as a real process: exit 0 without importing rclpy, with its usage,
its topics and every parameter it declares (type, default, unit, range). How quick it is
(the target: under 2 s) is a benchmark, `python -m quad_bsmc.apps.bench --part help`: a timed
assertion here failed at 2.10-2.45 s in a run niced beside a full test run."""

import os
import re
import subprocess
import sys
import pytest

import domains

def _spec_names(node):
    """Return the names of the parameters the node declares, from its interface module."""
    if node == 'plant_sim':
        from quad_sim.nodes.plant_spec import PLANT_NODE_SPECS as specs
    elif node == 'trajectory_generator':
        from quad_sim.nodes.trajectory_spec import TRAJ_SPECS as specs
    elif node == 'bag_recorder':
        from quad_sim.nodes.recorder_spec import REC_SPECS as specs
    else:
        from quad_bsmc.nodes.controller_spec import NODE_SPECS as specs
    return [s.name for s in specs]


# rows of the help's tables, cell by cell: (direction, topic, type, QoS) and
# (name, type, default, unit, range); defaults as config/ gives them
EXPECTED = {
    'plant_sim': (
        [('publishes', 'odom', 'nav_msgs/msg/Odometry', 'DATA'),
         ('publishes', '/clock', 'rosgraph_msgs/msg/Clock', 'DATA'),
         ('subscribes', 'rotor_cmd', 'sensor_msgs/msg/JointState', 'DATA')],
        [('plant.dt', 'double', '0.001', 's', '[1e-05, 0.1]'),
         ('vehicle.omega_max', 'double', '4300.0', 'rad/s', '[1, 100000]'),
         ('odom_noise.seed', 'integer', '1', '-', '[0, 2147483647]'),
         ('lockstep', 'bool', 'true', '-', 'true|false'),
         ('plant.model', 'string', 'full', '-', 'full|paper'),
         ('wind.amplitude', 'double[3]', '[2.0, 3.0, 5.0]', 'm/s^2', '[0, 100]')]),
    'trajectory_generator': (
        [('publishes', 'reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory', 'LATCHED'),
         ('publishes', 'reference_path', 'nav_msgs/msg/Path', 'LATCHED'),
         ('subscribes', '/clock', 'rosgraph_msgs/msg/Clock', 'DATA')],
        [('trajectory.kind', 'string', 'circle', '-', 'setpoint|circle|figure8|helix'),
         ('trajectory.radius', 'double', '1.0', 'm', '[-1e+06, 1e+06]'),
         ('horizon', 'integer', '100', '-', '[1, 100000]')]),
    'bag_recorder': (
        [('subscribes', 'controller_state', 'std_msgs/msg/Float64MultiArray', 'DATA'),
         ('subscribes', '/parameter_events', 'rcl_interfaces/msg/ParameterEvent', 'EVENTS')],
        [('bag_path', 'string', "''", '-', 'any'),
         ('compression', 'string', 'zstd', '-', 'zstd|lz4|none'),
         ('drain_time', 'double', '0.5', 's', '[0, 60]')]),
    'bsmc_controller': (
        [('publishes', 'rotor_cmd', 'sensor_msgs/msg/JointState', 'DATA'),
         ('subscribes', 'odom', 'nav_msgs/msg/Odometry', 'DATA'),
         ('subscribes', 'reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory', 'LATCHED')],
        [('bsmc.z.k1', 'double', '0.5', 'm/s^2', '[0, 1000]'),
         ('bsmc.phi.k1', 'double', '1.0', 'rad/s^2', '[0, 1000]'),
         ('ctrl_mass', 'bool', 'true', '-', 'true|false'),
         ('plant.dt', 'double', '0.001', 's', '[1e-05, 0.1]')]),
}


def _rows(text, header):
    """Return the rows (cells split at 2+ spaces) of the table under the line starting with
    header, up to the next blank line."""
    lines = text.splitlines()
    i = next(i for i, line in enumerate(lines) if line.startswith(header))
    out = []
    for line in lines[i + 1:]:
        if not line.strip():
            break
        out.append(tuple(re.split(r'\s{2,}', line.strip())))
    return out


@pytest.mark.parametrize('node', sorted(EXPECTED))
def test_node_help_needs_no_ros_and_lists_every_parameter(node):
    """NODE --help: exit 0, nothing on stderr but the import log, no
    rclpy among the imported modules; the usage line; the topics and the parameter rows
    above cell by cell; and exactly the parameters the node declares, in its order."""
    env = dict(os.environ, PYTHONPROFILEIMPORTTIME='1', ROS_DOMAIN_ID=str(domains.take()))
    exe = os.path.join(os.path.dirname(sys.executable), node)
    res = subprocess.run([exe, '--help'], env=env, capture_output=True, text=True, timeout=30)
    assert res.returncode == 0, res.stderr[-2000:]
    imported = {line.split('|')[-1].strip() for line in res.stderr.splitlines()
                if line.startswith('import time:')}
    assert 'quad_sim.cli' in imported   # the import log is there
    assert not {m for m in imported if m == 'rclpy' or m.startswith('rclpy.')}
    assert all(line.startswith('import time:') for line in res.stderr.splitlines())
    assert res.stdout.startswith(f'usage: {node} [--help] [--ros-args ')
    topics, params = EXPECTED[node]
    got_topics = [r[:4] for r in _rows(res.stdout, 'topics')]
    assert set(topics) <= set(got_topics)
    table = _rows(res.stdout, 'parameters')
    assert table[0] == ('name', 'type', 'default', 'unit', 'range', 'description')
    by_name = {r[0]: r for r in table[1:]}
    for row in params:
        assert by_name[row[0]][:5] == row
    assert [r[0] for r in table[1:]] == _spec_names(node)
    assert all(len(r) == 6 for r in table[1:])   # a description on every row
    assert f'parameters ({len(table) - 1}, with the defaults the node declares; ' in res.stdout
    assert re.search(r'^exit codes: 0 ', res.stdout, re.M)


def test_help_after_other_arguments_and_not_after_ros_args():
    """--help anywhere before --ros-args answers; quad_sim.cli.help_requested reads only our
    part of the command line (after --ros-args, rclpy's parser owns the arguments)."""
    from quad_sim.cli import help_requested
    assert help_requested(['plant_sim', 'x', '-h'])
    assert help_requested(['plant_sim', '--help', '--ros-args', '-p', 'duration:=1.0'])
    assert not help_requested(['plant_sim', '--ros-args', '-p', 'duration:=1.0'])
    assert not help_requested(['plant_sim', '--ros-args', '--help'])
    assert not help_requested(['--help'])   # the program name is not an argument


def test_closed_stdout_ends_help_quietly():
    """plant_sim --help into a pipe whose reader is gone (| head that has quit): exit 0, no
    traceback."""
    exe = os.path.join(os.path.dirname(sys.executable), 'plant_sim')
    r, w = os.pipe()
    os.close(r)
    try:
        res = subprocess.run([exe, '--help'], stdout=w, stderr=subprocess.PIPE, text=True,
                             timeout=30)
    finally:
        os.close(w)
    assert res.returncode == 0
    assert res.stderr == ''
