"""Manipulability cost: stay away from singular arm configurations.

STORM's ``manipulability_cost``: Yoshikawa's measure ``sqrt(det(J J^T))`` of the end-effector
Jacobian (:meth:`~manicast.robot.kinematics.FrankaKinematics.manipulability`), capped at a
threshold; the cost is the normalised shortfall, 0 when the arm is well conditioned and 1 at a
singularity. The Jacobian is the priciest quantity after the forward kinematics; ``stride``
evaluates it every few horizon steps only, each value held for the following steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from manicast.planner.costs.base import CostTerm, RolloutBatch
from manicast.robot.kinematics import FrankaKinematics


@dataclass(frozen=True)
class ManipulabilityCostConfig:
    """Weight, threshold and stride of the manipulability cost.

    Attributes:
        weight: alpha_m of eq. (7) (STORM: 100).
        threshold: manipulability at and above which the cost is zero (STORM: 0.05).
        stride: evaluate every ``stride``-th horizon step (1: every step).
    """

    weight: float = 100.0
    threshold: float = 0.05
    stride: int = 1

    def __post_init__(self) -> None:
        if self.weight < 0.0:
            raise ValueError(f"ManipulabilityCostConfig.weight={self.weight!r}: must be >= 0")
        if self.threshold <= 0.0:
            raise ValueError(f"ManipulabilityCostConfig.threshold={self.threshold!r}: must be > 0")
        if self.stride < 1:
            raise ValueError(f"ManipulabilityCostConfig.stride={self.stride!r}: must be >= 1")


class ManipulabilityCost(CostTerm):
    """``(threshold - min(m, threshold)) / threshold`` per step, in [0, 1].

    Args:
        config: weight, threshold and stride.
        kinematics: the arm (its ``manipulability``).
    """

    name: ClassVar[str] = "manipulability"

    def __init__(self, config: ManipulabilityCostConfig, kinematics: FrankaKinematics):
        super().__init__(config.weight)
        self.config = config
        self.kinematics = kinematics

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step normalised manipulability shortfall ``(K, H)``."""
        s = self.config.stride
        q = batch.q[:, ::s]
        score = self.kinematics.manipulability(q).clamp(max=self.config.threshold)
        if s > 1:
            score = score.repeat_interleave(s, dim=1)[:, : batch.horizon]
        return (self.config.threshold - score) / self.config.threshold
