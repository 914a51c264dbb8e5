"""C3D: the reader on a real Vicon Nexus file, the writer, round trips, joint maps and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from manicast.data.c3d import read_c3d, read_c3d_points, write_c3d
from manicast.data.episode import Episode, PersonTrack, TransitionWindow
from manicast.data.io import detect_format, read_episodes
from manicast.data.joint_maps import PLUG_IN_GAIT_JOINT_MAP
from manicast.data.rotations import up_axis_rotation
from manicast.errors import DataError
from manicast.skeleton import COMAD_MARKERS, REQUIRED_JOINTS

ezc3d = pytest.importorskip("ezc3d")

SAMPLES = Path(__file__).parent / "samples"
VICON = SAMPLES / "Movement_trial.c3d"


def make_episode(frames: int = 90, persons: tuple[str, ...] = ("subject",), seed: int = 0) -> Episode:
    """A CoMaD-marker episode (all 25 markers) drifting about a standing pose, metres, z up."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(-0.3, 0.3, (len(COMAD_MARKERS), 3)) + [0.0, 0.0, 1.2]
    top, waist = COMAD_MARKERS.index("BackTop"), COMAD_MARKERS.index("WaistLBack")
    base[top] = [0.0, 0.0, 1.5]
    base[waist] = [0.0, 0.1, 1.0]
    tracks = {}
    for k, name in enumerate(persons):
        drift = np.cumsum(rng.normal(0, 0.002, (frames, len(COMAD_MARKERS), 3)), axis=0)
        missing = rng.random((frames, len(COMAD_MARKERS))) < 0.05
        pos = base + drift + [1.5 * k, 0.0, 0.0]
        tracks[name] = PersonTrack(positions=np.where(missing[..., None], 0.0, pos), missing=missing)
    return Episode(
        persons=tracks,
        joint_names=COMAD_MARKERS,
        rate_hz=120.0,
        name="synthetic",
        transitions=[TransitionWindow(0.1, 0.4)],
        objects={"baton": np.linspace([0.5, 0.0, 1.0], [0.7, 0.2, 1.1], frames)},
    )


# --------------------------------------------------------------------------- the real Vicon sample
def test_real_vicon_file_reads_with_the_plug_in_gait_preset():
    episode = read_c3d(VICON)
    meta = episode.metadata
    assert (episode.rate_hz, episode.num_frames) == (120.0, 323)
    assert meta["joint_map"] == "plug-in-gait" and meta["labels"] == PLUG_IN_GAIT_JOINT_MAP
    assert (meta["units"], meta["first_frame"], meta["source_up_axis"]) == ("mm", 695, "z")
    assert meta["manufacturer_software"] == "Vicon Nexus"
    assert episode.joint_names == (*REQUIRED_JOINTS, "Head")
    (track,) = episode.persons.values()
    assert not track.missing.any()  # the mapped skin markers have no gaps in this trial
    pos = track.positions
    names = episode.joint_names
    shoulders = np.linalg.norm(
        pos[:, names.index("LShoulderBack")] - pos[:, names.index("RShoulderBack")], axis=1
    )
    assert 0.25 < shoulders.min() and shoulders.max() < 0.5  # metres: a shoulder width
    rise = pos[:, names.index("BackTop"), 2] - pos[:, names.index("WaistLBack"), 2]
    assert np.all((0.25 < rise) & (rise < 0.7))  # C7 above the PSIS: z up, in metres
    forearm = np.linalg.norm(pos[:, names.index("LElbowOut")] - pos[:, names.index("LWristOut")], axis=1)
    assert np.ptp(forearm) < 0.03  # a rigid segment stays rigid through the walk


def test_real_vicon_file_agrees_with_an_independent_reader():
    c3d = pytest.importorskip("c3d")
    with VICON.open("rb") as fh:
        reader = c3d.Reader(fh)
        labels = [s.strip() for s in reader.point_labels]
        table = np.stack([p for _, p, _ in reader.read_frames(copy=True)])  # (F, M, 5)
        first = int(reader.first_frame)
    points = read_c3d_points(VICON)
    assert points.labels == labels and points.first_frame == first
    assert np.array_equal(points.gaps, table[:, :, 3] < 0)
    assert points.gaps.sum() > 500  # the unlabelled trajectories have gaps
    seen = ~points.gaps
    np.testing.assert_array_equal(points.positions[seen], table[:, :, :3][seen])


def test_real_vicon_gaps_become_the_missing_mask(tmp_path):
    points = read_c3d_points(VICON)
    gappy = "*153"  # an unlabelled trajectory seen in 78 of 323 frames
    mapping = {**{j: PLUG_IN_GAIT_JOINT_MAP[j] for j in REQUIRED_JOINTS}, "Head": gappy}
    map_file = tmp_path / "map.json"
    map_file.write_text(json.dumps(mapping))
    (episode,) = read_episodes(VICON, joint_map=map_file)
    track = episode.persons["subject"]
    want = points.gaps[:, points.labels.index(gappy)]
    assert want.sum() == 245
    np.testing.assert_array_equal(track.missing[:, episode.joint_names.index("Head")], want)
    assert not track.missing[:, : len(REQUIRED_JOINTS)].any()
    assert np.all(track.positions[track.missing] == 0)


# --------------------------------------------------------------------------- writer and round trip
@pytest.mark.parametrize("persons", [("subject",), ("alice", "bob")])
def test_round_trip(tmp_path, persons):
    episode = make_episode(persons=persons)
    path = write_c3d(tmp_path / "out.c3d", episode)
    back = read_c3d(path)
    assert back.metadata["joint_map"] == "comad" and back.joint_names == (
        *REQUIRED_JOINTS,
        *[m for m in COMAD_MARKERS if m not in REQUIRED_JOINTS],
    )
    assert back.rate_hz == episode.rate_hz and list(back.persons) == list(persons)
    order = [episode.joint_names.index(j) for j in back.joint_names]
    for name in persons:
        want, got = episode.persons[name], back.persons[name]
        np.testing.assert_array_equal(got.missing, want.missing[:, order])
        np.testing.assert_allclose(got.positions, want.positions[:, order], atol=2e-7)  # float32 mm
    points = read_c3d_points(path)
    assert "baton" in points.labels and points.units == "mm"
    np.testing.assert_allclose(
        points.positions[:, points.labels.index("baton")] / 1000, episode.objects["baton"], atol=2e-7
    )


def test_writer_events_and_screen_axes(tmp_path):
    path = write_c3d(tmp_path / "out.c3d", make_episode(), units="m")
    c3d = ezc3d.c3d(str(path))
    event = c3d["parameters"]["EVENT"]
    assert list(event["LABELS"]["value"]) == ["Transition start", "Transition end"]
    np.testing.assert_allclose(np.asarray(event["TIMES"]["value"])[1], [0.1, 0.4], atol=1e-6)
    assert c3d["parameters"]["POINT"]["Y_SCREEN"]["value"] == ["+Z"]
    assert read_c3d_points(path).length_scale_m == 1.0


def test_up_axis_found_from_the_data_and_given(tmp_path):
    episode = make_episode()
    to_y_up = up_axis_rotation("y").T  # z-up world -> a y-up source
    yup = Episode(
        persons={n: PersonTrack(t.positions @ to_y_up.T, t.missing) for n, t in episode.persons.items()},
        joint_names=episode.joint_names,
        rate_hz=episode.rate_hz,
    )
    path = write_c3d(tmp_path / "yup.c3d", yup)
    found = read_c3d(path)
    assert found.metadata["source_up_axis"] == "y"
    order = [episode.joint_names.index(j) for j in found.joint_names]
    np.testing.assert_allclose(
        found.persons["subject"].positions, episode.persons["subject"].positions[:, order], atol=3e-7
    )
    assert read_c3d(path, up_axis="z").metadata["source_up_axis"] == "z"
    with pytest.raises(ValueError, match="up_axis"):
        read_c3d(path, up_axis="up")


# --------------------------------------------------------------------------- dispatch and bad input
def test_read_episodes_dispatch(tmp_path):
    assert detect_format(VICON) == "c3d"
    folder = tmp_path / "takes"
    write_c3d(folder / "a.c3d", make_episode(seed=1))
    write_c3d(folder / "deep" / "b.c3d", make_episode(seed=2))
    assert detect_format(folder) == "c3d"
    assert [e.name for e in read_episodes(folder)] == ["a", "b"]
    with pytest.raises(ValueError, match="preset 'comad' names markers"):
        read_episodes(folder / "a.c3d", format="bvh", joint_map="comad")
    with pytest.raises(ValueError, match="joint_map applies"):
        read_episodes(folder / "a.c3d", format="cmu", joint_map="comad")


def test_bad_input_names_file_field_and_value(tmp_path):
    text = tmp_path / "text.c3d"
    text.write_text("not a c3d file\n" * 50)
    with pytest.raises(DataError, match=r"text\.c3d: file: not a readable C3D file"):
        read_c3d(text)
    inches = tmp_path / "inches.c3d"
    write_c3d(inches, make_episode())
    c3d = ezc3d.c3d(str(inches))
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["in"]
    c3d.write(str(inches))
    with pytest.raises(DataError, match=r"POINT:UNITS: unknown length unit .*got 'in'"):
        read_c3d(inches)
    good = write_c3d(tmp_path / "good.c3d", make_episode())
    with pytest.raises(DataError, match=r"joint map \(user\) 'Head': no marker or bone 'Nose'"):
        read_c3d(good, joint_map={**{j: j for j in REQUIRED_JOINTS}, "Head": "Nose"})
    with pytest.raises(DataError, match="lacks required joint 'WaistLBack'"):
        read_c3d(good, joint_map={j: j for j in REQUIRED_JOINTS if j != "WaistLBack"})
    with pytest.raises(DataError, match=r"joint map \(comad\) 'BackTop': no marker or bone 'BackTop'"):
        read_c3d(VICON, joint_map="comad")
    episode = make_episode()
    renamed = Episode(persons=episode.persons, joint_names=[f"M{i}" for i in range(25)], rate_hz=120.0)
    with pytest.raises(DataError, match=r"no joint map preset \['comad', 'plug-in-gait'\] fits"):
        read_c3d(write_c3d(tmp_path / "renamed.c3d", renamed))
    with pytest.raises(ValueError, match="units"):
        write_c3d(tmp_path / "x.c3d", make_episode(), units="inch")


# --------------------------------------------------------------------------- command line
def test_data_info_on_the_real_file_and_with_a_map_file(tmp_path, capsys):
    from manicast.cli import main

    assert main(["data", "info", str(VICON), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["episodes"]
    assert (out["format"], row["frames"], row["rate_hz"], row["joints"]) == ("c3d", 323, 120.0, 9)
    map_file = tmp_path / "map.json"
    map_file.write_text(
        json.dumps({**{j: PLUG_IN_GAIT_JOINT_MAP[j] for j in REQUIRED_JOINTS}, "Head": "*153"})
    )
    assert main(["data", "info", str(VICON), "--joint-map", str(map_file)]) == 0
    text = capsys.readouterr().out
    assert "323 (2.69 s at 120 Hz)" in text and "missing             8.4 %" in text  # 245 of 9 x 323
    assert main(["data", "info", str(VICON), "--joint-map", "no-such-preset"]) == 1
    assert "joint map: neither a preset" in capsys.readouterr().err


def test_data_convert_motion_and_a_recording(tmp_path, capsys):
    from manicast.cli import main
    from manicast.sim.recording import FRAME_ARRAYS, STEP_ARRAYS, Recording

    out = tmp_path / "vicon.c3d"
    assert main(["data", "convert", str(VICON), str(out)]) == 0
    again = read_c3d(out)
    np.testing.assert_allclose(
        again.persons["subject"].positions, read_c3d(VICON).persons["subject"].positions, atol=2e-7
    )
    assert main(["data", "convert", str(VICON), str(out)]) == 1  # exists
    assert "exists; pass --force" in capsys.readouterr().err
    assert main(["data", "convert", str(VICON), str(out), "--force"]) == 0

    rng = np.random.default_rng(0)
    steps = 40
    times = np.cumsum(rng.uniform(0.018, 0.022, steps))  # a live run's uneven 50 Hz steps
    arrays = {name: rng.normal(0, 0.1, (steps, *shape)) for name, shape in STEP_ARRAYS.items()}
    human = np.array(
        [
            [0, 0, 1.5],
            [0.2, 0, 1.45],
            [-0.2, 0, 1.45],
            [0.25, 0, 1.2],
            [-0.25, 0, 1.2],
            [0.3, 0, 1.0],
            [-0.3, 0, 1.0],
        ]
    )
    arrays.update(
        times=times, human=human + arrays["human"] * 0.1, waist=np.tile([0.0, 0.1, 1.0], (steps, 1))
    )
    arrays.update({name: np.zeros((3, *shape)) for name, shape in FRAME_ARRAYS.items()})
    run = Recording(**arrays, meta={"episode": "handover_3"}).save(tmp_path / "run.npz")
    assert main(["data", "convert", str(run), str(tmp_path / "run.c3d")]) == 0
    assert "wrote" in capsys.readouterr().out
    episode = read_c3d(tmp_path / "run.c3d")
    assert list(episode.persons) == ["partner"] and episode.metadata["ignored_subjects"] == [
        "forecast",
        "subject",
    ]  # robot_ee: no prefix
    rate = 1 / np.median(np.diff(times))
    assert episode.rate_hz == pytest.approx(rate, rel=1e-6)
    grid = times[0] + np.arange(episode.num_frames) / rate
    assert grid[-1] <= times[-1] + 1e-9 and grid[-1] > times[-1] - 1 / rate
    want = np.stack([np.interp(grid, times, arrays["human"][:, 5, k]) for k in range(3)], axis=1)
    np.testing.assert_allclose(
        episode.persons["partner"].positions[:, episode.joint_names.index("LWristOut")], want, atol=3e-7
    )
    labels = read_c3d_points(tmp_path / "run.c3d").labels
    assert "robot_ee" in labels and "forecast:RWristOut" in labels


def test_frame_count_limit_is_an_error_not_a_truncation(tmp_path):
    from manicast.data.c3d import MAX_FRAMES

    long = Episode(
        persons={
            "subject": PersonTrack.from_positions(
                np.tile(make_episode(1).persons["subject"].positions, (MAX_FRAMES + 1, 1, 1))
            )
        },
        joint_names=COMAD_MARKERS,
        rate_hz=120.0,
    )
    with pytest.raises(ValueError, match="65536 frames; a C3D header counts at most 65535"):
        write_c3d(tmp_path / "long.c3d", long)
    path = write_c3d(tmp_path / "short.c3d", make_episode(frames=30))
    c3d = ezc3d.c3d(str(path))
    c3d.add_parameter("TRIAL", "ACTUAL_START_FIELD", [1, 0])
    c3d.add_parameter("TRIAL", "ACTUAL_END_FIELD", [4464, 1])  # frame 70000: 4464 + 65536
    c3d.write(str(path))
    with pytest.raises(
        DataError, match="TRIAL:ACTUAL_END_FIELD: the take has 70000 frames, only 30 were read"
    ):
        read_c3d(path)
