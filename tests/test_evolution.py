"""The evolution strategy of section 5.2: operators, self-adaptation, runs, the CLI.

Seeds are fixed, so every check is deterministic; the tolerances are still
chosen (and justified next to each assertion) so that a correct operator passes
for practically any seed and a wrong one fails.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from penalopt.optimizers import OPTIMIZERS
from penalopt.optimizers.base import Problem, Termination
from penalopt.optimizers.evolution import (
    Evolution,
    EvolutionOptions,
    learning_rates,
    mutate,
    recombine,
    select,
)

ROOT = Path(__file__).resolve().parents[1]
CENTRE = np.array([1.0, -2.0, 0.5, 3.0])
LOWER, UPPER = np.full(4, -5.0), np.full(4, 5.0)


def sphere(X: np.ndarray) -> np.ndarray:
    return ((X - CENTRE) ** 2).sum(axis=1)


def test_registered_with_the_paper_defaults():
    assert OPTIMIZERS["es"] is Evolution
    assert Evolution.population_at_once is True
    o = EvolutionOptions()
    assert (o.parents, o.offspring, o.rho, o.selection, o.sigma0) == (20, 200, 2, "comma", 0.1)
    assert learning_rates(10, o) == pytest.approx((1 / np.sqrt(20), 1 / np.sqrt(2 * np.sqrt(10))))
    assert learning_rates(10, EvolutionOptions(tau_global=0.3, tau_local=0.2)) == (0.3, 0.2)
    for name, field in EvolutionOptions.model_fields.items():
        assert field.description, name


def test_options_refuse_bad_values():
    from pydantic import ValidationError

    for bad in ({"parents": 30, "offspring": 20}, {"rho": 5, "parents": 4, "offspring": 10}, {"selection": "best"},
                {"sigma0": 0.0}, {"sigma_min": 0.0}, {"lambda": 3}):
        with pytest.raises(ValidationError):
            EvolutionOptions(**bad)


# -- recombination -----------------------------------------------------------------------
def test_discrete_recombination_takes_each_coordinate_from_a_parent():
    rng = np.random.default_rng(1)
    mu, n, lam, rho = 20, 6, 2000, 2
    # distinct values everywhere, so a coordinate's value tells which parent gave it
    z = rng.random((mu, n))
    sigma = rng.random((mu, n)) + 0.1
    child_z, child_sigma, mates, donor = recombine(z, sigma, lam, rho, rng, details=True)
    assert child_z.shape == (lam, n) and child_sigma.shape == (lam, n)
    # ρ distinct parents per child
    assert np.all(mates[:, 0] != mates[:, 1])
    # every coordinate equals that coordinate of one of the child's own parents
    own = z[mates]  # (λ, ρ, n): the child's parents
    assert np.all((child_z[:, None, :] == own).any(axis=1))
    assert np.array_equal(child_z, z[donor, np.arange(n)])
    assert np.all((donor == mates[:, [0]]) | (donor == mates[:, [1]]))
    # each of the two parents gives about half the coordinates:
    # binomial(12000, 0.5), sd ≈ 55; 5 sd ≈ 274 (2.3 % of 12000)
    from_first = np.count_nonzero(donor == mates[:, [0]])
    assert abs(from_first - lam * n / 2) < 5 * np.sqrt(lam * n * 0.25)
    # parents are drawn uniformly: each appears in about ρ·λ/μ = 200 children;
    # binomial(2000, 0.1), sd ≈ 13.4; 5 sd ≈ 67
    counts = np.bincount(mates.ravel(), minlength=mu)
    assert np.all(np.abs(counts - rho * lam / mu) < 5 * np.sqrt(lam * 0.1 * 0.9))
    # intermediate recombination of the step sizes: the mean of the parents' σ
    np.testing.assert_allclose(child_sigma, sigma[mates].mean(axis=1), rtol=0, atol=0)


def test_recombination_with_rho_one_is_cloning():
    rng = np.random.default_rng(2)
    z, sigma = rng.random((5, 3)), rng.random((5, 3))
    child_z, child_sigma, mates, _ = recombine(z, sigma, 50, 1, rng, details=True)
    assert np.array_equal(child_z, z[mates[:, 0]]) and np.array_equal(child_sigma, sigma[mates[:, 0]])


# -- mutation ----------------------------------------------------------------------------
def test_mutation_is_log_normal_on_sigma_and_gaussian_on_z():
    rng = np.random.default_rng(3)
    n_rows, n = 20_000, 4
    tau_g, tau_l = 0.3, 0.4
    z = np.zeros((n_rows, n))
    sigma = np.full((n_rows, n), 0.05)
    new_z, new_sigma = mutate(z, sigma, tau_g, tau_l, 1e-12, rng)
    log_ratio = np.log(new_sigma / 0.05)
    # log σ'/σ ~ N(0, τ'² + τ²) = N(0, 0.25); the mean of 80000 values has sd ≈ 0.0018 (5 sd ≈ 0.009),
    # the variance of 80000 normal values a relative sd of sqrt(2/80000) ≈ 0.5 % (5 sd: 2.5 %)
    assert abs(log_ratio.mean()) < 5 * 0.5 / np.sqrt(log_ratio.size)
    assert log_ratio.var() == pytest.approx(tau_g**2 + tau_l**2, rel=5 * np.sqrt(2 / log_ratio.size))
    # the shared factor: the coordinates of one row are correlated with coefficient τ'²/(τ'²+τ²) = 0.36
    # (sd of the estimate ≈ (1−0.36²)/sqrt(20000) ≈ 0.006; tolerance 0.04 ≈ 6 sd)
    assert np.corrcoef(log_ratio[:, 0], log_ratio[:, 1])[0, 1] == pytest.approx(tau_g**2 / (tau_g**2 + tau_l**2), abs=0.04)
    # z steps are N(0, σ'²): normalised by the new σ they are standard normal
    u = new_z / new_sigma
    assert abs(u.mean()) < 5 / np.sqrt(u.size) and u.var() == pytest.approx(1.0, rel=5 * np.sqrt(2 / u.size))


def test_sigma_floor():
    rng = np.random.default_rng(4)
    _, s = mutate(np.zeros((1000, 3)), np.full((1000, 3), 1e-6), 2.0, 2.0, 1e-5, rng)
    assert s.min() == 1e-5  # large learning rates push many σ below the floor; all are held at it


# -- selection ---------------------------------------------------------------------------
def test_comma_and_plus_selection():
    pz = np.arange(3.0)[:, None]
    ps = np.ones((3, 1))
    pc = np.array([0.0, 1.0, 2.0])  # parents better than any child
    cz = 10 + np.arange(5.0)[:, None]
    cs = 2 * np.ones((5, 1))
    cc = np.array([9.0, 5.0, 7.0, 6.0, 8.0])
    z, s, c = select(pz, ps, pc, cz, cs, cc, 3, "comma")
    # comma: parents die whatever their cost; the best 3 children, best first
    assert c.tolist() == [5.0, 6.0, 7.0] and z[:, 0].tolist() == [11.0, 13.0, 12.0] and np.all(s == 2)
    z, s, c = select(pz, ps, pc, cz, cs, cc, 3, "plus")
    # plus: the best 3 of parents and children together: here the parents
    assert c.tolist() == [0.0, 1.0, 2.0] and z[:, 0].tolist() == [0.0, 1.0, 2.0] and np.all(s == 1)
    z, s, c = select(pz, ps, np.array([0.0, 6.5, 100.0]), cz, cs, cc, 3, "plus")
    assert c.tolist() == [0.0, 5.0, 6.0]


def _parent_best_history(selection: str, seed: int) -> list[float]:
    """Best cost of each generation's parents, on a sphere, by re-running with growing budgets (runs are deterministic)."""
    costs = []
    for g in range(1, 16):
        p = Problem(sphere, LOWER, UPPER, np.zeros(4), Termination(max_generations=g))
        out = Evolution(EvolutionOptions(selection=selection, parents=5, offspring=10)).run(p, np.random.default_rng(seed))
        costs.append(out.extra["parents_best_cost"])
    return costs


def test_plus_selection_never_loses_its_best_and_comma_can():
    plus = _parent_best_history("plus", 5)
    assert all(b <= a for a, b in zip(plus, plus[1:]))  # elitist: monotone
    # With μ=5, λ=10 the comma strategy replaces its parents each generation, so the best
    # parent gets worse at least once in 15 generations (this is a fixed-seed fact, and a
    # property of comma selection: 4 to 8 of the 14 steps lose ground on seeds 0-9).
    comma = _parent_best_history("comma", 5)
    assert any(b > a for a, b in zip(comma, comma[1:]))


# -- self-adaptation ---------------------------------------------------------------------
def _sigma_history(cost, x0, sigma0, generations, seed):
    n = x0.size
    p = Problem(cost, np.zeros(n), np.ones(n), x0, Termination(max_generations=generations))
    out = Evolution(EvolutionOptions(sigma0=sigma0)).run(p, np.random.default_rng(seed))
    return np.array(out.extra["sigma_history"]), p


def test_sigma_grows_on_a_linear_slope():
    h, _ = _sigma_history(lambda X: -X.sum(axis=1), np.full(5, 0.5), 0.01, 20, 0)
    # On a slope the selected offspring are those that took long steps, so σ grows
    # geometrically (with these settings by ~×1.4 per generation: ×660 to ×4500 over 20
    # generations across seeds 0-4). A factor 10 is far from both that and from a flat σ.
    assert h[-1] > 10 * 0.01
    assert np.all(np.diff(np.log(h[5:])) > -0.5)  # and it keeps growing, apart from noise


def test_sigma_shrinks_on_a_sphere():
    h, p = _sigma_history(lambda X: ((X - 0.3) ** 2).sum(axis=1), np.full(5, 0.5), 0.1, 20, 0)
    # Near the optimum of a sphere short steps win, so σ shrinks with the distance
    # (×0.006 to ×0.012 over 20 generations across seeds 0-4); a factor 10 is safe.
    assert h[-1] < 0.1 * 0.1
    assert p.best_cost < 1e-3


# -- runs --------------------------------------------------------------------------------
def test_batches_and_no_clipping():
    batches = []

    def cost(X):
        batches.append(X.copy())
        return sphere(X)

    x0 = np.array([4.9, 4.9, -4.9, 0.0])  # near the bounds: offspring land outside
    p = Problem(cost, LOWER, UPPER, x0, Termination(max_generations=3))
    Evolution(EvolutionOptions(sigma0=0.2)).run(p, np.random.default_rng(0))
    assert [b.shape for b in batches] == [(200, 4)] * 3  # one batch of λ per generation
    allx = np.concatenate(batches)
    assert np.any(allx > UPPER) and np.any(allx < LOWER)  # outside points are evaluated as they are


def test_converges_on_a_sphere():
    p = Problem(sphere, LOWER, UPPER, np.zeros(4), Termination(max_generations=60))
    out = Evolution(EvolutionOptions()).run(p, np.random.default_rng(1))
    assert out.stop_reason == "max_generations" and p.n_evaluations == 60 * 200
    # Self-adaptation gives linear convergence: ~1e-15 after 60 generations on seeds 1-3;
    # 1e-8 in cost (1e-4 in x) leaves a wide margin.
    assert p.best_cost < 1e-8
    assert np.max(np.abs(p.best_x - CENTRE)) < 1e-4


def test_plus_selection_converges_too():
    p = Problem(sphere, LOWER, UPPER, np.zeros(4), Termination(max_generations=60))
    Evolution(EvolutionOptions(selection="plus")).run(p, np.random.default_rng(1))
    assert p.best_cost < 1e-8  # ~1e-13 observed on seeds 1-3


def test_converges_on_rosenbrock_2d():
    def rosen(X):
        return 100 * (X[:, 1] - X[:, 0] ** 2) ** 2 + (1 - X[:, 0]) ** 2

    p = Problem(rosen, np.array([-2.0, -2.0]), np.array([2.0, 2.0]), np.array([-1.5, 1.5]), Termination(max_generations=150))
    Evolution(EvolutionOptions()).run(p, np.random.default_rng(2))
    # the curved valley slows the ES, but 150 generations of 200 offspring reach (1, 1):
    # within 2e-4 to 2.4e-2 on seeds 0-9; 0.05 is safe and far from the start (2.5 away)
    assert np.max(np.abs(p.best_x - 1.0)) < 0.05


def test_same_seed_same_run_other_seed_other_run():
    def run(seed):
        hist = []
        p = Problem(sphere, LOWER, UPPER, np.zeros(4), Termination(max_generations=10),
                    on_iteration=lambda rec: hist.append((rec.iteration, rec.evaluations, rec.best_cost)))
        Evolution(EvolutionOptions(parents=5, offspring=30)).run(p, np.random.default_rng(seed))
        return p.best_x, p.best_cost, hist

    x1, c1, h1 = run(21)
    x2, c2, h2 = run(21)
    x3, _, h3 = run(22)
    assert np.array_equal(x1, x2) and c1 == c2 and h1 == h2
    assert not np.array_equal(x1, x3) and h1 != h3


def test_budget_is_not_overrun():
    batches = []

    def cost(X):
        batches.append(X.shape[0])
        return sphere(X)

    p = Problem(cost, LOWER, UPPER, np.zeros(4), Termination(max_evaluations=450))
    out = Evolution(EvolutionOptions()).run(p, np.random.default_rng(0))
    assert batches == [200, 200, 50] and p.n_evaluations == 450 and out.stop_reason == "max_evaluations"


# -- end to end --------------------------------------------------------------------------
def test_cli_run_on_the_ejector(tmp_path):
    from penalopt_cli.app import app

    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["run", str(ROOT / "configs" / "ejector-velocity-es.yaml"),
                                      "--set", "optimizer.max_generations=5", "--set", "optimizer.parents=4",
                                      "--set", "optimizer.offspring=20", "--set", "optimizer.stall_generations=null",
                                      "--out", str(out), "-q"])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["optimizer"] == "es" and summary["status"] == "completed"
    assert summary["best"]["feasible"] is True
    assert summary["n_evaluations"] == 5 * 20 and summary["n_iterations"] == 5
    with open(out / "evaluations.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 5 * 20
    assert all(sum(r["iteration"] == str(i) for r in rows) == 20 for i in range(1, 6))
