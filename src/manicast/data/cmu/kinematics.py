"""Forward kinematics of an ASF skeleton driven by an AMC motion: bone end positions in metres.

A bone's position is its far end: the bone's local rotation is ``L = C @ M @ C^-1`` (``C`` from
``axis``, ``M`` from the frame's dof angles), its world rotation ``W = W_parent @ L``, and its end
``end_parent + W @ (length * dir)``. Euler orders are application orders (``C = Rz @ Ry @ Rx`` for
``XYZ``). CMU lengths (and root translations) are in the ASF length unit; :data:`CMU_LENGTH_TO_METRES`
turns them into metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from manicast.data.cmu.amc import AmcMotion
from manicast.data.cmu.asf import TRANSLATION_DOFS, AsfSkeleton
from manicast.data.rotations import euler_to_matrix

#: CMU length unit to metres (CMU FAQ: lengths are inches scaled by 1/0.45).
CMU_LENGTH_TO_METRES = 0.056444


@dataclass(frozen=True)
class AsfPose:
    """Forward kinematics of a trial, in the ASF frame (y-up for CMU) and metres.

    Attributes:
        bone_names: ``N`` names, ``root`` first, parents before children.
        ends: ``(F, N, 3)`` float64 far end of each bone in metres (``root``: the root position).
        world: ``(F, N, 3, 3)`` world rotations ``W`` (a bone's local one is ``W_parent^T @ W``).
    """

    bone_names: tuple[str, ...]
    ends: np.ndarray
    world: np.ndarray


def _asf_euler(angles_rad: np.ndarray, order: str) -> np.ndarray:
    """Rotation that applies ``order[0]`` first (ASF convention): ``R_last @ ... @ R_first``."""
    return euler_to_matrix(angles_rad[..., ::-1], order[::-1])


def _times_constant(batch: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``batch @ matrix`` for ``(F, 3, 3) @ (3, 3)`` as one BLAS call."""
    return (batch.reshape(-1, 3) @ matrix).reshape(batch.shape)


def asf_forward_kinematics(
    skeleton: AsfSkeleton, motion: AmcMotion, *, length_scale_m: float = CMU_LENGTH_TO_METRES
) -> AsfPose:
    """Bone end positions of every frame, batched over frames (one rotation per bone).

    Internally each bone carries its axis frame ``A = W @ C``, so ``A_b = A_parent @ (C_p^T C_b)
    @ M_b``: one constant and one per-frame product per bone.

    Args:
        skeleton: from :func:`parse_asf`.
        motion: from :func:`parse_amc`, ``F`` frames.
        length_scale_m: metres per ASF length unit (CMU: 0.056444).

    Returns:
        The pose in the ASF frame (y-up for CMU), metres.
    """
    frames = motion.num_frames
    angle_scale = math.pi / 180.0 if motion.degrees else 1.0
    root_values = motion.values["root"]
    translation = np.zeros((frames, 3))
    rot_angles, rot_axes = [], ""
    for n, channel in enumerate(skeleton.root_order):
        if channel in TRANSLATION_DOFS:
            translation[:, TRANSLATION_DOFS.index(channel)] = root_values[:, n]
        else:
            rot_angles.append(root_values[:, n] * angle_scale)
            rot_axes += channel[1]
    c_root = _asf_euler(skeleton.root_axis_rad, skeleton.root_axis_order)
    m_root = _asf_euler(np.stack(rot_angles, axis=-1) if rot_angles else np.zeros((frames, 0)), rot_axes)
    names = ("root", *skeleton.bones)
    index = {n: i for i, n in enumerate(names)}
    axes_c = [c_root]
    frames_a = [c_root @ m_root]  # A = W @ C
    ends = [(skeleton.root_position + translation) * length_scale_m]
    world = [_times_constant(frames_a[0], c_root.T)]
    for bone in skeleton.bones.values():
        p = index[bone.parent]
        c = _asf_euler(bone.axis_rad, bone.axis_order)
        a = _times_constant(frames_a[p], axes_c[p].T @ c)
        if bone.dof:
            angles = motion.values[bone.name] * angle_scale
            a = a @ _asf_euler(angles, "".join(d[1] for d in bone.dof))
        offset = c.T @ (bone.direction * (bone.length * length_scale_m))
        ends.append(ends[p] + a @ offset)
        world.append(_times_constant(a, c.T))
        axes_c.append(c)
        frames_a.append(a)
    return AsfPose(bone_names=names, ends=np.stack(ends, axis=1), world=np.stack(world, axis=1))
