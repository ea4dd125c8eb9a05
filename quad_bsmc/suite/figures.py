"""
The suite's figures: each run's time figures (quad_bsmc.plots, as quad_analyze draws them) and
the cross-run ones (the three laws' inputs and paths, the mass sweep, the wind, the
limitations).
"""

import os

import numpy as np

from quad_bsmc import plots
from quad_bsmc.laws import REPORT_ORDER
from quad_bsmc.suite.claims import PAPER
from quad_bsmc.suite.findings import setup
from quad_bsmc.suite.runner import by_label, safe_name

SUMMARY_RUNS = tuple(f'compare_{law}' for law in REPORT_ORDER)   # records kept for figures
INPUT_WINDOW = (20.0, 20.5)     # [s] span of the comparison of the inputs (chosen)
DPI = 90


def run_figures(res, fig_dir):
    """
    Write the figures of one run (quad_bsmc.plots.FIGURES) as fig_dir/<label>_<figure>.png;
    return {figure: path}.
    """
    s = res.scenario
    title = f'{res.label}: {s.law.upper()}, {s.mass:g} kg, wind {s.wind_scale:g}'
    return plots.save_figures([('', res.record)], fig_dir, dpi=DPI,
                              prefix=safe_name(res.label) + '_', title=title)


def _save(fig, path):
    fig.tight_layout()
    return plots.save(fig, path, DPI)


def summary_figures(results, fig_dir):
    """Write the cross-run figures (comparison, mass sweep, wind, limitations)."""
    plt = plots.pyplot()
    R = by_label(results)
    out = {}
    laws = [lab for lab in ('compare_smc', 'compare_bsmc', 'compare_bsc') if lab in R]
    if laws:
        runs = [(R[lab].scenario.law.upper(), R[lab].record) for lab in laws]
        w0, w1 = INPUT_WINDOW
        title = (f'{setup(R[laws[0]])}, {w1 - w0:g} s window (dt '
                 f'{R[laws[0]].metrics["dt"] * 1e3:g} ms)')
        out['compare_inputs'] = plots.save(
            plots.figure_inputs(runs, title=title, window=INPUT_WINDOW),
            os.path.join(fig_dir, 'compare_inputs.png'), DPI)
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
        dt_ms = results[0].metrics['dt'] * 1e3
        for ax, lab in ((axs[0], 'total IAE'), (axs[1], f'CI [1/s] (dt {dt_ms:g} ms)')):
            ax.set_xticks(np.arange(len(conds)))
            ax.set_xticklabels(conds)
            ax.set_ylabel(lab)
            ax.set_yscale('log')
            ax.grid(alpha=0.3, axis='y')
        axs[0].legend(fontsize=8)
        out['limitations'] = _save(fig, os.path.join(fig_dir, 'limitations.png'))
    return out
