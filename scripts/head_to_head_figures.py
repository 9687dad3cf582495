"""Convergence figures of the head-to-head of constraint strategies (docs/strategies.md).

    python scripts/head_to_head_figures.py results/sweeps/strategies-hunt results/sweeps/strategies-hunt-deterministic \
        --out docs/figures/strategies-hunt.png [--target 58.5]

One panel per optimiser, one line per strategy: the median over the seeds of the
best feasible value found so far, against evaluations (the band spans the
seeds' quartiles). Everything is read from the run folders.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

from penalopt.runfolder import find_run_folders, load_summary, read_evaluations, strategy_label

COLOURS = {"border": "#e41a1c", "death": "#377eb8", "static": "#4daf4a", "deb": "#984ea3"}


def best_so_far(folder: Path, sense: str, n: int) -> np.ndarray:
    df = read_evaluations(folder)
    values = np.where(df["feasible"].to_numpy(bool), df["value"].to_numpy(float), np.nan)
    signed = np.where(np.isnan(values), np.inf, values if sense == "min" else -values)
    best = np.minimum.accumulate(signed)
    best = best if sense == "min" else -best
    out = np.full(n, np.nan)
    out[: min(n, best.size)] = best[:n]
    if best.size < n:  # a run that stopped early keeps its last value
        out[best.size:] = best[-1] if best.size else np.nan
    return np.where(np.isfinite(out), out, np.nan)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--target", type=float, default=None)
    ap.add_argument("--title", default=None)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = defaultdict(list)
    info = {}
    for folder in find_run_folders(args.paths):
        s = load_summary(folder)
        runs[(s["optimizer"], strategy_label(s))].append(folder)
        info = {"sense": s["objective"]["sense"], "unit": s["objective"].get("unit", ""), "name": s["objective"]["name"],
                "n": max(info.get("n", 0), int(s.get("n_evaluations") or 0)), "study": s["study"]}
    optimizers = sorted({o for o, _ in runs}, key=lambda o: ["cma", "de", "es", "ga", "simplex", "lbfgsb"].index(o)
                        if o in ["cma", "de", "es", "ga", "simplex", "lbfgsb"] else 99)
    n = info["n"]
    x = np.arange(1, n + 1)
    cols = 3
    rows = -(-len(optimizers) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), sharex=True, sharey=True,
                             constrained_layout=True, squeeze=False)
    curves_all = []
    for ax, opt in zip(axes.flat, optimizers):
        for strategy, colour in COLOURS.items():
            folders = runs.get((opt, strategy))
            if not folders:
                continue
            curves = np.array([best_so_far(f, info["sense"], n) for f in folders])
            curves_all.append(curves)
            with np.errstate(all="ignore"):
                med = np.nanmedian(curves, axis=0)
                q1, q3 = np.nanpercentile(curves, 25, axis=0), np.nanpercentile(curves, 75, axis=0)
            ax.plot(x, med, color=colour, label=f"{strategy}", lw=1.4)
            if len(folders) > 1:
                ax.fill_between(x, q1, q3, color=colour, alpha=0.15, lw=0)
        if args.target is not None:
            ax.axhline(args.target, color="k", ls=":", lw=1)
        seeds = max(len(runs.get((opt, s), [])) for s in COLOURS)
        ax.set_title(f"{opt} ({seeds} seed{'s' if seeds > 1 else ''})")
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(optimizers):]:
        ax.set_visible(False)
    finals = np.array([np.nanmedian(c[:, -1]) for c in curves_all])
    finals = finals[np.isfinite(finals)]
    if finals.size:  # from the best value to well past the worst final median: the race, not the start
        span = max(finals.max() - finals.min(), 1e-3 * abs(finals.max()))
        lo, hi = finals.min() - 0.3 * span, finals.max() + 0.6 * span
        if info["sense"] == "max":
            lo, hi = finals.min() - 0.6 * span, finals.max() + 0.3 * span
        axes[0, 0].set_ylim(lo, hi)
    for ax in axes[-1]:
        ax.set_xlabel("evaluations")
    for ax in axes[:, 0]:
        ax.set_ylabel(f"best feasible {info['name']} [{info['unit']}]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4)
    fig.suptitle(args.title or f"{info['study']}: median best feasible value so far (band: quartiles over seeds)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"written: {args.out}")


if __name__ == "__main__":
    main()
