"""What a live run records: its timing statistics, its steps and its frames, under one lock.

The three threads of a live run (:mod:`manicast.runtime.live`) all write here: the stream thread
each received frame, the forecaster each forecast (or failure), the MPC thread each tick and
step. :class:`RunRecorder` takes every write under its own lock, so no statistic is appended while
another thread reads or resets it, and builds the run's
:class:`~manicast.sim.recording.Recording` at the end.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manicast.runtime.interfaces import ArmState, HumanObservation
from manicast.sim.loop import LoopStep
from manicast.sim.recording import Recording, StepRecorder
from manicast.sim.rollout import human_robot_distance
from manicast.skeleton import WRIST_INDICES


@dataclass
class RunStats:
    """Timing of a live run (wall clock, ``time.perf_counter()`` seconds and milliseconds).

    ``step_ms`` is the planner's time of each recorded step (:attr:`~manicast.sim.loop.LoopStep.compute_ms`).
    Each recorded step's frame -> command latency is the sum of three parts, kept per step (ms):
    ``frame_to_ready_ms`` (the used forecast's frame arrival -> that forecast offered),
    ``ready_to_tick_ms`` (offered -> the step started planning, after any wait) and
    ``tick_to_command_ms`` (the step: arm state, planner, task, watchdog, command sent).
    ``tick_late_ms``: each live tick's start after its scheduled time (the wait for a frame or
    forecast included). ``mpc_missed``: ticks whose step was late
    (:func:`~manicast.runtime.safety.mpc_step_late`).
    """

    mpc_ticks: int = 0
    mpc_missed: int = 0
    frames: int = 0
    forecasts: int = 0
    forecast_missed: int = 0
    forecast_failures: int = 0
    frame_to_command_ms: list[float] = field(default_factory=list)
    forecast_ms: list[float] = field(default_factory=list)
    step_ms: list[float] = field(default_factory=list)
    frame_to_ready_ms: list[float] = field(default_factory=list)
    ready_to_tick_ms: list[float] = field(default_factory=list)
    tick_to_command_ms: list[float] = field(default_factory=list)
    tick_late_ms: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """Deadline-miss percentages and latency percentiles (JSON-ready)."""

        def pct(values: list[float], q: float) -> float | None:
            return float(np.percentile(values, q)) if values else None

        def both(values: list[float]) -> dict[str, float | None]:
            return {"p50": pct(values, 50), "p99": pct(values, 99)}

        lat = self.frame_to_command_ms
        return {
            "mpc_ticks": self.mpc_ticks,
            "mpc_deadline_miss_percent": 100.0 * self.mpc_missed / max(self.mpc_ticks, 1),
            "frames": self.frames,
            "forecasts": self.forecasts,
            "forecast_deadline_miss_percent": 100.0 * self.forecast_missed / max(self.frames, 1),
            "forecast_failures": self.forecast_failures,
            "frame_to_command_ms": both(lat),
            "mpc_step_ms": both(self.step_ms),
            "forecast_ms_p50": pct(self.forecast_ms, 50),
            "latency_parts_ms": {
                "frame_to_ready": both(self.frame_to_ready_ms),
                "ready_to_tick": both(self.ready_to_tick_ms),
                "tick_to_command": both(self.tick_to_command_ms),
                "tick_late": both(self.tick_late_ms),
            },
        }


class RunRecorder:
    """A live run's statistics, recorded steps and received frames; every write under one lock.

    Times in are ``time.perf_counter()`` seconds; the statistics keep milliseconds.

    Args:
        sizing: the planner's sizing at start (:meth:`~manicast.runtime.sizing.SizingResult.summary`:
            the size chosen, why, and the step times measured), or None; :meth:`summary` carries
            it as ``planner_sizing``, with the run's step-downs (:meth:`resized`) under
            ``planner_sizing["steps_down"]``.
    """

    def __init__(self, sizing: dict[str, Any] | None = None) -> None:
        self.sizing = sizing
        self.steps_down: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._stats = RunStats()
        self.steps = StepRecorder()
        self._frame_rows: list[tuple[int, float, np.ndarray, float]] = []
        self._frame_forecast: dict[int, np.ndarray] = {}

    @property
    def stats(self) -> RunStats:
        """The statistics so far (read them after the run, or take :meth:`summary`)."""
        return self._stats

    def summary(self) -> dict[str, Any]:
        """:meth:`RunStats.summary` so far, taken under the lock, and the sizing (if any)."""
        with self._lock:
            summary = self._stats.summary()
        if self.sizing is not None:
            summary["planner_sizing"] = {**self.sizing, "steps_down": list(self.steps_down)}
        return summary

    def resized(self, event: dict[str, Any]) -> None:
        """The run stepped its planner down (``event``: when, from, to, why; JSON-ready)."""
        with self._lock:
            self.steps_down.append(dict(event))

    def restart_stats(self) -> None:
        """Start the statistics afresh (after the settle: its frames were not meant to be timed)."""
        with self._lock:
            self._stats = RunStats()

    # -- the stream thread ------------------------------------------------------------------
    def frame(self, obs: HumanObservation, overtook: bool) -> None:
        """A received frame (``overtook``: its history replaced one not forecast yet: a miss)."""
        joints = np.asarray(obs.joints, dtype=np.float64)
        with self._lock:
            self._stats.frames += 1
            if overtook:
                self._stats.forecast_missed += 1
            self._frame_rows.append(
                (obs.frame, obs.time_s, joints[list(WRIST_INDICES)], float(joints[:, 0].max()))
            )

    # -- the forecaster thread ----------------------------------------------------------------
    def forecast_failed(self) -> None:
        """A forecaster failure."""
        with self._lock:
            self._stats.forecast_failures += 1

    def forecast(self, frame: int, took_s: float, late: bool, joints: np.ndarray) -> None:
        """A forecast of ``frame`` that took ``took_s`` s (``late``: past its frame's deadline).

        ``joints``: the ``(T_fut, J, 3)`` forecast; its last step's wrists are recorded.
        """
        with self._lock:
            self._stats.forecasts += 1
            self._stats.forecast_ms.append(took_s * 1000.0)
            if late:
                self._stats.forecast_missed += 1
            self._frame_forecast[frame] = joints[-1][list(WRIST_INDICES)].astype(np.float64)

    # -- the MPC thread -----------------------------------------------------------------------
    def tick(self, late_s: float | None = None, missed: bool | None = None) -> None:
        """A tick: its start ``late_s`` after its schedule (threaded ticks), and whether its step was late."""
        with self._lock:
            if late_s is not None:
                self._stats.tick_late_ms.append(late_s * 1000.0)
            if missed is not None:
                self._stats.mpc_ticks += 1
                self._stats.mpc_missed += int(missed)

    def step(
        self,
        step: LoopStep,
        mode: int,
        frame: int,
        obs: HumanObservation,
        forecast: np.ndarray,
        measured: ArmState | None,
        measured_ee: np.ndarray | None,
        latency: tuple[float, float | None, float, float] | None,
    ) -> None:
        """A recorded step (as :meth:`~manicast.sim.recording.StepRecorder.add`) and its timing.

        ``forecast``: the ``(T_fut, J, 3)`` forecast it planned with.

        ``latency``: ``(frame arrival, forecast offered or None, tick start, command sent)``
        perf_counter seconds, or None (no arrival stamp).
        """
        with self._lock:
            self._stats.step_ms.append(step.compute_ms)
            if latency is not None:
                arrival, ready, started, sent = latency
                s = self._stats
                s.frame_to_command_ms.append((sent - arrival) * 1000.0)
                s.tick_to_command_ms.append((sent - started) * 1000.0)
                if ready is not None:
                    s.frame_to_ready_ms.append((ready - arrival) * 1000.0)
                    s.ready_to_tick_ms.append((started - ready) * 1000.0)
            self.steps.add(step, mode, frame, obs.joints[:7], obs.joints[7], forecast, measured, measured_ee)

    # -- the end ------------------------------------------------------------------------------
    def frame_arrays(self) -> dict[str, np.ndarray]:
        """The per-frame arrays of a :class:`~manicast.sim.recording.Recording` (every received frame).

        A frame the forecaster skipped takes the previous forecast (before the first: the actual wrists).
        The stirring signal is the largest x over the 7 joints and the waist (no second waist marker).
        """
        with self._lock:
            rows = list(self._frame_rows)
            forecasts = dict(self._frame_forecast)
        wrists = np.array([r[2] for r in rows], dtype=np.float64).reshape(-1, 2, 3)
        held, last = [], None
        for row, actual in zip(rows, wrists, strict=True):
            last = forecasts.get(row[0], last)
            held.append(actual if last is None else last)
        return {
            "frame_times": np.array([r[1] for r in rows], dtype=np.float64),
            "frame_forecast_wrists": np.array(held, dtype=np.float64).reshape(-1, 2, 3),
            "frame_current_x_max": np.array([r[3] for r in rows], dtype=np.float64),
            "frame_wrists": wrists,
        }

    def recording(self, kinematics: Any, meta: dict[str, Any]) -> Recording:
        """The run in the offline format (``meta`` gets the timing summary under ``"live"``)."""
        with self._lock:
            rows = self.steps.rows
            arrays_of = self.steps.arrays
        distance = human_robot_distance(
            kinematics, np.asarray(rows["q"]), np.asarray(rows["human"]), np.asarray(rows["waist"])
        )
        meta = {**meta, "live": self.summary()}
        return Recording(**arrays_of(distance), **self.frame_arrays(), meta=meta)
