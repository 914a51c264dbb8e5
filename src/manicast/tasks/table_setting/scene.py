"""The table-setting scene: home pose, goal workspace, dwell, collision margin and weights (world frame).

Defaults come from the generated scene (:mod:`manicast.world`): the robot base stands on the table
edge where the replaced table setter stood.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from manicast import world
from manicast.tasks.base import check_point, check_positive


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
