"""The loop-closure protocol: write the physics of a mechanism, penalopt closes its loops.

A ``LoopMechanism`` subclass gives, batched over n designs (numpy arrays, designs
first):

=====================================  ==================  ============================================
part                                   shape               meaning
=====================================  ==================  ============================================
``parameters``, ``objectives``         class attributes    names, units, senses
``n_dependent``                        int m               number of dependent coordinates v
``inputs()``                           (K,) or (K, k)      the input configurations u to follow, in order
``initial_guess(p)``                   (n, m)              v near the wanted branch at the first input
``residual(p, u, v)``                  (n, m)              h(u, v; p); u (n, k), v (n, m)
``jacobian_v(p, u, v)`` (optional)     (n, m, m)           ∂h/∂v; numerical (central differences) if absent
``jacobian_u(p, u, v)`` (optional)     (n, m, k)           ∂h/∂u (the predictor, eq. 8); numerical if absent
``objective(name, p, closure)``        (n,)                the objective from the closed configurations
``constraints(p)`` (optional)          (n, c)              design constraints g(p) ≤ 0 (``constraint_names``)
``checks(p, closure)`` (optional)      [(code, (n, K))]    further per-configuration tests (True = passes)
=====================================  ==================  ============================================

penalopt then does the rest for every design of the batch at once: the design
constraints first (footnote 9: they go through the same penalty), then
Newton–Raphson (eq. 11) at each input configuration in turn, continued from the
previous configuration's solution with the tangent predictor v̇ = B_vu u̇ (eq. 8),
so the branch of the first configuration is the branch kept; the convergence test
iter < iter_M; the conditioning test with its ε; the mechanism's own checks; and
the reason of the first failure as ``code@configuration``.

Conditioning (``penalty.conditioning`` in a study):

* ``partitioned`` (the paper): |det J_v| ≥ ε, in the unit ``det_threshold`` declares;
* ``scaled``: |det J_v| / ∏ᵢ ‖Jᵢ‖ ≥ ε (dimensionless, in [0, 1] by Hadamard's
  inequality; Jᵢ are the rows of the whole Jacobian [J_u J_v] with each coordinate
  multiplied by its ``coordinate_scales`` entry);
* ``global``: σ_min of [J_u J_v] (coordinates scaled as above, rows normalised to
  unit length) ≥ ε: dimensionless, and independent of which coordinates are called
  dependent (the prospect of footnote 5). It measures whether the constraints are
  independent; a choice of v that merely locks an input (J_v singular, J regular)
  passes it.

Continuation is sequential along the inputs by nature (each configuration is
seeded by the one before); each step is one batched solve over all designs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np

from ..assembly import newton_raphson
from .base import AssemblySettings, Mechanism, MechanismContractError, MechanismResult, Threshold, first_failure


@dataclass
class Closure:
    """The closed configurations of a batch: n designs × K input configurations.

    Where a design's continuation failed at configuration j, entries from j on are
    NaN (and ``converged`` False).
    """

    u: np.ndarray  # (K, k) input configurations
    v: np.ndarray  # (n, K, m) dependent coordinates
    jv: np.ndarray  # (n, K, m, m) ∂h/∂v at the solution
    ju: np.ndarray  # (n, K, m, k) ∂h/∂u at the solution
    converged: np.ndarray  # (n, K) bool
    iterations: np.ndarray  # (n, K) int

    @property
    def assembled(self) -> np.ndarray:
        """(n,) every configuration closed."""
        return self.converged.all(axis=1)

    def take(self, rows: np.ndarray) -> "Closure":
        return Closure(self.u, self.v[rows], self.jv[rows], self.ju[rows], self.converged[rows], self.iterations[rows])


SCALED = Threshold("det_scaled", "-", 1e-3,
                   "conditioning: scaled: |det J_v| over the product of the row norms of [J_u J_v] (0 … 1)")
GLOBAL = Threshold("global", "-", 1e-3,
                   "conditioning: global: σ_min of [J_u J_v] with unit rows (0 … 1), partitioning-independent")
_FD_STEP = 6e-6  # central differences: ≈ cube root of the float epsilon, relative to max(1, |x|)


class LoopMechanism(Mechanism):
    """Base of mechanisms closed by penalopt's generic Newton–Raphson (see the module doc)."""

    n_dependent: ClassVar[int]
    input_name: ClassVar[str] = "u"
    input_unit: ClassVar[str] = ""
    det_threshold: ClassVar[Threshold] = Threshold("det", "-", 1e-9, "conditioning: partitioned: |det J_v| at every configuration")
    constraint_names: ClassVar[tuple[str, ...]] = ()
    constraint_code: ClassVar[str] = "design_constraint"  # the reason code of a violated g(p) ≤ 0
    conditionings = ("partitioned", "scaled", "global")
    runs = "numpy"
    protocol = "loop"
    jacobian_v: ClassVar[Callable | None] = None
    jacobian_u: ClassVar[Callable | None] = None
    constraints: ClassVar[Callable | None] = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "thresholds" in cls.__dict__:  # the class's own ε (the generic ones are added here)
            cls._own_thresholds = tuple(t for t in cls.__dict__["thresholds"]
                                        if t.name not in (cls.det_threshold.name, "det_scaled", "global"))
        cls.thresholds = (cls.det_threshold,) + getattr(cls, "_own_thresholds", ()) + (SCALED, GLOBAL)

    def __init__(self, objective: str, settings: AssemblySettings, options=None):
        super().__init__(objective, settings, options)
        u = np.asarray(self.inputs(), dtype=float)
        if u.ndim == 1:
            u = u[:, None]
        if u.ndim != 2 or u.shape[0] < 1:
            raise MechanismContractError(f"{type(self).__name__}.inputs() must give (K,) or (K, k) input configurations, "
                                         f"got shape {u.shape}")
        self.u = u
        self.labels = np.asarray(self.input_labels(), dtype=object)
        if self.labels.shape != (u.shape[0],):
            raise MechanismContractError(f"{type(self).__name__}.input_labels() must give {u.shape[0]} labels")
        self.numerical_jacobians = [name for name in ("jacobian_v", "jacobian_u") if getattr(type(self), name) is None]

    # -- what a subclass writes -------------------------------------------------------------
    def inputs(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def initial_guess(self, p: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def residual(self, p: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def objective_value(self, name: str, p: np.ndarray, closure: Closure) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def checks(self, p: np.ndarray, closure: Closure) -> list[tuple[str, np.ndarray]]:
        return []

    def residual_scale(self, p: np.ndarray) -> np.ndarray | float:
        """Size of h per design (n,) or (n, m): Newton–Raphson stops when |h / scale| ≤ nr_tol."""
        return 1.0

    def coordinate_scales(self) -> np.ndarray | float:
        """Characteristic sizes of (u, v), (k + m,): used by the scaled and global conditioning."""
        return 1.0

    def input_labels(self) -> list[str]:
        unit = self.input_unit
        return [f"{self.input_name}=" + ",".join(f"{x:.4g}" for x in row) + unit for row in np.atleast_2d(self.inputs_2d())]

    def inputs_2d(self) -> np.ndarray:
        u = np.asarray(self.inputs(), dtype=float)
        return u[:, None] if u.ndim == 1 else u

    # -- checked calls into the subclass (Mechanism.call, Mechanism.checked): once per batched
    # call, so that a plug-in's fault for some designs is contained by the penalty per design --
    def _h(self, p, u, v):
        return self.checked("residual", self.call("residual", p, u, v), v.shape)

    def _jv(self, p, u, v, h=None):
        n, m = v.shape
        if type(self).jacobian_v is not None:
            return self.checked("jacobian_v", self.call("jacobian_v", p, u, v), (n, m, m))
        return self._numerical(lambda vv, pp, uu: self.call("residual", pp, uu, vv), v, p, u, m)

    def _ju(self, p, u, v):
        n, m = v.shape
        k = u.shape[1]
        if type(self).jacobian_u is not None:
            return self.checked("jacobian_u", self.call("jacobian_u", p, u, v), (n, m, k))
        return self._numerical(lambda uu, pp, vv: self.call("residual", pp, uu, vv), u, p, v, m)

    def _checks(self, p, closure: Closure) -> list[tuple[str, np.ndarray]]:
        """The subclass's checks, each an (n, K) bool array."""
        out = self.call("checks", p, closure)
        try:
            tests = [(str(code), ok) for code, ok in out]
        except (TypeError, ValueError):
            raise self._contract_fault("checks", "shape", "must give a list of (code, (n, K) bool array) pairs") from None
        return [(code, self.checked("checks", ok, closure.converged.shape, dtype=bool)) for code, ok in tests]

    def _numerical(self, fn, x: np.ndarray, p: np.ndarray, other: np.ndarray, m: int) -> np.ndarray:
        """Central differences of fn(x, p, other) -> (n, m) in x (n, q), all 2q shifts in one call: (n, m, q)."""
        n, q = x.shape
        step = _FD_STEP * np.maximum(1.0, np.abs(x))  # (n, q)
        shift = np.eye(q)[:, None, :] * step[None, :, :]  # (q, n, q)
        xs = np.concatenate([x[None] + shift, x[None] - shift]).reshape(2 * q * n, q)
        rep = lambda a: np.broadcast_to(a, (2 * q,) + a.shape).reshape((2 * q * n,) + a.shape[1:])  # noqa: E731
        h = self.checked("residual", fn(xs, rep(p), rep(other)), (2 * q * n, m)).reshape(2, q, n, m)
        return np.moveaxis((h[0] - h[1]) / (2 * step.T[:, :, None]), 0, -1)  # (n, m, q)

    # -- what penalopt does -----------------------------------------------------------------
    def solve(self, p: np.ndarray) -> Closure:
        """Continuation along the inputs with Newton–Raphson at each (eq. 11), predictor eq. (8)."""
        n, m = p.shape[0], int(self.n_dependent)
        u_all = self.u
        kk, k = u_all.shape
        v = np.full((n, kk, m), np.nan)
        jv = np.full((n, kk, m, m), np.nan)
        ju = np.full((n, kk, m, k), np.nan)
        converged = np.zeros((n, kk), dtype=bool)
        iterations = np.zeros((n, kk), dtype=np.int64)
        guess = self.checked("initial_guess", self.call("initial_guess", p), (n, m)).copy()
        scale = self.checked("residual_scale", self.call("residual_scale", p), (n, m), (n,), ())
        scale = np.broadcast_to(scale[:, None] if scale.ndim == 1 else scale, (n, m))
        alive = np.all(np.isfinite(guess), axis=1)
        for i in range(kk):
            idx = np.flatnonzero(alive)
            if idx.size == 0:
                break
            pi, si = p[idx], scale[idx]
            ui = np.broadcast_to(u_all[i], (idx.size, k))

            def scaled(vv, pi=pi, ui=ui, si=si):
                h = self._h(pi, ui, vv)
                j = self._jv(pi, ui, vv, h) / si[:, :, None]
                return h / si, (j[:, :, 0] if m == 1 else j)  # one equation: a plain division, no LU

            res = newton_raphson(scaled, guess[idx], iter_max=self.settings.iter_max, tol=self.settings.nr_tol,
                                 diagonal=m == 1)
            ok = res.converged
            # the Jacobians at the solution, in the constraint's own units
            jv_i = self._jv(pi, ui, res.v)
            ju_i = self._ju(pi, ui, res.v)
            v[idx, i], jv[idx, i], ju[idx, i] = res.v, jv_i, ju_i
            converged[idx, i] = ok
            iterations[idx, i] = res.iterations
            alive[idx] = ok
            if i + 1 < kk:
                # predictor, eq. (8): dv = B_vu du with B_vu = −J_v⁻¹ J_u
                with np.errstate(all="ignore"):
                    step = coupling(jv_i, ju_i) @ (u_all[i + 1] - u_all[i])
                guess[idx] = res.v + np.where(np.isfinite(step), step, 0.0)
        return Closure(u_all, v, jv, ju, converged, iterations)

    def conditioning_measure(self, closure: Closure) -> tuple[str, np.ndarray]:
        """(reason code, measure (n, K)) of the conditioning test in force."""
        mode = self.settings.conditioning
        with np.errstate(all="ignore"):
            if mode == "partitioned":
                return "det_jv_below_eps", _one_branch(_det(closure.jv))
            km = closure.u.shape[1] + closure.v.shape[2]
            d = np.broadcast_to(self.checked("coordinate_scales", self.call("coordinate_scales"), (km,), ()), (km,))
            full = np.concatenate([closure.ju, closure.jv], axis=-1) * d  # (n, K, m, k+m)
            rows = np.linalg.norm(full, axis=-1)  # (n, K, m)
            if mode == "scaled":
                jv_scaled = closure.jv * d[closure.u.shape[1]:]
                return "det_jv_below_eps", _one_branch(_det(jv_scaled)) / np.prod(rows, axis=-1)
            unit = full / rows[..., None]
            bad = ~np.isfinite(unit).all(axis=(-1, -2))
            sv = np.linalg.svd(np.where(np.isfinite(unit), unit, 0.0), compute_uv=False)[..., -1]
            return "conditioning_below_eps", np.where(bad, 0.0, sv)

    def eps_in_force(self) -> float:
        name = {"partitioned": self.det_threshold.name, "scaled": "det_scaled", "global": "global"}[self.settings.conditioning]
        return self.eps[name]

    def evaluate(self, designs: np.ndarray, need_value: bool = True) -> MechanismResult:
        p = np.atleast_2d(np.asarray(designs, dtype=float))
        n = p.shape[0]
        out = MechanismResult.empty(n)
        todo = np.all(np.isfinite(p), axis=1)
        out.reason[~todo] = "non_finite_design"
        if type(self).constraints is not None and todo.any():
            rows = np.flatnonzero(todo)
            g = self.checked("constraints", self.call("constraints", p[rows]), (rows.size, len(self.constraint_names)))
            violated = ~(g <= 0.0)  # NaN counts as violated
            hit = violated.any(axis=1)
            names = np.asarray(self.constraint_names, dtype=object)
            out.reason[rows[hit]] = f"{self.constraint_code}@" + names[np.argmax(violated[hit], axis=1)]
            todo[rows[hit]] = False
        rows = np.flatnonzero(todo)
        if rows.size == 0:
            return out
        pr = p[rows]
        with np.errstate(all="ignore"):
            closure = self.solve(pr)
            code, measure = self.conditioning_measure(closure)
            tests = [("nr_not_converged", closure.converged), (code, closure.converged & (measure >= self.eps_in_force()))]
            tests += self._checks(pr, closure)
        feasible, reason = first_failure(tests, self.labels)
        assembled = closure.assembled
        raw = np.full(rows.size, np.nan)
        if need_value and assembled.any():
            a = np.flatnonzero(assembled)
            with np.errstate(all="ignore"):
                raw[a] = self.checked("objective_value",
                                      self.call("objective_value", self.objective.name, pr[a], closure.take(a)), (a.size,))
        out.feasible[rows] = feasible
        out.raw_value[rows] = np.where(np.isfinite(raw), raw, np.nan)
        out.value[rows] = np.where(feasible, raw, np.nan)
        out.reason[rows] = reason
        out.nr_iterations[rows] = closure.iterations.sum(axis=1)
        with np.errstate(all="ignore"):
            cmin = np.min(np.where(closure.converged, measure, np.inf), axis=1)
        out.conditioning[rows] = np.where(assembled, cmin, np.nan)
        return out


def _det(a: np.ndarray) -> np.ndarray:
    """det over leading axes; NaN blocks give NaN instead of an error."""
    if a.shape[-1] == 1:
        return a[..., 0, 0]
    out = np.full(a.shape[:-2], np.nan)
    ok = np.isfinite(a).all(axis=(-1, -2))
    out[ok] = np.linalg.det(a[ok])
    return out


def _one_branch(det: np.ndarray) -> np.ndarray:
    """|det J_v| (n, K), and 0 where its sign differs from the first configuration's.

    Along one branch det J_v cannot change sign without passing through 0, so a sign
    change means |det J_v| < ε somewhere between two configurations, or a predictor
    step that jumped to another branch near a singular configuration: either way the
    motion was not followed on the branch of the initial guess.
    """
    with np.errstate(invalid="ignore"):
        kept = np.sign(det) == np.sign(det[:, :1])
    return np.where(kept, np.abs(det), 0.0)


def _regular(jv: np.ndarray) -> np.ndarray:
    return np.isfinite(jv).all(axis=(-1, -2)) & (np.abs(_det(jv)) > 0)


def coupling(jv: np.ndarray, ju: np.ndarray) -> np.ndarray:
    """B_vu = −J_v⁻¹ J_u (eq. 8) where J_v is regular, 0 elsewhere: (…, m, k)."""
    if jv.shape[-1] == 1:
        with np.errstate(all="ignore"):
            out = -(ju / jv)
        return np.where(np.isfinite(out), out, 0.0)
    out = np.zeros(ju.shape)
    ok = _regular(jv)
    if ok.any():
        out[ok] = -np.linalg.solve(jv[ok], ju[ok])
    return out
