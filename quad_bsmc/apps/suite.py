"""
The paper's experiments as one suite: run every run, write a Markdown report and figures.

    quad_bringup --suite paper [--in-process] [--out docs/results] [--only NAMES]

Each run of the suite (config/scenarios.yaml, suite:) flies in-process on the cores
(quad_bsmc.closed_loop, ~0.1 s per 50 s run) or through the four-process ROS graph
(quad_sim.graph, one bag per run). Both give the same per-step arrays (Record) and the
metrics come from quad_bsmc.metrics (compute, step_metrics, chattering, rotor_tv) for both,
so the two modes agree to rounding (checked on every run in graph mode).

The report (README.md in the output folder) puts our numbers beside the paper's
(docs/MODEL.md 5; PAPER below), says plainly where a claim of the paper does not hold here, and
links one set of figures per run (figures/). results.json holds every number of the report.
No model or gain is adjusted to fit the paper.
"""

import datetime
import json
import math
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from quad_bsmc import control_core as cc
from quad_bsmc import metrics
from quad_bsmc.laws import REPORT_ORDER
from quad_sim.cli import EXIT_DIVERGED, EXIT_OK
from quad_sim.config import ConfigError, defaults, PLANT_SPECS, validate, VEHICLE_SPECS
from quad_sim.scenarios import load_suite

AXES = metrics.AXES
BOUND_T0 = 5.0        # [s] 'bounded' is judged after take-off (docs/MODEL.md 6 window start)
BOUND_POS = 0.5       # [m] 'bounded': ‖p - p_d‖ stays below this for t >= BOUND_T0
AGREE_REL = 1e-6      # [-] graph vs in-process agreement required on every metric
SUMMARY_RUNS = tuple(f'compare_{law}' for law in REPORT_ORDER)   # records kept for figures

# The paper's numbers as docs/MODEL.md 5 lists them (Tables 3-5 totals, per-axis values where the
# text has them). Step metrics: rise [s], settling [s], overshoot [-]; yaw: 'reached within' [s].
PAPER = {
    'setpoint': {
        'iae': {'x': 1.1025, 'y': 1.7096, 'z': 2.9337, 'phi': 0.0207, 'theta': 0.0220,
                'psi': 0.0385, 'total': 5.827},
        'step': {'x': (1.0656, 1.9375, 0.0), 'y': (1.428, 2.226, 0.0),
                 'z': (1.3767, 1.7643, 0.0379)},
        'yaw_within': 0.2129},
    'circle': {
        'iae': {'x': 0.2785, 'y': 0.3222, 'z': 1.9418, 'phi': 0.0078, 'theta': 0.0052,
                'psi': 0.0386, 'total': 2.5941},
        'step': {'z': (1.1855, 1.5034, 0.0380)}, 'yaw_within': 1.9095},
    'figure8': {
        'iae': {'x': 0.5381, 'y': 0.1071, 'z': 1.0575, 'phi': 0.0419, 'theta': 0.0394,
                'psi': 0.0539, 'total': 1.8379},
        'step': {'z': (0.9326, 1.1721, 0.0379)}, 'yaw_within': 1.5036},
    'helix': {
        'iae': {'x': 0.0054, 'y': 0.0061, 'z': 0.0600, 'phi': 0.0027, 'theta': 0.0001,
                'psi': 0.0391, 'total': 0.1134},
        'step': {}, 'yaw_within': 0.1691},
    'mass_total_iae': {0.5: 2.5846, 1.5: 2.5941, 10.0: 3.2951, 15.0: 4.6648, 18.0: 8.2977},
    'compare_total_iae': {'bsc': 4.1287, 'smc': 5.5410, 'bsmc': 2.5941},
}


@dataclass
class Record:
    """
    Per-step arrays of one run, the same whichever way it flew (step k at t[k]).

    :param t: time [s] (N,)
    :param state: vehicle state (N, 12): position [m; ENU], velocity [m/s; ENU], ZYX Euler
        angles [rad], body rates [rad/s; FLU] (in-process: the true state; graph: odom)
    :param ref: reference (N, 12), layout of quad_sim.trajectories
    :param att_ref: raw desired roll, pitch [rad] (N, 2)
    :param rotor_speeds: applied rotor speeds [rad/s] (N, 4)
    :param rotor_cmd: commanded rotor speeds [rad/s] (N, 4)
    :param saturated: allocation saturation flags (N,)
    :param s: sliding variables s_x..s_psi (N, 6) (BSC: e2), from the controller output
    :param dt: step [s]
    :param vehicle: 'vehicle.*' parameters of the run (mass = the run's mass)
    :param diverged_at: time [s] of divergence, or None
    """

    t: np.ndarray
    state: np.ndarray
    ref: np.ndarray
    att_ref: np.ndarray
    rotor_speeds: np.ndarray
    rotor_cmd: np.ndarray
    saturated: np.ndarray
    s: np.ndarray
    dt: float
    vehicle: dict
    diverged_at: float = None


@dataclass
class RunResult:
    """Outcome of one suite run: metrics, the mode it flew in, and notes."""

    label: str
    group: str
    scenario: object
    params: dict
    mode: str
    metrics: dict
    wall_s: float
    record: Record = None
    notes: list = field(default_factory=list)
    agreement: float = None   # graph mode: max relative difference to the in-process run


def _vehicle_and_plant():
    veh = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
    plant = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
    return veh, plant


def controller_params(item):
    """
    Return the controller parameters of a run: config defaults plus the item's overrides.

    :raises ConfigError: an override that is not a valid controller parameter
    """
    from quad_bsmc.controllers import CONTROLLER_SPECS, default_params
    cp = default_params()
    if item.params:
        cp.update(validate(CONTROLLER_SPECS, item.params, f'suite item {item.label}',
                           require_all=False))
    return cp


def step_axes_of(scn):
    """Return the axes (indices into AXES) whose step metrics the report shows."""
    if scn.kind == 'setpoint':
        return (0, 1, 2)
    if scn.kind == 'helix':
        return ()
    return (2,)


def has_sensor_model(scn):
    """Return True if the scenario has odometry noise or delay."""
    noise = scn.odom_noise or {}
    return scn.odom_delay > 0.0 or any(noise.get(k, 0.0) > 0.0 for k in
                                       ('pos_std', 'att_std', 'vel_std', 'rate_std'))


# -- running ------------------------------------------------------------------------------

def run_in_process(item, duration=None):
    """
    Fly one suite item on the cores; return a Record.

    :param duration: override of the scenario's duration [s]
    """
    from quad_bsmc import closed_loop
    veh, plant = _vehicle_and_plant()
    scn = item.scenario.with_(duration=duration)
    log = closed_loop.run(scn, veh, plant, controller_params(item))
    v = dict(veh, **{'vehicle.mass': scn.mass, 'vehicle.tau_m': scn.tau_m})
    state = log.truth if log.truth is not None else log.meas
    return Record(t=log.t, state=state, ref=log.ref,
                  att_ref=log.out[:, [cc.O_PHID, cc.O_THETAD]],
                  rotor_speeds=log.rotor_speeds, rotor_cmd=log.out[:, cc.O_W:cc.O_W + 4],
                  saturated=log.out[:, cc.O_SAT], s=log.out[:, cc.O_S:cc.O_S + 6],
                  dt=log.dt, vehicle=v,
                  diverged_at=log.diverged_at)


def run_graph(item, bag_root, duration=None, domain_id=None, timeout=5.0):
    """
    Fly one suite item through the four-process graph (quad_sim.graph); return a Record.

    The bag is bag_root/<label>.

    :raises RuntimeError: the graph failed (not: the vehicle diverged)
    """
    from quad_bsmc.analysis import load_run
    from quad_bsmc.run_setup import node_params, run_of
    from quad_sim import graph
    name = safe_name(item.label)
    os.makedirs(bag_root, exist_ok=True)
    scn = item.scenario.with_(duration=duration)
    params = node_params(scn, item.params, f'suite item {item.label}',
                         command_timeout=timeout)
    bag_path = os.path.abspath(os.path.join(bag_root, name))
    code, message, info = graph.run_graph(run_of(scn, params), params, bag_path, domain_id,
                                          quiet=True)
    if code not in (EXIT_OK, EXIT_DIVERGED) or not os.path.isdir(bag_path):
        raise RuntimeError(f'{item.label}: graph run failed (exit {code}): {message}')
    run = load_run(bag_path)
    v = dict(run.vehicle)
    return Record(t=run.t, state=run.state, ref=run.ref, att_ref=run.att_ref,
                  rotor_speeds=run.rotor_speeds, rotor_cmd=run.out[:, cc.O_W:cc.O_W + 4],
                  saturated=run.saturated, s=run.out[:, cc.O_S:cc.O_S + 6], dt=run.dt,
                  vehicle=v,
                  diverged_at=info.get('diverged_at') if info.get('diverged') else None)


# -- metrics ------------------------------------------------------------------------------

def record_metrics(rec, scn):
    """
    Return the metrics of a Record: quad_bsmc.metrics.compute() plus the suite's extras.

    Extras: rotor-speed TV (metrics.rotor_tv), sign changes per second of each sliding
    variable over the chattering window (about 1/dt when the channel is in sliding mode with
    sample-rate switching), the chattering index of the commanded inputs
    (re-mixed rotor commands; differs from the applied ones with motor lag), yaw step
    metrics, the largest position error after BOUND_T0 [m] and when it happened [s], the
    largest error in the second half of the run [m], the largest tilt [rad], whether the
    rotor commands stayed finite and inside [0, omega_max], and 'bounded' (see bounded()).
    """
    v = rec.vehicle
    scales = metrics.vehicle_scales(v)
    m = metrics.compute_on_vehicle(v, rec.t, rec.state, rec.ref, rec.att_ref,
                                   rec.rotor_speeds, rec.saturated, rec.dt,
                                   rec.diverged_at is not None, step_axes_of(scn))
    wmax = v['vehicle.omega_max']
    m['rotor_tv'], m['rotor_tv_each'] = metrics.rotor_tv(rec.t, rec.rotor_speeds, rec.dt, wmax)
    if len(rec.t):
        m['yaw_step'] = metrics.step_metrics(rec.t, rec.state[:, 8], rec.state[0, 8],
                                             rec.ref[-1, 9])
    else:
        m['yaw_step'] = {'rise_time': None, 'settling_time': None, 'overshoot': None}
    ci_cmd, _, _ = metrics.chattering(rec.t, metrics.remix(rec.rotor_cmd, v), rec.dt, scales)
    m['chattering_index_cmd'] = ci_cmd
    win = rec.t >= metrics.CHATTER_T0
    tw = win.sum() * rec.dt
    m['s_sign_changes'] = {
        a: float(np.count_nonzero(np.diff(np.sign(rec.s[win, i])) != 0) / tw) if tw > 0
        else float('nan') for i, a in enumerate(AXES)}
    late = rec.t >= BOUND_T0
    err = np.linalg.norm(rec.state[:, 0:3] - rec.ref[:, 0:3], axis=1)
    m['max_pos_error_after_t0'] = float(err[late].max()) if late.any() else float('nan')
    m['time_of_max_pos_error'] = float(rec.t[late][np.argmax(err[late])]) if late.any() \
        else None
    half = rec.t >= 0.5 * rec.t[-1] if len(rec.t) else late
    m['max_pos_error_last_half'] = float(err[half].max()) if half.any() else float('nan')
    m['max_tilt'] = float(np.abs(rec.state[:, 6:8]).max()) if len(rec.t) else float('nan')
    cmd = rec.rotor_cmd
    m['rotor_cmd_ok'] = bool(np.all(np.isfinite(cmd)) and np.all(cmd >= 0.0)
                             and np.all(cmd <= wmax))
    m['diverged_at'] = rec.diverged_at
    m['bounded'] = bounded(m, rec.t[-1] if len(rec.t) else 0.0)
    return m


def bounded(m, t_end):
    """
    Return True if a run stayed bounded: no divergence, finite rotor commands inside
    [0, omega_max], and ‖p - p_d‖ <= BOUND_POS for every t >= BOUND_T0.
    """
    if m['diverged'] or not m['rotor_cmd_ok']:
        return False
    if t_end < BOUND_T0:
        return True
    e = m['max_pos_error_after_t0']
    return bool(math.isfinite(e) and e <= BOUND_POS)


def _flat_numbers(m, prefix=''):
    out = {}
    for k, v in m.items():
        if isinstance(v, dict):
            out.update(_flat_numbers(v, f'{prefix}{k}.'))
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                if isinstance(x, (int, float)) and not isinstance(x, bool):
                    out[f'{prefix}{k}[{i}]'] = float(x)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[prefix + k] = float(v)
    return out


def max_rel_diff(m1, m2):
    """Return the largest relative difference between two metrics dicts' numbers."""
    a, b = _flat_numbers(m1), _flat_numbers(m2)
    worst = 0.0
    for k in set(a) | set(b):
        if k not in a or k not in b:
            return math.inf
        x, y = a[k], b[k]
        if math.isnan(x) and math.isnan(y):
            continue
        if x == y:
            continue
        worst = max(worst, abs(x - y) / max(abs(x), abs(y)))
    return worst


# -- the suite ----------------------------------------------------------------------------

def safe_name(label):
    """Return a file-name-safe version of a run label."""
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', label)


def select(items, only):
    """Keep the items whose label, scenario name or group is in only (None: all)."""
    if not only:
        return items
    want = set(only)
    kept = [i for i in items if i.label in want or i.scenario.name in want or i.group in want]
    known = {i.label for i in items} | {i.scenario.name for i in items} | {
        i.group for i in items}
    missing = sorted(want - known)
    if missing:
        raise ConfigError(f'--only: {missing[0]!r} is no run, scenario or group of the suite')
    return kept


def run_suite(name='paper', mode='in-process', out='docs/results', duration=None, only=None,
              figures=True, bag_root=None, domain_id=None, progress=None, command=None):
    """
    Run a suite, write out/README.md, out/results.json and out/figures/; return results.

    :param mode: 'in-process' or 'graph'
    :param duration: override of every run's duration [s] (None: the scenarios')
    :param only: labels, scenario names or group names to run (None: all)
    :param bag_root: graph mode: where the bags go
    :param command: the command line to quote in the report
    :raises ConfigError: unknown suite, bad item, bad --only
    """
    if mode not in ('in-process', 'graph'):
        raise ConfigError(f'mode: {mode!r} is not in-process or graph')
    items = select(load_suite(name), only)
    for it in items:
        controller_params(it)
    say = progress or (lambda s: None)
    if mode == 'graph' and bag_root is None:
        stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
        bag_root = os.path.abspath(os.path.join('bags', f'suite_{name}_{stamp}'))
    results = []
    figs = {}
    os.makedirs(out, exist_ok=True)
    t_start = time.monotonic()
    for i, it in enumerate(items):
        scn = it.scenario.with_(duration=duration)
        notes = []
        t0 = time.monotonic()
        run_mode = mode
        if run_mode == 'graph':
            rec = run_graph(it, bag_root, duration=duration, domain_id=domain_id)
        else:
            rec = run_in_process(it, duration=duration)
        wall = time.monotonic() - t0
        m = record_metrics(rec, scn)
        res = RunResult(it.label, it.group, scn, it.params, run_mode, m, wall, rec, notes)
        if run_mode == 'graph':
            ref = record_metrics(run_in_process(it, duration=duration), scn)
            res.agreement = max_rel_diff(m, ref)
            if res.agreement > AGREE_REL:
                notes.append(f'graph and in-process differ by {res.agreement:.3g} (relative)')
        if figures:
            fig_dir = os.path.join(out, 'figures')
            os.makedirs(fig_dir, exist_ok=True)
            figs[it.label] = run_figures(res, fig_dir)
        if it.label not in SUMMARY_RUNS:
            res.record = None      # keep memory flat: 50 s runs are ~10 MB each
        results.append(res)
        say(f'[{i + 1}/{len(items)}] {it.label}: {run_mode}, total IAE '
            f'{m["iae"]["total"]:.4f}, CI {m["chattering_index"]:.3g}, '
            f'{wall:.1f} s wall')
    if figures:
        figs['_summary'] = summary_figures(results, os.path.join(out, 'figures'))
        say(f'figures written to {os.path.join(out, "figures")}')
    total_wall = time.monotonic() - t_start
    meta = {'suite': name, 'mode': mode, 'duration_override': duration,
            'date': datetime.datetime.now().isoformat(timespec='seconds'),
            'git': _git_describe(), 'wall_s': total_wall,
            'runs_wall_s': float(sum(r.wall_s for r in results)), 'bag_root': bag_root,
            'command': command or 'quad_bringup ' + ' '.join(sys.argv[1:])}
    write_json(results, os.path.join(out, 'results.json'), meta)
    with open(os.path.join(out, 'README.md'), 'w', encoding='utf-8') as f:
        f.write(report(results, meta, figs))
    return results


def _git_describe():
    try:
        here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        r = subprocess.run(['git', 'describe', '--always', '--dirty'], cwd=here,
                           capture_output=True, text=True, timeout=10)
        return r.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, (np.floating, np.integer)):
        return _jsonable(x.item())
    return x


def write_json(results, path, meta):
    """Write every run's metrics (and the run's set-up) to a JSON file."""
    doc = {'meta': meta, 'runs': []}
    for r in results:
        s = r.scenario
        doc['runs'].append({
            'label': r.label, 'group': r.group, 'scenario': s.name, 'law': s.law,
            'mass': s.mass, 'wind_scale': s.wind_scale, 'tau_m': s.tau_m,
            'odom_noise': s.odom_noise, 'odom_delay': s.odom_delay,
            'duration': s.duration, 'params': r.params, 'mode': r.mode,
            'wall_s': r.wall_s, 'agreement': r.agreement, 'notes': r.notes,
            'metrics': r.metrics})
    with open(path, 'w', encoding='utf-8') as f:
        json.dump(_jsonable(doc), f, indent=1)


# -- the report ---------------------------------------------------------------------------

def fmt(v, nd=4):
    """Format a number for the report ('-' for None, 'nan', '3 sig. digits' for tiny)."""
    if v is None:
        return '-'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if not math.isfinite(v):
        return 'nan'
    if v != 0.0 and (abs(v) < 10 ** -(nd - 1) or abs(v) >= 1e5):
        return f'{v:.3g}'
    return f'{v:.{nd}f}'


def pct(v):
    """Format a fraction as a percentage."""
    return '-' if v is None else f'{100.0 * v:.2f} %'


def table(headers, rows):
    """Return a Markdown table."""
    out = ['| ' + ' | '.join(headers) + ' |', '|' + '---|' * len(headers)]
    for r in rows:
        out.append('| ' + ' | '.join(str(c) for c in r) + ' |')
    return '\n'.join(out) + '\n'


def _by_label(results):
    return {r.label: r for r in results}


def _ratio(a, b):
    return a / b if b else math.inf


def claims(results):
    """
    Return the claim checks: list of (claim, paper, ours, holds) with the numbers in text.

    Only claims whose runs are in results are checked.
    """
    R = _by_label(results)
    out = []

    def total(label):
        return R[label].metrics['iae']['total']

    if all(k in R for k in ('compare_bsc', 'compare_smc', 'compare_bsmc')):
        b, s, m = total('compare_bsc'), total('compare_smc'), total('compare_bsmc')
        p = PAPER['compare_total_iae']
        out.append(('claim: total IAE on the circle at 1.5 kg: BSMC < BSC < SMC (Table 5)',
                    f'BSMC {p["bsmc"]}, BSC {p["bsc"]}, SMC {p["smc"]}',
                    f'BSMC {fmt(m)}, BSC {fmt(b)}, SMC {fmt(s)}', m < b < s))
        gain_p, gain_o = 100 * (1 - p['bsmc'] / p['bsc']), 100 * (1 - m / b)
        out.append(('number: BSMC\'s total IAE 37 % below BSC\'s (Table 5; within 10 points)',
                    f'{gain_p:.1f} % lower', f'{gain_o:.1f} % lower',
                    abs(gain_o - gain_p) <= 10.0))
        ci_m = R['compare_bsmc'].metrics['chattering_index']
        ci_s = R['compare_smc'].metrics['chattering_index']
        out.append(('claim: chattering index of BSMC at most 1/5 of SMC\'s (same run, dt 1 ms)',
                    'SMC inputs chatter, BSMC reduces it (Fig. 14; no number)',
                    f'CI BSMC {fmt(ci_m)}, SMC {fmt(ci_s)}: ratio {fmt(_ratio(ci_m, ci_s))}',
                    ci_m <= ci_s / 5.0))
        out.append(('claim: BSMC reduces chattering vs SMC at equal or better IAE '
                    '(docs/MODEL.md 6)',
                    'yes', f'CI {fmt(ci_m)} < {fmt(ci_s)}, IAE {fmt(m)} <= {fmt(s)}',
                    ci_m < ci_s and m <= s))
        out.append(('number: BSMC total IAE on the circle as the paper\'s (within 10 %)',
                    f'{p["bsmc"]}', f'{fmt(m)} ({100 * (m / p["bsmc"] - 1):+.1f} %)',
                    abs(m / p['bsmc'] - 1) <= 0.1))
    if 'circle_m18' in R:
        r = R['circle_m18'].metrics
        out.append(('claim: 18 kg on the circle: no divergence, no blow-up of the rotor commands',
                    'flies, total IAE 8.2977',
                    f'diverged {fmt(r["diverged"])}, commands inside [0, omega_max] '
                    f'{fmt(r["rotor_cmd_ok"])}, total IAE {fmt(r["iae"]["total"])}, '
                    f'saturated {pct(r["saturation_fraction"])}',
                    (not r['diverged']) and r['rotor_cmd_ok']))
    masses = [lab for lab in ('circle_m0.5', 'circle_m1.5', 'circle_m10', 'circle_m15',
                              'circle_m18') if lab in R]
    if len(masses) == 5:
        tot = [total(lab) for lab in masses]
        out.append(('claim: total IAE grows with the payload from 1.5 to 18 kg (Table 3)',
                    '2.5941 < 3.2951 < 4.6648 < 8.2977',
                    ' < '.join(fmt(v) for v in tot[1:]),
                    all(a < b for a, b in zip(tot[1:], tot[2:]))))
        out.append(('number: 0.5 kg tracks as well as 1.5 kg (within 1 %, Table 3)',
                    '2.5846 vs 2.5941', f'{fmt(tot[0])} vs {fmt(tot[1])}',
                    abs(tot[0] / tot[1] - 1) <= 0.01))
    if 'wind_m12_1.0' in R:
        r = R['wind_m12_1.0'].metrics
        out.append((f'claim: 12 kg with the full wind stays bounded (‖p - p_d‖ <= '
                    f'{BOUND_POS} m for t >= {BOUND_T0:g} s, no divergence, commands in range)',
                    'handled', f'max ‖p - p_d‖ {fmt(r["max_pos_error_after_t0"])} m, '
                    f'total IAE {fmt(r["iae"]["total"])}', r['bounded']))
    wind = [r for r in results if r.group == 'wind']
    if wind:
        bad = [r for r in wind if not r.metrics['bounded']]
        out.append(('claim: every wind magnitude rejected for 0.5-12 kg (bounded as above)',
                    'yes (0.5-12 kg)',
                    'all bounded' if not bad else 'not bounded: ' + ', '.join(
                        f'{r.label} (max ‖p - p_d‖ {fmt(r.metrics["max_pos_error_after_t0"])} '
                        f'm at t = {fmt(r.metrics["time_of_max_pos_error"], 2)} s, '
                        f'{fmt(r.metrics["max_pos_error_last_half"], 3)} m in the second half)'
                        for r in bad), not bad))
    if all(k in R for k in ('compare_smc_m12', 'compare_bsmc_m12')):
        s, m = R['compare_smc_m12'].metrics, R['compare_bsmc_m12'].metrics
        fails = s['diverged'] or not s['bounded']
        out.append(('claim: SMC cannot handle 12 kg, BSMC can (Fig. 14)', 'SMC fails',
                    f'SMC: diverged {fmt(s["diverged"])}, bounded {fmt(s["bounded"])}, total '
                    f'IAE {fmt(s["iae"]["total"])}; BSMC: bounded {fmt(m["bounded"])}, total '
                    f'IAE {fmt(m["iae"]["total"])}', fails and m['bounded']))
    if 'setpoint' in R:
        st = R['setpoint'].metrics.get('step', {})
        z = st.get('z', {})
        out.append(('number: set-point z overshoot 3.79 % (within 1 point)', '3.79 %',
                    pct(z.get('overshoot')),
                    z.get('overshoot') is not None and abs(z['overshoot'] - 0.0379) <= 0.01))
        nx = [a for a in ('x', 'y') if st.get(a, {}).get('overshoot') is not None]
        out.append(('number: set-point x and y without overshoot (below 0.5 %)', 'none',
                    ', '.join(f'{a} {pct(st[a]["overshoot"])}' for a in nx),
                    all(st[a]['overshoot'] < 0.005 for a in nx) and len(nx) == 2))
    return out


def _paper_vs_ours_iae(r, paper):
    rows = []
    for a in AXES + ('total',):
        ours = r.metrics['iae'][a]
        p = paper['iae'][a]
        rows.append([a, fmt(p), fmt(ours), f'{ours / p:.2f}'])
    return table(['axis', 'paper IAE', 'our IAE', 'ours / paper'], rows)


def _step_rows(r, paper):
    rows = []
    st = r.metrics.get('step', {})
    for a, (rise, settle, over) in paper.get('step', {}).items():
        s = st.get(a, {})
        rows.append([a, fmt(rise), fmt(s.get('rise_time')), fmt(settle),
                     fmt(s.get('settling_time')), pct(over), pct(s.get('overshoot'))])
    for a, s in st.items():
        if a not in paper.get('step', {}):
            rows.append([a, '-', fmt(s.get('rise_time')), '-', fmt(s.get('settling_time')),
                         '-', pct(s.get('overshoot'))])
    y = r.metrics['yaw_step']
    rows.append(['psi', '-', fmt(y['rise_time']), f'{paper["yaw_within"]} ("reached within")',
                 fmt(y['settling_time']), '-', pct(y['overshoot'])])
    return table(['axis', 'paper rise [s]', 'our rise [s]', 'paper settling [s]',
                  'our settling [s]', 'paper overshoot', 'our overshoot'], rows)


def _metrics_row(r):
    m = r.metrics
    s = r.scenario
    hfr = m['hfr']
    return [r.label, s.law, f'{s.mass:g}', f'{s.wind_scale:g}', fmt(m['iae']['total']),
            fmt(m['ise']['total']), fmt(m['itae']['total']), fmt(m['chattering_index'], 3),
            ' / '.join(f'{hfr[k]:.2f}' for k in ('u1', 'u2', 'u3', 'u4')),
            fmt(m['rotor_tv'], 3), pct(m['saturation_fraction']),
            f'{m["max_rotor_speed"]:.0f}', fmt(m['max_pos_error_after_t0'], 3),
            fmt(m['diverged_at']) if m['diverged'] else 'no']


METRIC_HEADERS = ['run', 'law', 'mass [kg]', 'wind', 'IAE total', 'ISE total', 'ITAE total',
                  'CI [1/s]', 'HFR U1/U2/U3/U4', 'rotor TV [1/s]', 'saturated',
                  'max omega [rad/s]', 'max err t>=5 s [m]', 'diverged at [s]']


def _fig_links(figs, label):
    f = figs.get(label) or {}
    return ' · '.join(f'[{k}](figures/{os.path.basename(p)})' for k, p in f.items())


def report(results, meta, figs):
    """Return the Markdown report of a suite's results."""
    R = _by_label(results)
    L = []
    a = L.append
    a('# Results: the paper\'s experiments, reproduced\n')
    a('Target: *Backstepping Sliding Mode Control of Quadrotor UAV Trajectory*, Mathematics '
      '2025, 13(19), 3205. Model, gains and trajectories are the reconstruction of '
      '`docs/MODEL.md` (the paper\'s Tables 1, 2 and 4 and its equations are not '
      'available); nothing was tuned to match the paper.\n')
    a(f'Produced by `{meta["command"]}` ({meta["mode"]}, suite `{meta["suite"]}`, '
      f'{meta["date"]}, code {meta["git"]}): {len(results)} runs, flown in '
      f'{meta["runs_wall_s"]:.1f} s wall ({meta["wall_s"]:.1f} s with the figures). Every '
      'number below is in `results.json` beside this file.\n')
    if meta['duration_override']:
        a(f'**Every run was shortened to {meta["duration_override"]:g} s** (the paper\'s runs '
          'are 50 s, 20 s for the set-point): numbers are not comparable with the paper\'s.\n')
    a('Conventions: IAE = sum |e| dt per axis, total = plain sum of the six (x, y, z [m s]; '
      'phi, theta, psi [rad s]; roll/pitch against the raw commanded angles); ISE, ITAE '
      'likewise. CI = chattering index (docs/MODEL.md 6: mean normalised total-variation rate of '
      'the applied U1..U4 over t >= 5 s, **at dt = 1 ms**; it scales with 1/dt for '
      'sample-rate switching); HFR = share of the input power above 5 Hz; rotor TV = the same '
      'TV on omega_i / omega_max; saturated = share of steps in which the allocation clipped; '
      f'bounded = no divergence, rotor commands finite in [0, omega_max], ‖p - p_d‖ <= '
      f'{BOUND_POS} m for t >= {BOUND_T0:g} s. Rise 10-90 %, settling = last exit from '
      '+-2 %, overshoot relative to the step.\n')
    if meta['mode'] == 'graph':
        ag = [r.agreement for r in results if r.agreement is not None]
        if ag:
            a(f'Graph mode: each run flew through the four-process ROS graph and was read back '
              f'from its bag (under `{meta["bag_root"]}`); the same run in-process gives the '
              f'same metrics to a relative {max(ag):.2g} at most (required: {AGREE_REL:g}).\n')
    summ = figs.get('_summary') or {}

    # claims
    a('## The paper\'s claims and numbers\n')
    a('"claim" = a statement of the paper; "number" = a value of the paper we compare with '
      '(tolerance in the row).\n')
    rows = [[c, p, o, '**holds**' if h else '**does not hold**'] for c, p, o, h in
            claims(results)]
    a(table(['claim', 'paper', 'ours', 'verdict'], rows))
    a(disagreements(results))

    # comparison
    if any(r.group == 'compare' for r in results):
        a('## BSC / SMC / BSMC (Table 5, Fig. 14)\n')
        a('Circle, calm, default gains of `config/controller.yaml` (docs/MODEL.md 2.7 and 3). '
          'Paper: total IAE only.\n')
        rows = []
        for lab in [f'compare_{law}{suf}' for suf in ('', '_m12') for law in REPORT_ORDER]:
            if lab not in R:
                continue
            r = R[lab]
            m = r.metrics
            p = PAPER['compare_total_iae'].get(r.scenario.law) if r.scenario.mass == 1.5 \
                else None
            rows.append([r.scenario.law.upper(), f'{r.scenario.mass:g}', fmt(p),
                         fmt(m['iae']['total'])] + [fmt(m['iae'][x]) for x in AXES]
                        + [fmt(m['ise']['total']), fmt(m['itae']['total']),
                           fmt(m['chattering_index'], 3),
                           ' / '.join(f'{m["tv"][k]:.3g}' for k in ('u1', 'u2', 'u3', 'u4')),
                           ' / '.join(f'{m["hfr"][k]:.2f}' for k in ('u1', 'u2', 'u3', 'u4')),
                           pct(m['saturation_fraction']), f'{m["max_rotor_speed"]:.0f}'])
        a(table(['law', 'mass [kg]', 'paper IAE total', 'our IAE total'] + [f'IAE {x}' for x
                in AXES] + ['ISE', 'ITAE', 'CI [1/s]', 'TV U1/U2/U3/U4 [1/s]',
                            'HFR U1/U2/U3/U4', 'saturated', 'max omega [rad/s]'], rows))
        if all(k in R for k in ('compare_bsc', 'compare_bsmc')):
            cb = R['compare_bsc'].metrics['chattering_index']
            cm = R['compare_bsmc'].metrics['chattering_index']
            a(chattering_text(R, cb, cm))
        for k in ('compare_inputs', 'compare_paths'):
            if k in summ:
                a(f'![{k}](figures/{os.path.basename(summ[k])})\n')
        nom = [r for r in results if r.group == 'nominal_mass']
        if nom:
            a('### The other reading of the payload mass (docs/MODEL.md 2.9)\n')
            a('The paper says SMC cannot handle 12 kg. With the controller knowing the mass '
              '(`ctrl_mass: true`, the default) it can, here. With `ctrl_mass: false` '
              '(model mass 1.5 kg whatever the payload) the 12 kg run gives:\n')
            rows = [[r.scenario.law.upper(), fmt(r.metrics['iae']['total']),
                     fmt(r.metrics['iae']['z']), fmt(r.metrics['max_pos_error_after_t0'], 3),
                     fmt(r.metrics['bounded']),
                     fmt(r.metrics['diverged_at']) if r.metrics['diverged'] else 'no']
                    for r in nom]
            a(table(['law', 'IAE total', 'IAE z', 'max err t>=5 s [m]', 'bounded',
                     'diverged at [s]'], rows))
            fail = {r.scenario.law: not r.metrics['bounded'] for r in nom}
            if fail.get('smc') and fail.get('bsmc'):
                a('Under that reading SMC fails at 12 kg, as the paper says, but so does BSMC '
                  'with the default gains: neither reading reproduces "SMC fails, BSMC '
                  'flies" here (the paper\'s GA gains, Table 2, might).\n')
            elif fail.get('smc') and not fail.get('bsmc'):
                a('Under that reading SMC fails at 12 kg and BSMC flies, as the paper says.\n')

    # set-point and trajectories
    for key, title in (('setpoint', 'Set-point at 1.5 kg (docs/MODEL.md 5.1)'),
                       ('circle', 'Circle at 1.5 kg (docs/MODEL.md 5.2)'),
                       ('figure8', 'Figure-of-eight at 1.5 kg (docs/MODEL.md 5.3)'),
                       ('helix', 'Helix at 1.5 kg (docs/MODEL.md 5.4)')):
        if key not in R:
            continue
        r = R[key]
        a(f'## {title}\n')
        a(_paper_vs_ours_iae(r, PAPER[key]))
        a(_step_rows(r, PAPER[key]))
        a(f'ISE total {fmt(r.metrics["ise"]["total"])}, ITAE total '
          f'{fmt(r.metrics["itae"]["total"])}, CI {fmt(r.metrics["chattering_index"], 3)} '
          f'(dt 1 ms), saturated {pct(r.metrics["saturation_fraction"])}, max rotor speed '
          f'{r.metrics["max_rotor_speed"]:.0f} rad/s. Figures: {_fig_links(figs, key)}\n')
        if key == 'circle' and figs.get(key):
            f = figs[key]
            for k in ('path', 'position'):
                if k in f:
                    a(f'![{key} {k}](figures/{os.path.basename(f[k])})\n')

    # mass sweep
    ms = [r for r in results if r.group == 'mass']
    if ms:
        a('## Mass sweep on the circle, calm (Table 3, docs/MODEL.md 5.5)\n')
        a('Gains unchanged, the controller knows the mass (docs/MODEL.md 2.9). '
          'Paper: totals only.\n')
        rows = []
        for r in ms:
            m = r.metrics
            p = PAPER['mass_total_iae'].get(r.scenario.mass)
            rows.append([f'{r.scenario.mass:g}', fmt(p), fmt(m['iae']['total'])]
                        + [fmt(m['iae'][x]) for x in AXES]
                        + [pct(m['saturation_fraction']), f'{m["max_rotor_speed"]:.0f}',
                           fmt(m['chattering_index'], 3),
                           fmt(m['diverged_at']) if m['diverged'] else 'no'])
        a(table(['mass [kg]', 'paper IAE total', 'our IAE total'] + [f'IAE {x}' for x in AXES]
                + ['saturated', 'max omega [rad/s]', 'CI [1/s]', 'diverged at [s]'], rows))
        if 'mass' in summ:
            a(f'![mass sweep](figures/{os.path.basename(summ["mass"])})\n')

    # wind
    wd = [r for r in results if r.group == 'wind']
    if wd:
        a('## Wind gusts (Table 4, docs/MODEL.md 5.6), BSMC on the circle\n')
        a('Total IAE per 50 s; the paper\'s Table 4 values are not available. Rows: mass, '
          'columns: wind scale (1.0 = the paper\'s +-2 / +-3 / +-5 m/s^2 bounds). In brackets: '
          f'largest ‖p - p_d‖ for t >= {BOUND_T0:g} s [m]; * = not bounded.\n')
        masses = sorted({r.scenario.mass for r in wd})
        scales = sorted({r.scenario.wind_scale for r in wd})
        cell = {(r.scenario.mass, r.scenario.wind_scale): r for r in wd}
        rows = []
        for mm in masses:
            row = [f'{mm:g}']
            calm = [r for r in results if r.group in ('mass', 'compare') and
                    r.scenario.law == 'bsmc' and r.scenario.mass == mm and
                    r.scenario.wind_scale == 0.0 and not r.params]
            row.append(fmt(calm[0].metrics['iae']['total']) if calm else '-')
            for sc in scales:
                r = cell.get((mm, sc))
                if r is None:
                    row.append('-')
                    continue
                m = r.metrics
                row.append(f'{fmt(m["iae"]["total"])} ({fmt(m["max_pos_error_after_t0"], 3)})'
                           + ('' if m['bounded'] else ' *'))
            rows.append(row)
        a(table(['mass [kg]', 'calm'] + [f'scale {s:g}' for s in scales], rows))
        a(wind_text(R))
        if 'wind' in summ:
            a(f'![wind](figures/{os.path.basename(summ["wind"])})\n')

    # limitations
    lim = [r for r in results if r.group == 'limitations']
    if lim:
        a('## Beyond the paper: motor lag, odometry noise, odometry delay (docs/MODEL.md 8)\n')
        a('Circle at 1.5 kg, calm. Chosen magnitudes: motor time constant 20 ms; Gaussian '
          'odometry noise per 1 ms sample 1 cm (position), 5 mrad (Euler angles), 2 cm/s '
          '(world velocity), 10 mrad/s (body rates), seed 1; odometry delay 10 ms '
          '(10 steps), and 40 ms to bracket the delay margin. Metrics on the true state (the '
          'controller sees the noisy, delayed odometry). A diverged run\'s IAE covers only '
          'the time before it diverged.\n')
        base = {r.scenario.law: r for r in results if r.label in
                [f'compare_{law}' for law in REPORT_ORDER]}
        rows = []
        for law in REPORT_ORDER:
            for cond in ('none',) + tuple(c for c, _ in LIMIT_CONDITIONS):
                r = base.get(law) if cond == 'none' else R.get(f'{cond}_{law}')
                if r is None:
                    continue
                m = r.metrics
                rows.append([law.upper(), cond, fmt(m['iae']['total']), fmt(_pos_iae(m)),
                             fmt(_att_iae(m)), fmt(m['chattering_index'], 3),
                             fmt(m['chattering_index_cmd'], 3),
                             f'{np.mean([m["hfr"][k] for k in m["hfr"]]):.2f}',
                             fmt(m['rotor_tv'], 3), pct(m['saturation_fraction']),
                             f'{m["max_rotor_speed"]:.0f}', fmt(m['bounded']),
                             fmt(m['diverged_at'], 3) if m['diverged'] else 'no',
                             '; '.join(r.notes) or ''])
        a(table(['law', 'imperfection', 'IAE total', 'IAE x+y+z', 'IAE phi+theta+psi',
                 'CI applied [1/s]', 'CI commanded [1/s]', 'HFR mean', 'rotor TV [1/s]',
                 'saturated', 'max omega [rad/s]', 'bounded', 'diverged at [s]', 'note'],
                rows))
        a(limitation_text(results))
        if 'limitations' in summ:
            a(f'![limitations](figures/{os.path.basename(summ["limitations"])})\n')

    # every run
    a('## Every run\n')
    a(table(METRIC_HEADERS + ['mode', 'figures'],
            [_metrics_row(r) + [r.mode + (f' (agree {r.agreement:.1g})'
                                          if r.agreement is not None else ''),
                                _fig_links(figs, r.label)] for r in results]))
    notes = [(r.label, n) for r in results for n in r.notes]
    if notes:
        a('Notes: ' + '; '.join(f'{lab}: {n}' for lab, n in notes) + '\n')
    return '\n'.join(L)


def disagreements(results):
    """Return plain statements of where our results disagree with the paper's claims."""
    fails = [(c, p, o) for c, p, o, h in claims(results) if not h]
    if not fails:
        return 'Every claim checked holds here.\n'
    out = ['Where we disagree with the paper, plainly:\n']
    for c, p, o in fails:
        out.append(f'- **{c}** — paper: {p}; ours: {o}.')
    out.append('')
    out.append('What was tried: the model, the gains and the scenarios are docs/MODEL.md\'s '
               'reconstruction, unchanged; both readings of the payload mass were run (see '
               'below). The paper\'s own gains (Table 2) and parameters (Table 1) are not '
               'available, so absolute IAE values cannot be expected to match; the orderings '
               'and the qualitative claims are what the table above checks.\n')
    return '\n'.join(out) + '\n'


def chattering_text(R, ci_bsc, ci_bsmc):
    """Return what sets the chattering of BSMC and SMC here, with the numbers."""
    from quad_bsmc.controllers import default_params
    p = default_params()
    v = R['compare_bsmc'].record.vehicle if R['compare_bsmc'].record is not None else None
    txt = (f'Not a claim of the paper, but plain to see: BSMC (pure sgn at 1 kHz, k1 > 0) '
           f'chatters far more than BSC (CI {fmt(ci_bsmc, 3)} vs {fmt(ci_bsc, 3)}). ')
    if v is not None and 'compare_smc' in R:
        s1 = v['vehicle.mass'] * v['vehicle.g']
        dt = R['compare_bsmc'].metrics['dt']
        pred = {law: 2.0 * p[f'{law}.z.k1'] * v['vehicle.mass'] / (s1 * dt)
                for law in ('bsmc', 'smc')}
        txt += (f'Sample-rate sgn switching predicts TV(U1) = 2 k1_z m / (m g dt) '
                f'(docs/MODEL.md 6): '
                f'{pred["bsmc"]:.0f} 1/s for BSMC (k1_z = {p["bsmc.z.k1"]:g}) and '
                f'{pred["smc"]:.0f} 1/s for SMC (k1_z = {p["smc.z.k1"]:g}); measured '
                f'{R["compare_bsmc"].metrics["tv"]["u1"]:.0f} and '
                f'{R["compare_smc"].metrics["tv"]["u1"]:.0f}. So the CI ratio BSMC/SMC is '
                f'set by the ratio of the switching gains k1 of the two (reconstructed) gain '
                f'sets (docs/MODEL.md 2.7 and 3), not by the backstepping structure: s_z changes '
                f'sign {R["compare_bsmc"].metrics["s_sign_changes"]["z"]:.0f} (BSMC) and '
                f'{R["compare_smc"].metrics["s_sign_changes"]["z"]:.0f} (SMC) times per '
                f'second, i.e. both switch at the sample rate.')
    return txt + '\n'


def wind_text(R):
    """Return what the wind does to the sliding mode and where a run was not bounded."""
    from quad_bsmc.controllers import default_params
    p = default_params()
    out = []
    calm, full = R.get('circle'), R.get('wind_1.0')
    if calm is not None and full is not None:
        sc, sf = calm.metrics['s_sign_changes'], full.metrics['s_sign_changes']
        out.append(f'At 1.5 kg the wind takes the z channel out of its sliding mode: s_z changes '
                   f'sign {sc["z"]:.0f} times per second calm and {sf["z"]:.0f} with the full '
                   f'wind (x: {sc["x"]:.1f} -> {sf["x"]:.1f}, y: {sc["y"]:.1f} -> '
                   f'{sf["y"]:.1f}; x and y do not slide even calm). The switching gains '
                   f'k1 = {p["bsmc.x.k1"]:g} / {p["bsmc.y.k1"]:g} / {p["bsmc.z.k1"]:g} m/s^2 are '
                   'far below the wind bounds 2 / 3 / 5 m/s^2, so the reaching condition '
                   'k1 > sup|d| (docs/MODEL.md 2.1) does not hold and the linear term k2 s '
                   'does the '
                   'rejecting; that is why the CI falls with the wind '
                   f'({fmt(calm.metrics["chattering_index"], 3)} -> '
                   f'{fmt(full.metrics["chattering_index"], 3)}) and the error grows about '
                   'linearly with the scale.')
    bad = [r for r in R.values() if r.group == 'wind' and not r.metrics['bounded']]
    for r in bad:
        m = r.metrics
        early = (m['time_of_max_pos_error'] or 0.0) < 10.0
        out.append(f'{r.label} is not bounded: its largest error after {BOUND_T0:g} s, '
                   f'{fmt(m["max_pos_error_after_t0"], 3)} m, is at t = '
                   f'{fmt(m["time_of_max_pos_error"], 2)} s'
                   + (' (the tail of the take-off transient)' if early else '')
                   + f'; largest tilt {fmt(m["max_tilt"], 3)} rad; in the second half the '
                   f'error stays below {fmt(m["max_pos_error_last_half"], 3)} m. See its '
                   f'figures ([position](figures/{safe_name(r.label)}_position.png), '
                   f'[attitude](figures/{safe_name(r.label)}_attitude.png)).')
    return '\n\n'.join(out) + '\n' if out else ''


def _att_iae(m):
    return m['iae']['phi'] + m['iae']['theta'] + m['iae']['psi']


def _pos_iae(m):
    return m['iae']['x'] + m['iae']['y'] + m['iae']['z']


LIMIT_CONDITIONS = (('lag', 'Motor lag (20 ms)'), ('noise', 'Odometry noise'),
                    ('delay', 'A 10 ms odometry delay'), ('delay40', 'A 40 ms odometry delay'),
                    ('all', 'All three together (lag, noise, 10 ms delay)'))


def limitation_text(results):
    """Return what each imperfection does to the three controllers, with the numbers."""
    R = _by_label(results)
    out = []
    for cond, what in LIMIT_CONDITIONS:
        parts, runs = [], {}
        for law in REPORT_ORDER:
            b, r = R.get(f'compare_{law}'), R.get(f'{cond}_{law}')
            if b is None or r is None:
                continue
            runs[law] = r
            mb, mr = b.metrics, r.metrics
            if mr['diverged']:
                parts.append(f'{law.upper()} diverges at t = {fmt(mr["diverged_at"], 3)} s')
                continue
            di = mr['iae']['total'] / mb['iae']['total'] - 1.0
            txt = (f'{law.upper()} total IAE {fmt(mb["iae"]["total"])} -> '
                   f'{fmt(mr["iae"]["total"])} ({100 * di:+.1f} %; position part '
                   f'{fmt(_pos_iae(mb))} -> {fmt(_pos_iae(mr))}, attitude part '
                   f'{fmt(_att_iae(mb))} -> {fmt(_att_iae(mr))}), CI applied '
                   f'{fmt(mb["chattering_index"], 3)} -> {fmt(mr["chattering_index"], 3)} '
                   f'(commanded {fmt(mr["chattering_index_cmd"], 3)}), saturated '
                   f'{pct(mb["saturation_fraction"])} -> {pct(mr["saturation_fraction"])}')
            if not mr['bounded']:
                txt += ', NOT bounded'
            parts.append(txt)
        if not parts:
            continue
        out.append(f'- {what}: ' + '; '.join(parts) + '.')
        flying = {lw: r for lw, r in runs.items() if not r.metrics['diverged']}
        if len(flying) == 3:
            ranked = sorted(flying, key=lambda lw: flying[lw].metrics['iae']['total'])
            out.append('  Ranking by total IAE: ' + ' < '.join(lw.upper() for lw in ranked)
                       + '.')
        elif runs and not flying:
            out.append('  All three controllers diverge: the delay margin of the default '
                       'gains lies below this delay.')
        base = {lw: R.get(f'compare_{lw}') for lw in flying}
        if cond == 'noise' and flying and all(base.values()):
            d_att = [_att_iae(flying[lw].metrics) - _att_iae(base[lw].metrics)
                     for lw in flying]
            d_pos = [_pos_iae(flying[lw].metrics) - _pos_iae(base[lw].metrics)
                     for lw in flying]
            if all(abs(a) > abs(p) for a, p in zip(d_att, d_pos)):
                out.append('  Most of the increase is in the roll/pitch IAE, which is measured '
                           'against the raw commanded angles: those are computed from the '
                           'noisy odometry, so they jump every step; the position IAE moves '
                           'much less.')
        if cond == 'delay' and flying and all(base.values()):
            lower = [lw for lw in flying if flying[lw].metrics['max_pos_error_last_half']
                     < base[lw].metrics['max_pos_error_last_half']]
            if lower:
                out.append('  The delay *lowers* the late tracking error of ' + ', '.join(
                    f'{lw.upper()} (largest error in the second half '
                    f'{fmt(base[lw].metrics["max_pos_error_last_half"], 4)} -> '
                    f'{fmt(flying[lw].metrics["max_pos_error_last_half"], 4)} m)'
                    for lw in lower) + '. A likely reason: driving the delayed measurement '
                    'onto the reference makes the vehicle lead it by the delay, which cancels '
                    'part of the phase lag from the uncompensated drag; not a benefit to rely '
                    'on (see the 40 ms runs).')
    out.append('')
    out.append('Reading the CI here: with motor lag the applied inputs are the lagged rotor '
               'speeds (applied CI below the commanded CI); a lag or a delay in the loop turns '
               'the sample-rate sgn switching into a slower limit cycle, so the '
               'total-variation rate drops although the inputs still switch (HFR stays '
               'high); pair it with HFR and the U plots.\n')
    return '\n'.join(out) + '\n'


# -- figures ------------------------------------------------------------------------------

def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    _plt().close(fig)
    return path


def run_figures(res, fig_dir):
    """
    Write the five figures of one run (paper style) and return {kind: path}.

    path: 3D path against the reference; position: x, y, z against time; attitude: roll,
    pitch, yaw against their commanded values; inputs: applied U1..U4; rotors: rotor speeds.
    """
    plt = _plt()
    rec = res.record
    base = os.path.join(fig_dir, safe_name(res.label))
    t, x, r = rec.t, rec.state, rec.ref
    title = (f'{res.label}: {res.scenario.law.upper()}, {res.scenario.mass:g} kg, wind '
             f'{res.scenario.wind_scale:g}')
    out = {}
    fig = plt.figure(figsize=(6.0, 5.0))
    ax = fig.add_subplot(projection='3d')
    ax.plot(x[:, 0], x[:, 1], x[:, 2], 'C0', lw=1.2, label='actual')
    ax.plot(r[:, 0], r[:, 1], r[:, 2], 'r--', lw=0.8, label='reference')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    out['path'] = _save(fig, base + '_path.png')

    fig, axs = plt.subplots(3, 1, figsize=(7.0, 6.0), sharex=True)
    for i, (lab, unit) in enumerate((('x', 'm'), ('y', 'm'), ('z', 'm'))):
        axs[i].plot(t, x[:, i], 'C0', lw=1.2, label='actual')
        axs[i].plot(t, r[:, i], 'r--', lw=0.8, label='desired')
        axs[i].set_ylabel(f'{lab} [{unit}]')
        axs[i].grid(alpha=0.3)
    axs[0].legend(fontsize=8, loc='best')
    axs[0].set_title(title, fontsize=9)
    axs[-1].set_xlabel('t [s]')
    out['position'] = _save(fig, base + '_position.png')

    fig, axs = plt.subplots(3, 1, figsize=(7.0, 6.0), sharex=True)
    desired = (rec.att_ref[:, 0], rec.att_ref[:, 1], r[:, 9])
    for i, lab in enumerate(('roll phi', 'pitch theta', 'yaw psi')):
        axs[i].plot(t, x[:, 6 + i], 'C1', lw=1.0, label='actual')
        axs[i].plot(t, desired[i], 'k--', lw=0.6, label='commanded')
        axs[i].set_ylabel(f'{lab} [rad]')
        axs[i].grid(alpha=0.3)
    axs[0].legend(fontsize=8, loc='best')
    axs[0].set_title(title, fontsize=9)
    axs[-1].set_xlabel('t [s]')
    out['attitude'] = _save(fig, base + '_attitude.png')

    u = metrics.remix(rec.rotor_speeds, rec.vehicle)
    fig, axs = plt.subplots(4, 1, figsize=(7.0, 7.0), sharex=True)
    for i, lab in enumerate(('U1 [N]', 'U2 [N m]', 'U3 [N m]', 'U4 [N m]')):
        axs[i].plot(t, u[:, i], 'C2', lw=0.4)
        axs[i].set_ylabel(lab)
        axs[i].grid(alpha=0.3)
    axs[0].set_title(title + ' (applied inputs, dt 1 ms)', fontsize=9)
    axs[-1].set_xlabel('t [s]')
    out['inputs'] = _save(fig, base + '_inputs.png')

    fig, ax = plt.subplots(figsize=(7.0, 3.5))
    for i in range(4):
        ax.plot(t, rec.rotor_speeds[:, i], lw=0.4, label=f'rotor {i + 1}')
    ax.axhline(rec.vehicle['vehicle.omega_max'], color='k', ls=':', lw=1.0,
               label='omega_max')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('rotor speed [rad/s]')
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, ncol=5, loc='lower right')
    ax.grid(alpha=0.3)
    out['rotors'] = _save(fig, base + '_rotors.png')
    return out


def summary_figures(results, fig_dir):
    """Write the cross-run figures (comparison, mass sweep, wind, limitations)."""
    plt = _plt()
    R = _by_label(results)
    out = {}
    laws = [lab for lab in ('compare_smc', 'compare_bsmc', 'compare_bsc') if lab in R]
    if laws:
        fig, axs = plt.subplots(4, 1, figsize=(7.5, 7.5), sharex=True)
        for lab in laws:
            rec = R[lab].record
            sel = (rec.t >= 20.0) & (rec.t < 20.5)
            if not sel.any():
                sel = rec.t >= rec.t[-1] - 0.5
            u = metrics.remix(rec.rotor_speeds[sel], rec.vehicle)
            for i in range(4):
                axs[i].plot(rec.t[sel], u[:, i], lw=0.7, label=R[lab].scenario.law.upper())
        for i, lab in enumerate(('U1 [N]', 'U2 [N m]', 'U3 [N m]', 'U4 [N m]')):
            axs[i].set_ylabel(lab)
            axs[i].grid(alpha=0.3)
        axs[0].legend(fontsize=8, ncol=3)
        axs[0].set_title('Applied inputs on the circle at 1.5 kg, 0.5 s window (dt 1 ms)',
                         fontsize=9)
        axs[-1].set_xlabel('t [s]')
        out['compare_inputs'] = _save(fig, os.path.join(fig_dir, 'compare_inputs.png'))
        fig, axs = plt.subplots(1, 2, figsize=(9.0, 4.0))
        rec0 = R[laws[0]].record
        for lab in laws:
            rec = R[lab].record
            axs[0].plot(rec.state[:, 0], rec.state[:, 1], lw=0.8,
                        label=R[lab].scenario.law.upper())
            axs[1].plot(rec.t, np.linalg.norm(rec.state[:, :3] - rec.ref[:, :3], axis=1),
                        lw=0.8, label=R[lab].scenario.law.upper())
        axs[0].plot(rec0.ref[:, 0], rec0.ref[:, 1], 'k--', lw=0.8, label='reference')
        axs[0].set_xlabel('x [m]')
        axs[0].set_ylabel('y [m]')
        axs[0].axis('equal')
        axs[0].legend(fontsize=8)
        axs[1].set_yscale('log')
        axs[1].set_xlabel('t [s]')
        axs[1].set_ylabel('‖p - p_d‖ [m]')
        axs[1].grid(alpha=0.3)
        out['compare_paths'] = _save(fig, os.path.join(fig_dir, 'compare_paths.png'))
    ms = [r for r in results if r.group == 'mass']
    if ms:
        fig, ax = plt.subplots(figsize=(6.0, 3.5))
        mass = [r.scenario.mass for r in ms]
        ax.plot(mass, [r.metrics['iae']['total'] for r in ms], 'o-', label='ours')
        pm = PAPER['mass_total_iae']
        ax.plot(sorted(pm), [pm[k] for k in sorted(pm)], 's--', label='paper (Table 3)')
        ax.set_xlabel('mass [kg]')
        ax.set_ylabel('total IAE')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        out['mass'] = _save(fig, os.path.join(fig_dir, 'mass_sweep.png'))
    wd = [r for r in results if r.group == 'wind']
    if wd:
        fig, ax = plt.subplots(figsize=(6.0, 3.5))
        for mm in sorted({r.scenario.mass for r in wd}):
            rr = sorted((r for r in wd if r.scenario.mass == mm),
                        key=lambda r: r.scenario.wind_scale)
            ax.plot([r.scenario.wind_scale for r in rr],
                    [r.metrics['iae']['total'] for r in rr], 'o-', label=f'{mm:g} kg')
        ax.set_xlabel('wind scale [-]')
        ax.set_ylabel('total IAE')
        ax.set_yscale('log')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        out['wind'] = _save(fig, os.path.join(fig_dir, 'wind.png'))
    conds = ('none', 'lag', 'noise', 'delay', 'all')
    if any(r.group == 'limitations' for r in results):
        fig, axs = plt.subplots(1, 2, figsize=(9.0, 3.5))
        w = 0.25
        for j, law in enumerate(REPORT_ORDER):
            iae, ci = [], []
            for cond in conds:
                r = R.get(f'compare_{law}') if cond == 'none' else R.get(f'{cond}_{law}')
                iae.append(r.metrics['iae']['total'] if r else np.nan)
                ci.append(r.metrics['chattering_index'] if r else np.nan)
            xs = np.arange(len(conds)) + (j - (len(REPORT_ORDER) - 1) / 2) * w
            axs[0].bar(xs, iae, w, label=law.upper())
            axs[1].bar(xs, ci, w, label=law.upper())
        for ax, lab in ((axs[0], 'total IAE'), (axs[1], 'CI [1/s] (dt 1 ms)')):
            ax.set_xticks(np.arange(len(conds)))
            ax.set_xticklabels(conds)
            ax.set_ylabel(lab)
            ax.set_yscale('log')
            ax.grid(alpha=0.3, axis='y')
        axs[0].legend(fontsize=8)
        out['limitations'] = _save(fig, os.path.join(fig_dir, 'limitations.png'))
    return out


def main_from_bringup(args):
    """
    Run quad_bringup --suite NAME [--in-process]; return the exit code.

    :param args: quad_bringup's parsed arguments
    """
    import shlex
    if args.in_process and not args.suite:
        print('quad_bringup: --in-process: needs --suite NAME', file=sys.stderr)
        return 2
    for opt, val in (('--law', args.law), ('--mass', args.mass), ('--wind', args.wind),
                     ('--params-file', args.params_file), ('--bag-name', args.bag_name)):
        if val is not None:
            print(f'quad_bringup: {opt}: does not apply to --suite (each run has its own)',
                  file=sys.stderr)
            return 2
    if args.realtime:
        print('quad_bringup: --realtime: does not apply to --suite (lockstep only)',
              file=sys.stderr)
        return 2
    if args.duration is not None and not 1e-3 <= args.duration <= 1e6:
        print(f'quad_bringup: --duration: {args.duration!r} is outside [0.001, 1e+06]',
              file=sys.stderr)
        return 2
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print('quad_bringup: --domain-id: must be in 0..232', file=sys.stderr)
        return 2
    only = [x for x in (args.only or '').split(',') if x] or None
    mode = 'in-process' if args.in_process else 'graph'
    stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
    bag_root = os.path.abspath(os.path.join(args.bag_dir, f'suite_{args.suite}_{stamp}'))
    try:
        items = select(load_suite(args.suite), only)
        for it in items:
            controller_params(it)
    except ConfigError as exc:
        print(f'quad_bringup: {exc}', file=sys.stderr)
        return 2
    quiet = args.quiet or args.json
    say = (lambda s: None) if quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    try:
        results = run_suite(args.suite, mode=mode, out=args.out, duration=args.duration,
                            only=only, figures=not args.no_figures, bag_root=bag_root,
                            domain_id=args.domain_id, progress=say,
                            command='quad_bringup ' + shlex.join(sys.argv[1:]))
    except ConfigError as exc:
        print(f'quad_bringup: {exc}', file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f'quad_bringup: {exc}', file=sys.stderr)
        return 1
    print(f'report: {os.path.abspath(os.path.join(args.out, "README.md"))}')
    if args.json:
        with open(os.path.join(args.out, 'results.json'), encoding='utf-8') as f:
            print(f.read())
    else:
        print_table(results)
    bad = [r.label for r in results if r.agreement is not None and r.agreement > AGREE_REL]
    if bad:
        print(f'quad_bringup: graph and in-process disagree on {", ".join(bad)}',
              file=sys.stderr)
        return 1
    return 0


def print_table(results):
    """Print the one-line-per-run summary to stdout."""
    print(' | '.join(METRIC_HEADERS))
    for r in results:
        print(' | '.join(str(c) for c in _metrics_row(r)))
