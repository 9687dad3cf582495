"""Planar linkages from a description: ground pivots, cranks, revolute joints, sliders, links.

A study describes the linkage instead of writing its equations
(``mechanism: {name: planar, options: {linkage: …}}``)::

    linkage:
      joints:
        O2: {ground: [x0, y0]}                                  # a ground pivot
        O4: {ground: {from: O2, length: r1, angle_deg: theta0}}  # placed from another ground pivot
        A:  {crank: {pivot: O2, length: r2, phase_deg: theta0}}  # the driven crank tip
        B:  {side: left}                                         # a revolute joint placed by its two links
        S:  {slider: {through: O2, angle_deg: 0}, side: ahead}   # a joint sliding on a ground line
        P:  {link: [A, B], along: rcx, left: rcy}                # a point rigid with the link A→B
      links:                                                     # binary links: two joints and a length
        coupler: [A, B, r3]
        rocker: [O4, B, r4]
      driver: {joint: A, angles_deg: {start: 0, stop: 360, points: 73}}
    follow: P

Every number may be a constant, a parameter name (declared in ``parameters:``) or
a small linear expression of them (``90 - ape``, ``-phi``, ``2*r``). Lengths are in
``length_unit``; angles in degrees.

The loop equations are one per link, written as
h = (|P_a − P_b|² − L²) / (2L), whose gradient rows have unit length at closure:
for a four-bar |det J_v| is then the sine of the transmission angle, and in general
a dimensionless number in [0, 1]. The dependent coordinates v are the x, y of every
revolute joint and the position along its line of every undriven slider; a point on
a link and a crank tip are explicit functions of v and the driver u.

A description is accepted only if it can be assembled dyad by dyad (the RRR and RRP
dyads of pylinkage, and rigid points): each revolute joint held by exactly two
links to joints placed before it, each slider by one, every link used once. That
refuses under- and over-constrained descriptions with the joint or link at fault,
and gives the closed-form configuration at the first driver value on the branch
the description names (``side``), from which the continuation starts.
"""

from __future__ import annotations

import ast
import csv
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from .base import Capabilities, MechanismOptionError, MechanismOptions, Objective, Parameter, Threshold
from .loop import Closure, LoopMechanism

Number = Union[float, str]
DEG = math.pi / 180.0


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


# -- the description ------------------------------------------------------------------------
class GroundFrom(_Strict):
    from_: str = Field(alias="from")
    length: Number
    angle_deg: Number = 0.0


class CrankSpec(_Strict):
    pivot: str
    length: Number
    phase_deg: Number = 0.0  # crank angle = driver angle + phase


class SliderLine(_Strict):
    through: Union[str, tuple[Number, Number]]  # a ground joint or a point
    angle_deg: Number = 0.0


class JointSpec(_Strict):
    ground: Union[tuple[Number, Number], GroundFrom, None] = None
    crank: CrankSpec | None = None
    slider: SliderLine | None = None
    link: tuple[str, str] | None = None  # a point rigid with the link link[0] → link[1]
    along: Number = 0.0  # a point in its link's frame: along link[0] → link[1], and to its left,
    left: Number = 0.0
    distance: Number | None = None  # or in polar form: distance from link[0], angle from link[0] → link[1]
    angle_deg: Number | None = None
    side: Literal["left", "right", "ahead", "behind"] | None = None
    of: tuple[str, str] | None = None  # side: left/right of the directed line of[0] → of[1]

    @model_validator(mode="after")
    def _one_kind(self):
        kinds = [k for k in ("ground", "crank", "slider", "link") if getattr(self, k) is not None]
        if len(kinds) > 1:
            raise ValueError(f"a joint is one of ground, crank, slider, link (a point on a link) or a revolute; got {' and '.join(kinds)}")
        return self


class DriverSpec(_Strict):
    joint: str
    angles_deg: Union[list[float], dict[str, float], None] = None
    stroke: Union[list[float], dict[str, float], None] = None

    @model_validator(mode="after")
    def _one(self):
        if (self.angles_deg is None) == (self.stroke is None):
            raise ValueError("give one of angles_deg (a crank) or stroke (a slider)")
        return self

    def values(self) -> np.ndarray:
        spec = self.angles_deg if self.angles_deg is not None else self.stroke
        if isinstance(spec, dict):
            unknown = set(spec) - {"start", "stop", "points"}
            if unknown or not {"start", "stop"} <= set(spec):
                raise ValueError("a range is {start, stop, points}")
            points = int(spec.get("points", 73))
            if points < 2:
                raise ValueError("points must be at least 2")
            return np.linspace(float(spec["start"]), float(spec["stop"]), points)
        if len(spec) < 1:
            raise ValueError("give at least one value")
        return np.asarray(spec, dtype=float)


class LinkageSpec(_Strict):
    joints: dict[str, JointSpec]
    links: dict[str, tuple[str, str, Number]] = Field(default_factory=dict)
    driver: DriverSpec


class PlanarOptions(MechanismOptions):
    linkage: LinkageSpec
    length_unit: str = Field("mm", description="unit of every length (and of the targets)")
    follow: str | None = Field(None, description="the joint or point whose path the objectives follow")
    targets: Union[str, list[list[float]], None] = Field(
        None, description="target points: a CSV file (columns x, y; input for prescribed timing; output for "
                          "function generation) or inline rows [x, y] / [input, x, y] / [input, output]")
    output: tuple[str, str] | None = Field(None, description="function generation: the link whose angle is the output")
    transmission: list[str] | None = Field(None, description="joints whose transmission angle is watched "
                                                             "(default: every revolute joint)")
    min_transmission_deg: float | None = Field(None, ge=0, le=90, description="design constraint on every configuration")
    grashof: tuple[str, str, str, str] | None = Field(
        None, description="four joints of a four-bar loop (ground pivot, crank tip, …): the crank must turn fully")
    max_length_ratio: float | None = Field(None, gt=1, description="longest over shortest of the links and cranks")
    stride_fraction: float = Field(0.1, gt=0, le=1, description="stride: the lowest part of the path is "
                                                                "y ≤ y_min + fraction·(y_max − y_min)")
    kernel: Literal["compiled", "numpy"] = Field(
        "compiled", description="compiled (numba continuation) or numpy (the generic loop-closure protocol)")

    @field_validator("targets")
    @classmethod
    def _read_targets(cls, v):
        if isinstance(v, str):
            return read_targets_csv(Path(v))
        if v is not None:
            if not v or len({len(r) for r in v}) != 1 or len(v[0]) not in (2, 3):
                raise ValueError("inline targets are rows of equal length [x, y] or [input, x, y] / [input, output]")
        return v


def read_targets_csv(path: Path) -> list[list[float]]:
    """Rows [x, y], [input, x, y] or [input, output] from a CSV file with a header."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise ValueError(f"cannot read {path}: {exc.strerror or exc}") from None
    if not rows:
        raise ValueError(f"{path}: no rows")
    cols = [c.strip() for c in rows[0].keys()]
    layouts = {("x", "y"): ("x", "y"), ("input", "x", "y"): ("input", "x", "y"), ("input", "output"): ("input", "output")}
    key = tuple(sorted(cols, key=["input", "output", "x", "y"].index)) if set(cols) <= {"input", "output", "x", "y"} else None
    if key not in layouts:
        raise ValueError(f"{path}: columns must be x, y (or input, x, y, or input, output); got {', '.join(cols)}")
    try:
        return [[float(r[c] if c in r else r[" " + c]) for c in layouts[key]] for r in
                ({k.strip(): v for k, v in row.items()} for row in rows)]
    except (TypeError, ValueError):
        raise ValueError(f"{path}: every cell must be a number") from None


# -- linear expressions of parameters ---------------------------------------------------------
@dataclass
class Expr:
    """const + Σ coef·parameter: a number of the description."""

    const: float = 0.0
    terms: dict[str, float] = field(default_factory=dict)

    def __call__(self, p: np.ndarray, index: dict[str, int]) -> np.ndarray:
        out = np.full(p.shape[0], self.const)
        for name, c in self.terms.items():
            out = out + c * p[:, index[name]]
        return out


def parse_number(value: Number, where: str) -> Expr:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return Expr(float(value))
    try:
        tree = ast.parse(str(value), mode="eval").body
        return _linear(tree)
    except (SyntaxError, ValueError):
        raise MechanismOptionError(f"option {where!r}: {value!r} is not a number, a parameter name or a linear "
                                   "expression of them (such as 90 - ape)", where) from None


def _linear(node) -> Expr:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return Expr(float(node.value))
    if isinstance(node, ast.Name):
        return Expr(0.0, {node.id: 1.0})
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        e = _linear(node.operand)
        s = -1.0 if isinstance(node.op, ast.USub) else 1.0
        return Expr(s * e.const, {k: s * c for k, c in e.terms.items()})
    if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
        a, b = _linear(node.left), _linear(node.right)
        s = 1.0 if isinstance(node.op, ast.Add) else -1.0
        terms = dict(a.terms)
        for k, c in b.terms.items():
            terms[k] = terms.get(k, 0.0) + s * c
        return Expr(a.const + s * b.const, terms)
    if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Mult, ast.Div)):
        a, b = _linear(node.left), _linear(node.right)
        if isinstance(node.op, ast.Mult) and not a.terms:
            a, b = b, a
        if b.terms:
            raise ValueError("not linear")
        f = b.const if isinstance(node.op, ast.Mult) else 1.0 / b.const
        return Expr(a.const * f, {k: c * f for k, c in a.terms.items()})
    raise ValueError("not allowed")


# -- the compiled structure -------------------------------------------------------------------
@dataclass
class Joint:
    name: str
    kind: str  # ground | crank | slider | revolute | point
    slot: int = -1  # first index in v (revolute: 2 slots, slider: 1)
    data: dict[str, Any] = field(default_factory=dict)
    partners: list[tuple[str, Expr, str]] = field(default_factory=list)  # (joint, length, link name)
    driven: bool = False


@dataclass
class Structure:
    joints: dict[str, Joint]
    order: list[str]  # placement order (ground first, then dyad by dyad)
    links: list[tuple[str, str, Expr, str]]  # (a, b, length, name)
    m: int
    driver: str
    driver_kind: str  # crank | slider
    parameters: list[Parameter]
    index: dict[str, int]


def compile_linkage(cfg: PlanarOptions) -> Structure:
    """Check the description and put it in placement order (MechanismOptionError naming the field)."""
    lk = cfg.linkage
    unit = cfg.length_unit
    params: dict[str, str] = {}  # name → unit, in order of first use

    def num(value: Number, where: str, kind: str) -> Expr:
        e = parse_number(value, where)
        u = unit if kind == "length" else "deg"
        for name in e.terms:
            if params.setdefault(name, u) != u:
                raise MechanismOptionError(f"option {where!r}: parameter {name!r} is used both as a length and as "
                                           "an angle", where)
        return e

    names = set(lk.joints)
    J = "linkage.joints"

    def known(name: str, where: str) -> str:
        if name not in names:
            raise MechanismOptionError(f"option {where!r}: no joint named {name!r}; joints: {', '.join(lk.joints)}", where)
        return name

    joints: dict[str, Joint] = {}
    for jn, js in lk.joints.items():
        w = f"{J}.{jn}"
        if js.ground is not None:
            if isinstance(js.ground, GroundFrom):
                data = {"from": known(js.ground.from_, f"{w}.ground.from"),
                        "length": num(js.ground.length, f"{w}.ground.length", "length"),
                        "angle": num(js.ground.angle_deg, f"{w}.ground.angle_deg", "angle")}
            else:
                data = {"xy": (num(js.ground[0], f"{w}.ground", "length"), num(js.ground[1], f"{w}.ground", "length"))}
            joints[jn] = Joint(jn, "ground", data=data)
        elif js.crank is not None:
            joints[jn] = Joint(jn, "crank", data={"pivot": known(js.crank.pivot, f"{w}.crank.pivot"),
                                                 "length": num(js.crank.length, f"{w}.crank.length", "length"),
                                                 "phase": num(js.crank.phase_deg, f"{w}.crank.phase_deg", "angle")})
        elif js.slider is not None:
            through = js.slider.through
            data = {"angle": num(js.slider.angle_deg, f"{w}.slider.angle_deg", "angle"),
                    "side": js.side or "ahead"}
            if isinstance(through, str):
                data["through"] = known(through, f"{w}.slider.through")
            else:
                data["xy"] = (num(through[0], f"{w}.slider.through", "length"), num(through[1], f"{w}.slider.through", "length"))
            if js.side in ("left", "right"):
                raise MechanismOptionError(f"option '{w}.side': a slider is ahead or behind along its line", f"{w}.side")
            joints[jn] = Joint(jn, "slider", data=data)
        elif js.link is not None:
            data = {"on": (known(js.link[0], f"{w}.link"), known(js.link[1], f"{w}.link"))}
            if (js.distance is None) != (js.angle_deg is None):
                raise MechanismOptionError(f"option '{w}': a polar point needs both distance and angle_deg", w)
            if js.distance is not None:
                data.update(distance=num(js.distance, f"{w}.distance", "length"),
                            angle=num(js.angle_deg, f"{w}.angle_deg", "angle"))
            else:
                data.update(along=num(js.along, f"{w}.along", "length"), left=num(js.left, f"{w}.left", "length"))
            joints[jn] = Joint(jn, "point", data=data)
        else:
            if js.side in ("ahead", "behind"):
                raise MechanismOptionError(f"option '{w}.side': a revolute joint is left or right of its two links' "
                                           "joints", f"{w}.side")
            data = {"side": js.side or "left", "of": js.of}
            if js.of is not None:
                for o in js.of:
                    known(o, f"{w}.of")
            joints[jn] = Joint(jn, "revolute", data=data)
    links = []
    for ln, (a, b, length) in lk.links.items():
        w = f"linkage.links.{ln}"
        known(a, w)
        known(b, w)
        if a == b:
            raise MechanismOptionError(f"option {w!r}: a link joins two different joints", w)
        links.append((a, b, num(length, w, "length"), ln))
    # the driver
    d = lk.driver
    dj = joints.get(known(d.joint, "linkage.driver.joint"))
    kind = "crank" if d.angles_deg is not None else "slider"
    if dj.kind != kind:
        raise MechanismOptionError(f"option 'linkage.driver.joint': {d.joint!r} is a {dj.kind}; "
                                   f"{'angles_deg drives a crank' if kind == 'crank' else 'stroke drives a slider'}",
                                   "linkage.driver.joint")
    dj.driven = True
    cranks = [j.name for j in joints.values() if j.kind == "crank"]
    if len(cranks) > (1 if kind == "crank" else 0):
        extra = [c for c in cranks if c != d.joint][0]
        raise MechanismOptionError(f"option '{J}.{extra}': one driver only; {extra!r} is a crank the driver does not "
                                   "turn", f"{J}.{extra}")
    try:
        d.values()
    except ValueError as exc:
        raise MechanismOptionError(f"option 'linkage.driver': {exc}", "linkage.driver") from None
    # placement, dyad by dyad
    placed: list[str] = []
    done: set[str] = set()
    used: set[str] = set()
    pending = list(joints)
    slot = 0

    def ready(j: Joint) -> bool:
        if j.kind == "ground":
            return "from" not in j.data or j.data["from"] in done
        if j.kind == "crank":
            return j.data["pivot"] in done
        if j.kind == "point":
            return all(o in done for o in j.data["on"])
        if j.kind == "slider" and "through" in j.data and j.data["through"] not in done:
            return False
        if j.driven:
            return True
        need = 2 if j.kind == "revolute" else 1
        return len(_partners(j.name, links, done, used)) >= need

    while pending:
        progress = False
        for jn in list(pending):
            j = joints[jn]
            if not ready(j):
                continue
            if j.kind == "ground" and "from" in j.data and joints[j.data["from"]].kind != "ground":
                raise MechanismOptionError(f"option '{J}.{jn}.ground.from': {j.data['from']!r} is not a ground joint",
                                           f"{J}.{jn}.ground.from")
            if j.kind == "crank" and joints[j.data["pivot"]].kind != "ground":
                raise MechanismOptionError(f"option '{J}.{jn}.crank.pivot': a crank turns about a ground joint",
                                           f"{J}.{jn}.crank.pivot")
            if j.kind == "slider" and "through" in j.data and joints[j.data["through"]].kind != "ground":
                raise MechanismOptionError(f"option '{J}.{jn}.slider.through': a slider's line passes through a "
                                           "ground joint", f"{J}.{jn}.slider.through")
            if j.kind in ("revolute", "slider") and not j.driven:
                need = 2 if j.kind == "revolute" else 1
                chosen = _partners(jn, links, done, used)[:need]
                j.partners = [(other, length, ln) for other, length, ln in chosen]
                used.update(ln for _, _, ln in chosen)
                if j.kind == "revolute":
                    of = j.data["of"]
                    pair = (chosen[0][0], chosen[1][0])
                    if of is not None and set(of) != set(pair):
                        raise MechanismOptionError(f"option '{J}.{jn}.of': {jn} is placed by its links to "
                                                   f"{pair[0]} and {pair[1]}; name those two", f"{J}.{jn}.of")
                    j.data["sign"] = (1.0 if j.data["side"] == "left" else -1.0) * (1.0 if of is None or tuple(of) == pair else -1.0)
                j.slot = slot
                slot += 2 if j.kind == "revolute" else 1
            placed.append(jn)
            done.add(jn)
            pending.remove(jn)
            progress = True
        if not progress:
            jn = pending[0]
            j = joints[jn]
            have = len(_partners(jn, links, done | set(pending), set()))
            need = 2 if j.kind == "revolute" else 1
            if j.kind in ("revolute", "slider") and have < need:
                why = f"it is held by {have} link(s); a {j.kind} needs {need} (under-constrained)"
            else:
                why = ("it cannot be placed dyad by dyad from the ground and the driver (each revolute joint needs "
                       "two links to joints placed before it, a slider one)")
            raise MechanismOptionError(f"option '{J}.{jn}': {why}", f"{J}.{jn}")
    unused = [ln for _, _, _, ln in links if ln not in used]
    if unused:
        raise MechanismOptionError(f"option 'linkage.links.{unused[0]}': this link closes no joint's position: the "
                                   "linkage is over-constrained (it would not move)", f"linkage.links.{unused[0]}")
    if slot == 0:
        raise MechanismOptionError("option 'linkage.links': no joint moves but the driver: nothing to close", "linkage.links")
    for opt in ("follow",):
        value = getattr(cfg, opt)
        if value is not None:
            known(value, opt)
    for opt in ("output", "grashof"):
        for value in getattr(cfg, opt) or ():
            known(value, opt)
    for value in cfg.transmission or ():
        known(value, "transmission")
        if joints[value].kind != "revolute":
            raise MechanismOptionError(f"option 'transmission': {value!r} is not a revolute joint placed by two links",
                                       "transmission")
    parameters = [Parameter(n, u, "length" if u == unit else "angle") for n, u in params.items()]
    return Structure(joints, placed, links, slot, d.joint, kind, parameters, {p.name: i for i, p in enumerate(parameters)})


def _partners(jn, links, done, used):
    out = []
    for a, b, length, ln in links:
        if ln in used:
            continue
        if a == jn and b in done:
            out.append((b, length, ln))
        elif b == jn and a in done:
            out.append((a, length, ln))
    return out


def _perp(v):
    """v rotated +90° (to the left), on the last axis."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


# -- the mechanism ----------------------------------------------------------------------------
class PlanarLinkage(LoopMechanism):
    name = "planar"
    runs = "compiled"  # planar_kernel.py; mechanism.options.kernel: numpy is the reference path
    capabilities = Capabilities(drawing=True)
    description = "a planar linkage built from its description (ground, cranks, revolute joints, sliders, links)"
    parameters = ()  # named by the description: see parameters_for
    objectives = {
        "path_error": Objective("path_error", "min", "unit²", "free timing: Σ over targets of the squared distance to "
                                "the nearest point of the followed point's path (the path as a polyline)"),
        "path_error_timed": Objective("path_error_timed", "min", "unit²", "prescribed timing: Σ |P(uᵢ) − Tᵢ|², "
                                      "target i at driver value uᵢ"),
        "function_error": Objective("function_error", "min", "deg²", "Σ (ψ(uᵢ) − ψᵢ)²: the output link's angle against "
                                    "the driver"),
        "transmission": Objective("transmission", "min", "deg", "largest |90° − μ| over the motion and the watched "
                                  "joints (μ the transmission angle)"),
        "stride": Objective("stride", "max", "unit", "range of the followed point's x over the lowest part of its path"),
    }
    det_threshold = Threshold("det", "-", 1e-6, "conditioning: |det J_v| with unit-length rows (for a four-bar, the "
                              "sine of the transmission angle) at every configuration")
    reasons = {
        "transmission_below_min": "the transmission angle is below min_transmission_deg at {where}",
    }
    Options = PlanarOptions
    path_options = ("targets",)
    constraint_code = "design_constraint"
    n_dependent = 1  # per instance: set from the description

    @classmethod
    def parameters_for(cls, config: PlanarOptions) -> tuple[Parameter, ...]:
        return tuple(compile_linkage(config).parameters)

    def __init__(self, objective, settings, options=None):
        cfg = type(self).validate_options(options)
        self.structure = compile_linkage(cfg)
        self.n_dependent = self.structure.m
        self._objective_name = objective
        self._cfg = cfg
        self._check_objective_options(objective, cfg)
        super().__init__(objective, settings, options)
        s = self.structure
        names = [f"length>0:{ln}" for _, _, _, ln in s.links]
        names += [f"length>0:{j.name}" for j in s.joints.values() if j.kind == "crank"]
        if cfg.grashof:
            names += ["grashof", "crank_shortest"]
        if cfg.max_length_ratio:
            names += ["length_ratio"]
        self.constraint_names = tuple(names)
        self.input_name = "theta" if s.driver_kind == "crank" else "s"
        self.input_unit = "deg" if s.driver_kind == "crank" else cfg.length_unit
        self.labels = np.asarray(self.input_labels(), dtype=object)
        unit = cfg.length_unit if cfg.length_unit not in ("", "-") else "unit"
        own = {"path_error": f"{unit}²", "path_error_timed": f"{unit}²", "stride": unit}
        if objective in own:  # the objective in the description's length unit
            self.objective = dataclasses.replace(self.objective, unit=own[objective])

    @staticmethod
    def _check_objective_options(objective: str, cfg: PlanarOptions) -> None:
        t = cfg.targets
        width = len(t[0]) if t else 0
        need = {"path_error": (2, "x, y"), "path_error_timed": (3, "input, x, y"), "function_error": (2, "input, output")}
        if objective in need:
            if not t:
                raise MechanismOptionError(f"option 'targets': the {objective} objective needs targets "
                                           f"(columns {need[objective][1]})", "targets")
            if objective == "path_error_timed" and width != 3 or objective == "function_error" and width != 2 \
                    or objective == "path_error" and width not in (2, 3):
                raise MechanismOptionError(f"option 'targets': {objective} needs columns {need[objective][1]}", "targets")
        if objective in ("path_error", "path_error_timed", "stride") and cfg.follow is None:
            raise MechanismOptionError(f"option 'follow': the {objective} objective follows a joint or point; name it",
                                       "follow")
        if objective == "function_error" and cfg.output is None:
            raise MechanismOptionError("option 'output': function_error needs the output link [joint, joint]", "output")

    # -- the protocol ---------------------------------------------------------------------
    def inputs(self) -> np.ndarray:
        u = self._cfg.linkage.driver.values()
        if self._objective_name in ("path_error_timed", "function_error"):
            # the targets' driver values join the grid, in the driver's direction
            extra = np.array([row[0] for row in self._cfg.targets])
            u = np.unique(np.concatenate([u, extra]))
            if self._cfg.linkage.driver.values()[-1] < self._cfg.linkage.driver.values()[0]:
                u = u[::-1]
        return u

    def input_labels(self) -> list[str]:
        unit = "deg" if self.structure.driver_kind == "crank" else self._cfg.length_unit
        name = "theta" if self.structure.driver_kind == "crank" else "s"
        return [f"{name}={x:.4g}{unit}" for x in self.inputs()]

    def ground_positions(self, p: np.ndarray) -> dict[str, np.ndarray]:
        s, out = self.structure, {}
        for jn in s.order:
            j = s.joints[jn]
            if j.kind != "ground":
                continue
            if "xy" in j.data:
                out[jn] = np.stack([e(p, s.index) for e in j.data["xy"]], axis=-1)
            else:
                ang = j.data["angle"](p, s.index) * DEG
                out[jn] = out[j.data["from"]] + j.data["length"](p, s.index)[:, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
        return out

    def _slider_line(self, j: Joint, p, ground):
        s = self.structure
        origin = ground[j.data["through"]] if "through" in j.data else np.stack([e(p, s.index) for e in j.data["xy"]], -1)
        ang = j.data["angle"](p, s.index) * DEG
        return origin, np.stack([np.cos(ang), np.sin(ang)], -1)

    def positions(self, p: np.ndarray, u: np.ndarray, v: np.ndarray, derivatives: bool = True):
        """Joint positions (n, 2) and, with ``derivatives``, ∂P/∂v (n, 2, m) and ∂P/∂u (n, 2).

        The last call's result is kept: a Newton step asks for h and J_v at the same v.
        """
        last = getattr(self, "_last", None)
        if last is not None and last[0] is p and last[1] is u and last[2] is v and (last[4] or not derivatives):
            return last[3]
        out = self._positions(p, u, v, derivatives)
        self._last = (p, u, v, out, derivatives)
        return out

    def _positions(self, p, u, v, derivatives):
        s = self.structure
        n, m = v.shape
        u = u[:, 0]
        ground = self.ground_positions(p)
        pos, dv, du = {}, {}, {}
        zero_v, zero_u = np.zeros((n, 2, m)), np.zeros((n, 2))
        for jn in s.order:
            j = s.joints[jn]
            if j.kind == "ground":
                pos[jn], dv[jn], du[jn] = ground[jn], zero_v, zero_u
            elif j.kind == "crank":
                r = j.data["length"](p, s.index)[:, None]
                ang = (u + j.data["phase"](p, s.index)) * DEG
                e = np.stack([np.cos(ang), np.sin(ang)], -1)
                pos[jn], dv[jn], du[jn] = pos[j.data["pivot"]] + r * e, zero_v, r * _perp(e) * DEG
            elif j.kind == "revolute":
                pos[jn] = v[:, j.slot:j.slot + 2]
                if derivatives:
                    d = np.zeros((n, 2, m))
                    d[:, 0, j.slot] = d[:, 1, j.slot + 1] = 1.0
                    dv[jn], du[jn] = d, zero_u
            elif j.kind == "slider":
                origin, e = self._slider_line(j, p, ground)
                t = u if j.driven else v[:, j.slot]
                pos[jn] = origin + t[:, None] * e
                if derivatives:
                    d = np.zeros((n, 2, m))
                    if j.driven:
                        dv[jn], du[jn] = d, e
                    else:
                        d[:, :, j.slot] = e
                        dv[jn], du[jn] = d, zero_u
            else:  # a point rigid with the link a → b
                a, b = j.data["on"]
                w = pos[b] - pos[a]
                rho = np.linalg.norm(w, axis=-1)[:, None]
                e = w / rho
                al, le = self._frame_offsets(j, p)
                pos[jn] = pos[a] + al * e + le * _perp(e)
                if derivatives:
                    # ∂e/∂w = (I − e eᵀ)/ρ; P = a + M e with M = [[al, −le], [le, al]]
                    mm = np.stack([np.concatenate([al, -le], 1), np.concatenate([le, al], 1)], 1)  # (n, 2, 2)
                    de = (np.eye(2) - e[:, :, None] * e[:, None, :]) / rho[:, :, None]
                    k = mm @ de  # ∂P/∂w
                    dv[jn] = dv[a] + k @ (dv[b] - dv[a])
                    du[jn] = du[a] + (k @ (du[b] - du[a])[:, :, None])[:, :, 0]
        return pos, dv, du

    def _frame_offsets(self, j: Joint, p):
        """(along, left) of a point in its link's frame, (n, 1) each."""
        s = self.structure
        if "distance" in j.data:
            r, ang = j.data["distance"](p, s.index)[:, None], j.data["angle"](p, s.index)[:, None] * DEG
            return r * np.cos(ang), r * np.sin(ang)
        return j.data["along"](p, s.index)[:, None], j.data["left"](p, s.index)[:, None]

    def _links(self, p, pos):
        s = self.structure
        for a, b, length, ln in s.links:
            yield a, b, length(p, s.index), pos[a] - pos[b]

    def residual(self, p, u, v):
        pos, _, _ = self.positions(p, u, v)  # with derivatives: J_v at the same v comes next
        return np.stack([(np.einsum("ij,ij->i", d, d) - L * L) / (2 * L) for _, _, L, d in self._links(p, pos)], axis=1)

    def jacobian_v(self, p, u, v):
        pos, dv, _ = self.positions(p, u, v)
        rows = [np.einsum("ni,nij->nj", d / L[:, None], dv[a] - dv[b]) for a, b, L, d in self._links(p, pos)]
        return np.stack(rows, axis=1)

    def jacobian_u(self, p, u, v):
        pos, _, du = self.positions(p, u, v)
        rows = [np.einsum("ni,ni->n", d / L[:, None], du[a] - du[b]) for a, b, L, d in self._links(p, pos)]
        return np.stack(rows, axis=1)[:, :, None]

    def residual_scale(self, p):
        s = self.structure
        lengths = np.stack([np.abs(L(p, s.index)) for _, _, L, _ in s.links], axis=1)
        return np.maximum(np.mean(lengths, axis=1), np.finfo(float).tiny)

    def initial_guess(self, p):
        """The closed-form configuration at the first driver value, on the sides the description names.

        Each revolute joint is the intersection of the circles about its two partner
        joints, on the side ``side`` of the line from the first to the second; each
        slider the intersection of its line with a circle, ``ahead`` or ``behind``.
        NaN where a circle pair does not meet: the continuation then reports the
        failure at the first configuration.
        """
        s = self.structure
        n = p.shape[0]
        u0 = np.full((n, 1), self.u[0, 0])
        v = np.full((n, s.m), np.nan)
        ground = self.ground_positions(p)
        pos: dict[str, np.ndarray] = {}
        with np.errstate(invalid="ignore", divide="ignore"):
            for jn in s.order:
                j = s.joints[jn]
                if j.kind == "revolute":
                    (a, la, _), (b, lb, _) = j.partners
                    pos[jn] = circle_intersection(pos[a], la(p, s.index), pos[b], lb(p, s.index), j.data["sign"])
                    v[:, j.slot:j.slot + 2] = pos[jn]
                elif j.kind == "slider" and not j.driven:
                    origin, e = self._slider_line(j, p, ground)
                    (a, la, _), = j.partners
                    t = line_circle(origin, e, pos[a], la(p, s.index), 1.0 if j.data["side"] == "ahead" else -1.0)
                    v[:, j.slot] = t
                    pos[jn] = origin + t[:, None] * e
                else:
                    filled = np.where(np.isfinite(v), v, 0.0)
                    pos[jn] = self.positions(p, u0, filled, derivatives=False)[0][jn] if j.kind != "ground" else ground[jn]
        return v

    def solve(self, p: np.ndarray) -> Closure:
        """The compiled continuation (default) or the protocol's numpy one (``kernel: numpy``).

        Both take the same steps (Newton–Raphson on h/scale, predictor eq. 8, from the
        same closed-form start); tests hold them equal.
        """
        if self._cfg.kernel == "numpy":
            return super().solve(p)
        from .planar_kernel import continuation

        tables = self._tables()
        n = p.shape[0]
        nj = len(tables["names"])
        xy, dirs, pt = np.zeros((n, nj, 2)), np.zeros((n, nj, 2)), np.zeros((n, nj, 2))
        crank_r, crank_phase = np.zeros(n), np.zeros(n)
        s = self.structure
        with np.errstate(all="ignore"):
            ground = self.ground_positions(p)
            for jn, i in tables["index"].items():
                j = s.joints[jn]
                if j.kind == "ground":
                    xy[:, i] = ground[jn]
                elif j.kind == "slider":
                    xy[:, i], dirs[:, i] = self._slider_line(j, p, ground)
                elif j.kind == "point":
                    al, le = self._frame_offsets(j, p)
                    pt[:, i, 0], pt[:, i, 1] = al[:, 0], le[:, 0]
                elif j.kind == "crank":
                    crank_r, crank_phase = j.data["length"](p, s.index), j.data["phase"](p, s.index)
            lengths = np.stack([L(p, s.index) for _, _, L, _ in s.links], axis=1)
            scale = np.asarray(self.residual_scale(p), dtype=float)
            v0 = self.initial_guess(p)
        v, jv, ju, converged, iterations = continuation(
            tables["kind"], tables["ref_a"], tables["ref_b"], tables["slot"], tables["driven"], tables["order"],
            tables["link_a"], tables["link_b"], xy, dirs, pt, np.ascontiguousarray(crank_r, dtype=float),
            np.ascontiguousarray(crank_phase, dtype=float), np.ascontiguousarray(lengths), scale,
            np.ascontiguousarray(v0), np.ascontiguousarray(self.u[:, 0]), int(self.settings.iter_max),
            float(self.settings.nr_tol))
        return Closure(self.u, v, jv, ju, converged, iterations)

    def _tables(self) -> dict[str, Any]:
        """The description as the integer tables of the compiled kernel."""
        if getattr(self, "_tables_cache", None) is None:
            from . import planar_kernel as pk

            s = self.structure
            names = list(s.joints)
            index = {jn: i for i, jn in enumerate(names)}
            codes = {"ground": pk.GROUND, "crank": pk.CRANK, "revolute": pk.REVOLUTE, "slider": pk.SLIDER,
                     "point": pk.POINT}
            ref_a, ref_b = np.zeros(len(names), np.int64), np.zeros(len(names), np.int64)
            for jn, j in s.joints.items():
                if j.kind == "crank":
                    ref_a[index[jn]] = index[j.data["pivot"]]
                elif j.kind == "point":
                    ref_a[index[jn]], ref_b[index[jn]] = index[j.data["on"][0]], index[j.data["on"][1]]
            self._tables_cache = {
                "names": names, "index": index,
                "kind": np.array([codes[s.joints[jn].kind] for jn in names], np.int64),
                "ref_a": ref_a, "ref_b": ref_b,
                "slot": np.array([s.joints[jn].slot for jn in names], np.int64),
                "driven": np.array([s.joints[jn].driven for jn in names], np.bool_),
                "order": np.array([index[jn] for jn in s.order], np.int64),
                "link_a": np.array([index[a] for a, _, _, _ in s.links], np.int64),
                "link_b": np.array([index[b] for _, b, _, _ in s.links], np.int64),
            }
        return self._tables_cache

    # -- design constraints and per-configuration checks ----------------------------------
    def constraints(self, p):
        s, cfg = self.structure, self._cfg
        cols = [-L(p, s.index) for _, _, L, _ in s.links]
        cranks = [j for j in s.joints.values() if j.kind == "crank"]
        cols += [-j.data["length"](p, s.index) for j in cranks]
        if cfg.grashof:
            sides = np.stack(self.loop_lengths(p, cfg.grashof), axis=1)  # crank, coupler, rocker, ground
            srt = np.sort(sides, axis=1)
            scale = np.maximum(srt[:, -1], np.finfo(float).tiny)
            cols.append((srt[:, 0] + srt[:, 3] - srt[:, 1] - srt[:, 2]) / scale)  # s + l ≤ p + q
            cols.append((sides[:, 0] - srt[:, 0]) / scale)  # the crank (first side) is the shortest
        if cfg.max_length_ratio:
            lengths = np.abs(np.stack([L(p, s.index) for _, _, L, _ in s.links]
                                      + [j.data["length"](p, s.index) for j in cranks], axis=1))
            cols.append(lengths.max(axis=1) - cfg.max_length_ratio * lengths.min(axis=1))
        return np.stack(cols, axis=1)

    def loop_lengths(self, p, loop):
        """Side lengths of the closed loop of joints (from links, cranks or ground distances)."""
        s = self.structure
        ground = self.ground_positions(p)
        out = []
        for a, b in zip(loop, loop[1:] + loop[:1]):
            ja, jb = s.joints[a], s.joints[b]
            length = None
            for x, y, L, _ in s.links:
                if {x, y} == {a, b}:
                    length = L(p, s.index)
            if length is None and ja.kind == "ground" and jb.kind == "ground":
                length = np.linalg.norm(ground[a] - ground[b], axis=-1)
            for c, o in ((ja, b), (jb, a)):
                if length is None and c.kind == "crank" and c.data["pivot"] == o:
                    length = c.data["length"](p, s.index)
            if length is None:
                raise MechanismOptionError(f"option 'grashof': {a} and {b} are not joined by a link, a crank or the "
                                           "ground", "grashof")
            out.append(np.abs(length))
        return out

    def checks(self, p, closure: Closure):
        if self._cfg.min_transmission_deg is None:
            return []
        mu = self.transmission_angles(p, closure)  # (n, K, J) deg
        worst = np.min(np.minimum(mu, 180.0 - mu), axis=2)
        return [("transmission_below_min", worst >= self._cfg.min_transmission_deg)]

    # -- what the objectives read ---------------------------------------------------------
    def trajectories(self, p: np.ndarray, closure: Closure) -> dict[str, np.ndarray]:
        """Every joint's position over the motion: name → (n, K, 2)."""
        n, kk, m = closure.v.shape
        pr = np.repeat(p, kk, axis=0)
        ur = np.tile(closure.u, (n, 1))
        with np.errstate(invalid="ignore"):
            pos = self.positions(pr, ur, closure.v.reshape(n * kk, m), derivatives=False)[0]
        return {k: x.reshape(n, kk, 2) for k, x in pos.items()}

    def transmission_angles(self, p, closure: Closure) -> np.ndarray:
        """(n, K, J) the angle at each watched joint between its two links, in degrees (0…180)."""
        s = self.structure
        tr = self.trajectories(p, closure)
        watched = self._cfg.transmission or [j.name for j in s.joints.values() if j.kind == "revolute"]
        out = []
        for jn in watched:
            (a, _, _), (b, _, _) = s.joints[jn].partners
            d1, d2 = tr[a] - tr[jn], tr[b] - tr[jn]
            cos = np.einsum("nki,nki->nk", d1, d2) / (np.linalg.norm(d1, axis=-1) * np.linalg.norm(d2, axis=-1))
            out.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        return np.stack(out, axis=2)

    def objective_value(self, name, p, closure: Closure):
        cfg = self._cfg
        if name == "transmission":
            return np.max(np.abs(90.0 - self.transmission_angles(p, closure)), axis=(1, 2))
        tr = self.trajectories(p, closure)
        if name == "function_error":
            a, b = cfg.output
            w = tr[b] - tr[a]
            psi = np.degrees(np.arctan2(w[..., 1], w[..., 0]))  # (n, K)
            idx = self._target_indices()
            want = np.array([row[1] for row in cfg.targets])
            return np.sum(wrap_deg(psi[:, idx] - want) ** 2, axis=1)
        path = tr[cfg.follow]
        if name == "path_error":
            targets = np.array([row[-2:] for row in cfg.targets])
            return path_error_free(path, targets)
        if name == "path_error_timed":
            targets = np.array([row[1:] for row in cfg.targets])
            return np.sum(np.sum((path[:, self._target_indices()] - targets) ** 2, axis=-1), axis=1)
        if name == "stride":
            return stride(path, cfg.stride_fraction)
        raise KeyError(name)  # pragma: no cover - the objective was checked at construction

    def _target_indices(self) -> np.ndarray:
        u = self.u[:, 0]
        return np.array([int(np.argmin(np.abs(u - row[0]))) for row in self._cfg.targets])

    def resolved_options(self):
        out = dict(self.options)  # targets inline: the run folder does not depend on the CSV file
        out["linkage"] = self._cfg.linkage.model_dump(by_alias=True, exclude_defaults=True)
        return out

    # -- pictures ---------------------------------------------------------------------
    def draw(self, fig, designs, titles, positions: int = 4, **_):
        """The linkage at a few driver values with its followed path and the targets, one panel per design."""
        from .planar_draw import draw_designs

        draw_designs(self, fig, designs, titles, positions)

    def animate(self, design, out, **kwargs):
        """A GIF of one design's motion over the driver's range."""
        from .planar_draw import animate

        return animate(self, design, out, **kwargs)


def circle_intersection(pa, ra, pb, rb, sign):
    """The point at distance ra from pa and rb from pb, left (sign +1) or right (−1) of pa → pb: (n, 2)."""
    w = pb - pa
    d = np.linalg.norm(w, axis=-1)
    e = w / d[:, None]
    x = (d * d + ra * ra - rb * rb) / (2 * d)
    h = np.sqrt(ra * ra - x * x)  # NaN where the circles do not meet
    return pa + x[:, None] * e + (sign * h)[:, None] * _perp(e)


def line_circle(origin, e, centre, r, sign):
    """t with |origin + t e − centre| = r: the root ahead (sign +1) or behind (−1) of the foot of the perpendicular."""
    c = centre - origin
    t0 = np.einsum("ni,ni->n", c, e)
    q = np.einsum("ni,ni->n", c, c) - t0 * t0
    return t0 + sign * np.sqrt(r * r - q)


def wrap_deg(a):
    return (a + 180.0) % 360.0 - 180.0


def path_error_free(path: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Σ over targets of the squared distance to the nearest point of the polyline path (n, K, 2): (n,)."""
    ax, ay = path[:, :-1, 0][:, None], path[:, :-1, 1][:, None]  # segment starts (n, 1, K−1)
    abx, aby = np.diff(path[..., 0], axis=1)[:, None], np.diff(path[..., 1], axis=1)[:, None]
    apx = targets[None, :, 0, None] - ax  # (n, T, K−1)
    apy = targets[None, :, 1, None] - ay
    den = abx * abx + aby * aby
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip((apx * abx + apy * aby) / den, 0.0, 1.0)  # the nearest point's place on each segment
    t = np.where(np.isfinite(t), t, 0.0)  # a segment of length 0: its start
    dx, dy = apx - t * abx, apy - t * aby
    return np.sum(np.min(dx * dx + dy * dy, axis=2), axis=1)


def stride(path: np.ndarray, fraction: float) -> np.ndarray:
    """Range of x over the configurations where y ≤ y_min + fraction·(y_max − y_min): (n,)."""
    y = path[..., 1]
    lo, hi = y.min(axis=1, keepdims=True), y.max(axis=1, keepdims=True)
    low = y <= lo + fraction * (hi - lo)
    x = path[..., 0]
    return np.max(np.where(low, x, -np.inf), axis=1) - np.min(np.where(low, x, np.inf), axis=1)
