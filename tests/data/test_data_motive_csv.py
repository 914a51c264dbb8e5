"""Motive "Export Tracking Data" CSV: a real export, skeleton takes in the same layout, bad input."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from manicast.data.io import detect_format, read_episodes
from manicast.data.joint_maps import MOTIVE_SKELETON_JOINT_MAP
from manicast.data.motive_csv import parse_motive_csv, read_motive_csv
from manicast.data.rotations import up_axis_rotation
from manicast.errors import DataError
from manicast.skeleton import REQUIRED_JOINTS

SAMPLES = Path(__file__).parent / "samples"
GLIDER = SAMPLES / "V4_throw_003.csv"

#: A user map of the glider's rigid body and markers onto the required joints (a smoke test of
#: the path a lab's own marker names take; the glider is not a person).
GLIDER_MAP = {
    "BackTop": "V4Glider",
    "LShoulderBack": "Marker 001",
    "RShoulderBack": "Marker 002",
    "LElbowOut": "Marker 003",
    "RElbowOut": "Marker 004",
    "LWristOut": "Marker 005",
    "RWristOut": "Marker 005",
    "WaistLBack": "V4Glider",
}


def _raw_rows(path: Path) -> list[list[str]]:
    with path.open(newline="", encoding="utf-8-sig") as fh:
        return list(csv.reader(fh))


# --------------------------------------------------------------------------- the real export
def test_real_export_header_and_trackables():
    take = parse_motive_csv(GLIDER)
    assert take.info["Format Version"] == "1.24" and take.info["Take Name"] == "V4_throw_003"
    assert (take.rate_hz, take.length_scale_m, len(take.frame_numbers)) == (120.0, 1e-3, 354)
    kinds = [(t.type, t.asset, t.name) for t in take.trackables]
    assert kinds == [("Rigid Body", "V4Glider", "V4Glider")] + [
        ("Marker", "V4Glider", f"Marker {k:03d}") for k in range(1, 6)
    ]
    assert take.skipped_columns == 4  # the rigid body's rotation X, Y, Z, W
    # Compare with the cells of the file itself: frame 200 and where the markers' cells are empty.
    rows = _raw_rows(GLIDER)
    data = [r for r in rows[7:] if r]
    assert data[200][0] == "200"
    np.testing.assert_array_equal(take.trackables[0].positions[200], [float(c) for c in data[200][6:9]])
    for k, marker in enumerate(take.trackables[1:]):
        empty = np.array([r[9 + 3 * k] == "" for r in data])
        assert 0 < empty.sum() < len(data)
        np.testing.assert_array_equal(np.isnan(marker.positions).any(axis=1), empty)


def test_real_export_reads_with_a_user_map(tmp_path):
    map_file = tmp_path / "glider.json"
    map_file.write_text(json.dumps(GLIDER_MAP))
    (episode,) = read_episodes(GLIDER, joint_map=map_file, up_axis="y")
    assert detect_format(GLIDER) == "motive"
    assert episode.name == "V4_throw_003" and episode.rate_hz == 120.0 and episode.num_frames == 354
    assert episode.metadata["joint_map"] == "user" and episode.metadata["source_up_axis"] == "y"
    track = episode.persons["V4Glider"]
    body = _raw_rows(GLIDER)[7 + 200][6:9]
    x, y, z = (float(c) / 1000 for c in body)
    np.testing.assert_allclose(track.positions[200, 0], [x, -z, y], rtol=1e-6)  # mm -> m, y up -> z up
    marker_missing = track.missing[:, 1:6]
    assert marker_missing.mean() > 0.5 and not marker_missing.all()
    assert not episode.objects  # the rigid body is the person's


# --------------------------------------------------------------------------- skeleton takes, same layout
def write_skeleton_take(
    path: Path,
    skeletons: dict[str, np.ndarray],
    *,
    frames: list[int],
    empty: dict[tuple[str, str], list[int]] | None = None,
    baton: np.ndarray | None = None,
    units: str = "Millimeters",
    parent_row: bool = True,
    bone_names: tuple[str, ...] = tuple(MOTIVE_SKELETON_JOINT_MAP.values()),
) -> None:
    """A Motive 3-style export: skeleton bones (rotation + position, y up, ``units``) per skeleton."""
    scale = {"Millimeters": 1000.0, "Meters": 1.0}[units]
    types, names, ids, parents, props, axes = [], [], [], [], [], []
    columns: list[np.ndarray] = []
    empty = empty or {}
    for s, (skeleton, pos) in enumerate(skeletons.items()):
        for b, bone in enumerate(bone_names):
            for kind, axis in [("Rotation", a) for a in "XYZW"] + [("Position", a) for a in "XYZ"]:
                types.append("Bone")
                names.append(f"{skeleton}:{bone}")
                ids.append(str(s * 100 + b))
                parents.append("Hip" if bone != "Hip" else "")
                props.append(kind)
                axes.append(axis)
            columns += [np.tile([0.0, 0.0, 0.0, 1.0], (len(frames), 1))]
            columns += [pos[:, b] * scale]
    if baton is not None:
        for kind, axis in [("Rotation", a) for a in "XYZW"] + [("Position", a) for a in "XYZ"]:
            types.append("Rigid Body")
            names.append("Baton")
            ids.append("7")
            parents.append("")
            props.append(kind)
            axes.append(axis)
        columns += [np.tile([0.0, 0.0, 0.0, 1.0], (len(frames), 1)), baton * scale]
    table = np.concatenate(columns, axis=1)
    lines = [
        f"Format Version,1.23,Take Name,take,Capture Frame Rate,120.000000,Export Frame Rate,120.000000,"
        f"Rotation Type,Quaternion,Length Units,{units},Coordinate Space,Global",
        "",
        ",Type," + ",".join(types),
        ",Name," + ",".join(names),
        ",ID," + ",".join(ids),
    ]
    if parent_row:
        lines.append(",Parent," + ",".join(parents))
    lines += [",," + ",".join(props), "Frame,Time (Seconds)," + ",".join(axes)]
    blank = {
        (r, c)
        for (skeleton, bone), rows in empty.items()
        for c in [k for k, n in enumerate(names) if n == f"{skeleton}:{bone}" and props[k] == "Position"]
        for r in rows
    }
    for r, frame in enumerate(frames):
        cells = ["" if (r, c) in blank else f"{v:.6f}" for c, v in enumerate(table[r])]
        lines.append(f"{frame},{frame / 120:.6f}," + ",".join(cells))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _skeleton(frames: int, offset: float, seed: int) -> np.ndarray:
    """``(F, 9, 3)`` bone origins in metres, y up (Motive's frame), in MOTIVE_SKELETON_JOINT_MAP order."""
    rng = np.random.default_rng(seed)
    pose = np.array(
        [
            [0.0, 1.45, 0.0],  # Neck
            [0.18, 1.40, 0.0],  # LUArm
            [-0.18, 1.40, 0.0],  # RUArm
            [0.2, 1.12, 0.05],  # LFArm
            [-0.2, 1.12, 0.05],  # RFArm
            [0.22, 0.88, 0.15],  # LHand
            [-0.22, 0.88, 0.15],  # RHand
            [0.0, 0.95, 0.0],  # Hip
            [0.0, 1.55, 0.0],  # Head
        ]
    )
    walk = np.cumsum(rng.normal(0, 0.002, (frames, 1, 3)), axis=0)
    return pose + walk + [offset, 0.0, 0.0]


def test_skeleton_bones_two_skeletons_gaps_skipped_frames_and_an_object(tmp_path):
    frames = [10, 11, 12, 14, 15, 16]  # frame 13 is not in the export
    a, b = _skeleton(6, 0.0, 1), _skeleton(6, 1.5, 2)
    baton = np.linspace([0.3, 1.0, 0.2], [0.5, 1.1, 0.3], 6)
    path = tmp_path / "take.csv"
    write_skeleton_take(
        path,
        {"Skeleton 001": a, "Skeleton 002": b},
        frames=frames,
        empty={("Skeleton 002", "LHand"): [2]},
        baton=baton,
    )
    episode = read_motive_csv(path)
    assert episode.metadata["joint_map"] == "motive-skeleton" and episode.metadata["source_up_axis"] == "y"
    assert list(episode.persons) == ["Skeleton 001", "Skeleton 002"] and episode.num_frames == 7
    assert episode.joint_names == (*REQUIRED_JOINTS, "Head")
    to_z = up_axis_rotation("y")
    row_of = [f - frames[0] for f in frames]
    for name, pos in (("Skeleton 001", a), ("Skeleton 002", b)):
        track = episode.persons[name]
        seen = ~track.missing[row_of]
        np.testing.assert_allclose(track.positions[row_of][seen], (pos @ to_z.T)[seen], atol=1e-6)
        assert track.missing[3].all()  # the skipped frame
    gap = episode.persons["Skeleton 002"].missing
    assert gap[2, episode.joint_names.index("LWristOut")] and gap.sum() == 9 + 1
    assert episode.metadata["first_frame"] == 10
    np.testing.assert_allclose(episode.objects["Baton"][row_of], baton @ to_z.T, atol=1e-6)
    np.testing.assert_allclose(episode.objects["Baton"][3], (baton[2] + baton[3]) / 2 @ to_z.T, atol=1e-6)
    assert episode.metadata["object_missing_frames"] == {"Baton": 1}


def test_marker_names_use_the_comad_preset_and_motive2_layout(tmp_path):
    """CoMaD's marker names are Motive's upper-body marker set names: markers need no user map."""
    names = (
        "BackTop",
        "LShoulderBack",
        "RShoulderBack",
        "LElbowOut",
        "RElbowOut",
        "LWristOut",
        "RWristOut",
        "WaistLBack",
    )
    pos = _skeleton(5, 0.0, 3)[:, :8]
    path = tmp_path / "markers.csv"
    write_skeleton_take(
        path, {"Actor": pos}, frames=list(range(5)), parent_row=False, bone_names=names, units="Meters"
    )
    text = path.read_text().replace("Bone", "Marker")
    path.write_text(text)
    episode = read_motive_csv(path)
    assert episode.metadata["joint_map"] == "comad" and episode.joint_names == REQUIRED_JOINTS
    np.testing.assert_allclose(episode.persons["Actor"].positions, pos @ up_axis_rotation("y").T, atol=1e-6)


def test_bad_input_names_file_line_and_value(tmp_path):
    other = tmp_path / "other.csv"
    other.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(DataError, match=r"other\.csv: line 1: not a Motive export"):
        read_motive_csv(other)
    good = tmp_path / "good.csv"
    write_skeleton_take(good, {"S": _skeleton(4, 0.0, 4)}, frames=[0, 1, 2, 3])
    lines = good.read_text().splitlines()
    bad = tmp_path / "bad.csv"
    cells = lines[9].split(",")
    cells[6] = "x1"  # the Hip bone's Position X (cells 2-5 are its rotation)
    bad.write_text("\n".join([*lines[:9], ",".join(cells), *lines[10:]]))
    with pytest.raises(DataError, match=r"bad\.csv: line 10 column 7: malformed number \(got 'x1'\)"):
        read_motive_csv(bad)
    inches = tmp_path / "inches.csv"
    inches.write_text(good.read_text().replace("Length Units,Millimeters", "Length Units,Inches"))
    with pytest.raises(DataError, match=r"Length Units: unknown unit .*got 'Inches'"):
        read_motive_csv(inches)
    slow = tmp_path / "slow.csv"
    slow.write_text(good.read_text().replace("Export Frame Rate,120.000000", "Export Frame Rate,60.000000"))
    with pytest.raises(DataError, match=r"Export Frame Rate: disagrees with the Time column \(120\.0\d+ Hz"):
        read_motive_csv(slow)
    backwards = tmp_path / "backwards.csv"
    backwards.write_text("\n".join([*lines[:8], lines[9], lines[8], *lines[10:]]))
    with pytest.raises(DataError, match=r"line 10 column Frame: frame numbers must be increasing"):
        read_motive_csv(backwards)
    with pytest.raises(DataError, match=r"joint map \(user\) 'Head': no marker or bone 'Skull'"):
        read_motive_csv(good, joint_map={**MOTIVE_SKELETON_JOINT_MAP, "Head": "Skull"})
    with pytest.raises(DataError, match="a Motive export is one .csv file"):
        read_episodes(tmp_path, format="motive")


def test_data_info_on_the_real_export(tmp_path, capsys):
    from manicast.cli import main

    map_file = tmp_path / "glider.json"
    map_file.write_text(json.dumps(GLIDER_MAP))
    assert main(["data", "info", str(GLIDER), "--joint-map", str(map_file), "--up-axis", "y", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["episodes"]
    assert (out["format"], row["name"], row["frames"], row["rate_hz"]) == (
        "motive",
        "V4_throw_003",
        354,
        120.0,
    )
    assert main(["data", "info", str(GLIDER)]) == 1  # no preset fits a glider
    assert "no joint map preset ['motive-skeleton', 'comad'] fits" in capsys.readouterr().err
