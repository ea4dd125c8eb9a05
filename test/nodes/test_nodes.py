"""Node tests in-process: a private context, bounded spins, no sleeps."""

import math

import numpy as np
import pytest
import rclpy
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_bsmc.nodes.controller import ControllerNode
from quad_bsmc.controllers import Controller, default_params
from quad_sim import model as qm
from quad_sim.cdr import stamp_ns
from quad_sim.frames import N_ODOM, odom_to_state, state_to_odom
from quad_sim.messages import odom_msg, reference_msg, reference_rows
from quad_sim.ros_common import DATA_QOS, LATCHED_QOS
from quad_sim.trajectories import N_REF, TRAJ_CIRCLE, traj_eval

DT_NS = 1_000_000


def _controller_graph(overrides=()):
    """Yield (controller, executor, publishers, rotor_cmd messages): the controller node
    (parameter overrides) and a tester node on one executor, in a private context."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ctrl = ControllerNode(context=ctx, parameter_overrides=list(overrides))
    tester = rclpy.create_node('tester', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(ctrl)
    ex.add_node(tester)
    got = []
    tester.create_subscription(JointState, 'rotor_cmd', got.append, DATA_QOS)
    pubs = {
        'odom': tester.create_publisher(Odometry, 'odom', DATA_QOS),
        'ref': tester.create_publisher(MultiDOFJointTrajectory, 'reference', LATCHED_QOS),
    }
    yield ctrl, ex, pubs, got
    ex.shutdown()
    ctrl.destroy_node()
    tester.destroy_node()
    rclpy.shutdown(context=ctx)


@pytest.fixture()
def graph():
    """A private context with the controller node and a tester node on one executor."""
    yield from _controller_graph()


def _spin_until(ex, cond, timeout=10.0):
    """Spin in bounded steps until cond() holds or the timeout passes."""
    import time
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    return cond()


def _wait_matched(ex, pubs):
    assert _spin_until(ex, lambda: all(p.get_subscription_count() >= 1
                                       for p in pubs.values()))


def _reference(k0, n=100):
    rows = np.empty((n, N_REF))
    tp = np.array([1.0, 0.5, 3.0, 0.5])
    for i in range(n):
        traj_eval(TRAJ_CIRCLE, tp, ((k0 + i) * DT_NS) * 1e-9, rows[i])
    return reference_msg(rows, k0 * DT_NS, DT_NS)


def _state(k):
    s = qm.initial_state()
    s[qm.Z] = 0.5 + 0.001 * k
    s[qm.PHI] = 0.02
    s[qm.WY] = 0.1
    return s


def test_controller_node_answers_each_state_like_the_core(graph):
    """Given reference chunk and states, the node's rotor_cmd equals the core controller's
    output for the same decoded message, stamp for stamp."""
    ctrl, ex, pubs, got = graph
    _wait_matched(ex, pubs)
    ref_msg = _reference(0)
    pubs['ref'].publish(ref_msg)
    refs = dict(reference_rows(ref_msg))
    core = Controller(default_params(), 0.001)
    o = np.empty(N_ODOM)
    for k in range(5):
        state_to_odom(_state(k), qm.MODEL_FULL, o)
        pubs['odom'].publish(odom_msg(o, k * DT_NS))
        assert _spin_until(ex, lambda: len(got) == k + 1)
        meas = np.empty(12)
        odom_to_state(o, meas)
        expect = core.update(k * 1e-3, meas, refs[k * DT_NS]).rotor_speeds
        assert stamp_ns(got[-1].header.stamp) == k * DT_NS
        assert got[-1].name == ['rotor_1', 'rotor_2', 'rotor_3', 'rotor_4']
        np.testing.assert_array_equal(np.array(got[-1].velocity), expect)


def test_controller_node_refuses_non_finite_odom_and_holds(graph):
    """A NaN in any odometry field is refused and counted; the answer is the held (hover)
    command, finite and non-negative."""
    ctrl, ex, pubs, got = graph
    _wait_matched(ex, pubs)
    pubs['ref'].publish(_reference(0))
    o = np.empty(N_ODOM)
    state_to_odom(_state(0), qm.MODEL_FULL, o)
    for i in range(N_ODOM):
        bad = o.copy()
        bad[i] = math.nan if i % 2 else math.inf
        pubs['odom'].publish(odom_msg(bad, i * DT_NS))
        assert _spin_until(ex, lambda: len(got) == i + 1)
        w = np.array(got[-1].velocity)
        assert np.all(np.isfinite(w)) and np.all(w >= 0.0)
    assert ctrl.refused_odom.count == N_ODOM
    p = default_params()
    hover = math.sqrt(p['vehicle.mass'] * p['vehicle.g'] / (4 * p['vehicle.k_thrust']))
    np.testing.assert_allclose(got[0].velocity, [hover] * 4, rtol=1e-12)


def test_rejected_parameter_set_changes_nothing(graph):
    """NaN, negative, out-of-range, wrong type and unknown names are rejected with a reason
    and the old values stay."""
    ctrl, ex, pubs, got = graph
    before = ctrl.get_parameter('bsmc.z.k1').value
    cases = [Parameter('bsmc.z.k1', value=math.nan), Parameter('bsmc.z.k1', value=-1.0),
             Parameter('bsmc.z.k1', value=1e9), Parameter('bsmc.z.k1', value='big'),
             Parameter('law', value='pid')]
    for p in cases:
        try:
            res = ctrl.set_parameters([p])[0]
            ok = res.successful
        except Exception:  # noqa: B902  rclpy raises on a type change of a typed parameter
            ok = False
        assert not ok, p.name
        assert ctrl.get_parameter('bsmc.z.k1').value == before
        assert ctrl.ctrl.params['bsmc.z.k1'] == before
    res = ctrl.set_parameters_atomically([Parameter('bsmc.x.c1', value=0.0),
                                          Parameter('bsmc.x.lam', value=0.0)])
    assert not res.successful and 'c1 + lam' in res.reason
    assert ctrl.ctrl.params['bsmc.x.c1'] == default_params()['bsmc.x.c1']


def test_law_switch_takes_effect_at_next_step(graph):
    """Switching law to smc while running: the next command equals the SMC core's."""
    ctrl, ex, pubs, got = graph
    _wait_matched(ex, pubs)
    ref_msg = _reference(0)
    pubs['ref'].publish(ref_msg)
    refs = dict(reference_rows(ref_msg))
    res = ctrl.set_parameters([Parameter('law', value='smc'),
                               Parameter('smc.z.k1', value=3.0)])
    assert all(r.successful for r in res)
    core = Controller(dict(default_params(), law='smc', **{'smc.z.k1': 3.0}), 0.001)
    o = np.empty(N_ODOM)
    state_to_odom(_state(0), qm.MODEL_FULL, o)
    pubs['odom'].publish(odom_msg(o, 0))
    assert _spin_until(ex, lambda: len(got) == 1)
    meas = np.empty(12)
    odom_to_state(o, meas)
    np.testing.assert_array_equal(got[0].velocity, core.update(0.0, meas, refs[0]).rotor_speeds)


@pytest.fixture(params=[True, False], ids=['lockstep', 'realtime'])
def mode_graph(request):
    """The controller (lockstep or real time, failsafe_stale 0.05 s) and a tester node."""
    for g in _controller_graph([Parameter('lockstep', value=request.param),
                                Parameter('failsafe_stale', value=0.05)]):
        yield (request.param,) + g


def _publish_states(pubs, ks):
    o = np.empty(N_ODOM)
    for k in ks:
        state_to_odom(_state(k), qm.MODEL_FULL, o)
        pubs['odom'].publish(odom_msg(o, k * DT_NS))


def _settle(ex, got):
    """Spin until no answer came for 0.5 s (bounded: 20 s)."""
    import time
    end, last, quiet = time.monotonic() + 20.0, -1, time.monotonic()
    while time.monotonic() < end and time.monotonic() - quiet < 0.5:
        ex.spin_once(timeout_sec=0.05)
        if len(got) != last:
            last, quiet = len(got), time.monotonic()


def test_realtime_controller_answers_no_backlog_older_than_failsafe_stale(mode_graph):
    """Given 200 states published while the controller does not run (a stall), a lockstep
    controller answers all of them in order; a real-time one (the plant would not apply an
    answer more than failsafe_stale = 50 steps behind its present) only the newest 51, its
    odometry queue's depth. Given 150 states over 150 ms that wait for their reference, the
    lockstep one answers all; the real-time one only those at most 50 ms older than the
    newest (99..149 ms) and counts the other 99 as skipped."""
    lockstep, ctrl, ex, pubs, got = mode_graph
    _wait_matched(ex, pubs)
    pubs['ref'].publish(_reference(0, 300))
    assert _spin_until(ex, lambda: len(ctrl.refs) == 300)
    _publish_states(pubs, range(200))
    _settle(ex, got)
    stamps = [stamp_ns(m.header.stamp) // DT_NS for m in got]
    assert stamps == (list(range(200)) if lockstep else list(range(149, 200)))
    got.clear()
    for k0 in (300, 350, 400):   # states of 300..449 ms, before their reference
        _publish_states(pubs, range(k0, k0 + 50))
        assert _spin_until(ex, lambda: len(ctrl.pending_odom) == k0 - 250)
    assert got == []
    pubs['ref'].publish(_reference(300, 200))
    _settle(ex, got)
    stamps = [stamp_ns(m.header.stamp) // DT_NS for m in got]
    assert stamps == (list(range(300, 450)) if lockstep else list(range(399, 450)))
    assert ctrl.skipped_odom == (0 if lockstep else 99)
