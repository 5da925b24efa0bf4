"""No artefacts under perturbation: a start moved 5 cm does not make a reproduction much longer.

For press, push and reach, the models of the first three start-pose groups (placement 0, all
users) reproduce from each of four demonstrations' own start and from it moved 5 cm in three
random directions, goal kept. Every method that ``--method all`` runs tuned (and the faces of
MC-Elmap) keeps every moved path within 1.5 times the length of the unmoved one. The untuned
ProMP (``promp/default``, exact conditioning on the learnt rank-deficient covariance) does
not, as ``docs/baselines.md`` explains: it is measured here so the note's figure stays true.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from data_dirs import RAIL_DIR, needs_rail_data

from envs.skills import get_skill
from experiments.data.rail import load_skill
from experiments.protocols.rail import training_groups
from mcelmap import Constraint, ConvergenceWarning
from mcelmap.baselines import METHODS, MOVEMENT_PRIMITIVES_AVAILABLE, PER_NODE_METHODS, make_method

OFFSET = 0.05  # m
LIMIT = 1.5


def length(path: np.ndarray) -> float:
    """The length (m) of a path (M, 3)."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def moved_start_ratios(model, demos: list[np.ndarray], rng: np.random.Generator) -> np.ndarray:
    """Per demonstration of the first four and random direction of three, the length of the
    path from its start moved by OFFSET over that of the path from its own start."""
    ratios = []
    for demo in demos[:4]:
        own = length(model.reproduce([Constraint(0, demo[0]), Constraint(-1, demo[-1])]))
        for _ in range(3):
            direction = rng.normal(size=3)
            start = demo[0] + OFFSET * direction / np.linalg.norm(direction)
            moved = model.reproduce([Constraint(0, start), Constraint(-1, demo[-1])])
            ratios.append(length(moved) / own)
    return np.array(ratios)


@pytest.fixture(scope="module")
def groups():
    """skill -> the demonstrations' positions of its first three start-pose groups."""
    found = {}
    for skill in ("press", "push", "reach"):
        demos = load_skill(RAIL_DIR, get_skill(skill).data)
        grouped = training_groups(skill, demos, "start")
        found[skill] = [[d.pos for d in group] for group in list(grouped.values())[:3]]
    return found


@pytest.mark.slow
@needs_rail_data
@pytest.mark.parametrize("skill", ["press", "push", "reach"])
@pytest.mark.parametrize("name", [*METHODS, *PER_NODE_METHODS])
def test_a_start_moved_5_cm_keeps_the_path_within_1_5_times_its_length(groups, skill, name):
    if name.startswith("beta-only"):  # its EM cycles (mcelmap.weighting): a known warning
        warnings.simplefilter("ignore", ConvergenceWarning)
    rng = np.random.default_rng(0)
    for demos in groups[skill]:
        ratios = moved_start_ratios(make_method(name).fit(demos), demos, rng)
        assert ratios.max() <= LIMIT, f"{name} on {skill}: ratios {np.round(ratios, 2)}"


@pytest.mark.slow
@needs_rail_data
@pytest.mark.skipif(not MOVEMENT_PRIMITIVES_AVAILABLE, reason="needs movement_primitives")
def test_the_untuned_promp_swings_its_path_from_a_moved_start(groups):
    rng = np.random.default_rng(0)
    demos = groups["press"][0]
    ratios = moved_start_ratios(make_method("promp/default").fit(demos), demos, rng)
    assert np.median(ratios) > 2.0
