"""The figure of a multi-objective run: its front among the designs it evaluated.

Two objectives: one plane, objective 1 across, objective 2 up, each in its own
sense and unit. Three or more: the matrix of every pair. In each panel the
feasible non-dominated designs (front.csv) are drawn (joined in order for two), the other
feasible designs are small grey dots, the infeasible ones whose loops closed
(their raw values exist; a threshold failed) are faded crosses, G is a star and
the hypervolume's reference point a triangle. Infeasible designs whose loops do
not close have no objective values and are not drawn (their penalised values lie
far out by construction). The axes span the feasible designs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .drawing import figure, save_png
from .runfolder import Run, load_summary


def front_data(folder: Path) -> dict:
    """The objectives, the front, the other evaluations and G of a multi-objective run folder."""
    run = Run(Path(folder), Path(folder).name, load_summary(folder))
    rows, front = run.front()  # OutputError for a run of one objective
    names = [o["name"] for o in run.objectives]
    designs = [{k: float(v) for k, v in r.items() if k not in names and k != "evaluation"} for r in rows]
    ev = run.evaluations()
    raw = ev[[f"raw_value_{n}" for n in names]].to_numpy(dtype=float)
    feasible = ev["feasible"].to_numpy(dtype=bool)
    closed = ~feasible & np.all(np.isfinite(raw), axis=1)
    summary = run.summary
    ref = summary["front"]["reference_point"]
    return {"objectives": run.objectives, "names": names, "front": front, "rows": rows, "designs": designs,
            "feasible": raw[feasible],
            "infeasible": raw[closed], "G": np.array([summary["reference_values"][n] for n in names]),
            "reference": np.array([ref[n] for n in names]), "hypervolume": summary["front"]["hypervolume"]}


def _label(o: dict) -> str:
    return f"{o['name']} [{o['unit']}] ({'min' if o['sense'] == 'min' else 'max'})"


def _panel(ax, data: dict, i: int, j: int, legend: bool, joined: bool, numbered: bool = False) -> None:
    feas, front = data["feasible"], data["front"]
    ax.scatter(feas[:, i], feas[:, j], s=6, color="0.75", label="feasible designs evaluated", zorder=1)
    inf = data["infeasible"]
    ax.scatter(inf[:, i], inf[:, j], s=10, marker="x", color="tab:red", alpha=0.18, linewidths=0.8,
               label="infeasible (loops closed, a threshold failed)", zorder=0)
    order = np.argsort(front[:, i], kind="stable")
    # two objectives: the front is a curve; a pair of three or more is a projection, not a curve
    ax.plot(front[order, i], front[order, j], "-o" if joined else "o", color="tab:blue", ms=3.5, lw=1.2,
            label=f"front ({len(front)} designs)", zorder=3)
    if numbered:  # each point named by its row of front.csv (1 = the first), as the report's table lists them
        for k, (a, b) in enumerate(front[:, [i, j]], start=1):
            ax.annotate(str(k), (a, b), textcoords="offset points", xytext=(3, 3), fontsize=6, color="tab:blue")
    ax.plot(data["G"][i], data["G"][j], "*", color="black", ms=12, label="G (reference design)", zorder=4)
    ax.plot(data["reference"][i], data["reference"][j], "^", color="tab:purple", ms=8,
            label="hypervolume reference point", zorder=4)
    span = np.vstack([feas[:, [i, j]], data["G"][[i, j]][None, :], data["reference"][[i, j]][None, :]])
    lo, hi = span.min(axis=0), span.max(axis=0)
    pad = 0.05 * np.where(hi > lo, hi - lo, 1.0)
    ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
    ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(fontsize="x-small", loc="best")


def plot_front(folder: str | Path, out: str | Path, *, label: str | None = None, numbered: bool = False) -> Path:
    """front.png of a multi-objective run: one plane for two objectives, the pairwise matrix for more.

    ``numbered``: each front design carries its row number in front.csv (two objectives)."""
    data = front_data(Path(folder))
    m = len(data["names"])
    title = f"{label or Path(folder).name}: front of {len(data['front'])} designs, hypervolume {data['hypervolume']:.6g}"
    if m == 2:
        fig = figure(8.0, 6.0)
        ax = fig.subplots()
        _panel(ax, data, 0, 1, legend=True, joined=True, numbered=numbered)
        ax.set_xlabel(_label(data["objectives"][0]))
        ax.set_ylabel(_label(data["objectives"][1]))
    else:
        fig = figure(3.2 * m, 3.0 * m)
        axes = fig.subplots(m, m, squeeze=False)
        for r in range(m):
            for c in range(m):
                ax = axes[r, c]
                if r == c:  # the diagonal names the objective of its row and column
                    ax.axis("off")
                    ax.text(0.5, 0.5, _label(data["objectives"][r]), ha="center", va="center", fontsize="small",
                            transform=ax.transAxes)
                    continue
                _panel(ax, data, c, r, legend=(r, c) == (1, 0), joined=False, numbered=numbered)
                if r == m - 1:
                    ax.set_xlabel(data["names"][c], fontsize="small")
                if c == 0:
                    ax.set_ylabel(data["names"][r], fontsize="small")
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    return save_png(fig, Path(out))
