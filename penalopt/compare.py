"""Comparison tables of finished runs (the paper's Table III, and Table I).

Everything here is read from the files a run leaves behind (summary.json);
nothing is re-evaluated. One record per run holds the study, the optimiser,
the seed, the status, the best value with the objective's unit, the best
design with each parameter's unit, the evaluations to the best and in total,
the iterations (generations) and the wall time.

Layouts
-------
``markdown``
    For people. With few columns (runs plus paper references, at most
    ``AUTO_COLUMNS``) the table is laid out like Table III: one row per
    quantity (study, optimiser, …, best value, each parameter, evaluations),
    one column per run, and a ``unit`` column. With more runs, one row per run
    and one column per quantity, the unit in the column header. A unit shared
    by all runs goes into the unit column / header; where runs differ (two
    objectives, two mechanisms) each cell carries its own unit. When runs
    share (study, optimizer) with several seeds a second table gives, per
    group, the median, min–max and interquartile range of the best value and
    of the evaluations to the best.
``csv``
    One row per run (and one per paper reference column, ``source = paper``),
    flat columns; see ``RUN_COLUMNS``; the best design as ``best.<name>`` and
    its units as ``unit.<name>``.
``json``
    ``{"format": "penalopt.compare/1", "runs": [...], "groups": [...],
    "paper": [...]}`` with the records of the csv (NaN written as null) and
    the per-group statistics.

Runs of a sweep (folders listed in a sweep's ``index.csv``) are named by what the sweep
varies: each record gets the sweep's name, ``axes`` (e.g. ``penalty.slope=10,
optimizer.name=cma``; the seed aside, as it is what repeats) and one ``axis.<name>`` column per
swept quantity; the groups across seeds carry the same ``axes`` label instead of a settings
fingerprint, and the human tables show one column (or row) per swept quantity.

Runs of different mechanisms may be compared in one call: the parameter rows
are the union of the mechanisms' parameters (in order of first appearance) and
a run has no value for the parameters of another mechanism.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Literal, Sequence

import numpy as np
import pandas as pd

from . import front_compare as fronts
from .atomic import jsonable
from .errors import ConfigError
from .formatting import fmt_number
from .front_compare import FRONT_COLUMNS, ReferenceFront
from .paper import PAPER, paper_table
from .runfolder import Run, as_number, parameter_names, read_evaluation_columns, read_runs, strategy_label

Format = Literal["markdown", "csv", "json"]
Layout = Literal["auto", "runs-as-columns", "runs-as-rows"]
FORMATS = ("markdown", "csv", "json")
LAYOUTS = ("auto", "runs-as-columns", "runs-as-rows")
AUTO_COLUMNS = 8  # "auto": runs as columns up to this many columns (runs + paper references)

# The fixed (non-parameter) fields of a run record, in csv column order.
RUN_COLUMNS = [
    "source",  # "run" or "paper"
    "run",  # short unique label (the run folder's name, with parents where needed)
    "folder",
    "study",
    "mechanism",
    "objective",
    "sense",
    "objective_unit",
    "optimizer",
    "strategy",  # penalty.strategy (and extension, moving G): what infeasible designs are worth
    "seed",
    "variant",  # fingerprint of the settings other than seed/output/workers: repeats share it
    "status",
    "stop_reason",
    "best_feasible",
    "best_value",
    "reference_value",  # f(G)
    "evaluations_to_best",
    "n_evaluations",
    "iteration_of_best",
    "n_iterations",
    "restarts",
    "model_calls",
    "wall_time_s",
]
# with runs of a sweep: its name and the point's swept values (seed aside), then axis.<name> per swept quantity
SWEEP_COLUMNS = ["sweep", "axes"]
# with a target (compare --target): read from evaluations.csv, feasible designs only
TARGET_COLUMNS = ["target", "reached", "evaluations_to_target", "best_feasible_value"]
STAT_FIELDS = ("best_value", "evaluations_to_best")
INT_COLUMNS = ("seed", "evaluations_to_best", "n_evaluations", "iteration_of_best", "n_iterations", "restarts",
               "model_calls", "evaluations_to_target")


# -- runs ------------------------------------------------------------------------------------
def settings_variant(summary: dict[str, Any]) -> str:
    """A short fingerprint of the run's settings apart from the seed, the output and the workers:
    runs that differ only by seed share it, and only such runs are grouped as repeats."""
    import hashlib

    settings = dict(summary.get("settings") or {})
    for key in ("seed", "output", "workers"):
        settings.pop(key, None)
    text = json.dumps(settings, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:8]


# -- runs of a sweep -------------------------------------------------------------------------
def _text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value)


def _mapping_keys(values: list[Any]) -> list[str]:
    """The keys that tell an axis's mapping values apart: ``name`` alone where the names do,
    else ``name`` and every key whose value is not the same in all of them."""
    distinct = list({json.dumps(v, sort_keys=True, default=str): v for v in values if isinstance(v, dict)}.values())
    names = [v.get("name") for v in distinct]
    if distinct and all(isinstance(n, str) for n in names) and len(set(names)) == len(names):
        return ["name"]
    keys = list(dict.fromkeys(k for v in distinct for k in v))
    differ = [k for k in keys if len({json.dumps(v[k], default=str) if k in v else None for v in distinct}) > 1]
    return list(dict.fromkeys((["name"] if "name" in keys else []) + (differ or keys)))


def axis_values(points: dict[str, dict[str, Any]]) -> dict[str, dict[str, str]]:
    """Per point of a sweep (as sweep.read_index_axes gives them): its swept quantities and their
    values as text. An axis of plain values is itself (``penalty.slope`` → "10"); an axis of
    mappings is named by the keys that tell its values apart (``optimizer.name`` → "cma")."""
    axes = list(dict.fromkeys(a for values in points.values() for a in values))
    keys = {a: _mapping_keys([values.get(a) for values in points.values()]) for a in axes}
    out = {}
    for point, values in points.items():
        named: dict[str, str] = {}
        for a in axes:
            v = values.get(a)
            if isinstance(v, dict):
                named.update({f"{a}.{k}": _text(v[k]) for k in keys[a] if k in v})
            else:
                named[a] = _text(v)
        out[point] = named
    return out


def sweep_points(runs: Sequence[Run]) -> tuple[list[Run], list[tuple[str, dict[str, str]] | None]]:
    """The runs, a sweep's runs together in the order of its index (where its first run was),
    and per run (sweep name, its swept values) where the folder beside it holds the index of
    a sweep that lists it, else None."""
    from .sweep import read_index_axes

    by_sweep: dict[Path, dict[str, dict[str, str]] | None] = {}
    first: dict[Path, int] = {}
    found, order = [], []
    for i, run in enumerate(runs):
        where = Path(run.folder).resolve()
        if where.parent not in by_sweep:
            points = read_index_axes(where.parent)
            by_sweep[where.parent] = axis_values(points) if points else None
        points = by_sweep[where.parent]
        if points and where.name in points:
            found.append((where.parent.name, points[where.name]))
            order.append((first.setdefault(where.parent, i), list(points).index(where.name)))
        else:
            found.append(None)
            order.append((i, 0))
    ranks = sorted(range(len(runs)), key=order.__getitem__)
    return [runs[i] for i in ranks], [found[i] for i in ranks]


def axes_label(values: dict[str, str]) -> str:
    """``penalty.slope=10, optimizer.name=cma``: what a sweep point varies, the seed aside."""
    return ", ".join(f"{k}={v}" for k, v in values.items() if k != "seed")


def target_record(folder: Path, sense: str, target: float) -> dict[str, Any]:
    """Whether a feasible design reached ``target`` and after how many evaluations; the best feasible value."""
    df = read_evaluation_columns(folder, ["value", "feasible"])
    feasible = df["feasible"].astype(str).str.lower() == "true"
    values = pd.to_numeric(df["value"], errors="coerce").where(feasible)
    hit = (values <= target) if sense == "min" else (values >= target)
    first = int(np.argmax(hit.to_numpy())) if hit.any() else None
    best = values.min() if sense == "min" else values.max()
    return {"target": target, "reached": first is not None,
            "evaluations_to_target": first + 1 if first is not None else math.nan,
            "best_feasible_value": float(best) if pd.notna(best) else math.nan}


def run_record(folder: Path, summary: dict[str, Any], label: str) -> dict[str, Any]:
    """The flat record of one run (RUN_COLUMNS, then best.<name> and unit.<name>)."""
    obj = summary["objective"]
    best = summary.get("best") or {}
    units = summary.get("units") or {}
    design = best.get("design") or {}
    rec: dict[str, Any] = {
        "source": "run",
        "run": label,
        "folder": str(folder),
        "study": summary.get("study"),
        "mechanism": summary.get("mechanism"),
        "objective": obj.get("name"),
        "sense": obj.get("sense"),
        "objective_unit": obj.get("unit", units.get(obj.get("name"), "")),
        "optimizer": summary.get("optimizer"),
        "strategy": strategy_label(summary),
        "seed": summary.get("seed"),
        "variant": settings_variant(summary),
        "status": summary.get("status"),
        "stop_reason": summary.get("stop_reason"),
        "best_feasible": best.get("feasible") if best else None,
        "best_value": as_number(best.get("value")),
        "reference_value": as_number((summary.get("reference") or {}).get("value")),
        "evaluations_to_best": as_number(summary.get("evaluations_to_best")),
        "n_evaluations": as_number(summary.get("n_evaluations")),
        "iteration_of_best": as_number(best.get("iteration")),
        "n_iterations": as_number(summary.get("n_iterations")),
        "restarts": as_number(summary.get("restarts")),
        "model_calls": as_number(summary.get("model_calls")),
        "wall_time_s": as_number(summary.get("wall_time_s")),
    }
    for name in parameter_names(summary):
        rec[f"best.{name}"] = as_number(design.get(name))
        rec[f"unit.{name}"] = units.get(name, "")
    return rec


def paper_records(table: str) -> list[dict[str, Any]]:
    """The records of one of the paper's tables (``PAPER``), in the run record layout."""
    from .mechanisms import MECHANISMS

    spec = paper_table(table)
    mech = MECHANISMS[spec["mechanism"]]
    units = {p.name: p.unit for p in mech.parameters}
    out = []
    for col in spec["columns"]:
        rec = {k: math.nan for k in RUN_COLUMNS}
        rec.update({
            "source": "paper",
            "run": col["label"],
            "folder": None,
            "study": None,
            "mechanism": spec["mechanism"],
            "objective": col["objective"],
            "sense": col["sense"],
            "objective_unit": mech.objectives[col["objective"]].unit,
            "optimizer": col["optimizer"],
            "seed": None,
            "status": "published",
            "stop_reason": None,
            "best_feasible": None,
            "best_value": col["value"],
            "reference_value": spec.get("reference_value", math.nan),
            "n_evaluations": col.get("n_evaluations", math.nan),
            "iteration_of_best": col.get("iteration_of_best", math.nan),
        })
        for name in units:
            rec[f"best.{name}"] = col["design"][name]
            rec[f"unit.{name}"] = units[name]
        out.append(rec)
    return out


# -- the comparison ----------------------------------------------------------------------
@dataclass
class Comparison:
    """Runs (one row each), per-(study, optimizer) statistics and paper references."""

    runs: pd.DataFrame
    groups: pd.DataFrame
    paper: pd.DataFrame
    parameters: list[str]
    paper_table: str | None = None
    notes: list[str] = field(default_factory=list)

    target: float | None = None
    axes: list[str] | None = None  # with runs of a sweep: the swept quantities (axis.<name> columns), seed aside
    reference_front: ReferenceFront | None = None  # with multi-objective runs: what IGD and IGD+ measure to
    front_notes: list[str] = field(default_factory=list)

    def records(self, *, include_paper: bool = True) -> pd.DataFrame:
        """Runs then paper references, every column present (csv/json order)."""
        frames = [self.runs] + ([self.paper] if include_paper and not self.paper.empty else [])
        df = pd.concat(frames, ignore_index=True) if len(frames) > 1 else self.runs.copy()
        df = df.reindex(columns=_columns(self.parameters, self.target, self.axes, self.reference_front is not None))
        for name in (c for c in INT_COLUMNS if c in df):
            # counts stay integers in the csv even where some are missing (nullable Int64)
            df[name] = pd.to_numeric(df[name], errors="coerce").round().astype("Int64")
        return df


def _columns(params: list[str], target: float | None, axes: list[str] | None, fronts: bool = False) -> list[str]:
    return (RUN_COLUMNS + (SWEEP_COLUMNS + [f"axis.{a}" for a in axes] if axes is not None else [])
            + (TARGET_COLUMNS if target is not None else []) + (FRONT_COLUMNS if fronts else [])
            + [f"best.{n}" for n in params] + [f"unit.{n}" for n in params])


def _add_sweep_axes(records: list[dict[str, Any]], points: list) -> list[str] | None:
    """Each sweep run's swept values into its record; the swept quantities of all (None without a sweep)."""
    axes: list[str] | None = None
    for rec, point in zip(records, points):
        if point is not None:
            sweep, values = point
            swept = {k: v for k, v in values.items() if k != "seed"}  # the seed has its own column
            rec.update({"sweep": sweep, "axes": axes_label(values), **{f"axis.{k}": v for k, v in swept.items()}})
            axes = list(dict.fromkeys((axes or []) + list(swept)))
    return axes


def _add_target(records: list[dict[str, Any]], runs: list[Run], target: float) -> None:
    senses = {r["sense"] for r in records}
    if len(senses) > 1:
        raise ConfigError("one target cannot serve a minimised and a maximised objective at once: "
                          "compare them separately", field="--target")
    for rec, run in zip(records, runs):
        rec.update(target_record(run.folder, rec["sense"], target))


def _paper_frame(paper: str, mechanisms: list[str], params: list[str]) -> pd.DataFrame:
    """The paper's columns as records (their parameters appended to ``params``)."""
    precs = paper_records(paper)
    pmech = PAPER[paper]["mechanism"]
    if pmech not in mechanisms:
        raise ConfigError(f"{paper} is the paper's table for the {pmech} mechanism, but the runs are of "
                          f"{', '.join(mechanisms)}", field="--paper")
    for name in (k[5:] for k in precs[0] if k.startswith("best.")):
        if name not in params:
            params.append(name)
    return pd.DataFrame(precs)


def compare(paths: Iterable[str | Path], *, paper: str | None = None, target: float | None = None,
            reference_front: str | Path | None = None) -> Comparison:
    """Read the run folders named by ``paths`` (see runfolder.find_run_folders) into a Comparison.

    With ``target`` (an objective value, in its unit) each run also says whether a
    feasible design reached it and after how many evaluations (from its journal).
    Multi-objective runs are also measured by IGD and IGD+ to a reference front
    (front_compare.py): the front.csv at ``reference_front``, else the union of their fronts.
    """
    runs, points = sweep_points(read_runs(paths))
    records = [run_record(r.folder, r.summary, r.label) for r in runs]
    axes = _add_sweep_axes(records, points)
    if target is not None:
        _add_target(records, runs, target)
    front = fronts.reference_front(runs, None if reference_front is None else Path(reference_front))
    if front is not None:
        for rec, run in zip(records, runs):
            rec.update(fronts.front_record(run, front))
    params = list(dict.fromkeys(name for r in runs for name in r.parameters))
    notes = fronts.absent(runs, front)
    mechanisms = list(dict.fromkeys(r["mechanism"] for r in records))
    if len(mechanisms) > 1:
        notes.append(f"runs of {len(mechanisms)} mechanisms ({', '.join(mechanisms)}): "
                     "a parameter is blank in the runs of a mechanism that does not have it")
    paper_df = _paper_frame(paper, mechanisms, params) if paper is not None else pd.DataFrame()
    cols = _columns(params, target, axes, front is not None)
    table = pd.DataFrame(records).reindex(columns=cols)
    if not paper_df.empty:
        paper_df = paper_df.reindex(columns=cols)
    return Comparison(table, group_statistics(table), paper_df, params, paper, notes, target, axes, front,
                      fronts.notes(front, runs) if front is not None else [])


def _better(values: pd.Series, sense: str) -> float:
    vals = values.dropna()
    if vals.empty:
        return math.nan
    return float(vals.max() if sense == "max" else vals.min())


def _spread(values: pd.Series) -> dict[str, float]:
    """Median, min, max, quartiles (pandas' default: linear interpolation) and IQR; NaN for no values."""
    vals = pd.to_numeric(values, errors="coerce").dropna()
    if vals.empty:
        return dict.fromkeys(("median", "min", "max", "q1", "q3", "iqr"), math.nan)
    q1, q3 = float(vals.quantile(0.25)), float(vals.quantile(0.75))
    return {"median": float(vals.median()), "min": float(vals.min()), "max": float(vals.max()),
            "q1": q1, "q3": q3, "iqr": q3 - q1}


def _target_statistics(grp: pd.DataFrame, sense: str) -> dict[str, Any]:
    reached = grp["reached"].fillna(False).astype(bool)
    to_target = pd.to_numeric(grp["evaluations_to_target"], errors="coerce").dropna()
    feasible_best = pd.to_numeric(grp["best_feasible_value"], errors="coerce")
    return {
        "target": float(grp["target"].iloc[0]),
        "reached": int(reached.sum()),
        "success_rate": float(reached.mean()),
        "evaluations_to_target_median": float(to_target.median()) if not to_target.empty else math.nan,
        "best_feasible_value_median": float(feasible_best.median()),
        "best_feasible_value_best": _better(feasible_best, sense),
    }


def group_statistics(runs: pd.DataFrame) -> pd.DataFrame:
    """Per (study, optimizer, strategy, settings): the number of runs, the seeds, and the spread
    (``_spread``) of the best value and of the evaluations to the best (and, for fronts, of IGD
    and IGD+).

    Runs of a sweep are told apart by their swept values (``axes``); other runs with the same
    study, optimiser and strategy but other settings by a fingerprint of those settings.
    Runs without a best value (no evaluation written) count in ``runs`` but not in
    the statistics.
    """
    if runs.empty:
        return pd.DataFrame()
    swept = "axes" in runs
    runs = runs.assign(strategy=runs["strategy"].fillna("border") if "strategy" in runs else "border",
                       variant=runs["variant"] if "variant" in runs else "",
                       axes=runs["axes"].fillna("") if swept else "",
                       sweep=runs["sweep"].fillna("") if swept else "")
    key = ["study", "optimizer", "strategy", "variant", "axes", "sweep"]
    variants = runs[runs["axes"] == ""].groupby(key[:3], sort=False, dropna=False)["variant"].nunique()
    fields = STAT_FIELDS + (("igd", "igd_plus") if "igd" in runs else ())
    rows = []
    for values, grp in runs.groupby(key, sort=False, dropna=False):
        study, optimizer, strategy, variant, axes, sweep = values
        if not axes and variants.get((study, optimizer, strategy), 1) > 1:
            # the same study, optimiser and strategy with other settings (e.g. via --set): told apart
            optimizer = f"{optimizer} [settings {variant}]"
        first = grp.iloc[0]
        row: dict[str, Any] = {
            "study": study, "optimizer": optimizer, "mechanism": first["mechanism"], "objective": first["objective"],
            "sense": first["sense"], "objective_unit": first["objective_unit"],
            "runs": int(len(grp)), "completed": int((grp["status"] == "completed").sum()),
            "seeds": [None if pd.isna(s) else int(s) for s in grp["seed"]], "strategy": strategy,
            "best_value_best": _better(grp["best_value"], first["sense"]),
            "model_calls_median": float(pd.to_numeric(grp["model_calls"], errors="coerce").median()),
        }
        if swept:
            row.update(sweep=sweep or None, axes=axes or None)
        if "reached" in grp:
            row.update(_target_statistics(grp, first["sense"]))
        for col in fields:
            row.update({f"{col}_{k}": v for k, v in _spread(grp[col]).items()})
        rows.append(row)
    return pd.DataFrame(rows)


# -- output ------------------------------------------------------------------------------
def _cell(value: Any) -> str:
    s = fmt_number(value)
    return s.replace("|", "\\|").replace("\n", " ")


def _missing(x: Any) -> bool:
    return x is None or x is pd.NA or (isinstance(x, float) and math.isnan(x))


def _int(x: Any) -> Any:
    return None if _missing(x) else int(x)


@dataclass
class _Row:
    """One quantity of the human table: a label, the per-run values and their units."""

    label: str
    values: list[Any]
    units: list[str]


def _display_rows(df: pd.DataFrame, params: list[str], axes: Sequence[str] = ()) -> list[_Row]:
    n = len(df)
    none = [""] * n

    def col(name: str) -> list[Any]:
        return [None if _missing(v) else v for v in df[name].tolist()]

    status = []
    for st, why, src in zip(col("status"), col("stop_reason"), col("source")):
        status.append(st if src == "paper" or not why or why == st else f"{st} ({why})")
    best = []
    for v, feas in zip(col("best_value"), col("best_feasible")):
        s = fmt_number(v)
        best.append(f"{s} (infeasible)" if s and feas is not None and not feas else v)
    objective = [f"{o} ({s})" if o else "" for o, s in zip(col("objective"), col("sense"))]
    rows = [
        _Row("study", col("study"), none),
        _Row("optimizer", col("optimizer"), none),
        _Row("seed", [_int(s) for s in col("seed")], none),
        *(_Row(a, col(f"axis.{a}"), none) for a in axes),  # a sweep's swept quantities, one each
        _Row("status", status, none),
        _Row("objective", objective, none),
        _Row("best value", best, [u or "" for u in col("objective_unit")]),
        _Row("f(G)", col("reference_value"), [u or "" for u in col("objective_unit")]),
    ]
    for name in params:
        rows.append(_Row(name, col(f"best.{name}"), [u or "" for u in col(f"unit.{name}")]))
    rows += [
        _Row("evaluations to best", [_int(v) for v in col("evaluations_to_best")], none),
        _Row("evaluations", [_int(v) for v in col("n_evaluations")], none),
        _Row("iteration of best", [_int(v) for v in col("iteration_of_best")], none),
        _Row("iterations", [_int(v) for v in col("n_iterations")], none),
        _Row("wall time", col("wall_time_s"), ["s"] * n),
    ]
    return rows


def _split_unit(row: _Row) -> tuple[str, list[str]]:
    """(shared unit, cells): a unit common to every filled cell goes to the unit column,
    otherwise each cell carries its own."""
    cells = [_cell(v) for v in row.values]
    used = {u for u, c in zip(row.units, cells) if c and u}
    if len(used) <= 1:
        return (used.pop() if used else ""), cells
    return "", [f"{c} {u}" if c and u else c for c, u in zip(cells, row.units)]


def _md_table(header: list[str], rows: list[list[str]], align: list[str]) -> str:
    sep = {"l": ":---", "r": "---:", "c": ":---:"}
    lines = ["| " + " | ".join(h.replace("|", "\\|") for h in header) + " |",
             "| " + " | ".join(sep[a] for a in align) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def markdown_runs(df: pd.DataFrame, params: list[str], layout: Layout = "auto", axes: Sequence[str] = ()) -> str:
    """The human table of run (and paper) records; see the module docstring for the layouts.
    ``axes``: a sweep's swept quantities, one row (runs as columns) or column (runs as rows) each."""
    rows = _display_rows(df, params, axes)
    labels = [str(x) for x in df["run"].tolist()]
    if layout == "auto":
        layout = "runs-as-columns" if len(df) <= AUTO_COLUMNS else "runs-as-rows"
    split = [_split_unit(r) for r in rows]
    if layout == "runs-as-columns":
        header = ["", "unit"] + labels
        body = [[r.label, unit] + cells for r, (unit, cells) in zip(rows, split)]
        return _md_table(header, body, ["l", "l"] + ["r"] * len(labels))
    header = ["run"] + [f"{r.label} [{unit}]" if unit else r.label for r, (unit, _) in zip(rows, split)]
    body = [[_cell(lab)] + [cells[i] for _, cells in split] for i, lab in enumerate(labels)]
    left = 6 + len(axes)  # run, study, optimizer, seed, the swept quantities, status, objective
    return _md_table(header, body, ["l"] * left + ["r"] * (len(header) - left))


def group_names(groups: pd.DataFrame) -> list[str] | None:
    """The groups' names by their swept values (None without runs of a sweep); where two sweeps
    give the same values, the sweep's name goes first (``sweep-a: penalty.slope=10``)."""
    if "axes" not in groups:
        return None
    names = [a if isinstance(a, str) else "" for a in groups["axes"]]
    sweeps = [w if isinstance(w, str) else "" for w in groups["sweep"]]
    shared = {n for n in names if n and len({w for m, w in zip(names, sweeps) if m == n}) > 1}
    return [f"{w}: {n}" if n in shared else n for n, w in zip(names, sweeps)]


def markdown_groups(groups: pd.DataFrame) -> str:
    names = group_names(groups)
    header = ["study", *(["swept axes"] if names else []), "optimizer", "runs", "seeds", "best value: median",
              "min – max", "IQR", "evaluations to best: median", "min – max", "IQR"]
    body = []
    for i, g in enumerate(groups.to_dict("records")):
        unit = g["objective_unit"] or ""

        def with_unit(x: Any) -> str:
            s = fmt_number(x)
            return f"{s} {unit}" if s and unit else s

        seeds = ", ".join("" if s is None else str(s) for s in g["seeds"])
        body.append([
            _cell(g["study"]), *([_cell(names[i])] if names else []), _cell(g["optimizer"]),
            f"{g['runs']}" + (f" ({g['completed']} completed)" if g["completed"] != g["runs"] else ""),
            seeds,
            with_unit(g["best_value_median"]),
            f"{fmt_number(g['best_value_min'])} – {with_unit(g['best_value_max'])}",
            with_unit(g["best_value_iqr"]),
            fmt_number(g["evaluations_to_best_median"]),
            f"{fmt_number(g['evaluations_to_best_min'])} – {fmt_number(g['evaluations_to_best_max'])}",
            fmt_number(g["evaluations_to_best_iqr"]),
        ])
    return _md_table(header, body, ["l"] * (len(header) - 8) + ["r", "l"] + ["r"] * 6)


def markdown_head_to_head(groups: pd.DataFrame) -> str:
    """Per (study, optimizer, strategy): success rate, evaluations to the target, final values, model calls."""
    names = group_names(groups)
    header = ["study", *(["swept axes"] if names else []), "optimizer", "strategy", "runs", "reached target",
              "evaluations to target: median", "best feasible: median", "best feasible: best", "model calls: median"]
    body = []
    for i, g in enumerate(groups.to_dict("records")):
        unit = g["objective_unit"] or ""
        body.append([
            _cell(g["study"]), *([_cell(names[i])] if names else []), _cell(g["optimizer"]), _cell(g["strategy"]),
            str(g["runs"]),
            f"{g['reached']}/{g['runs']}", fmt_number(g["evaluations_to_target_median"]),
            f"{fmt_number(g['best_feasible_value_median'], 5)} {unit}".strip(),
            f"{fmt_number(g['best_feasible_value_best'], 5)} {unit}".strip(),
            fmt_number(g["model_calls_median"], 6),
        ])
    return _md_table(header, body, ["l"] * (len(header) - 6) + ["r"] * 6)


def to_markdown(cmp: Comparison, layout: Layout = "auto") -> str:
    """Runs (and paper references) table, then the across-seeds table when seeds repeat."""
    parts = []
    title = "Comparison of runs"
    if cmp.paper_table:
        title += f", with the paper's {PAPER[cmp.paper_table]['title']}"
    parts.append(f"## {title}")
    parts.append(markdown_runs(cmp.records(), cmp.parameters, layout, cmp.axes or ()))
    notes = ["best value: best design found (its penalised value if marked infeasible); "
             "evaluations to best: evaluations up to and including the best one"]
    if cmp.paper_table == "table3":
        notes.append("paper LC: Table III gives µm; our LC is in 1/mm and the paper's 6.1 reads 6.1e-3 1/mm")
    notes += cmp.notes
    parts.append("\n".join(f"- {n}" for n in notes))
    if not cmp.groups.empty and (cmp.groups["runs"] > 1).any():
        parts.append("## Across seeds (per study and swept axes)" if cmp.axes is not None
                     else "## Across seeds (per study and optimizer)")
        parts.append(markdown_groups(cmp.groups))
        parts.append("- median, min – max and interquartile range (q3 − q1, linear interpolation) over the seeds")
    if cmp.target is not None and not cmp.groups.empty:
        unit = cmp.groups["objective_unit"].iloc[0] or ""
        parts.append(f"## Head-to-head: target {fmt_number(cmp.target, 6)} {unit}".rstrip())
        parts.append(markdown_head_to_head(cmp.groups))
        parts.append("- reached target: runs in which a feasible design met the target; evaluations to target: "
                     "median over those runs (evaluations up to and including the first such design); "
                     "best feasible: the best feasible value a run found; model calls: mechanism evaluations, "
                     "border searches included")
    if cmp.reference_front is not None:
        parts += markdown_fronts(cmp)
    return "\n\n".join(parts) + "\n"


def markdown_fronts(cmp: Comparison) -> list[str]:
    """The multi-objective runs by hypervolume, IGD and IGD+; per group where seeds repeat."""
    runs = cmp.runs[cmp.runs["front_size"].notna()]
    body = [[_cell(r["run"]), _cell(r["optimizer"]), _cell(_int(r["seed"])), fmt_number(_int(r["front_size"])),
             fmt_number(r["hypervolume"]), fmt_number(r["igd"], 4), fmt_number(r["igd_plus"], 4)]
            for r in runs.to_dict("records")]
    parts = ["## Fronts: hypervolume and distance to the reference front",
             _md_table(["run", "optimizer", "seed", "front size", "hypervolume", "IGD", "IGD+"], body,
                       ["l", "l"] + ["r"] * 5)]
    groups = cmp.groups[cmp.groups["igd_median"].notna() & (cmp.groups["runs"] > 1)] if not cmp.groups.empty \
        else cmp.groups
    if not groups.empty:
        rows = [[_cell(g["study"]), _cell(g["optimizer"]), str(g["runs"])]
                + [fmt_number(g[f"{c}_{k}"], 4) for c in ("best_value", "igd", "igd_plus") for k in ("median", "iqr")]
                for g in groups.to_dict("records")]
        parts.append(_md_table(["study", "optimizer", "runs", "hypervolume: median", "IQR", "IGD: median", "IQR",
                                "IGD+: median", "IQR"], rows, ["l", "l"] + ["r"] * 7))
    parts.append("\n".join(f"- {n}" for n in cmp.front_notes))
    return parts


def to_csv(cmp: Comparison) -> str:
    """One row per run, then one per paper reference column (``source`` tells which)."""
    buf = io.StringIO()
    cmp.records().to_csv(buf, index=False, lineterminator="\n")
    return buf.getvalue()


def _records_json(df: pd.DataFrame) -> list[dict[str, Any]]:
    out = []
    for rec in df.to_dict("records"):
        clean = {}
        for k, v in rec.items():
            if _missing(v):
                v = None
            elif k in INT_COLUMNS + ("runs", "completed") and v is not None:
                v = int(v)
            clean[k] = v
        out.append(clean)
    return jsonable(out)


def to_json(cmp: Comparison) -> str:
    data = {
        "format": "penalopt.compare/1",
        "paper_table": cmp.paper_table,
        "parameters": cmp.parameters,
        "runs": _records_json(cmp.records(include_paper=False)),
        "groups": _records_json(cmp.groups) if not cmp.groups.empty else [],
        "paper": _records_json(cmp.paper) if not cmp.paper.empty else [],
    }
    return json.dumps(data, indent=2, ensure_ascii=False) + "\n"


def render(cmp: Comparison, fmt: Format = "markdown", layout: Layout = "auto") -> str:
    if fmt == "markdown":
        return to_markdown(cmp, layout)
    if fmt == "csv":
        return to_csv(cmp)
    if fmt == "json":
        return to_json(cmp)
    raise ConfigError(f"unknown format {fmt!r}; allowed: {', '.join(FORMATS)}", field="--format")
