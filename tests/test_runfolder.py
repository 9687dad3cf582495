"""The reader of run folders (runfolder.py): journals of every layout, a growing history, the
folders a command is given, and the one reading that compare, report and plots share.

Journals are written here through the Journal from hand-made batches (no mechanism), so what
the reader gives back is checked against the values put in.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from penalopt.errors import OutputError
from penalopt.journal import Journal
from penalopt.records import EvaluationBatch
from penalopt.runfolder import Run, read_evaluations, read_front, read_last_iteration, read_runs, run_labels
from penalopt.schema import HISTORY, SUMMARY

from test_journal import BATCHES, NAMES, _fill


def test_a_journal_where_g_moves_is_read_with_its_reference_column(tmp_path):
    journal = Journal(tmp_path, NAMES, references=True)
    journal.write_reference(0, 0, np.array([0.5, 0.5]), 1.0)
    journal.write_batch(BATCHES[0])
    journal.write_iteration(1, 2, 0.7, 0.1)
    journal.write_reference(1, 2, np.array([0.1, 0.2]), 0.7)
    journal.write_batch(BATCHES[1])
    journal.write_iteration(2, 3, 0.3, 0.2)
    journal.close()
    ev = read_evaluations(tmp_path)
    assert list(ev["reference"]) == [0, 0, 1]  # the G in force with each evaluation
    np.testing.assert_array_equal(ev[NAMES].to_numpy(), np.vstack([b.designs for b in BATCHES[:2]]))


def test_a_multi_objective_journal_is_read_with_one_column_per_objective(tmp_path):
    objectives = ["torque", "velocity"]
    values = np.array([[0.2, -4.0], [np.nan, 5.0]])
    batch = EvaluationBatch(designs=np.array([[1.0, 2.0], [3.0, 4.0]]), value=values, cost=values * [1, -1],
                            raw_value=values, feasible=np.array([True, False]), reason=np.array(["", "x@y"], dtype=object),
                            border=np.full((2, 2), np.nan), border_value=np.full((2, 2), 0.5), distance=np.zeros(2),
                            nr_iterations=np.zeros(2, dtype=np.int64), model_calls=np.ones(2, dtype=np.int64))
    from penalopt.multiobjective import FrontJournal

    journal = FrontJournal(tmp_path, NAMES, objectives, np.array([1.0, 0.0]))
    journal.write_batch(batch)
    journal.close()
    ev = read_evaluations(tmp_path)
    assert "value" not in ev
    np.testing.assert_array_equal(ev[["value_torque", "value_velocity"]].to_numpy(), values)
    np.testing.assert_array_equal(ev[["cost_torque", "cost_velocity"]].to_numpy(), values * [1, -1])


def test_a_torn_row_is_not_read_and_another_header_is_refused(tmp_path):
    _fill(Journal(tmp_path, NAMES)).close()
    path = tmp_path / "evaluations.csv"
    with open(path, "a") as fh:
        fh.write("6,3,3,0.5,0.")  # half a row
    assert len(read_evaluations(tmp_path)) == 6
    path.write_text("evaluation,batch,iteration,x,value,oops\n")
    with pytest.raises(OutputError, match="not a penalopt evaluations journal"):
        read_evaluations(tmp_path)


def test_the_last_iteration_of_a_growing_history(tmp_path):
    journal = Journal(tmp_path, NAMES)
    assert read_last_iteration(tmp_path) is None  # the header alone
    _fill(journal, BATCHES[:2])
    journal.flush()
    assert read_last_iteration(tmp_path) == {"iteration": 2.0, "evaluations": 3.0,
                                             "best_value": 0.30000000000000004, "wall_s": 0.5}
    with open(tmp_path / HISTORY, "a") as fh:
        fh.write("3,6,-1.")  # a row half written: the last whole one is still the answer
    assert read_last_iteration(tmp_path)["iteration"] == 2.0
    journal.close()
    assert read_last_iteration(tmp_path / "nowhere") is None


def _summary(folder, **extra):
    folder.mkdir(parents=True)
    data = {"format": "penalopt.summary/1", "study": "s", "mechanism": "ejector", "optimizer": "simplex",
            "objective": {"name": "max_torque", "sense": "min", "unit": "N·m"},
            "reference": {"design": {"x": 1.0, "z": 2.0}, "value": 0.3}, **extra}
    (folder / SUMMARY).write_text(json.dumps(data))
    return folder


def test_read_runs_finds_labels_and_checks_the_runs_it_is_given(tmp_path):
    a = _summary(tmp_path / "hunt" / "seed1")
    b = _summary(tmp_path / "ejector" / "seed1")
    runs = read_runs([tmp_path, b / SUMMARY])  # a folder holding runs, and a run named by its summary
    assert [r.folder for r in runs] == [b, a]  # sorted below tmp_path; b once
    assert [r.label for r in runs] == ["ejector/seed1", "hunt/seed1"] == run_labels([b, a])
    assert runs[0].parameters == ["x", "z"] and not runs[0].multi
    with pytest.raises(OutputError, match="not a multi-objective run"):
        runs[0].front()
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / SUMMARY).write_text(json.dumps({"format": "something/1"}))
    with pytest.raises(OutputError, match="junk.*not a penalopt summary"):
        read_runs([tmp_path])
    with pytest.raises(OutputError, match="empty.*no summary.json here or in any folder below"):
        read_runs([_empty(tmp_path / "empty")])


def _empty(folder):
    folder.mkdir()
    return folder


def test_a_front_file_is_read_by_its_objectives_and_a_missing_one_named(tmp_path):
    run = _summary(tmp_path / "r", front={"hypervolume": 1.0}, objectives=[{"name": "t", "sense": "min", "unit": ""},
                                                                          {"name": "v", "sense": "max", "unit": ""}])
    (run / "front.csv").write_text("evaluation,x,z,t,v\n4,1.0,2.0,0.25,-3e-5\n")
    rows, values = Run(run, "r", json.loads((run / SUMMARY).read_text())).front()
    assert rows == [{"evaluation": "4", "x": "1.0", "z": "2.0", "t": "0.25", "v": "-3e-5"}]
    np.testing.assert_array_equal(values, [[0.25, -3e-5]])
    with pytest.raises(OutputError, match=r"front.csv: not a front of the objectives t, w"):
        read_front(run, ["t", "w"])


def test_compare_and_report_read_the_same_runs_under_the_same_labels(tmp_path):
    pytest.importorskip("rich")
    from penalopt.compare import compare
    from penalopt.report import run_reports

    for study in ("hunt", "ejector"):
        _summary(tmp_path / study / "seed1", best={"design": {"x": 1.0, "z": 2.0}, "value": 0.2, "feasible": True})
    reports = run_reports([tmp_path])
    table = compare([tmp_path]).runs
    assert [r.label for r in reports] == list(table["run"]) == ["ejector/seed1", "hunt/seed1"]
    assert [str(r.folder) for r in reports] == list(table["folder"])
