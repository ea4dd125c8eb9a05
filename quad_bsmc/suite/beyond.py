"""
The suite's "beyond the paper" part (issue 11, docs/MODEL.md 2.10 and 5.8): a payload
nobody told the controller about. Per run, what the mass estimate did
(quad_bsmc.mass_estimate.estimate()); in the report, the tables of the suite 'beyond'
(section()): the unknown-mass sweeps on the circle and the figure-eight, the other cases
(full wind, odometry noise), the payload changes, the issue's targets, each answered with the
measured number, and the robustness map over mass x wind scale (the group 'map', flown and
drawn by quad_bsmc.sweep, the code of quad_sweep).

A run's variant is its law and what the controller was told: 'absmc' (not told, estimates),
'bsmc+kf' (not told, the hover-thrust KF baseline), '<law> told' (ctrl_mass: true) and
'<law> not told' (ctrl_mass: false, model mass nominal_mass).
"""

import math
import os

from quad_bsmc import control_core as cc
from quad_bsmc.mass_estimate import true_mass
from quad_bsmc.metrics import BOUND_T0
from quad_bsmc.metrics_table import fmt
from quad_bsmc.sweep import maps

GROUPS = ('mass_circle', 'mass_figure8', 'cases', 'payload')   # the suite's beyond groups
MAP_GROUP = 'map'   # the robustness map: total IAE over mass x wind scale (quad_bsmc.sweep)
VARIANTS = ('bsmc told', 'absmc', 'bsmc+kf', 'bsmc not told', 'bsc told', 'bsc not told',
            'smc told', 'smc not told')
TARGET_RATIO = {'mass': 1.15, 'noise': 1.25, 'nominal': 1.05, 'chatter': 1.5}  # issue 11
TARGET_CHANGE = (0.15, 1.5, 1.5)   # [m, s, s] max error after, back within 5 cm, estimate
# the runs whose records the figure of the mass estimate needs (runner keep=)
_ESTIMATING = (('absmc+ctrl_mass=false', 'absmc'),
               ('bsmc+ctrl_mass=false+mass_estimator=kf', 'BSMC + KF'))
FIGURE_RUNS = tuple(f'{case}/{v}' for case in ('payload_drop', 'payload_pickup')
                    for v, _ in _ESTIMATING)
ZOOM = (-0.5, 2.0)   # [s] around the change: the lower panels of the figure (chosen)


def variant(r):
    """Return the variant of a run (module docstring)."""
    law = r.scenario.law
    if r.params.get('mass_estimator', 'none') != 'none':
        return f'{law}+{r.params["mass_estimator"]}'
    if law == 'absmc':
        return 'absmc'
    return f'{law} {"told" if r.params.get("ctrl_mass", True) else "not told"}'


def _cell(r, base):
    """IAE x+y+z (ratio to base), or 'diverged at t'."""
    if r is None:
        return ''
    if r.metrics['diverged']:
        return f'diverged at {r.metrics["duration_s"]:.1f} s'
    v = r.estimate['iae_xyz']
    if base is None or base is r:
        return fmt(v, 4)
    return f'{fmt(v, 4)} (×{v / base.estimate["iae_xyz"]:.3f})'


def _index(results):
    """Return {(group, scenario name, mass, variant): run} of the beyond groups."""
    return {(r.group, r.scenario.name, r.scenario.mass, variant(r)): r for r in results
            if r.group in GROUPS and getattr(r, 'estimate', None)}


def _sweep(idx, group, title):
    rows = sorted({(k[1], k[2]) for k in idx if k[0] == group}, key=lambda x: x[1])
    if not rows:
        return []
    L = [f'### Unknown mass, {title} (model mass 1.5 kg unless told)\n',
         'IAE x+y+z [m s] (ratio to BSMC told the mass); t(5 %): last time the model mass is '
         'more than 5 % off the true mass [s].\n',
         '| mass [kg] | ' + ' | '.join(VARIANTS) + ' | absmc t(5 %) | KF t(5 %) |',
         '|' + '---|' * (len(VARIANTS) + 3)]
    for name, mass in rows:
        base = idx.get((group, name, mass, 'bsmc told'))
        cells = [_cell(idx.get((group, name, mass, v)), base) for v in VARIANTS]
        te = [idx.get((group, name, mass, v)) for v in ('absmc', 'bsmc+kf')]
        cells += [fmt(r.estimate.get('t_est'), 3) if r else '' for r in te]
        L.append(f'| {mass:g} | ' + ' | '.join(cells) + ' |')
    L.append('')
    return L


def _cases(idx):
    keys = sorted({(k[1], k[2]) for k in idx if k[0] == 'cases'})
    if not keys:
        return []
    L = ['### Full wind and odometry noise, mass unknown\n',
         f'IAE x+y+z [m s] (ratio to BSMC told) / largest position error after {BOUND_T0:g} s '
         '[m].\n', '| case | ' + ' | '.join(VARIANTS) + ' |', '|' + '---|' * (len(VARIANTS) + 1)]
    for name, mass in keys:
        base = idx.get(('cases', name, mass, 'bsmc told'))
        cells = []
        for v in VARIANTS:
            r = idx.get(('cases', name, mass, v))
            cells.append('' if r is None else _cell(r, base) + (
                '' if r.metrics['diverged'] else
                f' / {fmt(r.metrics["max_pos_error_after_t0"], 3)}'))
        L.append(f'| {name} @ {mass:g} kg | ' + ' | '.join(cells) + ' |')
    L.append('')
    return L


def _payload(idx):
    keys = sorted({(k[1], k[2], k[3]) for k in idx if k[0] == 'payload'},
                  key=lambda k: (k[0], VARIANTS.index(k[2]) if k[2] in VARIANTS else 99))
    if not keys:
        return []
    L = ['### Payload changes in flight (nobody tells the controller)\n',
         'Told = told the take-off mass. After the change: largest position error [m], last '
         'time more than 5 cm off the reference [s], last time the model mass is more than 5 % '
         'off [s] (nan: still off at the end).\n',
         '| case | variant | IAE x+y+z [m s] | max error after [m] | back within 5 cm [s] | '
         'estimate within 5 % [s] |', '|---|---|---|---|---|---|']
    for name, mass, v in keys:
        r = idx[('payload', name, mass, v)]
        e = r.estimate
        if r.metrics['diverged']:
            L.append(f'| {name} | {v} | diverged at {r.metrics["duration_s"]:.1f} s | | | |')
            continue
        L.append(f'| {name} | {v} | {fmt(e["iae_xyz"], 4)} | {fmt(e.get("max_err_after"), 3)}'
                 f' | {fmt(e.get("t_back"), 3)} | {fmt(e.get("t_est"), 3)} |')
    L.append('')
    return L


def targets(idx):
    """Return the issue's targets, each with the measured worst case (text lines)."""
    out = []
    circle = [k for k in idx if k[0] == 'mass_circle' and k[3] in ('absmc', 'bsmc+kf')]
    for v in ('absmc', 'bsmc+kf'):
        ratios = []
        for k in circle:
            if k[3] != v:
                continue
            base = idx.get((k[0], k[1], k[2], 'bsmc told'))
            r = idx[k]
            if base is not None:
                ratios.append((math.inf if r.metrics['diverged'] else
                               r.estimate['iae_xyz'] / base.estimate['iae_xyz'], k[2]))
        if ratios:
            worst, at = max(ratios)
            ok = worst <= TARGET_RATIO['mass']
            out.append(f'- {v}, circle, unknown mass {min(m for _, m in ratios):g}–'
                       f'{max(m for _, m in ratios):g} kg: worst IAE x+y+z ratio to BSMC told '
                       f'{worst:.3f} at {at:g} kg (target ≤ {TARGET_RATIO["mass"]}): '
                       f'{"met" if ok else "NOT met"}.')
    for k, r in sorted(idx.items()):
        if k[0] != 'cases' or k[3] not in ('absmc', 'bsmc+kf'):
            continue
        base = idx.get((k[0], k[1], k[2], 'bsmc told'))
        if base is None or r.metrics['diverged']:
            continue
        ratio = r.estimate['iae_xyz'] / base.estimate['iae_xyz']
        e, eb = r.metrics['max_pos_error_after_t0'], base.metrics['max_pos_error_after_t0']
        if 'noise' in k[1]:
            out.append(f'- {k[3]}, {k[1]} @ {k[2]:g} kg: ratio {ratio:.3f} (target ≤ '
                       f'{TARGET_RATIO["noise"]}): '
                       f'{"met" if ratio <= TARGET_RATIO["noise"] else "NOT met"}.')
        else:
            out.append(f'- {k[3]}, {k[1]} @ {k[2]:g} kg: max error after {BOUND_T0:g} s '
                       f'{e:.3f} m against {eb:.3f} m told (target: the same or less): '
                       f'{"met" if e <= eb else "NOT met"}.')
    for k, r in sorted(idx.items()):
        if k[0] != 'payload' or k[3] not in ('absmc', 'bsmc+kf') or r.metrics['diverged']:
            continue
        e = r.estimate
        got = (e.get('max_err_after'), e.get('t_back'), e.get('t_est'))
        ok = all(g is not None and math.isfinite(g) and g <= lim
                 for g, lim in zip(got, TARGET_CHANGE))
        out.append(f'- {k[3]}, {k[1]}: max error after the change {fmt(got[0], 3)} m (≤ '
                   f'{TARGET_CHANGE[0]}), back within 5 cm after {fmt(got[1], 3)} s (≤ '
                   f'{TARGET_CHANGE[1]}), estimate within 5 % after {fmt(got[2], 3)} s (≤ '
                   f'{TARGET_CHANGE[2]}): {"met" if ok else "NOT met"}.')
    nom = [k for k in idx if k[0] == 'mass_circle' and k[2] == 1.5]
    base = idx.get(('mass_circle', 'circle', 1.5, 'bsmc told'))
    for v in ('absmc', 'bsmc+kf'):
        r = idx.get(('mass_circle', 'circle', 1.5, v))
        if r is None or base is None or not nom:
            continue
        ratio = r.estimate['iae_xyz'] / base.estimate['iae_xyz']
        ci = r.metrics['chattering_index'] / base.metrics['chattering_index']
        ok = abs(ratio - 1.0) <= TARGET_RATIO['nominal'] - 1.0 and ci <= TARGET_RATIO['chatter']
        out.append(f'- {v}, circle at 1.5 kg (nothing unknown): IAE ratio {ratio:.3f}, '
                   f'chattering index ratio {ci:.3f} (targets within 5 %, ≤ 1.5): '
                   f'{"met" if ok else "NOT met"}.')
    out.append(_against_baseline(idx))
    return out


def _against_baseline(idx):
    """Return the line saying where absmc's IAE x+y+z is not below the KF baseline's."""
    lost, n = [], 0
    for k, r in sorted(idx.items()):
        if k[3] != 'absmc':
            continue
        kf = idx.get((k[0], k[1], k[2], 'bsmc+kf'))
        if kf is None:
            continue
        n += 1
        a = math.inf if r.metrics['diverged'] else r.estimate['iae_xyz']
        b = math.inf if kf.metrics['diverged'] else kf.estimate['iae_xyz']
        if not a < b:
            lost.append(f'{k[1]} @ {k[2]:g} kg ({fmt(a, 4)} against {fmt(b, 4)}, '
                        f'{100.0 * (a / b - 1.0):+.1f} %)')
    if not lost:
        return f'- absmc beats the KF baseline on IAE x+y+z in all {n} cases.'
    return (f'- absmc beats the KF baseline on IAE x+y+z in {n - len(lost)} of {n} cases; not '
            f'in: {"; ".join(lost)}.')


def estimate_figure(results, path, dpi=90):
    """
    Write the model mass of absmc and of the KF baseline against the true mass over time in
    both payload changes (whole flight, and ZOOM around the change) to path; return the path,
    or None if the runs are not there (with their records).
    """
    from quad_bsmc import plots
    runs = {r.label: r for r in results if r.label in FIGURE_RUNS and r.record is not None}
    cases = [c for c in ('payload_drop', 'payload_pickup')
             if any(lab.startswith(c + '/') for lab in runs)]
    if not cases:
        return None
    plt = plots.pyplot()
    fig, axs = plt.subplots(2, len(cases), figsize=(5.0 * len(cases), 6.0), squeeze=False)
    for j, case in enumerate(cases):
        first = None
        for suffix, name in _ESTIMATING:
            r = runs.get(f'{case}/{suffix}')
            if r is None:
                continue
            first = first or r
            for ax in axs[:, j]:
                ax.plot(r.record.t, r.record.out[:, cc.O_MHAT], lw=0.9, label=name)
        t = first.record.t
        t0 = first.scenario.mass_changes[-1][0]
        for ax in axs[:, j]:
            ax.plot(t, true_mass(t, first.scenario), 'k--', lw=0.8, label='true mass')
            ax.set_ylabel('mass [kg]')
            ax.grid(alpha=0.3)
        axs[0, j].set_title(f'{case}: model mass, not told')
        axs[0, j].legend(fontsize=8)
        axs[1, j].set_xlim(t0 + ZOOM[0], t0 + ZOOM[1])
        axs[1, j].set_xlabel('t [s]')
    fig.tight_layout()
    return plots.save(fig, path, dpi)


def map_points(results):
    """Return the quad_bsmc.sweep.maps Points of the map group's runs."""
    return [maps.Point(variant(r), r.scenario.mass, r.scenario.wind_scale,
                       r.metrics['iae']['total'], r.metrics['diverged'], r.metrics['bounded'])
            for r in results if r.group == MAP_GROUP]


def _map(results, figs):
    fig = (figs or {}).get('robustness_map')
    return maps.section(map_points(results), VARIANTS, 'circle',
                        f'figures/{os.path.basename(fig)}' if fig else None)


def map_figure(results, path, dpi=90):
    """Write the heat maps of the map group (quad_bsmc.sweep.maps.figure); return the path,
    or None without map runs."""
    return maps.figure(map_points(results), VARIANTS, path, dpi)


def section(results, figs=None):
    """Return the Markdown lines of the beyond tables (empty without beyond runs)."""
    idx = _index(results)
    if not idx and not any(r.group == MAP_GROUP for r in results):
        return []
    L = ['## Beyond the paper: a payload nobody told the controller about\n',
         'docs/MODEL.md 2.10 (absmc and the KF baseline) and 5.8 (payload changes); IAE on '
         'the true state.\n']
    L += _sweep(idx, 'mass_circle', 'circle') + _sweep(idx, 'mass_figure8', 'figure-eight')
    L += _cases(idx) + _payload(idx)
    fig = (figs or {}).get('mass_estimate')
    if fig:
        L.append(f'![the model mass against the truth](figures/{os.path.basename(fig)})\n')
    tg = targets(idx) if idx else []
    if tg:
        L += ['### Targets\n'] + tg + ['']
    return L + _map(results, figs)
