"""Study files and the command line: every bad input gives one message, exit code 2, and no files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from conftest import CONFIGS, EJECTOR_G, EJECTOR_LOWER, EJECTOR_UPPER
from penalopt_cli.app import app
from test_ejector import independent_max_torque

runner = CliRunner()
SHIPPED = sorted(CONFIGS.glob("*.yaml"))


@pytest.fixture
def workdir(tmp_path, monkeypatch) -> Path:
    # a study's default output folder is relative to the working directory: keep it in tmp_path
    monkeypatch.chdir(tmp_path)
    return tmp_path


def base_study(tmp_path: Path, name: str = "ejector-torque.yaml") -> dict:
    data = yaml.safe_load((CONFIGS / name).read_text(encoding="utf-8"))
    data["output"] = str(tmp_path / "results")
    return data


def write(tmp_path: Path, data, name: str = "study.yaml") -> Path:
    path = tmp_path / name
    if isinstance(data, str):
        path.write_text(data, encoding="utf-8")
    else:
        path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True), encoding="utf-8")
    return path


def invoke(*args: str):
    return runner.invoke(app, [str(a) for a in args])


def assert_one_error(result, *fragments: str) -> str:
    """Exit code 2, nothing on stdout, one line on stderr holding every fragment."""
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith("penalopt: error: ")
    for frag in fragments:
        assert frag in line, (frag, line)
    assert "Traceback" not in result.output
    return line


def nothing_written(tmp_path: Path) -> None:
    assert not (tmp_path / "results").exists()
    assert not (tmp_path / "run").exists()


# -- bad study files -----------------------------------------------------------------------------
def _set(path: str, value):
    def edit(d):
        node = d
        keys = path.split(".")
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
        return d

    return edit


def _rename(path: str, new: str):
    def edit(d):
        node = d
        keys = path.split(".")
        for k in keys[:-1]:
            node = node[k]
        node[new] = node.pop(keys[-1])
        return d

    return edit


# (id, how to break the shipped ejector-torque study, fragments the one error line must hold)
BAD_STUDIES = [
    ("unknown-key", _rename("seed", "seeds"), ["seeds", "unknown key", "did you mean 'seed'"]),
    ("unknown-nested-key", _rename("penalty.slope", "slop"), ["penalty.slop", "did you mean 'slope'"]),
    ("unknown-mechanism", _set("mechanism.name", "ejecter"), ["mechanism.name", "'ejecter'", "did you mean 'ejector'", "hunt"]),
    ("unknown-objective", _set("mechanism.objective", "min_torque"), ["mechanism.objective", "max_torque, final_velocity"]),
    ("unknown-optimizer", _set("optimizer.name", "simplx"), ["optimizer.name", "did you mean 'simplex'"]),
    ("unknown-parameter", _rename("parameters.x", "w"), ["parameters.w", "unknown parameter", "x, z, l"]),
    ("lower-equals-upper", _set("parameters.x", {"lower": 10.0, "upper": 10.0, "unit": "cm"}),
     ["parameters.x", "lower (10.0) must be smaller than upper (10.0)"]),
    ("lower-above-upper", _set("parameters.z", {"lower": 20.0, "upper": 0.0, "unit": "cm"}),
     ["parameters.z", "must be smaller than upper"]),
    ("wrong-unit", _set("parameters.l", {"lower": 2.0, "upper": 20.0, "unit": "mm"}), ["parameters.l.unit", "'cm'"]),
    ("start-outside", _set("start.x", -20.0), ["start.x", "outside the bounds [-10.0, 10.0] cm"]),
    ("g-outside", _set("penalty.G.l", 20.5), ["penalty.G.l", "outside the bounds [2.0, 20.0] cm"]),
    ("g-missing-parameter", _set("penalty.G", {"x": -2.0, "z": 12.0}), ["penalty.G", "missing parameter(s) l"]),
    ("g-does-not-assemble", _set("penalty.G.l", 2.0), ["penalty.G", "not feasible", "Newton–Raphson did not converge"]),
    ("g-ill-conditioned", _set("penalty.G", {"x": 5.0, "z": 5.0, "l": 5.0}), ["penalty.G", "conditioning of J_v is below ε"]),
    ("negative-slope", _set("penalty.slope", -1.0), ["penalty.slope", "greater than or equal to 0"]),
    ("negative-eps", _set("penalty.eps.jv", -6e-3), ["penalty.eps.jv", "must be > 0"]),
    ("zero-eps", _set("penalty.eps.ju", 0.0), ["penalty.eps.ju", "must be > 0"]),
    ("unknown-eps", _rename("penalty.eps.jv", "jw"), ["penalty.eps.jw", "unknown threshold", "jv [m²], ju [m]"]),
    ("iter-max-zero", _set("penalty.iter_max", 0), ["penalty.iter_max"]),
    ("non-finite", _set("penalty.slope", float("inf")), ["penalty.slope", "finite"]),
    ("unknown-option", _set("mechanism.options", {"stroke_point": 11}), ["mechanism.options", "unknown option"]),
    ("bad-optimizer-option", _set("optimizer.restarts", -1), ["optimizer.restarts"]),
    ("missing-penalty", lambda d: {k: v for k, v in d.items() if k != "penalty"}, ["penalty", "is required"]),
    ("discontinuous-without-bound", _set("penalty.extension", "discontinuous"), ["penalty.bound"]),
]


@pytest.mark.parametrize("edit, fragments", [c[1:] for c in BAD_STUDIES], ids=[c[0] for c in BAD_STUDIES])
@pytest.mark.parametrize("command", ["run", "validate"])
def test_bad_study_gives_one_message_exit_2_and_writes_nothing(workdir, command, edit, fragments):
    path = write(workdir, edit(base_study(workdir)))
    args = [command, path] + (["--out", workdir / "run", "-q"] if command == "run" else [])
    assert_one_error(invoke(*args), str(path), *fragments)
    nothing_written(workdir)


RAW_BAD = [
    ("malformed", "name: [a\n  b: c\n", ["not valid YAML at line 2"]),
    ("a-list", "- a\n- b\n", ["must be a mapping of keys, not a list"]),
    ("a-scalar", "just words\n", ["must be a mapping of keys, not a str"]),
    ("empty", "", ["the file is empty"]),
    ("only-a-comment", "# nothing here\n", ["the file is empty"]),
    ("python-tag", "name: !!python/object/apply:os.system ['true']\n", ["not valid YAML"]),
]


@pytest.mark.parametrize("text, fragments", [c[1:] for c in RAW_BAD], ids=[c[0] for c in RAW_BAD])
def test_unreadable_study_files(workdir, text, fragments):
    path = write(workdir, text)
    assert_one_error(invoke("run", path, "--out", workdir / "run", "-q"), str(path), *fragments)
    nothing_written(workdir)


def test_duplicate_keys_are_refused(workdir):
    text = (CONFIGS / "ejector-torque.yaml").read_text(encoding="utf-8")
    text = text.replace("output: results", f"output: {workdir / 'results'}") + "seed: 3\n"
    path = write(workdir, text)
    assert_one_error(invoke("run", path, "--out", workdir / "run", "-q"), str(path), "duplicate key 'seed'", "line")
    # and within a nested mapping too
    text = text.replace("seed: 3\n", "").replace("  slope: 100.0", "  slope: 100.0\n  slope: 50.0")
    path = write(workdir, text)
    assert_one_error(invoke("validate", path), str(path), "duplicate key 'slope'")
    nothing_written(workdir)


def test_missing_study_file(workdir):
    missing = workdir / "nope.yaml"
    assert_one_error(invoke("run", missing, "--out", workdir / "run"), str(missing), "file not found")
    nothing_written(workdir)


# -- output folders ------------------------------------------------------------------------------
def test_output_below_a_regular_file_is_refused(workdir):
    # permission bits do not stop root, a file in the way of the path stops everybody
    blocker = workdir / "afile"
    blocker.write_text("keep me\n")
    path = write(workdir, base_study(workdir))
    assert_one_error(invoke("run", path, "--out", blocker / "sub" / "run", "-q"), str(blocker), "not a folder")
    assert blocker.read_text() == "keep me\n"
    nothing_written(workdir)
    # the same through the study's own output field
    data = base_study(workdir)
    data["output"] = str(blocker / "out")
    path = write(workdir, data)
    assert_one_error(invoke("run", path, "-q"), str(blocker), "not a folder")
    assert_one_error(invoke("validate", path), str(blocker), "not a folder")


def test_a_folder_holding_a_run_is_not_overwritten(workdir):
    out = workdir / "taken"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    path = write(workdir, base_study(workdir))
    assert_one_error(invoke("run", path, "--out", out, "-q"), str(out), "--force")
    assert (out / "summary.json").read_text() == "{}"
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]


# -- overrides -----------------------------------------------------------------------------------
BAD_SETS = [
    ("no-equals", "penalty.slope", ["--set", "'penalty.slope'", "key.path=value"]),
    ("empty-key", "=3", ["--set", "empty key"]),
    ("empty-segment", "penalty..slope=3", ["--set", "empty key"]),
    ("bad-yaml-value", "penalty.slope=[1", ["--set", "not valid YAML"]),
    ("wrong-type", "penalty.slope=abc", ["penalty.slope", "valid number", "'abc'"]),
    ("negative", "penalty.slope=-5", ["penalty.slope", "greater than or equal to 0"]),
    ("through-a-scalar", "seed.x=3", ["seed.x", "seed is not a mapping"]),
    ("unknown-key", "penalty.slop=3", ["penalty.slop", "did you mean 'slope'"]),
    ("unknown-optimizer", "optimizer.name=nelder", ["optimizer.name", "unknown optimizer"]),
]


@pytest.mark.parametrize("override, fragments", [c[1:] for c in BAD_SETS], ids=[c[0] for c in BAD_SETS])
def test_bad_set_override(workdir, override, fragments):
    path = write(workdir, base_study(workdir))
    assert_one_error(invoke("run", path, "--out", workdir / "run", "-q", "--set", override), *fragments)
    assert_one_error(invoke("validate", path, "--set", override), *fragments)
    nothing_written(workdir)


def test_bad_design_argument_to_evaluate(workdir):
    path = write(workdir, base_study(workdir))
    assert_one_error(invoke("evaluate", path, "--design", "w=3"), "--design", "x, z, l")
    assert_one_error(invoke("evaluate", path, "--design", "x=abc"), "--design", "'abc' is not a number")
    assert_one_error(invoke("evaluate", path, "--design", "x"), "--design")
    nothing_written(workdir)


def test_the_installed_command_reports_the_same_way(workdir):
    # the console script itself, not the in-process runner: exit status and stderr of a real process
    path = write(workdir, "- a\n")
    env = {**os.environ, "NUMBA_NUM_THREADS": "2"}
    proc = subprocess.run([sys.executable, "-m", "penalopt_cli.app", "validate", str(path)], capture_output=True,
                          text=True, cwd=workdir, env=env, timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.strip() == f"penalopt: error: {path}: a study file must be a mapping of keys, not a list"


# -- good input ----------------------------------------------------------------------------------
@pytest.mark.parametrize("config", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_validate_accepts_every_shipped_config(workdir, config):
    result = invoke("validate", config)
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith(f"{config}: ok (")
    assert "f(G) = " in result.stdout
    assert not (workdir / "results").exists()  # validate only checks that the output could be written


def evaluate_json(*args: str) -> dict:
    result = invoke("evaluate", *args)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_evaluate_at_g_is_the_objective_itself(workdir):
    path = write(workdir, base_study(workdir))
    rec = evaluate_json(path)  # no --design: every parameter takes G's value
    assert rec["design"] == dict(zip("xzl", EJECTOR_G.tolist()))
    assert rec["feasible"] is True and rec["reason"] is None
    assert rec["value"] == rec["raw_value"]
    mech_stroke = np.linspace(0.0, 0.2, 101)  # the shipped stroke_points: 101
    # the chord-construction oracle on the same grid: only the NR tolerance separates them
    assert rec["value"] == pytest.approx(independent_max_torque(EJECTOR_G, mech_stroke), rel=1e-8)
    assert rec["distance"] == 0.0 and rec["border"] is None
    assert rec["objective"] == {"name": "max_torque", "sense": "min", "unit": "N·m"}
    assert rec["units"] == {"x": "cm", "z": "cm", "l": "cm"}


def test_evaluate_a_design_that_does_not_assemble(workdir):
    path = write(workdir, base_study(workdir))
    rec = evaluate_json(path, "--design", "z=19", "--design", "l=2")
    assert rec["feasible"] is False
    assert rec["raw_value"] is None  # JSON null: no objective where the loop does not close
    assert rec["reason"] == "nr_not_converged@u=0.0000m"
    assert "Newton–Raphson" in rec["reason_text"]
    border = np.array([rec["border"][k] for k in "xzl"])
    d = np.linalg.norm((np.array([-2.0, 19.0, 2.0]) - border) / (EJECTOR_UPPER - EJECTOR_LOWER))
    assert rec["distance"] == pytest.approx(d, rel=1e-9)  # round-off of the same line
    assert rec["value"] == pytest.approx(rec["border_value"] + 100.0 * d, rel=1e-9)


def test_evaluate_a_design_that_assembles_but_pulls(workdir):
    path = write(workdir, base_study(workdir))
    rec = evaluate_json(path, "--design", "x=-2.84", "--design", "z=11.43", "--design", "l=7.79")
    assert rec["feasible"] is False and rec["reason"] == "ju_below_eps@u=0.0000m"
    assert rec["raw_value"] is not None and np.isfinite(rec["raw_value"])  # the loop closes: f exists
    assert rec["value"] > rec["border_value"]


def test_set_overrides_take_effect(workdir):
    path = write(workdir, base_study(workdir))
    design = ["--design", "x=5", "--design", "z=5", "--design", "l=5"]
    a = evaluate_json(path, *design)
    b = evaluate_json(path, *design, "--set", "penalty.slope=50")
    assert not a["feasible"]
    # the border is the model's, not the slope's; the extension changes by (100 − 50)·d
    assert b["border"] == a["border"] and b["border_value"] == a["border_value"]
    assert a["value"] - b["value"] == pytest.approx(50.0 * a["distance"], rel=1e-12)
    # the raw metric measures d in cm instead of bound ranges
    c = evaluate_json(path, *design, "--set", "penalty.distance=raw")
    border = np.array([c["border"][k] for k in "xzl"])
    assert c["distance"] == pytest.approx(np.linalg.norm(np.array([5.0, 5.0, 5.0]) - border), rel=1e-9)
    # an ε override moves the feasibility test itself: with ε_jv tiny this design's failure moves on
    d = evaluate_json(path, *design, "--set", "penalty.eps.jv=1e-6")
    assert d["reason"] != a["reason"]
