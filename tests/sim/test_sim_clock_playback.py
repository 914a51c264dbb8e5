"""The two-rate clock, the playback protocol and the forecast stream."""

from __future__ import annotations

import numpy as np
import pytest

from manicast.data.episode import Episode, PersonTrack
from manicast.data.gaps import fill_gaps
from manicast.errors import DataError
from manicast.forecast.baselines import ConstantVelocity, CurrentPose, WorstCase
from manicast.sim.clock import HUMAN_FRAME, MPC_STEP, ClockConfig, SimClock
from manicast.sim.forecasts import PlaybackFuture, forecast_track
from manicast.sim.playback import Playback
from manicast.skeleton import FORECAST_JOINTS, WAIST_JOINT

NAMES = (*FORECAST_JOINTS, WAIST_JOINT)


def linear_episode(seconds: float = 3.0, speed: float = 0.5) -> Episode:
    """Every joint moves along x at ``speed`` m/s: positions are known at any time."""
    t = np.arange(int(seconds * 120)) / 120.0
    offsets = np.arange(len(NAMES))[None, :, None] * np.array([0.0, 0.1, 0.05])
    pos = offsets + np.stack([speed * t, np.zeros_like(t), np.ones_like(t)], axis=1)[:, None, :]
    return Episode({"a": PersonTrack.from_positions(pos)}, NAMES, 120.0, name="linear")


def test_clock_ticks_are_exact():
    clock = SimClock(ClockConfig(120, 50))
    assert clock.tick_hz == 600
    assert [clock.latest_frame(m) for m in range(6)] == [0, 2, 4, 7, 9, 12]  # floor(2.4 m)
    assert clock.mpc_time(5) == pytest.approx(0.1) and clock.frame_time(12) == pytest.approx(0.1)
    events = list(clock.events(13))
    # Frame 12 and step 5 share tick 60: the frame comes first.
    i = events.index((60, HUMAN_FRAME, 12))
    assert events[i + 1] == (60, MPC_STEP, 5)
    assert sum(kind == MPC_STEP for _, kind, _ in events) == clock.num_mpc_steps(13) == 6
    with pytest.raises(ValueError, match="positive integer"):
        ClockConfig(human_rate_hz=119.5)


def test_history_and_future_at_model_rate():
    ep = linear_episode()
    pb = Playback(ep, "a")
    k = 120  # t = 1 s
    hist = pb.histories([k])[0]
    fut = pb.futures([k])[0]
    assert hist.shape == (10, 7, 3) and fut.shape == (25, 7, 3)
    # x of joint 0 is 0.5 t: history at t = 1 - (9 - i) / 25, future at 1 + j / 25.
    assert hist[:, 0, 0] == pytest.approx(0.5 * (1.0 - (9 - np.arange(10)) / 25.0), abs=1e-6)
    assert fut[:, 0, 0] == pytest.approx(0.5 * (1.0 + np.arange(1, 26) / 25.0), abs=1e-6)
    # Before the start the first frame is held; after the end, the last.
    assert pb.histories([0])[0, :, 0, 0] == pytest.approx(np.zeros(10))
    last = pb.num_frames - 1
    assert pb.futures([last])[0, :, 0, 0] == pytest.approx(np.full(25, 0.5 * last / 120), abs=1e-6)
    assert pb.waists([k])[0] == pytest.approx(pb.current([k])[0, 0] + np.array([0.0, 0.7, 0.35]), abs=1e-6)


def test_gaps_are_filled_linearly():
    pos = np.zeros((5, 1, 3))
    pos[:, 0, 0] = [0.0, 9.0, 9.0, 3.0, 4.0]
    miss = np.array([[False], [True], [True], [False], [True]])
    out = fill_gaps(pos, miss)
    assert out[:, 0, 0] == pytest.approx([0.0, 1.0, 2.0, 3.0, 3.0])
    with pytest.raises(DataError, match="never observed"):
        fill_gaps(pos, np.ones((5, 1), dtype=bool))


def test_forecast_stream_of_each_kind():
    pb = Playback(linear_episode(), "a")
    cur = forecast_track(pb, CurrentPose())
    assert cur.joints.shape == (pb.num_frames, 25, 7, 3)
    assert cur.joints[200, -1] == pytest.approx(pb.current([200])[0], abs=1e-6)
    cvm = forecast_track(pb, ConstantVelocity())
    # A joint moving at constant speed: CVM equals the recorded future away from the ends.
    fut = forecast_track(pb, PlaybackFuture())
    assert cvm.joints[200] == pytest.approx(fut.joints[200], abs=1e-5)
    worst = forecast_track(pb, WorstCase())
    assert worst.occupancy is not None
    centres, radii = worst.occupancy
    assert centres.shape == (pb.num_frames, 2, 3) and radii.shape == (pb.num_frames,)
    assert type(worst.planner_input(10)).__name__ == "WorstOccupancy"
    assert type(cur.planner_input(10)).__name__ == "HumanForecast"
