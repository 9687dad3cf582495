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
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

from ..engine.mechanism import EngineMechanism
from . import planar_kernel as pk
from . import planar_kinematics as kin
from .base import Capabilities, MechanismOptionError, MechanismOptions, MechanismResult, Objective, Parameter, Threshold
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
        "compiled", description="compiled (the engine, penalopt.engine) or numpy (the generic loop-closure protocol)")
    _structure: Any = PrivateAttr(None)

    @property
    def structure(self) -> "Structure":
        """The description compiled (compile_linkage), carried with these options."""
        if self._structure is None:
            self._structure = structure_of(self)
        return self._structure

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


# -- the structure: the description checked and put in placement order ------------------------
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


J = "linkage.joints"


class _Reader:
    """Numbers and joint names of a description, read with the option path of each for errors;
    the parameters in order of first use, each a length or an angle."""

    def __init__(self, cfg: PlanarOptions):
        self.unit = cfg.length_unit
        self.names = list(cfg.linkage.joints)
        self.params: dict[str, str] = {}  # name → unit

    def num(self, value: Number, where: str, kind: str) -> Expr:
        e = parse_number(value, where)
        u = self.unit if kind == "length" else "deg"
        for name in e.terms:
            if self.params.setdefault(name, u) != u:
                raise MechanismOptionError(f"option {where!r}: parameter {name!r} is used both as a length and as "
                                           "an angle", where)
        return e

    def known(self, name: str, where: str) -> str:
        if name not in self.names:
            raise MechanismOptionError(f"option {where!r}: no joint named {name!r}; joints: {', '.join(self.names)}", where)
        return name

    def parameters(self) -> list[Parameter]:
        return [Parameter(n, u, "length" if u == self.unit else "angle") for n, u in self.params.items()]


def _joint(jn: str, js: JointSpec, rd: _Reader) -> Joint:
    """One joint of the description, its numbers parsed (nothing placed yet)."""
    w = f"{J}.{jn}"
    if js.ground is not None:
        g = js.ground
        if isinstance(g, GroundFrom):
            return Joint(jn, "ground", data={"from": rd.known(g.from_, f"{w}.ground.from"),
                                             "length": rd.num(g.length, f"{w}.ground.length", "length"),
                                             "angle": rd.num(g.angle_deg, f"{w}.ground.angle_deg", "angle")})
        return Joint(jn, "ground", data={"xy": (rd.num(g[0], f"{w}.ground", "length"), rd.num(g[1], f"{w}.ground", "length"))})
    if js.crank is not None:
        return Joint(jn, "crank", data={"pivot": rd.known(js.crank.pivot, f"{w}.crank.pivot"),
                                        "length": rd.num(js.crank.length, f"{w}.crank.length", "length"),
                                        "phase": rd.num(js.crank.phase_deg, f"{w}.crank.phase_deg", "angle")})
    if js.slider is not None:
        return _slider(jn, js, rd)
    if js.link is not None:
        return _point(jn, js, rd)
    if js.side in ("ahead", "behind"):
        raise MechanismOptionError(f"option '{w}.side': a revolute joint is left or right of its two links' "
                                   "joints", f"{w}.side")
    for o in js.of or ():
        rd.known(o, f"{w}.of")
    return Joint(jn, "revolute", data={"side": js.side or "left", "of": js.of})


def _slider(jn: str, js: JointSpec, rd: _Reader) -> Joint:
    w = f"{J}.{jn}"
    through = js.slider.through
    data = {"angle": rd.num(js.slider.angle_deg, f"{w}.slider.angle_deg", "angle"), "side": js.side or "ahead"}
    if isinstance(through, str):
        data["through"] = rd.known(through, f"{w}.slider.through")
    else:
        data["xy"] = (rd.num(through[0], f"{w}.slider.through", "length"), rd.num(through[1], f"{w}.slider.through", "length"))
    if js.side in ("left", "right"):
        raise MechanismOptionError(f"option '{w}.side': a slider is ahead or behind along its line", f"{w}.side")
    return Joint(jn, "slider", data=data)


def _point(jn: str, js: JointSpec, rd: _Reader) -> Joint:
    w = f"{J}.{jn}"
    data = {"on": (rd.known(js.link[0], f"{w}.link"), rd.known(js.link[1], f"{w}.link"))}
    if (js.distance is None) != (js.angle_deg is None):
        raise MechanismOptionError(f"option '{w}': a polar point needs both distance and angle_deg", w)
    if js.distance is not None:
        data.update(distance=rd.num(js.distance, f"{w}.distance", "length"),
                    angle=rd.num(js.angle_deg, f"{w}.angle_deg", "angle"))
    else:
        data.update(along=rd.num(js.along, f"{w}.along", "length"), left=rd.num(js.left, f"{w}.left", "length"))
    return Joint(jn, "point", data=data)


def _links(lk: LinkageSpec, rd: _Reader) -> list[tuple[str, str, Expr, str]]:
    links = []
    for ln, (a, b, length) in lk.links.items():
        w = f"linkage.links.{ln}"
        rd.known(a, w)
        rd.known(b, w)
        if a == b:
            raise MechanismOptionError(f"option {w!r}: a link joins two different joints", w)
        links.append((a, b, rd.num(length, w, "length"), ln))
    return links


def _driver(lk: LinkageSpec, joints: dict[str, Joint], rd: _Reader) -> str:
    """Mark the driven joint; its kind (crank or slider) must match the driver's values."""
    d = lk.driver
    dj = joints[rd.known(d.joint, "linkage.driver.joint")]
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
    return kind


def _needs(j: Joint) -> int:
    return 2 if j.kind == "revolute" else 1


def _ready(j: Joint, links, done: set[str], used: set[str]) -> bool:
    """Whether j can be placed from the joints in ``done`` (a dyad's two links, a slider's one)."""
    if j.kind == "ground":
        return "from" not in j.data or j.data["from"] in done
    if j.kind == "crank":
        return j.data["pivot"] in done
    if j.kind == "point":
        return all(o in done for o in j.data["on"])
    if j.kind == "slider" and "through" in j.data and j.data["through"] not in done:
        return False
    return j.driven or len(_partners(j.name, links, done, used)) >= _needs(j)


def _check_anchor(j: Joint, joints: dict[str, Joint]) -> None:
    """Ground joints placed from a ground joint; cranks and slider lines about one."""
    for key, kind, what in (("from", "ground", "ground.from"), ("pivot", "crank", "crank.pivot"),
                            ("through", "slider", "slider.through")):
        if j.kind == kind and key in j.data and joints[j.data[key]].kind != "ground":
            why = {"from": f"{j.data[key]!r} is not a ground joint", "pivot": "a crank turns about a ground joint",
                   "through": "a slider's line passes through a ground joint"}[key]
            raise MechanismOptionError(f"option '{J}.{j.name}.{what}': {why}", f"{J}.{j.name}.{what}")


def _hang(j: Joint, links, done: set[str], used: set[str], slot: int) -> int:
    """Give a revolute joint or an undriven slider its links to placed joints and its slots in v;
    the next free slot."""
    chosen = _partners(j.name, links, done, used)[:_needs(j)]
    j.partners = list(chosen)
    used.update(ln for _, _, ln in chosen)
    if j.kind == "revolute":
        of, pair = j.data["of"], (chosen[0][0], chosen[1][0])
        if of is not None and set(of) != set(pair):
            raise MechanismOptionError(f"option '{J}.{j.name}.of': {j.name} is placed by its links to "
                                       f"{pair[0]} and {pair[1]}; name those two", f"{J}.{j.name}.of")
        j.data["sign"] = (1.0 if j.data["side"] == "left" else -1.0) * (1.0 if of is None or tuple(of) == pair else -1.0)
    j.slot = slot
    return slot + _needs(j)


def _stuck(jn: str, joints: dict[str, Joint], links, done: set[str], pending: list[str]) -> MechanismOptionError:
    j = joints[jn]
    have = len(_partners(jn, links, done | set(pending), set()))
    if j.kind in ("revolute", "slider") and have < _needs(j):
        why = f"it is held by {have} link(s); a {j.kind} needs {_needs(j)} (under-constrained)"
    else:
        why = ("it cannot be placed dyad by dyad from the ground and the driver (each revolute joint needs "
               "two links to joints placed before it, a slider one)")
    return MechanismOptionError(f"option '{J}.{jn}': {why}", f"{J}.{jn}")


def _place(joints: dict[str, Joint], links) -> tuple[list[str], int]:
    """Placement order, dyad by dyad from the ground and the driver, and the size m of v."""
    placed: list[str] = []
    done: set[str] = set()
    used: set[str] = set()
    pending = list(joints)
    slot = 0
    while pending:
        progress = False
        for jn in list(pending):
            j = joints[jn]
            if not _ready(j, links, done, used):
                continue
            _check_anchor(j, joints)
            if j.kind in ("revolute", "slider") and not j.driven:
                slot = _hang(j, links, done, used, slot)
            placed.append(jn)
            done.add(jn)
            pending.remove(jn)
            progress = True
        if not progress:
            raise _stuck(pending[0], joints, links, done, pending)
    unused = [ln for _, _, _, ln in links if ln not in used]
    if unused:
        raise MechanismOptionError(f"option 'linkage.links.{unused[0]}': this link closes no joint's position: the "
                                   "linkage is over-constrained (it would not move)", f"linkage.links.{unused[0]}")
    if slot == 0:
        raise MechanismOptionError("option 'linkage.links': no joint moves but the driver: nothing to close", "linkage.links")
    return placed, slot


def _check_options(cfg: PlanarOptions, joints: dict[str, Joint], rd: _Reader) -> None:
    """The options that name joints name joints of the description (transmission: revolute ones)."""
    if cfg.follow is not None:
        rd.known(cfg.follow, "follow")
    for opt in ("output", "grashof"):
        for value in getattr(cfg, opt) or ():
            rd.known(value, opt)
    for value in cfg.transmission or ():
        rd.known(value, "transmission")
        if joints[value].kind != "revolute":
            raise MechanismOptionError(f"option 'transmission': {value!r} is not a revolute joint placed by two links",
                                       "transmission")


def compile_linkage(cfg: PlanarOptions) -> Structure:
    """Description → structure: every joint and link read, the driver checked, the joints put in
    placement order (MechanismOptionError naming the field at fault)."""
    rd = _Reader(cfg)
    joints = {jn: _joint(jn, js, rd) for jn, js in cfg.linkage.joints.items()}
    links = _links(cfg.linkage, rd)
    kind = _driver(cfg.linkage, joints, rd)
    placed, m = _place(joints, links)
    _check_options(cfg, joints, rd)
    parameters = rd.parameters()
    return Structure(joints, placed, links, m, cfg.linkage.driver.joint, kind, parameters,
                     {p.name: i for i, p in enumerate(parameters)})


# the fields compile_linkage reads, and the structures compiled in this process by their value:
# a study validates its options more than once (the study file's check, each mechanism built
# from it), and each validation finds the structure compiled by the first
_STRUCTURE_FIELDS = {"linkage", "length_unit", "follow", "output", "grashof", "transmission"}
_STRUCTURES: dict[str, Structure] = {}


def structure_of(cfg: PlanarOptions) -> Structure:
    """compile_linkage(cfg), once per description in a process (the structure is read-only)."""
    key = cfg.model_dump_json(include=_STRUCTURE_FIELDS, by_alias=True)
    got = _STRUCTURES.get(key)
    if got is None:
        got = compile_linkage(cfg)
        if len(_STRUCTURES) >= 64:
            _STRUCTURES.pop(next(iter(_STRUCTURES)))
        _STRUCTURES[key] = got
    return got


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

# -- the mechanism ----------------------------------------------------------------------------
class PlanarLinkage(LoopMechanism):
    name = "planar"
    # on the engine (PlanarEngine, planar_kernel.py); mechanism.options.kernel: numpy runs this
    # class's own loop-closure protocol, the reference path
    runs = "compiled"
    protocol = "engine"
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
    def validate_options(cls, options) -> PlanarOptions:
        """The typed options with the linkage compiled (a MechanismOptionError naming the field at
        fault); options validated already are taken as they are, with their structure."""
        if isinstance(options, PlanarOptions):
            return options
        cfg = super().validate_options(options)
        _ = cfg.structure
        return cfg

    @classmethod
    def parameters_for(cls, config: PlanarOptions) -> tuple[Parameter, ...]:
        return tuple(config.structure.parameters)

    def __init__(self, objective, settings, options=None):
        cfg = type(self).validate_options(options)
        self.structure = cfg.structure
        self.n_dependent = self.structure.m
        self._objective_name = objective
        self._cfg = cfg
        self._check_objective_options(objective, cfg)
        super().__init__(objective, settings, cfg)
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
        self.engine = PlanarEngine(self) if cfg.kernel == "compiled" else None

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

    # -- the protocol (numpy: the reference path; the kinematics in planar_kinematics) ----------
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

    def residual(self, p, u, v):
        return kin.residual(self.structure, p, u[:, 0], v)

    def jacobian_v(self, p, u, v):
        return kin.jacobian_v(self.structure, p, u[:, 0], v)

    def jacobian_u(self, p, u, v):
        return kin.jacobian_u(self.structure, p, u[:, 0], v)

    def residual_scale(self, p):
        return kin.residual_scale(self.structure, p)

    def initial_guess(self, p):
        return kin.initial_guess(self.structure, p, self.u[0, 0])

    def solve(self, p: np.ndarray) -> Closure:
        """The continuation over the driver's range: the engine's (default) or the protocol's."""
        return super().solve(p) if self.engine is None else self.engine.closure(p)

    def evaluate(self, designs: np.ndarray, need_value: bool = True) -> MechanismResult:
        """The engine (default) or the protocol's numpy path (``kernel: numpy``).

        Both take the same steps (Newton–Raphson on h/scale, predictor eq. 8, from the same
        closed-form start, the same tests); tests hold them equal. The engine's margin is not
        passed on: the border search bisects on both paths, as the studies were pinned with.
        """
        if self.engine is None:
            return super().evaluate(designs, need_value)
        res = self.engine.evaluate(designs, need_value)
        res.margin[:] = np.nan
        res.fail_index[:] = -1
        return res

    # -- design constraints and per-configuration checks ----------------------------------
    def constraints(self, p):
        s, cfg = self.structure, self._cfg
        cols = [-L(p, s.index) for _, _, L, _ in s.links]
        cranks = [j for j in s.joints.values() if j.kind == "crank"]
        cols += [-j.data["length"](p, s.index) for j in cranks]
        if cfg.grashof:
            sides = np.stack(kin.loop_lengths(s, p, cfg.grashof), axis=1)  # crank, coupler, rocker, ground
            srt = np.sort(sides, axis=1)
            scale = np.maximum(srt[:, -1], np.finfo(float).tiny)
            cols.append((srt[:, 0] + srt[:, 3] - srt[:, 1] - srt[:, 2]) / scale)  # s + l ≤ p + q
            cols.append((sides[:, 0] - srt[:, 0]) / scale)  # the crank (first side) is the shortest
        if cfg.max_length_ratio:
            lengths = np.abs(np.stack([L(p, s.index) for _, _, L, _ in s.links]
                                      + [j.data["length"](p, s.index) for j in cranks], axis=1))
            cols.append(lengths.max(axis=1) - cfg.max_length_ratio * lengths.min(axis=1))
        return np.stack(cols, axis=1)

    def checks(self, p, closure: Closure):
        if self._cfg.min_transmission_deg is None:
            return []
        mu = self.transmission_angles(p, closure.v)  # (n, K, J) deg
        worst = np.min(np.minimum(mu, 180.0 - mu), axis=2)
        return [("transmission_below_min", worst >= self._cfg.min_transmission_deg)]

    # -- what the objectives read ---------------------------------------------------------
    def trajectories(self, p: np.ndarray, closure: Closure) -> dict[str, np.ndarray]:
        """Every joint's position over the motion: name → (n, K, 2)."""
        return kin.trajectories(self.structure, p, closure.u[:, 0], closure.v)

    def transmission_angles(self, p, v: np.ndarray) -> np.ndarray:
        """(n, K, J) the angle at each watched joint between its two links, in degrees (0…180),
        from the solved coordinates v (n, K, m)."""
        s = self.structure
        tr = kin.trajectories(s, p, self.u[:, 0], v)
        watched = self._cfg.transmission or [j.name for j in s.joints.values() if j.kind == "revolute"]
        out = []
        for jn in watched:
            (a, _, _), (b, _, _) = s.joints[jn].partners
            d1, d2 = tr[a] - tr[jn], tr[b] - tr[jn]
            cos = np.einsum("nki,nki->nk", d1, d2) / (np.linalg.norm(d1, axis=-1) * np.linalg.norm(d2, axis=-1))
            out.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        return np.stack(out, axis=2)

    def objective_value(self, name, p, closure: Closure):
        return self.path_objective(name, p, closure.v)

    def path_objective(self, name: str, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The objective (n,) from the solved coordinates v (n, K, m) over the whole motion."""
        cfg = self._cfg
        if name == "transmission":
            return np.max(np.abs(90.0 - self.transmission_angles(p, v)), axis=(1, 2))
        tr = kin.trajectories(self.structure, p, self.u[:, 0], v)
        if name == "function_error":
            a, b = cfg.output
            w = tr[b] - tr[a]
            psi = np.degrees(np.arctan2(w[..., 1], w[..., 0]))  # (n, K)
            want = np.array([row[1] for row in cfg.targets])
            return np.sum(wrap_deg(psi[:, self._target_indices()] - want) ** 2, axis=1)
        path = tr[cfg.follow]
        if name == "path_error":
            return path_error_free(path, np.array([row[-2:] for row in cfg.targets]))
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


class PlanarEngine(EngineMechanism):
    """A linkage's loops closed by the compiled engine: planar_kernel's functions, the linkage's
    structure in their constants c. Built by PlanarLinkage for ``kernel: compiled``; it has no
    name of its own, so that the registry's "planar" is PlanarLinkage alone."""

    parameters = ()
    objectives = PlanarLinkage.objectives
    det_threshold = PlanarLinkage.det_threshold
    reasons = PlanarLinkage.reasons
    Options = PlanarOptions
    initial_guess, residual = staticmethod(pk.initial_guess), staticmethod(pk.residual)
    jac_v, jac_u, residual_scale = staticmethod(pk.jac_v), staticmethod(pk.jac_u), staticmethod(pk.residual_scale)
    checks, constraints, prepare = staticmethod(pk.checks), staticmethod(pk.constraints), staticmethod(pk.prepare)
    quantities, values, jacobians = staticmethod(pk.quantities), staticmethod(pk.values), staticmethod(pk.jacobians)

    def __init__(self, linkage: PlanarLinkage):
        self.linkage = linkage
        cfg = linkage.config
        self.n_dependent = linkage.n_dependent
        self.check_codes = ("transmission_below_min",) if cfg.min_transmission_deg is not None else ()
        self.constraint_names = linkage.constraint_names
        self.input_name, self.input_unit = linkage.input_name, linkage.input_unit
        super().__init__(linkage.objective.name, linkage.settings, cfg)
        self.prepared_size = pk.prepared_size(self.c)

    @classmethod
    def parameters_for(cls, config: PlanarOptions) -> tuple[Parameter, ...]:
        return tuple(config.structure.parameters)

    def inputs(self) -> np.ndarray:
        return self.linkage.u[:, 0]

    def input_labels(self) -> list[str]:
        return list(self.linkage.labels)

    def constants(self) -> np.ndarray:
        return pk.constants(self.linkage.structure, self.linkage.config)

    def closure(self, p: np.ndarray) -> Closure:
        """The engine's continuation as the protocol's Closure (J_v, J_u computed in numpy at its
        solution), for pictures and tests; designs that break a design constraint do not move."""
        r = self.run(p, need_value=False)
        n, kk, m = r["v"].shape
        at = np.empty(kk, dtype=np.int64)
        at[self.order] = np.arange(kk)  # each configuration's place in the tree order
        upto = np.where(r["code"] == 3, at[np.maximum(r["where"], 0)], np.where(self.closed(r), kk, 0))
        converged = at[None, :] < upto[:, None]
        s, pr, ur, vr = self.linkage.structure, np.repeat(p, kk, axis=0), np.tile(self.u[:, 0], n), r["v"].reshape(n * kk, m)
        with np.errstate(all="ignore"):
            jv, ju = kin.jacobian_v(s, pr, ur, vr).reshape(n, kk, m, m), kin.jacobian_u(s, pr, ur, vr).reshape(n, kk, m, 1)
        return Closure(self.linkage.u, r["v"], jv, ju, converged, r["iterations_at"])

    def objective_values(self, designs, r, need_value):
        """From the whole path (a polyline, the lowest part of a path): in numpy, as the reference."""
        raw = np.full(designs.shape[0], np.nan)
        ok = self.closed(r)
        if need_value and ok.any():
            with np.errstate(all="ignore"):
                raw[ok] = self.linkage.path_objective(self.objective.name, designs[ok], r["v"][ok])
        return raw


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
