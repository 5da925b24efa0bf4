"""--record-episodes and --video: the selection grammar, which specs it marks, the file names,
and the command-line errors (one line naming the flag, exit status 2)."""

from types import SimpleNamespace

import numpy as np
import pytest

from experiments import rail
from experiments.recording import selection as capture
from experiments.recording.selection import (
    EpisodeSelection,
    SelectionError,
    parse_episode_selection,
    video_name,
)
from experiments.running.episodes import EpisodeSpec


@pytest.mark.parametrize(
    ("text", "selection"),
    [
        ("1:0", EpisodeSelection(user_demos=((1, 0),))),
        ("2:*, *:3", EpisodeSelection(user_demos=((2, None), (None, 3)))),
        ("0", EpisodeSelection(ranges=((0, 0),))),
        ("4-7,9", EpisodeSelection(ranges=((4, 7), (9, 9)))),
        ("*/mc-elmap/*", EpisodeSelection(globs=("*/mc-elmap/*",))),
        ("press/start/*,1:2", EpisodeSelection(((1, 2),), (), ("press/start/*",))),
    ],
)  # fmt: skip
def test_grammar(text, selection):
    assert parse_episode_selection(text) == selection.__class__(
        selection.user_demos, selection.ranges, selection.globs, text
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty"),
        ("1:0,,2:1", "empty item"),
        ("mc-elmap", "is not U:D"),
        ("1:x", "is not U:D"),
        ("7-3", "ends before it starts"),
        ("-1", "is not U:D"),
        ("a b/*", "is not U:D"),
    ],
)
def test_bad_selections(text, message):
    with pytest.raises(SelectionError, match=message):
        parse_episode_selection(text)


def _spec(skill="press", method="mc-elmap", user=1, demo=0, placement=0, group="start"):
    return EpisodeSpec(
        skill=skill, placement=placement, method=method, train_users=(1, 2), test_user=user,
        demo=demo, start_pose=demo // 2, path=np.zeros((2, 3)), obj=np.zeros(7),
        demo_times=(), quats=None, demonstration=np.zeros((2, 3)), mode="dynamic",
        smoke=False, record=False, fit_seconds=0.0, seed=0, group=group,
    )  # fmt: skip


SPECS = [_spec(method=m, user=u, demo=d) for m in ("mc-elmap", "cartesian") for u in (1, 2)
         for d in (0, 1)]  # fmt: skip


@pytest.mark.parametrize(
    ("text", "chosen"),
    [
        ("1:0", [0, 4]),
        ("*:1", [1, 3, 5, 7]),
        ("2:*", [2, 3, 6, 7]),
        ("0,6-7", [0, 6, 7]),
        ("*/cartesian/*", [4, 5, 6, 7]),
        ("press/start/placement_0/mc-elmap/user_2/*", [2, 3]),
        ("*/demo_1", [1, 3, 5, 7]),
        ("9:9", []),
    ],
)
def test_select_marks_the_chosen_episodes(text, chosen, tmp_path):
    options = SimpleNamespace(record=tmp_path / "r.rrd", video=tmp_path / "videos",
                              record_episodes=parse_episode_selection(text))  # fmt: skip
    specs = capture.select(options, SPECS)
    assert [i for i, spec in enumerate(specs) if spec.record] == chosen
    assert [i for i, spec in enumerate(specs) if spec.video] == chosen
    assert all(spec.video == str(tmp_path / "videos") for spec in specs if spec.video)


def test_without_a_selection_every_episode_is_captured(tmp_path):
    specs = capture.select(SimpleNamespace(record=None, video=tmp_path, record_episodes=None),
                           SPECS)  # fmt: skip
    assert not any(spec.record for spec in specs) and all(spec.video for spec in specs)
    specs = capture.select(SimpleNamespace(record=tmp_path / "a.rrd", video=None,
                                           record_episodes=None), SPECS)  # fmt: skip
    assert all(spec.record for spec in specs) and not any(spec.video for spec in specs)


def test_video_names_come_from_the_entity_path():
    spec = _spec(method="mc-elmap:stretch_gain=1.5")
    assert spec.entity_path == "press/start/placement_0/mc-elmap_stretch_gain_1.5/user_1/demo_0"
    assert video_name(spec.entity_path) == (
        "press__start__placement_0__mc-elmap_stretch_gain_1.5__user_1__demo_0.mp4"
    )
    assert video_name("/a/../b c/") == "a__" + "_" + "__b_c.mp4"  # ".." is no file name part


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--record", "r.rrd", "--record-episodes", "mc-elmap"],
         "error: --record-episodes: 'mc-elmap' is not U:D"),
        (["--record", "r.rrd", "--record-episodes", "3-1"],
         "error: --record-episodes: '3-1': the range ends before it starts"),
        (["--record-episodes", "1:0"], "error: --record-episodes needs --record or --video"),
    ],
)  # fmt: skip
def test_bad_record_episodes_is_one_line_naming_the_flag(extra, message, tmp_path, capsys,
                                                         monkeypatch):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        rail.main(["--skill", "press", "--out", str(tmp_path / "out"), *extra])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(message) and "\n" not in err


def test_video_folder_is_checked_before_any_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as info:
        rail.main(["--skill", "press", "--out", str(tmp_path / "out"), "--video",
                            str(blocker / "videos")])  # fmt: skip
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --video") and "is a file" in err and "\n" not in err
    assert not (tmp_path / "out").exists()


def test_options_carry_the_selection_and_the_video_folder(tmp_path):
    argv = ["--skill", "press", "--out", str(tmp_path / "out"), "--video", str(tmp_path / "v"),
            "--record-episodes", "1:0"]  # fmt: skip
    _, options = rail.parse_options(argv)
    assert options.video == tmp_path / "v"
    assert options.record_episodes == parse_episode_selection("1:0")
    assert "--record-episodes" in rail.build_parser().format_help()
