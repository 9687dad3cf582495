"""A budget of model calls (``optimizer.max_model_calls``): strategies compared at equal cost.

The border penalty spends model calls on its border searches; a death or banded penalty spends
one per design. ``max_model_calls`` stops a run after the generation in which the mechanism's
evaluations reach the budget, whatever the strategy, so that runs of different strategies can be
set side by side at the same cost (benchmarks/equal_cost.py, docs/strategies.md).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from penalopt.config import load_study
from penalopt.study import build_study, run_study

from conftest import REPO

CONFIG = REPO / "configs" / "rpr3.yaml"
COARSE = "mechanism.options.workspace={grid: {x: [-40, 40, 40], y: [-40, 40, 40], phi: [-20, 20, 20]}}"
CMA = "optimizer={name: cma, sigma0: 0.2, popsize: 8, restarts: 4, max_model_calls: %d}"


def budget_run(strategy: str, budget: int, seed: int = 3):
    study = build_study(load_study(CONFIG, [COARSE, f"seed={seed}", f"penalty.strategy={strategy}", CMA % budget]),
                        file=str(CONFIG))
    result = run_study(study, write=False)
    ev = result.evaluations
    calls = ev["model_calls"].to_numpy(np.int64)
    last = ev["iteration"].to_numpy() == ev["iteration"].max()
    return result, calls, last


@pytest.mark.parametrize("strategy", ["border", "death", "banded"])
def test_a_run_stops_in_the_generation_that_spends_its_model_calls(strategy):
    result, calls, last = budget_run(strategy, 120)
    assert result.summary["stop_reason"] == "max_model_calls"
    assert result.summary["model_calls"] == calls.sum() >= 120  # the journal's count is the summary's
    assert calls[~last].sum() < 120  # the generation before the last had not spent it: no stop too late
    assert last.sum() == 8  # one generation of λ = 8 past the point where the budget was still open
    if strategy == "border":
        # its border searches are paid out of the same budget: fewer designs for the same calls
        assert len(calls) < calls.sum()
        assert (calls > 1).any()
    else:
        assert (calls == 1).all() and len(calls) == 120  # one call per design; λ = 8 divides 120


def test_the_evaluation_cap_and_the_model_call_budget_end_a_run_at_whichever_comes_first():
    study = build_study(load_study(CONFIG, [COARSE, "seed=3", "penalty.strategy=border",
                                            "optimizer={name: cma, popsize: 8, max_evaluations: 16, "
                                            "max_model_calls: 100000}"]), file=str(CONFIG))
    result = run_study(study, write=False)
    assert result.summary["stop_reason"] == "max_evaluations" and result.summary["n_evaluations"] == 16


def test_a_budget_below_one_is_refused_naming_the_field(tmp_path):
    from typer.testing import CliRunner

    from penalopt_cli.app import app

    out = CliRunner().invoke(app, ["validate", str(CONFIG), "--set", "optimizer.max_model_calls=0"])
    assert out.exit_code == 2
    assert "optimizer.max_model_calls" in out.output and "≥ 1" in out.output


def test_the_equal_cost_benchmark_prints_its_table():
    """The benchmark end to end, one seed, two strategies, a coarse workspace (a few seconds)."""
    out = subprocess.run([sys.executable, str(REPO / "benchmarks" / "equal_cost.py"), "--seeds", "1", "--budget", "64",
                          "--checkpoints", "32", "--optimizers", "cma", "--strategies", "border,death", "--set", COARSE],
                         capture_output=True, text=True, timeout=600, cwd=REPO)
    assert out.returncode == 0, out.stderr
    rows = [line for line in out.stdout.splitlines() if line.startswith("| cma |")]
    assert [r.split("|")[2].strip() for r in rows] == ["border", "death"]
    assert "64 model calls per run" in out.stdout
