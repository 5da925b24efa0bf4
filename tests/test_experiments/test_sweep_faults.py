"""Bad sweep files and misbehaving methods in a sweep (issue 19): a file's relative folders are
relative to the file, a grid too large is refused in one line before it is expanded, each
distinct experiment runs once, data errors are one line, a method that fails is its own rows,
and a cluster that does not answer is given up on in one line within ``--connect-timeout``."""

from __future__ import annotations

import csv
import os
import socket
import sys
import time
from pathlib import Path

import pytest

from experiments import sweep
from experiments.data import rail as rail_data
from experiments.protocols.sweep import MAX_METHOD_SPECS, load_sweep

ROOT = Path(__file__).parents[2]
DATA = Path(os.environ.get(rail_data.ENV_VAR, ROOT.parent / "shared/data/rail"))
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"no RAIL data at {DATA}")


def _one_line_error(capsys, argv, code=2) -> str:
    with pytest.raises(SystemExit) as info:
        sweep.main(argv)
    assert info.value.code == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_relative_folders_are_relative_to_the_file(tmp_path, monkeypatch):
    (tmp_path / "sweeps").mkdir()
    path = tmp_path / "sweeps" / "s.toml"
    path.write_text("skills = ['reach']\nout = 'out'\ndata_dir = '../data'\n")
    monkeypatch.chdir(tmp_path / "sweeps")
    elsewhere = load_sweep(Path("s.toml"))
    assert (elsewhere.out, elsewhere.data_dir) == (Path("out"), Path("../data"))
    monkeypatch.chdir(ROOT)
    loaded = load_sweep(path)
    assert loaded.out == tmp_path / "sweeps/out"
    assert loaded.data_dir.resolve() == (tmp_path / "data").resolve()
    path.write_text("skills = ['reach']\nout = '/abs/out'\n")
    assert load_sweep(path).out == Path("/abs/out") and load_sweep(path).data_dir is None


def test_a_missing_data_dir_is_one_line_naming_the_file(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text("skills = ['reach']\ndata_dir = 'nowhere'\n")
    err = _one_line_error(capsys, [str(path), "--out", str(tmp_path / "out"), "--jobs", "1"])
    assert str(path) in err and "data_dir" in err and str(tmp_path / "nowhere") in err
    assert "--data-dir" not in err


def test_a_grid_too_large_is_refused_before_it_is_expanded(tmp_path, capsys):
    path = tmp_path / "big.toml"
    values = "[" + ", ".join(str(0.001 * (i + 1)) for i in range(1000)) + "]"
    path.write_text(f"[grid.mc-elmap]\nstretch_gain = {values}\nbend_gain = {values}\n")
    started = time.perf_counter()
    err = _one_line_error(capsys, [str(path)])
    assert time.perf_counter() - started < 5
    assert "1000 x 1000 = 1000000 combinations" in err and str(MAX_METHOD_SPECS) in err


def test_each_distinct_experiment_is_planned_once(tmp_path):
    path = tmp_path / "dup.toml"
    path.write_text("skills = ['reach', 'reach']\nseeds = [0, 0]\nusers = [1, 1, 2]\n"
                    "groups = ['start', 'start']\n"
                    "methods = ['mc-elmap:stretch_gain=2', 'mc-elmap:stretch_gain=2.0', "
                    "'cartesian', 'cartesian:n_nodes=50', 'cartesian:n_nodes=50']\n"
                    "[grid.mc-elmap]\nstretch_gain = [2, 3.0, 3]\n")  # fmt: skip
    (protocol,) = load_sweep(path).protocols
    assert [m.spec for m in protocol.methods] == [
        "mc-elmap:stretch_gain=2", "cartesian", "cartesian:n_nodes=50", "mc-elmap:stretch_gain=3.0"
    ]  # fmt: skip
    assert protocol.users == (1, 2) and protocol.groupings == ("start",)


@needs_data
def test_a_failing_method_is_its_own_rows_and_the_sweep_goes_on(tmp_path, capsys):
    path = tmp_path / "faulty.toml"
    out = tmp_path / "out"
    path.write_text("skills = ['reach']\nsmoke = true\nmode = 'kinematic'\n"
                    "methods = ['faulty_methods:RaisesInFit', 'faulty_methods:ExitsInFit', "
                    f"'cartesian']\nout = 'out'\ndata_dir = '{DATA}'\n")  # fmt: skip
    assert sweep.main([str(path), "--jobs", "2"]) == 0
    with open(out / "results.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    reasons = {r["method"]: r["reason"] for r in rows}
    assert reasons == {"faulty_methods:RaisesInFit": "crashed: fit raised ValueError: the "
                       "demonstrations are too short",
                       "faulty_methods:ExitsInFit": "crashed: fit: worker exited with status 3",
                       "cartesian": ""}  # fmt: skip
    assert "planning 1 RAIL protocols" in capsys.readouterr().err
    assert "fit raised ValueError" in (out / "reach" / "README.md").read_text()


@pytest.mark.parametrize("flag", ["--fit-timeout", "--episode-timeout", "--connect-timeout"])
def test_bad_time_limits_are_one_line(tmp_path, capsys, flag):
    path = tmp_path / "s.toml"
    path.write_text("skills = ['reach']\n")
    assert flag in _one_line_error(capsys, [str(path), flag, "-5"])


@pytest.mark.skipif(sys.platform != "linux", reason="Linux")
def test_an_address_that_is_not_ray_is_given_up_on_within_connect_timeout(tmp_path, capsys):
    pytest.importorskip("ray")
    path = tmp_path / "s.toml"
    path.write_text("skills = ['reach']\n")
    with socket.socket() as server:  # listens, accepts, never speaks Ray
        server.bind(("127.0.0.1", 0))
        server.listen(8)
        port = server.getsockname()[1]
        started = time.perf_counter()
        err = _one_line_error(capsys, [str(path), "--executor", "ray", "--address",
                                       f"127.0.0.1:{port}", "--connect-timeout", "5"])  # fmt: skip
        assert time.perf_counter() - started < 30
    # Ray before 2.61 retries such a head until the probe is killed at the limit; 2.61 fails
    # at once on its token handshake: either way one line naming the address.
    assert f"no Ray cluster answered at 127.0.0.1:{port} within 5 s" in err or (
        f"no Ray cluster at 127.0.0.1:{port}: ray.exceptions." in err
    )


@needs_data
def test_an_episode_two_runs_share_runs_once(tmp_path, capsys):
    path = tmp_path / "twice.toml"
    run = "skills = ['reach']\nsmoke = true\nmode = 'kinematic'\nmethods = ['cartesian']\n"
    path.write_text(f"out = 'out'\ndata_dir = '{DATA}'\n[[run]]\n{run}[[run]]\nname = 'again'\n"
                    f"{run}")  # fmt: skip
    assert sweep.main([str(path), "--jobs", "1"]) == 0
    captured = capsys.readouterr()
    assert "2 episodes planned" in captured.err and "2 episodes run" in captured.out
    with open(tmp_path / "out" / "results.csv", newline="") as handle:
        assert len(list(csv.DictReader(handle))) == 2
    assert (tmp_path / "out" / "reach_again" / "README.md").is_file()


def test_a_data_dir_without_the_data_is_one_line_naming_the_file(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    path = tmp_path / "s.toml"
    path.write_text("skills = ['reach']\ndata_dir = 'empty'\n")
    err = _one_line_error(capsys, [str(path), "--out", str(tmp_path / "out")], code=1)
    assert err.startswith(f"error: {path}: data_dir: {tmp_path / 'empty'} holds none of")
    assert "(from --data-dir)" not in err
