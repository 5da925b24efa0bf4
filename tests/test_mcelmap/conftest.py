"""Fixtures of the tests of mcelmap: NShape, and every method fitted to it (cached).

This folder mirrors the package, one test file per module, but is not named ``mcelmap``:
pytest puts ``tests/`` on ``sys.path``, where a folder ``mcelmap`` without ``__init__.py``
is a namespace package that Python prefers to an editable install's finder, so ``import
mcelmap`` would find the tests instead of the package. No ``__init__.py`` here either: the
test files' basenames are unique, and ``synthetic`` comes from ``tests/`` as before."""

from __future__ import annotations

import pytest

from mcelmap.baselines import PathMethod, make_method


@pytest.fixture(scope="module")
def nshape(lasa):
    return lasa("NShape")


@pytest.fixture(scope="module")
def fitted(nshape):
    """fitted(name): the method fitted to NShape with 100 nodes (cached; reproduce does not
    modify it)."""
    cache: dict[str, PathMethod] = {}

    def get(name: str) -> PathMethod:
        if name not in cache:
            cache[name] = make_method(name, n_nodes=100).fit(nshape)
        return cache[name]

    return get
