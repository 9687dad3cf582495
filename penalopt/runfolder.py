"""Run folders: claimed before a run, read back after it (the one place that knows their layout).

A run folder holds summary.json (written whole at the end), the journal (evaluations.csv,
history.csv, references.csv where G moves), study.yaml (the resolved study) and, for a
multi-objective run, front.csv. ``read_runs`` finds the folders a command is given, labels
them and reads their summaries; ``compare``, ``plots``, ``report``, ``front_plot`` and
``penalopt show`` read runs through it and through the ``Run`` it returns.
"""

from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd

from .atomic import check_writable
from .errors import OutputError
from .schema import (EVALUATIONS, FRONT, HISTORY, HISTORY_COLUMNS, RUN_FILES, SUMMARY, complete_lines, frame,
                     spec_of_header)


# -- a new run folder -------------------------------------------------------------------------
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
                return _reuse(cand, force)
        except OSError as exc:
            raise OutputError(f"output folder {cand}: cannot create it ({exc.strerror})") from None
    raise OutputError(f"output folder {folder}: no free name left")


def _reuse(folder: Path, force: bool) -> Path:
    """An existing folder named exactly: taken if empty, or emptied of a run's files with ``force``."""
    if not folder.is_dir():
        raise OutputError(f"output folder {folder} exists and is not a folder") from None
    if force or not any(folder.iterdir()):
        for name in RUN_FILES:
            (folder / name).unlink(missing_ok=True)
        return folder
    raise OutputError(f"output folder {folder} already holds a run; pick another --out, or pass --force to replace it") from None


# -- the journal files ----------------------------------------------------------------------
def read_evaluations(folder: Path) -> pd.DataFrame:
    """evaluations.csv of a run folder as a DataFrame (types from the column specification)."""
    path = Path(folder) / EVALUATIONS
    lines = complete_lines(path)
    if not lines:
        raise OutputError(f"{path}: missing or empty")
    header = next(csv.reader([lines[0]]))
    spec = spec_of_header(header)
    if header != [c.header for c in spec]:
        raise OutputError(f"{path}: not a penalopt evaluations journal (unexpected columns)")
    return frame([r for r in csv.reader(lines[1:]) if len(r) == len(spec)], spec)


def read_evaluation_columns(folder: Path, columns: list[str]) -> pd.DataFrame:
    """Some columns of evaluations.csv as pandas reads them (quick for a long journal; no types checked)."""
    path = Path(folder) / EVALUATIONS
    try:
        return pd.read_csv(path, usecols=columns)
    except (OSError, ValueError) as exc:
        raise OutputError(f"{path}: cannot read the journal ({exc})") from None


def read_history(folder: Path) -> pd.DataFrame:
    """history.csv of a run folder (iteration, evaluations, best_value, wall_s, and a multi-objective run's own)."""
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


def read_last_iteration(folder: Path) -> dict[str, float] | None:
    """The last complete row of a (possibly still growing) history.csv, or None if there is none yet.

    Only the end of the file is read, so a display can poll a running point cheaply.
    """
    path = Path(folder) / HISTORY
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            fh.seek(max(0, fh.tell() - 4096))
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


def read_front(folder: Path, objectives: Sequence[str]) -> tuple[list[dict[str, str]], np.ndarray]:
    """front.csv of a multi-objective run: its rows as written, and their objective values (n, m)
    in each objective's own sense."""
    path = Path(folder) / FRONT
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except FileNotFoundError:
        raise OutputError(f"{folder}: no {FRONT}") from None
    try:
        values = np.array([[float(r[n]) for n in objectives] for r in rows], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise OutputError(f"{path}: not a front of the objectives {', '.join(objectives)}") from None
    return rows, values.reshape(-1, len(objectives))


# -- summaries ----------------------------------------------------------------------------------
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


def as_number(x: Any) -> float:
    """A JSON number (or null) as a float, NaN for anything missing."""
    if x is None or isinstance(x, bool):
        return math.nan
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def parameter_names(summary: dict[str, Any]) -> list[str]:
    """The run's parameter names in the mechanism's order."""
    ref = (summary.get("reference") or {}).get("design")
    if isinstance(ref, dict) and ref:
        return list(ref)
    best = (summary.get("best") or {}).get("design")
    if isinstance(best, dict) and best:
        return list(best)
    units = summary.get("units") or {}
    return [k for k in units if k != summary["objective"]["name"]]


def strategy_label(summary: dict[str, Any]) -> str:
    """penalty.strategy as a short label: border (discontinuous), death, static, deb; "+ moving G"."""
    penalty = (summary.get("settings") or {}).get("penalty") or {}
    label = penalty.get("strategy") or "border"
    if label == "border" and penalty.get("extension") == "discontinuous":
        label = "border (discontinuous)"
    if penalty.get("reference_update", "fixed") != "fixed":
        label += " + moving G"
    return label


# -- finding and labelling runs -------------------------------------------------------------------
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
        for cand in _run_folders_at(Path(raw)):
            key = cand.resolve()
            if key not in seen:
                seen.add(key)
                found.append(cand)
    return found


def _run_folders_at(path: Path) -> list[Path]:
    if path.is_file() and path.name == SUMMARY:
        path = path.parent
    if not path.exists():
        raise OutputError(f"{path}: no such folder")
    if not path.is_dir():
        raise OutputError(f"{path}: not a folder (expected a run folder holding {SUMMARY})")
    if (path / SUMMARY).exists():
        return [path]
    candidates = sorted(p.parent for p in path.rglob(SUMMARY) if p.is_file())
    if not candidates:
        raise OutputError(f"{path}: no {SUMMARY} here or in any folder below "
                          "(not a result folder, or the run has not finished)")
    return candidates


def run_labels(folders: Sequence[Path]) -> list[str]:
    """Shortest unique labels: the folder names, with parent folders added where two clash."""
    parts = [Path(f).resolve().parts for f in folders]
    depth = [1] * len(parts)
    while True:
        labels = ["/".join(p[-d:]) for p, d in zip(parts, depth)]
        clash = {lab for lab in labels if labels.count(lab) > 1}
        grow = [i for i, lab in enumerate(labels) if lab in clash and depth[i] < len(parts[i])]
        if not grow:
            return labels
        for i in grow:
            depth[i] += 1


@dataclass
class Run:
    """A finished run as the reports see it: its folder, its label among the runs read, its summary."""

    folder: Path
    label: str
    summary: dict[str, Any]

    @property
    def parameters(self) -> list[str]:
        return parameter_names(self.summary)

    @property
    def multi(self) -> bool:
        """A multi-objective run: its summary has a front (and no single best design)."""
        return "front" in self.summary

    @property
    def objectives(self) -> list[dict[str, Any]]:
        """The objectives of a multi-objective run (name, sense, unit); empty for one objective."""
        return list(self.summary.get("objectives") or [])

    def history(self) -> pd.DataFrame:
        return read_history(self.folder)

    def evaluations(self) -> pd.DataFrame:
        return read_evaluations(self.folder)

    def front(self) -> tuple[list[dict[str, str]], np.ndarray]:
        """front.csv's rows and objective values (own senses); OutputError for a run of one objective."""
        if not self.multi or not self.objectives:
            raise OutputError(f"{self.folder}: not a multi-objective run (its summary has no front)")
        return read_front(self.folder, [o["name"] for o in self.objectives])


def read_runs(paths: Iterable[str | Path], labels: Sequence[str] | None = None) -> list[Run]:
    """The runs named by ``paths`` (see find_run_folders), labelled (run_labels, unless given) and
    with their summaries read and checked."""
    folders = find_run_folders(paths)
    labels = list(labels) if labels is not None else run_labels(folders)
    return [Run(folder, label, load_summary(folder)) for folder, label in zip(folders, labels)]
