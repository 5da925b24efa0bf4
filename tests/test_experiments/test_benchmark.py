"""experiments.protocols.benchmark: the full benchmark, defined once in benchmark.toml, is what
the RAIL job writes to reports/ by default, what the rebuild runs and what the sweep runs."""

from __future__ import annotations

from pathlib import Path

from experiments import rail, rebuild
from experiments.protocols import benchmark
from experiments.protocols.letters import LetterProtocol
from experiments.protocols.rail import GROUPINGS, RailProtocol
from experiments.protocols.sweep import load_sweep, sweep_file
from mcelmap.baselines import ALL_METHODS


def test_the_benchmark_holds_the_main_new_user_and_letter_runs():
    folders = [str(folder) for _, folder in benchmark.full_runs()]
    assert folders == [f"reports/rail/{name}" for name in (
        "press", "push", "reach", "write", "press_new_users", "push_new_users", "write_RShape")]
    main = benchmark.full_runs()[0][0]
    assert isinstance(main, RailProtocol) and main.groupings == GROUPINGS
    assert tuple(m.spec for m in main.methods) == ALL_METHODS and main.users is None
    assert isinstance(benchmark.full_runs()[-1][0], LetterProtocol)


def test_each_full_run_parses_back_into_its_protocol_and_folder():
    for protocol, folder in benchmark.full_runs():
        parsed, options = rail.parse_options(benchmark.job_arguments(protocol))
        assert parsed == protocol
        assert options.out == folder  # the job's default --out is the report folder


def test_a_run_off_the_benchmark_goes_to_a_run_folder():
    protocol, _ = benchmark.full_runs()[0]
    other = RailProtocol(**{**protocol.__dict__, "seed": 1})
    assert benchmark.report_folder(other) is None
    assert rail.default_out(other).parts[:2] == ("runs", "rail")


def test_the_rebuild_runs_every_full_run_into_its_folder():
    steps = rebuild.rail_steps([])
    outs = [step[step.index("--out") + 1] for step in steps if "--out" in step]
    assert outs == [str(folder) for _, folder in benchmark.full_runs()]
    assert steps[-1] == ["summary"]


def test_the_shipped_sweep_is_the_benchmark():
    assert sweep_file("benchmark") == benchmark.BENCHMARK_FILE
    assert load_sweep(sweep_file("benchmark")).protocols == benchmark.benchmark().protocols
    assert load_sweep(Path(benchmark.BENCHMARK_FILE)).out == Path("runs/sweep/benchmark")
