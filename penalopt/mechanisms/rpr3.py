"""The planar 3-RPR parallel robot (prismatic legs actuated) on the workspace protocol.

Base joints B_k on a circle of radius Rb at angles α_k = 90° + 120°·k; platform joints on a
circle of radius rp at α_k + β in the platform frame; pose u = (x, y, φ), φ in degrees; joint
coordinates v = the leg lengths ρ_k. Leg k closes when |A_k − B_k| = ρ_k, with
A_k = (x, y) + R(φ) p_k. With e_k the unit leg vector, ρ̇_k = e_kᵀ ṗ + (R(φ) p_k × e_k)_z φ̇, so
the kinematic Jacobian J (rows [e_kᵀ, (R p_k × e_k)_z], per radian) is −J_v⁻¹ J_u of the residual
h_k = |A_k − B_k| − ρ_k (J_v = −I): the engine's default. docs/parallel.md.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from ..engine.build import jit
from ..engine.workspace import INDEX_OBJECTIVES, Grid, WorkspaceMechanism, WorkspaceOptions
from .base import Capabilities, Objective, Parameter, Threshold

DEG = math.pi / 180.0


class RPR3Options(WorkspaceOptions):
    workspace: Grid | list[list[float]] | list[float] = Field(
        default_factory=lambda: Grid(grid={"x": [-40.0, 40.0, 20.0], "y": [-40.0, 40.0, 20.0], "phi": [-20.0, 20.0, 10.0]}),
        description="poses (x, y in mm, phi in deg): a grid, a list or one pose")
    rho_min: float = Field(0.0, ge=0, description="shortest leg, mm")
    rho_max: float | None = Field(None, gt=0, description="longest leg, mm; null: no limit")


class RPR3(WorkspaceMechanism):
    name = "rpr3"
    description = "planar 3-RPR parallel robot, prismatic legs actuated (workspace protocol)"
    parameters = (Parameter("Rb", "mm", "radius of the base joints' circle"),
                  Parameter("rp", "mm", "radius of the platform joints' circle"),
                  Parameter("beta", "deg", "angular offset of the platform joints from the base joints'"))
    pose = (("x", "mm"), ("y", "mm"), ("phi", "deg"))
    objectives = {**INDEX_OBJECTIVES,
                  "size": Objective("size", "min", "mm", "radius of the base joints' circle, Rb")}
    capabilities = Capabilities(drawing=True)
    front_objectives = ("gdi", "size")  # dexterity against size (workspace_fraction needs another region)
    n_dependent = 3
    det_threshold = Threshold("det", "-", 1e-9, "|det J_v| = 1 (J_v = −I): the legs are never singular")
    check_codes = ("leg_too_short", "leg_too_long")
    reasons = {"leg_too_short": "a leg is shorter than rho_min at {where}",
               "leg_too_long": "a leg is longer than rho_max at {where}"}
    Options = RPR3Options
    default_length = 100.0  # mm
    # what `penalopt init rpr3` writes (configs/rpr3.yaml's)
    default_bounds = {"Rb": (100.0, 300.0), "rp": (20.0, 150.0), "beta": (-90.0, 90.0)}
    default_reference = {"Rb": 200.0, "rp": 60.0, "beta": 30.0}

    def constants(self):
        rho_max = self.config.rho_max
        return np.array([self.config.rho_min, math.inf if rho_max is None else rho_max])

    def pose_scales(self):
        return np.array([1.0, 1.0, 1.0])

    @staticmethod
    def initial_guess(p, u, c, out):
        _legs(p, u, out, None)

    @staticmethod
    def residual(p, u, v, c, out):
        _legs(p, u, out, None)
        for k in range(3):
            out[k] -= v[k]

    @staticmethod
    def jac_v(p, u, v, c, out):
        out[:, :] = 0.0
        for k in range(3):
            out[k, k] = -1.0

    @staticmethod
    def jac_u(p, u, v, c, out):  # ∂|A_k − B_k|/∂(x, y, φ in degrees)
        rho = np.empty(3)
        _legs(p, u, rho, out)

    @staticmethod
    def checks(p, u, v, jv, ju, c, out):  # mm: ≥ 0 inside the stroke
        out[0] = min(v[0], v[1], v[2]) - c[0]
        out[1] = c[1] - max(v[0], v[1], v[2])

    @staticmethod
    def values(p, r, c, out):  # the indices' slots (0–2) are the kernel's; size is the fourth objective
        out[3] = p[0]

    # -- the drawing (penalopt plot --kind design) ----------------------------------------------
    def home_pose(self) -> np.ndarray:
        """The root of the workspace's tree: the pose every other one is reached from."""
        return self.u[self.order[0]]

    def geometry(self, design, pose) -> dict[str, np.ndarray]:
        """Base joints B_k and platform joints A_k (3, 2), mm, of a design at a pose (x, y, φ°)."""
        rb, rp, beta = (float(q) for q in design)
        a = np.deg2rad(90.0 + 120.0 * np.arange(3))
        base = rb * np.stack([np.cos(a), np.sin(a)], axis=1)
        t = a + np.deg2rad(beta + pose[2])
        joints = np.asarray(pose[:2], dtype=float) + rp * np.stack([np.cos(t), np.sin(t)], axis=1)
        return {"base": base, "joints": joints, "centre": np.asarray(pose[:2], dtype=float)}

    def draw(self, fig, designs, titles, **_):
        """Each design at the home pose: base triangle, legs, platform, the workspace's (x, y) extent."""
        _draw(self, fig, designs, titles)


@jit
def _legs(p, u, rho, ju):  # pragma: no cover - compiled
    """Leg lengths ρ_k (3,), and where ju is given its rows [e_kᵀ, (R p_k × e_k)_z · π/180]."""
    rb, rp, beta = p[0], p[1], p[2] * DEG
    phi = u[2] * DEG
    for k in range(3):
        a = (90.0 + 120.0 * k) * DEG
        qx = rp * math.cos(a + beta + phi)  # R(φ) p_k
        qy = rp * math.sin(a + beta + phi)
        dx = u[0] + qx - rb * math.cos(a)
        dy = u[1] + qy - rb * math.sin(a)
        n = math.sqrt(dx * dx + dy * dy)
        rho[k] = n
        if ju is not None:
            ex, ey = dx / n, dy / n
            ju[k, 0] = ex
            ju[k, 1] = ey
            ju[k, 2] = (qx * ey - qy * ex) * DEG


def _draw(mech: RPR3, fig, designs, titles) -> None:
    """One panel per design: base joints and triangle, the three legs (red and dashed outside the
    stroke [rho_min, rho_max]), the platform triangle and centre, the workspace's (x, y) box."""
    from matplotlib.patches import Polygon, Rectangle

    from ..drawing import collect_legend, figure_legend, fmt, param_text

    fig.set_size_inches(13.0, 7.0)
    axes = np.atleast_1d(fig.subplots(1, len(designs)))
    home = mech.home_pose()
    lo, hi = mech.u[:, :2].min(axis=0), mech.u[:, :2].max(axis=0)
    geoms = [mech.geometry(d, home) for d in designs]
    pts = np.vstack([np.vstack([g["base"], g["joints"]]) for g in geoms] + [lo[None], hi[None]])
    centre, half = 0.5 * (pts.min(axis=0) + pts.max(axis=0)), 0.55 * float((pts.max(axis=0) - pts.min(axis=0)).max())
    rho_min, rho_max = float(mech.config.rho_min), float(mech.config.rho_max)
    legend: dict = {}
    for ax, design, geom, title in zip(axes, designs, geoms, titles):
        base, joints = geom["base"], geom["joints"]
        ax.add_patch(Polygon(base, closed=True, fill=False, edgecolor="black", lw=1.2, ls=":"))
        ax.plot(*base.T, "s", color="black", ms=7, label="base joints B_k (radius Rb)")
        ax.add_patch(Rectangle(lo, *(hi - lo), fill=False, edgecolor="tab:purple", lw=0.9, ls="--",
                               label=f"workspace: x {fmt(lo[0])}…{fmt(hi[0])}, y {fmt(lo[1])}…{fmt(hi[1])} mm"))
        for k in range(3):
            rho = float(np.linalg.norm(joints[k] - base[k]))
            inside = rho_min <= rho <= rho_max
            ax.plot(*np.array([base[k], joints[k]]).T, color="tab:blue" if inside else "tab:red", lw=3.0,
                    ls="-" if inside else "--", label="legs (prismatic, actuated)" if inside else "leg outside its stroke")
            ax.annotate(f"ρ{k + 1} = {fmt(rho)}", 0.5 * (base[k] + joints[k]), fontsize="x-small",
                        xytext=(4, 4), textcoords="offset points")
        ax.add_patch(Polygon(joints, closed=True, facecolor="tab:green", edgecolor="tab:green", alpha=0.3, lw=2.0,
                             label="platform"))
        ax.plot(*joints.T, "o", color="tab:green", ms=6, label="platform joints A_k (radius rp)")
        ax.plot(*geom["centre"], "+", color="black", ms=10, label=f"home pose (φ = {fmt(home[2])}°)")
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_title(title, fontsize="medium")
        ax.text(0.5, -0.1, param_text(mech.parameter_names, mech.units, design), transform=ax.transAxes,
                ha="center", va="top", fontsize="small", family="monospace")
        collect_legend(ax, legend)
    figure_legend(fig, legend)
    fig.subplots_adjust(left=0.06, right=0.98, top=0.88, bottom=0.22, wspace=0.15)
