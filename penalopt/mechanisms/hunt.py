"""The 6-DoF Hunt platform (6-RSS), its closure and its Global Dexterity Index.

The paper's figures of the geometry are not available; the model below is a
reconstruction chosen because it reproduces the paper's figures (GDI at G and at
the paper's optimum). docs/hunt.md gives the equations and the reasons.

Lengths are in mm, angles in degrees, LC in 1/mm (see docs/hunt.md on why the
characteristic "length" of Table II is an inverse length here).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field

from ..assembly import newton_raphson

from .base import (AssemblySettings, Capabilities, Mechanism, MechanismOptions, MechanismResult, Objective, Parameter,
                   Threshold)

PAIR_ANGLES_DEG = (0.0, 120.0, 240.0)
_KERNEL_LOCK = threading.Lock()
SIDES = (+1.0, -1.0)  # j = ±1, the two actuators of a pair


@dataclass(frozen=True)
class Workspace:
    """The poses over which the GDI is averaged (eq. 26), with a continuation tree.

    ``offsets`` (P, 3) are platform-centre positions relative to (0, 0, zc);
    ``rotations`` (P, 3, 3) the platform orientations; ``parent[j]`` the pose
    whose solution seeds Newton–Raphson at pose j; ``rings`` the poses solved
    together at each continuation step (ring 0 is the home pose alone).
    """

    offsets: np.ndarray
    rotations: np.ndarray
    parent: np.ndarray
    rings: tuple[np.ndarray, ...]
    labels: np.ndarray

    @property
    def order(self) -> np.ndarray:
        """Pose indices ring by ring: every pose comes after its parent."""
        return np.concatenate(self.rings)

    @property
    def n_poses(self) -> int:
        return len(self.offsets)


def rotation_rp(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray | float = 0.0) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for angles in radians (broadcast), shape (..., 3, 3)."""
    roll, pitch, yaw = np.broadcast_arrays(np.asarray(roll, float), np.asarray(pitch, float), np.asarray(yaw, float))
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    r = np.empty(roll.shape + (3, 3))
    r[..., 0, 0] = cy * cp
    r[..., 0, 1] = cy * sp * sr - sy * cr
    r[..., 0, 2] = cy * sp * cr + sy * sr
    r[..., 1, 0] = sy * cp
    r[..., 1, 1] = sy * sp * sr + cy * cr
    r[..., 1, 2] = sy * sp * cr - cy * sr
    r[..., 2, 0] = -sp
    r[..., 2, 1] = cp * sr
    r[..., 2, 2] = cp * cr
    return r


def _centred(values: np.ndarray) -> np.ndarray:
    """Integer offsets of grid values from the value nearest the grid's centre."""
    values = np.asarray(values, dtype=float)
    centre = float(np.median(values))
    home = int(np.argmin(np.abs(values - centre)))
    return np.arange(len(values)) - home


def make_workspace(cube_side_mm: float, grid: int, orientations_deg: list[float]) -> Workspace:
    """Grid of grid³ positions in a cube × (roll, pitch) pairs from ``orientations_deg``."""
    lin = np.linspace(-cube_side_mm / 2, cube_side_mm / 2, grid) if grid > 1 else np.zeros(1)
    ang = np.asarray(orientations_deg, dtype=float)
    axes = [lin, lin, lin, ang, ang]
    mesh = np.meshgrid(*axes, indexing="ij")
    idx = np.meshgrid(*[_centred(a) for a in axes], indexing="ij")
    flat = [m.ravel() for m in mesh]
    c = np.stack([i.ravel() for i in idx], axis=1)  # (P, 5) centred integer coordinates
    offsets = np.stack(flat[:3], axis=1)
    rotations = rotation_rp(np.radians(flat[3]), np.radians(flat[4]))
    ring = np.max(np.abs(c), axis=1)
    # parent: one step toward the home pose along every coordinate on the ring's edge
    step = np.sign(c) * (np.abs(c) == ring[:, None])
    parent_c = c - step
    key = {tuple(row): j for j, row in enumerate(c)}
    parent = np.array([key[tuple(row)] for row in parent_c], dtype=np.int64)
    rings = tuple(np.flatnonzero(ring == r) for r in range(int(ring.max()) + 1))
    labels = np.array([f"pose{j}" for j in range(len(c))], dtype=object)
    return Workspace(offsets, rotations, parent, rings, labels)


@dataclass
class LegGeometry:
    """Per-design leg geometry, arrays (n, 6, 3) unless noted."""

    pivot: np.ndarray  # A_i
    axis: np.ndarray  # e_i
    u_hat: np.ndarray  # crank plane basis û = e×z / |e×z|
    w_hat: np.ndarray  # ŵ = e×û
    platform_joint: np.ndarray  # p_i in the platform frame


def leg_geometry(designs: np.ndarray) -> LegGeometry:
    zc, li, ls, rb, rp, hh, alpha, beta, psi, lc = designs.T
    n = designs.shape[0]
    theta = np.radians(np.repeat(PAIR_ANGLES_DEG, 2))  # (6,)
    j = np.tile(SIDES, 3)  # (6,)
    r = np.stack([np.cos(theta), np.sin(theta), np.zeros(6)], axis=1)  # (6, 3)
    t = np.stack([-np.sin(theta), np.cos(theta), np.zeros(6)], axis=1)
    zhat = np.array([0.0, 0.0, 1.0])
    a = np.radians(alpha)[:, None] * j  # (n, 6)
    b = np.radians(beta)[:, None] * j
    pivot = rb[:, None, None] * r + (j * hh[:, None] / 2)[..., None] * t
    n1 = np.cos(a)[..., None] * t - np.sin(a)[..., None] * r
    e = np.cos(b)[..., None] * n1 - np.sin(b)[..., None] * zhat
    e /= np.linalg.norm(e, axis=-1, keepdims=True)
    u_hat = np.cross(e, zhat)
    u_hat /= np.linalg.norm(u_hat, axis=-1, keepdims=True)
    w_hat = np.cross(e, u_hat)
    g = theta + j * np.radians(60.0 - psi)[:, None]  # (n, 6)
    pj = np.stack([rp[:, None] * np.cos(g), rp[:, None] * np.sin(g), np.zeros((n, 6))], axis=-1)
    return LegGeometry(pivot, e, u_hat, w_hat, pj)


def envelope_radius(designs: np.ndarray) -> np.ndarray:
    """√(RB² + (H/2)²) + LI + LS (mm): every pivot is √(RB² + (H/2)²) from the base centre, every crank
    tip within LI of its pivot, every platform joint LS from its crank tip, so the sphere of this radius
    about the base centre holds the legs and the platform (the hull of its joints) in every pose."""
    designs = np.atleast_2d(designs)
    li, ls, rb, hh = designs[:, 1], designs[:, 2], designs[:, 3], designs[:, 5]
    return np.hypot(rb, hh / 2.0) + li + ls


class HuntOptions(MechanismOptions):
    cube_side_mm: float = Field(60.0, ge=0, description="side of the workspace cube the GDI averages over")
    grid: int = Field(5, ge=1, description="positions per cube edge (grid³ positions)")
    orientations_deg: list[float] = Field([-15.0, 0.0, 15.0], min_length=1,
                                          description="roll and pitch angles combined at every position")
    solver: Literal["newton", "closed_form"] = Field("newton", description="leg closure: Newton–Raphson or the closed form")
    kernel: Literal["compiled", "numpy"] = Field("compiled", description="fused numba loop, or batched numpy (the reference)")
    chunk_designs: int = Field(64, ge=1, description="numpy kernel: designs per chunk (memory)")


class HuntPlatform(Mechanism):
    name = "hunt"
    runs = "compiled"  # hunt_kernel.py; mechanism.options.kernel: numpy is the reference path
    description = "6-DoF Hunt platform (6-RSS): dexterity (GDI) over a workspace cube"
    parameters = (
        Parameter("zc", "mm", "height of the workspace centre above the base"),
        Parameter("LI", "mm", "crank (lower leg) length"),
        Parameter("LS", "mm", "rod (upper leg) length"),
        Parameter("RB", "mm", "base radius of the actuator pairs"),
        Parameter("RP", "mm", "platform radius of the spherical joints"),
        Parameter("H", "mm", "gauge between the two actuators of a pair"),
        Parameter("alpha", "deg", "actuator axis angle about the vertical"),
        Parameter("beta", "deg", "actuator axis angle about the horizontal"),
        Parameter("psi", "deg", "angular offset of the platform joints"),
        Parameter("LC", "1/mm", "inverse characteristic length normalising J"),
    )
    objectives = {
        "gdi": Objective("gdi", "max", "%", "Global Dexterity Index: mean of 1/κ over the workspace (eq. 26)"),
        "envelope": Objective("envelope", "min", "mm", "radius of the sphere about the base centre that holds the "
                              "robot in every pose: √(RB² + (H/2)²) + LI + LS"),
    }
    thresholds = (
        Threshold(
            "det",
            "-",
            1e-3,
            "normalised |det J_v|: product over the legs of |cos| of the rod–crank transmission angle",
        ),
    )
    Options = HuntOptions
    # what `penalopt init hunt` writes: the bounds and the initial design G of Table II
    default_bounds = {"zc": (100.0, 500.0), "LI": (50.0, 300.0), "LS": (50.0, 300.0), "RB": (50.0, 200.0),
                      "RP": (50.0, 200.0), "H": (10.0, 100.0), "alpha": (0.0, 20.0), "beta": (0.0, 50.0),
                      "psi": (5.0, 50.0), "LC": (1e-10, 1.0)}
    default_reference = {"zc": 300.0, "LI": 200.0, "LS": 200.0, "RB": 100.0, "RP": 100.0, "H": 50.0,
                         "alpha": 10.0, "beta": 10.0, "psi": 10.0, "LC": 1e-2}
    capabilities = Capabilities(probe=True, margin=True, margin_at=True, drawing=True)

    def __init__(self, objective: str, settings: AssemblySettings, options: dict[str, Any] | None = None):
        super().__init__(objective, settings, options)
        self.workspace = make_workspace(
            float(self.options["cube_side_mm"]), int(self.options["grid"]), list(self.options["orientations_deg"])
        )

    def draw(self, fig, designs, titles, **_):
        """Each design at the home pose (0, 0, zc): pivots, cranks, rods, platform, workspace cube."""
        _draw(self, fig, designs, titles)

    # -- kinematics -----------------------------------------------------------------
    def platform_points(self, designs: np.ndarray, geom: LegGeometry, poses: np.ndarray | None = None):
        """World positions P_i (n, P, 6, 3) and platform vectors r_i = R p_i."""
        ws = self.workspace
        sel = slice(None) if poses is None else poses
        centre = ws.offsets[sel][None, :, :] + np.stack(
            [np.zeros_like(designs[:, 0]), np.zeros_like(designs[:, 0]), designs[:, 0]], axis=1
        )[:, None, :]
        rvec = np.einsum("pab,nib->npia", ws.rotations[sel], geom.platform_joint)
        return centre[:, :, None, :] + rvec, rvec

    @staticmethod
    def closed_form(designs: np.ndarray, geom: LegGeometry, points: np.ndarray):
        """Knee-out crank angles φ (n, P, 6) and whether each leg can close."""
        li = designs[:, 1][:, None, None]
        ls = designs[:, 2][:, None, None]
        d = points - geom.pivot[:, None]
        du = np.einsum("npia,nia->npi", d, geom.u_hat)
        dw = np.einsum("npia,nia->npi", d, geom.w_hat)
        k = (np.einsum("npia,npia->npi", d, d) + li**2 - ls**2) / (2 * li)
        rho = np.hypot(du, dw)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = k / rho
        closable = np.abs(ratio) <= 1.0
        phi = np.arctan2(dw, du) + np.arccos(np.clip(ratio, -1.0, 1.0))
        return phi, closable

    @staticmethod
    def crank_tip(designs: np.ndarray, geom: LegGeometry, phi: np.ndarray) -> np.ndarray:
        li = designs[:, 1][:, None, None, None]
        c = li * (np.cos(phi)[..., None] * geom.u_hat[:, None] + np.sin(phi)[..., None] * geom.w_hat[:, None])
        return geom.pivot[:, None] + c

    def closure_residual(self, designs: np.ndarray, geom: LegGeometry, points: np.ndarray):
        """h_i(φ) = (|P_i − C_i(φ_i)|² − LS²)/LS² and its diagonal J_v, for the NR solver."""
        ls2 = (designs[:, 2] ** 2)[:, None, None]

        def residual(phi: np.ndarray):
            tip = self.crank_tip(designs, geom, phi)
            s = points - tip
            c = tip - geom.pivot[:, None]
            dc = np.cross(geom.axis[:, None], c)  # ∂C/∂φ = e × c
            h = (np.einsum("npia,npia->npi", s, s) - ls2) / ls2
            jv = -2.0 * np.einsum("npia,npia->npi", s, dc) / ls2
            return h, jv

        return residual

    def solve_closure(self, designs: np.ndarray, geom: LegGeometry):
        """Crank angles at every pose: (phi (n,P,6), converged (n,P), iterations (n,P))."""
        ws = self.workspace
        points, _ = self.platform_points(designs, geom)
        phi_cf, closable = self.closed_form(designs, geom, points)
        if self.options["solver"] == "closed_form":
            return phi_cf, closable.all(axis=-1), np.zeros(phi_cf.shape[:2], dtype=np.int64)
        n, p = phi_cf.shape[:2]
        phi = np.zeros_like(phi_cf)
        converged = np.zeros((n, p), dtype=bool)
        iterations = np.zeros((n, p), dtype=np.int64)
        for r, ring in enumerate(ws.rings):
            if r == 0:
                # the home configuration: the well-known closed configuration the
                # continuation starts from (branch chosen by the knee-out closed form)
                guess = phi_cf[:, ring]
            else:
                guess = phi[:, ws.parent[ring]]
            sub = points[:, ring]
            res = newton_raphson(
                self.closure_residual(designs, geom, sub),
                guess,
                iter_max=self.settings.iter_max,
                tol=self.settings.nr_tol,
                diagonal=True,
            )
            phi[:, ring] = res.v
            converged[:, ring] = res.converged
            iterations[:, ring] = res.iterations
        return phi, converged, iterations

    def jacobian_terms(self, designs: np.ndarray, geom: LegGeometry, phi: np.ndarray):
        """s_i, c_i, r_i and the transmission term s_i·(e_i×c_i), all over (n, P, 6)."""
        points, rvec = self.platform_points(designs, geom)
        tip = self.crank_tip(designs, geom, phi)
        s = points - tip
        c = tip - geom.pivot[:, None]
        ec = np.cross(geom.axis[:, None], c)
        trans = np.einsum("npia,npia->npi", s, ec)
        return s, c, rvec, ec, trans

    @staticmethod
    def inverse_jacobian(s: np.ndarray, rvec: np.ndarray, trans: np.ndarray) -> np.ndarray:
        """A_inv (…, 6, 6): φ̇ = A_inv [v; ω], row i = [s_iᵀ, (r_i × s_i)ᵀ] / (s_i·(e_i×c_i))."""
        rows = np.concatenate([s, np.cross(rvec, s)], axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            return rows / trans[..., None]

    @staticmethod
    def inverse_condition(a_inv: np.ndarray, lc: np.ndarray) -> np.ndarray:
        """1/κ of A_inv·diag(1/LC,1/LC,1/LC,1,1,1) (κ(J) = κ(A_inv), J = A_inv⁻¹)."""
        lc = np.asarray(lc, dtype=float)
        inv_lc = (1.0 / lc).reshape(lc.shape + (1,) * (a_inv.ndim - 2 - lc.ndim))
        scale = np.ones(a_inv.shape[:-2] + (6,))
        scale[..., :3] = inv_lc[..., None]
        m = a_inv * scale[..., None, :]
        sv = np.linalg.svd(m, compute_uv=False)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_kappa = sv[..., -1] / sv[..., 0]
        return np.where(np.isfinite(inv_kappa), inv_kappa, 0.0)

    # -- evaluation -----------------------------------------------------------------
    def evaluate(self, designs: np.ndarray, need_value: bool = True, probe: np.ndarray | None = None) -> MechanismResult:
        """``probe``: a pose per design (−1: none) tested first when only feasibility is asked
        (the compiled kernel only; the numpy path ignores it, which changes no answer)."""
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        if self.objective.name == "envelope":  # the size: feasible as for the GDI (same poses, same tests)
            out = self._evaluate_gdi(designs, False, probe)
            size = envelope_radius(designs)  # defined whether the loops close or not: the raw value everywhere
            out.raw_value = size
            out.value = np.where(out.feasible, size, np.nan)
            return out
        return self._evaluate_gdi(designs, need_value, probe)

    def _evaluate_gdi(self, designs: np.ndarray, need_value: bool, probe: np.ndarray | None) -> MechanismResult:
        n = designs.shape[0]
        if self.options["kernel"] == "compiled":
            return self._evaluate_compiled(designs, need_value, probe)
        out = MechanismResult.empty(n)
        chunk = max(1, int(self.options["chunk_designs"]))
        for start in range(0, n, chunk):
            sl = slice(start, min(n, start + chunk))
            _numpy_chunk(self, designs[sl], out, sl, need_value)
        return out

    def _evaluate_compiled(self, designs: np.ndarray, need_value: bool, probe: np.ndarray | None = None) -> MechanismResult:
        import numba

        from .hunt_kernel import DET_FAIL, evaluate_design_split, evaluate_designs, forked, serial

        ws = self.workspace
        n = designs.shape[0]
        probe = np.full(n, -1, dtype=np.int64) if probe is None else np.asarray(probe, dtype=np.int64).reshape(n)
        common = (self.options["solver"] == "newton", int(self.settings.iter_max), float(self.settings.nr_tol),
                  float(self.eps["det"]), bool(need_value), np.ascontiguousarray(probe))
        args = (np.ascontiguousarray(designs), ws.offsets, ws.rotations, ws.order, ws.parent)
        # numba's work-queue threading layer (the fallback where OpenMP is missing) aborts the process
        # if two threads launch parallel kernels at once (e.g. a Dask worker with several threads)
        with _KERNEL_LOCK:
            if forked():  # a child forked from this process: the threaded kernels must not run here
                feasible, code, pose, iters, det_min, assembled, gdi, margin = serial(evaluate_designs)(*args, *common)
            elif n == 1 and numba.get_num_threads() > 1:
                # one design (the simplex's trial points, a border search's steps): its poses are
                # shared among the threads instead, with the same outputs bit for bit
                split, split_len = self._split_orders(numba.get_num_threads())
                feasible, code, pose, iters, det_min, assembled, gdi, margin = evaluate_design_split(
                    *args, split, split_len, *common)
            else:
                feasible, code, pose, iters, det_min, assembled, gdi, margin = evaluate_designs(*args, *common)
        reason = np.full(n, "", dtype=object)
        for i in np.flatnonzero(~feasible):
            if pose[i] < 0:
                reason[i] = "non_finite_design"
            else:
                name = "det_jv_below_eps" if code[i] == DET_FAIL else "nr_not_converged"
                reason[i] = f"{name}@{ws.labels[pose[i]]}"
        # the kernel leaves gdi NaN where the loops do not close, and an unassembled design is infeasible
        return MechanismResult(feasible=feasible, value=np.where(feasible, gdi, np.nan),
                               raw_value=np.where(assembled, gdi, np.nan), reason=reason, nr_iterations=iters,
                               conditioning=det_min, margin=margin, fail_index=pose)

    def _split_orders(self, parts: int) -> tuple[np.ndarray, np.ndarray]:
        """The workspace's poses shared among ``parts`` threads (engine.tree.split_subtrees), cached."""
        from ..engine.tree import split_subtrees

        cache = self.__dict__.setdefault("_split_cache", {})
        if parts not in cache:
            cache[parts] = split_subtrees(self.workspace.order, self.workspace.parent, parts)
        return cache[parts]

    def margin(self, designs: np.ndarray, at: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The margin ``evaluate`` reports (P/ε² − 1, P the least ∏ cos²γ over the poses) from the
        closed form alone, and the pose where it is least: no Newton–Raphson, a fraction of a sweep.
        At a converged Newton–Raphson root det_norm² = P, so its sign is feasibility wherever the
        sweep converges (the border search verifies it with ``evaluate``; it is never a verdict).
        ``at``: a pose per design (−1: all), whose margin alone is asked (1/1125 of the work)."""
        from .hunt_kernel import forked, margin_at_poses, margin_designs, serial

        ws = self.workspace
        designs = np.ascontiguousarray(np.atleast_2d(np.asarray(designs, dtype=float)))
        if at is not None:  # serial: no threads to launch, nothing to lock
            at = np.ascontiguousarray(at, dtype=np.int64).reshape(designs.shape[0])
            return margin_at_poses(designs, ws.offsets, ws.rotations, float(self.eps["det"]), at)
        kernel = serial(margin_designs) if forked() else margin_designs
        with _KERNEL_LOCK:
            return kernel(designs, ws.offsets, ws.rotations, float(self.eps["det"]))

def _numpy_chunk(mech: HuntPlatform, designs: np.ndarray, out: MechanismResult, sl: slice, need_value: bool = True) -> None:
    """The numpy reference path (mechanism.options.kernel: numpy) on one chunk of designs, into out[sl]."""
    ws = mech.workspace
    n = designs.shape[0]
    geom = leg_geometry(designs)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        phi, converged, iterations = mech.solve_closure(designs, geom)
        s, c, rvec, ec, trans = mech.jacobian_terms(designs, geom, phi)
        norm = np.linalg.norm(s, axis=-1) * np.linalg.norm(ec, axis=-1)
        cosines = np.abs(trans) / norm
        det_norm = np.prod(np.where(np.isfinite(cosines), cosines, 0.0), axis=-1)  # (n, P)
    det_ok = converged & (det_norm >= mech.eps["det"])
    tests = [("nr_not_converged", converged), ("det_jv_below_eps", det_ok)]
    ok_all = converged & det_ok
    feasible = ok_all.all(axis=1) & np.all(np.isfinite(designs), axis=1)
    reason = np.full(n, "", dtype=object)
    order = ws.order
    for i in np.flatnonzero(~feasible):
        # the first failing pose met by the continuation (home outward), as the kernel reports it
        bad = order[np.flatnonzero(~ok_all[i][order])]
        if bad.size == 0:
            reason[i] = "non_finite_design"
            continue
        j = int(bad[0])
        code = tests[0][0] if not converged[i, j] else tests[1][0]
        reason[i] = f"{code}@{ws.labels[j]}"
    assembled = converged.all(axis=1)
    raw = np.full(n, np.nan)
    if need_value and assembled.any():
        a_inv = mech.inverse_jacobian(s[assembled], rvec[assembled], trans[assembled])
        inv_kappa = mech.inverse_condition(a_inv, designs[assembled, 9])
        raw[assembled] = 100.0 * inv_kappa.mean(axis=1)  # eq. (26), in %
    out.feasible[sl] = feasible
    out.raw_value[sl] = raw
    out.value[sl] = np.where(feasible, raw, np.nan)
    out.reason[sl] = reason
    out.nr_iterations[sl] = iterations.sum(axis=1)
    out.conditioning[sl] = np.where(converged.all(axis=1), det_norm.min(axis=1), np.nan)


# -- drawing (Figure 7) ------------------------------------------------------------------
def home_geometry(design: np.ndarray) -> dict[str, np.ndarray]:
    """Base pivots, crank tips, platform joints (6, 3) at the home pose (0, 0, zc), in mm.

    The crank angles are the knee-out closed form at the home pose, the branch the
    mechanism's Newton–Raphson continuation starts from.
    """
    d = np.asarray(design, dtype=float)[None, :]
    geom = leg_geometry(d)
    joints = np.array([0.0, 0.0, d[0, 0]]) + geom.platform_joint  # (1, 6, 3), platform frame = world at home
    with np.errstate(invalid="ignore", divide="ignore"):
        phi, closable = HuntPlatform.closed_form(d, geom, joints[:, None])
        tips = HuntPlatform.crank_tip(d, geom, phi)[0, 0]
    return {"pivots": geom.pivot[0], "axes": geom.axis[0], "tips": tips, "joints": joints[0],
            "closable": closable[0, 0]}


def _ring(points: np.ndarray) -> np.ndarray:
    """Points ordered by polar angle about the vertical axis, closed."""
    order = np.argsort(np.arctan2(points[:, 1], points[:, 0]))
    p = points[order]
    return np.vstack([p, p[:1]])


def _cube_edges(centre: np.ndarray, side: float) -> list[np.ndarray]:
    h = side / 2
    corners = np.array([[sx, sy, sz] for sx in (-h, h) for sy in (-h, h) for sz in (-h, h)]) + centre
    edges = []
    for i in range(8):
        for j in range(i + 1, 8):
            if np.isclose(np.abs(corners[i] - corners[j]).sum(), side):
                edges.append(corners[[i, j]])
    return edges


def _draw(mech, fig, designs: list[np.ndarray], titles: list[str]) -> None:
    """Figure 7: each design at the home pose, with the workspace cube (one 3D panel each)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from ..drawing import collect_legend, draw_legs, figure_legend, fmt, frame_3d, param_text

    fig.set_size_inches(13.0, 7.6)
    side = float(mech.options.get("cube_side_mm", 0.0))
    geoms = [home_geometry(d) for d in designs]
    pts = np.vstack([np.vstack([g["pivots"], g["joints"], np.where(np.isfinite(g["tips"]), g["tips"], 0.0)])
                     for g in geoms])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.05
    legend: dict[str, Any] = {}
    for k, (design, geom, title) in enumerate(zip(designs, geoms, titles)):
        ax = fig.add_subplot(1, len(designs), k + 1, projection="3d")
        base = _ring(geom["pivots"])
        ax.plot(base[:, 0], base[:, 1], base[:, 2], color="black", lw=1.5, label="base (actuator pivots)")
        plat = _ring(geom["joints"])
        ax.plot(plat[:, 0], plat[:, 1], plat[:, 2], color="tab:green", lw=2.0, label="platform (spherical joints)")
        ax.add_collection3d(Poly3DCollection([plat[:-1]], facecolor="tab:green", edgecolor="none", alpha=0.15))
        axis_len = 0.25 * design[1]
        for i in range(6):
            a, e = geom["pivots"][i], geom["axes"][i]
            ends = np.array([a - axis_len * e, a + axis_len * e])
            ax.plot(ends[:, 0], ends[:, 1], ends[:, 2], color="0.55", lw=1.0, label="actuator axes" if i == 0 else None)
        draw_legs(ax, geom["pivots"], geom["tips"], geom["joints"], geom["closable"],
                  ("cranks (LI)", "rods (LS)", "leg does not close at the home pose"))
        if side > 0:
            for j, edge in enumerate(_cube_edges(np.array([0.0, 0.0, design[0]]), side)):
                ax.plot(*edge.T, color="tab:purple", lw=0.8, ls=":", label=f"workspace cube ({fmt(side)} mm)" if j == 0 else None)
        frame_3d(ax, centre, half, title, param_text(mech.parameter_names, mech.units, design))
        collect_legend(ax, legend)
    figure_legend(fig, legend)
    fig.subplots_adjust(left=0.02, right=0.98, top=0.9, bottom=0.17, wspace=0.05)
