"""
The registry of the control laws: the one place that names them (docs/EXTENDING.md).

    LAWS          name -> Law (quad_bsmc.laws.base), in id order
    REPORT_ORDER  the order of the suite's tables and figures
    GAIN_SHAPE    (channels, columns) of the gain array every law's kernel reads
    channel_law   numba: channel_law(law id, g, i, e1, e1d, chi_dd, eps, cross) -> the law's
                  channel kernel on row i (control_core.control_step calls it six times)

Everything else reads these: the 'law' parameter's choices and the gain parameters
(controllers), the GA genes and rules (apps/tune), the --law choices of the command lines,
the batch evaluator's gain shape, the suite's loops over the laws.
"""

from dataclasses import replace

import numpy as np
from numba import njit

from quad_bsmc.laws import bsc, bsmc, smc
from quad_bsmc.laws.base import CHANNELS, Law
from quad_sim.cli import did_you_mean
from quad_sim.config import ConfigError
from quad_sim.dispatch import int_dispatch


def _registry(*entries):
    """Return name -> Law from (id, Law) entries, the id set, names and ids checked unique."""
    out = {}
    for lid, law in entries:
        if law.name in out or lid in [v.id for v in out.values()]:
            raise ValueError(f'laws: {law.name!r} or id {lid} registered twice')
        cols = law.columns
        if len(set(cols)) != len(cols) or min(cols) < 0:
            raise ValueError(f'laws: {law.name}: gain columns must be distinct and >= 0')
        out[law.name] = replace(law, id=lid)
    return dict(sorted(out.items(), key=lambda kv: kv[1].id))


# name -> Law. The integer id is what the packed controller constants carry into the kernels
# (control_core.C_LAW): give a new law the next free id, never renumber or reuse one.
LAWS = _registry(
    (0, bsmc.LAW),
    (1, smc.LAW),
    (2, bsc.LAW),
)

# the suite's tables and figures: the paper's Table 5 order (the baselines, then BSMC); a law
# not named here follows them, in id order
_REPORT_FIRST = ('bsc', 'smc', 'bsmc')
REPORT_ORDER = (tuple(n for n in _REPORT_FIRST if n in LAWS)
                + tuple(n for n in LAWS if n not in _REPORT_FIRST))

N_GAIN_COLUMNS = 1 + max(c for law in LAWS.values() for c in law.columns)
GAIN_SHAPE = (len(CHANNELS), N_GAIN_COLUMNS)


def law(name):
    """
    Return the Law of a name.

    :raises ConfigError: unknown law, naming the known ones
    """
    if name not in LAWS:
        raise ConfigError(f'law: {name!r} is not one of {", ".join(LAWS)}'
                          + did_you_mean(name, LAWS))
    return LAWS[name]


@njit(error_model='numpy', inline='always')
def _unknown_law(g, i, e1, e1d, chi_dd, eps, cross):
    """An id no law has: NaN, which the run's divergence test catches."""
    return np.nan, np.nan, np.nan


# numba cannot call into this Python dict at run time, and a kernel called through a pointer
# could not be inlined: the if-chain on the id is generated here once from LAWS
# (quad_sim.dispatch), so a law registered above is dispatched without another edit.
channel_law = int_dispatch('channel_law', ('g', 'i', 'e1', 'e1d', 'chi_dd', 'eps', 'cross'),
                           [(v.id, v.channel) for v in LAWS.values()], _unknown_law)

__all__ = ['CHANNELS', 'GAIN_SHAPE', 'Law', 'LAWS', 'N_GAIN_COLUMNS', 'REPORT_ORDER',
           'channel_law', 'law']
