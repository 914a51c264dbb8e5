"""AMASS npz reader: a generated skeleton and motion with closed-form joints, both skeleton forms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from manicast.data.amass import (
    SMPL_PARENTS,
    load_smpl_skeleton,
    read_amass_directory,
    read_amass_npz,
    save_smpl_skeleton,
)
from manicast.data.plausibility import PlausibilityLimits, using_limits
from manicast.errors import DataError
from manicast.skeleton import REQUIRED_JOINTS


@pytest.fixture(autouse=True)
def _synthetic_motion_is_not_a_body():
    """These tests write format-level toy motion (random walks, unit cubes, teleports, -123 m values):
    only finiteness is checked here; the plausibility limits have their own tests
    (tests/data/test_data_plausibility.py)."""
    with using_limits(PlausibilityLimits.off()):
        yield


# Offsets from the parent along the axes (metres, z up); pelvis at (0, 0, 1).
_OFFSETS = {
    1: (0.1, 0, -0.1),
    2: (-0.1, 0, -0.1),
    3: (0, 0, 0.1),
    4: (0, 0, -0.4),
    5: (0, 0, -0.4),
    6: (0, 0, 0.1),
    7: (0, 0, -0.4),
    8: (0, 0, -0.4),
    9: (0, 0, 0.1),
    10: (0, 0.1, 0),
    11: (0, 0.1, 0),
    12: (0, 0, 0.2),
    13: (0.05, 0, 0.15),
    14: (-0.05, 0, 0.15),
    15: (0, 0, 0.1),
    16: (0.15, 0, 0),
    17: (-0.15, 0, 0),
    18: (0.3, 0, 0),
    19: (-0.3, 0, 0),
    20: (0.25, 0, 0),
    21: (-0.25, 0, 0),
    22: (0.1, 0, 0),
    23: (-0.1, 0, 0),
}


def _rest_joints() -> np.ndarray:
    joints = np.zeros((24, 3))
    joints[0] = (0, 0, 1)
    for i in range(1, 24):
        joints[i] = joints[SMPL_PARENTS[i]] + _OFFSETS[i]
    return joints


def _poses(width: int) -> np.ndarray:
    """Frame 0 rest; frame 1 left shoulder +90 about z, left elbow -90 about y; frame 2 root +90 about z."""
    poses = np.zeros((3, width))
    poses[1, 3 * 16 : 3 * 16 + 3] = (0, 0, np.pi / 2)
    poses[1, 3 * 18 : 3 * 18 + 3] = (0, -np.pi / 2, 0)
    poses[2, 0:3] = (0, 0, np.pi / 2)
    return poses


def _trans() -> np.ndarray:
    return np.array([[0, 0, 0], [0, 0, 0], [1, 2, 3]], dtype=float)


def _expected() -> dict[str, np.ndarray]:
    j = _rest_joints()
    rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=float)
    turned = _trans()[2] + j[0] + (j - j[0]) @ rz.T
    frame1 = j.copy()
    frame1[18] = j[16] + (0, 0.3, 0)  # the upper arm turned from +x to +y
    frame1[20] = frame1[18] + (0, 0, 0.25)  # Rz(90) @ Ry(-90) sends +x to +z
    idx = {"BackTop": 12, "LShoulderBack": 16, "RShoulderBack": 17, "LElbowOut": 18, "RElbowOut": 19}
    idx |= {"LWristOut": 20, "RWristOut": 21, "WaistLBack": 0, "Head": 15}
    return {name: np.stack([j[i], frame1[i], turned[i]]) for name, i in idx.items()}


def _write_motion(path: Path, width: int = 156, **extra) -> Path:
    fields = {
        "poses": _poses(width),
        "trans": _trans(),
        "mocap_framerate": np.array(60.0),
        "betas": np.zeros(16),
        "gender": np.array("female"),
    }
    fields.update(extra)
    fields = {k: v for k, v in fields.items() if v is not None}
    with path.open("wb") as fh:
        np.savez(fh, **fields)
    return path


@pytest.fixture
def skeleton(tmp_path: Path) -> Path:
    return save_smpl_skeleton(tmp_path / "skeleton.npz", _rest_joints())


def _check(episode, shift=(0.0, 0.0, 0.0)) -> None:
    assert episode.joint_names[:8] == REQUIRED_JOINTS
    pos = episode.persons["subject"].positions
    for name, points in _expected().items():
        want = points + np.asarray(shift)
        np.testing.assert_allclose(pos[:, episode.joint_names.index(name)], want, atol=1e-6, err_msg=name)


@pytest.mark.parametrize("width", [156, 72, 165])
def test_closed_form_joints(tmp_path: Path, skeleton: Path, width: int) -> None:
    ep = read_amass_npz(_write_motion(tmp_path / "walk_poses.npz", width), skeleton)
    _check(ep)
    assert ep.rate_hz == 60.0 and ep.num_frames == 3 and ep.name == "walk_poses"
    assert ep.metadata["format"] == "amass-npz" and ep.metadata["pose_joints"] == width // 3
    assert ep.metadata["gender"] == "female" and ep.metadata["betas_applied"] is False


def test_smplx_rate_key_and_override(tmp_path: Path, skeleton: Path) -> None:
    path = _write_motion(tmp_path / "m.npz", mocap_framerate=None, mocap_frame_rate=np.array(120.0))
    assert read_amass_npz(path, skeleton).rate_hz == 120.0
    assert read_amass_npz(path, skeleton, rate_hz=30.0).rate_hz == 30.0


def test_model_file_with_regressor_and_shape(tmp_path: Path) -> None:
    joints = _rest_joints()
    extra = np.random.default_rng(0).normal(size=(6, 3))  # vertices the regressor ignores
    v_template = np.concatenate([joints, extra])
    regressor = np.zeros((24, 30))
    regressor[np.arange(24), np.arange(24)] = 1.0
    shapedirs = np.zeros((30, 3, 10))
    shapedirs[:, 2, 0] = 0.01  # beta 0 lifts every vertex by 1 cm
    model = tmp_path / "smplh_model.npz"
    kintree = np.stack([np.array(SMPL_PARENTS, dtype=np.int64) % 2**32, np.arange(24)]).astype(np.uint32)
    with model.open("wb") as fh:
        np.savez(fh, v_template=v_template, J_regressor=regressor, kintree_table=kintree, shapedirs=shapedirs)
    betas = np.zeros(16)
    betas[0] = 2.0
    ep = read_amass_npz(_write_motion(tmp_path / "m.npz", betas=betas), model)
    assert ep.metadata["betas_applied"] is True
    _check(ep, shift=(0.0, 0.0, 0.02))
    np.testing.assert_allclose(load_smpl_skeleton(model).joints, joints)


def test_directory_skips_shape_and_skeleton(tmp_path: Path) -> None:
    root = tmp_path / "CMU" / "01"
    root.mkdir(parents=True)
    skel = save_smpl_skeleton(root / "skeleton.npz", _rest_joints())
    _write_motion(root / "01_02_poses.npz")
    _write_motion(root / "01_01_poses.npz")
    with (root / "shape.npz").open("wb") as fh:
        np.savez(fh, betas=np.zeros(16), gender=np.array("male"))
    episodes = read_amass_directory(tmp_path, skel)
    assert [e.name for e in episodes] == ["01_01_poses", "01_02_poses"]
    assert all(e.metadata["subject"] == "01" for e in episodes)


@pytest.mark.parametrize(
    ("extra", "field", "value"),
    [
        ({"poses": None}, "poses", "trans"),
        ({"poses": np.zeros((3, 50))}, "poses", "(3, 50)"),
        ({"poses": np.zeros((3, 57))}, "poses", "(3, 57)"),
        ({"trans": np.zeros((2, 3))}, "trans", "(2, 3)"),
        ({"trans": None}, "trans", "poses"),
        ({"mocap_framerate": None}, "mocap_framerate", "poses"),
        ({"mocap_framerate": np.array(-5.0)}, "mocap_framerate", "-5.0"),
        ({"poses": np.where(np.arange(156) == 4, np.nan, 0.0)[None].repeat(3, 0)}, "poses[0, 4]", "nan"),
        ({"trans": np.array([[0, 0, 0], [0, np.inf, 0], [0, 0, 0]])}, "trans[1, 1]", "inf"),
    ],
)
def test_bad_motion_raises_one_clear_error(
    tmp_path: Path, skeleton: Path, extra, field: str, value: str
) -> None:
    path = _write_motion(tmp_path / "bad.npz", **extra)
    with pytest.raises(DataError) as err:
        read_amass_npz(path, skeleton)
    assert err.value.path == str(path)
    assert err.value.field == field
    assert value in repr(err.value.value)


def test_bad_skeleton_raises_one_clear_error(tmp_path: Path) -> None:
    motion = _write_motion(tmp_path / "m.npz")
    cases = {
        "no_j.npz": ({"parents": np.array(SMPL_PARENTS)}, "J"),
        "no_parents.npz": ({"J": _rest_joints()}, "parents"),
        "short.npz": ({"J": _rest_joints()[:20], "parents": np.array(SMPL_PARENTS[:20])}, "J"),
        "order.npz": (
            {"J": _rest_joints(), "parents": np.array(SMPL_PARENTS[:5] + (7,) + SMPL_PARENTS[6:])},
            "parents",
        ),
        "float_parents.npz": (
            {"J": _rest_joints(), "parents": np.array(SMPL_PARENTS, dtype=float)},
            "parents",
        ),
    }
    for name, (fields, field) in cases.items():
        path = tmp_path / name
        with path.open("wb") as fh:
            np.savez(fh, **fields)
        with pytest.raises(DataError) as err:
            read_amass_npz(motion, path)
        assert err.value.path == str(path) and err.value.field == field, name
    not_npz = tmp_path / "text.npz"
    not_npz.write_text("not a zip")
    with pytest.raises(DataError, match="text.npz: file"):
        read_amass_npz(motion, not_npz)
    with pytest.raises(DataError, match="does not exist"):
        read_amass_npz(tmp_path / "absent.npz", save_smpl_skeleton(tmp_path / "s.npz", _rest_joints()))
