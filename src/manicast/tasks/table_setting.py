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
  (:func:`goals_from_track`: where their wrist dwelt), so the robot does that person's job and
  meets the partner where the two people met.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch

from manicast.data.synth import scene as world
from manicast.planner.costs.base import RolloutBatch
from manicast.robot.distances import SphereCapsuleDistance
from manicast.robot.spheres import FRANKA_COARSE_SPHERES, SphereModel
from manicast.tasks.base import (
    CollaborativeTask,
    Forecast,
    TaskStatus,
    axis_alignment,
    check_point,
    check_positive,
)

DOWN = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True)
class TableSettingScene:
    """Geometry and weights of table setting (world frame, metres, seconds).

    Attributes:
        home_position: where the end effector starts (and returns after the last goal).
        goals: explicit goal sequence; empty means "derive it from the replaced person".
        hover: height above a dwell point the end effector aims at (objects are held above the
            table top), metres.
        min_goal_z: lowest allowed goal height (above the table top), metres.
        max_reach: goals farther than this from the robot base (horizontally) are pulled in.
        goal_tolerance: distance at which a goal counts as reached, metres.
        dwell_s: time the end effector stays at a goal before the next one, seconds.
        beta: relative weight of the human-collision term.
        margin: clearance below which the collision term grows, metres.
        robot_base: the Franka base, on the table edge where the replaced person stood.
        position_weight: cost per metre of distance to the goal.
        orientation_weight: cost of the tool axis leaving "pointing down".
        contact_threshold: distance below which the metrics count a contact, metres (5 cm).
    """

    home_position: tuple[float, float, float] = (0.65, 0.0, world.TABLE_TOP_Z + 0.30)
    goals: tuple[tuple[float, float, float], ...] = ()
    hover: float = 0.08
    min_goal_z: float = world.TABLE_TOP_Z + 0.10
    max_reach: float = 0.62
    goal_tolerance: float = 0.04
    dwell_s: float = 0.3
    beta: float = 20.0
    margin: float = 0.10
    robot_base: tuple[float, float, float] = world.ROBOT_BASE
    position_weight: float = 100.0
    orientation_weight: float = 10.0
    contact_threshold: float = 0.05

    def __post_init__(self) -> None:
        name = "TableSettingScene"
        for f in ("home_position", "robot_base"):
            object.__setattr__(self, f, check_point(getattr(self, f), name, f))
        object.__setattr__(
            self, "goals", tuple(check_point(g, name, f"goals[{i}]") for i, g in enumerate(self.goals))
        )
        for f in ("max_reach", "goal_tolerance", "contact_threshold"):
            check_positive(getattr(self, f), name, f)
        for f in ("hover", "dwell_s", "beta", "margin", "position_weight", "orientation_weight"):
            check_positive(getattr(self, f), name, f, allow_zero=True)

    def reachable(self, point: np.ndarray) -> np.ndarray:
        """A goal ``(3,)`` moved into the robot's workspace: above ``min_goal_z``, within ``max_reach``."""
        p = np.asarray(point, dtype=np.float64).copy()
        p[2] = max(p[2], self.min_goal_z)
        base = np.asarray(self.robot_base[:2])
        offset = p[:2] - base
        dist = float(np.linalg.norm(offset))
        if dist > self.max_reach:
            p[:2] = base + offset * (self.max_reach / dist)
        return p


def smoothed_speed(times: np.ndarray, points: np.ndarray, window_s: float = 0.1) -> np.ndarray:
    """Speed ``(F,)`` in m/s of a ``(F, 3)`` track after a centred moving average of ``window_s``.

    Motion capture noise of 1-2 mm per frame at 120 Hz is 0.1-0.2 m/s of speed noise; averaging over
    0.1 s first keeps "the wrist is still" meaningful.
    """
    t = np.asarray(times, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    if t.size > 1:
        n = max(1, int(round(window_s / float(np.median(np.diff(t))))))
        if n > 1 and p.shape[0] > n:
            kernel = np.ones(n) / n
            pad = np.pad(p, ((n // 2, n - 1 - n // 2), (0, 0)), mode="edge")
            p = np.stack([np.convolve(pad[:, c], kernel, mode="valid") for c in range(3)], axis=1)
    return np.linalg.norm(np.gradient(p, t, axis=0), axis=1)


def goals_from_track(
    times: np.ndarray,
    wrist: np.ndarray,
    scene: TableSettingScene,
    speed_threshold: float = 0.08,
    min_dwell_s: float = 0.25,
    min_separation: float = 0.12,
    max_goals: int = 12,
) -> tuple[tuple[float, float, float], ...]:
    """Goal sequence from where a wrist dwelt over the table.

    Args:
        times: ``(F,)`` seconds.
        wrist: ``(F, 3)`` wrist positions in metres.
        scene: gives the hover height and the reachable workspace.
        speed_threshold: wrist speed below which it dwells, m/s.
        min_dwell_s: shortest dwell that counts, seconds.
        min_separation: a dwell closer than this to the previous goal is skipped, metres.
        max_goals: longest sequence returned.

    Returns:
        The goals in time order (reachable, ``hover`` above the dwell point).
    """
    t = np.asarray(times, dtype=np.float64)
    w = np.asarray(wrist, dtype=np.float64)
    if w.shape != (t.size, 3) or t.size < 2:
        raise ValueError(f"wrist must be (F, 3) metres with F >= 2 matching times (got {w.shape}, {t.shape})")
    slow = smoothed_speed(t, w) < speed_threshold
    goals: list[np.ndarray] = []
    start = None
    for i in range(t.size + 1):
        if i < t.size and slow[i]:
            start = i if start is None else start
            continue
        if start is not None and t[i - 1] - t[start] >= min_dwell_s:
            point = w[start:i].mean(axis=0)
            point[2] += scene.hover
            goal = scene.reachable(point)
            if not goals or np.linalg.norm(goal - goals[-1]) >= min_separation:
                goals.append(goal)
        start = None
    return tuple(tuple(float(v) for v in g) for g in goals[:max_goals])


class TableSettingTask(CollaborativeTask):
    """Eq. (10): the current goal of the sequence plus ``beta`` times the human-collision hinge.

    Args:
        scene: geometry and weights.
        goals: the goal sequence (default: ``scene.goals``).
        spheres: the sphere model of the planner's rollout (the MPC's default coarse set).
    """

    name: ClassVar[str] = "table_setting"
    modes: ClassVar[tuple[str, ...]] = ("goal", "done")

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
        self.status = TaskStatus(
            mode, tuple(float(v) for v in self.target), {"progress": float(self.goal_index)}
        )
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
