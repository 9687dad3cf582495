"""A planar linkage's physics as the engine's compiled scalar functions (penalopt.engine).

The linkage's structure reaches compiled code as data: ``constants(structure, cfg)`` flattens
it into the float64 array c that every function reads (integers as exact floats), so one
compiled kernel serves every linkage. Each number of the description is a linear expression
of the design (planar.Expr), stored as a row (const, coefficients) and evaluated from p.
Per design and driver value u, the functions place the joints in placement order (as
planar_kinematics.positions does in numpy), then give h = (|P_a − P_b|² − L²)/(2L) per link,
J_v, J_u, the closed-form start, the design constraints and the transmission margin. The
continuation itself (Newton–Raphson, predictor, conditioning, first failure) is the engine's.
"""

from __future__ import annotations

import math

import numpy as np

from ..engine.build import jit
from .planar_kinematics import loop_sides

DEG = math.pi / 180.0
GROUND, CRANK, REVOLUTE, SLIDER, POINT = 0, 1, 2, 3, 4
KINDS = {"ground": GROUND, "crank": CRANK, "revolute": REVOLUTE, "slider": SLIDER, "point": POINT}
# header of c: counts, options and where each table starts
NJ, NL, NE, ND, NPOS, NW, GRASHOF, RATIO, MIN_MU, BASE, J0, L0, E0, P0, G0, W0 = range(16)
HEADER = 16
# a joint's record: kind, the joints it hangs on (a, b), its slot in v, driven, side (±1),
# three expressions (see _place), a flag (ground from a joint, a polar point, a slider through a joint),
# and its partners: joint and length expression of each (revolute: two, slider: one)
KIND, REF_A, REF_B, SLOT, DRIVEN, SIDE, X0, X1, X2, FLAG, PA, LA, PB, LB = range(14)
JW = 14


def constants(s, cfg) -> np.ndarray:
    """The structure s and the options the functions read, as one float64 array (layout above)."""
    names = list(s.order)  # joints indexed in placement order
    at = {jn: i for i, jn in enumerate(names)}
    exprs: list = []

    def ex(e) -> int:
        exprs.append(e)
        return len(exprs) - 1

    joints = np.zeros((len(names), JW))
    for i, jn in enumerate(names):
        joints[i] = _record(s.joints[jn], at, ex)
    links = np.array([[at[a], at[b], ex(L)] for a, b, L, _ in s.links], dtype=float)
    positive = [links[r, 2] for r in range(len(s.links))] + [joints[i, X0] for i, jn in enumerate(names)
                                                             if s.joints[jn].kind == "crank"]
    sides = _grashof_sides(s, cfg, at, ex) if cfg.grashof else np.zeros((0, 3))
    watched = cfg.transmission or [j.name for j in s.joints.values() if j.kind == "revolute"]
    w = np.array([[at[jn], at[s.joints[jn].partners[0][0]], at[s.joints[jn].partners[1][0]]] for jn in watched], dtype=float)
    d = len(s.parameters)
    table = np.array([[e.const] + [e.terms.get(q.name, 0.0) for q in s.parameters] for e in exprs]).reshape(-1, 1 + d)
    parts = [joints.ravel(), links.ravel(), table.ravel(), np.asarray(positive, float), sides.ravel(), w.ravel()]
    starts = np.cumsum([HEADER] + [x.size for x in parts])  # the last: where prepare's numbers begin
    head = [len(names), len(s.links), len(exprs), d, len(positive), len(watched), float(bool(cfg.grashof)),
            cfg.max_length_ratio or 0.0, -1.0 if cfg.min_transmission_deg is None else cfg.min_transmission_deg,
            starts[-1], *starts[:-1]]
    return np.concatenate([np.asarray(head, dtype=float)] + parts)


def prepared_size(c: np.ndarray) -> int:
    """The length of prepare's numbers for the constants c: one per expression, four per joint."""
    return int(c[NE]) + 4 * int(c[NJ])


def _record(j, at, ex) -> np.ndarray:
    """One joint's row of the joint table."""
    r = np.zeros(JW)
    r[KIND], r[SLOT], r[DRIVEN], r[REF_A], r[REF_B], r[PA], r[PB] = KINDS[j.kind], j.slot, j.driven, -1, -1, -1, -1
    dd = j.data
    if j.kind == "ground":
        r[FLAG] = "from" in dd
        r[REF_A], r[X0], r[X1] = (at[dd["from"]], ex(dd["length"]), ex(dd["angle"])) if "from" in dd else \
            (-1, ex(dd["xy"][0]), ex(dd["xy"][1]))
    elif j.kind == "crank":
        r[REF_A], r[X0], r[X1] = at[dd["pivot"]], ex(dd["length"]), ex(dd["phase"])
    elif j.kind == "point":
        r[REF_A], r[REF_B], r[FLAG] = at[dd["on"][0]], at[dd["on"][1]], "distance" in dd
        r[X0], r[X1] = (ex(dd["distance"]), ex(dd["angle"])) if "distance" in dd else (ex(dd["along"]), ex(dd["left"]))
    elif j.kind == "slider":
        r[X0], r[SIDE] = ex(dd["angle"]), 1.0 if dd["side"] == "ahead" else -1.0
        r[FLAG] = "through" in dd
        if "through" in dd:
            r[REF_A] = at[dd["through"]]
        else:
            r[X1], r[X2] = ex(dd["xy"][0]), ex(dd["xy"][1])
    else:
        r[SIDE] = dd["sign"]
    for k, (other, length, _) in enumerate(j.partners):
        r[PA + 2 * k], r[LA + 2 * k] = at[other], ex(length)
    return r


def _grashof_sides(s, cfg, at, ex) -> np.ndarray:
    """The four sides of the Grashof loop, crank first: (0, its length expression, −) for a link
    or a crank, (1, a, b) for the distance of two ground joints."""
    rows = [[0.0, ex(x), -1.0] if kind == "length" else [1.0, at[x[0]], at[x[1]]] for kind, x in loop_sides(s, cfg.grashof)]
    return np.array(rows, dtype=float)


@jit(inline="always")
def _expr(c, e, p):  # pragma: no cover - compiled
    """Expression e of the table at design p."""
    o = int(c[E0]) + e * (1 + int(c[ND]))
    x = c[o]
    for q in range(p.size):
        x += c[o + 1 + q] * p[q]
    return x


@jit
def prepare(p, c, out):  # pragma: no cover - compiled
    """The design's numbers, once per design: every expression's value, then per joint (placement
    order) four numbers: a ground joint's place (x, y); a crank's radius and phase; a slider line's
    origin and direction (ox, oy, ex, ey); a point's offsets (along, left) in its link's frame."""
    ne = int(c[NE])
    for e in range(ne):
        out[e] = _expr(c, e, p)
    for j in range(int(c[NJ])):
        o, q = int(c[J0]) + j * JW, ne + 4 * j
        kind, x0, x1 = int(c[o + KIND]), out[int(c[o + X0])], out[int(c[o + X1])]
        f = ne + 4 * int(c[o + REF_A])  # the joint it is placed from (a ground joint)
        if kind == GROUND and c[o + FLAG] != 0.0:
            out[q], out[q + 1] = out[f] + x0 * math.cos(x1 * DEG), out[f + 1] + x0 * math.sin(x1 * DEG)
        elif kind == SLIDER:
            if c[o + FLAG] != 0.0:
                out[q], out[q + 1] = out[f], out[f + 1]
            else:
                out[q], out[q + 1] = x1, out[int(c[o + X2])]
            out[q + 2], out[q + 3] = math.cos(x0 * DEG), math.sin(x0 * DEG)
        elif kind == POINT and c[o + FLAG] != 0.0:
            out[q], out[q + 1] = x0 * math.cos(x1 * DEG), x0 * math.sin(x1 * DEG)
        else:  # a ground joint at (x, y), a crank (radius, phase), a point (along, left)
            out[q], out[q + 1] = x0, x1


@jit(inline="always")
def _value(c, e):  # pragma: no cover - compiled
    """Expression e's value for this design (prepare)."""
    return c[int(c[BASE]) + e]


@jit(inline="always")
def _place(c, j, u, v, pos, dv, du, deriv):  # pragma: no cover - compiled
    """Joint j's position (and, with deriv, ∂/∂v and ∂/∂u), the joints before it placed."""
    o, q = int(c[J0]) + j * JW, int(c[BASE]) + int(c[NE]) + 4 * j
    kind, m = int(c[o + KIND]), v.size
    if deriv:
        for a in range(2):
            du[j, a] = 0.0
            for k in range(m):
                dv[j, a, k] = 0.0
    if kind == GROUND:
        pos[j, 0], pos[j, 1] = c[q], c[q + 1]
    elif kind == CRANK:
        a, r, ang = int(c[o + REF_A]), c[q], (u + c[q + 1]) * DEG
        ca, sa = math.cos(ang), math.sin(ang)
        pos[j, 0], pos[j, 1] = pos[a, 0] + r * ca, pos[a, 1] + r * sa
        if deriv:
            du[j, 0], du[j, 1] = -r * sa * DEG, r * ca * DEG
    elif kind == REVOLUTE:
        s = int(c[o + SLOT])
        pos[j, 0], pos[j, 1] = v[s], v[s + 1]
        if deriv:
            dv[j, 0, s], dv[j, 1, s + 1] = 1.0, 1.0
    elif kind == SLIDER:
        driven, s = c[o + DRIVEN] != 0.0, int(c[o + SLOT])
        t = u if driven else v[s]
        pos[j, 0], pos[j, 1] = c[q] + t * c[q + 2], c[q + 1] + t * c[q + 3]
        if deriv and driven:
            du[j, 0], du[j, 1] = c[q + 2], c[q + 3]
        elif deriv:
            dv[j, 0, s], dv[j, 1, s] = c[q + 2], c[q + 3]
    else:
        _point(int(c[o + REF_A]), int(c[o + REF_B]), c[q], c[q + 1], j, pos, dv, du, deriv)


@jit(inline="always")
def _point(a, b, al, le, j, pos, dv, du, deriv):  # pragma: no cover - compiled
    """A point rigid with the link a → b: P = a + M e, e = (b − a)/ρ, M = [[al, −le], [le, al]]."""
    wx, wy = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1]
    rho = math.sqrt(wx * wx + wy * wy)
    ex, ey = wx / rho, wy / rho
    pos[j, 0], pos[j, 1] = pos[a, 0] + al * ex - le * ey, pos[a, 1] + al * ey + le * ex
    if not deriv:
        return
    # ∂P/∂w = M (I − e eᵀ)/ρ
    d00, d01, d11 = (1 - ex * ex) / rho, -ex * ey / rho, (1 - ey * ey) / rho
    k00, k01, k10, k11 = al * d00 - le * d01, al * d01 - le * d11, le * d00 + al * d01, le * d01 + al * d11
    for q in range(dv.shape[2]):
        w0, w1 = dv[b, 0, q] - dv[a, 0, q], dv[b, 1, q] - dv[a, 1, q]
        dv[j, 0, q], dv[j, 1, q] = dv[a, 0, q] + k00 * w0 + k01 * w1, dv[a, 1, q] + k10 * w0 + k11 * w1
    w0, w1 = du[b, 0] - du[a, 0], du[b, 1] - du[a, 1]
    du[j, 0], du[j, 1] = du[a, 0] + k00 * w0 + k01 * w1, du[a, 1] + k10 * w0 + k11 * w1


@jit(inline="always")
def _positions(c, p, u, v, deriv):  # pragma: no cover - compiled
    nj = int(c[NJ])
    pos = np.empty((nj, 2))
    dv = np.empty((nj, 2, v.size) if deriv else (1, 2, 1))
    du = np.empty((nj, 2) if deriv else (1, 2))
    for j in range(nj):
        _place(c, j, u, v, pos, dv, du, deriv)
    return pos, dv, du


@jit(inline="always")
def _link(c, r, p, pos):  # pragma: no cover - compiled
    o = int(c[L0]) + 3 * r
    a, b = int(c[o]), int(c[o + 1])
    return a, b, _value(c, int(c[o + 2])), pos[a, 0] - pos[b, 0], pos[a, 1] - pos[b, 1]


@jit
def residual(p, u, v, c, out):  # pragma: no cover - compiled
    pos = _positions(c, p, u[0], v, False)[0]
    for r in range(int(c[NL])):
        _, _, L, dx, dy = _link(c, r, p, pos)
        out[r] = (dx * dx + dy * dy - L * L) / (2 * L)


@jit
def jac_v(p, u, v, c, out):  # pragma: no cover - compiled
    pos, dv, _ = _positions(c, p, u[0], v, True)
    for r in range(int(c[NL])):
        a, b, L, dx, dy = _link(c, r, p, pos)
        for q in range(v.size):
            out[r, q] = dx / L * (dv[a, 0, q] - dv[b, 0, q]) + dy / L * (dv[a, 1, q] - dv[b, 1, q])


@jit
def jac_u(p, u, v, c, out):  # pragma: no cover - compiled
    pos, _, du = _positions(c, p, u[0], v, True)
    for r in range(int(c[NL])):
        a, b, L, dx, dy = _link(c, r, p, pos)
        out[r, 0] = dx / L * (du[a, 0] - du[b, 0]) + dy / L * (du[a, 1] - du[b, 1])


@jit
def residual_scale(p, c, out):  # pragma: no cover - compiled
    """The mean link length, for every equation (as planar_kinematics.residual_scale)."""
    total, nl = 0.0, int(c[NL])
    for r in range(nl):
        total += abs(_value(c, int(c[int(c[L0]) + 3 * r + 2])))
    out[:] = max(total / nl, 2.2250738585072014e-308)


@jit
def initial_guess(p, u, c, out):  # pragma: no cover - compiled
    """The closed-form start at the root: revolute joints by circle intersection, sliders by a
    line and a circle, on the sides of the description (NaN where they do not meet)."""
    nj = int(c[NJ])
    pos = np.empty((nj, 2))
    dummy_v, dummy_u = np.empty((1, 2, 1)), np.empty((1, 2))
    out[:] = 0.0
    for j in range(nj):
        o, q = int(c[J0]) + j * JW, int(c[BASE]) + int(c[NE]) + 4 * j
        kind, s = int(c[o + KIND]), int(c[o + SLOT])
        a, ra = int(c[o + PA]), _value(c, int(c[o + LA]))
        if kind == REVOLUTE:
            b, rb = int(c[o + PB]), _value(c, int(c[o + LB]))
            wx, wy = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1]
            d = math.sqrt(wx * wx + wy * wy)
            ex, ey = wx / d, wy / d
            x = (d * d + ra * ra - rb * rb) / (2 * d)
            h = c[o + SIDE] * math.sqrt(ra * ra - x * x) if ra * ra >= x * x else np.nan
            out[s], out[s + 1] = pos[a, 0] + x * ex - h * ey, pos[a, 1] + x * ey + h * ex
        elif kind == SLIDER and c[o + DRIVEN] == 0.0:
            cx, cy = pos[a, 0] - c[q], pos[a, 1] - c[q + 1]
            t0 = cx * c[q + 2] + cy * c[q + 3]
            r2 = cx * cx + cy * cy - t0 * t0
            out[s] = t0 + c[o + SIDE] * math.sqrt(ra * ra - r2) if ra * ra >= r2 else np.nan
        _place(c, j, u[0], out, pos, dummy_v, dummy_u, False)


@jit
def constraints(p, c, out):  # pragma: no cover - compiled
    """g(p) ≤ 0: every link and crank length positive, then the Grashof pair, then the length ratio
    (as PlanarLinkage.constraints)."""
    k, lo, hi = 0, np.inf, 0.0
    for i in range(int(c[NPOS])):
        x = _value(c, int(c[int(c[P0]) + i]))
        out[k] = -x
        k += 1
        lo, hi = min(lo, abs(x)), max(hi, abs(x))
    if c[GRASHOF] != 0.0:
        k = _grashof(c, out, k)
    if c[RATIO] > 0.0:
        out[k] = hi - c[RATIO] * lo


@jit
def _grashof(c, out, k):  # pragma: no cover - compiled
    sides = np.empty(4)
    joints = int(c[BASE]) + int(c[NE])  # the ground joints' places (prepare)
    for i in range(4):
        o = int(c[G0]) + 3 * i
        if c[o] == 0.0:
            sides[i] = abs(_value(c, int(c[o + 1])))
        else:
            a, b = joints + 4 * int(c[o + 1]), joints + 4 * int(c[o + 2])
            sides[i] = math.hypot(c[a] - c[b], c[a + 1] - c[b + 1])
    srt = np.sort(sides)
    scale = max(srt[3], 2.2250738585072014e-308)
    out[k] = (srt[0] + srt[3] - srt[1] - srt[2]) / scale  # s + l ≤ p + q
    out[k + 1] = (sides[0] - srt[0]) / scale  # the crank (first side) is the shortest
    return k + 2


@jit
def checks(p, u, v, jv, ju, c, out):  # pragma: no cover - compiled
    """The transmission margin in degrees: the least of min(μ, 180° − μ) over the watched joints,
    less min_transmission_deg (≥ 0 passes; NaN where an angle is not defined)."""
    pos = _positions(c, p, u[0], v, False)[0]
    worst = np.inf
    for i in range(int(c[NW])):
        o = int(c[W0]) + 3 * i
        j, a, b = int(c[o]), int(c[o + 1]), int(c[o + 2])
        d1x, d1y, d2x, d2y = pos[a, 0] - pos[j, 0], pos[a, 1] - pos[j, 1], pos[b, 0] - pos[j, 0], pos[b, 1] - pos[j, 1]
        cos = (d1x * d2x + d1y * d2y) / (math.hypot(d1x, d1y) * math.hypot(d2x, d2y))
        mu = math.degrees(math.acos(min(1.0, max(-1.0, cos))))
        if math.isnan(cos):
            worst = np.nan
        elif not math.isnan(worst):
            worst = min(worst, mu, 180.0 - mu)
    out[0] = worst - c[MIN_MU]


@jit
def quantities(p, u, v, jv, ju, c, out):  # pragma: no cover - compiled
    """None: the objectives read the whole path (planar.PlanarEngine.objective_values)."""


@jit
def values(p, r, c, out):  # pragma: no cover - compiled
    """None: see quantities."""


@jit
def jacobians(p, u, v, c, h, jv, ju):  # pragma: no cover - compiled
    """h, J_v and J_u from one placement of the joints (the engine's Newton steps use all three)."""
    pos, dv, du = _positions(c, p, u[0], v, True)
    for r in range(int(c[NL])):
        a, b, L, dx, dy = _link(c, r, p, pos)
        h[r] = (dx * dx + dy * dy - L * L) / (2 * L)
        for q in range(v.size):
            jv[r, q] = dx / L * (dv[a, 0, q] - dv[b, 0, q]) + dy / L * (dv[a, 1, q] - dv[b, 1, q])
        ju[r, 0] = dx / L * (du[a, 0] - du[b, 0]) + dy / L * (du[a, 1] - du[b, 1])
