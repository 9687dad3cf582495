"""The journal of a run: every evaluation and every iteration as it happens, and the checkpoint.

The ``Journal`` formats the rows (schema.py) and keeps the counts, the outcomes and the best
designs; where the rows go is its sink's business. ``FileSink`` writes evaluations.csv,
history.csv (and references.csv where G moves) in a run folder, flushed at the end of every
iteration and fsynced at most once a second and at the close; ``MemorySink`` keeps the rows
in memory (a library call that writes nothing). Either way ``evaluations_frame()`` and
``history_frame()`` give them as DataFrames with the columns of the files.

The journal is also the checkpoint. A resumed run replays its optimiser from the start with
the same seed; every batch the optimiser asks for is answered from the journal (after
checking that the designs are bit-for-bit the ones recorded) until the journal runs out,
and computed from then on. No optimiser state is pickled: the CSV rows are the state, and
any optimiser resumes.
"""

from __future__ import annotations

import csv
import math
import os
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .atomic import atomic_write_text
from .errors import OutputError
from .mechanisms.base import reason_code
from .records import BestSoFar, EvaluationBatch
from .runfolder import read_evaluations, read_history
from .schema import (EVALUATIONS, HISTORY, HISTORY_COLUMNS, REFERENCES, Column, batch_rows, batches_from_rows,
                     complete_lines, evaluation_spec, fmt_cell, frame, history_spec, reference_columns)


@dataclass(frozen=True)
class Headers:
    """The header row of each journal file (``references`` None where G does not move)."""

    evaluations: list[str]
    history: list[str]
    references: list[str] | None = None


@dataclass
class Resumed:
    """What a sink gives back to resume from: the rows of the completed iterations."""

    records: list[list[str]] = field(default_factory=list)  # evaluation rows, split into cells
    iterations: int = 0  # the last iteration written whole
    wall_s: float = 0.0  # the wall time recorded with it
    references: list[str] = field(default_factory=list)  # the lines of references.csv kept
    discarded: int = 0  # evaluation rows of the iteration that was cut short, dropped


class MemorySink:
    """Rows kept in memory: nothing touches the disk, and nothing can be resumed."""

    where = "the journal in memory"

    def __init__(self):
        self.evaluations: list[list[str]] = []
        self.history: list[list[str]] = []
        self.references: list[list[str]] = []

    def start(self, headers: Headers, *, resume: bool) -> Resumed:
        if resume:
            raise ValueError("a journal kept in memory cannot resume")
        return Resumed()

    def write_evaluations(self, rows: list[list[str]]) -> None:
        self.evaluations.extend(rows)

    def write_history(self, row: list[str]) -> None:
        self.history.append(row)

    def write_reference(self, row: list[str]) -> None:
        self.references.append(row)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass

    def evaluations_frame(self, spec: list[Column]) -> pd.DataFrame:
        return frame(self.evaluations, spec)

    def history_frame(self, columns: list[str]) -> pd.DataFrame:
        return frame(self.history, history_spec(columns))


class FileSink:
    """The journal files of a run folder, appended to as the run goes."""

    # An iteration's rows reach the operating system at once (a killed process loses nothing
    # written before its last iteration); fsync, which only matters if the machine itself goes
    # down, at most this often: the simplex ends an iteration every evaluation or two, and an
    # fsync each time cost a quarter of the main job's wall time.
    FSYNC_INTERVAL_S = 1.0

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.where = str(self.folder)
        self._last_fsync = -math.inf
        self.handles: list = []

    def start(self, headers: Headers, *, resume: bool) -> Resumed:
        """Open the files: new ones with their headers, or (``resume``) the ones there, cut back
        to the last iteration written whole."""
        resumed = self._cut_back(headers) if resume else Resumed()
        mode = "a" if resume else "w"
        names = [EVALUATIONS, HISTORY] + ([REFERENCES] if headers.references is not None else [])
        self.handles = [open(self.folder / n, mode, encoding="utf-8", newline="") for n in names]
        self._writers = [csv.writer(fh, lineterminator="\n") for fh in self.handles]
        if not resume:
            for writer, header in zip(self._writers, (headers.evaluations, headers.history, headers.references)):
                writer.writerow(header)
            self.flush()
        return resumed

    def write_evaluations(self, rows: list[list[str]]) -> None:
        self._writers[0].writerows(rows)

    def write_history(self, row: list[str]) -> None:
        self._writers[1].writerow(row)

    def write_reference(self, row: list[str]) -> None:
        """A new G, synced at once: a resumed run checks the replay against it."""
        self._writers[2].writerow(row)
        self.handles[2].flush()
        os.fsync(self.handles[2].fileno())

    def flush(self) -> None:
        for fh in self.handles:
            fh.flush()
        now = time.monotonic()
        if now - self._last_fsync >= self.FSYNC_INTERVAL_S:
            for fh in self.handles:
                os.fsync(fh.fileno())
            self._last_fsync = now

    def close(self) -> None:
        for fh in self.handles:
            if not fh.closed:
                fh.flush()
                os.fsync(fh.fileno())
                fh.close()

    def evaluations_frame(self, spec: list[Column]) -> pd.DataFrame:
        return read_evaluations(self.folder)

    def history_frame(self, columns: list[str]) -> pd.DataFrame:
        return read_history(self.folder)

    # -- resume ----------------------------------------------------------------------
    def _cut_back(self, headers: Headers) -> Resumed:
        """Cut the files back to the last completed iteration and read the rows before it."""
        hist_path, eval_path = self.folder / HISTORY, self.folder / EVALUATIONS
        hist_lines = complete_lines(hist_path)
        if not hist_lines or hist_lines[0] != ",".join(headers.history):
            raise OutputError(f"{hist_path}: missing or not a penalopt history; cannot resume")
        rows = [line.split(",") for line in hist_lines[1:]]
        out = Resumed(iterations=int(rows[-1][0]) if rows else 0, wall_s=float(rows[-1][3]) if rows else 0.0)
        _rewrite(hist_path, hist_lines)
        if headers.references is not None:
            out.references = self._cut_references(headers.references, out.iterations)
        eval_lines = complete_lines(eval_path)
        if not eval_lines or eval_lines[0] != ",".join(headers.evaluations):
            raise OutputError(f"{eval_path}: missing or written for other parameters; cannot resume")
        iteration_col = headers.evaluations.index("iteration")
        keep = [eval_lines[0]]
        for line in eval_lines[1:]:
            rec = next(csv.reader([line]))
            if len(rec) != len(headers.evaluations) or int(rec[iteration_col]) > out.iterations:
                break  # the iteration that was cut short is done again
            keep.append(line)
            out.records.append(rec)
        out.discarded = len(eval_lines) - len(keep)
        _rewrite(eval_path, keep)
        return out

    def _cut_references(self, header: list[str], last_iteration: int) -> list[str]:
        """references.csv without the G set after the cut iteration (the replay sets the others again)."""
        path = self.folder / REFERENCES
        lines = complete_lines(path)
        if not lines or lines[0] != ",".join(header):
            raise OutputError(f"{path}: missing or not a penalopt reference list; cannot resume")
        kept = [line for line in lines[1:] if int(line.split(",")[1]) <= last_iteration]
        _rewrite(path, lines[:1] + kept)
        return kept


def _rewrite(path: Path, lines: list[str]) -> None:
    atomic_write_text(path, "".join(line + "\n" for line in lines))


class Journal:
    """Records every evaluation and every iteration of a run into its sink, and counts outcomes.

    ``best`` is the best design by cost (feasible or not: past the border f(B') + s·d can win)
    and ``best_feasible`` the best feasible one (None until one is evaluated), both as
    summary.json's records; the running best is ``best_so_far``, which the optimiser's
    Problem reads rather than keeping its own. Both are rebuilt by the replay of a resume.
    """

    history_columns = HISTORY_COLUMNS  # a multi-objective journal adds its own

    def __init__(self, folder: Path | None, names: list[str], *, resume: bool = False, references: bool = False,
                 spec: list[Column] | None = None, sink: FileSink | MemorySink | None = None):
        self.sink = sink if sink is not None else FileSink(folder) if folder is not None else MemorySink()
        self.names = names
        # a moving G: each G in references.csv, the one in force in a last column of evaluations.csv
        self.track_references = references
        self.references: list[tuple[np.ndarray, float]] = []
        self.spec = spec if spec is not None else evaluation_spec(names, references=references)
        self.n = self.batches = self.model_calls = self.iteration = 0
        self.outcomes: Counter[str] = Counter()
        self.best_so_far, self._feasible_so_far = BestSoFar(), BestSoFar()
        self.best: dict[str, Any] | None = None
        self.best_feasible: dict[str, Any] | None = None
        self.resumed = resume
        resumed = self.sink.start(Headers([c.header for c in self.spec], list(self.history_columns),
                                          reference_columns(names) if references else None), resume=resume)
        self.replay: list[EvaluationBatch] = batches_from_rows(resumed.records, self.spec)
        self.replay_iterations, self.replay_wall_s = resumed.iterations, resumed.wall_s
        self.replay_rows = len(resumed.records)  # evaluation rows kept and answered from the journal on resume
        self.discarded_rows = resumed.discarded  # rows of the iteration that was cut short, cut off on resume
        self._kept_references = resumed.references

    @property
    def best_feasible_cost(self) -> float:
        return self._feasible_so_far.cost

    @property
    def replaying(self) -> bool:
        return self.iteration < self.replay_iterations

    def next_replayed(self, designs: np.ndarray) -> EvaluationBatch | None:
        """The recorded batch for these designs, or None once the journal is used up."""
        if not self.replay:
            return None
        batch = self.replay.pop(0)
        if batch.designs.shape != designs.shape or not np.array_equal(batch.designs, designs):
            raise OutputError(
                f"{self.sink.where}: the run asks for other designs than the journal holds (batch {self.batches}); "
                "the study, the seed or the code changed since the run began: cannot resume")
        return batch

    # -- writing ---------------------------------------------------------------------
    def write_reference(self, iteration: int, evaluation: int, design: np.ndarray, value: float) -> None:
        """Record a new G, in force from evaluation ``evaluation`` on (set after ``iteration``)."""
        index = len(self.references)
        self.references.append((np.array(design, dtype=float), float(value)))
        row = [str(index), str(iteration), str(evaluation)] + [fmt_cell(v) for v in design] + [fmt_cell(value)]
        if index < len(self._kept_references):  # replayed: the same G must come back
            if self._kept_references[index] != ",".join(row):
                raise OutputError(f"{self.sink.where}: the run moves G otherwise than {REFERENCES} says (reference "
                                  f"{index}); the study, the seed or the code changed since the run began: cannot resume")
            return
        self.sink.write_reference(row)

    def write_batch(self, batch: EvaluationBatch, *, write: bool = True) -> None:
        """Record a batch (``write`` False: a replayed one, already in the files) and count it."""
        if write:
            self.sink.write_evaluations(batch_rows(batch, self.spec, self.n, self.batches, self.iteration + 1,
                                                   reference=len(self.references) - 1 if self.track_references else None))
        codes = np.where(batch.feasible, "feasible", np.array([reason_code(r) for r in batch.reason], dtype=object))
        self.outcomes.update(codes.tolist())
        self._track_best(batch)
        self.n += len(batch)
        self.batches += 1
        self.model_calls += int(batch.model_calls.sum())

    def _track_best(self, batch: EvaluationBatch) -> None:
        """Keep the best records (a multi-objective journal keeps its front instead)."""
        j = self.best_so_far.offer(batch.designs, batch.cost, self.n)
        if j is not None:
            self.best = batch.design_record(j, self.names, self.n + j, self.iteration + 1)
        k = self._feasible_so_far.offer(batch.designs, np.where(batch.feasible, batch.cost, np.inf), self.n)
        if k is not None:
            self.best_feasible = batch.design_record(k, self.names, self.n + k, self.iteration + 1)

    def write_iteration(self, iteration: int, evaluations: int, best_value: float, wall_s: float) -> None:
        replayed = iteration <= self.replay_iterations
        self.iteration = iteration
        if not replayed:
            self.sink.write_history([str(iteration), str(evaluations), fmt_cell(best_value),
                                     fmt_cell(round(wall_s, 6))] + self._history_extra())
        self.sink.flush()

    def _history_extra(self) -> list[str]:
        """Cells a subclass adds to each history row, after the columns of HISTORY_COLUMNS."""
        return []

    def flush(self) -> None:
        self.sink.flush()

    def close(self) -> None:
        self.sink.close()

    # -- reading back ------------------------------------------------------------------
    def evaluations_frame(self) -> pd.DataFrame:
        return self.sink.evaluations_frame(self.spec)

    def history_frame(self) -> pd.DataFrame:
        return self.sink.history_frame(list(self.history_columns))
