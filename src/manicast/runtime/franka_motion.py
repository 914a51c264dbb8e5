"""A 1 kHz joint motion generator: toward the newest target within velocity, acceleration and jerk limits.

libfranka's external joint-position control needs one joint-position command every 1 ms, and the
robot rejects a command stream whose velocity, acceleration or jerk (its finite differences) leaves
the FR3 limits. A 50 Hz MPC sets a new target every 20 ms, often while the arm is still moving to
the previous one. :class:`JointMotionGenerator` turns that target stream into a command stream that
is continuous in position, velocity and acceleration whatever the targets do: each 1 ms step picks a
jerk within ``+-j_max`` that drives the velocity toward the fastest one from which the arm can still
stop at the target (decelerating at half of ``a_max``, the other half absorbing the jerk-limited
ramp-in), never faster than ``v_max``, and integrates it the way the robot integrates its own
extrapolation (``a += j dt; v += a dt; q += v dt``), so the commands' backward finite differences
are exactly the generator's velocity, acceleration and jerk.

Pure numpy, no robot: the arm's child process (:mod:`manicast.runtime.franka_arm`) steps it after
every robot state it reads, and its tests run it alone.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from manicast.robot.config import NUM_JOINTS, JointLimits

#: The generator's step (s): libfranka's control period.
STEP_S = 0.001
#: Per command, how much of a past gap (cycles without a command, minus one) the generator keeps
#: counting on: after a 10-cycle gap it stays slower for a few hundred commands.
GAP_DECAY = 0.99
#: How far the robot's reported commanded state (float32 on the wire) may be from the generator's
#: own before :meth:`JointMotionGenerator.resync` takes the robot's: this many float32 units in
#: the last place of the generator's value, plus an absolute floor per quantity (q rad, qd rad/s,
#: qdd rad/s^2) for the float64 rounding of the robot's own backward differences near zero.
RESYNC_ULPS = 4.0
RESYNC_FLOOR = (1e-12, 1e-9, 1e-6)
#: How many of its last commands the generator keeps to find which one the robot's reported
#: position continues (:meth:`JointMotionGenerator._cycles_behind`), and how many extrapolated
#: cycles after each it tries.
SENT_KEPT = 8
MAX_BEHIND = 20


def _agrees(ours: np.ndarray, reported: np.ndarray, floor: float) -> np.ndarray:
    """Per value: whether ``reported`` (float32 on the wire) is ``ours`` up to float32 rounding."""
    ulp = np.spacing(np.abs(ours).astype(np.float32)).astype(np.float64)
    return np.asarray(np.abs(reported - ours) <= RESYNC_ULPS * ulp + floor)


@dataclass(frozen=True)
class MotionProfileConfig:
    """Limits of the generated motion, as fractions of the FR3 datasheet's (``limits``).

    Attributes:
        limits: the FR3 joint limits (rad, rad/s, rad/s^2, rad/s^3).
        velocity_fraction: of ``limits.v_max`` (default 0.5: at most 1.31 rad/s on joints 1-4).
        acceleration_fraction: of ``limits.a_max`` (default 0.5: 5 rad/s^2).
        jerk_fraction: of ``limits.j_max`` (default 0.1: 500 rad/s^3; 0.03 with the default
            bandwidth left the arm oscillating at 0.1-0.3 rad/s around a held target against
            franka-sim).
        bandwidth_rad_s: how fast the motion closes on a nearby target (rad/s; the triple pole of
            the linear region: a small step settles in about 6 / bandwidth s, a target moving at
            ``v`` rad/s is followed ``3 v / bandwidth`` rad behind).
    """

    limits: JointLimits = field(default_factory=JointLimits)
    velocity_fraction: float = 0.5
    acceleration_fraction: float = 0.5
    jerk_fraction: float = 0.1
    bandwidth_rad_s: float = 100.0

    def __post_init__(self) -> None:
        for name in ("velocity_fraction", "acceleration_fraction", "jerk_fraction"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 < value <= 1):
                raise ValueError(f"MotionProfileConfig.{name} must be in (0, 1] (got {value!r})")
        if not (math.isfinite(self.bandwidth_rad_s) and 0 < self.bandwidth_rad_s <= 0.2 / STEP_S):
            raise ValueError(
                f"MotionProfileConfig.bandwidth_rad_s must be in (0, {0.2 / STEP_S:.0f}] rad/s "
                f"(got {self.bandwidth_rad_s!r})"
            )

    @property
    def v_max(self) -> np.ndarray:
        """Per-joint velocity limit ``(7,)`` rad/s."""
        return self.velocity_fraction * np.asarray(self.limits.v_max, dtype=np.float64)

    @property
    def a_max(self) -> np.ndarray:
        """Per-joint acceleration limit ``(7,)`` rad/s^2."""
        return self.acceleration_fraction * np.asarray(self.limits.a_max, dtype=np.float64)

    @property
    def j_max(self) -> np.ndarray:
        """Per-joint jerk limit ``(7,)`` rad/s^3."""
        return self.jerk_fraction * np.asarray(self.limits.j_max, dtype=np.float64)

    @property
    def motion_limits(self) -> JointLimits:
        """The generated motion's limits as :class:`JointLimits` (the positions' and these fractions)."""
        return replace(
            self.limits,
            v_max=tuple(self.v_max.tolist()),
            a_max=tuple(self.a_max.tolist()),
            j_max=tuple(self.j_max.tolist()),
        )


class JointMotionGenerator:
    """Joint positions ``(7,)`` rad every 1 ms toward the newest target (see the module docstring).

    Args:
        q0: the arm's measured joint positions ``(7,)`` rad when control starts (at rest).
        config: the motion's limits.

    Attributes:
        q: the newest command ``(7,)`` rad; ``qd`` rad/s and ``qdd`` rad/s^2 its backward finite
            differences (1 ms), the commanded velocity and acceleration the robot checks.
        target: the position ``(7,)`` rad the motion is heading to.
    """

    def __init__(self, q0: np.ndarray, config: MotionProfileConfig | None = None) -> None:
        self.config = config or MotionProfileConfig()
        # The velocity ceiling of _one_step is met to within ~4e-5 of v (the discrete ramp-out
        # lags the continuous one): aim 0.1 % under the limit so the limit itself holds.
        self._v = (1.0 - 1e-3) * self.config.v_max
        self._a = self.config.a_max
        self._j = self.config.j_max
        self._q_min = np.asarray(self.config.limits.q_min, dtype=np.float64)
        self._q_max = np.asarray(self.config.limits.q_max, dtype=np.float64)
        q = self._checked("q0", q0)
        self.q = q.copy()
        self.qd = np.zeros(NUM_JOINTS)
        self.qdd = np.zeros(NUM_JOINTS)
        self.target = q.copy()
        self._braking = False
        self._omega = self.config.bandwidth_rad_s
        # Recent cycles per command (1: every cycle answered); see step().
        self._gap = 1.0
        #: Joint values (q, qd or qdd of one joint) taken from the robot by :meth:`resync` so far.
        self.resynced = 0
        # The robot cycle (its state's time in ms since control started) being answered, and the
        # last commands sent as (cycle, q, qd, qdd): see _cycles_behind.
        self._cycle = 0
        self._sent: deque[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = deque(maxlen=SENT_KEPT)
        # Cycles of sent commands that the next state showed not applied (see _follow).
        self._missed: set[int] = set()
        #: Whether the robot was seen applying a command after its cycle (franka-sim does, the
        #: FR3 drops it): a state built on a command that the state before showed not applied.
        self.applies_late = False

    def _checked(self, name: str, q: np.ndarray) -> np.ndarray:
        value = np.asarray(q, dtype=np.float64)
        if value.shape != (NUM_JOINTS,):
            raise ValueError(
                f"JointMotionGenerator: {name} must be ({NUM_JOINTS},) rad (got shape {value.shape})"
            )
        if not np.isfinite(value).all():
            raise ValueError(f"JointMotionGenerator: {name} must be finite (got {value.tolist()})")
        outside = np.flatnonzero((value < self._q_min) | (value > self._q_max))
        if outside.size:
            j = int(outside[0])
            raise ValueError(
                f"JointMotionGenerator: {name}[{j}] = {value[j]:.4f} rad is outside the limits "
                f"[{self._q_min[j]}, {self._q_max[j]}]"
            )
        return value

    def set_target(self, q_target: np.ndarray) -> None:
        """Head for ``q_target`` ``(7,)`` rad from the current motion (ends a :meth:`brake`).

        Raises:
            ValueError: for a wrong shape, a non-finite value or a target outside the position limits.
        """
        self.target = self._checked("q_target", q_target).copy()
        self._braking = False

    def brake(self) -> None:
        """Decelerate to a stop within the limits and hold where the arm stops (until the next target)."""
        self._braking = True

    @property
    def braking(self) -> bool:
        """Whether the generator is stopping (after :meth:`brake`, until the next target)."""
        return self._braking

    def at_rest(self, tolerance: float = 1e-6) -> bool:
        """Whether the commanded velocity and acceleration are (within ``tolerance``) zero."""
        return bool(np.abs(self.qd).max() <= tolerance and np.abs(self.qdd).max() <= tolerance)

    def _desired_velocity(self, kp: float) -> np.ndarray:
        if self._braking:
            return np.zeros(NUM_JOINTS)
        error = self.target - self.q
        # Far from the target: the speed from which the arm still stops within |error| at half the
        # deceleration limit (the other half absorbs the jerk-limited ramp-in); near it: kp * error.
        speed = np.minimum(np.sqrt(self._a * np.abs(error)), kp * np.abs(error))
        return np.sign(error) * np.minimum(self._v, speed)

    def _one_step(self) -> None:
        v, a = self.qd, self.qdd
        # Near the target the three nested loops (position -> velocity -> acceleration -> jerk) are
        # linear with all three poles at -omega (s^3 + 3 w s^2 + 3 w^2 s + w^3). When commands go
        # out only every `gap` cycles the acceleration is held in between (_extrapolate): the loops
        # slow down by that factor, and so does the jerk the velocity ceiling counts on.
        omega, j_eff = self._omega / self._gap, self._j / self._gap
        wanted = omega * (self._desired_velocity(omega / 3.0) - v)
        # Leave room to ramp the acceleration out before the velocity limit: a^2 / (2j) <= v_max -+ v.
        upper = np.sqrt(2.0 * j_eff * np.maximum(self._v - v, 0.0))
        lower = -np.sqrt(2.0 * j_eff * np.maximum(self._v + v, 0.0))
        wanted = np.clip(wanted, np.maximum(lower, -self._a), np.minimum(upper, self._a))
        jerk = np.clip(3.0 * omega * (wanted - a), -self._j, self._j)
        # The robot's own integrator (see _extrapolate), with this cycle's jerk: the commands'
        # finite differences are exactly (qd, qdd, jerk), the quantities the robot limits.
        self.qdd = a + jerk * STEP_S
        self.qd = v + self.qdd * STEP_S
        # The clip only guards against rounding (the motion stops at a target within the limits).
        self.q = np.clip(self.q + self.qd * STEP_S, self._q_min, self._q_max)
        if self._braking and self.at_rest(1e-6):
            self.qd = np.zeros(NUM_JOINTS)
            self.qdd = np.zeros(NUM_JOINTS)
            self.target = self.q.copy()

    def _extrapolate(self, cycles: int) -> None:
        """The robot's extrapolation of ``cycles`` cycles without a command: acceleration held.

        libfranka's documented rule ("the robot takes the previous waypoints and performs a linear
        extrapolation (keep acceleration constant and integrate)"), in the order franka-sim
        integrates it: ``v += a dt`` then ``q += v dt``, with ``v`` and ``a`` the last command's
        backward differences, which are exactly ``qd`` and ``qdd`` here.
        """
        for _ in range(cycles):
            self.qd = self.qd + self.qdd * STEP_S
            self.q = self.q + self.qd * STEP_S

    def resync(self, q_d: np.ndarray, dq_d: np.ndarray, ddq_d: np.ndarray) -> int:
        """Take the robot's commanded state where it disagrees with the generator's (returns how many values).

        ``q_d`` rad, ``dq_d`` rad/s, ``ddq_d`` rad/s^2, ``(7,)`` each: what a robot state reports as
        the last command it applied (or extrapolated) and its backward differences, "always sent
        back ... even in case of packet losses" (libfranka), float32 on the wire. Per joint, a
        velocity or acceleration that differs from the generator's by more than float32 rounding
        (:data:`RESYNC_ULPS`, :data:`RESYNC_FLOOR`) is replaced by the robot's, and so is the
        position of such a joint. The other values keep the generator's float64 value: the robot
        differences the float64 commands it received, so rounding them to the wire's float32 would
        put a jerk of up to ``6e-8 rad / dt^3``, 60 rad/s^3, into the next command; and a position
        that differs while both derivatives agree is not a different history (one would change
        the derivatives too) but franka-sim publishing ``q_d`` one command late (docs/live.md).
        The next step then continues from what the robot will difference it against.
        """
        values = []
        for name, reported in (("q", q_d), ("qd", dq_d), ("qdd", ddq_d)):
            value = np.asarray(reported, dtype=np.float64)
            if value.shape != (NUM_JOINTS,) or not np.isfinite(value).all():
                raise ValueError(
                    f"JointMotionGenerator.resync: the robot's {name} must be ({NUM_JOINTS},) and finite "
                    f"(got {value.tolist()})"
                )
            values.append(value)
        q_off, qd_off, qdd_off = (
            ~_agrees(ours, value, floor)
            for ours, value, floor in zip((self.q, self.qd, self.qdd), values, RESYNC_FLOOR, strict=True)
        )
        q_off &= qd_off | qdd_off
        for name, off, value in zip(("q", "qd", "qdd"), (q_off, qd_off, qdd_off), values, strict=True):
            if off.any():
                setattr(self, name, np.where(off, value, getattr(self, name)))
        changed = int(q_off.sum() + qd_off.sum() + qdd_off.sum())
        self.resynced += changed
        return changed

    def step(
        self,
        elapsed_s: float = STEP_S,
        reported: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Advance by ``elapsed_s`` (whole 1 ms cycles, at least one) and return the command ``(7,)`` rad.

        A robot state that comes ``k > 1`` cycles after the previous one means the robot got no
        command for ``k - 1`` cycles and extrapolated them with the acceleration held
        (:meth:`_extrapolate`); the generator does the same. Then, with ``reported`` (the state's
        ``(q_d, dq_d, ddq_d)``), it takes the robot's commanded state where the robot did
        something else (:meth:`resync`): a command that arrived after its cycle is dropped by the
        robot, which extrapolated that cycle from the command before (franka-sim instead applies
        it late and differences the next command over several cycles), and the next command is
        differenced against that, not against the generator's own history. Then it takes one step
        of its own, so it continues from where the robot is. Resuming from its own trajectory
        instead would step the position by about ``j (k dt)^3 / 6``, a jerk of ``j k^3 / 6``
        (6,250 rad/s^3 measured against franka-sim). Its gains slow down by the recent gap, so the
        loop stays stable when only every ``k``-th cycle is answered.
        """
        cycles = max(1, int(round(elapsed_s / STEP_S)))
        self._cycle += cycles
        if cycles > 1:
            self._extrapolate(cycles - 1)
        if reported is not None:
            self._follow(reported)
        self._gap = max(float(cycles), 1.0 + GAP_DECAY * (self._gap - 1.0))
        self._one_step()
        self._sent.append((self._cycle, self.q.copy(), self.qd.copy(), self.qdd.copy()))
        self._missed = {cycle for cycle in self._missed if cycle >= self._sent[0][0]}
        return self.q.copy()

    def _follow(self, reported: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        """Continue from the robot's reported commanded state when it is not the predicted one.

        Both derivatives as predicted: nothing to do (a differing ``q_d`` alone is franka-sim's
        late ``q_d``, :meth:`resync`). Otherwise, where the position differs too, the previous
        command was not applied: the FR3 has dropped it and extrapolated that cycle, and its
        reported state is the history the next command is differenced against, so the generator
        takes it (:meth:`resync`). franka-sim applies a late command when it comes (rewinding the
        cycle it extrapolated) before the next one: once it has been seen doing that
        (:attr:`applies_late`), the generator keeps its own history in that case. After such a
        rewind the reported history can also sit cycles before the previous one, and the next
        command is differenced over all the cycles since (``cycles_since_applied``): the generator
        extrapolates from the reported state the cycles it is behind (:meth:`_cycles_behind`; 0
        on the FR3). Where only the derivatives differ (franka-sim differenced a command over
        several cycles) it takes them.
        """
        q_d, dq_d, ddq_d = (np.asarray(x, dtype=np.float64) for x in reported)
        if q_d.shape != self.q.shape or dq_d.shape != self.q.shape or ddq_d.shape != self.q.shape:
            self.resync(q_d, dq_d, ddq_d)  # raises, naming the field
        if _agrees(self.qd, dq_d, RESYNC_FLOOR[1]).all() and _agrees(self.qdd, ddq_d, RESYNC_FLOOR[2]).all():
            return
        behind = 0
        if not _agrees(self.q, q_d, RESYNC_FLOOR[0]).all() and self._sent:
            behind, base = self._cycles_behind(q_d, dq_d)
            last = self._sent[-1][0]
            if base is not None and base != last:
                # Built on an older command: the last one was not applied (yet).
                self.applies_late = self.applies_late or base in self._missed
                self._missed.add(last)
                if self.applies_late:
                    return  # it is in flight, and this robot applies it before the next
        if self.resync(q_d, dq_d, ddq_d) and behind:
            self._extrapolate(behind)

    def _cycles_behind(self, q_d: np.ndarray, dq_d: np.ndarray) -> tuple[int, int | None]:
        """How many cycles before the previous one the robot's reported position ``q_d`` is, and its base.

        The base is one of the last commands sent (the cycle it answered is returned) that the
        robot's history continues by one cycle (``q_d - dq_d dt`` is that command: the robot's
        velocity is its one-cycle backward difference, whatever the robot's derivatives of that
        command were), else by ``j`` cycles extrapolated with the generator's derivatives (the
        robot's rule): the newest command and the most cycles that explain ``q_d`` win (the FR3's
        case: nothing behind). ``(0, None)`` when none explains it; no base when several do.
        """
        before = q_d - dq_d * STEP_S
        matches = [
            cycle
            for cycle, q, _, _ in reversed(self._sent)
            if 0 <= self._cycle - 2 - cycle <= MAX_BEHIND and _agrees(q, before, RESYNC_FLOOR[0]).all()
        ]
        if matches:
            # Several commands within rounding of each other (the arm all but still): the newest
            # says how far behind, none says which command the robot applied.
            return self._cycle - 2 - matches[0], matches[0] if len(matches) == 1 else None
        for cycle, q, qd, qdd in reversed(self._sent):
            span = self._cycle - 1 - cycle
            if span < 0 or span > MAX_BEHIND:
                continue
            positions = [q]
            v = qd
            for _ in range(span):
                v = v + qdd * STEP_S
                positions.append(positions[-1] + v * STEP_S)
            for j in range(span, -1, -1):
                if _agrees(positions[j], q_d, RESYNC_FLOOR[0]).all():
                    return span - j, cycle
        return 0, None
