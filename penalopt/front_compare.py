"""Fronts of multi-objective runs side by side: hypervolume and distance to a reference front.

Every run's feasible front (front.csv) is measured by its hypervolume (summary.json, from
the reference point the run states) and by IGD and IGD+ (pareto.py) to one reference front:
a front.csv given by the user, or by default the non-dominated union of the compared runs'
fronts (so a run that found every point of it scores 0).

Distances are taken in normalised objective space: each objective as a cost (a maximised
objective negated), shifted by the reference front's best value and divided by its range
on the reference front, so that the reference front spans [0, 1] in every objective (as
pymoo's ``zero_to_one``); an objective constant on the reference front is only shifted.
Without this an objective in N·m and one in m/s would weigh by their units.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import ConfigError, OutputError
from .pareto import igd, igd_plus, non_dominated
from .runfolder import Run, as_number
from .schema import FRONT

FRONT_COLUMNS = ["front_size", "hypervolume", "igd", "igd_plus"]
UNION = "the non-dominated union of the compared runs' fronts"


@dataclass
class ReferenceFront:
    """The front the runs are measured against, in cost space, and its normalisation."""

    objectives: list[str]
    senses: np.ndarray  # +1 for a minimised objective, −1 for a maximised one
    costs: np.ndarray  # (k, m) non-dominated, every objective minimised
    source: str  # a file, or UNION

    def __post_init__(self):
        self.ideal = self.costs.min(axis=0)
        span = self.costs.max(axis=0) - self.ideal
        self.span = np.where(span > 0, span, 1.0)

    def normalise(self, costs: np.ndarray) -> np.ndarray:
        return (np.asarray(costs, dtype=float) - self.ideal) / self.span

    def distances(self, values: np.ndarray) -> tuple[float, float]:
        """(IGD, IGD+) of a front given by its objective values in their own senses; NaN for an empty one."""
        if len(values) == 0:
            return math.nan, math.nan
        a, r = self.normalise(values * self.senses), self.normalise(self.costs)
        return igd(a, r), igd_plus(a, r)


def _objectives(run: Run) -> tuple[tuple[str, str], ...]:
    return tuple((o["name"], o["sense"]) for o in run.objectives)


def objectives_differ(runs: Sequence[Run]) -> bool:
    """Whether the multi-objective runs among ``runs`` have other objectives (or senses): then no
    reference front serves them all."""
    return len({_objectives(r) for r in runs if r.multi}) > 1


def reference_front(runs: Sequence[Run], path: Path | None = None) -> ReferenceFront | None:
    """The reference front of the multi-objective runs: the file at ``path`` (a front.csv, or a run
    folder holding one), else the union of the runs' fronts. None where no multi-objective run is
    compared, or (without ``path``) where their objectives differ."""
    multi = [r for r in runs if r.multi]
    if path is not None and (not multi or objectives_differ(multi)):
        raise ConfigError("a reference front measures multi-objective runs of the same objectives; "
                          + ("none is compared" if not multi else "these have other objectives: compare them separately"),
                          field="--reference-front")
    if not multi or objectives_differ(multi):
        return None
    names = [n for n, _ in _objectives(multi[0])]
    senses = np.array([1.0 if s == "min" else -1.0 for _, s in _objectives(multi[0])])
    if path is not None:
        values, source = read_reference_front(Path(path), names), str(path)
    else:
        values, source = np.vstack([r.front()[1] for r in multi]), UNION
    costs = values * senses
    costs = costs[np.all(np.isfinite(costs), axis=1)]
    if not len(costs) and path is not None:
        raise OutputError(f"{path}: no design with finite values of {', '.join(names)}")
    if not len(costs):
        return None  # no compared run has a feasible design: nothing to measure by
    return ReferenceFront(names, senses, costs[non_dominated(costs)], source)


def read_reference_front(path: Path, objectives: list[str]) -> np.ndarray:
    """The objective values (own senses) of a CSV with one column per objective (front.csv's layout)."""
    if path.is_dir():
        path = path / FRONT
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except FileNotFoundError:
        raise OutputError(f"{path}: no such file (--reference-front names a front.csv or a run folder)") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise OutputError(f"{path}: not a readable CSV ({exc})") from None
    missing = [n for n in objectives if not rows or n not in rows[0]]
    if missing:
        raise OutputError(f"{path}: no column {', '.join(missing)} (a reference front needs one column per "
                          f"objective: {', '.join(objectives)})" if rows else f"{path}: no designs")
    try:
        return np.array([[float(r[n]) for n in objectives] for r in rows], dtype=float)
    except (TypeError, ValueError):
        raise OutputError(f"{path}: a value of {', '.join(objectives)} is not a number") from None


def front_record(run: Run, reference: ReferenceFront | None) -> dict[str, Any]:
    """FRONT_COLUMNS of a run: its front's size and hypervolume, and IGD and IGD+ to the reference front."""
    if not run.multi or reference is None:
        return dict.fromkeys(FRONT_COLUMNS, math.nan)
    _, values = run.front()
    front = run.summary.get("front") or {}
    d, d_plus = reference.distances(values)
    return {"front_size": len(values), "hypervolume": as_number(front.get("hypervolume")), "igd": d, "igd_plus": d_plus}


def reference_points_differ(runs: Sequence[Run]) -> bool:
    """Whether the runs' hypervolumes were measured from different reference points (then they do not compare)."""
    points = {tuple(sorted(((r.summary.get("front") or {}).get("reference_point") or {}).items()))
              for r in runs if r.multi}
    return len(points) > 1


def absent(runs: Sequence[Run], reference: ReferenceFront | None) -> list[str]:
    """Why multi-objective runs are compared without a reference front (nothing where they are not)."""
    if reference is not None or not any(r.multi for r in runs):
        return []
    why = "the runs have other objectives" if objectives_differ(runs) else "no run has a feasible front"
    return [f"no distance to a reference front: {why}"]


def notes(reference: ReferenceFront, runs: Sequence[Run]) -> list[str]:
    out = [f"IGD, IGD+: distance of each run's feasible front to the reference front, {reference.source} "
           f"({len(reference.costs)} designs), in normalised objective space: each objective as a cost, less the "
           "reference front's best and divided by its range there (every objective spans [0, 1] on it); "
           "lower is better, 0 where a run's front holds the whole reference front"]
    if reference_points_differ(runs):
        out.append("the runs' hypervolumes are measured from different reference points: they do not compare")
    return out
