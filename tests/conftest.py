"""Shared fixtures: LASA demonstrations and small random problems; the RAIL data found once
(:mod:`data_dirs`) and exported as ``$MCELMAP_RAIL_DIR`` for every job a test runs."""

from __future__ import annotations

import os

# Headless rendering (envs.render, experiments.recording.video): before anything imports mujoco.
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from data_dirs import RAIL_DIR  # noqa: E402

from experiments.data.rail import ENV_VAR  # noqa: E402
from mcelmap.lasa import load_shape  # noqa: E402

if RAIL_DIR is not None:
    os.environ[ENV_VAR] = str(RAIL_DIR)


@pytest.fixture(scope="session")
def lasa():
    """A cache of LASA shapes: lasa(name) -> list of 7 (1000, 2) arrays."""
    cache: dict[str, list[np.ndarray]] = {}

    def get(name: str) -> list[np.ndarray]:
        if name not in cache:
            cache[name] = load_shape(name)
        return cache[name]

    return get
