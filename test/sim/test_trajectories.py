"""
Tests of the reference trajectories (docs/MODEL.md 5) and the odometry frame conversions.

Oracle: every analytic derivative equals the central finite difference of the one below it,
with a tolerance from the difference formula's truncation and rounding errors.
"""

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_sim import frames
from quad_sim import model as qm
from quad_sim import trajectories as tr
from quad_sim.nodes.launch import PROCESS_ENV

# kind -> shape parameters: the scenario values of docs/MODEL.md 5 and a second, faster set
SHAPES = [
    ('setpoint', {'x': 2.0, 'y': 2.0, 'z': 4.0, 'yaw': 0.5}),
    ('circle', {'radius': 1.0, 'omega': 0.5, 'z': 3.0, 'yaw': 0.5}),
    ('circle', {'radius': 2.5, 'omega': 1.3, 'z': -1.0, 'yaw': -2.0}),
    ('figure8', {'ax': 2.0, 'ay': 1.0, 'omega': 0.5, 'z': 2.0, 'yaw': 0.5}),
    ('figure8', {'ax': 0.7, 'ay': 1.9, 'omega': 1.1, 'z': 5.0, 'yaw': 3.0}),
    ('helix', {'radius': 1.0, 'omega': 0.5, 'vz': 0.1, 'yaw': 0.5}),
    ('helix', {'radius': 1.7, 'omega': 0.9, 'vz': -0.4, 'yaw': 1.0}),
]
TIMES = (0.0, 0.37, 2.9, 7.0, 31.4)

# (lower block, derivative block, size)
PAIRS = [
    (tr.R_P, tr.R_V, 3),
    (tr.R_V, tr.R_A, 3),
    (tr.R_A, tr.R_J, 3),
    (tr.R_J, tr.R_S, 3),
    (tr.R_PSI, tr.R_DPSI, 1),
    (tr.R_DPSI, tr.R_DDPSI, 1),
]


def ref_at(kind_id, tp, t):
    """Return the reference array (N_REF,) at t."""
    out = np.full(tr.N_REF, np.nan)
    tr.traj_eval(kind_id, tp, t, out)
    return out


def amplitude_and_rate(kind, shape):
    """Return (largest sine amplitude [m], largest angular frequency [rad/s])."""
    if kind == 'setpoint':
        return 0.0, 0.0
    if kind == 'figure8':
        return max(shape['ax'], shape['ay']), 2.0 * shape['omega']
    return shape['radius'], shape['omega']


@pytest.mark.parametrize('kind, shape', SHAPES)
@pytest.mark.parametrize('t', TIMES)
def test_every_derivative_is_the_central_difference_of_the_lower_one(kind, shape, t):
    """Velocity, acceleration, jerk, snap, yaw rate and yaw acceleration agree with FD."""
    kind_id, tp = tr.trajectory_array(kind, shape)
    h = 1e-4
    lo, hi = ref_at(kind_id, tp, t - h), ref_at(kind_id, tp, t + h)
    mid = ref_at(kind_id, tp, t)
    amp, w = amplitude_and_rate(kind, shape)
    for n, (low, der, size) in enumerate(PAIRS[:4]):
        fd = (hi[low:low + size] - lo[low:low + size]) / (2.0 * h)
        # truncation h^2/6 |f'''| (f = n-th derivative, |f'''| <= amp w^(n+3)), rounding
        # 4 eps |f| / h with |f| <= amp w^n + offset (z, R, vz t), where the sine's argument
        # w t carries its own rounding eps w |t| (so amp w^n (1 + w |t|))
        mag = amp * w ** n * (1.0 + w * abs(t)) + (10.0 + abs(t) if n == 0 else 1.0)
        tol = h * h / 6.0 * amp * w ** (n + 3) + 4.0 * np.finfo(float).eps * mag / h
        assert np.all(np.abs(fd - mid[der:der + size]) <= tol), (n, fd, mid[der:der + size])
    for low, der, _ in PAIRS[4:]:
        fd = (hi[low] - lo[low]) / (2.0 * h)
        assert abs(fd - mid[der]) <= 4.0 * np.finfo(float).eps * 4.0 / h


def test_start_points_match_model_md_5():
    """At t = 0: set-point at (2, 2, 4), circle at (0, R, 3), figure-8 at (0, 0, 2), helix at 0."""
    expect = {
        'setpoint': (2.0, 2.0, 4.0),
        'circle': (0.0, 1.0, 3.0),
        'figure8': (0.0, 0.0, 2.0),
        'helix': (0.0, 0.0, 0.0),
    }
    for kind, shape in (SHAPES[0], SHAPES[1], SHAPES[3], SHAPES[5]):
        kind_id, tp = tr.trajectory_array(kind, shape)
        r = ref_at(kind_id, tp, 0.0)
        assert np.allclose(r[tr.R_P:tr.R_P + 3], expect[kind], rtol=0.0, atol=1e-15), kind
        assert r[tr.R_PSI] == 0.5
        assert r[tr.R_DPSI] == 0.0 and r[tr.R_DDPSI] == 0.0


@pytest.mark.parametrize('t', TIMES)
def test_shapes_match_model_md_formulas(t):
    """Circle x = R sin wt, y = R cos wt; figure-8 y = ay sin 2wt; helix y = R(1 - cos wt)."""
    r, w = 2.5, 1.3
    c = ref_at(*tr.trajectory_array('circle', SHAPES[2][1]), t)
    assert c[0] == pytest.approx(r * math.sin(w * t), abs=1e-14)
    assert c[1] == pytest.approx(r * math.cos(w * t), abs=1e-14)
    assert math.hypot(c[tr.R_A], c[tr.R_A + 1]) == pytest.approx(r * w * w, rel=1e-12)
    f8 = ref_at(*tr.trajectory_array('figure8', SHAPES[4][1]), t)
    assert f8[0] == pytest.approx(0.7 * math.sin(1.1 * t), abs=1e-14)
    assert f8[1] == pytest.approx(1.9 * math.sin(2.2 * t), abs=1e-14)
    hx = ref_at(*tr.trajectory_array('helix', SHAPES[6][1]), t)
    assert hx[1] == pytest.approx(1.7 * (1.0 - math.cos(0.9 * t)), abs=1e-14)
    assert hx[2] == pytest.approx(-0.4 * t, abs=1e-14)
    assert hx[tr.R_V + 2] == -0.4 and hx[tr.R_A + 2] == 0.0
    sp = ref_at(*tr.trajectory_array('setpoint', SHAPES[0][1]), t)
    assert np.array_equal(sp[tr.R_V:tr.R_PSI], np.zeros(6))
    assert np.array_equal(sp[tr.R_J:], np.zeros(6))


def test_trajectory_array_orders_parameters_by_name():
    """The parameter array follows TRAJ_PARAMS whatever the dict order; ints are accepted."""
    kind_id, tp = tr.trajectory_array('figure8', {'yaw': 0.5, 'z': 2, 'omega': 0.5,
                                                  'ay': 1.0, 'ax': 2.0})
    assert kind_id == tr.TRAJ_FIGURE8
    assert tp.tolist() == [2.0, 1.0, 0.5, 2.0, 0.5]


@pytest.mark.parametrize('kind, shape, word', [
    ('spiral', {'radius': 1.0}, 'spiral'),
    ('circle', {'omega': 0.5, 'z': 3.0, 'yaw': 0.5}, 'radius'),
    ('circle', {'radius': 1.0, 'omega': 0.5, 'z': 3.0, 'yaw': 0.5, 'speed': 1.0}, 'speed'),
    ('helix', {'radius': 1.0, 'omega': math.nan, 'vz': 0.1, 'yaw': 0.5}, 'omega'),
    ('helix', {'radius': 1.0, 'omega': 0.5, 'vz': math.inf, 'yaw': 0.5}, 'vz'),
    ('setpoint', {'x': 1.0, 'y': 1.0, 'z': -math.inf, 'yaw': 0.5}, "'z'"),
    ('setpoint', {'x': True, 'y': 1.0, 'z': 1.0, 'yaw': 0.5}, "'x'"),
    ('setpoint', {'x': 1.0, 'y': '1.0', 'z': 1.0, 'yaw': 0.5}, "'y'"),
])
def test_trajectory_array_rejects_bad_input(kind, shape, word):
    """Unknown kind, missing, extra, non-finite or non-numeric parameters raise ValueError."""
    with pytest.raises(ValueError) as err:
        tr.trajectory_array(kind, shape)
    assert word in str(err.value)


# --- frames --------------------------------------------------------------------------------------


def rot_zyx(phi, theta, psi):
    """Return Rz(psi) Ry(theta) Rx(phi) from the elementary rotations."""
    cf, sf, ct, st_, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta),
                               math.sin(theta), math.cos(psi), math.sin(psi))
    rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    ry = np.array([[ct, 0, st_], [0, 1, 0], [-st_, 0, ct]])
    rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    return rz @ ry @ rx


def quat_matrix(q):
    """Return the rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def angle_gap(a, b):
    """Return |a - b| wrapped to [0, pi]."""
    return abs(math.remainder(a - b, 2.0 * math.pi))


ANGLES = st.tuples(st.floats(-3.14159, 3.14159), st.floats(-1.5, 1.5),
                   st.floats(-3.14159, 3.14159))


@given(ANGLES)
@settings(max_examples=300, deadline=None)
def test_quaternion_round_trip_recovers_euler_angles(e):
    """quat_to_euler(euler_to_quat(e)) == e for |pitch| <= 1.5 rad, quaternion is R_zyx."""
    q = np.empty(4)
    frames.euler_to_quat(*e, q)
    # products of three or four rounded trigonometric values: a few eps each
    assert abs(np.linalg.norm(q) - 1.0) < 1e-14
    assert np.allclose(quat_matrix(q), rot_zyx(*e), rtol=0.0, atol=1e-14)
    r = np.empty((3, 3))
    frames.rotation(*e, r)
    assert np.allclose(r, rot_zyx(*e), rtol=0.0, atol=1e-14)
    back = np.empty(3)
    frames.quat_to_euler(*q, back)
    assert max(angle_gap(a, b) for a, b in zip(back, e)) < 1e-12


STATES = st.tuples(st.lists(st.floats(-100.0, 100.0), min_size=3, max_size=3),
                   st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3), ANGLES,
                   st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3))


@given(STATES)
@settings(max_examples=300, deadline=None)
def test_full_state_round_trips_through_odometry(state):
    """state_to_odom then odom_to_state returns position, world velocity, angles, body rates."""
    pos, vel, eta, rates = state
    x = np.array(pos + vel + list(eta) + rates)
    o = np.empty(frames.N_ODOM)
    frames.state_to_odom(x, qm.MODEL_FULL, o)
    # the odometry velocity is in the body frame: R^T v
    body_v = rot_zyx(*eta).T @ np.array(vel)
    assert np.allclose(o[frames.O_VEL:frames.O_VEL + 3], body_v, rtol=0.0, atol=1e-13)
    assert np.array_equal(o[frames.O_RATE:frames.O_RATE + 3], rates)
    m = np.empty(12)
    frames.odom_to_state(o, m)
    assert np.array_equal(m[qm.X:qm.Z + 1], pos)
    assert np.allclose(m[qm.VX:qm.VZ + 1], vel, rtol=0.0, atol=1e-12)
    assert max(angle_gap(a, b) for a, b in zip(m[qm.PHI:qm.PSI + 1], eta)) < 1e-12
    assert np.allclose(m[qm.WX:qm.WZ + 1], rates, rtol=0.0, atol=1e-12)


@given(STATES)
@settings(max_examples=300, deadline=None)
def test_paper_state_publishes_w_eta_times_euler_rates(state):
    """For the paper form, odometry angular velocity = W_eta * Euler rates (docs/MODEL.md 1.3)."""
    pos, vel, eta, rates = state
    x = np.array(pos + vel + list(eta) + rates)
    o = np.empty(frames.N_ODOM)
    frames.state_to_odom(x, qm.MODEL_PAPER, o)
    phi, theta = eta[0], eta[1]
    w_eta = np.array([[1.0, 0.0, -math.sin(theta)],
                      [0.0, math.cos(phi), math.cos(theta) * math.sin(phi)],
                      [0.0, -math.sin(phi), math.cos(theta) * math.cos(phi)]])
    assert np.allclose(o[frames.O_RATE:frames.O_RATE + 3], w_eta @ np.array(rates),
                       rtol=0.0, atol=1e-13)


@pytest.mark.parametrize('psi', [0.0, 0.5, -3.0, 3.14159, 7.0])
def test_yaw_roundtrip_wraps_to_principal_value(psi):
    """yaw_roundtrip() returns the same yaw modulo 2 pi, inside [-pi, pi]."""
    back = frames.yaw_roundtrip(psi)
    assert -math.pi <= back <= math.pi
    assert angle_gap(back, psi) < 1e-14


# --- the registry --------------------------------------------------------------------------------


def test_unknown_kind_is_an_error_naming_the_known_ones():
    """A kind name no entry has raises naming every registered kind; an id no entry has
    gives a NaN reference, never another kind's (the old chain's else meant helix)."""
    with pytest.raises(ValueError) as err:
        tr.trajectory_array('spiral', {'radius': 1.0})
    assert all(k.name in str(err.value) for k in tr.KINDS)
    unknown = max(k.id for k in tr.KINDS) + 1
    assert np.isnan(ref_at(unknown, np.ones(tr.N_TRAJ_PARAMS), 1.0)).all()


def test_registry_ids_units_and_ranges():
    """Ids are stable and distinct; a shape parameter shared by kinds has one unit and range
    (trajectory_generator declares it once) and every one has an SI unit; the four kinds of
    docs/MODEL.md 5 keep their ids and parameter order."""
    assert [(k.id, k.name) for k in tr.KINDS][:4] == [
        (0, 'setpoint'), (1, 'circle'), (2, 'figure8'), (3, 'helix')]
    assert len({k.id for k in tr.KINDS}) == len(tr.KINDS)
    assert tr.TRAJ_PARAMS['figure8'] == ('ax', 'ay', 'omega', 'z', 'yaw')
    for k in tr.KINDS:
        for p in k.params:
            assert tr.SHAPES[p.name] == p and p.unit in ('m', 'rad', 'rad/s', 'm/s')
            assert p.lo == -tr.SHAPE_LIMIT and p.hi == tr.SHAPE_LIMIT


@pytest.mark.parametrize('kind', [k.name for k in tr.KINDS])
def test_every_kind_evaluates_its_own_kernel(kind):
    """Each registered kind, through traj_eval, writes what its own kernel writes (on a
    zeroed reference) at several times, finite for finite parameters."""
    spec = tr.BY_NAME[kind]
    shape = {p.name: 0.3 + 0.1 * i for i, p in enumerate(spec.params)}
    kid, tp = tr.trajectory_array(kind, shape)
    assert kid == spec.id and len(tp) == len(spec.params)
    for t in TIMES:
        own = np.zeros(tr.N_REF)
        spec.kernel(tp, t, own)
        got = ref_at(kid, tp, t)
        assert np.array_equal(got, own) and np.isfinite(got).all()


# the reference rows and their yaw quaternions, as trajectory_generator computes them, written
# to the file argv[1] as float64 bytes; argv[2] the kind, argv[3:] its shape values
_ROWS_SCRIPT = """
import sys
import numpy as np
from quad_sim import frames, trajectories as tr
kind, tp = tr.trajectory_array(sys.argv[2], dict(zip(tr.TRAJ_PARAMS[sys.argv[2]],
                                                     map(float, sys.argv[3:]))))
rows, quats = np.empty((len(STEPS), tr.N_REF)), np.empty((len(STEPS), 4))
for i, k in enumerate(STEPS):
    tr.traj_eval(kind, tp, frames.step_time(k, DT_NS), rows[i])
    frames.euler_to_quat(0.0, 0.0, rows[i, tr.R_PSI], quats[i])
with open(sys.argv[1], 'wb') as f:
    f.write(rows.tobytes() + quats.tobytes())
print('numba' in sys.modules)
"""
_STEPS = 'STEPS = list(range(0, 200001, 97)) + [10 ** 9 + 7]\nDT_NS = 1000000\n'


@pytest.mark.parametrize('kind', [k.name for k in tr.KINDS])
def test_generator_rows_are_the_compiled_ones_to_the_bit(kind, tmp_path):
    """trajectory_generator's process runs the kernels as Python (PROCESS_ENV, quad_sim.jit):
    its reference rows and yaw quaternions, 2,000 step times over 200 s and one at 11.6
    days, equal this process's compiled ones bit for bit (the graph equals the in-process
    run only so), and it imported no numba."""
    spec = tr.BY_NAME[kind]
    vals = [str(0.4 + 0.35 * i) for i in range(len(spec.params))]
    env = {**os.environ, **PROCESS_ENV['trajectory_generator']}
    script = _STEPS + _ROWS_SCRIPT
    out = tmp_path / 'rows.bin'
    res = subprocess.run([sys.executable, '-P', '-c', script, str(out), kind] + vals, env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == 'False', 'numba was imported'
    assert env['NUMBA_DISABLE_JIT'] == '1' and tr.traj_eval.__class__.__name__ == 'CPUDispatcher'
    ns = {}
    exec(_STEPS, ns)
    steps = ns['STEPS']
    kid, tp = tr.trajectory_array(kind, dict(zip(tr.TRAJ_PARAMS[kind], map(float, vals))))
    rows, quats = np.empty((len(steps), tr.N_REF)), np.empty((len(steps), 4))
    for i, k in enumerate(steps):
        tr.traj_eval(kid, tp, frames.step_time(k, ns['DT_NS']), rows[i])
        frames.euler_to_quat(0.0, 0.0, rows[i, tr.R_PSI], quats[i])
    got = np.frombuffer(out.read_bytes(), dtype=np.uint64)
    want = np.concatenate([rows.ravel(), quats.ravel()]).view(np.uint64)
    assert got.shape == want.shape
    assert np.array_equal(got, want), f'{np.count_nonzero(got != want)} values differ'
