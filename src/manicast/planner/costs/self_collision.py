"""Self-collision cost: keep the arm's own links apart.

The paper checks self-collision with STORM's learned jointNERF distance; we use the exact
distance of the robot's snug sphere model instead (:class:`~manicast.robot.self_collision.
SelfCollisionDistance`: the smallest gap between spheres of links that can meet). The cost is the
hinge ``max(0, threshold - gap)`` in metres (STORM: weight 5000, threshold 0.05 m). The snug
spheres need their own forward kinematics; ``stride`` evaluates them every few horizon steps
only, each value held for the following steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from manicast.planner.costs.base import CostTerm, RolloutBatch
from manicast.robot.kinematics import FrankaKinematics
from manicast.robot.self_collision import SelfCollisionDistance


@dataclass(frozen=True)
class SelfCollisionCostConfig:
    """Weight, threshold and stride of the self-collision cost.

    Attributes:
        weight: STORM's ``robot_self_collision`` weight.
        threshold: gap below which the cost grows, metres.
        stride: evaluate every ``stride``-th horizon step (1: every step).
    """

    weight: float = 5000.0
    threshold: float = 0.05
    stride: int = 1

    def __post_init__(self) -> None:
        if self.weight < 0.0:
            raise ValueError(f"SelfCollisionCostConfig.weight={self.weight!r}: must be >= 0")
        if not self.threshold > 0.0:
            raise ValueError(f"SelfCollisionCostConfig.threshold={self.threshold!r}: must be > 0")
        if self.stride < 1:
            raise ValueError(f"SelfCollisionCostConfig.stride={self.stride!r}: must be >= 1")


class SelfCollisionCost(CostTerm):
    """``max(0, threshold - smallest gap)`` per step ``(K, H)``, metres.

    Args:
        config: weight, threshold and stride.
        kinematics: the arm with the snug sphere model (its ``sphere_model`` is checked).
    """

    name: ClassVar[str] = "self_collision"

    def __init__(self, config: SelfCollisionCostConfig, kinematics: FrankaKinematics):
        super().__init__(config.weight)
        self.config = config
        self.kinematics = kinematics
        self.distance = SelfCollisionDistance(kinematics.sphere_model, margin=config.threshold)

    def gap(self, q: torch.Tensor) -> torch.Tensor:
        """Smallest self-collision gap of ``q (K, H', D)`` -> ``(K, H')``, metres.

        Values above the threshold are lower bounds (at least the threshold).
        """
        return self.distance(self.kinematics.forward(q).spheres)

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step gap deficit, metres."""
        s = self.config.stride
        gap = self.gap(batch.q[:, ::s])
        if s > 1:
            gap = gap.repeat_interleave(s, dim=1)[:, : batch.horizon]
        return torch.relu(self.config.threshold - gap)
