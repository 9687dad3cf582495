"""The Hunt platform on the workspace protocol (hunt_workspace.py) against the shipped model (hunt.py).

Two implementations of one model: hunt.py's numba kernel (poses ring by ring, its own
eigenvalue lanes for κ) and the engine's generic continuation with the protocol's dexterity
machinery (1/κ₂ of J, its angular columns weighted by LC, from J's Gram matrix, eight poses
side by side, or one-sided Jacobi where ill-conditioned). They must agree on every verdict,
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
    # the margin: both hunt.py's closed form ∏cos²γ/ε² − 1, least over all the poses, for every
    # finite design (assembly_margin); the same formula in another order of operations, so 1e-9
    # relative (observed 2e-13) with an absolute floor of 1e-9 where it crosses zero
    assert np.allclose(b.margin, a.margin, rtol=1e-9, atol=1e-9, equal_nan=True)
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


def test_the_closed_form_margin_and_the_probe_equal_the_shipped_kernel(pair):
    """assembly_margin gives hunt-workspace the capabilities of hunt's kernel: margin() and
    margin(at=) without Newton–Raphson, and the probe of a named pose first."""
    hunt, ws = pair
    assert ws.capabilities.probe and ws.capabilities.margin and ws.capabilities.margin_at
    x = sample(60, seed=11)
    (ma, qa), (mb, qb) = hunt.margin(x), ws.margin(x)
    assert np.allclose(mb, ma, rtol=1e-9, atol=1e-9)  # the same closed form (as above)
    # the pose where it is least: the same pose, or one whose margin ties it to the rounding
    mb_at_qa = ws.margin(x, at=qa)[0]
    assert np.allclose(mb_at_qa, mb, rtol=1e-9, atol=1e-9)
    at = np.random.default_rng(3).integers(-1, ws.u.shape[0], len(x))
    (ma, qa), (mb, qb) = hunt.margin(x, at=at), ws.margin(x, at=at)
    assert np.allclose(mb, ma, rtol=1e-9, atol=1e-9) and np.array_equal(qb[at >= 0], at[at >= 0])
    # the probe: the same verdicts as the whole sweep, at a fraction of its Newton–Raphson work
    # where the probed pose fails
    full = ws.evaluate(x, need_value=False)
    probe = np.where(full.feasible, -1, full.fail_index)
    probed = ws.evaluate(x, need_value=False, probe=probe)
    assert np.array_equal(probed.feasible, full.feasible)
    assert np.array_equal(probed.feasible, hunt.evaluate(x, need_value=False, probe=probe).feasible)
    assert np.array_equal(probed.fail_index, full.fail_index)
    assert np.allclose(probed.margin, full.margin, rtol=0, atol=0, equal_nan=True)  # it never depends on the sweep
    deep = ~full.feasible & (full.fail_index != ws.order[0])
    assert np.all(probed.nr_iterations[deep] <= full.nr_iterations[deep])
    assert (probed.nr_iterations[deep] < full.nr_iterations[deep]).sum() >= 5  # where the failure is not next to home


def test_the_margin_read_from_the_sweep_is_the_closed_form_pass_bit_for_bit(pair):
    """begin_margin gives each solved pose's closed-form margin from the terms of its Newton
    steps, and the engine reads those instead of a separate pass: evaluate's margin must be
    margin()'s exactly, whether the sweep solved every pose (a value asked), stopped at its first
    failure or began with the probe (so that some poses come from each source)."""
    _, ws = pair
    assert ws.begin_margin is not None
    x = sample(60, seed=13)
    alone = ws.margin(x)[0]
    full = ws.evaluate(x)
    assert 5 < full.feasible.sum() < len(x) - 5
    for got in (full, ws.evaluate(x, need_value=False),
                ws.evaluate(x, need_value=False, probe=np.where(full.feasible, -1, full.fail_index))):
        assert np.array_equal(got.margin, alone, equal_nan=True)  # the same operations: no tolerance


def test_a_feasibility_only_sweep_stops_at_its_first_failure(pair):
    _, ws = pair
    x = sample(120, seed=5)
    with_value, only = ws.run(x, need_value=True), ws.run(x, need_value=False)
    assert np.array_equal(with_value["feasible"], only["feasible"])
    assert np.array_equal(with_value["where"], only["where"])
    position = np.empty(ws.u.shape[0], dtype=int)
    position[ws.order] = np.arange(ws.u.shape[0])
    failed = np.flatnonzero(~only["feasible"] & (only["code"] == 4))  # conditioning: the loops had closed
    assert failed.size >= 2  # 2 of this sample fail the conditioning test (most fail Newton–Raphson)
    went_on = 0
    for i in failed:
        solved = ~np.isnan(only["v"][i]).any(axis=1)
        assert np.array_equal(solved, position <= position[only["where"][i]])  # up to the failure, in tree order
        went_on += (~np.isnan(with_value["v"][i]).any(axis=1)).sum() > solved.sum()
    assert went_on >= 1  # where a value is asked the sweep goes on to the next pose that does not close


def test_one_design_shared_among_threads_gives_the_one_thread_outputs_with_the_probe(pair, monkeypatch):
    """hunt-workspace at batch 1 (the simplex's case) shares one design's 1 125 poses among the
    threads; with the probe and the early stop too, every output is the one-thread sweep's."""
    import penalopt.engine.mechanism as engine_mechanism

    _, ws = pair
    x = sample(16, seed=9)
    probe = np.random.default_rng(2).integers(-1, ws.u.shape[0], len(x))

    def one_by_one(**kw):
        rows = [ws.run(x[i:i + 1], probe=probe[i:i + 1] if not kw.get("need_value", True) else None, **kw)
                for i in range(len(x))]
        return {key: np.concatenate([r[key] for r in rows]) for key in rows[0]}

    monkeypatch.setattr(engine_mechanism, "numba_threads", lambda: 1)
    alone = {nv: one_by_one(need_value=nv) for nv in (True, False)}
    monkeypatch.setattr(engine_mechanism, "numba_threads", lambda: 2)
    assert np.count_nonzero(ws._split(2)[1]) == 2
    for nv in (True, False):
        shared = one_by_one(need_value=nv)
        for key, value in alone[nv].items():
            assert np.array_equal(value, shared[key], equal_nan=True), (nv, key)
