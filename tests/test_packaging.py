"""The install: what a wheel carries, and the commands a person finds."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_package_and_mjcf_file_goes_into_the_wheel():
    setuptools = PYPROJECT["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for top in ("mcelmap", "envs", "experiments")
        for p in (ROOT / top).rglob("__init__.py")
    }
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"
    mapped = {(ROOT / d).resolve() for d in setuptools["package-dir"].values()}
    xml_dirs = {p.parent.resolve() for p in (ROOT / "assets").rglob("*.xml")}
    assert xml_dirs <= mapped, f"MJCF folders not packaged: {sorted(xml_dirs - mapped)}"


def test_the_mcelmap_command_dispatches_to_every_job(tmp_path):
    from experiments.__main__ import COMMANDS

    assert PYPROJECT["project"]["scripts"]["mcelmap"] == "experiments.__main__:main"
    for name in COMMANDS:
        help_text = subprocess.run(
            [sys.executable, "-m", "experiments", name, "--help"],
            capture_output=True, text=True, cwd=tmp_path, timeout=60,
        )  # fmt: skip
        assert help_text.returncode == 0, help_text.stderr
        assert "usage:" in help_text.stdout


@pytest.mark.parametrize("module", ["experiments.bench", "experiments"])
def test_no_subcommand_prints_usage_and_exits_2(module, tmp_path):
    result = subprocess.run([sys.executable, "-m", module], capture_output=True, text=True,
                            cwd=tmp_path, timeout=60)  # fmt: skip
    assert result.returncode == 2
    assert "usage:" in result.stderr and "required" in result.stderr


def test_help_shows_every_default(capsys):
    from experiments import rail

    with pytest.raises(SystemExit):
        rail.main(["run", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for text in ("(default: 0)", "(default: dynamic)", "(default: down)", "(default: start)",
                 "(default: all)"):  # fmt: skip
        assert text in out
    assert "(default: None)" not in out and "(default: False)" not in out
