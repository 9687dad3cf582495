"""Stopping tests (optimizer.max_evaluations … max_wall_seconds, max_model_calls, alone and together) and the simplex's restarts.

The rules of Problem.end_iteration are checked on hand-made sequences of costs, where the
iteration that must stop is worked out by hand in the comment beside each case; then each
test is seen to stop the real optimisers and the study, with the reason in the summary.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from penalopt.config import load_study
from penalopt.optimizers import OPTIMIZERS
from penalopt.optimizers.base import Problem, Termination
from penalopt.optimizers.simplex import Simplex, SimplexOptions
from penalopt.study import build_study, run_study

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
LOWER, UPPER = np.zeros(3), np.ones(3)
X0 = np.full(3, 0.9)


def sphere(x):
    return np.sum((np.atleast_2d(x) - 0.3) ** 2, axis=1)


def drive(costs_per_iteration, termination: Termination, *, sense=1.0, clock=None, per_batch=2):
    """Feed one batch per iteration whose best cost is the given one; the iteration at which it stops."""
    seq = iter(costs_per_iteration)
    current = {"c": None}

    def cost(designs):
        return np.full(designs.shape[0], current["c"]) + np.arange(designs.shape[0])  # best of the batch = c

    kwargs = {"clock": clock} if clock is not None else {}
    p = Problem(cost, LOWER, UPPER, X0, termination, sense=sense, **kwargs)
    for c in seq:
        current["c"] = c
        p.evaluate(np.zeros((per_batch, 3)))
        if p.end_iteration():
            return p.iteration, p.stop_reason
    return None, None


# -- the rules, on hand-made sequences ----------------------------------------------------
def test_max_generations_and_max_evaluations():
    assert drive([5.0] * 10, Termination(max_generations=4)) == (4, "max_generations")
    assert drive([5.0] * 10, Termination(max_evaluations=7)) == (4, "max_evaluations")  # 2 per iteration: 8 ≥ 7 at 4
    assert drive([5.0] * 10, Termination(max_evaluations=8)) == (4, "max_evaluations")  # exactly 8 at 4
    assert drive([5.0] * 10, Termination(max_evaluations=9)) == (5, "max_evaluations")


def test_target_for_minimised_and_maximised_objectives():
    costs = [5.0, 3.0, 2.0, 1.0, 0.5]
    assert drive(costs, Termination(target=2.0)) == (3, "target")  # cost ≤ 2 first at iteration 3 (met with equality)
    assert drive(costs, Termination(target=1.5)) == (4, "target")
    assert drive(costs, Termination(target=0.1)) == (None, None)
    # a maximised value v is the cost −v: the target 2.0 (value) is met once the value reaches 2
    values = [0.5, 1.0, 1.99, 2.0, 3.0]
    assert drive([-v for v in values], Termination(target=2.0), sense=-1.0) == (4, "target")
    assert drive([-v for v in values], Termination(target=-1.0), sense=-1.0) == (1, "target")  # any value ≥ −1


def test_stall_counts_iterations_without_an_improvement_larger_than_stall_tol():
    # costs 10, 9, 8.95, 8.94, 8.93, 8.92: with tol 0.1 only 10 → 9 counts; the next four iterations
    # stall (each is within 0.1 of 9, the last counted best): stall 1, 2, 3 at iterations 3, 4, 5
    costs = [10.0, 9.0, 8.95, 8.94, 8.93, 8.92, 8.91]
    assert drive(costs, Termination(stall_generations=3, stall_tol=0.1)) == (5, "stall")
    # with tol 0 every strict decrease counts: no stall at all
    assert drive(costs, Termination(stall_generations=3)) == (None, None)
    # small gains add up: 10 → 9.95 → 9.90 stall (9.90 is not below 10 − 0.1), 9.85 is: the count restarts
    slow = [10.0, 9.95, 9.90, 9.85, 9.80, 9.75, 9.70]
    assert drive(slow, Termination(stall_generations=2, stall_tol=0.1)) == (3, "stall")
    assert drive(slow, Termination(stall_generations=3, stall_tol=0.1)) == (None, None)
    # no change at all: stall_generations = 1 stops at iteration 2 (iteration 1 always improves on +inf)
    assert drive([4.0] * 5, Termination(stall_generations=1)) == (2, "stall")


def test_max_wall_seconds_reads_the_run_clock():
    now = {"t": 100.0}

    def clock():
        return now["t"]

    def cost_seq():
        for _ in range(10):
            now["t"] += 0.3  # each iteration "takes" 0.3 s
            yield 1.0

    # elapsed after iteration k is 0.3 k: ≥ 1.0 first at k = 4
    assert drive(cost_seq(), Termination(max_wall_seconds=1.0), clock=clock) == (4, "max_wall_seconds")


def test_max_model_calls_reads_the_runs_count_of_model_calls():
    spent = {"n": 0}

    def cost_seq():
        for calls in (3, 1, 5, 2, 4, 6):  # the model calls each iteration spends (a border search: several)
            spent["n"] += calls
            yield 1.0

    seq = cost_seq()
    # spent after each iteration: 3, 4, 9, 11, 15: ≥ 10 first at iteration 4, ≥ 9 at 3, 100 never (21 in all)
    for budget, expected in ((10, (4, "max_model_calls")), (9, (3, "max_model_calls")), (100, (None, None))):
        spent["n"], seq = 0, cost_seq()
        p = Problem(lambda d: np.ones(d.shape[0]), LOWER, UPPER, X0, Termination(max_model_calls=budget),
                    model_calls=lambda: spent["n"])
        got = (None, None)
        for _ in seq:
            p.evaluate(np.zeros((2, 3)))
            if p.end_iteration():
                got = (p.iteration, p.stop_reason)
                break
        assert got == expected, budget
    # without a counter (an optimiser's own unit test) the budget cannot be read and never stops a run
    p = Problem(lambda d: np.ones(d.shape[0]), LOWER, UPPER, X0, Termination(max_model_calls=1))
    p.evaluate(np.zeros((2, 3)))
    assert not p.end_iteration()


def test_combinations_stop_at_the_first_test_met_and_name_it_in_a_fixed_order():
    costs = [5.0, 3.0, 2.0, 1.0, 0.5, 0.5, 0.5]
    assert drive(costs, Termination(max_generations=6, target=2.0)) == (3, "target")
    assert drive(costs, Termination(max_generations=2, target=2.0)) == (2, "max_generations")
    assert drive(costs, Termination(max_generations=6, stall_generations=2)) == (6, "max_generations")
    assert drive(costs, Termination(max_generations=7, stall_generations=2)) == (7, "max_generations")  # stall 2 at 7 too
    assert drive(costs, Termination(stall_generations=2, target=0.4)) == (7, "stall")
    # several met at one iteration: max_evaluations, max_generations, target, stall, wall, in that order
    assert drive(costs, Termination(max_evaluations=6, max_generations=3, target=2.0)) == (3, "max_evaluations")
    assert drive(costs, Termination(max_generations=3, target=2.0)) == (3, "max_generations")


# -- the real optimisers stop on each test ---------------------------------------------------
OPTS = {"simplex": {"restarts": 50, "xatol": 1e-12, "fatol": 1e-14}, "ga": {"population": 20},
        "es": {"parents": 4, "offspring": 20}}


def _run(name, termination, cost=sphere, seed=3):
    cls = OPTIMIZERS[name]
    batches = []

    def recorded(x):
        batches.append(x.shape[0])
        return cost(x)

    p = Problem(recorded, LOWER, UPPER, X0, termination)
    out = cls(cls.Options(**OPTS[name])).run(p, np.random.default_rng(seed))
    return p, out, batches


@pytest.mark.parametrize("name", sorted(OPTS))
def test_each_optimiser_stops_on_each_test(name):
    p, out, _ = _run(name, Termination(max_evaluations=137))
    assert p.n_evaluations == 137 and out.stop_reason == "max_evaluations"
    p, out, _ = _run(name, Termination(max_generations=9, max_evaluations=10**6))
    assert p.iteration == 9 and out.stop_reason == "max_generations"
    assert out.extra.get("generations", 9) == 9  # GA and ES count their generations in the outcome too
    p, out, _ = _run(name, Termination(target=1e-2, max_evaluations=10**5))
    assert out.stop_reason == "target" and p.best_cost <= 1e-2 < p.evaluate(p.x0[None, :])[0]
    p, out, _ = _run(name, Termination(stall_generations=5, stall_tol=1.0, max_evaluations=10**5))
    # gains below 1.0 never count (the sphere is below 1.0 everywhere in the box): stall after 1 + 5 iterations
    assert out.stop_reason == "stall" and p.iteration == 6


@pytest.mark.parametrize("name", sorted(OPTS))
def test_wall_time_limit_stops_each_optimiser(name):
    import time

    def slow(x):
        time.sleep(0.002)
        return sphere(x)

    p, out, _ = _run(name, Termination(max_wall_seconds=0.15), cost=slow)
    assert out.stop_reason == "max_wall_seconds"
    # stops at the end of the first iteration past the limit; an iteration here is ≤ a few ms
    assert 0.15 <= p.elapsed() < 0.15 + 0.5


def test_study_stop_reasons_reach_the_summary(tmp_path):
    cases = {"target": (["optimizer.target=0.3"], "target"),  # N·m; Table I optimum 0.173
             "stall": (["optimizer.stall_generations=3", "optimizer.stall_tol=1.0"], "stall"),
             "wall": (["optimizer.max_wall_seconds=0.3", "optimizer.max_generations=10000",
                       "optimizer.stall_generations=null"], "max_wall_seconds")}
    for key, (overrides, reason) in cases.items():
        spec = load_study(CONFIGS / "ejector-torque-es.yaml", ["optimizer.offspring=40", "optimizer.parents=6",
                                                                *overrides])
        result = run_study(build_study(spec, file="x"), tmp_path / key)
        assert result.summary["stop_reason"] == reason, key
    s = run_study(build_study(load_study(CONFIGS / "ejector-torque-es.yaml", ["optimizer.offspring=40",
                  "optimizer.parents=6", "optimizer.target=0.3"]), file="x"), tmp_path / "t2").summary
    assert s["best"]["value"] <= 0.3
    # stall with tol 1 N·m (more than any gain from G's 0.4 N·m): 1 + 3 generations
    s = __import__("json").loads((tmp_path / "stall" / "summary.json").read_text())
    assert s["n_iterations"] == 4


# -- the simplex's restarts -----------------------------------------------------------------
def _simplex(termination=None, cost=sphere, **options):
    designs = []

    def recorded(x):
        designs.append(x[0].copy())
        return cost(x)

    p = Problem(recorded, LOWER, UPPER, X0, termination or Termination(max_evaluations=20000))
    out = Simplex(SimplexOptions(**options)).run(p, np.random.default_rng(0))
    return p, out, np.array(designs)


def test_restart_builds_a_fresh_simplex_of_restart_step_around_the_best_point():
    p0, out0, d0 = _simplex(restarts=0, xatol=1e-3, fatol=1e-3)
    assert out0.restarts == 0 and out0.stop_reason == "converged"
    p1, out1, d1 = _simplex(restarts=1, restart_step=0.07, xatol=1e-3, fatol=1e-3)
    n0 = len(d0)
    np.testing.assert_array_equal(d1[:n0], d0)  # the first attempt is the same run
    best = d0[np.argmin(sphere(d0))]
    np.testing.assert_array_equal(d1[n0], best)  # the restart starts at the best point so far …
    # … with one vertex per axis at restart_step of each range (inward where the upper bound is near)
    np.testing.assert_allclose(d1[n0 + 1: n0 + 4] - best, 0.07 * np.eye(3), atol=1e-15)
    assert out1.restarts == 1 and p1.n_evaluations > n0


def rosenbrock(x):
    """Rosenbrock's valley on [-2, 2]³ mapped to the unit box: a loose simplex stops early along it."""
    x = 4.0 * np.atleast_2d(x) - 2.0
    return np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)


# each attempt stops early (xatol 0.02, fatol 1), so restarts keep gaining: 3 restarts before a gain < 1e-6
VALLEY = dict(xatol=0.02, fatol=1.0, restart_step=0.1)


def test_restarts_is_the_most_restarts_made():
    _, free, _ = _simplex(cost=rosenbrock, restarts=10, **VALLEY)
    assert free.restarts == 3  # what the valley allows with restart_tol 1e-6 (the regression check below)
    for restarts in (0, 1, 2):
        p, out, _ = _simplex(cost=rosenbrock, restarts=restarts, **VALLEY)
        assert out.restarts == restarts and out.stop_reason == "converged"
    # each restart allowed gains, up to the third, which found nothing better and ended the run
    costs = [_simplex(cost=rosenbrock, restarts=r, **VALLEY)[0].best_cost for r in (0, 1, 2, 3)]
    assert costs[0] > costs[1] > costs[2] == costs[3]


def test_a_restart_that_gains_less_than_restart_tol_ends_the_run():
    # the first restart is always made; the second only if the first gained more than restart_tol
    p, out, _ = _simplex(cost=rosenbrock, restarts=10, restart_tol=0.5, **VALLEY)
    assert out.restarts == 1 and out.stop_reason == "converged"
    # restart_tol is relative to max(1, |cost|): on 1e6 + the valley the same gains (~0.2) fall below 1e-6·1e6 = 1 …
    p, out, _ = _simplex(cost=lambda x: 1e6 + rosenbrock(x), restarts=10, restart_tol=1e-6, **VALLEY)
    assert out.restarts == 1
    # … and above 1e-9·1e6 = 1e-3
    p, out, _ = _simplex(cost=lambda x: 1e6 + rosenbrock(x), restarts=10, restart_tol=1e-9, **VALLEY)
    assert out.restarts > 1


def test_on_equal_costs_the_first_design_stays_the_best():
    p = Problem(lambda x: np.ones(len(x)), LOWER, UPPER, X0, Termination(max_generations=5))
    p.evaluate(np.array([[0.1, 0.1, 0.1], [0.2, 0.2, 0.2]]))
    p.evaluate(np.array([[0.3, 0.3, 0.3]]))
    assert p.best_evaluation == 0 and np.array_equal(p.best_x, [0.1, 0.1, 0.1])


def test_the_best_evaluation_is_counted_over_the_whole_run():
    p = Problem(lambda x: np.asarray(x)[:, 0], LOWER, UPPER, X0, Termination(max_generations=5))
    p.evaluate(np.array([[0.5, 0, 0], [0.6, 0, 0], [0.4, 0, 0]]))
    p.evaluate(np.array([[0.45, 0, 0], [0.1, 0, 0]]))  # evaluation 4 (from 0) is the best
    assert (p.best_evaluation, p.best_cost, p.n_evaluations) == (4, 0.1, 5)


def test_stall_counts_from_the_first_iteration_even_when_nothing_is_finite():
    # non-finite costs count as +inf: no improvement at iterations 1 and 2, stall 2 reached at iteration 2
    assert drive([np.nan, np.inf, np.nan, 1.0], Termination(stall_generations=2)) == (2, "stall")
    assert drive([np.nan, 1.0, 1.0, 1.0], Termination(stall_generations=2)) == (4, "stall")


def test_the_first_simplex_may_touch_the_upper_bound_and_steps_inward_past_it():
    # z0 + step = 1 exactly (0.75 + 0.25): the vertex sits on the bound; past it the step is taken inward
    sim = Simplex(SimplexOptions()).initial_simplex(np.array([0.75, 0.8, 0.5]), 0.25)
    np.testing.assert_array_equal(sim[1:] - sim[0], np.diag([0.25, -0.25, 0.25]))


def test_restart_tol_is_absolute_below_a_cost_of_one():
    # costs of the valley are below 1 (0.33 → 0.26 → …): the floor max(1, |cost|) makes restart_tol 0.1 an
    # absolute 0.1, larger than the first restart's gain (0.07), so the run ends after it
    p, out, _ = _simplex(cost=rosenbrock, restarts=10, restart_tol=0.1, **VALLEY)
    assert out.restarts == 1
