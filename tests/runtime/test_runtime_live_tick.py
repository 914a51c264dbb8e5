"""The live MPC tick's bounded wait for the newest forecast, and a forecast's yield to a running step.

:meth:`LiveRun.await_forecast` (:attr:`LiveConfig.await_frame_s`, ``await_forecast_s``) and
:attr:`LiveConfig.forecast_yield_s`.

The frames are stamped with arrival times 100 s ahead of the clock, so each wait's own time bound
(its scheduled start plus a few milliseconds) lies far in the future: what ends a wait here is the
forecast it waits for, never the clock, and the tests assert no durations.
"""

from __future__ import annotations

import threading
import time

import pytest

from manicast.config_overrides import apply_values
from manicast.data.synth.generate import generate_episode, participants
from manicast.forecast.baselines import ConstantVelocity
from manicast.runtime.live import LiveConfig, LiveRun, ManualClock, build_loop
from manicast.sim.playback import Playback, PlaybackSource
from manicast.sim.rollout import ClosedLoopConfig, start_arm
from manicast.tasks.registry import make_task

PLANNER = apply_values(
    ClosedLoopConfig(settle_s=0.2, threads=1), {"mpc.mppi.num_particles": 16, "mpc.mppi.horizon": 5}
)
AHEAD_S = 100.0
FRAME_S = 1.0 / 120.0


@pytest.fixture(scope="module")
def stirring():
    return generate_episode("reactive_stirring", 0, participants(0), 0, quick=True).episode


class Fed:
    """A live run fed by hand: frame ``k`` arrives (stamped) at ``base + k / 120`` s."""

    def __init__(self, episode) -> None:
        task, roles = make_task("stirring", episode)
        loop, robot = build_loop(task, PLANNER)
        arm, _ = start_arm(task, robot, 0.02)
        self.clock = ManualClock()
        source = PlaybackSource(Playback(episode, roles.partner), self.clock)
        self.live = LiveRun(loop, source, arm, ConstantVelocity())
        self.base = time.perf_counter() + AHEAD_S
        self.k = 0

    def frame(self) -> float:
        """Deliver the next frame; returns its arrival stamp (perf_counter s)."""
        self.clock.now_s = self.k * FRAME_S
        arrival = self.base + self.k * FRAME_S
        self.live.on_frames(self.live.source.poll(), arrival)
        self.k += 1
        return arrival

    def warm(self) -> float:
        """Enough frames for a history, its forecast offered; returns the last arrival stamp."""
        while True:
            arrival = self.frame()
            if self.live.forecast_newest():
                return arrival


def _waiter(live: LiveRun, scheduled_s: float) -> threading.Thread:
    t = threading.Thread(target=live.await_forecast, args=(scheduled_s,), daemon=True)
    t.start()
    return t


def test_a_tick_waits_for_the_forecast_in_flight(stirring):
    fed = Fed(stirring)
    fed.warm()
    arrival = fed.frame()  # received, not yet forecast: in flight
    waiter = _waiter(fed.live, arrival)  # the next frame is due 8.3 ms later: past the 4 ms
    waiter.join(0.2)
    assert waiter.is_alive()  # it waits (its bound is 100 s away)
    assert fed.live.forecast_newest()
    waiter.join(10.0)
    assert not waiter.is_alive()
    assert fed.live.loop.newest().arrival_s == arrival


def test_a_tick_waits_for_a_frame_due_within_await_frame_s(stirring):
    fed = Fed(stirring)
    last = fed.warm()
    waiter = _waiter(fed.live, last + 6e-3)  # the next frame is due 2.3 ms after the tick's start
    waiter.join(0.2)
    assert waiter.is_alive()
    arrival = fed.frame()
    waiter.join(0.2)
    assert waiter.is_alive()  # received: now its forecast is in flight
    fed.live.forecast_newest()
    waiter.join(10.0)
    assert not waiter.is_alive()
    assert fed.live.loop.newest().arrival_s == arrival


def test_a_tick_does_not_wait_when_nothing_is_in_flight_or_due(stirring):
    fed = Fed(stirring)
    last = fed.warm()
    waiter = _waiter(fed.live, last + 1e-3)  # next frame due 7.3 ms after the start: past 4 ms
    waiter.join(10.0)
    assert not waiter.is_alive()


def test_a_tick_does_not_wait_for_an_overdue_frame(stirring):
    fed = Fed(stirring)
    last = fed.warm()
    waiter = _waiter(fed.live, last + 2.5 * FRAME_S)  # two frames missed: the stream stalls
    waiter.join(10.0)
    assert not waiter.is_alive()


def test_a_failed_forecast_ends_the_wait(stirring):
    fed = Fed(stirring)
    fed.warm()
    arrival = fed.frame()
    fed.live.forecaster = None  # forecasting now raises: a forecaster failure
    waiter = _waiter(fed.live, arrival)
    assert fed.live.forecast_newest()
    waiter.join(10.0)
    assert not waiter.is_alive()
    assert fed.live.stats.forecast_failures == 1


def test_the_wait_is_bounded_by_its_scheduled_start(stirring):
    fed = Fed(stirring)
    fed.warm()
    fed.frame()  # in flight, and never forecast
    waiter = _waiter(fed.live, time.perf_counter())  # a real start: the bound is 6 ms away
    waiter.join(10.0)
    assert not waiter.is_alive()


def test_no_wait_with_both_bounds_zero(stirring):
    fed = Fed(stirring)
    fed.live.config = LiveConfig(await_frame_s=0.0, await_forecast_s=0.0)
    fed.warm()
    arrival = fed.frame()
    waiter = _waiter(fed.live, arrival)  # in flight, but the bound is the start itself
    waiter.join(10.0)
    assert not waiter.is_alive()


def test_the_latency_parts_of_a_step_sum_to_its_latency(stirring):
    fed = Fed(stirring)
    fed.warm()
    assert fed.live.control_tick(0.0) is not None
    s = fed.live.stats
    assert len(s.frame_to_command_ms) == len(s.frame_to_ready_ms) == len(s.ready_to_tick_ms) == 1
    parts = s.frame_to_ready_ms[0] + s.ready_to_tick_ms[0] + s.tick_to_command_ms[0]
    assert parts == pytest.approx(s.frame_to_command_ms[0], abs=1e-6)
    assert s.tick_to_command_ms[0] >= s.step_ms[0] > 0  # the step holds the planner's time


def _forecaster(live: LiveRun) -> threading.Thread:
    t = threading.Thread(target=live.forecast_newest, daemon=True)
    t.start()
    return t


def test_a_forecast_yields_to_a_running_mpc_step(stirring):
    fed = Fed(stirring)
    fed.warm()
    arrival = fed.frame()
    fed.live._set_mpc_busy(True)  # as the MPC thread does around its step
    forecaster = _forecaster(fed.live)
    forecaster.join(0.2)
    assert forecaster.is_alive()  # it waits for the step's end (its bound is 100 s away)
    assert fed.live.loop.newest().arrival_s != arrival
    fed.live._set_mpc_busy(False)
    forecaster.join(10.0)
    assert not forecaster.is_alive()
    assert fed.live.loop.newest().arrival_s == arrival


def test_a_forecast_does_not_yield_with_forecast_yield_s_zero(stirring):
    fed = Fed(stirring)
    fed.live.config = LiveConfig(forecast_yield_s=0.0)
    fed.warm()
    arrival = fed.frame()
    fed.live._set_mpc_busy(True)
    forecaster = _forecaster(fed.live)
    forecaster.join(10.0)
    assert not forecaster.is_alive()
    assert fed.live.loop.newest().arrival_s == arrival


@pytest.mark.parametrize(
    "bad", [{"await_frame_s": -0.001}, {"await_forecast_s": 0.02}, {"forecast_yield_s": 0.5}]
)
def test_await_config_errors(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        LiveConfig(**bad)
