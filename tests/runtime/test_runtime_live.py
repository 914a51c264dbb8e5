"""The live run: the same loop, task and forecaster as offline, on threads against the wall clock."""

from __future__ import annotations

import gc
import sys
import time
from dataclasses import replace

import numpy as np
import pytest
import torch

from manicast.config_overrides import apply_values
from manicast.data.synth.generate import generate_episode, participants
from manicast.forecast.baselines import ConstantVelocity
from manicast.runtime.interfaces import ArmCapabilities, ArmState
from manicast.runtime.live import (
    MIN_STEP_ADVANCE_S,
    LiveConfig,
    LiveRun,
    ManualClock,
    build_loop,
    forecast_now,
    live_threading,
)
from manicast.runtime.safety import Fault, SafetyConfig, SafetyState, SafetyWatchdog
from manicast.sim.evaluate import PlanEvalConfig, segments_for
from manicast.sim.forecasts import PlaybackFuture
from manicast.sim.playback import Playback, PlaybackSource
from manicast.sim.rollout import ClosedLoopConfig, run_episode, start_arm
from manicast.tasks.registry import make_task

PLANNER = apply_values(
    ClosedLoopConfig(settle_s=0.2, threads=1), {"mpc.mppi.num_particles": 48, "mpc.mppi.horizon": 10}
)


@pytest.fixture(scope="module")
def stirring():
    return generate_episode("reactive_stirring", 0, participants(0), 0, quick=True).episode


def _live(episode, source_clock=None, start_frame=0, config=None):
    task, roles = make_task("stirring", episode)
    loop, robot = build_loop(task, PLANNER)
    arm, _ = start_arm(task, robot, 0.02)
    source = PlaybackSource(Playback(episode, roles.partner), source_clock, start_frame)
    return LiveRun(loop, source, arm, ConstantVelocity(), config or LiveConfig(planner=PLANNER)), task


def test_lockstep_live_run_reproduces_run_episode_exactly(stirring):
    task, roles = make_task("stirring", stirring)
    offline = run_episode(stirring, roles.partner, task, ConstantVelocity(), replace(PLANNER, end_s=1.5))
    clock = ManualClock()
    live, task = _live(stirring, clock)
    live.run_lockstep(int(1.5 * 120) + 1, clock)
    rec = live.recording({"task": task.name, "modes": list(task.modes)})
    assert rec.num_steps == offline.num_steps == 76
    for name in ("times", "frame", "q", "qd", "ee", "mode", "cost", "distance", "human", "forecast_wrists"):
        np.testing.assert_array_equal(getattr(rec, name), getattr(offline, name), err_msg=name)
    f = len(rec.frame_times)
    for name in ("frame_times", "frame_forecast_wrists", "frame_wrists"):
        np.testing.assert_array_equal(getattr(rec, name), getattr(offline, name)[:f], err_msg=name)
    assert rec.meta["live"]["mpc_ticks"] == 76


def test_threaded_live_run_stops_stirring_when_the_partner_reaches_into_the_pot(stirring):
    # Wall clock, three threads, a shared 2-core machine: compare what the task decided with the
    # offline run of the same segment. Tolerances: the first rest step within 0.5 s of the offline
    # one, and the rest/stir mode agreeing on >= 85 % of the time-aligned steps.
    start, end = segments_for("stirring", stirring, replace(PlanEvalConfig(), segments="events"))[0]
    end = min(end, start + 4.0)
    task, roles = make_task("stirring", stirring)
    config = replace(PLANNER, start_s=start, end_s=end)
    offline = run_episode(stirring, roles.partner, task, ConstantVelocity(), config)
    live, task = _live(
        stirring,
        start_frame=int(round(start * 120)),
        config=LiveConfig(planner=PLANNER, duration_s=end - start),
    )
    live.run()
    rec = live.recording({"task": task.name, "modes": list(task.modes)})
    assert rec.num_steps > 0.25 * offline.num_steps  # a loaded machine misses MPC ticks (measured ~50 %)
    rest_off = offline.mode_mask("rest")
    rest_live = rec.mode_mask("rest")
    assert rest_off.any() and rest_live.any()
    first_off = offline.times[np.argmax(rest_off)]
    first_live = rec.times[np.argmax(rest_live)]
    assert abs(first_live - first_off) <= 0.5, (first_live, first_off)
    aligned = np.searchsorted(offline.times, rec.times).clip(0, offline.num_steps - 1)
    assert np.mean(rest_off[aligned] == rest_live) >= 0.85
    summary = rec.meta["live"]
    assert summary["frames"] > 0.9 * (end - start) * 120
    assert summary["frame_to_command_ms"]["p50"] is not None
    assert np.isfinite(rec.q).all()


def test_forecast_now_refuses_the_oracle(stirring):
    clock = ManualClock(1.0)
    live, _ = _live(stirring, clock)
    live.on_frames(live.source.poll(), 0.0)
    history = live.history.latest()
    with pytest.raises(ValueError, match="oracle"):
        forecast_now(PlaybackFuture(), history)
    with pytest.raises(ValueError, match="duration_s"):
        LiveConfig(duration_s=0.0)


class PositionControlledArm:
    """The kinematic arm as a position-controlled arm reports it: no measured acceleration (as the Franka)."""

    def __init__(self, arm) -> None:
        self.arm = arm
        self.capabilities = ArmCapabilities(arm.capabilities.stop, settles=False, plans_from_command=True)
        self.sent: list[tuple[np.ndarray, np.ndarray | None]] = []

    def state(self) -> ArmState:
        s = self.arm.state()
        return ArmState(s.time_s, s.q, s.qd)

    def command(self, q_target: np.ndarray, acceleration: np.ndarray | None = None) -> None:
        self.sent.append((np.array(q_target), acceleration))
        self.arm.command(q_target, acceleration)

    def close(self) -> None:
        self.arm.close()


def _running_live_run(episode):
    """A LiveRun with a real watchdog (not ticking on its own) driven by hand to running."""
    task, roles = make_task("stirring", episode)
    loop, robot = build_loop(task, PLANNER)
    sim, _ = start_arm(task, robot, 0.02)
    arm = PositionControlledArm(sim)
    clock = ManualClock()
    source = PlaybackSource(Playback(episode, roles.partner), clock)
    # Deadlines are not what this test is about: a loaded machine must not brake it.
    dog = SafetyWatchdog(arm, SafetyConfig(mpc_late_allowed=10**6, planner_timeout_s=10.0), robot=robot)
    live = LiveRun(
        loop, source, arm, ConstantVelocity(), LiveConfig(PLANNER, plan_from_command=True), safety=dog
    )
    loop.reset()
    for k in range(30):  # 12 fresh frames resume the watchdog
        clock.now_s = k / 120
        live.on_frames(source.poll(), time.perf_counter())
        live.forecast_newest()
    assert dog.mode is SafetyState.RUNNING
    return live, arm, dog


def test_after_a_braking_target_the_next_step_plans_from_the_measured_state(stirring):
    live, arm, dog = _running_live_run(stirring)
    t = 30 / 120
    first = live.control_tick(t)
    second = live.control_tick(t + 0.02)
    assert first is not None and second is not None
    # Running, tracking: planned from the previous command (position, velocity, acceleration).
    np.testing.assert_array_equal(second.state[0], first.command.position)
    np.testing.assert_array_equal(second.state[2], first.command.acceleration)
    dog.fault(Fault.FORECAST_FAILURE, "test: the forecaster failed")
    braking = live.control_tick(t + 0.04)
    assert braking is not None and dog.mode is SafetyState.BRAKING
    sent, acceleration = arm.sent[-1]
    assert acceleration is None and not np.array_equal(sent, braking.command.position)  # the watchdog's
    measured = arm.state()
    after = live.control_tick(t + 0.06)
    assert after is not None
    # The measured state, with zero acceleration (the arm measures none; the planner's was not applied).
    np.testing.assert_array_equal(after.state[0], measured.q)
    np.testing.assert_array_equal(after.state[1], measured.qd)
    np.testing.assert_array_equal(after.state[2], np.zeros(7))
    assert np.abs(after.state[2] - braking.command.acceleration).max() > 0  # not the planner's last one


def test_live_threading_sets_and_restores_torch_threads_the_gc_and_the_switch_interval():
    torch_threads, switch, threshold = torch.get_num_threads(), sys.getswitchinterval(), gc.get_threshold()
    with live_threading(LiveConfig(replace(PLANNER, threads=1), switch_interval_s=0.002)):
        assert torch.get_num_threads() == 1 and sys.getswitchinterval() == pytest.approx(0.002)
        assert gc.get_freeze_count() > 1000  # the objects of the imports: never scanned in the run
        assert gc.get_threshold()[:2] == threshold[:2] and gc.get_threshold()[2] >= 2**30  # young only
    assert torch.get_num_threads() == torch_threads and sys.getswitchinterval() == pytest.approx(switch)
    assert gc.get_threshold() == threshold and gc.get_freeze_count() == 0
    with live_threading(
        LiveConfig(replace(PLANNER, threads=None), switch_interval_s=None, defer_full_gc=False)
    ):
        assert torch.get_num_threads() == torch_threads and sys.getswitchinterval() == pytest.approx(switch)
        assert gc.get_threshold() == threshold and gc.get_freeze_count() == 0
    for bad in ({"switch_interval_s": 0.0}, {"switch_interval_s": 2.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            LiveConfig(**bad)


def test_step_times_never_go_back_when_a_frame_is_stamped_late(stirring):
    clock = ManualClock(0.1)
    live, _ = _live(stirring, clock)
    with pytest.raises(RuntimeError, match="no frame yet"):
        live.step_time(99.0)
    live.on_frames(live.source.poll(), 100.0)  # frames 0..12, the newest at 0.1 s
    first = live.step_time(100.02)
    assert first == pytest.approx(0.12) == live.stream_time(100.02)  # the stream's clock as it is
    clock.now_s = 0.1 + 1 / 120
    live.on_frames(live.source.poll(), 100.03)  # frame 13 (0.1083 s) stamped 22 ms late
    assert live.stream_time(100.031) == pytest.approx(0.1 + 1 / 120 + 0.001)  # the estimate went back
    second = live.step_time(100.031)
    assert second == pytest.approx(first + MIN_STEP_ADVANCE_S)
    assert live.step_time(100.06) == pytest.approx(0.1 + 1 / 120 + 0.03)  # ahead again: the stream clock


def test_a_run_that_ended_before_its_first_step_saves_an_empty_recording(stirring, tmp_path):
    # A stream that ends (or a Ctrl-C) before the MPC's first step: nothing planned, nothing
    # sent. The recording is still written and read back, every step array empty in its shape.
    from manicast.sim.recording import STEP_ARRAYS, Recording

    live, task = _live(stirring, ManualClock())
    rec = live.recording({"task": task.name, "modes": list(task.modes)})
    assert rec.num_steps == 0 and rec.meta["live"]["mpc_ticks"] == 0
    rec.save(tmp_path / "run.npz")
    back = Recording.load(tmp_path / "run.npz")
    for name, shape in STEP_ARRAYS.items():
        assert getattr(back, name).shape == (0, *shape), name
    assert back.meta["live"]["frame_to_command_ms"]["p50"] is None
