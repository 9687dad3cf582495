"""Several objectives at once, each extended past the assembly border.

A study with ``mechanism.objectives: [f_1, …, f_m]`` evaluates every objective
of each design. A design is feasible when it is feasible for every objective
(the ejector's final velocity adds its own test, the ball must not stall). An
infeasible design X gets one border search on [G, X] (the same search as a
single-objective study: penalty.py) and every objective is extended from the
border point B' with its own slope, worse in its own sense (eq. 24 per
objective):

    f_j(X) = f_j(B') + s_j·d   (minimised f_j)      f_j(X) = f_j(B') − s_j·d   (maximised f_j)

So a multi-objective optimiser sees finite, graded values everywhere, as a
single-objective one does.

The run keeps the feasible non-dominated designs seen so far (``Front``), and
measures them by their hypervolume from a reference point (``hypervolume_reference``
in the study, by default f(G)). For the rest of penalopt (progress, history,
stopping tests) a multi-objective run reports one number that grows as the front
improves: that hypervolume, as an objective ``hypervolume`` to maximise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .mechanisms.base import Mechanism, MechanismResult, Objective
from .optimizers.base import Problem
from .pareto import hypervolume
from .penalty import PenalisedObjective, PenaltySettings, _BIG
from .records import EvaluationBatch
from .atomic import atomic_write_text
from .journal import Journal
from .schema import FRONT, HISTORY_COLUMNS, fmt_cell, multi_evaluation_spec

HYPERVOLUME = Objective("hypervolume", "max", "", "hypervolume of the feasible non-dominated designs")


class ObjectiveSet:
    """One mechanism seen with several objectives: one instance per objective, one closure per batch.

    Looks like a Mechanism to the penalised objective (its ``objective`` is the front's
    hypervolume); ``evaluate`` asks every instance, and a design is feasible when it is
    for all. The objective vectors of the designs evaluated are kept (``values_of``) until
    ``forget``. Loop mechanisms share their continuation: the instances run the same
    solve on the same designs, so it is done once per batch.
    """

    objective = HYPERVOLUME

    def __init__(self, instances: list[Mechanism]):
        self.instances = instances
        self.objectives = [inst.objective for inst in instances]
        self._seen: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        if all(callable(getattr(inst, "solve", None)) for inst in instances):
            _share_solve(instances)

    def __getattr__(self, name: str) -> Any:  # parameters, units, reasons, margin, draw: the first instance's
        if name == "instances":
            raise AttributeError(name)
        return getattr(self.instances[0], name)

    def evaluate(self, designs: np.ndarray, need_value: bool = True, **extra) -> MechanismResult:
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        results = [inst.evaluate(designs, need_value=need_value, **extra) for inst in self.instances]
        first = results[0]
        feasible = np.logical_and.reduce([r.feasible for r in results])
        reason = first.reason.copy()
        fail_index = first.fail_index.copy()
        for r in results[1:]:  # the first objective's test that failed, else the next one's
            take = (reason == "") & ~r.feasible
            reason = np.where(take, r.reason, reason)
            fail_index = np.where(take, r.fail_index, fail_index)
        values = np.stack([r.value for r in results], axis=1)
        raw = np.stack([r.raw_value for r in results], axis=1)
        if need_value:
            for row, v, w in zip(designs, values, raw):
                self._seen[row.tobytes()] = (v, w)
        finite = np.all(np.isfinite(values), axis=1)
        # the penalised objective tests ``value``: NaN where any objective is missing (non_finite_value)
        value = np.where(finite, values[:, 0], np.nan)
        margin = np.where(feasible == first.feasible, first.margin, np.nan)  # a margin of the wrong sign is none
        return MechanismResult(feasible, value, raw[:, 0], reason, first.nr_iterations, first.conditioning,
                               margin, fail_index)

    def values_of(self, designs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(values, raw values) (n, m) of designs evaluated since ``forget``, NaN for the others,
        and which were found (a model fault leaves a design unrecorded)."""
        m = len(self.instances)
        none = (np.full(m, np.nan), np.full(m, np.nan))
        rows = np.atleast_2d(designs)
        pairs = [self._seen.get(row.tobytes()) for row in rows]
        found = np.array([p is not None for p in pairs], dtype=bool)
        pairs = [p if p is not None else none for p in pairs]
        return (np.array([p[0] for p in pairs]).reshape(-1, m), np.array([p[1] for p in pairs]).reshape(-1, m),
                found)

    def forget(self) -> None:
        self._seen.clear()


def _share_solve(instances: list[Mechanism]) -> None:
    """Give the instances one solve that remembers its last batch (same designs, same closure)."""
    solve = instances[0].solve
    last: dict[str, Any] = {}

    def shared(p: np.ndarray):
        key = (p.shape, p.tobytes())
        if last.get("key") != key:
            last["key"], last["closure"] = key, solve(p)
        return last["closure"]

    for inst in instances:
        inst.solve = shared


class MultiPenalisedObjective(PenalisedObjective):
    """The border penalty for every objective of an ObjectiveSet: one search of B', m extensions."""

    def __init__(self, mechanism: ObjectiveSet, lower: np.ndarray, upper: np.ndarray, settings: PenaltySettings,
                 slopes: np.ndarray):
        super().__init__(mechanism, lower, upper, settings)
        self.senses = np.array([1.0 if o.sense == "min" else -1.0 for o in mechanism.objectives])
        self.slopes = np.asarray(slopes, dtype=float)
        self._reference_values: np.ndarray | None = None

    def reference_values(self) -> np.ndarray:
        """f(G) for every objective (AssemblyError if G is not feasible)."""
        if self._reference_values is None:
            self.reference_value()  # AssemblyError where G is not feasible
            self.mechanism.forget()
            self.assess(self.reference[None, :])
            self._reference_values = self.mechanism.values_of(self.reference[None, :])[0][0]
        return self._reference_values

    def __call__(self, designs: np.ndarray) -> EvaluationBatch:
        f_g = self.reference_values()
        mech = self.mechanism
        mech.forget()
        x = np.array(np.atleast_2d(designs), dtype=float)
        n, dim = x.shape
        m = self.senses.size
        res = self.assess(x)
        values, raw, _ = mech.values_of(x)
        values = np.where(res.feasible[:, None], values, np.nan)
        border = np.full((n, dim), np.nan)
        border_value = np.full((n, m), np.nan)
        distance = np.zeros(n)
        calls = np.ones(n, dtype=np.int64)
        margin_calls = np.zeros(n, dtype=np.int64)
        bad = np.flatnonzero(~res.feasible)
        if bad.size:
            g = self.reference
            finite_x = np.where(np.isfinite(x[bad]), x[bad], g)  # a NaN coordinate is measured as if at G
            found = self.find_border(finite_x, float(f_g[0]), res.margin[bad], res.fail_index[bad])
            t, steps, cheap = found.lo, found.steps, found.margin_calls
            delta = finite_x - g
            b = np.clip(g + t[:, None] * delta, self.lower, self.upper)  # B', as the search computed it
            fb = np.tile(f_g, (bad.size, 1))
            moved = np.flatnonzero(t > 0)
            if moved.size:
                fb[moved], _, found = mech.values_of(b[moved])
                again = moved[~found]
                if again.size:  # B' not met with its values during the search: evaluated once more
                    ok = self.assess(b[again]).feasible
                    got = mech.values_of(b[again])
                    fb[again] = np.where((ok & got[2])[:, None], got[0], f_g)
                    t[again] = np.where(ok & got[2], t[again], 0.0)
                    b[again] = np.where((ok & got[2])[:, None], b[again], g)
                    steps[again] += 1
            d = (1.0 - t) * self.metric(delta)
            border[bad], border_value[bad], distance[bad] = b, fb, d
            values[bad] = np.clip(fb + self.senses * self.slopes * d[:, None], -_BIG, _BIG)
            calls[bad] += steps
            margin_calls[bad] = cheap
        return EvaluationBatch(designs=x, value=values, cost=self.senses * values, raw_value=raw,
                               feasible=res.feasible, reason=res.reason, border=border, border_value=border_value,
                               distance=distance, nr_iterations=res.nr_iterations, model_calls=calls,
                               margin_calls=margin_calls)


class Front:
    """The feasible non-dominated designs seen so far, in cost space (every objective minimised).

    A design joins if no member is at least as good in every objective (so a repeat does
    not join twice); the members it dominates leave. The order is the order of arrival.
    """

    def __init__(self, reference_cost: np.ndarray):
        self.reference_cost = np.asarray(reference_cost, dtype=float)
        m = self.reference_cost.size
        self.costs = np.zeros((0, m))
        self.designs: np.ndarray | None = None
        self.evaluations = np.zeros(0, dtype=np.int64)
        self.last_change = -1  # the evaluation that last changed the front
        self._hv: float | None = 0.0

    def add(self, designs: np.ndarray, costs: np.ndarray, feasible: np.ndarray, first: int) -> None:
        if self.designs is None:
            self.designs = np.zeros((0, designs.shape[1]))
        for i in np.flatnonzero(feasible & np.all(np.isfinite(costs), axis=1)):
            c = costs[i]
            if self.costs.shape[0] and np.any(np.all(self.costs <= c, axis=1)):
                continue
            keep = ~(np.all(c <= self.costs, axis=1) & np.any(c < self.costs, axis=1))
            self.costs = np.vstack([self.costs[keep], c])
            self.designs = np.vstack([self.designs[keep], designs[i]])
            self.evaluations = np.append(self.evaluations[keep], first + i)
            self.last_change = first + i
            self._hv = None

    def __len__(self) -> int:
        return self.costs.shape[0]

    @property
    def hypervolume(self) -> float:
        if self._hv is None:
            self._hv = hypervolume(self.costs, self.reference_cost)
        return self._hv


class FrontJournal(Journal):
    """The journal of a multi-objective run: one value column per objective, and the front.

    history.csv's ``best_value`` holds the front's hypervolume (what the run improves), and
    two more columns follow: ``hypervolume`` (the same number, by its name) and ``front_size``.
    """

    history_columns = HISTORY_COLUMNS + ["hypervolume", "front_size"]

    def __init__(self, folder: Path | None, names: list[str], objectives: list[str], reference_cost: np.ndarray, *,
                 resume: bool = False):
        self.front = Front(reference_cost)
        super().__init__(folder, names, resume=resume, spec=multi_evaluation_spec(names, objectives))

    def _track_best(self, batch: EvaluationBatch) -> None:
        self.front.add(batch.designs, batch.cost, batch.feasible, self.n)
        if len(self.front):
            self.best = {"design": {}, "value": self.front.hypervolume, "raw_value": self.front.hypervolume,
                         "feasible": True, "reason": "", "evaluation": self.front.last_change,
                         "iteration": self.iteration + 1, "front_size": len(self.front)}

    def _history_extra(self) -> list[str]:
        return [fmt_cell(self.front.hypervolume), str(len(self.front))]


class MultiProblem(Problem):
    """What a multi-objective optimiser sees: costs (n, m), every objective minimised.

    Its best cost is minus the hypervolume of the journal's front, so the shared stopping
    tests read it as they read a single objective: ``target`` is a hypervolume to reach,
    ``stall_generations`` counts generations that did not grow it (by ``stall_tol``).
    """

    def __init__(self, *args, front: Front, **kwargs):
        super().__init__(*args, **kwargs)
        self.front = front

    @property
    def n_objectives(self) -> int:
        return self.front.reference_cost.size

    def evaluate(self, designs: np.ndarray) -> np.ndarray:
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        costs = np.asarray(self._cost(designs), dtype=float).reshape(designs.shape[0], -1)
        self.n_evaluations += designs.shape[0]
        return np.where(np.isfinite(costs), costs, np.inf)

    def end_iteration(self) -> bool:
        if len(self.front):
            self.best_cost = -self.front.hypervolume
        return super().end_iteration()


    def objective_view(self, j: int, x0: np.ndarray, max_evaluations: int) -> Problem:
        """Objective j alone, as a single-objective Problem starting at x0 (a polish of one end of
        the front): its evaluations and iterations go through this problem, so they reach the
        journal, the front and the history, and this problem's stopping tests end it too."""
        return _ObjectiveView(self, j, x0, max_evaluations)


class _ObjectiveView(Problem):
    def __init__(self, outer: MultiProblem, j: int, x0: np.ndarray, max_evaluations: int):
        t = outer.termination
        budget = max_evaluations if t.max_evaluations is None else min(max_evaluations, outer.remaining_evaluations())
        super().__init__(lambda d: outer.evaluate(d)[:, j], outer.lower, outer.upper, x0,
                         type(t)(max_evaluations=budget))
        self.outer = outer

    def end_iteration(self) -> bool:
        done = super().end_iteration()
        if self.outer.end_iteration():
            self.stop_reason = self.outer.stop_reason
            return True
        return done


@dataclass
class MultiObjectiveSetup:
    """What a study with several objectives adds to a single-objective one."""

    objectives: list[Objective]
    objective: MultiPenalisedObjective
    reference_point: np.ndarray | None  # hypervolume reference (own senses); None: f(G)

    @property
    def names(self) -> list[str]:
        return [o.name for o in self.objectives]

    def reference_values(self) -> np.ndarray:
        return self.reference_point if self.reference_point is not None else self.objective.reference_values()

    def journal(self, folder: Path | None, names: list[str], *, resume: bool = False) -> FrontJournal:
        return FrontJournal(folder, names, self.names, self.objective.senses * self.reference_values(), resume=resume)

    def problem(self, *args, journal: FrontJournal, **kwargs) -> MultiProblem:
        return MultiProblem(*args, front=journal.front, **kwargs)

    def front_rows(self, journal: FrontJournal, parameter_names: list[str]) -> tuple[list[str], list[list[str]]]:
        """front.csv: the front's designs sorted by the first objective, with each objective in its own sense."""
        front = journal.front
        header = ["evaluation"] + list(parameter_names) + self.names
        if not len(front):
            return header, []
        values = front.costs * self.objective.senses
        order = np.lexsort(values.T[::-1])
        rows = [[str(int(front.evaluations[i]))] + [fmt_cell(float(v)) for v in front.designs[i]]
                + [fmt_cell(float(v)) for v in values[i]] for i in order]
        return header, rows

    def write_front(self, folder: Path, journal: FrontJournal, parameter_names: list[str]) -> None:
        header, rows = self.front_rows(journal, parameter_names)
        atomic_write_text(Path(folder) / FRONT, "".join(",".join(r) + "\n" for r in [header] + rows))

    def summary(self, journal: FrontJournal, parameter_names: list[str]) -> dict[str, Any]:
        """summary.json's multi-objective part: the objectives, the front's size, hypervolume and ends."""
        front = journal.front
        values = front.costs * self.objective.senses
        extremes = {}
        for j, o in enumerate(self.objectives):
            if len(front):  # the best in objective j, ties broken by the others in order
                keys = [front.costs[:, k] for k in range(len(self.objectives)) if k != j][::-1] + [front.costs[:, j]]
                i = int(np.lexsort(keys)[0])
                extremes[o.name] = {"design": dict(zip(parameter_names, front.designs[i].tolist())),
                                    "values": dict(zip(self.names, values[i].tolist())),
                                    "evaluation": int(front.evaluations[i])}
        return {
            "objectives": [{"name": o.name, "sense": o.sense, "unit": o.unit} for o in self.objectives],
            "front": {"size": len(front), "hypervolume": front.hypervolume if len(front) else 0.0,
                      "reference_point": dict(zip(self.names, self.reference_values().tolist())),
                      "reference_point_source": "hypervolume_reference" if self.reference_point is not None
                      else "f(G)", "extremes": extremes},
            "reference_values": dict(zip(self.names, self.objective.reference_values().tolist())),
        }


def build_multi(cls: type, names: list[str], settings, options, lower, upper, penalty: PenaltySettings,
                slope, reference_point: dict[str, float] | None) -> MultiObjectiveSetup:
    """The ObjectiveSet, its penalised objective and the hypervolume's reference for a study."""
    mechanisms = [cls(name, settings, options) for name in names]
    objective_set = ObjectiveSet(mechanisms)
    slopes = np.array([slope[n] if isinstance(slope, dict) else slope for n in names], dtype=float)
    objective = MultiPenalisedObjective(objective_set, lower, upper, penalty, slopes)
    ref = None if reference_point is None else np.array([float(reference_point[n]) for n in names])
    if ref is not None and not all(math.isfinite(v) for v in ref):
        raise ValueError("the hypervolume reference must be finite")
    return MultiObjectiveSetup(objective_set.objectives, objective, ref)
