"""
Tests of quad_bsmc.ga: the operators one by one, convergence on problems with known optima,
reproducibility and checkpoint/resume.

Convergence tolerances (population 50, 100 generations, 5 genes, box [0, 100]^5, seeds
0..4): every gene within 2.5 of the optimum (2.5 % of the box) and the mean error below 1.0;
genes whose optimum lies outside the box end exactly on the bound (mutation clips).
"""

import json

import numpy as np
import pytest

from quad_bsmc import ga as G

D = 5
LB = np.zeros(D)
UB = np.full(D, 100.0)
C_IN = np.array([30.0, 62.5, 12.0, 81.0, 45.0])
W = np.array([1.0, 3.0, 0.5, 2.0, 1.5])
C_OUT = np.array([-10.0, 110.0, 40.0, -5.0, 120.0])


def sphere(x):
    """Sphere centred in the box, optimum (50, ..., 50)."""
    return ((x - 50.0) ** 2).sum(axis=1)


def shifted(x):
    """Anisotropic quadratic with its optimum C_IN inside the box."""
    return (W * (x - C_IN) ** 2).sum(axis=1)


def bound_active(x):
    """Quadratic centred at C_OUT: optimum (0, 100, 40, 0, 100), four genes on a bound."""
    return ((x - C_OUT) ** 2).sum(axis=1)


def run(f, seed, **opts):
    """Run the GA with default options (overridable) and return the GAResult."""
    return G.GA(f, LB, UB, G.GAOptions(**opts), seed=seed).run()


# --- convergence -----------------------------------------------------------------------------


@pytest.mark.parametrize('f, x_opt', [(sphere, np.full(D, 50.0)), (shifted, C_IN)])
def test_converges_to_an_interior_optimum(f, x_opt):
    """Every gene ends within 2.5 of the optimum; mean error over genes and seeds < 1.0."""
    errs = np.array([np.abs(run(f, seed).x - x_opt) for seed in range(5)])
    assert errs.max() < 2.5
    assert errs.mean() < 1.0


def test_bound_active_optimum_lands_exactly_on_the_bounds():
    """Genes optimal outside the box end on the bound itself; the free gene within 2.5."""
    x_opt = np.clip(C_OUT, LB, UB)
    for seed in range(5):
        r = run(bound_active, seed)
        active = (C_OUT < LB) | (C_OUT > UB)
        assert np.array_equal(r.x[active], x_opt[active])
        assert np.all(np.abs(r.x[~active] - x_opt[~active]) < 2.5)


def test_history_is_monotone_and_counts_evaluations():
    """Best-so-far never rises; each generation scores P - elite new individuals."""
    r = run(shifted, 3, generations=30, stall_generations=1000)
    assert len(r.best_history) == 31
    assert np.all(np.diff(r.best_history) <= 0.0)
    assert r.evaluations == 50 + 30 * (50 - 3)
    assert r.stop_reason == 'generations'


def test_stall_limit_stops_a_run_that_does_not_improve():
    """A constant objective stalls after exactly stall_generations generations."""
    r = run(lambda x: np.ones(len(x)), 0, generations=100, stall_generations=7)
    assert r.stop_reason == 'stall'
    assert r.generations == 7


# --- operators ---------------------------------------------------------------------------------


def test_default_counts_follow_matlab():
    """P = 50, elite 3, fraction 0.8: 38 crossover and 9 mutation children, 85 parents."""
    assert G.GAOptions().counts() == (3, 38, 9)


def test_rank_expectation_sums_to_parents_and_follows_rank():
    """Expectation is 1/sqrt(rank), scaled to the number of parents."""
    scores = np.array([5.0, 1.0, 3.0, 10.0])
    e = G.rank_expectation(scores, 6)
    raw = 1.0 / np.sqrt(np.array([3.0, 1.0, 2.0, 4.0]))
    assert np.allclose(e, 6.0 * raw / raw.sum(), rtol=0, atol=1e-15)
    assert e.sum() == pytest.approx(6.0)


@pytest.mark.parametrize('expectation', [
    G.rank_expectation(np.random.default_rng(5).random(50), 85),
    np.array([0.0, 2.5, 0.25, 1.25, 0.0, 4.0]) * (16 / 8.0),
])
def test_stochastic_uniform_selects_in_proportion_to_expectation(expectation):
    """Each draw picks i floor(e_i) or ceil(e_i) times; over draws e_i times on average."""
    n_par = int(round(expectation.sum()))
    rng = np.random.default_rng(2024)
    n_draws = 4000
    counts = np.zeros((n_draws, len(expectation)))
    for k in range(n_draws):
        idx = G.stochastic_uniform(expectation, n_par, rng)
        assert len(idx) == n_par
        counts[k] = np.bincount(idx, minlength=len(expectation))
    assert np.all(counts >= np.floor(expectation) - 1e-9)
    assert np.all(counts <= np.ceil(expectation) + 1e-9)
    # the count of a draw is floor or ceil: std <= 0.5, so 0.03 is > 5 sigma here
    assert np.allclose(counts.mean(axis=0), expectation, rtol=0, atol=0.03)
    assert np.all(counts[:, expectation == 0.0] == 0)


def test_scattered_crossover_takes_each_gene_from_one_parent():
    """Every gene equals the same gene of parent 1 or of parent 2, each about half."""
    rng = np.random.default_rng(0)
    p1 = rng.uniform(0, 100, (400, 24))
    p2 = rng.uniform(0, 100, (400, 24))
    kid = G.crossover_scattered(p1, p2, rng)
    from1 = kid == p1
    from2 = kid == p2
    assert np.all(from1 | from2)
    assert abs(from1.mean() - 0.5) < 0.02
    # both parents contribute to almost every child
    assert np.mean(from1.any(axis=1) & from2.any(axis=1)) > 0.99


def test_mutation_respects_bounds_at_full_scale():
    """Scale 1 on [0, 100] (std 100 at the start): all genes inside, many on the bounds."""
    rng = np.random.default_rng(1)
    par = rng.uniform(0, 100, (500, 24))
    kid = G.mutation_gaussian(par, 1, 100, 0.0, 100.0, rng)
    assert np.all((kid >= 0.0) & (kid <= 100.0))
    assert np.mean((kid == 0.0) | (kid == 100.0)) > 0.3


@pytest.mark.parametrize('gen', [0, 25, 50, 75, 90])
def test_mutation_std_shrinks_linearly(gen):
    """std = scale (ub - lb) (1 - gen / G): measured from unclipped mutations of a centre."""
    rng = np.random.default_rng(gen)
    par = np.full((20000, 3), 50.0)
    kid = G.mutation_gaussian(par, gen, 100, 0.0, 100.0, rng, scale=0.05)
    expect = 0.05 * 100.0 * (1.0 - gen / 100)
    assert np.std(kid - par) == pytest.approx(expect, rel=0.02)


def test_mutation_at_the_last_generation_changes_nothing():
    """At gen = G the std is zero: children equal parents."""
    rng = np.random.default_rng(3)
    par = rng.uniform(0, 100, (10, 24))
    assert np.array_equal(G.mutation_gaussian(par, 100, 100, 0.0, 100.0, rng), par)


def test_elites_survive_unchanged_with_their_scores():
    """The elite best of a generation head the next one, same genes, same scores."""
    calls = []

    def f(x):
        calls.append(len(x))
        return shifted(x)

    ga = G.GA(f, LB, UB, G.GAOptions(elite=5), seed=11)
    ga.start()
    for _ in range(5):
        order = np.argsort(ga.scores, kind='stable')[:5]
        elite_x, elite_f = ga.population[order].copy(), ga.scores[order].copy()
        ga.step()
        assert np.array_equal(ga.population[:5], elite_x)
        assert np.array_equal(ga.scores[:5], elite_f)
        assert np.array_equal(ga.scores[:5], shifted(elite_x))
    assert calls == [50] + [45] * 5


def test_initial_rows_enter_the_first_population():
    """initial rows head generation 0 (clipped to the bounds)."""
    init = np.array([[1.0, 2.0, 3.0, 4.0, 500.0]])
    ga = G.GA(shifted, LB, UB, seed=0, initial=init)
    ga.start()
    assert np.array_equal(ga.population[0], [1.0, 2.0, 3.0, 4.0, 100.0])


def test_bad_options_are_rejected():
    """Elite >= population and an empty box are errors."""
    with pytest.raises(ValueError, match='elite'):
        G.GA(shifted, LB, UB, G.GAOptions(population=3, elite=3))
    with pytest.raises(ValueError, match='bounds'):
        G.GA(shifted, UB, LB)


# --- reproducibility and resume ------------------------------------------------------------


def test_same_seed_same_run_other_seed_other_run():
    """A seed fixes the run bit for bit; another seed gives another run."""
    a = run(shifted, 42, generations=20)
    b = run(shifted, 42, generations=20)
    c = run(shifted, 43, generations=20)
    assert np.array_equal(a.x, b.x) and a.best_history == b.best_history
    assert not np.array_equal(a.x, c.x)


def test_resume_from_a_checkpoint_equals_the_uninterrupted_run():
    """Stop after 4 generations, JSON round trip of the state, continue: same result."""
    opts = G.GAOptions(generations=12, stall_generations=1000)
    whole = G.GA(shifted, LB, UB, opts, seed=5)
    whole.run()
    part = G.GA(shifted, LB, UB, opts, seed=5)
    for _ in range(5):           # generation 0 and 4 more
        part.step()
    state = json.loads(json.dumps(part.state_dict()))
    resumed = G.GA.from_state(shifted, state)
    resumed.run()
    assert np.array_equal(resumed.population, whole.population)
    assert np.array_equal(resumed.scores, whole.scores)
    assert resumed.best_history == whole.best_history
    assert resumed.evaluations == whole.evaluations


def test_runs_stepped_together_equal_runs_stepped_alone():
    """step_together (one objective call for several runs) changes no run."""
    opts = G.GAOptions(generations=8)
    alone = [G.GA(shifted, LB, UB, opts, seed=s).run() for s in range(3)]
    gas = [G.GA(shifted, LB, UB, opts, seed=s) for s in range(3)]
    calls = []

    def f(x):
        calls.append(len(x))
        return shifted(x)

    while not all(g.done for g in gas):
        G.step_together(gas, f)
    for a, g in zip(alone, gas):
        r = g.result()
        assert np.array_equal(a.x, r.x) and a.best_history == r.best_history
        assert a.evaluations == r.evaluations
    assert calls[0] == 150 and calls[1] == 3 * 47
