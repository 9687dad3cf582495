"""Every option reaches what it controls: changing it moves a seeded run, or its operator's statistics,
the way it should.

The operator tests in test_genetic.py / test_evolution.py call the operators with explicit
arguments; these tests go through the optimiser (or the study file) instead, so that an option
handed to the wrong operator, or not at all, is seen. Tolerances on statistics are about 5
standard errors of the sample, given beside each.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from penalopt.config import load_study
from penalopt.optimizers import evolution, genetic
from penalopt.optimizers.base import Problem, Termination
from penalopt.optimizers.evolution import Evolution, EvolutionOptions
from penalopt.optimizers.genetic import Genetic, GeneticOptions, next_generation
from penalopt.optimizers.simplex import Simplex, SimplexOptions
from penalopt.study import build_study

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
LOWER, UPPER = np.array([0.0, -5.0, 10.0]), np.array([1.0, 5.0, 30.0])
X0 = np.array([0.8, 2.0, 25.0])


def sphere(x):
    z = (np.atleast_2d(x) - LOWER) / (UPPER - LOWER)
    return np.sum((z - 0.3) ** 2, axis=1)


class Recorder:
    def __init__(self, cost=sphere):
        self.cost = cost
        self.batches: list[np.ndarray] = []

    def __call__(self, x):
        self.batches.append(np.array(x, copy=True))
        return self.cost(x)

    @property
    def designs(self) -> np.ndarray:
        return np.concatenate(self.batches)


def run(cls, options, termination, seed=4, cost=sphere):
    rec = Recorder(cost)
    p = Problem(rec, LOWER, UPPER, X0, termination)
    out = cls(options).run(p, np.random.default_rng(seed))
    return p, out, rec


def unit(x):
    return (np.asarray(x) - LOWER) / (UPPER - LOWER)


# -- simplex -------------------------------------------------------------------------------
def test_simplex_initial_step_is_the_first_simplex_edge():
    for step in (0.1, 0.15):
        _, _, rec = run(Simplex, SimplexOptions(initial_step=step, restarts=0), Termination(max_evaluations=50))
        first = unit(rec.designs[:4])
        np.testing.assert_array_equal(first[0], unit(X0))
        # x0 is at 0.8, 0.7, 0.75 of its ranges: +step fits inside for every axis
        np.testing.assert_allclose(first[1:] - first[0], step * np.eye(3), atol=1e-12)


def test_simplex_xatol_and_fatol_each_set_the_convergence():
    def evals(**kw):
        p, out, _ = run(Simplex, SimplexOptions(restarts=0, **kw), Termination(max_evaluations=5000))
        assert out.stop_reason == "converged"
        return p.n_evaluations, p.best_cost

    # scipy stops when both hold: loosen one, and the other alone decides
    n_tight, c_tight = evals(xatol=1e-8, fatol=1e3)
    n_loose, c_loose = evals(xatol=1e-2, fatol=1e3)
    assert n_loose < n_tight and c_loose > c_tight
    n_tight, c_tight = evals(xatol=1e3, fatol=1e-14)
    n_loose, c_loose = evals(xatol=1e3, fatol=1e-4)
    assert n_loose < n_tight and c_loose > c_tight


def test_simplex_adaptive_changes_the_coefficients():
    # Gao & Han: expansion 1 + 2/n instead of 2. The first expansion along the first reflection
    # shows it; we compare whole runs: the adaptive one differs and, in 10 dimensions on an
    # ill-scaled quadratic, needs fewer evaluations to reach the same cost
    lower, upper, x0 = np.zeros(10), np.ones(10), np.full(10, 0.9)
    scales = np.logspace(0, 2, 10)

    def quad(x):
        return np.sum(scales * (np.atleast_2d(x) - 0.2) ** 2, axis=1)

    needed = {}
    for adaptive in (True, False):
        p = Problem(quad, lower, upper, x0, Termination(max_evaluations=20000, target=1e-6))
        Simplex(SimplexOptions(adaptive=adaptive, restarts=20)).run(p, np.random.default_rng(0))
        assert p.stop_reason == "target"
        needed[adaptive] = p.n_evaluations
    assert needed[True] < needed[False]


# -- GA ------------------------------------------------------------------------------------
def _distinct_population(n: int, length: int, rng) -> np.ndarray:
    pop = rng.integers(0, 2, size=(n, length), dtype=np.uint8)
    assert len({row.tobytes() for row in pop}) == n
    return pop


@pytest.mark.parametrize("p_tournament, p_crossover", [(1.0, 0.0), (0.0, 1.0), (0.75, 0.2)])
def test_ga_p_tournament_reaches_the_tournament(p_tournament, p_crossover):
    """The parents' mean cost rank follows p_tournament, whatever p_crossover is.

    With cost = index over n distinct individuals, a tournament of two distinct contestants keeps
    the better (lower index) one with probability p: E[rank] = p·(n − 2)/3 + (1 − p)·(2n − 1)/3.
    """
    n, rounds = 60, 300
    rng = np.random.default_rng(11)
    pop = _distinct_population(n, 40, rng)
    index = {row.tobytes(): i for i, row in enumerate(pop)}
    opts = GeneticOptions(population=n, p_tournament=p_tournament, p_crossover=p_crossover, p_mutation=0.0)
    ranks = []
    for _ in range(rounds):
        new = next_generation(pop, np.arange(n, dtype=float), opts, rng)
        ranks += [index[row.tobytes()] for row in new[: n // 2]]  # the parents, unmutated (p_mutation 0)
    expected = p_tournament * (n - 2) / 3 + (1 - p_tournament) * (2 * n - 1) / 3
    sd = np.std(ranks) / np.sqrt(len(ranks))  # draws are independent: the standard error of the mean
    assert abs(np.mean(ranks) - expected) < 5 * sd + 1e-9, (np.mean(ranks), expected)


@pytest.mark.parametrize("p_crossover", [0.0, 0.5, 1.0])
def test_ga_p_crossover_reaches_the_crossover(p_crossover):
    """Children of uncrossed pairs are copies of their parents: the share of copied pairs is 1 − p_crossover."""
    n, rounds = 40, 200
    rng = np.random.default_rng(12)
    # half the population all zeros, half all ones: two different parents differ at every bit,
    # so a crossed pair never gives back copies
    pop = np.zeros((n, 30), dtype=np.uint8)
    pop[n // 2:] = 1
    opts = GeneticOptions(population=n, p_tournament=0.9, p_crossover=p_crossover, p_mutation=0.0)
    copied = 0
    pairs = 0
    for _ in range(rounds):
        new = next_generation(pop, rng.random(n), opts, rng)
        parents, children = new[: n // 2], new[n // 2:]
        for k in range(n // 4):
            a, b = parents[2 * k], parents[2 * k + 1]
            c1, c2 = children[2 * k], children[2 * k + 1]
            if np.array_equal(a, b):
                continue  # the same parent twice: crossed or not, the children are copies
            pairs += 1
            copied += np.array_equal(c1, a) and np.array_equal(c2, b)
    share = copied / pairs
    sd = np.sqrt(max(p_crossover * (1 - p_crossover), 1e-4) / pairs)  # binomial share
    assert abs(share - (1 - p_crossover)) < 5 * sd + 1e-9, share


@pytest.mark.parametrize("p_mutation", [0.0, 0.01, 0.1])
def test_ga_p_mutation_reaches_the_mutation(p_mutation):
    """With crossover off, a child and its parent are the same chromosome mutated twice independently:
    they differ at a bit with probability 2p(1 − p)."""
    n, rounds, length = 40, 100, 50
    rng = np.random.default_rng(13)
    pop = _distinct_population(n, length, rng)
    opts = GeneticOptions(population=n, p_crossover=0.0, p_mutation=p_mutation)
    diff = []
    for _ in range(rounds):
        # the parents are copied from pop rows: find the pre-mutation row by tracking costs = index
        chosen = []
        real_tournament = genetic.tournament

        def spy(*args, **kwargs):
            out = real_tournament(*args, **kwargs)
            chosen.append(out)
            return out

        genetic.tournament = spy
        try:
            new = next_generation(pop, np.arange(n, dtype=float), opts, rng)
        finally:
            genetic.tournament = real_tournament
        original = pop[chosen[0]]
        diff.append(np.mean(new[: n // 2] != original))  # parents: one mutation away from their originals
    q = p_mutation
    sd = np.sqrt(max(q * (1 - q), 1e-6) / (rounds * n // 2 * length))
    assert abs(np.mean(diff) - q) < 5 * sd + 1e-12


def test_ga_population_and_bits_shape_the_run():
    for population, bits in ((8, 3), (12, 5)):
        _, _, rec = run(Genetic, GeneticOptions(population=population, bits=bits), Termination(max_generations=4))
        assert [len(b) for b in rec.batches] == [population] * 4
        # every coordinate on the bits-bit grid of its range: 2**bits values at most
        k = unit(rec.designs) * (2**bits - 1)
        np.testing.assert_allclose(k, np.rint(k), atol=1e-9)
        assert all(len(set(np.rint(k[:, j]))) <= 2**bits for j in range(3))


def test_ga_include_start_puts_x0_first():
    _, _, on = run(Genetic, GeneticOptions(population=10, bits=20, include_start=True), Termination(max_generations=1))
    _, _, off = run(Genetic, GeneticOptions(population=10, bits=20, include_start=False), Termination(max_generations=1))
    half_step = 0.5 / (2**20 - 1)  # encoding rounds to the nearest grid point
    assert np.all(np.abs(unit(on.designs[0]) - unit(X0)) <= half_step + 1e-12)
    assert np.min(np.max(np.abs(unit(off.designs) - unit(X0)), axis=1)) > 1e-3


def test_ga_elitism_keeps_the_best_of_each_generation():
    opts = dict(population=12, bits=10, p_mutation=0.2)  # heavy mutation loses the best without elitism
    _, _, with_e = run(Genetic, GeneticOptions(elitism=2, **opts), Termination(max_generations=30))
    _, _, without = run(Genetic, GeneticOptions(elitism=0, **opts), Termination(max_generations=30))
    best_per_gen = [sphere(b).min() for b in with_e.batches]
    assert np.all(np.diff(best_per_gen) <= 0)  # the elite are re-evaluated unchanged: never worse
    # the two best of generation g come back as the last two rows of generation g + 1
    for prev, nxt in zip(with_e.batches, with_e.batches[1:]):
        elite = prev[np.argsort(sphere(prev), kind="stable")[:2]]
        np.testing.assert_array_equal(nxt[-2:], elite)
    assert np.any(np.diff([sphere(b).min() for b in without.batches]) > 0)


@pytest.mark.parametrize("cls, options", [
    (Genetic, dict(population=10, bits=16)),
    (Evolution, dict(parents=3, offspring=10)),
])
def test_polish_options_reach_the_polish(cls, options):
    term = Termination(max_generations=3)
    p0, out0, rec0 = run(cls, cls.Options(**options), term)
    assert "polish" not in out0.stop_reason
    p1, out1, rec1 = run(cls, cls.Options(polish=True, polish_evaluations=40, polish_step=0.05, **options), term)
    assert out1.stop_reason == "max_generations+polish:max_evaluations"  # its 40 evaluations ran out
    n0 = p0.n_evaluations
    np.testing.assert_array_equal(rec1.designs[:n0], rec0.designs)  # the main run is unchanged
    assert p1.n_evaluations - n0 == 40  # the polish spends its own budget, all of it here
    polish = unit(rec1.designs[n0:])
    best = unit(rec0.designs[np.argmin(sphere(rec0.designs))])
    np.testing.assert_allclose(polish[0], best, atol=1e-12)  # from the best design …
    step = polish[1:4] - polish[0]  # … with a first simplex of edge polish_step (inward near the upper bound)
    np.testing.assert_allclose(np.abs(step), 0.05 * np.eye(3), atol=1e-12)
    assert p1.best_cost <= p0.best_cost


# -- ES ------------------------------------------------------------------------------------
def _generations(rec):
    return [unit(b) for b in rec.batches]


def test_es_offspring_and_sigma0_set_the_first_generation():
    spreads = {}
    for sigma0 in (0.02, 0.08):
        _, _, rec = run(Evolution, EvolutionOptions(parents=5, offspring=400, sigma0=sigma0, tau_global=0.0,
                                                     tau_local=0.0), Termination(max_generations=1))
        assert len(rec.batches[0]) == 400
        # parents: x0 and x0 + σ0 N; offspring take each coordinate from one parent and add σ0 N'
        # (τ = 0 keeps σ = σ0): the spread about x0 is σ0·sqrt(1·(4/5) + 1) per coordinate
        spreads[sigma0] = float(np.sqrt(np.mean((unit(rec.batches[0]) - unit(X0)) ** 2)))
        assert spreads[sigma0] == pytest.approx(sigma0 * np.sqrt(0.8 + 1.0), rel=0.15)  # ±15 %: 1200 squares
    assert spreads[0.08] / spreads[0.02] == pytest.approx(4.0, rel=0.2)


def test_es_learning_rates_and_sigma_min_reach_the_mutation():
    term = Termination(max_generations=15)
    _, fixed, _ = run(Evolution, EvolutionOptions(parents=4, offspring=20, sigma0=0.05, tau_global=0.0,
                                                   tau_local=0.0), term)
    assert fixed.extra["sigma_history"] == pytest.approx([0.05] * 15, rel=1e-12)  # no adaptation at all
    _, glob, _ = run(Evolution, EvolutionOptions(parents=4, offspring=20, sigma0=0.05, tau_global=0.5,
                                                  tau_local=0.0), term)
    _, loc, _ = run(Evolution, EvolutionOptions(parents=4, offspring=20, sigma0=0.05, tau_global=0.0,
                                                 tau_local=0.5), term)
    for out in (glob, loc):
        assert out.extra["sigma_history"] != pytest.approx([0.05] * 15, rel=1e-6)
    # τ' alone scales every coordinate of an individual by the same factor: the σ of each parent
    # stays proportional to (1, 1, 1); τ alone does not keep them equal
    s_glob, s_loc = np.array(glob.extra["sigma"]), np.array(loc.extra["sigma"])
    assert np.ptp(s_glob) / s_glob.mean() < 1e-9 and np.ptp(s_loc) / s_loc.mean() > 1e-3
    # the floor: sigma_min above σ0 lifts every step size to it
    _, floor, _ = run(Evolution, EvolutionOptions(parents=4, offspring=20, sigma0=0.05, sigma_min=0.2), term)
    assert min(floor.extra["sigma_history"]) >= 0.2 * (1 - 1e-12)


def test_es_parents_and_rho_reach_recombination():
    """With μ = 1 every offspring of generation 2 descends from the one best of generation 1;
    with μ = λ from all of them: the second generation's spread grows with μ."""
    spread = {}
    for mu, rho in ((1, 1), (40, 2)):
        _, _, rec = run(Evolution, EvolutionOptions(parents=mu, rho=rho, offspring=40, sigma0=0.1, tau_global=0.0,
                                                     tau_local=0.0), Termination(max_generations=2), cost=lambda x: np.zeros(len(x)))
        g2 = unit(rec.batches[1])
        spread[mu] = float(np.mean(np.std(g2, axis=0)))
    assert spread[1] == pytest.approx(0.1, rel=0.3)  # one parent + N(0, 0.1²): 40 samples per coordinate
    assert spread[40] > 1.2 * spread[1]
    # ρ: with ρ = 1 an offspring's coordinates all come from one parent; with ρ = μ = 2 they mix
    rng = np.random.default_rng(3)
    z = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    sig = np.full((2, 3), 0.1)
    calls = []
    real = evolution.recombine

    def spy(*args, **kwargs):
        calls.append(args[3])
        return real(*args, **kwargs)

    evolution.recombine = spy
    try:
        for rho in (1, 2):
            run(Evolution, EvolutionOptions(parents=2, rho=rho, offspring=5), Termination(max_generations=2))
    finally:
        evolution.recombine = real
    assert calls == [1, 1, 2, 2]
    cz, _ = real(z, sig, 2000, 1, rng)
    assert set(np.ptp(cz, axis=1)) == {0.0}  # clones
    cz, _ = real(z, sig, 2000, 2, rng)
    assert np.mean(np.ptp(cz, axis=1) > 0) == pytest.approx(0.75, abs=0.05)  # 1 − 2·(1/2)³ mixed


def test_es_selection_plus_never_loses_its_best_and_comma_does():
    noisy_term = Termination(max_generations=25)
    opts = dict(parents=2, offspring=4, sigma0=0.3)  # few offspring, big steps: comma parents get worse at times
    _, plus, rec_plus = run(Evolution, EvolutionOptions(selection="plus", **opts), noisy_term)
    _, comma, rec_comma = run(Evolution, EvolutionOptions(selection="comma", **opts), noisy_term)
    best_plus = np.minimum.accumulate([sphere(b).min() for b in rec_plus.batches])
    assert plus.extra["parents_best_cost"] == best_plus[-1]  # plus: the best ever is still a parent
    per_gen = [sphere(b).min() for b in rec_comma.batches]
    assert comma.extra["parents_best_cost"] == per_gen[-1] and per_gen[-1] > min(per_gen)


# -- penalty and assembly options, from the study file ---------------------------------------
def _ejector(overrides=()):
    return build_study(load_study(CONFIGS / "ejector-torque.yaml", list(overrides)), file="x")


# infeasible designs of the ejector: out of bounds, and inside the bounds but not assembling
OUTSIDE = np.array([[-2.0, 12.0, 25.0], [4.0, 3.0, 4.0], [9.0, 19.0, 3.0], [-9.0, 1.0, 19.0]])


def test_penalty_slope_and_reference_point():
    base = _ejector().objective(OUTSIDE)
    assert not base.feasible.any()
    steep = _ejector(["penalty.slope=250"]).objective(OUTSIDE)
    # f = f(B') + s·d: same border, value grows by Δs·d
    np.testing.assert_allclose(steep.value - base.value, 150.0 * base.distance, rtol=1e-12)
    # B' lies on the segment [G, X]: with another G the border moves along the other segment
    g2 = _ejector(["penalty.G.x=-1.5", "penalty.G.z=10", "penalty.G.l=11"]).objective(OUTSIDE)
    for b, x in zip(g2.border, OUTSIDE):
        g = np.array([-1.5, 10.0, 11.0])
        t = (b - g) / (x - g)
        np.testing.assert_allclose(t, t[0], rtol=1e-9)
        assert 0.0 < t[0] < 1.0
    assert not np.allclose(g2.border, base.border)


def test_penalty_distance_metric():
    scaled = _ejector(["penalty.distance=scaled"]).objective(OUTSIDE)
    raw = _ejector(["penalty.distance=raw"]).objective(OUTSIDE)
    span = np.array([20.0, 20.0, 18.0])
    # the same border (to the bisection's tolerance), measured per range or in cm
    np.testing.assert_allclose(raw.border, scaled.border, atol=1e-4)
    d_raw = np.linalg.norm(OUTSIDE - scaled.border, axis=1)
    d_scaled = np.linalg.norm((OUTSIDE - scaled.border) / span, axis=1)
    np.testing.assert_allclose(scaled.distance, d_scaled, rtol=1e-9)
    np.testing.assert_allclose(raw.distance, d_raw, rtol=1e-4)


def test_penalty_discontinuous_extension_and_bound():
    disc = _ejector(["penalty.extension=discontinuous", "penalty.bound=5.0"]).objective(OUTSIDE)
    g = np.array([-2.0, 12.0, 12.0])
    d = np.linalg.norm((OUTSIDE - g) / np.array([20.0, 20.0, 18.0]), axis=1)
    # no border search: the bound plus s times the distance from G, in one model call
    np.testing.assert_allclose(disc.value, 5.0 + 100.0 * d, rtol=1e-12)
    assert (disc.model_calls == 1).all() and np.isnan(disc.border).all()
    other = _ejector(["penalty.extension=discontinuous", "penalty.bound=7.0"]).objective(OUTSIDE)
    np.testing.assert_allclose(other.value - disc.value, 2.0, rtol=1e-12)


def test_penalty_bisection_tol_and_max_bisections():
    fine = _ejector(["penalty.bisection_tol=1e-9"]).objective(OUTSIDE)
    coarse = _ejector(["penalty.bisection_tol=1e-2"]).objective(OUTSIDE)
    assert (coarse.model_calls < fine.model_calls).all()
    # the bracket on [G, X] after k halvings is 2^-k of the segment (or of the part inside the box)
    capped = _ejector(["penalty.max_bisections=3", "penalty.bisection_tol=1e-12"]).objective(OUTSIDE)
    # at most: box exit + 3 halvings + the value at B' + the first evaluation
    assert capped.model_calls.max() <= 1 + 1 + 3 + 1
    assert (capped.distance >= fine.distance - 1e-9).all()  # a coarser bracket never overshoots the border


def test_penalty_border_values_every_step_saves_the_call_at_b_prime_and_changes_nothing_else():
    at_border = _ejector().objective(OUTSIDE)
    every = _ejector(["penalty.border_values=every_step"]).objective(OUTSIDE)
    # the same steps at the same points: the same border, value and verdicts, to the bit
    assert np.array_equal(every.border, at_border.border, equal_nan=True)
    assert np.array_equal(every.value, at_border.value, equal_nan=True)
    # where the model search moved B' (a step found feasible after the box exit), its last
    # feasible step had the value: one model call fewer; nowhere more
    saved = at_border.model_calls - every.model_calls
    assert set(np.unique(saved)) <= {0, 1} and saved.sum() >= 3
    with pytest.raises(Exception, match="border_values"):
        _ejector(["penalty.border_values=sometimes"])


def test_assembly_options_iter_max_nr_tol_and_eps():
    x = np.array([[-1.46, 7.04, 9.57], [-2.0, 12.0, 12.0]])  # Table I optimum and G: both assemble
    ok = _ejector().objective(x)
    assert ok.feasible.all()
    tight = _ejector(["penalty.nr_tol=1e-14"]).objective(x)
    loose = _ejector(["penalty.nr_tol=1e-4"]).objective(x)
    assert (tight.nr_iterations >= ok.nr_iterations).all() and (loose.nr_iterations <= ok.nr_iterations).all()
    assert (tight.nr_iterations > loose.nr_iterations).any()
    # iter_max is per solve (nr_iterations sums over the stroke's configurations): the optimum needs
    # 3 updates at one configuration, so iter_max 3 (iter < iter_M) fails there and 4 passes
    assert _ejector(["penalty.iter_max=4"]).mechanism.evaluate(x).feasible.all()
    short = _ejector(["penalty.iter_max=3"]).mechanism.evaluate(x)
    assert list(short.feasible) == [False, True] and short.reason[0].startswith("nr_not_converged@")
    # eps: the J_v floor above what the optimum has makes it infeasible, for that reason
    strict = _ejector(["penalty.eps.jv=0.5"]).mechanism.evaluate(x[:1])
    assert not strict.feasible[0] and strict.reason[0].startswith("det_jv_below_eps")


def test_polish_restarts_at_half_its_step_and_at_most_twice(monkeypatch):
    """The polish is a simplex of edge polish_step whose restarts use polish_step / 2, two at most."""
    from penalopt.optimizers import polish as polish_module

    def simplices_at(z, step):
        # positions k where the next three designs are z[k] ± step along each axis: a fresh simplex
        return [k for k in range(len(z) - 3)
                if np.allclose(np.abs(z[k + 1:k + 4] - z[k]), step * np.eye(3), rtol=0, atol=1e-12)]

    term = Termination(max_generations=3)
    p0, _, _ = run(Genetic, GeneticOptions(population=10, bits=16), term)
    built = []
    real = polish_module.Simplex

    def spy(options):
        built.append(options)
        return real(options)

    monkeypatch.setattr(polish_module, "Simplex", spy)
    p1, out, rec = run(Genetic, GeneticOptions(population=10, bits=16, polish=True, polish_evaluations=3000,
                                                polish_step=0.1), term)
    assert out.stop_reason == "max_generations+polish:converged"
    z = unit(rec.designs[p0.n_evaluations:])
    assert simplices_at(z, 0.1) == [0]  # the polish's first simplex, at the best design
    restarts = simplices_at(z, 0.05)
    assert 1 <= len(restarts) <= 2 and restarts[0] > 0  # the sphere allows one restart before the gain is too small
    assert [(o.initial_step, o.restart_step, o.restarts) for o in built] == [(0.1, 0.05, 2)]
