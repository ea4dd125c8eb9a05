"""
Real-coded genetic algorithm with the operators of MATLAB's ga as the paper set it up
(docs/MODEL.md 4.3), in plain numpy with an explicit, seeded numpy Generator.

One generation (MATLAB's stepGA, minimisation):
    1. fitness scaling by rank (fitscalingrank): the i-th best of P gets 1 / sqrt(i), scaled
       so that the expectations sum to the number of parents;
    2. stochastic uniform selection (selectionstochunif) of 2 n_x + n_m parents, then the
       parents are shuffled;
    3. the `elite` best individuals pass unchanged (their scores are kept, not re-evaluated);
    4. n_x = round(crossover_fraction (P - elite)) children by scattered crossover
       (crossoverscattered): every gene from one of two parents, each with probability 1/2;
    5. n_m = P - elite - n_x children by Gaussian mutation (mutationgaussian) of every gene,
       std = scale (ub - lb) (1 - shrink g / G) at generation g of G, then clipped to
       [lb, ub] (docs/MODEL.md 4.3: MATLAB's own Gaussian mutation ignores the bounds);
    6. the new children are scored with one vectorised call objective(X (n, d)) -> J (n,).

The initial population is uniform in [lb, ub] (gacreationuniform), optionally with given rows
first (InitialPopulationMatrix). Stop after G generations or when the best score improved by
less than function_tolerance * max(1, |best|) in each of the last stall_generations
generations (a simplified MaxStallGenerations / FunctionTolerance test).

The whole state (population, scores, generator state, history) round-trips through
state_dict() / from_state() (JSON-safe), so a run resumed from a checkpoint gives the same
result as an uninterrupted one.
"""

import json
import math
import os
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class GAOptions:
    """
    GA settings (defaults: docs/MODEL.md 4.3).

    :param population: population size
    :param generations: maximum number of generations G
    :param elite: elite count (MATLAB default ceil(0.05 P) = 3 for P = 50)
    :param crossover_fraction: fraction of the non-elite children made by crossover
    :param mutation_scale: Gaussian mutation scale (of ub - lb)
    :param mutation_shrink: Gaussian mutation shrink over the generations
    :param stall_generations: stop after this many generations without improvement
    :param function_tolerance: relative improvement that counts
    """

    population: int = 50
    generations: int = 100
    elite: int = 3
    crossover_fraction: float = 0.8
    mutation_scale: float = 1.0
    mutation_shrink: float = 1.0
    stall_generations: int = 50
    function_tolerance: float = 1e-6

    def check(self):
        """
        Return None if the options are consistent, else a one-line reason.

        The population must leave room for the elite and two parents.
        """
        if self.population < 2:
            return f'population must be >= 2, got {self.population}'
        if self.generations < 1:
            return f'generations must be >= 1, got {self.generations}'
        if not 0 <= self.elite < self.population:
            return f'elite must be in [0, population), got {self.elite}'
        if not 0.0 <= self.crossover_fraction <= 1.0:
            return f'crossover fraction must be in [0, 1], got {self.crossover_fraction}'
        if self.mutation_scale < 0.0 or self.mutation_shrink < 0.0:
            return 'mutation scale and shrink must be >= 0'
        if self.stall_generations < 1:
            return f'stall generations must be >= 1, got {self.stall_generations}'
        return None

    def counts(self):
        """Return (n_elite, n_crossover, n_mutation) children per generation."""
        rest = self.population - self.elite
        n_x = int(round(self.crossover_fraction * rest))
        return self.elite, n_x, rest - n_x


def rank_expectation(scores, n_parents):
    """
    Return the rank-scaled expectation of each individual (fitscalingrank).

    The i-th best (i = 1 for the lowest score; ties in index order) gets 1 / sqrt(i); the
    values are scaled to sum to n_parents.

    :param scores: objective values (P,), lower is better
    :param n_parents: number of parents to be selected
    """
    scores = np.asarray(scores, dtype=float)
    order = np.argsort(scores, kind='stable')
    raw = np.empty(len(scores))
    raw[order] = 1.0 / np.sqrt(np.arange(1, len(scores) + 1))
    return raw * (n_parents / raw.sum())


def stochastic_uniform(expectation, n_parents, rng):
    """
    Return n_parents indices by stochastic uniform selection (selectionstochunif).

    The individuals lie on a line in sections of length proportional to their
    expectation; the line is walked in n_parents equal steps from one uniform random start,
    and each step picks the individual it lands on. Individual i is picked floor(e_i) or
    ceil(e_i) times (e = expectation scaled to sum n_parents), e_i times on average.

    :param expectation: non-negative expectations (P,)
    :param n_parents: number of parents
    :param rng: numpy Generator
    """
    e = np.asarray(expectation, dtype=float)
    wheel = np.cumsum(e) / e.sum()
    step = 1.0 / n_parents
    pos = rng.random() * step + step * np.arange(n_parents)
    idx = np.searchsorted(wheel, pos, side='right')
    return np.minimum(idx, len(e) - 1)


def crossover_scattered(parent1, parent2, rng):
    """
    Return children (n, d) taking every gene from parent1 or parent2 with probability 1/2.

    :param parent1: first parents (n, d)
    :param parent2: second parents (n, d)
    :param rng: numpy Generator
    """
    mask = rng.random(parent1.shape) < 0.5
    return np.where(mask, parent1, parent2)


def mutation_std(generation, generations, lb, ub, scale=1.0, shrink=1.0):
    """
    Return the Gaussian mutation std (d,) at generation g of G.

    std = scale (ub - lb) (1 - shrink g / G), floored at 0.
    """
    factor = max(1.0 - shrink * generation / generations, 0.0)
    return scale * (np.asarray(ub, dtype=float) - np.asarray(lb, dtype=float)) * factor


def mutation_gaussian(parents, generation, generations, lb, ub, rng, scale=1.0, shrink=1.0):
    """
    Return mutated children (n, d): every gene plus N(0, std^2), clipped to [lb, ub].

    :param parents: parents (n, d)
    :param generation: current generation g (1 for the first offspring)
    :param generations: maximum number of generations G
    :param lb: lower bounds (d,) or scalar
    :param ub: upper bounds (d,) or scalar
    :param rng: numpy Generator
    """
    std = mutation_std(generation, generations, lb, ub, scale, shrink)
    child = parents + std * rng.standard_normal(parents.shape)
    return np.clip(child, lb, ub)


@dataclass
class GAResult:
    """
    Outcome of one GA run.

    :param x: best individual (d,)
    :param f: its objective value
    :param generations: generations done
    :param evaluations: objective evaluations (individuals scored)
    :param best_history: best objective after each generation (generations + 1,), index 0
        is the initial population
    :param mean_history: mean objective of the population after each generation
    :param stop_reason: 'generations' or 'stall'
    """

    x: np.ndarray
    f: float
    generations: int
    evaluations: int
    best_history: list
    mean_history: list
    stop_reason: str


class GA:
    """
    One run of the genetic algorithm (see the module docstring), steppable and resumable.

        ga = GA(objective, lb, ub, GAOptions(), seed=1)
        result = ga.run(callback)       # or: ga.start(); while not ga.done: ga.step()
    """

    def __init__(self, objective, lb, ub, options=None, seed=None, initial=None):
        """
        Set up a run (nothing is evaluated yet).

        :param objective: callable X (n, d) -> J (n,), lower is better; non-finite J is
            treated as +inf
        :param lb: lower bounds (d,)
        :param ub: upper bounds (d,)
        :param options: GAOptions
        :param seed: seed of the numpy Generator (int, sequence of ints or SeedSequence)
        :param initial: optional rows (k, d), k <= population, placed first in the initial
            population (clipped to the bounds)
        :raises ValueError: inconsistent options or bounds
        """
        self.objective = objective
        self.lb = np.asarray(lb, dtype=float).ravel()
        self.ub = np.asarray(ub, dtype=float).ravel()
        if self.lb.shape != self.ub.shape or not np.all(self.lb <= self.ub):
            raise ValueError('bounds: lb and ub must have the same length and lb <= ub')
        self.options = options or GAOptions()
        why = self.options.check()
        if why:
            raise ValueError(why)
        self.rng = np.random.default_rng(seed)
        self.initial = None if initial is None else np.atleast_2d(
            np.asarray(initial, dtype=float))
        if self.initial is not None and (self.initial.shape[1] != len(self.lb) or
                                         len(self.initial) > self.options.population):
            raise ValueError('initial: expected at most population rows of length d')
        self.generation = -1          # -1: not started; 0: initial population scored
        self.population = None
        self.scores = None
        self.best_history = []
        self.mean_history = []
        self.evaluations = 0
        self.stall = 0
        self.stop_reason = None
        self._pending = None

    @property
    def n_vars(self):
        """Return the number of genes d."""
        return len(self.lb)

    @property
    def done(self):
        """Return True once the run has stopped."""
        return self.stop_reason is not None

    @property
    def best(self):
        """Return (x (d,), f) of the best individual so far."""
        i = int(np.argmin(self.scores))
        return self.population[i].copy(), float(self.scores[i])

    def _evaluate(self, x):
        if len(x) == 0:
            return np.zeros(0)
        self.evaluations += len(x)
        return np.asarray(self.objective(x), dtype=float).reshape(len(x))

    def _record(self):
        fin = self.scores[np.isfinite(self.scores)]
        self.best_history.append(float(np.min(self.scores)))
        self.mean_history.append(float(fin.mean()) if len(fin) else math.inf)

    def start(self):
        """Create and score the initial population (generation 0)."""
        self.accept(self._evaluate(self.propose()))

    def propose(self):
        """
        Return the individuals (n, d) to be scored next: the initial population, or the
        non-elite children of the next generation. Hand their scores to accept().

        step() is propose + objective + accept; several runs can be stepped together by
        scoring their proposals in one objective call (their results do not change).
        """
        if self.done:
            raise RuntimeError('the run has stopped')
        opt = self.options
        if self.generation < 0:
            pop = self.lb + (self.ub - self.lb) * self.rng.random((opt.population,
                                                                   self.n_vars))
            if self.initial is not None:
                pop[:len(self.initial)] = np.clip(self.initial, self.lb, self.ub)
            self._pending = (pop, 0, np.zeros(0))
            return pop
        pop, n_e, elite_scores = self.offspring()
        self._pending = (pop, n_e, elite_scores)
        return pop[n_e:]

    def accept(self, scores):
        """
        Take the scores of the last propose() and complete the generation.

        :param scores: objective values of the proposed individuals (n,); non-finite is +inf
        """
        pop, n_e, elite_scores = self._pending
        self._pending = None
        j = np.asarray(scores, dtype=float).reshape(len(pop) - n_e)
        j = np.where(np.isfinite(j), j, np.inf)
        if self.generation < 0:
            self.population = pop
            self.scores = j
            self.generation = 0
            self._record()
            return
        opt = self.options
        prev_best = float(np.min(self.scores))
        self.population = pop
        self.scores = np.concatenate([elite_scores, j])
        self.generation += 1
        self._record()
        best = self.best_history[-1]
        if math.isfinite(prev_best) and (
                prev_best - best <= opt.function_tolerance * max(1.0, abs(best))):
            self.stall += 1
        else:
            self.stall = 0
        if self.generation >= opt.generations:
            self.stop_reason = 'generations'
        elif self.stall >= opt.stall_generations:
            self.stop_reason = 'stall'

    def offspring(self):
        """
        Return (next population (P, d), number of elite rows at its top, their scores).

        Draws from the generator in a fixed order: selection start, parent shuffle,
        crossover masks, mutation noise.
        """
        opt = self.options
        n_e, n_x, n_m = opt.counts()
        n_par = 2 * n_x + n_m
        gen = self.generation + 1
        order = np.argsort(self.scores, kind='stable')
        elite = self.population[order[:n_e]]
        parents = np.zeros(0, dtype=int)
        if n_par:
            exp = rank_expectation(self.scores, n_par)
            parents = stochastic_uniform(exp, n_par, self.rng)
            parents = parents[self.rng.permutation(n_par)]
        pa = self.population[parents[0:2 * n_x:2]]
        pb = self.population[parents[1:2 * n_x:2]]
        kids_x = crossover_scattered(pa, pb, self.rng)
        kids_m = mutation_gaussian(self.population[parents[2 * n_x:]], gen, opt.generations,
                                   self.lb, self.ub, self.rng, opt.mutation_scale,
                                   opt.mutation_shrink)
        return np.vstack([elite, kids_x, kids_m]), n_e, self.scores[order[:n_e]]

    def step(self):
        """Advance one generation (the first call scores the initial population)."""
        if self.done:
            return
        self.accept(self._evaluate(self.propose()))

    def run(self, callback=None):
        """
        Run to the end and return the GAResult.

        :param callback: optional callable(ga) after every generation (and after the
            initial population); it may raise to interrupt the run
        """
        if self.generation < 0:
            self.start()
            if callback:
                callback(self)
        while not self.done:
            self.step()
            if callback:
                callback(self)
        return self.result()

    def result(self):
        """Return the GAResult of the run so far."""
        x, f = self.best
        return GAResult(x=x, f=f, generations=self.generation, evaluations=self.evaluations,
                        best_history=list(self.best_history),
                        mean_history=list(self.mean_history),
                        stop_reason=self.stop_reason or 'running')

    def state_dict(self):
        """Return the complete run state as JSON-safe data (floats round-trip exactly)."""
        return {
            'options': asdict(self.options),
            'lb': self.lb.tolist(), 'ub': self.ub.tolist(),
            'rng': self.rng.bit_generator.state,
            'rng_kind': type(self.rng.bit_generator).__name__,
            'initial': None if self.initial is None else self.initial.tolist(),
            'generation': self.generation,
            'population': None if self.population is None else self.population.tolist(),
            'scores': None if self.scores is None else [_jf(v) for v in self.scores],
            'best_history': [_jf(v) for v in self.best_history],
            'mean_history': [_jf(v) for v in self.mean_history],
            'evaluations': self.evaluations,
            'stall': self.stall,
            'stop_reason': self.stop_reason,
        }

    @classmethod
    def from_state(cls, objective, state):
        """
        Rebuild a run from state_dict() data; it continues exactly where it stopped.

        :raises ValueError: malformed state
        """
        try:
            ga = cls(objective, state['lb'], state['ub'], GAOptions(**state['options']),
                     initial=state['initial'])
            bitgen = getattr(np.random, state['rng_kind'])()
            bitgen.state = state['rng']
            ga.rng = np.random.Generator(bitgen)
            ga.generation = int(state['generation'])
            if state['population'] is not None:
                ga.population = np.array(state['population'], dtype=float)
                ga.scores = np.array([_pf(v) for v in state['scores']], dtype=float)
            ga.best_history = [_pf(v) for v in state['best_history']]
            ga.mean_history = [_pf(v) for v in state['mean_history']]
            ga.evaluations = int(state['evaluations'])
            ga.stall = int(state['stall'])
            ga.stop_reason = state['stop_reason']
        except (KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f'malformed GA state: {exc}') from None
        return ga


def step_together(gas, objective):
    """
    Advance several runs by one generation with a single objective call on all proposals.

    Each run ends exactly as if stepped alone (proposals depend only on the run's own
    state and generator; the objective is assumed deterministic per individual).

    :param gas: GA instances (stopped ones are skipped)
    :param objective: callable X (n, d) -> J (n,)
    :return: the runs that were stepped
    """
    live = [g for g in gas if not g.done]
    props = [g.propose() for g in live]
    sizes = [len(x) for x in props]
    j = np.asarray(objective(np.vstack(props)), dtype=float) if sum(sizes) else np.zeros(0)
    start = 0
    for g, n in zip(live, sizes):
        g.evaluations += n
        g.accept(j[start:start + n])
        start += n
    return live


def _jf(v):
    """Return a float for JSON (inf as the string 'inf')."""
    v = float(v)
    return v if math.isfinite(v) else repr(v)


def _pf(v):
    return float(v)


def save_json(path, data):
    """Write data as JSON atomically (temporary file, then rename)."""
    tmp = f'{path}.tmp'
    with open(tmp, 'w', encoding='utf-8') as f:
        json.dump(data, f)
    os.replace(tmp, path)
