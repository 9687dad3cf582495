"""The journal (journal.py) on its own: its two sinks, its resume, its one best so far.

Batches here are made by hand (no mechanism), so what the journal gives back is checked
against the values put in.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from penalopt.errors import OutputError
from penalopt.journal import FileSink, Journal, MemorySink
from penalopt.optimizers.base import Problem, Termination
from penalopt.records import BestSoFar, EvaluationBatch
from penalopt.schema import EVALUATIONS, HISTORY

NAMES = ["x", "z"]


def _batch(designs, cost, feasible, reason=None) -> EvaluationBatch:
    """A batch of a minimised objective (value = cost), B' halfway to G = 0 where infeasible."""
    designs = np.asarray(designs, dtype=float)
    cost = np.asarray(cost, dtype=float)
    feasible = np.asarray(feasible, dtype=bool)
    n = len(designs)
    reason = np.array(reason if reason is not None else ["" if f else "loop_open@pose 3" for f in feasible],
                      dtype=object)
    border = np.where(feasible[:, None], np.nan, designs / 2)
    return EvaluationBatch(designs=designs, value=cost, cost=cost, raw_value=np.where(feasible, cost, np.nan),
                           feasible=feasible, reason=reason, border=border,
                           border_value=np.where(feasible, np.nan, cost / 3), distance=np.where(feasible, 0.0, 0.1),
                           nr_iterations=np.arange(n, dtype=np.int64), model_calls=np.full(n, 2, dtype=np.int64))


# floats whose repr is long or special, NaN, ±inf, a reason with a comma (quoted in the CSV)
BATCHES = [
    _batch([[0.1, 0.2], [1 / 3, -2e-300]], [0.7, np.inf], [True, False]),
    _batch([[5e-324, 1e300]], [0.1 + 0.2], [False], ["margin@leg 2, pose 7"]),
    _batch([[-0.0, 2.5], [1.0, 1.0], [3.0, 4.0]], [np.nan, 0.30000000000000004, -1.5], [False, True, True]),
]


def _fill(journal: Journal, batches=BATCHES) -> Journal:
    """One iteration per batch, its best value the running best."""
    for k, batch in enumerate(batches, start=1):
        journal.write_batch(batch)
        journal.write_iteration(k, journal.n, journal.best_so_far.cost, 0.25 * k)
    return journal


def test_the_file_and_the_memory_sink_give_back_the_same_records(tmp_path):
    on_disk = _fill(Journal(tmp_path, NAMES))
    on_disk.close()
    in_memory = _fill(Journal(None, NAMES))
    assert isinstance(on_disk.sink, FileSink) and isinstance(in_memory.sink, MemorySink)
    ev, hist = on_disk.evaluations_frame(), on_disk.history_frame()
    pd.testing.assert_frame_equal(ev, in_memory.evaluations_frame())
    pd.testing.assert_frame_equal(hist, in_memory.history_frame(), check_dtype=False)  # pandas reads ints as int64
    # the values come back as the floats put in, bit for bit (repr in the cells), NaN as NaN
    designs = np.vstack([b.designs for b in BATCHES])
    np.testing.assert_array_equal(ev[NAMES].to_numpy(), designs)
    np.testing.assert_array_equal(ev["cost"].to_numpy(), np.concatenate([b.cost for b in BATCHES]))
    assert list(ev["reason"]) == [r for b in BATCHES for r in b.reason]
    assert list(ev["evaluation"]) == list(range(6)) and list(ev["batch"]) == [0, 0, 1, 2, 2, 2]
    assert list(hist["iteration"]) == [1, 2, 3] and list(hist["evaluations"]) == [2, 3, 6]
    # and the memory sink's rows are the file's lines, cell for cell
    lines = (tmp_path / EVALUATIONS).read_text().splitlines()
    assert len(lines) == 1 + len(in_memory.sink.evaluations)
    assert (tmp_path / HISTORY).read_text().splitlines()[1:] == [",".join(r) for r in in_memory.sink.history]


def test_a_journal_in_memory_writes_nothing_and_cannot_resume(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _fill(Journal(None, NAMES)).close()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="in memory cannot resume"):
        Journal(None, NAMES, resume=True)


def test_a_file_journal_resumes_from_its_last_whole_iteration(tmp_path):
    journal = _fill(Journal(tmp_path, NAMES), BATCHES[:2])
    journal.write_batch(BATCHES[2])  # iteration 3 is cut short: its rows are written, its history row is not
    journal.close()
    with open(tmp_path / EVALUATIONS, "a") as fh:
        fh.write("6,3,3,0.5")  # and half a row, as a kill mid-write leaves it
    again = Journal(tmp_path, NAMES, resume=True)
    # the 3 whole rows of iteration 3 are discarded (the half row is no line at all)
    assert (again.replay_iterations, again.replay_rows, again.discarded_rows) == (2, 3, 3)
    assert len(again.replay) == 2
    for got, put in zip(again.replay, BATCHES[:2]):
        for field in ("designs", "cost", "value", "raw_value", "border", "border_value", "distance", "feasible"):
            np.testing.assert_array_equal(getattr(got, field), getattr(put, field), err_msg=field)
        assert list(got.reason) == list(put.reason)
    # the files are cut back to the two whole iterations
    assert len((tmp_path / EVALUATIONS).read_text().splitlines()) == 1 + 3
    assert len((tmp_path / HISTORY).read_text().splitlines()) == 1 + 2
    with pytest.raises(OutputError, match="other designs than the journal holds"):
        again.next_replayed(BATCHES[1].designs)  # the first recorded batch is BATCHES[0]
    again.close()


def _brute_best(costs: np.ndarray, mask: np.ndarray) -> int:
    """The index of the first lowest finite cost among the rows of ``mask``, -1 for none."""
    best, where = np.inf, -1
    for i, (c, ok) in enumerate(zip(costs, mask)):
        if ok and np.isfinite(c) and c < best:
            best, where = c, i
    return where


@pytest.mark.parametrize("seed", range(4))
def test_the_best_so_far_is_the_first_lowest_finite_cost_and_the_feasible_one_apart(seed):
    rng = np.random.default_rng(seed)
    journal = Journal(None, NAMES)
    costs, feasible, designs = [], [], []
    for _ in range(12):
        n = int(rng.integers(1, 5))
        c = rng.integers(-3, 4, n).astype(float)  # few values: ties within and across batches
        c[rng.random(n) < 0.15] = np.nan
        c[rng.random(n) < 0.15] = -np.inf  # a non-finite cost never counts, not even −inf
        f = rng.random(n) < 0.6
        x = rng.random((n, 2))
        journal.write_batch(_batch(x, c, f))
        costs.append(c), feasible.append(f), designs.append(x)
    costs, feasible, designs = np.concatenate(costs), np.concatenate(feasible), np.vstack(designs)
    i, k = _brute_best(costs, np.ones_like(feasible)), _brute_best(costs, feasible)
    assert journal.best["evaluation"] == i == journal.best_so_far.evaluation
    np.testing.assert_array_equal(journal.best_so_far.design, designs[i])
    assert journal.best["design"] == dict(zip(NAMES, designs[i].tolist()))
    assert journal.best_feasible["evaluation"] == k and journal.best_feasible_cost == costs[k]


def test_the_problem_reads_the_journals_best_and_keeps_none_of_its_own():
    journal = Journal(None, NAMES)

    def chain(designs):  # what run.EvaluationChain does: the journal records, the optimiser gets costs
        batch = _batch(designs, designs.sum(axis=1), np.ones(len(designs), dtype=bool))
        journal.write_batch(batch)
        return batch.cost

    problem = Problem(chain, np.zeros(2), np.ones(2), np.full(2, 0.5), Termination(), best=journal.best_so_far)
    problem.evaluate(np.array([[0.4, 0.4], [0.1, 0.2]]))
    problem.evaluate(np.array([[0.3, 0.1]]))
    assert problem.best is journal.best_so_far
    assert (problem.best_cost, problem.best_evaluation) == (journal.best_so_far.cost, 1)
    np.testing.assert_array_equal(problem.best_x, [0.1, 0.2])
    # given the journal's, the problem does not track on its own: costs the journal never saw change nothing
    silent = Problem(lambda d: d.sum(axis=1), np.zeros(2), np.ones(2), np.full(2, 0.5), Termination(),
                     best=BestSoFar())
    silent.evaluate(np.array([[0.1, 0.1]]))
    assert silent.best_x is None and silent.best_cost == np.inf
    # without one, it keeps its own, as an optimiser run on a bare function needs
    alone = Problem(lambda d: d.sum(axis=1), np.zeros(2), np.ones(2), np.full(2, 0.5), Termination())
    alone.evaluate(np.array([[0.4, 0.4], [0.1, 0.2]]))
    assert (alone.best_cost, alone.best_evaluation) == (pytest.approx(0.3, rel=1e-15), 1)
