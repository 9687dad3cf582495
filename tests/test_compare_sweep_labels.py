"""`penalopt compare` on a sweep folder names runs and groups by the swept axes, read from index.csv.

One real sweep of the ejector (3 slopes × 2 optimisers × 4 seeds = 24 tiny runs) serves every
test: the expected labels are written from the sweep file's axes here, not through compare's code.
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from penalopt import compare as cmp
from penalopt.sweep import load_sweep, read_index_axes, run_sweep
from penalopt_cli.app import app

from conftest import CONFIGS, md_tables

SLOPES = [10, 50, 100]
OPTIMIZERS = [{"name": "simplex", "max_evaluations": 40}, {"name": "cma", "max_evaluations": 40}]
SEEDS = [1, 2, 3, 4]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep")
    data = {"name": "slopes", "base": str(CONFIGS / "ejector-torque.yaml"), "output": str(tmp / "out"),
            "executor": "local", "workers": 2,
            "axes": {"penalty.slope": SLOPES, "optimizer": OPTIMIZERS, "seed": SEEDS}}
    path = tmp / "slopes.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    sw = load_sweep(path)
    _, ran, _ = run_sweep(sw)
    assert ran == len(SLOPES) * len(OPTIMIZERS) * len(SEEDS) == 24
    return sw


def test_groups_are_named_by_the_swept_axes(sweep):
    c = cmp.compare([sweep.folder])
    # in the sweep file's order (the axes' cartesian product, first axis outermost)
    expected = [f"penalty.slope={s}, optimizer.name={o['name']}" for s in SLOPES for o in OPTIMIZERS]
    assert list(c.groups["axes"]) == expected
    for g in c.groups.to_dict("records"):
        assert g["runs"] == 4 and sorted(g["seeds"]) == SEEDS and g["sweep"] == "slopes"
        assert g["optimizer"] == g["axes"].rsplit("=", 1)[1]  # the plain name: no settings fingerprint
        # the group holds the runs of its slope and optimiser: read back from their summaries
        runs = c.runs[c.runs["axes"] == g["axes"]]
        for folder in runs["folder"]:
            settings = json.loads((Path(folder) / "summary.json").read_text(encoding="utf-8"))["settings"]
            assert f"penalty.slope={settings['penalty']['slope']:g}, optimizer.name={settings['optimizer']['name']}" \
                == g["axes"]
    # the markdown table of groups shows the same names, and no fingerprint anywhere
    text = cmp.render(c, "markdown")
    groups = md_tables(text)[1]
    assert groups[0][:3] == ["study", "swept axes", "optimizer"]
    assert [row[1] for row in groups[1:]] == expected
    assert "[settings" not in text


def test_the_cli_prints_the_same_group_names(sweep):
    res = CliRunner().invoke(app, ["compare", str(sweep.folder), "--format", "json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert {g["axes"] for g in data["groups"]} == {f"penalty.slope={s}, optimizer.name={o['name']}"
                                                   for s in SLOPES for o in OPTIMIZERS}


def test_the_per_run_table_of_24_runs_has_one_row_per_run_and_a_column_per_axis(sweep):
    c = cmp.compare([sweep.folder])
    by_key = {p.key: p.values for p in sweep.points}
    runs = md_tables(cmp.render(c, "markdown"))[0]  # auto layout: 24 runs → one row each
    header, body = runs[0], runs[1:]
    assert [row[0] for row in body] == list(by_key)  # one row per run, in the index's order
    slope, opt, seed = header.index("penalty.slope"), header.index("optimizer.name"), header.index("seed")
    assert header.count("seed") == 1  # the seed axis is the seed column, not a second one
    for row in body:
        values = by_key[row[0]]
        assert (row[slope], row[opt], row[seed]) == (str(values["penalty.slope"]), values["optimizer"]["name"],
                                                     str(values["seed"]))
    # csv: the same, as axis.<name> columns
    df = pd.read_csv(io.StringIO(cmp.render(c, "csv")))
    assert len(df) == 24 and list(df.columns[:len(cmp.RUN_COLUMNS)]) == cmp.RUN_COLUMNS
    for _, row in df.iterrows():
        values = by_key[Path(row["folder"]).name]
        assert (row["axis.penalty.slope"], row["axis.optimizer.name"], row["seed"]) == \
            (values["penalty.slope"], values["optimizer"]["name"], values["seed"])
        assert row["axes"] == f"penalty.slope={values['penalty.slope']}, optimizer.name={values['optimizer']['name']}"


def test_run_folders_outside_a_sweep_keep_todays_labels(sweep, tmp_path):
    # two points copied out of the sweep folder: no index beside them
    keys = [p.key for p in sweep.points if p.values["seed"] == 1 and p.values["optimizer"]["name"] == "simplex"][:2]
    for key in keys:
        shutil.copytree(sweep.folder / key, tmp_path / "loose" / key)
    c = cmp.compare([tmp_path / "loose"])
    assert c.axes is None and "axes" not in c.runs and "axes" not in c.groups
    assert list(c.runs.columns[:len(cmp.RUN_COLUMNS)]) == cmp.RUN_COLUMNS
    # same study, optimiser and strategy, other slopes: told apart by the settings fingerprint as before
    assert sorted(c.groups["optimizer"]) == sorted(f"simplex [settings {v}]" for v in c.runs["variant"])
    assert "swept axes" not in cmp.render(c, "markdown")


def test_the_index_keeps_the_axis_values_as_the_sweep_file_gave_them(sweep):
    points = read_index_axes(sweep.folder)
    assert points == {p.key: {"penalty.slope": str(p.values["penalty.slope"]), "optimizer": p.values["optimizer"],
                              "seed": str(p.values["seed"])} for p in sweep.points}
    assert read_index_axes(sweep.folder / sweep.points[0].key) is None  # a run folder holds no index


def test_mapping_axes_are_named_by_the_keys_that_tell_them_apart():
    # names alone where they differ; name and the differing keys where two mappings share a name
    points = {"a": {"optimizer": {"name": "cma", "popsize": 10, "max_evaluations": 100}, "seed": "1"},
              "b": {"optimizer": {"name": "cma", "popsize": 20, "max_evaluations": 100}, "seed": "1"},
              "c": {"optimizer": {"name": "ga", "max_evaluations": 100}, "seed": "2"}}
    named = cmp.axis_values(points)
    assert [cmp.axes_label(v) for v in named.values()] == [
        "optimizer.name=cma, optimizer.popsize=10", "optimizer.name=cma, optimizer.popsize=20", "optimizer.name=ga"]
    assert named["c"]["seed"] == "2"


def test_two_sweeps_with_the_same_values_are_told_apart_by_their_names():
    groups = pd.DataFrame({"axes": ["penalty.slope=10", "penalty.slope=10", "penalty.slope=50", None],
                           "sweep": ["a", "b", "a", None]})
    assert cmp.group_names(groups) == ["a: penalty.slope=10", "b: penalty.slope=10", "penalty.slope=50", ""]
