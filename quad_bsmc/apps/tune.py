"""
quad_tune: tune the gains of a control law of quad_bsmc.laws (bsmc, smc, bsc, ...) with the GA
of docs/MODEL.md 4.3 on the batch evaluator (quad_bsmc.batch), for one scenario or a weighted
set of them.

    quad_tune --law bsmc --scenario circle                        # the paper's protocol
    quad_tune --law smc --scenario circle:1 --scenario circle_m18:0.5 --runs 5
    quad_tune --resume tuned_bsmc.ckpt.json                       # continue a stopped run

Objective (docs/MODEL.md 4.2), per scenario s with weight w_s:
    J = sum_s w_s J_s,  J_s = total IAE_s + 1e3 * saturated-step fraction_s,
    J_s = 1e6 if the run diverged (and for a gain vector the controller would reject:
    the law's consistency rule, e.g. c1 + lam = 0).
Genes: the law's gains channel by channel (quad_bsmc.laws.base.Law.gene_layout; for bsmc the
order of docs/MODEL.md 2.7), bounds the law's GA box ([0, 100] for every gain of bsmc, smc
and bsc): bsmc c1, lam, k1, k2 per channel (24), smc lam, k1 (12), bsc c1, c2 (12). The law's
default gains are one individual of the initial population (--no-init-defaults for a purely
random start).

Outputs: --out FILE, a ROS parameter YAML (bsmc_controller: ros__parameters: law and
<law>.<channel>.<gain>) that bsmc_controller takes with --params-file; FILE with the
extension .json: settings, per-run histories, the mean and std of the runs' best vectors
and J, and the tuned and default gains evaluated on the tuning and the validation
scenarios; .png: the convergence plot. A checkpoint (--checkpoint, default
FILE.ckpt.json) is written after every generation; --resume continues from it with the
settings stored in it and gives the result of an uninterrupted run. All runs advance
side by side by default (--together), their children scored in one batch; the result does
not depend on it. With --scheduler tcp://HOST:8786 each run goes alone to a Dask worker
(quad_bsmc.sweep.engine): the same result to the last bit, wall times aside.

Bad input prints one line on stderr and exits 2.
"""

import json
import math
import os
import sys
import threading
import time

import numpy as np

from quad_bsmc import batch
from quad_bsmc import ga as G
from quad_bsmc.controllers import CONTROLLER_NODE, default_params, gain_array
from quad_bsmc.laws import GAIN_SHAPE, LAWS
from quad_bsmc.laws.base import CHANNELS
from quad_bsmc.sweep.engine import check_result, DaskEngine, EngineError
from quad_bsmc.sweep.fly import fingerprint
from quad_sim.config import ConfigError, defaults, PLANT_SPECS, VEHICLE_SPECS
from quad_sim.scenarios import get_scenario, load_scenarios
from quad_sim.cli import EXIT_OK, EXIT_USAGE, interruptible, unknown_text, UsageError, UsageParser

DEFAULT_DURATION = 20.0            # [s] tuning run length (docs/MODEL.md 4.3)
DEFAULT_VALIDATE = ('circle', 'figure8', 'helix', 'circle_m0.5', 'circle_m10', 'circle_m15',
                    'circle_m18')
CHECKPOINT_VERSION = 1


# --------------------------------------------------------------------------- genes
def gene_layout(law):
    """
    Return the genes of a law as (row, column, name) of the gain array (Law.gene_layout).

    :param law: a name of quad_bsmc.laws.LAWS ('bsmc': 24 genes, 'smc', 'bsc': 12)
    """
    return LAWS[law].gene_layout()


def gene_names(law):
    """Return the gene names ('c1_x', 'lam_x', ...) of a law."""
    return [n for _, _, n in gene_layout(law)]


def genes_to_gains(law, x):
    """
    Return gain arrays (P,) + laws.GAIN_SHAPE of control_core from gene vectors x (P, n);
    unused 0.

    :param x: gene vectors (P, n) or (n,)
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    g = np.zeros((len(x),) + GAIN_SHAPE)
    for j, (row, col, _) in enumerate(gene_layout(law)):
        g[:, row, col] = x[:, j]
    return g


def gains_to_genes(law, g):
    """Return the gene vector (n,) of one gain array (laws.GAIN_SHAPE)."""
    return np.array([g[row, col] for row, col, _ in gene_layout(law)])


def consistent(law, x):
    """
    Return (P,) bool: the controller accepts the gene vectors (controllers.check_consistency):
    every channel passes the law's rule (bsmc: c1 + lam > 0; smc: lam > 0; bsc: c1, c2 > 0).
    """
    return LAWS[law].consistent(genes_to_gains(law, x)).all(axis=1)


def gains_params(law, x):
    """Return the controller parameters {'<law>.<channel>.<gain>': value} of genes x (n,)."""
    out = {}
    for (row, _, _), name, v in zip(gene_layout(law), gene_names(law), x):
        out[f'{law}.{CHANNELS[row]}.{name.split("_")[0]}'] = float(v)
    return out


# --------------------------------------------------------------------------- problem
class TuneProblem:
    """
    The GA objective of a law on weighted scenarios, evaluated by quad_bsmc.batch.

    :param law: control law
    :param items: list of (scenario name, weight)
    :param duration: run length [s] of every tuning scenario (None: the scenario's own)
    :param threads: batch threads (None: numba's setting)
    """

    def __init__(self, law, items, duration=DEFAULT_DURATION, threads=None, ctrl_mass=True):
        """
        Build the run setups of every scenario.

        :param ctrl_mass: the controller is told the scenario's mass (False: it flies with
            nominal_mass, the case of law absmc and of mass_estimator, docs/MODEL.md 2.10)

        :raises UsageError: unknown scenario, odometry noise/delay, bad configuration
        """
        self.law = law
        self.items = list(items)
        self.duration = duration
        self.threads = threads
        try:
            self.vehicle = defaults(VEHICLE_SPECS, ('vehicle.yaml',), ('plant_sim',))
            self.plant = defaults(PLANT_SPECS, ('vehicle.yaml',), ('plant_sim',))
            self.params = dict(default_params(), ctrl_mass=bool(ctrl_mass))
        except ConfigError as exc:
            raise UsageError(str(exc)) from None
        self.setups = [self.setup(name, duration) for name, _ in self.items]
        self.weights = np.array([w for _, w in self.items], dtype=float)
        self.n_vars = len(gene_layout(law))
        self.default_genes = gains_to_genes(law, gain_array(law, self.params))
        self.evaluations = 0

    def setup(self, name, duration):
        """
        Return the batch RunSetup of a scenario with this problem's law.

        :raises UsageError: unknown scenario or a feature the batch does not model
        """
        try:
            sc = get_scenario(name).with_(law=self.law)
            return batch.setup(sc, self.vehicle, self.plant, self.params, duration=duration)
        except (ConfigError, ValueError) as exc:
            raise UsageError(f'--scenario {name}: {exc}') from None

    def evaluate(self, x, setups=None):
        """
        Return one BatchResult per setup for gene vectors x (P, n), all in one batch.

        :param setups: RunSetups (default: the tuning scenarios)
        """
        setups = self.setups if setups is None else setups
        g = genes_to_gains(self.law, x)
        n = len(g)
        res = batch.evaluate_setups(np.concatenate([g] * len(setups)),
                                    [su for su in setups for _ in range(n)], self.threads)
        out = []
        for i in range(len(setups)):
            sl = slice(i * n, (i + 1) * n)
            out.append(batch.BatchResult(res.iae[sl], res.saturation_fraction[sl],
                                         res.max_rotor_speed[sl], res.steps[sl],
                                         res.n_steps[sl]))
        return out

    def objective(self, x):
        """Return J (P,) of gene vectors x (P, n) (module docstring)."""
        x = np.atleast_2d(x)
        self.evaluations += len(x)
        j = np.zeros(len(x))
        for w, r in zip(self.weights, self.evaluate(x)):
            j += w * r.objective()
        return np.where(consistent(self.law, x), j, batch.DIVERGED_J * self.weights.sum())

    def report(self, x, names, duration=None):
        """
        Return {scenario: metrics} of one gene vector on named scenarios.

        :param duration: run length [s] (None: each scenario's own)
        """
        setups = [self.setup(n, duration) for n in names]
        res = self.evaluate(np.atleast_2d(x), setups)
        out = {}
        for n, su, r in zip(names, setups, res):
            iae = {a: float(v) for a, v in zip(CHANNELS, r.iae[0])}
            iae['total'] = float(r.total_iae[0])
            out[n] = {'iae': iae, 'saturation_fraction': float(r.saturation_fraction[0]),
                      'max_rotor_speed': float(r.max_rotor_speed[0]),
                      'diverged': bool(r.diverged[0]), 'j': float(r.objective()[0]),
                      'duration_s': su.n_steps * su.dt}
        return out


# --------------------------------------------------------------------------- outputs
def _units(law, ch):
    return ', '.join(g.unit_of(ch) for g in LAWS[law].gains)


def beaten_text(best_j, default_j):
    """Return the line that says whether the GA's best beat the default gains."""
    if best_j < default_j:
        return f'The defaults were beaten: best J {best_j:.6g} < default J {default_j:.6g}.'
    return (f'The defaults were NOT beaten: best J {best_j:.6g} >= default J {default_j:.6g}; '
            'these gains are no better than config/controller.yaml.')


def write_params_yaml(path, law, x, note, beaten=''):
    """
    Write the tuned gains as a ROS parameter file for bsmc_controller.

    Every value line carries '# [unit] source: ...' like the shipped config files; floats
    are written with repr (they read back bit for bit).

    :param x: gene vector (n,)
    :param note: one-line description of the tuning (comment at the top)
    :param beaten: beaten_text() of the tuning, a comment line below the note
    """
    vals = gains_params(law, x)
    lines = ([f'# GA-tuned {law.upper()} gains, written by quad_tune (docs/MODEL.md 4.3).',
              f'# {note}'] + ([f'# {beaten}'] if beaten else [])
             + ['# Use: quad_bringup --scenario circle --params-file THIS_FILE',
                '#  or: bsmc_controller --ros-args --params-file THIS_FILE',
                f'{CONTROLLER_NODE}:', '  ros__parameters:',
                f'    law: {law}  # [-] source: quad_tune --law',
                f'    {law}:'])
    for ch in CHANNELS:
        body = ', '.join(f'{n}: {vals[f"{law}.{ch}.{n}"]!r}' for n in LAWS[law].gain_names)
        lines.append(f'      {ch}: {{{body}}}  # [{_units(law, ch)}] source: quad_tune GA')
    tmp = f'{path}.tmp'
    with open(tmp, 'w', encoding='utf-8') as f:
        f.write('\n'.join(lines) + '\n')
    os.replace(tmp, path)


def write_plot(path, runs, default_j, law):
    """Write the convergence plot (best J per generation of every run) as PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.0, 4.5), dpi=110)
    best = int(np.argmin([r['j'] for r in runs]))
    labelled = False
    for i, r in enumerate(runs):
        h = [float(v) for v in r['best_history']]
        if i == best:
            ax.plot(range(len(h)), h, lw=2.0, color='C3', label=f'best run ({i})', zorder=3)
        else:
            ax.plot(range(len(h)), h, lw=0.8, color='C0', alpha=0.5,
                    label=None if labelled else 'other runs')
            labelled = True
    if math.isfinite(default_j):
        ax.axhline(default_j, color='k', ls='--', lw=1.0,
                   label=f'default gains, J = {default_j:.4g}')
    vals = [float(v) for r in runs for v in r['best_history'] if math.isfinite(float(v))]
    if vals and min(vals) > 0.0 and max(vals) / min(vals) > 20.0:
        ax.set_yscale('log')
    ax.set_xlabel('generation')
    ax.set_ylabel('best J (total IAE + 1e3 sat. fraction)')
    ax.set_title(f'quad_tune {law}: {len(runs)} run(s)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def side_paths(out):
    """Return (history .json, plot .png, checkpoint .ckpt.json) paths next to --out."""
    stem = os.path.splitext(out)[0]
    return stem + '.json', stem + '.png', stem + '.ckpt.json'


# --------------------------------------------------------------------------- CLI
def parse_scenario(text):
    """
    Return (name, weight) of a NAME or NAME:W argument.

    :raises UsageError: empty name, bad or non-positive weight
    """
    name, w = text.rsplit(':', 1) if ':' in text else (text, '1')
    if not name:
        raise UsageError(f'--scenario {text!r}: empty scenario name')
    try:
        weight = float(w)
    except ValueError:
        raise UsageError(f'--scenario {text!r}: weight {w!r} is not a number') from None
    if not (math.isfinite(weight) and weight > 0.0):
        raise UsageError(f'--scenario {text!r}: weight must be finite and > 0')
    return name, weight


def build_parser():
    """Return the argparse parser of quad_tune."""
    ap = UsageParser(
        prog='quad_tune',
        description=f'Tune {"/".join(LAWS)} gains with the GA of docs/MODEL.md 4.3.')
    ap.add_argument('--law', choices=tuple(LAWS), default='bsmc',
                    help='control law whose gains are tuned (default bsmc)')
    ap.add_argument('--scenario', action='append', metavar='NAME[:W]',
                    help='tuning scenario of config/scenarios.yaml with weight W (default 1); '
                         'repeatable (default: circle)')
    ap.add_argument('--population', type=int, default=50, help='population size (50)')
    ap.add_argument('--generations', type=int, default=100,
                    help='maximum generations per run (100)')
    ap.add_argument('--runs', type=int, default=20, help='independent runs (20)')
    ap.add_argument('--duration', type=float, default=DEFAULT_DURATION,
                    help='simulated time of each tuning run [s] (20)')
    ap.add_argument('--seed', type=int, default=0, help='seed; run r uses (seed, r) (0)')
    ap.add_argument('--elite', type=int, default=3, help='elite count (3)')
    ap.add_argument('--stall', type=int, default=50, help='stall generations (50)')
    ap.add_argument('--out', metavar='FILE', help='parameter YAML to write '
                    '(default tuned_<law>.yaml); history .json and plot .png beside it, '
                    'same name')
    ap.add_argument('--checkpoint', metavar='FILE',
                    help='checkpoint written every generation (default FILE.ckpt.json)')
    ap.add_argument('--resume', metavar='CHECKPOINT',
                    help='continue from a checkpoint (its settings are used)')
    ap.add_argument('--validate', action='append', metavar='NAME',
                    help='scenario to check the tuned gains on (at its own duration); '
                         f'repeatable (default: those of {", ".join(DEFAULT_VALIDATE)} that '
                         'exist)')
    ap.add_argument('--no-validate', action='store_true', help='skip the validation runs')
    ap.add_argument('--unknown-mass', action='store_true',
                    help='the controller is not told the mass (ctrl_mass: false), e.g. for '
                    'law absmc')
    ap.add_argument('--no-init-defaults', action='store_true',
                    help='do not put the default gains into the initial population')
    ap.add_argument('--threads', type=int, help='batch threads (default: all cores)')
    ap.add_argument('--together', type=int, metavar='N',
                    help='runs advanced side by side in one batch (default: all; the '
                         'result does not depend on it)')
    ap.add_argument('--scheduler', metavar='ADDRESS',
                    help='Dask scheduler (tcp://HOST:8786): each run alone on a worker, the '
                         'same result as here (default: this machine)')
    ap.add_argument('--quiet', action='store_true', help='no progress bar')
    return ap


def settings_from_args(args):
    """
    Return the checked settings dict of a fresh tuning from parsed arguments.

    :raises UsageError: a bad value (one line)
    """
    checks = (('--population', args.population, 2), ('--generations', args.generations, 1),
              ('--runs', args.runs, 1), ('--stall', args.stall, 1), ('--elite', args.elite, 0))
    for opt, v, lo in checks:
        if v < lo:
            raise UsageError(f'{opt}: must be >= {lo}, got {v}')
    if args.elite >= args.population:
        raise UsageError(f'--elite: must be < --population ({args.population}), got '
                         f'{args.elite}')
    if not (math.isfinite(args.duration) and 1e-3 <= args.duration <= 1e5):
        raise UsageError(f'--duration: must be in [0.001, 1e5] s, got {args.duration!r}')
    items = [parse_scenario(s) for s in (args.scenario or ['circle'])]
    names = [n for n, _ in items]
    if len(set(names)) != len(names):
        raise UsageError('--scenario: a scenario is given twice')
    out = args.out or f'tuned_{args.law}.yaml'
    d = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(d):
        raise UsageError(f'--out: directory {d} does not exist')
    try:
        known, _ = load_scenarios()
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    if args.no_validate:
        validate = []
    elif args.validate:
        validate = list(args.validate)
        bad = [n for n in validate if n not in known]
        if bad:
            raise UsageError(f'--validate: {unknown_text("scenario", bad[0], known)}')
    else:
        validate = [n for n in DEFAULT_VALIDATE if n in known]
    hist, plot, ckpt = side_paths(out)
    return {'law': args.law, 'scenarios': items, 'population': args.population,
            'generations': args.generations, 'runs': args.runs, 'duration': args.duration,
            'seed': args.seed, 'elite': args.elite, 'stall': args.stall, 'out': out,
            'history': hist, 'plot': plot, 'checkpoint': args.checkpoint or ckpt,
            'validate': validate, 'init_defaults': not args.no_init_defaults,
            'ctrl_mass': not args.unknown_mass}


def load_checkpoint(path):
    """
    Return the checkpoint data of a file.

    :raises UsageError: missing or malformed file
    """
    try:
        with open(path, encoding='utf-8') as f:
            data = json.load(f)
    except FileNotFoundError:
        raise UsageError(f'--resume: {path}: file not found') from None
    except (OSError, ValueError) as exc:
        raise UsageError(f'--resume: {path}: not a quad_tune checkpoint ({exc})') from None
    if not isinstance(data, dict) or data.get('version') != CHECKPOINT_VERSION or not all(
            k in data for k in ('settings', 'runs', 'active')):
        raise UsageError(f'--resume: {path}: not a quad_tune checkpoint')
    return data


def ga_options(st):
    """Return the GAOptions of settings."""
    return G.GAOptions(population=st['population'], generations=st['generations'],
                       elite=st['elite'], stall_generations=st['stall'])


def run_seed(st, r):
    """Return the generator seed of run r."""
    return [int(st['seed']) & 0xFFFFFFFFFFFFFFFF, r]


class Tuner:
    """
    The multi-run GA of quad_tune, with a checkpoint after every generation.

    Up to `together` runs advance side by side, their children scored in one batch (more
    vehicles per batch keep both cores busy); every run gives what it gives alone.
    """

    def __init__(self, settings, problem, runs=None, active=None, together=None):
        """
        Prepare (or resume) the protocol.

        :param settings: dict from settings_from_args (or a checkpoint)
        :param problem: TuneProblem
        :param runs: finished runs (list of dicts) when resuming
        :param active: states of the unfinished runs when resuming
        :param together: runs advanced side by side (default: all)
        """
        self.st = settings
        self.problem = problem
        self.runs = list(runs or [])
        self.together = max(1, together or settings['runs'])
        self.active = []          # [run index, GA, wall time [s]]
        for a in active or []:
            self.active.append([a['run'], G.GA.from_state(problem.objective, a['ga']),
                                a['time']])
        self.next_run = max([r['run'] for r in self.runs] + [a[0] for a in self.active] +
                            [-1]) + 1

    def _new_ga(self, r):
        init = self.problem.default_genes[None] if self.st['init_defaults'] else None
        lower, upper = LAWS[self.st['law']].gene_box()
        return G.GA(self.problem.objective, lower, upper, ga_options(self.st),
                    seed=run_seed(self.st, r), initial=init)

    def checkpoint(self):
        """Write the checkpoint file (atomically; none on a worker: checkpoint None)."""
        if self.st['checkpoint'] is None:
            return
        G.save_json(self.st['checkpoint'], {
            'version': CHECKPOINT_VERSION, 'settings': self.st,
            'runs': sorted(self.runs, key=lambda r: r['run']),
            'active': [{'run': r, 'ga': ga.state_dict(), 'time': t}
                       for r, ga, t in self.active]})

    def _finish(self, r, ga, wall):
        res = ga.result()
        self.runs.append({
            'run': r, 'seed': run_seed(self.st, r), 'j': res.f,
            'genes': dict(zip(gene_names(self.st['law']), [float(v) for v in res.x])),
            'generations': res.generations, 'evaluations': res.evaluations,
            'stop_reason': res.stop_reason, 'wall_time_s': wall,
            'best_history': [G._jf(v) for v in res.best_history],
            'mean_history': [G._jf(v) for v in res.mean_history]})

    def run(self, progress=None):
        """
        Run the remaining runs; return the finished runs sorted by run index.

        :param progress: optional callable(tuner, stepped GAs) after every generation
        """
        while self.active or self.next_run < self.st['runs']:
            while len(self.active) < self.together and self.next_run < self.st['runs']:
                self.active.append([self.next_run, self._new_ga(self.next_run), 0.0])
                self.next_run += 1
            t0 = time.time()
            stepped = G.step_together([a[1] for a in self.active], self.problem.objective)
            share = (time.time() - t0) / max(len(stepped), 1)
            for a in self.active:
                a[2] += share
            for a in [a for a in self.active if a[1].done]:
                self._finish(*a)
                self.active.remove(a)
            self.checkpoint()
            if progress:
                progress(self, stepped)
        self.runs.sort(key=lambda r: r['run'])
        return self.runs

    def run_on(self, eng, progress=None):
        """Run the remaining runs each alone (run_alone) on a worker of a sweep engine, with
        a checkpoint and progress(tuner, run dict) as each comes back; return run()'s."""
        while self.next_run < self.st['runs']:
            self.active.append([self.next_run, self._new_ga(self.next_run), 0.0])
            self.next_run += 1
        self.checkpoint()
        futs = {eng.submit(run_alone, self.st, {'run': r, 'ga': ga.state_dict(), 'time': t}): r
                for r, ga, t in self.active}
        for fut in eng.as_completed(list(futs)):
            res = fut.result()
            check_result(res)
            self.runs.append(res['run'])
            self.active = [a for a in self.active if a[0] != futs[fut]]
            self.checkpoint()
            if progress:
                progress(self, res['run'])
        self.runs.sort(key=lambda r: r['run'])
        return self.runs

    def best_so_far(self):
        """Return the lowest J of the finished runs and the running ones."""
        js = [r['j'] for r in self.runs]
        js += [float(np.min(ga.scores)) for _, ga, _ in self.active if ga.scores is not None]
        return min(js) if js else math.inf


_ALONE = threading.Lock()   # one run at a time per worker process (numba's parallel layer)


def run_alone(settings, state):
    """Run one GA run from its state to its end, no checkpoint (a worker's task of run_on);
    return {'fingerprint': this install's, 'run': its run dict}."""
    with _ALONE:
        problem = TuneProblem(settings['law'], settings['scenarios'], settings['duration'],
                              None, settings.get('ctrl_mass', True))
        tuner = Tuner(dict(settings, checkpoint=None), problem, active=[state])
        tuner.next_run = settings['runs']
        return {'fingerprint': fingerprint(), 'run': tuner.run()[0]}


def summarize(st, problem, runs):
    """Return the history dict (JSON) of a finished protocol, evaluating best and defaults."""
    names = gene_names(st['law'])
    xs = np.array([[r['genes'][n] for n in names] for r in runs])
    js = np.array([r['j'] for r in runs])
    best = int(np.argmin(js))
    x = xs[best]
    x0 = problem.default_genes
    default_j = float(problem.objective(x0[None])[0])
    tune_names = [n for n, _ in st['scenarios']]
    evals = {'tuned': problem.report(x, tune_names, st['duration']),
             'default': problem.report(x0, tune_names, st['duration'])}
    valid = {}
    if st['validate']:
        valid = {'tuned': problem.report(x, st['validate']),
                 'default': problem.report(x0, st['validate'])}
    return {
        'settings': st,
        'objective': 'J = sum_s w_s (total IAE_s + 1e3 sat_fraction_s); 1e6 if diverged '
                     '(docs/MODEL.md 4.2)',
        'gene_order': names,
        'best_run': best, 'best_j': float(js[best]),
        'defaults_beaten': bool(float(js[best]) < default_j),
        'best_genes': dict(zip(names, [float(v) for v in x])),
        'default_genes': dict(zip(names, [float(v) for v in x0])),
        'default_j': default_j,
        'runs_mean_genes': dict(zip(names, [float(v) for v in xs.mean(axis=0)])),
        'runs_std_genes': dict(zip(names, [float(v) for v in xs.std(axis=0)])),
        'runs_mean_j': float(js.mean()), 'runs_std_j': float(js.std()),
        'evaluations': int(sum(r['evaluations'] for r in runs)),
        'wall_time_s': float(sum(r['wall_time_s'] for r in runs)),
        'tuning_scenarios': evals,
        'validation_scenarios': valid,
        'runs': runs,
    }


def print_summary(hist, out=None):
    """Print the tuned-vs-default table of a history dict (to out, default stdout)."""
    out = out or sys.stdout
    print(f'best J {hist["best_j"]:.6g} (run {hist["best_run"]}), default J '
          f'{hist["default_j"]:.6g}; runs J mean {hist["runs_mean_j"]:.6g} +- '
          f'{hist["runs_std_j"]:.3g}; {hist["evaluations"]} evaluations in '
          f'{hist["wall_time_s"]:.1f} s', file=out)
    print(beaten_text(hist['best_j'], hist['default_j']), file=out)
    for title, block in (('tuning', hist['tuning_scenarios']),
                         ('validation', hist['validation_scenarios'])):
        if not block:
            continue
        print(f'{title} scenarios: total IAE tuned / default (sat. fraction, diverged)',
              file=out)
        for name in block['tuned']:
            t, d = block['tuned'][name], block['default'][name]
            print(f'  {name:<16} {t["duration_s"]:5.0f} s  {t["iae"]["total"]:10.4f} '
                  f'({t["saturation_fraction"]:.4f}{", DIVERGED" if t["diverged"] else ""})'
                  f' / {d["iae"]["total"]:10.4f} ({d["saturation_fraction"]:.4f}'
                  f'{", DIVERGED" if d["diverged"] else ""})', file=out)


def tune(settings, runs=None, active=None, quiet=False, threads=None, together=None,
         scheduler=None):
    """
    Run (or resume) the protocol and write the YAML, JSON and PNG; return the history.

    :param runs: finished runs (resume)
    :param active: unfinished run states (resume)
    :param quiet: no progress bar
    :param threads: batch threads
    :param together: runs advanced side by side (default: all)
    :param scheduler: a Dask scheduler's address: each run on a worker (Tuner.run_on)
    :raises UsageError: bad scenario or configuration
    :raises quad_bsmc.sweep.engine.EngineError: unreachable scheduler, other installs
    """
    problem = TuneProblem(settings['law'], settings['scenarios'], settings['duration'],
                          threads, settings.get('ctrl_mass', True))
    tuner = Tuner(settings, problem, runs, active, together)
    eng = DaskEngine(scheduler) if scheduler else None
    bar = None
    if not quiet:
        from tqdm import tqdm
        done = sum(settings['generations'] for _ in tuner.runs)
        done += sum(max(ga.generation, 0) for _, ga, _ in tuner.active)
        bar = tqdm(total=settings['runs'] * settings['generations'], initial=done,
                   desc=f'quad_tune {settings["law"]}', unit='gen', dynamic_ncols=True)

    def progress(t, stepped):   # stepped [] (run_on): a run is done
        n = 0 if stepped else settings['generations']
        for ga in stepped:
            if ga.generation > 0:
                n += 1
            if ga.done:
                n += settings['generations'] - ga.generation   # a stalled run ends early
        bar.update(n)
        bar.set_postfix_str(f'runs done {len(t.runs)}/{settings["runs"]}, best J '
                            f'{t.best_so_far():.5g}')

    try:
        if eng is not None:
            tuner.run_on(eng, (lambda t, run: progress(t, [])) if bar is not None else None)
        else:
            tuner.run(progress if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()
        if eng is not None:
            eng.close()
    hist = summarize(settings, problem, tuner.runs)
    best = np.array([hist['best_genes'][n] for n in hist['gene_order']])
    items = ', '.join(f'{n}:{w:g}' for n, w in settings['scenarios'])
    write_params_yaml(settings['out'], settings['law'], best,
                      f'J = {hist["best_j"]:.6g} on {items} ({settings["duration"]:g} s), '
                      f'best of {settings["runs"]} run(s), pop {settings["population"]}, '
                      f'{settings["generations"]} generations, seed {settings["seed"]}',
                      beaten_text(hist['best_j'], hist['default_j']))
    G.save_json(settings['history'], hist)
    write_plot(settings['plot'], hist['runs'], hist['default_j'], settings['law'])
    return hist


def main(argv=None):
    """Run quad_tune; return the exit code."""
    if argv is None:
        interruptible()   # Ctrl-C leaves a checkpoint to resume from, however started
    args = build_parser().parse_args(argv)
    try:
        for opt, v in (('--threads', args.threads), ('--together', args.together)):
            if v is not None and v < 1:
                raise UsageError(f'{opt}: must be >= 1, got {v}')
        if args.resume:
            data = load_checkpoint(args.resume)
            st = data['settings']
            st['scenarios'] = [tuple(s) for s in st['scenarios']]
            st['checkpoint'] = args.resume
            hist = tune(st, data['runs'], data['active'], args.quiet, args.threads,
                        args.together, args.scheduler)
        else:
            st = settings_from_args(args)
            hist = tune(st, quiet=args.quiet, threads=args.threads, together=args.together,
                        scheduler=args.scheduler)
    except (UsageError, EngineError) as exc:
        print(f'quad_tune: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print('quad_tune: interrupted; continue with --resume CHECKPOINT', file=sys.stderr)
        return 130
    print_summary(hist)
    print(f'wrote {st["out"]}, {st["history"]}, {st["plot"]}')
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
