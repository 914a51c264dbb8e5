"""Stop cost: keep every planned velocity low enough to stop before the horizon ends.

STORM's ``stop_cost``: at step h the allowed speed is what a deceleration ``deceleration`` can
bring to rest over the remaining steps, ``v_h = deceleration * sum_{i >= h} dt_i``; the cost is
the squared excess of each joint's speed over it, summed over joints. It keeps plans "stoppable"
within the horizon, which is what lets the arm halt in time when a human appears.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from manicast.planner.costs.base import CostConfig, CostContext, CostTerm, RolloutBatch
from manicast.planner.costs.registry import register_cost


@register_cost("stop")
@dataclass(frozen=True)
class StopCostConfig(CostConfig):
    """Weight and deceleration of the stop cost.

    Attributes:
        weight: alpha_s of eq. (7) (STORM: 100).
        deceleration: braking deceleration that defines the allowed speed, rad/s^2.
    """

    weight: float = 100.0
    deceleration: float = 2.0

    def __post_init__(self) -> None:
        if self.weight < 0.0:
            raise ValueError(f"StopCostConfig.weight={self.weight!r}: must be >= 0")
        if self.deceleration <= 0.0:
            raise ValueError(f"StopCostConfig.deceleration={self.deceleration!r}: must be > 0")

    def build(self, context: CostContext) -> StopCost:
        """The term; it needs nothing from ``context``."""
        return StopCost(self)


class StopCost(CostTerm):
    """Squared speed above the stoppable speed, summed over joints ``(K, H)``."""

    name: ClassVar[str] = "stop"

    def __init__(self, config: StopCostConfig):
        super().__init__(config.weight)
        self.config = config

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step squared excess speed, (rad/s)^2."""
        remaining = torch.flip(torch.cumsum(torch.flip(batch.durations, (0,)), 0), (0,))
        allowed = (self.config.deceleration * remaining).unsqueeze(-1)  # (H, 1)
        excess = torch.relu(batch.qd.abs() - allowed)
        return excess.square().sum(dim=-1)
