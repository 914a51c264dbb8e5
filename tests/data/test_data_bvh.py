"""BVH reader/writer: a closed-form generated file, a CMU ASF/AMC round trip, and bad input."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from manicast.data.bvh import (
    CMU_BVH_JOINTS,
    POSITION_CHANNELS,
    BvhJoint,
    parse_bvh,
    read_bvh,
    write_bvh,
    write_cmu_trial_bvh,
)
from manicast.data.cmu import read_cmu_trial
from manicast.data.plausibility import PlausibilityLimits, using_limits
from manicast.errors import DataError
from manicast.skeleton import FORECAST_BONES, REQUIRED_JOINTS


@pytest.fixture(autouse=True)
def _synthetic_motion_is_not_a_body():
    """These tests write format-level toy motion (random walks, unit cubes, teleports, -123 m values):
    only finiteness is checked here; the plausibility limits have their own tests
    (tests/data/test_data_plausibility.py)."""
    with using_limits(PlausibilityLimits.off()):
        yield


ZXY = ("Zrotation", "Xrotation", "Yrotation")


def _toy_joints() -> list[BvhJoint]:
    """CMU-named upper body, y up, unit = 0.1 m; depth-first order."""

    def j(name: str, parent: int, offset, channels=ZXY, end=False) -> BvhJoint:
        return BvhJoint(name, parent, np.array(offset, dtype=float), () if end else channels, end)

    return [
        j("Hips", -1, [0, 0, 0], POSITION_CHANNELS + ZXY),  # 0
        j("Spine1", 0, [0, 5, 0]),  # 1
        j("Neck", 1, [0, 5, 0]),  # 2
        j("Head", 2, [0, 2, 0]),  # 3
        j("Head_end", 3, [0, 2, 0], end=True),  # 4
        j("LeftShoulder", 1, [0, 5, 0]),  # 5
        j("LeftArm", 5, [2, 0, 0]),  # 6
        j("LeftForeArm", 6, [3, 0, 0]),  # 7
        j("LeftHand", 7, [2.5, 0, 0]),  # 8
        j("LeftHand_end", 8, [1, 0, 0], end=True),  # 9
        j("RightShoulder", 1, [0, 5, 0]),  # 10
        j("RightArm", 10, [-2, 0, 0]),  # 11
        j("RightForeArm", 11, [-3, 0, 0]),  # 12
        j("RightHand", 12, [-2.5, 0, 0]),  # 13
        j("RightHand_end", 13, [-1, 0, 0], end=True),  # 14
    ]


def _column(joints: list[BvhJoint], joint: str, channel: str) -> int:
    col = 0
    for j in joints:
        if j.name == joint:
            return col + j.channels.index(channel)
        col += len(j.channels)
    raise KeyError(joint)


def _zup(p) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def test_generated_file_closed_form(tmp_path: Path) -> None:
    joints = _toy_joints()
    values = np.zeros((3, sum(len(j.channels) for j in joints)))
    values[:, _column(joints, "Hips", "Yposition")] = 10.0
    # frame 1: left shoulder joint (LeftArm) Zrotation 90 -> the arm points up (+y)
    values[1, _column(joints, "LeftArm", "Zrotation")] = 90.0
    # frame 1: right arm Zrotation 90 then Xrotation 90 in channel order: R = Rz @ Rx
    values[1, _column(joints, "RightArm", "Zrotation")] = 90.0
    values[1, _column(joints, "RightArm", "Xrotation")] = 90.0
    # frame 2: root moved and turned 90 about y
    values[2, _column(joints, "Hips", "Xposition")] = 4.0
    values[2, _column(joints, "Hips", "Yrotation")] = 90.0
    path = write_bvh(tmp_path / "toy.bvh", joints, values, 1 / 120)
    ep = read_bvh(path, length_scale_m=0.1)
    assert ep.joint_names[:8] == REQUIRED_JOINTS and ep.rate_hz == 120.0 and ep.num_frames == 3
    expected = {  # file frame (y up), metres
        "WaistLBack": [[0, 1, 0], [0, 1, 0], [0.4, 1, 0]],
        "BackTop": [[0, 2, 0], [0, 2, 0], [0.4, 2, 0]],
        "Head": [[0, 2.2, 0], [0, 2.2, 0], [0.4, 2.2, 0]],
        "LShoulderBack": [[0.2, 2, 0], [0.2, 2, 0], [0.4, 2, -0.2]],
        "LElbowOut": [[0.5, 2, 0], [0.2, 2.3, 0], [0.4, 2, -0.5]],
        "LWristOut": [[0.75, 2, 0], [0.2, 2.55, 0], [0.4, 2, -0.75]],
        "RShoulderBack": [[-0.2, 2, 0], [-0.2, 2, 0], [0.4, 2, 0.2]],
        # Rx keeps -x; Rz(90) sends -x to -y: the right arm hangs down
        "RElbowOut": [[-0.5, 2, 0], [-0.2, 1.7, 0], [0.4, 2, 0.5]],
        "RWristOut": [[-0.75, 2, 0], [-0.2, 1.45, 0], [0.4, 2, 0.75]],
    }
    pos = ep.persons["subject"].positions
    for name, points in expected.items():
        np.testing.assert_allclose(pos[:, ep.joint_names.index(name)], _zup(points), atol=1e-6, err_msg=name)


def test_write_then_parse_keeps_hierarchy_and_values(tmp_path: Path) -> None:
    joints = _toy_joints()
    rng = np.random.default_rng(1)
    values = rng.uniform(-90, 90, size=(7, sum(len(j.channels) for j in joints))).round(6)
    bvh = parse_bvh(write_bvh(tmp_path / "r.bvh", joints, values, 0.01))
    assert [j.name for j in bvh.joints] == [j.name for j in joints]
    assert [j.parent for j in bvh.joints] == [j.parent for j in joints]
    assert [j.channels for j in bvh.joints] == [j.channels for j in joints]
    np.testing.assert_allclose(np.stack([j.offset for j in bvh.joints]), np.stack([j.offset for j in joints]))
    np.testing.assert_allclose(bvh.values, values, atol=1e-6)
    assert bvh.frame_time_s == pytest.approx(0.01)


def test_writer_refuses_bad_hierarchy_and_table(tmp_path: Path) -> None:
    joints = _toy_joints()
    width = sum(len(j.channels) for j in joints)
    breadth_first = [joints[0], joints[1], joints[5], joints[10], replace(joints[6], parent=2)]
    with pytest.raises(ValueError, match="depth-first"):
        write_bvh(tmp_path / "x.bvh", breadth_first, np.zeros((1, 18)), 0.01)
    with pytest.raises(ValueError, match="shape"):
        write_bvh(tmp_path / "x.bvh", joints, np.zeros((2, width + 1)), 0.01)
    with pytest.raises(ValueError, match="finite"):
        write_bvh(tmp_path / "x.bvh", joints, np.full((2, width), np.nan), 0.01)


@pytest.mark.parametrize("trial", ["03/03_02"])
def test_cmu_round_trip_through_bvh(cmu_mocap: Path, tmp_path: Path, trial: str) -> None:
    subject = trial.split("/")[0]
    asf, amc = cmu_mocap / subject / f"{subject}.asf", cmu_mocap / f"{trial}.amc"
    path = write_cmu_trial_bvh(asf, amc, tmp_path / "trial.bvh")
    direct, via_bvh = read_cmu_trial(asf, amc), read_bvh(path)
    assert via_bvh.joint_names == direct.joint_names
    assert via_bvh.num_frames == direct.num_frames and via_bvh.rate_hz == 120.0
    np.testing.assert_allclose(
        via_bvh.persons["subject"].positions, direct.persons["subject"].positions, atol=1e-4
    )
    pos = via_bvh.persons["subject"].positions
    for a, b in FORECAST_BONES:
        assert np.ptp(np.linalg.norm(pos[:, a] - pos[:, b], axis=-1)) < 1e-5
    names = {j.name for j in parse_bvh(path).joints}
    assert set(CMU_BVH_JOINTS.values()) <= names and {"LowerBack", "Spine", "Spine1", "LeftShoulder"} <= names


def test_joint_map_and_missing_joint(tmp_path: Path) -> None:
    joints = _toy_joints()
    values = np.zeros((2, sum(len(j.channels) for j in joints)))
    path = write_bvh(tmp_path / "toy.bvh", joints, values, 1 / 30)
    custom = {**CMU_BVH_JOINTS, "BackTop": "Spine1", "LWristTip": "LeftHand_end"}
    ep = read_bvh(path, length_scale_m=1.0, up_axis="z", joint_map=custom)
    assert ep.joint_names[-1] == "LWristTip" and ep.rate_hz == 30.0
    np.testing.assert_allclose(ep.persons["subject"].positions[0, -1], [8.5, 10, 0])
    np.testing.assert_allclose(ep.persons["subject"].positions[0, 0], [0, 5, 0])
    with pytest.raises(DataError, match="Neck2"):
        read_bvh(path, joint_map={**CMU_BVH_JOINTS, "BackTop": "Neck2"})
    with pytest.raises(ValueError, match="WaistLBack"):
        read_bvh(path, joint_map={k: v for k, v in CMU_BVH_JOINTS.items() if k != "WaistLBack"})


@pytest.fixture
def toy_text(tmp_path: Path) -> str:
    joints = _toy_joints()
    values = np.zeros((3, sum(len(j.channels) for j in joints)))
    return write_bvh(tmp_path / "toy.bvh", joints, values, 1 / 120).read_text()


@pytest.mark.parametrize(
    ("edit", "field", "value"),
    [
        (
            lambda t: t.replace("OFFSET 0.000000 5.000000", "OFFSET 0.000000 5.0x0000", 1),
            "Spine1 OFFSET",
            "5.0x0000",
        ),
        (lambda t: t.replace("Frames: 3", "Frames: 4"), "Frames", "4"),
        (lambda t: t.rstrip("\n") + " 0.0\n", "frame 2", "40"),
        (lambda t: t[: t.rindex("0.000000")] + "nan", "frame 2", "nan"),
        (lambda t: t[: t.rindex("0.000000")] + "zero", "frame 2", "zero"),
        (
            lambda t: t.replace(
                "CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation Wrotation", 1
            ),
            "CHANNELS",
            "Wrotation",
        ),
        (lambda t: t.replace("MOTION", "MOTON"), "MOTION", "None"),
    ],
)
def test_bad_bvh_raises_one_clear_error(tmp_path: Path, toy_text: str, edit, field: str, value: str) -> None:
    path = tmp_path / "bad.bvh"
    path.write_text(edit(toy_text))
    with pytest.raises(DataError) as err:
        read_bvh(path)
    assert err.value.path == str(path)
    assert field in err.value.field
    assert value in repr(err.value.value)
