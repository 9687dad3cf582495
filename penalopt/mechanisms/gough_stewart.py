"""The 6-UPS Gough–Stewart platform (leg lengths actuated) on the workspace protocol.

Base joints B_i on a circle of radius Rb in the plane z = 0 at angles 120°·k ∓ ab/2; platform
joints on a circle of radius Rp at 120°·k ∓ (60° − ap/2) in the platform frame, so that leg 2k
joins base (120°k − ab/2) to platform (120°k − 60° + ap/2) and leg 2k + 1 base (120°k + ab/2) to
platform (120°k + 60° − ap/2). At home the platform joint plane is H above the base's; the moving
reference point, whose pose u = (x, y, z, rx, ry, rz) is given (mm from home, degrees), lies h0
below the platform joint plane, so p_i = (Rp cos, Rp sin, h0) from it and the joints are at
A_i = (x, y, H − h0 + z) + R p_i, R = R_z(rz) R_y(ry) R_x(rx). The joint coordinates v are the
six leg lengths ρ_i = |A_i − B_i| (residual |A_i − B_i| − ρ_i, J_v = −I).

The kinematic Jacobian is the twist Jacobian: ρ̇_i = s_iᵀ ṫ + ((R p_i) × s_i)ᵀ ω, with s_i the unit
leg vector and ω the platform's angular velocity. It is not ∂ρ/∂(rx, ry, rz) (the engine's
default, −J_v⁻¹ J_u) away from zero rotation, where ω = E(rx, ry, rz)·(ṙx, ṙy, ṙz), so the robot
gives it as ``kinematic_jacobian``. docs/parallel.md.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, field_validator

from ..engine.build import jit
from ..engine.workspace import Grid, WorkspaceMechanism, WorkspaceOptions
from .base import Capabilities, Parameter, Threshold

DEG = math.pi / 180.0


class GoughStewartOptions(WorkspaceOptions):
    workspace: Grid | list[list[float]] | list[float] = Field(
        default_factory=lambda: Grid(grid={"x": [-20.0, 20.0, 20.0], "y": [-20.0, 20.0, 20.0],
                                           "z": [-20.0, 20.0, 20.0], "rx": [-5.0, 5.0, 5.0],
                                           "ry": [-5.0, 5.0, 5.0], "rz": [-5.0, 5.0, 5.0]}),
        description="poses (x, y, z in mm from home, rx, ry, rz in deg): a grid, a list or one pose")
    h0: float = Field(0.0, description="depth of the moving reference point below the platform joint plane, mm")
    rho_min: float = Field(0.0, ge=0, description="shortest leg, mm")
    rho_max: float = Field(math.inf, gt=0, description="longest leg, mm")
    base_joint_max: float = Field(180.0, gt=0, le=180,
                                  description="largest angle of a leg from its home direction at its base joint, "
                                              "deg (180: no limit)")
    platform_joint_max: float = Field(180.0, gt=0, le=180,
                                      description="largest angle of a leg from its home direction at its platform "
                                                  "joint, in the platform frame, deg (180: no limit)")

    @field_validator("rho_max")
    @classmethod
    def _stroke(cls, v, info):
        low = info.data.get("rho_min", 0.0)
        if not v > low:
            raise ValueError(f"must be above rho_min ({low}), got {v}")
        return v


class GoughStewart(WorkspaceMechanism):
    name = "gough-stewart"
    capabilities = Capabilities(drawing=True)
    description = "6-UPS Gough–Stewart platform, leg lengths actuated (workspace protocol)"
    parameters = (Parameter("Rb", "mm", "radius of the base joints' circle"),
                  Parameter("Rp", "mm", "radius of the platform joints' circle"),
                  Parameter("ab", "deg", "angle between the two base joints of a pair"),
                  Parameter("ap", "deg", "angle between the two platform joints of a pair"),
                  Parameter("H", "mm", "height of the platform joint plane above the base's at home"))
    pose = (("x", "mm"), ("y", "mm"), ("z", "mm"), ("rx", "deg"), ("ry", "deg"), ("rz", "deg"))
    n_dependent = 6
    det_threshold = Threshold("det", "-", 1e-9, "|det J_v| = 1 (J_v = −I): the legs are never singular")
    check_codes = ("leg_too_short", "leg_too_long", "base_joint_angle", "platform_joint_angle")
    reasons = {"leg_too_short": "a leg is shorter than rho_min at {where}",
               "leg_too_long": "a leg is longer than rho_max at {where}",
               "base_joint_angle": "a leg leaves its base joint's cone (base_joint_max) at {where}",
               "platform_joint_angle": "a leg leaves its platform joint's cone (platform_joint_max) at {where}"}
    Options = GoughStewartOptions
    default_length = 100.0  # mm

    def draw(self, fig, designs, titles, **_):
        """Each design at home: base and platform joints, the legs, and the reference point's
        positions over the workspace."""
        _draw(self, fig, designs, titles)

    def home_joints(self, design) -> tuple[np.ndarray, np.ndarray]:
        """Base joints B_i and platform joints A_i (6, 3) at the zero pose, mm."""
        legs, arm, rot = np.empty((6, 3)), np.empty((6, 3)), np.empty((3, 3))
        _legs(np.ascontiguousarray(design, dtype=float), np.zeros(6), self.c, legs, arm, rot)
        platform = arm + np.array([0.0, 0.0, design[4] - self.config.h0])
        return platform - legs, platform

    def constants(self):
        o = self.config
        return np.array([o.h0, o.rho_min, o.rho_max, o.base_joint_max, o.platform_joint_max])

    @staticmethod
    def initial_guess(p, u, c, out):  # the closed form: the leg lengths themselves
        _lengths(p, u, c, out)

    @staticmethod
    def residual(p, u, v, c, out):
        _lengths(p, u, c, out)
        for i in range(6):
            out[i] -= v[i]

    @staticmethod
    def jac_v(p, u, v, c, out):
        out[:, :] = 0.0
        for i in range(6):
            out[i, i] = -1.0

    @staticmethod
    def jac_u(p, u, v, c, out):  # ∂|A_i − B_i|/∂u, per mm and per degree of the Euler angles
        rot = np.empty((3, 3))
        _twist_rows(p, u, c, out, rot)
        # ω = E (ṙx, ṙy, ṙz): E's columns R_z R_y e_x = R e_x, R_z e_y, e_z (R = R_z R_y R_x)
        cz, sz = math.cos(u[5] * DEG), math.sin(u[5] * DEG)
        e = ((rot[0, 0], rot[1, 0], rot[2, 0]), (-sz, cz, 0.0), (0.0, 0.0, 1.0))
        for i in range(6):
            m0, m1, m2 = out[i, 3], out[i, 4], out[i, 5]
            for j in range(3):
                out[i, 3 + j] = m0 * e[j][0] + m1 * e[j][1] + m2 * e[j][2]

    @staticmethod
    def kinematic_jacobian(p, u, v, jv, ju, c, out):
        # J per unit of u, as the kernel expects: rows [s_iᵀ, ((R p_i) × s_i)ᵀ·π/180], i.e. per mm and
        # per degree of rotation about the world axes; the kernel's angular weights (180/π)/L
        # turn the last three columns into ((R p_i) × s_i)ᵀ / L, the twist Jacobian normalised by L
        _twist_rows(p, u, c, out, np.empty((3, 3)))

    @staticmethod
    def checks(p, u, v, jv, ju, c, out):
        # stroke margins in mm; joint margins in degrees: the joint's limit less the largest angle
        # of a leg from its direction at the zero pose (the joint mounted along the home leg), at the
        # base in the world frame, at the platform in the platform frame (Rᵀ s_i)
        out[0] = min(v[0], v[1], v[2], v[3], v[4], v[5]) - c[1]
        out[1] = c[2] - max(v[0], v[1], v[2], v[3], v[4], v[5])
        legs = np.empty((6, 3))
        home = np.empty((6, 3))
        arm = np.empty((6, 3))
        rot = np.empty((3, 3))
        _legs(p, np.zeros(6), c, home, arm, rot)
        _legs(p, u, c, legs, arm, rot)
        base, plat = 0.0, 0.0
        for i in range(6):
            n, n0 = _norm(legs, i), _norm(home, i)
            s = legs[i] / n
            s0 = home[i] / n0
            local = np.empty(3)
            for a in range(3):  # Rᵀ s
                local[a] = rot[0, a] * s[0] + rot[1, a] * s[1] + rot[2, a] * s[2]
            base = max(base, _angle(s, s0))
            plat = max(plat, _angle(local, s0))
        out[2] = c[3] - base
        out[3] = c[4] - plat


@jit
def _rotation(rx, ry, rz, out):  # pragma: no cover - compiled
    """R = R_z(rz) R_y(ry) R_x(rx), angles in radians."""
    cx, sx = math.cos(rx), math.sin(rx)
    cy, sy = math.cos(ry), math.sin(ry)
    cz, sz = math.cos(rz), math.sin(rz)
    out[0, 0] = cz * cy
    out[0, 1] = cz * sy * sx - sz * cx
    out[0, 2] = cz * sy * cx + sz * sx
    out[1, 0] = sz * cy
    out[1, 1] = sz * sy * sx + cz * cx
    out[1, 2] = sz * sy * cx - cz * sx
    out[2, 0] = -sy
    out[2, 1] = cy * sx
    out[2, 2] = cy * cx


@jit
def _legs(p, u, c, legs, arm, rot):  # pragma: no cover - compiled
    """Leg vectors A_i − B_i (6, 3), the platform vectors R p_i (6, 3) and R (3, 3) at pose u."""
    rb, rp, ab, ap, hh = p[0], p[1], p[2] * DEG, p[3] * DEG, p[4]
    h0 = c[0]
    _rotation(u[3] * DEG, u[4] * DEG, u[5] * DEG, rot)
    t0, t1, t2 = u[0], u[1], hh - h0 + u[2]
    for k in range(3):
        for j in range(2):
            i = 2 * k + j
            side = -1.0 if j == 0 else 1.0
            tb = 120.0 * k * DEG + side * 0.5 * ab
            tp = 120.0 * k * DEG + side * (60.0 * DEG - 0.5 * ap)
            q0, q1, q2 = rp * math.cos(tp), rp * math.sin(tp), h0  # p_i in the platform frame
            for a in range(3):
                arm[i, a] = rot[a, 0] * q0 + rot[a, 1] * q1 + rot[a, 2] * q2
            legs[i, 0] = t0 + arm[i, 0] - rb * math.cos(tb)
            legs[i, 1] = t1 + arm[i, 1] - rb * math.sin(tb)
            legs[i, 2] = t2 + arm[i, 2]


@jit
def _lengths(p, u, c, out):  # pragma: no cover - compiled
    """The leg lengths |A_i − B_i| (6,) at pose u."""
    legs = np.empty((6, 3))
    _legs(p, u, c, legs, np.empty((6, 3)), np.empty((3, 3)))
    for i in range(6):
        out[i] = _norm(legs, i)


@jit
def _twist_rows(p, u, c, out, rot):  # pragma: no cover - compiled
    """out (6, 6): rows [s_iᵀ, ((R p_i) × s_i)ᵀ·π/180] (per mm, per degree about the world axes)."""
    legs = np.empty((6, 3))
    arm = np.empty((6, 3))
    _legs(p, u, c, legs, arm, rot)
    for i in range(6):
        n = _norm(legs, i)
        s0, s1, s2 = legs[i, 0] / n, legs[i, 1] / n, legs[i, 2] / n
        q0, q1, q2 = arm[i, 0], arm[i, 1], arm[i, 2]
        out[i, 0] = s0
        out[i, 1] = s1
        out[i, 2] = s2
        out[i, 3] = (q1 * s2 - q2 * s1) * DEG
        out[i, 4] = (q2 * s0 - q0 * s2) * DEG
        out[i, 5] = (q0 * s1 - q1 * s0) * DEG


@jit
def _norm(x, i):  # pragma: no cover - compiled
    return math.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1] + x[i, 2] * x[i, 2])


@jit
def _angle(a, b):  # pragma: no cover - compiled
    """The angle between unit vectors a and b in degrees (atan2: exact near 0 and 180)."""
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / DEG


def _draw(mech, fig, designs, titles) -> None:
    """One 3D panel per design at home (the zero pose), on common axes."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from ..drawing import collect_legend, figure_legend, frame_3d, param_text

    fig.set_size_inches(13.0, 7.6)
    h0 = mech.config.h0
    homes = [mech.home_joints(d) for d in designs]
    refs = [mech.u[:, :3] + np.array([0.0, 0.0, d[4] - h0]) for d in designs]  # the reference point over the poses
    pts = np.vstack([np.vstack([b, a, r]) for (b, a), r in zip(homes, refs)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.05
    legend: dict = {}
    for k, (design, (base, plat), ref, title) in enumerate(zip(designs, homes, refs, titles)):
        ax = fig.add_subplot(1, len(designs), k + 1, projection="3d")
        for ring, colour, label in ((base, "black", "base joints (U)"), (plat, "tab:green", "platform joints (S)")):
            closed = np.vstack([ring, ring[:1]])
            ax.plot(*closed.T, color=colour, lw=1.5, label=label)
            ax.add_collection3d(Poly3DCollection([ring], facecolor=colour, edgecolor="none", alpha=0.12))
            ax.scatter(*ring.T, color=colour, s=14)
        for i in range(6):
            ax.plot(*np.array([base[i], plat[i]]).T, color="tab:blue", lw=2.2, gid="leg",
                    label="legs (P, actuated)" if i == 0 else None)
        ax.scatter(*ref.T, color="tab:purple", s=6, alpha=0.5, label="reference point over the workspace")
        frame_3d(ax, centre, half, title, param_text(mech.parameter_names, mech.units, design))
        collect_legend(ax, legend)
    figure_legend(fig, legend)
    fig.subplots_adjust(left=0.02, right=0.98, top=0.9, bottom=0.17, wspace=0.05)
