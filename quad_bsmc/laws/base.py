"""
What a control law is made of (docs/MODEL.md 2 and 3): the shapes the law modules fill in.

A law is one module of quad_bsmc.laws with:
    channel   numba kernel channel(g, i, e1, e1d, chi_dd, eps, cross) -> (nu, s, k1 sigma(s))
              for channel row i of the gain array g (docs/MODEL.md 2.1): nu is the commanded
              second derivative, s the sliding (or reported) variable, the third value the
              switching term that U1_bar leaves out (docs/MODEL.md 2.4); 0.0 if none
    GAINS     its gain table: Gain(name, column, unit, meaning), per channel
    rule      consistency rule: rule(k) -> bool array, k = {gain name: values}, elementwise
    LAW       Law(...) bundling them
Its default gains are its block '<name>:' in config/controller.yaml; quad_bsmc.laws registers
it with its integer id.

A law may also carry state the stateless channel kernel cannot: an Estimator (Law.estimator),
its update hook on the controller's memory, that sets the model mass m_hat the thrust and the
x/y laws use (docs/MODEL.md 2.10). The same shape serves the estimators a law without its own
may be fed through the option mass_estimator (quad_bsmc.hover_thrust):
    reset     numba kernel reset(st, i, p, j, m0): start the state st[i:i + n_state] at the
              mass m0 [kg], the parameters at p[j:j + len(knobs)]
    step      numba kernel step(st, i, p, j, s, w, u1, tilt, vz, dt) -> m_hat [kg], after the
              allocation of each control step (arguments: control_core.control_step); the
              estimate is always st[i] (ESTIMATE), inside [mass_min, mass_max] and finite
    knobs     its parameters: Knob(name, column, unit, meaning, lo, hi), ROS parameter
              '<estimator>.<knob>', value at p[j + column]
    pack      pack(params) -> its parameter array, from the flat typed parameters (knobs,
              mass_min, mass_max, vehicle.*)
"""

from dataclasses import dataclass

import numpy as np

from quad_sim.jit import njit

CHANNELS = ('x', 'y', 'z', 'phi', 'theta', 'psi')   # rows of the gain array
# unit of each channel's output ('{q}' in a gain's unit stands for it)
CHANNEL_UNITS = {'x': 'm', 'y': 'm', 'z': 'm', 'phi': 'rad', 'theta': 'rad', 'psi': 'rad'}
GAIN_MAX = 1000.0            # upper bound of every gain parameter (docs/MODEL.md 2.7)
GA_BOX = (0.0, 100.0)        # GA bounds of every gain (docs/MODEL.md 4.3, the paper's)


@njit(cache=True, error_model='numpy', inline='always')
def switch(s, eps):
    """Return sgn(s) (sgn(0) = 0), or sat(s / eps) when eps > 0 (docs/MODEL.md 2.1)."""
    if eps > 0.0:
        v = s / eps
        if v > 1.0:
            return 1.0
        if v < -1.0:
            return -1.0
        return v
    if s > 0.0:
        return 1.0
    if s < 0.0:
        return -1.0
    return 0.0


@dataclass(frozen=True)
class Gain:
    """
    One gain of a law, the same for every channel.

    :param name: ROS parameter '<law>.<channel>.<name>', GA gene '<name>_<channel>'
    :param column: its column in the gain array row the kernel reads
    :param unit: SI unit; '{q}' stands for the channel's unit (m or rad)
    :param meaning: what it sets (with its docs/MODEL.md section)
    :param lo: lower bound of the parameter
    :param hi: upper bound of the parameter
    :param ga_box: (lower, upper) GA bounds of its genes
    """

    name: str
    column: int
    unit: str
    meaning: str
    lo: float = 0.0
    hi: float = GAIN_MAX
    ga_box: tuple = GA_BOX

    def unit_of(self, channel):
        """Return the unit of this gain on a channel."""
        return self.unit.replace('{q}', CHANNEL_UNITS[channel])


ESTIMATE = 0   # slot of the mass estimate [kg] in every estimator's state


@dataclass(frozen=True)
class Knob:
    """
    One parameter of an estimator: ROS parameter '<estimator>.<name>', typed and ranged.

    :param name: parameter name after the estimator's prefix
    :param column: its slot in the estimator's parameter array
    :param unit: SI unit
    :param meaning: what it sets (with its docs/MODEL.md section)
    :param lo: lower bound (inclusive)
    :param hi: upper bound (inclusive)
    :param kind: 'float' or 'int'
    """

    name: str
    column: int
    unit: str
    meaning: str
    lo: float
    hi: float
    kind: str = 'float'


def pack_knobs(prefix, knobs, n_params, shared, params):
    """
    Return an estimator's parameter array (n_params,) from flat typed parameters: each knob
    '<prefix>.<knob>' at its column, each (column, parameter name) of shared at its column.
    """
    p = np.zeros(n_params)
    for k in knobs:
        p[k.column] = params[f'{prefix}.{k.name}']
    for column, name in shared:
        p[column] = params[name]
    return p


@dataclass(frozen=True)
class Estimator:
    """
    A mass estimator: state in the controller's memory, parameters in its constants (module
    docstring).

    :param name: parameter prefix ('absmc', 'kf')
    :param title: short name in reports
    :param doc: its docs/MODEL.md section
    :param n_state: slots of its state (the estimate at ESTIMATE)
    :param n_params: slots of its parameter array (its knobs, and the bounds and vehicle
        constants pack() adds)
    :param knobs: tuple of Knob
    :param reset: numba reset(st, i, p, j, m0)
    :param step: numba step(st, i, p, j, s, w, u1, tilt, vz, dt) -> m_hat
    :param pack: pack(params) -> parameter array (len(knobs),)
    :param id: integer id in the kernels (set by the registry, quad_bsmc.laws; 0 = none)
    """

    name: str
    title: str
    doc: str
    n_state: int
    n_params: int
    knobs: tuple
    reset: object
    step: object
    pack: object
    id: int = -1

    def param(self, knob):
        """Return the ROS parameter name of a knob."""
        return f'{self.name}.{knob.name}'


@dataclass(frozen=True)
class Law:
    """
    A control law: kernel, gains, consistency rule (module docstring).

    :param name: 'bsmc', 'smc', ...: parameter prefix and value of the 'law' parameter
    :param title: short name in reports ('BSMC')
    :param doc: its docs/MODEL.md section
    :param gains: tuple of Gain
    :param channel: the numba channel kernel
    :param rule: rule(k) -> bool array: the gains k = {name: array} give a converging channel
    :param rule_text: why a channel fails the rule; '{p}' stands for '<law>.<channel>'
    :param id: integer id in the kernels (set by the registry, quad_bsmc.laws)
    :param estimator: its own Estimator (its update hook: the model mass is estimated), or
        None (the model mass is the told one or that of the option mass_estimator)
    """

    name: str
    title: str
    doc: str
    gains: tuple
    channel: object
    rule: object
    rule_text: str
    id: int = -1
    estimator: object = None

    @property
    def gain_names(self):
        """Return the names of the gains, in table order."""
        return tuple(g.name for g in self.gains)

    @property
    def columns(self):
        """Return the gain array column of each gain, in table order."""
        return tuple(g.column for g in self.gains)

    def gene_layout(self):
        """Return the GA genes as (row, column, '<gain>_<channel>'), channel by channel."""
        return [(row, g.column, f'{g.name}_{ch}') for row, ch in enumerate(CHANNELS)
                for g in self.gains]

    def gene_box(self):
        """Return the GA (lower, upper) bound arrays of the genes, gene_layout() order."""
        box = np.array([g.ga_box for _ in CHANNELS for g in self.gains], dtype=float)
        return box[:, 0].copy(), box[:, 1].copy()

    def consistent(self, g):
        """
        Return the rule on gain arrays g (..., channels, columns): bool (..., channels).

        Columns of other laws are not looked at.
        """
        g = np.asarray(g, dtype=float)
        return np.asarray(self.rule({k.name: g[..., k.column] for k in self.gains}))

    def check(self, params):
        """
        Return None if the law's gains in a flat parameter dict pass the rule, else why.

        A gain missing from params counts as 1.0 (naming a missing value is validate()'s
        job, not this check's).
        """
        k = {g.name: np.array([params.get(f'{self.name}.{ch}.{g.name}', 1.0)
                               for ch in CHANNELS], dtype=float) for g in self.gains}
        ok = np.asarray(self.rule(k))
        for i, ch in enumerate(CHANNELS):
            if not ok[i]:
                return self.rule_text.format(p=f'{self.name}.{ch}')
        return None
