"""The motion generator through late, lost and rewound cycles of a modelled robot (pure numpy).

:class:`_RobotSide` models what the robot does with the command stream, per 1 ms cycle, in the two
ways that matter (docs/live.md, "The arm"): the FR3 drops a command that arrives after its cycle
and extrapolates the cycle from the command before (acceleration held, ``v += a dt; q += v dt``);
franka-sim 1.1.7 extrapolates it too but applies the late command when it comes, rewinding the
extrapolated cycles (``MotionLimitChecker.rewind_extrapolation``), and differences the next command
over all the cycles since the one it applied (``cycles_since_applied``). Both publish the
applied command and its backward differences in the next state (``q_d``, ``dq_d``, ``ddq_d``,
float32 on the wire). The client is :class:`JointMotionGenerator` answering the newest state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from manicast.robot.config import JointLimits
from manicast.runtime.franka_motion import STEP_S, JointMotionGenerator, MotionProfileConfig

LIMITS = JointLimits()
Q_MIN, Q_MAX = np.asarray(LIMITS.q_min), np.asarray(LIMITS.q_max)
Q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
F32 = np.float32


@dataclass
class _RobotSide:
    """The robot's applied command history ``(q, v, a)`` and what it differences each command to."""

    q: np.ndarray
    rewind: bool  # True: franka-sim (applies late commands, rewinding); False: the FR3 (drops them)
    v: np.ndarray = field(default_factory=lambda: np.zeros(7))
    a: np.ndarray = field(default_factory=lambda: np.zeros(7))
    applied: int = 0  # the state id the history sits at
    published: int = 0
    answered: bool = True
    snapshot: tuple | None = None
    gap: list[int] | None = None
    jerks: list[np.ndarray] = field(default_factory=list)
    accelerations: list[np.ndarray] = field(default_factory=list)

    def publish(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """Close the open cycle (extrapolating it when unanswered) and publish the next state."""
        if self.published > 0 and not self.answered:
            if self.gap is None:
                self.snapshot = (self.q, self.v, self.a, self.applied)
                self.gap = [self.published, self.published]
            self.gap[1] = self.published
            self.v = self.v + self.a * STEP_S
            self.q = self.q + self.v * STEP_S
            self.applied = min(self.applied + 1, self.published)
        self.published += 1
        self.answered = False
        as_f32 = [x.astype(F32).astype(np.float64) for x in (self.q, self.v, self.a)]
        return self.published, *as_f32

    def receive(self, message_id: int, q_c: np.ndarray) -> None:
        """A command answering state ``message_id`` arrives in the current cycle."""
        fresh = message_id == self.published
        late_in_gap = self.gap is not None and self.gap[0] <= message_id <= self.gap[1]
        if not fresh and not (self.rewind and late_in_gap):
            return  # dropped (the FR3), or franka-sim applies it without recording it
        if fresh:
            self.answered = True
        else:
            self.q, self.v, self.a, self.applied = self.snapshot
        step = max(1, min(message_id - self.applied, self.published - self.applied)) * STEP_S
        v = (q_c - self.q) / step
        a = (v - self.v) / step
        self.jerks.append((a - self.a) / step)
        self.accelerations.append(a)
        self.q, self.v, self.a, self.applied = q_c.copy(), v, a, message_id
        if fresh:
            self.gap = self.snapshot = None
        else:
            self.snapshot = (self.q, self.v, self.a, self.applied)
            self.gap[0] = message_id + 1
            if self.gap[0] > self.gap[1]:
                self.gap = self.snapshot = None


def _drive(robot: _RobotSide, schedule, cycles: int, resync: bool, seed: int = 0) -> JointMotionGenerator:
    """The client loop: read the newest state, step, answer; ``schedule(k)`` says how it is late.

    ``schedule(k) -> (late, skip)`` for the ``k``-th answer: it arrives ``late`` cycles after its
    state (0: in its cycle), and the client then misses ``skip`` more states before reading.
    A new random target every 20 ms, up to 1 rad away per joint.
    """
    rng = np.random.default_rng(seed)
    generator = JointMotionGenerator(robot.q.copy())
    pending: list[tuple[int, int, np.ndarray]] = []
    last_id, next_read, answers = 0, 1, 0
    for cycle in range(1, cycles):
        state_id, q_d, dq_d, ddq_d = robot.publish()
        for _, mid, q_c in [p for p in pending if p[0] == cycle]:
            robot.receive(mid, q_c)
        pending = [p for p in pending if p[0] != cycle]
        if cycle < next_read:
            continue
        if cycle % 20 == 1:
            generator.set_target(np.clip(Q0 + rng.uniform(-1.0, 1.0, 7), Q_MIN, Q_MAX))
        elapsed = STEP_S * (state_id - last_id if last_id else 1)
        q_c = generator.step(elapsed, (q_d, dq_d, ddq_d) if resync else None)
        last_id = state_id
        late, skip = schedule(answers)
        answers += 1
        if late == 0:
            robot.receive(state_id, q_c)
        else:
            pending.append((cycle + late, state_id, q_c))
        next_read = cycle + max(late, 1) + skip
    return generator


def _late(k: int) -> tuple[int, int]:
    # Every 37th answer 1-4 cycles late: the loop stalled between its read and its write.
    return (1 + (k // 37) % 4, 0) if k % 37 == 36 else (0, 0)


def _gaps(k: int) -> tuple[int, int]:
    # Every 41st read 1-9 states late: the loop stalled before its read (answers in time).
    return (0, 1 + (k // 41) % 9) if k % 41 == 40 else (0, 0)


def _always_late(k: int) -> tuple[int, int]:
    # For 100 answers in every 300, each answer a cycle late (measured against franka-sim when its
    # receive thread fell behind: every cycle lost for 5 states in a row, 6 ms apart).
    return (1, 0) if k > 50 and k % 300 < 100 else (0, 0)


def _mixed(k: int) -> tuple[int, int]:
    # Late answers, skipped states and runs of both, from a fixed pseudo-random pattern.
    rng = np.random.default_rng(k)
    u = rng.uniform()
    if u < 0.04:
        return int(rng.integers(1, 5)), 0
    if u < 0.07:
        return 0, int(rng.integers(1, 8))
    if u < 0.08:
        return int(rng.integers(1, 3)), int(rng.integers(1, 4))
    return 0, 0


def _mixed_after_on_time(k: int) -> tuple[int, int]:
    # _mixed, but late only after an answer that came in time with no state skipped (see
    # test_franka_sim_rewinds_cycles_no_command_answered for the other case).
    return (0, _mixed(k)[1]) if k > 0 and _mixed(k - 1) != (0, 0) else _mixed(k)


@pytest.mark.parametrize(
    ("rewind", "schedule"),
    [
        (False, _late),
        (False, _gaps),
        (False, _always_late),
        (False, _mixed),
        (True, _late),
        (True, _gaps),
        (True, _always_late),
        (True, _mixed_after_on_time),
    ],
    ids=[
        "fr3-late",
        "fr3-gaps",
        "fr3-always-late",
        "fr3-mixed",
        "franka-sim-late",
        "franka-sim-gaps",
        "franka-sim-always-late",
        "franka-sim-mixed",
    ],
)
def test_the_robot_differences_stay_within_the_limits(rewind, schedule):
    robot = _RobotSide(Q0.copy(), rewind=rewind)
    generator = _drive(robot, schedule, 6000, resync=True)
    config = MotionProfileConfig()
    jerk = np.abs(np.array(robot.jerks))
    acceleration = np.abs(np.array(robot.accelerations))
    assert len(robot.jerks) > 4000
    # FR3: 10 rad/s^2, 5,000 rad/s^3. The generator's own 5 rad/s^2 and 500 rad/s^3, plus what a
    # late command costs: the robot differences the next command against a history other than
    # the one its last state reported (franka-sim: over several cycles). Measured at most
    # 5.4 rad/s^2 and 2,024 rad/s^3 in these schedules.
    assert acceleration.max() <= 1.2 * config.a_max.max(), acceleration.max()
    assert jerk.max() <= 0.5 * np.asarray(LIMITS.j_max).min(), jerk.max()
    assert (generator.resynced > 0) == (schedule is not _gaps)
    # Only franka-sim applies late commands, and the generator found that out only where answers
    # came late twice in a row.
    assert generator.applies_late == (rewind and schedule is _always_late)


@pytest.mark.parametrize("rewind", [True, False], ids=["franka-sim", "fr3"])
def test_without_the_resync_late_answers_trip_the_jerk_limit(rewind):
    # The evidence for the fix: the generator's own history alone goes wrong after late answers
    # (measured 9,375 rad/s^3 in the franka-sim model, 11,805 in the FR3 model).
    robot = _RobotSide(Q0.copy(), rewind=rewind)
    _drive(robot, _late, 6000, resync=False)
    assert np.abs(np.array(robot.jerks)).max() > np.asarray(LIMITS.j_max).min()


@pytest.mark.parametrize("rewind", [True, False], ids=["franka-sim", "fr3"])
def test_franka_sim_rewinds_cycles_no_command_answered(rewind):
    # The client misses 3 states (no command for them), then answers the 4th a cycle late. The
    # FR3 drops the late command and has extrapolated all four cycles: the generator continues
    # from its report. franka-sim applies it, rewinding all four extrapolated cycles (its snapshot
    # is the run's start), and differences it over the 4 cycles; its next state reports that,
    # but the command after the late one was written before, from the extrapolation it
    # reported then. With the accelerations of a 20 ms target stream that is a jerk past the
    # FR3's 5,000 rad/s^3; no client can tell the two robots apart when it writes that command.
    def schedule(k: int) -> tuple[int, int]:
        return {100: (0, 3), 101: (1, 0)}.get(k % 200, (0, 0))

    robot = _RobotSide(Q0.copy(), rewind=rewind)
    _drive(robot, schedule, 6000, resync=True)
    worst = np.abs(np.array(robot.jerks)).max()
    if rewind:
        assert worst > np.asarray(LIMITS.j_max).min(), worst
    else:
        assert worst <= 0.4 * np.asarray(LIMITS.j_max).min(), worst


def test_on_time_answers_need_no_resync():
    # Answered every cycle, or with states skipped but answers in time: the robot applied exactly
    # what the generator predicted (float32 rounding aside), so nothing is taken from it.
    for schedule in (lambda k: (0, 0), _gaps):
        robot = _RobotSide(Q0.copy(), rewind=True)
        generator = _drive(robot, schedule, 3000, resync=True)
        assert generator.resynced == 0
        assert np.abs(np.array(robot.jerks)).max() <= MotionProfileConfig().j_max.max() * (1 + 1e-3)


def test_resync_takes_only_the_values_that_disagree():
    generator = JointMotionGenerator(Q0)
    generator.set_target(Q0 + 0.5)
    for _ in range(50):
        generator.step()
    q, qd, qdd = generator.q.copy(), generator.qd.copy(), generator.qdd.copy()
    # float32 rounding of every value is not a disagreement.
    rounded = [x.astype(F32).astype(np.float64) for x in (q, qd, qdd)]
    assert generator.resync(*rounded) == 0
    assert (generator.q == q).all() and (generator.qd == qd).all()
    moved = rounded[2].copy()
    moved[3] += 0.25
    assert generator.resync(rounded[0], rounded[1], moved) == 1
    assert generator.qdd[3] == moved[3] and (np.delete(generator.qdd, 3) == np.delete(qdd, 3)).all()
    # A position that differs while both derivatives agree is franka-sim's q_d published one
    # command late (measured: q_d the command before, dq_d and ddq_d the newest): kept.
    generator.step()
    assert generator.resync(q, generator.qd, generator.qdd) == 0
    assert (generator.q != q).all()
    # A different velocity on a joint: that joint's velocity and position are the robot's.
    stepped = generator.q.copy()
    other = generator.qd.copy()
    other[1] += 0.01
    assert generator.resync(q, other, generator.qdd) == 2
    assert generator.q[1] == q[1] and generator.qd[1] == other[1]
    assert (np.delete(generator.q, 1) == np.delete(stepped, 1)).all()
    with pytest.raises(ValueError, match="robot's qd must be"):
        generator.resync(q, np.full(7, np.nan), qdd)
