"""
The time figures of runs (quad_bsmc.record.Record: in-process or from a bag), as PNG files
(no rclpy); quad_analyze and the suite draw with them.

One figure each for position against reference, attitude against the commanded angles, the
inputs U1..U4, the rotor speeds and the 3D path. Several runs (a comparison) are drawn in the
same axes, one colour per run. Parameter changes recorded in the bag (/parameter_events) are
vertical dotted lines on every time axis, labelled 'name=value'.
"""

import os

import numpy as np

from quad_bsmc import control_core as cc
from quad_bsmc.metrics import remix

FIGURES = ('position', 'attitude', 'inputs', 'rotor_speeds', 'path3d', 'model_mass')
COLORS = ('tab:blue', 'tab:red', 'tab:green', 'tab:purple')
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


def _events(ax, runs, label=True):
    """Draw the parameter changes of the runs as labelled vertical lines."""
    import matplotlib.transforms as mtransforms
    trans = mtransforms.blended_transform_factory(ax.transData, ax.transAxes)
    for i, (_, run) in enumerate(runs):
        evs = event_labels(run)
        for k, (t, text) in enumerate(evs):
            ax.axvline(t, color=COLORS[i % len(COLORS)], ls=':', lw=1.0, alpha=0.8)
            if label and k < MAX_EVENT_LABELS:
                ax.text(t, 0.98, ' ' + text, transform=trans, rotation=90, va='top',
                        ha='left', fontsize=7, color=COLORS[i % len(COLORS)])


def _style(run_label, kind, i):
    """Return the line style: solid for what happened, dashed for what was asked."""
    solid = kind in ('actual', 'applied')
    return dict(color=COLORS[i % len(COLORS)], lw=0.9 if solid else 1.2,
                ls='-' if solid else '--', alpha=1.0 if solid else 0.7,
                label=f'{run_label} {kind}' if run_label else kind)


def _title(fig, runs, what, title=None):
    names = title or ' vs '.join(label for label, _ in runs)
    sep = ':\n' if len(what) + len(names) > 80 else ': '     # two lines fit the width
    fig.suptitle(f'{what}{sep}{names}' if names else what, fontsize=10)


def _finish(fig, axes, runs, ylabels, what, title=None):
    """Label, grid and mark the events on stacked time axes, add the legend and title."""
    for j, ax in enumerate(axes):
        ax.set_ylabel(ylabels[j])
        ax.grid(True, alpha=0.3)
        _events(ax, runs, label=j == 0)
    axes[0].legend(fontsize=7, loc='lower right')
    axes[-1].set_xlabel('t [s]')
    _title(fig, runs, what, title)
    return fig


def figure_position(runs, title=None):
    """Return the figure of x, y, z [m] against their references over time."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, (label, run) in enumerate(runs):
        for j, ax in enumerate(axes):
            ax.plot(run.t, run.ref[:, j], **_style(label, 'reference', i))
            ax.plot(run.t, run.state[:, j], **_style(label, 'actual', i))
    return _finish(fig, axes, runs, [f'{a} [m]' for a in _AXIS],
                   'position (ENU) against the reference', title)


def figure_attitude(runs, title=None):
    """Return the figure of roll, pitch, yaw [rad] against the commanded angles."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    names = ('roll phi', 'pitch theta', 'yaw psi')
    for i, (label, run) in enumerate(runs):
        desired = (run.att_ref[:, 0], run.att_ref[:, 1], run.ref[:, 9])
        for j, ax in enumerate(axes):
            ax.plot(run.t, desired[j], **_style(label, 'commanded', i))
            ax.plot(run.t, run.state[:, 6 + j], **_style(label, 'actual', i))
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
    Return the figure of U1 [N], U2..U4 [N m]: applied (from rotor speeds), desired.

    :param window: (t0, t1) [s] to draw only that span (e.g. to see the switching)
    """
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    units = ('U1 [N]', 'U2 [N m]', 'U3 [N m]', 'U4 [N m]')
    for i, (label, run) in enumerate(runs):
        sel = _window(run.t, window)
        t = run.t[sel]
        applied = remix(run.rotor_speeds[sel], run.vehicle)
        desired = run.u_desired[sel]
        for j, ax in enumerate(axes):
            if np.isfinite(desired[:, j]).any():
                ax.plot(t, desired[:, j], **_style(label, 'desired', i))
            ax.plot(t, applied[:, j], **_style(label, 'applied', i))
    return _finish(fig, axes, runs, units,
                   'inputs: desired by the law, applied (re-mixed from rotor speeds)', title)


def figure_rotor_speeds(runs, title=None):
    """Return the figure of the four applied rotor speeds [rad/s] and their limit."""
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for i, (label, run) in enumerate(runs):
        for j, ax in enumerate(axes):
            ax.plot(run.t, run.rotor_speeds[:, j], **_style(label, 'applied', i))
        wmax = run.vehicle.get('vehicle.omega_max')
        if wmax:
            for ax in axes:
                ax.axhline(wmax, color=COLORS[i % len(COLORS)], lw=0.8, ls='-.', alpha=0.6)
    return _finish(fig, axes, runs, [f'rotor {j + 1} [rad/s]' for j in range(4)],
                   'rotor speeds (dash-dot: omega_max)', title)


def figure_path3d(runs, title=None):
    """Return the 3D figure of the flown path [m; world ENU] and the reference."""
    plt = pyplot()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection='3d')
    for i, (label, run) in enumerate(runs):
        ax.plot(run.ref[:, 0], run.ref[:, 1], run.ref[:, 2], **_style(label, 'reference', i))
        ax.plot(run.state[:, 0], run.state[:, 1], run.state[:, 2], **_style(label, 'actual', i))
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.legend(fontsize=7)
    _title(fig, runs, '3D path (ENU)', title)
    return fig


def figure_model_mass(runs, title=None):
    """Return the figure of the controller's model mass m_hat [kg] over time (told, or
    estimated: docs/MODEL.md 2.10) and the plant's take-off mass."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 1, figsize=(8, 3.5))
    for i, (label, run) in enumerate(runs):
        ax.plot(run.t, run.out[:, cc.O_MHAT], **_style(label, 'actual', i))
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
