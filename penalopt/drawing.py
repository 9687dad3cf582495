"""Figure helpers shared by the plots and by mechanisms' ``draw`` hooks.

matplotlib is imported inside the functions (the package works without it) and only
its object-oriented API with the Agg canvas is used: no pyplot state, no GUI backend.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import OutputError
from .formatting import fmt_number

DPI = 120


def save_png(fig, path) -> Path:
    """Write the figure as PNG through a temporary file in the same folder, then rename."""
    from .atomic import atomic_write

    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{path.parent}: cannot create the folder ({exc.strerror})") from None
    try:
        atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=DPI))
    except OSError as exc:
        raise OutputError(f"{path}: cannot write it ({exc.strerror})") from None
    return path


def figure(width: float, height: float):
    """A matplotlib Figure on an Agg canvas (no pyplot)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:  # pragma: no cover - depends on the environment
        raise OutputError("plots need matplotlib: pip install 'penalopt[plot]'") from None
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def collect_legend(ax, legend: dict) -> None:
    """Gather an axis' legend entries once each (side-by-side panels share one legend)."""
    for handle, text in zip(*ax.get_legend_handles_labels()):
        legend.setdefault(text, handle)


def figure_legend(fig, legend: dict) -> None:
    fig.legend(list(legend.values()), list(legend.keys()), loc="lower center", ncol=4, fontsize="small", frameon=False)


def frame_3d(ax, centre, half: float, title: str, caption: str) -> None:
    """A mechanism's 3D panel: equal axes in mm over centre ± half, the common view, a title and a caption below."""
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=18, azim=-58)
    ax.set_xlabel("X [mm]")
    ax.set_ylabel("Y [mm]")
    ax.set_zlabel("Z [mm]")
    ax.set_title(title, fontsize="medium")
    ax.text2D(0.5, -0.04, caption, transform=ax.transAxes, ha="center", va="top", fontsize="x-small", family="monospace")


def param_text(names: Sequence[str], units: dict[str, str], x: np.ndarray, per_line: int = 5) -> str:
    """'name = value unit' for every parameter, a few per line, for a panel's caption."""
    items = [f"{n} = {fmt_number(v)} {units[n]}" for n, v in zip(names, x)]
    return "\n".join(",  ".join(items[i:i + per_line]) for i in range(0, len(items), per_line))


def fmt(x: Any, digits: int = 4) -> str:
    return fmt_number(x, digits)


def cube_view(ax, centre, half: float, elev: float, azim: float, labels: Sequence[str]) -> None:
    """A 3-D panel with equal axes: the cube of half-side ``half`` about ``centre``, seen from (elev, azim)."""
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_zlabel(labels[2])


def design_caption(ax, mech, design, title: str, legend: dict) -> None:
    """A design panel's title, its parameters below it, and its legend entries gathered."""
    ax.set_title(title, fontsize="medium")
    ax.text2D(0.5, -0.04, param_text(mech.parameter_names, mech.units, design), transform=ax.transAxes, ha="center",
              va="top", fontsize="x-small", family="monospace")
    collect_legend(ax, legend)


def draw_legs(ax, pivots, knees, joints, closable, names: Sequence[str]) -> None:
    """A parallel robot's legs, pivot → knee (the driven link) → platform joint, with the pivots and
    joints marked; a leg that cannot close is a dashed line from pivot to joint. ``names``: the
    legend's words for the driven links, the distal links and a leg that does not close."""
    first_open = int(np.argmin(closable)) if not np.all(closable) else -1
    for i, (a, c, p) in enumerate(zip(pivots, knees, joints)):
        if closable[i]:
            ax.plot(*np.array([a, c]).T, color="tab:blue", lw=2.5, label=names[0] if i == 0 else None)
            ax.plot(*np.array([c, p]).T, color="tab:orange", lw=1.8, label=names[1] if i == 0 else None)
        else:
            ax.plot(*np.array([a, p]).T, color="tab:red", lw=1.0, ls="--", label=names[2] if i == first_open else None)
    ax.scatter(*np.asarray(pivots).T, color="black", s=14)
    ax.scatter(*np.asarray(joints).T, color="tab:green", s=14)
