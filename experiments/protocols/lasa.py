"""The paper's LASA experiment as a protocol: what is reproduced, against what, and scored how.

For each shape (7 demonstrations of 1000 points, mm) every method is fitted once to all seven
demonstrations and reproduces the shape with :data:`N_NODES` nodes. The protocol says from
where and against what:

* ``paper``: one reproduction, the initial node at the mean of the demonstrations' starts and
  the final node at the first demonstration's end (as the paper's code does); each metric is
  computed between that reproduction and every demonstration and averaged over the seven.
* ``per-demo`` (MCCB's protocol): the fitted model reproduces seven times, reproduction i
  pinned to demonstration i's first and last sample and scored against demonstration i
  alone; each metric is the mean over i.

Jerk is of a reproduction alone (averaged over the reproductions), taken as uniform in time
over a duration of 1. See :mod:`mcelmap.metrics` for the formulas. :func:`run_shape` gives one
results row per method (:data:`COLUMNS`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence

import numpy as np

from experiments.protocols.paths import path_problem
from experiments.reporting.fit_summary import FIT_COLUMNS, fit_summary, fitted_model
from mcelmap import Constraint
from mcelmap.baselines import PathMethod, make_method
from mcelmap.lasa import load_shape, own_end_constraints, paper_constraints
from mcelmap.metrics import angular_similarity, dtw, frechet, jerk, sse, swept_area

log = logging.getLogger(__name__)

N_NODES = 100
QUICK_SHAPES = ("NShape", "GShape", "Sine")
PROTOCOLS = ("paper", "per-demo")
PAIR_METRICS = {
    "frechet": frechet,
    "sse": sse,
    "angular": angular_similarity,
    "dtw": dtw,
    "swept_area": swept_area,
}
METRICS = (*PAIR_METRICS, "jerk")
#: ``fit_seconds``: the fit alone; ``reproduce_seconds``: all the row's reproductions (1 or
#: 7); ``node_x``/``node_y``: the reproduction (per-demo: the one of demonstration 1);
#: ``crashed``: the row of a shape whose worker crashed (its ``error`` says why).
COLUMNS = (
    "protocol", "shape", "method", "code_version", *METRICS, "fit_seconds", "reproduce_seconds",
    "n_paths",
    *FIT_COLUMNS, "n_iter", "converged", "error", *(f"node_{k}" for k in ("x", "y")), "crashed",
)  # fmt: skip
#: The columns that identify a row of a protocol's results.csv.
KEY_COLUMNS = ("protocol", "shape", "method", "code_version")


def protocol_cases(
    demos: Sequence[np.ndarray], protocol: str
) -> list[tuple[list[Constraint], list[np.ndarray]]]:
    """The reproductions a protocol asks for: (constraints, the demonstrations to score the
    reproduction against) per reproduction."""
    if protocol == "paper":
        return [(paper_constraints(list(demos)), list(demos))]
    if protocol == "per-demo":
        return [(own_end_constraints(demo), [demo]) for demo in demos]
    raise ValueError(f"unknown protocol {protocol!r}; choose from {', '.join(PROTOCOLS)}")


class BadPath(ValueError):
    """A reproduction that is not a path of the shape's points (None, NaN, inf, wrong shape)."""


def reproduce_and_score(
    model: PathMethod, demos: Sequence[np.ndarray], protocol: str
) -> tuple[dict[str, float], list[np.ndarray], float]:
    """Reproduce with the fitted ``model`` as ``protocol`` says and score: (metrics, the
    reproductions, seconds spent reproducing). Each pair metric is the mean over the
    reproductions of its mean over that reproduction's demonstrations."""
    paths, per_path = [], []
    seconds = 0.0
    for constraints, references in protocol_cases(demos, protocol):
        start = time.perf_counter()
        path = model.reproduce(constraints)
        seconds += time.perf_counter() - start
        problem = path_problem(path, np.asarray(demos[0]).shape[1])
        if problem:
            raise BadPath(problem)
        values = {
            m: np.mean([fn(path, ref) for ref in references]) for m, fn in PAIR_METRICS.items()
        }
        values["jerk"] = jerk(path)
        paths.append(path)
        per_path.append(values)
    scores = {m: float(np.mean([v[m] for v in per_path])) for m in METRICS}
    return scores, paths, seconds


def run_shape(shape: str, methods: tuple[str, ...], protocol: str = "paper") -> list[dict]:
    """Fit and score every method on one shape; one row per method (errors recorded)."""
    demos = load_shape(shape)
    rows = []
    for name in methods:
        row: dict = {"protocol": protocol, "shape": shape, "method": name, "error": ""}
        try:
            start = time.perf_counter()
            model = make_method(name, n_nodes=N_NODES).fit(demos)
            row["fit_seconds"] = time.perf_counter() - start
            scores, paths, row["reproduce_seconds"] = reproduce_and_score(model, demos, protocol)
        except Exception as exc:  # a failing method is a result of the experiment
            log.warning("%s on %s (%s) failed: %s", name, shape, protocol, exc)
            row["error"] = str(exc) if isinstance(exc, BadPath) else f"{type(exc).__name__}: {exc}"
            rows.append(row)
            continue
        row.update(scores)
        row["n_paths"] = len(paths)
        row.update(fit_summary(model))
        row["n_iter"] = getattr(fitted_model(model), "n_iter_", "")
        row["converged"] = getattr(fitted_model(model), "converged_", "")
        # The path itself, so the figures can be redrawn from the CSV alone.
        row["node_x"] = " ".join(f"{v:.6g}" for v in paths[0][:, 0])
        row["node_y"] = " ".join(f"{v:.6g}" for v in paths[0][:, 1])
        rows.append(row)
    return rows


