"""Figures of finished runs, drawn from their result files.

* ``plot_convergence``: best value so far against evaluations, iterations
  (generations) or wall time, several runs on one figure (the paper's Figure 8);
  from history.csv.
* ``plot_design``: the reference design G and the best design side by side
  (Figure 7): for the Hunt platform a 3D drawing of base pivots, cranks, rods and
  platform at the home pose (0, 0, zc) with the workspace cube; for the ejector
  the ball and the arm at several positions over the stroke.
* ``plot_slice``: the penalised objective along the line from G through the
  best design and beyond, with the raw objective, the border points B' and the
  reasons for infeasibility (Figure 3 in one dimension); or along one parameter.

Only result files are read: summary.json and history.csv, plus study.yaml (the
resolved study a run stores) to rebuild the mechanism for the drawings and the
slice. matplotlib is imported inside the functions (the package works without
it) and only its object-oriented API with the Agg canvas is used, so no pyplot
state or GUI backend is touched. Every function writes a PNG (atomically) and
returns its path.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from .drawing import figure, save_png as _save
from .errors import ConfigError, OutputError
from .formatting import fmt_number
from .paper import paper_table
from .runfolder import Run, as_number, load_summary, read_runs, run_labels
from .schema import STUDY_COPY

KINDS = ("convergence", "design", "slice", "animation", "front", "all")
X_AXES = {"evaluations": ("evaluations", "evaluations"),
          "iterations": ("iteration", "iterations (simplex) / generations (GA, ES)"),
          "time": ("wall_s", "wall time [s]")}


# -- matplotlib and files --------------------------------------------------------------
def _safe_name(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]+", "_", label).strip("_") or "run"


# -- reading run folders ---------------------------------------------------------------
def load_run_study(folder: Path):
    """The Study rebuilt from the study.yaml a run folder stores (never from the original file)."""
    from .config import load_yaml, validate_study
    from .study import build_study

    path = Path(folder) / STUDY_COPY
    if not path.is_file():
        raise OutputError(f"{folder}: no {STUDY_COPY} (the resolved study a run stores)")
    spec = validate_study(load_yaml(path), file=str(path))
    return build_study(spec, file=str(path))


def _best_design(study, summary: dict[str, Any], folder: Path) -> np.ndarray:
    best = summary.get("best") or {}
    design = best.get("design")
    if not isinstance(design, dict) or any(n not in design for n in study.names):
        raise OutputError(f"{folder}: the summary holds no best design")
    x = np.array([float(design[n]) if design[n] is not None else math.nan for n in study.names])
    if not np.isfinite(x).all():
        raise OutputError(f"{folder}: the best design has non-finite coordinates")
    return x


def _fmt(x: float, digits: int = 4) -> str:
    return fmt_number(x, digits)


# -- convergence (Figure 8) --------------------------------------------------------------
def plot_convergence(folders: Sequence[str | Path], out: str | Path, *, x: str = "evaluations",
                     paper: str | None = None, labels: Sequence[str] | None = None) -> Path:
    """Best value so far per iteration/generation of each run, on one figure.

    Runs are grouped by objective (one panel per objective and unit). ``x`` is
    "evaluations", "iterations" or "time". ``paper`` ("table1"/"table3") draws
    the paper's best values as horizontal reference lines in matching panels.
    """
    if x not in X_AXES:
        raise ConfigError(f"unknown x-axis {x!r}; allowed: {', '.join(X_AXES)}", field="--x")
    table = paper_table(paper) if paper is not None else None
    folders = [Path(f) for f in folders]
    if not folders:
        raise OutputError("no run folders to plot")
    labels = list(labels) if labels is not None else run_labels(folders)
    panels: dict[tuple[str, str], list] = {}
    for folder, label in zip(folders, labels):
        run = Run(folder, label, load_summary(folder))
        obj = run.summary["objective"]
        panels.setdefault((obj["name"], obj.get("unit", "")), []).append((label, run.summary, run.history()))

    col, xlabel = X_AXES[x]
    fig = figure(9.0, 4.2 * len(panels) + 0.6)
    axes = fig.subplots(len(panels), 1, squeeze=False)[:, 0]
    for ax, ((name, unit), members) in zip(axes, panels.items()):
        sense = members[0][1]["objective"].get("sense", "")
        for label, summary, hist in members:
            h = hist.dropna(subset=[col, "best_value"])
            if h.empty:
                ax.plot([], [], label=f"{label}: no iteration recorded")
                continue
            final = h["best_value"].iloc[-1]
            tag = f"{summary.get('optimizer')}, seed {summary.get('seed')}"
            ax.step(h[col].to_numpy(), h["best_value"].to_numpy(), where="post", lw=1.6,
                    label=f"{label} ({tag}): {_fmt(final)} {unit}")
        if table is not None:
            styles = iter([":", "--", "-."] * 3)
            for ref in table["columns"]:
                if ref["objective"] == name:
                    ax.axhline(ref["value"], color="0.35", lw=1.1, ls=next(styles),
                               label=f"{ref['label']} {_fmt(ref['value'])} {unit}")
        ax.set_ylabel(f"best {name} [{unit}]" if unit else f"best {name}")
        ax.set_xlabel(xlabel)
        ax.set_title(f"{name} ({'maximised' if sense == 'max' else 'minimised'}): best value so far")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small" if len(members) < 8 else "x-small", loc="best")
    fig.tight_layout()
    return _save(fig, Path(out))


# -- design drawings (Figure 7) ----------------------------------------------------------
class NoDrawing(OutputError):
    """The mechanism offers no drawing of a design (it defines no ``draw``)."""


def plot_design(folder: str | Path, out: str | Path, *, label: str | None = None, positions: int = 5) -> Path:
    """G and the best design of one run side by side, drawn from its stored study."""
    folder = Path(folder)
    summary = load_summary(folder)
    study = load_run_study(folder)
    best = _best_design(study, summary, folder)
    g = study.objective.reference.copy()
    label = label or folder.name
    obj = study.mechanism.objective
    values = (as_number((summary.get("reference") or {}).get("value")), as_number((summary.get("best") or {}).get("value")))
    feasible = bool((summary.get("best") or {}).get("feasible", True))
    titles = [f"G (reference): {obj.name} = {_fmt(values[0])} {obj.unit}",
              f"best of {label}: {obj.name} = {_fmt(values[1])} {obj.unit}" + ("" if feasible else " (infeasible)")]
    if not study.mechanism.capabilities.drawing:
        raise NoDrawing(f"{folder}: the {study.mechanism.name} mechanism has no design drawing (it defines no draw())")
    fig = figure(13.0, 7.6)
    study.mechanism.draw(fig, [g, best], titles, positions=positions)
    fig.suptitle(f"{summary.get('study')}: initial and optimal designs ({label})", fontsize="large")
    return _save(fig, Path(out))


# -- animation of the best design's motion -------------------------------------------------
def plot_animation(folder: str | Path, out: str | Path, *, label: str | None = None, fps: int = 20) -> Path:
    """A GIF of the best design over its input motion, for mechanisms with an ``animate`` hook."""
    import os

    folder, out = Path(folder), Path(out)
    summary = load_summary(folder)
    study = load_run_study(folder)
    animate = getattr(study.mechanism, "animate", None)
    if animate is None:
        raise NoDrawing(f"{folder}: the {study.mechanism.name} mechanism has no animation (it defines no animate())")
    best = _best_design(study, summary, folder)
    obj = study.mechanism.objective
    value = as_number((summary.get("best") or {}).get("value"))
    title = f"{label or folder.name}: {obj.name} = {_fmt(value)} {obj.unit};"
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out.parent}: cannot create the folder ({exc.strerror})") from None
    tmp = out.with_name(f".{out.name}.tmp.gif")  # written whole, then renamed: never half a GIF
    try:
        animate(best, tmp, fps=fps, title=title)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


# -- slice of the penalised objective (Figure 3) -----------------------------------------
SAME_POINT = 1e-6  # best and G closer than this in every coordinate (in bound ranges) are the same point


class DegenerateSlice(ConfigError):
    """The line G → best is not defined: the best design is G."""


def slice_designs(study, best: np.ndarray, *, t_max: float = 2.0, points: int = 121,
                  parameter: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(coordinate, designs) of the slice.

    Without ``parameter``: X = G + t(best − G), t in [0, t_max] (t = 0 is G,
    t = 1 the best design). With ``parameter``: that parameter alone varies about
    the best design, from lower − (t_max − 1)(best − lower) to
    upper + (t_max − 1)(upper − best) (half the points on each side), the
    coordinate being the parameter's value.
    """
    if points < 3:
        raise ConfigError(f"must be at least 3 (got {points})", field="--points")
    if not t_max > 0 or not math.isfinite(t_max):
        raise ConfigError(f"must be a positive number (got {t_max})", field="--t-max")
    g = study.objective.reference
    if parameter is None:
        if np.max(np.abs(best - g) / (study.upper - study.lower)) < SAME_POINT:
            raise DegenerateSlice("the best design is G itself (to 1e-6 of the bounds), so the line G → best "
                                  "is not defined; slice along one parameter instead", field="--parameter")
        t = np.unique(np.r_[np.linspace(0.0, t_max, points), 1.0 if t_max >= 1 else t_max])
        return t, g + t[:, None] * (best - g)
    if parameter not in study.names:
        raise ConfigError(f"unknown parameter {parameter!r}; the {study.mechanism.name} mechanism has: {', '.join(study.names)}",
                          field="--parameter")
    j = study.names.index(parameter)
    lo, hi, b = study.lower[j], study.upper[j], best[j]
    half = max(2, points // 2)
    left = b - np.linspace(t_max, 0.0, half, endpoint=False) * (b - lo) if b > lo else np.array([])
    right = b + np.linspace(0.0, t_max, points - len(left)) * (hi - b)
    values = np.unique(np.r_[left, right, lo, hi])
    if b <= lo:  # the best sits on the lower bound: look below it too
        values = np.unique(np.r_[b - np.linspace(t_max - 1.0 if t_max > 1 else 0.5, 0.0, half) * (hi - lo), values])
    xs = np.repeat(best[None, :], values.size, axis=0)
    xs[:, j] = values
    return values, xs


def _spans(coord: np.ndarray, codes: list[str]) -> list[tuple[float, float, str]]:
    """Contiguous runs of equal, non-empty codes as (start, end, code), edges halfway between samples."""
    edges = np.r_[coord[0], (coord[1:] + coord[:-1]) / 2, coord[-1]]
    out = []
    i = 0
    while i < len(codes):
        if not codes[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(codes) and codes[j + 1] == codes[i]:
            j += 1
        out.append((float(edges[i]), float(edges[j + 1]), codes[i]))
        i = j + 1
    return out


def _reason_label(reason: str) -> str:
    code, _, where = reason.partition("@")
    return f"{code} ({where})" if code in ("below_lower", "above_upper") else code


def plot_slice(folder: str | Path, out: str | Path, *, t_max: float = 2.0, points: int = 121,
               parameter: str | None = None, label: str | None = None) -> Path:
    """The penalised objective of a run's study along G → best (or along one parameter).

    Upper panel: the penalised value (what the optimiser sees) and the border
    values f(B'); lower panel: a zoom on the objective itself (the raw value,
    solid where feasible, dotted where the loops close but a test fails), with
    G, the best design and B' marked. Shaded bands give the reason a design is
    infeasible.
    """
    folder = Path(folder)
    summary = load_summary(folder)
    study = load_run_study(folder)
    best = _best_design(study, summary, folder)
    label = label or folder.name
    coord, xs = slice_designs(study, best, t_max=t_max, points=points, parameter=parameter)
    batch = study.objective(xs)
    obj = study.mechanism.objective
    fig = figure(10.0, 8.0)
    axes = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [1.0, 1.2]})
    _shade_reasons(axes, coord, batch)
    _slice_lines(axes, coord, batch, study.objective.settings.slope)
    best_value = as_number(summary["best"].get("value"))
    if parameter is None:
        xlabel = "t, with X = G + t·(best − G)   (t = 0: G, t = 1: best design)"
        marks = [(0.0, study.objective.reference_value(), "G", "s"), (1.0, best_value, "best", "*")]
        _border_points(axes, batch, study.objective.reference, best)
    else:
        j = study.names.index(parameter)
        xlabel = f"{parameter} [{study.mechanism.units[parameter]}]   (other parameters at the best design)"
        marks = [(best[j], best_value, "best", "*")]
        for bound in (study.lower[j], study.upper[j]):
            for ax in axes:
                ax.axvline(bound, color="0.4", lw=0.9, ls="-.",
                           label="bounds" if bound == study.lower[j] and ax is axes[1] else None)
    for ax in axes:
        for xm, ym, name, marker in marks:
            ax.plot([xm], [ym], ls="none", marker=marker, ms=11 if marker == "*" else 7, color="tab:green", mec="black",
                    label=name if ax is axes[1] else None)
    _zoom_on_the_objective(axes[1], batch.raw_value, [ym for _, ym, _, _ in marks])
    title = (f"{summary.get('study')} ({label}): penalised objective "
             + ("along G → best" if parameter is None else f"along {parameter}")
             + f", {obj.name} {'maximised' if obj.sense == 'max' else 'minimised'}")
    _label_slice(fig, axes, f"{obj.name} [{obj.unit}]" if obj.unit else obj.name, xlabel, title)
    return _save(fig, Path(out))


def _shade_reasons(axes, coord: np.ndarray, batch) -> None:
    """A band per run of infeasible designs, coloured by its reason (one legend entry per reason)."""
    codes = ["" if ok else _reason_label(str(r)) for ok, r in zip(batch.feasible.astype(bool), batch.reason)]
    palette = ["tab:red", "tab:olive", "tab:purple", "tab:cyan", "tab:brown", "tab:pink", "tab:gray"]
    colors: dict[str, str] = {}
    for lo_, hi_, code in _spans(coord, codes):
        first = code not in colors
        color = colors.setdefault(code, palette[len(colors) % len(palette)])
        for ax in axes:
            ax.axvspan(lo_, hi_, color=color, alpha=0.14, lw=0,
                       label=f"infeasible: {code}" if first and ax is axes[1] else None)


def _slice_lines(axes, coord: np.ndarray, batch, slope: float) -> None:
    """The penalised value and f(B') above; the objective's own values (feasible solid, else dotted) in both."""
    ax_pen, ax_raw = axes
    feasible = batch.feasible.astype(bool)
    ax_pen.plot(coord, batch.value, color="black", lw=1.6, label=f"penalised objective (slope {_fmt(slope)})")
    if np.isfinite(batch.border_value).any():
        ax_pen.plot(coord, np.where(feasible, np.nan, batch.border_value), color="tab:red", lw=1.0, ls="--",
                    label="f(B'), border value used")
    raw = batch.raw_value
    raw_ok = np.where(feasible, raw, np.nan)
    raw_bad = np.where(~feasible & np.isfinite(raw), raw, np.nan)
    for ax in axes:
        ax.plot(coord, raw_ok, color="tab:blue", lw=2.2, label="objective (feasible)" if ax is ax_raw else None)
        ax.plot(coord, raw_bad, color="tab:blue", lw=1.2, ls=":",
                label="objective where the loops close but a test fails" if ax is ax_raw else None)


def _border_points(axes, batch, g: np.ndarray, best: np.ndarray) -> None:
    """The border points B' found along G → best, at their place t on the line."""
    direction = best - g
    with np.errstate(invalid="ignore"):
        t_b = (batch.border - g) @ direction / float(direction @ direction)
    ok_b = np.isfinite(t_b) & np.isfinite(batch.border_value)
    pts = np.unique(np.round(np.c_[t_b[ok_b], batch.border_value[ok_b]], 9), axis=0)
    if pts.size:
        for ax in axes:
            ax.plot(pts[:, 0], pts[:, 1], ls="none", marker="D", ms=7, mfc="none", mec="tab:red", mew=1.6,
                    label="B' (border found by bisection on [G, X])" if ax is axes[1] else None)


def _zoom_on_the_objective(ax, raw: np.ndarray, marked: list[float]) -> None:
    """The lower panel's range: the objective's finite values and the marked ones, padded."""
    finite_raw = raw[np.isfinite(raw)]
    if not finite_raw.size:
        return
    lo_, hi_ = float(finite_raw.min()), float(finite_raw.max())
    for ym in marked:
        if math.isfinite(ym):
            lo_, hi_ = min(lo_, ym), max(hi_, ym)
    pad = 0.08 * (hi_ - lo_) if hi_ > lo_ else max(abs(hi_) * 0.05, 1e-9)
    ax.set_ylim(lo_ - pad, hi_ + pad)


def _label_slice(fig, axes, ylabel: str, xlabel: str, title: str) -> None:
    ax_pen, ax_raw = axes
    ax_pen.set_ylabel(f"penalised {ylabel}")
    ax_raw.set_ylabel(ylabel)
    ax_raw.set_xlabel(xlabel)
    ax_pen.set_title(title, fontsize="medium")
    ax_raw.set_title("zoom on the objective's own values", fontsize="small")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    ax_pen.legend(fontsize="x-small", loc="best")
    ax_raw.legend(fontsize="x-small", loc="best", ncol=2)
    fig.tight_layout()


# -- all at once -------------------------------------------------------------------------
def plot_runs(paths: Iterable[str | Path], out_dir: str | Path, *, kind: str = "all", x: str = "evaluations",
              paper: str | None = None, parameter: str | None = None, t_max: float = 2.0,
              points: int = 121, notes: list[str] | None = None) -> list[Path]:
    """Figures of the runs named by ``paths`` (run folders or folders holding them) into ``out_dir``.

    convergence.png holds every run; design-<run>.png and slice-<run>.png are one
    per run (slice-<run>-<parameter>.png along one parameter). A run whose best
    design is G itself has no line G → best: its slice is skipped, with a line
    appended to ``notes`` (if given; otherwise DegenerateSlice is raised), so one
    such run does not stop the others.
    """
    if kind not in KINDS:
        raise ConfigError(f"unknown kind {kind!r}; allowed: {', '.join(KINDS)}", field="--kind")
    runs = read_runs(paths)
    if kind in ("slice", "all"):
        # check the slice options on every run before drawing anything
        if points < 3:
            raise ConfigError(f"must be at least 3 (got {points})", field="--points")
        if not t_max > 0 or not math.isfinite(t_max):
            raise ConfigError(f"must be a positive number (got {t_max})", field="--t-max")
        for run in runs if parameter is not None else []:
            if parameter not in run.parameters:
                raise ConfigError(f"unknown parameter {parameter!r} for the run in {run.folder}; it has: "
                                  f"{', '.join(run.parameters)}", field="--parameter")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a folder")
    written: list[Path] = []
    if kind in ("convergence", "all"):
        written.append(plot_convergence([r.folder for r in runs], out_dir / "convergence.png", x=x, paper=paper,
                                        labels=[r.label for r in runs]))
    for run in runs:
        if kind == "front" or (kind == "all" and run.multi):  # a front, no best design
            from .front_plot import plot_front

            written.append(plot_front(run.folder, out_dir / f"front-{_safe_name(run.label)}.png", label=run.label))
        else:
            written += _run_figures(run, out_dir, kind, parameter, t_max, points, notes)
    return written


def _run_figures(run: Run, out_dir: Path, kind: str, parameter: str | None, t_max: float, points: int,
                 notes: list[str] | None) -> list[Path]:
    """The design, animation and slice figures of one run of one objective, as ``kind`` asks."""
    folder, label, name = run.folder, run.label, _safe_name(run.label)
    written: list[Path] = []
    if kind in ("design", "all"):
        try:
            written.append(plot_design(folder, out_dir / f"design-{name}.png", label=label))
        except NoDrawing as exc:
            if kind == "design" or notes is None:
                raise
            notes.append(f"no design figure: {exc}")  # a mechanism without drawing stops nothing else
    if kind == "animation" or (kind == "all" and getattr(load_run_study(folder).mechanism, "animate", None)):
        written.append(plot_animation(folder, out_dir / f"motion-{name}.gif", label=label))
    if kind in ("slice", "all"):
        suffix = f"-{_safe_name(parameter)}" if parameter else ""
        try:
            written.append(plot_slice(folder, out_dir / f"slice-{name}{suffix}.png", t_max=t_max, points=points,
                                      parameter=parameter, label=label))
        except DegenerateSlice as exc:
            if notes is None:
                raise
            notes.append(f"{folder}: no slice: {exc.detail}")
    return written
