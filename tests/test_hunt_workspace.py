"""The Hunt platform on the workspace protocol (hunt_workspace.py) against the shipped model (hunt.py).

Two implementations of one model: hunt.py's numba kernel (poses ring by ring, its own
eigenvalue lanes for κ) and the engine's generic continuation with the protocol's dexterity
machinery (SVD of J with the angular columns weighted by LC). They must agree on every verdict,
on the failing pose, on the margin where the loops close and on the GDI.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import HUNT_G, HUNT_LOWER, HUNT_OPT, HUNT_UPPER
from penalopt.engine.tree import grid_tree
from penalopt.mechanisms import MECHANISMS, AssemblySettings, HuntPlatform
from penalopt.mechanisms.hunt import make_workspace

SETTINGS = AssemblySettings(eps={"det": 1e-3})  # configs/hunt.yaml's
HuntWorkspace = MECHANISMS.resolve("hunt-workspace")


@pytest.fixture(scope="module")
def pair():
    return HuntPlatform("gdi", SETTINGS, {}), HuntWorkspace("gdi", SETTINGS, {})


def sample(n: int, seed: int) -> np.ndarray:
    """G, the paper-size optimum, and designs on segments from G toward random points of the
    box (so that some close everywhere and some fail at home or on the way out)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(HUNT_LOWER, HUNT_UPPER, (n, 10))
    x[:, 9] = rng.uniform(1e-3, 0.05, n)  # LC over a range where κ varies, not the box's 1e-10 … 1
    t = rng.uniform(0.0, 1.0, (n, 1))
    return np.vstack([HUNT_G, HUNT_OPT, HUNT_G + t * (x - HUNT_G)])


def test_the_workspaces_are_the_same_poses_in_the_same_tree(pair):
    hunt, ws = pair
    ref = make_workspace(60.0, 5, [-15.0, 0.0, 15.0])
    assert np.array_equal(ws.u[:, :3], ref.offsets)
    assert np.all(ws.u[:, 5] == 0.0)
    expected = grid_tree((5, 5, 5, 3, 3), (2, 2, 2, 1, 1))
    assert np.array_equal(ws.parent, expected)


def test_verdicts_failing_poses_margins_and_gdi_equal_the_shipped_kernel(pair):
    hunt, ws = pair
    x = sample(40, seed=7)
    a, b = hunt.evaluate(x), ws.evaluate(x)
    assert 5 < a.feasible.sum() < len(x) - 5  # both kinds in the sample
    assert np.array_equal(a.feasible, b.feasible)
    assert np.array_equal(a.fail_index, b.fail_index)
    closed = np.isfinite(a.raw_value)
    assert np.array_equal(closed, np.isfinite(b.raw_value))
    # the same arithmetic in another order (scalar formulas against numpy's batched ones, an SVD
    # against hunt.py's eigenvalue iteration): 1e-9 relative on a GDI of O(10 %) is far above the
    # rounding (observed 5e-11 absolute) and far below any change of the model
    assert np.allclose(b.raw_value[closed], a.raw_value[closed], rtol=1e-9, atol=0)
    # the margins: hunt.py's ∏cos²γ/ε² − 1 and the engine's (∏|cos γ| − ε)/ε, least over the poses
    assert np.allclose((1 + b.margin[closed]) ** 2, 1 + a.margin[closed], rtol=1e-9)
    assert np.allclose(b.conditioning[closed], a.conditioning[closed], rtol=1e-9)  # the least ∏|cos γ|
    # the reasons name the same pose, by its coordinates here and by its index in hunt.py
    for i in np.flatnonzero(~a.feasible):
        code = a.reason[i].split("@")[0]
        assert b.reason[i] == f"{code}@{ws.labels[b.fail_index[i]]}"


def test_gdi_at_g_and_at_the_optimum_as_table_ii_reproduces_them(pair):
    _, ws = pair
    r = ws.evaluate(np.vstack([HUNT_G, HUNT_OPT]))
    assert r.feasible.all()
    # docs/hunt.md: 25.68 % at G, 58.715 % at penalopt's optimum (the paper: 26.45 and 58.12);
    # 0.01 points is the rounding of those tables
    assert r.value[0] == pytest.approx(25.68, abs=0.01)
    # the paper's rounded optimum gives 58.12 % in Table II and 58.61 % here (docs/hunt.md: the
    # reconstructed geometry is 0.49 points above the paper there), as hunt.py's test allows
    assert r.value[1] == pytest.approx(58.12, abs=1.0)
