"""Shipped studies end to end through the command line: result files, Table I, determinism, Hunt."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from conftest import CONFIGS, EJECTOR_TORQUE_OPT, EJECTOR_VELOCITY_OPT, HUNT_G, HUNT_LOWER, HUNT_UPPER
from penalopt.mechanisms import AssemblySettings, HuntPlatform
from penalopt_cli.app import app
from test_ejector import CM, EPS, independent_final_speed, independent_max_torque, pushing_branch

runner = CliRunner()
# the single-objective ones (a multi-objective study, ejector-front, has its own tests: test_multiobjective)
EJECTOR_CONFIGS = sorted(p for p in CONFIGS.glob("ejector-*.yaml")
                         if "objective" in yaml.safe_load(p.read_text(encoding="utf-8"))["mechanism"])
UNITS = {"max_torque": "N·m", "final_velocity": "m/s", "gdi": "%"}


def run_cli(config: Path, out: Path, *extra: str) -> dict:
    result = runner.invoke(app, ["run", str(config), "--out", str(out), "-q", *extra])
    assert result.exit_code == 0, (result.output, result.exception)
    assert f"results: {out}" in result.stdout
    return json.loads((out / "summary.json").read_text(encoding="utf-8"))


def check_run_folder(config: Path, out: Path, summary: dict) -> tuple[pd.DataFrame, pd.DataFrame]:
    """What every run folder must hold, whatever the optimiser."""
    study = yaml.safe_load(config.read_text(encoding="utf-8"))
    names = list(study["parameters"])
    lower = np.array([study["parameters"][n]["lower"] for n in names])
    upper = np.array([study["parameters"][n]["upper"] for n in names])
    objective = study["mechanism"]["objective"]
    sense = summary["objective"]["sense"]
    assert summary["status"] == "completed"
    assert summary["objective"] == {"name": objective, "sense": sense, "unit": UNITS[objective]}
    units = {n: study["parameters"][n]["unit"] for n in names}
    assert summary["units"] == {**units, objective: UNITS[objective]}
    best = summary["best"]
    design = np.array([best["design"][n] for n in names])
    assert best["feasible"] is True and best["reason"] == ""
    assert np.all((design >= lower) & (design <= upper))
    assert best["value"] == best["raw_value"]
    assert summary["seed"] == study["seed"] and summary["settings"]["seed"] == study["seed"]
    assert {"penalopt", "numpy", "python"} <= set(summary["versions"])
    assert summary["wall_time_s"] > 0

    evals = pd.read_csv(out / "evaluations.csv", keep_default_na=False, na_values=[""],
                        dtype={"feasible": str, "reason": str})
    assert set(evals["feasible"]) <= {"true", "false"}  # written as JSON-style booleans
    hist = pd.read_csv(out / "history.csv")
    assert summary["n_evaluations"] == len(evals)
    assert list(evals["evaluation"]) == list(range(len(evals)))
    assert summary["outcomes"]["feasible"] == int((evals["feasible"] == "true").sum())
    assert sum(summary["outcomes"].values()) == len(evals)
    # the best record is one of the journal's rows, and the best of the feasible ones
    row = evals.iloc[best["evaluation"]]
    np.testing.assert_array_equal(row[names].to_numpy(float), design)
    assert row["value"] == best["value"]
    feasible = evals[evals["feasible"] == "true"]
    best_feasible = feasible["value"].min() if sense == "min" else feasible["value"].max()
    assert best["value"] == best_feasible
    # every infeasible row is worse than its border value (the extension of eq. 24)
    bad = evals[evals["feasible"] == "false"]
    worse = (bad["value"] - bad["border_value"]) * (1 if sense == "min" else -1)
    assert np.all(worse[bad["distance"] > 0] > 0)
    assert np.all(feasible["distance"] == 0.0)
    # the history holds the best so far: monotone, ending on the summary's best
    best_so_far = hist["best_value"].to_numpy()
    steps = np.diff(best_so_far) * (1 if sense == "min" else -1)
    assert np.all(steps <= 0)
    assert best_so_far[-1] == best["value"]
    assert np.all(np.diff(hist["evaluations"]) >= 0) and hist["evaluations"].iloc[-1] <= len(evals)
    assert (out / "study.yaml").exists()
    return evals, hist


@pytest.fixture(scope="module")
def ejector_runs(tmp_path_factory) -> dict[str, tuple[Path, dict]]:
    """Each shipped ejector study run once through the CLI (a few seconds each), shared by the tests."""
    root = tmp_path_factory.mktemp("ejector-runs")
    runs = {}
    for config in EJECTOR_CONFIGS:
        out = root / config.stem
        runs[config.stem] = (out, run_cli(config, out))
    return runs


@pytest.mark.parametrize("config", EJECTOR_CONFIGS, ids=[p.stem for p in EJECTOR_CONFIGS])
def test_shipped_ejector_study_end_to_end(ejector_runs, config):
    out, summary = ejector_runs[config.stem]
    check_run_folder(config, out, summary)
    assert summary["config_file"] == str(config)
    best = summary["best"]
    design = np.array([best["design"][n] for n in "xzl"])
    f_g = summary["reference"]["value"]
    if summary["objective"]["name"] == "max_torque":
        # the best value is what the independent oracle computes at the best design, on the same
        # 101-point stroke (only the NR tolerance, ~1e-10, separates them)
        assert best["value"] == pytest.approx(independent_max_torque(design, np.linspace(0, 0.2, 101)), rel=1e-8)
        assert best["value"] < f_g
    else:
        # against a time integration: the model's trapezoidal rule in u errs by ≲ 2e-4 (see test_ejector)
        assert best["value"] == pytest.approx(independent_final_speed(design), rel=2e-4)
        assert best["value"] > f_g


def test_run_writes_only_where_it_is_told(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run_cli(CONFIGS / "ejector-torque.yaml", tmp_path / "run", "--set", "optimizer.max_evaluations=30")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # nothing in ./results
    assert {"summary.json", "evaluations.csv", "history.csv", "study.yaml"} <= {p.name for p in (tmp_path / "run").iterdir()}


def min_abs_jv(design_cm: np.ndarray) -> float:
    _, jv, _ = pushing_branch(*(design_cm * CM), np.linspace(0, 0.2, 101))
    return float(np.min(np.abs(jv)))


@pytest.mark.parametrize("name, paper_value, paper_design, rel", [
    # Table I: 0.168 N·m at (−1.46, 7.04, 9.57) cm. We land at ≈ 0.1727 N·m (+2.8 %).
    ("ejector-torque", 0.168, EJECTOR_TORQUE_OPT, 0.04),
    # Table I: 5.03 m/s at (−3.08, 6.58, 8.21) cm. We land at ≈ 5.015 m/s (−0.3 %).
    ("ejector-velocity", 5.03, EJECTOR_VELOCITY_OPT, 0.01),
])
def test_simplex_reproduces_table_1(ejector_runs, name, paper_value, paper_design, rel):
    _, summary = ejector_runs[name]
    best = summary["best"]
    design = np.array([best["design"][n] for n in "xzl"])
    # Why not closer: both optima sit on the conditioning border |J_v| = ε_jv (the bound is
    # active, see below), and the paper does not give ε; ours (6e-3 m²) was read off Table I.
    # The border moves with ε, and so do the optimal design and value. The tolerances (4 % on
    # the torque, 1 % on the speed, 0.5 cm on each coordinate) bound what that leaves.
    assert best["value"] == pytest.approx(paper_value, rel=rel)
    np.testing.assert_allclose(design, paper_design, atol=0.5)
    assert min_abs_jv(design) == pytest.approx(EPS["jv"], rel=0.01)  # the ε border is where the optimum is
    # the paper used 1108 and 390 evaluations with its simplex; ours is in the same order of magnitude
    assert 100 <= summary["n_evaluations"] <= 4000


@pytest.mark.parametrize("name", ["ejector-torque", "ejector-torque-ga"])
def test_same_seed_gives_identical_journals(ejector_runs, tmp_path, name):
    first, _ = ejector_runs[name]
    config = CONFIGS / f"{name}.yaml"
    run_cli(config, tmp_path / "again")
    a = (first / "evaluations.csv").read_bytes()
    b = (tmp_path / "again" / "evaluations.csv").read_bytes()
    assert a == b and len(a) > 1000
    if name.endswith("-ga"):
        # a stochastic optimiser does read the seed: another seed, another journal
        summary = run_cli(config, tmp_path / "other", "--seed", "7")
        assert (tmp_path / "other" / "evaluations.csv").read_bytes() != a
        assert summary["seed"] == 7


def test_set_overrides_reach_the_run(tmp_path):
    config = CONFIGS / "ejector-torque.yaml"
    summary = run_cli(config, tmp_path / "run", "--set", "optimizer.max_evaluations=60", "--set", "penalty.slope=10")
    assert summary["n_evaluations"] == 60
    assert summary["stop_reason"] == "max_evaluations"
    assert summary["settings"]["penalty"]["slope"] == 10.0
    assert summary["settings"]["optimizer"]["max_evaluations"] == 60


def test_short_hunt_run_improves_on_g(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = CONFIGS / "hunt.yaml"
    out = tmp_path / "run"
    summary = run_cli(config, out, "--set", "optimizer.max_evaluations=200")
    evals, _ = check_run_folder(config, out, summary)
    assert summary["n_evaluations"] == 200 == len(evals)
    # f(G): 25.68 % under our reconstruction (the paper's 26.45 %, see test_hunt)
    assert summary["reference"]["value"] == pytest.approx(25.684516, abs=1e-6)
    np.testing.assert_array_equal(list(summary["reference"]["design"].values()), HUNT_G)
    best = summary["best"]
    # 200 simplex evaluations in 10 dimensions are far from the optimum (58.6 %) but must beat G
    # by a clear margin; a start-only run would leave best = f(G)
    assert best["value"] > summary["reference"]["value"] + 5.0
    design = np.array([best["design"][n] for n in summary["units"] if n != "gdi"])
    assert np.all((design >= HUNT_LOWER) & (design <= HUNT_UPPER))
    # the recorded GDI is what the numpy reference path computes for that design
    ref = HuntPlatform("gdi", AssemblySettings(eps={"det": 1e-3}), {"kernel": "numpy"}).evaluate(design[None, :])
    assert ref.feasible[0]
    assert best["value"] == pytest.approx(ref.value[0], abs=1e-9)  # compiled vs SVD, see test_hunt
