"""The border search on [G, X] against a fine bisection: the cheap-margin search verified by the
model (and its fallback where the cheap margin lies), regula falsi on the model's margin, and the
Hunt kernel's margin and probe that they rely on."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import HUNT_G, HUNT_LOWER, HUNT_UPPER
from penalopt.mechanisms import AssemblySettings, HuntPlatform
from penalopt.mechanisms.base import Capabilities, MechanismResult
from penalopt.mechanisms.hunt_kernel import margin_designs
from penalopt.bracket import margin_root
from penalopt.penalty import PenalisedObjective, PenaltySettings

SETTINGS = AssemblySettings(eps={"det": 1e-3})


def hunt(**options) -> HuntPlatform:
    return HuntPlatform("gdi", SETTINGS, {"grid": 3, **options})  # 243 poses: cheap, same kernel


class CountingMargin(HuntPlatform):
    """The same model, counting the rows its margin is asked of: over all poses, or at one."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.full_rows = 0
        self.pose_rows = 0

    def margin(self, designs, at=None):
        if at is None:
            self.full_rows += len(designs)
        else:
            self.pose_rows += len(designs)
        return super().margin(designs, at=at)


class WithoutMargin(HuntPlatform):
    """The same model with its margin and probe hidden: the penalty falls back on halving."""

    capabilities = Capabilities(drawing=True)
    margin = None

    def evaluate(self, designs, need_value=True):
        res = super().evaluate(designs, need_value)
        return MechanismResult(res.feasible, res.value, res.raw_value, res.reason, res.nr_iterations, res.conditioning)


class WithoutCheapMargin(HuntPlatform):
    """The same model without its cheap margin: regula falsi on the model's own margin (the
    search of mechanisms that report a margin from ``evaluate`` only)."""

    capabilities = Capabilities(probe=True, drawing=True)
    margin = None


class LyingMargin(HuntPlatform):
    """The same model whose cheap margin lies: shifted by ``shift`` (moving its root off the
    border, to either side), or, with ``noise``, replaced by seeded noise of either sign;
    with ``some``, only for the designs whose zc is above 300 mm."""

    def __init__(self, *args, shift: float = 0.0, noise: bool = False, some: bool = False, **kwargs):
        super().__init__(*args, **kwargs)
        self.shift, self.noise, self.some = shift, noise, some
        self.rng = np.random.default_rng(7)

    def margin(self, designs, at=None):
        m, pose = super().margin(designs, at=at)
        lies = designs[:, 0] > 300.0 if self.some else np.ones(len(m), dtype=bool)
        if self.noise:
            m = np.where(lies, self.rng.normal(size=m.shape), m)
            return m, np.where(lies, self.rng.integers(-1, self.workspace.n_poses, m.shape), pose)
        return m + np.where(lies, self.shift, 0.0), pose


class LyingMarginAllPoses(LyingMargin):
    """A lying margin that can only be asked of all poses at once: the root is found on it alone."""

    capabilities = Capabilities(probe=True, margin=True, drawing=True)

    def margin(self, designs):
        return super().margin(designs)


def objective(mech, tol: float) -> PenalisedObjective:
    return PenalisedObjective(mech, HUNT_LOWER, HUNT_UPPER, PenaltySettings(reference=HUNT_G, bisection_tol=tol))


@pytest.fixture(scope="module")
def rays():
    """Infeasible designs inside the bounds whose ray from G crosses the border once (a scan of
    400 points says so), so that "the" border is well defined."""
    mech = hunt()
    x = np.random.default_rng(12).uniform(HUNT_LOWER, HUNT_UPPER, (40, 10))
    x = x[~mech.evaluate(x).feasible]
    ts = np.linspace(0.0, 1.0, 401)
    pts = HUNT_G + ts[None, :, None] * (x - HUNT_G)[:, None, :]
    ok = mech.evaluate(pts.reshape(-1, 10), need_value=False).feasible.reshape(len(x), len(ts))
    single = np.array([row[: np.argmin(row)].all() and not row[np.argmin(row):].any() for row in ok])
    assert single.sum() >= 15
    return x[single]


TOL = 1e-6


@pytest.fixture(scope="module")
def fine(rays):
    """The border of each ray to 1e-12 by plain halving on the model alone (no margin at all)."""
    return objective(WithoutMargin("gdi", SETTINGS, {"grid": 3}), 1e-12)(rays)


def assert_on_border(batch, fine, rays, tol=TOL):
    length = np.sqrt(np.sum(((rays - HUNT_G) / (HUNT_UPPER - HUNT_LOWER)) ** 2, axis=1))
    t_fast = 1.0 - batch.distance / length
    t_fine = 1.0 - fine.distance / length
    # B' lies on the feasible side within tol (scaled metric) of the border, which the 1e-12
    # bisection pins down to 1e-12; 1e-9 of slack covers the round-off of t·|X − G|
    gap = (t_fine - t_fast) * length
    assert np.all(gap >= -1e-9) and np.all(gap <= tol + 1e-9), gap
    assert np.all(hunt().evaluate(batch.border).feasible)
    # both B' are within tol of the border: the values differ by at most (|∂f/∂d| + s)·tol, and
    # the GDI moves by at most a few hundred % per unit of scaled distance near these borders
    np.testing.assert_allclose(batch.value, fine.value, rtol=0, atol=1000.0 * tol)


def test_border_is_within_tolerance_of_a_fine_bisection(rays, fine):
    mech = CountingMargin("gdi", SETTINGS, {"grid": 3})
    fast = objective(mech, TOL)(rays)
    assert_on_border(fast, fine, rays)
    # the cheap margin's border is the model's here: the call at X, then B' with its value and
    # the point just outside it (these rays are inside the bounds: no box exit)
    np.testing.assert_array_equal(fast.model_calls, 3)
    # the root is found on one pose's margin at a time: passes over all poses only for the margin
    # at G and to check each candidate root (3.4 per ray here), against ~10 with the root found on
    # the margin over all poses
    assert mech.full_rows <= 1 + 4 * len(rays), (mech.full_rows, len(rays))  # 122 for 36 rays
    assert mech.pose_rows >= 5 * len(rays)
    assert np.all(fast.margin_calls > 2) and np.all(fast.margin_calls <= 8 * (3 + 2 * 21)), fast.margin_calls
    halving = objective(WithoutMargin("gdi", SETTINGS, {"grid": 3}), TOL)(rays)
    assert_on_border(halving, fine, rays)
    assert halving.model_calls.min() >= 20  # log2(|X − G|/1e-6) halvings + X + the value at B'
    np.testing.assert_array_equal(halving.margin_calls, 0)


def test_regula_falsi_on_the_models_margin_is_within_tolerance(rays, fine):
    # a mechanism with a margin from evaluate() but no cheap one: today's model search
    rf = objective(WithoutCheapMargin("gdi", SETTINGS, {"grid": 3}), TOL)(rays)
    assert_on_border(rf, fine, rays)
    np.testing.assert_array_equal(rf.margin_calls, 0)
    halving = objective(WithoutMargin("gdi", SETTINGS, {"grid": 3}), TOL)(rays)
    assert rf.model_calls.mean() < halving.model_calls.mean() - 3, (rf.model_calls.mean(), halving.model_calls.mean())


@pytest.mark.parametrize("lie", [{"shift": 2.0}, {"shift": -0.5}, {"noise": True}],
                         ids=["root-outside", "root-inside", "noise"])
@pytest.mark.parametrize("kind", [LyingMargin, LyingMarginAllPoses])
def test_a_lying_cheap_margin_falls_back_on_the_model(rays, fine, lie, kind):
    # shift > 0 puts the cheap root on the infeasible side (the model refuses the inner point),
    # shift < 0 on the feasible side (the model accepts the outer point), noise anywhere: the
    # bracket keeps only what the model said, and the model search finishes it
    batch = objective(kind("gdi", SETTINGS, {"grid": 3}, **lie), TOL)(rays)
    assert_on_border(batch, fine, rays)
    assert np.all(batch.model_calls > 3)  # the verification failed and the search went on
    assert np.all(batch.margin_calls > 0)


def test_rows_of_a_batch_are_searched_independently(rays, fine):
    # half the rows have a lying cheap margin (their search falls back on the model), half not:
    # each row's answer is the one it gets alone, bit for bit, whatever else is in its batch
    obj = objective(LyingMargin("gdi", SETTINGS, {"grid": 3}, shift=-0.5, some=True), TOL)
    batch = obj(rays)
    lies = rays[:, 0] > 300.0
    assert 0 < lies.sum() < len(rays)
    assert np.all(batch.model_calls[lies] > 3) and np.all(batch.model_calls[~lies] == 3)
    assert_on_border(batch, fine, rays)
    for i in range(len(rays)):
        one = obj(rays[i:i + 1])
        for name in ("value", "distance", "model_calls", "margin_calls"):
            assert getattr(one, name)[0] == getattr(batch, name)[i], (i, name)


def test_margin_sign_is_feasibility():
    mech = hunt()
    x = np.vstack([HUNT_G, np.random.default_rng(3).uniform(HUNT_LOWER, HUNT_UPPER, (60, 10))])
    for need_value in (True, False):
        res = mech.evaluate(x, need_value=need_value)
        known = np.isfinite(res.margin)
        assert known.mean() > 0.9
        # ≥ 0 exactly where feasible (a mismatch is possible only within the NR tolerance of ε)
        np.testing.assert_array_equal(res.margin[known] >= 0, res.feasible[known])
        assert res.feasible.any() and not res.feasible.all()


def test_margin_is_continuous_along_a_ray(rays):
    # the search relies on it: the margin at nearby points differs by little, across the border too
    mech = hunt()
    x = rays[0]
    ts = np.linspace(0.0, 1.0, 2001)
    m = mech.evaluate(HUNT_G + ts[:, None] * (x - HUNT_G), need_value=False).margin
    assert np.all(np.isfinite(m))
    jumps = np.abs(np.diff(m))
    assert jumps.max() < 0.05 * (m.max() - m.min())


def test_probing_a_pose_first_changes_no_answer():
    # the probe is continued along its own chain of parents: the same NR root, the same verdict
    mech = hunt()
    rng = np.random.default_rng(4)
    x = np.vstack([HUNT_G, rng.uniform(HUNT_LOWER, HUNT_UPPER, (60, 10))])
    plain = mech.evaluate(x, need_value=False)
    for probe in (plain.fail_index, rng.integers(0, mech.workspace.n_poses, len(x))):
        probed = mech.evaluate(x, need_value=False, probe=probe)
        np.testing.assert_array_equal(probed.feasible, plain.feasible)
        np.testing.assert_array_equal(probed.margin >= 0, plain.margin >= 0)
    assert not plain.feasible.all() and plain.feasible.any()


def test_cheap_margin_is_the_models_margin():
    # the cheap pass must be the very function evaluate() reports (the same closed-form P over all
    # poses), for the search's sign tests to mean the model's margin; bit for bit, same arithmetic
    mech = hunt()
    x = np.vstack([HUNT_G, np.random.default_rng(5).uniform(HUNT_LOWER, HUNT_UPPER, (60, 10))])
    cheap, pose = mech.margin(x)
    for need_value in (True, False):
        np.testing.assert_array_equal(cheap, mech.evaluate(x, need_value=need_value).margin)
    assert np.all((pose >= 0) & (pose < mech.workspace.n_poses))
    # the pose reported is where the least P is: the margin of that pose alone is the design's
    ws = mech.workspace
    for i in (0, 7, 31):
        q = pose[i]
        alone, _ = margin_designs(x[i:i + 1], ws.offsets[q:q + 1].copy(), ws.rotations[q:q + 1].copy(),
                                  mech.eps["det"])
        assert alone[0] == cheap[i]
        # and asked at that pose, the margin is the design's too, its pose that pose
        at_q, where = mech.margin(x[i:i + 1], at=np.array([q]))
        assert at_q[0] == cheap[i] and where[0] == q
    # at any other pose the margin is at least the design's (the least over the poses), and equal
    # to that of a workspace of that one pose
    rng = np.random.default_rng(8)
    at = rng.integers(0, ws.n_poses, x.shape[0])
    at_m, where = mech.margin(x, at=at)
    np.testing.assert_array_equal(where, at)
    assert np.all(at_m >= cheap)
    for i in (3, 11, 40):
        q = at[i]
        alone, _ = margin_designs(x[i:i + 1], ws.offsets[q:q + 1].copy(), ws.rotations[q:q + 1].copy(),
                                  mech.eps["det"])
        assert alone[0] == at_m[i]


@pytest.mark.parametrize("name", ["linear", "curved", "cubic", "step", "kink"])
def test_margin_root_brackets_an_analytic_root(name):
    # margins with a known root r: the bracket returned holds it, is shorter than the tolerance,
    # has the margin's signs at its ends, and took at most about twice a bisection's steps
    r = np.array([0.3, 1e-4, 0.999, 0.5, 0.123456789])
    f = {"linear": lambda t, r: r - t,
         "curved": lambda t, r: 5e4 * (np.exp(-40.0 * t) - np.exp(-40.0 * r)),  # +5e4 at G, tiny near X
         "cubic": lambda t, r: (r - t) ** 3,
         "step": lambda t, r: np.where(t <= r, 1.0, -1.0) * (1e-3 + np.abs(r - t)),
         "kink": lambda t, r: np.where(t < r, 1e4 * (r - t), r - t)}[name]  # slopes 1e4 and 1
    tol = np.full(r.size, 1e-9)
    t_in, t_out, _i, steps, found = margin_root(lambda t, k: (f(t, r[k]), np.zeros(k.size, dtype=np.int64)),
                                                np.zeros(r.size), np.ones(r.size), f(0.0, r), f(1.0, r),
                                                np.zeros(r.size, dtype=np.int64), tol, 200)
    assert found.all()
    assert np.all(t_in <= r) and np.all(r <= t_out) and np.all(t_out - t_in <= tol)
    assert np.all(f(t_in, r) >= 0) and np.all(f(t_out, r) < 0)
    assert steps.max() <= 2 * 30 + 2, steps  # log2(1/1e-9) ≈ 30 halvings
    if name == "curved":  # a smooth margin: interpolation, far fewer steps than halving
        assert steps.max() <= 15, steps
    # a row not closed within max_steps is reported as not found (the model search takes it)
    *_, found5 = margin_root(lambda t, k: (f(t, r[k]), np.zeros(k.size, dtype=np.int64)), np.zeros(r.size),
                            np.ones(r.size), f(0.0, r), f(1.0, r), np.zeros(r.size, dtype=np.int64), tol, 5)
    np.testing.assert_array_equal(found5, steps <= 5)
