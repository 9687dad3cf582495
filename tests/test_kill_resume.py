"""kill -9 in the middle of a run, then resume: the files end equal to an uninterrupted run's.

The kills are placed by the journal, not by the clock: the test polls history.csv until it holds
N complete iterations, then SIGKILLs the whole process group. Runs last seconds (an ejector ES
of λ = 200 takes about 20 ms per generation), so every kill lands inside the run, and every
resume has something to replay. The torn-journal tests build the damage a kill can leave
(half an iteration written, the last row cut mid-line) deterministically, without a process.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from penalopt.config import load_study
from penalopt.study import build_study, resume_study, run_study
from penalopt.sweep import load_sweep

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
PENALOPT = [sys.executable, "-c", "from penalopt_cli.app import main; main()"]

# 120 generations of λ = 200 (24 000 evaluations): about 2.5 s of run on an idle core
ES_LONG = ["optimizer.max_generations=120", "optimizer.stall_generations=null"]


def _set(overrides: list[str]) -> list[str]:
    return [a for o in overrides for a in ("--set", o)]


def _history(path: Path) -> list[list[str]]:
    with open(path, newline="") as fh:
        return [row[:3] for row in csv.reader(fh)]  # without the wall time


def _complete_rows(path: Path) -> int:
    """Complete data lines of a CSV journal file (a line counts once its newline is written)."""
    try:
        return max(0, path.read_bytes().count(b"\n") - 1)
    except FileNotFoundError:
        return 0


def _start(args: list[str], cwd: Path) -> subprocess.Popen:
    # a process group of its own, so that SIGKILL reaches the whole job (pool workers included)
    return subprocess.Popen(PENALOPT + args, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)


def _kill_when(proc: subprocess.Popen, ready, timeout: float = 120.0, after_s: float = 0.0) -> bool:
    """SIGKILL the group once ``ready()`` holds (polled every 2 ms); False if the run ended first."""
    t0 = time.monotonic()
    while not ready():
        if proc.poll() is not None:
            return False
        if time.monotonic() - t0 > timeout:
            raise AssertionError("the run never reached the kill point")
        time.sleep(0.002)
    if after_s:
        time.sleep(after_s)
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()
    return True


def _reference(config: Path, overrides: list[str], folder: Path) -> dict:
    result = run_study(build_study(load_study(config, overrides), file=str(config)), folder)
    return result.summary


@pytest.mark.slow
def test_es_killed_after_n_iterations_resumes_to_the_uninterrupted_result(tmp_path):
    """Four kills at N = 3, 25 (+ half an iteration), 60, 95 complete generations; 10–25 s with the load."""
    config = CONFIGS / "ejector-torque-es.yaml"
    ref = tmp_path / "ref"
    ref_summary = _reference(config, ES_LONG, ref)
    n_total = ref_summary["n_iterations"]
    assert n_total == 120
    half_iteration_s = 0.5 * ref_summary["wall_time_s"] / n_total
    ref_history = _history(ref / "history.csv")
    ref_rows = (ref / "evaluations.csv").read_bytes().splitlines(keepends=True)

    run = tmp_path / "killed"
    hist = run / "history.csv"
    kills = [(3, 0.0), (25, half_iteration_s), (60, 0.0), (95, 0.0)]
    args = ["run", str(config), "--out", str(run), "-q", *_set(ES_LONG)]
    seen = []  # complete iterations in the journal after each kill
    for n, delay in kills:
        proc = _start(args, tmp_path)
        assert _kill_when(proc, lambda n=n: _complete_rows(hist) >= n, after_s=delay), \
            f"the run ended before {n} iterations: {proc.stderr.read().decode()[-2000:]}"
        assert not (run / "summary.json").exists() or json.loads((run / "summary.json").read_text())["status"] != "completed"
        k = _complete_rows(hist)
        assert n <= k < n_total  # killed inside the run, after at least n generations
        # what the journal holds so far is a prefix of the uninterrupted run's journal
        assert _history(hist)[: k + 1] == ref_history[: k + 1]
        rows = (run / "evaluations.csv").read_bytes().splitlines(keepends=True)
        complete = [r for r in rows if r.endswith(b"\n")]
        assert complete == ref_rows[: len(complete)]
        seen.append(k)
        args = ["run", "--resume", str(run), "-q"]
    assert seen == sorted(seen) and len(set(seen)) == len(seen)  # each resume got further

    done = subprocess.run(PENALOPT + args, cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["resumed"] is True
    # the last resume replayed the generations the last kill left, 200 rows each
    assert summary["replayed_iterations"] == seen[-1]
    assert summary["replayed_evaluations"] == 200 * seen[-1]
    assert (run / "evaluations.csv").read_bytes() == (ref / "evaluations.csv").read_bytes()
    assert _history(run / "history.csv") == ref_history
    for key in ("best", "outcomes", "n_evaluations", "n_iterations", "stop_reason", "model_calls"):
        assert summary[key] == ref_summary[key], key


def _sweep_file(tmp_path: Path, name: str) -> Path:
    data = {
        "name": name,
        "base": str(CONFIGS / "ejector-torque-es.yaml"),
        "output": str(tmp_path / "out"),
        "executor": "local",
        "workers": 2,
        "set": {"optimizer.max_generations": 80, "optimizer.stall_generations": None},
        "axes": {"seed": [1, 2]},  # two points, side by side on the two workers
    }
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.slow
def test_sweep_killed_while_points_run_resumes_them_to_the_uninterrupted_result(tmp_path):
    """Killed while a point is mid-run (its journal holds ≥ 30 generations, no summary), then rerun; 10–40 s."""
    path = _sweep_file(tmp_path, "sw")
    sweep = load_sweep(path)
    points = [p.folder for p in sweep.points]
    for p in sweep.points:  # the uninterrupted runs of the points, in this process
        run_study(build_study(load_study(sweep.base, p.overrides), file=str(sweep.base)), tmp_path / "out" / "ref" / p.key)

    def running_point_with(n):
        def ready():
            return any(_complete_rows(f / "history.csv") >= n and not (f / "summary.json").exists() for f in points)
        return ready

    cut_short: dict[str, int] = {}  # point → complete generations in its journal after the last kill
    for n in (30,):
        proc = subprocess.Popen(PENALOPT + ["sweep", str(path), "-q"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, start_new_session=True)
        assert _kill_when(proc, running_point_with(n)), proc.stderr.read().decode()[-2000:]
        cut_short = {f.name: _complete_rows(f / "history.csv") for f in points
                     if (f / "history.csv").exists() and not (f / "summary.json").exists()}
    assert max(cut_short.values()) >= 30  # the last kill landed inside a point's run
    done = subprocess.run(PENALOPT + ["sweep", str(path), "-q"], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    import pandas as pd

    df = pd.read_csv(tmp_path / "out" / "sw" / "index.csv")
    assert len(df) == 2 and set(df["status"]) == {"completed"}
    for _, row in df.iterrows():
        summary = json.loads((Path(row["folder"]) / "summary.json").read_text())
        if row["point"] in cut_short:  # a point cut short resumes and replays what its journal held
            assert summary["resumed"] is True
            assert summary["replayed_iterations"] == cut_short[row["point"]]
            assert summary["replayed_evaluations"] == 200 * cut_short[row["point"]]
        mine = Path(row["folder"]) / "evaluations.csv"
        theirs = tmp_path / "out" / "ref" / row["point"] / "evaluations.csv"
        assert mine.read_bytes() == theirs.read_bytes(), row["point"]
        assert _history(Path(row["folder"]) / "history.csv") == _history(theirs.parent / "history.csv")


# -- torn journals, built deterministically -------------------------------------------------
TORN_CASES = {
    # (config, overrides, iterations kept whole)
    "es": (CONFIGS / "ejector-torque-es.yaml", ["optimizer.max_generations=8", "optimizer.stall_generations=null",
                                                 "optimizer.offspring=40", "optimizer.parents=6"], 5),
    "ga": (CONFIGS / "ejector-torque-ga.yaml", ["optimizer.max_generations=8", "optimizer.stall_generations=null",
                                                 "optimizer.population=30"], 5),
    # the simplex asks for one design per batch, several batches per iteration
    "simplex": (CONFIGS / "ejector-torque.yaml", ["optimizer.max_evaluations=150"], 12),
}


def _tear(folder: Path, keep: int, damage: str) -> tuple[int, int]:
    """Leave the journal as a kill during iteration keep + 1 can: (rows kept, rows that must go)."""
    (folder / "summary.json").unlink()
    hist = (folder / "history.csv").read_bytes().splitlines(keepends=True)
    lines = (folder / "evaluations.csv").read_bytes().splitlines(keepends=True)
    header, rows = lines[0], lines[1:]
    iteration = [int(r.split(b",")[2]) for r in rows]
    kept = [r for r, i in zip(rows, iteration) if i <= keep]
    nxt = [r for r, i in zip(rows, iteration) if i == keep + 1]
    assert len(nxt) >= 2, "the torn iteration needs two rows at least"
    if damage == "half an iteration, last row cut":
        tail = nxt[: len(nxt) // 2] + [nxt[len(nxt) // 2][: len(nxt[len(nxt) // 2]) // 2]]
        hist_tail = [hist[keep + 1][:5]]  # the next history row half written too
        whole = len(nxt) // 2
    else:  # "a whole iteration without its history row" (killed between the two flushes)
        tail = nxt
        hist_tail = []
        whole = len(nxt)
    (folder / "evaluations.csv").write_bytes(header + b"".join(kept + tail))
    (folder / "history.csv").write_bytes(b"".join(hist[: keep + 1] + hist_tail))
    return len(kept), whole


@pytest.mark.parametrize("damage", ["half an iteration, last row cut", "a whole iteration without its history row"])
@pytest.mark.parametrize("case", sorted(TORN_CASES))
def test_a_torn_journal_resumes_byte_for_byte(tmp_path, case, damage):
    config, overrides, keep = TORN_CASES[case]
    ref = tmp_path / "ref"
    ref_summary = _reference(config, overrides, ref)
    assert ref_summary["n_iterations"] > keep + 1
    run = tmp_path / "torn"
    shutil.copytree(ref, run)
    kept, dropped = _tear(run, keep, damage)
    result = resume_study(run)
    s = result.summary
    assert s["status"] == "completed" and s["resumed"] is True
    assert (s["replayed_iterations"], s["replayed_evaluations"], s["discarded_evaluations"]) == (keep, kept, dropped)
    assert (run / "evaluations.csv").read_bytes() == (ref / "evaluations.csv").read_bytes()
    assert _history(run / "history.csv") == _history(ref / "history.csv")
    assert s["best"] == ref_summary["best"] and s["outcomes"] == ref_summary["outcomes"]


def test_a_fresh_run_says_it_replayed_nothing_and_numbers_its_batches(tmp_path):
    config, overrides, _ = TORN_CASES["es"]
    s = _reference(config, overrides, tmp_path / "r")
    assert s["resumed"] is False
    assert (s["replayed_iterations"], s["replayed_evaluations"], s["discarded_evaluations"]) == (0, 0, 0)
    with open(tmp_path / "r" / "evaluations.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    # the ES asks for one batch per generation: batch k (from 0) is generation k + 1, rows numbered from 0
    assert [int(r["evaluation"]) for r in rows] == list(range(len(rows)))
    assert all(int(r["batch"]) == int(r["iteration"]) - 1 for r in rows)
    _, simplex_overrides, _ = TORN_CASES["simplex"]
    _reference(TORN_CASES["simplex"][0], simplex_overrides, tmp_path / "s")
    with open(tmp_path / "s" / "evaluations.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["batch"]) for r in rows] == list(range(len(rows)))  # the simplex: one design per batch


def test_closing_the_journal_closes_its_files(tmp_path):
    from penalopt.journal import Journal

    j = Journal(tmp_path, ["x", "z", "l"])
    handles = j.sink.handles
    assert len(handles) == 2 and not any(fh.closed for fh in handles)  # evaluations.csv, history.csv
    j.close()
    assert all(fh.closed for fh in handles)


@pytest.mark.parametrize("damage", ["evaluations header of other parameters", "evaluations empty",
                                    "history header changed", "history empty"])
def test_a_journal_that_is_not_this_runs_is_refused(tmp_path, damage):
    from penalopt.errors import OutputError

    config, overrides, _ = TORN_CASES["es"]
    run = tmp_path / "r"
    _reference(config, overrides, run)
    (run / "summary.json").unlink()
    name = "evaluations.csv" if damage.startswith("evaluations") else "history.csv"
    text = (run / name).read_text()
    if damage.endswith("empty"):
        text = ""
    else:
        header, rest = text.split("\n", 1)
        text = header.replace("iteration", "iter", 1).replace(",x,", ",xx,") + "\n" + rest
    (run / name).write_text(text)
    with pytest.raises(OutputError, match="cannot resume"):
        resume_study(run)
