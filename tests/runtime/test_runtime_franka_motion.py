"""The 1 kHz joint motion generator alone (pure numpy, no robot)."""

from __future__ import annotations

import numpy as np
import pytest

from manicast.robot.config import JointLimits
from manicast.runtime.franka_motion import STEP_S, JointMotionGenerator, MotionProfileConfig

LIMITS = JointLimits()
Q_MIN, Q_MAX = np.asarray(LIMITS.q_min), np.asarray(LIMITS.q_max)
Q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])


def _run(generator: JointMotionGenerator, steps: int, targets: dict[int, np.ndarray]) -> np.ndarray:
    """Commands ``(steps + 1, 7)`` rad (the start first); ``targets[k]`` is set before step ``k``."""
    out = [generator.q.copy()]
    for k in range(steps):
        if k in targets:
            generator.set_target(targets[k])
        out.append(generator.step())
    return np.array(out)


def _derivatives(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = np.diff(q, axis=0) / STEP_S
    a = np.diff(v, axis=0) / STEP_S
    return v, a, np.diff(a, axis=0) / STEP_S


def _random_targets(seed: int, every: int, until: int) -> dict[int, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {k: np.clip(Q0 + rng.uniform(-1.0, 1.0, 7), Q_MIN, Q_MAX) for k in range(0, until, every)}


@pytest.mark.parametrize("every", [20, 1, 137])
def test_limits_hold_for_jumping_targets(every):
    # A new random target (up to 1 rad away per joint) every `every` ms for 2 s, then held.
    config = MotionProfileConfig()
    q = _run(JointMotionGenerator(Q0, config), 3000, _random_targets(every, every, 2000))
    v, a, j = _derivatives(q)
    # The finite differences are what the robot checks; 1e-9 is float rounding of the differences.
    assert (np.abs(v) <= config.v_max * (1 + 1e-9)).all()
    assert (np.abs(a) <= config.a_max * (1 + 1e-9)).all()
    assert (np.abs(j) <= config.j_max * (1 + 1e-6)).all()
    assert ((q >= Q_MIN) & (q <= Q_MAX)).all() and np.isfinite(q).all()
    # Continuous when the target jumps: no step moves a joint more than v_max * dt.
    assert (np.abs(np.diff(q, axis=0)) <= config.v_max * STEP_S * (1 + 1e-9)).all()
    # It actually moves fast: the velocity limit is reached on some joint.
    assert np.abs(v).max() > 0.9 * config.v_max.min()


def test_reaches_a_held_target_without_overshoot():
    generator = JointMotionGenerator(Q0)
    target = Q0 + np.array([0.5, -0.3, 0.2, 0.4, 1.0, -0.5, 0.01])
    q = _run(generator, 3000, {0: target})
    assert np.abs(q[-1] - target).max() < 1e-9
    assert generator.at_rest(1e-9)
    # Overshoot (past the target, or backwards at the start), measured at most 6.4e-9 rad.
    direction = np.sign(target - Q0)
    assert ((q - target) * direction).max() < 1e-7 and ((q - Q0) * direction).min() > -1e-7
    # 1 rad on joint 5 at 2.63 rad/s, 5 rad/s^2, 500 rad/s^3: measured 1.08 s to within 1e-4 rad.
    settled = np.abs(q - target).max(axis=1) < 1e-4
    assert 0.5 < np.argmax(settled) * STEP_S < 1.5


def test_target_at_the_position_limit_is_reached_not_passed():
    target = Q0.copy()
    target[3] = Q_MAX[3]  # joint 4's upper limit, -0.1518 rad
    q = _run(JointMotionGenerator(Q0), 4000, {0: target})
    assert (q[:, 3] <= Q_MAX[3]).all() and abs(q[-1, 3] - Q_MAX[3]) < 1e-9


def test_brake_stops_within_limits_and_holds():
    config = MotionProfileConfig()
    generator = JointMotionGenerator(Q0, config)
    far = np.clip(Q0 + 1.5, Q_MIN, Q_MAX)
    q = list(_run(generator, 400, {0: far}))
    moving = np.abs(generator.qd)
    assert moving.max() > 0.5
    generator.brake()
    for _ in range(2000):
        q.append(generator.step())
    v, a, j = _derivatives(np.array(q))
    assert (np.abs(a) <= config.a_max * (1 + 1e-9)).all() and (np.abs(j) <= config.j_max * (1 + 1e-6)).all()
    stopped = np.flatnonzero(np.abs(v).max(axis=1) < 1e-6)
    # Decelerating at a_max, plus the jerk ramps (2 a / j) and the linear tail from 0.05 to
    # 1e-6 rad/s (~70 ms).
    braking_s = (moving / config.a_max + 2 * config.a_max / config.j_max).max()
    assert stopped.size and (stopped[stopped > 400][0] - 400) * STEP_S < braking_s + 0.1
    assert generator.at_rest() and generator.braking and np.array_equal(generator.target, generator.q)
    assert np.abs(np.array(q[-1]) - np.array(q[-500])).max() < 1e-12  # holds where it stopped


def _robot_commands(generator: JointMotionGenerator, cycles: int, gaps: list[int], seed: int) -> np.ndarray:
    """The commands ``(cycles, 7)`` a robot applies when only every ``gap``-th cycle is answered.

    The robot keeps the last command's backward differences ``v``, ``a`` (franka-sim's
    differentiator); a cycle without a command is extrapolated (``v += a dt; q += v dt``), a
    command is differenced against the last applied one.
    """
    rng = np.random.default_rng(seed)
    targets = _random_targets(seed, 1, 20)
    q, v, a = generator.q.copy(), np.zeros(7), np.zeros(7)
    applied = [q]
    event = 0
    while len(applied) < cycles:
        gap = int(rng.choice(gaps))
        for _ in range(gap - 1):
            v = v + a * STEP_S
            q = q + v * STEP_S
            applied.append(q)
        if event % 20 == 0 and event // 20 < 20:
            generator.set_target(targets[event // 20])
        command = generator.step(gap * STEP_S)
        v_new = (command - q) / STEP_S
        q, v, a = command, v_new, (v_new - v) / STEP_S
        applied.append(q)
        event += 1
    return np.array(applied)


@pytest.mark.parametrize("gaps", [[1, 2], [1, 1, 1, 2, 3], [1, 1, 1, 1, 5], [1] * 9 + [10]])
def test_missed_cycles_keep_the_robots_commands_within_the_fr3_limits(gaps):
    # Cycles the loop misses (a loaded machine) are extrapolated by the robot; the generator
    # extrapolates the same way and goes on from there, so what the robot applies stays
    # continuous. Holding the acceleration through a gap can pass the profile's velocity a little
    # (measured 4.6 % with 10-cycle gaps), never the FR3's. (Gaps in every answer compound: the
    # robot re-derives its velocity and acceleration from positions, so a rounding difference
    # grows by ~k^2 / 2 per gap; a loop that misses most cycles needs a realtime kernel.)
    q = _robot_commands(JointMotionGenerator(Q0), 2500, gaps, seed=len(gaps))
    v, a, j = _derivatives(q)
    assert np.isfinite(q).all()
    assert (np.abs(v) <= np.asarray(LIMITS.v_max)).all()
    assert (np.abs(a) <= np.asarray(LIMITS.a_max)).all()
    assert (np.abs(j) <= np.asarray(LIMITS.j_max)).all()
    assert np.abs(v).max() > 0.5  # it moved


def test_without_a_report_it_extrapolates_as_the_robot_does():
    one, late = JointMotionGenerator(Q0), JointMotionGenerator(Q0)
    for g in (one, late):
        g.set_target(Q0 + 0.3)
        for _ in range(50):
            g.step()
    late.step(3 * STEP_S)  # two cycles missed: acceleration held through them, then one step
    for _ in range(2):  # the robot's extrapolation, on the other copy
        one.qd = one.qd + one.qdd * STEP_S
        one.q = one.q + one.qd * STEP_S
    held = one.q + (one.qd + one.qdd * STEP_S) * STEP_S  # a third cycle with the acceleration held
    # The command differs from that by one cycle of jerk at most.
    assert np.abs(late.q - held).max() <= MotionProfileConfig().j_max.max() * STEP_S**3 * (1 + 1e-6)


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros(6), "shape"),
        (np.full(7, np.nan), "finite"),
        (np.where(np.arange(7) == 3, 0.5, Q0), r"\[3\]"),
    ],
)
def test_bad_targets_are_refused(bad, match):
    generator = JointMotionGenerator(Q0)
    with pytest.raises(ValueError, match=match):
        generator.set_target(bad)
    np.testing.assert_array_equal(generator.target, Q0)


def test_profile_config_is_checked():
    with pytest.raises(ValueError, match="jerk_fraction"):
        MotionProfileConfig(jerk_fraction=0.0)
    with pytest.raises(ValueError, match="bandwidth_rad_s"):
        MotionProfileConfig(bandwidth_rad_s=1000.0)
    assert MotionProfileConfig().j_max.tolist() == [500.0] * 7
