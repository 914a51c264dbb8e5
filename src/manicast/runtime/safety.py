"""The live runtime's safety watchdog: it brakes the arm to a stop on bad input and guards every command.

The watchdog sits between the planner and the arm and is independent of the planner thread:

* it sees every human observation (:meth:`SafetyWatchdog.observe`), every forecaster failure
  (:meth:`SafetyWatchdog.forecast_failed`) and every MPC step (:meth:`SafetyWatchdog.filter`: its
  duration and its target), and answers each step with what to send the arm: the planner's
  target while running, its own braking or holding target otherwise (the live loop's safety hook,
  :class:`manicast.runtime.live.SafetyHook`; :meth:`SafetyWatchdog.guard_command` and
  :meth:`SafetyWatchdog.report_mpc_step` are the same without the loop's step object);
* it runs on its own clock: :meth:`SafetyWatchdog.tick` (called at 500 Hz by
  :meth:`SafetyWatchdog.start`'s thread, or by the runtime) notices a stream gone stale or a
  planner gone silent even when no other call comes, and, when the planner is silent, sends the
  braking targets to the arm itself.

Faults (:class:`Fault`; what each does is one table, :data:`REACTIONS`): **stale** (no fresh
frame, i.e. a frame with a later stream time, every joint observed and plausible, for longer
than :attr:`SafetyConfig.stale_after_s`), **implausible** (an observed joint non-finite, beyond
:mod:`manicast.data.plausibility`'s position or bone limits, a bone whose length jumps, a joint
that teleports), **forecast_failure**, **mpc_overrun** (more consecutive late MPC steps,
:func:`mpc_step_late`, than :attr:`SafetyConfig.mpc_late_allowed`, whose commands the previous
plan, shifted, still covers; or one step so late that it does not), **planner_silent** (no
command for :attr:`SafetyConfig.planner_timeout_s`: the watchdog sends the stop itself),
**command_rejected** (a non-finite or wrongly shaped planner command) and **arm_error** (the arm
raised: recorded, and the run ends with the arm's error). On the others the arm brakes: every
joint decelerates from the guard's last commanded state to zero velocity along a jerk-limited
profile (:class:`BrakeProfile`) within the arm's own stop limits
(:attr:`~manicast.runtime.interfaces.ArmCapabilities.stop`: the motion the arm makes, so the
stop the watchdog logs, its duration and where it rests, is the one the arm makes), then
holds. It resumes only after :attr:`SafetyConfig.resume_after_frames` consecutive fresh, plausible
frames with no fault in between. The watchdog starts holding (no data yet).

The final guard: whatever the planner sends, the arm receives only finite targets inside the
position limits whose finite differences at the command period stay within the velocity,
acceleration and jerk limits and which can still stop before a position limit (the rule of
:func:`manicast.planner.rollout.limited_step`); a command already within every limit passes
unchanged. Every event is logged and kept in :attr:`SafetyWatchdog.events` as
:class:`SafetyEvent` ``(time_s, kind, detail)`` for the run's recording. Times are seconds of the
injected clock (``time.perf_counter`` by default, the live loop's); every method takes an
explicit ``now_s`` too.
"""

from __future__ import annotations

import enum
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from manicast.conventions import MPC_RATE_HZ
from manicast.data.plausibility import BONES, PlausibilityLimits, check_positions
from manicast.errors import DataError
from manicast.robot.config import NUM_JOINTS, FrankaConfig, JointLimits
from manicast.runtime.interfaces import OBSERVATION_JOINTS, Arm, HumanObservation, SelfBrakingArm

logger = logging.getLogger(__name__)

_BONE_INDEX: tuple[tuple[int, int], ...] = tuple(
    (OBSERVATION_JOINTS.index(a), OBSERVATION_JOINTS.index(b)) for a, b in BONES
)


@dataclass(frozen=True)
class SafetyConfig:
    """When the watchdog brakes and how it resumes.

    Attributes:
        stale_after_s: longest time without a fresh frame before braking, seconds (50 ms: six
            frames of a 120 Hz stream).
        resume_after_frames: consecutive fresh, plausible frames needed to resume (12: 0.1 s at 120 Hz).
        plausibility: position and bone-length limits of a frame (:mod:`manicast.data.plausibility`).
        max_bone_change_m: largest change of a bone's length from the last plausible frame, metres
            (0.1; generated episodes change by at most 3.8 mm per 120 Hz frame).
        max_speed_m_s: largest joint speed between plausible frames before it counts as a teleport,
            m/s (10: above the 7 m/s of real recordings and the 2.1 m/s of generated ones, below
            the real recordings' 82 m/s tracking glitches).
        mpc_late_allowed: consecutive late MPC steps tolerated (each recorded as ``mpc_late``;
            late: :func:`mpc_step_late`, its command more than one period after its tick's
            scheduled start): the next late one in a row, or one step later than
            ``mpc_late_allowed + 1`` periods, is the fault ``mpc_overrun``. 2 by default: the
            planner shifts its previous plan (as STORM does), so a step that comes late plans on
            from a plan that still covers the missed periods (the live horizon has 10 steps); a
            stalled planner is stopped by ``planner_timeout_s`` on the watchdog's own thread
            whatever this says.
            0: every late step brakes.
        planner_timeout_s: no planner command for this long while running is a fault, seconds.
        tick_rate_hz: rate of :meth:`SafetyWatchdog.start`'s thread, Hz.
    """

    stale_after_s: float = 0.05
    resume_after_frames: int = 12
    plausibility: PlausibilityLimits = field(default_factory=PlausibilityLimits)
    max_bone_change_m: float = 0.1
    max_speed_m_s: float = 10.0
    mpc_late_allowed: int = 2
    planner_timeout_s: float = 0.1
    tick_rate_hz: float = 500.0

    def __post_init__(self) -> None:
        for name in (
            "stale_after_s",
            "max_bone_change_m",
            "max_speed_m_s",
            "planner_timeout_s",
            "tick_rate_hz",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"SafetyConfig.{name} must be a finite number > 0 (got {value!r})")
        if not (isinstance(self.mpc_late_allowed, int) and self.mpc_late_allowed >= 0):
            raise ValueError(
                f"SafetyConfig.mpc_late_allowed must be an int >= 0 (got {self.mpc_late_allowed!r})"
            )
        if not (isinstance(self.resume_after_frames, int) and self.resume_after_frames >= 1):
            raise ValueError(
                f"SafetyConfig.resume_after_frames must be an int >= 1 (got {self.resume_after_frames!r})"
            )


def mpc_step_late(elapsed_s: float, period_s: float) -> bool:
    """Whether an MPC step is late: its command went out more than a period after its tick's scheduled start.

    The one definition of a late step, for the run's statistics (``mpc_deadline_miss_percent``) and
    for the watchdog (:meth:`~manicast.runtime.safety.SafetyWatchdog.report_mpc_step`). A
    non-finite ``elapsed_s`` is late.
    """
    return not elapsed_s <= period_s


class SafetyState(enum.Enum):
    """What the watchdog lets through: planner commands (running), or its own (braking, holding)."""

    RUNNING = "running"
    BRAKING = "braking"
    HOLDING = "holding"


@dataclass(frozen=True)
class SafetyEvent:
    """One event of the watchdog, for the run's recording.

    Attributes:
        time_s: when it happened, seconds of the watchdog's clock.
        kind: ``stale``, ``implausible``, ``forecast_failure``, ``mpc_overrun``, ``planner_silent``,
            ``command_rejected``, ``command_clipped``, ``mpc_late`` (a tolerated late MPC step),
            ``braking``, ``holding`` or ``resumed``.
        detail: what and why, in words.
    """

    time_s: float
    kind: str
    detail: str


class Fault(enum.Enum):
    """A fault the watchdog reacts to (its value is the event kind in the recording)."""

    STALE = "stale"
    IMPLAUSIBLE = "implausible"
    FORECAST_FAILURE = "forecast_failure"
    MPC_OVERRUN = "mpc_overrun"
    PLANNER_SILENT = "planner_silent"
    COMMAND_REJECTED = "command_rejected"
    ARM_ERROR = "arm_error"


class Reaction(enum.Enum):
    """What the watchdog does on a fault."""

    #: Brake along the arm's stop profile; the loop sends the stop's targets (the planner's step
    #: still runs); hold when stopped; resume after ``resume_after_frames`` fresh frames.
    BRAKE = "brake"
    #: As BRAKE, but the planner is silent: the watchdog's own thread sends the stop's targets.
    BRAKE_ITSELF = "brake_itself"
    #: The arm's own controller has stopped it (a Franka reflex, a lost connection): nothing can be
    #: commanded; the fault is recorded and the run ends with the arm's error.
    END_RUN = "end_run"


#: The one table of the watchdog's reactions: fault -> (reaction, the detection rule in words).
REACTIONS: dict[Fault, tuple[Reaction, str]] = {
    Fault.STALE: (Reaction.BRAKE, "no fresh, fully observed, plausible frame for stale_after_s"),
    Fault.IMPLAUSIBLE: (Reaction.BRAKE, "a joint non-finite, out of bounds, a bone jump or a teleport"),
    Fault.FORECAST_FAILURE: (Reaction.BRAKE, "the forecaster raised or returned a non-finite forecast"),
    Fault.MPC_OVERRUN: (Reaction.BRAKE, "more late MPC steps in a row than mpc_late_allowed (mpc_step_late)"),
    Fault.PLANNER_SILENT: (Reaction.BRAKE_ITSELF, "no planner command for planner_timeout_s"),
    Fault.COMMAND_REJECTED: (Reaction.BRAKE, "a non-finite or wrongly shaped planner target"),
    Fault.ARM_ERROR: (Reaction.END_RUN, "the arm raised on a state read or a command"),
}

#: Event kinds that are faults (the values of :class:`Fault`).
FAULT_KINDS: tuple[str, ...] = tuple(f.value for f in Fault)


class BrakeProfile:
    """A jerk-limited stop of every joint from ``(q0, v0, a0)``, evaluated at any time after its start.

    Per joint the acceleration ramps at the jerk limit to ``-a_max`` (or less when the joint is
    slow: a triangular profile), stays there, and ramps back
    to 0 exactly when the velocity reaches 0; a joint already decelerating harder than it needs
    first ramps its acceleration to 0 and then stops from the velocity it has. Each joint stops
    as fast as its limits allow. The start acceleration along the motion is capped so that the
    speed, which still rises while the acceleration ramps down, stays within ``v_max``. Positions
    are clamped into the position limits (a backstop: the guard keeps every command stoppable
    before them).

    Args:
        t0: start time, seconds.
        q0: ``(D,)`` positions, rad.
        v0: ``(D,)`` velocities, rad/s.
        a0: ``(D,)`` accelerations, rad/s^2.
        limits: the limits of the arm's stop (:attr:`~manicast.runtime.interfaces.ArmCapabilities.stop`).
    """

    def __init__(
        self, t0: float, q0: np.ndarray, v0: np.ndarray, a0: np.ndarray, limits: JointLimits
    ) -> None:
        self.t0 = float(t0)
        self.q0 = np.asarray(q0, dtype=np.float64).copy()
        self.v0 = np.asarray(v0, dtype=np.float64).copy()
        a_max, j_max = np.asarray(limits.a_max), np.asarray(limits.j_max)
        a_now = np.clip(np.asarray(a0, dtype=np.float64), -a_max, a_max)
        # An acceleration along the motion keeps the speed rising while it ramps down (by a^2 / 2j):
        # start with at most what keeps the speed within v_max.
        room = np.clip(np.asarray(limits.v_max) - np.abs(self.v0), 0.0, None)
        along = np.sign(a_now) == np.sign(self.v0)
        a_now = np.where(along, np.sign(a_now) * np.minimum(np.abs(a_now), np.sqrt(2 * j_max * room)), a_now)
        self.a0 = a_now
        self._q_min = np.asarray(limits.q_min)
        self._q_max = np.asarray(limits.q_max)
        self.phases = [
            _stop_phases(float(v), float(a), amax, jmax)
            for v, a, amax, jmax in zip(self.v0, a_now, limits.a_max, limits.j_max, strict=True)
        ]
        self.duration_s = max(sum(d for d, _ in p) for p in self.phases)
        #: ``(D,)`` where every joint comes to rest, rad.
        self.q_end = self.sample(math.inf)[0]

    def sample(self, now_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, v, a)`` ``(D,)`` each (rad, rad/s, rad/s^2) at ``now_s`` (held after the stop)."""
        t = max(0.0, float(now_s) - self.t0)
        q, v, a = self.q0.copy(), self.v0.copy(), self.a0.copy()
        for i, phases in enumerate(self.phases):
            left = t
            for duration, jerk in phases:
                h = min(left, duration)
                q[i] += v[i] * h + a[i] * h * h / 2 + jerk * h**3 / 6
                v[i] += a[i] * h + jerk * h * h / 2
                a[i] += jerk * h
                left -= h
                if left <= 0:
                    break
            # Stopped (at or past this joint's last phase end; at exactly t0 + duration_s the loop
            # above ends with `left` == 0 and v ~ 1e-17 of rounding): v, a are ~0; hold exactly.
            if t >= sum(d for d, _ in phases) - 1e-9:  # 1 ns: now_s - t0 loses ~1e-11 s at t0 ~ 4e4 s
                v[i] = a[i] = 0.0
        return np.clip(q, self._q_min, self._q_max), v, a

    def done(self, now_s: float) -> bool:
        """Whether every joint has stopped by ``now_s``."""
        return float(now_s) - self.t0 >= self.duration_s


def _stop_phases(v0: float, a0: float, a_brake: float, j_max: float) -> list[tuple[float, float]]:
    """Constant-jerk phases ``[(duration s, jerk rad/s^3)]`` taking ``(v0, a0)`` to ``(0, 0)``."""
    if v0 == 0.0 and a0 == 0.0:
        return []
    s = math.copysign(1.0, v0 if v0 != 0.0 else a0)
    v, a = s * v0, s * a0  # in the direction of motion: v >= 0
    phases: list[tuple[float, float]] = []
    if a < 0 and v - a * a / (2 * j_max) < 0:  # decelerating too hard already: ramp a to 0 first
        t = -a / j_max
        phases.append((t, s * j_max))
        v, a = v + a * t + j_max * t * t / 2, 0.0
        if v < 0:  # now moving the other way: stop that motion
            return phases + _stop_phases(s * v, 0.0, a_brake, j_max)
    peak = a_brake
    t1 = (a + peak) / j_max
    dv = a * t1 - j_max * t1 * t1 / 2 - peak * peak / (2 * j_max)
    t2 = (v + dv) / peak
    if t2 < 0:  # not enough speed for the full deceleration: a triangular profile
        peak = math.sqrt(max(0.0, (a * a + 2 * j_max * v) / 2))
        t1, t2 = max(0.0, (a + peak) / j_max), 0.0
    phases += [(t1, -s * j_max), (t2, 0.0), (peak / j_max, s * j_max)]
    return phases


class CommandGuard:
    """The final check on every command: finite, in limits, stoppable; within-limit commands pass unchanged.

    It keeps the commanded state ``(q, v, a)`` (``(D,)`` each, rad, rad/s, rad/s^2): ``v`` and ``a``
    are the finite differences of the commands at ``period_s``.

    Args:
        limits: the joint limits.
        period_s: the command period, seconds.
    """

    def __init__(self, limits: JointLimits, period_s: float) -> None:
        self.limits = limits
        self.period_s = float(period_s)
        self._q_min, self._q_max = np.asarray(limits.q_min), np.asarray(limits.q_max)
        self._v_max, self._a_max = np.asarray(limits.v_max), np.asarray(limits.a_max)
        self._j_max = np.asarray(limits.j_max)
        self.q: np.ndarray | None = None
        self.v = np.zeros(NUM_JOINTS)
        self.a = np.zeros(NUM_JOINTS)

    def reset(self, q: np.ndarray, v: np.ndarray | None = None, a: np.ndarray | None = None) -> None:
        """Set the commanded state (``q`` clamped into the position limits; ``v``, ``a`` default 0)."""
        self.q = self._clamped(q)
        self.v = np.zeros(NUM_JOINTS) if v is None else np.asarray(v, dtype=np.float64).copy()
        self.a = np.zeros(NUM_JOINTS) if a is None else np.asarray(a, dtype=np.float64).copy()

    def _clamped(self, q: np.ndarray) -> np.ndarray:
        """``(D,)`` copy of ``q`` clamped into the position limits, rad."""
        return np.clip(np.asarray(q, dtype=np.float64).reshape(NUM_JOINTS), self._q_min, self._q_max)

    def _stoppable_velocity(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lowest and highest velocity after which the joint can still stop before its limits."""
        p, a = self.period_s, self._a_max
        margin = self._v_max * a / self._j_max  # the jerk ramps of a stop lengthen it by about this
        up = np.clip(self._q_max - q - margin, 0.0, None)
        down = np.clip(q - self._q_min - margin, 0.0, None)
        high = np.minimum(a * (np.sqrt(p * p + 2 * up / a) - p), self._v_max)
        low = np.maximum(-a * (np.sqrt(p * p + 2 * down / a) - p), -self._v_max)
        return low, high

    def limit(self, q_target: np.ndarray) -> tuple[np.ndarray, bool]:
        """``(command, clipped)``: the target, or the nearest command within every limit.

        Args:
            q_target: ``(D,)`` finite joint-position target, rad.
        """
        q_target = np.asarray(q_target, dtype=np.float64)
        if self.q is None:
            q0 = self._clamped(q_target)
            self.reset(q0)
            return q0.copy(), bool(np.any(q0 != q_target))
        p = self.period_s
        v_des = (q_target - self.q) / p
        a_des = (v_des - self.v) / p
        low, high = self._stoppable_velocity(self.q)
        jerk_ok = np.all(np.abs(a_des - self.a) <= self._j_max * p * (1 + 1e-9))
        within = (
            jerk_ok
            and np.all(np.abs(a_des) <= self._a_max * (1 + 1e-9))
            and np.all((v_des >= low - 1e-12) & (v_des <= high + 1e-12))
            and np.all((q_target >= self._q_min) & (q_target <= self._q_max))
        )
        if within:
            self.q, self.v, self.a = q_target.copy(), v_des, a_des
            return q_target, False
        a = np.clip(a_des, self.a - self._j_max * p, self.a + self._j_max * p)
        a = np.clip(a, -self._a_max, self._a_max)
        v = np.clip(self.v + a * p, low, high)
        q = np.clip(self.q + v * p, self._q_min, self._q_max)
        v = (q - self.q) / p
        self.q, self.a, self.v = q, (v - self.v) / p, v
        return q.copy(), True


class FrameCheck:
    """Whether a human observation is fresh and plausible (see :class:`SafetyConfig`).

    The reference is the last fully observed, absolutely plausible frame; a frame that is
    implausible only relative to it (a bone-length jump, a teleport) becomes the new reference, so
    a body that really moved while unseen is accepted again after one fault.
    """

    def __init__(self, config: SafetyConfig) -> None:
        self.config = config
        p = config.plausibility
        self._limits = PlausibilityLimits(p.max_abs_position_m, p.max_bone_m, math.inf)
        self._bones = np.array(_BONE_INDEX, dtype=np.int64)  # (bones, 2)
        self._ref: np.ndarray | None = None
        self._ref_time = -math.inf
        self.last_time = -math.inf

    def check(self, obs: HumanObservation) -> tuple[bool, str | None]:
        """``(fresh, fault)``: fresh when later, fully observed and plausible; ``fault`` names a problem."""
        if obs.time_s <= self.last_time:
            return False, None  # out of order or repeated: not fresh, not a fault
        self.last_time = obs.time_s
        joints = np.asarray(obs.joints, dtype=np.float64)
        missing = np.asarray(obs.missing, dtype=bool)
        fault = self._absolute(joints, missing, obs.frame)
        if fault is not None:
            return False, fault
        if missing.any():
            return False, None
        fault = self._relative(joints, obs.time_s)
        self._ref, self._ref_time = joints, obs.time_s
        return fault is None, fault

    def _absolute(self, joints: np.ndarray, missing: np.ndarray, frame: int) -> str | None:
        limits = self._limits
        seen = ~missing
        a, b = self._bones[:, 0], self._bones[:, 1]
        both = seen[a] & seen[b]
        with np.errstate(invalid="ignore"):
            fine = (
                np.isfinite(joints[seen]).all()
                and (np.abs(joints[seen]) <= limits.max_abs_position_m).all()
                and (np.linalg.norm(joints[a[both]] - joints[b[both]], axis=-1) <= limits.max_bone_m).all()
            )
        if fine:  # the common case, fast; otherwise the data layer's check names the problem
            return None
        try:
            check_positions(
                joints[None],
                missing[None],
                source=None,
                field=f"observation frame {frame}",
                joint_names=OBSERVATION_JOINTS,
                rate_hz=1.0,
                limits=limits,
            )
        except DataError as err:
            return str(err)
        return f"observation frame {frame}: beyond the plausibility limits"

    def _relative(self, joints: np.ndarray, time_s: float) -> str | None:
        if self._ref is None:
            return None
        a, b = self._bones[:, 0], self._bones[:, 1]
        was = np.linalg.norm(self._ref[a] - self._ref[b], axis=-1)
        now = np.linalg.norm(joints[a] - joints[b], axis=-1)
        k = int(np.argmax(np.abs(now - was)))
        if abs(now[k] - was[k]) > self.config.max_bone_change_m:
            bone = f"{OBSERVATION_JOINTS[a[k]]}-{OBSERVATION_JOINTS[b[k]]}"
            return f"bone {bone} changed length from {was[k]:.3f} m to {now[k]:.3f} m"
        speed = np.linalg.norm(joints - self._ref, axis=-1) / (time_s - self._ref_time)
        k = int(np.argmax(speed))
        if speed[k] > self.config.max_speed_m_s:
            limit = self.config.max_speed_m_s
            return f"joint {OBSERVATION_JOINTS[k]} moved at {speed[k]:.1f} m/s (limit {limit:g} m/s)"
        return None


class SafetyWatchdog:
    """Brakes the arm on any fault and guards every command (the control loop's safety hook).

    The loop tells it every observation (:meth:`observe`), forecaster failure
    (:meth:`forecast_failed`) and MPC step (:meth:`filter`, or :meth:`guard_command` and
    :meth:`report_mpc_step`) and sends the arm what :meth:`filter` returns: the planner's target
    while running, the braking or holding target otherwise. Its own thread (:meth:`start`) ticks
    at :attr:`SafetyConfig.tick_rate_hz`; when the planner has gone silent it sends the braking
    targets to ``arm`` itself, one per command period. All methods are thread-safe.

    Args:
        arm: the arm its own thread brakes when the planner is silent, or None.
        config: faults, resume and braking (defaults: :class:`SafetyConfig`).
        robot: the planner's robot: the limits the guard keeps every command within (FR3
            datasheet by default).
        clock: seconds, monotonic (``time.perf_counter``, the live loop's clock); used whenever a
            method gets no ``now_s``.
        period_s: the run's MPC period, seconds (:attr:`~manicast.runtime.live.LiveConfig.period_s`;
            default the paper's 50 Hz): an MPC step's deadline, and the command period at which
            the guard limits the commands' finite differences and the watchdog sends its own.
        stop: the limits of the arm's own stop, which every stop is planned and logged with
            (default: ``arm.capabilities.stop``; without an arm the robot's limits).
    """

    def __init__(
        self,
        arm: Arm | None = None,
        config: SafetyConfig | None = None,
        robot: FrankaConfig | None = None,
        clock: Callable[[], float] = time.perf_counter,
        period_s: float = 1.0 / MPC_RATE_HZ,
        stop: JointLimits | None = None,
    ) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"SafetyWatchdog.period_s must be a finite number > 0 s (got {period_s!r})")
        self.arm = arm
        self.config = config or SafetyConfig()
        self.limits = (robot or FrankaConfig()).limits
        if stop is None:
            stop = self.limits if arm is None else arm.capabilities.stop
        self.stop_limits = stop
        self._self_braking = arm is not None and arm.capabilities.brakes_itself
        if self._self_braking and not isinstance(arm, SelfBrakingArm):
            raise TypeError(f"{type(arm).__name__}: capabilities.brakes_itself, but it has no brake()")
        self.clock = clock
        self.period_s = float(period_s)
        self.guard = CommandGuard(self.limits, self.period_s)
        self.frames = FrameCheck(self.config)
        self.events: list[SafetyEvent] = []
        self.mode = SafetyState.HOLDING
        self.commands_clipped = 0
        self.mpc_late_steps = 0
        self._late_in_a_row = 0
        self._lock = threading.RLock()
        self._brake: BrakeProfile | None = None
        self._good = 0
        self._last_fresh: float | None = None
        self._last_command: float | None = None
        self._last_sent: float = -math.inf
        self._target_time: float = -math.inf  # when the arm reaches the last passed target
        self._stale_reported = False
        self._clipping = False
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._event(self.clock(), "holding", "no data yet")

    @property
    def state(self) -> str:
        """The safety state's name: ``"running"``, ``"braking"`` or ``"holding"``."""
        return self.mode.value

    @property
    def brake_profile(self) -> BrakeProfile | None:
        """The current or last stop (None before the first)."""
        return self._brake

    # -- records --------------------------------------------------------------------------
    def _event(self, now_s: float, kind: str, detail: str) -> None:
        # Callers stamp with their own times (an observation's arrival may precede the last tick):
        # the record stays in time order.
        if self.events:
            now_s = max(float(now_s), self.events[-1].time_s)
        self.events.append(SafetyEvent(float(now_s), kind, detail))
        level = logging.WARNING if kind in FAULT_KINDS else logging.INFO
        if kind == "mpc_late":  # tolerated, and frequent under load: recorded, logged quietly
            level = logging.DEBUG
        logger.log(level, "safety %s at %.3f s: %s", kind, now_s, detail)

    def records(self) -> list[dict[str, object]]:
        """The events as ``{"time_s", "kind", "detail"}`` dicts (for the run's recording)."""
        with self._lock:
            return [asdict(e) for e in self.events]

    def stopped_share(self, now_s: float | None = None) -> float | None:
        """The share of the time since the first resume spent braking or holding (0-1); None before it."""
        now = self._now(now_s)
        with self._lock:
            events = list(self.events)
        first = next((e.time_s for e in events if e.kind == "resumed"), None)
        if first is None or now <= first:
            return None
        stopped, since = 0.0, None
        for e in events:
            if e.time_s < first:
                continue
            if e.kind in ("braking", "holding") and since is None:
                since = e.time_s
            elif e.kind == "resumed" and since is not None:
                stopped, since = stopped + e.time_s - since, None
        if since is not None:
            stopped += max(0.0, now - since)
        return stopped / (now - first)

    def _now(self, now_s: float | None) -> float:
        return self.clock() if now_s is None else float(now_s)

    # -- faults and resuming ----------------------------------------------------------------
    def fault(self, kind: Fault, detail: str, now_s: float | None = None) -> None:
        """Record a fault and react as :data:`REACTIONS` says.

        A braking reaction brakes from running (along the arm's stop profile) or keeps the arm
        stopped (braking, holding); :attr:`Reaction.END_RUN` only records (the arm stopped itself).

        Raises:
            TypeError: for a kind that is not a :class:`Fault`.
        """
        if not isinstance(kind, Fault):
            raise TypeError(f"SafetyWatchdog.fault: kind must be a Fault (got {kind!r})")
        reaction, _ = REACTIONS[kind]
        now = self._now(now_s)
        with self._lock:
            self._event(now, kind.value, detail)
            self._good = 0
            if self.mode is not SafetyState.RUNNING or reaction is Reaction.END_RUN:
                return
            if self.guard.q is None:  # nothing commanded yet: nothing to stop
                self.mode = SafetyState.HOLDING
                self._event(now, "holding", "no command was sent yet")
                return
            # The stop starts where the last passed target leads, when it leads there (never earlier).
            start = max(now, self._target_time)
            if self._self_braking:  # the arm stops itself from its true state, now
                assert isinstance(self.arm, SelfBrakingArm)
                begins = self.arm.brake()
                accel = np.zeros(NUM_JOINTS) if begins.qdd is None else begins.qdd
                brake = BrakeProfile(now, begins.q, begins.qd, accel, self.stop_limits)
                start = now
            else:
                brake = BrakeProfile(start, self.guard.q, self.guard.v, self.guard.a, self.stop_limits)
            self._brake = brake
            self.mode = SafetyState.BRAKING
            moved = np.abs(brake.q_end - brake.q0)
            j = int(np.argmax(moved))
            self._event(
                now,
                "braking",
                f"stopping in {brake.duration_s:.3f} s from {start:.3f} s, at most {moved[j]:.4f} rad "
                f"(joint {j + 1}); rest at {brake.q_end.round(4).tolist()} rad",
            )

    def _maybe_resume(self, now: float) -> None:
        if self.mode is SafetyState.HOLDING and self._good >= self.config.resume_after_frames:
            if self._brake is not None:
                q = self._brake.sample(now)[0]
                if self._self_braking and self.arm is not None:  # where it stopped itself
                    q = self.arm.state().q
                self.guard.reset(q)
            self.mode = SafetyState.RUNNING
            self._stale_reported = False
            self._last_command = now  # the planner's silence counts from here
            self._event(now, "resumed", f"{self._good} consecutive fresh, plausible frames")

    def observe(self, observation: HumanObservation, now_s: float | None = None) -> bool:
        """See one human observation (call it for every frame); returns whether it was fresh."""
        now = self._now(now_s)
        with self._lock:
            fresh, fault = self.frames.check(observation)
            if fault is not None:
                self.fault(Fault.IMPLAUSIBLE, fault, now)
                return False
            if fresh:
                self._good += 1
                self._last_fresh = now
                self._stale_reported = False
                self._maybe_resume(now)
            return fresh

    def report_forecast_failure(self, detail: str, now_s: float | None = None) -> None:
        """The loop's forecaster failed (an exception, a non-finite forecast): brake."""
        self.fault(Fault.FORECAST_FAILURE, detail, now_s)

    def forecast_failed(self, error: BaseException) -> None:
        """The loop's forecaster raised ``error`` or returned a non-finite forecast: brake."""
        self.report_forecast_failure(f"{type(error).__name__}: {error}")

    def arm_failed(self, error: BaseException, now_s: float | None = None) -> None:
        """The arm raised on a state read or a command (:attr:`Fault.ARM_ERROR`: recorded; the run ends)."""
        self.fault(Fault.ARM_ERROR, f"{type(error).__name__}: {error}", now_s)

    def report_mpc_step(self, elapsed_s: float, now_s: float | None = None) -> None:
        """The loop's MPC step sent its command ``elapsed_s`` s after its tick's scheduled start.

        Late past one period (:func:`mpc_step_late`); a fault (``mpc_overrun``) or not as
        :attr:`SafetyConfig.mpc_late_allowed` says; a non-finite time at once.
        """
        c, period = self.config, self.period_s
        with self._lock:
            if not mpc_step_late(elapsed_s, period):
                self._late_in_a_row = 0
                return
            self._late_in_a_row += 1
            self.mpc_late_steps += 1
            detail = (
                f"MPC step's command {elapsed_s * 1e3:.1f} ms after its tick (period {period * 1e3:.1f} ms)"
            )
            covered = elapsed_s <= (c.mpc_late_allowed + 1) * period  # False for NaN
            if covered and self._late_in_a_row <= c.mpc_late_allowed:
                self._event(self._now(now_s), "mpc_late", f"{detail}; {self._late_in_a_row} late in a row")
                return
            in_a_row, self._late_in_a_row = self._late_in_a_row, 0
            self.fault(Fault.MPC_OVERRUN, f"{detail}; {in_a_row} late in a row", now_s)

    # -- the commands ---------------------------------------------------------------------
    def guard_command(
        self,
        q_target: np.ndarray,
        acceleration: np.ndarray | None = None,
        now_s: float | None = None,
        state: np.ndarray | None = None,
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """What to send the arm for the planner's target: ``(q (D,) rad, acceleration (D,) rad/s^2 or None)``.

        ``(None, None)``: send nothing (an arm that brakes itself is braking or holding).

        Running: the target through :class:`CommandGuard` with the planner's ``acceleration``
        when it passed unchanged, None when it was clipped; a non-finite or wrongly shaped target
        is a fault. Braking: the stop's position one command period ahead; holding: where it
        stopped. The acceleration is None whenever the target is the watchdog's own (an arm that
        integrates accelerations then moves to the target over one period).

        Args:
            q_target: the planner's ``(D,)`` joint-position target for one period ahead, rad.
            acceleration: the planner's ``(D,)`` acceleration leading there, rad/s^2, or None.
            now_s: the time, seconds of the watchdog's clock.
            state: ``(3, D)`` (or ``(D,)``) the state planned from: seeds the guard's commanded
                state before the first command.
        """
        now = self._now(now_s)
        q = np.asarray(q_target, dtype=np.float64)
        with self._lock:
            self._last_command = now
            if self.mode is SafetyState.RUNNING:
                if q.shape != (NUM_JOINTS,) or not np.isfinite(q).all():
                    detail = f"planner target must be ({NUM_JOINTS},) finite rad (got {q.tolist()})"
                    self.fault(Fault.COMMAND_REJECTED, detail, now)
                else:
                    self._target_time = now + self.period_s
                    return self._pass(q, acceleration, now, state)
            if self._self_braking and self._brake is not None:
                return None, None  # the arm brakes (or holds) itself: no target ends that
            return self._own_target(now + self.period_s, state), None

    def _pass(
        self, q: np.ndarray, acceleration: np.ndarray | None, now: float, state: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        if self.guard.q is None and state is not None:
            planned = np.asarray(state, dtype=np.float64).reshape(-1, NUM_JOINTS)
            self.guard.reset(*planned[:3])
        sent, clipped = self.guard.limit(q)
        if clipped:
            self.commands_clipped += 1
            if not self._clipping:
                detail = f"planner target {q.round(4).tolist()} -> {sent.round(4).tolist()} rad"
                self._event(now, "command_clipped", detail)
        self._clipping = clipped
        return sent, (None if clipped or acceleration is None else np.asarray(acceleration))

    def _own_target(self, at_s: float, state: np.ndarray | None) -> np.ndarray:
        """The braking target at ``at_s``, where it stopped, or (before any stop) where the arm is."""
        if self._brake is not None:
            return self._brake.sample(at_s)[0]
        if self.guard.q is not None:
            return self.guard.q.copy()
        if state is not None:
            return np.asarray(state, dtype=np.float64).reshape(-1, NUM_JOINTS)[0].copy()
        raise RuntimeError("SafetyWatchdog: no target to hold yet (no command, no state given)")

    def filter(
        self, step: Any, now_s: float, elapsed_s: float | None = None
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The live loop's hook: ``(q_target, acceleration or None)`` to send for one MPC step.

        ``step`` is the loop's step (``step.command.position``, ``.acceleration``,
        ``step.state`` ``(3, D)``, ``step.compute_ms``); ``elapsed_s`` the time since its tick's
        scheduled start (default: the planner's time, ``step.compute_ms``). A late step is
        reported (:meth:`report_mpc_step`), then :meth:`guard_command` decides.
        """
        elapsed = float(step.compute_ms) / 1000.0 if elapsed_s is None else float(elapsed_s)
        self.report_mpc_step(elapsed, now_s)
        command = step.command
        return self.guard_command(command.position, command.acceleration, now_s, step.state)

    def tick(self, now_s: float | None = None) -> np.ndarray | None:
        """The watchdog's own clock: check staleness and planner silence; brake when the planner cannot.

        While braking with a silent planner it sends the stop's target one command period ahead
        to ``arm``, once per command period; returns that target (``(D,)`` rad) or None.
        """
        now = self._now(now_s)
        with self._lock:
            self._check_timeouts(now)
            if self.mode is SafetyState.RUNNING or self._brake is None:
                return None
            if self.mode is SafetyState.BRAKING and self._brake.done(now):
                q, _, _ = self._brake.sample(now)
                self.mode = SafetyState.HOLDING
                self._event(now, "holding", f"stopped at {q.round(4).tolist()} rad")
                self._maybe_resume(now)
            period = self.period_s
            if (
                self.mode is SafetyState.RUNNING
                or not self._planner_silent(now)
                or now - self._last_sent < period
            ):
                return None
            if self._self_braking or self._last_sent + period >= self._brake.t0 + self._brake.duration_s:
                return None  # the arm brakes itself, or the stop's last target went out: it holds it
            self._last_sent = now
            target = self._brake.sample(now + period)[0]
            if self.arm is not None:
                self.arm.command(target)
            return target

    def _check_timeouts(self, now: float) -> None:
        c = self.config
        stale = self._last_fresh is None or now - self._last_fresh > c.stale_after_s
        if stale and self._good:
            self._good = 0  # the resume count needs consecutive frames without a gap
        if self.mode is SafetyState.RUNNING and stale and not self._stale_reported:
            self._stale_reported = True
            since = "ever" if self._last_fresh is None else f"{(now - self._last_fresh) * 1e3:.1f} ms"
            self.fault(Fault.STALE, f"no fresh frame for {since} (limit {c.stale_after_s * 1e3:.0f} ms)", now)
        elif self.mode is SafetyState.RUNNING and self._planner_silent(now):
            silent_ms = (now - self._last_command) * 1e3 if self._last_command is not None else math.inf
            self.fault(Fault.PLANNER_SILENT, f"no planner command for {silent_ms:.1f} ms", now)

    def _planner_silent(self, now: float) -> bool:
        return self._last_command is None or now - self._last_command > self.config.planner_timeout_s

    # -- its own thread ---------------------------------------------------------------------
    def start(self) -> SafetyWatchdog:
        """Run :meth:`tick` at :attr:`SafetyConfig.tick_rate_hz` on a thread of its own (returns self)."""
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="safety-watchdog", daemon=True)
            self._thread.start()
        return self

    def _run(self) -> None:
        period = 1.0 / self.config.tick_rate_hz
        next_at = time.monotonic()
        while not self._stop.is_set():
            try:
                self.tick()
            except Exception as err:  # noqa: BLE001 - the watchdog must keep ticking whatever an arm raises
                logger.exception("safety watchdog tick failed")
                if not any(e.kind == Fault.ARM_ERROR.value for e in self.events[-8:]):
                    self.arm_failed(err)
            next_at += period
            self._stop.wait(max(0.0, next_at - time.monotonic()))

    def close(self) -> None:
        """Stop its thread (idempotent); the arm stays open (its owner closes it)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def __enter__(self) -> SafetyWatchdog:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
