"""The cost terms of the MPC objective, eq. (7) of the paper's appendix, one module each.

``C(xi_R | xi_H) = a_s C_stop + a_j C_joint + a_m C_manip + a_c C_coll + a_t T(xi_R | xi_H)``,
with the collision term split into self-collision and human collision, plus the end-effector
goal-pose term STORM's reacher adds and a light joint-velocity damping. Each module registers its
config by name (:func:`register_cost`); importing this package imports every module in it, so a
new term is one file (see ``docs/adding_a_cost.md``). :class:`CostsConfig` maps names to configs
(:func:`default_costs`: the paper's objective); a weight of 0 disables a term.
"""

from __future__ import annotations

import importlib
import pkgutil

from manicast.planner.costs.base import CostConfig, CostContext, CostTerm, RolloutBatch, TaskCost
from manicast.planner.costs.goal_pose import GoalPoseCost, GoalPoseCostConfig
from manicast.planner.costs.human_collision import HumanCollisionCost, HumanCollisionCostConfig
from manicast.planner.costs.joint_bounds import JointBoundsCost, JointBoundsCostConfig
from manicast.planner.costs.joint_velocity import JointVelocityCost, JointVelocityCostConfig
from manicast.planner.costs.manipulability import ManipulabilityCost, ManipulabilityCostConfig
from manicast.planner.costs.registry import (
    PAPER_COSTS,
    CostsConfig,
    cost_config_class,
    default_costs,
    register_cost,
    registered_costs,
)
from manicast.planner.costs.self_collision import SelfCollisionCost, SelfCollisionCostConfig
from manicast.planner.costs.stop import StopCost, StopCostConfig
from manicast.planner.costs.task import TaskTerms, TaskTermsConfig

# Every module of this package registers its term on import: a new file needs no edit here.
for _module in pkgutil.iter_modules(__path__):
    if not _module.name.startswith("_"):
        importlib.import_module(f"{__name__}.{_module.name}")

__all__ = [
    "PAPER_COSTS",
    "CostConfig",
    "CostContext",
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
    "TaskTerms",
    "TaskTermsConfig",
    "cost_config_class",
    "default_costs",
    "register_cost",
    "registered_costs",
]
