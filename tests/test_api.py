"""The Python API: penalopt.minimize / penalopt.evaluate, and `penalopt mechanisms`."""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import penalopt
from penalopt.errors import ConfigError
from penalopt.mechanisms import LoopMechanism, Objective, Parameter
from penalopt_cli.app import app

from conftest import CONFIGS, REPO

EJECTOR = CONFIGS / "ejector-torque.yaml"


class Lever(LoopMechanism):
    """A lever of length a whose tip must reach heights u ∈ [0, 0.5]: a·sin v = u.

    The loop closes for a ≥ 0.5 only; minimising a + b over a ∈ [0.1, 2], b ∈ [0, 1]
    has the exact optimum a = 0.5, b = 0, sitting on the assembly border.
    """

    name = "lever"
    parameters = (Parameter("a", "m", "lever length"), Parameter("b", "m", "an extra length"))
    objectives = {"length": Objective("length", "min", "m", "a + b")}
    n_dependent = 1

    def inputs(self):
        return np.linspace(0.0, 0.5, 11)

    def initial_guess(self, p):
        return np.zeros((p.shape[0], 1))

    def residual(self, p, u, v):
        return p[:, :1] * np.sin(v) - u

    def objective_value(self, name, p, closure):
        return p[:, 0] + p[:, 1]


LEVER = dict(mechanism=Lever, bounds={"a": (0.1, 2.0), "b": (0.0, 1.0)}, G={"a": 1.0, "b": 0.5})


def test_minimize_from_a_file_equals_the_cli_run_and_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a write to the default results/ would land here
    result = penalopt.minimize(str(EJECTOR))
    assert not any(tmp_path.iterdir()), "minimize without out= wrote files"
    assert result.folder is None
    res = CliRunner().invoke(app, ["run", str(EJECTOR), "--out", str(tmp_path / "cli"), "-q"])
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "cli" / "summary.json").read_text())
    # the same computation: identical best design, value and counts (not merely close)
    assert result.x == summary["best"]["design"]
    assert result.fun == summary["best"]["value"] and result.raw_value == summary["best"]["raw_value"]
    assert result.n_evaluations == summary["n_evaluations"] and result.outcomes == summary["outcomes"]
    assert result.evaluations_to_best == summary["evaluations_to_best"] and result.stop_reason == summary["stop_reason"]
    # the in-memory journal holds exactly the rows of the CLI's evaluations.csv
    on_disk = pd.read_csv(tmp_path / "cli" / "evaluations.csv", keep_default_na=False, na_values=[""])
    mem = result.evaluations
    assert list(mem.columns) == list(on_disk.columns)
    pd.testing.assert_frame_equal(mem.drop(columns="reason"), on_disk.drop(columns="reason"), check_dtype=False)
    assert mem["reason"].tolist() == on_disk["reason"].fillna("").tolist()
    hist = pd.read_csv(tmp_path / "cli" / "history.csv")
    np.testing.assert_array_equal(result.history["evaluations"], hist["evaluations"])
    np.testing.assert_array_equal(result.history["best_value"], hist["best_value"])


def test_minimize_with_out_writes_a_run_folder(tmp_path):
    result = penalopt.minimize(str(EJECTOR), out=tmp_path / "run")
    assert result.folder == tmp_path / "run"
    assert {p.name for p in (tmp_path / "run").iterdir()} >= {"summary.json", "evaluations.csv", "history.csv", "study.yaml"}
    assert len(result.evaluations) == result.n_evaluations  # read back from the folder


def test_minimize_from_a_mapping_and_overrides():
    import yaml

    data = yaml.safe_load(EJECTOR.read_text())
    a = penalopt.minimize(data, overrides=["optimizer.max_evaluations=120"])
    b = penalopt.minimize(str(EJECTOR), overrides=["optimizer.max_evaluations=120"])
    assert a.n_evaluations == b.n_evaluations == 120 and a.x == b.x and a.fun == b.fun


def test_minimize_a_mechanism_class_finds_the_optimum_on_the_border():
    result = penalopt.minimize(**LEVER, optimizer="simplex", max_evaluations=600)
    assert result.success
    # exact optimum a = 0.5, b = 0: the simplex ends within 1e-4 of it (its xatol and the
    # bisection tolerance are 1e-6 of the ranges; 1e-4 leaves room for the stall of the last restart)
    assert result.x["a"] == pytest.approx(0.5, abs=1e-4) and result.x["b"] == pytest.approx(0.0, abs=1e-4)
    assert result.fun == pytest.approx(0.5, abs=2e-4)
    # the border was met: some evaluations failed to close the loop, and were penalised, not lost
    assert result.outcomes.get("nr_not_converged", 0) > 0
    ev = result.evaluations
    infeasible = ev[~ev["feasible"]]
    assert (infeasible["value"] > infeasible["border_value"]).all()  # f(X) > f(B') past the border (eq. 24)


def test_evaluate_one_design_and_many():
    rec = penalopt.evaluate(**LEVER, design={"a": 0.3})
    assert rec["design"] == {"a": 0.3, "b": 0.5} and not rec["feasible"]
    assert rec["reason"].startswith("nr_not_converged@u=")
    # B' lies on the border a = 0.5 (to the bisection tolerance, 1e-6 of the range 1.9)
    assert rec["border"]["a"] == pytest.approx(0.5, abs=2e-6)
    # f(X) = f(B') + s·d, d the scaled distance from B' to X along [G, X] (slope 100)
    d = (0.5 - 0.3) / 1.9
    assert rec["value"] == pytest.approx(1.0 + 100 * d, rel=1e-5)
    frame = penalopt.evaluate(**LEVER, design=np.array([[1.0, 0.5], [0.6, 0.0]]))
    assert list(frame["feasible"]) == [True, True]
    np.testing.assert_allclose(frame["value"], [1.5, 0.6])


def test_api_errors_name_the_field():
    with pytest.raises(ConfigError, match="bounds"):
        penalopt.minimize(mechanism=Lever, G={"a": 1.0, "b": 0.5})
    with pytest.raises(ConfigError, match=r"penalty\.G"):
        penalopt.minimize(**{**LEVER, "G": {"a": 0.2, "b": 0.5}}, max_evaluations=10)  # G does not assemble
    with pytest.raises(ConfigError, match="unknown parameter"):
        penalopt.evaluate(**LEVER, design={"c": 1.0})
    with pytest.raises(ConfigError, match="unknown mechanism"):
        penalopt.minimize(mechanism="no-such-mechanism", bounds={}, G={})


def test_readme_python_example_runs():
    """The README's Python example, run as written (from the repository root)."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    m = re.search(r"<!-- api-example -->\s*```python\n(.*?)```", text, re.S)
    assert m, "the README has no marked Python API example"
    cwd = os.getcwd()
    os.chdir(REPO)
    try:
        namespace: dict = {}
        exec(compile(m.group(1), "README.md", "exec"), namespace)  # noqa: S102 - our own README
    finally:
        os.chdir(cwd)
    assert namespace["result"].success


def test_mechanisms_command_lists_every_mechanism():
    res = CliRunner().invoke(app, ["mechanisms", "--format", "json"])
    assert res.exit_code == 0, res.output
    entries = {e["name"]: e for e in json.loads(res.stdout)}
    assert {"ejector", "hunt"} <= set(entries)
    ej = entries["ejector"]
    assert [p["name"] for p in ej["parameters"]] == ["x", "z", "l"] and ej["parameters"][0]["unit"] == "cm"
    assert {o["name"] for o in ej["objectives"]} == {"max_torque", "final_velocity"}
    assert {t["name"] for t in ej["thresholds"]} >= {"jv", "ju"} and ej["protocol"] == "engine"
    assert "kernel" in {o["name"] for o in ej["options"]}
    text = CliRunner().invoke(app, ["mechanisms", "hunt"])
    assert text.exit_code == 0 and "LC [1/mm]" in text.stdout and "gdi (max, %)" in text.stdout
    bad = CliRunner().invoke(app, ["mechanisms", "nope"])
    assert bad.exit_code == 2 and "unknown mechanism" in bad.stderr


def test_readme_plugin_is_the_shipped_example():
    """The plug-in printed in the README is the example the tests run, to the character."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    m = re.search(r"<!-- plugin-example -->\s*```python\n(.*?)```", text, re.S)
    assert m, "the README has no marked plug-in example"
    src = (REPO / "examples" / "slider_crank" / "slider_crank.py").read_text(encoding="utf-8")
    assert src.endswith(m.group(1)) and m.group(1).startswith("import numpy as np")
    assert sum(1 for line in m.group(1).splitlines() if line.strip()) <= 42  # "a plug-in of about 40 lines"
