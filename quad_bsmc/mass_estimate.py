"""
What a run's model mass and position did around the take-off and the payload changes
(issue 11, docs/MODEL.md 2.10 and 5.8): estimate() of a quad_bsmc.record.Record. The suite's
"beyond the paper" tables (quad_bsmc.suite.beyond) and quad_sweep's rows report it.
"""

import math

import numpy as np

from quad_bsmc import control_core as cc

EST_TOL = 0.05      # [-] the estimate is 'within' at 5 % of the true mass (issue 11)
BACK_TOL = 0.05     # [m] 'back within 5 cm of the reference' (issue 11)


def last_time_over(t, bad, t0):
    """Return the last time >= t0 at which bad holds, minus t0 (0.0 if never; NaN if it
    holds at the last step)."""
    sel = (t >= t0) & bad
    if not sel.any():
        return 0.0
    if sel[-1]:
        return math.nan
    return float(t[sel][-1] - t0)


def true_mass(t, scenario):
    """Return the plant's mass at the times t [kg] (scenario mass and its changes)."""
    m = np.full(len(t), scenario.mass)
    for tc, mc in scenario.mass_changes:
        m[t >= tc - 1e-12] = mc
    return m


def estimate(rec, scenario):
    """
    Return what the run's model mass and position did: iae_xyz [m s], mass_hat_end [kg],
    t_est [s] (last time the model mass is more than EST_TOL off the truth, from the last
    change or take-off; NaN: still off at the end), and with a payload change t_change [s],
    max_err_after [m] (largest position error from the change on), t_back [s] (last time
    more than BACK_TOL off, from the change).
    """
    t = rec.t
    pos_err = np.linalg.norm(rec.ref[:, 0:3] - rec.state[:, 0:3], axis=1)
    out = {'iae_xyz': float(np.abs(rec.ref[:, 0:3] - rec.state[:, 0:3]).sum() * rec.dt)}
    if len(t) == 0:
        return out
    mh = rec.out[:, cc.O_MHAT]
    mt = true_mass(t, scenario)
    t0 = scenario.mass_changes[-1][0] if scenario.mass_changes else 0.0
    out['mass_hat_end'] = float(mh[-1])
    out['t_est'] = last_time_over(t, ~(np.abs(mh / mt - 1.0) <= EST_TOL), t0)
    if scenario.mass_changes and t[-1] >= t0:
        after = t >= t0
        out['t_change'] = float(t0)
        out['max_err_after'] = float(pos_err[after].max())
        out['t_back'] = last_time_over(t, ~(pos_err <= BACK_TOL), t0)
    return out
