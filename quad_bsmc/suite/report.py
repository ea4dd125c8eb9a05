"""
The suite's report: README.md (Markdown) and results.json of a suite's results.

The report puts our numbers beside the paper's (docs/MODEL.md 5; claims.PAPER), says plainly
where a claim of the paper does not hold here (claims.claims), and links one set of figures per
run (figures/). The runs' set-up (masses, wind, imperfections, durations) is read from the
results, i.e. from config/scenarios.yaml, the gains from config/controller.yaml: the prose
restates no value of the configuration. results.json holds every number of the report, as
strict JSON (quad_sim.cli.json_text: an undefined metric is null).
"""

import os

import numpy as np

from quad_bsmc.laws import REPORT_ORDER
from quad_bsmc.metrics import AXES, BOUND_POS, BOUND_T0, CHATTER_T0, HFR_CUTOFF
from quad_bsmc.metrics_table import Field, fmt, grid, pct, per_input, SUMMARY, table
from quad_bsmc.suite import beyond, findings
from quad_bsmc.suite.claims import claims, disagreements, PAPER
from quad_bsmc.suite.runner import AGREE_REL, by_label
from quad_sim.cli import json_text

TRAJECTORIES = (('setpoint', 'Set-point', '5.1'), ('circle', 'Circle', '5.2'),
                ('figure8', 'Figure-of-eight', '5.3'), ('helix', 'Helix', '5.4'))


def results_json(results, meta):
    """Return results.json: every run's set-up and metrics, and the suite's meta data."""
    doc = {'meta': meta, 'runs': []}
    for r in results:
        s = r.scenario
        doc['runs'].append({
            'label': r.label, 'group': r.group, 'scenario': s.name, 'law': s.law,
            'mass': s.mass, 'wind_scale': s.wind_scale, 'tau_m': s.tau_m,
            'odom_noise': s.odom_noise, 'odom_delay': s.odom_delay,
            'duration': s.duration, 'params': r.params, 'mode': r.mode,
            'wall_s': r.wall_s, 'agreement': r.agreement, 'notes': r.notes,
            'mass_changes': [list(c) for c in s.mass_changes], 'estimate': r.estimate,
            'metrics': r.metrics})
    return json_text(doc, indent=1)


def fig_links(figs, label):
    """Return the Markdown links to a run's figures."""
    f = figs.get(label) or {}
    return ' · '.join(f'[{k}](figures/{os.path.basename(p)})' for k, p in f.items())


def _image(name, path):
    return f'![{name}](figures/{os.path.basename(path)})\n'


def _dt_ms(results):
    return ', '.join(f'{d * 1e3:g}' for d in sorted({r.metrics['dt'] for r in results}))


def _durations(suite):
    """Return the scenarios' own durations of a suite, e.g. '50 s, 20 s for setpoint'."""
    from collections import Counter
    from quad_sim.scenarios import load_suite
    d = {it.label: it.scenario.duration for it in load_suite(suite)}
    common = Counter(d.values()).most_common(1)[0][0]
    return ', '.join([f'{common:g} s'] + [f'{v:g} s for {k}' for k, v in d.items()
                                           if v != common])


def _intro(results, meta):
    L = ['# Results: the paper\'s experiments, reproduced\n',
         'Target: *Backstepping Sliding Mode Control of Quadrotor UAV Trajectory*, Mathematics '
         '2025, 13(19), 3205. Model, gains and trajectories are the reconstruction of '
         '`docs/MODEL.md` (the paper\'s Tables 1, 2 and 4 and its equations are not '
         'available); nothing was tuned to match the paper.\n',
         f'Produced by `{meta["command"]}` ({meta["mode"]}, suite `{meta["suite"]}`, '
         f'{meta["date"]}, code {meta["git"]}): {len(results)} runs, whose own wall times add '
         f'up to {meta["runs_wall_s"]:.1f} s (runs that fly side by side on the cores count '
         f'each); the command took {meta["wall_s"]:.1f} s, figures included. Every '
         'number below is in `results.json` beside this file.\n']
    if meta['duration_override']:
        L.append(f'**Every run was shortened to {meta["duration_override"]:g} s** (their own '
                 f'durations in `config/scenarios.yaml`: {_durations(meta["suite"])}): numbers '
                 'are not comparable with the paper\'s.\n')
    L.append('Conventions: IAE = sum |e| dt per axis, total = plain sum of the six (x, y, z '
             '[m s]; phi, theta, psi [rad s]; roll/pitch against the raw commanded angles); '
             'ISE, ITAE likewise. CI = chattering index (docs/MODEL.md 6: mean normalised '
             f'total-variation rate of the applied U1..U4 over t >= {CHATTER_T0:g} s, **at dt = '
             f'{_dt_ms(results)} ms**; it scales with 1/dt for sample-rate switching); HFR = '
             f'share of the input power above {HFR_CUTOFF:g} Hz; rotor TV = the same TV on '
             'omega_i / omega_max; saturated = share of steps in which the allocation clipped; '
             'bounded = no divergence, rotor commands finite in [0, omega_max], ‖p - p_d‖ <= '
             f'{BOUND_POS} m for t >= {BOUND_T0:g} s. Rise 10-90 %, settling = last exit from '
             '+-2 %, overshoot relative to the step; step metrics only for the axes whose '
             'reference is a constant (docs/MODEL.md 5).\n')
    if meta['mode'] == 'graph':
        ag = [r.agreement for r in results if r.agreement is not None]
        if ag:
            where = (f' on a worker of the Dask cluster ({meta["cluster"]}), in a ROS domain '
                     'of its own on that machine, its bag sent back here,'
                     if meta.get('cluster') else '')
            L.append('Graph mode: each run flew through the four-process ROS graph'
                     f'{where} and was read '
                     f'back from its bag (under `{meta["bag_root"]}`); the same run in-process '
                     f'gives the same metrics to a relative {max(ag):.2g} at most (required: '
                     f'{AGREE_REL:g}).\n')
    L.append('## The paper\'s claims and numbers\n')
    L.append('"claim" = a statement of the paper; "number" = a value of the paper we compare '
             'with (tolerance in the row).\n')
    rows = [[c, p, o, '**holds**' if h else '**does not hold**'] for c, p, o, h in
            claims(results)]
    L.append(grid(['claim', 'paper', 'ours', 'verdict'], rows, markdown=True))
    L.append(disagreements(results))
    return L


def _compare(results, R, summ):
    if not any(r.group == 'compare' for r in results):
        return []
    first = next(r for r in results if r.group == 'compare')
    L = ['## BSC / SMC / BSMC (Table 5, Fig. 14)\n',
         f'{findings.setup(first, mass=False)}, default gains of `config/controller.yaml` '
         '(docs/MODEL.md 2.7 and 3). Paper: total IAE only.\n']
    rows = []
    for lab in [f'compare_{law}{suf}' for suf in ('', '_m12') for law in REPORT_ORDER]:
        if lab not in R:
            continue
        r = R[lab]
        m = r.metrics
        p = PAPER['compare_total_iae'].get(r.scenario.law) \
            if r.scenario.mass == PAPER['compare_mass'] else None
        rows.append([r.scenario.law.upper(), f'{r.scenario.mass:g}', fmt(p),
                     fmt(m['iae']['total'])] + [fmt(m['iae'][x]) for x in AXES]
                    + [fmt(m['ise']['total']), fmt(m['itae']['total']),
                       fmt(m['chattering_index'], 3), per_input(m['tv'], '.3g'),
                       per_input(m['hfr']), pct(m['saturation_fraction']),
                       fmt(m['max_rotor_speed'], 0)])
    L.append(grid(['law', 'mass [kg]', 'paper IAE total', 'our IAE total']
                  + [f'IAE {x}' for x in AXES] + ['ISE', 'ITAE', 'CI [1/s]',
                                                  'TV U1/U2/U3/U4 [1/s]', 'HFR U1/U2/U3/U4',
                                                  'saturated', 'max omega [rad/s]'],
                  rows, markdown=True))
    if all(k in R for k in ('compare_bsc', 'compare_bsmc')):
        L.append(findings.chattering_text(R))
    for k in ('compare_inputs', 'compare_paths'):
        if k in summ:
            L.append(_image(k, summ[k]))
    L += _nominal_mass(results, R)
    return L


def _nominal_mass(results, R):
    from quad_bsmc.controllers import default_params
    nom = [r for r in results if r.group == 'nominal_mass']
    if not nom:
        return []
    kg = ', '.join(sorted({f'{r.scenario.mass:g}' for r in nom}))
    smc = R.get('compare_smc_m12')
    here = ('' if smc is None else ' it can, here' if smc.metrics['bounded']
            else ' it cannot either, here')
    L = ['### The other reading of the payload mass (docs/MODEL.md 2.9)\n',
         f'The paper says SMC cannot handle {kg} kg. With the controller knowing the mass '
         f'(`ctrl_mass: true`){"," + here if here else ""}. With `ctrl_mass: false` (model '
         f'mass `nominal_mass` = {default_params()["nominal_mass"]:g} kg whatever the payload) '
         f'the {kg} kg runs give:\n']
    rows = [[r.scenario.law.upper(), fmt(r.metrics['iae']['total']),
             fmt(r.metrics['iae']['z']), fmt(r.metrics['max_pos_error_after_t0'], 3),
             fmt(r.metrics['bounded']),
             fmt(r.metrics['diverged_at']) if r.metrics['diverged'] else 'no']
            for r in nom]
    L.append(grid(['law', 'IAE total', 'IAE z', f'max err t>={BOUND_T0:g} s [m]', 'bounded',
                   'diverged at [s]'], rows, markdown=True))
    fail = {r.scenario.law: not r.metrics['bounded'] for r in nom}
    if fail.get('smc') and fail.get('bsmc'):
        L.append(f'Under that reading SMC fails at {kg} kg, as the paper says, but so does BSMC '
                 'with the default gains: neither reading reproduces "SMC fails, BSMC '
                 'flies" here (the paper\'s GA gains, Table 2, might).\n')
    elif fail.get('smc') and not fail.get('bsmc'):
        L.append(f'Under that reading SMC fails at {kg} kg and BSMC flies, as the paper says.\n')
    return L


def _paper_vs_ours_iae(r, paper):
    rows = []
    for a in AXES + ('total',):
        ours = r.metrics['iae'][a]
        p = paper['iae'][a]
        rows.append([a, fmt(p), fmt(ours), f'{ours / p:.2f}'])
    return grid(['axis', 'paper IAE', 'our IAE', 'ours / paper'], rows, markdown=True)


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
    return grid(['axis', 'paper rise [s]', 'our rise [s]', 'paper settling [s]',
                 'our settling [s]', 'paper overshoot', 'our overshoot'], rows, markdown=True)


def _trajectories(R, figs):
    L = []
    for key, title, section in TRAJECTORIES:
        if key not in R:
            continue
        r = R[key]
        m = r.metrics
        L.append(f'## {title} at {r.scenario.mass:g} kg (docs/MODEL.md {section})\n')
        L.append(_paper_vs_ours_iae(r, PAPER[key]))
        L.append(_step_rows(r, PAPER[key]))
        L.append(f'ISE total {fmt(m["ise"]["total"])}, ITAE total {fmt(m["itae"]["total"])}, '
                 f'CI {fmt(m["chattering_index"], 3)} (dt {m["dt"] * 1e3:g} ms), saturated '
                 f'{pct(m["saturation_fraction"])}, max rotor speed '
                 f'{fmt(m["max_rotor_speed"], 0)} rad/s. Figures: {fig_links(figs, key)}\n')
        if key == 'circle' and figs.get(key):
            f = figs[key]
            for k in ('path3d', 'position'):
                if k in f:
                    L.append(_image(f'{key} {k}', f[k]))
    return L


def _mass_sweep(results, summ):
    from quad_bsmc.controllers import default_params
    ms = [r for r in results if r.group == 'mass']
    if not ms:
        return []
    knows = ('the controller knows the mass' if default_params()['ctrl_mass'] else
             'the controller assumes `nominal_mass`')
    L = [f'## Mass sweep on the {findings.setup(ms[0], mass=False).lower()} (Table 3, '
         'docs/MODEL.md 5.5)\n',
         f'Gains unchanged, {knows} (docs/MODEL.md 2.9). Paper: totals only.\n']
    rows = []
    for r in ms:
        m = r.metrics
        p = PAPER['mass_total_iae'].get(r.scenario.mass)
        rows.append([f'{r.scenario.mass:g}', fmt(p), fmt(m['iae']['total'])]
                    + [fmt(m['iae'][x]) for x in AXES]
                    + [pct(m['saturation_fraction']), fmt(m['max_rotor_speed'], 0),
                       fmt(m['chattering_index'], 3),
                       fmt(m['diverged_at']) if m['diverged'] else 'no'])
    L.append(grid(['mass [kg]', 'paper IAE total', 'our IAE total'] + [f'IAE {x}' for x in AXES]
                  + ['saturated', 'max omega [rad/s]', 'CI [1/s]', 'diverged at [s]'], rows,
                  markdown=True))
    if 'mass' in summ:
        L.append(_image('mass sweep', summ['mass']))
    return L


def _wind(results, R, figs, summ):
    wd = [r for r in results if r.group == 'wind']
    if not wd:
        return []
    s0 = wd[0].scenario
    amp = ' / '.join(f'+-{a:g}' for a in s0.wind_model['amplitude'])
    L = [f'## Wind gusts (Table 4, docs/MODEL.md 5.6), {s0.law.upper()} on the '
         f'{s0.trajectory}\n',
         f'Total IAE per {s0.duration:g} s; the paper\'s Table 4 values are not available. '
         f'Rows: mass, columns: wind scale (1 = the paper\'s {amp} m/s^2 bounds). In '
         f'brackets: largest ‖p - p_d‖ for t >= {BOUND_T0:g} s [m]; * = not bounded.\n']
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
    L.append(grid(['mass [kg]', 'calm'] + [f'scale {s:g}' for s in scales], rows,
                  markdown=True))
    L.append(findings.wind_text(R, figs))
    if 'wind' in summ:
        L.append(_image('wind', summ['wind']))
    return L


def _limitations(results, R, summ):
    lim = [r for r in results if r.group == 'limitations']
    if not lim:
        return []
    L = ['## Beyond the paper: motor lag, odometry noise, odometry delay (docs/MODEL.md 8)\n',
         f'{findings.setup(lim[0])}. {findings.magnitudes(R)} Metrics on the true state (the '
         'controller sees the noisy, delayed odometry). A diverged run\'s IAE covers only the '
         'time before it diverged.\n']
    base = {r.scenario.law: r for r in results if r.label in
            [f'compare_{law}' for law in REPORT_ORDER]}
    rows = []
    for law in REPORT_ORDER:
        for cond in ('none',) + tuple(c for c, _ in findings.LIMIT_CONDITIONS):
            r = base.get(law) if cond == 'none' else R.get(f'{cond}_{law}')
            if r is None:
                continue
            m = r.metrics
            rows.append([law.upper(), cond, fmt(m['iae']['total']), fmt(findings.pos_iae(m)),
                         fmt(findings.att_iae(m)), fmt(m['chattering_index'], 3),
                         fmt(m['chattering_index_cmd'], 3),
                         f'{np.mean([m["hfr"][k] for k in m["hfr"]]):.2f}',
                         fmt(m['rotor_tv'], 3), pct(m['saturation_fraction']),
                         fmt(m['max_rotor_speed'], 0), fmt(m['bounded']),
                         fmt(m['diverged_at'], 3) if m['diverged'] else 'no',
                         '; '.join(r.notes) or ''])
    L.append(grid(['law', 'imperfection', 'IAE total', 'IAE x+y+z', 'IAE phi+theta+psi',
                   'CI applied [1/s]', 'CI commanded [1/s]', 'HFR mean', 'rotor TV [1/s]',
                   'saturated', 'max omega [rad/s]', 'bounded', 'diverged at [s]', 'note'],
                  rows, markdown=True))
    L.append(findings.limitation_text(results))
    if 'limitations' in summ:
        L.append(_image('limitations', summ['limitations']))
    return L


def _every_run(results, figs):
    runs = []
    for r in results:
        s = r.scenario
        mode = r.mode + (f' (agree {r.agreement:.1g})' if r.agreement is not None else '')
        runs.append((r.label, dict(r.metrics, law=s.law, mass=s.mass, wind_scale=s.wind_scale,
                                   mode=mode, figures=fig_links(figs, r.label))))
    L = ['## Every run\n',
         table(runs, SUMMARY + (Field('mode', 'mode', str), Field('figures', 'figures', str)),
               markdown=True, by_run=True)]
    run_notes = [(r.label, n) for r in results for n in r.notes]
    if run_notes:
        L.append('Notes: ' + '; '.join(f'{lab}: {n}' for lab, n in run_notes) + '\n')
    return L


def report(results, meta, figs):
    """
    Return the Markdown report of a suite's results.

    :param meta: the suite's meta data (results.json 'meta')
    :param figs: {label: {figure: path}} and '_summary': {figure: path}
    """
    R = by_label(results)
    summ = figs.get('_summary') or {}
    L = (_intro(results, meta) + _compare(results, R, summ) + _trajectories(R, figs)
         + _mass_sweep(results, summ) + _wind(results, R, figs, summ)
         + _limitations(results, R, summ) + beyond.section(results, summ)
         + _every_run(results, figs))
    return '\n'.join(L)
