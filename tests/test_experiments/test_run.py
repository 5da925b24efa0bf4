"""experiments.running.run: the run layer's guarantees, once, against the Run object itself
(the jobs' end-to-end runs in tests/test_experiments/test_job_faults.py check each job uses it)."""

from __future__ import annotations

import csv
import json

import pytest

from experiments.running.code_version import code_version
from experiments.running.executor import Interrupted
from experiments.running.results import ResultsTable
from experiments.running.run import Run, RunInterrupted, crash_reason, is_crash

COLUMNS = ("item", "code_version", "value", "crashed", "reason")
KEYS = ("item", "code_version")
VERSION = code_version()


def _table(tmp_path) -> ResultsTable:
    return ResultsTable(tmp_path / "results.csv", COLUMNS, KEYS, is_crash=is_crash)


def _run(tmp_path, **options) -> Run:
    return Run(_table(tmp_path), lambda row: (row["code_version"], int(row["item"])),
               "python -m experiments.fake --out x", "items", **options)  # fmt: skip


def _executor(results: dict, interrupt_after: int | None = None):
    """An executor that hands over ``results[task]`` (or a crash when it is an exception) in
    order, and stops like a Ctrl-C after ``interrupt_after`` results."""

    def execute(function, tasks, on_result, on_crash, desc):
        for index, task in enumerate(tasks):
            if interrupt_after is not None and index == interrupt_after:
                raise Interrupted("SIGINT", index, len(tasks))
            outcome = results[task]
            if isinstance(outcome, Exception):
                on_crash(index, str(outcome))
            else:
                on_result(index, outcome)

    return execute


def _rows(path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _go(run: Run, tasks, results, interrupt_after=None):
    def finished(_i, value):
        run.table.add({"item": value[0], "code_version": VERSION, "value": value[1]})

    def crashed(i, reason):
        run.table.add({"item": tasks[i], "code_version": VERSION, "crashed": True,
                       "reason": crash_reason(reason)})  # fmt: skip

    run.execute(lambda t: t, tasks, _executor(results, interrupt_after), "test", finished, crashed)


def test_rows_are_added_at_once_and_a_crash_is_its_own_row(tmp_path):
    run = _run(tmp_path)
    _go(run, [1, 2, 3], {1: (1, "a"), 2: RuntimeError("worker died"), 3: (3, "c")})
    rows = run.finish()
    assert [(r["item"], r["value"], r["crashed"]) for r in rows] == [
        ("1", "a", ""), ("2", "", "True"), ("3", "c", "")]  # fmt: skip
    assert rows[1]["reason"] == "crashed: worker died"
    assert run.ran == 3 and _rows(tmp_path / "results.csv") == rows


def test_a_rerun_skips_finished_rows_reruns_crashes_and_force_reruns_all(tmp_path, caplog):
    first = _run(tmp_path)
    _go(first, [1, 2], {1: (1, "a"), 2: RuntimeError("boom")})
    first.finish()
    again = _run(tmp_path)
    keys = [again.table.key({"item": i, "code_version": VERSION}) for i in (1, 2, 3)]
    assert again.pending(keys) == [1, 2]  # item 1 is done; the crash and the new item run
    assert "1 of 3 items are already in" in caplog.text
    assert _run(tmp_path, force=True).pending(keys) == [0, 1, 2]


def test_an_interrupt_keeps_every_finished_row_and_says_how_to_resume(tmp_path):
    run = _run(tmp_path)
    with pytest.raises(RunInterrupted) as stop:
        _go(run, [3, 1, 2], {3: (3, "c"), 1: (1, "a"), 2: (2, "b")}, interrupt_after=2)
    message = str(stop.value)
    assert message.startswith("interrupted (SIGINT): 2 of 3 items finished and kept in")
    assert message.endswith("Resume with:\n  python -m experiments.fake --out x")
    assert stop.value.exit_status == 130
    assert [r["item"] for r in _rows(tmp_path / "results.csv")] == ["1", "3"]  # saved in order


def test_rows_of_other_code_are_kept_unless_dropped_and_never_reported(tmp_path):
    table = _table(tmp_path)
    with table:
        table.add({"item": 1, "code_version": "older", "value": "x"})
    run = _run(tmp_path)
    _go(run, [1], {1: (1, "a")})
    assert [r["code_version"] for r in run.finish()] == [VERSION]
    assert run.other_versions == 1 and len(_rows(tmp_path / "results.csv")) == 2
    dropping = _run(tmp_path, drop_other_versions=True)
    dropping.finish()
    assert [r["code_version"] for r in _rows(tmp_path / "results.csv")] == [VERSION]


def test_an_older_jobs_column_goes_with_its_last_row(tmp_path):
    path = tmp_path / "results.csv"
    path.write_text("item,code_version,config\n1,older,0\n")
    run = _run(tmp_path, drop_other_versions=True)
    _go(run, [1], {1: (1, "a")})
    assert "config" in run.table.all_columns
    run.finish()
    assert list(_rows(path)[0]) == list(COLUMNS)


def test_run_info_records_the_counts(tmp_path):
    run = _run(tmp_path)
    _go(run, [1, 2], {1: (1, "a"), 2: (2, "b")})
    run.finish()
    record = run.write_info(tmp_path, "rail", ["--skill", "press"], episodes=2)
    assert json.loads((tmp_path / "run.json").read_text()) == json.loads(json.dumps(record))
    assert (record["ran"], record["other_versions"], record["episodes"]) == (2, 0, 2)
    assert record["command"].endswith("experiments.rail --skill press")
