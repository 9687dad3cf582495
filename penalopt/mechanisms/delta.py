"""Clavel's Delta robot (arm angles actuated) on the workspace protocol.

Arm k (k = 0, 1, 2) turns in the vertical plane at azimuth α_k = 120°·k, u_k = (cos α_k,
sin α_k, 0), about a pivot at R·u_k; θ_k is measured downward from the base plane. Elbow
E_k = (R + La cos θ_k) u_k − La sin θ_k z; platform centre p = (x, y, z) (z < 0 below the base,
mm); platform joint P_k = p + r·u_k; forearm s_k = P_k − E_k of length Lb. Joint coordinates
v = (θ_1, θ_2, θ_3) in radians.

Leg k closes when h_k = (|s_k|² − Lb²)/(2 La Lb) = 0 (≈ (|s_k| − Lb)/La near closure, unit-free).
Differentiating |s_k|² = Lb²: s_k·ṗ = (s_k·∂E_k/∂θ_k) θ̇_k, so J = J_θ⁻¹ J_x with J_x rows s_kᵀ
and J_θ = diag(s_k·∂E_k/∂θ_k); here J_u = J_x/(La Lb) and J_v = −J_θ/(La Lb), so the engine's
−J_v⁻¹ J_u is that J. J_v[k, k] = −cos∠(s_k, t_k), t_k the arm's unit tangent: the conditioning
test |det J_v| ≥ ε keeps every forearm away from the plane normal to its arm's tangent (the
serial singularity, arm and forearm aligned in the arm's plane: the workspace's outer and inner
border); the dexterity test 1/κ₂(J) ≥ ε adds the parallel singularities (J_x singular).
The elbow-out branch is the one with J_θ > 0 (the elbow outside the line from the pivot to the
platform joint, seen in the arm's plane). docs/parallel.md.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, field_validator

from ..engine.build import jit
from ..engine.workspace import Grid, WorkspaceMechanism, WorkspaceOptions
from .base import Capabilities, Parameter, Threshold

DEG = math.pi / 180.0


class DeltaOptions(WorkspaceOptions):
    workspace: Grid | list[list[float]] | list[float] = Field(
        default_factory=lambda: Grid(grid={"x": [-100.0, 100.0, 50.0], "y": [-100.0, 100.0, 50.0],
                                           "z": [-450.0, -300.0, 50.0]}),
        description="platform-centre poses (x, y, z in mm, z < 0 below the base): a grid, a list or one pose")
    theta_min: float = Field(-90.0, ge=-180.0, le=180.0, description="highest arm angle, deg (θ downward from the base plane)")
    theta_max: float = Field(90.0, ge=-180.0, le=180.0, description="lowest arm angle, deg")
    reach_max: float = Field(math.inf, gt=0, description="largest R + La, mm: the arms' swept circle fits the frame")

    @field_validator("theta_max")
    @classmethod
    def _above_min(cls, v, info):
        lo = info.data.get("theta_min")
        if lo is not None and not v > lo:
            raise ValueError(f"must be greater than theta_min ({lo}°)")
        return v


class Delta(WorkspaceMechanism):
    name = "delta"
    capabilities = Capabilities(drawing=True)
    description = "Clavel's Delta robot, arm angles actuated (workspace protocol)"
    parameters = (Parameter("R", "mm", "radius of the arm pivots"),
                  Parameter("r", "mm", "radius of the platform joints"),
                  Parameter("La", "mm", "arm length"),
                  Parameter("Lb", "mm", "forearm length"))
    pose = (("x", "mm"), ("y", "mm"), ("z", "mm"))
    n_dependent = 3
    det_threshold = Threshold("det", "-", 1e-3, "|det J_v| = Π_k cos∠(forearm_k, arm tangent_k): serial singularities")
    check_codes = ("elbow_in", "arm_too_high", "arm_too_low")
    reasons = {"elbow_in": "an elbow is on the inner side of its leg at {where} (the elbow-out branch was left)",
               "arm_too_high": "an arm is above its highest angle theta_min at {where}",
               "arm_too_low": "an arm is below its lowest angle theta_max at {where}"}
    constraint_names = ("reach",)
    Options = DeltaOptions

    def constants(self):
        return np.array([self.config.theta_min * DEG, self.config.theta_max * DEG, self.config.reach_max])

    @staticmethod
    def constraints(p, c, out):  # mm, ≤ 0 holds
        out[0] = p[0] + p[2] - c[2]

    @staticmethod
    def initial_guess(p, u, c, out):  # the elbow-out closed form at the root pose
        for k in range(3):
            out[k] = elbow_out(p, u[0], u[1], u[2], k)

    @staticmethod
    def residual(p, u, v, c, out):
        for k in range(3):
            sx, sy, sz, tx, ty, tz = _forearm(p, u, v[k], k)
            out[k] = (sx * sx + sy * sy + sz * sz - p[3] * p[3]) / (2.0 * p[2] * p[3])

    @staticmethod
    def jac_v(p, u, v, c, out):  # −J_θ/(La Lb), per radian
        out[:, :] = 0.0
        for k in range(3):
            sx, sy, sz, tx, ty, tz = _forearm(p, u, v[k], k)
            out[k, k] = -(sx * tx + sy * ty + sz * tz) / (p[2] * p[3])

    @staticmethod
    def jac_u(p, u, v, c, out):  # J_x/(La Lb), per mm
        for k in range(3):
            sx, sy, sz, tx, ty, tz = _forearm(p, u, v[k], k)
            out[k, 0] = sx / (p[2] * p[3])
            out[k, 1] = sy / (p[2] * p[3])
            out[k, 2] = sz / (p[2] * p[3])

    @staticmethod
    def checks(p, u, v, jv, ju, c, out):  # ≥ 0 passes: −J_v[k, k] (elbow-out), then the arm travel in rad
        out[0] = -max(jv[0, 0], jv[1, 1], jv[2, 2])
        out[1] = min(v[0], v[1], v[2]) - c[0]
        out[2] = c[1] - max(v[0], v[1], v[2])

    # -- drawing ------------------------------------------------------------------------------
    def home_pose(self) -> np.ndarray:
        return self.u[self.order[0]]

    def geometry(self, design, pose) -> dict[str, np.ndarray]:
        """Pivots, elbows (elbow-out closed form, NaN where a leg cannot close) and platform joints."""
        R, r, La, _ = (float(x) for x in design)
        az = np.radians(120.0 * np.arange(3))
        uk = np.stack([np.cos(az), np.sin(az), np.zeros(3)], axis=1)
        theta = np.array([elbow_out(np.asarray(design, float), *map(float, pose), k) for k in range(3)])
        elbows = (R + La * np.cos(theta))[:, None] * uk - (La * np.sin(theta))[:, None] * np.array([0.0, 0.0, 1.0])
        joints = np.asarray(pose, float) + r * uk
        closable = np.isclose(np.linalg.norm(joints - elbows, axis=1), design[3], rtol=1e-9)
        return {"pivots": R * uk, "elbows": np.where(closable[:, None], elbows, np.nan), "joints": joints,
                "closable": closable}

    def draw(self, fig, designs, titles, **_):
        """Each design at the home pose, with the workspace's bounding box (one 3-D panel each)."""
        _draw(self, fig, designs, titles)


@jit
def _forearm(p, u, theta, k):  # pragma: no cover - compiled
    """Forearm s_k = P_k − E_k(θ) and ∂E_k/∂θ_k (per radian) of arm k."""
    R, r, La = p[0], p[1], p[2]
    a = 120.0 * k * DEG
    ca, sa = math.cos(a), math.sin(a)
    ct, st = math.cos(theta), math.sin(theta)
    rad = R + La * ct
    sx = u[0] + r * ca - rad * ca
    sy = u[1] + r * sa - rad * sa
    sz = u[2] + La * st
    return sx, sy, sz, -La * st * ca, -La * st * sa, -La * ct


@jit
def elbow_out(p, x, y, z, k):  # pragma: no cover - compiled
    """θ_k of the elbow-out branch in closed form (law of cosines in the arm's plane).

    In the arm's plane, from the pivot: the platform joint's projection at (a, w) (a radial
    outward, w downward) = d (cos ψ, sin ψ), its distance b from the plane; |P − E|² = Lb² reads
    d² + La² − 2 La d cos(θ − ψ) = Lb² − b², so θ = ψ ∓ γ; elbow-out is ψ − γ (J_θ = La d sin γ > 0).
    Where the leg cannot close the cosine is clipped to ±1 (Newton–Raphson then fails there)."""
    R, r, La, Lb = p[0], p[1], p[2], p[3]
    a = 120.0 * k * DEG
    ca, sa = math.cos(a), math.sin(a)
    ar = x * ca + y * sa + r - R
    b = -x * sa + y * ca
    w = -z
    d = math.sqrt(ar * ar + w * w)
    cg = (d * d + La * La - Lb * Lb + b * b) / (2.0 * La * d)
    cg = min(1.0, max(-1.0, cg))
    return math.atan2(w, ar) - math.acos(cg)


def _box_edges(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    corners = np.array([[hi[i] if (j >> i) & 1 else lo[i] for i in range(3)] for j in range(8)])
    return [corners[[a, b]] for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]


def _draw(mech, fig, designs, titles) -> None:
    from ..drawing import cube_view, design_caption, draw_legs, figure_legend

    fig.set_size_inches(13.0, 7.6)
    pose = mech.home_pose()
    geoms = [mech.geometry(np.asarray(d, float), pose) for d in designs]
    lo_ws, hi_ws = mech.u.min(axis=0), mech.u.max(axis=0)
    pts = np.vstack([np.vstack([g["pivots"], g["joints"], np.where(np.isfinite(g["elbows"]), g["elbows"], 0.0)])
                     for g in geoms] + [lo_ws, hi_ws, np.zeros(3)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.05
    legend: dict = {}
    for n, (design, geom, title) in enumerate(zip(designs, geoms, titles)):
        ax = fig.add_subplot(1, len(designs), n + 1, projection="3d")
        circle = np.linspace(0.0, 2 * np.pi, 73)
        ring = np.stack([np.cos(circle), np.sin(circle), np.zeros_like(circle)], axis=1)
        base = design[0] * ring
        ax.plot(*base.T, color="black", lw=1.2, label="base (arm pivots, radius R)")
        plat = pose + design[1] * ring
        ax.plot(*plat.T, color="tab:green", lw=2.0, label="platform (radius r) at home")
        draw_legs(ax, geom["pivots"], geom["elbows"], geom["joints"], geom["closable"],
                  ("arms (La)", "forearms (Lb)", "leg does not close at home"))
        for i, edge in enumerate(_box_edges(lo_ws, hi_ws)):
            ax.plot(*edge.T, color="tab:purple", lw=0.8, ls=":",
                    label=f"required workspace ({len(mech.u)} poses)" if i == 0 else None)
        cube_view(ax, centre, half, 16, -78, ("x [mm]", "y [mm]", "z [mm]"))
        ax.zaxis.labelpad = 10
        design_caption(ax, mech, design, title, legend)
    figure_legend(fig, legend)
    fig.subplots_adjust(left=0.02, right=0.98, top=0.9, bottom=0.17, wspace=0.05)
