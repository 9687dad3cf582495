"""A sweep on a Dask LocalCluster survives a worker process killed in the middle of a point."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from penalopt.sweep import load_sweep, run_sweep

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def _sweep_file(tmp_path: Path, executor: str, name: str) -> Path:
    data = {
        "name": name,
        "base": str(CONFIGS / "ejector-torque-ga.yaml"),
        "output": str(tmp_path / "out"),
        "executor": executor,
        "workers": 1,
        # long enough (a few seconds a point) to be caught in the middle
        "set": {"optimizer.max_generations": 80, "optimizer.population": 100, "optimizer.stall_generations": None},
        "axes": {"seed": [1, 2]},
    }
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.slow  # ~30 s on a quiet machine (2 min at load 17): two sweeps, a cluster start, a restart
def test_a_worker_killed_mid_point_gives_the_undisturbed_journals(tmp_path):
    pytest.importorskip("distributed")
    psutil = pytest.importorskip("psutil")
    run_sweep(load_sweep(_sweep_file(tmp_path, "local", "ref")))
    sweep = load_sweep(_sweep_file(tmp_path, "dask", "sw"))
    first = sweep.points[0].folder
    killed: list[int] = []

    def kill_mid_point():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            journal, summary = first / "evaluations.csv", first / "summary.json"
            if journal.is_file() and journal.stat().st_size > 150_000 and not summary.is_file():
                # the cluster's worker processes are this process's children (the nannies run here)
                for child in psutil.Process().children(recursive=True):
                    if "spawn_main" in " ".join(child.cmdline()):  # not the resource tracker
                        os.kill(child.pid, signal.SIGKILL)
                        killed.append(child.pid)
                return
            time.sleep(0.01)

    watcher = threading.Thread(target=kill_mid_point, daemon=True)
    watcher.start()
    _, ran, _ = run_sweep(sweep)
    watcher.join()
    assert killed, "no worker was killed in the middle of the first point"
    assert ran == 2
    index = pd.read_csv(sweep.folder / "index.csv")
    assert set(index["status"]) == {"completed"}
    for p in sweep.points:  # Dask ran the point again on a fresh worker, which resumed its journal
        ref = tmp_path / "out" / "ref" / p.key / "evaluations.csv"
        assert (p.folder / "evaluations.csv").read_bytes() == ref.read_bytes()
    resumed = [yaml.safe_load((p.folder / "summary.json").read_text()).get("resumed") for p in sweep.points]
    assert resumed[0] is True


def test_a_retried_point_that_had_finished_reports_its_run(tmp_path):
    # a worker may die after the point's summary is written but before the result reaches the
    # scheduler; Dask's retry must then report that run, not fail on "already complete"
    from penalopt.sweep import run_point

    base = str(CONFIGS / "ejector-torque-ga.yaml")
    overrides = ["optimizer.max_generations=3", "optimizer.population=20", "optimizer.stall_generations=null"]
    first = run_point(base, overrides, str(tmp_path / "p"))
    stamp = (tmp_path / "p" / "evaluations.csv").stat().st_mtime_ns
    again = run_point(base, overrides, str(tmp_path / "p"))
    assert again == first and first["status"] == "completed"
    assert (tmp_path / "p" / "evaluations.csv").stat().st_mtime_ns == stamp


def test_a_point_run_in_process_leaves_the_callers_thread_count_as_it_was(tmp_path):
    # run_point caps numba's threads for its point; run in the caller's thread (a test, a user's
    # script), the cap once stayed, and every kernel after it ran on one thread
    import numba

    from penalopt.sweep import run_point

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one thread in all: nothing to restore")
    before = numba.get_num_threads()
    base = str(CONFIGS / "ejector-torque-ga.yaml")
    run_point(base, ["optimizer.max_generations=2", "optimizer.population=10", "optimizer.stall_generations=null"],
              str(tmp_path / "p"), threads=1)
    assert numba.get_num_threads() == before
