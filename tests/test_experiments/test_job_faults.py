"""What the jobs guarantee end to end: each test is one guarantee of a job (issue 10).

(The library's guarantees on bad input and failed fits: tests/test_mcelmap/test_robustness.py;
the run layer's own: tests/test_experiments/test_run.py.)

Jobs:
1. results are keyed by episode identity: a run adds and replaces only its own rows, and
   rerunning the same command resumes (``--force`` reruns);
2. partial runs write to a run folder under ``runs/``, never over ``reports/``;
3. Ctrl-C and SIGTERM stop within 2 s keeping every finished row, print the command that
   resumes and exit 130; a second signal exits at once; killing the parent leaves no worker;
4. one episode's crash is that episode's row, and the sweep goes on;
6. bad output paths, seeds and letters are one-line errors before any work; repeated methods
   run once; ``--jobs`` is capped; results.csv has the permissions of the other outputs;
7. an episode whose arm did not follow the path is invalid, and an invalid episode is not a
   success.
"""

from __future__ import annotations

import csv
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from data_dirs import RAIL_DIR, needs_rail_data

from experiments import lasa, rail
from experiments.cli import parse_method_specs
from experiments.data import rail as rail_data
from experiments.protocols import rail as protocol_rail
from experiments.protocols.rail import GROUPINGS, SMOKE_EPISODES, RailProtocol
from experiments.running.executor import run_tasks
from experiments.running.outputs import RUNS_DIR
from experiments.running.results import ResultsTable

DATA = RAIL_DIR or Path("no RAIL data")
needs_data = needs_rail_data


def _read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


# ------------------------------------------------------------------ 1. keyed results, resume


def test_a_run_adds_and_replaces_only_its_own_rows(tmp_path):
    path = tmp_path / "results.csv"
    first = ResultsTable(path, ("k", "v", "code_version"), ("k", "code_version"))
    with first:
        for k in ("a", "b"):
            first.add({"k": k, "v": 1, "code_version": "old"})
    first.save()
    second = ResultsTable(path, ("k", "v", "code_version"), ("k", "code_version"))
    with second:
        second.add({"k": "b", "v": 2, "code_version": "old"})  # its own key: replaced
        second.add({"k": "a", "v": 3, "code_version": "new"})  # another code's row is kept
    second.save(order=lambda r: (r["code_version"], r["k"]))
    rows = _read_rows(path)
    assert [(r["k"], r["v"], r["code_version"]) for r in rows] == [
        ("a", "3", "new"), ("a", "1", "old"), ("b", "2", "old"),
    ]  # fmt: skip


def test_a_row_cut_off_by_a_kill_is_dropped_and_the_rest_kept(tmp_path, caplog):
    path = tmp_path / "results.csv"
    path.write_text("k,v\na,1\nb,2\nc,")  # the last row was being written when killed
    table = ResultsTable(path, ("k", "v"), ("k",))
    assert [r["k"] for r in table.rows] == ["a", "b"]
    assert "incomplete last line" in caplog.text


def test_rows_of_an_older_job_keep_their_columns(tmp_path):
    path = tmp_path / "results.csv"
    path.write_text("k,old_column\na,x\n")
    table = ResultsTable(path, ("k", "v"), ("k",))
    with table:
        table.add({"k": "b", "v": "1"})
    table.save()
    rows = _read_rows(path)
    assert rows == [{"k": "a", "v": "", "old_column": "x"}, {"k": "b", "v": "1", "old_column": ""}]


def _smoke(out: Path, *extra: str) -> list[str]:
    return ["--skill", "reach", "--smoke", "--mode", "kinematic", "--method", "cartesian",
            "--data-dir", str(DATA), "--out", str(out), "--jobs", "2", *extra]  # fmt: skip


@needs_data
def test_rerunning_the_same_command_resumes_and_force_reruns(tmp_path, capsys):
    out = tmp_path / "reach"
    assert rail.main(_smoke(out)) == 0
    first = _read_rows(out / "results.csv")
    assert len(first) == SMOKE_EPISODES
    assert f"{SMOKE_EPISODES} episodes run" in capsys.readouterr().out
    assert rail.main(_smoke(out)) == 0
    assert f"0 episodes run in 0.0 s, {SMOKE_EPISODES} already done" in capsys.readouterr().out
    assert _read_rows(out / "results.csv") == first
    assert rail.main(_smoke(out, "--force")) == 0
    again = _read_rows(out / "results.csv")
    assert len(again) == len(first)
    assert [r["episode_seconds"] for r in again] != [r["episode_seconds"] for r in first]


@needs_data
def test_a_run_with_other_settings_keeps_the_rows_it_did_not_make(tmp_path):
    out = tmp_path / "reach"
    assert rail.main(_smoke(out)) == 0
    assert rail.main(_smoke(out, "--seed", "1")) == 0
    rows = _read_rows(out / "results.csv")
    assert sorted({r["seed"] for r in rows}) == ["0", "1"]
    assert len(rows) == 2 * SMOKE_EPISODES
    readme = (out / "README.md").read_text()
    assert "cartesian [seed=0]" in readme and "cartesian [seed=1]" in readme


def test_a_crashed_row_is_not_done_and_runs_again(tmp_path):
    table = ResultsTable(tmp_path / "r.csv", ("k", "crashed"), ("k",))
    table.add({"k": "a", "crashed": True})
    table.add({"k": "b", "crashed": False})
    assert not table.done(("a",)) and table.done(("b",)) and not table.done(("c",))
    lasa_style = ResultsTable(tmp_path / "l.csv", ("k", "error"), ("k",),
                              is_crash=lambda r: r["error"].startswith("crashed:"))  # fmt: skip
    lasa_style.add({"k": "a", "error": "crashed: worker killed by SIGKILL"})
    assert not lasa_style.done(("a",))


def test_rows_of_other_code_are_dropped_only_when_asked(tmp_path):
    path = tmp_path / "results.csv"
    table = ResultsTable(path, ("k", "code_version"), ("k", "code_version"))
    for version in ("old", "new"):
        table.add({"k": "a", "code_version": version})
    assert table.drop_other_versions("new") == 1
    assert [r["code_version"] for r in table.rows] == ["new"]


@needs_data
def test_a_rerun_never_overwrites_an_earlier_recording(tmp_path):
    out, record = tmp_path / "reach", tmp_path / "reach.rrd"
    assert rail.main(_smoke(out, "--record", str(record))) == 0
    first = record.read_bytes()
    assert rail.main(_smoke(out, "--record", str(record), "--force")) == 0
    assert record.read_bytes() == first
    assert (tmp_path / "reach-2.rrd").stat().st_size > 0


# ------------------------------------------------------------------ 2. partial runs


def _protocol(**changes) -> RailProtocol:
    base = dict(skill="press", methods=parse_method_specs("all"), groupings=GROUPINGS)
    return RailProtocol(**(base | changes))


@pytest.mark.parametrize(
    "changes",
    [
        {"smoke": True},
        {"methods": parse_method_specs("mc-elmap")},
        {"users": (1, 2)},
        {"test_users": (7,)},
        {"groupings": ("start",)},
        {"seed": 1},
        {"placements": (0,)},
    ],
)
def test_partial_runs_write_to_a_run_folder(changes):
    assert rail.default_out(_protocol()) == Path("reports/rail/press")
    out = rail.default_out(_protocol(**changes))
    assert out.parts[:2] == (*RUNS_DIR.parts, "rail")
    assert rail.default_out(_protocol(**changes)) == out  # the same command resumes there


@needs_data
def test_a_smoke_run_never_touches_reports(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["--skill", "reach", "--smoke", "--mode", "kinematic", "--method", "cartesian",
            "--data-dir", str(DATA), "--jobs", "1"]  # fmt: skip
    assert rail.main(argv) == 0
    assert not (tmp_path / "reports").exists()
    (folder,) = (tmp_path / "runs" / "rail").iterdir()
    assert (folder / "results.csv").is_file() and (folder / "README.md").is_file()


def test_lasa_partial_runs_write_to_a_run_folder():
    args = lasa.build_parser().parse_args([])
    assert lasa.default_out(args, "paper") == Path("reports/lasa")
    args = lasa.build_parser().parse_args(["--protocol", "per-demo"])
    assert lasa.default_out(args, "per-demo") == Path("reports/lasa")
    for argv in (["--quick"], ["--shapes", "Line"], ["--methods", "cartesian"]):
        out = lasa.default_out(lasa.build_parser().parse_args(argv), "paper")
        assert out.parts[:2] == (*RUNS_DIR.parts, "lasa")


# ------------------------------------------------------------------ 3. interrupts (slow)


def _children(pid: int) -> set[int]:
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.add(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _job_argv(out: Path) -> list[str]:
    """A press sweep of 24 dynamic episodes (about 10 s on 2 cores)."""
    return [sys.executable, "-m", "experiments.rail", "--skill", "press", "--method",
            "cartesian", "--users", "1,2,3,4", "--data-dir", str(DATA), "--out", str(out),
            "--jobs", "2"]  # fmt: skip


def _start_job(out: Path) -> subprocess.Popen:
    argv = _job_argv(out)
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    # From outside the checkout: the installed package runs, as for a user.
    return subprocess.Popen(argv, cwd=out.parent, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip


def _running_job(out: Path, timeout: float = 120) -> tuple[subprocess.Popen, set[int]]:
    """The job of :func:`_job_argv`, started and waited for until a row is written; its
    worker processes."""
    job = _start_job(out)
    deadline = time.monotonic() + timeout
    path = out / "results.csv"
    while time.monotonic() < deadline:
        assert job.poll() is None, job.communicate()
        if path.exists() and path.read_text().count("\n") > 1:
            workers = _children(job.pid)
            assert workers
            return job, workers
        time.sleep(0.05)
    job.kill()
    pytest.fail(f"no row in {path} after {timeout} s")


@pytest.mark.slow
@needs_data
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_first_signal_stops_within_2_s_keeps_finished_rows_and_says_how_to_resume(tmp_path, signum):
    out = tmp_path / "press"
    job, workers = _running_job(out)
    sent = time.monotonic()
    job.send_signal(signum)
    _, err = job.communicate(timeout=10)
    assert time.monotonic() - sent < 2.5
    assert job.returncode == 130
    assert "Resume with:" in err and f"--out {out}" in err
    assert not any(_alive(w) for w in workers)
    rows = _read_rows(out / "results.csv")
    assert 1 <= len(rows) < 24 and all(r["crashed"] == "False" for r in rows)
    assert not (out / "README.md").exists()  # a partial run writes no report
    finished = int(err.split("interrupted (")[1].split("): ")[1].split(" of ")[0])
    assert finished == len(rows)


@pytest.mark.slow
@needs_data
def test_second_sigint_exits_at_once(tmp_path):
    out = tmp_path / "press"
    job, workers = _running_job(out)
    job.send_signal(signal.SIGINT)
    job.send_signal(signal.SIGINT)
    job.communicate(timeout=5)
    assert job.returncode == 130
    time.sleep(0.5)
    assert not any(_alive(w) for w in workers)
    assert len(_read_rows(out / "results.csv")) >= 1


@pytest.mark.slow
@needs_data
def test_killing_the_parent_leaves_no_worker_behind(tmp_path):
    job, workers = _running_job(tmp_path / "press")
    job.kill()
    job.communicate(timeout=5)
    deadline = time.monotonic() + 5
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers)


# ------------------------------------------------------------------ 4. crashes


def _task(x: int) -> int:
    if x == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    if x == 4:
        raise ValueError("four is bad")
    return 10 * x


def test_a_crashed_task_is_its_own_result_and_the_rest_run():
    results, crashes = {}, {}
    run_tasks(_task, list(range(8)), 2, results.__setitem__, crashes.__setitem__)
    assert results == {i: 10 * i for i in range(8) if i not in (2, 4)}
    assert crashes == {2: "worker killed by SIGKILL", 4: "exception: ValueError: four is bad"}


@pytest.mark.slow
@needs_data
def test_a_killed_worker_is_that_episodes_row_and_the_sweep_goes_on(tmp_path):
    out = tmp_path / "press"
    job, workers = _running_job(out)
    os.kill(_busiest(workers), signal.SIGKILL)
    _, err = job.communicate(timeout=180)
    assert job.returncode == 0, err
    rows = _read_rows(out / "results.csv")
    assert len(rows) == 24
    crashed = [r for r in rows if r["crashed"] == "True"]
    # A worker killed in the instant between two episodes loses no episode (the unit test
    # above covers the crash row deterministically); one killed while busy loses its episode.
    assert len(crashed) <= 1
    if crashed:
        assert crashed[0]["reason"] == "crashed: worker killed by SIGKILL"
    # The rerun runs the crashed episode again, and only it.
    rerun = subprocess.run(_job_argv(out), cwd=out.parent, capture_output=True, text=True,
                           timeout=180)  # fmt: skip
    assert rerun.returncode == 0, rerun.stderr
    assert f"{len(crashed)} episodes run" in rerun.stdout
    assert not any(r["crashed"] == "True" for r in _read_rows(out / "results.csv"))


def _busiest(pids: set[int]) -> int:
    """The process that used the most CPU over the next 0.2 s (a worker inside an episode)."""

    def cpu(pid: int) -> int:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return int(fields[11]) + int(fields[12])  # utime + stime, clock ticks

    before = {pid: cpu(pid) for pid in pids}
    time.sleep(0.2)
    return max(pids, key=lambda pid: cpu(pid) - before[pid])


# ------------------------------------------------------------------ 6. command line


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--out", "{file}"], "--out {file}: is a file, not a directory"),
        (["--out", "{file}/sub"], "--out {file}/sub: {file} is a file, not a directory"),
        (["--out", "/proc/mcelmap-test"], "--out /proc/mcelmap-test: cannot write there"),
        (["--record", "/proc/mcelmap-test/x.rrd"], "--record /proc/mcelmap-test/x.rrd: cannot"),
        (["--record", "{file}/x.rrd"], "{file} is a file, not a directory"),
        (["--seed", "-1"], "--seed must be in 0..4294967295, got -1"),
        (["--seed", "x"], "--seed: invalid int value"),
        (["--skill", "write", "--letter", "Omega"], "--letter: LASA has no shape 'Omega'"),
    ],
)
def test_bad_output_seed_and_letter_are_one_line_errors_before_any_work(
    tmp_path, monkeypatch, capsys, flags, message
):
    file = tmp_path / "a_file"
    file.write_text("x")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(protocol_rail, "plan", lambda *a: pytest.fail("fitting started"))
    monkeypatch.setattr(rail_data, "find_or_download", lambda *a: pytest.fail("data loaded"))
    flags = [f.format(file=file) for f in flags]
    skill = [] if "--skill" in flags else ["--skill", "press"]
    with pytest.raises(SystemExit) as info:
        code = rail.main([*skill, *flags])
        raise SystemExit(code)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert message.format(file=file) in err.strip().splitlines()[-1]  # one line says it all
    assert not (tmp_path / "runs").exists()


def test_a_method_given_twice_runs_once():
    specs = parse_method_specs("cartesian,mccb,cartesian")
    assert [s.spec for s in specs] == ["cartesian", "mccb"]


def _pid(_task) -> int:
    time.sleep(0.2)
    return os.getpid()


def test_jobs_are_capped_at_the_number_of_tasks():
    pids = {}
    run_tasks(_pid, [0, 1], 100, pids.__setitem__, lambda i, r: pytest.fail(r))
    assert len(set(pids.values())) <= 2


def test_results_csv_gets_the_permissions_of_the_other_outputs(tmp_path):
    previous = os.umask(0o022)
    try:
        table = ResultsTable(tmp_path / "results.csv", ("k",), ("k",))
        table.add({"k": "a"})
        table.save()
        (tmp_path / "README.md").write_text("x")
    finally:
        os.umask(previous)
    mode = stat.S_IMODE((tmp_path / "results.csv").stat().st_mode)
    assert mode == stat.S_IMODE((tmp_path / "README.md").stat().st_mode) == 0o644


# ------------------------------------------------------------------ 7. invalid episodes


@pytest.mark.slow
def test_a_path_the_arm_cannot_follow_is_invalid_and_not_a_success():
    import envs
    from experiments.data.rail import REFERENCE_OBJECT_POSITIONS

    target = np.array([*REFERENCE_OBJECT_POSITIONS["REACHING"][0], 0.0, 0.0, 0.0, 1.0])
    behind = np.linspace([-0.8, 0.0, 0.3], [0.5, -0.2, 0.25], 50)  # starts 0.8 m behind the base
    result = envs.run_episode(
        "reach", behind, target, demo_times=[np.linspace(0, 3, 50)], mode="kinematic"
    )
    assert result.completed and result.start.converged
    assert not result.valid and "IK failures" in result.invalid_reason
    assert not result.success


# The reasons envs.episode.validity names: tests/test_envs/test_episode.py.
