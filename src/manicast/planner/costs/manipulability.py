"""Manipulability cost: stay away from singular arm configurations.

STORM's ``manipulability_cost``: Yoshikawa's measure ``sqrt(det(J J^T))`` of the end-effector
Jacobian (from the rollout's kinematics sweep), capped at a threshold; the cost is the normalised
shortfall, 0 when the arm is well conditioned and 1 at a singularity.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from manicast.planner.costs.base import CostConfig, CostContext, CostTerm, RolloutBatch
from manicast.planner.costs.registry import register_cost


@register_cost("manipulability")
@dataclass(frozen=True)
class ManipulabilityCostConfig(CostConfig):
    """Weight and threshold of the manipulability cost.

    Attributes:
        weight: alpha_m of eq. (7) (STORM: 100).
        threshold: manipulability at and above which the cost is zero (STORM: 0.05).
    """

    weight: float = 100.0
    threshold: float = 0.05

    def __post_init__(self) -> None:
        if self.weight < 0.0:
            raise ValueError(f"ManipulabilityCostConfig.weight={self.weight!r}: must be >= 0")
        if self.threshold <= 0.0:
            raise ValueError(f"ManipulabilityCostConfig.threshold={self.threshold!r}: must be > 0")

    def build(self, context: CostContext) -> ManipulabilityCost:
        """The term; it needs nothing from ``context``."""
        return ManipulabilityCost(self)


class ManipulabilityCost(CostTerm):
    """``(threshold - min(m, threshold)) / threshold`` per step, in [0, 1]."""

    name: ClassVar[str] = "manipulability"
    requires: ClassVar[frozenset[str]] = frozenset({"manipulability"})

    def __init__(self, config: ManipulabilityCostConfig):
        super().__init__(config.weight)
        self.config = config

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step normalised manipulability shortfall ``(K, H)``."""
        if batch.manipulability is None:
            raise ValueError("ManipulabilityCost: the rollout batch carries no manipulability")
        score = batch.manipulability.clamp(max=self.config.threshold)
        return (self.config.threshold - score) / self.config.threshold
