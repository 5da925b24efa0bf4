"""experiments.rebuild: it makes every committed report, gives each step the data it needs, and
says (here) which files a rebuild cannot reproduce byte for byte, and why."""

from __future__ import annotations

import argparse
import fnmatch
import subprocess
from pathlib import Path

import pytest

from experiments import rebuild
from experiments.protocols import benchmark

ROOT = Path(__file__).resolve().parents[2]

#: What a rebuild reproduces of each committed file, by pattern (first match wins).
REPRODUCED = {
    "reports/*/results.csv": "every row and every cell but the timing columns (fit_seconds, "
    "episode_seconds, reproduce_seconds) and code_version, on the same kind of machine (another "
    "CPU moves the simulation's floats by about 1e-13, relative)",
    "reports/*/*/results.csv": "as above",
    "reports/*/run.json": "not byte for byte: provenance of the run (date, machine, wall times)",
    "reports/*/*/run.json": "as above",
    "reports/*.png": "redrawn from the same rows; the bytes depend on matplotlib's version",
    "reports/*/*.png": "as above (the RAIL figures need the episodes' plot data, which is not "
    "in git: a rebuild from a clone runs those episodes again to draw them)",
    "reports/*/*/*.png": "as above",
    "reports/*/README.md": "the same text but for the wall times and counts of the run",
    "reports/*/*/README.md": "as above",
    "reports/bench/*.json": "not byte for byte: timings of the machine that ran them",
}


def _step_outputs() -> list[str]:
    """The folders and files each step of a full rebuild writes, as patterns."""
    outputs = [f"{folder}/*" for _, folder in benchmark.full_runs()]
    outputs += [f"{folder}/*" for _, folder in benchmark.generalise_runs()]
    outputs += ["reports/rail/README.md", "reports/generalise/README.md", "reports/lasa/*",
                "reports/bench/*", "reports/quickstart.png"]  # fmt: skip
    return outputs


def _args(**changes) -> argparse.Namespace:
    base = dict(jobs=2, force=False, data_dir=Path("/data/rail"), mccb_dir=Path("/data/mccb"),
                only=rebuild.PARTS)  # fmt: skip
    return argparse.Namespace(**(base | changes))


def test_every_committed_report_is_made_by_a_step_and_says_what_is_reproduced():
    tracked = subprocess.run(["git", "-C", str(ROOT), "ls-files", "reports"], capture_output=True,
                             text=True, check=True).stdout.split()  # fmt: skip
    if not tracked:
        pytest.skip("not a git checkout")
    outputs = _step_outputs()
    for path in tracked:
        assert any(fnmatch.fnmatch(path, pattern) for pattern in outputs), f"no step makes {path}"
        assert any(fnmatch.fnmatch(path, pattern) for pattern in REPRODUCED), path


def test_every_step_gets_the_data_it_needs():
    commands = [command[3:] for _, command in rebuild.plan(_args())]
    for command in commands:
        if command[0] in ("experiments.rail", "experiments.generalise") and command[1] != "summary":
            assert command[command.index("--data-dir") + 1] == "/data/rail"
    assert ["experiments.bench", "sim", "--data-dir", "/data/rail"] in commands
    assert ["experiments.lasa", "mccb-check", "--mccb-dir", "/data/mccb"] in commands


def test_missing_data_is_one_line_before_any_step(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(rebuild, "run_step", lambda command: pytest.fail("a step ran"))
    code = rebuild.main(["--only", "lasa", "--mccb-dir", str(tmp_path / "none")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "--mccb-dir" in err


def test_the_data_are_found_once_as_absolute_paths(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    found = []
    monkeypatch.setattr(rebuild.rail_data, "find_or_download",
                        lambda flag: found.append(flag) or Path("rail"))  # fmt: skip
    monkeypatch.setattr(rebuild.mccb_reference, "resolve_reference_dir", lambda flag: Path("mccb"))
    args = _args(data_dir=None, mccb_dir=None)
    rebuild.find_data(args)
    assert found == [None] and args.data_dir == tmp_path / "rail"
    assert args.mccb_dir == tmp_path / "mccb"
