"""The RAIL loader and downloader: the real data (when present), every error, the download.

The real data are read from $MCELMAP_RAIL_DIR, else from ``shared/data/rail`` beside the
checkout; those tests are skipped only when that directory does not exist. Everything else uses
small .mat files written here and an HTTP server on 127.0.0.1.
"""

from __future__ import annotations

import dataclasses
import hashlib
import http.server
import logging
import re
import socket
import threading
import urllib.parse
from pathlib import Path

import data_dirs
import numpy as np
import pytest
import scipy.io

from experiments.data import rail
from experiments.data.download import parse_sha256sums, part_path

REAL_DATA_DIR = data_dirs.RAIL_DIR or Path("no RAIL data")
PAPER_USERS = range(1, 9)
DEMOS_PER_USER = {"PRESSING": 6, "PUSHING": 6, "REACHING": 6, "WRITING": 3}


# --------------------------------------------------------------------------------------------
# The real data


@pytest.fixture(scope="module")
def real_dir() -> Path:
    if not REAL_DATA_DIR.is_dir():
        pytest.skip(data_dirs.WHY_NO_DATA)
    return REAL_DATA_DIR


@pytest.fixture(scope="module")
def real_demos(real_dir) -> dict[str, list[rail.Demonstration]]:
    return {skill: rail.load_skill(real_dir, skill, users=PAPER_USERS) for skill in rail.SKILLS}


@pytest.mark.parametrize("skill", rail.SKILLS)
def test_every_skill_loads_with_the_documented_counts_and_ids(real_demos, skill):
    demos = real_demos[skill]
    for user in PAPER_USERS:
        ids = [d.demo for d in demos if d.user == user]
        expected = 5 if (skill, user) == ("PRESSING", 7) else DEMOS_PER_USER[skill]
        assert ids == list(range(expected)), (skill, user)
    assert {d.skill for d in demos} == {skill}
    assert [(d.user, d.demo) for d in demos] == sorted((d.user, d.demo) for d in demos)


@pytest.mark.parametrize("skill", rail.SKILLS)
def test_arrays_have_the_documented_shapes_and_are_finite(real_demos, skill):
    for demo in real_demos[skill]:
        n_raw = demo.raw_time.shape[0]
        assert demo.time.shape == (1000,)
        assert demo.pos.shape == demo.vel.shape == demo.acc.shape == (1000, 3)
        assert demo.obj.shape == demo.raw_obj.shape == (7,)
        assert demo.raw_pos.shape == (n_raw, 3) and demo.raw_quat.shape == (n_raw, 4)
        assert n_raw > 300
        for values in (demo.time, demo.pos, demo.vel, demo.acc, demo.obj, demo.raw_pos):
            assert values.dtype == np.float64 and np.all(np.isfinite(values))
            assert not values.flags.writeable
        assert demo.time[0] == 0.0 and np.all(np.diff(demo.time) > 0)
        assert demo.raw_time[0] == 0.0 and np.all(np.diff(demo.raw_time) > 0)
        np.testing.assert_allclose(np.linalg.norm(demo.raw_quat, axis=1), 1.0, atol=1e-6)
        np.testing.assert_allclose(np.linalg.norm(demo.obj_quaternion), 1.0, atol=1e-3)
        assert demo.preprocess["nbSamples"] == 1000


@pytest.mark.parametrize("skill", rail.SKILLS)
def test_configurations_are_the_readme_object_placements(real_demos, skill):
    groups = rail.placements(real_demos[skill])
    references = rail.REFERENCE_OBJECT_POSITIONS[skill]
    assert sorted(groups) == list(range(len(references)))
    assert len(references) == (1 if skill == "WRITING" else 2)
    for configuration, demos in groups.items():
        assert all(d.placement == d.demo % len(references) for d in demos)
        positions = np.array([d.obj_position for d in demos])
        # One object pose per configuration, the same for every user.
        assert np.ptp(positions, axis=0).max() == 0.0
        np.testing.assert_allclose(positions[0], references[configuration], atol=1e-3)
        assert {d.user for d in demos} == set(PAPER_USERS)


@pytest.mark.parametrize("skill", ["PRESSING", "PUSHING", "REACHING"])
def test_demonstrations_pair_up_by_start_pose(real_demos, skill):
    starts: dict[int, list[np.ndarray]] = {}
    for demo in real_demos[skill]:
        assert demo.start_pose == demo.demo // 2
        starts.setdefault(demo.start_pose, []).append(demo.raw_pos[0])
    centres = {pose: np.mean(points, axis=0) for pose, points in starts.items()}
    assert sorted(centres) == [0, 1, 2]
    for pose, points in starts.items():
        assert np.max(np.linalg.norm(np.array(points) - centres[pose], axis=1)) < 0.05
    for a in centres:
        for b in centres:
            if a < b:
                assert np.linalg.norm(centres[a] - centres[b]) > 0.2


def test_reaching_ends_at_its_target(real_demos):
    # The README: REACHING ends 0-2 cm from its target; checks frame and units together.
    for demo in real_demos["REACHING"]:
        assert np.linalg.norm(demo.pos[-1] - demo.obj_position) < 0.03


def test_the_real_files_load_without_warnings(real_dir, caplog):
    for skill in rail.SKILLS:
        rail.load_skill(real_dir, skill, users=PAPER_USERS)
    assert [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING] == []


def test_time_base_is_shared_within_a_file(real_demos):
    for demos in real_demos.values():
        for demo in demos:
            first = next(d for d in demos if d.user == demo.user)
            np.testing.assert_array_equal(demo.time, first.time)


def test_default_users_are_every_file_present(real_dir):
    demos = rail.load_skill(real_dir, "writing")
    present = sorted(int(p.stem) for p in (real_dir / "WRITING").glob("*.mat"))
    assert sorted({d.user for d in demos}) == present
    assert set(PAPER_USERS) <= set(present)


def test_built_in_checksums_are_the_data_sets(real_dir):
    listed = parse_sha256sums((real_dir / rail.CHECKSUMS_FILE).read_text())
    assert dict(rail.RAIL_SHA256) == listed
    assert len(listed) == 40
    for relpath, digest in listed.items():
        path = real_dir / relpath
        if path.is_file():
            assert hashlib.sha256(path.read_bytes()).hexdigest() == digest, relpath


def test_public_url_is_the_readmes():
    assert rail.file_url(rail.PUBLIC_BASE_URL, "PRESSING/1.mat") == (
        "https://raw.githubusercontent.com/brenhertel/MC-Elmap/"
        "289dbd1ff9fec3b9928f705b052dc17208576c2b/h5_files/RAIL%20dataset/PRESSING/1.mat"
    )


# --------------------------------------------------------------------------------------------
# Small synthetic files


def _demo_fields(
    rng: np.random.Generator, position, n: int = 40, n_raw: int = 50
) -> tuple[dict, dict]:
    pose = np.array([*position, 0.0, 0.0, 0.0, 1.0])
    quat = rng.standard_normal((n_raw, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    processed = {
        "time": np.linspace(0.0, 2.0, n),
        "pos": rng.standard_normal((n, 3)),
        "obj": pose,
        "vel": rng.standard_normal((n, 3)),
        "acc": rng.standard_normal((n, 3)),
    }
    raw = {
        "time": np.linspace(0.0, 2.5, n_raw),
        "pos": np.hstack([rng.standard_normal((n_raw, 3)), quat]),
        "obj": np.tile(pose, (n_raw - 3, 1)),
    }
    return processed, raw


def _struct_array(records: list[dict]) -> np.ndarray:
    """A 1 x n MATLAB struct array for scipy.io.savemat."""
    names = list(records[0])
    array = np.empty((1, len(records)), dtype=[(name, object) for name in names])
    for index, record in enumerate(records):
        for name in names:
            array[0, index][name] = record[name]
    return array


def write_rail_file(path: Path, n_demos: int = 2, edit=None, seed: int = 0) -> Path:
    """Write a small RAIL-like .mat file; ``edit(processed_list, raw_list, variables)`` may
    change it before it is saved."""
    rng = np.random.default_rng(seed)
    references = rail.REFERENCE_OBJECT_POSITIONS[path.parent.name]
    pairs = [_demo_fields(rng, references[i % len(references)]) for i in range(n_demos)]
    processed, raw = [p for p, _ in pairs], [r for _, r in pairs]
    variables = {"preprocessParam": {"nbSamples": 40.0, "startCut": 10.0, "endCut": 25.0}}
    if edit is not None:
        edit(processed, raw, variables)
    variables.setdefault("dataset", _struct_array(processed))
    variables.setdefault("datasetRaw", _struct_array(raw))
    variables = {k: v for k, v in variables.items() if v is not None}
    path.parent.mkdir(parents=True, exist_ok=True)
    scipy.io.savemat(path, variables)
    return path


@pytest.fixture
def data_dir(tmp_path) -> Path:
    root = tmp_path / "rail"
    write_rail_file(root / "REACHING" / "1.mat", n_demos=3, seed=1)
    write_rail_file(root / "REACHING" / "2.mat", n_demos=1, seed=2)
    return root


def test_synthetic_files_load(data_dir):
    demos = rail.load_skill(data_dir, "REACHING")
    assert [(d.user, d.demo, d.placement, d.start_pose) for d in demos] == [
        (1, 0, 0, 0),
        (1, 1, 1, 0),
        (1, 2, 0, 1),
        (2, 0, 0, 0),
    ]
    assert demos[0].pos.shape == (40, 3) and demos[0].raw_quat.shape == (50, 4)
    assert demos[0].source == data_dir / "REACHING" / "1.mat"
    assert [len(g) for g in rail.placements(demos).values()] == [3, 1]
    assert "user=1" in repr(demos[0]) and "array" not in repr(demos[0])
    assert [d.user for d in rail.load_skill(data_dir, "REACHING", users=[2])] == [2]


def test_configurations_refuses_mixed_skills(data_dir):
    demos = rail.load_skill(data_dir, "REACHING")
    other = dataclasses.replace(demos[0], skill="PUSHING")
    with pytest.raises(ValueError, match="one skill"):
        rail.placements([demos[0], other])


# --------------------------------------------------------------------------------------------
# Errors


def _assert_helpful(error: rail.RailDataError, *fragments: str) -> None:
    message = str(error)
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    assert "python -m experiments.rail download" in message
    assert "--data-dir" in message
    # No traceback from inside scipy (or urllib) reaches the user.
    assert error.__cause__ is None and (error.__context__ is None or error.__suppress_context__)


def test_missing_data_dir(tmp_path):
    with pytest.raises(rail.RailDataNotFoundError) as caught:
        rail.load_skill(tmp_path / "nowhere", "PUSHING")
    _assert_helpful(caught.value, str(tmp_path / "nowhere"))


def test_missing_skill_dir(data_dir):
    with pytest.raises(rail.RailDataNotFoundError) as caught:
        rail.load_skill(data_dir, "PUSHING")
    _assert_helpful(caught.value, str(data_dir / "PUSHING"))


def test_missing_file_for_a_user(data_dir):
    with pytest.raises(rail.RailDataNotFoundError) as caught:
        rail.load_skill(data_dir, "REACHING", users=[1, 3])
    _assert_helpful(caught.value, str(data_dir / "REACHING" / "3.mat"), "user 3", "present: 1, 2")


def test_unknown_skill_and_bad_user_ids(data_dir):
    with pytest.raises(rail.RailDataError, match="unknown RAIL skill 'FLYING'"):
        rail.load_skill(data_dir, "FLYING")
    for bad in (0, -1, "1", True, 1.5):
        with pytest.raises(rail.RailDataError, match="user ids"):
            rail.load_skill(data_dir, "REACHING", users=[bad])
    with pytest.raises(rail.RailDataError, match="users is empty"):
        rail.load_skill(data_dir, "REACHING", users=[])
    assert {d.user for d in rail.load_skill(data_dir, "REACHING", users=np.int64(2))} == {2}


V73_HEADER = (
    (
        b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Tue Aug 28 22:01:43 2018 HDF5 schema"
    ).ljust(116, b" ")
    + b"\0" * 8
    + b"\x00\x02IM"
)


@pytest.mark.parametrize(
    ("contents", "fragment"),
    [
        (b"", "not a readable MATLAB .mat file"),
        (b"this is not a mat file at all", "not a readable MATLAB .mat file"),
        (bytes(range(256)) * 40, "not a readable MATLAB .mat file"),
        (V73_HEADER + b"\0" * 512, "MATLAB v7.3"),
    ],
    ids=["empty", "text", "noise", "v7.3"],
)
def test_file_that_is_not_a_valid_mat(data_dir, contents, fragment):
    path = data_dir / "REACHING" / "2.mat"
    path.write_bytes(contents)
    with pytest.raises(rail.RailFileFormatError) as caught:
        rail.load_skill(data_dir, "REACHING")
    _assert_helpful(caught.value, str(path), fragment)


def test_truncated_file(data_dir):
    path = data_dir / "REACHING" / "1.mat"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(rail.RailFileFormatError) as caught:
        rail.load_skill(data_dir, "REACHING", users=[1])
    _assert_helpful(caught.value, str(path), "not a readable MATLAB .mat file")


def _drop(collection: str, name: str):
    def edit(processed, raw, variables):
        if collection == "variables":
            variables[name] = None  # write_rail_file leaves out variables set to None
            return
        for record in processed if collection == "dataset" else raw:
            del record[name]

    return edit


def _set(collection: str, name: str, make, demo: int = 1):
    def edit(processed, raw, variables):
        records = processed if collection == "dataset" else raw
        records[demo][name] = make(records[demo][name])

    return edit


def _with_nan(values):
    values = np.array(values, dtype=float)
    values[3, 1] = np.nan
    return values


def _with_inf(values):
    values = np.array(values, dtype=float)
    values[-1] = np.inf
    return values


def _add_field(processed, raw, variables):
    for record in processed:
        record["force"] = np.zeros(3)


BAD_CONTENTS = {
    "no dataset.pos": (_drop("dataset", "pos"), "dataset[0]: missing field(s) pos"),
    "no datasetRaw.time": (_drop("datasetRaw", "time"), "datasetRaw[0]: missing field(s) time"),
    "no datasetRaw": (_drop("variables", "datasetRaw"), "missing variable(s) datasetRaw"),
    "extra field": (_add_field, "dataset[0]: unexpected field(s) force"),
    "pos 2 columns": (_set("dataset", "pos", lambda v: v[:, :2]), "dataset[1].pos has shape"),
    "raw pos 6 columns": (
        _set("datasetRaw", "pos", lambda v: v[:, :6]),
        "datasetRaw[1].pos has shape (50, 6), expected (n, 7)",
    ),
    "vel too short": (_set("dataset", "vel", lambda v: v[:-1]), "dataset[1]: fields differ"),
    "obj 6 values": (_set("dataset", "obj", lambda v: v[:6]), "dataset[1].obj has shape (6,)"),
    "NaN in pos": (_set("dataset", "pos", _with_nan), "dataset[1].pos has 1 NaN/inf"),
    "inf in raw time": (_set("datasetRaw", "time", _with_inf), "datasetRaw[1].time has 1 NaN"),
    "time not increasing": (
        _set("dataset", "time", lambda v: v[::-1]),
        "dataset[1].time is not strictly increasing",
    ),
    "text in pos": (_set("dataset", "pos", lambda v: "abc"), "dataset[1].pos is not numeric"),
    "quaternion not unit": (
        _set("datasetRaw", "pos", lambda v: np.hstack([v[:, :3], 2 * v[:, 3:]])),
        "datasetRaw[1].pos[:, 3:7] holds quaternions of norm off 1",
    ),
}


@pytest.mark.parametrize("case", list(BAD_CONTENTS))
def test_file_with_bad_contents(tmp_path, case):
    edit, fragment = BAD_CONTENTS[case]
    path = write_rail_file(tmp_path / "REACHING" / "4.mat", edit=edit)
    with pytest.raises(rail.RailFileFormatError) as caught:
        rail.load_skill(tmp_path, "REACHING")
    _assert_helpful(caught.value, str(path), fragment)


def test_demonstration_counts_must_agree(tmp_path):
    def one_raw_too_few(processed, raw, variables):
        variables["datasetRaw"] = _struct_array(raw[:1])

    write_rail_file(tmp_path / "PUSHING" / "1.mat", edit=one_raw_too_few)
    with pytest.raises(rail.RailFileFormatError, match="dataset has 2 .* datasetRaw has 1"):
        rail.load_skill(tmp_path, "PUSHING")


# --------------------------------------------------------------------------------------------
# Finding the data directory


@pytest.fixture
def clean_env(monkeypatch, tmp_path):
    """No $MCELMAP_RAIL_DIR, and a cache directory inside tmp_path."""
    monkeypatch.delenv(rail.ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache" / "mcelmap" / "rail"


def test_default_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert rail.default_cache_dir() == tmp_path / "xdg" / "mcelmap" / "rail"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert rail.default_cache_dir() == tmp_path / "home" / ".cache" / "mcelmap" / "rail"


def test_flag_then_environment(clean_env, monkeypatch, data_dir, tmp_path):
    other = tmp_path / "other"
    write_rail_file(other / "WRITING" / "1.mat")
    monkeypatch.setenv(rail.ENV_VAR, str(other))
    assert rail.resolve_data_dir(data_dir) == data_dir
    assert rail.resolve_data_dir(str(data_dir)) == data_dir
    assert rail.resolve_data_dir(None) == other


@pytest.mark.parametrize("origin", ["--data-dir", rail.ENV_VAR])
def test_a_given_directory_must_exist_and_hold_skills(clean_env, monkeypatch, tmp_path, origin):
    def resolve(path):
        if origin == rail.ENV_VAR:
            monkeypatch.setenv(rail.ENV_VAR, str(path))
            return rail.resolve_data_dir(None)
        return rail.resolve_data_dir(path)

    with pytest.raises(rail.RailDataNotFoundError) as caught:
        resolve(tmp_path / "missing")
    _assert_helpful(caught.value, str(tmp_path / "missing"), origin, "no such directory")
    (tmp_path / "empty").mkdir()
    with pytest.raises(rail.RailDataNotFoundError) as caught:
        resolve(tmp_path / "empty")
    _assert_helpful(caught.value, "holds none of PRESSING/")


def test_nothing_given_and_no_download(clean_env):
    with pytest.raises(rail.RailDataNotFoundError) as caught:
        rail.resolve_data_dir(None)
    _assert_helpful(caught.value, "no RAIL data directory given", str(clean_env))


# --------------------------------------------------------------------------------------------
# Download, against a server on 127.0.0.1


class _Handler(http.server.BaseHTTPRequestHandler):
    """Serves ``server.files`` ({url path: bytes}); honours Range if ``server.honour_range``;
    sends only ``server.cut_after[path]`` bytes of a file (then hangs up) if set."""

    def do_GET(self):  # noqa: N802 (the name http.server calls)
        server = self.server
        path = urllib.parse.unquote(urllib.parse.urlsplit(self.path).path)
        requested_range = self.headers.get("Range")
        server.requests.append((path, requested_range))
        body = server.files.get(path)
        if body is None:
            self.send_error(404)
            return
        start = 0
        if requested_range and server.honour_range:
            start = int(re.fullmatch(r"bytes=(\d+)-", requested_range).group(1))
            if start >= len(body):
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{len(body)}")
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(body) - 1}/{len(body)}")
        else:
            self.send_response(200)
        self.send_header("Content-Length", str(len(body) - start))
        self.end_headers()
        payload = body[start:]
        cut = server.cut_after.pop(path, None)
        self.wfile.write(payload if cut is None else payload[:cut])
        server.bytes_sent += len(payload) if cut is None else cut

    def log_message(self, *args):
        pass


class LocalServer:
    def __init__(self, files: dict[str, bytes]):
        self.httpd = http.server.HTTPServer(("127.0.0.1", 0), _Handler)
        self.httpd.files = {f"/h5_files/RAIL dataset/{k}": v for k, v in files.items()}
        self.httpd.requests = []
        self.httpd.honour_range = True
        self.httpd.cut_after = {}
        self.httpd.bytes_sent = 0
        port = self.httpd.server_address[1]
        self.base_url = f"http://127.0.0.1:{port}/h5_files/RAIL%20dataset"
        # A short poll interval: shutdown() waits for it, once per test.
        self.thread = threading.Thread(
            target=self.httpd.serve_forever, kwargs={"poll_interval": 0.01}, daemon=True
        )

    def serve(self, relpath: str, body: bytes) -> None:
        self.httpd.files[f"/h5_files/RAIL dataset/{relpath}"] = body

    def requests_for(self, relpath: str) -> list[str | None]:
        """The Range headers of the requests for ``relpath`` (None: no Range)."""
        target = f"/h5_files/RAIL dataset/{relpath}"
        return [rng for path, rng in self.httpd.requests if path == target]


@pytest.fixture
def files(tmp_path) -> dict[str, bytes]:
    source = tmp_path / "source"
    write_rail_file(source / "REACHING" / "1.mat", n_demos=3, seed=3)
    write_rail_file(source / "WRITING" / "2.mat", n_demos=2, seed=4)
    return {
        "REACHING/1.mat": (source / "REACHING" / "1.mat").read_bytes(),
        "WRITING/2.mat": (source / "WRITING" / "2.mat").read_bytes(),
    }


@pytest.fixture
def checksums(files) -> dict[str, str]:
    return {relpath: hashlib.sha256(body).hexdigest() for relpath, body in files.items()}


@pytest.fixture
def server(files):
    local = LocalServer(files)
    local.thread.start()
    yield local
    local.httpd.shutdown()
    local.httpd.server_close()


def _download(server, dest, checksums, **kwargs):
    return rail.download(dest, server.base_url, progress=False, checksums=checksums, **kwargs)


def _assert_installed(dest: Path, files: dict[str, bytes]) -> None:
    for relpath, body in files.items():
        assert (dest / relpath).read_bytes() == body
        assert not part_path(dest / relpath).exists()


def test_fresh_download_installs_verified_files(server, files, checksums, tmp_path):
    dest = tmp_path / "dest"
    assert _download(server, dest, checksums) == dest
    _assert_installed(dest, files)
    assert parse_sha256sums((dest / "SHA256SUMS").read_text()) == checksums
    assert server.requests_for("REACHING/1.mat") == [None]
    # What was downloaded is loadable data.
    assert len(rail.load_skill(dest, "REACHING")) == 3
    assert [d.user for d in rail.load_skill(dest, "WRITING")] == [2, 2]


def test_download_with_progress_bars(server, files, checksums, tmp_path, capsys):
    rail.download(tmp_path / "dest", server.base_url, progress=True, checksums=checksums)
    _assert_installed(tmp_path / "dest", files)
    assert "RAIL" in capsys.readouterr().err


def test_files_present_with_the_right_checksum_are_skipped(server, files, checksums, tmp_path):
    dest = tmp_path / "dest"
    _download(server, dest, checksums)
    server.httpd.requests.clear()
    _download(server, dest, checksums)
    assert server.httpd.requests == []
    _assert_installed(dest, files)


def test_a_present_file_with_the_wrong_checksum_is_replaced(server, files, checksums, tmp_path):
    dest = tmp_path / "dest"
    (dest / "REACHING").mkdir(parents=True)
    (dest / "REACHING" / "1.mat").write_bytes(b"stale")
    _download(server, dest, checksums)
    _assert_installed(dest, files)


def test_resume_of_a_truncated_part(server, files, checksums, tmp_path):
    dest = tmp_path / "dest"
    body = files["REACHING/1.mat"]
    half = len(body) // 2
    part = part_path(dest / "REACHING" / "1.mat")
    part.parent.mkdir(parents=True)
    part.write_bytes(body[:half])
    _download(server, dest, checksums)
    _assert_installed(dest, files)
    assert server.requests_for("REACHING/1.mat") == [f"bytes={half}-"]
    assert server.httpd.bytes_sent == len(body) - half + len(files["WRITING/2.mat"])


def test_resume_after_a_broken_transfer(server, files, checksums, tmp_path):
    dest = tmp_path / "dest"
    body = files["REACHING/1.mat"]
    server.httpd.cut_after["/h5_files/RAIL dataset/REACHING/1.mat"] = 1000
    with pytest.raises(rail.RailDownloadError, match="run again to resume"):
        _download(server, dest, checksums)
    part = part_path(dest / "REACHING" / "1.mat")
    assert part.read_bytes() == body[:1000]
    assert not (dest / "REACHING" / "1.mat").exists()
    assert not (dest / "SHA256SUMS").exists()
    _download(server, dest, checksums)
    _assert_installed(dest, files)
    assert server.requests_for("REACHING/1.mat") == [None, "bytes=1000-"]


def test_a_complete_part_is_installed_after_a_416(server, files, checksums, tmp_path):
    dest = tmp_path / "dest"
    part = part_path(dest / "REACHING" / "1.mat")
    part.parent.mkdir(parents=True)
    part.write_bytes(files["REACHING/1.mat"])
    _download(server, dest, checksums)
    _assert_installed(dest, files)


def test_restart_when_the_server_ignores_range(server, files, checksums, tmp_path):
    server.httpd.honour_range = False
    dest = tmp_path / "dest"
    body = files["REACHING/1.mat"]
    part = part_path(dest / "REACHING" / "1.mat")
    part.parent.mkdir(parents=True)
    part.write_bytes(body[:100])
    _download(server, dest, checksums)
    _assert_installed(dest, files)
    assert server.requests_for("REACHING/1.mat") == ["bytes=100-"]


def test_a_damaged_part_is_fetched_again_from_the_start(server, files, checksums, tmp_path):
    dest = tmp_path / "dest"
    part = part_path(dest / "REACHING" / "1.mat")
    part.parent.mkdir(parents=True)
    part.write_bytes(b"\xff" * 200)
    _download(server, dest, checksums)
    _assert_installed(dest, files)
    assert server.requests_for("REACHING/1.mat") == ["bytes=200-", None]


def test_corrupted_bytes_are_refused_and_deleted(server, files, checksums, tmp_path):
    body = bytearray(files["REACHING/1.mat"])
    body[500] ^= 0xFF
    server.serve("REACHING/1.mat", bytes(body))
    dest = tmp_path / "dest"
    with pytest.raises(rail.RailChecksumError) as caught:
        _download(server, dest, checksums)
    message = str(caught.value)
    assert "REACHING/1.mat" in message and "checksum" in message
    assert checksums["REACHING/1.mat"] in message and "--data-dir" in message
    assert not (dest / "REACHING" / "1.mat").exists()
    assert not part_path(dest / "REACHING" / "1.mat").exists()
    assert not (dest / "SHA256SUMS").exists()


def test_missing_file_on_the_server(server, checksums, tmp_path):
    with pytest.raises(rail.RailDownloadError, match="HTTP 404"):
        _download(server, tmp_path / "dest", {**checksums, "PUSHING/9.mat": "0" * 64})


def _closed_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_unreachable_server(checksums, tmp_path):
    base_url = f"http://127.0.0.1:{_closed_port()}/rail"
    with pytest.raises(rail.RailDownloadError) as caught:
        rail.download(tmp_path / "dest", base_url, progress=False, checksums=checksums)
    message = str(caught.value)
    assert message.startswith(f"download failed: {base_url}/REACHING/1.mat: ")
    assert "refused" in message.lower()
    assert "--data-dir" in message and rail.ENV_VAR in message
    assert caught.value.__cause__ is None and caught.value.__suppress_context__
    assert caught.value.__context__ is not None  # the urllib error, hidden from the user


def test_a_finished_download_is_found_without_a_flag(clean_env, server, files, checksums):
    _download(server, None, checksums)
    assert rail.resolve_data_dir(None) == clean_env
    (clean_env / "WRITING" / "2.mat").unlink()
    with pytest.raises(rail.RailDataNotFoundError) as caught:
        rail.resolve_data_dir(None)
    _assert_helpful(caught.value, "incomplete (1 files missing, e.g. WRITING/2.mat)")


def test_command_line(server, files, checksums, tmp_path, capsys):
    listing = tmp_path / "SHA256SUMS"
    listing.write_text("".join(f"{d}  {p}\n" for p, d in checksums.items()))
    dest = tmp_path / "dest"
    argv = ["--dest", str(dest), "--base-url", server.base_url, "--checksums", str(listing)]
    assert rail.main_download([*argv, "--no-progress"]) == 0
    _assert_installed(dest, files)
    assert f"--data-dir {dest}" in capsys.readouterr().out
    # Offline: a destination that holds everything needs no request; a fresh one fails cleanly.
    offline = ["--base-url", f"http://127.0.0.1:{_closed_port()}", "--checksums", str(listing)]
    assert rail.main_download(["--dest", str(dest), *offline, "--no-progress"]) == 0
    assert rail.main_download(["--dest", str(tmp_path / "fresh"), *offline, "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: download failed: ") and "Traceback" not in err


def test_checksum_lists_are_checked(tmp_path):
    with pytest.raises(ValueError, match="line 2"):
        parse_sha256sums(f"{'a' * 64}  A/1.mat\nnot a checksum line\n")
    with pytest.raises(ValueError, match="must be relative"):
        parse_sha256sums(f"{'a' * 64}  ../escape.mat\n")
    bad = tmp_path / "bad"
    bad.write_text("nonsense\n")
    assert rail.main_download(["--dest", str(tmp_path), "--checksums", str(bad)]) == 1


def test_a_failed_download_leaves_no_empty_folders(server, checksums, tmp_path):
    dest = tmp_path / "cache" / "mcelmap" / "rail"
    missing = {**checksums, "PUSHING/9.mat": "0" * 64}  # the server has no such file
    with pytest.raises(rail.RailDownloadError):
        rail.download(dest, server.base_url, progress=False, checksums=missing)
    # The files fetched before the failure stay for the next run; nothing empty is left.
    kept = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*"))
    assert "cache/mcelmap/rail/PUSHING" not in kept
    assert all(any(p.iterdir()) for p in tmp_path.rglob("*") if p.is_dir())
    with pytest.raises(rail.RailDownloadError):
        rail.download(tmp_path / "other", server.base_url, progress=False,
                      checksums={"PUSHING/9.mat": "0" * 64})  # fmt: skip
    assert not (tmp_path / "other").exists()


def test_a_demonstration_goes_to_another_process_whole(real_demos):
    """Sweeps plan in worker processes: a demonstration survives pickling, read-only settings
    included."""
    import pickle
    from types import MappingProxyType

    demo = real_demos["PUSHING"][3]
    copy = pickle.loads(pickle.dumps(demo))
    assert isinstance(copy.preprocess, MappingProxyType) and copy.preprocess == demo.preprocess
    for name in ("time", "pos", "vel", "acc", "obj", "raw_time", "raw_pos", "raw_quat"):
        np.testing.assert_array_equal(getattr(copy, name), getattr(demo, name))
    assert (copy.skill, copy.user, copy.demo, copy.source) == (demo.skill, demo.user, demo.demo,
                                                                 demo.source)  # fmt: skip
