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
from typing import Any, BinaryIO, Callable, Iterable

import numpy as np

from .errors import OutputError
from .penalty import EvaluationBatch, reason_code

SUMMARY = "summary.json"
EVALUATIONS = "evaluations.csv"
HISTORY = "history.csv"
STUDY_COPY = "study.yaml"


def atomic_write(path: Path, write: Callable[[BinaryIO], None]) -> None:
    """Write a file whole or not at all: a temporary file beside it, fsync, rename over it."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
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


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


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
    """Writes every evaluation and every iteration as it happens, and counts outcomes.

    The journal is also the checkpoint. A resumed run replays its optimiser from
    the start with the same seed; every batch the optimiser asks for is answered
    from the journal (after checking that the designs are bit-for-bit the ones
    recorded) until the journal runs out, and computed from then on. No optimiser
    state is pickled: the CSV rows are the state, and any optimiser resumes.
    """

    def __init__(self, folder: Path, names: list[str], *, resume: bool = False):
        self.folder = Path(folder)
        self.names = names
        self.n = 0
        self.batches = 0
        self.model_calls = 0
        self.outcomes: Counter[str] = Counter()
        self.best: dict[str, Any] | None = None
        self._best_cost = math.inf
        self.iteration = 0
        self.replay: list[EvaluationBatch] = []
        self.replay_iterations = 0
        self.replay_wall_s = 0.0
        if resume:
            self.replay, self.replay_iterations, self.replay_wall_s = self._load_for_resume()
            mode = "a"
        else:
            mode = "w"
        self._eval_fh = open(self.folder / EVALUATIONS, mode, encoding="utf-8", newline="")
        self._hist_fh = open(self.folder / HISTORY, mode, encoding="utf-8", newline="")
        self._eval = csv.writer(self._eval_fh, lineterminator="\n")
        self._hist = csv.writer(self._hist_fh, lineterminator="\n")
        if not resume:
            self._eval.writerow(evaluation_columns(names))
            self._hist.writerow(HISTORY_COLUMNS)
            self.flush()

    # -- resume ----------------------------------------------------------------------
    def _load_for_resume(self) -> tuple[list[EvaluationBatch], int, float]:
        """Cut both files back to the last completed iteration and read the batches before it."""
        hist_path, eval_path = self.folder / HISTORY, self.folder / EVALUATIONS
        hist_lines = _complete_lines(hist_path)
        if not hist_lines or hist_lines[0] != ",".join(HISTORY_COLUMNS):
            raise OutputError(f"{hist_path}: missing or not a penalopt history; cannot resume")
        rows = [line.split(",") for line in hist_lines[1:]]
        last_iter = int(rows[-1][0]) if rows else 0
        wall = float(rows[-1][3]) if rows else 0.0
        _rewrite_prefix(hist_path, hist_lines)
        eval_lines = _complete_lines(eval_path)
        header = ",".join(evaluation_columns(self.names))
        if not eval_lines or eval_lines[0] != header:
            raise OutputError(f"{eval_path}: missing or written for other parameters; cannot resume")
        keep = [eval_lines[0]]
        records = []
        for line in eval_lines[1:]:
            rec = next(csv.reader([line]))
            if int(rec[2]) > last_iter:  # the iteration that was cut short is done again
                break
            keep.append(line)
            records.append(rec)
        _rewrite_prefix(eval_path, keep)
        return _batches_from_rows(records, len(self.names)), last_iter, wall

    def next_replayed(self, designs: np.ndarray) -> EvaluationBatch | None:
        """The recorded batch for these designs, or None once the journal is used up."""
        if not self.replay:
            return None
        batch = self.replay.pop(0)
        if batch.designs.shape != designs.shape or not np.array_equal(batch.designs, designs):
            raise OutputError(
                f"{self.folder}: the run asks for other designs than the journal holds (batch {self.batches}); "
                "the study, the seed or the code changed since the run began: cannot resume")
        return batch

    @property
    def replaying(self) -> bool:
        return self.iteration < self.replay_iterations

    # -- writing ---------------------------------------------------------------------
    def write_batch(self, batch: EvaluationBatch, *, write: bool = True) -> None:
        rows = []
        for i in range(len(batch)):
            rows.append(
                [self.n + i, self.batches, self.iteration + 1]
                + [_fmt(v) for v in batch.designs[i]]
                + [_fmt(batch.value[i]), _fmt(batch.raw_value[i]), _fmt(batch.cost[i]), _fmt(bool(batch.feasible[i])),
                   batch.reason[i], _fmt(batch.distance[i])]
                + [_fmt(v) for v in batch.border[i]]
                + [_fmt(batch.border_value[i]), _fmt(batch.nr_iterations[i]), _fmt(batch.model_calls[i])]
            )
            self.outcomes["feasible" if batch.feasible[i] else reason_code(batch.reason[i])] += 1
        if write:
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
        self.batches += 1
        self.model_calls += int(batch.model_calls.sum())

    def write_iteration(self, iteration: int, evaluations: int, best_value: float, wall_s: float) -> None:
        replayed = iteration <= self.replay_iterations
        self.iteration = iteration
        if not replayed:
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


def _complete_lines(path: Path) -> list[str]:
    """The lines of a file that end in a newline (a kill may leave half a line at the end)."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return []
    lines = text.split("\n")
    return lines[:-1]  # the piece after the last newline is incomplete (or empty)


def _rewrite_prefix(path: Path, lines: list[str]) -> None:
    atomic_write_text(path, "".join(line + "\n" for line in lines))


def _parse(x: str) -> float:
    return float(x) if x else math.nan


def _batches_from_rows(records: list[list[str]], dim: int) -> list[EvaluationBatch]:
    batches: list[EvaluationBatch] = []
    i = 0
    while i < len(records):
        j = i
        while j < len(records) and records[j][1] == records[i][1]:
            j += 1
        chunk = records[i:j]
        col = 3 + dim
        designs = np.array([[_parse(r[3 + k]) for k in range(dim)] for r in chunk])
        batches.append(EvaluationBatch(
            designs=designs,
            value=np.array([_parse(r[col]) for r in chunk]),
            raw_value=np.array([_parse(r[col + 1]) for r in chunk]),
            cost=np.array([_parse(r[col + 2]) for r in chunk]),
            feasible=np.array([r[col + 3] == "true" for r in chunk]),
            reason=np.array([r[col + 4] for r in chunk], dtype=object),
            distance=np.array([_parse(r[col + 5]) for r in chunk]),
            border=np.array([[_parse(r[col + 6 + k]) for k in range(dim)] for r in chunk]),
            border_value=np.array([_parse(r[col + 6 + dim]) for r in chunk]),
            nr_iterations=np.array([int(r[col + 7 + dim]) for r in chunk], dtype=np.int64),
            model_calls=np.array([int(r[col + 8 + dim]) for r in chunk], dtype=np.int64),
        ))
        i = j
    return batches


HISTORY_COLUMNS = ["iteration", "evaluations", "best_value", "wall_s"]


def evaluation_columns(names: Iterable[str]) -> list[str]:
    names = list(names)
    return (["evaluation", "batch", "iteration"] + names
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
