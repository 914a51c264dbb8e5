"""The live run: the same loop, task and forecaster as offline, on threads against the wall clock."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from manicast.config_overrides import apply_values
from manicast.data.synth.generate import generate_episode, participants
from manicast.forecast.baselines import ConstantVelocity
from manicast.runtime.live import LiveConfig, LiveRun, ManualClock, build_loop, forecast_now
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
    return LiveRun(loop, source, arm, ConstantVelocity(), config or LiveConfig(settle_s=0.2)), task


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
        stirring, start_frame=int(round(start * 120)), config=LiveConfig(settle_s=0.2, duration_s=end - start)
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
