"""
BSMC, the paper's law (docs/MODEL.md 2.1): backstepping step c1, sliding surface lam,
reaching law k1 sgn(s) + k2 s; 24 gains, four per channel (docs/MODEL.md 2.7).

    s = e1d + (c1 + lam) e1,  nu = chi_dd + (c1 + lam) e1d + k1 sigma(s) + k2 s  [+ e1]
"""

from quad_bsmc.laws.base import Gain, Law, switch
from quad_sim.jit import njit

C1, LAM, K1, K2 = 0, 1, 2, 3     # columns of the gain array row

GAINS = (
    Gain('c1', C1, '1/s', 'backstepping gain: e2 = e1d + c1 e1 (docs/MODEL.md 2.1)'),
    Gain('lam', LAM, '1/s', 'surface weight: s = lam e1 + e2 (docs/MODEL.md 2.1)'),
    Gain('k1', K1, '{q}/s^2', 'switching gain of sgn(s) (docs/MODEL.md 2.1)'),
    Gain('k2', K2, '1/s', 'linear reaching gain of s (docs/MODEL.md 2.1)'),
)


@njit(cache=True, error_model='numpy', inline='always')
def channel(g, i, e1, e1d, chi_dd, eps, cross):
    """
    Return (nu, s, k1 sigma(s)) of channel row i (docs/MODEL.md 2.1).

    :param g: gain array (channels, columns)
    :param eps: boundary layer of sigma (0: sgn)
    :param cross: add +e1 to nu (docs/MODEL.md 2.6)
    """
    slope = g[i, C1] + g[i, LAM]
    s = e1d + slope * e1
    sw = g[i, K1] * switch(s, eps)
    nu = chi_dd + slope * e1d + sw + g[i, K2] * s
    if cross:
        nu += e1
    return nu, s, sw


def rule(k):
    """The surface slope c1 + lam must be > 0 (docs/MODEL.md 2.7)."""
    return k['c1'] + k['lam'] > 0.0


LAW = Law(name='bsmc', title='BSMC', doc='docs/MODEL.md 2', gains=GAINS, channel=channel,
          rule=rule, rule_text='{p}: c1 + lam must be > 0 (surface slope)')
