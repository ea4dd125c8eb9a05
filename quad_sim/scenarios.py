"""
Scenarios of docs/MODEL.md 5 from config/scenarios.yaml (no rclpy).

A Scenario names a trajectory, a duration, a mass, a law, the wind scale and the modelled
imperfections (motor lag, odometry noise and delay). quad_bringup, the in-process runner,
the suite and the GA all build runs from it.
"""

import math
from dataclasses import dataclass, field, replace

from quad_sim.cli import did_you_mean, unknown_text
from quad_sim.config import ConfigError, config_path, load_param_file, load_yaml
from quad_sim.disturbances import wind_array
from quad_sim.model import check_mass_changes, MASS_RANGE  # the masses a scenario may fly
from quad_sim.trajectories import trajectory_array

SCENARIO_FILE = 'scenarios.yaml'
SCENARIO_KEYS = ('trajectory', 'duration', 'mass', 'mass_changes', 'law', 'wind', 'tau_m',
                 'odom_noise', 'odom_delay', 'description')
ITEM_KEYS = ('scenario', 'params', 'law', 'mass', 'wind')   # keys of a suite item
NOISE_KEYS = ('pos_std', 'att_std', 'vel_std', 'rate_std', 'seed')
WIND_RANGE = (0.0, 10.0)      # [-] the wind scales a scenario, a suite item or a sweep may fly
CONTROLLER_FILE = 'controller.yaml'
CONTROLLER_NODE = 'bsmc_controller'   # docs/INTERFACES.md


def law_names():
    """
    Return the control laws config/controller.yaml has gains for, in file order.

    quad_sim may not import quad_bsmc, whose registry (quad_bsmc.laws) names the laws; every
    registered law has its gain block '<law>.<channel>.<gain>' in the controller's file (its
    defaults; test_laws checks it), so the blocks name the laws a scenario may fly.

    :raises ConfigError: the controller's file is missing or malformed
    """
    flat = load_param_file(config_path(CONTROLLER_FILE), (CONTROLLER_NODE,))
    return tuple(dict.fromkeys(k.split('.')[0] for k in flat if k.count('.') == 2))


@dataclass(frozen=True)
class Scenario:
    """
    One experiment.

    :param name: scenario name
    :param trajectory: trajectory name (a key of trajectories in the file)
    :param kind: trajectory kind ('setpoint', 'circle', 'figure8', 'helix')
    :param shape: trajectory shape parameters
    :param duration: simulated time [s]
    :param mass: vehicle mass incl. payload at take-off [kg]
    :param mass_changes: scheduled payload changes of the plant, ((time [s], mass [kg]), ...)
        in time order (docs/MODEL.md 5.8); nobody tells the controller
    :param law: a control law of config/controller.yaml ('bsmc', 'smc', 'bsc', ...)
    :param wind_scale: wind magnitude factor [-] (0 = calm)
    :param tau_m: motor time constant [s] (0 = ideal)
    :param odom_noise: Gaussian odometry noise std devs [m, rad, m/s, rad/s] and seed
    :param odom_delay: transport delay on the odometry [s]
    """

    name: str
    trajectory: str
    kind: str
    shape: dict
    duration: float
    mass: float
    law: str
    wind_scale: float
    wind_model: dict
    tau_m: float = 0.0
    odom_noise: dict = field(default_factory=dict)
    odom_delay: float = 0.0
    description: str = ''
    mass_changes: tuple = ()

    def with_(self, **changes):
        """Return a copy with some fields changed (None values are ignored)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def trajectory_arrays(self):
        """Return (kind id, parameter array) for quad_sim.trajectories.traj_eval."""
        return trajectory_array(self.kind, self.shape)

    def wind_arrays(self):
        """Return the packed wind parameters for quad_sim.disturbances.wind_eval."""
        return wind_array(self.wind_model, self.wind_scale)


def check_number(path, key, val, lo=-math.inf, hi=math.inf):
    """Return val as a float, or raise ConfigError 'PATH: KEY: ...' if it is not a finite
    number inside [lo, hi]."""
    try:
        finite = math.isfinite(val)
    except (TypeError, OverflowError):   # not a number, or an integer beyond float
        finite = False
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not finite:
        raise ConfigError(f'{path}: {key}: expected a finite number, got {_short(val)}')
    if not lo <= val <= hi:
        raise ConfigError(f'{path}: {key}: {val!r} is outside [{lo:g}, {hi:g}]')
    return float(val)


def load_scenarios(path=None):
    """
    Read and check the whole scenario file.

    :return: (dict name -> Scenario, raw file data)
    :raises ConfigError: naming the file, the key and the problem
    """
    path = path or config_path(SCENARIO_FILE)
    data = load_yaml(path)
    for top in ('defaults', 'trajectories', 'scenarios', 'wind_model'):
        if not isinstance(data.get(top), dict):
            raise ConfigError(f'{path}: {top}: missing or not a mapping')
    unknown = sorted(set(data) - {'defaults', 'trajectories', 'scenarios', 'wind_model',
                                  'suite'}, key=str)
    if unknown:
        raise ConfigError(f'{path}: {unknown[0]}: unknown key')
    trajs = data['trajectories']
    for tname, t in trajs.items():
        if not isinstance(t, dict) or 'kind' not in t:
            raise ConfigError(f'{path}: trajectories.{tname}: expected a mapping with kind')
        shape = {k: v for k, v in t.items() if k != 'kind'}
        try:
            trajectory_array(t['kind'], shape)
        except ValueError as exc:
            raise ConfigError(f'{path}: trajectories.{tname}: {exc}') from None
    try:
        wind_array(data['wind_model'], 1.0)
    except ValueError as exc:
        raise ConfigError(f'{path}: {exc}') from None
    out = {}
    laws = law_names()
    for sname, body in data['scenarios'].items():
        if not isinstance(body, dict):
            raise ConfigError(f'{path}: scenarios.{sname}: expected a mapping')
        out[sname] = _build(path, sname, dict(data['defaults'], **body), trajs,
                            data['wind_model'], laws)
    return out, data


def _build(path, name, body, trajs, wind_model, laws):
    key = f'scenarios.{name}'
    for k in body:
        if k not in SCENARIO_KEYS:
            raise ConfigError(f'{path}: {key}.{k}: unknown key')
    if 'trajectory' not in body:
        raise ConfigError(f'{path}: {key}.trajectory: missing required value')
    tname = body['trajectory']
    if not isinstance(tname, str) or tname not in trajs:
        raise ConfigError(f'{path}: {key}.trajectory: unknown trajectory {tname!r}')
    law = body.get('law', 'bsmc')
    if law not in laws:
        raise ConfigError(f'{path}: {key}.law: {law!r} is not one of {", ".join(laws)}')
    wind = body.get('wind', {})
    if not isinstance(wind, dict) or set(wind) - {'scale'}:
        raise ConfigError(f'{path}: {key}.wind: expected {{scale: number}}')
    noise = body.get('odom_noise', {})
    if not isinstance(noise, dict) or set(noise) - set(NOISE_KEYS):
        raise ConfigError(f'{path}: {key}.odom_noise: expected keys {", ".join(NOISE_KEYS)}')
    noise = {k: check_number(path, f'{key}.odom_noise.{k}', noise.get(k, 0.0), 0.0)
             for k in NOISE_KEYS}
    noise['seed'] = int(noise['seed'])
    changes = body.get('mass_changes', [])
    if not isinstance(changes, list) or not all(
            isinstance(c, dict) and set(c) == {'t', 'mass'} for c in changes):
        raise ConfigError(f'{path}: {key}.mass_changes: expected a list of {{t: s, mass: kg}}')
    try:
        changes = check_mass_changes([(c['t'], c['mass']) for c in changes],
                                     f'{key}.mass_changes')
    except ValueError as exc:
        raise ConfigError(f'{path}: {exc}') from None
    t = trajs[tname]
    return Scenario(
        name=name, trajectory=tname, kind=t['kind'],
        shape={k: float(v) for k, v in t.items() if k != 'kind'},
        duration=check_number(path, f'{key}.duration', body.get('duration', 0.0), 1e-3,
                              1e6),
        mass=check_number(path, f'{key}.mass', body.get('mass', 1.5), *MASS_RANGE),
        law=law,
        wind_scale=check_number(path, f'{key}.wind.scale', wind.get('scale', 0.0),
                                *WIND_RANGE),
        wind_model=wind_model,
        tau_m=check_number(path, f'{key}.tau_m', body.get('tau_m', 0.0), 0.0, 1.0),
        odom_noise=noise,
        odom_delay=check_number(path, f'{key}.odom_delay', body.get('odom_delay', 0.0), 0.0,
                                1.0),
        description=str(body.get('description', '')),
        mass_changes=changes,
    )


def get_scenario(name, path=None):
    """
    Return one scenario by name.

    :raises ConfigError: unknown scenario (listing the known ones)
    """
    scns, _ = load_scenarios(path)
    if name not in scns:
        raise ConfigError(f'{path or config_path(SCENARIO_FILE)}: scenarios: '
                          f'{unknown_text("scenario", name, scns)}')
    return scns[name]


@dataclass(frozen=True)
class SuiteItem:
    """
    One run of a suite.

    :param group: the suite's group the run belongs to (e.g. 'mass', 'compare')
    :param scenario: the Scenario to run
    :param params: controller parameters overriding the defaults for this run (may be empty)
    :param label: unique name of the run in the suite (scenario name, plus the overrides)
    """

    group: str
    scenario: Scenario
    params: dict
    label: str


def load_suite(name, path=None):
    """
    Return the runs of a named suite (the file's suite: section) as a list of SuiteItem.

    An item is a scenario name or {scenario: NAME, params: {controller parameter: value},
    law: LAW or [LAW, ...], mass: kg or [kg, ...], wind: scale or [scale, ...]}; law, mass
    and wind (optional) replace the scenario's, a list giving one run per value (every law
    with every mass and every wind scale); the params are checked by the caller (they are
    controller parameters).

    :raises ConfigError: unknown suite, unknown scenario, malformed item, repeated run
    """
    path = path or config_path(SCENARIO_FILE)
    scns, data = load_scenarios(path)
    laws = law_names()
    suites = data.get('suite')
    if not isinstance(suites, dict) or not suites:
        raise ConfigError(f'{path}: suite: missing or not a mapping')
    if name not in suites:
        raise ConfigError(f'{path}: suite: {unknown_text("suite", name, suites)}')
    groups = suites[name]
    if not isinstance(groups, dict):
        raise ConfigError(f'{path}: suite.{name}: expected a mapping group -> list')
    items, seen = [], set()
    for group, entries in groups.items():
        key = f'suite.{name}.{group}'
        if not isinstance(entries, list):
            raise ConfigError(f'{path}: {key}: expected a list of scenarios')
        for i, ent in enumerate(entries):
            if isinstance(ent, str):
                ent = {'scenario': ent}
            if not isinstance(ent, dict) or set(ent) - set(ITEM_KEYS) or 'scenario' not in ent:
                raise ConfigError(f'{path}: {key}[{i}]: expected a scenario name or '
                                  '{scenario: NAME, params: {...}, law: ..., mass: ..., '
                                  'wind: ...}')
            sname = ent['scenario']
            if not isinstance(sname, str) or sname not in scns:
                raise ConfigError(f'{path}: {key}[{i}]: unknown scenario {sname!r}'
                                  + did_you_mean(sname, scns))
            params = ent.get('params') or {}
            if not isinstance(params, dict):
                raise ConfigError(f'{path}: {key}[{i}].params: expected a mapping')
            for law, mass, wind in _variants(path, f'{key}[{i}]', ent, laws):
                label = (sname + (f'@{mass:g}kg' if mass is not None else '')
                         + (f'@wind{wind:g}' if wind is not None else '')
                         + (f'/{law}' if law is not None else '')
                         + ''.join(f'+{k}={_fmt(v)}' for k, v in sorted(params.items())))
                if label in seen:
                    raise ConfigError(f'{path}: {key}[{i}]: {label} is already in the suite')
                seen.add(label)
                items.append(SuiteItem(group, scns[sname].with_(law=law, mass=mass,
                                                                wind_scale=wind),
                                       dict(params), label))
    return items


def _variants(path, key, ent, laws):
    """Return the (law, mass, wind scale) triples (None: the scenario's) of a suite item."""
    def listed(name):
        v = ent.get(name)
        return [None] if v is None else (v if isinstance(v, list) and v else [v])
    out_laws = listed('law')
    for law in out_laws:
        if law is not None and law not in laws:
            raise ConfigError(f'{path}: {key}.law: {law!r} is not one of {", ".join(laws)}')
    masses = [None if m is None else check_number(path, f'{key}.mass', m, *MASS_RANGE)
              for m in listed('mass')]
    winds = [None if w is None else check_number(path, f'{key}.wind', w, *WIND_RANGE)
             for w in listed('wind')]
    return [(law, m, w) for law in out_laws for m in masses for w in winds]


def _short(v):
    """Return repr(v), shortened to one readable piece for an error line."""
    text = repr(v)
    return text if len(text) <= 40 else f'{text[:30]}... ({len(text)} characters)'


def _fmt(v):
    if isinstance(v, bool):
        return 'true' if v else 'false'
    return str(v)
