"""The task term: alpha_t times the sum of the task terms ``T(xi_R | xi_H)`` given to the MPC.

The task terms (stirring, handover, table setting: :class:`~manicast.planner.costs.base.TaskCost`)
come with the planner (``ArmMPC(config, task_costs=[...])``), not with the config; this term adds
them, weighted by alpha_t of eq. (7), after every other term of the paper's objective. Each task
term receives the batch and the forecast exactly as the caller passed it to ``ArmMPC.command``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import torch

from manicast.planner.costs.base import (
    CostConfig,
    CostContext,
    CostTerm,
    RolloutBatch,
    TaskCost,
    task_cost_requires,
)
from manicast.planner.costs.registry import register_cost


@register_cost("task")
@dataclass(frozen=True)
class TaskTermsConfig(CostConfig):
    """Weight of the task terms.

    Attributes:
        weight: alpha_t of eq. (7), the weight of the sum of the task terms.
    """

    weight: float = 1.0

    def __post_init__(self) -> None:
        if self.weight < 0.0:
            raise ValueError(f"TaskTermsConfig.weight={self.weight!r}: must be >= 0")

    def build(self, context: CostContext) -> TaskTerms:
        """The term, with the task terms of ``context``."""
        return TaskTerms(self, context.task_costs)


class TaskTerms(CostTerm):
    """``sum_i T_i(batch, forecast)`` per step ``(K, H)``; inactive without task terms.

    Args:
        config: the weight alpha_t.
        task_costs: the task terms.
    """

    name: ClassVar[str] = "task"

    def __init__(self, config: TaskTermsConfig, task_costs: Sequence[TaskCost] = ()):
        super().__init__(config.weight)
        self.config = config
        self.task_costs = list(task_costs)

    def reads(self) -> frozenset[str]:
        """What the task terms read of a batch, together (see :func:`.task_cost_requires`)."""
        return frozenset().union(*(task_cost_requires(c) for c in self.task_costs))

    def active(self, batch: RolloutBatch) -> bool:
        """Only when there are task terms."""
        return self.enabled and bool(self.task_costs)

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step sum of the task terms."""
        return sum(c(batch, batch.forecast) for c in self.task_costs)  # type: ignore[return-value]
