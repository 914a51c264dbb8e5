"""Motive skeletons over NatNet: the templates' bones, their map to the forecast joints, bone poses.

A Motive *Skeleton* asset streams one rigid body per bone: its position is the bone's proximal
joint, its orientation a unit quaternion ``(qx, qy, qz, qw)``. The model definition names the
bones; Motive 2.x names them ``<asset>_<bone>`` (``Skeleton_LUArm`` for the default asset name
``Skeleton``), Motive 3.x streams the bare bone name: :func:`bone_key` reads both.

Templates (Motive's *Skeleton Marker Sets*, bone names as Motive gives them):

===========================  ===============================================================
template                     bones
===========================  ===============================================================
Conventional Upper Body      Hip, Ab, Chest, Neck, Head, L/RShoulder, L/RUArm, L/RFArm, L/RHand
Baseline, Conventional Full  the 13 above + L/RThigh, L/RShin, L/RFoot, L/RToe
Body
Baseline + fingers           the 21 above + L/R Thumb1-3, Index1-3, Middle1-3, Ring1-3, Pinky1-3
Conventional Lower Body      Hip, L/RThigh, L/RShin, L/RFoot, L/RToe (no arms: cannot be mapped)
===========================  ===============================================================

(:func:`template_of` names the template in a log line only; reading a skeleton needs nothing but
the 8 bones of the map.) Every template with arms names its upper-body bones alike, so the default map
(:data:`MOTIVE_JOINT_BONES`) is the same for each, as for the KTH handover recordings
(:mod:`manicast.data.optitrack`): a bone's origin is its proximal joint, so shoulders = ``UArm``,
elbows = ``FArm``, wrists = ``Hand``, ``BackTop`` = ``Neck`` (the top of the chest, C7), the waist
reference ``WaistLBack`` = ``Hip`` (the pelvis). Another map is a
:attr:`~manicast.runtime.natnet_source.NatNetSourceConfig.joint_bones`.

:func:`bone_poses` goes the other way, for ``manicast stream --as skeleton``: the 13 bones of the
Conventional Upper Body from a recording's joints (positions and orientations: see there).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Final

import numpy as np

from manicast.skeleton import WAIST_JOINT

_ARMS: Final = tuple(f"{s}{b}" for s in "LR" for b in ("Shoulder", "UArm", "FArm", "Hand"))
_LEGS: Final = tuple(f"{s}{b}" for s in "LR" for b in ("Thigh", "Shin", "Foot", "Toe"))
_DIGITS: Final = ("Thumb", "Index", "Middle", "Ring", "Pinky")
_FINGERS: Final = tuple(f"{s}{f}{i}" for s in "LR" for f in _DIGITS for i in (1, 2, 3))

#: The bones of the Conventional Upper Body template, parents first.
UPPER_BODY_BONES: Final[tuple[str, ...]] = ("Hip", "Ab", "Chest", "Neck", "Head", *_ARMS)
#: Motive's skeleton templates (see the module docstring): template name -> bone names.
SKELETON_TEMPLATES: Final[dict[str, tuple[str, ...]]] = {
    "Conventional Upper Body": UPPER_BODY_BONES,
    "Baseline": (*UPPER_BODY_BONES, *_LEGS),
    "Baseline + fingers": (*UPPER_BODY_BONES, *_LEGS, *_FINGERS),
    "Conventional Lower Body": ("Hip", *_LEGS),
}
#: Default map observation joint -> bone (every template with arms).
MOTIVE_JOINT_BONES: Final[tuple[tuple[str, str], ...]] = (
    ("BackTop", "Neck"),
    ("LShoulderBack", "LUArm"),
    ("RShoulderBack", "RUArm"),
    ("LElbowOut", "LFArm"),
    ("RElbowOut", "RFArm"),
    ("LWristOut", "LHand"),
    ("RWristOut", "RHand"),
    ("WaistLBack", "Hip"),
)
#: Parent of each Conventional Upper Body bone (None: the root).
UPPER_BODY_PARENTS: Final[dict[str, str | None]] = {
    "Hip": None,
    "Ab": "Hip",
    "Chest": "Ab",
    "Neck": "Chest",
    "Head": "Neck",
    "LShoulder": "Chest",
    "LUArm": "LShoulder",
    "LFArm": "LUArm",
    "LHand": "LFArm",
    "RShoulder": "Chest",
    "RUArm": "RShoulder",
    "RFArm": "RUArm",
    "RHand": "RFArm",
}
#: The point each streamed bone points to (None: it keeps its parent's orientation).
_DISTAL: Final[dict[str, str | None]] = {
    "Hip": "Ab",
    "Ab": "Chest",
    "Chest": "Neck",
    "Neck": "Head",
    "Head": None,
    "LShoulder": "LUArm",
    "LUArm": "LFArm",
    "LFArm": "LHand",
    "LHand": None,
    "RShoulder": "RUArm",
    "RUArm": "RFArm",
    "RFArm": "RHand",
    "RHand": None,
}
#: The bone axis :func:`bone_poses` points from a bone's position to its distal point.
BONE_AXIS: Final[np.ndarray] = np.array([0.0, 1.0, 0.0])


def bone_key(bone: str, skeleton: str) -> str:
    """A bone's template name: ``bone`` without a leading ``"<skeleton>_"`` (Motive 2.x's prefix)."""
    prefix = f"{skeleton}_"
    return bone[len(prefix) :] if bone.startswith(prefix) and len(bone) > len(prefix) else bone


def template_of(bones: Sequence[str]) -> str | None:
    """The template whose bones are exactly ``bones`` (template names, any order), or None."""
    wanted = set(bones)
    return next((name for name, template in SKELETON_TEMPLATES.items() if set(template) == wanted), None)


def missing_bones(bones: Sequence[str], joint_bones: Sequence[tuple[str, str]]) -> list[str]:
    """Bones of the map ``joint_bones`` that ``bones`` lacks, in map order."""
    have = set(bones)
    return [bone for _, bone in joint_bones if bone not in have]


def _shortest_arc(directions: np.ndarray) -> np.ndarray:
    """``(..., 4)`` quaternions ``(x, y, z, w)`` turning :data:`BONE_AXIS` onto unit ``directions``."""
    axis = np.broadcast_to(BONE_AXIS, directions.shape)
    w = 1.0 + np.einsum("...i,...i->...", axis, directions)
    q = np.concatenate([np.cross(axis, directions), w[..., None]], axis=-1)
    opposite = w < 1e-9  # pointing against the axis: half a turn about x
    q[opposite] = (1.0, 0.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _joint(positions: Mapping[str, np.ndarray], missing: Mapping[str, np.ndarray], name: str) -> tuple:
    return positions[name].astype(np.float64), missing[name]


def bone_poses(
    positions: Mapping[str, np.ndarray], missing: Mapping[str, np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 13 Conventional Upper Body bones (:data:`UPPER_BODY_BONES`) of a recorded person.

    Positions (each bone's proximal joint, as Motive places them): ``Hip`` = ``WaistLBack``,
    ``Neck`` = ``BackTop``, ``L/RUArm`` = ``L/RShoulderBack``, ``L/RFArm`` = ``L/RElbowOut``,
    ``L/RHand`` = ``L/RWristOut``: exactly the recorded float32 values, so the default map reads
    back the recording bit for bit. The others are placed between them: ``Ab`` and ``Chest`` at
    1/3 and 2/3 of the way from ``Hip`` to ``Neck``, ``L/RShoulder`` halfway from ``Neck`` to
    ``L/RUArm``, ``Head`` at the recording's ``Head`` joint if it has one, else the mean of
    ``HeadTop``, ``HeadFront`` and ``HeadSide`` (CoMaD), else 0.25 of ``Hip``-to-``Neck`` above
    ``Neck``.

    Orientations: the shortest-arc rotation turning the bone's +y axis (:data:`BONE_AXIS`) onto
    the unit vector from its position to its distal point (``Hip`` -> ``Ab`` -> ``Chest`` ->
    ``Neck`` -> ``Head``, ``L/RShoulder`` -> ``L/RUArm`` -> ``L/RFArm`` -> ``L/RHand``); ``Head``
    and the hands keep their parent's orientation; a bone of zero length, or whose distal point
    is missing, is the identity.

    Args:
        positions: joint name -> ``(F, 3)`` positions in metres (at least :data:`REQUIRED_JOINTS`).
        missing: joint name -> ``(F,)`` bool, True where the joint was not observed.

    Returns:
        ``(F, 13, 3)`` float32 positions, ``(F, 13, 4)`` float32 quaternions ``(x, y, z, w)``
        and ``(F, 13)`` bool ``valid`` (False where a joint the bone's position uses is missing).
    """
    by_bone: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for joint, bone in MOTIVE_JOINT_BONES:
        by_bone[bone] = (positions[joint].astype(np.float32), np.asarray(missing[joint], bool))
    hip, hip_m = _joint(positions, missing, WAIST_JOINT)
    neck, neck_m = _joint(positions, missing, "BackTop")
    by_bone["Ab"] = ((hip + (neck - hip) / 3).astype(np.float32), hip_m | neck_m)
    by_bone["Chest"] = ((hip + 2 * (neck - hip) / 3).astype(np.float32), hip_m | neck_m)
    for side in "LR":
        arm, arm_m = _joint(positions, missing, f"{side}ShoulderBack")
        by_bone[f"{side}Shoulder"] = (((neck + arm) / 2).astype(np.float32), neck_m | arm_m)
    head_parts = ("HeadTop", "HeadFront", "HeadSide")
    if "Head" in positions:
        head, head_m = _joint(positions, missing, "Head")
    elif all(p in positions for p in head_parts):
        head = np.mean([positions[p] for p in head_parts], axis=0)
        head_m = np.any([missing[p] for p in head_parts], axis=0)
    else:
        head, head_m = neck + 0.25 * (neck - hip), hip_m | neck_m
    by_bone["Head"] = (np.asarray(head, np.float32), np.asarray(head_m, bool))
    pos = np.stack([by_bone[b][0] for b in UPPER_BODY_BONES], axis=1)
    valid = ~np.stack([by_bone[b][1] for b in UPPER_BODY_BONES], axis=1)
    quat = np.zeros((*pos.shape[:2], 4))
    quat[..., 3] = 1.0
    for i, bone in enumerate(UPPER_BODY_BONES):
        distal = _DISTAL[bone]
        if distal is None:
            parent = UPPER_BODY_PARENTS[bone]
            assert parent is not None
            quat[:, i] = quat[:, UPPER_BODY_BONES.index(parent)]
            continue
        j = UPPER_BODY_BONES.index(distal)
        d = pos[:, j].astype(np.float64) - pos[:, i]
        length = np.linalg.norm(d, axis=-1)
        ok = (length > 1e-9) & valid[:, i] & valid[:, j] & np.isfinite(length)
        quat[ok, i] = _shortest_arc(d[ok] / length[ok, None])
    return pos, quat.astype(np.float32), valid


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    """``(3, 3)`` rotation matrix of a quaternion ``(x, y, z, w)`` (normalised first)."""
    x, y, z, w = np.asarray(q, np.float64) / max(float(np.linalg.norm(q)), 1e-12)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def local_to_global(positions: np.ndarray, orientations: np.ndarray, parents: Sequence[int]) -> np.ndarray:
    """Global bone positions from Motive's *local* skeleton coordinates.

    In local coordinates each bone's pose is relative to its parent's: ``p = p_parent + R_parent
    @ p_local`` and ``R = R_parent @ R_local``; a root's pose is global.

    Args:
        positions: ``(B, 3)`` local positions, metres.
        orientations: ``(B, 4)`` local quaternions ``(x, y, z, w)``.
        parents: ``B`` indices of each bone's parent bone, -1 for a root.

    Returns:
        ``(B, 3)`` float64 global positions, metres.

    Raises:
        ValueError: when the parents form a cycle.
    """
    n = len(parents)
    rot: list[np.ndarray | None] = [None] * n
    out = np.zeros((n, 3))
    done = [False] * n

    def resolve(b: int, depth: int = 0) -> None:
        if done[b]:
            return
        if depth > n:
            raise ValueError(f"skeleton bone parents form a cycle (bone index {b})")
        local = _quat_matrix(orientations[b])
        p = parents[b]
        if p < 0:
            out[b], rot[b] = positions[b], local
        else:
            resolve(p, depth + 1)
            parent_rot = rot[p]
            assert parent_rot is not None
            out[b] = out[p] + parent_rot @ np.asarray(positions[b], np.float64)
            rot[b] = parent_rot @ local
        done[b] = True

    for b in range(n):
        resolve(b)
    return out


def global_to_local(
    positions: np.ndarray, orientations: np.ndarray, parents: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`local_to_global` for one frame: ``(B, 3)`` and ``(B, 4)`` local poses."""
    pos = np.asarray(positions, np.float64)
    local_pos = pos.copy()
    local_q = np.asarray(orientations, np.float64).copy()
    for b, p in enumerate(parents):
        if p < 0:
            continue
        r_parent = _quat_matrix(orientations[p])
        local_pos[b] = r_parent.T @ (pos[b] - pos[p])
        local_q[b] = _quat_multiply(_quat_conjugate(orientations[p]), orientations[b])
    return local_pos, local_q


def _quat_conjugate(q: np.ndarray) -> np.ndarray:
    x, y, z, w = np.asarray(q, np.float64)
    return np.array([-x, -y, -z, w])


def _quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )
