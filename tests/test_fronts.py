"""The shipped front studies against independent computations: the four-bar (path error against
transmission) and the Hunt platform (GDI against the radius of its envelope)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from penalopt.config import load_study
from penalopt.study import build_study, run_study

ROOT = Path(__file__).resolve().parent.parent
FOURBAR = ROOT / "configs" / "fourbar-front.yaml"
HUNT = ROOT / "configs" / "hunt-front.yaml"


def _study(config: Path, overrides=()):
    return build_study(load_study(config, list(overrides)), file=str(config))


def _front(folder: Path, names: list[str], objectives: list[str]) -> tuple[np.ndarray, np.ndarray]:
    with open(folder / "front.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return (np.array([[float(r[n]) for n in names] for r in rows]),
            np.array([[float(r[o]) for o in objectives] for r in rows]))


# -- the four-bar: a closed-form model of its own ----------------------------------------------
def _targets() -> np.ndarray:
    with open(ROOT / "configs" / "targets" / "curve18.csv", newline="") as fh:
        return np.array([[float(r["x"]), float(r["y"])] for r in csv.DictReader(fh)])


TARGETS = _targets()
CRANK = np.radians(np.linspace(0.0, 360.0, 73))  # the study's 73 crank angles, the turn closed


def fourbar(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(feasible, path error, worst |90° − μ|) of designs (n, 9) in the study's order (x0, y0, r1,
    theta0, r2, rcx, rcy, r3, r4), by the textbook construction: B on the left of A → O4 at the
    intersection of the circles (A, r3) and (O4, r4), μ at B by the law of cosines. Feasible: a
    Grashof crank-rocker (s + l ≤ p + q, the crank the shortest side, every length > 0) whose
    transmission angle keeps its sine ≥ 1e-6 (the study's ε on |det J_v|) over the turn."""
    x0, y0, r1, th0, r2, rcx, rcy, r3, r4 = np.atleast_2d(x).T[:, :, None]
    t0 = np.radians(th0)
    o4x, o4y = x0 + r1 * np.cos(t0), y0 + r1 * np.sin(t0)
    ax, ay = x0 + r2 * np.cos(CRANK + t0), y0 + r2 * np.sin(CRANK + t0)  # (n, 73)
    wx, wy = o4x - ax, o4y - ay
    d2 = wx * wx + wy * wy
    d = np.sqrt(d2)
    with np.errstate(invalid="ignore", divide="ignore"):
        along = (d2 + r3 * r3 - r4 * r4) / (2 * d)
        h = np.sqrt(r3 * r3 - along * along)
        bx = ax + (along * wx - h * wy) / d
        by = ay + (along * wy + h * wx) / d
        ex, ey = (bx - ax) / r3, (by - ay) / r3
        px, py = ax + rcx * ex - rcy * ey, ay + rcx * ey + rcy * ex
        mu = np.degrees(np.arccos(np.clip((r3 * r3 + r4 * r4 - d2) / (2 * r3 * r4), -1.0, 1.0)))
    sides = np.concatenate([r2, r3, r4, r1], axis=1)  # crank, coupler, rocker, ground
    srt = np.sort(sides, axis=1)
    feasible = ((srt[:, 0] + srt[:, 3] <= srt[:, 1] + srt[:, 2]) & (sides[:, 0] <= srt[:, 0])
                & np.all(sides[:, :3] > 0, axis=1) & np.all(np.isfinite(h), axis=1)
                & np.all(np.sin(np.radians(mu)) >= 1e-6, axis=1))
    # free timing: each target's squared distance to the nearest point of the polyline P(θ)
    sx, sy = px[:, None, :-1], py[:, None, :-1]
    vx, vy = np.diff(px, axis=1)[:, None], np.diff(py, axis=1)[:, None]
    qx, qy = TARGETS[None, :, 0, None] - sx, TARGETS[None, :, 1, None] - sy
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.nan_to_num(np.clip((qx * vx + qy * vy) / (vx * vx + vy * vy), 0.0, 1.0))
    path = np.sum(np.min((qx - s * vx) ** 2 + (qy - s * vy) ** 2, axis=2), axis=1)
    return feasible, path, np.max(np.abs(90.0 - mu), axis=1)


def test_the_closed_form_four_bar_gives_the_mechanisms_values_on_random_crank_rockers():
    """The test's own model against the study's mechanism (both kernels, one objective each)."""
    rng = np.random.default_rng(3)
    study = _study(FOURBAR)
    x = study.lower + rng.random((3000, 9)) * (study.upper - study.lower)
    ok, path, trans = fourbar(x)
    assert 100 < ok.sum() < 2900  # both kinds in the sample
    for kernel in ("compiled", "numpy"):
        single = [_study(FOURBAR, ["mechanism.objectives=null", f"mechanism.objective={o}", "penalty.slope=1.0",
                                   "hypervolume_reference=null", f"mechanism.options.kernel={kernel}",
                                   "optimizer={name: simplex, max_evaluations: 10}"]).mechanism.evaluate(x)
                  for o in ("path_error", "transmission")]
        assert np.array_equal(single[0].feasible, ok) and np.array_equal(single[1].feasible, ok)
        # the same formulas on the same points, rounded differently (Newton–Raphson to 1e-10 against
        # the closed form): 1e-7 relative is far above that and far below any difference of model
        np.testing.assert_allclose(single[0].value[ok], path[ok], rtol=1e-7)
        np.testing.assert_allclose(single[1].value[ok], trans[ok], rtol=1e-7)


def _epsilon_constraint(start: np.ndarray, level: float, lower: np.ndarray, upper: np.ndarray) -> float:
    """min path error s.t. worst |90° − μ| ≤ level on the closed form, Nelder–Mead from ``start`` and once
    more from its result, every infeasible, out-of-box or constraint-breaking design at +inf."""
    from scipy.optimize import minimize

    def cost(x):
        if np.any(x < lower) or np.any(x > upper):
            return np.inf
        ok, path, trans = fourbar(x[None, :])
        return float(path[0]) if ok[0] and trans[0] <= level else np.inf

    x, best = start, cost(start)
    for _ in range(2):
        step = 0.02 * (upper - lower)
        res = minimize(cost, x, method="Nelder-Mead",
                       options={"initial_simplex": np.vstack([x, x + np.diag(step)]), "maxfev": 800,
                                "xatol": 1e-9, "fatol": 1e-12})
        if res.fun < best:
            x, best = res.x, res.fun
    return best


# G ± 0.5 on the lengths and the frame, theta0 in [0°, 20°]: a box where NSGA-II's front converges in
# a few thousand evaluations better than over the whole box (6000 there leave it far from the best
# paths: docs/multiobjective.md)
NEAR_G = {"r1": (3.5, 4.5), "r2": (0.5, 1.5), "r3": (3.0, 4.0), "r4": (2.5, 3.5), "rcx": (0.5, 1.5),
          "rcy": (0.5, 1.5), "theta0": (0.0, 20.0), "x0": (-0.5, 0.5), "y0": (-0.5, 0.5)}


def test_the_four_bar_front_is_feasible_in_the_closed_form_and_near_its_epsilon_constraint_optima(tmp_path):
    """configs/fourbar-front.yaml near G, 1500 evaluations (the ends polished): every front design is a
    feasible crank-rocker of the test's own model with the values front.csv gives, no two dominate each
    other, and at two transmission levels the front is near min path error s.t. |90° − μ| ≤ level,
    computed by Nelder–Mead on the closed form. About 8 s of CPU."""
    box = [f"parameters.{k}={{lower: {a}, upper: {b}}}" for k, (a, b) in NEAR_G.items()]
    study = _study(FOURBAR, box + ["optimizer.pop_size=40", "optimizer.max_evaluations=1500",
                                   "optimizer.polish_evaluations=150"])
    folder = run_study(study, tmp_path / "run").folder
    X, F = _front(folder, study.mechanism.parameter_names, ["path_error", "transmission"])
    ok, path, trans = fourbar(X)
    assert ok.all() and len(F) >= 5
    np.testing.assert_allclose(F[:, 0], path, rtol=1e-7)  # the tolerance of the closed-form test above
    np.testing.assert_allclose(F[:, 1], trans, rtol=1e-7)
    worse = (F[:, None, :] >= F[None, :, :]).all(axis=2) & (F[:, None, :] > F[None, :, :]).any(axis=2)
    assert not worse.any()  # no front design dominated by another
    for q in (0.5, 0.75):  # transmission levels inside the front, on its converged side
        level = float(np.quantile(F[:, 1], q))
        meet = np.flatnonzero(F[:, 1] <= level)
        t_star = _epsilon_constraint(X[meet[np.argmin(F[meet, 0])]], level, study.lower, study.upper)
        # the relative ε-indicator at (t*, level), as for the ejector. Measured with these settings it
        # was 10–20 % for seed 1, 64–192 % for seed 2, 39–45 % for seed 3: the front's path errors are
        # right to within a small factor, not to a few per cent (the seed decides which local optimum
        # the population settles on). 3.0 (a factor of 4) holds over those seeds; wrong values or a
        # wrong sense miss by far more (the front would not reach the levels' paths at all)
        gap = np.min(np.maximum(F[:, 0] / t_star - 1.0, (F[:, 1] - level) / level))
        assert 0.0 <= gap <= 3.0, (level, t_star, gap)


# -- the Hunt platform: GDI against the radius of its envelope -------------------------------------
def _hunt(objective: str, **options):
    from penalopt.mechanisms.base import AssemblySettings
    from penalopt.mechanisms.hunt import HuntPlatform

    return HuntPlatform(objective, AssemblySettings(eps={"det": 1e-3}), {"grid": 3, **options})


def _hunt_designs(n: int, seed: int) -> np.ndarray:
    """Designs around G of Table II (±30 % on every length and angle): most assemble, some do not."""
    g = np.array([300.0, 200.0, 200.0, 100.0, 100.0, 50.0, 10.0, 10.0, 10.0, 0.01])
    return g * (1.0 + 0.3 * (2.0 * np.random.default_rng(seed).random((n, 10)) - 1.0))


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_the_envelope_is_the_sphere_that_holds_every_pivot_crank_and_joint_in_every_pose(kernel):
    x = _hunt_designs(40, seed=5)
    size, gdi = _hunt("envelope", kernel=kernel).evaluate(x), _hunt("gdi", kernel=kernel).evaluate(x)
    # by hand: the pivot of actuator j of pair k at RB·(cos θk, sin θk) + j·(H/2)·(−sin θk, cos θk), so
    # |A| = √(RB² + H²/4) whatever k and j; the legs add LI and LS at full stretch
    rb, hh, li, ls = x[:, 3], x[:, 5], x[:, 1], x[:, 2]
    theta = np.radians([0.0, 120.0, 240.0])
    pivots = [rb * np.cos(t) - j * hh / 2 * np.sin(t) for t in theta for j in (1, -1)], \
        [rb * np.sin(t) + j * hh / 2 * np.cos(t) for t in theta for j in (1, -1)]
    reach = np.max(np.hypot(*map(np.array, pivots)), axis=0) + li + ls
    np.testing.assert_allclose(size.raw_value, reach, rtol=1e-12)  # two roundings of the same sum
    assert np.array_equal(size.feasible, gdi.feasible) and 0 < size.feasible.sum() < len(x)
    np.testing.assert_allclose(size.value, np.where(gdi.feasible, reach, np.nan), rtol=1e-12)  # NaN where infeasible
    # and it is an envelope: over the 243 poses solved, every crank tip and platform joint lies within it
    mech = _hunt("gdi", kernel="numpy")
    ok = gdi.feasible
    from penalopt.mechanisms.hunt import leg_geometry

    geom = leg_geometry(x[ok])
    phi, converged, _ = mech.solve_closure(x[ok], geom)
    points, _ = mech.platform_points(x[ok], geom)
    tips = mech.crank_tip(x[ok], geom, phi)
    far = np.maximum(np.linalg.norm(points, axis=-1), np.linalg.norm(tips, axis=-1)).max(axis=(1, 2))
    assert converged.all() and np.all(far <= reach[ok] * (1 + 1e-12))
    assert np.all(far >= 0.5 * reach[ok])  # not a vacuous bound: the robot fills a good part of it


def test_the_hunt_front_runs_and_its_gdi_end_beats_g(tmp_path):
    """configs/hunt-front.yaml on a 3×3×3 grid (243 poses) with a small budget: the front's best GDI is
    at least G's (NSGA-II starts from G, and the front keeps the best GDI it meets), and its smallest
    design is smaller than G. About 4 s of CPU."""
    study = _study(HUNT, ["mechanism.options.grid=3", "optimizer.pop_size=16", "optimizer.max_evaluations=320",
                          "optimizer.polish_evaluations=40"])
    result = run_study(study, tmp_path / "run")
    f_g = study.multi.objective.reference_values()
    X, F = _front(result.folder, study.mechanism.parameter_names, ["gdi", "envelope"])
    assert len(F) >= 2
    g_alone = _hunt("gdi").evaluate(study.objective.reference[None, :])  # G's GDI, single-objective
    assert f_g[0] == pytest.approx(g_alone.value[0], rel=1e-12)
    assert F[:, 0].max() >= f_g[0] and F[:, 1].min() < f_g[1]
    # the front's values are the mechanism's, design by design
    np.testing.assert_allclose(F[:, 0], _hunt("gdi").evaluate(X).value, rtol=1e-12)
    np.testing.assert_allclose(F[:, 1], _hunt("envelope").evaluate(X).value, rtol=1e-12)
    s = result.summary
    assert s["front"]["extremes"]["gdi"]["values"]["gdi"] == F[:, 0].max()
    assert [o["sense"] for o in s["objectives"]] == ["max", "min"] and s["objectives"][1]["unit"] == "mm"
