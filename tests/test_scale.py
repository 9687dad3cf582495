"""Scale: workers, sweeps on a process pool and on a real Dask LocalCluster (the killed sweep: test_kill_resume.py)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd
import pytest
import yaml

from penalopt.config import load_study
from penalopt.study import build_study, run_study
from penalopt.sweep import load_sweep, run_sweep

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def test_results_are_identical_for_one_and_two_workers(tmp_path):
    """Each design's record depends on that design alone, so the journal cannot depend on N."""
    folders = []
    for workers in (1, 2):
        spec = load_study(CONFIGS / "ejector-velocity-ga.yaml", [
            f"workers={workers}", "optimizer.max_generations=6", "optimizer.population=40",
            "optimizer.stall_generations=null"])
        run_study(build_study(spec, file="x"), tmp_path / f"w{workers}")
        folders.append(tmp_path / f"w{workers}")
    a, b = ((f / "evaluations.csv").read_bytes() for f in folders)
    assert a == b
    assert len(a.splitlines()) == 6 * 40 + 1


def test_hunt_population_is_identical_for_one_and_two_workers(tmp_path):
    folders = []
    for workers in (1, 2):
        spec = load_study(CONFIGS / "hunt-es.yaml", [
            f"workers={workers}", "optimizer.max_generations=2", "optimizer.offspring=24", "optimizer.parents=4",
            "mechanism.options.grid=3"])
        run_study(build_study(spec, file="x"), tmp_path / f"w{workers}")
        folders.append(tmp_path / f"w{workers}")
    assert (folders[0] / "evaluations.csv").read_bytes() == (folders[1] / "evaluations.csv").read_bytes()


def _sweep_file(tmp_path: Path, executor: str, workers: int = 2, name: str = "sw") -> Path:
    data = {
        "name": name,
        "base": str(CONFIGS / "ejector-torque-ga.yaml"),
        "output": str(tmp_path / "out"),
        "executor": executor,
        "workers": workers,
        "set": {"optimizer.max_generations": 8, "optimizer.population": 30, "optimizer.stall_generations": None},
        "axes": {"seed": [1, 2], "penalty.slope": [50.0, 100.0]},
    }
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _index(tmp_path: Path, name: str = "sw") -> pd.DataFrame:
    return pd.read_csv(tmp_path / "out" / name / "index.csv")


def test_local_sweep_runs_every_point_and_a_rerun_skips_them(tmp_path):
    sweep = load_sweep(_sweep_file(tmp_path, "local"))
    index, ran, skipped = run_sweep(sweep)
    assert (ran, skipped) == (4, 0)
    df = _index(tmp_path)
    assert len(df) == 4 and set(df["status"]) == {"completed"}
    assert sorted(zip(df["seed"], df["penalty.slope"])) == [(1, 50.0), (1, 100.0), (2, 50.0), (2, 100.0)]
    for _, row in df.iterrows():  # the index repeats what each point's summary says
        summary = json.loads((Path(row["folder"]) / "summary.json").read_text())
        assert summary["best"]["value"] == pytest.approx(row["best_value"], rel=1e-12)
        assert summary["n_evaluations"] == row["n_evaluations"] == 8 * 30
    stamps = {p: (Path(p) / "summary.json").stat().st_mtime_ns for p in df["folder"]}
    _, ran, skipped = run_sweep(load_sweep(_sweep_file(tmp_path, "local")))
    assert (ran, skipped) == (0, 4)
    assert stamps == {p: (Path(p) / "summary.json").stat().st_mtime_ns for p in df["folder"]}


def test_sweep_on_a_real_dask_local_cluster(tmp_path):
    pytest.importorskip("distributed")
    local = _sweep_file(tmp_path, "local", name="ref")
    run_sweep(load_sweep(local))
    sweep = load_sweep(_sweep_file(tmp_path, "dask"))
    _, ran, _ = run_sweep(sweep)  # starts a LocalCluster: scheduler and 2 worker processes on 127.0.0.1
    assert ran == 4
    df = _index(tmp_path)
    assert len(df) == 4 and set(df["status"]) == {"completed"}
    for _, row in df.iterrows():  # the cluster's results are the local pool's, byte for byte
        ref = tmp_path / "out" / "ref" / row["point"] / "evaluations.csv"
        assert (Path(row["folder"]) / "evaluations.csv").read_bytes() == ref.read_bytes()


def test_sweep_axis_naming_no_field_is_refused_before_anything_runs(tmp_path):
    from penalopt.errors import ConfigError

    path = _sweep_file(tmp_path, "local")
    data = yaml.safe_load(path.read_text())
    data["axes"] = {"penalty.slop": [1, 2]}
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="slop"):
        load_sweep(path)
    assert not (tmp_path / "out").exists()


def test_the_hunt_kernel_can_be_called_from_several_threads():
    """A Dask worker with several threads calls the kernel concurrently: same values, no abort."""
    import threading

    import numpy as np

    from penalopt.mechanisms import AssemblySettings, HuntPlatform

    mech = HuntPlatform("gdi", AssemblySettings(), {"grid": 3})
    g = np.array([[300.0, 200.0, 200.0, 100.0, 100.0, 50.0, 10.0, 10.0, 10.0, 0.01]])
    expected = mech.evaluate(g).raw_value[0]
    values: list[float] = []

    def work():
        for _ in range(10):
            values.extend(mech.evaluate(np.repeat(g, 4, axis=0)).raw_value.tolist())

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(values) == 3 * 10 * 4 and set(values) == {expected}  # bit-identical in every thread


def _evaluate_in_child(queue, mech, x):
    queue.put((mech.evaluate(x).value.tolist(), mech.evaluate(x[:1]).value.tolist(), mech.margin(x)[0].tolist()))


def test_a_child_forked_after_the_threaded_kernels_ran_evaluates_the_same():
    """GNU OpenMP (the threading layer where numba has it) aborts a forked child that launches a
    parallel kernel once the parent has used it ("fork() called from a process already using GNU
    OpenMP"); a user's fork-based pool must still work: the child runs the serial kernels, with
    the same values bit for bit (batch, single design, margin)."""
    import multiprocessing

    import numpy as np

    from penalopt.mechanisms import AssemblySettings, HuntPlatform

    mech = HuntPlatform("gdi", AssemblySettings(eps={"det": 1e-3}), {"grid": 3})
    g = np.array([300.0, 200.0, 200.0, 100.0, 100.0, 50.0, 10.0, 10.0, 10.0, 0.01])
    x = np.vstack([g, g * 1.01, g * [1, 1, 1, 1, 1, 1, 1, 6, 1, 1]])  # the last one does not assemble
    expected = (mech.evaluate(x).value.tolist(), mech.evaluate(x[:1]).value.tolist(), mech.margin(x)[0].tolist())
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_evaluate_in_child, args=(queue, mech, x))
    child.start()
    child.join(240)  # the serial kernels compile in the child (not cached on disk): seconds
    assert child.exitcode == 0
    got = queue.get(timeout=5)
    np.testing.assert_array_equal(np.array(got[0]), np.array(expected[0]))
    assert got[1] == expected[1] and got[2] == expected[2]


def _compile_in_a_worker() -> str:
    """A pool worker's life: penalopt (and numba) imported, the worker set up, then a kernel
    compiled there (a cold cache, or a kernel the parent never ran)."""
    import numba

    from penalopt.parallel import _init_worker

    _init_worker(dict, 1)
    return "compiled %d" % numba.njit(lambda x: x + 1)(1)


def test_a_worker_can_compile_after_its_threads_are_set():
    # the worker once set NUMBA_NUM_THREADS after numba had read it: its first compilation then
    # failed ("Cannot set NUMBA_NUM_THREADS ... once the threads have been launched"), as the
    # first parallel Hunt run on a cold cache did
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    env = {k: os.environ.pop(k) for k in ["NUMBA_NUM_THREADS"] if k in os.environ}
    try:
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
            assert pool.submit(_compile_in_a_worker).result(timeout=120) == "compiled 2"
    finally:
        os.environ.update(env)
