"""A live run: a human stream, the forecaster at every frame, the MPC at 50 Hz, an arm, a recording.

:class:`LiveRun` drives the offline evaluation's objects (the same
:class:`~manicast.sim.loop.ControlLoop`, task, planner and forecaster) from a
:class:`~manicast.runtime.interfaces.HumanSource` to an :class:`~manicast.runtime.interfaces.Arm`.
Three parts hand over their newest value only (a part that falls behind skips to the newest,
it never queues):

1. **stream** (:meth:`LiveRun.on_frames`): each observation goes into the streaming
   :class:`~manicast.runtime.history.HistoryBuffer` (the offline histories, bit for bit) and is
   recorded; the newest history waits for the forecaster;
2. **forecaster** (:meth:`LiveRun.forecast_newest`): forecasts the newest history (120 Hz while it
   keeps up) and offers it to the loop (:meth:`~manicast.sim.loop.ControlLoop.offer`);
3. **MPC** (:meth:`LiveRun.control_tick`): at 50 Hz, one :meth:`~manicast.sim.loop.ControlLoop.step`
   with the arm's measured state; the command goes through the safety hook to the arm. On the
   threads a tick first waits, bounded, for a frame due or a forecast in flight
   (:meth:`LiveRun.await_forecast`), and a forecast whose frame arrives during a step waits for
   its end (:attr:`LiveConfig.forecast_yield_s`).

:meth:`LiveRun.run` puts the three on their own threads against the wall clock;
:meth:`LiveRun.run_lockstep` calls them in the offline clock's order
(:meth:`~manicast.sim.clock.SimClock.events`), which reproduces
:func:`~manicast.sim.rollout.run_episode` (tested). Either way :meth:`LiveRun.recording` returns a
:class:`~manicast.sim.recording.Recording` in the offline format, so the planning metrics apply.

Hooks for the live runtime's safety watchdog and view (:class:`SafetyHook`, :class:`ViewHook`): the
watchdog sees every observation, forecaster failure and command, and may replace the command (its
braking); the view gets a :class:`Snapshot` after every MPC step.
"""

from __future__ import annotations

import gc
import logging
import os
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Protocol

import numpy as np
import torch

from manicast.config_overrides import apply_values
from manicast.conventions import HORIZON_FRAMES, MODEL_RATE_HZ
from manicast.forecast.protocol import WorldForecaster
from manicast.planner.human import HumanForecast, WorstOccupancy
from manicast.planner.mpc import ArmMPC
from manicast.robot.config import FrankaConfig
from manicast.runtime.history import HistoryBuffer, StreamHistory
from manicast.runtime.interfaces import Arm, ArmState, HumanObservation, HumanSource
from manicast.runtime.live_record import RunRecorder, RunStats
from manicast.runtime.live_risk import LiveRiskBound
from manicast.runtime.safety import SafetyConfig, mpc_step_late
from manicast.runtime.sizing import SizingConfig, SizingResult, should_step_down, sized_config
from manicast.sim.clock import HUMAN_FRAME, SimClock
from manicast.sim.forecasts import is_occupancy
from manicast.sim.loop import ControlLoop, HandedForecast, LoopStep
from manicast.sim.recording import Recording
from manicast.sim.rollout import ClosedLoopConfig, mpc_config, robot_config
from manicast.tasks.base import CollaborativeTask

logger = logging.getLogger(__name__)

#: MPPI particles of a live run by default (``manicast run``, ``manicast bench runtime``): a
#: deviation from the paper's 500, which ran STORM on a GPU. Chosen from the sweep of
#: docs/results_log.md (dated): on 2 CPU cores one step of 500 particles, horizon 30, takes
#: 52-57 ms alone, past the 20 ms period, while 48 particles, horizon 10, take 7-9 ms (p50).
LIVE_NUM_PARTICLES = 48
#: MPC horizon steps of a live run by default (the paper: 30); see :data:`LIVE_NUM_PARTICLES`.
LIVE_HORIZON = 10
#: Threads the live planner's fused rollout splits a step over (``mpc.rollout_threads``; capped at
#: the machine's CPUs). Same commands as one thread, bit for bit; on the 2-core AMD EPYC of
#: docs/live.md ("2026-12-24 (session 3)"): 0.73-0.87x one thread's 500 x 30 step, steps in a row.
LIVE_ROLLOUT_THREADS = 2
_NEVER = 2**30  # a generation-2 threshold no run reaches
#: Longest sleep of the stream thread on a source that wakes it (the stop flag is checked between), s.
STREAM_WAIT_S = 0.05
#: Forecast-ready stamps a live run keeps (the newest frames'; older ones are dropped in bulk).
READY_KEPT = 256
#: Least stream time, seconds, between two live MPC steps' task times (:meth:`LiveRun.step_time`).
MIN_STEP_ADVANCE_S = 1e-3


def live_planner(config: ClosedLoopConfig | None = None, **fields: Any) -> ClosedLoopConfig:
    """``config`` (default: the paper's) with the live planner size, one torch thread, two rollout threads.

    :data:`LIVE_NUM_PARTICLES` particles and :data:`LIVE_HORIZON` horizon steps: what
    ``manicast run`` and ``manicast bench runtime`` plan with unless told otherwise; ``threads``
    1 (see :attr:`LiveConfig.planner`); ``mpc.rollout_threads`` :data:`LIVE_ROLLOUT_THREADS` (at
    most the CPUs there are). ``fields``: more :class:`ClosedLoopConfig` fields to set (e.g.
    ``settle_s=0.2``).
    """
    size = {
        "mpc.mppi.num_particles": LIVE_NUM_PARTICLES,
        "mpc.mppi.horizon": LIVE_HORIZON,
        "threads": 1,
        "mpc.rollout_threads": max(1, min(LIVE_ROLLOUT_THREADS, os.cpu_count() or 1)),
    }
    return apply_values(config or ClosedLoopConfig(), {**size, **fields})


#: Fields of a :class:`LiveConfig` a live run does not read, with the reason (``--set`` refuses them).
LIVE_UNUSED: dict[str, str] = {
    "planner.start_s": "a live run starts with the stream (use --episode for the scene)",
    "planner.end_s": "a live run ends after duration_s, at the stream's end or on Ctrl-C (use duration_s)",
    "planner.mpc.time.dt": "the MPC period is derived from planner.clock.mpc_rate_hz (set the rate)",
    "planner.mpc.robot.base_position": "the robot's base is the task scene's (build_loop)",
    "planner.mpc.robot.base_rotation": "the robot's base is the task scene's (build_loop)",
    "safety.plausibility.max_speed_m_s": "the watchdog's teleport limit is safety.max_speed_m_s",
}


@dataclass(frozen=True)
class LiveConfig:
    """Everything a live run is set up with: its planner, its watchdog, its pacing, when it ends.

    One rate: :attr:`mpc_rate_hz` (``planner.clock.mpc_rate_hz``, the paper's 50 Hz). Every
    period of the run is derived from it: the MPC tick's period and its deadline (a step is late
    when its command goes out more than one period after the tick's scheduled start:
    :func:`mpc_step_late`), the planner's base step ``planner.mpc.time.dt`` (set here, never on
    its own) and the watchdog's command period. The stream's frame grid is
    ``planner.clock.human_rate_hz`` (:attr:`stream_rate_hz`).

    Attributes:
        planner: the closed loop's settings (:class:`~manicast.sim.rollout.ClosedLoopConfig`;
            default :func:`live_planner`): the planner (``mpc``: every planner field), the two
            rates (``clock``), ``settle_s`` (planner steps run at the start, before the first
            recorded step, with the first forecast, seconds of MPC time; 0 for an arm that has
            no ``settles`` capability), ``radius_segments`` (time segments of the planner's human
            capsules), ``threads`` (torch intra-op threads while :meth:`LiveRun.run` runs,
            restored after; None: leave torch's setting; 1 by default: the planner's tensors are
            small and three Python threads share two cores; with two intra-op threads one step
            of 48 particles took 10 ms p50 / 41 ms p99 against 8.5 / 31 ms with one, docs/live.md)
            and the risk-bounded planning. ``start_s``, ``end_s``, ``mpc.time.dt`` and the
            robot's base are not read by a live run (:data:`LIVE_UNUSED`).
        safety: the watchdog's faults, resume and timeouts (its command period is this run's;
            ``plausibility.max_speed_m_s`` is not read: ``max_speed_m_s`` is its teleport limit).
        duration_s: stop after this many seconds of MPC steps (None: until the source ends).
        idle_timeout_s: stop when no frame came for this long after the first (the stream ended).
        first_frame_timeout_s: how long to wait for the first frame.
        plan_from_command: plan from the previous command's state (position, velocity,
            acceleration) while the measured position stays within ``tracking_tolerance_rad`` of
            it, as STORM does on the real arm (a measured velocity is noisy); else from the
            measured state. For position-controlled arms (the Franka); an arm whose
            ``plans_from_command`` capability is set turns it on.
        tracking_tolerance_rad: largest per-joint distance, rad, between the measured and the
            commanded position for which the command's state is planned from.
        defer_full_gc: while :meth:`LiveRun.run` runs, freeze the objects that exist at its start
            (``gc.freeze``) and defer the garbage collector's full (generation 2) collections to
            its end; the young collections still run and free the run's cyclic garbage (measured:
            about 20 objects a second, all freed young). A full collection scans every
            long-lived object (about 240,000 after the imports) and held the interpreter for
            96-495 ms under load, more than the 100 ms planner timeout of the watchdog.
        switch_interval_s: Python's thread switch interval while :meth:`LiveRun.run` runs, seconds
            (restored after; None: leave it, 5 ms by default). 1 ms by default: a thread woken for
            a frame waits at most this long for the interpreter, so the stream and forecaster do
            not hold up the MPC (and it does not hold them up) for 5 ms slices.
        await_frame_s: a live MPC tick whose next frame is due within this long after the tick's
            scheduled start waits for that frame's forecast, seconds (0: never waits for a frame
            not yet received). Frames come every 8.3 ms and the 50 Hz ticks are not locked to
            them, so a tick would otherwise plan with a forecast up to one frame interval old.
        await_forecast_s: how much longer than ``await_frame_s`` a tick waits for a forecast in
            flight (a received frame not yet forecast), seconds; the whole wait is at most
            ``await_frame_s + await_forecast_s`` after the scheduled start, then the tick plans
            with the newest forecast there is. The period stays: the next tick is scheduled one
            period after this one's scheduled start, not after the wait (see docs/live.md).
        forecast_yield_s: a forecast whose frame arrives while an MPC step runs waits for the
            step's end, at most until this long after the frame's arrival, seconds (0: never
            waits). The step already plans with an older forecast, and the next tick is later
            than the step's end, so waiting costs no latency; otherwise the forecast takes the
            interpreter from the step for its length. Below one frame interval (8.3 ms) minus a
            forecast's time, so that the forecast is still done within its frame's deadline.
        sizing: how the planner is sized to the MPC period at start, before the arm moves
            (:class:`~manicast.runtime.sizing.SizingConfig`: off by default here; ``manicast
            run`` and ``bench runtime`` pick the largest particles x horizon of its ladder whose
            step p99 fits, or check the size the user gave: :mod:`manicast.runtime.sizing`).
    """

    #: Keys the override layer refuses (:mod:`manicast.config_overrides`): :data:`LIVE_UNUSED`.
    NOT_SETTABLE: ClassVar[dict[str, str]] = {
        key: f"a live run does not read it: {why}" for key, why in LIVE_UNUSED.items()
    }

    planner: ClosedLoopConfig = field(default_factory=live_planner)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    duration_s: float | None = None
    idle_timeout_s: float = 1.0
    first_frame_timeout_s: float = 10.0
    plan_from_command: bool = False
    tracking_tolerance_rad: float = 0.05
    defer_full_gc: bool = True
    switch_interval_s: float | None = 0.001
    await_frame_s: float = 0.004
    await_forecast_s: float = 0.002
    forecast_yield_s: float = 0.006
    sizing: SizingConfig = field(default_factory=SizingConfig)

    def __post_init__(self) -> None:
        period = 1.0 / self.planner.clock.mpc_rate_hz
        if self.planner.mpc.time.dt != period:  # derived from the one rate (LIVE_UNUSED)
            mpc = replace(self.planner.mpc, time=replace(self.planner.mpc.time, dt=period))
            try:
                object.__setattr__(self, "planner", replace(self.planner, mpc=mpc))
            except ValueError as err:
                raise ValueError(f"LiveConfig.planner.clock.mpc_rate_hz: {err}") from None
        for name in ("idle_timeout_s", "first_frame_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"LiveConfig.{name} must be > 0 (got {getattr(self, name)!r})")
        if self.switch_interval_s is not None and not 0 < self.switch_interval_s <= 1:
            raise ValueError(
                f"LiveConfig.switch_interval_s must be in (0, 1] s or None (got {self.switch_interval_s!r})"
            )
        if self.duration_s is not None and not self.duration_s > 0:
            raise ValueError(f"LiveConfig.duration_s must be > 0 s or None (got {self.duration_s!r})")
        for name in ("await_frame_s", "await_forecast_s", "forecast_yield_s"):
            value = getattr(self, name)
            if not 0 <= value < period:
                raise ValueError(f"LiveConfig.{name} must be in [0, one MPC period) s (got {value!r})")

    @property
    def mpc_rate_hz(self) -> int:
        """The run's one rate: MPC ticks per second (``planner.clock.mpc_rate_hz``)."""
        return self.planner.clock.mpc_rate_hz

    @property
    def period_s(self) -> float:
        """The MPC period, seconds: the tick's period and deadline, the planner's and the watchdog's step."""
        return 1.0 / self.planner.clock.mpc_rate_hz

    @property
    def stream_rate_hz(self) -> float:
        """The stream's nominal frame rate in Hz (its frame grid; the forecast's deadline)."""
        return float(self.planner.clock.human_rate_hz)

    @property
    def settle_s(self) -> float:
        """Unrecorded planner steps at the start, seconds of MPC time (``planner.settle_s``)."""
        return self.planner.settle_s

    @property
    def radius_segments(self) -> int:
        """Time segments of the planner's human capsules (``planner.radius_segments``)."""
        return self.planner.radius_segments

    @property
    def torch_threads(self) -> int | None:
        """Torch intra-op threads while the run runs (``planner.threads``; None: torch's setting)."""
        return self.planner.threads


@dataclass(frozen=True)
class Snapshot:
    """What the view gets after every MPC step.

    Attributes:
        step: the loop's step (state, end effector, task status, command, forecast).
        observation: the newest observation of the person (world metres).
        forecast: ``(T_fut, J, 3)`` the forecast planned with, world metres, or None.
        safety: the safety hook's state name (``"off"`` without a hook).
    """

    step: LoopStep
    observation: HumanObservation | None
    forecast: np.ndarray | None
    safety: str


class SafetyHook(Protocol):
    """The watchdog between the loop and the arm (``manicast.runtime.safety`` implements it)."""

    def observe(self, observation: HumanObservation, now_s: float | None = None) -> bool:
        """Every observation, with its arrival time (``time.perf_counter()`` seconds); True when usable."""
        ...

    def forecast_failed(self, error: BaseException) -> None:
        """The forecaster raised or returned a non-finite forecast."""
        ...

    def arm_failed(self, error: BaseException) -> None:
        """The arm raised on a state read or a command (the run then ends with that error)."""
        ...

    def filter(
        self, step: LoopStep, now_s: float, elapsed_s: float
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The ``(q_target (D,) rad, acceleration (D,) rad/s^2 or None)`` to send for ``step``.

        ``q_target`` None: send nothing (the arm brakes or holds itself).

        ``elapsed_s``: seconds from the tick's scheduled start to now (the step is late past one
        period, :func:`mpc_step_late`).
        """
        ...

    @property
    def state(self) -> str:
        """Its current state (e.g. ``"running"``, ``"braking"``, ``"holding"``)."""
        ...

    def records(self) -> list[dict[str, object]]:
        """Its events so far, JSON-ready (they go into the recording's metadata)."""
        ...

    def close(self) -> None:
        """Stop its own thread (idempotent)."""
        ...


class ViewHook(Protocol):
    """A live view (``manicast.runtime.view`` implements it)."""

    def update(self, snapshot: Snapshot) -> object:
        """Show one MPC step (called on the MPC thread: must return quickly)."""
        ...

    def close(self) -> None:
        """Stop serving (idempotent)."""
        ...


def forecast_now(
    forecaster: Any, history: StreamHistory, radius_segments: int = 5, risk: LiveRiskBound | None = None
) -> tuple[Any, np.ndarray]:
    """Forecast one streamed history as :func:`~manicast.sim.forecasts.forecast_track` does offline.

    Args:
        forecaster: a pose forecaster or an occupancy forecaster (WORST); not the FUT oracle.
        history: the streamed history (world frame).
        radius_segments: time segments of the planner's capsules.
        risk: the run's risk bound (a pose forecaster only): the forecast carries its radii
            ``(T_fut, P)`` metres, as the offline loop's calibrated forecasts do.

    Returns:
        ``(planner_input, joints)``: a :class:`~manicast.planner.human.HumanForecast` (or
        :class:`~manicast.planner.human.WorstOccupancy`) and the ``(T_fut, J, 3)`` float32 forecast
        in world metres (WORST: the current pose held).

    Raises:
        ValueError: for the FUT oracle, a wrong shape or a non-finite forecast.
    """
    if getattr(forecaster, "oracle", False):
        raise ValueError("FUT is an oracle: a live run cannot read the future (use cur, cvm or a checkpoint)")
    if is_occupancy(forecaster):
        centres, radius = forecaster.occupancy(history.world[None])
        centres = np.asarray(centres, np.float32)[0]
        radius = float(np.asarray(radius, np.float32).reshape(-1)[0])
        joints = np.repeat(history.world[-1:], HORIZON_FRAMES, axis=0)
        return WorstOccupancy(centres, np.full(centres.shape[0], radius, np.float32)), joints
    world = WorldForecaster(forecaster)
    track = None
    if world.needs_waist:
        if history.waist_world is None:
            raise ValueError(f"forecaster {forecaster.name!r} takes the waist's history; the stream has none")
        track = history.waist_world[None]
    joints = np.asarray(world.forecast(history.world[None], history.waist[None], track), np.float32)[0]
    if joints.ndim != 3 or joints.shape[1:] != history.world.shape[1:]:
        raise ValueError(f"forecaster {forecaster.name!r} returned shape {joints.shape} for one history")
    if not np.isfinite(joints).all():
        raise ValueError(f"forecaster {forecaster.name!r} produced a non-finite forecast")
    radii = None if risk is None else risk.issue(history, joints)
    planner_input = HumanForecast(joints, history.waist, MODEL_RATE_HZ, radii, radius_segments)
    return planner_input, joints


class PlanState:
    """What the MPC plans from, and its steps' stream times: the MPC thread's own state of a run.

    Args:
        config: the run's config (``plan_from_command``, ``tracking_tolerance_rad``).
    """

    def __init__(self, config: LiveConfig) -> None:
        self.config = config
        self._commanded: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._overridden = False  # the last target sent was not the planner's
        self._last_step_time: float | None = None

    def sent(self, step: LoopStep, q_target: np.ndarray | None, acceleration: np.ndarray | None) -> None:
        """What went to the arm for ``step`` (``q_target`` None: nothing; the arm brakes itself)."""
        planned = (
            q_target is not None
            and acceleration is not None
            and np.array_equal(q_target, step.command.position)
        )
        # Plan the next step from this command only when it is what the arm got (not a braking target).
        command = step.command
        self._commanded = (command.position, command.velocity, command.acceleration) if planned else None
        self._overridden = not planned

    def plan_from(self, measured: ArmState) -> ArmState:
        """The state to plan from (see :attr:`LiveConfig.plan_from_command`).

        After a target that was not the planner's (the watchdog's braking or holding, a clipped
        one) it is the measured state, with zero acceleration where the arm measures none (the
        loop would otherwise take the planner's last acceleration, which the arm never got).
        """
        if self._overridden and measured.qdd is None:
            return ArmState(measured.time_s, measured.q, measured.qd, np.zeros(len(measured.q)))
        if not self.config.plan_from_command or self._commanded is None:
            return measured
        q, qd, qdd = self._commanded
        if np.abs(np.asarray(measured.q) - q).max() > self.config.tracking_tolerance_rad:
            logger.debug(
                "arm off its command by more than %.3f rad: planning from the measured state",
                self.config.tracking_tolerance_rad,
            )
            return ArmState(measured.time_s, measured.q, np.zeros_like(qd), np.zeros_like(qdd))
        return ArmState(measured.time_s, q, qd, qdd)

    def step_time(self, stream_time_s: float) -> float:
        """The next step's task time: ``stream_time_s``, at least :data:`MIN_STEP_ADVANCE_S` past the last."""
        t = stream_time_s
        if self._last_step_time is not None:
            t = max(t, self._last_step_time + MIN_STEP_ADVANCE_S)
        self._last_step_time = t
        return t


class LiveRun:
    """One live run (see the module docstring).

    Args:
        loop: the control loop (task and planner), reset by the run.
        source: the person's stream.
        arm: the arm the commands go to.
        forecaster: a pose or occupancy forecaster (the offline evaluation's object).
        config: pacing and end conditions.
        safety: the watchdog between the loop and the arm, or None.
        view: the live view, or None.
        history: the streaming history buffer (default: the paper's window protocol).
        risk: calibrated radii for each forecast (:func:`~manicast.runtime.live_risk.live_risk_bound`),
            or None (plain point forecasts).
        sizing: what the planner's sizing at start chose and measured
            (:func:`~manicast.runtime.sizing.probe_and_size`), or None (not sized); recorded
            in the timing summary (``live.json``'s ``planner_sizing``).
        fallbacks: ``(particles, horizon, loop)`` of the smaller sizes the MPC thread may step
            down to, in order (:attr:`~manicast.runtime.sizing.SizingConfig.adapt`; each loop
            built on the same task and warmed up); empty: the size stays.
    """

    def __init__(
        self,
        loop: ControlLoop,
        source: HumanSource,
        arm: Arm,
        forecaster: Any,
        config: LiveConfig | None = None,
        safety: SafetyHook | None = None,
        view: ViewHook | None = None,
        history: HistoryBuffer | None = None,
        risk: LiveRiskBound | None = None,
        sizing: SizingResult | None = None,
        fallbacks: Sequence[tuple[int, int, ControlLoop]] = (),
    ) -> None:
        self.loop, self.source, self.arm, self.forecaster = loop, source, arm, forecaster
        self.risk = risk
        self.config = config or LiveConfig()
        self.safety, self.view = safety, view
        self.history = history or HistoryBuffer(stream_rate_hz=self.config.stream_rate_hz)
        self.sizing = sizing
        self.record = RunRecorder(None if sizing is None else sizing.summary())
        self.fallbacks = list(fallbacks)
        self._recent_over: deque[bool] = deque(maxlen=self.config.sizing.adapt_window)
        self.plan = PlanState(self.config)
        self._lock = threading.Lock()
        self._pending: tuple[StreamHistory, float] | None = None
        self._new_history = threading.Condition(self._lock)
        self._forecast_done = threading.Condition(self._lock)
        self._pending_frame = -1  # the newest frame handed to the forecaster
        self._done_frame = -1  # the newest frame the forecaster finished (offered or failed)
        self._ready_s: dict[int, float] = {}  # frame -> perf_counter when its forecast was offered
        self._mpc_busy = False  # a threaded MPC step is running (see LiveConfig.forecast_yield_s)
        self._mpc_idle = threading.Condition(self._lock)
        self._latest: tuple[HumanObservation, float] | None = None
        self.errors: list[BaseException] = []
        self.last_elapsed_s = 0.0
        limits = loop.kinematics.limits
        self._q_min = limits.q_min.cpu().numpy()
        self._q_max = limits.q_max.cpu().numpy()

    # ---------------------------------------------------------------- the three parts
    def on_frames(self, observations: list[HumanObservation], arrival_s: float) -> None:
        """Stream part: take new observations (arrived at ``arrival_s``, perf_counter seconds)."""
        for obs in observations:
            if self.safety is not None:
                self.safety.observe(obs, arrival_s)
            if not self.history.push(obs):
                continue
            if self.risk is not None:
                self.risk.observe(obs)  # the truths of adaptive radii, as streamed
            with self._lock:
                self._latest = (obs, arrival_s)
                newest = self.history.latest()
                self.record.frame(obs, overtook=newest is not None and self._pending is not None)
                if newest is not None:
                    self._pending = (newest, arrival_s)
                    self._pending_frame = max(self._pending_frame, newest.frame)
                    self._new_history.notify()

    def forecast_newest(self, wait_s: float = 0.0) -> bool:
        """Forecaster part: forecast the newest pending history (waiting up to ``wait_s``); True if one."""
        with self._lock:
            if self._pending is None and wait_s > 0:
                self._new_history.wait(wait_s)
            pending, self._pending = self._pending, None
            if pending is not None and self._mpc_busy and self.config.forecast_yield_s > 0:
                yield_until = pending[1] + self.config.forecast_yield_s
                while self._mpc_busy and (left := yield_until - time.perf_counter()) > 0:
                    self._mpc_idle.wait(left)
        if pending is None:
            return False
        history, arrival = pending
        start = time.perf_counter()
        try:
            planner_input, joints = forecast_now(
                self.forecaster, history, self.config.radius_segments, self.risk
            )
        except Exception as err:  # noqa: BLE001 - a failing forecaster is a safety event, not a crash
            self.record.forecast_failed()
            logger.error("forecaster failed at frame %d: %s", history.frame, err)
            if self.safety is not None:
                self.safety.forecast_failed(err)
            self._finished(history.frame)
            return True
        done = time.perf_counter()
        self.record.forecast(
            history.frame, done - start, done - arrival > 1.0 / self.config.stream_rate_hz, joints
        )
        self.loop.offer(HandedForecast(history.frame, history.time_s, planner_input, arrival, joints))
        self._finished(history.frame, time.perf_counter())
        return True

    def _finished(self, frame: int, offered_s: float | None = None) -> None:
        """The forecaster is done with ``frame`` (its forecast offered at ``offered_s``, or failed)."""
        with self._lock:
            self._done_frame = max(self._done_frame, frame)
            if offered_s is not None:
                self._ready_s[frame] = offered_s
                if len(self._ready_s) > 2 * READY_KEPT:  # only the newest frames can still be used
                    for old in sorted(self._ready_s)[:-READY_KEPT]:
                        del self._ready_s[old]
            self._forecast_done.notify_all()

    def await_forecast(self, scheduled_s: float) -> None:
        """Wait (bounded) so that a tick scheduled at ``scheduled_s`` plans with the newest forecast.

        It waits while a received frame's forecast is in flight, and for a frame due within
        :attr:`LiveConfig.await_frame_s` after ``scheduled_s`` (the newest frame's arrival plus one
        frame interval) and its forecast; never past ``scheduled_s + await_frame_s +
        await_forecast_s`` (``time.perf_counter()`` seconds). A frame overdue by more than one
        interval at ``scheduled_s`` (a stalled or ended stream) is not waited for.
        """
        c = self.config
        if c.await_frame_s == 0 and c.await_forecast_s == 0:
            return
        frame_due_by = scheduled_s + c.await_frame_s
        until = frame_due_by + c.await_forecast_s
        interval = 1.0 / c.stream_rate_hz
        with self._lock:
            while (now := time.perf_counter()) < until:
                in_flight = self._pending_frame > self._done_frame
                due = self._latest is not None and (
                    scheduled_s - 2 * interval < self._latest[1] <= frame_due_by - interval
                )
                if not (in_flight or due):
                    return
                self._forecast_done.wait(until - now)

    def stream_time(self, now_s: float) -> float | None:
        """Stream time in seconds at ``now_s`` (perf_counter): the newest frame's plus the time since."""
        with self._lock:
            if self._latest is None:
                return None
            obs, arrival = self._latest
        return obs.time_s + (now_s - arrival)

    def step_time(self, now_s: float) -> float:
        """The next MPC step's task time at ``now_s``: :meth:`stream_time`, never going back.

        The stream time is estimated from the newest frame's arrival stamp; a frame stamped late
        (its thread waited for a core) estimates it earlier than the frame before did, and the
        recording's step times must increase. So a step is at least :data:`MIN_STEP_ADVANCE_S`
        after the previous one (measured: 3 ms back once, in a run with 75 % missed deadlines).

        Raises:
            RuntimeError: before the first frame.
        """
        t = self.stream_time(now_s)
        if t is None:
            raise RuntimeError("LiveRun.step_time: no frame yet")
        return self.plan.step_time(t)

    def control_tick(
        self, time_s: float, record: bool = True, scheduled_s: float | None = None
    ) -> LoopStep | None:
        """MPC part: one step at stream time ``time_s``; None (nothing sent) before the first forecast.

        ``scheduled_s``: the tick's scheduled start (``time.perf_counter()`` seconds; default: now);
        the step is late (:func:`mpc_step_late`) when its command goes out more than one period
        after it. :attr:`last_elapsed_s` keeps that time of the last tick (0 when nothing was sent).
        """
        started = time.perf_counter()
        due = started if scheduled_s is None else scheduled_s
        self.last_elapsed_s = 0.0
        forecast = self.loop.newest()
        if forecast is None:
            return None
        measured = self._arm_call(self.arm.state)
        step = self.loop.step(time_s, self.plan.plan_from(measured), forecast)
        now = time.perf_counter()
        self.last_elapsed_s = now - due
        acceleration: np.ndarray | None = step.command.acceleration
        q_target: np.ndarray | None
        if self.safety is not None:
            q_target, acceleration = self.safety.filter(step, now, now - due)
        else:  # without a watchdog (its guard is the final check otherwise): never out of limits
            q_target = np.clip(step.command.position, self._q_min, self._q_max)
        if q_target is not None:  # None: the arm brakes or holds itself
            self._arm_call(self.arm.command, q_target, acceleration)
        self.plan.sent(step, q_target, acceleration)
        if not record:
            return step
        sent = time.perf_counter()
        with self._lock:
            obs = None if self._latest is None else self._latest[0]
            ready = self._ready_s.get(forecast.frame)
        assert obs is not None  # a forecast implies an observation
        latency = None if forecast.arrival_s is None else (forecast.arrival_s, ready, started, sent)
        mode = self.loop.task.mode_index(step.status.mode)
        extra: tuple[ArmState | None, np.ndarray | None] = (None, None)
        if self.config.plan_from_command:  # record what the arm did, not what was planned from
            extra = (measured, self.loop.end_effector(measured.q))
        self.record.step(step, mode, forecast.frame, obs, forecast.extra, *extra, latency)
        if self.view is not None:
            state = "off" if self.safety is None else self.safety.state
            self.view.update(Snapshot(step, obs, forecast.extra, state))
        return step

    def adapt_size(self, step_s: float) -> bool:
        """After a tick whose step took ``step_s`` seconds: step down to the next fallback size when due.

        Due when the quantile ``sizing.adapt_quantile`` of the last ``sizing.adapt_window`` steps
        exceeds the sizing budget (``1 - sizing.margin`` of the period, the probe's;
        :func:`~manicast.runtime.sizing.should_step_down`). The next loop continues the plan
        (:meth:`~manicast.sim.loop.ControlLoop.continue_from`), the config's planner size follows,
        and the step is logged and recorded (``planner_sizing["steps_down"]``). True if it stepped.
        """
        sizing = self.config.sizing
        budget_s = (1.0 - sizing.margin) * self.config.period_s
        self._recent_over.append(step_s > budget_s)
        if not self.fallbacks or not should_step_down(
            self._recent_over, sizing.adapt_window, sizing.adapt_quantile
        ):
            return False
        mppi = self.config.planner.mpc.mppi
        before = f"{mppi.num_particles}x{mppi.horizon}"
        particles, horizon, loop = self.fallbacks.pop(0)
        loop.continue_from(self.loop)
        self.loop = loop
        self.config = sized_config(self.config, particles, horizon)
        event = {
            "tick": self.record.stats.mpc_ticks,
            "from": before,
            "to": f"{particles}x{horizon}",
            "over_budget_in_window": int(sum(self._recent_over)),
            "window": sizing.adapt_window,
            "budget_ms": 1000.0 * budget_s,
        }
        self._recent_over.clear()
        self.record.resized(event)
        logger.warning(
            "planner stepped down %s -> %s: %d of the last %d steps took over %.1f ms",
            event["from"],
            event["to"],
            event["over_budget_in_window"],
            sizing.adapt_window,
            event["budget_ms"],
        )
        return True

    def _arm_call(self, call: Any, *args: Any) -> Any:
        """``call(*args)`` on the arm; an error is the watchdog's ``arm_error`` fault, then raised."""
        try:
            return call(*args)
        except Exception as err:
            if self.safety is not None:
                self.safety.arm_failed(err)
            raise

    def settle(self, time_s: float) -> None:
        """Run :attr:`LiveConfig.settle_s` of unrecorded steps at ``time_s`` with the first forecast.

        The stream's frames keep going to the history and the watchdog meanwhile (else it finds
        the stream stale and holds the arm through the settle); they are forecast after it.
        """
        for _ in range(int(round(self.config.settle_s * self.config.mpc_rate_hz))):
            frames = self.source.poll()
            if frames:
                self.on_frames(frames, time.perf_counter())
            self.control_tick(time_s, record=False)

    def _warm_up(self) -> None:
        """One planner step that is not sent (no person known yet), then the loop reset; each fallback's too.

        A process's first planner step allocates (measured 153 ms, against 8 ms for the next at
        load 1): done before the stream is read, it is no late step of the run and no stream gap.
        """
        for loop in [self.loop, *(fallback for _, _, fallback in self.fallbacks)]:
            loop.step(0.0, self.arm.state(), None)
            loop.reset()

    @property
    def stats(self) -> RunStats:
        """The run's timing statistics (:class:`~manicast.runtime.live_record.RunStats`)."""
        return self.record.stats

    def frame_arrays(self) -> dict[str, np.ndarray]:
        """The per-frame arrays of the run's :class:`~manicast.sim.recording.Recording` (every frame)."""
        return self.record.frame_arrays()

    def recording(self, meta: dict[str, Any]) -> Recording:
        """The run in the offline format; ``meta`` gets the timing summary under ``"live"``."""
        meta = dict(meta)
        if self.risk is not None:
            meta["risk"] = self.risk.summary()
        if self.safety is not None:
            meta["safety_events"] = self.safety.records()
        return self.record.recording(self.loop.kinematics, meta)

    # ---------------------------------------------------------------- lockstep (offline order)
    def run_lockstep(self, num_frames: int, clock: ManualClock, sim_clock: SimClock | None = None) -> None:
        """Run on the offline clock's events, one part after the other (a replayed source only).

        Args:
            num_frames: frames of the recording the source replays.
            clock: the source's clock (:class:`ManualClock`), set to each frame's time.
            sim_clock: the two rates (default ``config.planner.clock``).
        """
        sim = sim_clock or SimClock(self.config.planner.clock)
        self.loop.reset()
        for _, kind, index in sim.events(num_frames):
            if kind == HUMAN_FRAME:
                clock.now_s = sim.frame_time(index)
                self.on_frames(self.source.poll(), time.perf_counter())
                self.forecast_newest()
                continue
            if index == 0:
                self.settle(sim.mpc_time(0))
            self.control_tick(sim.mpc_time(index))
            self.record.tick(missed=False)

    # ---------------------------------------------------------------- threads (wall clock)
    def run(self) -> None:
        """Run live until the duration, the source's end or a stream gap (see :class:`LiveConfig`).

        Raises:
            TimeoutError: when no first frame arrives in time; the first error of a part otherwise.
        """
        with live_threading(self.config):
            self._run_threads()

    def _run_threads(self) -> None:
        self._warm_up()
        self._first_forecast()
        t0 = self.stream_time(time.perf_counter())
        assert t0 is not None
        self.settle(t0)
        self._catch_up()
        stop = threading.Event()
        parts = [
            threading.Thread(target=self._guard, args=(self._stream_loop, stop), name="live-stream"),
            threading.Thread(target=self._guard, args=(self._forecast_loop, stop), name="live-forecast"),
            threading.Thread(target=self._guard, args=(self._mpc_loop, stop), name="live-mpc"),
        ]
        for part in parts:
            part.start()
        try:
            while any(p.is_alive() for p in parts):
                parts[-1].join(0.1)
        except KeyboardInterrupt:
            logger.info("live run interrupted")
        finally:
            stop.set()
            with self._lock:
                self._new_history.notify_all()
            for part in parts:
                part.join(5.0)
        if self.errors:
            raise self.errors[0]

    def _first_forecast(self) -> None:
        deadline = time.perf_counter() + self.config.first_frame_timeout_s
        while self.loop.newest() is None:
            if time.perf_counter() > deadline:
                raise TimeoutError(f"no frame from the source in {self.config.first_frame_timeout_s} s")
            frames = self.source.poll()
            if frames:
                self.on_frames(frames, time.perf_counter())
                self.forecast_newest()
            else:
                time.sleep(0.001)

    def _catch_up(self) -> None:
        """After the settle: take the frames that came meanwhile and forecast the newest.

        The MPC thread's first step then plans with a fresh forecast (not the one from before
        the settle, which was a settle's length old). The timing statistics start here: the
        frames that waited in the source during the first frame's wait and the settle were never
        meant to be forecast one by one.
        """
        frames = self.source.poll()
        if frames:
            self.on_frames(frames, time.perf_counter())
        self.record.restart_stats()
        self.forecast_newest()

    def _set_mpc_busy(self, busy: bool) -> None:
        """Mark the threaded MPC step as running or done (a yielding forecast waits for done)."""
        with self._lock:
            self._mpc_busy = busy
            if not busy:
                self._mpc_idle.notify_all()

    def _guard(self, part: Any, stop: threading.Event) -> None:
        try:
            part(stop)
        except BaseException as err:  # noqa: BLE001 - handed to run(), which raises it
            logger.error("live %s failed: %s", threading.current_thread().name, err)
            self.errors.append(err)
        finally:
            stop.set()

    def _stream_loop(self, stop: threading.Event) -> None:
        """Stream part's thread: take frames as they come, until the stream ends or ``stop``.

        The source's ``wait_for_frames`` puts it to sleep between frames (the NatNet source wakes
        it when a frame is decoded; a replay polls at its own short interval).
        """
        last = time.perf_counter()
        while not stop.is_set():
            frames = self.source.poll()
            now = time.perf_counter()
            if frames:
                self.on_frames(frames, now)
                last = now
            elif self.source.finished or now - last > self.config.idle_timeout_s:
                logger.info("live run: the stream ended")
                return
            else:
                self.source.wait_for_frames(STREAM_WAIT_S)

    def _forecast_loop(self, stop: threading.Event) -> None:
        while not stop.is_set():
            self.forecast_newest(wait_s=0.05)

    def _mpc_loop(self, stop: threading.Event) -> None:
        period = self.config.period_s
        start = time.perf_counter()
        scheduled = start
        while not stop.is_set():
            now = time.perf_counter()
            if now < scheduled:
                time.sleep(scheduled - now)
            if self.config.duration_s is not None and scheduled - start >= self.config.duration_s:
                return
            self.await_forecast(scheduled)
            self.record.tick(late_s=time.perf_counter() - scheduled)
            self._set_mpc_busy(True)
            started = time.perf_counter()
            try:
                self.control_tick(self.step_time(started), scheduled_s=scheduled)
            finally:
                self._set_mpc_busy(False)
            done = time.perf_counter()
            self.record.tick(missed=mpc_step_late(self.last_elapsed_s, period))
            if self.last_elapsed_s > 0:  # a step planned: its time from its start to its command, as probed
                self.adapt_size(self.last_elapsed_s - (started - scheduled))
            if done > scheduled + period:
                scheduled = done  # late: re-phase instead of bursting to catch up
            else:
                scheduled += period


@contextmanager
def live_threading(config: LiveConfig) -> Iterator[None]:
    """Torch's intra-op threads, the garbage collector and the switch interval of ``config`` for a block.

    Each setting is restored after the block (see :class:`LiveConfig`).
    """
    old_threads, old_switch, old_gc = torch.get_num_threads(), sys.getswitchinterval(), gc.get_threshold()
    if config.torch_threads is not None:
        torch.set_num_threads(config.torch_threads)
    if config.switch_interval_s is not None:
        sys.setswitchinterval(config.switch_interval_s)
    if config.defer_full_gc:
        gc.collect()
        gc.freeze()
        gc.set_threshold(old_gc[0], old_gc[1], _NEVER)
    try:
        yield
    finally:
        torch.set_num_threads(old_threads)
        sys.setswitchinterval(old_switch)
        if config.defer_full_gc:
            gc.set_threshold(*old_gc)
            gc.unfreeze()


def build_loop(task: CollaborativeTask, config: ClosedLoopConfig) -> tuple[ControlLoop, FrankaConfig]:
    """The offline evaluation's control loop for ``task`` (planner from ``config``) and its robot."""
    base = task.scene.robot_base
    robot = robot_config(base, config.mpc.robot)
    return ControlLoop(task, ArmMPC(mpc_config(config, robot), task_costs=[task]), robot), robot


class ManualClock:
    """A settable clock for a replayed source in :meth:`LiveRun.run_lockstep` (seconds)."""

    def __init__(self, now_s: float = 0.0) -> None:
        self.now_s = float(now_s)

    def __call__(self) -> float:
        """The time it was set to, seconds."""
        return self.now_s
