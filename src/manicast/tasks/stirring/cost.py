"""Reactive stirring: the robot stirs a pot and makes way when the partner reaches in (eq. 8).

The task cost of the paper's appendix, eq. (8)::

    T = sum_t 1[D(s_H_t, s_pot) <= eps] ||s_R_t - s_rest|| + 1[D(s_H_t, s_pot) > eps] ||s_R_t - xi_stir_t||

Here, as the issue specifies, the indicator is decided once per MPC step over the whole forecast:
the task is in **rest** mode when *any* forecast wrist (left or right, any of the 25 forecast
steps) is within ``epsilon`` of the pot, otherwise in **stir** mode. ``D`` is the horizontal
distance from the wrist to the pot's vertical axis (a wrist over the pot is a wrist inside a
cylinder of radius ``epsilon``): with the generated scene's pot at x = 0.60 m and ``epsilon =
0.20`` m, a wrist approaching along the table's axis triggers at x = 0.40 m, the paper's "near
the pot" threshold. For WORST (shoulder spheres of arm length) the indicator asks whether a
sphere's horizontal disc reaches that cylinder.

In stir mode the end effector follows a horizontal circle around ``stir_center`` *from the current
state*: the reference at plan time ``t`` is the circle point at angle ``phi_0 + omega t``, where
``phi_0`` is the angle of the measured end effector about the centre. In rest mode it goes to
``rest_position``. Both use the position distance of eq. (8) (linear, as STORM's pose cost) plus
a small term keeping the tool pointing down, scaled per metre like the planner's goal cost.

The scene and its defaults: :mod:`manicast.tasks.stirring.scene`.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import torch

from manicast.planner.costs.base import RolloutBatch
from manicast.planner.human import WorstOccupancy
from manicast.skeleton import WRIST_INDICES
from manicast.tasks.base import CollaborativeTask, Forecast, TaskStatus, as_point, axis_alignment
from manicast.tasks.stirring.scene import StirringScene, pot_distance

DOWN = np.array([0.0, 0.0, -1.0])


def human_near_pot(forecast: Forecast | None, scene: StirringScene) -> bool:
    """Eq. (8)'s indicator over the horizon: any forecast wrist within ``epsilon`` of the pot.

    With ``scene.trigger == "final"`` only the last forecast step is looked at. With
    ``scene.inflated_trigger`` and a forecast carrying radii ``(T_fut, 7 or 9)`` metres, a wrist
    counts when its ball reaches the cylinder: ``distance - radius <= epsilon``.

    Args:
        forecast: a pose forecast (its wrists at every step are checked), a WORST occupancy (a
            sphere whose horizontal disc reaches the epsilon-cylinder counts), or None (False).
        scene: the stirring scene.
    """
    if forecast is None:
        return False
    if isinstance(forecast, WorstOccupancy):
        gap = pot_distance(forecast.centres, scene.pot_center) - forecast.radii
        return bool((gap <= scene.epsilon).any())
    wrists = np.asarray(forecast.joints)[:, list(WRIST_INDICES)]  # (T_fut, 2, 3)
    gap = pot_distance(wrists, scene.pot_center)  # (T_fut, 2)
    radii = getattr(forecast, "radii", None)
    if scene.inflated_trigger and radii is not None:
        gap = gap - np.asarray(radii)[:, list(WRIST_INDICES)]
    if scene.trigger == "final":
        gap = gap[-1:]
    return bool((gap <= scene.epsilon).any())


class StirringTask(CollaborativeTask):
    """Eq. (8): rest while the partner is (forecast to be) in the pot, else stir from the current state.

    Args:
        scene: geometry and weights.
    """

    name: ClassVar[str] = "stirring"
    requires: ClassVar[frozenset[str]] = frozenset()
    modes: ClassVar[tuple[str, ...]] = ("stir", "rest")
    scene: StirringScene

    def __init__(self, scene: StirringScene | None = None) -> None:
        super().__init__()
        self.scene = scene if scene is not None else StirringScene()
        self._phase = 0.0

    def prepare(self, time_s: float, ee_position: np.ndarray, forecast: Forecast | None) -> TaskStatus:
        """Pick rest or stir from the forecast; anchor the circle at the measured end effector."""
        s = self.scene
        ee = np.asarray(ee_position, dtype=np.float64)
        self._phase = math.atan2(ee[1] - s.stir_center[1], ee[0] - s.stir_center[0])
        rest = human_near_pot(forecast, s)
        if rest:
            target = s.rest_position
        else:
            target = as_point(s.circle_point(self._phase + s.omega * 1.0))
        self.status = TaskStatus("rest" if rest else "stir", target, {"phase": self._phase})
        return self.status

    def start_position(self) -> tuple[float, float, float]:
        """Where the end effector starts an episode: on the circle, at angle 0."""
        return as_point(self.scene.circle_point(0.0))

    def references(self, times: torch.Tensor) -> torch.Tensor:
        """End-effector references ``(H, 3)`` at plan ``times (H,)`` for the current mode."""
        s = self.scene
        if self.status is not None and self.status.mode == "rest":
            return torch.as_tensor(s.rest_position, dtype=times.dtype, device=times.device).expand(
                times.shape[0], 3
            )
        angles = self._phase + s.omega * times.detach().cpu().numpy()
        return torch.as_tensor(s.circle_point(angles), dtype=times.dtype, device=times.device)

    def cost(self, batch: RolloutBatch) -> torch.Tensor:
        """``position_weight * ||ee_t - ref_t|| + orientation_weight * (1 - cos(tool, down))``."""
        s = self.scene
        ref = self.references(batch.times)  # (H, 3)
        cost = s.position_weight * (batch.ee_position - ref).norm(dim=-1)
        if s.orientation_weight > 0:
            cost = cost + s.orientation_weight * axis_alignment(batch.ee_rotation, self.tensor(DOWN, batch))
        return cost
