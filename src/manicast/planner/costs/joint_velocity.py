"""Joint-velocity cost: a small quadratic penalty on joint speed.

A 7-joint arm reaching a 6-D pose has a free direction (its null space) in which no other term
has a preference, and MPPI's noisy weighted average random-walks along it: the end effector
stays on the goal while the elbow keeps drifting. A light ``sum_d qd_d^2`` damps that drift and
lets the arm settle (STORM carries the same idea as its ``zero_vel`` term, off in its reacher
config, where the arm's tiny acceleration range did the damping instead).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from manicast.planner.costs.base import CostConfig, CostContext, CostTerm, RolloutBatch
from manicast.planner.costs.registry import register_cost


@register_cost("joint_velocity")
@dataclass(frozen=True)
class JointVelocityCostConfig(CostConfig):
    """Weight of the joint-velocity cost.

    Attributes:
        weight: cost per (rad/s)^2, summed over joints.
    """

    weight: float = 1.0

    def __post_init__(self) -> None:
        if self.weight < 0.0:
            raise ValueError(f"JointVelocityCostConfig.weight={self.weight!r}: must be >= 0")

    def build(self, context: CostContext) -> JointVelocityCost:
        """The term; it needs nothing from ``context``."""
        return JointVelocityCost(self)


class JointVelocityCost(CostTerm):
    """``sum_d qd_d^2`` per step ``(K, H)``, (rad/s)^2."""

    name: ClassVar[str] = "joint_velocity"

    def __init__(self, config: JointVelocityCostConfig):
        super().__init__(config.weight)
        self.config = config

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step squared joint speed."""
        return batch.qd.square().sum(dim=-1)
