"""Shared helpers of the tests of envs: headless MuJoCo and a tiny RAIL reader.

RAIL data: where :mod:`data_dirs` found it (``tests/conftest.py`` exports it as
``$MCELMAP_RAIL_DIR``).
"""

import os
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import data_dirs
import numpy as np
import pytest
import scipy.io

os.environ.setdefault("MUJOCO_GL", "egl")

RAIL_DIR = data_dirs.RAIL_DIR or Path("no RAIL data")


@dataclass(frozen=True)
class Demo:
    """One preprocessed RAIL demonstration.

    Attributes:
        pos: (T, 3) end-effector positions, m, robot base frame.
        time: (T,) s.
        obj: (7,) object pose, position m + quaternion xyzw.
        raw_quat: (N, 4) xyzw end-effector orientations of the raw recording.
    """

    pos: np.ndarray
    time: np.ndarray
    obj: np.ndarray
    raw_quat: np.ndarray


@cache
def load_user(skill: str, user: int) -> tuple[Demo, ...]:
    """All demonstrations of ``user`` for ``skill`` (e.g. "PRESSING")."""
    if data_dirs.RAIL_DIR is None:
        pytest.skip(data_dirs.WHY_NO_DATA)
    path = RAIL_DIR / skill / f"{user}.mat"
    if not path.is_file():
        raise FileNotFoundError(
            f"RAIL file {path} not found: set MCELMAP_RAIL_DIR to the RAIL data directory"
        )
    mat = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    raws = np.atleast_1d(mat["datasetRaw"])
    return tuple(
        Demo(
            pos=np.asarray(demo.pos, dtype=float),
            time=np.asarray(demo.time, dtype=float),
            obj=np.atleast_2d(demo.obj)[0].astype(float),
            raw_quat=np.asarray(raw.pos, dtype=float)[:, 3:7],
        )
        for demo, raw in zip(np.atleast_1d(mat["dataset"]), raws, strict=True)
    )


def load_demo(skill: str, user: int, index: int) -> Demo:
    """Demonstration ``index`` of ``user`` for ``skill``."""
    return load_user(skill, user)[index]


@pytest.fixture(scope="session")
def demo():
    """``demo(skill, user, index)`` -> :class:`Demo`."""
    return load_demo


@pytest.fixture(scope="session")
def user_demos():
    """``user_demos(skill, user)`` -> all of the user's :class:`Demo`."""
    return load_user
