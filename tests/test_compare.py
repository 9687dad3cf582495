"""penalopt.compare and `penalopt compare` on hand-made result folders with known values."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from penalopt import compare as cmp
from penalopt.formatting import fmt_number
from penalopt.paper import PAPER
from penalopt.runfolder import find_run_folders, run_labels
from penalopt.errors import ConfigError, OutputError
from penalopt.mechanisms import MECHANISMS

from conftest import md_tables

EJECTOR_UNITS = {"x": "cm", "z": "cm", "l": "cm"}
HUNT_NAMES = ["zc", "LI", "LS", "RB", "RP", "H", "alpha", "beta", "psi", "LC"]


def make_run(folder: Path, *, study="ejector-torque", optimizer="simplex", seed=1, value=0.2, evals_to_best=100,
             n_evaluations=150, iterations=80, iteration_of_best=50, wall=1.5, status="completed",
             stop_reason="converged", mechanism="ejector", objective=("max_torque", "min", "N·m"),
             design=None, units=None, feasible=True, history=True, settings=None) -> Path:
    """Write a summary.json (the keys build_summary writes) and a short history.csv."""
    folder.mkdir(parents=True, exist_ok=True)
    units = dict(units or EJECTOR_UNITS)
    design = dict(design or {"x": -1.5, "z": 7.0, "l": 9.5})
    name, sense, unit = objective
    summary = {
        "format": "penalopt.summary/1",
        "study": study,
        "config_file": f"configs/{study}.yaml",
        "status": status,
        "stop_reason": stop_reason,
        "error": None,
        "mechanism": mechanism,
        "objective": {"name": name, "sense": sense, "unit": unit},
        "optimizer": optimizer,
        "seed": seed,
        "best": {"design": design, "value": value, "raw_value": value, "feasible": feasible, "reason": "",
                 "evaluation": evals_to_best - 1, "iteration": iteration_of_best},
        "reference": {"design": {k: 1.0 for k in design}, "value": 0.34},
        "units": {**units, name: unit},
        "n_evaluations": n_evaluations,
        "evaluations_to_best": evals_to_best,
        "n_iterations": iterations,
        "restarts": 0,
        "model_calls": 2 * n_evaluations,
        "outcomes": {"feasible": n_evaluations},
        "wall_time_s": wall,
        "settings": dict(settings or {}),
        "versions": {},
        "command": "penalopt run …",
    }
    (folder / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    if history:
        (folder / "history.csv").write_text("iteration,evaluations,best_value,wall_s\n1,5,0.3,0.1\n2,9,0.25,0.2\n",
                                            encoding="utf-8")
    return folder


@pytest.fixture
def seeds(tmp_path: Path) -> Path:
    """Four seeds of one (study, optimizer), with best values 1..4 and evaluations-to-best 10..40."""
    root = tmp_path / "results" / "ejector-torque"
    for i, seed in enumerate([3, 1, 4, 2]):  # written out of order: expansion sorts by folder name
        make_run(root / f"simplex-seed{seed}", seed=seed, value=float(seed), evals_to_best=10 * seed,
                 n_evaluations=100 + seed)
    return root


# -- reading ----------------------------------------------------------------------------
def test_single_run_record(tmp_path):
    make_run(tmp_path / "r", value=0.1727, evals_to_best=428, n_evaluations=673, iterations=371, wall=0.93,
             design={"x": -1.47, "z": 7.157, "l": 9.539})
    c = cmp.compare([tmp_path / "r"])
    rec = c.runs.iloc[0]
    assert rec["study"] == "ejector-torque" and rec["optimizer"] == "simplex" and rec["seed"] == 1
    assert rec["status"] == "completed"
    assert rec["best_value"] == pytest.approx(0.1727)
    assert rec["objective_unit"] == "N·m"
    assert rec["evaluations_to_best"] == 428 and rec["n_evaluations"] == 673 and rec["n_iterations"] == 371
    assert rec["wall_time_s"] == pytest.approx(0.93)
    assert [rec[f"best.{n}"] for n in "xzl"] == pytest.approx([-1.47, 7.157, 9.539])
    assert [rec[f"unit.{n}"] for n in "xzl"] == ["cm", "cm", "cm"]
    assert c.parameters == ["x", "z", "l"]


def test_container_folder_expands_to_sorted_runs(seeds):
    (seeds / "unfinished").mkdir()  # a run folder without summary.json inside a container is not a run
    (seeds / "unfinished" / "history.csv").write_text("iteration,evaluations,best_value,wall_s\n")
    folders = find_run_folders([seeds])
    assert [f.name for f in folders] == ["simplex-seed1", "simplex-seed2", "simplex-seed3", "simplex-seed4"]
    # a folder two levels up works too, and naming a run twice keeps it once
    again = find_run_folders([seeds.parent, seeds / "simplex-seed2", seeds / "simplex-seed2" / "summary.json"])
    assert [f.name for f in again] == ["simplex-seed1", "simplex-seed2", "simplex-seed3", "simplex-seed4"]


def test_folder_without_summary_is_an_output_error(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(OutputError, match="empty.*summary.json"):
        cmp.compare([tmp_path / "empty"])
    with pytest.raises(OutputError, match="no such folder"):
        cmp.compare([tmp_path / "missing"])


def test_invalid_json_is_an_output_error_naming_the_folder(tmp_path):
    bad = tmp_path / "bad-run"
    bad.mkdir()
    (bad / "summary.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(OutputError, match="bad-run.*not valid JSON"):
        cmp.compare([bad])
    # also when found inside a container folder
    with pytest.raises(OutputError, match="bad-run"):
        cmp.compare([tmp_path])


def test_json_that_is_not_a_summary_is_refused(tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    (other / "summary.json").write_text(json.dumps({"hello": 1}), encoding="utf-8")
    with pytest.raises(OutputError, match="not a penalopt summary"):
        cmp.compare([other])


def test_labels_are_unique_short_paths(tmp_path):
    a = make_run(tmp_path / "hunt" / "simplex-seed1")
    b = make_run(tmp_path / "ejector" / "simplex-seed1")
    c = make_run(tmp_path / "ejector" / "ga-seed1")
    assert run_labels([a, b, c]) == ["hunt/simplex-seed1", "ejector/simplex-seed1", "ga-seed1"]


# -- groups -----------------------------------------------------------------------------
def test_group_statistics_across_seeds(seeds):
    c = cmp.compare([seeds])
    assert len(c.groups) == 1
    g = c.groups.iloc[0]
    assert g["runs"] == 4 and g["completed"] == 4 and g["seeds"] == [1, 2, 3, 4]
    # values 1, 2, 3, 4: median 2.5, quartiles (linear) 1.75 and 3.25
    assert g["best_value_median"] == pytest.approx(2.5)
    assert (g["best_value_min"], g["best_value_max"]) == (1.0, 4.0)
    assert (g["best_value_q1"], g["best_value_q3"]) == (pytest.approx(1.75), pytest.approx(3.25))
    assert g["best_value_iqr"] == pytest.approx(1.5)
    assert g["best_value_best"] == 1.0  # minimised objective
    assert g["evaluations_to_best_median"] == pytest.approx(25.0)
    assert (g["evaluations_to_best_min"], g["evaluations_to_best_max"]) == (10, 40)
    assert g["evaluations_to_best_iqr"] == pytest.approx(15.0)


def test_groups_split_by_study_and_optimizer(tmp_path):
    make_run(tmp_path / "a1", optimizer="simplex", seed=1, value=1.0)
    make_run(tmp_path / "a2", optimizer="simplex", seed=2, value=3.0)
    make_run(tmp_path / "b1", optimizer="ga", seed=1, value=5.0)
    make_run(tmp_path / "c1", study="ejector-velocity", objective=("final_velocity", "max", "m/s"), value=4.9)
    c = cmp.compare([tmp_path])
    groups = {(g["study"], g["optimizer"]): g for g in c.groups.to_dict("records")}
    assert set(groups) == {("ejector-torque", "simplex"), ("ejector-torque", "ga"), ("ejector-velocity", "simplex")}
    assert groups[("ejector-torque", "simplex")]["best_value_median"] == pytest.approx(2.0)
    assert groups[("ejector-torque", "ga")]["runs"] == 1
    assert groups[("ejector-velocity", "simplex")]["best_value_best"] == pytest.approx(4.9)


# -- output formats ---------------------------------------------------------------------
_md_tables = md_tables


def test_markdown_runs_as_columns_with_groups(seeds):
    text = cmp.render(cmp.compare([seeds]), "markdown")
    runs, groups = _md_tables(text)
    header, rows = runs[0], {r[0]: r for r in runs[1:]}
    assert header[1] == "unit" and header[2:] == ["simplex-seed1", "simplex-seed2", "simplex-seed3", "simplex-seed4"]
    assert rows["best value"][1] == "N·m"  # a unit shared by every run goes to the unit column
    assert rows["best value"][2:] == ["1", "2", "3", "4"]
    assert rows["evaluations to best"][2:] == ["10", "20", "30", "40"]
    assert rows["evaluations"][2:] == ["101", "102", "103", "104"]
    assert rows["x"][1] == "cm" and rows["x"][2] == "-1.5"
    assert rows["seed"][2:] == ["1", "2", "3", "4"]
    ghead, grow = groups[0], groups[1]
    g = dict(zip(ghead, grow))
    assert grow[0] == "ejector-torque" and grow[1] == "simplex" and grow[2] == "4"
    assert "2.5 N·m" in grow[4] and grow[5] == "1 – 4 N·m" and grow[6] == "1.5 N·m"
    assert grow[7] == "25" and grow[8] == "10 – 40" and grow[9] == "15"
    assert g["seeds"] == "1, 2, 3, 4"


def test_markdown_runs_as_rows(seeds):
    text = cmp.render(cmp.compare([seeds]), "markdown", layout="runs-as-rows")
    runs = _md_tables(text)[0]
    header = runs[0]
    assert header[0] == "run" and "best value [N·m]" in header and "x [cm]" in header
    col = header.index("best value [N·m]")
    assert [r[col] for r in runs[1:]] == ["1", "2", "3", "4"]


def test_markdown_without_repeated_seeds_has_no_group_table(tmp_path):
    make_run(tmp_path / "one")
    text = cmp.render(cmp.compare([tmp_path / "one"]), "markdown")
    assert len(_md_tables(text)) == 1 and "Across seeds" not in text


def test_markdown_marks_an_infeasible_best(tmp_path):
    make_run(tmp_path / "r", value=12.5, feasible=False)
    rows = {r[0]: r for r in _md_tables(cmp.render(cmp.compare([tmp_path / "r"])))[0]}
    assert rows["best value"][2] == "12.5 (infeasible)"


def test_csv_one_record_per_run(seeds):
    df = pd.read_csv(io.StringIO(cmp.render(cmp.compare([seeds]), "csv")))
    assert len(df) == 4 and list(df["source"]) == ["run"] * 4
    assert list(df["seed"]) == [1, 2, 3, 4]
    assert list(df["best_value"]) == [1.0, 2.0, 3.0, 4.0]
    assert list(df["evaluations_to_best"]) == [10, 20, 30, 40]
    assert list(df["n_evaluations"]) == [101, 102, 103, 104]
    assert list(df["best.l"]) == [9.5] * 4 and list(df["unit.l"]) == ["cm"] * 4
    assert set(cmp.RUN_COLUMNS) <= set(df.columns)


def test_json_records_and_groups(seeds):
    data = json.loads(cmp.render(cmp.compare([seeds]), "json"))
    assert data["format"] == "penalopt.compare/1" and data["parameters"] == ["x", "z", "l"]
    assert [r["best_value"] for r in data["runs"]] == [1.0, 2.0, 3.0, 4.0]
    assert [r["evaluations_to_best"] for r in data["runs"]] == [10, 20, 30, 40]
    assert all(isinstance(r["n_evaluations"], int) for r in data["runs"])
    assert data["runs"][0]["unit.x"] == "cm" and data["runs"][0]["objective_unit"] == "N·m"
    (g,) = data["groups"]
    assert g["best_value_median"] == 2.5 and g["best_value_iqr"] == 1.5 and g["evaluations_to_best_median"] == 25
    assert data["paper"] == []


def test_missing_numbers_are_null_in_json(tmp_path):
    make_run(tmp_path / "r")
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    summary["best"] = None  # a run interrupted before its first evaluation
    summary["evaluations_to_best"] = None
    summary["status"] = "interrupted"
    (tmp_path / "r" / "summary.json").write_text(json.dumps(summary))
    data = json.loads(cmp.render(cmp.compare([tmp_path / "r"]), "json"))
    rec = data["runs"][0]
    assert rec["best_value"] is None and rec["evaluations_to_best"] is None and rec["best.x"] is None
    assert rec["status"] == "interrupted"


# -- mechanisms and the paper -------------------------------------------------------------
def test_runs_of_different_mechanisms_are_handled(tmp_path):
    make_run(tmp_path / "ej", value=0.17)
    make_run(tmp_path / "hu", study="hunt", mechanism="hunt", objective=("gdi", "max", "%"), value=56.4,
             design={n: 10.0 for n in HUNT_NAMES}, units={n: ("deg" if n in ("alpha", "beta", "psi") else "mm")
                                                           for n in HUNT_NAMES})
    c = cmp.compare([tmp_path / "ej", tmp_path / "hu"])
    assert c.parameters == ["x", "z", "l"] + HUNT_NAMES
    assert pd.isna(c.runs.iloc[0]["best.zc"]) and pd.isna(c.runs.iloc[1]["best.x"])
    rows = {r[0]: r for r in _md_tables(cmp.render(c))[0]}
    # the objectives' units differ: each cell carries its own, the unit column is empty
    assert rows["best value"][1:] == ["", "0.17 N·m", "56.4 %"]
    assert rows["zc"][1:] == ["mm", "", "10"]
    assert "2 mechanisms" in cmp.render(c)


def test_paper_table3_values_in_our_units(tmp_path):
    make_run(tmp_path / "hu", study="hunt", mechanism="hunt", objective=("gdi", "max", "%"), value=56.4,
             design={n: 10.0 for n in HUNT_NAMES}, units={n: "mm" for n in HUNT_NAMES})
    c = cmp.compare([tmp_path / "hu"], paper="table3")
    paper = c.paper.set_index("run")
    assert list(paper.index) == ["paper: Simplex", "paper: Genetic", "paper: Evolutionary"]
    assert list(paper["best_value"]) == [58.12, 58.07, 58.12]
    assert paper.loc["paper: Simplex", "best.zc"] == 263.6
    assert paper.loc["paper: Genetic", "best.RB"] == 52.1
    assert paper.loc["paper: Evolutionary", "best.beta"] == 7.4
    assert list(paper["best.LC"]) == [6.1e-3, 6.0e-3, 6.2e-3]  # µm in the paper, 1/mm here
    assert paper.loc["paper: Simplex", "unit.LC"] == "1/mm"
    rows = {r[0]: r for r in _md_tables(cmp.render(c))[0]}
    assert rows["best value"][1] == "%" and rows["best value"][3:] == ["58.12", "58.07", "58.12"]
    data = json.loads(cmp.render(c, "json"))
    assert len(data["runs"]) == 1 and len(data["paper"]) == 3
    df = pd.read_csv(io.StringIO(cmp.render(c, "csv")))
    assert list(df["source"]) == ["run", "paper", "paper", "paper"]


def test_paper_table1(tmp_path):
    make_run(tmp_path / "t")
    c = cmp.compare([tmp_path / "t"], paper="table1")
    p = c.paper.set_index("run")
    assert p.loc["paper: min. max. torque", "best_value"] == 0.168
    assert p.loc["paper: min. max. torque", "n_evaluations"] == 1108
    assert p.loc["paper: max. final velocity", "best_value"] == 5.03
    assert [p.loc["paper: max. final velocity", f"best.{n}"] for n in "xzl"] == [-3.08, 6.58, 8.21]
    assert p.loc["paper: max. final velocity", "objective_unit"] == "m/s"


def test_paper_tables_use_the_mechanisms_parameters():
    for table in PAPER.values():
        mech = MECHANISMS[table["mechanism"]]
        for col in table["columns"]:
            assert list(col["design"]) == [p.name for p in mech.parameters]
            assert col["objective"] in mech.objectives


def test_paper_table_of_another_mechanism_is_refused(tmp_path):
    make_run(tmp_path / "t")
    with pytest.raises(ConfigError, match="--paper.*hunt"):
        cmp.compare([tmp_path / "t"], paper="table3")
    with pytest.raises(ConfigError, match="unknown paper table"):
        cmp.compare([tmp_path / "t"], paper="table9")


def test_fmt_number():
    assert fmt_number(263.6) == "263.6"
    assert fmt_number(0.0061) == "0.0061"
    assert fmt_number(300.0) == "300"
    assert fmt_number(1108) == "1108"
    assert fmt_number(float("nan")) == ""
    assert fmt_number(None) == ""


# -- the command line -------------------------------------------------------------------
@pytest.fixture
def cli():
    from penalopt_cli.app import app

    return CliRunner(), app


def test_cli_compare_markdown(cli, seeds):
    runner, app = cli
    res = runner.invoke(app, ["compare", str(seeds)])
    assert res.exit_code == 0, res.output
    assert "| best value | N·m | 1 | 2 | 3 | 4 |" in res.stdout


def test_cli_compare_csv_to_file(cli, seeds, tmp_path):
    runner, app = cli
    out = tmp_path / "table.csv"
    res = runner.invoke(app, ["compare", str(seeds), "--format", "csv", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert res.stdout == ""
    df = pd.read_csv(out)
    assert list(df["best_value"]) == [1.0, 2.0, 3.0, 4.0]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".table.csv.")]  # no temporary left


def test_cli_compare_json_with_paper(cli, tmp_path):
    runner, app = cli
    make_run(tmp_path / "t")
    res = runner.invoke(app, ["compare", str(tmp_path / "t"), "--format", "json", "--paper", "table1"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert [r["best_value"] for r in data["paper"]] == [0.168, 5.03]


@pytest.mark.parametrize("setup", ["missing", "empty", "bad-json"])
def test_cli_compare_bad_folder(cli, tmp_path, setup):
    runner, app = cli
    target = tmp_path / "run"
    if setup != "missing":
        target.mkdir()
    if setup == "bad-json":
        (target / "summary.json").write_text("[1, 2", encoding="utf-8")
    res = runner.invoke(app, ["compare", str(target)])
    assert res.exit_code == 2
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("penalopt: error: ") and str(target) in lines[0]
    assert "Traceback" not in res.output


def test_cli_compare_paper_mismatch_is_one_line(cli, tmp_path):
    runner, app = cli
    make_run(tmp_path / "t")
    res = runner.invoke(app, ["compare", str(tmp_path / "t"), "--paper", "table3"])
    assert res.exit_code == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "--paper" in res.stderr


def test_cli_compare_out_in_missing_folder(cli, seeds, tmp_path):
    runner, app = cli
    res = runner.invoke(app, ["compare", str(seeds), "--out", str(tmp_path / "nope" / "t.md")])
    assert res.exit_code == 2 and "does not exist" in res.stderr


def test_runs_with_other_settings_are_not_grouped_as_repeats(tmp_path):
    """Same study, optimiser and seed but another slope: two groups of one, not one of two."""
    a = make_run(tmp_path / "a", value=0.2, settings={"penalty": {"slope": 100.0}, "seed": 1})
    b = make_run(tmp_path / "b", value=0.3, settings={"penalty": {"slope": 50.0}, "seed": 1})
    c = make_run(tmp_path / "c", value=0.4, seed=2, settings={"penalty": {"slope": 50.0}, "seed": 2})
    from penalopt.compare import compare

    groups = compare([a, b, c]).groups
    assert sorted(groups["runs"].tolist()) == [1, 2]  # b and c differ by seed only
    two = groups[groups["runs"] == 2].iloc[0]
    assert two["best_value_median"] == pytest.approx(0.35)
