"""
The grid of a sweep: scenarios x laws x masses [kg] x wind scales [-] x odometry-noise seeds
x controller parameter files, all checked before anything flies, and its cells.

A cell is one run: its key fields (KEY_FIELDS) name it in results.jsonl, and its job is what
flies it (the Scenario with the cell's law, mass, wind scale, seed and duration, and the full
controller parameters).
"""

import math
from dataclasses import dataclass

from quad_bsmc import run_setup
from quad_bsmc.sweep import fly
from quad_sim.cli import did_you_mean, unknown_text
from quad_sim.config import ConfigError, load_param_file
from quad_sim.scenarios import (check_number, CONTROLLER_NODE, law_names, load_scenarios,
                                MASS_RANGE, WIND_RANGE)

PROG = 'quad_sweep'
DEFAULT_PARAMS = 'default'   # the params of a cell flown with config/controller.yaml's
KEY_FIELDS = ('scenario', 'law', 'mass', 'wind', 'seed', 'params', 'duration')
MAX_SEEDS = 100000


@dataclass(frozen=True)
class Cell:
    """
    One run of a sweep, as results.jsonl names it.

    :param scenario: scenario name (config/scenarios.yaml)
    :param law: control law
    :param mass: vehicle mass [kg] (the plant's; the controller's as the params say)
    :param wind: wind scale [-]
    :param seed: seed of the odometry noise
    :param params: controller parameter file, or DEFAULT_PARAMS
    :param duration: simulated time [s]
    """

    scenario: str
    law: str
    mass: float
    wind: float
    seed: int
    params: str
    duration: float

    def key(self):
        """Return the cell's key (its KEY_FIELDS values)."""
        return tuple(getattr(self, f) for f in KEY_FIELDS)

    def fields(self):
        """Return {field: value} of KEY_FIELDS."""
        return {f: getattr(self, f) for f in KEY_FIELDS}


def row_key(row):
    """Return the key of a results.jsonl object (Cell.key() of its cell)."""
    return tuple(row[f] for f in KEY_FIELDS)


@dataclass(frozen=True)
class Job:
    """A cell and what flies it: the Scenario and the controller parameters."""

    cell: Cell
    scenario: object
    ctrl_params: dict


def split(opt, text, conv, what):
    """
    Return the values of a comma-separated option, each converted by conv.

    :raises ConfigError: 'quad_sweep: OPT: ...' for an empty, unreadable or repeated value
    """
    items = [x.strip() for x in str(text).split(',')]
    out = []
    for x in items:
        if not x:
            raise ConfigError(f'{PROG}: {opt}: empty value in {text!r}')
        try:
            v = conv(x)
        except ValueError:
            raise ConfigError(f'{PROG}: {opt}: {x!r} is not {what}') from None
        if v in out:
            raise ConfigError(f'{PROG}: {opt}: {x!r} is given twice')
        out.append(v)
    return out


def _float(x):
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(x)
    return v


def noisy(scn):
    """Return True if the scenario's odometry has noise (a seed changes the run)."""
    return any(scn.odom_noise.get(k, 0.0) > 0.0 for k in
               ('pos_std', 'att_std', 'vel_std', 'rate_std'))


def build(scenarios, laws=None, masses=None, winds=None, seeds=1, duration=None,
          params_files=None):
    """
    Return the jobs of a grid (every scenario x law x mass x wind x seed x params), checked.

    Values are the option texts (comma-separated) or None for the scenario's own. The seeds
    of a scenario are its odom_noise seed and the next seeds-1; more than one seed needs a
    scenario with odometry noise.

    :raises ConfigError: one line 'quad_sweep: OPTION: ...' for anything wrong
    """
    scns, _ = load_scenarios()
    names = split('--scenario', scenarios, str, 'a scenario')
    for n in names:
        if n not in scns:
            raise ConfigError(f'{PROG}: --scenario: {unknown_text("scenario", n, scns)}')
    known = law_names()
    law_list = None if laws is None else split('--law', laws, str, 'a law')
    for law in law_list or ():
        if law not in known:
            raise ConfigError(f'{PROG}: --law: {law!r} is not one of {", ".join(known)}'
                              + did_you_mean(law, known))
    mass_list = None if masses is None else [
        check_number(PROG, '--mass', m, *MASS_RANGE)
        for m in split('--mass', masses, _float, 'a number [kg]')]
    wind_list = None if winds is None else [
        check_number(PROG, '--wind', w, *WIND_RANGE)
        for w in split('--wind', winds, _float, 'a number (wind scale)')]
    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= MAX_SEEDS:
        raise ConfigError(f'{PROG}: --seeds: {seeds!r} is not a whole number in 1..{MAX_SEEDS}')
    dur = None if duration is None else check_number(PROG, '--duration', duration, 1e-3, 1e6)
    files = [DEFAULT_PARAMS] if params_files is None else split(
        '--params-file', params_files, str, 'a file')
    veh, plant = fly.vehicle_and_plant()
    ctrl = {}
    for f in files:
        try:
            overrides = None if f == DEFAULT_PARAMS else load_param_file(f, (CONTROLLER_NODE,))
            ctrl[f] = fly.controller_params(overrides, f)
        except ConfigError as exc:
            raise ConfigError(f'{PROG}: --params-file: {exc}') from None
    jobs = []
    for n in names:
        base = scns[n]
        if seeds > 1 and not noisy(base):
            raise ConfigError(f'{PROG}: --seeds {seeds}: scenario {n!r} has no odometry noise, '
                              'so every seed would fly the same run (give --seeds 1, or a '
                              'scenario with odom_noise, e.g. noise_bsmc)')
        s0 = int(base.odom_noise.get('seed', 1))
        for law in law_list or [base.law]:
            for f in files:
                try:   # the law and parameters checked once, before anything flies
                    run_setup.arrays(base.with_(law=law), veh, plant, ctrl[f], duration=1e-3)
                except (ConfigError, ValueError) as exc:
                    raise ConfigError(f'{PROG}: --law {law}, --params-file {f}: {exc}') \
                        from None
                for m in mass_list or [base.mass]:
                    for w in wind_list or [base.wind_scale]:
                        for seed in range(s0, s0 + seeds):
                            scn = base.with_(law=law, mass=m, wind_scale=w, duration=dur,
                                             odom_noise=dict(base.odom_noise, seed=seed))
                            cell = Cell(n, law, float(scn.mass), float(scn.wind_scale), seed,
                                        f, float(scn.duration))
                            jobs.append(Job(cell, scn, ctrl[f]))
    return jobs
