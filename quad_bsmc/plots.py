"""
The time figures of runs (quad_bsmc.record.Record: in-process or from a bag), as PNG files
(no rclpy); quad_analyze and the suite draw with them.

One figure each for position against reference, attitude against the commanded angles, the
inputs U1..U4, the rotor speeds and the 3D path. Several runs (a comparison) have one colour
each: the inputs and the rotor speeds, which switch at the sample rate and would hide each
other, in a column per run (same y scale on a row); the others in the same axes, each run's
lines half transparent so that one drawn over another still shows. The legend sits outside
the axes, at the right. Parameter changes recorded in the bag (/parameter_events) are
vertical dotted lines on every time axis, labelled 'name=value'; the real-time failsafe's
hover hold and descent (run_info.yaml failsafe_events) are shaded spans.
"""

import os

import numpy as np

from quad_bsmc import control_core as cc
from quad_bsmc.metrics import remix

FIGURES = ('position', 'attitude', 'inputs', 'rotor_speeds', 'path3d', 'model_mass')
COLORS = ('tab:blue', 'tab:red', 'tab:green', 'tab:purple')
FAILSAFE_SHADE = {'hold': 'tab:orange', 'descent': 'tab:red'}   # colour of each phase's span
OVERLAY_ALPHA = 0.75   # opacity of a run's lines when several share the axes
_AXIS = ('x', 'y', 'z')
MAX_EVENT_LABELS = 12


def pyplot():
    """Return matplotlib.pyplot, on a file backend (Agg unless one is already set)."""
    import matplotlib
    if matplotlib.get_backend().lower() not in ('agg', 'pdf', 'svg', 'ps', 'cairo'):
        matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _fmt(v):
    if isinstance(v, float):
        return f'{v:.4g}'
    if isinstance(v, list):
        return '[' + ', '.join(_fmt(x) for x in v) + ']'
    return str(v)


def event_labels(run):
    """Return [(t [s], 'name=value')] of a run's parameter changes, merged per time."""
    merged = {}
    for t, _, name, value in run.param_events:
        merged.setdefault(round(t, 6), []).append(f'{name}={_fmt(value)}')
    return [(t, ', '.join(v)) for t, v in sorted(merged.items())]


def failsafe_spans(run):
    """Return [(t0, t1 [s], phase)] of the hover holds and descents of a run's real-time
    failsafe (run.info['failsafe_events']; the last one lasts to the end of the run)."""
    evs = run.info.get('failsafe_events') or []
    end = float(run.t[-1]) if len(run.t) else 0.0
    out = []
    for k, ev in enumerate(evs):
        if ev['phase'] in FAILSAFE_SHADE:
            t1 = evs[k + 1]['t'] if k + 1 < len(evs) else end
            out.append((float(ev['t']), float(t1), ev['phase']))
    return out


def _events(ax, runs, label=True, first=0):
    """Draw the parameter changes of the runs as labelled vertical lines, their failsafe as
    shaded spans (first: the colour index of runs[0])."""
    import matplotlib.transforms as mtransforms
    trans = mtransforms.blended_transform_factory(ax.transData, ax.transAxes)
    for i, (_, run) in enumerate(runs, first):
        evs = event_labels(run)
        for k, (t, text) in enumerate(evs):
            ax.axvline(t, color=COLORS[i % len(COLORS)], ls=':', lw=1.0, alpha=0.8)
            if label and k < MAX_EVENT_LABELS:
                ax.text(t, 0.98, ' ' + text, transform=trans, rotation=90, va='top',
                        ha='left', fontsize=7, color=COLORS[i % len(COLORS)])
        for t0, t1, phase in failsafe_spans(run):
            ax.axvspan(t0, t1, color=FAILSAFE_SHADE[phase], alpha=0.15, lw=0,
                       label=f'failsafe {phase}')


def _style(run_label, kind, i, overlay=False):
    """Return the line style: solid for what happened, dashed for what was asked; half
    transparent when several runs share the axes (overlay)."""
    solid = kind in ('actual', 'applied')
    alpha = 1.0 if solid else 0.7
    return dict(color=COLORS[i % len(COLORS)], lw=0.9 if solid else 1.2,
                ls='-' if solid else '--', alpha=alpha * (OVERLAY_ALPHA if overlay else 1.0),
                label=f'{run_label} {kind}' if run_label else kind)


def _legend(fig, axes):
    """Put one legend of every labelled artist of the axes outside them, at the right."""
    handles = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    if handles:
        fig.legend(list(handles.values()), list(handles), loc='outside right upper',
                   fontsize=7)


def _title(fig, runs, what, title=None):
    names = title or ' vs '.join(label for label, _ in runs)
    sep = ':\n' if len(what) + len(names) > 80 else ': '     # two lines fit the width
    fig.suptitle(f'{what}{sep}{names}' if names else what, fontsize=10)


def _finish(fig, axes, runs, ylabels, what, title=None):
    """
    Label, grid and mark the events on time axes, add the legend and title.

    :param axes: a column of stacked axes (every run in each), or rows x columns with one
        column per run (_columns)
    """
    grid = np.asarray(axes, dtype=object).reshape(len(ylabels), -1)
    per_run = grid.shape[1] > 1
    for j, row in enumerate(grid):
        row[0].set_ylabel(ylabels[j])
        for c, ax in enumerate(row):
            ax.grid(True, alpha=0.3)
            _events(ax, runs[c:c + 1] if per_run else runs, label=j == 0,
                    first=c if per_run else 0)
    for c, ax in enumerate(grid[-1]):
        ax.set_xlabel('t [s]')
        if per_run:
            grid[0][c].set_title(runs[c][0], fontsize=9, color=COLORS[c % len(COLORS)])
    _legend(fig, grid.ravel())
    _title(fig, runs, what, title)
    return fig


def _figure(plt, rows, height, cols=1):
    """Return (figure, axes) of rows x cols time axes sharing t (a row shares y), laid out
    with room for the legend outside at the right."""
    fig, axes = plt.subplots(rows, cols, figsize=(8 + 3.5 * (cols - 1), height), sharex=True,
                             sharey='row' if cols > 1 else False, squeeze=False,
                             layout='constrained')
    return fig, axes if cols > 1 else axes[:, 0]


def figure_position(runs, title=None):
    """Return the figure of x, y, z [m] against their references over time."""
    plt = pyplot()
    fig, axes = _figure(plt, 3, 7)
    over = len(runs) > 1
    for i, (label, run) in enumerate(runs):
        for j, ax in enumerate(axes):
            ax.plot(run.t, run.ref[:, j], **_style(label, 'reference', i, over))
            ax.plot(run.t, run.state[:, j], **_style(label, 'actual', i, over))
    return _finish(fig, axes, runs, [f'{a} [m]' for a in _AXIS],
                   'position (ENU) against the reference', title)


def figure_attitude(runs, title=None):
    """Return the figure of roll, pitch, yaw [rad] against the commanded angles."""
    plt = pyplot()
    fig, axes = _figure(plt, 3, 7)
    names = ('roll phi', 'pitch theta', 'yaw psi')
    over = len(runs) > 1
    for i, (label, run) in enumerate(runs):
        desired = (run.att_ref[:, 0], run.att_ref[:, 1], run.ref[:, 9])
        for j, ax in enumerate(axes):
            ax.plot(run.t, desired[j], **_style(label, 'commanded', i, over))
            ax.plot(run.t, run.state[:, 6 + j], **_style(label, 'actual', i, over))
    return _finish(fig, axes, runs, [f'{n} [rad]' for n in names],
                   'attitude (ZYX Euler) against the commanded angles', title)


def _window(t, window):
    """Return the steps of t inside window (t0, t1) [s] (all for None; the last t1 - t0
    seconds if the run ends before t0)."""
    if window is None:
        return slice(None)
    sel = (t >= window[0]) & (t < window[1])
    if not sel.any() and len(t):
        sel = t >= t[-1] - (window[1] - window[0])
    return sel


def figure_inputs(runs, title=None, window=None):
    """
    Return the figure of U1 [N], U2..U4 [N m]: applied (from rotor speeds), desired; a
    column per run.

    :param window: (t0, t1) [s] to draw only that span (e.g. to see the switching)
    """
    plt = pyplot()
    fig, grid = _figure(plt, 4, 8, len(runs))
    units = ('U1 [N]', 'U2 [N m]', 'U3 [N m]', 'U4 [N m]')
    for i, (label, run) in enumerate(runs):
        sel = _window(run.t, window)
        t = run.t[sel]
        applied = remix(run.rotor_speeds[sel], run.vehicle)
        desired = run.u_desired[sel]
        for j in range(4):
            ax = _cell(grid, j, i)
            if np.isfinite(desired[:, j]).any():
                ax.plot(t, desired[:, j], **_style(label, 'desired', i))
            ax.plot(t, applied[:, j], **_style(label, 'applied', i))
    return _finish(fig, grid, runs, units,
                   'inputs: desired by the law, applied (re-mixed from rotor speeds)', title)


def _cell(grid, row, run):
    """Return the axes of a row for the run-th run (its column, or the one column)."""
    return grid[row, run] if grid.ndim == 2 else grid[row]


def figure_rotor_speeds(runs, title=None):
    """Return the figure of the four applied rotor speeds [rad/s] and their limit; a column
    per run."""
    plt = pyplot()
    fig, grid = _figure(plt, 4, 8, len(runs))
    for i, (label, run) in enumerate(runs):
        wmax = run.vehicle.get('vehicle.omega_max')
        for j in range(4):
            ax = _cell(grid, j, i)
            ax.plot(run.t, run.rotor_speeds[:, j], **_style(label, 'applied', i))
            if wmax:
                ax.axhline(wmax, color=COLORS[i % len(COLORS)], lw=0.8, ls='-.', alpha=0.6)
    return _finish(fig, grid, runs, [f'rotor {j + 1} [rad/s]' for j in range(4)],
                   'rotor speeds (dash-dot: omega_max)', title)


def figure_path3d(runs, title=None):
    """Return the 3D figure of the flown path [m; world ENU] and the reference."""
    plt = pyplot()
    fig = plt.figure(figsize=(8, 6), layout='constrained')
    ax = fig.add_subplot(projection='3d')
    over = len(runs) > 1
    for i, (label, run) in enumerate(runs):
        ax.plot(run.ref[:, 0], run.ref[:, 1], run.ref[:, 2],
                **_style(label, 'reference', i, over))
        ax.plot(run.state[:, 0], run.state[:, 1], run.state[:, 2],
                **_style(label, 'actual', i, over))
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    _legend(fig, [ax])
    _title(fig, runs, '3D path (ENU)', title)
    return fig


def figure_model_mass(runs, title=None):
    """Return the figure of the controller's model mass m_hat [kg] over time (told, or
    estimated: docs/MODEL.md 2.10) and the plant's take-off mass."""
    plt = pyplot()
    fig, (ax,) = _figure(plt, 1, 3.5)
    over = len(runs) > 1
    for i, (label, run) in enumerate(runs):
        ax.plot(run.t, run.out[:, cc.O_MHAT], **_style(label, 'actual', i, over))
        mass = run.vehicle.get('vehicle.mass')
        if mass:
            ax.axhline(mass, color=COLORS[i % len(COLORS)], lw=0.8, ls='-.', alpha=0.6)
    return _finish(fig, [ax], runs, ['model mass [kg]'],
                   "controller's model mass (dash-dot: the plant's take-off mass)", title)


_MAKERS = {
    'position': figure_position, 'attitude': figure_attitude, 'inputs': figure_inputs,
    'rotor_speeds': figure_rotor_speeds, 'path3d': figure_path3d,
    'model_mass': figure_model_mass,
}


def save(fig, path, dpi=110):
    """Write a figure as PNG, close it and return the path."""
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def save_figures(runs, out_dir, dpi=110, prefix='', title=None):
    """
    Write every figure of the runs as PNG into out_dir (out_dir/PREFIX<name>.png); return
    {name: path}.

    :param runs: list of (label, Record); one label may be '' for a single run
    :param title: what the figures' titles name (default: the labels)
    """
    os.makedirs(out_dir, exist_ok=True)
    return {name: save(_MAKERS[name](runs, title=title),
                       os.path.join(out_dir, f'{prefix}{name}.png'), dpi)
            for name in FIGURES}
