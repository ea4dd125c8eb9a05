"""
SMC baseline (docs/MODEL.md 3): sliding surface lam and switching gain k1; 12 gains.

    s = e1d + lam e1,  nu = chi_dd + lam e1d + k1 sigma(s)  [+ e1]

This is BSMC's arithmetic with c1 = k2 = 0 (docs/MODEL.md 3): SMC's gains sit in BSMC's
columns of lam and k1, the c1 and k2 columns of its rows stay zero, and the kernel is BSMC's,
so SMC gives bit for bit what BSMC gives with c1 = k2 = 0.
"""

from quad_bsmc.laws.base import Gain, Law
from quad_bsmc.laws.bsmc import channel as bsmc_channel, K1, LAM
from quad_sim.jit import njit

GAINS = (
    Gain('lam', LAM, '1/s', 'surface slope: s = e1d + lam e1 (docs/MODEL.md 3)'),
    Gain('k1', K1, '{q}/s^2', 'switching gain of sgn(s) (docs/MODEL.md 3)'),
)


@njit(cache=True, error_model='numpy', inline='always')
def channel(g, i, e1, e1d, chi_dd, eps, cross):
    """Return (nu, s, k1 sigma(s)) of channel row i: BSMC's kernel on c1 = k2 = 0."""
    return bsmc_channel(g, i, e1, e1d, chi_dd, eps, cross)


def rule(k):
    """The surface slope lam must be > 0 (docs/MODEL.md 3)."""
    return k['lam'] > 0.0


LAW = Law(name='smc', title='SMC', doc='docs/MODEL.md 3', gains=GAINS, channel=channel,
          rule=rule, rule_text='{p}.lam must be > 0')
