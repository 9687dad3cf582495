"""Reliability: resume refusals, Ctrl-C, malformed study files, models that fail.

The kill -9 and resume tests live in test_kill_resume.py.
"""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from penalopt.config import load_study
from penalopt.mechanisms.ejector import PlanarEjector
from penalopt.study import build_study, run_study
from penalopt_cli.app import app

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

PENALOPT = [sys.executable, "-c", "from penalopt_cli.app import main; main()"]


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not path.exists():
        if proc.poll() is not None or time.monotonic() - t0 > timeout:
            raise AssertionError(f"{path} never appeared: {proc.stderr.read().decode()[-2000:]}")
        time.sleep(0.02)


def test_resume_of_a_complete_run_is_refused(tmp_path):
    runner = CliRunner()
    out = tmp_path / "r"
    res = runner.invoke(app, ["run", str(CONFIGS / "ejector-torque.yaml"), "--out", str(out), "-q",
                              "--set", "optimizer.max_evaluations=30"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["run", "--resume", str(out)])
    assert res.exit_code == 2 and "already complete" in res.output


def test_resume_refuses_a_journal_of_another_study(tmp_path):
    """Replay checks the designs bit for bit: a journal from other settings is not mixed in."""
    runner = CliRunner()
    out = tmp_path / "r"
    res = runner.invoke(app, ["run", str(CONFIGS / "ejector-torque.yaml"), "--out", str(out), "-q",
                              "--set", "optimizer.max_evaluations=60"])
    assert res.exit_code == 0
    (out / "summary.json").unlink()  # pretend it died
    settings_copy = yaml.safe_load((out / "study.yaml").read_text())
    settings_copy["start"] = {"x": -2.5, "z": 12.0, "l": 12.0}  # another start: other designs asked for
    (out / "study.yaml").write_text(yaml.safe_dump(settings_copy))
    res = runner.invoke(app, ["run", "--resume", str(out)])
    assert res.exit_code == 2 and "cannot resume" in res.output


def test_ctrl_c_writes_an_interrupted_summary_and_exits_130(tmp_path):
    out = tmp_path / "r"
    long_ga = ["--set", "optimizer.max_generations=400", "--set", "optimizer.stall_generations=null"]
    proc = subprocess.Popen(PENALOPT + ["run", str(CONFIGS / "ejector-torque-ga.yaml"), "--out", str(out), "-q",
                                        *long_ga], cwd=tmp_path, stderr=subprocess.PIPE)
    _wait_for(out / "history.csv", proc)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the run finished before the interrupt arrived")
    assert proc.returncode == 130, err
    assert b"Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["best"]["feasible"] is True
    rows = sum(1 for _ in open(out / "evaluations.csv")) - 1
    assert summary["n_evaluations"] == rows


# -- malformed study files (property-based) ------------------------------------------------
BASE = yaml.safe_load((CONFIGS / "ejector-torque.yaml").read_text())


def _mutations():
    """Edits that each make a valid study invalid, whatever else it holds."""
    def delete(path):
        def f(d):
            node = d
            for k in path[:-1]:
                node = node[k]
            del node[path[-1]]
        return f

    def put(path, value):
        def f(d):
            node = d
            for k in path[:-1]:
                node = node.setdefault(k, {}) if isinstance(node, dict) else node
            node[path[-1]] = value
        return f

    required = [("name",), ("mechanism",), ("parameters",), ("penalty",), ("optimizer",), ("mechanism", "name"),
                ("mechanism", "objective"), ("penalty", "G"), ("parameters", "x"), ("penalty", "G", "l"),
                ("optimizer", "name"), ("parameters", "z", "lower")]
    bad_values = st.one_of(st.just(float("nan")), st.just(float("inf")), st.just(-float("inf")), st.just(1e308 * 10),
                           st.text(alphabet="abcxyz!?", min_size=1, max_size=6), st.lists(st.integers(), max_size=2))
    numeric = [("penalty", "slope"), ("parameters", "x", "lower"), ("parameters", "l", "upper"), ("penalty", "G", "x"),
               ("penalty", "eps", "jv"), ("penalty", "iter_max"), ("seed",)]
    return st.one_of(
        st.sampled_from(required).map(delete),
        st.tuples(st.sampled_from(numeric), bad_values).map(lambda t: put(*t)),
        st.tuples(st.sampled_from([(), ("mechanism",), ("penalty",), ("optimizer",), ("parameters", "x")]),
                  st.text(alphabet="qwjk_", min_size=3, max_size=8)).map(lambda t: put(t[0] + ("zz" + t[1],), 1)),
        st.sampled_from([
            put(("penalty", "slope"), -1.0), put(("penalty", "eps", "jv"), -1e-3), put(("penalty", "eps", "nope"), 1.0),
            put(("parameters", "x", "lower"), 50.0), put(("penalty", "G", "x"), 99.0), put(("start",), {"x": 1e6}),
            put(("mechanism", "name"), "no-such-mechanism"), put(("optimizer", "name"), "no-such-optimizer"),
            put(("mechanism", "objective"), "speed"), put(("penalty", "G", "l"), 2.0),  # G too short to assemble
            put(("penalty", "extension"), "discontinuous"), put(("workers",), 0), put(("optimizer", "restarts"), -2),
            put(("parameters", "x", "unit"), "mm"), put(("mechanism", "options", "stroke_points"), 1),
        ]),
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.integers(0, 2), mutation=_mutations(), junk=st.text(max_size=40))
def test_malformed_study_files_get_one_clear_line_and_exit_2(tmp_path, kind, mutation, junk):
    import copy

    case = tmp_path / f"case-{abs(hash((kind, junk))) % 10**8}"
    case.mkdir(exist_ok=True)
    study = case / "study.yaml"
    if kind == 0:
        data = copy.deepcopy(BASE)
        mutation(data)
        study.write_text(yaml.safe_dump(data, allow_unicode=True))
    elif kind == 1:  # text that is not a study: not YAML, a scalar, a list, or a mapping missing fields
        study.write_text(junk if junk.strip() else "[]")
    else:  # a valid study with a key written twice
        text = (CONFIGS / "ejector-torque.yaml").read_text()
        study.write_text(text + "\nseed: 2\n")
    out = case / "out"
    res = CliRunner().invoke(app, ["run", str(study), "--out", str(out), "-q"])
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("penalopt: error: "), res.output
    assert "Traceback" not in res.output
    assert str(study) in lines[0] or "--set" in lines[0]
    assert not out.exists()


# -- models that fail ---------------------------------------------------------------------
class FaultyEjector(PlanarEjector):
    """The ejector, except that it returns NaN where x > 1 cm and raises where z > 14 cm."""

    name = "faulty-ejector"

    def evaluate(self, designs, need_value=True):
        designs = np.atleast_2d(designs)
        if np.any(designs[:, 1] > 14.0):
            raise FloatingPointError("synthetic fault")
        res = super().evaluate(designs, need_value)
        nan = designs[:, 0] > 1.0
        res.value = np.where(nan, np.nan, res.value)
        res.raw_value = np.where(nan, np.nan, res.raw_value)
        return res


def test_a_model_that_raises_or_returns_nan_gives_a_finished_study(tmp_path):
    # loaded as a plug-in file, the route a user's own mechanism takes
    spec = load_study(CONFIGS / "ejector-torque-es.yaml", [
        "mechanism.name=FaultyEjector", f"mechanism.file={Path(__file__).resolve()}", "optimizer.max_generations=8", "optimizer.stall_generations=null",
        "optimizer.sigma0=0.3"])
    study = build_study(spec, file="faulty")
    result = run_study(study, tmp_path / "r")
    summary = result.summary
    assert summary["status"] == "completed"
    outcomes = summary["outcomes"]
    assert outcomes.get("non_finite_value", 0) > 0 and outcomes.get("model_error", 0) > 0
    with open(tmp_path / "r" / "evaluations.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == summary["n_evaluations"] == sum(outcomes.values())
    for row in rows:
        x, z = float(row["x"]), float(row["z"])
        assert row["value"] not in ("", "nan")  # the optimiser never saw a NaN
        np.testing.assert_(np.isfinite(float(row["value"])))
        in_bounds = -10.0 <= x <= 10.0 and 0.0 <= z <= 20.0 and 2.0 <= float(row["l"]) <= 20.0
        if z > 14.0 and in_bounds:  # (the bounds are tested first and name the first failure)
            assert row["reason"] == "model_error@FloatingPointError"
        elif x > 1.0 and row["feasible"] == "false" and row["reason"] == "non_finite_value":
            assert row["raw_value"] == ""  # the model's NaN is not reported as a value either
    assert summary["best"]["feasible"] is True


def test_a_full_disk_mid_run_gives_one_clear_error_and_keeps_the_journal(tmp_path, monkeypatch):
    """ENOSPC while writing: an OutputError naming the folder, the rows written so far intact."""
    import errno

    from penalopt.errors import OutputError
    from penalopt.journal import Journal

    calls = {"n": 0}
    original = Journal.write_iteration

    def failing(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 5:
            raise OSError(errno.ENOSPC, "No space left on device")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Journal, "write_iteration", failing)
    study = build_study(load_study(CONFIGS / "ejector-torque.yaml"), file="x")
    with pytest.raises(OutputError, match="No space left on device"):
        run_study(study, tmp_path / "r")
    with open(tmp_path / "r" / "history.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) == 1 + 4  # header and the four iterations written before the disk filled
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["status"] == "failed" and "No space" in summary["error"]


def test_an_error_in_a_set_value_says_it_came_from_set(tmp_path):
    res = CliRunner().invoke(app, ["run", str(CONFIGS / "ejector-torque.yaml"), "--out", str(tmp_path / "o"),
                                   "--set", "penalty.slope=-3"])
    assert res.exit_code == 2
    assert "penalty.slope" in res.output and "(from --set penalty.slope=-3)" in res.output
    assert not (tmp_path / "o").exists()


def test_a_key_with_a_newline_still_gives_one_line(tmp_path):
    study = tmp_path / "s.yaml"
    study.write_text((CONFIGS / "ejector-torque.yaml").read_text() + '"bad\\nkey": 1\n')
    res = CliRunner().invoke(app, ["validate", str(study)])
    assert res.exit_code == 2
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "bad\\nkey" in lines[0]  # the newline is shown escaped
