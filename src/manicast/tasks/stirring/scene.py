"""The reactive-stirring scene: the pot, the stirring circle, the rest pose, the weights (world frame).

Defaults come from the generated scene (:mod:`manicast.world`): the robot stands where the stirring
person stood, base on the table edge at :data:`manicast.world.ROBOT_BASE`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from manicast import world
from manicast.tasks.base import check_point, check_positive

#: Forecast steps the pot indicator looks at (see :attr:`StirringScene.trigger`).
TRIGGERS: tuple[str, ...] = ("any", "final")


@dataclass(frozen=True)
class StirringScene:
    """Geometry and weights of reactive stirring (world frame, metres, seconds).

    Attributes:
        pot_center: centre of the pot's base; its vertical axis is what ``epsilon`` is measured to.
        epsilon: wrist-to-pot-axis horizontal distance below which the partner is "in the pot".
        stir_center: centre of the end effector's stirring circle (horizontal, in the pot; heights
            default relative to the table top of the generated scene).
        stir_radius: radius of the circle.
        stir_period_s: time of one turn, seconds.
        rest_position: where the end effector waits while the partner is in the pot.
        robot_base: the Franka base (``link0`` origin), on the table edge where the stirrer stood.
        position_weight: cost per metre of distance to the reference.
        orientation_weight: cost of the tool axis leaving "pointing down" (``1 - cos``).
        trigger: which forecast steps the indicator looks at: ``"any"`` (any step of the
            horizon, the issue's rule) or ``"final"`` (the last step only, the released offline
            evaluation's signal). Under ``"any"`` the task leaves rest only once the whole
            forecast horizon is clear, so a restart cannot be anticipated by more than one
            forecast step; ``"final"`` lets it anticipate by up to the horizon.
        inflated_trigger: with a forecast that carries calibrated radii (risk-bounded planning),
            rest as soon as a forecast wrist's ball (its calibrated radius at that step) reaches
            the ``epsilon`` cylinder, instead of the wrist itself (off: the point forecast decides).
    """

    pot_center: tuple[float, float, float] = world.POT_CENTER
    epsilon: float = 0.20
    stir_center: tuple[float, float, float] = (
        world.POT_CENTER[0],
        world.POT_CENTER[1],
        world.TABLE_TOP_Z + 0.27,
    )
    stir_radius: float = 0.05
    stir_period_s: float = 2.0
    rest_position: tuple[float, float, float] = (0.82, 0.28, world.TABLE_TOP_Z + 0.35)
    robot_base: tuple[float, float, float] = world.ROBOT_BASE
    position_weight: float = 100.0
    orientation_weight: float = 10.0
    trigger: str = "any"
    inflated_trigger: bool = False

    def __post_init__(self) -> None:
        name = "StirringScene"
        if self.trigger not in TRIGGERS:
            raise ValueError(f"{name}.trigger: expected one of {TRIGGERS} (got {self.trigger!r})")
        for f in ("pot_center", "stir_center", "rest_position", "robot_base"):
            object.__setattr__(self, f, check_point(getattr(self, f), name, f))
        for f in ("epsilon", "stir_radius", "stir_period_s"):
            check_positive(getattr(self, f), name, f)
        for f in ("position_weight", "orientation_weight"):
            check_positive(getattr(self, f), name, f, allow_zero=True)

    @property
    def omega(self) -> float:
        """Angular speed of the stirring circle, rad/s."""
        return 2.0 * math.pi / self.stir_period_s

    def circle_point(self, angle: np.ndarray | float) -> np.ndarray:
        """Points ``(..., 3)`` of the stirring circle at ``angle`` radians."""
        a = np.asarray(angle, dtype=np.float64)
        c = np.asarray(self.stir_center)
        return np.stack(
            [c[0] + self.stir_radius * np.cos(a), c[1] + self.stir_radius * np.sin(a), np.full_like(a, c[2])],
            axis=-1,
        )


def pot_distance(points: np.ndarray, pot_center: np.ndarray | tuple[float, ...]) -> np.ndarray:
    """Horizontal distance ``(...)`` of points ``(..., 3)`` to the pot's vertical axis, metres."""
    p = np.asarray(points, dtype=np.float64)
    c = np.asarray(pot_center, dtype=np.float64)
    return np.hypot(p[..., 0] - c[0], p[..., 1] - c[1])
