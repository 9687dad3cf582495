"""The Hunt platform (6-RSS) on the workspace protocol: the same model as hunt.py, as scalar functions.

The physics of penalopt/mechanisms/hunt.py (docs/hunt.md) written for the engine: pose
u = (x, y, z, roll, pitch, yaw) relative to the workspace centre (0, 0, zc), mm and degrees,
R = Rz(yaw) Ry(pitch) Rx(roll); v = the six crank angles φ_i (rad); leg i closes when
h_i = (|P_i − C_i(φ_i)|² − LS²)/LS² = 0, with P_i the platform joint and C_i the crank tip.
Its GDI comes from the protocol's dexterity machinery: J = A_inv (rows
[s_iᵀ, (r_i × s_i)ᵀ] / (s_i·(e_i×c_i)), per radian) with the angular columns multiplied by LC
(the design's inverse characteristic length), the same κ as hunt.py's A_inv·diag(1/LC, 1).

Differences from hunt.py, all of them deliberate so that the verdicts and the GDI are the same:
the continuation starts each pose from its parent's crank angles without a tangent predictor
(``jac_u`` is zero; hunt.py has none), the conditioning test is hunt.py's normalised
∏|cos γ_i| ≥ ε (``conditioning_measure``), and there is no dexterity test. The margin is
hunt.py's closed form ∏cos²γ_i/ε² − 1 from each leg's reach (``assembly_margin``: no
Newton–Raphson, so the border search brackets it first and the engine probes the failing pose
first), and each pose's rotation is computed once (``configuration_data``, u[6:15]). Its Newton
steps are hunt_kernel.py's: each leg's reach in its crank plane written once per pose
(``begin_margin``, which returns the pose's closed-form margin from the same terms, so that the
sweep needs no separate margin pass) and each crank angle's cosine and sine carried beside it and
turned by the step (``step``), so a step makes no libm call. The engine reduces 1/κ₂ of eight
poses side by side as hunt.py does (engine/linalg.py, docs/engine.md). tests/test_hunt_workspace.py holds the two equal.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from ..engine.build import jit
from ..engine.linalg import cos_sin
from ..engine.workspace import Grid, WorkspaceMechanism, WorkspaceOptions
from .base import Capabilities
from .hunt import HuntPlatform

DEG = math.pi / 180.0
LEG = 15  # numbers per leg in the design constants: pivot, axis e, û, ŵ, platform joint


def _default_workspace() -> Grid:  # the paper's: a 60 mm cube, 5³ positions × roll, pitch ∈ {−15, 0, 15}°
    cube, ang = [-30.0, 30.0, 15.0], [-15.0, 15.0, 15.0]
    return Grid(grid={"x": cube, "y": cube, "z": cube, "roll": ang, "pitch": ang, "yaw": 0.0})


class HuntWorkspaceOptions(WorkspaceOptions):
    workspace: Grid | list[list[float]] | list[float] = Field(
        default_factory=_default_workspace, description="poses (x, y, z mm; roll, pitch, yaw deg) about (0, 0, zc)")
    characteristic_length: float | str | None = Field("LC", description="L: the design's LC (1/mm), as Table II")


class HuntWorkspace(WorkspaceMechanism):
    name = "hunt-workspace"
    description = "6-DoF Hunt platform (6-RSS) on the workspace protocol: GDI over a required workspace"
    parameters = HuntPlatform.parameters
    objectives = {"gdi": HuntPlatform.objectives["gdi"]}
    pose = (("x", "mm"), ("y", "mm"), ("z", "mm"), ("roll", "deg"), ("pitch", "deg"), ("yaw", "deg"))
    n_dependent = 6
    # partitioned conditioning is hunt.py's normalised determinant (conditioning_measure), under
    # hunt.py's threshold; no dexterity test (hunt.py has none: a pose of 1/κ = 0 lowers the GDI)
    det_threshold = HuntPlatform.thresholds[0]
    dexterity = None
    Options = HuntWorkspaceOptions
    default_bounds = HuntPlatform.default_bounds
    default_reference = HuntPlatform.default_reference
    capabilities = Capabilities(drawing=True)

    def pose_scales(self):
        return np.ones(6)

    prepared_size = 6 * LEG  # each leg's fixed geometry, derived once per design, after ε (c[0])

    def constants(self):
        return np.array([self.eps_in_force()])

    def configuration_data(self):  # each pose's rotation matrix, once: u[6:15]
        return np.array([_rotation(np.ascontiguousarray(row)) for row in self.u])

    @staticmethod
    def prepare(p, c, out):
        for i in range(6):
            _leg(p, i, out[i * LEG:(i + 1) * LEG])

    @staticmethod
    def assembly_margin(p, u, c):  # hunt.py's closed-form margin: P/ε² − 1, P = ± ∏ cos²γ
        prod, closes = 1.0, True
        for i in range(6):
            _du, _dw, _k, tau2 = _leg_reach_margin(p, u, c, i)
            closes, prod = closes and tau2 >= 0.0, prod * abs(tau2)
        return (prod if closes else -prod) / (c[0] * c[0]) - 1.0

    # carried beside the six crank angles: each one's (cos φ_i, sin φ_i) at v[6 + 2i], v[7 + 2i],
    # turned with φ_i at each step, so that a Newton step costs no libm call (as hunt_kernel.py's
    # legs); and each leg's reach in its crank plane at the pose, (k_i, du_i, dw_i) at v[18 + 3i …],
    # written once per pose by begin_margin(), so that a step is
    # h_i = 2 LI (k_i − du_i cos φ_i − dw_i sin φ_i)/LS²
    carried_size = 30
    diagonal_jv = True  # leg i's equation has crank angle i alone

    @staticmethod
    def initial_guess(p, u, c, out):  # the knee-out closed form (hunt.py's closed_form)
        for i in range(6):
            du, dw, k = _crank_plane(p, u, c, 1 + i * LEG)
            ratio = k / math.hypot(du, dw)
            phi = math.atan2(dw, du) + math.acos(min(1.0, max(-1.0, ratio)))
            out[i], out[6 + 2 * i], out[7 + 2 * i] = phi, math.cos(phi), math.sin(phi)

    @staticmethod
    def step(p, u, v, dv, c):  # φ ← φ − dφ, and (cos φ, sin φ) turned by −dφ
        for i in range(6):
            v[i] -= dv[i]
            cs, ss = cos_sin(dv[i])
            cph, sph = v[6 + 2 * i], v[7 + 2 * i]
            v[6 + 2 * i], v[7 + 2 * i] = cph * cs + sph * ss, sph * cs - cph * ss

    @staticmethod
    def begin_margin(p, u, v, c):  # each leg's reach in its crank plane at pose u, (k, du, dw), and
        prod, closes = 1.0, True   # assembly_margin from it: the same operations, the same bits
        for i in range(6):
            du, dw, k, tau2 = _leg_reach_margin(p, u, c, i)
            v[18 + 3 * i], v[19 + 3 * i], v[20 + 3 * i] = k, du, dw
            closes, prod = closes and tau2 >= 0.0, prod * abs(tau2)
        return (prod if closes else -prod) / (c[0] * c[0]) - 1.0

    # h_i = (|P_i − C_i|² − LS²)/LS² with |P_i − C_i|² = |d|² + LI² − 2 LI (du cos φ + dw sin φ)
    # (û, ŵ orthonormal, |C_i − A_i| = LI): the 3-D residual from the crank-plane reach
    @staticmethod
    def residual(p, u, v, c, out):
        f = _leg_factor(p)
        for i in range(6):
            out[i] = _leg_h(p, v, i, f)[0]

    @staticmethod
    def jac_v(p, u, v, c, out):
        _zero(out)
        f = _leg_factor(p)
        for i in range(6):
            out[i, i] = _leg_h(p, v, i, f)[1]

    @staticmethod
    def jac_u(p, u, v, c, out):  # no predictor: each pose starts from its parent's angles, as hunt.py
        _zero(out)

    @staticmethod
    def jacobians(p, u, v, c, h, jv, ju):  # h and J_v from one pass over the legs (the engine's Newton steps)
        _zero(jv)
        _zero(ju)
        f = _leg_factor(p)
        for i in range(6):
            h[i], jv[i, i] = _leg_h(p, v, i, f)

    # hunt.py's normalised det: ∏ |cos γ_i| over the legs, from the numbers carried beside v as in
    # hunt_kernel.py: with c = LI(cos φ û + sin φ ŵ) and e ⟂ û, ŵ, s·(e×c) = LI (dw cos φ − du sin φ)
    # and |e×c| = LI, so |cos γ| = |dw cos φ − du sin φ| / |s|, where |s|² = |d|² + LI² − 2 c·d =
    # LS² + 2 LI (k − du cos φ − dw sin φ)
    @staticmethod
    def conditioning_measure(p, u, v, jv, ju, c):
        li, ls2 = p[1], p[2] * p[2]
        prod = 1.0
        for i in range(6):
            cph, sph = v[6 + 2 * i], v[7 + 2 * i]
            k, du, dw = v[18 + 3 * i], v[19 + 3 * i], v[20 + 3 * i]
            cos = abs(dw * cph - du * sph) / math.sqrt(ls2 + 2.0 * li * (k - du * cph - dw * sph))
            prod *= cos if math.isfinite(cos) else 0.0
        return prod

    @staticmethod
    def kinematic_jacobian(p, u, v, jv, ju, c, out):  # A_inv per unit of u (the angular columns per degree)
        for i in range(6):
            s0, s1, s2, _e0, _e1, _e2, r0, r1, r2, tr = _leg_terms(p, u, v, c, i)
            out[i, 0] = s0 / tr
            out[i, 1] = s1 / tr
            out[i, 2] = s2 / tr
            out[i, 3] = (r1 * s2 - r2 * s1) / tr * DEG
            out[i, 4] = (r2 * s0 - r0 * s2) / tr * DEG
            out[i, 5] = (r0 * s1 - r1 * s0) / tr * DEG

    def draw(self, fig, designs, titles, **_):
        from .hunt import _draw

        _draw(self, fig, designs, titles)


@jit
def _leg(p, i, g):  # pragma: no cover - compiled
    """Leg i's fixed geometry (hunt.py's leg_geometry) into g (15,): pivot A_i, axis e_i, û, ŵ,
    platform joint p_i in the platform frame."""
    theta = (120.0 * (i // 2)) * DEG
    j = 1.0 if i % 2 == 0 else -1.0
    rb, rp, hh = p[3], p[4], p[5]
    a, b = p[6] * DEG * j, p[7] * DEG * j
    ct, st = math.cos(theta), math.sin(theta)
    g[0], g[1], g[2] = rb * ct - j * hh / 2 * st, rb * st + j * hh / 2 * ct, 0.0
    n0, n1 = math.cos(a) * -st - math.sin(a) * ct, math.cos(a) * ct - math.sin(a) * st
    e0, e1, e2 = math.cos(b) * n0, math.cos(b) * n1, -math.sin(b)
    ne = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    e0, e1, e2 = e0 / ne, e1 / ne, e2 / ne
    g[3], g[4], g[5] = e0, e1, e2
    u0, u1 = e1, -e0  # e × z
    nu = math.sqrt(u0 * u0 + u1 * u1)
    u0, u1 = u0 / nu, u1 / nu
    g[6], g[7], g[8] = u0, u1, 0.0
    g[9], g[10], g[11] = -e2 * u1, e2 * u0, e0 * u1 - e1 * u0  # e × û
    gg = theta + j * (60.0 - p[8]) * DEG
    g[12], g[13], g[14] = rp * math.cos(gg), rp * math.sin(gg), 0.0


@jit
def _rotation(u):  # pragma: no cover - compiled
    """R = Rz(yaw) Ry(pitch) Rx(roll), row-major, as nine numbers (no array: these run per call)."""
    cr, sr = math.cos(u[3] * DEG), math.sin(u[3] * DEG)
    cp, sp = math.cos(u[4] * DEG), math.sin(u[4] * DEG)
    cy, sy = math.cos(u[5] * DEG), math.sin(u[5] * DEG)
    return (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr)


@jit(inline="always")
def _zero(a):  # pragma: no cover - compiled
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            a[i, j] = 0.0


@jit(inline="always")
def _norm2(x, y):  # pragma: no cover - compiled
    """|(x, y)|: sqrt(x² + y²), and libm's hypot only where that over- or underflows (as hunt_kernel.py)."""
    r = math.sqrt(x * x + y * y)
    return r if math.isfinite(r) and r > 0.0 else math.hypot(x, y)


@jit(inline="always")
def _reach(p, u, c, o):  # pragma: no cover - compiled
    """P_i − A_i: the platform joint of the leg whose geometry starts at c[o] (see _leg) at pose u
    (about (0, 0, zc); its rotation at u[6:15]) from its crank pivot. (Offsets, not slices: a
    slice costs numba two atomic reference counts, shared between threads.)"""
    x, y, z = c[o + 12], c[o + 13], c[o + 14]
    return (u[0] + u[6] * x + u[7] * y + u[8] * z - c[o],
            u[1] + u[9] * x + u[10] * y + u[11] * z - c[o + 1],
            p[0] + u[2] + u[12] * x + u[13] * y + u[14] * z - c[o + 2])


@jit(inline="always")
def _crank_plane(p, u, c, o):  # pragma: no cover - compiled
    """That leg's reach in its crank plane: (du, dw) the components of P_i − A_i on û, ŵ and
    k = (|P_i − A_i|² + LI² − LS²)/(2 LI); the leg closes where |k| ≤ |(du, dw)|."""
    d0, d1, d2 = _reach(p, u, c, o)
    du = d0 * c[o + 6] + d1 * c[o + 7] + d2 * c[o + 8]
    dw = d0 * c[o + 9] + d1 * c[o + 10] + d2 * c[o + 11]
    return du, dw, (d0 * d0 + d1 * d1 + d2 * d2 + p[1] * p[1] - p[2] * p[2]) / (2.0 * p[1])


@jit(inline="always")
def _leg_factor(p):  # pragma: no cover - compiled
    """2 LI/LS², h_i's factor: once per call, not per leg (the stores between the legs would make
    LLVM recompute the division, not knowing they cannot change p)."""
    return 2.0 * p[1] / (p[2] * p[2])


@jit(inline="always")
def _leg_reach_margin(p, u, c, i):  # pragma: no cover - compiled
    """Leg i's crank-plane reach at pose u, (du, dw, k) as _crank_plane, and its closed-form cos²γ
    = (ρ − k)(ρ + k)/LS², ρ = |(du, dw)|: < 0 where the leg cannot close, −inf where not a number."""
    du, dw, k = _crank_plane(p, u, c, 1 + i * LEG)
    rho = _norm2(du, dw)
    tau2 = (rho - k) * (rho + k) / (p[2] * p[2])
    return du, dw, k, (tau2 if math.isfinite(tau2) else -math.inf)


@jit(inline="always")
def _leg_h(p, v, i, f):  # pragma: no cover - compiled
    """(h_i, ∂h_i/∂φ_i) from leg i's crank-plane reach (begin_margin) and its carried cos φ_i, sin φ_i;
    f = _leg_factor(p)."""
    cph, sph = v[6 + 2 * i], v[7 + 2 * i]
    k, du, dw = v[18 + 3 * i], v[19 + 3 * i], v[20 + 3 * i]
    return f * (k - (du * cph + dw * sph)), f * (du * sph - dw * cph)


@jit(inline="always")
def _leg_terms(p, u, v, c, i):  # pragma: no cover - compiled
    """Leg i at pose u and crank angle v[i] (its cos and sin carried at v[6 + 2i], v[7 + 2i]):
    s = P − C (0–2), e×c (3–5), r = R p_i (6–8), s·(e×c) (9): the conditioning's and J's terms."""
    o = 1 + i * LEG
    li = p[1]
    d0, d1, d2 = _reach(p, u, c, o)
    cph, sph = v[6 + 2 * i], v[7 + 2 * i]
    c0 = li * (cph * c[o + 6] + sph * c[o + 9])
    c1 = li * (cph * c[o + 7] + sph * c[o + 10])
    c2 = li * (cph * c[o + 8] + sph * c[o + 11])
    s0, s1, s2 = d0 - c0, d1 - c1, d2 - c2
    ec0 = c[o + 4] * c2 - c[o + 5] * c1
    ec1 = c[o + 5] * c0 - c[o + 3] * c2
    ec2 = c[o + 3] * c1 - c[o + 4] * c0
    tr = s0 * ec0 + s1 * ec1 + s2 * ec2
    return s0, s1, s2, ec0, ec1, ec2, d0 + c[o] - u[0], d1 + c[o + 1] - u[1], d2 + c[o + 2] - p[0] - u[2], tr
