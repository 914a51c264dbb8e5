"""The control-loop seam: one object that turns (time, arm state, newest forecast) into a command.

:class:`ControlLoop` is the body of the closed loop, shared by the offline playback
(:func:`manicast.sim.rollout.run_episode`) and the live runtime (:mod:`manicast.runtime.live`):

* the forecaster hands its newest forecast over with :meth:`ControlLoop.offer` (latest value wins,
  thread-safe: a live forecaster thread offers at 120 Hz while the MPC thread steps at 50 Hz);
* :meth:`ControlLoop.step` takes the time and the measured arm state, lets the task decide its
  mode from the newest forecast and the end effector, and asks the planner for the command.

The loop owns the task, the planner (:class:`~manicast.planner.mpc.ArmMPC`) and the end-effector
kinematics; it does not own the arm, the human stream or the recording, so the same object runs
against the kinematic arm, a Franka, a recorded partner or a NatNet stream.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from manicast.planner.mpc import ArmMPC, Command
from manicast.robot.config import NUM_JOINTS, FrankaConfig
from manicast.robot.kinematics import FrankaKinematics
from manicast.robot.spheres import FRANKA_SPHERES
from manicast.runtime.interfaces import ArmState
from manicast.tasks.base import CollaborativeTask, TaskStatus


@dataclass(frozen=True)
class HandedForecast:
    """A forecast handed from the forecaster to the loop.

    Attributes:
        frame: stream (or recording) frame number whose history it forecast from.
        time_s: stream time of that frame, seconds.
        planner_input: what the planner takes (a :class:`~manicast.planner.human.HumanForecast`
            in world metres, a :class:`~manicast.planner.human.WorstOccupancy`, or None).
        arrival_s: ``time.perf_counter()`` when that frame arrived (live runs), or None.
        extra: anything the caller records with it (e.g. the forecast array ``(T_fut, J, 3)``).
    """

    frame: int
    time_s: float
    planner_input: Any
    arrival_s: float | None = None
    extra: Any = None


@dataclass(frozen=True)
class LoopStep:
    """What one :meth:`ControlLoop.step` saw and decided.

    Attributes:
        time_s: the step's time, seconds.
        state: ``(3, D)`` joint positions (rad), velocities (rad/s), accelerations (rad/s^2) planned from.
        ee: ``(3,)`` end effector at the step, world metres.
        status: the task's status (mode, target, info).
        command: the planner's command for the next control period.
        forecast: the forecast the step planned with (None before the first).
        compute_ms: wall time of the planner's command, milliseconds.
    """

    time_s: float
    state: np.ndarray
    ee: np.ndarray
    status: TaskStatus
    command: Command
    forecast: HandedForecast | None
    compute_ms: float


class ControlLoop:
    """The closed loop's body (see the module docstring).

    Args:
        task: the collaborative task (its cost is one of the planner's terms).
        mpc: the planner, built with ``task_costs=[task]``.
        robot: the arm's placement and limits (the end-effector kinematics).
    """

    def __init__(self, task: CollaborativeTask, mpc: ArmMPC, robot: FrankaConfig) -> None:
        self.task = task
        self.mpc = mpc
        self.kinematics = FrankaKinematics(robot, spheres=FRANKA_SPHERES, dtype=torch.float64)
        self._lock = threading.Lock()
        self._forecast: HandedForecast | None = None
        self._last_acceleration = np.zeros(NUM_JOINTS)
        self.steps = 0

    def reset(self) -> None:
        """Start an episode: forget the planner's warm start, the task's mode and the last forecast."""
        self.mpc.reset()
        self.task.reset()
        with self._lock:
            self._forecast = None
        self._last_acceleration = np.zeros(NUM_JOINTS)
        self.steps = 0

    def continue_from(self, other: ControlLoop) -> None:
        """Go on from ``other`` (the same task, another planner size) mid-run.

        Its planner's warm start, its newest forecast, its last acceleration and step count.

        Raises:
            ValueError: when ``other`` runs another task object (a task's mode is its own state).
        """
        if other.task is not self.task:
            raise ValueError("ControlLoop.continue_from: the loops must share one task (its mode is state)")
        self.mpc.continue_from(other.mpc)
        with self._lock:
            self._forecast = other.newest()
        self._last_acceleration = other._last_acceleration.copy()
        self.steps = other.steps

    def offer(self, forecast: HandedForecast) -> None:
        """Hand over a forecast; it replaces an older one (a stale one, by frame, is ignored)."""
        with self._lock:
            if self._forecast is None or forecast.frame >= self._forecast.frame:
                self._forecast = forecast

    def newest(self) -> HandedForecast | None:
        """The newest forecast handed over, or None."""
        with self._lock:
            return self._forecast

    def end_effector(self, q: np.ndarray) -> np.ndarray:
        """Tool centre point ``(3,)`` world metres at joints ``q (D,)`` rad."""
        return self.kinematics.tcp_host(np.asarray(q, dtype=np.float64).reshape(NUM_JOINTS))[0]

    def state_array(self, state: ArmState | np.ndarray) -> np.ndarray:
        """``(3, D)`` planner state from an :class:`ArmState` (no ``qdd``: the last commanded) or array."""
        if isinstance(state, ArmState):
            qdd = self._last_acceleration if state.qdd is None else state.qdd
            return np.stack([np.asarray(state.q, np.float64), np.asarray(state.qd, np.float64), qdd])
        arr = np.asarray(state, dtype=np.float64)
        if arr.shape != (3, NUM_JOINTS):
            raise ValueError(f"ControlLoop.step: state must be (3, {NUM_JOINTS}) (got {arr.shape})")
        return arr

    def step(
        self, time_s: float, state: ArmState | np.ndarray, forecast: HandedForecast | None = None
    ) -> LoopStep:
        """One control step at ``time_s`` seconds from the measured ``state``.

        Args:
            time_s: the step's time (the task's clock), seconds.
            state: the arm's measured state (an :class:`ArmState` or a ``(3, D)`` array).
            forecast: plan with this forecast (default: the newest one handed over).

        Returns:
            The :class:`LoopStep` (its ``command`` goes to the arm).
        """
        if forecast is None:
            forecast = self.newest()
        x = self.state_array(state)
        ee = self.end_effector(x[0])
        human = None if forecast is None else forecast.planner_input
        status = self.task.prepare(time_s, ee, human)
        start = time.perf_counter()
        command = self.mpc.command(x, human)
        compute_ms = (time.perf_counter() - start) * 1000.0
        self._last_acceleration = np.asarray(command.acceleration, dtype=np.float64)
        self.steps += 1
        return LoopStep(time_s, x, ee, status, command, forecast, compute_ms)
