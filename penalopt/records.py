"""The record of evaluated designs, shared by the compute layer and the result files.

``EvaluationBatch`` is what the penalised objective returns for a batch of designs and
what the journal writes and reads back; ``BestSoFar`` is the one running best over
such batches (the optimiser's ``Problem`` reads the journal's where there is one).
This module imports nothing of penalopt: the penalty, the pool, the optimisers and
the journal all depend on it, and it on none of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class EvaluationBatch:
    """Records of a batch of evaluations (arrays over the batch)."""

    designs: np.ndarray  # (n, d)
    value: np.ndarray  # penalised value, in the objective's own sense and unit
    cost: np.ndarray  # what optimisers minimise: value for "min", −value for "max"
    raw_value: np.ndarray  # objective at X where the loops close, else NaN
    feasible: np.ndarray
    reason: np.ndarray  # "" where feasible
    border: np.ndarray  # (n, d) B', NaN where feasible or not searched
    border_value: np.ndarray  # f(B')
    distance: np.ndarray  # d(B', X); 0 where feasible
    nr_iterations: np.ndarray
    model_calls: np.ndarray  # mechanism evaluations spent on this record (1 + bisection steps)
    # margin-only evaluations (Mechanism.margin) spent by the border search on this record; not
    # model calls and not journalled (a journal read back has zeros here)
    margin_calls: np.ndarray | None = None

    def __post_init__(self):
        if self.margin_calls is None:
            self.margin_calls = np.zeros(len(self.designs), dtype=np.int64)

    def __len__(self) -> int:
        return self.designs.shape[0]

    def design_record(self, j: int, names: list[str], evaluation: int, iteration: int) -> dict[str, Any]:
        """Row ``j`` as summary.json's record of a design (``best``, ``best_feasible``)."""
        return {
            "design": dict(zip(names, self.designs[j].tolist())),
            "value": float(self.value[j]),
            "raw_value": float(self.raw_value[j]),
            "feasible": bool(self.feasible[j]),
            "reason": self.reason[j],
            "evaluation": evaluation,
            "iteration": iteration,
        }


class BestSoFar:
    """The lowest finite cost seen over a stream of batches, and where it was seen.

    A cost that is not finite never counts; a tie keeps the earlier design (the first
    of a batch, and an earlier batch over a later one).
    """

    def __init__(self):
        self.cost = math.inf
        self.design: np.ndarray | None = None
        self.evaluation = -1  # its index over the whole stream, -1 before any finite cost

    def offer(self, designs: np.ndarray, costs: np.ndarray, first: int) -> int | None:
        """Take the batch (rows ``first``, ``first + 1``, … of the stream); the row that became
        the best, or None if none beat it."""
        costs = np.where(np.isfinite(costs), costs, np.inf)
        j = int(np.argmin(costs))
        if not costs[j] < self.cost:
            return None
        self.cost = float(costs[j])
        self.design = np.array(designs[j], dtype=float)
        self.evaluation = first + j
        return j
