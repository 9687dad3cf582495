"""Constraint strategies (penalty.strategy) on hand-made points, and the checks of their settings.

A disc mechanism with a closed form stands in for a real one: the "loops" close
where r = |(x, y)| ≤ 1, the conditioning is c = 1 − r² (ε = 0.1, so designs with
r² > 0.9 are infeasible but still have an objective) and the objective is
f = x + y. Every value below is worked out by hand from those formulas.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from penalopt.mechanisms.base import AssemblySettings, Mechanism, MechanismResult, Objective, Parameter, Threshold
from penalopt.penalty import PenalisedObjective, PenaltySettings
from penalopt.strategies import violation
from penalopt_cli.app import app
from conftest import study_with

EPS = 0.1
LOWER, UPPER = np.array([-2.0, -2.0]), np.array([2.0, 2.0])


class Disc(Mechanism):
    name = "disc"
    description = "closes inside the unit disc"
    parameters = (Parameter("x", "m"), Parameter("y", "m"))
    objectives = {"sum": Objective("sum", "min", "m"), "neg": Objective("neg", "max", "m")}
    thresholds = (Threshold("c", "-", EPS),)

    def evaluate(self, designs, need_value=True):
        d = np.atleast_2d(designs)
        r2 = (d**2).sum(axis=1)
        closes = r2 <= 1.0
        c = np.where(closes, 1.0 - r2, np.nan)
        f = d.sum(axis=1) if self.objective.name == "sum" else -d.sum(axis=1)
        out = MechanismResult.empty(len(d))
        out.feasible = closes & (c >= self.eps["c"])
        out.raw_value = np.where(closes, f, np.nan)
        out.value = np.where(out.feasible, f, np.nan)
        out.reason = np.where(~closes, "nr_not_converged@disc", np.where(out.feasible, "", "det_jv_below_eps@disc"))
        out.conditioning = c
        return out


def objective(strategy, objective_name="sum", bound=5.0, slope=10.0, extension="linear"):
    mech = Disc(objective_name, AssemblySettings())
    settings = PenaltySettings(reference=np.zeros(2), slope=slope, strategy=strategy, bound=bound, extension=extension,
                               bisection_tol=1e-10)
    return PenalisedObjective(mech, LOWER, UPPER, settings)


FEASIBLE = [0.1, 0.2]  # r² = 0.05: c = 0.95 ≥ ε
THIN = [0.0, math.sqrt(0.95)]  # r² = 0.95: the loop closes, c = 0.05 < ε: v = (0.1 − 0.05)/0.1 = 0.5
OPEN = [1.5, 0.0]  # r = 1.5: no closure, v = 1
OUTSIDE = [2.5, 0.0]  # 0.5 past the upper bound of a range of 4: v = 0.125 (box) + 1 (no closure)
POINTS = np.array([FEASIBLE, THIN, OPEN, OUTSIDE])
V = np.array([0.0, 0.5, 1.0, 1.125])


def test_violation_by_hand():
    res = Disc("sum", AssemblySettings()).evaluate(POINTS)
    res.feasible = res.feasible & (POINTS <= UPPER).all(axis=1)
    assert violation(POINTS, res.feasible, res.conditioning, LOWER, UPPER, EPS) == pytest.approx(V, abs=1e-12)


@pytest.mark.parametrize("sense_name,sense", [("sum", 1.0), ("neg", -1.0)])
def test_each_strategy_value_on_hand_made_points(sense_name, sense):
    f = POINTS.sum(axis=1) * sense
    bound, slope = 5.0 * sense, 10.0
    death = objective("death", sense_name, bound=bound)(POINTS)
    static = objective("static", sense_name, bound=bound)(POINTS)
    deb = objective("deb", sense_name, bound=bound)(POINTS)
    for batch in (death, static, deb):
        assert batch.value[0] == pytest.approx(f[0]) and batch.feasible.tolist() == [True, False, False, False]
        assert (batch.model_calls == 1).all()  # no bisection
    assert death.value[1:].tolist() == [bound] * 3
    # static: the objective plus s·v where the loop closes, the bound plus s·v where it does not
    assert static.value[1:] == pytest.approx([f[1] + sense * slope * 0.5, bound + sense * slope * 1.0,
                                              bound + sense * slope * 1.125], abs=1e-12)
    # Deb: after every feasible design, ordered by violation alone
    assert deb.value[1:] == pytest.approx(bound + sense * V[1:], abs=1e-12)
    assert np.all(np.diff(deb.cost) > 0)  # feasible < thin < open < outside, whatever the objective
    # costs grow with the violation in every strategy but death (sense folded in)
    assert np.all(np.diff(static.cost[1:]) > 0)


def test_border_penalty_matches_the_border_point_by_hand():
    # G = (0, 0); X = THIN lies on the y axis: B' is where c = ε, r² = 0.9, i.e. (0, √0.9),
    # f(B') = √0.9, and d = (√0.95 − √0.9)/4 in bound ranges (scaled distance)
    batch = objective("border")(np.array([THIN]))
    d = (math.sqrt(0.95) - math.sqrt(0.9)) / 4.0
    assert batch.border[0] == pytest.approx([0.0, math.sqrt(0.9)], abs=1e-9)  # bisection_tol 1e-10 (scaled)
    assert batch.value[0] == pytest.approx(math.sqrt(0.9) + 10.0 * d, abs=1e-8)
    assert batch.model_calls[0] > 10  # the bisection ran


def test_death_without_a_bound_is_infinite_cost():
    batch = objective("death", "neg", bound=None)(POINTS)
    assert batch.cost[1:].tolist() == [math.inf] * 3 and batch.value[1] == -math.inf


def _validate(tmp_path, changes: dict) -> tuple[int, str]:
    res = CliRunner().invoke(app, ["validate", str(study_with(tmp_path, changes))])
    return res.exit_code, res.output


@pytest.mark.parametrize("changes,field,words", [
    ({"penalty.strategy": "static"}, "penalty.bound", "needs a bound"),
    ({"penalty.strategy": "deb", "penalty.bound": 10.0, "optimizer": {"name": "lbfgsb", "max_evaluations": 10}},
     "penalty.strategy", "rank-based"),
    ({"penalty.strategy": "death", "optimizer": {"name": "bfgs", "max_evaluations": 10}}, "penalty.bound", "+inf"),
    ({"penalty.strategy": "death", "penalty.reference_update": "best_feasible"}, "penalty.reference_update",
     "only the border"),
])
def test_strategy_settings_that_do_not_fit_get_one_line(tmp_path, changes, field, words):
    code, out = _validate(tmp_path, changes)
    assert code == 2 and len(out.strip().splitlines()) == 1, out
    assert f": {field}: " in out and words in out and "Traceback" not in out


def test_fitting_strategy_settings_pass(tmp_path):
    for changes in ({"penalty.strategy": "death"},  # the simplex is rank-based: +inf is fine
                    {"penalty.strategy": "deb", "penalty.bound": 10.0, "optimizer": {"name": "es", "max_generations": 2}},
                    {"penalty.strategy": "static", "penalty.bound": 10.0,
                     "optimizer": {"name": "lbfgsb", "max_evaluations": 10}}):
        code, out = _validate(tmp_path, changes)
        assert code == 0, out


NAME_FIELDS = ["mechanism.name", "mechanism.objective", "optimizer.name", "penalty.strategy", "penalty.extension",
               "penalty.reference_update"]


@pytest.mark.parametrize("field", NAME_FIELDS)
@pytest.mark.parametrize("value", [["a", "b"], {"a": 1}, 3])
def test_a_list_or_mapping_where_a_name_belongs_gets_one_line(tmp_path, field, value):
    code, out = _validate(tmp_path, {field: value})
    lines = out.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("penalopt: error: "), out
    assert f": {field}: " in lines[0] and "Traceback" not in out
