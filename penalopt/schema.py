"""The files of a run folder and the columns of its CSV journals: one specification, read and written.

evaluations.csv has one row per evaluated design, its columns given by ``evaluation_spec``
(one objective) or ``multi_evaluation_spec`` (one value column per objective); history.csv
one row per iteration (``HISTORY_COLUMNS``, a multi-objective run adds its own);
references.csv one row per G where G moves. The journal writes rows with ``batch_rows``
and the readers parse them with ``frame`` and ``batches_from_rows``: every float cell is
``repr`` of the float (so reading it back gives the same float), NaN an empty cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import pandas as pd

from .records import EvaluationBatch

SUMMARY = "summary.json"
EVALUATIONS = "evaluations.csv"
HISTORY = "history.csv"
STUDY_COPY = "study.yaml"
REFERENCES = "references.csv"  # only where G moves (penalty.reference_update)
FRONT = "front.csv"  # only for multi-objective studies: the feasible non-dominated designs
RUN_FILES = (SUMMARY, EVALUATIONS, HISTORY, STUDY_COPY, REFERENCES, FRONT)
HISTORY_COLUMNS = ["iteration", "evaluations", "best_value", "wall_s"]
_HISTORY_FLOATS = ("best_value", "wall_s", "hypervolume")


@dataclass(frozen=True)
class Column:
    """One column of evaluations.csv: its header, the EvaluationBatch field it holds
    (``index`` picks a parameter of the (n, d) fields), and its kind."""

    header: str
    field: str | None  # None: bookkeeping (evaluation, batch, iteration) kept by the journal
    kind: str  # "int" | "float" | "bool" | "str"
    index: int | None = None


_BOOK = [Column("evaluation", None, "int"), Column("batch", None, "int"), Column("iteration", None, "int")]
_COUNTS = [Column("nr_iterations", "nr_iterations", "int"), Column("model_calls", "model_calls", "int")]


def _per_parameter(names: list[str], prefix: str, field: str) -> list[Column]:
    return [Column(f"{prefix}{n}", field, "float", j) for j, n in enumerate(names)]


def evaluation_spec(names: Iterable[str], *, references: bool = False) -> list[Column]:
    """The one specification of evaluations.csv: the writer, the header and the readers follow it.

    ``reference`` (the row of references.csv in force) is a last column only where G moves.
    """
    names = list(names)
    return (_BOOK + _per_parameter(names, "", "designs")
            + [Column("value", "value", "float"), Column("raw_value", "raw_value", "float"), Column("cost", "cost", "float"),
               Column("feasible", "feasible", "bool"), Column("reason", "reason", "str"),
               Column("distance", "distance", "float")]
            + _per_parameter(names, "border_", "border")
            + [Column("border_value", "border_value", "float")] + _COUNTS
            + ([Column("reference", None, "int")] if references else []))


def multi_evaluation_spec(names: Iterable[str], objectives: Iterable[str]) -> list[Column]:
    """evaluations.csv of a multi-objective study: value, raw value, cost and f(B') per objective
    (``value_<objective>`` …; the (n, m) fields of the batch, one column per objective)."""
    names, objectives = list(names), list(objectives)

    def per(prefix: str, field: str) -> list[Column]:
        return [Column(f"{prefix}_{o}", field, "float", j) for j, o in enumerate(objectives)]

    return (_BOOK + _per_parameter(names, "", "designs")
            + per("value", "value") + per("raw_value", "raw_value") + per("cost", "cost")
            + [Column("feasible", "feasible", "bool"), Column("reason", "reason", "str"),
               Column("distance", "distance", "float")]
            + _per_parameter(names, "border_", "border") + per("border_value", "border_value") + _COUNTS)


def spec_of_header(header: list[str]) -> list[Column]:
    """The specification a header of evaluations.csv was written by (a one- or multi-objective journal)."""
    objectives = [h[len("value_"):] for h in header if h.startswith("value_")]
    if "value" not in header and objectives:  # a multi-objective journal: one value column per objective
        return multi_evaluation_spec(header[3:header.index(f"value_{objectives[0]}")], objectives)
    names = header[3:header.index("value")] if "value" in header else []
    return evaluation_spec(names, references=header[-1:] == ["reference"])


def history_spec(columns: Iterable[str]) -> list[Column]:
    return [Column(h, h, "float" if h in _HISTORY_FLOATS else "int") for h in columns]


def reference_columns(names: Iterable[str]) -> list[str]:
    """references.csv: each G, the iteration after which it was set and its first evaluation."""
    return ["reference", "iteration", "evaluation"] + list(names) + ["value"]


def evaluation_columns(names: Iterable[str]) -> list[str]:
    return [c.header for c in evaluation_spec(names)]


# -- cells ----------------------------------------------------------------------------------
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


def _parse_float(x: str) -> float:
    return float(x) if x else math.nan


_PARSE = {"int": int, "float": _parse_float, "bool": lambda x: x == "true", "str": str}
_DTYPE = {"int": np.int64, "float": float, "bool": bool, "str": object}


def fmt_cell(x: Any) -> str:
    """One cell of a journal file, whatever the type of the value (the same string as a column of it)."""
    if isinstance(x, (bool, np.bool_)):
        return _CELLS["bool"]([bool(x)])[0]
    if isinstance(x, (int, np.integer)):
        return _CELLS["int"]([int(x)])[0]
    if isinstance(x, (float, np.floating)):
        return _CELLS["float"]([float(x)])[0]
    return str(x)


def batch_rows(batch: EvaluationBatch, spec: list[Column], first: int, batch_no: int, iteration: int,
               reference: int | None = None) -> list[list[str]]:
    """The CSV rows of a batch: values formatted so that reading them back gives the same floats.

    (The same cells as ``fmt_cell`` of each value, formatted column by column from plain Python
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


# -- reading rows back ------------------------------------------------------------------------
def _column(rows: list[list[str]], k: int, c: Column) -> np.ndarray:
    parse = _PARSE[c.kind]
    return np.array([parse(r[k]) for r in rows], dtype=_DTYPE[c.kind])


def frame(rows: list[list[str]], spec: list[Column]) -> pd.DataFrame:
    """A DataFrame of journal rows, typed by the column specification."""
    return pd.DataFrame({c.header: _column(rows, k, c) for k, c in enumerate(spec)})


def batches_from_rows(records: list[list[str]], spec: list[Column]) -> list[EvaluationBatch]:
    """EvaluationBatch objects of journal rows, one per value of the batch column."""
    batch_col = [c.header for c in spec].index("batch")
    batches: list[EvaluationBatch] = []
    i = 0
    while i < len(records):
        j = i
        while j < len(records) and records[j][batch_col] == records[i][batch_col]:
            j += 1
        batches.append(_batch_from_rows(records[i:j], spec))
        i = j
    return batches


def _batch_from_rows(chunk: list[list[str]], spec: list[Column]) -> EvaluationBatch:
    fields: dict[str, Any] = {}
    wide: dict[str, dict[int, np.ndarray]] = {}
    for k, c in enumerate(spec):
        if c.field is None:
            continue
        values = _column(chunk, k, c)
        if c.index is None:
            fields[c.field] = values
        else:
            wide.setdefault(c.field, {})[c.index] = values
    for name, parts in wide.items():
        fields[name] = np.stack([parts[j] for j in range(len(parts))], axis=1)
    return EvaluationBatch(**fields)


def complete_lines(path: Path) -> list[str]:
    """The lines of a file that end in a newline (a kill may leave half a line at the end)."""
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return []
    return text.split("\n")[:-1]  # the piece after the last newline is incomplete (or empty)
