"""best_feasible: the best design that is built, beside the best by penalised value.

With a slope s near zero, a design X past the border costs f(B') + s·d, barely more than the
border design B' (which is feasible but never journaled as a row of its own). The simplex on
the ejector then ends on an infeasible X whose value beats every feasible design it evaluated;
summary.json's ``best_feasible`` (and the study result) must name the best of those instead.
The expected values are read back from evaluations.csv with the csv module, apart from the
journal's own bookkeeping.
"""

from __future__ import annotations

import csv
import json
import math
import re
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

import penalopt
from conftest import CONFIGS
from penalopt.runfolder import read_summary
from penalopt.run import RunProgress
from penalopt_cli.app import app

runner = CliRunner()
STUDY = CONFIGS / "ejector-torque.yaml"
# s = 1e-4 N·m per bound range past the border: the simplex converges onto infeasible designs
# (0.1727 N·m) while its best feasible row stays at 0.1804 N·m; about 260 evaluations, 3 s
PAST_BORDER = ["penalty.slope=1e-4", "optimizer.max_evaluations=400", "optimizer.restarts=0"]
# from a start deep in the infeasible region, the first 8 evaluations are all infeasible
NONE_FEASIBLE = ["start={x: 8.0, z: 1.0, l: 3.0}", "optimizer.max_evaluations=8"]


def _cli_run(folder: Path, overrides: list[str], *extra: str):
    args = ["run", str(STUDY), "--out", str(folder), "--progress", "plain", *extra]
    for o in overrides:
        args += ["--set", o]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    return res


def _journal(folder: Path) -> list[dict[str, str]]:
    with open(folder / "evaluations.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _best_feasible_row(rows: list[dict[str, str]]) -> dict[str, str] | None:
    """The feasible row of least value (the objective is minimised), the first one on a tie."""
    feasible = [r for r in rows if r["feasible"] == "true"]
    return min(feasible, key=lambda r: float(r["value"])) if feasible else None


@pytest.fixture(scope="module")
def past_border(tmp_path_factory):
    folder = tmp_path_factory.mktemp("best-feasible") / "run"
    res = _cli_run(folder, PAST_BORDER)
    return folder, res


def test_the_best_lies_past_the_border_and_best_feasible_is_the_best_built_design(past_border):
    folder, _ = past_border
    s = read_summary(folder)
    best, feasible = s["best"], s["best_feasible"]
    assert best["feasible"] is False and feasible["feasible"] is True
    rows = _journal(folder)
    row = _best_feasible_row(rows)
    # exact: the journal writes repr(float), which reads back as the same float
    assert feasible["value"] == float(row["value"]) and feasible["evaluation"] == int(row["evaluation"])
    assert feasible["design"] == {n: float(row[n]) for n in ("x", "z", "l")}
    assert feasible["iteration"] == int(row["iteration"]) and feasible["raw_value"] == float(row["raw_value"])
    assert set(feasible["design"]) <= set(s["units"])  # its parameters have units, as best's do
    # the case the record exists for: an infeasible design has the least penalised value
    assert best["value"] == min(float(r["value"]) for r in rows) < feasible["value"]
    # and the recorded design is built: it assembles and passes every check on its own
    again = penalopt.evaluate(STUDY, design=feasible["design"], overrides=PAST_BORDER)
    # same code on the same machine; a batch of one either way, so the value can only differ in rounding
    assert again["feasible"] is True and again["value"] == pytest.approx(feasible["value"], rel=1e-12)
    # the keys summary.json had before are all still there
    assert {"best", "evaluations_to_best", "reference", "outcomes"} <= set(s)


def test_in_a_population_the_best_feasible_is_taken_among_the_feasible_rows_of_a_batch(tmp_path):
    """An ES generation holds feasible and infeasible designs; the best of a batch may be infeasible."""
    overrides = ["penalty.slope=1e-4", "optimizer.max_generations=8", "optimizer.stall_generations=null",
                 "optimizer.offspring=40", "optimizer.parents=6"]  # 320 evaluations, about 2 s
    result = penalopt.minimize(CONFIGS / "ejector-torque-es.yaml", overrides=overrides, out=tmp_path / "es")
    rows = _journal(tmp_path / "es")
    batches: dict[str, list[dict[str, str]]] = {}
    for r in rows:
        batches.setdefault(r["batch"], []).append(r)
    mixed = [b for b in batches.values() if any(r["feasible"] == "true" for r in b)
             and min(b, key=lambda r: float(r["cost"]))["feasible"] == "false"]
    assert mixed  # batches whose least cost is infeasible while feasible designs sit beside it
    row = _best_feasible_row(rows)
    assert result.best_feasible is False and result.best_feasible_value == float(row["value"])  # exact: repr round trip
    assert result.best_feasible_evaluation == int(row["evaluation"])
    assert read_summary(tmp_path / "es")["best_feasible"] == result.summary["best_feasible"]


def test_the_api_result_carries_best_feasible_and_progress_names_it(past_border):
    folder, _ = past_border
    seen: list[RunProgress] = []
    result = penalopt.minimize(STUDY, overrides=PAST_BORDER, progress=seen.append)  # in memory, no folder
    written = read_summary(folder)["best_feasible"]
    assert result.folder is None and result.best_feasible is False
    assert result.summary["best_feasible"] == written  # the same run, seed and machine as the CLI's
    assert result.best_feasible_value == written["value"]
    assert result.best_feasible_design == written["design"]
    assert result.best_feasible_evaluation == written["evaluation"]
    # each progress record's best feasible value is the least feasible value journaled up to its iteration
    ev = result.evaluations
    for rec in seen:
        upto = ev[(ev["iteration"] <= rec.iteration) & ev["feasible"]]
        if len(upto):
            assert rec.best_feasible_value == upto["value"].min()
        else:
            assert math.isnan(rec.best_feasible_value)
    assert seen[-1].best_feasible is False and seen[-1].best_feasible_value == written["value"]


def test_plain_progress_and_the_final_lines_name_the_best_feasible_value(past_border):
    folder, res = past_border
    feasible = read_summary(folder)["best_feasible"]
    last = [line for line in res.stderr.splitlines() if "evals" in line][-1]
    assert f"(INFEASIBLE; best feasible {feasible['value']:.6g} N·m)" in last and last.endswith("done")
    assert f"best feasible: max_torque = {feasible['value']:.6g} N·m (evaluation {feasible['evaluation']})" in res.stdout


def test_show_prints_best_feasible_and_json_carries_it(past_border):
    folder, _ = past_border
    s = read_summary(folder)
    feasible, best = s["best_feasible"], s["best"]
    res = runner.invoke(app, ["show", str(folder)])
    assert res.exit_code == 0, res.output
    value = f"{feasible['value']:.6g}"
    assert re.search(rf"best feasible\s+{re.escape(value)} N·m \(evaluation {feasible['evaluation']}\)", res.stdout), res.stdout
    assert re.search(r"parameter\s+unit\s+best\s+best feasible\s+G\s", res.stdout)
    for name in ("x", "z", "l"):  # each parameter: its unit, the best design's and the best feasible one's value
        cells = [s["units"][name], f"{best['design'][name]:.6g}", f"{feasible['design'][name]:.6g}"]
        assert re.search(rf"\b{name}\s+" + r"\s+".join(map(re.escape, cells)) + r"\s", res.stdout), name
    as_json = runner.invoke(app, ["show", "--json", str(folder)])
    assert json.loads(as_json.stdout)[0]["best_feasible"] == feasible


def test_no_feasible_design_evaluated_gives_null(tmp_path):
    folder = tmp_path / "run"
    res = _cli_run(folder, NONE_FEASIBLE)
    assert _best_feasible_row(_journal(folder)) is None  # the journal holds no feasible row at all
    assert re.search(r'"best_feasible": null', (folder / "summary.json").read_text())
    assert read_summary(folder)["best"]["feasible"] is False
    assert "(INFEASIBLE; no feasible design)" in [line for line in res.stderr.splitlines() if "evals" in line][-1]
    assert "best feasible: none (no feasible design was evaluated)" in res.stdout
    shown = runner.invoke(app, ["show", str(folder)])
    assert re.search(r"best feasible\s+none: no feasible design was evaluated", shown.stdout), shown.stdout
    result = penalopt.minimize(STUDY, overrides=NONE_FEASIBLE)
    assert result.summary["best_feasible"] is None and result.best_feasible_evaluation is None
    assert result.best_feasible_design == {} and math.isnan(result.best_feasible_value)


def _cut(folder: Path, keep: int) -> int:
    """Leave the journal as a kill after iteration ``keep`` leaves it; the rows kept."""
    (folder / "summary.json").unlink()
    hist = (folder / "history.csv").read_bytes().splitlines(keepends=True)
    lines = (folder / "evaluations.csv").read_bytes().splitlines(keepends=True)
    kept = [r for r in lines[1:] if int(r.split(b",")[2]) <= keep]
    (folder / "evaluations.csv").write_bytes(lines[0] + b"".join(kept))
    (folder / "history.csv").write_bytes(b"".join(hist[: keep + 1]))
    return len(kept)


@pytest.mark.parametrize("after", [False, True])
def test_a_resumed_run_ends_with_the_same_best_feasible(past_border, tmp_path, after):
    """Cut before the best feasible design was found (it is found again) and after it (it is replayed)."""
    folder, _ = past_border
    ref = read_summary(folder)
    found = _best_feasible_row(_journal(folder))
    keep = int(found["iteration"]) + 1 if after else 5  # the iteration just after the one that found it
    run = tmp_path / "cut"
    shutil.copytree(folder, run)
    kept = _cut(run, keep)
    assert (ref["best_feasible"]["evaluation"] < kept) == after  # the two cases are the ones named
    res = runner.invoke(app, ["run", "--resume", str(run), "-q"])
    assert res.exit_code == 0, res.output
    s = read_summary(run)
    assert s["resumed"] is True and s["replayed_evaluations"] == kept
    assert s["best_feasible"] == ref["best_feasible"] and s["best"] == ref["best"]


def test_a_summary_from_before_best_feasible_shows_as_it_did(past_border):
    """No row and no column where the key is missing; a null record still gets its row."""
    from penalopt.report import run_tables

    folder, _ = past_border
    old = read_summary(folder)
    del old["best_feasible"]
    run, design, _ = run_tables(old)
    assert "best feasible" not in [r[0] for r in run.rows]
    assert design.columns == ["parameter", "unit", "best", "G", "lower", "upper"]
    assert all(len(r) == 6 for r in design.rows)
    run, design, _ = run_tables({**old, "best_feasible": None})
    assert ["best feasible", "none: no feasible design was evaluated"] in run.rows
    assert design.columns[3] == "best feasible" and all(r[3] == "—" for r in design.rows)
