"""Collaborative table setting: a sequence of end-effector goals on the table, avoiding the partner (eq. 10).

The task cost of the paper's appendix, eq. (10)::

    T = sum_t C_pose(X_ee_t, X_G_t) + beta * C_coll(s_R_t, s_H_t)

* ``X_G``: the current goal of a sequence of table spots (where objects are placed). The goal
  advances once the end effector has stayed within ``goal_tolerance`` of it for ``dwell_s``
  (placing the object); the sequence is complete after the last goal.
* ``C_coll``: the robot's collision spheres against the forecast human capsules over the horizon
  (torso, upper arms, forearms and hands, not only the right wrist as in the authors' stack):
  ``max(0, margin - clearance)`` in metres, the clearance being the smallest sphere-to-capsule
  distance (:class:`~manicast.robot.distances.SphereCapsuleDistance`) at each plan step, against
  the capsules the planner builds from the forecast (``batch.human``).
* By default the goals are the table spots the person the robot replaces worked at in the data
  (:func:`~manicast.tasks.table_setting.goals.goals_from_track`: where their wrist dwelt), so the
  robot does that person's job and meets the partner where the two people met.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch

from manicast.planner.costs.base import RolloutBatch
from manicast.robot.distances import SphereCapsuleDistance
from manicast.robot.spheres import FRANKA_COARSE_SPHERES, SphereModel
from manicast.tasks.base import CollaborativeTask, Forecast, TaskStatus, as_point, axis_alignment
from manicast.tasks.table_setting.scene import TableSettingScene

DOWN = np.array([0.0, 0.0, -1.0])


class TableSettingTask(CollaborativeTask):
    """Eq. (10): the current goal of the sequence plus ``beta`` times the human-collision hinge.

    Args:
        scene: geometry and weights.
        goals: the goal sequence (default: ``scene.goals``).
        spheres: the sphere model of the planner's rollout (the MPC's default coarse set).
    """

    name: ClassVar[str] = "table_setting"
    requires: ClassVar[frozenset[str]] = frozenset({"spheres", "human"})
    modes: ClassVar[tuple[str, ...]] = ("goal", "done")
    scene: TableSettingScene

    def __init__(
        self,
        scene: TableSettingScene | None = None,
        goals: Sequence[Sequence[float]] = (),
        spheres: SphereModel = FRANKA_COARSE_SPHERES,
    ) -> None:
        super().__init__()
        self.scene = scene if scene is not None else TableSettingScene()
        chosen = goals if len(goals) else self.scene.goals
        self.goals = np.asarray(chosen, dtype=np.float64).reshape(-1, 3)
        if not len(self.goals):
            raise ValueError("TableSettingTask: goals: the sequence is empty (got no goals)")
        self.distance = SphereCapsuleDistance(spheres, margin=max(self.scene.margin, 1e-3))
        self.reset()

    def reset(self) -> None:
        """Back to the first goal."""
        super().reset()
        self.goal_index = 0
        self._arrived_at: float | None = None
        self.reached_s: list[float] = []

    def start_position(self) -> tuple[float, float, float]:
        """The robot starts at home."""
        return self.scene.home_position

    def describe(self) -> dict[str, Any]:
        """The scene and the goal sequence."""
        out = super().describe()
        out["goals"] = self.goals.tolist()
        return out

    @property
    def target(self) -> np.ndarray:
        """The current goal ``(3,)`` (home once the sequence is complete)."""
        if self.goal_index >= len(self.goals):
            return np.asarray(self.scene.home_position)
        return self.goals[self.goal_index]

    def prepare(self, time_s: float, ee_position: np.ndarray, forecast: Forecast | None) -> TaskStatus:
        """Advance the sequence when the current goal was held for ``dwell_s``."""
        s = self.scene
        ee = np.asarray(ee_position, dtype=np.float64)
        if self.goal_index < len(self.goals):
            near = float(np.linalg.norm(ee - self.goals[self.goal_index])) < s.goal_tolerance
            if near and self._arrived_at is None:
                self._arrived_at = time_s
            elif not near:
                self._arrived_at = None
            if self._arrived_at is not None and time_s - self._arrived_at >= s.dwell_s:
                self.reached_s.append(self._arrived_at)
                self.goal_index += 1
                self._arrived_at = None
        mode = "goal" if self.goal_index < len(self.goals) else "done"
        self.status = TaskStatus(mode, as_point(self.target), {"progress": float(self.goal_index)})
        return self.status

    def cost(self, batch: RolloutBatch) -> torch.Tensor:
        """Goal distance, tool-down term, and ``beta * max(0, margin - clearance)`` (per metre)."""
        s = self.scene
        cost = s.position_weight * (batch.ee_position - self.tensor(self.target, batch)).norm(dim=-1)
        if s.orientation_weight > 0:
            cost = cost + s.orientation_weight * axis_alignment(batch.ee_rotation, self.tensor(DOWN, batch))
        if s.beta > 0 and batch.human is not None and batch.spheres is not None:
            clearance = self.distance(batch.spheres, batch.human)  # (K, H)
            cost = cost + s.beta * s.position_weight * torch.relu(s.margin - clearance)
        return cost
