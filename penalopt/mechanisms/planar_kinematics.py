"""Kinematics of a planar linkage in numpy, batched over designs: pure functions of
(structure, p, u, v), the reference the compiled kernel (planar_kernel.py) is held equal to.

``s`` is the linkage's Structure (planar.compile_linkage), p the designs (n, d), u the driver
values (n,), v the dependent coordinates (n, m). The loop equation of each link is
h = (|P_a − P_b|² − L²) / (2L) (docs/planar.md), so a row of J_v has unit length at closure.
"""

from __future__ import annotations

import math

import numpy as np

DEG = math.pi / 180.0


def _perp(v):
    """v rotated +90° (to the left), on the last axis."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def ground_positions(s, p: np.ndarray) -> dict[str, np.ndarray]:
    """Every ground joint's position, (n, 2) each."""
    out = {}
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


def slider_line(s, j, p, ground):
    """A slider's line: its origin (n, 2) and unit direction (n, 2)."""
    origin = ground[j.data["through"]] if "through" in j.data else np.stack([e(p, s.index) for e in j.data["xy"]], -1)
    ang = j.data["angle"](p, s.index) * DEG
    return origin, np.stack([np.cos(ang), np.sin(ang)], -1)


def frame_offsets(s, j, p):
    """(along, left) of a point in its link's frame, (n, 1) each."""
    if "distance" in j.data:
        r, ang = j.data["distance"](p, s.index)[:, None], j.data["angle"](p, s.index)[:, None] * DEG
        return r * np.cos(ang), r * np.sin(ang)
    return j.data["along"](p, s.index)[:, None], j.data["left"](p, s.index)[:, None]


def positions(s, p, u, v, derivatives: bool = True):
    """Joint positions {name: (n, 2)} and, with ``derivatives``, ∂P/∂v (n, 2, m) and ∂P/∂u (n, 2)."""
    n, m = v.shape
    ground = ground_positions(s, p)
    pos, dv, du = {}, {}, {}
    zero_v, zero_u = np.zeros((n, 2, m)), np.zeros((n, 2))
    for jn in s.order:
        j = s.joints[jn]
        if j.kind == "ground":
            pos[jn], dv[jn], du[jn] = ground[jn], zero_v, zero_u
        elif j.kind == "crank":
            r = j.data["length"](p, s.index)[:, None]
            e = np.stack([np.cos(ang := (u + j.data["phase"](p, s.index)) * DEG), np.sin(ang)], -1)
            pos[jn], dv[jn], du[jn] = pos[j.data["pivot"]] + r * e, zero_v, r * _perp(e) * DEG
        elif j.kind == "revolute":
            pos[jn] = v[:, j.slot:j.slot + 2]
            d = np.zeros((n, 2, m))
            d[:, 0, j.slot] = d[:, 1, j.slot + 1] = 1.0
            dv[jn], du[jn] = d, zero_u
        elif j.kind == "slider":
            origin, e = slider_line(s, j, p, ground)
            pos[jn] = origin + (u if j.driven else v[:, j.slot])[:, None] * e
            d = np.zeros((n, 2, m))
            if not j.driven:
                d[:, :, j.slot] = e
            dv[jn], du[jn] = d, (e if j.driven else zero_u)
        else:
            _point(s, j, p, pos, dv, du, derivatives)
    return pos, dv, du


def _point(s, j, p, pos, dv, du, derivatives):
    """A point rigid with the link a → b: P = a + M e, e = (b − a)/ρ, M = [[al, −le], [le, al]]."""
    a, b = j.data["on"]
    w = pos[b] - pos[a]
    rho = np.linalg.norm(w, axis=-1)[:, None]
    e = w / rho
    al, le = frame_offsets(s, j, p)
    pos[j.name] = pos[a] + al * e + le * _perp(e)
    if derivatives:  # ∂e/∂w = (I − e eᵀ)/ρ
        mm = np.stack([np.concatenate([al, -le], 1), np.concatenate([le, al], 1)], 1)  # (n, 2, 2)
        k = mm @ ((np.eye(2) - e[:, :, None] * e[:, None, :]) / rho[:, :, None])  # ∂P/∂w
        dv[j.name] = dv[a] + k @ (dv[b] - dv[a])
        du[j.name] = du[a] + (k @ (du[b] - du[a])[:, :, None])[:, :, 0]


def _links(s, p, pos):
    for a, b, length, _ in s.links:
        yield a, b, length(p, s.index), pos[a] - pos[b]


def residual(s, p, u, v):
    """h (n, m): one loop equation per link."""
    pos = positions(s, p, u, v, derivatives=False)[0]
    return np.stack([(np.einsum("ij,ij->i", d, d) - L * L) / (2 * L) for _, _, L, d in _links(s, p, pos)], axis=1)


def jacobian_v(s, p, u, v):
    """∂h/∂v (n, m, m)."""
    pos, dv, _ = positions(s, p, u, v)
    return np.stack([np.einsum("ni,nij->nj", d / L[:, None], dv[a] - dv[b]) for a, b, L, d in _links(s, p, pos)], axis=1)


def jacobian_u(s, p, u, v):
    """∂h/∂u (n, m, 1)."""
    pos, _, du = positions(s, p, u, v)
    rows = [np.einsum("ni,ni->n", d / L[:, None], du[a] - du[b]) for a, b, L, d in _links(s, p, pos)]
    return np.stack(rows, axis=1)[:, :, None]


def residual_scale(s, p):
    """The size of h for the stopping test: the mean link length (n,)."""
    lengths = np.stack([np.abs(L(p, s.index)) for _, _, L, _ in s.links], axis=1)
    return np.maximum(np.mean(lengths, axis=1), np.finfo(float).tiny)


def initial_guess(s, p, u0: float):
    """The closed-form configuration at the driver value u0, on the sides the description names.

    Each revolute joint is the intersection of the circles about its two partner joints, on
    the side ``side`` of the line from the first to the second; each slider the intersection
    of its line with a circle, ``ahead`` or ``behind``. NaN where a circle pair does not meet:
    the continuation then reports the failure at the first configuration.
    """
    n = p.shape[0]
    u = np.full(n, u0)
    v = np.full((n, s.m), np.nan)
    ground = ground_positions(s, p)
    pos: dict[str, np.ndarray] = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        for jn in s.order:
            j = s.joints[jn]
            if j.kind == "revolute":
                (a, la, _), (b, lb, _) = j.partners
                pos[jn] = v[:, j.slot:j.slot + 2] = circle_intersection(pos[a], la(p, s.index), pos[b], lb(p, s.index),
                                                                        j.data["sign"])
            elif j.kind == "slider" and not j.driven:
                origin, e = slider_line(s, j, p, ground)
                (a, la, _), = j.partners
                v[:, j.slot] = t = line_circle(origin, e, pos[a], la(p, s.index), 1.0 if j.data["side"] == "ahead" else -1.0)
                pos[jn] = origin + t[:, None] * e
            else:
                pos[jn] = positions(s, p, u, np.where(np.isfinite(v), v, 0.0), derivatives=False)[0][jn]
    return v


def trajectories(s, p: np.ndarray, u: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    """Every joint's position over the motion: name → (n, K, 2), from v (n, K, m) at the driver values u (K,)."""
    n, kk, m = v.shape
    with np.errstate(invalid="ignore"):
        pos = positions(s, np.repeat(p, kk, axis=0), np.tile(u, n), v.reshape(n * kk, m), derivatives=False)[0]
    return {k: x.reshape(n, kk, 2) for k, x in pos.items()}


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


def loop_sides(s, loop) -> list[tuple[str, object]]:
    """The sides of a closed loop of joints (the Grashof test): ("length", its Expr) for a link
    or a crank joining two consecutive joints, ("ground", (a, b)) for two ground joints."""
    from .base import MechanismOptionError

    out = []
    for a, b in zip(loop, list(loop[1:]) + list(loop[:1])):
        ja, jb = s.joints[a], s.joints[b]
        side = None
        for x, y, L, _ in s.links:
            if {x, y} == {a, b}:
                side = ("length", L)
        if side is None and ja.kind == "ground" and jb.kind == "ground":
            side = ("ground", (a, b))
        for j, o in ((ja, b), (jb, a)):
            if side is None and j.kind == "crank" and j.data["pivot"] == o:
                side = ("length", j.data["length"])
        if side is None:
            raise MechanismOptionError(f"option 'grashof': {a} and {b} are not joined by a link, a crank or the "
                                       "ground", "grashof")
        out.append(side)
    return out


def loop_lengths(s, p, loop) -> list[np.ndarray]:
    """The side lengths (n,) of a closed loop of joints."""
    ground = ground_positions(s, p)
    return [np.abs(x(p, s.index)) if kind == "length" else np.linalg.norm(ground[x[0]] - ground[x[1]], axis=-1)
            for kind, x in loop_sides(s, loop)]
