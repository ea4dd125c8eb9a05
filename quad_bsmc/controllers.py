"""
One controller interface for every control law of quad_bsmc.laws (no rclpy).

    ctrl = Controller(params, dt)              # flat dict of ROS parameter values, period [s]
    out = ctrl.update(t, meas, ref)            # -> ControlOutput (rotor speeds [rad/s], ...)

Parameters are named as the ROS parameters of bsmc_controller: '<law>.<channel>.<gain>' for
gains, plus the options and 'vehicle.*' constants (specs below; defaults in config/).
"""

import math
from dataclasses import dataclass

import numpy as np

from quad_bsmc import control_core as cc
from quad_bsmc.laws import ESTIMATOR_OPTIONS, ESTIMATORS, estimator_of, GAIN_SHAPE, LAWS
from quad_bsmc.laws.base import CHANNELS
from quad_bsmc.mixer import ALLOC_MODES
from quad_sim.config import (ConfigError, defaults, ParamSpec, validate, VEHICLE_SPECS)

# views of the law registry (quad_bsmc.laws): gain names and their gain array columns
GAIN_NAMES = {name: law.gain_names for name, law in LAWS.items()}
GAIN_COLUMNS = {name: law.columns for name, law in LAWS.items()}
BSMC_VECTOR_ORDER = tuple(n for _, _, n in LAWS['bsmc'].gene_layout())


def gain_specs():
    """Return the ParamSpecs of every gain of every law."""
    return tuple(ParamSpec(f'{law.name}.{ch}.{g.name}', 'float',
                           f'{law.title} gain {g.name} of the {ch} channel', g.unit_of(ch),
                           g.lo, g.hi)
                 for law in LAWS.values() for ch in CHANNELS for g in law.gains)


def estimator_specs():
    """Return the ParamSpecs of every knob of every mass estimator ('<estimator>.<knob>')."""
    return tuple(ParamSpec(est.param(k), k.kind, f'{est.title}: {k.meaning}', k.unit, k.lo,
                           k.hi)
                 for est in ESTIMATORS.values() for k in est.knobs)


OPTION_SPECS = (
    ParamSpec('law', 'str', 'control law', choices=tuple(LAWS)),
    ParamSpec('ctrl_mass', 'bool', 'controller knows the actual mass (else nominal_mass)'),
    ParamSpec('nominal_mass', 'float', 'model mass when ctrl_mass is false', 'kg', 0.05, 100.0),
    ParamSpec('alloc', 'str', 'rotor allocation', choices=tuple(ALLOC_MODES)),
    ParamSpec('xy_thrust', 'str', 'U1 used by the x/y laws', choices=('eq', 'actual')),
    ParamSpec('ref_derivs', 'str', 'desired-angle derivatives', choices=('filter', 'zero')),
    ParamSpec('filter_omega', 'float', 'command filter bandwidth', 'rad/s', 0.1, 5000.0),
    ParamSpec('tilt_max', 'float', 'desired roll/pitch clamp', 'rad', 0.01, 1.4),
    ParamSpec('cos_tilt_min', 'float', 'lower guard on cos(phi)cos(theta) in U1', '-', 0.01,
              1.0),
    ParamSpec('u1_min_factor', 'float', 'x/y laws use U1 >= factor m g', '-', 0.01, 1.0),
    ParamSpec('eps', 'float', 'boundary layer of sgn(s), 0 = pure sgn', '-', 0.0, 100.0),
    ParamSpec('compensate_drag', 'bool', 'controller cancels the linear drag'),
    ParamSpec('cross_term_cancel', 'bool', 'add +e1 to nu (docs/MODEL.md 2.6)'),
    ParamSpec('mass_estimator', 'str', 'mass estimate fed to a law without its own '
              '(docs/MODEL.md 2.10)', choices=ESTIMATOR_OPTIONS),
    ParamSpec('mass_min', 'float', 'lower bound of the mass estimate (docs/MODEL.md 2.10)',
              'kg', 0.01, 100.0),
    ParamSpec('mass_max', 'float', 'upper bound of the mass estimate (docs/MODEL.md 2.10)',
              'kg', 0.01, 100.0),
)

CONTROLLER_SPECS = OPTION_SPECS + estimator_specs() + gain_specs() + VEHICLE_SPECS
CONTROLLER_NODE = 'bsmc_controller'
CONTROLLER_FILES = ('vehicle.yaml', 'controller.yaml')


def default_params():
    """Return the validated default parameters of the controller from config/."""
    return defaults(CONTROLLER_SPECS, CONTROLLER_FILES, (CONTROLLER_NODE,))


def gain_array(law, params):
    """
    Return the gain array (laws.GAIN_SHAPE) of control_core for a law from a flat parameter
    dict; the columns the law does not use are zero.

    :raises ConfigError: a missing gain
    """
    g = np.zeros(GAIN_SHAPE)
    for i, ch in enumerate(CHANNELS):
        for gain in LAWS[law].gains:
            key = f'{law}.{ch}.{gain.name}'
            if key not in params:
                raise ConfigError(f'parameters: {key}: missing required value')
            g[i, gain.column] = params[key]
    return g


def check_consistency(params):
    """
    Return None if the parameter set is consistent, else a one-line reason.

    Each law's gains must pass its rule (quad_bsmc.laws.<law>.rule: a positive surface
    slope / gains per channel, so that the error converges), whichever law is flown; the
    bounds of the mass estimate must be ordered, and a law with its own estimator takes no
    other (mass_estimator: none).
    """
    lo, hi = params.get('mass_min', 0.0), params.get('mass_max', math.inf)
    if lo > hi:
        return f'mass_min ({lo:g} kg) must not exceed mass_max ({hi:g} kg)'
    law = params.get('law')
    option = params.get('mass_estimator', 'none')
    if law in LAWS and LAWS[law].estimator is not None and option != 'none':
        return (f'mass_estimator: {option!r} cannot feed law {law!r}, which estimates the mass '
                'itself (set mass_estimator: none)')
    for law in LAWS.values():
        why = law.check(params)
        if why:
            return why
    return None


def pack_config(params, dt):
    """
    Return the constants array (N_C,) of control_core from a flat parameter dict.

    :param dt: control period [s] (the command filter's step)
    """
    c = np.zeros(cc.N_C)
    c[cc.C_LAW] = LAWS[params['law']].id
    c[cc.C_MHAT] = params['vehicle.mass'] if params['ctrl_mass'] else params['nominal_mass']
    for idx, key in ((cc.C_G, 'g'), (cc.C_L, 'arm_length'), (cc.C_K, 'k_thrust'),
                     (cc.C_B, 'b_drag'), (cc.C_JR, 'j_rotor'), (cc.C_IXX, 'ixx'),
                     (cc.C_IYY, 'iyy'), (cc.C_IZZ, 'izz'), (cc.C_AX, 'drag_x'),
                     (cc.C_AY, 'drag_y'), (cc.C_AZ, 'drag_z'), (cc.C_WMAX, 'omega_max')):
        c[idx] = params['vehicle.' + key]
    c[cc.C_DT] = dt
    c[cc.C_TILT] = params['tilt_max']
    c[cc.C_COSMIN] = params['cos_tilt_min']
    c[cc.C_U1MINF] = params['u1_min_factor']
    c[cc.C_EPS] = params['eps']
    c[cc.C_WF] = params['filter_omega']
    c[cc.C_REFDER] = cc.REFDER_FILTER if params['ref_derivs'] == 'filter' else cc.REFDER_ZERO
    c[cc.C_XYTHR] = cc.XYTHR_EQ if params['xy_thrust'] == 'eq' else cc.XYTHR_ACTUAL
    c[cc.C_DRAG] = 1.0 if params['compensate_drag'] else 0.0
    c[cc.C_CROSS] = 1.0 if params['cross_term_cancel'] else 0.0
    c[cc.C_ALLOC] = ALLOC_MODES[params['alloc']]
    est = estimator_of(params['law'], params['mass_estimator'])
    if est is not None:
        c[cc.C_EST] = est.id
        c[cc.C_EP:cc.C_EP + est.n_params] = est.pack(params)
    return c


@dataclass
class ControlOutput:
    """
    Result of one control step.

    :param rotor_speeds: commanded rotor speeds [rad/s] (4,), inside [0, omega_max]
    :param raw: the full output array of control_core (labels: control_core.OUT_LABELS)
    """

    rotor_speeds: np.ndarray
    raw: np.ndarray

    @property
    def attitude_reference(self):
        """Return raw desired (roll, pitch) [rad]."""
        return self.raw[cc.O_PHID], self.raw[cc.O_THETAD]

    @property
    def saturated(self):
        """Return True if the allocation clipped, scaled or shifted."""
        return bool(self.raw[cc.O_SAT] > 0.5)


class Controller:
    """
    Any law of quad_bsmc.laws behind one call shape: update(t, meas, ref) -> ControlOutput.

    The controller never reads ROS parameters: gains and options come in as a flat dict,
    checked here (validate + consistency) before anything changes.
    """

    def __init__(self, params, dt):
        """
        Build a controller.

        :param params: flat dict of every CONTROLLER_SPECS parameter
        :param dt: control period [s]
        :raises ConfigError: invalid or inconsistent parameters
        """
        self.dt = float(dt)
        if not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ConfigError(f'parameters: dt: must be finite and > 0, got {dt!r}')
        self.mem = np.zeros(cc.N_MEM)
        self.out = np.zeros(cc.N_OUT)
        self.set_params(params)

    def set_params(self, params):
        """
        Replace all parameters at once; on error nothing changes.

        Memory (command filter, last rotor command, mass estimate) is kept, so a gain change
        mid-flight resets neither the filter nor the estimate (a change of ctrl_mass or
        nominal_mass does not tell an estimator anything; a change of estimator restarts it).

        :raises ConfigError: invalid or inconsistent parameters
        """
        typed = validate(CONTROLLER_SPECS, params, 'parameters')
        why = check_consistency(typed)
        if why:
            raise ConfigError(f'parameters: {why}')
        self.params = typed
        self.law = typed['law']
        self.c = pack_config(typed, self.dt)
        self.g = gain_array(self.law, typed)

    def reset(self):
        """Forget the command filter state, the last rotor command and the mass estimate."""
        self.mem[:] = 0.0

    def update(self, t, meas, ref):
        """
        Compute the rotor command for the measured state at time t.

        :param t: time [s] (the laws are time-invariant; kept for the common call shape)
        :param meas: measured state (12,), see control_core
        :param ref: reference (12+,), see quad_sim.trajectories
        :return: ControlOutput
        """
        cc.control_step(self.c, self.g, self.mem, np.asarray(meas, dtype=float),
                        np.asarray(ref, dtype=float), self.out)
        return ControlOutput(self.out[cc.O_W:cc.O_W + 4].copy(), self.out.copy())
