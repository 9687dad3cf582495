"""Multi-objective studies: the border penalty per objective, the front, resume, and the single path unchanged."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import tarfile
import io
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from penalopt.config import load_study
from penalopt.pareto import hypervolume, non_dominated
from penalopt.runfolder import read_evaluations
from penalopt.study import build_study, resume_study, run_study

ROOT = Path(__file__).resolve().parent.parent
FRONT_CONFIG = ROOT / "configs" / "ejector-front.yaml"
PENALOPT = [sys.executable, "-c", "from penalopt_cli.app import main; main()"]
SMALL = ["optimizer.pop_size=20", "optimizer.max_evaluations=400"]


def _study(overrides=(), config=FRONT_CONFIG):
    return build_study(load_study(config, list(overrides)), file=str(config))


def _single(objective: str):
    """The same ejector, box, G, ε and slope as a single-objective study of one objective."""
    return _study(["mechanism.objectives=null", f"mechanism.objective={objective}", "penalty.slope=100.0",
                   "hypervolume_reference=null", "optimizer={name: simplex, max_evaluations: 10}"])


def test_an_infeasible_design_gets_one_border_point_and_each_objective_extended_in_its_own_sense():
    study = _study()
    x = np.array([[-9.0, 1.0, 12.0]])  # the loop does not close along the whole stroke
    batch = study.objective(x)
    assert not batch.feasible[0]
    b = batch.border[0]
    torque, velocity = _single("max_torque"), _single("final_velocity")
    at_b = [s.objective.assess(b[None, :]) for s in (torque, velocity)]
    assert all(r.feasible[0] for r in at_b)  # B' is feasible for both objectives
    # … and on the border: a step of 1e-5 of [G, X] further towards X is not (for one objective at least);
    # the bisection's bracket is 1e-6 long in scaled units, and [G, X] about 0.5
    g = study.objective.reference
    beyond = b + 1e-5 * (x[0] - g)
    assert not (torque.objective.assess(beyond[None, :]).feasible[0] and velocity.objective.assess(beyond[None, :]).feasible[0])
    f_b = np.array([r.value[0] for r in at_b])
    # the same model on the same design in the same process: equal to round-off at most
    np.testing.assert_allclose(batch.border_value[0], f_b, rtol=1e-12)
    d = float(np.linalg.norm((x[0] - b) / (study.upper - study.lower)))  # scaled distance, by hand
    assert batch.distance[0] == pytest.approx(d, rel=1e-12)
    # eq. 24 per objective: the torque (minimised) grows by s·d, the final velocity (maximised) drops by s·d
    np.testing.assert_allclose(batch.value[0], [f_b[0] + 100.0 * d, f_b[1] - 100.0 * d], rtol=1e-12)
    np.testing.assert_allclose(batch.cost[0], [f_b[0] + 100.0 * d, -(f_b[1] - 100.0 * d)], rtol=1e-12)


def test_a_mapping_of_slopes_gives_each_objective_its_own():
    study = _study(["penalty.slope={max_torque: 2.0, final_velocity: 30.0}"])
    batch = study.objective(np.array([[-9.0, 1.0, 12.0]]))
    d = batch.distance[0]
    np.testing.assert_allclose(batch.value[0], batch.border_value[0] + np.array([2.0, -30.0]) * d, rtol=1e-12)


def test_feasible_means_feasible_for_every_objective():
    """A design whose ball stalls under the constant torque is infeasible although its torque exists."""
    study, torque = _study(), _single("max_torque")
    rng = np.random.default_rng(0)
    x = study.lower + rng.random((400, 3)) * (study.upper - study.lower)
    multi = study.objective.assess(x)
    alone = torque.objective.assess(x)
    stalls = np.array([r.startswith("ball_stalls") for r in multi.reason])
    assert stalls.any()  # the sample holds such designs
    assert np.all(alone.feasible[stalls]) and not np.any(multi.feasible[stalls])
    assert np.all(multi.feasible <= alone.feasible)


def _front_from_journal(folder: Path, senses: np.ndarray) -> set[int]:
    """The feasible non-dominated evaluations, recomputed from evaluations.csv (first of equal points kept)."""
    ev = read_evaluations(folder)
    feas = ev[ev["feasible"]]
    costs = feas[["value_max_torque", "value_final_velocity"]].to_numpy() * senses
    keep = non_dominated(costs)
    seen, out = set(), set()
    for e, c, k in zip(feas["evaluation"], map(tuple, costs), keep):
        if k and c not in seen:
            seen.add(c)
            out.add(int(e))
    return out


def test_front_csv_history_and_summary_agree_with_the_journal(tmp_path):
    result = run_study(_study(SMALL), tmp_path / "run")
    folder = result.folder
    senses = np.array([1.0, -1.0])
    with open(folder / "front.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {int(r["evaluation"]) for r in rows} == _front_from_journal(folder, senses)
    values = np.array([[float(r["max_torque"]), float(r["final_velocity"])] for r in rows])
    s = json.loads((folder / "summary.json").read_text())
    ref = np.array([s["front"]["reference_point"]["max_torque"], s["front"]["reference_point"]["final_velocity"]])
    assert ref.tolist() == [1.0, 3.0]  # the study's hypervolume_reference
    hv = hypervolume(values * senses, ref * senses)
    assert s["front"]["size"] == len(rows) and s["front"]["hypervolume"] == pytest.approx(hv, rel=1e-12)
    with open(folder / "history.csv", newline="") as fh:
        hist = list(csv.DictReader(fh))
    assert float(hist[-1]["hypervolume"]) == pytest.approx(hv, rel=1e-12) and int(hist[-1]["front_size"]) == len(rows)
    assert all(float(a["hypervolume"]) <= float(b["hypervolume"]) for a, b in zip(hist, hist[1:]))  # never shrinks
    ends = s["front"]["extremes"]
    assert ends["max_torque"]["values"]["max_torque"] == values[:, 0].min()
    assert ends["final_velocity"]["values"]["final_velocity"] == values[:, 1].max()
    assert [o["name"] for o in s["objectives"]] == ["max_torque", "final_velocity"]


def _history(path: Path) -> list[list[str]]:
    with open(path, newline="") as fh:
        return [row[:3] + row[4:] for row in csv.reader(fh)]  # without the wall time


def _complete_rows(path: Path) -> int:
    try:
        return max(0, path.read_bytes().count(b"\n") - 1)
    except FileNotFoundError:
        return 0


@pytest.mark.slow
def test_nsga2_killed_mid_run_resumes_to_the_uninterrupted_journal(tmp_path):
    overrides = ["optimizer.pop_size=40", "optimizer.max_evaluations=6000"]
    ref = run_study(_study(overrides), tmp_path / "ref").folder
    run = tmp_path / "killed"
    args = ["run", str(FRONT_CONFIG), "--out", str(run), "-q"] + [a for o in overrides for a in ("--set", o)]
    seen = []
    for n in (5, 60):
        proc = subprocess.Popen(PENALOPT + args, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                start_new_session=True)
        t0 = time.monotonic()
        while _complete_rows(run / "history.csv") < n:
            assert proc.poll() is None, f"the run ended before {n} generations: {proc.stderr.read().decode()[-2000:]}"
            assert time.monotonic() - t0 < 120, "the run never reached the kill point"
            time.sleep(0.002)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        k = _complete_rows(run / "history.csv")
        assert k < 150  # killed inside the run (150 generations of 40)
        seen.append(k)
        args = ["run", "--resume", str(run), "-q"]
    done = subprocess.run(PENALOPT + args, cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    s = json.loads((run / "summary.json").read_text())
    assert s["status"] == "completed" and s["resumed"] and s["replayed_iterations"] == seen[-1]
    for name in ("evaluations.csv", "front.csv"):
        assert (run / name).read_bytes() == (ref / name).read_bytes(), name
    assert _history(run / "history.csv") == _history(ref / "history.csv")


def test_smsemoa_resumes_a_torn_journal_byte_for_byte(tmp_path):
    overrides = ["optimizer.name=smsemoa", "optimizer.pop_size=20", "optimizer.max_evaluations=200"]
    ref = run_study(_study(overrides), tmp_path / "ref").folder
    run = tmp_path / "torn"
    shutil.copytree(ref, run)
    (run / "summary.json").unlink()
    (run / "front.csv").unlink()
    lines = (run / "evaluations.csv").read_bytes().splitlines(keepends=True)
    hist = (run / "history.csv").read_bytes().splitlines(keepends=True)
    keep = 20  # generations kept; the next one is cut in the middle of a row
    rows = [r for r in lines[1:] if int(r.split(b",")[2]) <= keep]
    nxt = [r for r in lines[1:] if int(r.split(b",")[2]) == keep + 1]
    (run / "evaluations.csv").write_bytes(lines[0] + b"".join(rows) + nxt[0][:7])
    (run / "history.csv").write_bytes(b"".join(hist[: keep + 1]))
    s = resume_study(run).summary
    assert s["replayed_iterations"] == keep and s["replayed_evaluations"] == len(rows)
    for name in ("evaluations.csv", "front.csv"):
        assert (run / name).read_bytes() == (ref / name).read_bytes(), name
    assert _history(run / "history.csv") == _history(ref / "history.csv")


@pytest.mark.parametrize("setting, field", [
    ("mechanism.objectives=[max_torque, nope]", "mechanism.objectives[1]"),
    ("mechanism.objectives=[max_torque]", "mechanism.objectives"),
    ("penalty.slope={max_torque: 1.0}", "penalty.slope"),
    ("penalty.slope={max_torque: 1.0, final_velocity: -2.0}", "penalty.slope.final_velocity"),
    ("hypervolume_reference={max_torque: 1.0}", "hypervolume_reference"),
    ("penalty.strategy=death", "penalty.strategy"),
    ("optimizer={name: simplex, max_evaluations: 10}", "optimizer.name"),
])
def test_bad_multi_objective_input_is_one_line_naming_the_field(tmp_path, setting, field):
    out = subprocess.run(PENALOPT + ["validate", str(FRONT_CONFIG), "--set", setting], capture_output=True, text=True,
                         cwd=tmp_path)
    assert out.returncode == 2
    assert field in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_a_multi_objective_optimiser_refuses_a_single_objective_study(tmp_path):
    config = ROOT / "configs" / "ejector-torque.yaml"
    out = subprocess.run(PENALOPT + ["validate", str(config), "--set", "optimizer={name: nsga2, max_evaluations: 10}"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 2 and "optimizer.name" in out.stderr and "nsga2" in out.stderr


def test_the_cli_starts_without_pymoo():
    code = "import sys, penalopt_cli.app; import penalopt.study; sys.exit('pymoo' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


# -- the single-objective path is the one of the code before multi-objective studies -----------
BASE = "03c9f59"  # the ejector on the engine (the last deliberate change of its journals; multi-objective studies landed before)


def _without_new_defaults(old: dict, new: dict) -> dict:
    """``new`` without the keys that ``old`` lacks and that hold null (settings added later, unset)."""
    out = {}
    for key, value in new.items():
        if key not in old and value is None:
            continue
        out[key] = _without_new_defaults(old[key], value) if isinstance(value, dict) and isinstance(old.get(key), dict) else value
    return out


def _base_package(dest: Path) -> Path | None:
    """penalopt/ as it was at BASE (git archive), or None where git or the commit is not at hand."""
    try:
        tar = subprocess.run(["git", "-C", str(ROOT), "archive", BASE, "penalopt"], capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    with tarfile.open(fileobj=io.BytesIO(tar.stdout)) as tf:
        tf.extractall(dest, filter="data")
    return dest


_RUN = ("import sys; from penalopt.api import minimize; "
        "minimize(sys.argv[1], overrides=['optimizer.max_evaluations=300'], out=sys.argv[2])")


@pytest.mark.slow
def test_a_single_objective_journal_is_byte_identical_to_the_base_commits(tmp_path):
    """The same study and seed, run by the code of BASE and by this code on this machine: same files."""
    base = _base_package(tmp_path / "base")
    if base is None:
        pytest.skip(f"git or commit {BASE} not available here: nothing to compare with")
    config = str(ROOT / "configs" / "ejector-torque.yaml")
    for code, out in ((base, "old"), (ROOT, "new")):
        env = {**os.environ, "PYTHONPATH": str(code)}
        done = subprocess.run([sys.executable, "-c", _RUN, config, str(tmp_path / out)], env=env, cwd=tmp_path,
                              capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
    old, new = tmp_path / "old", tmp_path / "new"
    assert (old / "evaluations.csv").read_bytes() == (new / "evaluations.csv").read_bytes()
    # the resolved study: the same settings; a setting added since BASE may only appear at its default (null)
    assert _without_new_defaults(yaml.safe_load((old / "study.yaml").read_text()),
                                 yaml.safe_load((new / "study.yaml").read_text())) == yaml.safe_load((old / "study.yaml").read_text())
    assert _history(old / "history.csv") == _history(new / "history.csv")
    assert not (new / "front.csv").exists()


# -- the shipped front against Table I's optima and an ε-constraint computation -----------------
def _epsilon_constraint(study, levels):
    """min max_torque s.t. final_velocity ≥ v, for each v, over designs feasible for both objectives.

    Independent of the border penalty, NSGA-II and the front's code: a 40³ grid of the box evaluated
    by the two single-objective mechanisms, then Nelder–Mead from the best grid design meeting the
    constraint, on the torque with every infeasible or constraint-breaking design at +inf.
    """
    from scipy.optimize import minimize

    torque, velocity = _single("max_torque"), _single("final_velocity")
    lo, hi = study.lower, study.upper

    def both(x):
        a, b = torque.objective.assess(x), velocity.objective.assess(x)
        return a.feasible & b.feasible, a.value, b.value

    axes = [np.linspace(a, b, 40) for a, b in zip(lo, hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    ok, t, v = both(grid)
    out = []
    for level in levels:
        meets = np.flatnonzero(ok & (v >= level))
        x0 = grid[meets[np.argmin(t[meets])]]

        def cost(x, level=level):
            f, tt, vv = both(np.clip(x, lo, hi)[None, :])
            return float(tt[0]) if f[0] and vv[0] >= level and np.all((lo <= x) & (x <= hi)) else np.inf

        step = (hi - lo) / 39
        res = minimize(cost, x0, method="Nelder-Mead",
                       options={"initial_simplex": np.vstack([x0, x0 + np.diag(step)]), "xatol": 1e-7, "fatol": 1e-12})
        res = minimize(cost, res.x, method="Nelder-Mead", options={"xatol": 1e-7, "fatol": 1e-12})  # a restart
        out.append(res.fun)
    return np.array(out)


@pytest.mark.slow
def test_the_ejector_front_spans_table_one_and_meets_the_epsilon_constraint_optima(tmp_path):
    study = _study()
    folder = run_study(study, tmp_path / "front").folder
    with open(folder / "front.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    f = np.array([[float(r["max_torque"]), float(r["final_velocity"])] for r in rows])
    # the two ends against the single-objective optima penalopt finds (README, Table I: 0.1727 N·m, 5.015 m/s)
    assert f[:, 0].min() == pytest.approx(0.1727, rel=0.01)
    assert f[:, 1].max() == pytest.approx(5.015, rel=0.01)
    # the front NSGA-II finds alone (the ends' polish off: the polish's paths fill the front too)
    folder = run_study(_study(["optimizer.polish_ends=false"]), tmp_path / "nsga2").folder
    with open(folder / "front.csv", newline="") as fh:
        f = np.array([[float(r["max_torque"]), float(r["final_velocity"])] for r in csv.DictReader(fh)])
    levels = [4.8, 4.9, 4.95]  # velocities inside the front (its ends: about 4.70 and 5.015 m/s)
    optima = _epsilon_constraint(study, levels)
    for level, t_star in zip(levels, optima):
        assert np.isfinite(t_star)
        # the relative ε-indicator of the front at (t*, v): how far the nearest front design is from
        # dominating the ε-constraint optimum. It measured 0.1–1.6 % over seeds 1–5 (a front of a few
        # thousand evaluations is a sample, with gaps between its designs); 3 % leaves room for the
        # trajectory of another CPU. G, the start, is 50 % off (0.343 N·m, 3.78 m/s).
        gap = np.min(np.maximum(f[:, 0] / t_star - 1.0, (level - f[:, 1]) / level))
        assert gap <= 0.03, (level, t_star, gap)
        # and no front design beats the constrained optimum by more than the NM search's slack
        better = f[(f[:, 1] >= level)][:, 0].min()
        assert better >= t_star * (1 - 1e-3), (level, better, t_star)


# -- looking at it: the front figure and the comparison by hypervolume ---------------------------
def test_front_figure_data_come_from_the_journal_and_a_matrix_is_drawn_for_three_objectives(tmp_path):
    pytest.importorskip("matplotlib")
    from penalopt.front_plot import front_data
    from penalopt.plots import plot_runs

    two = run_study(_study(SMALL), tmp_path / "two").folder
    data = front_data(two)
    ev = read_evaluations(two)
    raw = ev[["raw_value_max_torque", "raw_value_final_velocity"]].to_numpy()
    closed = ~ev["feasible"].to_numpy() & np.isfinite(raw).all(axis=1)
    assert len(data["feasible"]) == int(ev["feasible"].sum()) and len(data["infeasible"]) == int(closed.sum())
    assert data["infeasible"].size  # this run has infeasible designs whose loops closed: they are drawn faded
    g = _study().objective.reference[None, :]
    at_g = [_single(o).objective.assess(g).value[0] for o in ("max_torque", "final_velocity")]
    np.testing.assert_allclose(data["G"], at_g, rtol=1e-12)  # G's star sits at f(G) of each objective
    fourbar = ROOT / "configs" / "fourbar-path.yaml"
    three = run_study(_study(["mechanism.objective=null", "mechanism.objectives=[path_error, transmission, stride]",
                              "optimizer={name: nsga2, pop_size: 12, max_evaluations: 48}"], config=fourbar),
                      tmp_path / "three").folder
    written = plot_runs([two, three], tmp_path / "fig", kind="all")
    names = sorted(p.name for p in written)
    assert names == ["convergence.png", "front-three.png", "front-two.png"]  # no design or slice figure
    # the matrix of three objectives is drawn on a larger canvas than the plane of two
    from PIL import Image

    sizes = {p.name: Image.open(p).size for p in written}
    assert sizes["front-three.png"][0] > sizes["front-two.png"][0]
    single = run_study(_single("max_torque"), tmp_path / "single").folder
    with pytest.raises(Exception, match="not a multi-objective run"):
        plot_runs([single], tmp_path / "fig", kind="front")


def test_compare_ranks_multi_objective_runs_by_hypervolume(tmp_path):
    from penalopt.compare import compare, render

    runs = [run_study(_study(SMALL + [f"seed={s}"]), tmp_path / f"s{s}") for s in (1, 2)]
    records = json.loads(render(compare([r.folder for r in runs]), "json", "auto"))
    text = json.dumps(records)
    assert "hypervolume" in text
    for r in runs:  # each run's best value is its front's hypervolume
        assert json.dumps(r.summary["front"]["hypervolume"]) in text
    # and by distance to the union of their fronts (test_front_distance.py checks the numbers);
    # measured to its own front.csv, a run is at distance 0
    union = {r["folder"]: r for r in records["runs"]}
    assert all(union[str(r.folder)]["igd"] >= 0 and union[str(r.folder)]["front_size"] == r.summary["front"]["size"]
               for r in runs)
    own = compare([r.folder for r in runs], reference_front=runs[0].folder / "front.csv")
    assert own.runs.set_index("folder").loc[str(runs[0].folder), ["igd", "igd_plus"]].tolist() == [0.0, 0.0]


def test_the_report_shows_the_front_and_a_table_naming_each_of_its_points(tmp_path):
    pytest.importorskip("matplotlib")
    import re

    from penalopt.report import html_report

    folder = run_study(_study(SMALL), tmp_path / "run").folder
    page = html_report([folder])
    with open(folder / "front.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert 'alt="front of run"' in page and "data:image/png;base64," in page
    table = page[page.index(f"the front: {len(rows)} designs"):]
    cells = re.findall(r"<tr>(.*?)</tr>", table[: table.index("</table>")])
    got = [re.findall(r"<td[^>]*>(.*?)</td>", c)[:2] for c in cells if "<td" in c]  # the header row has <th>
    # row k of the table is the design numbered k in the figure: front.csv's k-th row
    assert got == [[str(k), r["evaluation"]] for k, r in enumerate(rows, start=1)]
    assert "no design figure" not in page  # a front has no best design to draw: not asked for


def test_two_workers_write_the_journal_of_one(tmp_path):
    one = run_study(_study(SMALL), tmp_path / "one").folder
    two = run_study(_study(SMALL + ["workers=2"]), tmp_path / "two").folder
    for name in ("evaluations.csv", "front.csv"):
        assert (one / name).read_bytes() == (two / name).read_bytes(), name


def test_show_lists_the_fronts_ends_beside_g(tmp_path):
    from penalopt.report import _num, run_tables

    result = run_study(_study(SMALL), tmp_path / "run")
    s = result.summary
    tables = {t.title: t for t in run_tables(s)}
    assert "best design" not in tables  # a front has no single best design
    ends = tables["ends of the front"]
    rows = {r[0]: r for r in ends.rows}
    for j, name in enumerate(["max_torque", "final_velocity"]):  # column 2 + j: the end of objective j
        end = s["front"]["extremes"][name]
        assert [rows[p][2 + j] for p in "xzl"] == [_num(end["design"][p]) for p in "xzl"]
        # row of each objective: its value at every end (the end of objective k in column 2 + k)
        assert [rows[o][2 + j] for o in ("max_torque", "final_velocity")] == \
            [_num(end["values"][o]) for o in ("max_torque", "final_velocity")]
        assert rows[name][4] == _num(s["reference_values"][name])  # G's value of the objective
    run = {r[0]: r[1] for r in tables["run"].rows}
    assert run["f(G)"] == f"{_num(s['reference_values']['max_torque'])} N·m, {_num(s['reference_values']['final_velocity'])} m/s"


@pytest.mark.slow
def test_the_front_figure_and_its_table_render_in_a_headless_browser(tmp_path):
    """The report of a front, loaded in Chromium: the front figure decodes at the size its PNG states, and
    the page shows the table that numbers the figure's points. About 10 s."""
    pytest.importorskip("matplotlib")
    from browser import SKIP_REASON, chromium, data_uri_widths, rendered
    from penalopt.report import html_report

    folder = run_study(_study(SMALL), tmp_path / "run").folder
    page = html_report([folder])
    browser = chromium()
    if browser is None:
        pytest.skip(SKIP_REASON)
    images, dom = rendered(browser, page, tmp_path)
    assert [i["width"] for i in images] == data_uri_widths(page)
    assert images and all(i["complete"] and i["height"] > 100 for i in images)
    assert 'alt="front of run"' in dom
    with open(folder / "front.csv", newline="") as fh:
        n = sum(1 for _ in csv.DictReader(fh))
    assert f"the front: {n} designs" in dom  # the table naming each numbered point, as rendered
