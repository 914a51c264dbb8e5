"""Vectorised rotation helpers shared by the motion readers (numpy, any leading batch shape).

Conventions, stated once:

* Matrices act on column vectors: ``p_world = R @ p_local``.
* :func:`euler_to_matrix` multiplies the per-axis rotations in the order the axes are listed,
  ``R = R_a0 @ R_a1 @ R_a2`` (intrinsic rotations, the BVH channel convention). The same matrix,
  read right to left, applies ``a2`` first about the fixed axes; ASF/AMC lists axes in that
  application order, so the CMU reader passes its orders reversed.
* Quaternions are ``(x, y, z, w)`` (scalar last) unless ``scalar_first=True``.
* :func:`up_axis_rotation` gives the proper rotation (det +1, right-handed) that takes a source's
  up axis to +z, the project's canonical up.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def axis_rotation(axis: str, angles_rad: np.ndarray) -> np.ndarray:
    """Rotation matrices about one coordinate axis.

    Args:
        axis: ``"x"``, ``"y"`` or ``"z"`` (case-insensitive).
        angles_rad: ``(...)`` angles in radians.

    Returns:
        ``(..., 3, 3)`` float64 rotation matrices.
    """
    a = np.asarray(angles_rad, dtype=np.float64)
    i = _AXIS_INDEX[axis.lower()]
    j, k = (i + 1) % 3, (i + 2) % 3
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3), dtype=np.float64)
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def euler_to_matrix(angles_rad: np.ndarray, axes: str) -> np.ndarray:
    """Product of per-axis rotations in listed order, ``R_axes[0] @ R_axes[1] @ ...``.

    Args:
        angles_rad: ``(..., n)`` angles in radians, one per letter of ``axes``.
        axes: ``n`` axis letters (``"ZXY"``, ``"xz"``, ...); ``n`` may be 0 (identity).

    Returns:
        ``(..., 3, 3)`` float64 rotation matrices.
    """
    a = np.asarray(angles_rad, dtype=np.float64)
    if a.shape[-1] != len(axes):
        raise ValueError(f"euler_to_matrix: {len(axes)} axes {axes!r} need as many angles (got {a.shape})")
    if not axes:
        return np.broadcast_to(np.eye(3), (*a.shape[:-1], 3, 3)).copy()
    out = axis_rotation(axes[0], a[..., 0])
    for n in range(1, len(axes)):
        out = out @ axis_rotation(axes[n], a[..., n])
    return out


def matrix_to_euler(matrices: np.ndarray, axes: str) -> np.ndarray:
    """Inverse of :func:`euler_to_matrix` for three distinct axes (Tait-Bryan).

    Args:
        matrices: ``(..., 3, 3)`` rotation matrices.
        axes: three distinct axis letters, e.g. ``"ZYX"``.

    Returns:
        ``(..., 3)`` float64 angles in radians; the middle angle lies in ``[-pi/2, pi/2]``. At gimbal
        lock the split between the outer two angles is arbitrary, but the matrix is reproduced.
    """
    if len(axes) != 3 or len({a.lower() for a in axes}) != 3:
        raise ValueError(f"matrix_to_euler: needs three distinct axes (got {axes!r})")
    m = np.asarray(matrices, dtype=np.float64)
    flat = m.reshape(-1, 3, 3)
    # scipy: upper-case letters are intrinsic rotations, R = R_a0 @ R_a1 @ R_a2. At gimbal lock
    # (middle angle +-90 degrees) it warns and sets the last angle to 0; the angles it returns still
    # rebuild the matrix exactly, so the warning carries nothing for us.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        angles = Rotation.from_matrix(flat).as_euler(axes.upper())
    return angles.reshape(*m.shape[:-2], 3)


def axis_angle_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: axis-angle vectors (direction = axis, norm = angle in rad) to matrices.

    Args:
        rotvec: ``(..., 3)`` axis-angle vectors in radians.

    Returns:
        ``(..., 3, 3)`` float64 rotation matrices (identity for a zero vector).
    """
    v = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    small = angle < 1e-12
    axis = v / np.where(small, 1.0, angle)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(*v.shape[:-1], 3, 3)
    theta = angle[..., None]
    eye = np.broadcast_to(np.eye(3), k.shape)
    out = eye + np.sin(theta) * k + (1.0 - np.cos(theta)) * (k @ k)
    return np.where(small[..., None], eye, out)


def quaternion_to_matrix(quaternions: np.ndarray, *, scalar_first: bool = False) -> np.ndarray:
    """Unit quaternions to rotation matrices (inputs are normalised first).

    Args:
        quaternions: ``(..., 4)``, ``(x, y, z, w)`` or, with ``scalar_first``, ``(w, x, y, z)``.
        scalar_first: whether the scalar part comes first.

    Returns:
        ``(..., 3, 3)`` float64 rotation matrices.
    """
    q = np.asarray(quaternions, dtype=np.float64)
    if scalar_first:
        q = q[..., [1, 2, 3, 0]]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        1 - 2 * (y * y + z * z),
        2 * (x * y - z * w),
        2 * (x * z + y * w),
        2 * (x * y + z * w),
        1 - 2 * (x * x + z * z),
        2 * (y * z - x * w),
        2 * (x * z - y * w),
        2 * (y * z + x * w),
        1 - 2 * (x * x + y * y),
    ]
    return np.stack(rows, axis=-1).reshape(*q.shape[:-1], 3, 3)


#: Source up axes that :func:`up_axis_rotation` accepts.
UP_AXES: tuple[str, ...] = ("x", "y", "z", "-x", "-y", "-z")


def up_axis_rotation(up_axis: str) -> np.ndarray:
    """Proper rotation (det +1) taking a source frame's up axis to +z.

    ``"y"`` (CMU, Motive default) is +90 degrees about x: ``(x, y, z) -> (x, -z, y)``, so the
    source's y becomes z and its z becomes -y; x is kept. ``"x"`` is -90 degrees about y,
    ``"-y"`` -90 degrees about x, ``"-x"`` +90 degrees about y, ``"-z"`` 180 degrees about x,
    ``"z"`` the identity.

    Args:
        up_axis: one of :data:`UP_AXES`.

    Returns:
        ``(3, 3)`` float64 rotation ``R`` with ``p_zup = R @ p_source``.
    """
    angles = {
        "z": ("x", 0.0),
        "y": ("x", np.pi / 2),
        "-y": ("x", -np.pi / 2),
        "-z": ("x", np.pi),
        "x": ("y", -np.pi / 2),
        "-x": ("y", np.pi / 2),
    }
    if up_axis not in angles:
        raise ValueError(f"up_axis: expected one of {UP_AXES} (got {up_axis!r})")
    axis, angle = angles[up_axis]
    return np.round(axis_rotation(axis, np.asarray(angle)), 12)
