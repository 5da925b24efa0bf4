"""A method that fails is its own rows (issue 19): a plug-in whose fit or reproduce raises,
returns None, a path that is not finite or of the wrong shape, kills its process or hangs
gives its training group's episodes crash rows with the reason; the job goes on with the
other methods and groups, and the report lists them under Failures. Fits and episodes have a
time limit (``--fit-timeout``, ``--episode-timeout``)."""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from experiments import rail
from experiments.cli import parse_method_specs
from experiments.data import rail as rail_data
from experiments.protocols import rail as protocol_rail
from experiments.protocols.paths import path_problem
from experiments.protocols.rail import FitTask, run_fits
from experiments.running.executor import local_executor, run_tasks
from mcelmap import Constraint

DATA = Path(os.environ.get(rail_data.ENV_VAR, Path(__file__).parents[3] / "shared/data/rail"))
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"no RAIL data at {DATA}")
TESTS = Path(__file__).resolve().parents[1]


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _task(method: str, n_constraints: int = 2) -> FitTask:
    (spec,) = parse_method_specs(method)
    rng = np.random.default_rng(0)
    demos = tuple(np.cumsum(rng.standard_normal((30, 3)), axis=0) for _ in range(3))
    ends = tuple((Constraint(0, d[0]), Constraint(-1, d[-1])) for d in demos[:n_constraints])
    return FitTask(spec, demos, 0, ends, n_nodes=20)


@pytest.mark.parametrize(
    ("method", "fault"),
    [
        ("faulty_methods:RaisesInFit",
         "fit raised ValueError: the demonstrations are too short"),
        ("faulty_methods:RaisesInReproduce", "reproduce raised RuntimeError: no path"),
        ("faulty_methods:ReturnsNone", "reproduce returned None"),
        ("faulty_methods:NanPath", "path has NaN"),
        ("faulty_methods:InfPath", "path has inf"),
        ("faulty_methods:FlatPath", "path has shape (20, 2), expected (M, 3)"),
        ("faulty_methods:ExitsInFit", "fit: worker exited with status 3"),
    ],
)  # fmt: skip
def test_each_way_a_method_fails_is_its_reason(method, fault):
    good, bad = run_fits([_task("plugin_methods:StraightLine"), _task(method)],
                         local_executor(2, 60))  # fmt: skip
    assert good.model is not None and not good.fault
    assert all(isinstance(good.path(i), np.ndarray) for i in range(2))
    assert [bad.path(i) for i in range(2)] == [fault, fault]


def test_a_fit_that_hangs_is_stopped_at_its_time_limit():
    started = time.monotonic()
    (hung, good) = run_fits([_task("faulty_methods:SleepsInFit"), _task("cartesian")],
                            local_executor(1, 2))  # fmt: skip
    assert hung.fault == "fit timed out after 2 s" and hung.model is None
    assert math.isnan(hung.seconds)
    assert good.model is not None and not good.fault  # the next fit ran on a new worker
    assert time.monotonic() - started < 30


def test_the_fits_run_outside_the_job_process():
    (outcome,) = run_fits([_task("faulty_methods:ExitsInFit")])
    assert outcome.fault == "fit: worker exited with status 3"  # and we are still here


def test_path_problems():
    assert path_problem(np.zeros((5, 3)), 3) == ""
    assert path_problem(None, 3) == "reproduce returned None"
    assert path_problem(np.zeros((1, 3)), 3) == "path has 1 point, expected at least 2"
    assert path_problem(np.zeros(6), 3) == "path has shape (6,), expected (M, 3)"
    assert path_problem(np.zeros((4, 3)), 2) == "path has shape (4, 3), expected (M, 2)"
    assert "not an array" in path_problem({"a": 1}, 3)


def _sleep_task(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


def test_a_task_past_its_time_limit_is_killed_and_the_rest_run():
    results, crashes = {}, {}
    started = time.monotonic()
    run_tasks(_sleep_task, [0.0, 3600.0, 0.1, 0.2], 2, results.__setitem__,
              crashes.__setitem__, timeout=1.5)  # fmt: skip
    assert crashes == {1: "timed out after 1.5 s"}
    assert results == {0: 0.0, 2: 0.1, 3: 0.2}
    assert time.monotonic() - started < 20


@needs_data
def test_failing_methods_are_their_own_rows_and_the_job_goes_on(tmp_path, capsys):
    out = tmp_path / "reach"
    methods = ("plugin_methods:StraightLine,faulty_methods:RaisesInFit,"
               "faulty_methods:ExitsInFit,faulty_methods:ReturnsNone,faulty_methods:NanPath,"
               "faulty_methods:FlatPath")  # fmt: skip
    argv = ["--skill", "reach", "--smoke", "--mode", "kinematic", "--method", methods,
            "--data-dir", str(DATA), "--out", str(out), "--jobs", "2"]  # fmt: skip
    assert rail.main(argv) == 0
    rows = {(r["method"], r["test_user"], r["demo"]): r for r in _rows(out / "results.csv")}
    reasons = {m: {r["reason"] for (k, *_), r in rows.items() if k == m}
               for m in {k for k, *_ in rows}}  # fmt: skip
    assert reasons == {
        "plugin_methods:StraightLine": {""},
        "faulty_methods:RaisesInFit": {
            "crashed: fit raised ValueError: the demonstrations are too short"},
        "faulty_methods:ExitsInFit": {"crashed: fit: worker exited with status 3"},
        "faulty_methods:ReturnsNone": {"crashed: reproduce returned None"},
        "faulty_methods:NanPath": {"crashed: path has NaN"},
        "faulty_methods:FlatPath": {"crashed: path has shape (100, 2), expected (M, 3)"},
    }  # fmt: skip
    assert len(rows) == 6 * protocol_rail.SMOKE_EPISODES
    for (method, *_), row in rows.items():
        assert row["crashed"] == ("False" if method.startswith("plugin") else "True")
    readme = (out / "README.md").read_text()
    failures = readme.split("## Failures", 1)[1]
    assert "fit raised ValueError" in failures and "path has NaN" in failures
    # the fit table has the fits that worked
    assert "| plugin_methods:StraightLine | StraightLine |" in readme
    # a rerun runs the failed groups again, not the good one
    capsys.readouterr()
    assert rail.main(argv) == 0
    assert f"{5 * protocol_rail.SMOKE_EPISODES} episodes run" in capsys.readouterr().out


@needs_data
def test_a_fit_past_fit_timeout_gives_timed_out_rows(tmp_path):
    out = tmp_path / "reach"
    argv = [sys.executable, "-m", "experiments.rail", "--skill", "reach", "--smoke", "--mode",
            "kinematic", "--method", "faulty_methods:SleepsInFit,plugin_methods:StraightLine",
            "--data-dir", str(DATA), "--out", str(out), "--jobs", "2", "--fit-timeout", "2"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(TESTS), *filter(None, [os.environ.get("PYTHONPATH")])])}  # fmt: skip
    started = time.monotonic()
    # cwd: outside the checkout, so the job imports the installed package, as a user's does
    done = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert time.monotonic() - started < 200
    rows = _rows(out / "results.csv")
    slept = [r for r in rows if r["method"] == "faulty_methods:SleepsInFit"]
    assert {r["reason"] for r in slept} == {"crashed: fit timed out after 2 s"}
    assert all(r["crashed"] == "True" for r in slept)
    assert {r["crashed"] for r in rows if r["method"].startswith("plugin")} == {"False"}


@pytest.mark.parametrize("flag", ["--fit-timeout", "--episode-timeout"])
def test_a_bad_time_limit_is_a_one_line_error(flag, capsys):
    with pytest.raises(SystemExit) as info:
        rail.main(["--skill", "reach", flag, "-1"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and flag in err


def test_a_two_sample_demonstration_is_crash_rows_not_a_traceback(tmp_path, capsys):
    from test_experiments.test_data_rail import write_rail_file

    def two_samples(processed, raw, variables):
        for key in ("time", "pos", "vel", "acc"):
            processed[0][key] = processed[0][key][:2]

    root = tmp_path / "rail"
    write_rail_file(root / "REACHING" / "1.mat", n_demos=2, seed=1, edit=two_samples)
    write_rail_file(root / "REACHING" / "2.mat", n_demos=2, seed=2)
    out = tmp_path / "out"
    argv = ["--skill", "reach", "--mode", "kinematic", "--method", "mc-elmap,dmp",
            "--data-dir", str(root), "--out", str(out), "--jobs", "1", "--group", "placement"]
    assert rail.main(argv) == 0
    rows = _rows(out / "results.csv")
    mc = [r for r in rows if r["method"] == "mc-elmap" and r["placement"] == "0"]
    assert mc and all(r["crashed"] == "True" for r in mc)
    assert all(r["reason"].startswith("crashed: fit raised DemonstrationError: ") for r in mc)
    assert "2 samples" in mc[0]["reason"]


@pytest.mark.parametrize(
    ("method", "problem"),
    [("NanPath", "path has NaN"), ("ReturnsNone", "reproduce returned None"),
     ("FlatPath", "path has shape (20, 1), expected (M, 2)")],
)  # fmt: skip
def test_a_lasa_reproduction_that_is_no_path_is_its_reason(method, problem):
    import faulty_methods

    from experiments.protocols import lasa as protocol_lasa

    demos = protocol_lasa.load_shape("GShape")
    model = getattr(faulty_methods, method)(n_nodes=20).fit(demos)
    with pytest.raises(protocol_lasa.BadPath) as info:
        protocol_lasa.reproduce_and_score(model, demos, "paper")
    assert str(info.value) == problem


def test_a_ray_task_past_its_limit_is_stopped_by_its_alarm():
    from experiments.running.ray_executor import TaskTimedOut, _one_blas_thread

    started = time.monotonic()
    with pytest.raises(TaskTimedOut, match="timed out after 0.5 s"):
        _one_blas_thread(_sleep_task, 3600.0, 0.5)
    assert time.monotonic() - started < 5
    assert _one_blas_thread(_sleep_task, 0.1, 5.0) == 0.1  # the alarm is off after a task
    time.sleep(0.2)


@pytest.mark.slow
def test_a_ray_task_past_its_limit_is_a_timed_out_crash_and_the_rest_run():
    pytest.importorskip("ray")
    from experiments.running.ray_executor import run_tasks_on_ray

    results, crashes = {}, {}
    # time.sleep: a function Ray's workers can import (they do not see the tests' folder)
    run_tasks_on_ray(time.sleep, [0.0, 3600.0, 0.1], "local", results.__setitem__,
                     crashes.__setitem__, num_cpus=2, timeout=3)  # fmt: skip
    assert crashes == {1: "timed out after 3 s"}
    assert results == {0: None, 2: None}


@needs_data
def test_a_signal_during_the_fits_is_one_line_and_status_130(tmp_path):
    import signal

    out = tmp_path / "reach"
    argv = [sys.executable, "-m", "experiments.rail", "--skill", "reach", "--smoke", "--mode",
            "kinematic", "--method", "faulty_methods:SleepsInFit", "--data-dir", str(DATA),
            "--out", str(out), "--jobs", "1"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(TESTS), *filter(None, [os.environ.get("PYTHONPATH")])])}  # fmt: skip
    job = subprocess.Popen(argv, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and job.poll() is None:  # until the fit's worker runs
        children = subprocess.run(["pgrep", "-P", str(job.pid)], capture_output=True, text=True)
        if children.stdout.strip():
            break
        time.sleep(0.2)
    time.sleep(1.0)
    job.send_signal(signal.SIGINT)
    _, err = job.communicate(timeout=30)
    assert job.returncode == 130, err
    lines = [line for line in err.splitlines() if not line.startswith("fits:")]
    assert "Traceback" not in err and lines[-2].startswith("interrupted (SIGINT) while planning")
    assert lines[-1].strip().startswith("python -m experiments.rail")  # the command to start again


def _collect_garbage(_: int) -> str:
    import gc

    gc.collect()  # a worker's own collection, as any allocation-heavy fit triggers
    return "done"


def test_a_worker_never_runs_the_finalisers_of_the_parents_garbage():
    """The hang of the slow tests after a Ray run: a forked worker that collected the parent's
    garbage ran a finaliser waiting on a lock of a parent thread it does not have."""
    import gc
    import threading

    held, release = threading.Lock(), threading.Event()

    def hold() -> None:
        with held:
            release.wait(30)

    holder = threading.Thread(target=hold, daemon=True)
    holder.start()
    time.sleep(0.05)

    class WaitsOnTheLock:
        def __del__(self):
            with held:
                pass

    gc.disable()
    try:
        garbage = WaitsOnTheLock()
        garbage.cycle = garbage
        del garbage  # now cyclic garbage, collected by the next collection
        results, crashes = {}, {}
        run_tasks(_collect_garbage, [0], 1, results.__setitem__, crashes.__setitem__, "gc",
                  timeout=10)  # fmt: skip
    finally:
        release.set()
        holder.join()
        gc.enable()
        gc.collect()
    assert results == {0: "done"} and not crashes
