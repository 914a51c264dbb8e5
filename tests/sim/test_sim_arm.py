"""The kinematic arm under concurrent commands (the MPC thread and the safety watchdog's thread)."""

from __future__ import annotations

import sys
import threading

import numpy as np

from manicast.robot.config import NUM_JOINTS, FrankaConfig
from manicast.sim.arm import KinematicArm

DT = 0.02
COMMANDS = 300  # per thread


def _hammer(arm: KinematicArm, acceleration: np.ndarray, start: threading.Barrier) -> None:
    start.wait()
    for _ in range(COMMANDS):
        arm.command(arm.q, acceleration)


def _run_interleaved(threads: list[threading.Thread]) -> None:
    """Start and join ``threads`` with a 1 us switch interval, so they interleave as finely as they can."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(old)


def test_two_threads_commanding_lose_no_step_and_match_one_thread() -> None:
    """Each of 2 x 300 concurrent commands integrates from the state the previous one left.

    Both threads command the same acceleration, so any order of the 600 commands ends in the
    state of 600 sequential ones; a command interleaved with another (read, then the other's
    write, then its own) would lose a step: the clock or the state would differ. A 1 us switch
    interval makes the interpreter switch threads inside every command.
    """
    robot = FrankaConfig()
    acceleration = np.linspace(-0.5, 0.5, NUM_JOINTS)
    arm, alone = KinematicArm(robot, DT), KinematicArm(robot, DT)
    start = threading.Barrier(2)
    _run_interleaved([threading.Thread(target=_hammer, args=(arm, acceleration, start)) for _ in range(2)])
    for _ in range(2 * COMMANDS):
        alone.command(alone.q, acceleration)
    state, expected = arm.state(), alone.state()
    assert state.time_s == expected.time_s
    assert round(state.time_s / DT) == 2 * COMMANDS
    np.testing.assert_array_equal(state.q, expected.q)
    np.testing.assert_array_equal(state.qd, expected.qd)


def test_a_state_read_during_commands_is_one_whole_state() -> None:
    """A reader thread's states, read while another thread commands, are each one of the sequence's states.

    The commanded accelerations are the same, so the ``n``-th state is known (a sequential arm);
    every state read carries the clock of ``n`` periods and exactly the ``n``-th positions and
    velocities: never the new positions with the old clock or velocities.
    """
    robot = FrankaConfig()
    acceleration = np.linspace(-0.5, 0.5, NUM_JOINTS)
    alone = KinematicArm(robot, DT)
    sequence = [alone.state()]
    for _ in range(COMMANDS):
        alone.command(alone.q, acceleration)
        sequence.append(alone.state())
    by_time = {s.time_s: s for s in sequence}
    arm = KinematicArm(robot, DT)
    start = threading.Barrier(2)
    reads = []

    def reader() -> None:
        start.wait()
        while arm.time_s < sequence[-1].time_s:
            reads.append(arm.state())

    writer = threading.Thread(target=_hammer, args=(arm, acceleration, start))
    _run_interleaved([threading.Thread(target=reader), writer])
    assert reads
    for state in reads:
        expected = by_time[state.time_s]
        np.testing.assert_array_equal(state.q, expected.q)
        np.testing.assert_array_equal(state.qd, expected.qd)
