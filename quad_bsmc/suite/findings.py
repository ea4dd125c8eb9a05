"""
The report's explanations, with the numbers: what sets the chattering, what the wind does,
what each imperfection (motor lag, odometry noise, delay) does to the three controllers.

The set-up they name (masses, wind bounds, time constants, noise, delays, gust times) is read
from the runs' scenarios, i.e. config/scenarios.yaml, and the gains from
config/controller.yaml (quad_bsmc.controllers.default_params).
"""

import os

from quad_bsmc.laws import REPORT_ORDER
from quad_bsmc.metrics import BOUND_T0
from quad_bsmc.metrics_table import fmt, pct
from quad_bsmc.suite.runner import by_label

# the imperfections of the limitations group (labels <condition>_<law>); {tau_m} and {delay}
# are filled in from the runs' scenarios
LIMIT_CONDITIONS = (('lag', 'Motor lag ({tau_m})'), ('noise', 'Odometry noise'),
                    ('delay', 'A {delay} odometry delay'), ('delay40', 'A {delay} odometry delay'),
                    ('all', 'All three together (lag {tau_m}, noise, {delay} delay)'))


def att_iae(m):
    """Return the attitude part of the total IAE (phi + theta + psi) [rad s]."""
    return m['iae']['phi'] + m['iae']['theta'] + m['iae']['psi']


def pos_iae(m):
    """Return the position part of the total IAE (x + y + z) [m s]."""
    return m['iae']['x'] + m['iae']['y'] + m['iae']['z']


def ms(seconds):
    """Format a time [s] in ms."""
    return f'{seconds * 1e3:g} ms'


def setup(r, mass=True):
    """Return a run's set-up in words, e.g. 'Circle at 1.5 kg, calm'."""
    s = r.scenario
    wind = 'calm' if s.wind_scale == 0.0 else f'wind scale {s.wind_scale:g}'
    return s.trajectory.capitalize() + (f' at {s.mass:g} kg' if mass else '') + f', {wind}'


def _condition(R, cond):
    """Return the scenario of the runs of one imperfection (None if none ran)."""
    return next((r.scenario for lab, r in R.items() if lab.rsplit('_', 1)[0] == cond), None)


def condition_label(R, cond, what):
    """Return the label of an imperfection with its magnitudes."""
    s = _condition(R, cond)
    return what if s is None else what.format(tau_m=ms(s.tau_m), delay=ms(s.odom_delay))


def magnitudes(R):
    """Return the sentence with the magnitudes of the imperfections that ran."""
    parts = []
    lag, noise = _condition(R, 'lag'), _condition(R, 'noise')
    delays = [s for s in (_condition(R, c) for c in ('delay', 'delay40')) if s is not None]
    if lag is not None:
        parts.append(f'motor time constant {ms(lag.tau_m)}')
    if noise is not None:
        n = noise.odom_noise
        parts.append(f'Gaussian odometry noise per sample {100 * n["pos_std"]:g} cm '
                     f'(position), {1e3 * n["att_std"]:g} mrad (Euler angles), '
                     f'{100 * n["vel_std"]:g} cm/s (world velocity), {1e3 * n["rate_std"]:g} '
                     f'mrad/s (body rates), seed {n["seed"]}')
    if delays:
        parts.append('odometry delay ' + ', and '.join(ms(s.odom_delay) for s in delays)
                     + (' (the longer one to bracket the delay margin)' if len(delays) > 1
                        else ''))
    return ('Magnitudes (chosen, `config/scenarios.yaml`): ' + '; '.join(parts) + '.'
            if parts else '')


def limitation_text(results):
    """Return what each imperfection does to the three controllers, with the numbers."""
    R = by_label(results)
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
                   f'{fmt(pos_iae(mb))} -> {fmt(pos_iae(mr))}, attitude part '
                   f'{fmt(att_iae(mb))} -> {fmt(att_iae(mr))}), CI applied '
                   f'{fmt(mb["chattering_index"], 3)} -> {fmt(mr["chattering_index"], 3)} '
                   f'(commanded {fmt(mr["chattering_index_cmd"], 3)}), saturated '
                   f'{pct(mb["saturation_fraction"])} -> {pct(mr["saturation_fraction"])}')
            if not mr['bounded']:
                txt += ', NOT bounded'
            parts.append(txt)
        if not parts:
            continue
        out.append(f'- {condition_label(R, cond, what)}: ' + '; '.join(parts) + '.')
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
            d_att = [att_iae(flying[lw].metrics) - att_iae(base[lw].metrics)
                     for lw in flying]
            d_pos = [pos_iae(flying[lw].metrics) - pos_iae(base[lw].metrics)
                     for lw in flying]
            if all(abs(a) > abs(p) for a, p in zip(d_att, d_pos)):
                out.append('  Most of the increase is in the roll/pitch IAE, which is measured '
                           'against the raw commanded angles: those are computed from the '
                           'noisy odometry, so they jump every step; the position IAE moves '
                           'much less.')
        if cond == 'delay' and flying and all(base.values()):
            lower = [lw for lw in flying if flying[lw].metrics['max_pos_error_last_half']
                     < base[lw].metrics['max_pos_error_last_half']]
            longer = _condition(R, 'delay40')
            if lower:
                out.append('  The delay *lowers* the late tracking error of ' + ', '.join(
                    f'{lw.upper()} (largest error in the second half '
                    f'{fmt(base[lw].metrics["max_pos_error_last_half"], 4)} -> '
                    f'{fmt(flying[lw].metrics["max_pos_error_last_half"], 4)} m)'
                    for lw in lower) + '. A likely reason: driving the delayed measurement '
                    'onto the reference makes the vehicle lead it by the delay, which cancels '
                    'part of the phase lag from the uncompensated drag; not a benefit to rely '
                    'on' + (f' (see the {ms(longer.odom_delay)} runs).' if longer else '.'))
    out.append('')
    out.append('Reading the CI here: with motor lag the applied inputs are the lagged rotor '
               'speeds (applied CI below the commanded CI); a lag or a delay in the loop turns '
               'the sample-rate sgn switching into a slower limit cycle, so the '
               'total-variation rate drops although the inputs still switch (HFR stays '
               'high); pair it with HFR and the U plots.\n')
    return '\n'.join(out) + '\n'


def chattering_text(R):
    """Return what sets the chattering of BSMC and SMC here, with the numbers."""
    from quad_bsmc.controllers import default_params
    p = default_params()
    ci_bsc = R['compare_bsc'].metrics['chattering_index']
    ci_bsmc = R['compare_bsmc'].metrics['chattering_index']
    dt = R['compare_bsmc'].metrics['dt']
    v = R['compare_bsmc'].record.vehicle if R['compare_bsmc'].record is not None else None
    txt = (f'Not a claim of the paper, but plain to see: BSMC (pure sgn at {1e-3 / dt:g} kHz, '
           f'k1 > 0) chatters far more than BSC (CI {fmt(ci_bsmc, 3)} vs {fmt(ci_bsc, 3)}). ')
    if v is not None and 'compare_smc' in R:
        s1 = v['vehicle.mass'] * v['vehicle.g']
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


def _first_gust(wind_model):
    """Return the start of the first gust of the wind model [s]."""
    return min(wind_model[f'gust_{a}'][0] for a in ('x', 'y', 'z'))


def wind_text(R, figs):
    """Return what the wind does to the sliding mode and where a run was not bounded."""
    from quad_bsmc.controllers import default_params
    p = default_params()
    out = []
    calm, full = R.get('circle'), R.get('wind_1.0')
    if calm is not None and full is not None:
        sc, sf = calm.metrics['s_sign_changes'], full.metrics['s_sign_changes']
        bounds = ' / '.join(f'{full.scenario.wind_scale * a:g}'
                            for a in full.scenario.wind_model['amplitude'])
        out.append(f'At {calm.scenario.mass:g} kg the wind takes the z channel out of its '
                   f'sliding mode: s_z changes '
                   f'sign {sc["z"]:.0f} times per second calm and {sf["z"]:.0f} with the full '
                   f'wind (x: {sc["x"]:.1f} -> {sf["x"]:.1f}, y: {sc["y"]:.1f} -> '
                   f'{sf["y"]:.1f}; x and y do not slide even calm). The switching gains '
                   f'k1 = {p["bsmc.x.k1"]:g} / {p["bsmc.y.k1"]:g} / {p["bsmc.z.k1"]:g} m/s^2 are '
                   f'far below the wind bounds {bounds} m/s^2, so the reaching condition '
                   'k1 > sup|d| (docs/MODEL.md 2.1) does not hold and the linear term k2 s '
                   'does the '
                   'rejecting; that is why the CI falls with the wind '
                   f'({fmt(calm.metrics["chattering_index"], 3)} -> '
                   f'{fmt(full.metrics["chattering_index"], 3)}) and the error grows about '
                   'linearly with the scale.')
    bad = [r for r in R.values() if r.group == 'wind' and not r.metrics['bounded']]
    for r in bad:
        m = r.metrics
        gust = _first_gust(r.scenario.wind_model)
        early = (m['time_of_max_pos_error'] or 0.0) < gust
        f = figs.get(r.label) or {}
        links = ', '.join(f'[{k}](figures/{os.path.basename(f[k])})'
                          for k in ('position', 'attitude') if k in f)
        out.append(f'{r.label} is not bounded: its largest error after {BOUND_T0:g} s, '
                   f'{fmt(m["max_pos_error_after_t0"], 3)} m, is at t = '
                   f'{fmt(m["time_of_max_pos_error"], 2)} s'
                   + (f' (before the first gust at {gust:g} s: the tail of the take-off '
                      'transient)' if early else '')
                   + f'; largest tilt {fmt(m["max_tilt"], 3)} rad; in the second half the '
                   f'error stays below {fmt(m["max_pos_error_last_half"], 3)} m.'
                   + (f' See its figures ({links}).' if links else ''))
    return '\n\n'.join(out) + '\n' if out else ''
