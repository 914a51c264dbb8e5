"""The live planner sized to the MPC period at start: the largest particles x horizon whose step fits.

Before the arm moves, ``manicast run`` and ``manicast bench runtime`` time the planner's step on
this machine (:class:`StepProbe`: the run's own task, costs and planner, planning a reach with a
person reaching towards the gripper, :func:`~manicast.planner.bench.reaching_person_joints`, from
the task's start configuration in closed loop, under the run's thread and garbage-collector
settings) and pick the first rung of a ladder (the paper's 500 x 30 first, then smaller,
:data:`DEFAULT_LADDER`) whose step p99 is within the budget: the MPC period less a stated margin
(:attr:`SizingConfig.margin`, a fraction of the period left to the stream and forecaster threads,
the watchdog and the arm). A size the user gave (``--particles`` / ``--horizon`` or a ``--set`` of
them) is measured the same way and kept, with a warning when it does not fit
(:attr:`SizingConfig.mode` ``"check"``).

The choice itself is a pure function of the measured step times (:func:`size_planner`), so it is
tested with injected times; the probe measures and :func:`probe_and_size` ties the two.

The step is timed beside the run's forecaster: a thread forecasts a streamed history with the
run's own forecaster at the stream's rate meanwhile (:class:`ProbeLoad`, yielding to a running
step as the run's forecaster thread does, :attr:`~manicast.runtime.live.LiveConfig.
forecast_yield_s`), so a network forecaster's cost is in the measurement; a CVM forecast is 0.03
ms, an STS-GCN's about 1 ms, 120 times a second. The margin is left for the rest: the stream's
decoding, the watchdog, the arm.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from manicast.robot.config import FrankaConfig
    from manicast.runtime.live import LiveConfig
    from manicast.sim.loop import ControlLoop
    from manicast.sim.rollout import ClosedLoopConfig
    from manicast.tasks.base import CollaborativeTask

logger = logging.getLogger(__name__)

#: The sizes a live run tries, largest first: the paper's 500 particles x 30 horizon steps, then
#: fewer particles at the paper's horizon, then shorter horizons, down to the old live default.
DEFAULT_LADDER: tuple[str, ...] = ("500x30", "350x30", "250x30", "150x25", "100x20", "48x10")
#: Sizing modes: ``off`` (plan with the configured size, unmeasured), ``ladder`` (pick from the
#: ladder), ``check`` (measure the configured size, warn when it does not fit).
MODES = ("off", "ladder", "check")


def parse_rung(text: str) -> tuple[int, int]:
    """``"500x30"`` -> ``(500, 30)``: particles K and horizon steps H, both >= 1.

    Raises:
        ValueError: naming the text when it is not ``KxH`` with positive integers.
    """
    k, sep, h = str(text).strip().lower().partition("x")
    try:
        size = (int(k), int(h))
    except ValueError:
        size = (0, 0)
    if not sep or min(size) < 1:
        raise ValueError(f"planner size {text!r}: expected PARTICLESxHORIZON, e.g. 500x30")
    return size


@dataclass(frozen=True)
class SizingConfig:
    """How a live run sizes its planner at start (see the module docstring).

    Attributes:
        mode: ``"off"`` (the configured size, not measured: the library's default),
            ``"ladder"`` (pick from :attr:`ladder`: ``manicast run`` and ``bench runtime``
            without a size) or ``"check"`` (measure the configured size and warn when it does
            not fit: those commands with ``--particles`` / ``--horizon``).
        ladder: sizes ``"KxH"`` (particles x horizon steps), tried in this order; the first that
            fits is chosen, the last when none does (with a warning).
        margin: fraction of the MPC period the step's p99 must leave free (0.3: at 50 Hz the
            p99 must be <= 14 ms of the 20 ms period).
        steps: timed steps per size (the p99 of 100 steps is their second largest, interpolated);
            a size is given up as soon as its p99 can no longer fit (:func:`exceedances_allowed`).
        warmup_steps: untimed steps first per size (the first steps allocate and load kernels).
        adapt: in ``"ladder"`` mode, step down the ladder during the run when the run's own
            steps no longer fit the budget (:func:`should_step_down`): a machine that slows
            down after the start (other load, a lower clock) gets a smaller planner instead of
            a stream of late commands. Only down, never back up.
        adapt_window: the MPC ticks that decide a step down (100: 2 s at 50 Hz).
        adapt_quantile: the quantile of the run's step times over the window that must stay
            within the budget (the probe's is the p99). 0.9, not 0.99: a stall of the whole
            machine (measured here: steps of 20-30 ms at 48 x 10, whose median is 6-8 ms) makes
            a step of any size late, and a smaller planner does not help against it; a machine
            that got slower moves the body of the distribution, which a p90 sees.
    """

    mode: str = "off"
    ladder: tuple[str, ...] = DEFAULT_LADDER
    margin: float = 0.3
    steps: int = 100
    warmup_steps: int = 10
    adapt: bool = True
    adapt_window: int = 100
    adapt_quantile: float = 0.9

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"SizingConfig.mode must be one of {', '.join(MODES)} (got {self.mode!r})")
        if not self.ladder:
            raise ValueError("SizingConfig.ladder must name at least one size, e.g. 500x30")
        object.__setattr__(self, "ladder", tuple(str(r) for r in self.ladder))
        for rung in self.ladder:
            try:
                parse_rung(rung)
            except ValueError as err:
                raise ValueError(f"SizingConfig.ladder: {err}") from None
        if not (isinstance(self.margin, (int, float)) and 0 <= self.margin < 1):
            raise ValueError(f"SizingConfig.margin must be in [0, 1) of the period (got {self.margin!r})")
        if not (isinstance(self.steps, int) and self.steps >= 2):
            raise ValueError(f"SizingConfig.steps must be an int >= 2 (got {self.steps!r})")
        if not (isinstance(self.warmup_steps, int) and self.warmup_steps >= 0):
            raise ValueError(f"SizingConfig.warmup_steps must be an int >= 0 (got {self.warmup_steps!r})")
        if not (isinstance(self.adapt_window, int) and self.adapt_window >= 2):
            raise ValueError(f"SizingConfig.adapt_window must be an int >= 2 (got {self.adapt_window!r})")
        if not (isinstance(self.adapt_quantile, (int, float)) and 0.5 <= self.adapt_quantile < 1):
            raise ValueError(f"SizingConfig.adapt_quantile must be in [0.5, 1) (got {self.adapt_quantile!r})")

    @property
    def sizes(self) -> tuple[tuple[int, int], ...]:
        """The ladder as ``(particles, horizon)`` pairs."""
        return tuple(parse_rung(r) for r in self.ladder)


def p99_ms(times_s: Sequence[float]) -> float:
    """The 99th percentile of step times in seconds, as milliseconds (numpy's linear interpolation)."""
    return float(np.percentile(np.asarray(times_s, dtype=np.float64), 99) * 1000.0)


def exceedances_allowed(steps: int, quantile: float = 0.99) -> int:
    """How many of ``steps`` times may exceed a budget with their ``quantile`` still within it.

    With linear interpolation the p99 of ``n`` sorted times lies between the values at
    ``floor(0.99 (n - 1))`` and the next; it is within the budget only if the lower one is, so
    at most ``n - 1 - floor(0.99 (n - 1))`` times may exceed it (1 for 100 steps; any quantile
    alike). A probe stops timing a size once more than this many of its steps exceeded the
    budget: the p99 of the times taken so far exceeds it too, so the choice is the one all
    ``steps`` would give.
    """
    return steps - 1 - math.floor(quantile * (steps - 1))


def should_step_down(over_budget: Sequence[bool], window: int, quantile: float) -> bool:
    """Whether the last ``window`` steps (``over_budget``: each over the budget) need a smaller planner.

    True once ``window`` steps are in and more of them exceeded the budget than their
    ``quantile`` allows (:func:`exceedances_allowed`: the quantile of the window's step times is
    then over the budget).
    """
    recent = list(over_budget)[-window:]
    return len(recent) == window and sum(bool(m) for m in recent) > exceedances_allowed(window, quantile)


def smaller_rungs(config: SizingConfig, chosen: tuple[int, int]) -> list[tuple[int, int]]:
    """The ladder's sizes after ``chosen``, in order: where a run in ``ladder`` mode may step down to."""
    sizes = list(config.sizes)
    return sizes[sizes.index(chosen) + 1 :] if chosen in sizes else []


@dataclass(frozen=True)
class SizeTiming:
    """The measured step of one size.

    Attributes:
        particles: K.
        horizon: H.
        steps: timed steps (fewer than asked when the probe gave the size up early).
        median_ms: median step, ms.
        p99_ms: 99th-percentile step, ms.
        max_ms: longest step, ms.
        fits: ``p99_ms <= `` the budget.
    """

    particles: int
    horizon: int
    steps: int
    median_ms: float
    p99_ms: float
    max_ms: float
    fits: bool

    @property
    def size(self) -> str:
        """``"KxH"``."""
        return f"{self.particles}x{self.horizon}"


@dataclass(frozen=True)
class SizingResult:
    """What the sizing chose and why.

    Attributes:
        mode: ``"ladder"`` or ``"check"``.
        particles: the chosen K.
        horizon: the chosen H.
        fits: whether the chosen size's p99 is within the budget.
        period_ms: the MPC period, ms.
        margin: the fraction of it left free.
        budget_ms: ``(1 - margin) * period_ms``: the most a step's p99 may take.
        timings: every size measured, in the order measured.
        ladder: the sizes that could be chosen (``mode`` check: the configured one).
    """

    mode: str
    particles: int
    horizon: int
    fits: bool
    period_ms: float
    margin: float
    budget_ms: float
    timings: tuple[SizeTiming, ...] = field(default_factory=tuple)
    ladder: tuple[str, ...] = ()

    @property
    def size(self) -> str:
        """``"KxH"`` of the choice."""
        return f"{self.particles}x{self.horizon}"

    def describe(self) -> str:
        """One line: what was chosen and why (every size measured, its p99 against the budget)."""
        measured = "; ".join(
            f"{t.size}: p99 {t.p99_ms:.1f} ms {'<=' if t.fits else '>'} {self.budget_ms:.1f} ms "
            f"(median {t.median_ms:.1f}, {t.steps} steps)"
            for t in self.timings
        )
        budget = (
            f"budget {self.budget_ms:.1f} ms = {100 * (1 - self.margin):.0f} % of the "
            f"{self.period_ms:.0f} ms MPC period"
        )
        if self.mode == "check":
            verdict = "fits" if self.fits else "does NOT fit: expect missed MPC deadlines"
            return f"planner {self.size} (as given) {verdict}; {budget}; {measured}"
        ladder = ",".join(self.ladder)
        if self.fits:
            return f"planner sized {self.size}, the largest of {ladder} that fits; {budget}; {measured}"
        return f"planner {self.size}: NO size of {ladder} fits, the smallest is used; {budget}; {measured}"

    def summary(self) -> dict[str, Any]:
        """JSON-ready (``live.json``'s ``planner_sizing``)."""
        return {
            "mode": self.mode,
            "particles": self.particles,
            "horizon": self.horizon,
            "fits": self.fits,
            "period_ms": self.period_ms,
            "margin": self.margin,
            "budget_ms": self.budget_ms,
            "ladder": list(self.ladder),
            "measured": [
                {
                    "size": t.size,
                    "steps": t.steps,
                    "median_ms": t.median_ms,
                    "p99_ms": t.p99_ms,
                    "max_ms": t.max_ms,
                    "fits": t.fits,
                }
                for t in self.timings
            ],
            "reason": self.describe(),
        }


#: Rounding allowance of the budget comparison, ms (seconds -> ms and ``(1 - margin) * period``
#: round differently: a p99 of exactly the budget fits).
_ROUNDING_MS = 1e-9
#: A step-time measurement: ``(particles, horizon) -> step times in seconds``.
Measure = Callable[[int, int], Sequence[float]]


def _timing(particles: int, horizon: int, times_s: Sequence[float], budget_ms: float) -> SizeTiming:
    arr = np.asarray(times_s, dtype=np.float64) * 1000.0
    if arr.size == 0:
        raise ValueError(f"planner size {particles}x{horizon}: no step time measured")
    p99 = p99_ms(times_s)
    return SizeTiming(
        particles,
        horizon,
        int(arr.size),
        float(np.median(arr)),
        p99,
        float(arr.max()),
        p99 <= budget_ms + _ROUNDING_MS,
    )


def size_planner(
    sizes: Sequence[tuple[int, int]], measure: Measure, period_s: float, margin: float, mode: str = "ladder"
) -> SizingResult:
    """The first of ``sizes`` whose measured step p99 is within ``(1 - margin) * period_s``.

    Pure over ``measure``: each size is measured once, in order, until one fits (the sizes after
    it are not measured); when none fits, the last (smallest) is chosen with ``fits`` False.
    With ``mode`` ``"check"``, ``sizes`` is the one configured size, kept whether it fits or not.

    Args:
        sizes: ``(particles, horizon)`` pairs, largest first.
        measure: step times (seconds) of a size.
        period_s: the MPC period, seconds.
        margin: the fraction of the period the p99 must leave free, in [0, 1).
        mode: ``"ladder"`` or ``"check"``.

    Raises:
        ValueError: for no size, a bad period or margin, or a size with no measured time.
    """
    if not sizes:
        raise ValueError("size_planner: no size to choose from")
    if not period_s > 0 or not 0 <= margin < 1:
        raise ValueError(f"size_planner: period {period_s!r} s must be > 0 and margin {margin!r} in [0, 1)")
    if mode not in ("ladder", "check"):
        raise ValueError(f"size_planner: mode must be ladder or check (got {mode!r})")
    budget_ms = (1.0 - margin) * period_s * 1000.0
    timings: list[SizeTiming] = []
    for k, h in sizes:
        timings.append(_timing(k, h, measure(k, h), budget_ms))
        if timings[-1].fits:
            break
    chosen = timings[-1]
    return SizingResult(
        mode,
        chosen.particles,
        chosen.horizon,
        chosen.fits,
        period_s * 1000.0,
        float(margin),
        budget_ms,
        tuple(timings),
        tuple(f"{k}x{h}" for k, h in sizes),
    )


@dataclass(frozen=True)
class ProbeLoad:
    """The run's other work, done beside the probe's steps: ``work()`` at ``rate_hz``.

    Attributes:
        work: one unit of it (one forecast of a streamed history).
        rate_hz: how often, Hz (the stream's frame rate).
        yield_s: a unit due while a step runs waits for the step's end, at most this long after
            it was due, seconds (:attr:`~manicast.runtime.live.LiveConfig.forecast_yield_s`).
    """

    work: Callable[[], Any]
    rate_hz: float
    yield_s: float = 0.0


class _LoadThread:
    """Runs a :class:`ProbeLoad` on its own thread until stopped; ``calls`` counts the units done."""

    def __init__(self, load: ProbeLoad) -> None:
        self.load = load
        self.calls = 0
        self.idle = threading.Event()  # set while no probe step runs
        self.idle.set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sizing-load", daemon=True)

    def __enter__(self) -> _LoadThread:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        period = 1.0 / self.load.rate_hz
        due = time.perf_counter()
        while not self._stop.is_set():
            due += period
            if (wait := due - time.perf_counter()) > 0 and self._stop.wait(wait):
                return
            if self.load.yield_s > 0:
                self.idle.wait(max(0.0, due + self.load.yield_s - time.perf_counter()))
            self.load.work()
            self.calls += 1
            due = max(due, time.perf_counter() - period)  # late: no burst to catch up


def forecaster_load(forecaster: Any, config: LiveConfig, joints: np.ndarray, waist: np.ndarray) -> ProbeLoad:
    """The run's forecaster thread as a :class:`ProbeLoad`: one forecast of a streamed history per frame.

    The history is a person standing in ``joints`` (``(J, 3)`` metres, forecast joints) over
    ``waist`` (``(3,)``), pushed through the run's streaming history buffer (its window protocol
    and rate): a forecast's cost does not depend on the motion, only on the forecaster.

    Raises:
        ValueError: when the forecaster cannot forecast that history (the run would fail alike).
    """
    from manicast.runtime.history import HistoryBuffer
    from manicast.runtime.interfaces import HumanObservation
    from manicast.runtime.live import forecast_now

    buffer = HistoryBuffer(stream_rate_hz=config.stream_rate_hz)
    pose = np.concatenate([np.asarray(joints, np.float32), np.asarray(waist, np.float32)[None]])
    missing = np.zeros(len(pose), bool)
    for k in range(int(config.stream_rate_hz) + 1):  # one second of frames: a full history
        buffer.push(HumanObservation(k / config.stream_rate_hz, k, pose, missing))
    history = buffer.latest()
    if history is None:
        raise ValueError("forecaster_load: the history buffer gave no history of a standing person")
    forecast_now(forecaster, history, config.radius_segments)  # fails here, not on the thread
    return ProbeLoad(
        lambda: forecast_now(forecaster, history, config.radius_segments),
        config.stream_rate_hz,
        config.forecast_yield_s,
    )


class StepProbe:
    """Times the live loop's step for a size: the run's task, costs and planner, before the arm moves.

    For each size a planner is built as the run builds it (:func:`~manicast.runtime.live.build_loop`
    with the run's planner config at that size), reset, and stepped in closed loop from the task's
    start configuration at rest, planning from its own previous command (as on a position-
    controlled arm) with a person reaching towards the gripper
    (:func:`~manicast.planner.bench.reaching_person_joints`, 0.6 m in front of it; with calibrated
    radii :data:`~manicast.planner.bench.BENCH_RADII` when the run is risk-bounded). Each
    :meth:`~manicast.sim.loop.ControlLoop.step` is timed whole (task, kinematics, planner), as the
    MPC thread runs it. The loops built are kept: :meth:`loop` hands the chosen one to the run.

    Args:
        task: the run's task.
        config: the run's config (its planner, rate and thread settings).
        robot: the arm's placement and limits.
        budget_s: a size is given up once more steps exceeded this than its p99 allows.
        steps: timed steps per size.
        warmup_steps: untimed steps first.
        load: the run's other work, done beside the steps while they are timed (None: alone);
            ``load_calls`` counts its units done.
    """

    def __init__(
        self,
        task: CollaborativeTask,
        config: LiveConfig,
        robot: FrankaConfig,
        budget_s: float,
        steps: int,
        warmup_steps: int,
        load: ProbeLoad | None = None,
    ) -> None:
        from manicast.planner.bench import reaching_person_joints
        from manicast.sim.rollout import start_arm

        self.task, self.config, self.robot = task, config, robot
        self.budget_s, self.steps, self.warmup_steps = budget_s, steps, warmup_steps
        self.load = load
        self.load_calls = 0
        arm, _ = start_arm(task, robot, config.period_s)
        self.q0 = np.asarray(arm.q, dtype=np.float64).copy()
        #: ``(joints (25, J, 3), waist (3,))``: the person reaching towards the gripper at ``q0``.
        self.person = reaching_person_joints(arm.end_effector(self.q0), 0.6)
        self._loops: dict[tuple[int, int], ControlLoop] = {}

    def loop(self, particles: int, horizon: int) -> ControlLoop:
        """The run's control loop at this size (built once, reset)."""
        from manicast.runtime.live import build_loop

        key = (particles, horizon)
        if key not in self._loops:
            self._loops[key], _ = build_loop(
                self.task, sized_planner(self.config.planner, particles, horizon)
            )
        loop = self._loops[key]
        loop.reset()
        return loop

    def _forecast(self) -> Any:
        from manicast.planner.bench import BENCH_RADII, calibrated_person
        from manicast.planner.human import HumanForecast

        person = HumanForecast(*self.person, radius_segments=self.config.radius_segments)
        if self.config.planner.alpha is not None:
            person = replace(calibrated_person(person, BENCH_RADII), radius_segments=person.radius_segments)
        return person

    def __call__(self, particles: int, horizon: int) -> list[float]:
        """Step times (seconds) of this size; fewer than :attr:`steps` once it cannot fit."""
        from manicast.runtime.live import live_threading
        from manicast.sim.loop import HandedForecast

        loop = self.loop(particles, horizon)
        forecast = HandedForecast(0, 0.0, self._forecast())
        state = np.stack([self.q0, np.zeros_like(self.q0), np.zeros_like(self.q0)])
        dt = self.config.period_s
        allowed = exceedances_allowed(self.steps)
        times: list[float] = []
        over = 0
        load = _LoadThread(self.load) if self.load is not None else None
        with live_threading(self.config), load or contextlib.nullcontext():
            for i in range(self.warmup_steps + self.steps):
                if load is not None:
                    load.idle.clear()
                start = time.perf_counter()
                step = loop.step(i * dt, state, forecast)
                took = time.perf_counter() - start
                if load is not None:
                    load.idle.set()
                c = step.command
                state = np.stack([c.position, c.velocity, c.acceleration]).astype(np.float64)
                if i < self.warmup_steps:
                    continue
                times.append(took)
                over += took > self.budget_s
                if over > allowed:
                    break
        if load is not None:
            self.load_calls += load.calls
        loop.reset()
        return times


def probe_and_size(
    task: CollaborativeTask, config: LiveConfig, robot: FrankaConfig, forecaster: Any = None
) -> tuple[SizingResult, ControlLoop]:
    """Size the planner of ``config`` for ``task`` on this machine (``config.sizing``; not ``off``).

    With ``forecaster`` (the run's), each size is timed beside it forecasting at the stream's rate
    (:func:`forecaster_load`); None times the step alone.

    Returns:
        ``(result, loop)``: the choice and the run's control loop at that size (reset).

    Raises:
        ValueError: when ``config.sizing.mode`` is ``off``.
    """
    sizing = config.sizing
    if sizing.mode == "off":
        raise ValueError("probe_and_size: LiveConfig.sizing.mode is off")
    budget_s = (1.0 - sizing.margin) * config.period_s
    probe = StepProbe(task, config, robot, budget_s, sizing.steps, sizing.warmup_steps)
    if forecaster is not None:
        joints, waist = probe.person
        probe.load = forecaster_load(forecaster, config, joints[0], waist)
    mppi = config.planner.mpc.mppi
    sizes = sizing.sizes if sizing.mode == "ladder" else ((mppi.num_particles, mppi.horizon),)
    result = size_planner(sizes, probe, config.period_s, sizing.margin, sizing.mode)
    if result.fits:
        logger.info("%s", result.describe())
    else:
        logger.warning("%s", result.describe())
    return result, probe.loop(result.particles, result.horizon)


def sized_planner(planner: ClosedLoopConfig, particles: int, horizon: int) -> ClosedLoopConfig:
    """``planner`` at ``particles`` x ``horizon`` (the one place a size is applied to a planner)."""
    from manicast.config_overrides import apply_values

    return apply_values(planner, {"mpc.mppi.num_particles": particles, "mpc.mppi.horizon": horizon})


def sized_config(config: LiveConfig, particles: int, horizon: int) -> LiveConfig:
    """``config`` with its planner at ``particles`` x ``horizon``."""
    return replace(config, planner=sized_planner(config.planner, particles, horizon))
