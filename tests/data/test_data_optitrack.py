"""OptiTrack per-segment CSV reader: the real KTH handover, frame conventions, and bad input."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from manicast.data.optitrack import POSE_COLUMNS, quaternion_order, read_optitrack_segments, read_pose_csv
from manicast.data.rotations import quaternion_to_matrix
from manicast.errors import DataError
from manicast.skeleton import REQUIRED_JOINTS


@pytest.fixture
def handover(kth_handover: Path):
    return read_optitrack_segments(kth_handover)


def test_real_handover_shape(handover) -> None:
    assert handover.num_frames == 801 and handover.rate_hz == 120.0
    assert handover.person_names == ["giver", "taker"] and handover.reaching_person == "giver"
    assert handover.joint_names[:8] == REQUIRED_JOINTS
    assert handover.objects["baton"].shape == (801, 3) and np.isfinite(handover.objects["baton"]).all()
    assert sorted(handover.metadata["ignored_files"]) == [
        "Wrench_giver_saved.csv",
        "Wrench_interaction_saved.csv",
        "Wrench_taker_saved.csv",
    ]


def test_real_handover_geometry(handover) -> None:
    names = handover.joint_names
    for person in handover.person_names:
        pos = handover.persons[person].positions.astype(np.float64)
        for shoulder, elbow in (("LShoulderBack", "LElbowOut"), ("RShoulderBack", "RElbowOut")):
            upper = np.linalg.norm(pos[:, names.index(shoulder)] - pos[:, names.index(elbow)], axis=-1)
            assert 0.2 < upper.min() and upper.max() < 0.4
            assert np.ptp(upper) < 1e-4  # a solved skeleton: rigid upper arm
        width = np.linalg.norm(
            pos[:, names.index("LShoulderBack")] - pos[:, names.index("RShoulderBack")], axis=-1
        )
        assert 0.2 < width.mean() < 0.5
        head_rise = pos[:, names.index("Head"), 2] - pos[:, names.index("WaistLBack"), 2]
        assert (head_rise > 0.4).all()  # z up: heads above hips in every frame
        assert (pos[:, names.index("BackTop"), 2] > pos[:, names.index("WaistLBack"), 2]).all()


def test_baton_goes_from_giver_to_taker(handover) -> None:
    baton = handover.objects["baton"]
    names = handover.joint_names
    wrists = [names.index("LWristOut"), names.index("RWristOut")]

    def nearest_person(frames: slice) -> str:
        dist = {
            p: np.linalg.norm(
                handover.persons[p].positions[frames][:, wrists] - baton[frames, None], axis=-1
            ).min()
            for p in handover.person_names
        }
        return min(dist, key=dist.get)

    assert nearest_person(slice(0, 30)) == "giver"
    assert nearest_person(slice(-30, None)) == "taker"


def test_quaternions_are_scalar_last(kth_handover: Path, handover) -> None:
    assert handover.metadata["quaternion_order"] == "xyzw"
    for parent, child in (("LUArm", "LFArm"), ("hip", "ab"), ("chest", "neck"), ("RUArm", "RFArm")):
        for person in ("giver", "taker"):
            p = read_pose_csv(kth_handover / f"{person}_{parent}_pose_saved.csv")
            c = read_pose_csv(kth_handover / f"{person}_{child}_pose_saved.csv")
            assert quaternion_order(p, c) == "xyzw"
            local = np.einsum("fji,fj->fi", quaternion_to_matrix(p[:, 3:]), c[:, :3] - p[:, :3])
            assert np.linalg.norm(local.std(axis=0)) < 1e-4  # the child's origin is fixed in the parent


def _copy_as_y_up(src: Path, dst: Path) -> None:
    """Rewrite every pose file in Motive's y-up frame: z-up (x, y, z) -> y-up (x, z, -y)."""
    dst.mkdir()
    for csv in src.glob("*.csv"):
        if csv.read_text().startswith("x,y,z"):
            t = read_pose_csv(csv)
            t[:, :3] = np.stack([t[:, 0], t[:, 2], -t[:, 1]], axis=1)
            np.savetxt(
                dst / csv.name, t, delimiter=",", header=",".join(POSE_COLUMNS), comments="", fmt="%.12g"
            )
        else:
            shutil.copy(csv, dst / csv.name)


def test_up_axis_found_from_data(kth_handover: Path, tmp_path: Path, handover) -> None:
    assert handover.metadata["source_up_axis"] == "z"
    _copy_as_y_up(kth_handover, tmp_path / "yup")
    yup = read_optitrack_segments(tmp_path / "yup")
    assert yup.metadata["source_up_axis"] == "y"
    for person in handover.person_names:
        np.testing.assert_allclose(
            yup.persons[person].positions, handover.persons[person].positions, atol=1e-6
        )
    np.testing.assert_allclose(yup.objects["baton"], handover.objects["baton"], atol=1e-6)
    forced = read_optitrack_segments(tmp_path / "yup", up_axis="z")  # a wrong override is obeyed
    assert forced.metadata["source_up_axis"] == "z"
    assert not np.allclose(forced.persons["giver"].positions, handover.persons["giver"].positions)


@pytest.fixture
def copy(kth_handover: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "handover"
    shutil.copytree(kth_handover, dst)
    return dst


def _edit_line(path: Path, lineno: int, new: str) -> None:
    lines = path.read_text().splitlines()
    lines[lineno - 1] = new
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(
    ("new", "field", "value"),
    [
        ("1,2,3,0,0,0", "line 5", "6"),
        ("1,2,3,0,0,0,1,9", "line 5", "8"),
        ("1,2,x3,0,0,0,1", "line 5 column z", "x3"),
        ("1,,3,0,0,0,1", "line 5 column y", "''"),
        ("1,nan,3,0,0,0,1", "line 5 column y", "nan"),
        ("1,2,3,0,0,inf,1", "line 5 column q2", "inf"),
    ],
)
def test_bad_rows_raise_one_clear_error(copy: Path, new: str, field: str, value: str) -> None:
    bad = copy / "taker_LHand_pose_saved.csv"
    _edit_line(bad, 5, new)
    with pytest.raises(DataError) as err:
        read_optitrack_segments(copy)
    assert err.value.path == str(bad) and err.value.field == field
    assert value in repr(err.value.value)


def test_bad_directories_raise_one_clear_error(copy: Path, tmp_path: Path) -> None:
    (copy / "taker_neck_pose_saved.csv").unlink()
    with pytest.raises(DataError, match="person 'taker'.*'neck'"):
        read_optitrack_segments(copy)
    short = copy / "giver_hip_pose_saved.csv"
    short.write_text("\n".join(short.read_text().splitlines()[:-1]) + "\n")
    with pytest.raises(DataError, match="differ in length"):
        read_optitrack_segments(copy)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataError, match="no <person>_<segment>"):
        read_optitrack_segments(empty)
    header = tmp_path / "h.csv"
    header.write_text("x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,1\n")
    with pytest.raises(DataError, match="h.csv: header"):
        read_pose_csv(header)
