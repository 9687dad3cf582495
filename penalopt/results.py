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
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterable

import numpy as np
import pandas as pd

from .errors import OutputError
from .mechanisms.base import reason_code
from .penalty import EvaluationBatch

SUMMARY = "summary.json"
EVALUATIONS = "evaluations.csv"
HISTORY = "history.csv"
STUDY_COPY = "study.yaml"
REFERENCES = "references.csv"  # only where G moves (penalty.reference_update)
HISTORY_COLUMNS = ["iteration", "evaluations", "best_value", "wall_s"]
FRONT = "front.csv"  # only for multi-objective studies: the feasible non-dominated designs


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


def write_output_file(path: Path, text: str) -> None:
    """A file the user asked for (a table, a page, a study), written whole; OutputError if it cannot be."""
    try:
        atomic_write_text(path, text)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write it ({exc.strerror or exc})") from None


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
                    for name in (SUMMARY, EVALUATIONS, HISTORY, STUDY_COPY, REFERENCES, FRONT):
                        (cand / name).unlink(missing_ok=True)
                    return cand
                raise OutputError(f"output folder {cand} already holds a run; pick another --out, or pass --force to replace it") from None
        except OSError as exc:
            raise OutputError(f"output folder {cand}: cannot create it ({exc.strerror})") from None
    raise OutputError(f"output folder {folder}: no free name left")


def _float_cells(values: list[float]) -> list[str]:
    """Float cells: repr (±inf and finite floats read back as the same float), NaN an empty cell;
    repr mapped over the list in C, the NaN cells emptied after."""
    cells = list(map(repr, values))
    if "nan" in cells:
        cells = ["" if c == "nan" else c for c in cells]
    return cells


# the cells of a column of each kind, from plain Python values
_CELLS = {"float": _float_cells, "int": lambda v: list(map(str, v)),
          "bool": lambda v: ["true" if b else "false" for b in v], "str": lambda v: list(map(str, v))}


def _fmt(x: Any) -> str:
    """One cell of a journal file, whatever the type of the value (the same string as _CELLS)."""
    if isinstance(x, (bool, np.bool_)):
        return _CELLS["bool"]([bool(x)])[0]
    if isinstance(x, (int, np.integer)):
        return _CELLS["int"]([int(x)])[0]
    if isinstance(x, (float, np.floating)):
        return _CELLS["float"]([float(x)])[0]
    return str(x)


class Journal:
    """Records every evaluation and every iteration as it happens, and counts outcomes.

    With a folder, the records go to evaluations.csv and history.csv, flushed at the
    end of every iteration and fsynced at most once a second and at the close; without one (a library call that writes
    nothing) they are kept in memory. Either way ``evaluations_frame()`` and
    ``history_frame()`` give them as DataFrames with the columns of the files.

    The journal is also the checkpoint. A resumed run replays its optimiser from
    the start with the same seed; every batch the optimiser asks for is answered
    from the journal (after checking that the designs are bit-for-bit the ones
    recorded) until the journal runs out, and computed from then on. No optimiser
    state is pickled: the CSV rows are the state, and any optimiser resumes.
    """

    history_columns = HISTORY_COLUMNS  # a multi-objective journal adds its own

    def __init__(self, folder: Path | None, names: list[str], *, resume: bool = False, references: bool = False,
                 spec: list[Column] | None = None):
        self.folder = Path(folder) if folder is not None else None
        self.names = names
        # a moving G: each G in references.csv, the one in force in a last column of evaluations.csv
        self.track_references = references
        self.references: list[tuple[np.ndarray, float]] = []
        self._kept_references: list[str] = []
        self._ref_fh = None
        self.spec = spec if spec is not None else evaluation_spec(names, references=references)
        self.n = 0
        self.batches = 0
        self.model_calls = 0
        self.outcomes: Counter[str] = Counter()
        # the best design by cost (feasible or not: past the border f(B') + s·d can win), and the
        # best feasible one (None until one is evaluated); both rebuilt by the replay of a resume
        self.best: dict[str, Any] | None = None
        self._best_cost = math.inf
        self.best_feasible: dict[str, Any] | None = None
        self.best_feasible_cost = math.inf
        self.iteration = 0
        self.replay: list[EvaluationBatch] = []
        self.replay_iterations = 0
        self.replay_rows = 0  # evaluation rows kept and answered from the journal on resume
        self.replay_wall_s = 0.0
        self.resumed = resume
        self.discarded_rows = 0  # rows of the iteration that was cut short, cut off on resume
        self._last_fsync = -math.inf
        self._rows: list[list[str]] = []  # in memory only
        self._history: list[list[str]] = []
        if self.folder is None:
            if resume:
                raise ValueError("a journal kept in memory cannot resume")
            return
        if resume:
            self.replay, self.replay_iterations, self.replay_wall_s = self._load_for_resume()
            self.replay_rows = sum(len(b) for b in self.replay)
            mode = "a"
        else:
            mode = "w"
        self._eval_fh = open(self.folder / EVALUATIONS, mode, encoding="utf-8", newline="")
        self._hist_fh = open(self.folder / HISTORY, mode, encoding="utf-8", newline="")
        self._eval = csv.writer(self._eval_fh, lineterminator="\n")
        self._hist = csv.writer(self._hist_fh, lineterminator="\n")
        if references:
            self._ref_fh = open(self.folder / REFERENCES, mode, encoding="utf-8", newline="")
        if not resume:
            self._eval.writerow([c.header for c in self.spec])
            self._hist.writerow(self.history_columns)
            if self._ref_fh is not None:
                csv.writer(self._ref_fh, lineterminator="\n").writerow(reference_columns(names))
            self.flush()

    # -- resume ----------------------------------------------------------------------
    def _load_for_resume(self) -> tuple[list[EvaluationBatch], int, float]:
        """Cut both files back to the last completed iteration and read the batches before it."""
        hist_path, eval_path = self.folder / HISTORY, self.folder / EVALUATIONS
        hist_lines = _complete_lines(hist_path)
        if not hist_lines or hist_lines[0] != ",".join(self.history_columns):
            raise OutputError(f"{hist_path}: missing or not a penalopt history; cannot resume")
        rows = [line.split(",") for line in hist_lines[1:]]
        last_iter = int(rows[-1][0]) if rows else 0
        wall = float(rows[-1][3]) if rows else 0.0
        _rewrite_prefix(hist_path, hist_lines)
        if self.track_references:
            ref_path = self.folder / REFERENCES
            ref_lines = _complete_lines(ref_path)
            if not ref_lines or ref_lines[0] != ",".join(reference_columns(self.names)):
                raise OutputError(f"{ref_path}: missing or not a penalopt reference list; cannot resume")
            # a G set after the cut iteration is dropped; the replay sets the others again
            self._kept_references = [line for line in ref_lines[1:] if int(line.split(",")[1]) <= last_iter]
            _rewrite_prefix(ref_path, ref_lines[:1] + self._kept_references)
        eval_lines = _complete_lines(eval_path)
        headers = [c.header for c in self.spec]
        if not eval_lines or eval_lines[0] != ",".join(headers):
            raise OutputError(f"{eval_path}: missing or written for other parameters; cannot resume")
        iteration_col = headers.index("iteration")
        keep = [eval_lines[0]]
        records = []
        for line in eval_lines[1:]:
            rec = next(csv.reader([line]))
            if len(rec) != len(headers) or int(rec[iteration_col]) > last_iter:
                break  # the iteration that was cut short is done again
            keep.append(line)
            records.append(rec)
        self.discarded_rows = len(eval_lines) - len(keep)
        _rewrite_prefix(eval_path, keep)
        return _batches_from_rows(records, self.spec), last_iter, wall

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
    def write_reference(self, iteration: int, evaluation: int, design: np.ndarray, value: float) -> None:
        """Record a new G, in force from evaluation ``evaluation`` on (set after ``iteration``)."""
        index = len(self.references)
        self.references.append((np.array(design, dtype=float), float(value)))
        row = [str(index), str(iteration), str(evaluation)] + [_fmt(v) for v in design] + [_fmt(value)]
        if index < len(self._kept_references):  # replayed: the same G must come back
            if self._kept_references[index] != ",".join(row):
                raise OutputError(f"{self.folder}: the run moves G otherwise than {REFERENCES} says (reference "
                                  f"{index}); the study, the seed or the code changed since the run began: cannot resume")
            return
        if self._ref_fh is not None:
            csv.writer(self._ref_fh, lineterminator="\n").writerow(row)
            self._ref_fh.flush()
            os.fsync(self._ref_fh.fileno())

    def write_batch(self, batch: EvaluationBatch, *, write: bool = True) -> None:
        if write:
            rows = batch_rows(batch, self.spec, self.n, self.batches, self.iteration + 1,
                              reference=len(self.references) - 1 if self.track_references else None)
            if self.folder is None:
                self._rows.extend(rows)
            else:
                self._eval.writerows(rows)
        codes = np.where(batch.feasible, "feasible", np.array([reason_code(r) for r in batch.reason], dtype=object))
        self.outcomes.update(codes.tolist())
        self._track_best(batch)
        self.n += len(batch)
        self.batches += 1
        self.model_calls += int(batch.model_calls.sum())

    def _track_best(self, batch: EvaluationBatch) -> None:
        """Keep the best record seen (a multi-objective journal keeps its front instead)."""
        costs = np.where(np.isfinite(batch.cost), batch.cost, np.inf)
        j = int(np.argmin(costs))
        if costs[j] < self._best_cost:
            self._best_cost = float(costs[j])
            self.best = self._record(batch, j)
        if batch.feasible.any():
            k = int(np.argmin(np.where(batch.feasible, costs, np.inf)))
            if costs[k] < self.best_feasible_cost:
                self.best_feasible_cost = float(costs[k])
                self.best_feasible = self._record(batch, k)

    def _record(self, batch: EvaluationBatch, j: int) -> dict[str, Any]:
        """Row ``j`` of a batch as summary.json's record of a design (``best``, ``best_feasible``)."""
        return {
            "design": dict(zip(self.names, batch.designs[j].tolist())),
            "value": float(batch.value[j]),
            "raw_value": float(batch.raw_value[j]),
            "feasible": bool(batch.feasible[j]),
            "reason": batch.reason[j],
            "evaluation": self.n + j,
            "iteration": self.iteration + 1,
        }

    def write_iteration(self, iteration: int, evaluations: int, best_value: float, wall_s: float) -> None:
        replayed = iteration <= self.replay_iterations
        self.iteration = iteration
        if not replayed:
            row = [str(iteration), str(evaluations), _fmt(best_value), _fmt(round(wall_s, 6))] + self._history_extra()
            if self.folder is None:
                self._history.append(row)
            else:
                self._hist.writerow(row)
        self.flush()

    def _history_extra(self) -> list[str]:
        """Cells a subclass adds to each history row, after the columns of HISTORY_COLUMNS."""
        return []

    def _files(self) -> list:
        return [fh for fh in (self._eval_fh, self._hist_fh, self._ref_fh) if fh is not None]

    # An iteration's rows reach the operating system at once (a killed process loses nothing
    # written before its last iteration); fsync, which only matters if the machine itself goes
    # down, at most this often: the simplex ends an iteration every evaluation or two, and an
    # fsync each time cost a quarter of the main job's wall time.
    FSYNC_INTERVAL_S = 1.0

    def flush(self) -> None:
        if self.folder is None:
            return
        for fh in self._files():
            fh.flush()
        now = time.monotonic()
        if now - self._last_fsync >= self.FSYNC_INTERVAL_S:
            for fh in self._files():
                os.fsync(fh.fileno())
            self._last_fsync = now

    def close(self) -> None:
        if self.folder is None:
            return
        for fh in self._files():
            if not fh.closed:
                fh.flush()
                os.fsync(fh.fileno())
                fh.close()

    # -- reading back ------------------------------------------------------------------
    def evaluations_frame(self) -> pd.DataFrame:
        if self.folder is not None:
            return read_evaluations(self.folder)
        return _frame(self._rows, self.spec)

    def history_frame(self) -> pd.DataFrame:
        if self.folder is not None:
            return read_history(self.folder)
        return _frame(self._history, [Column(h, h, "float" if h in ("best_value", "wall_s", "hypervolume") else "int")
                                      for h in self.history_columns])


def _frame(rows: list[list[str]], spec: list[Column]) -> pd.DataFrame:
    """A DataFrame of journal rows, typed by the column specification."""
    data = {}
    for k, c in enumerate(spec):
        parse = _PARSE[c.kind]
        data[c.header] = np.array([parse(r[k]) for r in rows], dtype=_DTYPE[c.kind])
    return pd.DataFrame(data)


def read_evaluations(folder: Path) -> pd.DataFrame:
    """evaluations.csv of a run folder as a DataFrame (types from the column specification)."""
    path = Path(folder) / EVALUATIONS
    lines = _complete_lines(path)
    if not lines:
        raise OutputError(f"{path}: missing or empty")
    header = next(csv.reader([lines[0]]))
    objectives = [h[len("value_"):] for h in header if h.startswith("value_")]
    if "value" not in header and objectives:  # a multi-objective journal: one value column per objective
        names = header[3:header.index(f"value_{objectives[0]}")]
        spec = multi_evaluation_spec(names, objectives)
    else:
        names = [h for h in header[3:header.index("value")]] if "value" in header else []
        spec = evaluation_spec(names, references=header[-1:] == ["reference"])
    if header != [c.header for c in spec]:
        raise OutputError(f"{path}: not a penalopt evaluations journal (unexpected columns)")
    return _frame([r for r in csv.reader(lines[1:]) if len(r) == len(spec)], spec)


def read_history(folder: Path) -> pd.DataFrame:
    """history.csv of a run folder (iteration, evaluations, best_value, wall_s)."""
    path = Path(folder) / HISTORY
    try:
        df = pd.read_csv(path)
    except FileNotFoundError:
        raise OutputError(f"{folder}: no {HISTORY}") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise OutputError(f"{path}: not a readable CSV ({exc})") from None
    except pd.errors.EmptyDataError:
        raise OutputError(f"{path}: empty (not even a header)") from None
    missing = [c for c in HISTORY_COLUMNS if c not in df.columns]
    if missing:
        raise OutputError(f"{path}: missing column(s) {', '.join(missing)}")
    for c in HISTORY_COLUMNS:
        df[c] = pd.to_numeric(df[c], errors="coerce")
    return df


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


@dataclass(frozen=True)
class Column:
    """One column of evaluations.csv: its header, the EvaluationBatch field it holds
    (``index`` picks a parameter of the (n, d) fields), and its kind."""

    header: str
    field: str | None  # None: bookkeeping (evaluation, batch, iteration) kept by the journal
    kind: str  # "int" | "float" | "bool" | "str"
    index: int | None = None


def evaluation_spec(names: Iterable[str], *, references: bool = False) -> list[Column]:
    """The one specification of evaluations.csv: the writer, the header and the readers follow it.

    ``reference`` (the row of references.csv in force) is a last column only where G moves.
    """
    names = list(names)
    return ([Column("evaluation", None, "int"), Column("batch", None, "int"), Column("iteration", None, "int")]
            + [Column(n, "designs", "float", j) for j, n in enumerate(names)]
            + [Column("value", "value", "float"), Column("raw_value", "raw_value", "float"), Column("cost", "cost", "float"),
               Column("feasible", "feasible", "bool"), Column("reason", "reason", "str"),
               Column("distance", "distance", "float")]
            + [Column(f"border_{n}", "border", "float", j) for j, n in enumerate(names)]
            + [Column("border_value", "border_value", "float"), Column("nr_iterations", "nr_iterations", "int"),
               Column("model_calls", "model_calls", "int")]
            + ([Column("reference", None, "int")] if references else []))


def multi_evaluation_spec(names: Iterable[str], objectives: Iterable[str]) -> list[Column]:
    """evaluations.csv of a multi-objective study: value, raw value, cost and f(B') per objective
    (``value_<objective>`` …; the (n, m) fields of the batch, one column per objective)."""
    names, objectives = list(names), list(objectives)

    def per(prefix: str, field: str) -> list[Column]:
        return [Column(f"{prefix}_{o}", field, "float", j) for j, o in enumerate(objectives)]

    return ([Column("evaluation", None, "int"), Column("batch", None, "int"), Column("iteration", None, "int")]
            + [Column(n, "designs", "float", j) for j, n in enumerate(names)]
            + per("value", "value") + per("raw_value", "raw_value") + per("cost", "cost")
            + [Column("feasible", "feasible", "bool"), Column("reason", "reason", "str"),
               Column("distance", "distance", "float")]
            + [Column(f"border_{n}", "border", "float", j) for j, n in enumerate(names)]
            + per("border_value", "border_value")
            + [Column("nr_iterations", "nr_iterations", "int"), Column("model_calls", "model_calls", "int")])


def reference_columns(names: Iterable[str]) -> list[str]:
    """references.csv: each G, the iteration after which it was set and its first evaluation."""
    return ["reference", "iteration", "evaluation"] + list(names) + ["value"]


def evaluation_columns(names: Iterable[str]) -> list[str]:
    return [c.header for c in evaluation_spec(names)]


def batch_rows(batch: EvaluationBatch, spec: list[Column], first: int, batch_no: int, iteration: int,
               reference: int | None = None) -> list[list[str]]:
    """The CSV rows of a batch: values formatted so that reading them back gives the same floats.

    (The same cells as ``_fmt`` of each value, formatted column by column from plain Python
    values: this runs once per evaluation, and the simplex's batches are of one.)"""
    book = {"evaluation": None, "batch": batch_no, "iteration": iteration, "reference": reference}
    n = len(batch)
    cols = []
    for c in spec:
        if c.field is None:
            cols.append(list(map(str, range(first, first + n))) if c.header == "evaluation"
                        else [str(book[c.header])] * n)
            continue
        data = getattr(batch, c.field)
        if c.index is not None:
            data = data[:, c.index]
        cols.append(_CELLS[c.kind](list(data) if c.kind == "str" else data.tolist()))
    return [list(r) for r in zip(*cols)]


_PARSE = {"int": int, "float": _parse, "bool": lambda x: x == "true", "str": str}
_DTYPE = {"int": np.int64, "float": float, "bool": bool, "str": object}


def _batches_from_rows(records: list[list[str]], spec: list[Column]) -> list[EvaluationBatch]:
    """EvaluationBatch objects of journal rows, one per value of the batch column."""
    batch_col = [c.header for c in spec].index("batch")
    batches: list[EvaluationBatch] = []
    i = 0
    while i < len(records):
        j = i
        while j < len(records) and records[j][batch_col] == records[i][batch_col]:
            j += 1
        batches.append(_batch_from_columns(records[i:j], spec))
        i = j
    return batches


def _batch_from_columns(chunk: list[list[str]], spec: list[Column]) -> EvaluationBatch:
    fields: dict[str, Any] = {}
    wide: dict[str, dict[int, np.ndarray]] = {}
    for k, c in enumerate(spec):
        if c.field is None:
            continue
        parse = _PARSE[c.kind]
        values = np.array([parse(r[k]) for r in chunk], dtype=_DTYPE[c.kind])
        if c.index is None:
            fields[c.field] = values
        else:
            wide.setdefault(c.field, {})[c.index] = values
    for name, parts in wide.items():
        fields[name] = np.stack([parts[j] for j in range(len(parts))], axis=1)
    return EvaluationBatch(**fields)



# -- reading run folders (the one place that knows their layout) ----------------------
def read_summary(folder: Path) -> dict[str, Any]:
    path = Path(folder) / SUMMARY
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise OutputError(f"{folder}: no {SUMMARY} (not a result folder, or the run has not finished)") from None
    except json.JSONDecodeError as exc:
        raise OutputError(f"{path}: not valid JSON ({exc.msg})") from None


def read_summary_or_none(folder: Path) -> dict[str, Any] | None:
    """summary.json of a folder, or None where there is none (or it is unreadable)."""
    try:
        return read_summary(folder)
    except OutputError:
        return None


def run_status(folder: Path) -> str | None:
    """The status a run folder's summary records (completed, interrupted, failed), or None."""
    summary = read_summary_or_none(folder)
    return summary.get("status") if isinstance(summary, dict) else None


def find_run_folders(paths: Iterable[str | Path]) -> list[Path]:
    """Run folders named by ``paths``, in the order given, each at most once.

    A path holding summary.json is a run folder (a path to summary.json itself
    stands for its folder). A folder without one is searched for run folders
    below it (e.g. results/hunt/ holding simplex-seed1/ and ga-seed1/), which
    are taken in sorted order; finding none is an OutputError.
    """
    found: list[Path] = []
    seen: set[Path] = set()
    for raw in paths:
        path = Path(raw)
        if path.is_file() and path.name == SUMMARY:
            path = path.parent
        if not path.exists():
            raise OutputError(f"{path}: no such folder")
        if not path.is_dir():
            raise OutputError(f"{path}: not a folder (expected a run folder holding {SUMMARY})")
        if (path / SUMMARY).exists():
            candidates = [path]
        else:
            candidates = sorted(p.parent for p in path.rglob(SUMMARY) if p.is_file())
            if not candidates:
                raise OutputError(f"{path}: no {SUMMARY} here or in any folder below "
                                  "(not a result folder, or the run has not finished)")
        for cand in candidates:
            key = cand.resolve()
            if key not in seen:
                seen.add(key)
                found.append(cand)
    return found


def load_summary(folder: Path) -> dict[str, Any]:
    """summary.json of a run folder, checked to be a penalopt summary (OutputError if not)."""
    summary = read_summary(folder)
    path = Path(folder) / SUMMARY
    if not isinstance(summary, dict) or not str(summary.get("format", "")).startswith("penalopt.summary/"):
        raise OutputError(f"{path}: not a penalopt summary (no \"format\": \"penalopt.summary/…\")")
    missing = [k for k in ("study", "mechanism", "objective", "optimizer") if k not in summary]
    if missing:
        raise OutputError(f"{path}: incomplete summary, missing {', '.join(missing)}")
    if not isinstance(summary["objective"], dict) or "name" not in summary["objective"]:
        raise OutputError(f"{path}: incomplete summary, \"objective\" has no name")
    return summary


def read_last_iteration(folder: Path) -> dict[str, float] | None:
    """The last complete row of a (possibly still growing) history.csv, or None if there is none yet.

    Only the end of the file is read, so a display can poll a running point cheaply.
    """
    path = Path(folder) / HISTORY
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - 4096))
            tail = fh.read().decode("utf-8", errors="replace")
    except OSError:
        return None
    lines = tail.split("\n")[:-1]  # the piece after the last newline may be half written
    if not lines or lines[-1] == ",".join(HISTORY_COLUMNS):
        return None
    try:
        values = [float(x) for x in lines[-1].split(",")]
    except ValueError:
        return None
    if len(values) != len(HISTORY_COLUMNS):
        return None
    return dict(zip(HISTORY_COLUMNS, values))
