"""The RAIL kinesthetic demonstrations (Rana et al., ICRA 2020): typed loading and download.

Layout of a data directory: ``<SKILL>/<user>.mat`` (MATLAB v5), SKILL in :data:`SKILLS`, users
1..10 in the full data set (1..8 in the workplace copy), plus a ``SHA256SUMS``. The project
never copies the files into the repository; it reads them from the directory found by
:func:`resolve_data_dir`: the ``--data-dir`` flag, else the environment variable
``MCELMAP_RAIL_DIR``, else the user cache directory filled by :func:`download`:
``$XDG_CACHE_HOME/mcelmap/rail``, or ``~/.cache/mcelmap/rail`` when XDG_CACHE_HOME is unset.

Each file holds the demonstrations of one user, preprocessed (``dataset``: trimmed, smoothed,
resampled to 1000 samples) and raw (``datasetRaw``, about 100 Hz). :func:`load_skill` returns one
:class:`Demonstration` per demonstration with both. Object placements (where the object
stands) alternate within a file: demonstrations 0, 2, 4 are placement 0 and 1, 3, 5
placement 1; WRITING has a single placement. Every problem with the data raises a
:class:`RailDataError` (a ValueError) naming the path and saying how to get good data.

Command line (wired into ``python -m experiments.rail download`` by :func:`add_download_arguments`
and :func:`run_download`): ``download [--dest DIR] [--base-url URL] [--checksums FILE]
[--no-progress]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import operator
import os
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any
from urllib.parse import quote

import numpy as np
import scipy.io
from tqdm import tqdm

from envs.skills import BUILT_IN
from experiments.data.download import (
    DEFAULT_TIMEOUT,
    ChecksumMismatchError,
    DownloadError,
    fetch_verified,
    format_sha256sums,
    parse_sha256sums,
)
from experiments.errors import DataError
from experiments.running.files import write_text_atomically

logger = logging.getLogger(__name__)

SKILLS: tuple[str, ...] = tuple(skill.data for skill in BUILT_IN)
ENV_VAR = "MCELMAP_RAIL_DIR"
CHECKSUMS_FILE = "SHA256SUMS"

PUBLIC_BASE_URL = (
    "https://raw.githubusercontent.com/brenhertel/MC-Elmap/"
    "289dbd1ff9fec3b9928f705b052dc17208576c2b/h5_files/RAIL%20dataset"
)
"""Where the files are public, at a fixed commit: ``<PUBLIC_BASE_URL>/<SKILL>/<user>.mat``."""

# The SHA256SUMS of the full data set (users 1..10), as shipped with the data. Built in because
# the public address serves the .mat files but not this list, and it pins the version we read.
_RAIL_SHA256SUMS = """\
7d9eaf328bf17c0f44305f85651f622be752f1b99ccf4b89b61ff248bb3040c3  PRESSING/1.mat
c5cd992f535212dbf88378fc4964bf0c5c3c06e1ef4d6c9b32218e3b40192e11  PRESSING/2.mat
c6b23cd0b68aedd5ef5652a6b1c1400fe663c52e3a69d982fdfca8b1f0dc90a9  PRESSING/3.mat
34bcc7d2f45420f714d0d2cff6fe699690e9b0bcce850a45a70ad50db6ff7247  PRESSING/4.mat
2bde1be3a08a5d0abff421388c0312e4ee2b0da75d8b3d2b2e93490d59c7fe7e  PRESSING/5.mat
983e91a42333368f83f25375c16bd761ef6416f11bd7ae1aaf12a6eb5a5e4915  PRESSING/6.mat
688deacef9d1475d44d107a712880525a9986d83d663c13e63f4be2600672acb  PRESSING/7.mat
5022b8feb26d7e7bc3e9f7b156140d00733abd10685f4c1822519a36627f2f8b  PRESSING/8.mat
847bcbd778614244677d4912e54e24d05db864b8ce6a3b1777d66554fafec47c  PRESSING/9.mat
dfb4825b8318ade59905fcd4fab4c0f9ddd78b0e8e3ac31b7eac4a30bd200829  PRESSING/10.mat
e56a6941ede340e2863c0842523266cf879ff98cc66ecdde0b13c2387790e23b  PUSHING/1.mat
1dab3470e5f8833ca3c02d7b0acc8f51a26adf730a8fd924f72b9095c24245f1  PUSHING/2.mat
bdc0001cd4d589036e2b57ff15d14768a6efc83f421450077d141c8c887321a9  PUSHING/3.mat
c00cc2cb61d0ce8f20a54c63a670b5cecd316cb0e9b489e10fe1d7eaf85a9af6  PUSHING/4.mat
465252259d8479f328f3938ebc72a65a44fac540f24a626af83f3a0803605e68  PUSHING/5.mat
fb5621d0ff36859ce9e3b8fb816e7c911f1573a0c4d1e26fb6b5e7411ebd7ba4  PUSHING/6.mat
6b3869ddd57264151e710945f5207759db695921437f68d2c0f037a173552de1  PUSHING/7.mat
f14f4a34b52fdf098b993edaef4cf53b4c13e3c6d7ca9fcf26b887fa5431de47  PUSHING/8.mat
31ff0dbd943cb1bf15c3cb01dbf1e0892bddcfcaeedfe403f11866aaa75cbc20  PUSHING/9.mat
db60c8b67de930cf515fee251fff8838a5554514838026dfd928bda0722530ef  PUSHING/10.mat
0ffa127dc05e27d4b86dbc0ab844ced980abc2c2110bc0bdcb0af9347f14e6b7  REACHING/1.mat
9f448818e08529a27c9199a32f4d073f6527ce6d0c35bb0e91e274ccdfabe55e  REACHING/2.mat
d56f12fddaa23f24b1870630ce4f6055a2dd33bc0174f88a3b81accb534fc612  REACHING/3.mat
b6eb1821f4959e711aa5adce8d76b2937d86686e37284554b1c16b6daeebc3b5  REACHING/4.mat
0563e81e1dfeac0818864d62e6d2df776839342639d9231de4401a75f27d869a  REACHING/5.mat
f521ce01b348b255913f280c57f096a2ba574b1fa850b253b75d7071ab130808  REACHING/6.mat
73f0a9221669ad4dea7bebfe5e1afe6c465ab100d64d359a277f044e5a3e3ab7  REACHING/7.mat
dc481a4d11adb3ce65a79ccf6a81c359c1922889a37b840b5a1e1aa1c9525d01  REACHING/8.mat
54a076083a96df6366cf809f1bbe2c1fb594d3870216329c63c3e3470c6dd6bd  REACHING/9.mat
edaede8d0346c62450eb1933980af6f061c6019767e5a3c42c54ce07c6a0efc1  REACHING/10.mat
49620d076e9c45058769e8f229a62589761d6bed706726d719f3114e541673c6  WRITING/1.mat
f2f64dc2abbebfa2ebb27b1c30679a848d26035b79c8783ec3434aaab90b3896  WRITING/2.mat
66d826af0c1b791574a7c26ee1e3957facdc7cce201a1ea9fa00db3ba55a095e  WRITING/3.mat
df9d1ec49affbdfddf70505dfdb078eaac85bec17c31a4b66e4d350a7fa412e7  WRITING/4.mat
9c017c432333b9b6ae529668e4761a33da844af745d8c0301083966be979a4ca  WRITING/5.mat
e2c94f08338bbb9128835cfc555346f629d8f119d96dac228a8edad90a3bf647  WRITING/6.mat
8057363a0ab6e55825ff2083ba53023b5fcac65f94924d94c7ea5b3ae28a4669  WRITING/7.mat
2c11e4c7f3787c80fae239f12143eac559bf73e9e8a0957e293a2b3de9e86f8d  WRITING/8.mat
bed6b2ed08c97f221714da235e102d4d3d0f1d81c06001a7ef5efc8eac0f6eb1  WRITING/9.mat
a6c73f19e1ed01b2b2a706de133c7e910039412d940b9ff9b0b1c1faa8cf60c4  WRITING/10.mat
"""

RAIL_SHA256: Mapping[str, str] = MappingProxyType(
    parse_sha256sums(_RAIL_SHA256SUMS, source="the built-in RAIL SHA256SUMS")
)
"""{``"<SKILL>/<user>.mat"``: SHA-256} for every file of the full data set (users 1..10)."""

REFERENCE_OBJECT_POSITIONS: Mapping[str, tuple[tuple[float, float, float], ...]] = MappingProxyType(
    {skill.data: tuple(tuple(pose[:3]) for pose in skill.placements) for skill in BUILT_IN}
)
"""The data README's object position (m, robot base frame) in each placement of a skill:
``REFERENCE_OBJECT_POSITIONS[skill][placement]``, the positions of the skills' scene
placements (:attr:`envs.skills.base.Skill.placements`, where they are written). Its length is
the number of placements."""

# How far (m) an object pose may sit from the README's position of its placement before the
# loader warns that the alternation rule may not hold for that file.
_CONFIGURATION_TOLERANCE = 0.01
# How far (m) the rows of an object-pose track may differ: the README says the pose is constant.
_OBJECT_TRACK_TOLERANCE = 1e-4
# Quaternions are stored to about 4 decimals (norms within 2.2e-4 of 1 in users 1..8).
_UNIT_NORM_TOLERANCE = 1e-2

_DATASET_FIELDS = frozenset({"time", "pos", "obj", "vel", "acc"})
_RAW_FIELDS = frozenset({"time", "pos", "obj"})
_REQUIRED_VARIABLES = ("dataset", "datasetRaw", "preprocessParam")


# --------------------------------------------------------------------------------------------
# Errors


class RailDataError(DataError, ValueError):
    """A problem with the RAIL data; the message names the path and how to get good data."""

    def __init__(self, message: str, path: Path | None = None):
        super().__init__(message)
        self.path = path


class RailDataNotFoundError(RailDataError):
    """No data directory, skill directory or user file where one was expected."""


class RailFileFormatError(RailDataError):
    """A file that is not a readable RAIL .mat file: bad format, fields, shapes or values."""


class RailDownloadError(RailDataError):
    """The download failed: network or HTTP failure, or a file with the wrong checksum."""


class RailChecksumError(RailDownloadError):
    """A downloaded file whose SHA-256 does not match (it has been deleted)."""


def _how_to_get_data() -> str:
    return (
        f"Get the data with `python -m experiments.rail download` (into {default_cache_dir()}), "
        f"or point the job at a copy with --data-dir DIR or {ENV_VAR}=DIR."
    )


def _not_found(message: str, path: Path) -> RailDataNotFoundError:
    return RailDataNotFoundError(f"{message}. {_how_to_get_data()}", path)


def _bad_file(path: Path, problem: str) -> RailFileFormatError:
    return RailFileFormatError(
        f"{path}: {problem}. The file is damaged or is not the RAIL data; "
        f"`python -m experiments.rail download` replaces a file whose checksum is wrong, "
        f"or point --data-dir / {ENV_VAR} at a good copy.",
        path,
    )


# --------------------------------------------------------------------------------------------
# Records


def _unpickle_demonstration(cells: dict) -> Demonstration:
    return Demonstration(**(cells | {"preprocess": MappingProxyType(cells["preprocess"])}))


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One kinesthetic demonstration of one RAIL skill by one user.

    Arrays are float64 and read-only. Positions are in metres in the robot base frame.

    Attributes:
        skill: one of :data:`SKILLS`.
        user: the user id, 1-based, as in the file name ``<SKILL>/<user>.mat``.
        demo: the index of the demonstration in the user's file, 0-based.
        placement: the object placement (where the object stands), per the data README:
            ``demo % 2`` (0 for demonstrations 0, 2, 4; 1 for 1, 3, 5) for PRESSING, PUSHING,
            REACHING; always 0 for WRITING (one board pose). The README's position of the
            object is ``REFERENCE_OBJECT_POSITIONS[skill][placement]``.
        start_pose: the start pose, read off the data (not in the README): for PRESSING,
            PUSHING and REACHING demonstrations (0, 1), (2, 3), (4, 5) start from the same
            place (within 4 cm), 20 cm or more from the other two, so ``start_pose = demo //
            2``; each WRITING demonstration starts at its own point on the board (3-4 cm
            apart), so ``start_pose = demo``.
        time: (T,) s, the preprocessed time base, from 0, evenly spaced. It is shared by all
            demonstrations of a file (they are time-aligned), so it is not each one's duration.
        pos: (T, 3) m, the preprocessed end-effector position (T = 1000). In PRESSING it sits
            4-4.6 cm lower in x than ``raw_pos`` at the start and at the end (the other skills
            end within 1 mm of their raw end): an offset in the published preprocessing.
        vel: (T, 3) m/s, finite-difference velocity of ``pos`` over ``time``.
        acc: (T, 3) m/s^2, finite-difference acceleration.
        obj: (7,) the object pose: position x, y, z (m) then the unit quaternion qx, qy, qz, qw
            (scalar last). It is constant during a demonstration; files that store a track of
            it, one row per raw sample, are reduced to the first row.
        raw_time: (T_raw,) s from the raw recording's start, about 100 Hz, strictly increasing.
        raw_pos: (T_raw, 3) m, the raw end-effector position (before trimming and smoothing).
        raw_quat: (T_raw, 4) the raw end-effector orientation in the robot base frame, unit
            quaternion in (qx, qy, qz, qw) order, scalar last, the order of
            ``scipy.spatial.transform.Rotation.from_quat``. The README gives no order; this
            one is inferred: |qx|, |qy| ~ 0.7 and qz, qw ~ 0 throughout, a tool pointing down
            (in w-first order it would be a 90 degree roll). Its sign is not continuous:
            consecutive samples may flip between q and -q.
        raw_obj: (7,) the object pose as ``datasetRaw`` stores it, same layout as ``obj``.
            It equals ``obj`` except in PRESSING, whose ``obj`` is rounded to 1 mm and whose
            placement-1 raw pose is (0.739, -0.243, 0.059), 3 cm from ``obj`` and the
            README's (0.727, -0.270, 0.057).
        preprocess: the file's preprocessing settings (``preprocessParam``: nbSamples,
            smoothLambda, startCut, endCut, ...), shared by the demonstrations of a file.
        source: the .mat file the demonstration was read from.
    """

    skill: str
    user: int
    demo: int
    placement: int
    start_pose: int
    time: np.ndarray = field(repr=False)
    pos: np.ndarray = field(repr=False)
    vel: np.ndarray = field(repr=False)
    acc: np.ndarray = field(repr=False)
    obj: np.ndarray = field(repr=False)
    raw_time: np.ndarray = field(repr=False)
    raw_pos: np.ndarray = field(repr=False)
    raw_quat: np.ndarray = field(repr=False)
    raw_obj: np.ndarray = field(repr=False)
    preprocess: Mapping[str, float] = field(repr=False)
    source: Path = field(repr=False)

    def __reduce__(self):
        # ``preprocess`` is read-only (a MappingProxyType), which pickle cannot hold: a
        # demonstration sent to another process carries a dict and gets its proxy back.
        cells = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        cells["preprocess"] = dict(self.preprocess)
        return _unpickle_demonstration, (cells,)

    @property
    def obj_position(self) -> np.ndarray:
        """(3,) m, the object position in the robot base frame."""
        return self.obj[:3]

    @property
    def obj_quaternion(self) -> np.ndarray:
        """(4,) the object orientation, unit quaternion (qx, qy, qz, qw)."""
        return self.obj[3:]

    @property
    def n_samples(self) -> int:
        """T, the number of preprocessed samples."""
        return int(self.pos.shape[0])


# --------------------------------------------------------------------------------------------
# Finding the data


def default_cache_dir() -> Path:
    """Where :func:`download` puts the files: ``$XDG_CACHE_HOME/mcelmap/rail``, else
    ``~/.cache/mcelmap/rail`` (a relative XDG_CACHE_HOME is ignored, as the XDG spec says)."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "mcelmap" / "rail"


def resolve_data_dir(flag: str | Path | None) -> Path:
    """The RAIL data directory: ``flag`` (the ``--data-dir`` value), else ``$MCELMAP_RAIL_DIR``,
    else :func:`default_cache_dir` if a download into it completed.

    Raises :class:`RailDataNotFoundError` if the chosen directory does not exist or holds none
    of the skill directories, or if there is no flag, no variable and no complete download.
    """
    if flag is not None and str(flag) != "":
        return _checked_data_dir(Path(flag).expanduser(), "--data-dir")
    from_env = os.environ.get(ENV_VAR, "")
    if from_env:
        return _checked_data_dir(Path(from_env).expanduser(), ENV_VAR)
    cache = default_cache_dir()
    missing = _missing_downloaded_files(cache)
    if missing is None:
        raise _not_found(f"no RAIL data directory given (no --data-dir, {ENV_VAR} unset)", cache)
    if missing:
        raise _not_found(
            f"no RAIL data directory given (no --data-dir, {ENV_VAR} unset) and the download "
            f"in {cache} is incomplete ({len(missing)} files missing, e.g. {missing[0]})",
            cache,
        )
    return cache


def find_or_download(flag: str | Path | None) -> Path:
    """The data directory every command uses: :func:`resolve_data_dir`, and when no flag, no
    variable and no complete download give one, a :func:`download` into the cache first (with
    a progress bar). A flag or variable naming a directory without the data is an error, not a
    download."""
    try:
        return resolve_data_dir(flag)
    except RailDataNotFoundError:
        if (flag is not None and str(flag) != "") or os.environ.get(ENV_VAR):
            raise
    logger.warning("no RAIL data given or cached: downloading it into %s (python -m "
                   "experiments.rail download)", default_cache_dir())  # fmt: skip
    return download()


def _checked_data_dir(path: Path, origin: str) -> Path:
    if not path.exists():
        raise _not_found(f"{path} (from {origin}): no such directory", path)
    if not path.is_dir():
        raise _not_found(f"{path} (from {origin}): not a directory", path)
    if not any((path / skill).is_dir() for skill in SKILLS):
        raise _not_found(
            f"{path} (from {origin}) holds none of {', '.join(s + '/' for s in SKILLS)}: "
            "expected the layout <SKILL>/<user>.mat",
            path,
        )
    return path


def _missing_downloaded_files(directory: Path) -> list[str] | None:
    """The files a download into ``directory`` still lacks; None if no download finished there.

    :func:`download` writes SHA256SUMS last, so its presence marks a finished download."""
    listing = directory / CHECKSUMS_FILE
    if not listing.is_file():
        return None
    try:
        listed = parse_sha256sums(listing.read_text(encoding="utf-8"), source=str(listing))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return [relpath for relpath in listed if not (directory / relpath).is_file()]


def available_users(data_dir: str | Path, skill: str) -> list[int]:
    """The user ids that have a file ``<data_dir>/<SKILL>/<user>.mat``, ascending."""
    skill_dir = _skill_dir(Path(data_dir), _normalise_skill(skill))
    users = []
    for path in skill_dir.glob("*.mat"):
        if path.stem.isdigit() and int(path.stem) >= 1:
            users.append(int(path.stem))
        else:
            logger.debug("ignoring %s: not named <user>.mat", path)
    return sorted(users)


def _normalise_skill(skill: str) -> str:
    name = str(skill).upper()
    if name not in SKILLS:
        raise RailDataError(f"unknown RAIL skill {skill!r}; the skills are {', '.join(SKILLS)}")
    return name


def _skill_dir(data_dir: Path, skill: str) -> Path:
    if not data_dir.is_dir():
        raise _not_found(f"{data_dir}: no such RAIL data directory", data_dir)
    skill_dir = data_dir / skill
    if not skill_dir.is_dir():
        raise _not_found(f"{skill_dir}: no {skill} directory in the RAIL data", skill_dir)
    return skill_dir


def _normalise_users(users: Iterable[int] | int) -> list[int]:
    if hasattr(users, "__index__") and not isinstance(users, bool):
        users = [users]  # one id where an iterable was meant: what else could it mean
    chosen = set()
    for user in users:
        try:
            if isinstance(user, bool):
                raise TypeError
            number = operator.index(user)
        except TypeError:
            raise RailDataError(f"user ids are integers >= 1, got {user!r}") from None
        if number < 1:
            raise RailDataError(f"user ids are integers >= 1, got {number}")
        chosen.add(number)
    if not chosen:
        raise RailDataError("no user ids given (users is empty); pass None for every user")
    return sorted(chosen)


# --------------------------------------------------------------------------------------------
# Loading


def load_skill(
    data_dir: str | Path, skill: str, users: Iterable[int] | None = None
) -> list[Demonstration]:
    """Every demonstration of ``skill`` by ``users``, ordered by user then demonstration.

    Args:
        data_dir: the RAIL data directory (see :func:`resolve_data_dir`).
        skill: one of :data:`SKILLS` (case-insensitive).
        users: user ids (1-based); default: every user with a file.

    Raises :class:`RailDataNotFoundError` for a missing directory or user file and
    :class:`RailFileFormatError` for a file that is not valid RAIL data.
    """
    name = _normalise_skill(skill)
    skill_dir = _skill_dir(Path(data_dir), name)
    chosen = available_users(data_dir, name) if users is None else _normalise_users(users)
    if not chosen:
        raise _not_found(f"{skill_dir}: no <user>.mat files", skill_dir)
    demos: list[Demonstration] = []
    for user in chosen:
        demos.extend(load_user_file(skill_dir / f"{user}.mat", name, user))
    return demos


def placements(demos: Iterable[Demonstration]) -> dict[int, list[Demonstration]]:
    """The demonstrations grouped by object placement, keys ascending, order kept.

    Raises ValueError if ``demos`` mixes skills: placement 0 of one skill has nothing to do
    with placement 0 of another.
    """
    demos = list(demos)
    skills = sorted({demo.skill for demo in demos})
    if len(skills) > 1:
        raise ValueError(f"placements() needs demonstrations of one skill, got {skills}")
    groups: dict[int, list[Demonstration]] = {}
    for demo in demos:
        groups.setdefault(demo.placement, []).append(demo)
    return dict(sorted(groups.items()))


def load_user_file(path: Path, skill: str, user: int) -> list[Demonstration]:
    """The demonstrations in one file ``<SKILL>/<user>.mat``, validated (see :func:`load_skill`)."""
    if not path.is_file():
        present = available_users(path.parent.parent, skill) if path.parent.is_dir() else []
        raise _not_found(
            f"{path}: no file for user {user} of {skill} (users present: "
            f"{', '.join(map(str, present)) or 'none'})",
            path,
        )
    contents = _read_mat(path)
    missing = [name for name in _REQUIRED_VARIABLES if name not in contents]
    if missing:
        raise _bad_file(path, f"missing variable(s) {', '.join(missing)}")
    extra = sorted(k for k in contents if not k.startswith("__") and k not in _REQUIRED_VARIABLES)
    if extra:
        logger.warning("%s: ignoring unexpected variable(s) %s", path, ", ".join(extra))
    processed = _struct_list(contents["dataset"], path, "dataset")
    raw = _struct_list(contents["datasetRaw"], path, "datasetRaw")
    if len(processed) != len(raw):
        raise _bad_file(
            path, f"dataset has {len(processed)} demonstrations but datasetRaw has {len(raw)}"
        )
    preprocess = _preprocess_settings(contents["preprocessParam"], path)
    demos = [
        _demonstration(path, skill, user, index, processed[index], raw[index], preprocess)
        for index in range(len(processed))
    ]
    logger.debug("%s: %d demonstrations", path, len(demos))
    return demos


def _read_mat(path: Path) -> dict[str, Any]:
    try:
        return scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except NotImplementedError:
        # scipy's answer to a MATLAB v7.3 (HDF5) file.
        problem = "is a MATLAB v7.3 (HDF5) file; the RAIL files are MATLAB v5"
        raise _bad_file(path, problem) from None
    except Exception as exc:
        # A damaged file makes scipy raise any of MatReadError, OSError, ValueError, TypeError,
        # zlib.error, struct.error, ...; the user needs the path and the gist, not scipy's
        # traceback (kept in the debug log).
        logger.debug("scipy.io.loadmat(%s) failed", path, exc_info=True)
        problem = f"not a readable MATLAB .mat file ({type(exc).__name__}: {exc})"
        raise _bad_file(path, problem) from None


def _struct_list(value: Any, path: Path, name: str) -> list[Any]:
    """The elements of a MATLAB struct array (squeeze_me turns a 1-element one into a scalar)."""
    items = list(np.atleast_1d(np.asarray(value, dtype=object)).ravel())
    if not items:
        raise _bad_file(path, f"{name} is empty")
    if not all(hasattr(item, "_fieldnames") for item in items):
        raise _bad_file(path, f"{name} is not a struct array")
    return items


def _preprocess_settings(value: Any, path: Path) -> Mapping[str, float]:
    if not hasattr(value, "_fieldnames"):
        raise _bad_file(path, "preprocessParam is not a struct")
    settings: dict[str, float] = {}
    for name in value._fieldnames:
        entry = np.asarray(getattr(value, name))
        if entry.size == 1 and np.issubdtype(entry.dtype, np.number):
            settings[name] = entry.item()
    return MappingProxyType(settings)


def _check_fields(struct: Any, expected: frozenset[str], path: Path, where: str) -> None:
    present = set(struct._fieldnames)
    missing, extra = sorted(expected - present), sorted(present - expected)
    if missing or extra:
        problems = []
        if missing:
            problems.append(f"missing field(s) {', '.join(missing)}")
        if extra:
            problems.append(f"unexpected field(s) {', '.join(extra)}")
        raise _bad_file(
            path, f"{where}: {'; '.join(problems)} (expected {', '.join(sorted(expected))})"
        )


def _array(struct: Any, name: str, path: Path, where: str, columns: int | None) -> np.ndarray:
    """Field ``name`` as a finite float64 array of shape (n,) (columns None) or (n, columns)."""
    label = f"{where}.{name}"
    try:
        values = np.array(getattr(struct, name), dtype=np.float64)
    except (TypeError, ValueError):
        raise _bad_file(path, f"{label} is not numeric") from None
    if columns is None:
        ok, expected = values.ndim == 1 and values.size >= 2, "(n,) with n >= 2"
    else:
        ok, expected = values.ndim == 2 and values.shape[1] == columns, f"(n, {columns})"
        ok = ok and values.shape[0] >= 1
    if not ok:
        raise _bad_file(path, f"{label} has shape {values.shape}, expected {expected}")
    if not np.all(np.isfinite(values)):
        raise _bad_file(path, f"{label} has {int(np.sum(~np.isfinite(values)))} NaN/inf values")
    values.setflags(write=False)
    return values


def _same_length(arrays: Mapping[str, np.ndarray], path: Path, where: str) -> None:
    lengths = {name: values.shape[0] for name, values in arrays.items()}
    if len(set(lengths.values())) > 1:
        listed = ", ".join(f"{name} {length}" for name, length in lengths.items())
        raise _bad_file(path, f"{where}: fields differ in length ({listed})")


def _strictly_increasing(times: np.ndarray, path: Path, label: str) -> None:
    if not np.all(np.diff(times) > 0):
        raise _bad_file(path, f"{label} is not strictly increasing")


def _unit_quaternions(quats: np.ndarray, path: Path, label: str) -> None:
    worst = float(np.max(np.abs(np.linalg.norm(quats, axis=1) - 1.0)))
    if worst > _UNIT_NORM_TOLERANCE:
        raise _bad_file(path, f"{label} holds quaternions of norm off 1 by up to {worst:.3g}")


def _object_pose(track: np.ndarray, path: Path, label: str) -> np.ndarray:
    """The constant object pose (7,) from a (1, 7) or (N, 7) track of it."""
    pose = track[0].copy()
    drift = float(np.max(np.abs(track - pose)))
    if drift > _OBJECT_TRACK_TOLERANCE:
        logger.warning("%s: %s varies by up to %.3g; using its first row", path, label, drift)
    _unit_quaternions(track[:, 3:], path, f"{label}[3:7]")
    pose.setflags(write=False)
    return pose


def _placement(skill: str, demo: int, obj: np.ndarray, path: Path) -> int:
    references = REFERENCE_OBJECT_POSITIONS[skill]
    placement = demo % len(references)
    offset = float(np.linalg.norm(obj[:3] - np.asarray(references[placement])))
    if offset > _CONFIGURATION_TOLERANCE:
        logger.warning(
            "%s: demonstration %d's object is %.3f m from the README's placement %d position; "
            "the alternation rule may not hold for this file",
            path,
            demo,
            offset,
            placement,
        )
    return placement


def _start_pose(skill: str, demo: int) -> int:
    return demo if len(REFERENCE_OBJECT_POSITIONS[skill]) == 1 else demo // 2


def _demonstration(
    path: Path,
    skill: str,
    user: int,
    index: int,
    processed: Any,
    raw: Any,
    preprocess: Mapping[str, float],
) -> Demonstration:
    where, raw_where = f"dataset[{index}]", f"datasetRaw[{index}]"
    _check_fields(processed, _DATASET_FIELDS, path, where)
    _check_fields(raw, _RAW_FIELDS, path, raw_where)
    time = _array(processed, "time", path, where, None)
    motion = {name: _array(processed, name, path, where, 3) for name in ("pos", "vel", "acc")}
    _same_length({"time": time, **motion}, path, where)
    # PRESSING stores the object pose as (7,), the other skills as one row per raw sample.
    obj_track = np.atleast_2d(_obj_array(processed, path, f"{where}.obj"))
    raw_time = _array(raw, "time", path, raw_where, None)
    raw_pose = _array(raw, "pos", path, raw_where, 7)
    raw_obj = _object_pose(
        np.atleast_2d(_obj_array(raw, path, f"{raw_where}.obj")), path, f"{raw_where}.obj"
    )
    _same_length({"time": raw_time, "pos": raw_pose}, path, raw_where)
    _strictly_increasing(time, path, f"{where}.time")
    _strictly_increasing(raw_time, path, f"{raw_where}.time")
    _unit_quaternions(raw_pose[:, 3:], path, f"{raw_where}.pos[:, 3:7]")
    obj = _object_pose(obj_track, path, f"{where}.obj")
    raw_pos, raw_quat = (np.ascontiguousarray(raw_pose[:, s]) for s in (slice(0, 3), slice(3, 7)))
    raw_pos.setflags(write=False)
    raw_quat.setflags(write=False)
    return Demonstration(
        skill=skill,
        user=user,
        demo=index,
        placement=_placement(skill, index, obj, path),
        start_pose=_start_pose(skill, index),
        time=time,
        pos=motion["pos"],
        vel=motion["vel"],
        acc=motion["acc"],
        obj=obj,
        raw_time=raw_time,
        raw_pos=raw_pos,
        raw_quat=raw_quat,
        raw_obj=raw_obj,
        preprocess=preprocess,
        source=path,
    )


def _obj_array(struct: Any, path: Path, label: str) -> np.ndarray:
    """An object pose (7,) or track of it (n, 7), finite."""
    try:
        values = np.array(struct.obj, dtype=np.float64)
    except (TypeError, ValueError):
        raise _bad_file(path, f"{label} is not numeric") from None
    if values.shape != (7,) and not (values.ndim == 2 and values.shape[1] == 7 and len(values)):
        raise _bad_file(path, f"{label} has shape {values.shape}, expected (7,) or (n, 7)")
    if not np.all(np.isfinite(values)):
        raise _bad_file(path, f"{label} has NaN/inf values")
    return values


# --------------------------------------------------------------------------------------------
# Download


def file_url(base_url: str, relpath: str) -> str:
    """The URL of ``relpath`` (``"<SKILL>/<user>.mat"``) under ``base_url``."""
    return f"{base_url.rstrip('/')}/{quote(relpath)}"


def download(
    dest: Path | None = None,
    base_url: str = PUBLIC_BASE_URL,
    progress: bool = True,
    *,
    checksums: Mapping[str, str] | None = None,
    timeout: float = DEFAULT_TIMEOUT,
) -> Path:
    """Fetch every RAIL file into ``dest`` (default :func:`default_cache_dir`), verified.

    Each file of ``checksums`` ({``"<SKILL>/<user>.mat"``: SHA-256}; default
    :data:`RAIL_SHA256`, the full data set) is fetched from ``<base_url>/<path>`` unless it is
    present with the right checksum; a partial ``.part`` from an interrupted run is resumed;
    a file is renamed into place only once its checksum matches. When all are in place the
    list is written to ``<dest>/SHA256SUMS``, which marks the download complete for
    :func:`resolve_data_dir`. Returns ``dest``.

    Raises :class:`RailChecksumError` for a file whose checksum does not match (deleted, not
    left under its name) and :class:`RailDownloadError` when a file cannot be fetched.
    """
    target = Path(dest).expanduser() if dest is not None else default_cache_dir()
    listing = dict(RAIL_SHA256 if checksums is None else checksums)
    created = [p for p in (target, *target.parents) if not p.exists()]
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RailDownloadError(f"cannot create {target}: {exc.strerror or exc}", target) from None
    counts = {"present": 0, "fetched": 0, "resumed": 0}
    try:
        with tqdm(total=len(listing), unit="file", desc="RAIL", disable=not progress) as bar:
            for relpath, digest in listing.items():
                counts[_fetch_one(target, base_url, relpath, digest, progress, timeout)] += 1
                bar.update(1)
    except BaseException:
        _remove_empty_folders(target, created)
        raise
    write_text_atomically(target / CHECKSUMS_FILE, format_sha256sums(listing))
    logger.info(
        "RAIL data in %s: %d fetched, %d resumed, %d already present",
        target,
        counts["fetched"],
        counts["resumed"],
        counts["present"],
    )
    return target


def _fetch_one(
    target: Path, base_url: str, relpath: str, digest: str, progress: bool, timeout: float
) -> str:
    url = file_url(base_url, relpath)
    dest = target / relpath
    try:
        return fetch_verified(url, dest, digest, progress=progress, timeout=timeout, label=relpath)
    except ChecksumMismatchError as exc:
        raise RailChecksumError(
            f"download of {relpath} failed its checksum: {exc}. The bytes were deleted; "
            f"nothing was installed as {dest}. The server sent other bytes than the data set "
            f"pinned by SHA256SUMS: try again later, or point the job at a local copy with "
            f"--data-dir DIR or {ENV_VAR}=DIR.",
            dest,
        ) from None
    except DownloadError as exc:
        raise RailDownloadError(
            f"download failed: {exc.url}: {exc.reason}. Files already fetched are kept in "
            f"{target} and a new run resumes. Without network access, point the job at a "
            f"local copy of the data with --data-dir DIR or {ENV_VAR}=DIR.",
            dest,
        ) from None
    except OSError as exc:
        raise RailDownloadError(
            f"cannot write {dest}: {exc.strerror or exc}. Choose another place with --dest DIR.",
            dest,
        ) from None


# --------------------------------------------------------------------------------------------
# Command line


def add_data_dir_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--data-dir DIR`` (default None: see :func:`resolve_data_dir`)."""
    parser.add_argument(
        "--data-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"RAIL data directory (<SKILL>/<user>.mat); default: ${ENV_VAR}, "
        f"else the download in {default_cache_dir()}",
    )


def add_download_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``download``: --dest, --base-url, --checksums, --no-progress."""
    parser.add_argument(
        "--dest",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"where to put the files (default: {default_cache_dir()}, found without --data-dir)",
    )
    parser.add_argument(
        "--base-url",
        default=PUBLIC_BASE_URL,
        metavar="URL",
        help="where <SKILL>/<user>.mat are served (default: the public copy on GitHub)",
    )
    parser.add_argument(
        "--checksums",
        type=Path,
        default=None,
        metavar="FILE",
        help="a SHA256SUMS file listing the files to fetch (default: built in, users 1-10)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run_download(args: argparse.Namespace) -> int:
    """Run ``download`` with parsed :func:`add_download_arguments` options; 0 on success, 1 on
    failure (the error printed to stderr, no traceback)."""
    try:
        checksums = _read_checksums_file(args.checksums) if args.checksums else None
        path = download(
            args.dest, args.base_url, progress=not args.no_progress, checksums=checksums
        )
    except RailDataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    hint = "" if args.dest is None else f"; pass --data-dir {path} or set {ENV_VAR}={path}"
    print(f"RAIL data ready in {path}{hint}")
    return 0


def _remove_empty_folders(target: Path, created: Sequence[Path]) -> None:
    """After a failed download: the folders under ``target`` left empty, then those of
    ``created`` (made by this download, deepest first) that are empty; files are kept, since a
    new run resumes from them."""
    for folder in sorted((p for p in target.rglob("*") if p.is_dir()), reverse=True):
        if not any(folder.iterdir()):
            folder.rmdir()
    for folder in created:
        if folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()


def main_download(argv: Sequence[str] | None = None) -> int:
    """``download [--dest DIR] [--base-url URL] [--checksums FILE] [--no-progress]``."""
    parser = argparse.ArgumentParser(
        prog="python -m experiments.rail download",
        description="Fetch the RAIL demonstrations, verified by SHA-256, into a cache directory.",
    )
    add_download_arguments(parser)
    return run_download(parser.parse_args(argv))


def _read_checksums_file(path: Path) -> dict[str, str]:
    try:
        return parse_sha256sums(path.read_text(encoding="utf-8"), source=str(path))
    except (OSError, UnicodeDecodeError) as exc:
        raise RailDataError(f"cannot read the checksum list {path}: {exc}", path) from None
    except ValueError as exc:
        raise RailDataError(str(exc), path) from None


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    raise SystemExit(main_download())
