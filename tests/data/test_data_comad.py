"""CoMaD reader/writer: the real annotation files, exact round trips, and one clear error per bad input."""

from __future__ import annotations

import json
import logging
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from manicast.data.comad import (
    format_timestamp,
    parse_timestamp,
    read_comad_directory,
    read_comad_episode,
    read_mapping_file,
    read_reaching_metadata,
    read_splits_file,
    read_transitions_file,
    shortest_float32_values,
    write_comad_directory,
    write_comad_episode,
)
from manicast.data.comad import parse as comad_parse
from manicast.data.comad import writer as comad_writer
from manicast.data.episode import Episode, PersonTrack, TransitionWindow
from manicast.data.plausibility import PlausibilityLimits, using_limits
from manicast.errors import DataError
from manicast.skeleton import COMAD_MARKERS, REQUIRED_JOINTS


@pytest.fixture(autouse=True)
def _synthetic_motion_is_not_a_body():
    """These tests write format-level toy motion (random walks, unit cubes, teleports, -123 m values):
    only finiteness is checked here; the plausibility limits have their own tests
    (tests/data/test_data_plausibility.py)."""
    with using_limits(PlausibilityLimits.off()):
        yield


PERSONS = ("Kushal", "Prithwish")


def make_episode(
    seconds: float = 2.0,
    *,
    name: str = "handover_0",
    task: str | None = "handover",
    split: str | None = "train",
    seed: int = 0,
    missing_rate: float = 0.02,
    transitions: list[TransitionWindow] | None = None,
    reaching: str | None = "Kushal",
    persons: tuple[str, ...] = PERSONS,
) -> Episode:
    """A random-walk CoMaD episode at 120 Hz (two persons by default)."""
    rng = np.random.default_rng(seed)
    frames = int(round(seconds * 120))
    tracks = {}
    for i, person in enumerate(persons):
        walk = rng.normal(0, 0.003, (frames, 25, 3)).cumsum(0) + rng.normal([i, 0, 1.2], 0.1, (1, 25, 3))
        positions = walk.astype(np.float32)
        missing = rng.random((frames, 25)) < missing_rate
        positions[missing] = 0.0
        tracks[person] = PersonTrack(positions, missing)
    metadata = {} if split is None else {"split": split}
    return Episode(
        persons=tracks,
        joint_names=COMAD_MARKERS,
        rate_hz=120.0,
        transitions=[TransitionWindow(0.5, 1.25)] if transitions is None else transitions,
        task=task,
        name=name,
        reaching_person=reaching,
        metadata=metadata,
    )


def assert_same_episode(a: Episode, b: Episode) -> None:
    assert a.person_names == b.person_names
    assert a.joint_names == b.joint_names
    for person in a.persons:
        pa, pb = a.persons[person], b.persons[person]
        np.testing.assert_array_equal(pa.missing, pb.missing)
        expected = np.where(pa.missing[..., None], np.float32(0), pa.positions)
        assert expected.tobytes() == pb.positions.tobytes()  # bit for bit
    assert a.transitions == b.transitions
    assert (a.task, a.name, a.reaching_person, a.rate_hz) == (b.task, b.name, b.reaching_person, b.rate_hz)
    assert a.metadata == b.metadata


@pytest.fixture(params=["orjson", "json"])
def backend(request, monkeypatch):
    """Run a test with orjson (when installed) and with the standard library parser."""
    if request.param == "json":
        monkeypatch.setattr(comad_parse, "_orjson", None)
        monkeypatch.setattr(comad_writer, "_orjson", None)
    elif comad_parse._orjson is None:
        pytest.skip("orjson is not installed")
    return request.param


# -- timestamps -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "seconds"),
    [("0:05", 5.0), ("0:61", 61.0), ("1:06", 66.0), ("0:07.5", 7.5), ("2:03.456", 123.456)],
)
def test_parse_timestamp(text, seconds):
    assert parse_timestamp(text) == seconds


@pytest.mark.parametrize("text", ["5", "0:5s", "-0:05", "a:bc", "1:2:3", "", 5])
def test_parse_timestamp_rejects(text):
    with pytest.raises(DataError) as err:
        parse_timestamp(text, path="x.json", field="handover_0.json.timestamps[0]")
    assert "x.json" in str(err.value) and "timestamps[0]" in str(err.value) and repr(text) in str(err.value)


def test_format_timestamp_real_style():
    assert [format_timestamp(s) for s in (0, 5, 59, 60, 66, 61)] == [
        "0:00",
        "0:05",
        "0:59",
        "1:00",
        "1:06",
        "1:01",
    ]
    assert format_timestamp(7.5) == "0:07.5"
    assert format_timestamp(65.25) == "1:05.25"


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=0, max_value=1e5, allow_nan=False, allow_infinity=False))
def test_format_timestamp_round_trips(seconds):
    assert parse_timestamp(format_timestamp(seconds)) == seconds


# -- the real annotation files ----------------------------------------------------------------------


def window_stats(annotations):
    durations = [w.duration_s for a in annotations.values() for w in a.windows]
    return len(durations) / len(annotations), float(np.mean(durations)), min(durations), max(durations)


def test_real_handover_transitions(comad_annotations):
    ann = read_transitions_file(comad_annotations / "handover_transitions.json")
    assert len(ann) == 27
    per_episode, mean, low, high = window_stats(ann)
    assert per_episode == pytest.approx(83 / 27)  # 3.1 windows per episode
    assert mean == pytest.approx(5.96, abs=0.01)
    assert (low, high) == (3.0, 9.0)
    assert ann["handover_2.json"].windows[-1] == TransitionWindow(52.0, 61.0)  # "0:61" is 61 s
    assert ann["handover_0.json"].windows[1:3] == [
        TransitionWindow(22, 27),
        TransitionWindow(24, 29),
    ]  # overlap kept
    assert ann["handover_0.json"].name == "Kushal" and ann["handover_0.json"].direction == "rtl"


def test_real_stirring_transitions_and_metadata(comad_annotations):
    ann = read_transitions_file(comad_annotations / "reactive_stirring_transitions.json")
    assert len(ann) == 19
    per_episode, mean, low, high = window_stats(ann)
    assert per_episode == 3.0
    assert mean == pytest.approx(3.93, abs=0.01)
    assert (low, high) == (2.0, 10.0)
    assert all(a.direction is None for a in ann.values())
    reaching = read_reaching_metadata(comad_annotations / "reactive_stirring_metadata.json")
    assert len(reaching) == 19
    assert reaching["reactive_stirring_9.json"] == "Priwthish"  # kept as spelled
    assert set(reaching.values()) == {"Kushal", "Prithwish", "Priwthish"}


def test_real_splits_and_mapping(comad_annotations):
    splits = read_splits_file(comad_annotations / "splits.txt")
    sizes = {task: sum(len(files) for files in by_split.values()) for task, by_split in splits.items()}
    assert sizes == {"reactive_stirring": 19, "handover": 27, "table_setting": 15}
    assert {s: len(f) for s, f in splits["handover"].items()} == {"test": 3, "train": 20, "val": 4}
    assert "handover_10.json" in splits["handover"]["test"]
    listed = {f for by_split in splits.values() for files in by_split.values() for f in files}
    for name in ("handover", "reactive_stirring"):
        assert set(read_transitions_file(comad_annotations / f"{name}_transitions.json")) <= listed
    assert read_mapping_file(comad_annotations / "mapping.json") == COMAD_MARKERS


@pytest.fixture(scope="module")
def release_episodes(tmp_path_factory) -> Path:
    """Synthetic episodes named as in the release, written once: ``<root>/<task>/<split>/<name>.json``."""
    root = tmp_path_factory.mktemp("release_episodes")
    episodes = [  # handover_2 has the window "0:52"-"0:61"; reactive_stirring_9 the "Priwthish" entry
        make_episode(60.5, name="handover_2", split="test", seed=1, transitions=[], persons=("Kushal",)),
        make_episode(32.0, name="reactive_stirring_9", task="reactive_stirring", seed=2, transitions=[]),
        make_episode(3.0, name="table_setting_3", task="table_setting", split="test", seed=3, transitions=[]),
    ]
    for ep in episodes:
        write_comad_episode(ep, root / ep.task / ep.metadata["split"] / f"{ep.name}.json")
    return root


def release_directory(tmp_path: Path, episodes: Path, annotations: Path, *, at_root: bool = False) -> Path:
    """A release-shaped directory: the real annotation files beside the synthetic episodes."""
    root = tmp_path / "comad_data"
    shutil.copytree(episodes, root)
    shutil.copy(annotations / "splits.txt", root / "splits.txt")
    for name in ("handover_transitions", "reactive_stirring_transitions", "reactive_stirring_metadata"):
        task = name.rsplit("_", 1)[0]
        target = root if at_root else root / task
        shutil.copy(annotations / f"{name}.json", target / f"{name}.json")
    return root


@pytest.mark.parametrize("at_root", [False, True])
def test_read_release_directory(tmp_path, release_episodes, comad_annotations, caplog, at_root):
    root = release_directory(tmp_path, release_episodes, comad_annotations, at_root=at_root)
    with caplog.at_level(logging.WARNING, logger="manicast.data.comad"):
        episodes = read_comad_directory(root)
    assert [e.name for e in episodes] == ["handover_2", "reactive_stirring_9", "table_setting_3"]
    handover, stirring, table = episodes
    assert handover.transitions == [
        TransitionWindow(4, 7),
        TransitionWindow(21, 30),
        TransitionWindow(52, 61),
    ]
    assert handover.reaching_person == "Kushal" and handover.metadata == {"split": "test", "direction": "rtl"}
    assert stirring.reaching_person == "Prithwish"
    assert stirring.metadata["reaching_person_annotated"] == "Priwthish"
    assert "Priwthish" in caplog.text and "Prithwish" in caplog.text
    assert table.transitions == [TransitionWindow(0.0, 3.0)] and table.metadata["all_transition"] is True
    assert table.transition_mask().all()
    assert all(e.rate_hz == 120.0 and e.joint_names == COMAD_MARKERS for e in episodes)
    # one file read alone finds the same annotations
    single = read_comad_episode(root / "handover" / "test" / "handover_2.json")
    assert single.transitions == handover.transitions and single.metadata == handover.metadata
    bare = read_comad_episode(
        root / "table_setting" / "test" / "table_setting_3.json", find_annotations=False
    )
    assert bare.transitions == table.transitions and bare.metadata["all_transition"]  # a rule of the task


def test_read_directory_filters_and_order(tmp_path):
    names = ["handover_10", "handover_2", "handover_1"]
    episodes = [make_episode(1.0, name=n, seed=i) for i, n in enumerate(names)]
    episodes.append(make_episode(1.0, name="handover_3", split="val", seed=7))
    episodes.append(make_episode(1.0, name="reactive_stirring_0", task="reactive_stirring", seed=8))
    write_comad_directory(episodes, tmp_path)
    got = [(e.task, e.metadata["split"], e.name) for e in read_comad_directory(tmp_path)]
    assert got == [
        ("handover", "train", "handover_1"),
        ("handover", "train", "handover_2"),
        ("handover", "train", "handover_10"),
        ("handover", "val", "handover_3"),
        ("reactive_stirring", "train", "reactive_stirring_0"),
    ]
    only = read_comad_directory(tmp_path, splits=("val",), tasks=("handover",))
    assert [e.name for e in only] == ["handover_3"]
    one_task = read_comad_directory(tmp_path / "handover", splits=("val", "train"))  # a task directory
    assert [e.name for e in one_task] == ["handover_3", "handover_1", "handover_2", "handover_10"]
    with pytest.raises(DataError, match="table_setting"):
        read_comad_directory(tmp_path, tasks=("table_setting",))


def test_flat_directory_takes_split_from_splits_txt(tmp_path):
    write_comad_episode(make_episode(1.0, name="handover_4"), tmp_path / "handover_4.json")
    write_comad_episode(make_episode(1.0, name="take_a"), tmp_path / "take_a.json")
    lines = ["data/comad_data/handover/val/handover_4.json", "generated/pouring/test/take_a.json"]
    (tmp_path / "splits.txt").write_text("\n".join(lines) + "\n")
    got = [(e.name, e.task, e.metadata["split"]) for e in read_comad_directory(tmp_path)]
    assert got == [("handover_4", "handover", "val"), ("take_a", "pouring", "test")]


# -- round trips ------------------------------------------------------------------------------------


def test_episode_round_trip_is_bit_exact(tmp_path, backend):
    ep = make_episode(3.0, transitions=[TransitionWindow(0.25, 1.0), TransitionWindow(0.5, 2.75)])
    ep.persons["Kushal"].positions[5, 3] = [-0.0, 1e-7, -123.456]  # odd values survive too
    path = write_comad_episode(ep, tmp_path / "handover" / "train" / "handover_0.json")
    back = read_comad_episode(path, transitions=ep.transitions, reaching_person="Kushal")
    assert_same_episode(ep, back)
    assert back.source == str(path)


def test_directory_round_trip(tmp_path, backend):
    episodes = [
        make_episode(
            2.0, name="handover_0", transitions=[TransitionWindow(0.0, 0.5), TransitionWindow(1 / 3, 2.0)]
        ),
        make_episode(2.0, name="handover_1", split="test", seed=1, reaching="Prithwish"),
        make_episode(2.0, name="reactive_stirring_4", task="reactive_stirring", split="val", seed=2),
        make_episode(
            1.0,
            name="table_setting_0",
            task="table_setting",
            seed=3,
            reaching=None,
            transitions=[TransitionWindow(0.0, 1.0)],
        ),
    ]
    episodes[0].metadata["direction"] = "ltr"
    episodes[3].metadata["all_transition"] = True
    write_comad_directory(episodes, tmp_path)
    back = read_comad_directory(tmp_path)
    by_name = {e.name: e for e in back}
    for ep in episodes:
        assert_same_episode(ep, by_name[ep.name])
    # files in the release's shapes
    transitions = json.loads((tmp_path / "handover" / "handover_transitions.json").read_text())
    assert transitions["handover_0.json"] == {
        "timestamps": [["0:00", "0:00.5"], ["0:00.3333333333333333", "0:02"]],
        "name": "Kushal",
        "direction": "ltr",
    }
    meta = json.loads((tmp_path / "reactive_stirring" / "reactive_stirring_metadata.json").read_text())
    assert meta == {"reactive_stirring_4.json": {"reaching_human": "Kushal"}}
    assert not (tmp_path / "table_setting" / "table_setting_transitions.json").exists()
    assert (tmp_path / "splits.txt").read_text().splitlines()[
        0
    ] == "data/comad_data/handover/test/handover_1.json"
    assert read_splits_file(tmp_path / "splits.txt")["table_setting"] == {"train": ["table_setting_0.json"]}


def test_decimals_round_trip(tmp_path):
    ep = make_episode(1.0)
    path = write_comad_episode(ep, tmp_path / "handover_0.json", decimals=3)
    back = read_comad_episode(path, find_annotations=False)
    for person, track in ep.persons.items():
        expected = np.round(track.positions.astype(np.float64), 3).astype(np.float32)
        expected[track.missing] = 0
        assert expected.tobytes() == back.persons[person].positions.tobytes()
    numbers = re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", path.read_text())
    assert max(len(n.lstrip("-").split(".")[-1]) for n in numbers if "." in n) == 3  # 3 decimals


def test_up_axis_y(tmp_path):
    ep = make_episode(1.0, split=None)
    path = write_comad_episode(ep, tmp_path / "handover_0.json", up_axis="y")
    as_y = read_comad_episode(path, up_axis="y", transitions=ep.transitions, reaching_person="Kushal")
    assert_same_episode(ep, as_y)
    raw = read_comad_episode(path, find_annotations=False)  # the file itself is y-up
    p, r = ep.persons["Kushal"], raw.persons["Kushal"]
    seen = ~p.missing
    file_xyz = np.stack([p.positions[..., 0], p.positions[..., 2], -p.positions[..., 1]], -1)  # y up
    np.testing.assert_array_equal(r.positions[seen], file_xyz[seen])


def test_writer_fills_absent_markers_as_missing(tmp_path):
    rng = np.random.default_rng(0)
    track = PersonTrack.from_positions(rng.normal(size=(50, len(REQUIRED_JOINTS), 3)))
    ep = Episode({"A": track}, REQUIRED_JOINTS, 120.0, name="x")
    back = read_comad_episode(write_comad_episode(ep, tmp_path / "x.json"))
    idx = [COMAD_MARKERS.index(n) for n in REQUIRED_JOINTS]
    assert back.persons["A"].positions[:, idx].tobytes() == track.positions.tobytes()
    assert back.persons["A"].missing.sum(axis=1).tolist() == [25 - len(REQUIRED_JOINTS)] * 50


@settings(max_examples=200, deadline=None)
@given(
    hnp.arrays(
        np.float32, st.integers(1, 64), elements=st.floats(width=32, allow_nan=False, allow_infinity=False)
    )
)
def test_shortest_float32_values_round_trip(values):
    short = shortest_float32_values(values)
    again = np.array([float(repr(float(v))) for v in short], dtype=np.float64).astype(np.float32)
    assert again.tobytes() == values.tobytes()


# -- bad input: one DataError naming file, field and value -------------------------------------------


def frames_json(frames_a, frames_b=None) -> str:
    data = {"Kushal": frames_a}
    if frames_b is not None:
        data["Prithwish"] = frames_b
    return json.dumps(data)


def good_frames(n: int = 4) -> list:
    return [[[0.1 * m + 0.01 * f, 1.0, 1.5] for m in range(25)] for f in range(n)]


def read_bad(tmp_path: Path, text: str, name: str = "handover_0.json") -> str:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(DataError) as err:
        read_comad_episode(path)
    message = str(err.value)
    assert name in message
    return message


def test_malformed_json(tmp_path, backend):
    message = read_bad(tmp_path, frames_json(good_frames())[:-7])
    assert "malformed JSON" in message and "line 1 column" in message


def test_wrong_marker_count(tmp_path, backend):
    frames = [frame[:24] for frame in good_frames()]
    message = read_bad(tmp_path, frames_json(frames))
    assert "'Kushal' frame 0" in message and "expected 25 markers" in message and "(got 24)" in message


def test_ragged_frames(tmp_path, backend):
    frames = good_frames(6)
    frames[3] = frames[3][:-1]
    message = read_bad(tmp_path, frames_json(good_frames(6), frames))
    assert "'Prithwish' frame 3" in message and "(got 24)" in message


def test_marker_with_two_coordinates(tmp_path, backend):
    frames = good_frames()
    frames[2][5] = [0.5, 0.5]
    message = read_bad(tmp_path, frames_json(frames))
    assert "'Kushal' frame 2 marker 5" in message and "[0.5, 0.5]" in message


@pytest.mark.parametrize(
    ("literal", "shown"), [("NaN", "nan"), ("Infinity", "inf"), ("-Infinity", "-inf"), ("1e39", "1e+39")]
)
def test_non_finite_values(tmp_path, backend, literal, shown):
    text = frames_json(good_frames()).replace("[0.11, 1.0, 1.5]", f"[0.11, {literal}, 1.5]", 1)
    message = read_bad(tmp_path, text)
    assert "'Kushal' frame 1 marker 1 (BackRight) coordinate 1" in message and f"(got {shown})" in message


@pytest.mark.parametrize(("literal", "shown"), [('"1.0"', "'1.0'"), ("true", "True"), ("null", "None")])
def test_non_numbers(tmp_path, backend, literal, shown):
    text = frames_json(good_frames()).replace("[0.11, 1.0, 1.5]", f"[0.11, {literal}, 1.5]", 1)
    message = read_bad(tmp_path, text)
    assert "'Kushal' frame 1 marker 1 coordinate 1" in message and f"(got {shown})" in message


def test_person_named_twice(tmp_path, backend):
    one = json.dumps(good_frames())
    message = read_bad(tmp_path, f'{{"Kushal": {one}, "Kushal": {one}}}')
    assert "person named twice" in message and "'Kushal'" in message


@pytest.mark.parametrize(
    ("text", "needle"),
    [("{}", "expected an object"), ("[1, 2]", "expected an object"), ('{"Kushal": []}', "has no frames")],
)
def test_empty_or_wrong_top_level(tmp_path, backend, text, needle):
    assert needle in read_bad(tmp_path, text)


def test_persons_with_different_lengths(tmp_path, backend):
    message = read_bad(tmp_path, frames_json(good_frames(4), good_frames(5)))
    assert "different numbers of frames" in message and "'Prithwish': 5" in message


def write_transitions(directory: Path, entries: dict) -> Path:
    path = directory / "handover_transitions.json"
    path.write_text(json.dumps(entries))
    return path


@pytest.mark.parametrize(
    ("stamps", "needle"),
    [
        ([["0:01", "0:02"], ["0:05", "0:06"]], "window outside the episode"),  # starts after the end
        ([["0:01", "0:03.5"]], "window outside the episode"),  # ends > 1 s after the end
        ([["0:09", "0:05"]], "window ends before it starts"),
        ([["0:01", "5s"]], 'expected a time "m:ss"'),
    ],
)
def test_bad_windows(tmp_path, stamps, needle):
    path = write_comad_episode(make_episode(2.0), tmp_path / "handover_0.json")
    write_transitions(tmp_path, {"handover_0.json": {"timestamps": stamps, "name": "Kushal"}})
    with pytest.raises(DataError) as err:
        read_comad_episode(path)
    message = str(err.value)
    assert (
        "handover_transitions.json" in message
        and "handover_0.json.timestamps[" in message
        and needle in message
    )
    assert str(stamps[-1][1] if "time" in needle else stamps[-1][0]) in message


def test_window_may_end_within_annotation_resolution(tmp_path):
    path = write_comad_episode(make_episode(2.0), tmp_path / "handover_0.json")
    write_transitions(tmp_path, {"handover_0.json": {"timestamps": [["0:01", "0:03"]], "name": "Kushal"}})
    assert read_comad_episode(path).transitions == [TransitionWindow(1.0, 3.0)]  # kept as annotated


def test_explicit_windows_out_of_range(tmp_path):
    path = write_comad_episode(make_episode(2.0), tmp_path / "handover_0.json")
    with pytest.raises(DataError, match=r"handover_0.json: transitions\[0\].*'0:04'"):
        read_comad_episode(path, transitions=[TransitionWindow(4.0, 5.0)])


def test_unknown_reaching_person(tmp_path):
    path = write_comad_episode(make_episode(2.0), tmp_path / "handover_0.json")
    write_transitions(tmp_path, {"handover_0.json": {"timestamps": [], "name": "Alice"}})
    with pytest.raises(DataError) as err:
        read_comad_episode(path)
    assert "handover_transitions.json: handover_0.json.name" in str(err.value) and "'Alice'" in str(err.value)


def test_contradicting_reaching_person(tmp_path):
    ep = make_episode(2.0, name="reactive_stirring_0", task="reactive_stirring")
    path = write_comad_episode(ep, tmp_path / "reactive_stirring_0.json")
    (tmp_path / "reactive_stirring_transitions.json").write_text(
        json.dumps({"reactive_stirring_0.json": {"timestamps": [], "name": "Kushal"}})
    )
    (tmp_path / "reactive_stirring_metadata.json").write_text(
        json.dumps({"reactive_stirring_0.json": {"reaching_human": "Prithwish"}})
    )
    with pytest.raises(DataError, match="reactive_stirring_metadata.json.*contradicts.*'Prithwish'"):
        read_comad_episode(path)


def test_unknown_joint_name_in_mapping(tmp_path):
    mapping = {name: i for i, name in enumerate(COMAD_MARKERS)}
    mapping["Nose"] = mapping.pop("HeadTop")
    (tmp_path / "mapping.json").write_text(json.dumps(mapping))
    path = write_comad_episode(make_episode(1.0), tmp_path / "handover_0.json")
    with pytest.raises(DataError, match=r"mapping.json: Nose: unknown joint name.*'Nose'"):
        read_comad_episode(path)


def test_mapping_reorders_markers(tmp_path):
    ep = make_episode(1.0)
    path = write_comad_episode(ep, tmp_path / "handover_0.json")
    order = list(reversed(COMAD_MARKERS))  # pretend the file's frames use this order
    (tmp_path / "mapping.json").write_text(json.dumps({name: i for i, name in enumerate(order)}))
    back = read_comad_episode(path)
    np.testing.assert_array_equal(back.persons["Kushal"].positions, ep.persons["Kushal"].positions[:, ::-1])


def test_unknown_joint_name_in_writer(tmp_path):
    track = PersonTrack.from_positions(np.ones((3, 2, 3)))
    ep = Episode({"A": track}, ("BackTop", "Nose"), 120.0)
    with pytest.raises(DataError, match=r"out.json: joint_names: unknown joint name.*'Nose'"):
        write_comad_episode(ep, tmp_path / "out.json")


@pytest.mark.parametrize("problem", ["rate", "zero", "nan", "objects"])
def test_writer_refuses_lossy_episodes(tmp_path, problem):
    ep = make_episode(1.0, missing_rate=0.0)
    if problem == "rate":
        ep.rate_hz = 100.0
    elif problem == "zero":
        ep.persons["Kushal"].positions[7, 4] = 0.0
    elif problem == "nan":
        ep.persons["Kushal"].positions[7, 4, 1] = np.nan
    else:
        ep.objects["baton"] = np.zeros((ep.num_frames, 3), np.float32)
    with pytest.raises(DataError) as err:
        write_comad_episode(ep, tmp_path / "out.json")
    assert "out.json" in str(err.value)
    if problem in ("zero", "nan"):
        assert "'Kushal' frame 7 marker HeadFront" in str(err.value)
    assert not (tmp_path / "out.json").exists()


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("data/comad_data/handover/tst/handover_1.json\n", "split must be one of"),
        ("handover_1.json\n", "expected .../<task>/<split>/<file>.json"),
        ("a/handover/test/h_1.json\nb/handover/train/h_1.json\n", "listed already on line 1"),
    ],
)
def test_bad_splits_file(tmp_path, text, needle):
    path = tmp_path / "splits.txt"
    path.write_text(text)
    with pytest.raises(DataError) as err:
        read_splits_file(path)
    assert "splits.txt: line" in str(err.value) and needle in str(err.value)


def test_transitions_file_unknown_field(tmp_path):
    path = write_transitions(tmp_path, {"handover_0.json": {"timestamps": [], "nmae": "Kushal"}})
    with pytest.raises(
        DataError, match=r"handover_transitions.json: handover_0.json.nmae: unknown field.*Kushal"
    ):
        read_transitions_file(path)


def test_directory_errors(tmp_path):
    with pytest.raises(DataError, match="no CoMaD episodes"):
        read_comad_directory(tmp_path)
    write_comad_directory([make_episode(1.0, name="handover_1")], tmp_path)
    (tmp_path / "handover" / "test").mkdir()
    shutil.copy(tmp_path / "handover" / "train" / "handover_1.json", tmp_path / "handover" / "test")
    with pytest.raises(DataError, match="handover_1.json: split: the same episode is also in"):
        read_comad_directory(tmp_path)
    (tmp_path / "handover" / "test" / "handover_1.json").unlink()
    (tmp_path / "splits.txt").write_text("data/comad_data/handover/val/handover_1.json\n")
    with pytest.raises(DataError, match="splits.txt: handover_1.json: lists it in 'val'"):
        read_comad_directory(tmp_path)


def test_transitions_of_a_missing_episode_file_are_warned_about(tmp_path, caplog):
    episodes = [
        make_episode(2.0, name="handover_0", seed=0),
        make_episode(2.0, name="handover_1", split="val"),
    ]
    write_comad_directory(episodes, tmp_path)
    entries = {
        name: {"timestamps": [["0:00", "0:01"]], "name": "Kushal"}
        for name in ("handover_0.json", "handover_1.json", "handover_7.json")
    }
    path = write_transitions(tmp_path / "handover", entries)
    with caplog.at_level(logging.WARNING, logger="manicast.data.comad"):
        got = read_comad_directory(tmp_path, splits=("train",))  # handover_1 (val) exists: no warning
    assert [e.name for e in got] == ["handover_0"]
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1, warnings
    assert str(path) in warnings[0] and "'handover_7.json'" in warnings[0]
    assert "handover_1.json" not in warnings[0] and "1 entry" in warnings[0]
    caplog.clear()
    del entries["handover_7.json"]
    write_transitions(tmp_path / "handover", entries)
    with caplog.at_level(logging.WARNING, logger="manicast.data.comad"):
        read_comad_directory(tmp_path)
    assert not [r for r in caplog.records if r.levelno == logging.WARNING]
