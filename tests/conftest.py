"""Shared fixtures: LASA demonstrations and small random problems."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.data.lasa import load_shape


@pytest.fixture(scope="session")
def lasa():
    """A cache of LASA shapes: lasa(name) -> list of 7 (1000, 2) arrays."""
    cache: dict[str, list[np.ndarray]] = {}

    def get(name: str) -> list[np.ndarray]:
        if name not in cache:
            cache[name] = load_shape(name)
        return cache[name]

    return get
