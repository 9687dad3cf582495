"""Result files: the evaluation journal, the iteration history and the summary.

evaluations.csv and history.csv grow as the run goes and are flushed at the end
of every iteration, so a crash keeps the work done so far. summary.json (and
any other file written whole) is written atomically: a temporary file in the
same folder, fsync, then rename over the target, so a reader never sees half a
summary.
"""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .errors import OutputError
from .penalty import EvaluationBatch, reason_code

SUMMARY = "summary.json"
EVALUATIONS = "evaluations.csv"
HISTORY = "history.csv"
STUDY_COPY = "study.yaml"


def atomic_write_text(path: Path, text: str) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(path.parent)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_json(path: Path, data: Any) -> None:
    atomic_write_text(path, json.dumps(jsonable(data), indent=2, ensure_ascii=False) + "\n")


def jsonable(obj: Any) -> Any:
    """Plain JSON types; non-finite floats become null (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def check_writable(folder: Path) -> None:
    """Fail early (before anything is written) if ``folder`` cannot be created and written."""
    folder = Path(folder)
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise OutputError(f"output folder {folder}: {probe} exists and is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {folder}: {probe} is not writable")


def claim_run_folder(folder: Path, *, exact: bool, force: bool = False) -> Path:
    """Create the run folder atomically (mkdir) so two runs never share one.

    With ``exact`` the folder must be new or empty (or ``force`` given); otherwise
    a taken name gets a numbered suffix (-2, -3, …).
    """
    folder = Path(folder)
    check_writable(folder)
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"output folder {folder}: cannot create it ({exc.strerror})") from None
    candidates = [folder] if exact else [folder] + [folder.with_name(f"{folder.name}-{i}") for i in range(2, 10_000)]
    for cand in candidates:
        try:
            cand.mkdir()
            return cand
        except FileExistsError:
            if exact:
                if not cand.is_dir():
                    raise OutputError(f"output folder {cand} exists and is not a folder") from None
                if force or not any(cand.iterdir()):
                    for name in (SUMMARY, EVALUATIONS, HISTORY, STUDY_COPY):
                        (cand / name).unlink(missing_ok=True)
                    return cand
                raise OutputError(f"output folder {cand} already holds a run; pick another --out, or pass --force to replace it") from None
        except OSError as exc:
            raise OutputError(f"output folder {cand}: cannot create it ({exc.strerror})") from None
    raise OutputError(f"output folder {folder}: no free name left")


def _fmt(x: Any) -> str:
    if isinstance(x, (bool, np.bool_)):
        return "true" if x else "false"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        f = float(x)
        return repr(f) if math.isfinite(f) else ("" if math.isnan(f) else repr(f))
    return str(x)


class Journal:
    """Writes every evaluation and every iteration as it happens, and counts outcomes."""

    def __init__(self, folder: Path, names: list[str]):
        self.folder = Path(folder)
        self.names = names
        self._eval_fh = open(self.folder / EVALUATIONS, "w", encoding="utf-8", newline="")
        self._hist_fh = open(self.folder / HISTORY, "w", encoding="utf-8", newline="")
        self._eval = csv.writer(self._eval_fh, lineterminator="\n")
        self._hist = csv.writer(self._hist_fh, lineterminator="\n")
        self._eval.writerow(evaluation_columns(names))
        self._hist.writerow(HISTORY_COLUMNS)
        self.n = 0
        self.model_calls = 0
        self.outcomes: Counter[str] = Counter()
        self.best: dict[str, Any] | None = None
        self._best_cost = math.inf
        self.iteration = 0

    def write_batch(self, batch: EvaluationBatch) -> None:
        rows = []
        for i in range(len(batch)):
            rows.append(
                [self.n + i, self.iteration + 1]
                + [_fmt(v) for v in batch.designs[i]]
                + [_fmt(batch.value[i]), _fmt(batch.raw_value[i]), _fmt(batch.cost[i]), _fmt(bool(batch.feasible[i])),
                   batch.reason[i], _fmt(batch.distance[i])]
                + [_fmt(v) for v in batch.border[i]]
                + [_fmt(batch.border_value[i]), _fmt(batch.nr_iterations[i]), _fmt(batch.model_calls[i])]
            )
            self.outcomes["feasible" if batch.feasible[i] else reason_code(batch.reason[i])] += 1
        self._eval.writerows(rows)
        costs = np.where(np.isfinite(batch.cost), batch.cost, np.inf)
        j = int(np.argmin(costs))
        if costs[j] < self._best_cost:
            self._best_cost = float(costs[j])
            self.best = {
                "design": dict(zip(self.names, batch.designs[j].tolist())),
                "value": float(batch.value[j]),
                "raw_value": float(batch.raw_value[j]),
                "feasible": bool(batch.feasible[j]),
                "reason": batch.reason[j],
                "evaluation": self.n + j,
                "iteration": self.iteration + 1,
            }
        self.n += len(batch)
        self.model_calls += int(batch.model_calls.sum())

    def write_iteration(self, iteration: int, evaluations: int, best_value: float, wall_s: float) -> None:
        self.iteration = iteration
        self._hist.writerow([iteration, evaluations, _fmt(best_value), _fmt(round(wall_s, 6))])
        self.flush()

    def flush(self) -> None:
        for fh in (self._eval_fh, self._hist_fh):
            fh.flush()
            os.fsync(fh.fileno())

    def close(self) -> None:
        for fh in (self._eval_fh, self._hist_fh):
            if not fh.closed:
                fh.flush()
                os.fsync(fh.fileno())
                fh.close()


HISTORY_COLUMNS = ["iteration", "evaluations", "best_value", "wall_s"]


def evaluation_columns(names: Iterable[str]) -> list[str]:
    names = list(names)
    return (["evaluation", "iteration"] + names
            + ["value", "raw_value", "cost", "feasible", "reason", "distance"]
            + [f"border_{n}" for n in names] + ["border_value", "nr_iterations", "model_calls"])


def read_summary(folder: Path) -> dict[str, Any]:
    path = Path(folder) / SUMMARY
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise OutputError(f"{folder}: no {SUMMARY} (not a result folder, or the run has not finished)") from None
    except json.JSONDecodeError as exc:
        raise OutputError(f"{path}: not valid JSON ({exc.msg})") from None
