"""Handover: the robot receives an object from the partner at the forecast handover location (eq. 9).

The task cost of the paper's appendix, eq. (9)::

    T = sum_t 1[IsObjectInHand(s_H_0)] C_pose(X_ee_t, GraspPose(X_ee_0, X_wrist_T))

* ``IsObjectInHand`` comes from the episode: the partner holds the object from the moment it is
  carried to the exchange until the exchange (:class:`~manicast.tasks.handover.metrics.HandoverEvent`,
  located in the data). Meanwhile the task is in mode **reach**, its target following the forecast.
* A replayed partner does not wait for the robot: in the recording the hand leaves after the
  exchange whether or not a robot has arrived. So after the exchange the task keeps its last grasp
  pose (mode **finish**) until the end effector arrives within ``finish_tolerance`` of it or
  ``finish_timeout_s`` passes; the robot completes the reach it planned, which is what the time to
  goal and path length measure. Otherwise (mode **wait**) it waits at ``home_position``.
* ``GraspPose``: the forecast final wrist (the last forecast step of the wrist that holds the
  object), moved ``standoff`` metres back horizontally towards the robot base (the authors' stack
  aims 0.2 m short of the forecast wrist along its x axis, which points from the robot to the
  human; their end-effector frame is the flange, ours the tool centre point between the fingers,
  about 0.1 m further, hence 0.1 m here); its orientation points the tool along the straight line
  from the current end effector to that location (held once within ``min_approach`` of it).
* ``C_pose``: distance to the grasp position (per metre) plus ``1 - cos`` of the angle between the
  tool axis and the approach direction.

WORST has no wrist forecast: the robot then has no grasp pose and keeps waiting, which is what the
paper reports for it ("does not approach the human's wrist").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from typing import Any, ClassVar

import numpy as np
import torch

from manicast.planner.costs.base import RolloutBatch
from manicast.planner.human import WorstOccupancy
from manicast.skeleton import WRIST_INDICES
from manicast.tasks.base import CollaborativeTask, Forecast, TaskStatus, as_point, axis_alignment
from manicast.tasks.handover.metrics import HandoverEvent
from manicast.tasks.handover.scene import HandoverScene

#: Default approach direction of the tool while waiting: towards the human side (-x).
TOWARDS_HUMAN = np.array([-1.0, 0.0, 0.0])


def object_in_hand(events: Sequence[HandoverEvent], time_s: float) -> HandoverEvent | None:
    """The handover whose object the partner holds at ``time_s`` (start <= t <= exchange), or None."""
    return next((e for e in events if e.start_s <= time_s <= e.exchange_s), None)


class HandoverTask(CollaborativeTask):
    """Eq. (9): reach for the grasp pose of the forecast final wrist while the partner holds the object.

    Args:
        scene: geometry and weights.
        events: the episode's handovers (when the object is in hand, which wrist holds it).
    """

    name: ClassVar[str] = "handover"
    requires: ClassVar[frozenset[str]] = frozenset()
    modes: ClassVar[tuple[str, ...]] = ("wait", "reach", "finish")
    scene: HandoverScene

    def __init__(self, scene: HandoverScene | None = None, events: Sequence[HandoverEvent] = ()) -> None:
        super().__init__()
        self.scene = scene if scene is not None else HandoverScene()
        self.events = tuple(events)
        self.reset()

    def reset(self) -> None:
        """Back to waiting at home."""
        super().reset()
        self._target = np.asarray(self.scene.home_position)
        self._direction = TOWARDS_HUMAN.copy()  # replaced by the approach line once reaching
        self._finish_until: float | None = None

    def start_position(self) -> tuple[float, float, float]:
        """The robot starts at home."""
        return self.scene.home_position

    def describe(self) -> dict[str, Any]:
        """The scene and the episode's handover events."""
        out = super().describe()
        out["events"] = [asdict(e) for e in self.events]
        return out

    def start_tool_axis(self) -> np.ndarray | None:
        """No orientation is asked for at home."""
        return None

    def prepare(self, time_s: float, ee_position: np.ndarray, forecast: Forecast | None) -> TaskStatus:
        """Reach for the grasp pose while the object is in hand, finish the reach, else wait."""
        s = self.scene
        ee = np.asarray(ee_position, dtype=np.float64)
        event = object_in_hand(self.events, time_s)
        human = None if isinstance(forecast, WorstOccupancy) else forecast
        previous = self.status.mode if self.status is not None else "wait"
        if event is not None and human is not None:
            wrist = np.asarray(human.joints)[-1, WRIST_INDICES[event.wrist]]
            self._target = s.grasp_position(wrist)
            mode = "reach"
            self._finish_until = event.exchange_s + s.finish_timeout_s
        elif (
            previous in ("reach", "finish")
            and self._finish_until is not None
            and time_s <= self._finish_until
        ):
            arrived = float(np.linalg.norm(self._target - ee)) < s.finish_tolerance
            mode = "wait" if arrived else "finish"
        else:
            mode = "wait"
        if mode == "wait":
            self._target = np.asarray(s.home_position)
            self._finish_until = None
        line = self._target - ee
        dist = float(np.linalg.norm(line))
        if mode != "wait" and dist > s.min_approach:
            self._direction = line / dist
        self.status = TaskStatus(mode, as_point(self._target), {"distance_m": dist})
        return self.status

    def cost(self, batch: RolloutBatch) -> torch.Tensor:
        """``position_weight * ||ee_t - grasp|| + orientation_weight * (1 - cos(tool, approach))``."""
        s = self.scene
        cost = s.position_weight * (batch.ee_position - self.tensor(self._target, batch)).norm(dim=-1)
        if s.orientation_weight > 0 and self.status is not None and self.status.mode != "wait":
            cost = cost + s.orientation_weight * axis_alignment(
                batch.ee_rotation, self.tensor(self._direction, batch)
            )
        return cost
