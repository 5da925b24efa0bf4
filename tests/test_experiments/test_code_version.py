"""experiments.running.code_version: what makes a row stale. The sources of this package, of
every plug-in a run uses, and the versions of the packages that compute a row."""

from __future__ import annotations

import sys

import pytest

from experiments.running import code_version as versions
from experiments.running.code_version import code_version, plugin_modules


@pytest.fixture
def fresh():
    """code_version() recomputed for each call (a new process would compute it afresh)."""
    versions.code_version.cache_clear()
    yield lambda *plugins: (versions.code_version.cache_clear(), code_version(tuple(plugins)))[1]
    versions.code_version.cache_clear()


def test_editing_a_plug_in_changes_the_version(tmp_path, monkeypatch, fresh):
    module = tmp_path / "my_method_plugin.py"
    module.write_text("class Mean:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    base = fresh()
    before = fresh("my_method_plugin")
    assert before != base
    module.write_text("class Mean:\n    scale = 2\n")
    assert fresh("my_method_plugin") != before
    assert fresh() == base  # the plug-in is the run's, not every run's


def test_a_plug_in_package_counts_whole(tmp_path, monkeypatch, fresh):
    package = tmp_path / "my_methods"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "helpers.py").write_text("SCALE = 1\n")
    (package / "mean.py").write_text("from my_methods.helpers import SCALE\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = fresh("my_methods.mean")
    (package / "helpers.py").write_text("SCALE = 2\n")  # a helper the plug-in imports
    assert fresh("my_methods.mean") != before


def test_another_version_of_a_computing_package_changes_the_version(monkeypatch, fresh):
    before = fresh()
    real = versions.metadata.version
    monkeypatch.setattr(versions.metadata, "version",
                        lambda name: "0.0.1" if name == "mujoco" else real(name))  # fmt: skip
    assert fresh() != before


def test_the_plug_ins_of_a_run():
    from envs import get_skill

    assert plugin_modules(["mc-elmap", "plugin_methods:StraightLine", "pkg.mod:Thing"]) == (
        "pkg.mod", "plugin_methods")  # fmt: skip
    assert plugin_modules(["cartesian"], get_skill("press")) == ()
    hover = get_skill("hover_skill:HOVER")
    assert plugin_modules([], hover) == ("hover_skill",)
    assert "hover_skill" in sys.modules


def test_a_plug_in_that_cannot_be_located_is_an_error(fresh):
    with pytest.raises(ValueError, match="cannot locate its source"):
        fresh("no_such_plugin_module_here")
