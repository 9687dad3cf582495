"""The workspace protocol: a parallel robot as an engine mechanism over platform poses.

A workspace mechanism's configurations are platform poses u (k coordinates, named in
``pose``), its dependent coordinates v the joint coordinates (inverse kinematics: h(u, v; p) = 0
per leg), and its configuration tree the pose grid followed outward from a home pose
(engine.tree.grid_tree) or an explicit list of poses. The study sets the workspace
(``mechanism.options.workspace``, so ``--set`` reaches it, down to one pose):

    workspace:                                    # a grid: [min, max, step] per pose coordinate
      grid: {x: [-50, 50, 25], y: [-50, 50, 25], phi: [-10, 10, 10]}
      home: {x: 0, y: 0, phi: 0}                  # optional: the grid point nearest the centre
    workspace: [[0, 0, 0], [20, 0, 5]]            # a list, followed from the first pose
    workspace: [0, 0, 0]                          # one pose

Three objectives come from the kinematic Jacobian J (m × k: joint rates from pose rates; the
mechanism's ``kinematic_jacobian`` if it has one, else −J_v⁻¹ J_u, which the engine already has
for the predictor of eq. 8), its angular columns (pose coordinates in degrees, per radian)
divided by a characteristic length L, so that κ₂(J) = σ_max/σ_min is unit-free:

* ``gdi``: the global dexterity index, the mean of 1/κ₂ over the workspace, in % (the
  Gosselin–Angeles GCI on a uniform grid);
* ``worst_inverse_condition``: the least 1/κ₂ over the workspace;
* ``workspace_fraction``: for a *candidate* region (``region: candidate``), the fraction of its
  poses that close, pass the conditioning test and the checks, are reached from home without
  crossing a pose that does not (the assembly mode of home), and have 1/κ₂ ≥ ``threshold``.

With ``region: required`` (the default) a design is feasible only if every pose closes with the
conditioning test passed, as the Hunt platform's required workspace; with ``region: candidate`` it
needs only its home pose. The indices are computed in the kernel, pose by pose, without
materialising (designs × poses) Jacobians (kernel.py, S_INDEX).
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from ..mechanisms.base import MechanismOptions, MechanismOptionError, Objective, Threshold
from .mechanism import EngineMechanism
from .tree import grid_points, grid_tree

RAD = 180.0 / math.pi  # degrees per radian: J's angular columns per radian
INDEX_OBJECTIVES = {
    "gdi": Objective("gdi", "max", "%", "global dexterity index: mean of 1/κ₂(J) over the workspace"),
    "worst_inverse_condition": Objective("worst_inverse_condition", "max", "-",
                                         "least 1/κ₂(J) over the workspace"),
    "workspace_fraction": Objective("workspace_fraction", "max", "-",
                                    "fraction of the candidate region's poses reached with 1/κ₂(J) ≥ threshold"),
}
_REQUIRED_ONLY = ("gdi", "worst_inverse_condition")
# the dexterity test, a part of conditioning here: J_v tests the legs (serial singularities), J
# the platform (parallel ones, where J_v⁻¹ J_u blows up while J_v stays regular)
DEXTERITY = Threshold("inverse_condition", "-", 1e-3, "1/κ₂(J) at every pose (parallel singularities)")


class Grid(BaseModel):
    """A pose grid: [min, max, step] per pose coordinate (a fixed coordinate: [value] or a number)."""

    model_config = ConfigDict(extra="forbid")
    grid: dict[str, Union[float, list[float]]]
    home: dict[str, float] | None = None


Workspace = Union[Grid, list[list[float]], list[float]]


class WorkspaceOptions(MechanismOptions):
    """Options every workspace mechanism has; a robot's Options subclass it and set defaults."""

    workspace: Workspace = Field(description="the poses: a grid {grid: {coordinate: [min, max, step]}, home: …}, "
                                             "a list of poses, or one pose")
    region: Literal["required", "candidate"] = Field(
        "required", description="required: every pose must close (gdi, worst_inverse_condition); "
                                "candidate: only home must, the rest is measured (workspace_fraction)")
    characteristic_length: Union[float, str, None] = Field(
        None, description="L dividing J's angular columns: a length, or the name of a design parameter "
                          "(a unit '1/…' makes it an inverse length, as the Hunt platform's LC); "
                          "none: the robot's default")
    threshold: float = Field(0.1, gt=0, le=1, description="the 1/κ₂ a pose needs to count in workspace_fraction")

    @field_validator("characteristic_length")
    @classmethod
    def _positive(cls, v):
        if isinstance(v, (int, float)) and not v > 0:
            raise ValueError(f"must be a positive length or a parameter name, got {v}")
        return v


class WorkspaceMechanism(EngineMechanism):
    """Base of the parallel robots: poses in, joint coordinates out, dexterity indices built in.

    A robot declares ``pose`` ((name, unit) per pose coordinate; unit ``deg`` marks an angle),
    ``n_dependent`` (its joint coordinates), ``Options`` (a WorkspaceOptions with its default
    workspace) and the engine's compiled functions (initial_guess, residual, jac_v, jac_u, and
    ``kinematic_jacobian`` where J is not −J_v⁻¹ J_u in its convention). ``quantities`` and
    ``values`` are needed only for objectives of its own.
    """

    pose: ClassVar[tuple[tuple[str, str], ...]]
    objectives = INDEX_OBJECTIVES
    Options = WorkspaceOptions
    input_name = "pose"
    default_length: ClassVar[float] = 1.0  # L where the study gives none (a robot sets its own)
    dexterity: ClassVar[Threshold | None] = DEXTERITY  # a robot may set another default ε, or None: no such test
    reasons = {"inverse_condition_below_eps": "1/κ₂ of the kinematic Jacobian is below ε at {where} "
                                              "(near a parallel singularity)"}

    def __init_subclass__(cls, **kwargs):
        # the dexterity ε joins the robot's own thresholds (set in the class's dict, the engine's
        # base keeps it beside det J_v and the scaled and global tests)
        own = cls.__dict__.get("thresholds", getattr(cls, "_own_thresholds", ()))
        extra = () if cls.dexterity is None else (cls.dexterity,)
        cls.thresholds = extra + tuple(t for t in own if cls.dexterity is None or t.name != cls.dexterity.name)
        super().__init_subclass__(**kwargs)

    @staticmethod
    def quantities(p, u, v, jv, ju, c, out):  # pragma: no cover - compiled
        pass

    @staticmethod
    def values(p, r, c, out):  # pragma: no cover - compiled
        pass

    def __init__(self, objective: str, settings, options=None):
        self._poses, self._parent = None, None
        super().__init__(objective, settings, options)
        cfg = self.config
        if objective in _REQUIRED_ONLY and cfg.region != "required":
            raise MechanismOptionError(f"option 'region': {objective} is a mean or least over a required workspace; "
                                       "use region: required, or the objective workspace_fraction", "region")
        if objective == "workspace_fraction" and cfg.region != "candidate":
            raise MechanismOptionError("option 'region': workspace_fraction measures a candidate region; "
                                       "set region: candidate", "region")
        self._length()  # an unknown parameter name is refused here, not at the first evaluation

    # -- the poses and their tree ------------------------------------------------------------
    @property
    def pose_names(self) -> list[str]:
        return [name for name, _ in self.pose]

    def _read_workspace(self) -> tuple[np.ndarray, np.ndarray]:
        if self._poses is None:
            ws = self.config.workspace
            self._poses, self._parent = self._grid(ws) if isinstance(ws, Grid) else self._list(ws)
        return self._poses, self._parent

    def _grid(self, ws: Grid) -> tuple[np.ndarray, np.ndarray]:
        names = self.pose_names
        unknown = sorted(set(ws.grid) - set(names)) + sorted(set(ws.home or {}) - set(names))
        if unknown:
            raise MechanismOptionError(f"option 'workspace': {unknown} are not pose coordinates of {self.name} "
                                       f"({', '.join(names)})", "workspace")
        axes = [_axis(name, ws.grid.get(name, 0.0)) for name in names]
        home = []
        for name, axis in zip(names, axes):
            want = (ws.home or {}).get(name, 0.5 * (axis[0] + axis[-1]))
            j = int(np.argmin(np.abs(axis - want)))
            if ws.home and name in ws.home and not math.isclose(axis[j], want, rel_tol=1e-9, abs_tol=1e-9):
                raise MechanismOptionError(f"option 'workspace.home.{name}': {want} is not on the grid "
                                           f"({', '.join(f'{a:g}' for a in axis)})", "workspace")
            home.append(j)
        return grid_points(axes), grid_tree(axes, home)

    def _list(self, ws) -> tuple[np.ndarray, np.ndarray]:
        poses = np.atleast_2d(np.asarray(ws, dtype=float))
        k = len(self.pose)
        if poses.ndim != 2 or poses.shape[1] != k or poses.shape[0] < 1:
            raise MechanismOptionError(f"option 'workspace': a pose has {k} coordinates ({', '.join(self.pose_names)}), "
                                       f"got shape {list(poses.shape)}", "workspace")
        if not np.all(np.isfinite(poses)):
            raise MechanismOptionError("option 'workspace': the poses must be finite numbers", "workspace")
        return poses, nearest_earlier_tree(poses, self.pose_scales())

    def inputs(self) -> np.ndarray:
        return self._read_workspace()[0]

    def tree(self) -> np.ndarray:
        return self._read_workspace()[1]

    def input_labels(self) -> list[str]:
        units = [("" if unit in ("", "-") else unit) for _, unit in self.pose]
        return [",".join(f"{n}={x:.4g}{unit}" for n, x, unit in zip(self.pose_names, row, units)) for row in self.u]

    def pose_scales(self) -> np.ndarray:
        """Sizes of the pose coordinates, for the list tree's distances (1 mm ~ 1 deg by default)."""
        return np.ones(len(self.pose))

    # -- the indices --------------------------------------------------------------------------
    def index_settings(self) -> np.ndarray:
        names = list(self.objectives)
        slot = [float(names.index(o)) if o in names else -1.0 for o in INDEX_OBJECTIVES]
        angular = np.array([unit == "deg" for _, unit in self.pose], dtype=float)
        length, param, power = self._length()
        weights = np.where(angular > 0, RAD / length, 1.0)
        region = 1.0 if self.config.region == "candidate" else 0.0
        ik_eps = 0.0 if self.dexterity is None else self.eps[self.dexterity.name]
        return np.concatenate([[1.0, region, self.config.threshold, *slot, param, power, ik_eps], weights, angular])

    def _length(self) -> tuple[float, float, float]:
        """(L fixed, parameter index or −1, power of the parameter): the angular columns are
        multiplied by RAD / L · p[index]^power."""
        L = self.config.characteristic_length
        if L is None:
            return float(self.default_length), -1.0, 0.0
        if isinstance(L, (int, float)):
            return float(L), -1.0, 0.0
        names = [q.name for q in self.parameters]
        if L not in names:
            raise MechanismOptionError(f"option 'characteristic_length': {L!r} is neither a length nor a parameter "
                                       f"of {self.name} ({', '.join(names)})", "characteristic_length")
        inverse = self.parameters[names.index(L)].unit.startswith("1/")
        return 1.0, float(names.index(L)), 1.0 if inverse else -1.0


def _axis(name: str, spec) -> np.ndarray:
    """The values of one grid axis from [min, max, step], [value] or a number."""
    spec = [float(spec)] if isinstance(spec, (int, float)) else [float(x) for x in spec]
    if len(spec) == 1:
        return np.array(spec)
    if len(spec) != 3:
        raise MechanismOptionError(f"option 'workspace.grid.{name}': give [min, max, step] or one value, got {spec}",
                                   "workspace")
    lo, hi, step = spec
    if not all(math.isfinite(x) for x in spec) or hi < lo or not step > 0:
        raise MechanismOptionError(f"option 'workspace.grid.{name}': needs min ≤ max and step > 0, got {spec}",
                                   "workspace")
    n = int(math.floor((hi - lo) / step + 1e-9)) + 1
    return lo + step * np.arange(n)


def nearest_earlier_tree(poses: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """The tree of a pose list: the first pose is the root, each other one's parent the nearest
    pose before it (scaled Euclidean distance), so that the predictor starts from close by."""
    x = poses / np.asarray(scales, dtype=float)
    parent = np.full(len(x), -1, dtype=np.int64)
    for i in range(1, len(x)):
        parent[i] = int(np.argmin(np.sum((x[:i] - x[i]) ** 2, axis=1)))
    return parent
