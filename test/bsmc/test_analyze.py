"""
quad_analyze and the bag analysis: metrics, foreign and damaged bags, plots, reports.

The oracle for "reads any rosbag2 MCAP bag" is a bag written by the rosbags library (its own
writer and CDR serialisation, log times unlike ours) from a real run's messages: its metrics
must equal those of our bag.
"""

import contextlib
import io
import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_bsmc import analysis, plots
from quad_bsmc.apps import analyze as analyze_cli
from quad_sim import cdr
from quad_sim.bag import BagReader, BagWriter
from recorded_run import DURATION, recorded_run

FIGS = {'position', 'attitude', 'inputs', 'rotor_speeds', 'path3d', 'model_mass'}


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory):
    """The shared recorded graph run."""
    return recorded_run(tmp_path_factory)


def _cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = analyze_cli.main([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def _same(a, b):
    """Return True if two metric trees are equal (NaN equal to NaN)."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


METRIC_KEYS = ('iae', 'ise', 'itae', 'chattering_index', 'saturation_fraction',
               'max_rotor_speed', 'duration_s', 'diverged')


# --------------------------------------------------------------------------- our bag
def test_json_has_interface_keys_and_equals_bag_metrics(run_bag):
    """quad_analyze BAG --json prints the docs/INTERFACES.md keys, the same numbers as
    analysis.bag_metrics (the one implementation), and no note for a complete bag."""
    rc, out, err = _cli(run_bag, '--json')
    assert rc == 0, err
    assert err == ''

    def no_constants(name):
        raise AssertionError(f'{name} is not JSON')
    m = json.loads(out, parse_constant=no_constants)   # strict JSON: no NaN/Infinity
    for key in METRIC_KEYS:
        assert key in m
    for key in ('iae', 'ise', 'itae'):
        assert set(m[key]) == {'x', 'y', 'z', 'phi', 'theta', 'psi', 'total'}
    assert m['diverged'] is False and m['duration_s'] == pytest.approx(DURATION)
    ref = analysis.bag_metrics(str(run_bag))
    # the circle's x and y references move, its altitude is a step: step metrics of z only
    assert set(m['step']) == set(ref['step']) == {'z'}
    # a 1 s run is shorter than the chattering window: undefined, null in JSON
    assert math.isnan(ref['chattering_index']) and m['chattering_index'] is None
    for key in METRIC_KEYS:
        if key != 'chattering_index':
            assert _same(m[key], ref[key]), key


def test_fast_reader_equals_full_decoding(run_bag, monkeypatch):
    """The CDR fast path of load_run gives bit-identical arrays to full decoding."""
    fast = analysis.load_run(str(run_bag))

    def refuse(*args):
        raise cdr.CdrError('test')
    monkeypatch.setattr(analysis, '_collect_fast', refuse)
    full = analysis.load_run(str(run_bag))
    for f in ('t', 'meas', 'ref', 'att_ref', 'rotor_speeds', 'saturated', 'out'):
        np.testing.assert_array_equal(getattr(fast, f), getattr(full, f), err_msg=f)


@settings(max_examples=60, deadline=None)
@given(frame=st.text(max_size=9), names=st.lists(st.text(max_size=9), max_size=5),
       pos=st.lists(st.floats(allow_nan=False), max_size=3),
       vel=st.lists(st.floats(allow_nan=False), max_size=5),
       eff=st.lists(st.floats(allow_nan=False), max_size=2),
       vals=st.lists(st.floats(allow_nan=False), min_size=13, max_size=13),
       labels=st.lists(st.text(max_size=7), max_size=3),
       npts=st.integers(0, 3), sec=st.integers(0, 2**31 - 1), nsec=st.integers(0, 999_999_999))
def test_cdr_fast_readers_against_rclpy(frame, names, pos, vel, eff, vals, labels, npts, sec,
                                        nsec):
    """Given messages with any string and sequence lengths (so any padding), the readers of
    quad_sim.cdr return what rclpy serialised, and the same as their twins on the decoded
    message (the one conversion of each type, from bytes or from a message)."""
    from geometry_msgs.msg import Transform, Twist, Vector3Stamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    def both(msg):
        """Return (the bytes reader's value, its twin's on the decoded message)."""
        read, read_msg = cdr.BY_TYPE[type(msg).__module__.split('.')[0] + '/msg/'
                                     + type(msg).__name__]
        data = serialize_message(msg)
        got = read(data)
        twin = read_msg(deserialize_message(data, type(msg)))
        return got, twin
    js = JointState(name=names, position=pos, velocity=vel, effort=eff)
    js.header.stamp.sec, js.header.stamp.nanosec, js.header.frame_id = sec, nsec, frame
    (t, v), twin = both(js)
    assert t == sec * 10**9 + nsec and list(v) == vel and twin == (t, v)
    assert cdr.stamp(serialize_message(js)) == t
    od = Odometry(child_frame_id=frame[::-1])
    od.header.frame_id = frame
    od.header.stamp.sec, od.header.stamp.nanosec = sec, nsec
    p, q = od.pose.pose.position, od.pose.pose.orientation
    lin, ang = od.twist.twist.linear, od.twist.twist.angular
    (p.x, p.y, p.z, q.x, q.y, q.z, q.w, lin.x, lin.y, lin.z, ang.x, ang.y, ang.z) = vals
    od.pose.covariance[:] = 7.0
    od.twist.covariance[:] = -7.0
    (t, o), twin = both(od)
    assert t == sec * 10**9 + nsec and list(o) == vals
    assert twin[0] == t and np.array_equal(twin[1], o) and o.shape == (13,)
    fa = Float64MultiArray(data=vel)
    fa.layout.dim = [MultiArrayDimension(label=lab, size=1, stride=1) for lab in labels]
    got, twin = both(fa)
    assert list(got) == vel and twin == got
    vs = Vector3Stamped()
    vs.header.frame_id = frame
    vs.header.stamp.sec = sec
    vs.vector.x, vs.vector.y, vs.vector.z = vals[:3]
    got, twin = both(vs)
    assert got == (sec * 10**9,) + tuple(vals[:3]) and twin == got
    traj = MultiDOFJointTrajectory(joint_names=names)
    traj.header.frame_id = frame
    for i in range(npts):
        tr = Transform()
        tr.translation.x, tr.rotation.w = vals[i], vals[3 + i]
        tw = Twist()
        tw.linear.y, tw.angular.z = vals[6 + i], vals[9 + i]
        pt = MultiDOFJointTrajectoryPoint(transforms=[tr] * (i != 2),
                                          velocities=[tw] * (i % 2), accelerations=[tw, tw])
        pt.time_from_start.sec, pt.time_from_start.nanosec = i, 7 * i
        traj.points.append(pt)
    (_, points), twin = both(traj)
    assert len(points) == npts and twin[1] == points
    for i, (tf, tr, tv, ta) in enumerate(points):
        assert tf == i * 10**9 + 7 * i
        assert (tr is None) == (i == 2)
        assert tr is None or (tr[0] == vals[i] and tr[6] == vals[3 + i])
        assert (tv is None) == (i % 2 == 0)
        assert ta[1] == vals[6 + i] and ta[5] == vals[9 + i]


@pytest.mark.parametrize('data', [b'', b'\x00', b'\x01\x00\x00\x00' + bytes(200),
                                  b'\x00\x01\x00\x00' + b'\xff' * 11,
                                  b'\x00\x01\x00\x00' + bytes(8) + b'\xff\xff\xff\x7f'])
def test_cdr_readers_refuse_what_is_not_their_cdr_with_one_error(data):
    """Empty, big-endian, truncated bytes and a length that runs past the end: every reader
    raises quad_sim.cdr.CdrError (a ValueError, so the nodes fall back to rclpy)."""
    for read, _ in list(cdr.BY_TYPE.values()) + [(cdr.stamp, None)]:
        if read is cdr.stamp and len(data) >= 12 and data[:2] == cdr.CDR_LE:
            continue   # a stamp is there
        with pytest.raises(cdr.CdrError):
            read(data)
    assert issubclass(cdr.CdrError, ValueError)


# --------------------------------------------------------------------------- foreign bags
_NP = {'float64': np.float64, 'float32': np.float32, 'int8': np.int8, 'uint8': np.uint8,
       'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32, 'uint32': np.uint32,
       'int64': np.int64, 'uint64': np.uint64, 'byte': np.uint8, 'char': np.uint8,
       'octet': np.uint8, 'bool': np.bool_}


def _to_rosbags(obj, typename, store):
    """Return the rosbags message of typename built from a decoded message (any reader)."""
    from rosbags.typesys.store import Nodetype
    kw = {}
    for name, (kind, spec) in store.fielddefs[typename][1]:
        v = getattr(obj, name)
        if kind == Nodetype.NAME:
            kw[name] = _to_rosbags(v, spec, store)
        elif kind == Nodetype.BASE:
            kw[name] = v
        else:
            (sub, subspec), _ = spec
            if sub == Nodetype.BASE and subspec[0] == 'string':
                kw[name] = list(v)
            elif sub == Nodetype.BASE:
                raw = np.frombuffer(v, np.uint8) if isinstance(v, bytes) else v
                kw[name] = np.array(raw, dtype=_NP[subspec[0]])
            else:
                kw[name] = [_to_rosbags(x, subspec, store) for x in v]
    return store.types[typename](**kw)


@pytest.fixture(scope='module')
def rosbags_bag(run_bag, tmp_path_factory):
    """The recorded run rewritten by rosbags (its Writer, its CDR), log times shifted."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    out = tmp_path_factory.mktemp('foreign') / 'rosbags_bag'
    reader = BagReader(str(run_bag))
    shift = 1_700_000_000 * 10**9
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {t: w.add_connection(t, ty, typestore=store) for t, ty in reader.topics.items()
                 if reader.counts[t]}
        for topic, log_ns, msg in reader.decode(list(conns)):
            ty = reader.topics[topic]
            w.write(conns[topic], log_ns + shift,
                    store.serialize_cdr(_to_rosbags(msg, ty, store), ty))
    return out


def test_rosbags_written_bag_gives_same_metrics(run_bag, rosbags_bag):
    """Given a bag written by rosbags (no run_params.yaml, no run_info.yaml), quad_analyze
    says the vehicle parameters are the config defaults and gives the same metrics as on
    our own bag; quad_analyze A B shows zero differences."""
    rc, out, err = _cli(rosbags_bag, '--json')
    assert rc == 0, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and 'config defaults' in lines[0]
    ours = json.loads(_cli(run_bag, '--json')[1])
    theirs = json.loads(out)
    for key in METRIC_KEYS:
        assert _same(theirs[key], ours[key]), key
    rc, out, err = _cli(run_bag, rosbags_bag, '--json')
    assert rc == 0
    diff = json.loads(out)['difference']
    assert all(v == 0.0 for k, v in diff.items() if v is not None
               and not (isinstance(v, float) and math.isnan(v))), diff
    rc, out, _ = _cli(run_bag, rosbags_bag)
    assert rc == 0 and 'B - A' in out and 'iae.total' in out


@pytest.mark.bag_contract(skip='a copy of the run cut mid-file on purpose')
def test_truncated_bag_recovered_with_one_line(run_bag, tmp_path):
    """Given a bag whose writer was killed (file cut mid-chunk, no metadata.yaml), the
    analysis reads it up to the last complete chunk and says in one line how much was
    lost; the numbers are those of the recovered steps."""
    bag = tmp_path / 'killed'
    src = BagReader(str(run_bag))
    with BagWriter(str(bag), chunk_size=64 << 10) as w:
        ids = {t: w.add_topic(t, ty, src.topic_metadata[t]['offered_qos_profiles'])
               for t, ty in src.topics.items()}
        for topic, log_ns, data in src.messages():
            w.write(ids[topic], log_ns, data)
    shutil.copy(run_bag / 'run_info.yaml', bag / 'run_info.yaml')
    shutil.copy(run_bag / 'run_params.yaml', bag / 'run_params.yaml')
    (mcap,) = bag.glob('*.mcap')
    size = mcap.stat().st_size
    with open(mcap, 'r+b') as f:
        f.truncate(int(size * 0.7))
    (bag / 'metadata.yaml').unlink()
    rc, out, err = _cli(bag, '--json')
    assert rc == 0, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and 'truncated' in lines[0] and 's lost' in lines[0], err
    m = json.loads(out)
    assert 0.2 < m['duration_s'] < DURATION
    run = analysis.load_run(str(bag))
    assert m['duration_s'] == pytest.approx(len(run.t) * run.dt)


def test_bag_without_controller_topics_marks_what_it_cannot_compute(run_bag, tmp_path):
    """Given the run's bag without attitude_reference and controller_state (a controller of
    one's own publishes rotor_cmd only), the analysis works from odom, reference and
    rotor_speeds: the position and yaw errors, chattering and rotor speeds equal the full
    bag's; roll, pitch and the totals and the saturation fractions are null in --json with the
    reason in not_available, and 'n/a' in the table with one line per reason."""
    bag = tmp_path / 'mine'
    src = BagReader(str(run_bag))
    drop = {'/attitude_reference', '/controller_state'}
    with BagWriter(str(bag)) as w:
        ids = {t: w.add_topic(t, ty) for t, ty in src.topics.items() if t not in drop}
        for topic, log_ns, data in src.messages():
            if topic not in drop:
                w.write(ids[topic], log_ns, data)
    for f in ('run_info.yaml', 'run_params.yaml'):
        shutil.copy(run_bag / f, bag / f)
    full = json.loads(_cli(run_bag, '--json')[1])
    rc, out, err = _cli(bag, '--json')
    assert rc == 0, err
    m = json.loads(out)
    for key in ('ise', 'iae', 'itae'):
        for ax in ('x', 'y', 'z', 'psi'):
            assert m[key][ax] == full[key][ax], (key, ax)
        for part in ('phi', 'theta', 'total'):
            assert m[key][part] is None and full[key][part] > 0.0
            assert 'no attitude_reference in the bag' in m['not_available'][f'{key}.{part}']
    for key in ('chattering_index', 'max_rotor_speed', 'duration_s', 'tv', 'hfr'):
        assert m[key] == full[key], key
    for key in ('saturation_fraction', 'saturation_upper', 'saturation_lower'):
        assert m[key] is None and full[key] == 0.0, key
        assert m['not_available'][key].startswith('no controller_state in the bag')
    assert 'not_available' not in full
    rc, out, _ = _cli(bag)
    # metric, unit, value: the value is the last cell
    rows = {ln.split()[0]: ln.split()[-1] for ln in out.splitlines() if len(ln.split()) == 3}
    assert rows['iae.phi'] == rows['saturation_fraction'] == 'n/a'
    assert rows['iae.x'] == f'{full["iae"]["x"]:.4f}'
    assert sum(ln.startswith('n/a (') for ln in out.splitlines()) == 2, out


def test_diverged_run_is_marked(run_bag, tmp_path):
    """A run with diverged: true in run_info.yaml is marked DIVERGED (with its time) and
    its error integrals are not printed; --json says diverged: true."""
    bag = tmp_path / 'diverged'
    shutil.copytree(run_bag, bag)
    info = yaml.safe_load((bag / 'run_info.yaml').read_text())
    info.update(diverged=True, diverged_at=0.75)
    (bag / 'run_info.yaml').write_text(yaml.safe_dump(info))
    rc, out, err = _cli(bag)
    assert rc == 0, err
    assert 'DIVERGED at t = 0.750 s' in out and 'IAE' not in out
    m = json.loads(_cli(bag, '--json')[1])
    assert m['diverged'] is True and m['diverged_at'] == 0.75
    rc, out, _ = _cli(run_bag, bag)
    assert 'B: DIVERGED' in out and out.count('diverged') >= 10


# --------------------------------------------------------------------------- figures
def _with_parameter_event(run_bag, out):
    """Copy the bag adding one /parameter_events message: bsmc.z.k1 = 4.0 at t = 0.5 s."""
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterValue
    from rclpy.serialization import serialize_message
    ev = ParameterEvent(node='/bsmc_controller', changed_parameters=[
        Parameter(name='bsmc.z.k1', value=ParameterValue(type=3, double_value=4.0))])
    ev.stamp.sec, ev.stamp.nanosec = 0, 500_000_000
    src = BagReader(str(run_bag))
    with BagWriter(str(out)) as w:
        ids = {t: w.add_topic(t, ty) for t, ty in src.topics.items()}
        for topic, log_ns, data in src.messages():
            if log_ns == 500_000_000 and topic == '/odom':
                w.write(ids['/parameter_events'], log_ns, serialize_message(ev))
            w.write(ids[topic], log_ns, data)
    for f in ('run_info.yaml', 'run_params.yaml'):
        shutil.copy(run_bag / f, out / f)


def test_plots_report_and_parameter_changes(run_bag, tmp_path):
    """--plots writes the PNG figures (plots.FIGURES); a recorded parameter change is listed and drawn
    as a labelled vertical line on the time axes; --report .html embeds the figures and
    .md links them."""
    bag = tmp_path / 'changed'
    _with_parameter_event(run_bag, bag)
    run = analysis.load_run(str(bag))
    assert run.param_events == [(0.5, '/bsmc_controller', 'bsmc.z.k1', 4.0)]
    fig = plots.figure_position([('', run)])
    lines = [ln for ln in fig.axes[0].lines if list(ln.get_xdata()) == [0.5, 0.5]]
    assert len(lines) == 1
    assert any('bsmc.z.k1=4' in t.get_text() for t in fig.axes[0].texts)
    rc, out, err = _cli(bag, '--plots', tmp_path / 'figs', '--report', tmp_path / 'r.html')
    assert rc == 0, err
    assert 'bsmc.z.k1 = 4.0' in out
    pngs = {p.stem for p in (tmp_path / 'figs').glob('*.png')}
    assert pngs == FIGS
    for p in (tmp_path / 'figs').glob('*.png'):
        assert p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    page = (tmp_path / 'r.html').read_text()
    assert page.count('src="data:image/png;base64,') == len(FIGS) and 'bsmc.z.k1' in page
    rc, _, err = _cli(run_bag, bag, '--report', tmp_path / 'cmp.md')
    assert rc == 0, err
    text = (tmp_path / 'cmp.md').read_text()
    links = [ln[ln.index('(') + 1:-1] for ln in text.splitlines() if ln.startswith('![')]
    assert len(links) == len(FIGS)
    assert all((tmp_path / link).is_file() for link in links)
    assert '| iae.total |' in text


def test_failsafe_events_in_table_json_plots_and_report(run_bag, tmp_path):
    """quad_bringup writes failsafe_events [] and stale_commands 0 for a lockstep run; a run
    whose run_info.yaml holds failsafe events is shown with each change in quad_analyze's
    table and report, its --json has them as written, and the figures shade the hover hold
    and the descent over their spans; without run_info.yaml they are null, 'not recorded'."""
    info = yaml.safe_load((run_bag / 'run_info.yaml').read_text())
    assert info['failsafe_events'] == [] and info['stale_commands'] == 0
    bag = tmp_path / 'failsafe'
    shutil.copytree(run_bag, bag)
    evs = [{'t': 0.2, 'phase': 'hold'}, {'t': 0.65, 'phase': 'descent'},
           {'t': 0.8, 'phase': 'nominal'}]
    info.update(failsafe_events=evs, stale_commands=803)
    (bag / 'run_info.yaml').write_text(yaml.safe_dump(info))
    rc, out, err = _cli(bag)
    assert rc == 0, err
    assert ('FAILSAFE took over 1 time: hover hold at t = 0.200 s, descent at t = 0.650 s, '
            'commands back at t = 0.800 s; stale commands 803') in out.splitlines()[-1]
    m = json.loads(_cli(bag, '--json')[1])
    assert m['failsafe_events'] == evs and m['stale_commands'] == 803
    assert json.loads(_cli(run_bag, '--json')[1])['failsafe_events'] == []
    run = analysis.load_run(str(bag))
    assert plots.failsafe_spans(run) == [(0.2, 0.65, 'hold'), (0.65, 0.8, 'descent')]
    fig = plots.figure_rotor_speeds([('', run)])
    spans = [p.get_x() for p in fig.axes[0].patches]   # axvspan: a rectangle from t0
    widths = sorted(round(p.get_width(), 9) for p in fig.axes[0].patches)
    assert sorted(spans) == [0.2, 0.65] and widths == [0.15, 0.45]
    rc, _, err = _cli(run_bag, bag, '--report', tmp_path / 'r.md')
    assert rc == 0, err
    text = (tmp_path / 'r.md').read_text()
    assert '## Real-time failsafe' in text and 'stale commands 803' in text
    for f in ('run_info.yaml',):
        os.remove(bag / f)
    m = json.loads(_cli(bag, '--json')[1])
    assert m['failsafe_events'] is None and m['stale_commands'] is None
    assert 'failsafe not recorded' in _cli(bag)[1]


def test_comparison_figures_show_both_runs(run_bag, tmp_path):
    """Two runs: the inputs and the rotor speeds get a column each (same y scale per row,
    titled with the label), so the run drawn second hides nothing of the first; the other
    figures overlay them half transparent; every legend is outside the axes."""
    run = analysis.load_run(str(run_bag))
    runs = [('bsmc', run), ('smc', run)]
    for make in (plots.figure_inputs, plots.figure_rotor_speeds):
        fig = make(runs)
        assert len(fig.axes) == 8
        rows = [fig.axes[i:i + 2] for i in range(0, 8, 2)]
        assert [ax.get_title() for ax in rows[0]] == ['bsmc', 'smc']
        for left, right in rows:
            assert {ln.get_color() for ln in left.lines if ln.get_label()[0] != '_'} == \
                {plots.COLORS[0]}
            assert {ln.get_color() for ln in right.lines if ln.get_label()[0] != '_'} == \
                {plots.COLORS[1]}
            assert left.get_ylim() == right.get_ylim()
        assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1
        fig.canvas.draw()
        box = fig.legends[0].get_window_extent()
        assert all(box.x0 >= ax.get_window_extent().x1 for ax in fig.axes)
    fig = plots.figure_position(runs)
    assert len(fig.axes) == 3
    assert {ln.get_alpha() for ln in fig.axes[0].lines} == {plots.OVERLAY_ALPHA,
                                                           0.7 * plots.OVERLAY_ALPHA}
    fig.canvas.draw()
    box = fig.legends[0].get_window_extent()
    assert all(box.x0 >= ax.get_window_extent().x1 for ax in fig.axes)
    single = plots.figure_position([('', run)])
    assert {ln.get_alpha() for ln in single.axes[0].lines} == {1.0, 0.7}


# --------------------------------------------------------------------------- CLI
@pytest.mark.parametrize('argv, text', [
    (['/no/such/bag'], 'no such bag'),
    (['EMPTY'], 'EMPTY'),
    (['BAG', '--report', 'r.pdf'], '.md or .html'),
    (['BAG', 'BAG', 'BAG'], 'one bag, or two'),
])
def test_bad_input_exit_2(run_bag, tmp_path, argv, text):
    """Bad input: exit 2 with one line on stderr."""
    (tmp_path / 'empty').mkdir()
    subst = {'BAG': str(run_bag), 'EMPTY': str(tmp_path / 'empty')}
    rc, out, err = _cli(*[subst.get(a, a) for a in argv])
    assert rc == 2
    assert subst.get(text, text) in err and len(err.strip().splitlines()) == 1


def test_executable_without_rclpy(run_bag):
    """As a process, with rclpy made unimportable: --help exits 0; the analysis (and the
    plots module) import and give the same total IAE; a bad bag exits 2, no traceback."""
    code = ('import sys; sys.modules["rclpy"] = None\n'
            'from quad_bsmc import plots, metrics, analysis\n'
            'from quad_bsmc.apps import analyze as analyze_cli\n'
            'sys.exit(analyze_cli.main(sys.argv[1:]))\n')
    env = dict(os.environ, MPLBACKEND='Agg')
    res = subprocess.run([sys.executable, '-c', code, str(run_bag), '--json'],
                         capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 0, res.stderr
    ours = json.loads(_cli(run_bag, '--json')[1])
    assert json.loads(res.stdout)['iae'] == ours['iae']
    res = subprocess.run([sys.executable, '-m', 'quad_bsmc.apps.analyze', '--help'],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and '--report' in res.stdout
    res = subprocess.run([sys.executable, '-m', 'quad_bsmc.apps.analyze', '/no/bag'],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and 'Traceback' not in res.stderr
