"""Human-collision cost: keep the robot's spheres clear of the forecast human capsules.

The human over the horizon is the robot's occupancy model (torso, upper-arm, forearm and hand
capsules per step, or the WORST spheres), built by :mod:`manicast.planner.human`; the robot is
its coarse sphere model. For every particle and step the clearance is the smallest
sphere-to-capsule surface distance (:class:`~manicast.robot.distances.SphereCapsuleDistance`,
exact below the margin, which is all a hinge needs), and the cost is ``max(0, margin -
clearance)`` in metres (STORM's primitive-collision weight, 5000).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from manicast.planner.costs.base import CostConfig, CostContext, CostTerm, RolloutBatch
from manicast.planner.costs.registry import register_cost
from manicast.robot.distances import SphereCapsuleDistance
from manicast.robot.spheres import SphereModel


@register_cost("human_collision")
@dataclass(frozen=True)
class HumanCollisionCostConfig(CostConfig):
    """Weight and margin of the human-collision cost.

    Attributes:
        weight: alpha_c for the human (STORM's primitive-collision weight, 5000).
        margin: clearance below which the cost grows, metres.
    """

    weight: float = 5000.0
    margin: float = 0.10

    def __post_init__(self) -> None:
        if self.weight < 0.0:
            raise ValueError(f"HumanCollisionCostConfig.weight={self.weight!r}: must be >= 0")
        if not self.margin > 0.0:
            raise ValueError(f"HumanCollisionCostConfig.margin={self.margin!r}: must be > 0")

    def build(self, context: CostContext) -> HumanCollisionCost:
        """The term, with the rollout sphere model of ``context``."""
        return HumanCollisionCost(self, context.kinematics.sphere_model)


class HumanCollisionCost(CostTerm):
    """``max(0, margin - clearance)`` per step ``(K, H)``, metres.

    Args:
        config: weight and margin.
        spheres: the sphere model of the rollout's ``spheres``.
    """

    name: ClassVar[str] = "human_collision"
    requires: ClassVar[frozenset[str]] = frozenset({"spheres", "human"})

    def __init__(self, config: HumanCollisionCostConfig, spheres: SphereModel):
        super().__init__(config.weight)
        self.config = config
        self.distance = SphereCapsuleDistance(spheres, margin=config.margin)

    def active(self, batch: RolloutBatch) -> bool:
        """Only when a human is known."""
        return self.enabled and batch.human is not None

    def clearance(self, batch: RolloutBatch) -> torch.Tensor:
        """Smallest sphere-capsule distance ``(K, H)``, metres.

        Values above the margin are lower bounds (at least the margin), which a hinge ignores.
        """
        if batch.spheres is None:
            raise ValueError("HumanCollisionCost: the rollout batch carries no robot spheres")
        return self.distance(batch.spheres, batch.human)

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step clearance deficit, metres."""
        return torch.relu(self.config.margin - self.clearance(batch))
