"""The handover scene: home pose, grasp stand-off, tolerances and weights (world frame, metres).

Defaults come from the generated scene (:mod:`manicast.world`): the robot base stands on the table
edge where the receiver stood.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from manicast import world
from manicast.tasks.base import check_point, check_positive


@dataclass(frozen=True)
class HandoverScene:
    """Geometry and weights of the handover (world frame, metres).

    Attributes:
        home_position: where the end effector waits between handovers.
        standoff: how far short of the forecast wrist the grasp position lies, towards the base.
        finish_timeout_s: longest time the reach is completed after the exchange, seconds.
        min_approach: below this distance to the grasp position the approach direction is held.
        robot_base: the Franka base, on the table edge where the receiver stood.
        position_weight: cost per metre of distance to the grasp (or home) position.
        orientation_weight: cost of the tool axis leaving the approach direction (``1 - cos``),
            while reaching (none while waiting: near the base a pointing tool is out of reach).
        detection_tolerance: radius of the "goal detected" test of the metrics, metres.
        arrival_tolerance: radius of the end effector's arrival at the grasp position, metres
            (the metrics' "reached the handover location").
        finish_tolerance: distance to the grasp pose at which the completed reach ends, metres.
    """

    home_position: tuple[float, float, float] = (0.62, 0.0, world.TABLE_TOP_Z + 0.35)
    standoff: float = 0.10
    finish_timeout_s: float = 3.0
    min_approach: float = 0.05
    robot_base: tuple[float, float, float] = world.ROBOT_BASE
    position_weight: float = 100.0
    orientation_weight: float = 2.0
    detection_tolerance: float = 0.10
    arrival_tolerance: float = 0.10
    finish_tolerance: float = 0.03

    def __post_init__(self) -> None:
        name = "HandoverScene"
        for f in ("home_position", "robot_base"):
            object.__setattr__(self, f, check_point(getattr(self, f), name, f))
        for f in ("standoff", "min_approach", "finish_timeout_s", "position_weight", "orientation_weight"):
            check_positive(getattr(self, f), name, f, allow_zero=True)
        for f in ("detection_tolerance", "arrival_tolerance", "finish_tolerance"):
            check_positive(getattr(self, f), name, f)

    def grasp_position(self, wrist: np.ndarray) -> np.ndarray:
        """Grasp position ``(3,)``: ``wrist (3,)`` moved ``standoff`` back horizontally towards the base."""
        w = np.asarray(wrist, dtype=np.float64)
        away = w[:2] - np.asarray(self.robot_base[:2])
        norm = float(np.linalg.norm(away))
        if norm < 1e-9:
            return w.copy()
        out = w.copy()
        out[:2] -= self.standoff * away / norm
        return out
