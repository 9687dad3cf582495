"""EngineMechanism: a mechanism written as per-design scalar functions, closed by the compiled engine.

A subclass declares what a LoopMechanism declares (parameters, objectives, n_dependent,
thresholds, options, inputs) and writes its physics as plain functions of one design and one
configuration, filling an output array (docs/engine.md):

=================================================  =============  ==========================================
function (static method)                           out            what it is
=================================================  =============  ==========================================
``initial_guess(p, u, c, out)``                    (m,)           v near the wanted branch at the root u
``residual(p, u, v, c, out)``                      (m,)           h(u, v; p)
``jac_v(p, u, v, c, out)`` (optional)              (m, m)         ∂h/∂v; central differences if absent
``jac_u(p, u, v, c, out)`` (optional)              (m, k)         ∂h/∂u (the predictor); the same if absent
``residual_scale(p, c, out)`` (optional)           (m,)           the size of h for the stopping test (1)
``checks(p, u, v, jv, ju, c, out)`` (optional)     (checks,)      a margin per check, ≥ 0 passes
``quantities(p, u, v, jv, ju, c, out)``            (reducers,)    per-configuration quantities (and integrands)
``values(p, r, c, out)``                           (objectives,)  the objectives from the reduced quantities r
``constraints(p, c, out)`` (optional)              (constraints,) design constraints g(p) ≤ 0
``prepare(p, c, out)`` (optional)                  (prepared_size,) per-design numbers, appended to c
``jacobians(p, u, v, c, h, jv, ju)`` (optional)    (m,) (m, m)    h, J_v and J_u from one call (shared terms)
``assembly_margin(p, u, c)`` (optional)            returns float  a closed-form margin of configuration u
``step(p, u, v, dv, c)`` (with ``carried_size``)   v (m + carried) v ← v − dv, and the numbers carried at v[m:]
``begin(p, u, v, c)`` (optional, with carried)     v[m:]          numbers of configuration u, before its Newton steps
``begin_margin(p, u, v, c)`` (optional)            returns float  begin's work, returning assembly_margin(p, u, c)
=================================================  =============  ==========================================

p is the design (d,), u a configuration (k,), v the dependent coordinates (m,), c the
mechanism's constants (``constants()``: its options as numbers), all contiguous float64. A
mechanism with ``carried_size`` > 0 keeps that many numbers of its own beside v (cos and sin of
its angles, updated by rotation instead of libm calls at every Newton step): every function gets
v as (m + carried,), ``initial_guess`` fills all of it and ``step`` moves all of it.
penalopt compiles them with numba into one kernel per mechanism, parallel over designs.
"""

from __future__ import annotations

import dataclasses
import threading
from typing import ClassVar

import numpy as np

from ..mechanisms.base import AssemblySettings, Capabilities, Mechanism, MechanismResult, Threshold
from ..mechanisms.loop import GLOBAL, SCALED, MechanismContractError
from . import build
from .threads import forked
from .tree import sequence_tree, split_subtrees, tree_order

REDUCERS = {"sum": 0, "mean": 1, "min": 2, "max": 3, "integral": 4}
MODES = {"partitioned": 0, "scaled": 1, "global": 2}
_LOCK = threading.Lock()  # numba's work-queue layer aborts if two threads launch parallel kernels at once
_KERNELS: dict[type, object] = {}


def numba_threads() -> int:
    import numba

    return numba.get_num_threads()


class EngineMechanism(Mechanism):
    """Base of mechanisms closed by the compiled engine (see the module doc and docs/engine.md)."""

    n_dependent: ClassVar[int]
    input_name: ClassVar[str] = "u"
    input_unit: ClassVar[str] = ""
    det_threshold: ClassVar[Threshold] = Threshold("det", "-", 1e-9, "conditioning: partitioned: |det J_v| at every configuration")
    conditionings = ("partitioned", "scaled", "global")
    runs = "compiled"
    protocol = "engine"
    check_codes: ClassVar[tuple[str, ...]] = ()  # the reason code of each check, in the order of checks' out
    constraint_names: ClassVar[tuple[str, ...]] = ()
    constraint_code: ClassVar[str] = "design_constraint"
    reducers: ClassVar[tuple[str, ...]] = ()  # one per quantity: sum, mean, min, max or integral over the configurations
    # (reason code, index of an "integral" quantity): its running integral from the root is a margin
    # at every other configuration, tested after the checks; an instance may set its own before __init__
    path_checks: ClassVar[tuple[tuple[str, int], ...]] = ()
    # batches smaller than this run on the calling thread: waking numba's threads costs more than
    # they save on a few designs of a light mechanism (measured on the slider-crank example, 72
    # configurations: 10 designs took 2.7× longer threaded than serial on a loaded 2-core machine)
    parallel_from: ClassVar[int] = 32
    # ... or whose designs × configurations reach this (32 designs of the 72-configuration example):
    # a few designs of a 1 125-pose workspace are already worth the threads
    parallel_work: ClassVar[int] = 32 * 72
    # a single design (the simplex's trial points, a border search's steps) has its configurations
    # shared among numba's threads, whole subtrees of the root each, where the tree has at least
    # this many (a workspace of parallel-robot poses; a motion is one subtree and never splits)
    split_from: ClassVar[int] = 256

    initial_guess = residual = quantities = values = None
    jac_v = jac_u = residual_scale = checks = constraints = kinematic_jacobian = prepare = jacobians = None
    # the length of prepare's out: numbers of one design that every function would otherwise
    # recompute at every call; the engine computes them once per design and appends them to c
    prepared_size: ClassVar[int] = 0
    conditioning_measure = None  # (p, u, v, jv, ju, c) → float: the partitioned test's measure instead of |det J_v|
    # (p, u, c) → float: configuration u's margin from closed forms, no Newton–Raphson (≥ 0 where
    # it passes every test, its sign the verdict wherever Newton–Raphson converges). Giving it
    # declares the capabilities probe, margin and margin_at (docs/engine.md, "A closed-form margin")
    assembly_margin = None
    # numbers the mechanism carries beside v (v[m:]): of the solution, kept in step with v by its
    # own ``step`` (p, u, v, dv, c), and of the configuration, written by ``begin``. The engine
    # copies them from a parent configuration to its children and never reads them; central
    # differences cannot move them, so J_v must be given
    carried_size: ClassVar[int] = 0
    # J_v is diagonal by construction (each equation has its own unknown: a parallel robot's legs
    # in inverse kinematics): Newton–Raphson divides by its diagonal without looking at the rest
    diagonal_jv: ClassVar[bool] = False
    step = None
    # (p, u, v, c): called once per configuration before its Newton steps, after v came from the
    # initial guess or the parent; writes numbers of configuration u that do not change with v
    # (a leg's reach at a pose) into the carried numbers, for the functions of its steps to read
    begin = None
    # (p, u, v, c) → float, with assembly_margin and carried_size: begin's work, returning
    # assembly_margin(p, u, c) computed from the same terms in the same order (the same bits).
    # The engine calls it instead of begin, and the design's margin then needs no separate pass
    # over the configurations the sweep solved (the terms a leg's reach and its margin share)
    begin_margin = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "thresholds" in cls.__dict__:
            cls._own_thresholds = tuple(t for t in cls.__dict__["thresholds"]
                                        if t.name not in (cls.det_threshold.name, "det_scaled", "global"))
        cls.thresholds = (cls.det_threshold,) + getattr(cls, "_own_thresholds", ()) + (SCALED, GLOBAL)
        bad = [r for r in cls.reducers if r not in REDUCERS]
        if bad:
            raise TypeError(f"{cls.__name__}.reducers: {bad} not among {', '.join(REDUCERS)}")
        if cls.assembly_margin is not None and "margin" not in cls.__dict__:
            cls.evaluate = EngineMechanism._evaluate_probing
            cls.margin = EngineMechanism._closed_form_margin
            caps = cls.capabilities if isinstance(cls.capabilities, Capabilities) else Capabilities()
            cls.capabilities = dataclasses.replace(caps, probe=True, margin=True, margin_at=True)

    def __init__(self, objective: str, settings: AssemblySettings, options=None):
        super().__init__(objective, settings, options)
        missing = [f for f in build.REQUIRED if getattr(type(self), f) is None]
        if missing:
            raise MechanismContractError(f"{type(self).__name__} does not define {', '.join(missing)}()")
        cls = type(self)
        if cls.carried_size and ((cls.step is None and cls.begin is None and cls.begin_margin is None)
                                 or (cls.jac_v is None and cls.jacobians is None)):
            raise MechanismContractError(f"{cls.__name__}.carried_size = {cls.carried_size} needs step() or begin() "
                                         "to write them, and jac_v() or jacobians() (central differences would "
                                         "not move the carried numbers)")
        if cls.begin_margin is not None and (cls.assembly_margin is None or not cls.carried_size):
            raise MechanismContractError(f"{cls.__name__}.begin_margin() returns assembly_margin() and writes the "
                                         "carried numbers: it needs both assembly_margin and carried_size")
        if (cls.step is not None or cls.begin is not None) and not cls.carried_size:
            raise MechanismContractError(f"{cls.__name__}: step() and begin() need carried_size, "
                                         "the numbers they write")
        u = np.asarray(self.inputs(), dtype=float)
        u = u[:, None] if u.ndim == 1 else u
        if u.ndim != 2 or u.shape[0] < 1:
            raise MechanismContractError(f"{type(self).__name__}.inputs() must give (K,) or (K, k) configurations, "
                                         f"got shape {u.shape}")
        self.u = np.ascontiguousarray(u)
        kk, k = u.shape
        extra = self.configuration_data()
        extra = np.zeros((kk, 0)) if extra is None else np.asarray(extra, dtype=float).reshape(kk, -1)
        self.u_kernel = np.ascontiguousarray(np.hstack([self.u, extra]))  # what the compiled functions get as u
        m = int(self.n_dependent)
        self.parent = np.ascontiguousarray(self.tree(), dtype=np.int64)
        if self.parent.shape != (kk,):
            raise MechanismContractError(f"{type(self).__name__}.tree() must give {kk} parents, got shape {self.parent.shape}")
        self.order = tree_order(self.parent)
        self.labels = np.asarray(self.input_labels(), dtype=object)
        if self.labels.shape != (kk,):
            raise MechanismContractError(f"{type(self).__name__}.input_labels() must give {kk} labels")
        self.c = np.ascontiguousarray(self.constants(), dtype=float).reshape(-1)
        self.dscale = np.ascontiguousarray(np.broadcast_to(np.asarray(self.coordinate_scales(), dtype=float), (k + m,)))
        self.reducer_codes = np.array([REDUCERS[r] for r in self.reducers], dtype=np.int64)
        bad = [q for _, q in self.path_checks if not (0 <= q < len(self.reducers) and self.reducers[q] == "integral")]
        if bad:
            raise MechanismContractError(f"{type(self).__name__}.path_checks: quantities {bad} are not integrals "
                                         f"(reducers {self.reducers})")
        self.path_quantities = np.array([q for _, q in self.path_checks], dtype=np.int64)
        self.objective_index = list(self.objectives).index(self.objective.name)
        self.numerical_jacobians = [f for f in ("jac_v", "jac_u") if getattr(type(self), f) is None]
        mode = self.settings.conditioning
        self.fail_codes = np.array(["", "non_finite_design", self.constraint_code, "nr_not_converged",
                                    "conditioning_below_eps" if mode == "global" else "det_jv_below_eps",
                                    "inverse_condition_below_eps",
                                    *self.check_codes, *(code for code, _ in self.path_checks)], dtype=object)

    # -- what a subclass may override (numpy level, called once) -----------------------------
    def inputs(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def constants(self) -> np.ndarray:
        """The numbers the compiled functions read as c (the options they need), 1-D float64."""
        return np.zeros(0)

    def configuration_data(self) -> np.ndarray | None:
        """(K, e) numbers of each configuration that the compiled functions would otherwise
        recompute at every call (a platform's rotation matrix): computed once, here, and appended
        to u, so that the functions read them at u[k:] (k the input coordinates). None: none."""
        return None

    def tree(self) -> np.ndarray:
        """The configuration tree (a parent array, engine.tree): the sequence of ``inputs()`` by default."""
        return sequence_tree(self.u.shape[0])

    def coordinate_scales(self) -> np.ndarray | float:
        """Characteristic sizes of (u, v), (k + m,): for the scaled and global conditioning."""
        return 1.0

    def input_labels(self) -> list[str]:
        return [f"{self.input_name}=" + ",".join(f"{x:.4g}" for x in row) + self.input_unit for row in self.u]

    def index_settings(self) -> np.ndarray:
        """The kernel's dexterity slots (kernel.py, S_INDEX …): off here; engine/workspace.py sets
        them for the GDI, the worst 1/κ and the workspace fraction."""
        k = self.u.shape[1]
        return np.concatenate([[0.0, 0.0, 0.0, -1.0, -1.0, -1.0, -1.0, 0.0, 0.0], np.ones(k), np.zeros(k)])

    # -- the engine ---------------------------------------------------------------------------
    @classmethod
    def kernel(cls):
        """The compiled kernel module of this class (built, or loaded from numba's cache, once per process)."""
        got = _KERNELS.get(cls)
        if got is None:
            got = _KERNELS[cls] = build.compile_mechanism({f: getattr(cls, f) for f in build.REQUIRED + build.OPTIONAL})
        return got

    def eps_in_force(self) -> float:
        name = {"partitioned": self.det_threshold.name, "scaled": "det_scaled", "global": "global"}[self.settings.conditioning]
        return self.eps[name]

    def run(self, designs: np.ndarray, need_value: bool = True, probe: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The kernel's outputs for a batch: feasible, code, where (configuration or constraint),
        iterations, conditioning, margin, raw (n, objectives), v (n, K, m), iterations_at (n, K).
        ``probe``: a configuration per design (−1: none) tested first where only feasibility is
        asked, for a mechanism with an ``assembly_margin`` (the others ignore it)."""
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(designs, dtype=float)))
        n = p.shape[0]
        kk, m = self.u.shape[0], int(self.n_dependent)
        probe = np.full(n, -1, dtype=np.int64) if probe is None else np.ascontiguousarray(probe, dtype=np.int64).reshape(n)
        out = {"feasible": np.zeros(n, dtype=np.bool_), "code": np.zeros(n, dtype=np.int64),
               "where": np.full(n, -1, dtype=np.int64), "iterations": np.zeros(n, dtype=np.int64),
               "conditioning": np.full(n, np.nan), "margin": np.full(n, np.nan),
               "raw": np.full((n, len(self.objectives)), np.nan), "v": np.full((n, kk, m), np.nan),
               "iterations_at": np.zeros((n, kk), dtype=np.int64)}
        module = self.kernel()
        child = forked()
        fn = module.run_parallel if self._threaded(n) and not child else module.run_serial
        split, split_len = self._split(1 if child or n > 1 else numba_threads())
        with _LOCK:
            fn(p, self.c, self.u_kernel, self.parent, self.order, self.dscale, self.kernel_settings(need_value),
               self.reducer_codes, len(self.check_codes), len(self.constraint_names), self.path_quantities, probe,
               split, split_len, *out.values())
        return out

    def _threaded(self, n: int) -> bool:
        """Whether a batch of n designs is shared among numba's threads (parallel_from, parallel_work)."""
        return n > 1 and (n >= self.parallel_from or n * self.u.shape[0] >= self.parallel_work)

    def _split(self, parts: int) -> tuple[np.ndarray, np.ndarray]:
        """One design's configurations shared among ``parts`` threads (tree.split_subtrees), where the
        tree has at least ``split_from`` configurations and the root two or more subtrees; else no
        rows (the design is solved on one thread). Cached per thread count."""
        cache = self.__dict__.setdefault("_split_cache", {})
        if parts not in cache:
            rows, lengths = split_subtrees(self.order, self.parent, parts) if parts > 1 else (None, None)
            if rows is None or self.order.size < self.split_from or np.count_nonzero(lengths) < 2:
                rows, lengths = np.full((0, 1), -1, dtype=np.int64), np.zeros(0, dtype=np.int64)
            cache[parts] = (rows, lengths)
        return cache[parts]

    def kernel_settings(self, need_value: bool) -> np.ndarray:
        """The settings array S the kernel reads (kernel.py, S_ITER_MAX …), built once for each
        need_value, settings object and ε and kept (the kernel never writes it): building it took
        12 µs, nine times a one-configuration margin(at=) call's compiled work."""
        key = (bool(need_value), tuple(self.eps.items()))
        kept = self.__dict__.get("_kept_settings")
        if kept is None or kept[0] is not self.settings:
            kept = self._kept_settings = (self.settings, {})
        got = kept[1].get(key)
        if got is None:
            got = kept[1][key] = self._build_kernel_settings(need_value)
        return got

    def _build_kernel_settings(self, need_value: bool) -> np.ndarray:
        s = self.settings
        return np.concatenate([[s.iter_max, s.nr_tol, MODES[s.conditioning], self.eps_in_force(), float(need_value)],
                               self.index_settings(),
                               [float(bool(self.diagonal_jv)), int(type(self).carried_size), self.u.shape[1],
                                self.prepared_size if type(self).prepare is not None else 0]])

    def _closed_form_margin(self, designs: np.ndarray, at: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(margin, configuration): the margin ``evaluate`` reports, from ``assembly_margin`` alone
        (least over the configurations, and where; ``at``: one configuration per design, −1 all),
        without Newton–Raphson: the border search's cheap question (Capabilities.margin)."""
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(designs, dtype=float)))
        n = p.shape[0]
        at = np.full(n, -1, dtype=np.int64) if at is None else np.ascontiguousarray(at, dtype=np.int64).reshape(n)
        margin, where = np.full(n, np.nan), np.full(n, -1, dtype=np.int64)
        module = self.kernel()
        one_each = bool(np.all(at >= 0))  # a configuration each: a fraction of a sweep, not worth the threads
        fn = module.margins_parallel if self._threaded(n) and not one_each and not forked() else module.margins_serial
        with _LOCK:
            fn(p, self.c, self.u_kernel, self.kernel_settings(False), len(self.constraint_names), at, margin, where)
        return margin, where

    @staticmethod
    def closed(r: dict[str, np.ndarray]) -> np.ndarray:
        """(n,) bool: the designs of ``run``'s outputs whose loops closed at every configuration
        (feasible, or failed only the conditioning or a check)."""
        return (r["code"] == 0) | (r["code"] >= 4)

    def objective_values(self, designs: np.ndarray, r: dict[str, np.ndarray], need_value: bool) -> np.ndarray:
        """The objective (n,) from ``run``'s outputs r: the compiled ``values`` by default. A mechanism
        whose objective no per-configuration reducer expresses (one that reads the whole path, such
        as a distance to a polyline) overrides this and computes it in numpy from r["v"]
        (n, K, m) of the ``closed`` designs."""
        return r["raw"][:, self.objective_index]

    def evaluate(self, designs: np.ndarray, need_value: bool = True) -> MechanismResult:
        return self._result(designs, self.run(designs, need_value), need_value)

    def _evaluate_probing(self, designs: np.ndarray, need_value: bool = True,
                          probe: np.ndarray | None = None) -> MechanismResult:
        """``evaluate`` of a mechanism with an ``assembly_margin`` (Capabilities.probe)."""
        return self._result(designs, self.run(designs, need_value, probe), need_value)

    def _result(self, designs: np.ndarray, r: dict[str, np.ndarray], need_value: bool) -> MechanismResult:
        code, where = r["code"], r["where"]
        n = code.size
        reason = np.full(n, "", dtype=object)
        for i in np.flatnonzero(~r["feasible"]):
            c = int(code[i])
            at = "" if c == 1 else "@" + (self.constraint_names[where[i]] if c == 2 else self.labels[where[i]])
            reason[i] = self.fail_codes[c] + at
        raw = np.asarray(self.objective_values(np.atleast_2d(np.asarray(designs, dtype=float)), r, need_value), dtype=float)
        raw = np.where(np.isfinite(raw), raw, np.nan)
        return MechanismResult(feasible=r["feasible"], value=np.where(r["feasible"], raw, np.nan), raw_value=raw,
                               reason=reason, nr_iterations=r["iterations"], conditioning=r["conditioning"],
                               margin=r["margin"], fail_index=np.where(code >= 3, where, -1))
