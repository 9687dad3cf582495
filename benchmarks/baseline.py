"""The plain baseline of the Hunt GDI: one design at a time, one pose at a time, one leg at a time.

Written from docs/hunt.md alone (it imports nothing from penalopt), in plain Python
floats for the leg arithmetic and ``numpy.linalg.svd`` for each 6×6 matrix:

- leg geometry: pivot A = RB·r + j·(H/2)·t, axis e = cos(jβ)·n₁ − sin(jβ)·z with
  n₁ = cos(jα)·t − sin(jα)·r, crank plane û = e×z/|e×z|, ŵ = e×û, platform joint
  p = RP·(cos g, sin g, 0), g = θ_k + j·(60° − ψ);
- workspace: grid³ positions of a cube of side ``cube_side_mm`` centred on (0, 0, zc),
  × (roll, pitch) ∈ orientations², R = Ry(pitch)·Rx(roll);
- closure per leg, knee-out closed form: d = P − A, K = (|d|² + LI² − LS²)/(2 LI),
  φ = atan2(d·ŵ, d·û) + arccos(K/√((d·û)² + (d·ŵ)²)), the leg cannot close where |K/√…| > 1;
- C = A + LI·(cos φ·û + sin φ·ŵ), s = P − C, c = C − A;
- inverse Jacobian row i = [s_iᵀ, (r_i × s_i)ᵀ] / (s_i·(e_i × c_i)), r_i = R p_i;
- columns 1–3 divided by LC, κ = σ_max/σ_min from ``numpy.linalg.svd``;
- GDI = 100 · mean over the poses of σ_min/σ_max.

It also applies the normalised transmission test (∏|cos γ_i| ≥ ε_det at every pose) so
that ``feasible`` means the same as the library's. This is the honest slow path the
benchmark compares the library with; it is not used by penalopt.
"""

from __future__ import annotations

import math

import numpy as np

DEFAULT_OPTIONS = {"cube_side_mm": 60.0, "grid": 5, "orientations_deg": (-15.0, 0.0, 15.0)}


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _unit(a):
    n = math.sqrt(_dot(a, a))
    return (a[0] / n, a[1] / n, a[2] / n)


def legs(design):
    """Per leg: (pivot A, axis e, û, ŵ, platform joint p), plain tuples."""
    zc, li, ls, rb, rp, hh, alpha, beta, psi, lc = (float(v) for v in design)
    out = []
    for k in range(3):
        th = math.radians(120.0 * k)
        r = (math.cos(th), math.sin(th), 0.0)
        t = (-math.sin(th), math.cos(th), 0.0)
        for j in (1.0, -1.0):
            a = (rb * r[0] + j * hh / 2 * t[0], rb * r[1] + j * hh / 2 * t[1], 0.0)
            ca, sa = math.cos(j * math.radians(alpha)), math.sin(j * math.radians(alpha))
            n1 = (ca * t[0] - sa * r[0], ca * t[1] - sa * r[1], 0.0)
            cb, sb = math.cos(j * math.radians(beta)), math.sin(j * math.radians(beta))
            e = _unit((cb * n1[0], cb * n1[1], -sb))
            u = _unit(_cross(e, (0.0, 0.0, 1.0)))
            w = _cross(e, u)
            g = th + j * math.radians(60.0 - psi)
            p = (rp * math.cos(g), rp * math.sin(g), 0.0)
            out.append((a, e, u, w, p))
    return out


def poses(cube_side_mm=60.0, grid=5, orientations_deg=(-15.0, 0.0, 15.0)):
    """(offset, R) for every pose, R = Ry(pitch)·Rx(roll) as nested tuples."""
    lin = [0.0] if grid == 1 else [-cube_side_mm / 2 + cube_side_mm * i / (grid - 1) for i in range(grid)]
    out = []
    for x in lin:
        for y in lin:
            for z in lin:
                for roll in orientations_deg:
                    for pitch in orientations_deg:
                        cr, sr = math.cos(math.radians(roll)), math.sin(math.radians(roll))
                        cp, sp = math.cos(math.radians(pitch)), math.sin(math.radians(pitch))
                        rot = ((cp, sp * sr, sp * cr), (0.0, cr, -sr), (-sp, cp * sr, cp * cr))
                        out.append(((x, y, z), rot))
    return out


def gdi_one(design, pose_list=None, eps_det=1e-3):
    """(GDI in %, feasible) of one design by the plain loop; GDI is NaN where a leg cannot close."""
    pose_list = poses(**DEFAULT_OPTIONS) if pose_list is None else pose_list
    zc, li, ls, lc = float(design[0]), float(design[1]), float(design[2]), float(design[9])
    leg = legs(design)
    total = 0.0
    feasible = True
    m = np.empty((6, 6))
    for offset, rot in pose_list:
        det = 1.0
        for i, (a, e, u, w, p) in enumerate(leg):
            rv = (_dot(rot[0], p), _dot(rot[1], p), _dot(rot[2], p))
            pt = (offset[0] + rv[0], offset[1] + rv[1], zc + offset[2] + rv[2])
            d = (pt[0] - a[0], pt[1] - a[1], pt[2] - a[2])
            du, dw = _dot(d, u), _dot(d, w)
            kk = (_dot(d, d) + li * li - ls * ls) / (2 * li)
            rho = math.hypot(du, dw)
            ratio = kk / rho if rho > 0 else math.inf
            if abs(ratio) > 1.0:
                return math.nan, False
            phi = math.atan2(dw, du) + math.acos(ratio)
            c = (li * (math.cos(phi) * u[0] + math.sin(phi) * w[0]),
                 li * (math.cos(phi) * u[1] + math.sin(phi) * w[1]),
                 li * (math.cos(phi) * u[2] + math.sin(phi) * w[2]))
            s = (d[0] - c[0], d[1] - c[1], d[2] - c[2])
            ec = _cross(e, c)
            tr = _dot(s, ec)
            det *= abs(tr) / (math.sqrt(_dot(s, s)) * math.sqrt(_dot(ec, ec)))
            rs = _cross(rv, s)
            m[i, 0], m[i, 1], m[i, 2] = s[0] / tr / lc, s[1] / tr / lc, s[2] / tr / lc
            m[i, 3], m[i, 4], m[i, 5] = rs[0] / tr, rs[1] / tr, rs[2] / tr
        if det < eps_det:
            feasible = False
        sv = np.linalg.svd(m, compute_uv=False)
        total += sv[-1] / sv[0]
    return 100.0 * total / len(pose_list), feasible


def gdi(designs, cube_side_mm=60.0, grid=5, orientations_deg=(-15.0, 0.0, 15.0), eps_det=1e-3):
    """GDI (%) and feasibility of each row of ``designs``, one after the other."""
    pose_list = poses(cube_side_mm, grid, orientations_deg)
    designs = np.atleast_2d(np.asarray(designs, dtype=float))
    out = np.empty(len(designs))
    ok = np.empty(len(designs), dtype=bool)
    for n, x in enumerate(designs):
        out[n], ok[n] = gdi_one(x, pose_list, eps_det)
    return out, ok
