"""Sweeps: one base study, axes to vary, one run folder per point, an index of them all.

A sweep file::

    name: hunt-optimizers
    base: hunt.yaml              # relative to the sweep file
    output: results/sweeps       # the sweep folder is OUTPUT/NAME
    executor: local              # local (process pool) | dask
    workers: 2                   # local processes, or LocalCluster workers
    scheduler: null              # dask: address of a running scheduler; null starts a LocalCluster
    set: {optimizer.max_evaluations: 2000}   # applied to every point
    axes:                        # the cartesian product of these lists
      optimizer:                 # a value may be a whole mapping
        - {name: simplex, max_evaluations: 3000}
        - {name: ga, max_generations: 50}
      seed: [1, 2, 3]

Every point is validated (as the study it becomes) before anything runs. On a
rerun, a point whose folder holds a completed summary.json is skipped and a
point that was cut short resumes from its journal; the index (index.csv) is
rewritten atomically after each finished point.
"""

from __future__ import annotations

import ast
import csv
import itertools
import json
import multiprocessing
import os
import re
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Literal

import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .atomic import atomic_write_text, check_writable
from .config import _pydantic_error, load_yaml
from .errors import ConfigError
from .runfolder import read_last_iteration, read_summary_or_none, run_status
from .schema import HISTORY


class SweepSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
    base: str
    output: str = "results/sweeps"
    executor: Literal["local", "dask"] = "local"
    workers: int = Field(1, ge=1, le=1024)
    scheduler: str | None = None
    set: dict[str, Any] = Field(default_factory=dict)
    axes: dict[str, list[Any]] = Field(min_length=1)


@dataclass
class SweepPoint:
    key: str  # folder name, from the axis values
    values: dict[str, Any]
    overrides: list[str]
    folder: Path
    max_evaluations: int | None = None  # the point's budgets, for progress displays
    max_generations: int | None = None


@dataclass
class Sweep:
    spec: SweepSpec
    file: Path
    base: Path
    folder: Path
    points: list[SweepPoint]


def _slug(values: dict[str, Any]) -> str:
    parts = []
    for path, value in values.items():
        if isinstance(value, dict):  # e.g. a whole optimizer mapping: named by its name
            value = value.get("name", "-".join(f"{k}{v}" for k, v in sorted(value.items())))
        leaf = path.split(".")[-1] if path.split(".")[-1] != "name" else path.replace(".", "-")
        parts.append(f"{leaf}-{value}")
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", "_".join(parts))


def _yaml_value(v: Any) -> str:
    return json.dumps(v)  # JSON is YAML: the override parser reads it back exactly


def load_sweep(path: str | Path) -> Sweep:
    from .config import load_study
    from .study import build_study, check_reference

    path = Path(path)
    data = load_yaml(path)
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise _pydantic_error(exc, str(path), allowed={"": list(SweepSpec.model_fields)}) from None
    base = (path.parent / spec.base).resolve() if not Path(spec.base).is_absolute() else Path(spec.base)
    if not base.is_file():
        raise ConfigError(f"base study {spec.base!r} not found (looked for {base})", file=str(path), field="base")
    for axis, values in spec.axes.items():
        if not values:
            raise ConfigError("an axis needs at least one value", file=str(path), field=f"axes.{axis}")
    folder = Path(spec.output) / spec.name
    common = [f"{k}={_yaml_value(v)}" for k, v in spec.set.items()]
    points: list[SweepPoint] = []
    seen: set[str] = set()
    for combo in itertools.product(*spec.axes.values()):
        values = dict(zip(spec.axes, combo))
        overrides = common + [f"{k}={_yaml_value(v)}" for k, v in values.items()]
        key = _slug(values)
        if key in seen:
            raise ConfigError(f"two points share the folder name {key!r}: make the axis values distinct", file=str(path), field="axes")
        seen.add(key)
        # every point is checked as the study it becomes: an axis naming no field of the
        # study fails here (the schema refuses unknown keys), before anything runs
        try:
            study = build_study(load_study(base, overrides), file=str(base))
            check_reference(study)
        except ConfigError as exc:
            raise ConfigError(f"point {key}: {exc}", file=str(path), field="axes") from None
        points.append(SweepPoint(key, values, overrides, folder / key, study.termination.max_evaluations,
                                 study.termination.max_generations))
    check_writable(folder)
    return Sweep(spec, path, base, folder, points)


def point_complete(point: SweepPoint) -> bool:
    return run_status(point.folder) == "completed"


@dataclass
class PointState:
    """Where one point of a running sweep stands, read from its run folder."""

    key: str
    state: Literal["done", "running", "waiting"]
    iteration: int = 0
    evaluations: int = 0
    best_value: float | None = None
    wall_s: float = 0.0
    max_evaluations: int | None = None
    max_generations: int | None = None


def point_states(sweep: Sweep, since: float) -> list[PointState]:
    """Every point's state: done (a completed summary), running (its journal written since
    ``since``, a time.time() value, and no completed summary) or waiting."""
    states = []
    for p in sweep.points:
        if point_complete(p):
            state = "done"
        else:
            try:
                state = "running" if (p.folder / HISTORY).stat().st_mtime >= since else "waiting"
            except OSError:
                state = "waiting"
        last = read_last_iteration(p.folder) if state != "waiting" else None
        if last is None:
            states.append(PointState(p.key, state, max_evaluations=p.max_evaluations, max_generations=p.max_generations))
        else:
            states.append(PointState(p.key, state, int(last["iteration"]), int(last["evaluations"]), last["best_value"],
                                     last["wall_s"], p.max_evaluations, p.max_generations))
    return states


def run_point(base: str, overrides: list[str], folder: str, threads: int = 1) -> dict[str, Any]:
    """Run one point as a study (in whatever process or cluster worker runs it).

    ``threads`` caps the compiled kernels' threads, so that points running side by side
    share the cores instead of fighting over them; the caller's thread count is restored after
    the point (numba's count belongs to the calling thread, which outlives the point where the
    point runs in-process).
    """
    import numba

    previous = numba.get_num_threads()
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    try:
        return _run_point(base, overrides, folder)
    finally:
        numba.set_num_threads(previous)


def _run_point(base: str, overrides: list[str], folder: str) -> dict[str, Any]:
    from .config import load_study
    from .study import build_study, run_study

    folder_path = Path(folder)
    summary_path = folder_path / "summary.json"
    if summary_path.is_file():
        # a worker killed after the point finished but before it reported back: the retry
        # finds the completed run and reports it (resuming it would be refused)
        try:
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            summary = {}
        if summary.get("status") == "completed":
            return summary
    if (folder_path / "study.yaml").is_file() and (folder_path / "history.csv").is_file():
        # a point that was cut short (crash, kill, Ctrl-C) continues from its journal
        from .study import resume_study

        return resume_study(folder_path).summary
    study = build_study(load_study(base, overrides), file=base)
    result = run_study(study, folder_path, force=True)
    return result.summary


INDEX = "index.csv"


def _axis_cell(value: Any) -> str:
    """An axis value as the index writes it: a string as is, anything else (numbers, mappings) as JSON."""
    return value if isinstance(value, str) else json.dumps(value)


def _index_row(point: SweepPoint, summary: dict[str, Any] | None) -> dict[str, Any]:
    # the columns between "point" and "folder" are the axes, in the sweep file's order (read_index_axes)
    row: dict[str, Any] = {"point": point.key, **{k: _axis_cell(v) for k, v in point.values.items()},
                           "folder": str(point.folder)}
    if summary is None:
        row.update(status="pending")
        return row
    best = summary.get("best") or {}
    row.update(status=summary.get("status"), best_value=best.get("value"), best_feasible=best.get("feasible"),
               n_evaluations=summary.get("n_evaluations"), evaluations_to_best=summary.get("evaluations_to_best"),
               wall_time_s=summary.get("wall_time_s"), stop_reason=summary.get("stop_reason"))
    for name, value in (best.get("design") or {}).items():
        row[f"best_{name}"] = value
    return row


def write_index(sweep: Sweep, summaries: dict[str, dict[str, Any] | None]) -> Path:
    rows = [_index_row(p, summaries.get(p.key)) for p in sweep.points]
    path = sweep.folder / INDEX
    atomic_write_text(path, pd.DataFrame(rows).to_csv(index=False))
    return path


def read_index_axes(folder: str | Path) -> dict[str, dict[str, Any]] | None:
    """Each point's axis values (point key → {axis: value}) from the index in the sweep folder
    ``folder``; None where there is no sweep index. A value is the text the index holds (a number
    as the sweep file wrote it), a mapping or list read back from its JSON."""
    path = Path(folder) / INDEX
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError):
        return None
    header = rows[0] if rows else []
    if "point" not in header or "folder" not in header or header.index("point") > header.index("folder"):
        return None
    first, end = header.index("point"), header.index("folder")
    axes = header[first + 1:end]
    return {row[first]: {a: _axis_value(text) for a, text in zip(axes, row[first + 1:end])}
            for row in rows[1:] if len(row) >= end}


def _axis_value(text: str) -> Any:
    if text and text[0] in "{[":
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            try:  # an index written before mappings were written as JSON (Python's repr)
                return ast.literal_eval(text)
            except (ValueError, SyntaxError):
                pass
    return text


def run_sweep(sweep: Sweep, *, progress: Callable[[str], None] | None = None, poll: Callable[[], None] | None = None,
              poll_s: float = 0.5) -> tuple[Path, int, int]:
    """Run every point that is not complete yet. Returns (index path, points run, points skipped).

    ``progress`` is told of finished points; ``poll`` (if given) is called about every
    ``poll_s`` seconds while points run, e.g. to show their state (point_states).
    """
    say = progress or (lambda _msg: None)
    tick = poll or (lambda: None)
    sweep.folder.mkdir(parents=True, exist_ok=True)
    summaries: dict[str, dict[str, Any] | None] = {}
    todo: list[SweepPoint] = []
    for p in sweep.points:
        if point_complete(p):
            summaries[p.key] = read_summary_or_none(p.folder)
        else:
            summaries[p.key] = None
            todo.append(p)
    skipped = len(sweep.points) - len(todo)
    if skipped:
        say(f"{skipped} point(s) already complete, skipped")
    write_index(sweep, summaries)
    if not todo:
        return sweep.folder / INDEX, 0, skipped
    threads = max(1, (os.cpu_count() or 1) // sweep.spec.workers)
    args = [(str(sweep.base), p.overrides, str(p.folder), threads) for p in todo]
    by_folder = {str(p.folder): p for p in todo}
    if sweep.spec.executor == "local":
        # spawn: validating the points already ran numba's threads here (see parallel.py)
        with ProcessPoolExecutor(max_workers=sweep.spec.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(run_point, *a): a[2] for a in args}
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
                for fut in finished:
                    p = by_folder[futures[fut]]
                    summaries[p.key] = fut.result()
                    write_index(sweep, summaries)
                    say(f"done {p.key}: {summaries[p.key]['best']['value']:.6g}")
                tick()
    else:
        _run_dask(sweep, args, by_folder, summaries, say, tick, poll_s)
    return sweep.folder / INDEX, len(todo), skipped


def _run_dask(sweep: Sweep, args, by_folder, summaries, say, tick, poll_s: float) -> None:
    try:
        from distributed import Client, LocalCluster, wait as dask_wait
    except ImportError:
        raise ConfigError("executor: dask needs the dask extra: pip install 'penalopt[dask]'", file=str(sweep.file),
                          field="executor") from None
    cluster = None
    if sweep.spec.scheduler:
        client = Client(sweep.spec.scheduler)
    else:
        cluster = LocalCluster(n_workers=sweep.spec.workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
    try:
        futures = [client.submit(run_point, *a, key=f"penalopt-{Path(a[2]).name}", pure=False) for a in args]
        folder_of = {f.key: a[2] for f, a in zip(futures, args)}
        pending = set(futures)
        while pending:
            try:
                dask_wait(list(pending), timeout=poll_s, return_when="FIRST_COMPLETED")
            except TimeoutError:
                pass
            for fut in [f for f in pending if f.done()]:
                pending.discard(fut)
                p = by_folder[folder_of[fut.key]]
                summaries[p.key] = fut.result()
                write_index(sweep, summaries)
                say(f"done {p.key}: {summaries[p.key]['best']['value']:.6g}")
            tick()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
