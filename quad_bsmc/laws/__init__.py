"""
The registry of the control laws: the one place that names them (docs/EXTENDING.md).

    LAWS          name -> Law (quad_bsmc.laws.base), in id order
    REPORT_ORDER  the order of the suite's tables and figures
    GAIN_SHAPE    (channels, columns) of the gain array every law's kernel reads
    channel_law   numba: channel_law(law id, g, i, e1, e1d, chi_dd, eps, cross) -> the law's
                  channel kernel on row i (control_core.control_step calls it six times)
    ESTIMATORS    name -> Estimator (quad_bsmc.laws.base): the mass estimators, a law's own
                  (Law.estimator) and those of the option mass_estimator, id 0 being none
    ESTIMATOR_OPTIONS  the choices of mass_estimator ('none' and the estimators no law owns)
    N_EST_STATE, N_EST_PARAMS  the memory and constant slots the largest estimator needs
    estimator_reset, estimator_step  numba: the estimator of an id (generated, like
                  channel_law; control_core.control_step calls them)

Everything else reads these: the 'law' parameter's choices and the gain parameters
(controllers), the GA genes and rules (apps/tune), the --law choices of the command lines,
the batch evaluator's gain shape, the suite's loops over the laws.
"""

from dataclasses import replace

import numpy as np

from quad_bsmc.laws import absmc, bsc, bsmc, hover_thrust, smc
from quad_bsmc.laws.base import CHANNELS, Law
from quad_sim.cli import did_you_mean
from quad_sim.config import ConfigError
from quad_sim.dispatch import int_dispatch
from quad_sim.jit import njit


def _by_id(what, lowest, check, entries):
    """
    Return name -> entry from (id, entry) entries (a Law or an Estimator), each with its id
    set, in id order; ids >= lowest, names and ids unique, check(entry) -> None or why not.
    """
    out = {}
    for key, item in entries:
        if key < lowest or item.name in out or key in [v.id for v in out.values()]:
            raise ValueError(f'{what}: {item.name!r} or id {key} registered twice or below '
                             f'{lowest}')
        why = check(item)
        if why:
            raise ValueError(f'{what}: {item.name}: {why}')
        out[item.name] = replace(item, id=key)
    return dict(sorted(out.items(), key=lambda kv: kv[1].id))


def _law_columns(law):
    cols = law.columns
    if len(set(cols)) != len(cols) or min(cols) < 0:
        return 'gain columns must be distinct and >= 0'
    return None


# name -> Law. The integer id is what the packed controller constants carry into the kernels
# (control_core.C_LAW): give a new law the next free id, never renumber or reuse one.
LAWS = _by_id('laws', 0, _law_columns, (
    (0, bsmc.LAW),
    (1, smc.LAW),
    (2, bsc.LAW),
    (3, absmc.LAW),
))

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



def _owner_agrees(est):
    if est.name in LAWS and LAWS[est.name].estimator is not est:
        return 'a law of this name has another estimator'
    return None


# name -> Estimator; the id is what the packed constants carry (control_core.C_EST), 0 = none
# (the model mass is the told one): never renumber or reuse one
ESTIMATORS = _by_id('estimators', 1, _owner_agrees, (
    (1, absmc.ADAPT),
    (2, hover_thrust.KF),
))
_OWNED = {v.estimator.name for v in LAWS.values() if v.estimator is not None}
if not _OWNED <= set(ESTIMATORS):
    raise ValueError(f'laws: estimators {sorted(_OWNED - set(ESTIMATORS))} not registered')
ESTIMATOR_OPTIONS = ('none',) + tuple(n for n in ESTIMATORS if n not in _OWNED)
N_EST_STATE = max(v.n_state for v in ESTIMATORS.values())
N_EST_PARAMS = max(v.n_params for v in ESTIMATORS.values())


def estimator_of(law_name, option):
    """
    Return the Estimator that sets the model mass of a law (its own, else that of the option
    mass_estimator), or None (the told mass).
    """
    own = LAWS[law_name].estimator
    if own is not None:
        return ESTIMATORS[own.name]
    return None if option == 'none' else ESTIMATORS[option]


@njit(error_model='numpy', inline='always')
def _unknown_reset(st, i, p, j, m0):
    """An estimator id nobody has: a NaN estimate, which the run's divergence test catches."""
    st[i] = np.nan


@njit(error_model='numpy', inline='always')
def _unknown_step(st, i, p, j, s, w, u1, tilt, vz, dt):
    """An estimator id nobody has: a NaN estimate."""
    st[i] = np.nan
    return np.nan


estimator_reset = int_dispatch('estimator_reset', ('st', 'i', 'p', 'j', 'm0'),
                               [(v.id, v.reset) for v in ESTIMATORS.values()], _unknown_reset)
estimator_step = int_dispatch('estimator_step', ('st', 'i', 'p', 'j', 's', 'w', 'u1', 'tilt',
                                                 'vz', 'dt'),
                              [(v.id, v.step) for v in ESTIMATORS.values()], _unknown_step)

__all__ = ['CHANNELS', 'ESTIMATOR_OPTIONS', 'ESTIMATORS', 'GAIN_SHAPE', 'Law', 'LAWS',
           'N_EST_PARAMS', 'N_EST_STATE', 'N_GAIN_COLUMNS', 'REPORT_ORDER', 'channel_law',
           'estimator_of', 'estimator_reset', 'estimator_step', 'law']
