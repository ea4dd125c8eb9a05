"""
Performance metrics of a run (docs/MODEL.md 4.2, 5 and 6): one implementation for the
in-process runs, the bag analysis, the suite and the GA. from_log() and extended() take a
run's quad_bsmc.record.Record, the other functions arrays.

Inputs are per-step arrays (step k at t[k], period dt):
    meas (N, 12) measured state, ref (N, 12) reference, att_ref (N, 2) raw desired roll and
    pitch [rad], u_applied (N, 4) applied U1 [N], U2..U4 [N m], rotor_speeds (N, 4) [rad/s],
    saturated (N,) flags.

METRICS (below) is the registry: one Metric entry per key of the metrics dict, with its unit,
definition and how the tables show it. compute(), from_log() and extended() build their dicts
from it in its order; quad_bsmc.metrics_table prints the entries marked shown; the tests are
parametrised over it. A new metric is its function here plus one entry (docs/EXTENDING.md).
"""

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np

AXES = ('x', 'y', 'z', 'phi', 'theta', 'psi')
INPUTS = ('u1', 'u2', 'u3', 'u4')
CHATTER_T0 = 5.0      # [s] window start of the chattering index, docs/MODEL.md 6
HFR_CUTOFF = 5.0      # [Hz] docs/MODEL.md 6
BOUND_T0 = 5.0        # [s] 'bounded' is judged after take-off (docs/MODEL.md 6 window start)
BOUND_POS = 0.5       # [m] 'bounded': ‖p - p_d‖ stays below this for t >= BOUND_T0
# [-] of omega_max: a rotor command this close to 0 or to omega_max is at that limit: the
# allocation bounds the squared speeds, whose rounding (about 1e-16 omega_max^2) leaves a
# rotor at the lower limit at up to 1.3e-9 omega_max (measured on the SMC circle)
SAT_LIMIT_TOL = 1e-6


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


def chattering_scales(mass, g, arm, k, b, omega_max):
    """Return (S1, S2, S3, S4) = (m g, l k w_max^2, l k w_max^2, 2 b w_max^2)."""
    w2 = omega_max * omega_max
    return (mass * g, arm * k * w2, arm * k * w2, 2.0 * b * w2)


def vehicle_scales(vehicle):
    """Return chattering_scales() of a dict of 'vehicle.*' parameters."""
    return chattering_scales(vehicle['vehicle.mass'], vehicle['vehicle.g'],
                             vehicle['vehicle.arm_length'], vehicle['vehicle.k_thrust'],
                             vehicle['vehicle.b_drag'], vehicle['vehicle.omega_max'])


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


class Run:
    """
    The per-step arrays of one run (module docstring) and what several metrics share,
    computed once.

    :param scales: chattering normalisation (S1..S4), see chattering_scales()
    :param step_axes: indices (0 x, 1 y, 2 z) for which to report step metrics
    :param diverged_at: time of divergence [s] when known
    :param rec: the run's quad_bsmc.record.Record (the extended metrics read it), or None
    :param vehicle: dict of 'vehicle.*' parameters (the extended metrics read it), or None
    """

    def __init__(self, t, state, ref, att_ref, u_applied, rotor_speeds, saturated, dt, scales,
                 diverged=False, step_axes=(), diverged_at=None, rec=None, vehicle=None):
        """Keep the arrays."""
        self.t, self.state, self.ref, self.att_ref = t, state, ref, att_ref
        self.u_applied, self.rotor_speeds, self.saturated = u_applied, rotor_speeds, saturated
        self.dt, self.scales, self.diverged, self.step_axes = dt, scales, diverged, step_axes
        self.diverged_at, self.rec, self.vehicle = diverged_at, rec, vehicle

    @classmethod
    def of_record(cls, rec, vehicle=None):
        """
        Return the Run of a quad_bsmc.record.Record: the true state (rec.state), the applied
        U1..U4 re-mixed from the rotor speeds, the chattering normalised by vehicle_scales(),
        step metrics on step_axes(rec.ref).

        :param vehicle: dict of 'vehicle.*' parameters (mass is the run's); default rec.vehicle
        """
        v = rec.vehicle if vehicle is None else vehicle
        return cls(rec.t, rec.state, rec.ref, rec.att_ref, remix(rec.rotor_speeds, v),
                   rec.rotor_speeds, rec.saturated, rec.dt, vehicle_scales(v), rec.diverged,
                   step_axes(rec.ref), rec.diverged_at, rec, v)

    @cached_property
    def integrals(self):
        """(iae, ise, itae) of integral_errors()."""
        return integral_errors(self.t, tracking_errors(self.state, self.ref, self.att_ref),
                               self.dt)

    @cached_property
    def chatter(self):
        """(ci, tv, hfr) of chattering() on the applied inputs."""
        return chattering(self.t, self.u_applied, self.dt, self.scales)

    @cached_property
    def rotor_tv(self):
        """(mean, per rotor) of rotor_tv() [1/s]."""
        return rotor_tv(self.t, self.rotor_speeds, self.dt, self.vehicle['vehicle.omega_max'])

    @cached_property
    def pos_error(self):
        """‖p - p_d‖ [m] at every step (N,)."""
        return np.linalg.norm(self.state[:, 0:3] - self.ref[:, 0:3], axis=1)

    @cached_property
    def late(self):
        """Steps with t >= BOUND_T0 (N,) bool."""
        return self.t >= BOUND_T0


def _sign_changes(r):
    win = r.t >= CHATTER_T0
    tw = win.sum() * r.dt
    s = r.rec.sliding
    return {a: float(np.count_nonzero(np.diff(np.sign(s[win, i])) != 0) / tw) if tw > 0
            else float('nan') for i, a in enumerate(AXES)}


def _yaw_step(r):
    if not len(r.t):
        return {'rise_time': None, 'settling_time': None, 'overshoot': None}
    return step_metrics(r.t, r.state[:, 8], r.state[0, 8], r.ref[-1, 9])


def _last_half(r):
    half = r.t >= 0.5 * r.t[-1] if len(r.t) else r.late
    return float(r.pos_error[half].max()) if half.any() else float('nan')


def _saturated_at(r, upper):
    """Return the share of the steps in which the allocation saturated with a rotor command
    at omega_max (upper) or at 0 (lower), or None without the run's rotor commands."""
    if r.rec is None:
        return None
    if not len(r.saturated):
        return 0.0
    cmd = r.rec.rotor_cmd
    w_max = r.vehicle['vehicle.omega_max']
    at = (np.max(cmd, axis=1) >= w_max * (1.0 - SAT_LIMIT_TOL) if upper
          else np.min(cmd, axis=1) <= w_max * SAT_LIMIT_TOL)
    return float(np.mean((r.saturated > 0.0) & at))


def _rotor_cmd_ok(r):
    cmd = r.rec.rotor_cmd
    return bool(np.all(np.isfinite(cmd)) and np.all(cmd >= 0.0)
                and np.all(cmd <= r.vehicle['vehicle.omega_max']))


@dataclass(frozen=True)
class Metric:
    """
    One key of the metrics dict (docs/INTERFACES.md, quad_analyze --json; results.json).

    :param key: its key
    :param unit: SI unit ('-' dimensionless)
    :param definition: what it is, with its docs/MODEL.md section
    :param value: value(run, m) -> the value; run is a Run, m the dict of the entries before
        it (a metric may read an earlier one)
    :param parts: keys of a dict value (per axis, per input); () otherwise
    :param extended: computed only by extended() (the suite's measures; needs run.rec)
    :param when: when(run, extended) -> False where the key is left out; None: always there
    :param shown: shown in quad_bringup's and quad_analyze's tables and compared A/B
    :param decimals: decimals of the shown number (quad_bsmc.metrics_table.fmt)
    :param error: an error metric: meaningless (shown as 'diverged') for a diverged run
    :param needs: the topics of a bag it needs besides odom, reference and rotor_speeds
        ('attitude_reference', 'controller_state'): in a bag without one (Record.missing) it
        is None, and the metrics dict's 'not_available' says why
    :param needs_parts: the parts of a dict value that need them (() : the whole value)
    """

    key: str
    unit: str
    definition: str
    value: Callable
    parts: tuple = ()
    extended: bool = False
    when: Callable = None
    shown: bool = False
    decimals: int = 4
    error: bool = False
    needs: tuple = ()
    needs_parts: tuple = ()


_TOTAL = AXES + ('total',)
# roll and pitch are measured against attitude_reference; the total sums them
_ATT = {'needs': ('attitude_reference',), 'needs_parts': ('phi', 'theta', 'total')}
_STATE = {'needs': ('controller_state',)}   # the allocation's flag and the rotor commands
NOT_AVAILABLE = {   # why, per topic a bag may lack (Metric.needs)
    'attitude_reference': 'no attitude_reference in the bag (the desired roll and pitch the '
                          'errors are taken against)',
    'controller_state': "no controller_state in the bag (the allocation's saturation flag and "
                        'rotor commands)',
}
_STEP_UNIT = 'rise_time, settling_time [s], overshoot [-]'
METRICS = (
    Metric('iae', 'm s (x, y, z), rad s (phi, theta, psi)',
           'integral of |e| per axis, total = plain sum of the six (docs/MODEL.md 4.2)',
           lambda r, m: r.integrals[0], _TOTAL, shown=True, error=True, **_ATT),
    Metric('ise', 'm^2 s (x, y, z), rad^2 s (phi, theta, psi)',
           'integral of e^2 per axis, total = plain sum (docs/MODEL.md 4.2)',
           lambda r, m: r.integrals[1], _TOTAL, shown=True, error=True, **_ATT),
    Metric('itae', 'm s^2 (x, y, z), rad s^2 (phi, theta, psi)',
           'integral of t |e| per axis, total = plain sum (docs/MODEL.md 4.2)',
           lambda r, m: r.integrals[2], _TOTAL, shown=True, error=True, **_ATT),
    Metric('chattering_index', '1/s', 'CI: mean normalised total-variation rate of the applied '
           'U1..U4 over t >= CHATTER_T0 (docs/MODEL.md 6); NaN with fewer than 4 steps there',
           lambda r, m: r.chatter[0], shown=True, error=True),
    Metric('tv', '1/s', 'normalised total-variation rate of each applied input over '
           't >= CHATTER_T0 (docs/MODEL.md 6)',
           lambda r, m: dict(zip(INPUTS, r.chatter[1])), INPUTS),
    Metric('hfr', '-', 'share of each applied input\'s power above HFR_CUTOFF over '
           't >= CHATTER_T0 (docs/MODEL.md 6)',
           lambda r, m: dict(zip(INPUTS, r.chatter[2])), INPUTS),
    Metric('saturation_fraction', '-', 'share of the steps in which the allocation saturated '
           '(docs/MODEL.md 1.6)',
           lambda r, m: float(np.mean(r.saturated)) if len(r.saturated) else 0.0,
           shown=True, error=True, **_STATE),
    Metric('saturation_upper', '-', 'share of the steps in which the allocation saturated with '
           'a rotor command at omega_max (the upper limit; docs/MODEL.md 1.6); a step with '
           'rotors at both limits counts here and in saturation_lower, one whose yaw part moved '
           'the rotor back inside in neither; None without the rotor commands (compute())',
           lambda r, m: _saturated_at(r, True), shown=True, error=True, **_STATE),
    Metric('saturation_lower', '-', 'share of the steps in which the allocation saturated with '
           'a rotor command at 0 (the lower limit: a rotor stopped; docs/MODEL.md 1.6)',
           lambda r, m: _saturated_at(r, False), shown=True, error=True, **_STATE),
    Metric('max_rotor_speed', 'rad/s', 'largest applied rotor speed',
           lambda r, m: float(np.max(r.rotor_speeds)) if len(r.rotor_speeds) else 0.0,
           shown=True, decimals=1),
    Metric('duration_s', 's', 'steps flown x dt', lambda r, m: float(len(r.t) * r.dt),
           shown=True, decimals=3),
    Metric('dt', 's', 'control and plant step', lambda r, m: float(r.dt)),
    Metric('diverged', '-', 'the run left the flight envelope (docs/MODEL.md 2.8)',
           lambda r, m: bool(r.diverged)),
    Metric('step', _STEP_UNIT, 'step_metrics() of the axes of step_axes() (docs/MODEL.md 5)',
           lambda r, m: {AXES[i]: step_metrics(r.t, r.state[:, i], r.state[0, i],
                                               r.ref[-1, i]) for i in r.step_axes},
           when=lambda r, ext: bool(r.step_axes)),
    Metric('diverged_at', 's', 'time of divergence (None: not diverged or not known)',
           lambda r, m: r.diverged_at, when=lambda r, ext: ext or r.diverged_at is not None),
    Metric('rotor_tv', '1/s', 'rotor_tv(): mean normalised total-variation rate of the rotor '
           'speeds over t >= CHATTER_T0 (docs/MODEL.md 6)', lambda r, m: r.rotor_tv[0],
           extended=True),
    Metric('rotor_tv_each', '1/s', 'rotor_tv() of each rotor (list of 4)',
           lambda r, m: r.rotor_tv[1], extended=True),
    Metric('yaw_step', _STEP_UNIT, 'step_metrics() of the yaw angle', lambda r, m: _yaw_step(r),
           extended=True),
    Metric('chattering_index_cmd', '1/s', 'chattering index of the commanded inputs (re-mixed '
           'rotor commands; differs from the applied ones with motor lag)',
           lambda r, m: chattering(r.t, remix(r.rec.rotor_cmd, r.vehicle), r.dt,
                                   r.scales)[0], extended=True, **_STATE),
    Metric('s_sign_changes', '1/s', 'sign changes per second of each sliding variable over '
           't >= CHATTER_T0 (about 1/dt in sliding mode with sample-rate switching)',
           lambda r, m: _sign_changes(r), AXES, extended=True, **_STATE),
    Metric('max_pos_error_after_t0', 'm', 'largest ‖p - p_d‖ for t >= BOUND_T0',
           lambda r, m: float(r.pos_error[r.late].max()) if r.late.any() else float('nan'),
           extended=True),
    Metric('time_of_max_pos_error', 's', 'when max_pos_error_after_t0 happened',
           lambda r, m: float(r.t[r.late][np.argmax(r.pos_error[r.late])]) if r.late.any()
           else None, extended=True),
    Metric('max_pos_error_last_half', 'm', 'largest ‖p - p_d‖ in the second half of the run',
           lambda r, m: _last_half(r), extended=True),
    Metric('max_tilt', 'rad', 'largest |roll| or |pitch|',
           lambda r, m: float(np.abs(r.state[:, 6:8]).max()) if len(r.t) else float('nan'),
           extended=True),
    Metric('rotor_cmd_ok', '-', 'the rotor commands stayed finite and inside [0, omega_max]',
           lambda r, m: _rotor_cmd_ok(r), extended=True, **_STATE),
    Metric('bounded', '-', 'bounded(): no divergence, rotor commands ok, ‖p - p_d‖ <= '
           'BOUND_POS for t >= BOUND_T0',
           lambda r, m: bounded(m, r.t[-1] if len(r.t) else 0.0), extended=True),
)
BY_KEY = {x.key: x for x in METRICS}


def evaluate(run, extended=False):
    """Return the metrics dict of a Run: every METRICS entry in order (the extended ones only
    if extended), each where its when() allows; what needs a topic the run's bag lacks is None,
    and 'not_available' ({dotted key: reason}, only then) says why."""
    m, na = {}, {}
    missing = run.rec.missing if run.rec is not None else ()
    for x in METRICS:
        if (x.extended and not extended) or (x.when is not None and not x.when(run, extended)):
            continue
        v = x.value(run, m)
        gone = [t for t in x.needs if t in missing]
        if gone:
            why = '; '.join(NOT_AVAILABLE[t] for t in gone)
            if x.needs_parts:
                v = dict(v, **{p: None for p in x.needs_parts})
                na.update({f'{x.key}.{p}': why for p in x.needs_parts})
            else:
                v = None
                na[x.key] = why
        m[x.key] = v
    if na:
        m['not_available'] = na
    return m


def compute(t, meas, ref, att_ref, u_applied, rotor_speeds, saturated, dt, scales,
            diverged=False, step_axes=()):
    """
    Return the metrics dict of per-step arrays (docs/INTERFACES.md quad_analyze --json keys):
    the METRICS entries that are not extended.

    :param scales: chattering normalisation (S1..S4), see chattering_scales()
    :param step_axes: indices (0 x, 1 y, 2 z) for which to report step metrics
    """
    return evaluate(Run(t, meas, ref, att_ref, u_applied, rotor_speeds, saturated, dt, scales,
                        diverged, step_axes))


def from_log(rec, vehicle=None):
    """
    Return the metrics of a run's quad_bsmc.record.Record (in-process or from a bag):
    compute() on Run.of_record(rec, vehicle) (the true state, re-mixed inputs, step metrics on
    step_axes(rec.ref)), and 'diverged_at' [s] when the time of divergence is known.

    With odometry noise or delay, what the controller measured (rec.meas) is not where the
    vehicle was: the errors are taken on rec.truth when the record has it (rec.state).

    :param vehicle: dict of 'vehicle.*' parameters (mass is the run's mass); default
        rec.vehicle
    """
    return evaluate(Run.of_record(rec, vehicle))


def extended(rec):
    """Return from_log(rec) plus the METRICS entries marked extended (the measures the paper
    suite reports besides them; 'diverged_at' always, None when not diverged)."""
    return evaluate(Run.of_record(rec), extended=True)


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
