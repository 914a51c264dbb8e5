"""What every collaborative task gives the closed loop: a scene, a task cost, and a per-step status.

A task is the planner's task term ``T(xi_R | xi_H)`` (the :class:`~manicast.planner.costs.TaskCost`
protocol: called on a rollout batch and the forecast, it returns the per-step cost ``(K, H)``) plus
the bookkeeping the paper's cost functions need between control steps: which mode the task is in
(rest or stir, handing over or waiting, which goal of a sequence), decided once per MPC step from
the newest forecast and the measured end effector by :meth:`CollaborativeTask.prepare`. The closed
loop records every :class:`TaskStatus`, which is what the planning metrics read.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, is_dataclass
from typing import Any, ClassVar, Protocol

import numpy as np
import torch

from manicast import world
from manicast.planner.costs.base import BATCH_EXTRAS, RolloutBatch
from manicast.planner.human import HumanForecast, WorstOccupancy


def robot_base_rotation(yaw: float = world.ROBOT_BASE_YAW) -> tuple[float, ...]:
    """Row-major 3x3 rotation of a base turned by ``yaw`` radians about z (for FrankaConfig)."""
    c, s = math.cos(yaw), math.sin(yaw)
    values = (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    return tuple(0.0 if abs(v) < 1e-15 else v for v in values)


def check_point(value: Any, owner: str, field: str) -> tuple[float, float, float]:
    """Validate a finite 3-vector (metres) of a scene config and return it as a tuple."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise ValueError(f"{owner}.{field}: expected 3 finite numbers in metres (got {value!r})")
    return as_point(arr)


def as_point(values: Any) -> tuple[float, float, float]:
    """Three numbers (a ``(3,)`` array or sequence, metres) as a tuple of three floats."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def check_positive(value: float, owner: str, field: str, allow_zero: bool = False) -> None:
    """Raise ValueError naming the field unless ``value`` is a finite positive number."""
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{owner}.{field}: must be {bound} (got {value!r})")


@dataclass(frozen=True)
class TaskStatus:
    """What the task decided at one MPC step.

    Attributes:
        mode: the task's mode, one of the task's :attr:`CollaborativeTask.modes`.
        target: ``(3,)`` the end-effector position the task currently pulls towards, metres
            (for stirring the point of the circle one horizon ahead), or None.
        info: small task-specific numbers (goal index, detected flag, ...), JSON-ready.
    """

    mode: str
    target: tuple[float, float, float] | None
    info: dict[str, float]


Forecast = HumanForecast | WorstOccupancy


class TaskScene(Protocol):
    """What the closed loop reads of every task's scene (a frozen dataclass per task)."""

    @property
    def robot_base(self) -> tuple[float, float, float]:
        """The Franka base (``link0`` origin), world frame, metres."""
        ...


class CollaborativeTask(ABC):
    """Base of the three tasks: a :class:`~manicast.planner.costs.TaskCost` with a mode per step.

    Attributes:
        name: the task's name (``"stirring"``, ``"handover"``, ``"table_setting"``).
        modes: the modes :meth:`prepare` can return, in a fixed order (recorded as indices).
        scene: the task's scene (set by each task's constructor).
    """

    name: ClassVar[str] = "task"
    modes: ClassVar[tuple[str, ...]] = ()
    #: What :meth:`cost` reads of a batch beyond the joint states, end-effector pose and times
    #: (:attr:`~manicast.planner.costs.base.CostTerm.requires`); by default everything, so that a
    #: new task's cost finds the sphere centres without saying so.
    requires: ClassVar[frozenset[str]] = BATCH_EXTRAS
    scene: TaskScene

    def __init__(self) -> None:
        self.status: TaskStatus | None = None

    def reset(self) -> None:
        """Forget everything decided during an episode (called at its start)."""
        self.status = None

    @abstractmethod
    def prepare(self, time_s: float, ee_position: np.ndarray, forecast: Forecast | None) -> TaskStatus:
        """Decide the mode for the next MPC step.

        Args:
            time_s: episode time of the step, seconds.
            ee_position: ``(3,)`` measured end-effector position, world frame, metres.
            forecast: the newest forecast (world frame) or WORST occupancy, or None.

        Returns:
            The status, also kept in :attr:`status` for :meth:`__call__`.
        """

    @abstractmethod
    def start_position(self) -> tuple[float, float, float]:
        """End-effector position ``(3,)`` (metres, world) the robot starts an episode at."""

    def start_tool_axis(self) -> np.ndarray | None:
        """Direction ``(3,)`` of the tool axis at the start (default: pointing down)."""
        return np.array([0.0, 0.0, -1.0])

    @abstractmethod
    def cost(self, batch: RolloutBatch) -> torch.Tensor:
        """Per-step task cost ``(K, H)`` of the plans, for the status of the last :meth:`prepare`."""

    def __call__(self, batch: RolloutBatch, forecast: Any) -> torch.Tensor:
        """The planner's TaskCost entry point: per-step cost ``(K, H)``.

        Raises:
            ValueError: if :meth:`prepare` was not called for this step.
        """
        if self.status is None:
            raise ValueError(f"{type(self).__name__}: call prepare() before the planner scores plans")
        return self.cost(batch)

    def describe(self) -> dict[str, Any]:
        """JSON-ready description of the task for a recording's metadata (its scene, at least)."""
        scene = getattr(self, "scene", None)
        return {"scene": asdict(scene) if is_dataclass(scene) and not isinstance(scene, type) else None}

    def mode_index(self, mode: str) -> int:
        """Index of ``mode`` in :attr:`modes`."""
        return self.modes.index(mode)

    @staticmethod
    def tensor(value: Any, batch: RolloutBatch) -> torch.Tensor:
        """``value`` on the batch's device and dtype."""
        return torch.as_tensor(np.asarray(value), dtype=batch.q.dtype, device=batch.q.device)


def axis_alignment(rotation: torch.Tensor, direction: torch.Tensor, axis: int = 2) -> torch.Tensor:
    """``1 - cos`` of the angle between one end-effector axis and a direction, ``(K, H)``.

    Args:
        rotation: ``(K, H, 3, 3)`` end-effector orientations (columns: axes in world).
        direction: ``(3,)`` unit direction, world frame.
        axis: which end-effector axis (2: the tool's approach axis z).
    """
    return 1.0 - (rotation[..., :, axis] * direction).sum(dim=-1)
