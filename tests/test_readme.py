"""The README's Python snippets run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
SNIPPETS = re.findall(r"```python\n(.*?)```", README, flags=re.DOTALL)


def test_the_readme_has_its_snippets():
    assert len(SNIPPETS) >= 2


@pytest.mark.parametrize("code", SNIPPETS, ids=[f"snippet-{k}" for k in range(len(SNIPPETS))])
def test_a_readme_snippet_runs_as_written(code, capsys):
    exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    printed = capsys.readouterr().out
    assert printed.strip() and "nan" not in printed.lower()


def test_the_readme_table_of_the_benchmark_is_the_benchmark_file():
    from experiments.protocols import benchmark

    assert benchmark.markdown_table() in README


def test_the_layout_table_names_every_folder_of_the_packages():
    root = Path(__file__).resolve().parents[1]
    layout = README.split("## Layout")[1].split("\n## ")[0]
    folders = [p for p in (root / "experiments").iterdir() if (p / "__init__.py").is_file()]
    for folder in folders:
        name = f"experiments/{folder.name}/"
        assert name in layout or f"`{folder.name}/`" in layout, name
    for top in ("mcelmap/", "envs/", "assets/", "experiments/", "reports/", "tests/"):
        assert f"`{top}`" in layout
