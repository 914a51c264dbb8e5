"""Self-collision cost: keep the arm's own links apart.

The paper checks self-collision with STORM's learned jointNERF distance; we use the exact
distance of the robot's snug sphere model instead (:class:`~manicast.robot.self_collision.
SelfCollisionDistance`: the smallest gap between spheres of links that can meet), its centres
coming from the rollout's one kinematics sweep. The cost is the hinge ``max(0, threshold - gap)``
in metres (STORM: weight 5000, threshold 0.05 m).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from manicast.planner.costs.base import CostConfig, CostContext, CostTerm, RolloutBatch
from manicast.planner.costs.registry import register_cost
from manicast.robot.self_collision import SelfCollisionDistance
from manicast.robot.spheres import SPHERE_MODELS, SphereModel


@register_cost("self_collision")
@dataclass(frozen=True)
class SelfCollisionCostConfig(CostConfig):
    """Weight and threshold of the self-collision cost.

    Attributes:
        weight: STORM's ``robot_self_collision`` weight.
        threshold: gap below which the cost grows, metres.
        spheres: the sphere model whose gaps are measured (``"fine"``: 38 snug spheres; one of
            :data:`~manicast.robot.spheres.SPHERE_MODELS`).
    """

    weight: float = 5000.0
    threshold: float = 0.05
    spheres: str = "fine"

    def __post_init__(self) -> None:
        if self.weight < 0.0:
            raise ValueError(f"SelfCollisionCostConfig.weight={self.weight!r}: must be >= 0")
        if not self.threshold > 0.0:
            raise ValueError(f"SelfCollisionCostConfig.threshold={self.threshold!r}: must be > 0")
        if self.spheres not in SPHERE_MODELS:
            raise ValueError(
                f"SelfCollisionCostConfig.spheres={self.spheres!r}: expected one of {sorted(SPHERE_MODELS)}"
            )

    def build(self, context: CostContext) -> SelfCollisionCost:
        """The term on its own ``spheres`` model; it needs nothing from ``context``."""
        return SelfCollisionCost(self, SPHERE_MODELS[self.spheres])


class SelfCollisionCost(CostTerm):
    """``max(0, threshold - smallest gap)`` per step ``(K, H)``, metres.

    Args:
        config: weight and threshold.
        sphere_model: the snug sphere model whose centres the rollout adds to the batch.
    """

    name: ClassVar[str] = "self_collision"
    requires: ClassVar[frozenset[str]] = frozenset({"other_spheres"})

    def __init__(self, config: SelfCollisionCostConfig, sphere_model: SphereModel):
        super().__init__(config.weight)
        self.config = config
        self.sphere_model = sphere_model
        self.distance = SelfCollisionDistance(sphere_model, margin=config.threshold)

    def gap(self, spheres: torch.Tensor) -> torch.Tensor:
        """Smallest self-collision gap of sphere centres ``(K, H, S, 3)`` -> ``(K, H)``, metres.

        Values above the threshold are lower bounds (at least the threshold).
        """
        return self.distance(spheres)

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step gap deficit, metres."""
        spheres = batch.other_spheres.get(self.sphere_model.name)
        if spheres is None:
            raise ValueError(
                f"SelfCollisionCost: the rollout batch carries no {self.sphere_model.name!r} spheres"
            )
        return torch.relu(self.config.threshold - self.gap(spheres))
