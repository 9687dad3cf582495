"""The genetic algorithm of section 5.2: operators, a run on a cheap function, the CLI.

Statistical checks use fixed seeds, so they are deterministic; each tolerance is
still set wide enough (about 5 standard deviations) that a correct operator
would pass for practically any seed, and narrow enough to catch a wrong rate.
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
from penalopt.optimizers.genetic import (
    Genetic,
    GeneticOptions,
    decode,
    encode,
    gene_integers,
    mutate,
    next_generation,
    tournament,
    two_point_crossover,
)

ROOT = Path(__file__).resolve().parents[1]
CENTRE = np.array([1.0, -2.0, 0.5, 3.0])
LOWER, UPPER = np.full(4, -5.0), np.full(4, 5.0)


def sphere(X: np.ndarray) -> np.ndarray:
    return ((X - CENTRE) ** 2).sum(axis=1)


def sphere_problem(generations: int, history: list | None = None) -> Problem:
    hook = (lambda rec: history.append((rec.iteration, rec.evaluations, rec.best_cost))) if history is not None else None
    return Problem(sphere, LOWER, UPPER, np.zeros(4), Termination(max_generations=generations), on_iteration=hook)


def test_registered_with_the_paper_defaults():
    assert OPTIMIZERS["ga"] is Genetic
    assert Genetic.population_at_once is True
    o = GeneticOptions()
    assert (o.population, o.bits, o.p_tournament, o.p_crossover, o.p_mutation, o.elitism, o.include_start) == \
        (200, 32, 0.9, 1.0, 0.01, 0, True)
    for name, field in GeneticOptions.model_fields.items():
        assert field.description, name


# -- coding ------------------------------------------------------------------------------
def test_decoding_hits_both_bounds_exactly():
    # Awkward bounds (not exactly representable sums) so that only an exact rule passes.
    lower = np.array([0.1, -7.3, 1e-10, 5.0])
    upper = np.array([0.3, 2.9, 1.0, 50.0])
    bits = 32
    zeros = np.zeros((1, 4 * bits), dtype=np.uint8)
    ones = np.ones((1, 4 * bits), dtype=np.uint8)
    assert np.array_equal(decode(zeros, lower, upper, bits)[0], lower)
    assert np.array_equal(decode(ones, lower, upper, bits)[0], upper)
    # One gene at each end, the others in between
    mixed = np.concatenate([np.zeros(bits), np.ones(bits), np.zeros(bits), np.ones(bits)]).astype(np.uint8)[None]
    x = decode(mixed, lower, upper, bits)[0]
    assert x[0] == lower[0] and x[1] == upper[1] and x[2] == lower[2] and x[3] == upper[3]


def test_decoding_is_the_linear_grid_and_msb_first():
    bits = 4
    # gene 0 = 0b0001 = 1, gene 1 = 0b1000 = 8
    chrom = np.array([[0, 0, 0, 1, 1, 0, 0, 0]], dtype=np.uint8)
    assert gene_integers(chrom, 2, bits).tolist() == [[1, 8]]
    x = decode(chrom, np.array([0.0, 10.0]), np.array([15.0, 25.0]), bits)[0]
    np.testing.assert_allclose(x, [1.0, 18.0], rtol=0, atol=1e-12)  # lower + k/15·15


def test_encode_then_decode_is_within_half_a_grid_step():
    rng = np.random.default_rng(0)
    x = LOWER + rng.random((50, 4)) * (UPPER - LOWER)
    bits = 32
    back = decode(encode(x, LOWER, UPPER, bits), LOWER, UPPER, bits)
    step = (UPPER - LOWER) / (2**bits - 1)
    assert np.all(np.abs(back - x) <= 0.5 * step + 1e-15)


# -- selection ---------------------------------------------------------------------------
def test_tournament_keeps_the_better_with_probability_0_9():
    rng = np.random.default_rng(1)
    cost = rng.permutation(200).astype(float)  # distinct costs: "better" is always defined
    n = 20_000
    chosen, first, second = tournament(cost, n, 0.9, rng, details=True)
    assert np.all(first != second)  # two different individuals per tournament
    better = np.where(cost[first] < cost[second], first, second)
    rate = np.mean(chosen == better)
    # binomial: sd = sqrt(0.9·0.1/20000) ≈ 0.0021; 5 sd ≈ 0.011
    assert abs(rate - 0.9) < 5 * np.sqrt(0.9 * 0.1 / n)
    # every winner is one of its two contestants
    assert np.all((chosen == first) | (chosen == second))


def test_tournament_contestants_are_uniform():
    rng = np.random.default_rng(2)
    n_pop, n = 10, 50_000
    _, first, second = tournament(np.zeros(n_pop), n, 0.9, rng, details=True)
    counts = np.bincount(np.concatenate([first, second]), minlength=n_pop)
    expected = 2 * n / n_pop
    # each count is binomial(2n, 1/10): sd ≈ sqrt(1e5·0.1·0.9) ≈ 95; 5 sd ≈ 475 (≈ 5 % of 10 000)
    assert np.all(np.abs(counts - expected) < 5 * np.sqrt(2 * n * 0.1 * 0.9))


# -- crossover ---------------------------------------------------------------------------
def test_two_point_crossover_keeps_the_bits_at_every_locus():
    rng = np.random.default_rng(3)
    a = rng.integers(0, 2, size=(500, 96), dtype=np.uint8)
    b = rng.integers(0, 2, size=(500, 96), dtype=np.uint8)
    c1, c2 = two_point_crossover(a, b, rng, 1.0)
    # binary values: equal sums at a locus ⇔ equal multisets {c1, c2} = {a, b}
    assert np.array_equal(c1.astype(int) + c2, a.astype(int) + b)
    assert c1.dtype == a.dtype


def test_two_point_crossover_swaps_exactly_one_middle_segment():
    rng = np.random.default_rng(4)
    n, length = 2000, 64
    a = np.zeros((n, length), dtype=np.uint8)
    b = np.ones((n, length), dtype=np.uint8)
    c1, c2, lo, hi = two_point_crossover(a, b, rng, 1.0, details=True)
    # From all-0 and all-1 parents, child 1 must read 0…0 1…1 0…0 with three non-empty
    # pieces: exactly two changes along the chromosome, starting and ending with 0.
    changes = np.count_nonzero(np.diff(c1.astype(int), axis=1), axis=1)
    assert np.all(changes == 2)
    assert np.all(c1[:, 0] == 0) and np.all(c1[:, -1] == 0)
    assert np.array_equal(c2, 1 - c1)
    # the swapped piece is [lo, hi), with 1 ≤ lo < hi ≤ length − 1
    assert np.all((1 <= lo) & (lo < hi) & (hi <= length - 1))
    assert np.array_equal(c1.sum(axis=1), hi - lo)
    # both cut points spread over the whole chromosome (every position is used at least once in 2000 draws
    # of 63 positions; a missing position has probability < 63·(1 − 2/63)^2000 ≈ 1e-26)
    assert set(np.concatenate([lo, hi]).tolist()) == set(range(1, length))


def test_crossover_probability_zero_copies_the_parents():
    rng = np.random.default_rng(5)
    a = rng.integers(0, 2, size=(50, 40), dtype=np.uint8)
    b = rng.integers(0, 2, size=(50, 40), dtype=np.uint8)
    c1, c2 = two_point_crossover(a, b, rng, 0.0)
    assert np.array_equal(c1, a) and np.array_equal(c2, b)


def test_crossover_probability_is_respected():
    rng = np.random.default_rng(6)
    n = 10_000
    a = np.zeros((n, 20), dtype=np.uint8)
    b = np.ones((n, 20), dtype=np.uint8)
    c1, _ = two_point_crossover(a, b, rng, 0.6)
    rate = np.mean(c1.any(axis=1))  # a crossed pair always moves some 1s into child 1
    # binomial: sd = sqrt(0.6·0.4/10000) ≈ 0.0049; 5 sd ≈ 0.024
    assert abs(rate - 0.6) < 5 * np.sqrt(0.6 * 0.4 / n)


# -- mutation ----------------------------------------------------------------------------
def test_mutation_flips_one_bit_in_a_hundred():
    rng = np.random.default_rng(7)
    pop = rng.integers(0, 2, size=(200, 320), dtype=np.uint8)
    out = mutate(pop, 0.01, rng)
    assert out.dtype == pop.dtype and set(np.unique(out)) <= {0, 1}
    flips = np.count_nonzero(out != pop)
    n = pop.size
    # binomial(64000, 0.01): mean 640, sd ≈ 25.2; 5 sd ≈ 126
    assert abs(flips - 0.01 * n) < 5 * np.sqrt(n * 0.01 * 0.99)
    # flips are spread over loci: the first and second halves of the chromosome get similar counts
    half = pop.shape[1] // 2
    f1 = np.count_nonzero(out[:, :half] != pop[:, :half])
    f2 = flips - f1
    # each half: binomial(32000, 0.01), sd ≈ 17.8; the difference has sd ≈ 25.2; 5 sd ≈ 126
    assert abs(f1 - f2) < 5 * np.sqrt(n * 0.01 * 0.99)


def test_mutation_zero_and_one():
    rng = np.random.default_rng(8)
    pop = rng.integers(0, 2, size=(10, 30), dtype=np.uint8)
    assert np.array_equal(mutate(pop, 0.0, rng), pop)
    assert np.array_equal(mutate(pop, 1.0, rng), 1 - pop)


# -- a whole generation ------------------------------------------------------------------
def test_next_generation_is_parents_then_their_children():
    rng = np.random.default_rng(9)
    pop = rng.integers(0, 2, size=(20, 24), dtype=np.uint8)
    cost = rng.random(20)
    opts = GeneticOptions(population=20, p_mutation=0.0)
    new = next_generation(pop, cost, opts, rng)
    assert new.shape == pop.shape and new.dtype == pop.dtype
    rows = {r.tobytes() for r in pop}
    # the first half are tournament winners, copied as they were
    assert all(r.tobytes() in rows for r in new[:10])
    # the second half are children of consecutive pairs of the first half
    for k in range(5):
        pa, pb = new[2 * k], new[2 * k + 1]
        ca, cb = new[10 + 2 * k], new[10 + 2 * k + 1]
        assert np.array_equal(ca.astype(int) + cb, pa.astype(int) + pb)


def test_elitism_keeps_the_best_unmutated():
    rng = np.random.default_rng(10)
    pop = rng.integers(0, 2, size=(20, 24), dtype=np.uint8)
    cost = rng.random(20)
    opts = GeneticOptions(population=20, p_mutation=0.5, elitism=2)
    new = next_generation(pop, cost, opts, rng)
    best2 = np.argsort(cost)[:2]
    assert np.array_equal(new[-2:], pop[best2])


# -- runs --------------------------------------------------------------------------------
def test_start_point_is_the_first_individual():
    seen = []

    def cost(X):
        seen.append(X.copy())
        return sphere(X)

    x0 = np.array([0.3, -1.1, 2.2, 4.9])
    p = Problem(cost, LOWER, UPPER, x0, Termination(max_generations=1))
    Genetic(GeneticOptions(population=10)).run(p, np.random.default_rng(0))
    assert len(seen) == 1 and seen[0].shape == (10, 4)  # one batch: the whole population
    step = (UPPER - LOWER) / (2**32 - 1)
    assert np.all(np.abs(seen[0][0] - x0) <= step)


def test_converges_on_a_sphere():
    p = sphere_problem(100)
    out = Genetic(GeneticOptions()).run(p, np.random.default_rng(1))
    assert out.stop_reason == "max_generations"
    assert p.n_evaluations == 100 * 200 and p.iteration == 100
    # In 100 generations the binary GA gets every coordinate to within 0.003 to 0.13 of the
    # centre (seeds 0-9, range 10). The larger errors are Hamming cliffs: 3.0 is 0.1100110011…
    # of its range in binary and 3.125 is 0.1101, so a coordinate can sit one power-of-two
    # step (0.125) away, needing many bits flipped at once to move. 0.2 (2 % of the range)
    # admits that and still fails a GA that does not converge (the start is 3 away).
    assert np.max(np.abs(p.best_x - CENTRE)) < 0.2
    assert p.best_cost < 0.05  # ≤ 0.031 observed on seeds 0-9


def test_same_seed_same_run_other_seed_other_run():
    def run(seed):
        hist = []
        p = sphere_problem(15, hist)
        Genetic(GeneticOptions(population=40)).run(p, np.random.default_rng(seed))
        return p.best_x, p.best_cost, hist

    x1, c1, h1 = run(11)
    x2, c2, h2 = run(11)
    x3, c3, h3 = run(12)
    assert np.array_equal(x1, x2) and c1 == c2 and h1 == h2
    assert not np.array_equal(x1, x3)
    assert [h[2] for h in h1] != [h[2] for h in h3]


def test_budget_is_not_overrun():
    batches = []

    def cost(X):
        batches.append(X.shape[0])
        return sphere(X)

    p = Problem(cost, LOWER, UPPER, np.zeros(4), Termination(max_evaluations=250))
    out = Genetic(GeneticOptions(population=100)).run(p, np.random.default_rng(0))
    assert batches == [100, 100, 50]  # the last generation is cut to the budget
    assert p.n_evaluations == 250 and out.stop_reason == "max_evaluations"


def test_options_refuse_bad_values():
    from pydantic import ValidationError

    for bad in ({"p_mutation": 1.5}, {"population": 2}, {"bits": 0}, {"bits": 64}, {"elitism": -1}, {"unknown": 1}):
        with pytest.raises(ValidationError):
            GeneticOptions(**bad)


# -- end to end --------------------------------------------------------------------------
def test_cli_run_on_the_ejector(tmp_path):
    from penalopt_cli.app import app

    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["run", str(ROOT / "configs" / "ejector-torque-ga.yaml"),
                                      "--set", "optimizer.max_generations=5", "--set", "optimizer.population=20",
                                      "--set", "optimizer.stall_generations=null", "--out", str(out), "-q"])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["optimizer"] == "ga" and summary["status"] == "completed"
    assert summary["best"]["feasible"] is True
    assert summary["n_evaluations"] == 5 * 20 and summary["n_iterations"] == 5
    with open(out / "evaluations.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 5 * 20
    # one batch per generation: the iteration column counts 20 rows for each of 1..5
    assert sorted({r["iteration"] for r in rows}) == [str(i) for i in range(1, 6)]
    assert all(sum(r["iteration"] == str(i) for r in rows) == 20 for i in range(1, 6))


def test_polish_finishes_the_hamming_cliffs_within_its_budget():
    """polish: a simplex from the GA's best removes the binary coding's last error."""
    plain = sphere_problem(30)
    Genetic(GeneticOptions()).run(plain, np.random.default_rng(1))
    polished = sphere_problem(30)
    out = Genetic(GeneticOptions(polish=True, polish_evaluations=800)).run(polished, np.random.default_rng(1))
    assert out.stop_reason.startswith("max_generations+polish:")
    assert 30 * 200 < polished.n_evaluations <= 30 * 200 + 800  # the polish stays in its budget
    # the GA part is the same run (same seed), so the polish can only improve on it; a simplex on
    # a 4-d sphere from within 0.2 of the centre gets below 1e-8 in well under 800 evaluations
    assert polished.best_cost <= plain.best_cost
    assert polished.best_cost < 1e-8
