"""
The paper's numbers and claims, checked against a suite's results.

PAPER holds the paper's numbers as docs/MODEL.md 5 lists them; claims() turns each claim (or
number) whose runs are in the results into (claim, paper, ours, holds), with the numbers in
the text. The runs' set-up (mass, wind, trajectory) is read from the results, that is from
config/scenarios.yaml, and the paper's values from PAPER: the text restates neither. No model
or gain is adjusted to fit the paper.
"""

from quad_bsmc.metrics import BOUND_POS, BOUND_T0
from quad_bsmc.metrics_table import fmt, pct
from quad_bsmc.suite.runner import by_label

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
    'compare_mass': 1.5,            # [kg] the mass of Table 5
    'wind_masses': (0.5, 12.0),     # [kg] with wind the vehicle handles 0.5-12 kg (5.6)
}

# tolerances of the checked numbers
GAIN_POINTS = 10.0        # [percentage points] BSMC's IAE gain over BSC
IAE_REL = 0.1             # [-] BSMC's total IAE on the circle
CI_RATIO = 5.0            # [-] BSMC's chattering index at most 1/CI_RATIO of SMC's
LIGHT_REL = 0.01          # [-] 0.5 kg against 1.5 kg
OVERSHOOT_ABS = 0.01      # [-] set-point z overshoot
NO_OVERSHOOT = 0.005      # [-] 'no overshoot' of the set-point x and y


def ratio(a, b):
    """Return a / b (inf for b = 0)."""
    return a / b if b else float('inf')


def where(r):
    """Return 'the circle at 1.5 kg' of a run (its trajectory and mass)."""
    return f'the {r.scenario.trajectory} at {r.scenario.mass:g} kg'


def claims(results):
    """
    Return the claim checks: list of (claim, paper, ours, holds) with the numbers in text.

    Only claims whose runs are in results are checked.
    """
    R = by_label(results)
    out = []

    def total(label):
        return R[label].metrics['iae']['total']

    if all(k in R for k in ('compare_bsc', 'compare_smc', 'compare_bsmc')):
        b, s, m = total('compare_bsc'), total('compare_smc'), total('compare_bsmc')
        p = PAPER['compare_total_iae']
        out.append((f'claim: total IAE on {where(R["compare_bsmc"])}: BSMC < BSC < SMC '
                    '(Table 5)',
                    f'BSMC {p["bsmc"]}, BSC {p["bsc"]}, SMC {p["smc"]}',
                    f'BSMC {fmt(m)}, BSC {fmt(b)}, SMC {fmt(s)}', m < b < s))
        gain_p, gain_o = 100 * (1 - p['bsmc'] / p['bsc']), 100 * (1 - m / b)
        out.append((f'number: BSMC\'s total IAE {gain_p:.0f} % below BSC\'s (Table 5; within '
                    f'{GAIN_POINTS:g} points)',
                    f'{gain_p:.1f} % lower', f'{gain_o:.1f} % lower',
                    abs(gain_o - gain_p) <= GAIN_POINTS))
        ci_m = R['compare_bsmc'].metrics['chattering_index']
        ci_s = R['compare_smc'].metrics['chattering_index']
        dt_ms = R['compare_bsmc'].metrics['dt'] * 1e3
        out.append((f'claim: chattering index of BSMC at most 1/{CI_RATIO:g} of SMC\'s (same '
                    f'run, dt {dt_ms:g} ms)',
                    'SMC inputs chatter, BSMC reduces it (Fig. 14; no number)',
                    f'CI BSMC {fmt(ci_m)}, SMC {fmt(ci_s)}: ratio {fmt(ratio(ci_m, ci_s))}',
                    ci_m <= ci_s / CI_RATIO))
        out.append(('claim: BSMC reduces chattering vs SMC at equal or better IAE '
                    '(docs/MODEL.md 6)',
                    'yes', f'CI {fmt(ci_m)} < {fmt(ci_s)}, IAE {fmt(m)} <= {fmt(s)}',
                    ci_m < ci_s and m <= s))
        out.append((f'number: BSMC total IAE on the {R["compare_bsmc"].scenario.trajectory} '
                    f'as the paper\'s (within {100 * IAE_REL:g} %)',
                    f'{p["bsmc"]}', f'{fmt(m)} ({100 * (m / p["bsmc"] - 1):+.1f} %)',
                    abs(m / p['bsmc'] - 1) <= IAE_REL))
    if 'circle_m18' in R:
        r = R['circle_m18'].metrics
        paper = PAPER['mass_total_iae'].get(R['circle_m18'].scenario.mass)
        out.append((f'claim: {R["circle_m18"].scenario.mass:g} kg on the '
                    f'{R["circle_m18"].scenario.trajectory}: no divergence, no blow-up of the '
                    'rotor commands',
                    f'flies, total IAE {paper}',
                    f'diverged {fmt(r["diverged"])}, commands inside [0, omega_max] '
                    f'{fmt(r["rotor_cmd_ok"])}, total IAE {fmt(r["iae"]["total"])}, '
                    f'saturated {pct(r["saturation_fraction"])}',
                    (not r['diverged']) and r['rotor_cmd_ok']))
    masses = [lab for lab in ('circle_m0.5', 'circle_m1.5', 'circle_m10', 'circle_m15',
                              'circle_m18') if lab in R]
    if len(masses) == 5:
        tot = [total(lab) for lab in masses]
        kg = [R[lab].scenario.mass for lab in masses]
        pm = PAPER['mass_total_iae']
        out.append((f'claim: total IAE grows with the payload from {kg[1]:g} to {kg[-1]:g} kg '
                    '(Table 3)',
                    ' < '.join(str(pm.get(k)) for k in kg[1:]),
                    ' < '.join(fmt(v) for v in tot[1:]),
                    all(a < b for a, b in zip(tot[1:], tot[2:]))))
        out.append((f'number: {kg[0]:g} kg tracks as well as {kg[1]:g} kg (within '
                    f'{100 * LIGHT_REL:g} %, Table 3)',
                    f'{pm.get(kg[0])} vs {pm.get(kg[1])}', f'{fmt(tot[0])} vs {fmt(tot[1])}',
                    abs(tot[0] / tot[1] - 1) <= LIGHT_REL))
    if 'wind_m12_1.0' in R:
        r = R['wind_m12_1.0'].metrics
        s = R['wind_m12_1.0'].scenario
        out.append((f'claim: {s.mass:g} kg with the wind at scale {s.wind_scale:g} stays '
                    f'bounded (‖p - p_d‖ <= {BOUND_POS} m for t >= {BOUND_T0:g} s, no '
                    'divergence, commands in range)',
                    'handled', f'max ‖p - p_d‖ {fmt(r["max_pos_error_after_t0"])} m, '
                    f'total IAE {fmt(r["iae"]["total"])}', r['bounded']))
    wind = [r for r in results if r.group == 'wind']
    if wind:
        bad = [r for r in wind if not r.metrics['bounded']]
        kg = sorted({r.scenario.mass for r in wind})
        lo, hi = PAPER['wind_masses']
        out.append((f'claim: every wind magnitude rejected for {kg[0]:g}-{kg[-1]:g} kg '
                    '(bounded as above)',
                    f'yes ({lo:g}-{hi:g} kg)',
                    'all bounded' if not bad else 'not bounded: ' + ', '.join(
                        f'{r.label} (max ‖p - p_d‖ {fmt(r.metrics["max_pos_error_after_t0"])} '
                        f'm at t = {fmt(r.metrics["time_of_max_pos_error"], 2)} s, '
                        f'{fmt(r.metrics["max_pos_error_last_half"], 3)} m in the second half)'
                        for r in bad), not bad))
    if all(k in R for k in ('compare_smc_m12', 'compare_bsmc_m12')):
        s, m = R['compare_smc_m12'].metrics, R['compare_bsmc_m12'].metrics
        fails = s['diverged'] or not s['bounded']
        out.append((f'claim: SMC cannot handle {R["compare_smc_m12"].scenario.mass:g} kg, '
                    'BSMC can (Fig. 14)', 'SMC fails',
                    f'SMC: diverged {fmt(s["diverged"])}, bounded {fmt(s["bounded"])}, total '
                    f'IAE {fmt(s["iae"]["total"])}; BSMC: bounded {fmt(m["bounded"])}, total '
                    f'IAE {fmt(m["iae"]["total"])}', fails and m['bounded']))
    if 'setpoint' in R:
        st = R['setpoint'].metrics.get('step', {})
        z = st.get('z', {})
        pz = PAPER['setpoint']['step']['z'][2]
        out.append((f'number: set-point z overshoot {pct(pz)} (within {100 * OVERSHOOT_ABS:g} '
                    'point)', pct(pz), pct(z.get('overshoot')),
                    z.get('overshoot') is not None and abs(z['overshoot'] - pz) <= OVERSHOOT_ABS))
        nx = [a for a in ('x', 'y') if st.get(a, {}).get('overshoot') is not None]
        out.append((f'number: set-point x and y without overshoot (below {pct(NO_OVERSHOOT)})',
                    'none', ', '.join(f'{a} {pct(st[a]["overshoot"])}' for a in nx),
                    all(st[a]['overshoot'] < NO_OVERSHOOT for a in nx) and len(nx) == 2))
    return out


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
