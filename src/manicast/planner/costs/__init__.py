"""The cost terms of the MPC objective, eq. (7) of the paper's appendix, one module each.

``C(xi_R | xi_H) = a_s C_stop + a_j C_joint + a_m C_manip + a_c C_coll + a_t T(xi_R | xi_H)``,
with the collision term split into self-collision and human collision, plus the end-effector
goal-pose term STORM's reacher adds and a light joint-velocity damping. :class:`CostsConfig`
holds every term's config; a weight of 0 disables a term.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from manicast.planner.costs.base import CostTerm, RolloutBatch, TaskCost
from manicast.planner.costs.goal_pose import GoalPoseCost, GoalPoseCostConfig
from manicast.planner.costs.human_collision import HumanCollisionCost, HumanCollisionCostConfig
from manicast.planner.costs.joint_bounds import JointBoundsCost, JointBoundsCostConfig
from manicast.planner.costs.joint_velocity import JointVelocityCost, JointVelocityCostConfig
from manicast.planner.costs.manipulability import ManipulabilityCost, ManipulabilityCostConfig
from manicast.planner.costs.self_collision import SelfCollisionCost, SelfCollisionCostConfig
from manicast.planner.costs.stop import StopCost, StopCostConfig


@dataclass(frozen=True)
class CostsConfig:
    """Configs of every cost term (STORM's ``franka_reacher.yml`` weights by default).

    Attributes:
        stop: velocity hinge (alpha_s).
        joint_bounds: position and velocity bounds (alpha_j).
        manipulability: distance from singularities (alpha_m).
        self_collision: robot against itself (part of alpha_c).
        human_collision: robot spheres against the forecast human capsules (part of alpha_c).
        goal_pose: end-effector goal position and orientation.
        joint_velocity: light damping of joint speed (settles the arm's null space).
        task: alpha_t, the weight of the sum of the task terms passed to the MPC.
    """

    stop: StopCostConfig = field(default_factory=StopCostConfig)
    joint_bounds: JointBoundsCostConfig = field(default_factory=JointBoundsCostConfig)
    manipulability: ManipulabilityCostConfig = field(default_factory=ManipulabilityCostConfig)
    self_collision: SelfCollisionCostConfig = field(default_factory=SelfCollisionCostConfig)
    human_collision: HumanCollisionCostConfig = field(default_factory=HumanCollisionCostConfig)
    goal_pose: GoalPoseCostConfig = field(default_factory=GoalPoseCostConfig)
    joint_velocity: JointVelocityCostConfig = field(default_factory=JointVelocityCostConfig)
    task: float = 1.0

    def __post_init__(self) -> None:
        if self.task < 0.0:
            raise ValueError(f"CostsConfig.task={self.task!r}: must be >= 0")


__all__ = [
    "CostTerm",
    "CostsConfig",
    "GoalPoseCost",
    "GoalPoseCostConfig",
    "HumanCollisionCost",
    "HumanCollisionCostConfig",
    "JointBoundsCost",
    "JointBoundsCostConfig",
    "JointVelocityCost",
    "JointVelocityCostConfig",
    "ManipulabilityCost",
    "ManipulabilityCostConfig",
    "RolloutBatch",
    "SelfCollisionCost",
    "SelfCollisionCostConfig",
    "StopCost",
    "StopCostConfig",
    "TaskCost",
]
