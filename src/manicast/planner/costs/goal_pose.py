"""End-effector goal-pose cost: distance to a goal position plus orientation error.

STORM's ``pose_cost`` with its default (linear) projection: the position term is the Euclidean
distance (metres) and the orientation term the sum over the three axes of the distance between
the goal and the current axis directions, ``sum_i ||R_g e_i - R e_i||`` (0 when aligned, at most
6). Linear, not squared, distances keep a useful signal near the goal, where MPPI's sampled
estimate of the descent direction would otherwise drown in its own noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from manicast.planner.costs.base import CostConfig, CostContext, CostTerm, RolloutBatch
from manicast.planner.costs.registry import register_cost


@register_cost("goal_pose")
@dataclass(frozen=True)
class GoalPoseCostConfig(CostConfig):
    """Weights of the goal-pose cost (STORM's ``goal_pose`` weights [10, 100]).

    Attributes:
        weight: overall weight (1 keeps the two weights below as they are; 0 disables).
        position_weight: weight of the position distance, per metre.
        orientation_weight: weight of the orientation error (unitless, in [0, 6]).
    """

    weight: float = 1.0
    position_weight: float = 100.0
    orientation_weight: float = 10.0

    def __post_init__(self) -> None:
        for name in ("weight", "position_weight", "orientation_weight"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"GoalPoseCostConfig.{name}={getattr(self, name)!r}: must be >= 0")

    def build(self, context: CostContext) -> GoalPoseCost:
        """The term; it needs nothing from ``context``."""
        return GoalPoseCost(self)


def orientation_error(rotation: torch.Tensor, goal_rotation: torch.Tensor) -> torch.Tensor:
    """``sum_i ||R_g e_i - R e_i||`` of ``(..., 3, 3)`` rotations against ``(3, 3)`` -> ``(...)``."""
    cosines = (rotation * goal_rotation).sum(dim=-2)  # (..., 3): R_g e_i . R e_i per axis
    return (2.0 - 2.0 * cosines).clamp(min=0.0).sqrt().sum(dim=-1)


class GoalPoseCost(CostTerm):
    """Weighted position distance plus orientation error to the batch's goal ``(K, H)``."""

    name: ClassVar[str] = "goal_pose"
    requires: ClassVar[frozenset[str]] = frozenset({"goal"})

    def __init__(self, config: GoalPoseCostConfig):
        super().__init__(config.weight)
        self.config = config

    def active(self, batch: RolloutBatch) -> bool:
        """Only when a goal is set."""
        return self.enabled and batch.goal is not None

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step pose error ``(K, H)``."""
        goal = batch.goal
        cost = self.config.position_weight * (batch.ee_position - goal.position).norm(dim=-1)
        if goal.rotation is not None and self.config.orientation_weight > 0.0:
            error = orientation_error(batch.ee_rotation, goal.rotation)
            cost = cost + self.config.orientation_weight * error
        return cost
