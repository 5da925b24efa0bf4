"""Sweep files: RAIL runs written in TOML, read into protocols.

A sweep file holds one run (its keys at the top level) or several (``[[run]]`` tables, each with
the run keys); ``out`` and ``data_dir`` are the file's own (top level). Every key is optional;
unknown keys and bad values are one-line errors (:class:`SweepFileError`) naming them::

    skills = ["press", "push", "reach", "write"]   # default: the four built-in skills
    methods = ["mc-elmap", "cartesian:stretch_gain=0.1"]   # specs as --method takes; "all"
    groups = ["start", "placement"]                # training groupings (default ["start"])
    seeds = [0, 1]                                 # default [0]
    users = [1, 2, 3, 4, 5, 6, 7, 8]               # training users (default: all present)
    test_users = [1, 2, 3, 4, 5, 6, 7, 8]          # default: the training users
    mode = "dynamic"                               # or "kinematic"
    orientation = "down"                           # or "demo"
    smoke = false                                  # the RAIL job's --smoke, per skill
    letter = "RShape"                              # a LASA letter on the board (skills = ["write"])
    name = "new_users"                             # a run's name: its reports' folder suffix
    out = "runs/sweep/mine"                        # default: runs/sweep/<file name>
    data_dir = "/data/rail"                        # default: $MCELMAP_RAIL_DIR or the download
    # (a relative out or data_dir is relative to the sweep file's folder)

    [grid.cartesian]                 # a parameter grid: one method spec per combination
    stretch_gain = [0.1, 1.0]
    bend_gain = [0.1, 1.0]

Each run crosses its skills with its seeds: one :class:`experiments.protocols.rail.RailProtocol`
per (skill, seed), or one :class:`experiments.protocols.letters.LetterProtocol` per seed for
a ``letter`` run. The file ``experiments/sweeps/benchmark.toml`` is the full benchmark
(:mod:`experiments.protocols.benchmark`).

Each distinct experiment runs once: repeated skills, groups, seeds and users count once, and
so do method specs that build the same method (``stretch_gain=2`` and ``stretch_gain=2.0``;
the first spelling is kept). A run's grid may give at most :data:`MAX_METHOD_SPECS` method
specs (the product of its lists' lengths, refused before it is expanded).
"""

from __future__ import annotations

import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from envs import UnknownSkillError, get_skill
from envs.skills import BUILT_IN
from experiments.cli import MethodSpec, format_value, parse_method_specs
from experiments.errors import UsageError
from experiments.protocols.letters import LetterProtocol
from experiments.protocols.rail import (
    DEFAULT_METHOD,
    DEFAULTS,
    GROUPINGS,
    MODES,
    ORIENTATIONS,
    RailProtocol,
)
from mcelmap.baselines import ALL_METHODS

#: The keys of one run and what each must be.
RUN_KEYS = {
    "skills": "a list of skill names",
    "methods": "a list of method specs (as --method takes them)",
    "groups": f"a list of groupings of {', '.join(GROUPINGS)}",
    "seeds": "a list of integers >= 0",
    "users": "a list of user ids (integers >= 1)",
    "test_users": "a list of user ids (integers >= 1)",
    "mode": f"one of {', '.join(MODES)}",
    "orientation": f"one of {', '.join(ORIENTATIONS)}",
    "smoke": "true or false",
    "letter": "the name of a LASA shape",
    "name": "a name (letters, digits, _ and -)",
    "grid": "tables of parameter lists, one per method: [grid.<method>]",
}
#: The keys of the file itself.
FILE_KEYS = {
    "out": "a folder",
    "data_dir": "a folder",
    "run": "a list of runs: [[run]] tables",
    "generalise": "a list of skill names, whose default generalisation suites the file runs",
}
KEYS = {**RUN_KEYS, **FILE_KEYS}

#: The most method specs one run of a sweep file may give (its ``methods`` and ``[grid]``
#: combinations): each is fitted per training group of every skill and seed.
MAX_METHOD_SPECS = 10_000

#: The sweep files shipped with the package, by name (``benchmark``).
SHIPPED = Path(__file__).resolve().parent.parent / "sweeps"


class SweepFileError(UsageError, ValueError):
    """A sweep file that cannot be read or holds a bad key or value."""


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep file: its name and its protocols, in order."""

    name: str
    protocols: tuple[RailProtocol | LetterProtocol, ...]

    def folder(self, protocol: RailProtocol | LetterProtocol) -> str:
        """The name of a protocol's report folder: ``<skill>[_<name>]``, or ``write_<letter>``."""
        if isinstance(protocol, LetterProtocol):
            return f"write_{protocol.letter}"
        return protocol.skill + (f"_{self.name}" if self.name else "")


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file (see the module doc)."""

    path: Path
    runs: tuple[SweepRun, ...]
    out: Path
    data_dir: Path | None
    #: The skills whose default generalisation suite
    #: (:func:`experiments.protocols.generalise.default_suite`) the file runs.
    generalise: tuple[str, ...] = ()

    @property
    def protocols(self) -> tuple[RailProtocol | LetterProtocol, ...]:
        return tuple(p for run in self.runs for p in run.protocols)


def sweep_file(text: str) -> Path:
    """The file ``text`` names: a path, or the name of a shipped sweep (``benchmark``)."""
    path = Path(text)
    shipped = SHIPPED / f"{text}.toml"
    return shipped if not path.exists() and shipped.is_file() else path


def _list_of(value, key: str, kind, check=lambda item: True) -> tuple:
    """The items of a list key, checked, each once (in order of first mention)."""
    if not isinstance(value, list) or not value:
        raise SweepFileError(f"{key}: expected {KEYS[key]}, got {value!r}")
    for item in value:
        if not isinstance(item, kind) or isinstance(item, bool) and kind is int or not check(item):
            raise SweepFileError(f"{key}: {item!r} is not {KEYS[key].removeprefix('a list of ')}")
    return tuple(dict.fromkeys(value))


def _grid_specs(grid) -> list[str]:
    """One method spec per combination of each ``[grid.<method>]`` table's parameter lists."""
    if not isinstance(grid, dict):
        raise SweepFileError(f"grid: expected {KEYS['grid']}, got {grid!r}")
    specs = []
    for method, params in grid.items():
        if not isinstance(params, dict) or not params:
            raise SweepFileError(f"grid.{method}: expected parameter = [values, ...] lines")
        for name, values in params.items():
            if not isinstance(values, list) or not values:
                raise SweepFileError(f"grid.{method}.{name}: expected a list of values, got "
                                     f"{values!r}")  # fmt: skip
        names = sorted(params)
        size = math.prod(len(params[n]) for n in names)
        if len(specs) + size > MAX_METHOD_SPECS:
            raise SweepFileError(f"grid.{method}: {' x '.join(str(len(params[n])) for n in names)}"
                                 f" = {size} combinations; a run may give at most "
                                 f"{MAX_METHOD_SPECS} method specs")  # fmt: skip
        for combination in itertools.product(*(params[n] for n in names)):
            values = zip(names, combination, strict=True)
            cells = ",".join(f"{n}={format_value(v)}" for n, v in values)
            specs.append(f"{method}:{cells}")
    return specs


def load_sweep(path: Path) -> Sweep:
    """Read and check a sweep file; raises :class:`SweepFileError` naming the key at fault."""
    try:
        raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise SweepFileError(f"{path}: cannot read it ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepFileError(f"{path}: not valid TOML ({exc})") from None
    unknown = sorted(set(raw) - set(KEYS))
    if unknown:
        raise SweepFileError(f"{path}: unknown key {unknown[0]!r}; the keys are "
                             f"{', '.join(KEYS)}")  # fmt: skip
    try:
        return _parse(Path(path), raw)
    except UsageError as exc:
        raise SweepFileError(f"{path}: {exc}") from None


def _parse(path: Path, raw: dict) -> Sweep:
    for key in ("out", "data_dir"):
        if key in raw and not isinstance(raw[key], str):
            raise SweepFileError(f"{key}: expected {KEYS[key]} (a string), got {raw[key]!r}")
    generalise = raw.get("generalise", [])
    if not isinstance(generalise, list) or not all(isinstance(s, str) for s in generalise):
        raise SweepFileError(f"generalise: expected {KEYS['generalise']}, got {generalise!r}")
    try:
        generalise = [get_skill(skill).name for skill in generalise]
    except UnknownSkillError as exc:
        raise SweepFileError(f"generalise: {exc}") from None
    tables = raw.get("run")
    if tables is None:
        runs = (_parse_run({k: v for k, v in raw.items() if k in RUN_KEYS}, path),)
    else:
        if not isinstance(tables, list) or not tables or set(raw) & set(RUN_KEYS):
            raise SweepFileError("run: expected [[run]] tables, and no run keys outside them")
        runs = tuple(_parse_run(_run_table(table, i), path) for i, table in enumerate(tables))
    folders = [(i, run.folder(p)) for i, run in enumerate(runs) for p in run.protocols]
    for folder in {f for _, f in folders}:
        owners = sorted({i + 1 for i, f in folders if f == folder})
        if len(owners) > 1:
            raise SweepFileError(f"name: runs {owners} both report to {folder}/; give them names")
    here = path.parent  # relative folders of the file are relative to its folder
    out = here / Path(raw["out"]).expanduser() if "out" in raw else Path("runs/sweep") / path.stem
    return Sweep(
        path=path,
        runs=runs,
        out=out,
        data_dir=here / Path(raw["data_dir"]).expanduser() if "data_dir" in raw else None,
        generalise=tuple(dict.fromkeys(generalise)),
    )


def _run_table(table, index: int) -> dict:
    if not isinstance(table, dict):
        raise SweepFileError(f"run {index + 1}: expected a [[run]] table, got {table!r}")
    unknown = sorted(set(table) - set(RUN_KEYS))
    if unknown:
        raise SweepFileError(f"run {index + 1}: unknown key {unknown[0]!r}; a run's keys are "
                             f"{', '.join(RUN_KEYS)}")  # fmt: skip
    return table


def _parse_run(raw: dict, path: Path) -> SweepRun:
    letter = raw.get("letter")
    default_skills = ["write"] if letter else [skill.name for skill in BUILT_IN]
    skills = _list_of(raw.get("skills", default_skills), "skills", str)
    try:
        skills = tuple(get_skill(s).name for s in skills)
    except UnknownSkillError as exc:
        raise SweepFileError(f"skills: {exc}") from None
    method_texts = list(_list_of(raw.get("methods", [DEFAULT_METHOD]), "methods", str))
    method_texts += _grid_specs(raw.get("grid", {}))
    methods = _methods(method_texts, "methods")
    users = _list_of(raw["users"], "users", int, lambda u: u >= 1) if "users" in raw else None
    test_users = raw.get("test_users")
    if test_users is not None:
        test_users = _list_of(test_users, "test_users", int, lambda u: u >= 1)
    for key, allowed in (("mode", MODES), ("orientation", ORIENTATIONS)):
        if key in raw and raw[key] not in allowed:
            raise SweepFileError(f"{key}: expected {KEYS[key]}, got {raw[key]!r}")
    if not isinstance(raw.get("smoke", DEFAULTS["smoke"]), bool):
        raise SweepFileError(f"smoke: expected true or false, got {raw['smoke']!r}")
    name = raw.get("name", "")
    if not isinstance(name, str) or not name.replace("_", "").replace("-", "").isalnum() and name:
        raise SweepFileError(f"name: expected {KEYS['name']}, got {name!r}")
    groups = _list_of(raw.get("groups", list(DEFAULTS["groupings"])), "groups", str,
                      lambda g: g in GROUPINGS)  # fmt: skip
    seeds = _list_of(raw.get("seeds", [DEFAULTS["seed"]]), "seeds", int, lambda s: 0 <= s < 2**32)
    mode, smoke = raw.get("mode", DEFAULTS["mode"]), raw.get("smoke", DEFAULTS["smoke"])
    if letter is not None:
        if not isinstance(letter, str) or skills != ("write",):
            raise SweepFileError(f"letter: expected {KEYS['letter']} with skills = ['write']")
        protocols = tuple(LetterProtocol.checked(letter, methods, seed, mode, smoke)
                          for seed in seeds)  # fmt: skip
    else:
        protocols = tuple(
            RailProtocol(skill=skill, methods=methods, groupings=groups, users=users,
                         test_users=test_users, seed=seed, mode=mode,
                         orientation=raw.get("orientation", DEFAULTS["orientation"]),
                         smoke=smoke)
            for skill in skills for seed in seeds
        )  # fmt: skip
    return SweepRun(name, protocols)


def _same_method(spec: MethodSpec) -> tuple[str, str]:
    """What makes two specs the same experiment: the name and the parameters, a whole number
    the same as its float (``2`` and ``2.0``; the checks allow a float only where the class
    takes a real number)."""

    def number(value):
        if isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, tuple | list):
            return [number(v) for v in value]
        return value

    params = {key: number(value) for key, value in spec.params}
    return spec.name, json.dumps(params, sort_keys=True, default=repr)


def _methods(texts: list[str], flag: str) -> tuple[MethodSpec, ...]:
    """The method specs of ``texts``, each distinct one once (:func:`_same_method`; the first
    spelling kept); each checked as ``--method`` checks it."""
    if len(texts) > MAX_METHOD_SPECS:
        raise SweepFileError(f"{flag}: {len(texts)} method specs; a run may give at most "
                             f"{MAX_METHOD_SPECS}")  # fmt: skip
    found: dict[tuple[str, str], MethodSpec] = {}
    for text in texts:
        for spec in parse_method_specs(text, flag, ALL_METHODS):
            found.setdefault(_same_method(spec), spec)
    return tuple(found.values())
