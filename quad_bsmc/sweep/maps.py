"""
Robustness maps of a sweep over mass x wind scale: where each variant (a law, and what its
controller was told) stays bounded, as a summary table, tables of the total IAE per cell and
heat maps. quad_sweep's summary and the suite's "beyond the paper" map
(quad_bsmc.suite.beyond) are both drawn here.

A Point is one (variant, mass, wind) cell: its total IAE (six axes, docs/MODEL.md 4.2), and
whether it diverged and stayed bounded (quad_bsmc.metrics.bounded). Over several noise seeds
worst() keeps the worst.
"""

import math
from collections import namedtuple

import numpy as np

from quad_bsmc.metrics import BOUND_POS, BOUND_T0
from quad_bsmc.metrics_table import fmt

Point = namedtuple('Point', 'variant mass wind total diverged bounded')
VMIN, VMAX = 0.0, 4.0   # [-] colour range of log10 total IAE of the heat maps (chosen)


def worst(points):
    """Return one Point per (variant, mass, wind): diverged if any diverged, bounded if all
    are, the largest total IAE (None if any is undefined)."""
    by = {}
    for p in points:
        by.setdefault((p.variant, p.mass, p.wind), []).append(p)
    out = []
    for (v, m, w), ps in by.items():
        tots = [p.total for p in ps]
        tot = None if any(t is None or not math.isfinite(t) for t in tots) else max(tots)
        out.append(Point(v, m, w, tot, any(p.diverged for p in ps),
                         all(p.bounded for p in ps)))
    return out


def _axes(points, variants):
    idx = {(p.mass, p.wind, p.variant): p for p in points}
    masses = sorted({p.mass for p in points})
    winds = sorted({p.wind for p in points})
    return idx, masses, winds, [v for v in variants if any(p.variant == v for p in points)]


def bounded_rows(points, variants):
    """Return the Markdown rows of the summary table (after its header): per variant the
    cells it stays bounded in, the masses bounded at every wind, the largest wind scale
    bounded at every mass."""
    idx, masses, winds, variants = _axes(points, variants)
    rows = []
    for v in variants:
        ok = {(m, w): (idx.get((m, w, v)) is not None and idx[(m, w, v)].bounded)
              for m in masses for w in winds}
        all_w = [m for m in masses if all(ok[(m, w)] for w in winds)]
        all_m = [w for w in winds if all(ok[(m, w)] for m in masses)]
        rows.append(f'| {v} | {sum(ok.values())} of {len(ok)} | '
                    f'{", ".join(f"{m:g}" for m in all_w) or "none"} | '
                    f'{f"{max(all_m):g}" if all_m else "none"} |')
    return rows


def section(points, variants, title, figure=None, note=''):
    """
    Return the Markdown lines of a map: the summary table, the figure link, the total IAE
    per cell of each variant.

    :param variants: the variants in the order to show them
    :param title: what the map is of, e.g. 'circle'
    :param figure: the figure's path relative to the Markdown file, or None
    :param note: a sentence after the definition of bounded (e.g. how seeds are combined)
    """
    if not points:
        return []
    idx, masses, winds, variants = _axes(points, variants)
    L = [f'### Robustness map: total IAE over mass and wind scale ({title})\n',
         f'Bounded: not diverged, rotor commands valid and the position error below '
         f'{BOUND_POS:g} m from {BOUND_T0:g} s on. Per variant: the cells it stays bounded in; '
         'the masses bounded at every wind scale; the largest wind scale bounded at every '
         f'mass.{" " + note if note else ""}\n',
         '| variant | bounded cells | masses bounded at every wind [kg] | wind bounded at '
         'every mass |', '|---|---|---|---|']
    L += bounded_rows(points, variants)
    L.append('')
    if figure:
        L.append(f'![robustness map]({figure})\n')
    L += ['Total IAE (six axes) per cell; † not bounded, – diverged.\n']
    for v in variants:
        L += [f'**{v}**\n', '| mass [kg] \\ wind | ' + ' | '.join(f'{w:g}' for w in winds)
              + ' |', '|' + '---|' * (len(winds) + 1)]
        for m in masses:
            cells = []
            for w in winds:
                p = idx.get((m, w, v))
                if p is None:
                    cells.append('')
                elif p.diverged:
                    cells.append('–')
                else:
                    cells.append(fmt(p.total, 2) + ('' if p.bounded else '†'))
            L.append(f'| {m:g} | ' + ' | '.join(cells) + ' |')
        L.append('')
    return L


def figure(points, variants, path, dpi=90, ncol=4):
    """Write the heat maps of log10 total IAE over mass x wind, one per variant, cells not
    bounded marked x; return the path, or None without points."""
    from quad_bsmc import plots
    if not points:
        return None
    idx, masses, winds, variants = _axes(points, variants)
    plt = plots.pyplot()
    ncol = min(ncol, len(variants))
    nrow = -(-len(variants) // ncol)
    fig, axs = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 3.2 * nrow), squeeze=False,
                            constrained_layout=True)
    for ax in axs.flat[len(variants):]:
        ax.axis('off')
    for ax, v in zip(axs.flat, variants):
        z = np.full((len(masses), len(winds)), np.nan)
        for i, m in enumerate(masses):
            for j, w in enumerate(winds):
                p = idx.get((m, w, v))
                if p is not None and not p.diverged and p.total is not None:
                    z[i, j] = np.log10(max(p.total, 1e-9))
                if p is not None and not p.bounded:
                    ax.text(j, i, 'x', ha='center', va='center', fontsize=7)
        im = ax.imshow(z, origin='lower', aspect='auto', vmin=VMIN, vmax=VMAX, cmap='viridis')
        ax.set_xticks(range(len(winds)), [f'{w:g}' for w in winds], fontsize=6)
        ax.set_yticks(range(len(masses)), [f'{m:g}' for m in masses], fontsize=6)
        ax.set_title(v, fontsize=9)
        ax.set_xlabel('wind scale', fontsize=7)
        ax.set_ylabel('mass [kg]', fontsize=7)
    fig.colorbar(im, ax=axs.ravel().tolist(), label='log10 total IAE [-] (x: not bounded)',
                 shrink=0.8)
    return plots.save(fig, path, dpi)
