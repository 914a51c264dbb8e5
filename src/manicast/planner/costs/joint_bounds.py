"""Joint-bound cost: keep positions and velocities inside limits shrunk by a margin.

STORM's ``bound_cost``: the bounds are moved inwards by a fraction of each joint's half range, and
the cost is the norm of how far a state lies beyond them. The rollout already clamps states to
the true limits; this term steers plans away before they get there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from manicast.planner.costs.base import CostConfig, CostContext, CostTerm, RolloutBatch
from manicast.planner.costs.registry import register_cost


@register_cost("joint_bounds")
@dataclass(frozen=True)
class JointBoundsCostConfig(CostConfig):
    """Weight and margins of the joint-bound cost.

    Attributes:
        weight: alpha_j of eq. (7) (STORM: 100).
        position_margin: inward margin of the position bounds, fraction of the half range
            (STORM: 0.1).
        velocity_margin: inward margin of the velocity bounds, fraction of the limit.
    """

    weight: float = 100.0
    position_margin: float = 0.1
    velocity_margin: float = 0.1

    def __post_init__(self) -> None:
        if self.weight < 0.0:
            raise ValueError(f"JointBoundsCostConfig.weight={self.weight!r}: must be >= 0")
        for name in ("position_margin", "velocity_margin"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise ValueError(f"JointBoundsCostConfig.{name}={value!r}: must lie in [0, 1)")

    def build(self, context: CostContext) -> JointBoundsCost:
        """The term, with the joint limits of ``context``."""
        lim = context.limits
        return JointBoundsCost(self, lim.q_min, lim.q_max, lim.v_max)


class JointBoundsCost(CostTerm):
    """Norm of the position (rad) and velocity (rad/s) excess beyond the shrunk bounds."""

    name: ClassVar[str] = "joint_bounds"

    def __init__(
        self,
        config: JointBoundsCostConfig,
        q_min: torch.Tensor,
        q_max: torch.Tensor,
        v_max: torch.Tensor,
    ):
        """Build the term.

        Args:
            config: weight and margins.
            q_min: ``(D,)`` lower position limits, radians.
            q_max: ``(D,)`` upper position limits, radians.
            v_max: ``(D,)`` velocity limits, rad/s.
        """
        super().__init__(config.weight)
        self.config = config
        shrink = config.position_margin * 0.5 * (q_max - q_min)
        self.q_low, self.q_high = q_min + shrink, q_max - shrink
        self.v_high = (1.0 - config.velocity_margin) * v_max

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step excess norm ``(K, H)``."""
        over_q = torch.relu(batch.q - self.q_high) + torch.relu(self.q_low - batch.q)
        over_v = torch.relu(batch.qd.abs() - self.v_high)
        return (over_q.square().sum(-1) + over_v.square().sum(-1)).sqrt()
