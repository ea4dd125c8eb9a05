"""
BSC baseline (docs/MODEL.md 3): backstepping without a switching term; 12 gains.

    e2 = e1d + c1 e1,  nu = chi_dd + c1 e1d + e1 + c2 e2   (s reported as e2)

eps and cross_term_cancel do not apply; the switching term is 0, so U1_bar ('eq') is the
unclipped U1.
"""

from quad_bsmc.laws.base import Gain, Law
from quad_sim.jit import njit

C1, C2 = 0, 1     # columns of the gain array row

GAINS = (
    Gain('c1', C1, '1/s', 'first step: e2 = e1d + c1 e1 (docs/MODEL.md 3)'),
    Gain('c2', C2, '1/s', 'second step: de2/dt = -e1 - c2 e2 (docs/MODEL.md 3)'),
)


@njit(cache=True, error_model='numpy', inline='always')
def channel(g, i, e1, e1d, chi_dd, eps, cross):
    """Return (nu, e2, 0.0) of channel row i (docs/MODEL.md 3)."""
    c1 = g[i, C1]
    e2 = e1d + c1 * e1
    return chi_dd + c1 * e1d + e1 + g[i, C2] * e2, e2, 0.0


def rule(k):
    """c1 and c2 must be > 0 (docs/MODEL.md 3)."""
    return (k['c1'] > 0.0) & (k['c2'] > 0.0)


LAW = Law(name='bsc', title='BSC', doc='docs/MODEL.md 3', gains=GAINS, channel=channel,
          rule=rule, rule_text='{p}: c1 and c2 must be > 0')
