"""Sampling-based MPC (STORM-style MPPI) for a 7-DoF arm around forecast humans.

Public API:

* :class:`ArmMPC` / :class:`ArmMPCConfig`: ``reset()``, ``set_goal(goal)``,
  ``command(state, forecast=None, goal=None) -> Command`` at 50 Hz.
* :class:`JointState` (input), :class:`Command` (output), :class:`PoseGoal` (goal).
* :class:`HumanForecast` (world-frame ``(T_fut, 7, 3)`` forecast + waist), :class:`WorstOccupancy`
  (the WORST baseline's spheres); the robot's ``HumanCapsules`` are accepted as they are.
* :class:`MPPI` / :class:`MPPIConfig`: the robot-agnostic controller; :class:`SamplingConfig`,
  :class:`TimeStepConfig`.
* :mod:`manicast.planner.costs`: one cost term per module, registered by name
  (:func:`~manicast.planner.costs.register_cost`); :class:`~manicast.planner.costs.CostsConfig`
  maps names to configs (:func:`~manicast.planner.costs.default_costs`: the paper's objective);
  the :class:`~manicast.planner.costs.TaskCost` protocol for task terms.
"""

from manicast.planner.config import MPPIConfig, SamplingConfig, TimeStepConfig
from manicast.planner.costs import (
    CostConfig,
    CostContext,
    CostsConfig,
    CostTerm,
    RolloutBatch,
    TaskCost,
    default_costs,
    register_cost,
)
from manicast.planner.goal import PoseGoal
from manicast.planner.human import HumanForecast, WorstOccupancy
from manicast.planner.mpc import ArmMPC, ArmMPCConfig, Command, JointState
from manicast.planner.mppi import MPPI, MPPIStep, MPPIStepTensors
from manicast.planner.rollout import ArmRollout, ArmState, Limits, limited_step

__all__ = [
    "MPPI",
    "ArmMPC",
    "ArmMPCConfig",
    "ArmRollout",
    "ArmState",
    "Command",
    "CostConfig",
    "CostContext",
    "CostTerm",
    "CostsConfig",
    "HumanForecast",
    "JointState",
    "Limits",
    "MPPIConfig",
    "MPPIStep",
    "MPPIStepTensors",
    "PoseGoal",
    "RolloutBatch",
    "SamplingConfig",
    "TaskCost",
    "TimeStepConfig",
    "WorstOccupancy",
    "default_costs",
    "limited_step",
    "register_cost",
]
