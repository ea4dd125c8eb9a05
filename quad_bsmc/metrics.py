"""
Performance metrics of a run (docs/MODEL.md 4.2, 5 and 6): one implementation for the
in-process runs, the bag analysis, the suite and the GA. from_log() and extended() take a
run's quad_bsmc.record.Record, the other functions arrays.

Inputs are per-step arrays (step k at t[k], period dt):
    meas (N, 12) measured state, ref (N, 12) reference, att_ref (N, 2) raw desired roll and
    pitch [rad], u_applied (N, 4) applied U1 [N], U2..U4 [N m], rotor_speeds (N, 4) [rad/s],
    saturated (N,) flags.
"""

import math

import numpy as np

AXES = ('x', 'y', 'z', 'phi', 'theta', 'psi')
CHATTER_T0 = 5.0      # [s] window start of the chattering index, docs/MODEL.md 6
HFR_CUTOFF = 5.0      # [Hz] docs/MODEL.md 6
BOUND_T0 = 5.0        # [s] 'bounded' is judged after take-off (docs/MODEL.md 6 window start)
BOUND_POS = 0.5       # [m] 'bounded': ‖p - p_d‖ stays below this for t >= BOUND_T0


def tracking_errors(meas, ref, att_ref):
    """
    Return the (N, 6) tracking errors e = desired - actual for x, y, z, phi, theta, psi.

    Roll and pitch are measured against the raw desired angles; yaw error is wrapped.
    """
    e = np.empty((len(meas), 6))
    e[:, 0:3] = ref[:, 0:3] - meas[:, 0:3]
    e[:, 3] = att_ref[:, 0] - meas[:, 6]
    e[:, 4] = att_ref[:, 1] - meas[:, 7]
    e[:, 5] = np.angle(np.exp(1j * (ref[:, 9] - meas[:, 8])))
    return e


def integral_errors(t, e, dt):
    """Return (iae, ise, itae) dicts over AXES plus 'total' (the plain sum of the six)."""
    res = []
    for w in (np.abs(e), e * e, t[:, None] * np.abs(e)):
        vals = w.sum(axis=0) * dt
        d = {a: float(v) for a, v in zip(AXES, vals)}
        d['total'] = float(sum(d[a] for a in AXES))
        res.append(d)
    return tuple(res)


def chattering(t, u_applied, dt, scales, t0=CHATTER_T0):
    """
    Return (ci, tv (4,), hfr (4,)) on the applied inputs over t >= t0 (docs/MODEL.md 6).

    :param scales: (S1 [N], S2, S3, S4 [N m]) normalising the total variation
    """
    sel = t >= t0
    u = u_applied[sel]
    if len(u) < 4:
        return float('nan'), [float('nan')] * 4, [float('nan')] * 4
    tw = len(u) * dt
    tv = np.abs(np.diff(u, axis=0)).sum(axis=0) / (tw * np.asarray(scales))
    x = (u - u.mean(axis=0)) * np.hanning(len(u))[:, None]
    spec = np.abs(np.fft.rfft(x, axis=0)) ** 2
    f = np.fft.rfftfreq(len(u), dt)
    tot = spec[f > 0].sum(axis=0)
    hi = spec[f > HFR_CUTOFF].sum(axis=0)
    hfr = np.where(tot > 0, hi / np.where(tot > 0, tot, 1.0), 0.0)
    return float(tv.mean()), [float(v) for v in tv], [float(v) for v in hfr]


def rotor_tv(t, rotor_speeds, dt, omega_max, t0=CHATTER_T0):
    """
    Return (mean, per rotor (4,)) normalised total-variation rate of the rotor speeds [1/s].

    TV_i = sum |w_i[k+1] - w_i[k]| / (T_w omega_max) over t >= t0 (docs/MODEL.md 6, item 3: what
    heats the motors). Like the chattering index it depends on dt; report it with dt.

    :param rotor_speeds: applied rotor speeds [rad/s] (N, 4)
    :param omega_max: rotor speed limit [rad/s]
    """
    sel = np.asarray(t) >= t0
    w = np.asarray(rotor_speeds)[sel]
    if len(w) < 2:
        return float('nan'), [float('nan')] * 4
    tv = np.abs(np.diff(w, axis=0)).sum(axis=0) / (len(w) * dt * omega_max)
    return float(tv.mean()), [float(v) for v in tv]


def step_metrics(t, y, y0, yf):
    """
    Return rise time (10 -> 90 %), settling time (last exit of a +-2 % band) [s] and overshoot
    [-] of a response y(t) from y0 to the final value yf (docs/MODEL.md 5).

    Values are None where they do not apply (no step, never reached).
    """
    span = yf - y0
    if abs(span) < 1e-9:
        return {'rise_time': None, 'settling_time': None, 'overshoot': None}
    frac = (y - y0) / span
    i10 = np.argmax(frac >= 0.1) if np.any(frac >= 0.1) else None
    i90 = np.argmax(frac >= 0.9) if np.any(frac >= 0.9) else None
    rise = float(t[i90] - t[i10]) if i10 is not None and i90 is not None else None
    outside = np.abs(y - yf) > 0.02 * abs(span)
    if not outside.any():
        settle = float(t[0])
    elif outside[-1]:
        settle = None
    else:
        settle = float(t[np.nonzero(outside)[0][-1] + 1])
    over = float(max((np.max(frac) - 1.0), 0.0))
    return {'rise_time': rise, 'settling_time': settle, 'overshoot': over}


def compute(t, meas, ref, att_ref, u_applied, rotor_speeds, saturated, dt, scales,
            diverged=False, step_axes=()):
    """
    Return the metrics dict (docs/INTERFACES.md quad_analyze --json keys).

    :param scales: chattering normalisation (S1..S4), see chattering_scales()
    :param step_axes: indices (0 x, 1 y, 2 z) for which to report step metrics
    """
    e = tracking_errors(meas, ref, att_ref)
    iae, ise, itae = integral_errors(t, e, dt)
    ci, tv, hfr = chattering(t, u_applied, dt, scales)
    res = {
        'iae': iae, 'ise': ise, 'itae': itae,
        'chattering_index': ci,
        'tv': dict(zip(('u1', 'u2', 'u3', 'u4'), tv)),
        'hfr': dict(zip(('u1', 'u2', 'u3', 'u4'), hfr)),
        'saturation_fraction': float(np.mean(saturated)) if len(saturated) else 0.0,
        'max_rotor_speed': float(np.max(rotor_speeds)) if len(rotor_speeds) else 0.0,
        'duration_s': float(len(t) * dt),
        'dt': float(dt),
        'diverged': bool(diverged),
    }
    if step_axes:
        res['step'] = {AXES[i]: step_metrics(t, meas[:, i], meas[0, i], ref[-1, i])
                       for i in step_axes}
    return res


def chattering_scales(mass, g, arm, k, b, omega_max):
    """Return (S1, S2, S3, S4) = (m g, l k w_max^2, l k w_max^2, 2 b w_max^2)."""
    w2 = omega_max * omega_max
    return (mass * g, arm * k * w2, arm * k * w2, 2.0 * b * w2)


def vehicle_scales(vehicle):
    """Return chattering_scales() of a dict of 'vehicle.*' parameters."""
    return chattering_scales(vehicle['vehicle.mass'], vehicle['vehicle.g'],
                             vehicle['vehicle.arm_length'], vehicle['vehicle.k_thrust'],
                             vehicle['vehicle.b_drag'], vehicle['vehicle.omega_max'])


def compute_on_vehicle(vehicle, t, state, ref, att_ref, rotor_speeds, saturated, dt, diverged,
                       step_axes=()):
    """
    Return compute() of a run of the vehicle (dict of 'vehicle.*' parameters, mass the run's
    mass): the applied U1..U4 are re-mixed from the rotor speeds [rad/s] (N, 4) and the
    chattering is normalised by vehicle_scales().
    """
    return compute(t, state, ref, att_ref, remix(rotor_speeds, vehicle), rotor_speeds,
                   saturated, dt, vehicle_scales(vehicle), diverged=diverged,
                   step_axes=step_axes)


def step_axes(ref):
    """
    Return the axes (0 x, 1 y, 2 z) whose step metrics mean something: those whose position
    reference is constant over the run, i.e. a step at t = 0 (docs/MODEL.md 5: the constant
    parts of the references are steps at t = 0). A moving reference (the circle's x and y, the
    helix's altitude ramp) has no rise time or overshoot. For the four trajectories of
    docs/MODEL.md 5.1-5.4: set-point x, y, z; circle and figure-of-eight z; helix none.

    :param ref: reference (N, 12) of the run
    """
    ref = np.asarray(ref)
    if len(ref) < 2:
        return ()
    return tuple(i for i in range(3) if float(np.ptp(ref[:, i])) < 1e-9)


def from_log(rec, vehicle=None):
    """
    Return the metrics of a run's quad_bsmc.record.Record (in-process or from a bag):
    compute_on_vehicle() on the true state (rec.state), step metrics on step_axes(rec.ref),
    and 'diverged_at' [s] when the time of divergence is known.

    With odometry noise or delay, what the controller measured (rec.meas) is not where the
    vehicle was: the errors are taken on rec.truth when the record has it.

    :param vehicle: dict of 'vehicle.*' parameters (mass is the run's mass); default
        rec.vehicle
    """
    res = compute_on_vehicle(rec.vehicle if vehicle is None else vehicle, rec.t, rec.state,
                             rec.ref, rec.att_ref, rec.rotor_speeds, rec.saturated, rec.dt,
                             rec.diverged, step_axes(rec.ref))
    if rec.diverged_at is not None:
        res['diverged_at'] = rec.diverged_at
    return res


def extended(rec):
    """
    Return from_log(rec) plus the measures the paper suite reports besides them.

    Extras: rotor-speed TV (rotor_tv), sign changes per second of each sliding variable over
    the chattering window (about 1/dt when the channel is in sliding mode with sample-rate
    switching), the chattering index of the commanded inputs (re-mixed rotor commands;
    differs from the applied ones with motor lag), yaw step metrics, the largest position
    error after BOUND_T0 [m] and when it happened [s], the largest error in the second half of
    the run [m], the largest tilt [rad], whether the rotor commands stayed finite and inside
    [0, omega_max], and 'bounded' (see bounded()).
    """
    v = rec.vehicle
    scales = vehicle_scales(v)
    m = from_log(rec)
    wmax = v['vehicle.omega_max']
    m['rotor_tv'], m['rotor_tv_each'] = rotor_tv(rec.t, rec.rotor_speeds, rec.dt, wmax)
    if len(rec.t):
        m['yaw_step'] = step_metrics(rec.t, rec.state[:, 8], rec.state[0, 8], rec.ref[-1, 9])
    else:
        m['yaw_step'] = {'rise_time': None, 'settling_time': None, 'overshoot': None}
    ci_cmd, _, _ = chattering(rec.t, remix(rec.rotor_cmd, v), rec.dt, scales)
    m['chattering_index_cmd'] = ci_cmd
    win = rec.t >= CHATTER_T0
    tw = win.sum() * rec.dt
    s = rec.sliding
    m['s_sign_changes'] = {
        a: float(np.count_nonzero(np.diff(np.sign(s[win, i])) != 0) / tw) if tw > 0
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

    :param m: extended() metrics of the run
    :param t_end: last step time of the run [s]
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
    """Return the largest relative difference between two metrics dicts' numbers (inf if
    one has a number the other has not; NaN equals NaN)."""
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


def remix(rotor_speeds, vehicle):
    """Return the applied (U1..U4) (N, 4) re-mixed from rotor speeds [rad/s] (N, 4)."""
    k = vehicle['vehicle.k_thrust']
    b = vehicle['vehicle.b_drag']
    arm = vehicle['vehicle.arm_length']
    w2 = np.asarray(rotor_speeds) ** 2
    u = np.empty_like(w2)
    u[:, 0] = k * w2.sum(axis=1)
    u[:, 1] = arm * k * (w2[:, 3] - w2[:, 1])
    u[:, 2] = arm * k * (w2[:, 2] - w2[:, 0])
    u[:, 3] = b * (-w2[:, 0] + w2[:, 1] - w2[:, 2] + w2[:, 3])
    return u
