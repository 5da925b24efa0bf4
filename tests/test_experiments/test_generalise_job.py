"""The generalisation job end to end (slow): a small suite, its report, bit-for-bit reruns on
other worker counts and on Ray, resumption."""

from __future__ import annotations

import csv

import pytest
from data_dirs import RAIL_DIR, needs_rail_data

from experiments import generalise
from experiments.protocols import perturbation

pytestmark = [pytest.mark.slow, needs_rail_data]
TIMING = {"fit_seconds", "episode_seconds"}


def _argv(out, *more):
    return ["--skill", "press", "--smoke", "--method", "cartesian,dmp", "--axes", "start,shift",
            "--start", "20", "--shift", "5", "--data-dir", str(RAIL_DIR), "--out", str(out),
            *more]  # fmt: skip


def _rows(out) -> list[dict]:
    with open(out / "results.csv", newline="") as handle:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(handle)]


def test_a_small_suite_reports_curves_with_intervals_and_reruns_bit_for_bit(
    tmp_path, capsys, monkeypatch
):
    monkeypatch.chdir(tmp_path)  # Ray's workers import from here: the installed package
    out = tmp_path / "press"
    assert generalise.main(_argv(out, "--jobs", "2", "--record", str(tmp_path / "g.rrd"))) == 0
    assert (tmp_path / "g.rrd").stat().st_size > 0
    rows = _rows(out)
    # 2 methods x 2 episodes x (the unperturbed level and one level of two axes)
    assert len(rows) == 2 * 2 * 3
    assert {r["axis"] for r in rows} == {perturbation.NONE, "start", "shift"}
    assert all(set(perturbation.COLUMNS) <= set(r) for r in rows)
    moved = [r for r in rows if r["axis"] == "start"]
    assert all(abs(sum(float(r[f"offset_{c}"]) ** 2 for c in "xyz") ** 0.5 - 0.2) < 1e-9
               for r in moved)  # fmt: skip
    readme = (out / "README.md").read_text()
    assert "## Paired comparisons" in readme and "McNemar" in readme
    assert "| none | 20 cm | area (95% CI) |" in readme
    assert "/2 (" in readme  # every k/n with its interval
    assert (out / "curves_start.png").stat().st_size > 0
    assert (out / "curves_shift.png").stat().st_size > 0

    capsys.readouterr()
    assert generalise.main(_argv(out, "--jobs", "1")) == 0
    assert "0 of 12 episodes run (12 already done)" in capsys.readouterr().out

    again = tmp_path / "again"
    assert generalise.main(_argv(again, "--jobs", "1")) == 0
    assert _rows(again) == rows

    on_ray = tmp_path / "ray"
    assert generalise.main(_argv(on_ray, "--executor", "ray", "--jobs", "2")) == 0
    assert _rows(on_ray) == rows


def test_summary_aggregates_the_skills(tmp_path):
    assert generalise.main(_argv(tmp_path / "press", "--jobs", "2")) == 0
    assert generalise.main(["summary", "--reports", str(tmp_path)]) == 0
    index = (tmp_path / "README.md").read_text()
    assert "holds up furthest" in index and "| press | start tip moved |" in index
