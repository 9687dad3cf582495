"""The parallel head-to-head's budget: every strategy is judged on the same number of model calls."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from conftest import REPO

sys.path.insert(0, str(REPO))
from benchmarks.parallel_head_to_head import CONFIG, one_run  # noqa: E402

COARSE = "mechanism.options.workspace={grid: {x: [-40, 40, 40], y: [-40, 40, 40], phi: [-20, 20, 20]}}"


@pytest.mark.parametrize("strategy", ["border", "death", "banded"])
def test_runs_stop_at_the_model_call_budget(strategy):
    """The counted evaluations spend at most the budget; the run went on past it only by its last batch
    (CMA-ES λ = 8), and a border run pays its searches out of the same budget."""
    r = one_run(Path(CONFIG), "cma", strategy, 3, 120, [60], [COARSE])
    assert r["model_calls"] <= 120
    assert r["spent"] >= 120  # stopped because the budget was spent, not before
    if strategy == "border":
        assert r["evaluations"] < r["model_calls"]  # its border searches are model calls too
        # one batch past it at most: λ = 8 designs, each 1 call + a search of ≤ 60 steps + a few fixed calls
        assert r["spent"] - r["model_calls"] <= 8 * 70
    else:
        assert r["evaluations"] == r["model_calls"] == 120  # one call per design, λ = 8 divides 120
    assert r["at"][60] <= r["best"]  # the best of a prefix is no better (GDI maximised)
