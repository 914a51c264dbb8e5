"""End-effector goals: a world-frame position with an optional orientation."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch


def quaternion_to_matrix(quaternion: np.ndarray | Sequence[float]) -> np.ndarray:
    """Rotation matrix ``(3, 3)`` of a unit quaternion ``(w, x, y, z)`` (normalised here)."""
    w, x, y, z = np.asarray(quaternion, dtype=np.float64) / np.linalg.norm(quaternion)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class PoseGoal:
    """Where the end effector (TCP) should go, in the world frame.

    Attributes:
        position: ``(3,)`` metres.
        quaternion: ``(4,)`` orientation ``(w, x, y, z)``, or None to leave orientation free.
    """

    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        pos = np.asarray(self.position, dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"PoseGoal.position={self.position!r}: expected 3 finite numbers (m)")
        if self.quaternion is not None:
            quat = np.asarray(self.quaternion, dtype=np.float64)
            if quat.shape != (4,) or not np.all(np.isfinite(quat)):
                raise ValueError(
                    f"PoseGoal.quaternion={self.quaternion!r}: expected 4 finite numbers (w, x, y, z)"
                )
            if not 0.5 < float(np.linalg.norm(quat)) < 2.0:
                raise ValueError(
                    f"PoseGoal.quaternion={self.quaternion!r}: not near unit norm "
                    f"(|q|={float(np.linalg.norm(quat)):.3g})"
                )

    @classmethod
    def from_array(cls, value: object) -> PoseGoal:
        """A goal from a :class:`PoseGoal`, ``(3,)`` position or ``(7,)`` position + wxyz."""
        if isinstance(value, PoseGoal):
            return value
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape == (3,):
            return cls(tuple(arr.tolist()))
        if arr.shape == (7,):
            return cls(tuple(arr[:3].tolist()), tuple(arr[3:].tolist()))
        raise ValueError(
            f"goal: expected a PoseGoal, a (3,) position or a (7,) position + (w, x, y, z) "
            f"quaternion (got shape {arr.shape})"
        )

    @property
    def rotation(self) -> np.ndarray | None:
        """``(3, 3)`` rotation matrix of the goal orientation, or None."""
        return None if self.quaternion is None else quaternion_to_matrix(self.quaternion)

    def to_tensors(self, device: torch.device, dtype: torch.dtype) -> PoseGoalTensors:
        """The goal as tensors for the cost terms."""
        rot = self.rotation
        return PoseGoalTensors(
            torch.as_tensor(self.position, dtype=dtype, device=device),
            None if rot is None else torch.as_tensor(rot, dtype=dtype, device=device),
        )


@dataclass(frozen=True)
class PoseGoalTensors:
    """A goal on the planner's device: ``position (3,)`` metres, ``rotation (3, 3)`` or None."""

    position: torch.Tensor
    rotation: torch.Tensor | None
