"""AMASS motion (SMPL-family ``.npz``) with a user-supplied SMPL skeleton.

An AMASS file holds ``poses`` ``(F, 3 P)`` axis-angle rotations in radians of ``P`` joints (SMPL:
24, SMPL-H: 52, SMPL-X: 55; the first 22 are the same body joints in every model), ``trans``
``(F, 3)`` root translation in metres, and ``mocap_framerate`` (SMPL-X releases:
``mocap_frame_rate``) in Hz. AMASS is z-up already, so positions are kept as they are.

The body model is not redistributable, so the skeleton comes from the user, in either form:

* the tiny skeleton npz this module defines (:func:`save_smpl_skeleton`): ``J`` ``(N, 3)`` float
  rest joint positions in metres and ``parents`` ``(N,)`` int (``-1`` for the root), ``N >= 22``;
* an SMPL / SMPL-H model npz: ``v_template`` ``(V, 3)``, ``J_regressor`` ``(N, V)`` (dense),
  ``kintree_table`` ``(2, N)``, and optionally ``shapedirs`` ``(V, 3, S)``; then
  ``J = J_regressor @ (v_template + shapedirs @ betas)`` with the motion file's ``betas``.

Forward kinematics over the 22 body joints: ``G_0 = R_0``, ``p_0 = J_0 + trans``,
``p_i = p_parent + G_parent @ (J_i - J_parent)``, ``G_i = G_parent @ R_i``.
Output joints: BackTop = neck (12), shoulders = 16 (left) / 17 (right), elbows = 18 / 19,
wrists = 20 / 21, waist reference = pelvis (0), Head = head (15).
"""

from __future__ import annotations

import logging
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from manicast.data.episode import Episode, PersonTrack
from manicast.data.plausibility import check_episode
from manicast.data.rotations import axis_angle_to_matrix
from manicast.errors import DataError

logger = logging.getLogger(__name__)

#: Body joints shared by SMPL, SMPL-H and SMPL-X (the first 22 of ``poses``).
SMPL_BODY_JOINTS = 22
#: SMPL's kinematic tree (24 joints).
SMPL_PARENTS: tuple[int, ...] = (
    -1,
    0,
    0,
    0,
    1,
    2,
    3,
    4,
    5,
    6,
    7,
    8,
    9,
    9,
    9,
    12,
    13,
    14,
    16,
    17,
    18,
    19,
    20,
    21,
)
#: Output joint name -> SMPL joint index.
SMPL_JOINT_INDEX: dict[str, int] = {
    "BackTop": 12,
    "LShoulderBack": 16,
    "RShoulderBack": 17,
    "LElbowOut": 18,
    "RElbowOut": 19,
    "LWristOut": 20,
    "RWristOut": 21,
    "WaistLBack": 0,
    "Head": 15,
}
_RATE_KEYS = ("mocap_framerate", "mocap_frame_rate")


@dataclass(frozen=True)
class SmplSkeleton:
    """Rest joints and tree of an SMPL-family body.

    Attributes:
        joints: ``(N, 3)`` float64 rest joint positions in metres (z up, AMASS frame).
        parents: ``(N,)`` int parent indices, ``-1`` for the root.
        source: the file it was read from.
        shapedirs: ``(V, 3, S)`` shape blend shapes when read from a model file, else None.
        v_template: ``(V, 3)`` template vertices when read from a model file, else None.
        j_regressor: ``(N, V)`` joint regressor when read from a model file, else None.
    """

    joints: np.ndarray
    parents: np.ndarray
    source: str
    shapedirs: np.ndarray | None = None
    v_template: np.ndarray | None = None
    j_regressor: np.ndarray | None = None

    def joints_for(self, betas: np.ndarray | None) -> tuple[np.ndarray, bool]:
        """Rest joints for shape ``betas`` (``(S',)``); returns ``(joints (N, 3), betas_applied)``."""
        if betas is None or self.shapedirs is None or self.v_template is None or self.j_regressor is None:
            return self.joints, False
        count = min(len(betas), self.shapedirs.shape[2])
        vertices = self.v_template + self.shapedirs[:, :, :count] @ betas[:count]
        return self.j_regressor @ vertices, True


def _load_npz(path: Path) -> dict[str, np.ndarray]:
    """Arrays of an npz that load without pickle (pickled ones, e.g. an object ``gender``, are skipped)."""
    try:
        with open(path, "rb") as fh:
            data = np.load(fh, allow_pickle=False)
            if not hasattr(data, "files"):  # a bare .npy array, not an archive of named arrays
                raise DataError(
                    path, "file", "holds one unnamed array, not an npz of named arrays", data.shape
                )
            with data:
                arrays = {}
                for key in data.files:
                    try:
                        arrays[key] = data[key]
                    except ValueError:
                        logger.debug("%s: key %r needs pickle; not loaded", path, key)
                return arrays
    except FileNotFoundError:
        raise DataError(path, "file", "does not exist", str(path)) from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise DataError(path, "file", "is not a readable npz", str(err)) from None


def _finite_array(path: Path, key: str, value: np.ndarray, shape_hint: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(path, key, f"expected a numeric array {shape_hint}", value.dtype) from None
    bad = np.argwhere(~np.isfinite(array))
    if bad.size:
        where = tuple(int(i) for i in bad[0])
        raise DataError(path, f"{key}{list(where)}", "must be finite", float(array[where]))
    return array


def _parents_from(path: Path, data: dict[str, np.ndarray]) -> np.ndarray:
    if "parents" in data:
        raw = np.asarray(data["parents"]).reshape(-1)
        key = "parents"
    elif "kintree_table" in data:
        table = np.asarray(data["kintree_table"])
        if table.ndim != 2 or table.shape[0] != 2:
            raise DataError(path, "kintree_table", "expected shape (2, N)", table.shape)
        raw = table[0]
        key = "kintree_table"
    else:
        raise DataError(path, "parents", "missing (need 'parents' or 'kintree_table')", sorted(data))
    if not np.issubdtype(raw.dtype, np.integer):
        raise DataError(path, key, "expected integers", raw.dtype)
    parents = raw.astype(np.int64)
    parents[0] = -1  # SMPL model files store the root's parent as 2**32 - 1
    return parents


def load_smpl_skeleton(path: str | Path) -> SmplSkeleton:
    """Read a skeleton npz (tiny ``J`` + ``parents`` form, or an SMPL/SMPL-H model npz).

    Args:
        path: the skeleton file.

    Returns:
        The skeleton, rest joints in metres.

    Raises:
        DataError: for missing keys, wrong shapes, non-finite values, or a tree whose first 22
            joints do not list parents before children.
    """
    path = Path(path)
    data = _load_npz(path)
    parents = _parents_from(path, data)
    model = {}
    if "J" in data:
        joints = _finite_array(path, "J", data["J"], "(N, 3)")
    elif "J_regressor" in data and "v_template" in data:
        v_template = _finite_array(path, "v_template", data["v_template"], "(V, 3)")
        regressor = _finite_array(path, "J_regressor", data["J_regressor"], "(N, V)")
        if v_template.ndim != 2 or v_template.shape[1] != 3:
            raise DataError(path, "v_template", "expected shape (V, 3)", v_template.shape)
        if regressor.ndim != 2 or regressor.shape[1] != v_template.shape[0]:
            raise DataError(
                path, "J_regressor", f"expected shape (N, {v_template.shape[0]})", regressor.shape
            )
        joints = regressor @ v_template
        model = {"v_template": v_template, "j_regressor": regressor}
        if "shapedirs" in data:
            shapedirs = _finite_array(path, "shapedirs", data["shapedirs"], "(V, 3, S)")
            if shapedirs.ndim != 3 or shapedirs.shape[:2] != v_template.shape:
                raise DataError(
                    path, "shapedirs", f"expected shape ({v_template.shape[0]}, 3, S)", shapedirs.shape
                )
            model["shapedirs"] = shapedirs
    else:
        raise DataError(path, "J", "missing (need 'J', or 'J_regressor' with 'v_template')", sorted(data))
    if joints.ndim != 2 or joints.shape[1] != 3 or joints.shape[0] < SMPL_BODY_JOINTS:
        raise DataError(path, "J", f"expected shape (N >= {SMPL_BODY_JOINTS}, 3)", joints.shape)
    if parents.shape != (joints.shape[0],):
        raise DataError(path, "parents", f"expected shape ({joints.shape[0]},)", parents.shape)
    body = parents[1:SMPL_BODY_JOINTS]
    if ((body < 0) | (body >= np.arange(1, SMPL_BODY_JOINTS))).any():
        raise DataError(
            path, "parents", "each body joint needs an earlier parent", parents[:SMPL_BODY_JOINTS].tolist()
        )
    return SmplSkeleton(joints=joints, parents=parents, source=str(path), **model)


def save_smpl_skeleton(path: str | Path, joints: np.ndarray, parents: np.ndarray | None = None) -> Path:
    """Write the tiny skeleton npz (``J``, ``parents``) that :func:`read_amass_npz` accepts.

    Args:
        path: destination ``.npz``.
        joints: ``(N, 3)`` rest joint positions in metres, z up (e.g. ``J_regressor @ v_template``).
        parents: ``(N,)`` parent indices (``-1`` root); default :data:`SMPL_PARENTS` for 24 joints.

    Returns:
        The written path.
    """
    joints = np.asarray(joints, dtype=np.float64)
    parents = np.asarray(SMPL_PARENTS[: joints.shape[0]] if parents is None else parents, dtype=np.int64)
    path = Path(path)
    with path.open("wb") as fh:
        np.savez(fh, J=joints, parents=parents)
    load_smpl_skeleton(path)  # refuse to leave a file the reader would reject
    return path


def smpl_forward_kinematics(
    skeleton_joints: np.ndarray, parents: np.ndarray, poses: np.ndarray, trans: np.ndarray
) -> np.ndarray:
    """Joint positions of the 22 body joints, batched over frames.

    Args:
        skeleton_joints: ``(N >= 22, 3)`` rest joints in metres.
        parents: ``(N,)`` parents, each body joint's parent earlier than itself.
        poses: ``(F, 3 P)`` axis-angle in radians, ``P >= 22``.
        trans: ``(F, 3)`` root translation in metres.

    Returns:
        ``(F, 22, 3)`` float64 positions in metres.
    """
    frames = poses.shape[0]
    rot = axis_angle_to_matrix(poses[:, : 3 * SMPL_BODY_JOINTS].reshape(frames, SMPL_BODY_JOINTS, 3))
    positions = [skeleton_joints[0] + trans]
    world = [rot[:, 0]]
    for i in range(1, SMPL_BODY_JOINTS):
        p = int(parents[i])
        positions.append(positions[p] + world[p] @ (skeleton_joints[i] - skeleton_joints[p]))
        world.append(world[p] @ rot[:, i])
    return np.stack(positions, axis=1)


def read_amass_npz(
    path: str | Path, skeleton_path: str | Path | SmplSkeleton, *, rate_hz: float | None = None
) -> Episode:
    """Read one AMASS ``.npz`` into an :class:`Episode` (one person, ``"subject"``).

    Args:
        path: the motion file (``poses``, ``trans``, ``mocap_framerate``; ``betas`` optional).
        skeleton_path: the skeleton file (see module docstring) or an already loaded skeleton.
        rate_hz: override the file's frame rate in Hz (required if the file has none).

    Returns:
        ``F`` frames of the joints in :data:`SMPL_JOINT_INDEX`, metres, z up, float32.

    Raises:
        DataError: for a missing or malformed ``poses``/``trans``/frame rate, non-finite values, or
            a bad skeleton file.
    """
    path = Path(path)
    skeleton = skeleton_path if isinstance(skeleton_path, SmplSkeleton) else load_smpl_skeleton(skeleton_path)
    data = _load_npz(path)
    if "poses" not in data:
        raise DataError(path, "poses", "missing", sorted(data))
    poses = _finite_array(path, "poses", data["poses"], "(F, 3 P)")
    if poses.ndim != 2 or poses.shape[1] % 3 or poses.shape[1] < 3 * SMPL_BODY_JOINTS or poses.shape[0] < 1:
        raise DataError(
            path, "poses", f"expected shape (F >= 1, 3 P) with P >= {SMPL_BODY_JOINTS}", poses.shape
        )
    if "trans" not in data:
        raise DataError(path, "trans", "missing", sorted(data))
    trans = _finite_array(path, "trans", data["trans"], "(F, 3)")
    if trans.shape != (poses.shape[0], 3):
        raise DataError(path, "trans", f"expected shape ({poses.shape[0]}, 3)", trans.shape)
    if rate_hz is None:
        key = next((k for k in _RATE_KEYS if k in data), None)
        if key is None:
            raise DataError(path, "mocap_framerate", "missing (pass rate_hz)", sorted(data))
        rate = _finite_array(path, key, data[key], "()")
        if rate.size != 1 or not rate.reshape(-1)[0] > 0:
            raise DataError(path, key, "expected one positive number of Hz", rate.tolist())
        rate_hz = float(rate.reshape(-1)[0])
    elif not (math.isfinite(rate_hz) and rate_hz > 0):
        raise DataError(path, "rate_hz", "must be a positive number of Hz", rate_hz)
    betas = _finite_array(path, "betas", data["betas"], "(S,)").reshape(-1) if "betas" in data else None
    rest, betas_applied = skeleton.joints_for(betas)
    positions = smpl_forward_kinematics(rest, skeleton.parents, poses, trans)
    positions = positions[:, list(SMPL_JOINT_INDEX.values())]
    gender = data.get("gender")
    metadata = {
        "format": "amass-npz",
        "subject": path.parent.name,
        "skeleton": skeleton.source,
        "pose_joints": poses.shape[1] // 3,
        "betas_applied": betas_applied,
    }
    if gender is not None and gender.dtype.kind in "US":
        metadata["gender"] = str(gender.reshape(-1)[0] if gender.ndim else gender.item())
    return check_episode(
        Episode(
            persons={"subject": PersonTrack.from_positions(positions)},
            joint_names=tuple(SMPL_JOINT_INDEX),
            rate_hz=rate_hz,
            name=path.stem,
            source=str(path),
            metadata=metadata,
        )
    )


def read_amass_directory(
    path: str | Path, skeleton_path: str | Path, *, progress: bool = False
) -> list[Episode]:
    """Read every AMASS motion ``.npz`` under ``path`` (recursively), sorted by path.

    AMASS's per-subject ``shape.npz`` (betas only) and the skeleton file itself are skipped.

    Args:
        path: a directory such as ``AMASS/CMU``.
        skeleton_path: the skeleton file (see module docstring).
        progress: show a tqdm progress bar.

    Returns:
        One :class:`Episode` per motion file.

    Raises:
        DataError: if ``path`` is not a directory, holds no motion file, or a file is malformed.
    """
    root = Path(path)
    if not root.is_dir():
        raise DataError(root, "directory", "is not a directory", str(root))
    skeleton = load_smpl_skeleton(skeleton_path)
    skip = Path(skeleton_path).resolve()
    files = [f for f in sorted(root.rglob("*.npz")) if f.name != "shape.npz" and f.resolve() != skip]
    if not files:
        raise DataError(root, "directory", "contains no motion .npz files", str(root))
    episodes = []
    for file in tqdm(files, desc="AMASS files", unit="file", disable=not progress):
        episodes.append(read_amass_npz(file, skeleton))
        logger.debug("read %s: %d frames", file, episodes[-1].num_frames)
    return episodes
