"""The control-loop seam: ControlLoop, the kinematic arm as an Arm, the playback as a HumanSource."""

from __future__ import annotations

import numpy as np
import pytest

from manicast.config_overrides import apply_values
from manicast.data.synth.generate import generate_episode, participants
from manicast.forecast.baselines import ConstantVelocity
from manicast.planner.mpc import ArmMPC
from manicast.runtime.interfaces import Arm, ArmState, HumanSource
from manicast.sim.arm import KinematicArm
from manicast.sim.forecasts import forecast_track
from manicast.sim.loop import ControlLoop, HandedForecast
from manicast.sim.playback import Playback, PlaybackSource
from manicast.sim.rollout import ClosedLoopConfig, mpc_config, robot_config
from manicast.tasks.registry import make_task


@pytest.fixture(scope="module")
def stirring():
    episode = generate_episode("reactive_stirring", 0, participants(0), 0, quick=True).episode
    task, roles = make_task("stirring", episode)
    return episode, task, roles


def test_kinematic_arm_and_playback_satisfy_the_protocols(stirring):
    episode, task, roles = stirring
    arm = KinematicArm(robot_config(task.scene.robot_base), 0.02)
    assert isinstance(arm, Arm)
    source = PlaybackSource(Playback(episode, roles.partner), clock=lambda: 0.05)
    assert isinstance(source, HumanSource)
    got = source.poll()
    assert [o.frame for o in got] == list(range(7))  # frames at or before 0.05 s
    assert source.poll() == [] and source.latest().frame == 6
    source.close()
    assert source.finished and source.poll() == []
    with pytest.raises(ValueError, match="start_frame"):
        PlaybackSource(Playback(episode, roles.partner), start_frame=-1)


def test_kinematic_arm_reaches_a_position_target_in_one_period(stirring):
    _, task, _ = stirring
    arm = KinematicArm(robot_config(task.scene.robot_base), 0.02)
    q0 = arm.q.copy()
    target = q0 + 1e-4
    arm.command(target)
    np.testing.assert_allclose(arm.q, target, atol=1e-12)
    state = arm.state()
    assert isinstance(state, ArmState) and state.time_s == pytest.approx(0.02)
    with pytest.raises(ValueError, match="finite"):
        arm.command(target, np.full(7, np.nan))


def test_offer_keeps_the_newest_and_step_plans_with_it(stirring):
    episode, task, roles = stirring
    config = apply_values(ClosedLoopConfig(), {"mpc.mppi.num_particles": 32, "mpc.mppi.horizon": 8})
    robot = robot_config(task.scene.robot_base, config.mpc.robot)
    loop = ControlLoop(task, ArmMPC(mpc_config(config, robot), task_costs=[task]), robot)
    loop.reset()
    assert loop.newest() is None
    track = forecast_track(Playback(episode, roles.partner), ConstantVelocity())
    new = HandedForecast(20, 20 / 120, track.planner_input(20))
    loop.offer(new)
    loop.offer(HandedForecast(10, 10 / 120, track.planner_input(10)))  # older: ignored
    assert loop.newest() is new
    arm = KinematicArm(robot, 0.02)
    step = loop.step(0.2, arm.state())
    assert step.forecast is new and step.command.acceleration.shape == (7,)
    np.testing.assert_allclose(step.ee, arm.end_effector())
    np.testing.assert_array_equal(step.state[0], arm.q)
    # An arm without accelerations (a Franka): the loop plans with its last commanded one.
    again = loop.step(0.22, ArmState(0.0, arm.q, arm.qd))
    np.testing.assert_array_equal(again.state[2], step.command.acceleration)
    with pytest.raises(ValueError, match=r"\(3, 7\)"):
        loop.step(0.24, np.zeros((2, 7)))
    loop.reset()
    assert loop.newest() is None and loop.steps == 0
