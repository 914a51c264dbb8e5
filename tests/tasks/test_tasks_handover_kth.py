"""Goal detection on a real two-person handover (KTH, OptiTrack): the baton marks the true location."""

from __future__ import annotations

import numpy as np
import pytest

from manicast.data.optitrack import read_optitrack_segments
from manicast.forecast.baselines import ConstantVelocity, CurrentPose
from manicast.sim.forecasts import PlaybackFuture, forecast_track
from manicast.sim.playback import Playback
from manicast.skeleton import WRIST_INDICES
from manicast.tasks.handover.events import carry_start
from manicast.tasks.handover.metrics import (
    HandoverEvent,
    detection_time,
    exchange_from_hands,
    exchange_from_object,
)
from manicast.tasks.metrics.offline import offline_goal_detection
from manicast.tasks.recording import Roles, person_wrists


@pytest.fixture
def kth(kth_handover):
    return read_optitrack_segments(kth_handover)


def test_baton_and_hands_agree_on_the_handover(kth):
    t = kth.times_s()
    giver, taker = person_wrists(kth, "giver"), person_wrists(kth, "taker")
    from_baton = exchange_from_object(t, kth.objects["baton"], giver, taker, 0.0, t[-1])
    from_hands = exchange_from_hands(t, giver, taker, 0.0, t[-1])
    # The baton is exchanged in the middle of the recording, from the giver's right hand.
    assert 2.5 < from_baton.exchange_s < 4.5 and from_baton.wrist == 1
    assert abs(from_baton.exchange_s - from_hands.exchange_s) < 0.5
    assert np.linalg.norm(np.subtract(from_baton.location, from_hands.location)) < 0.05
    # Both hands are within 0.25 m of the baton then (hand segment origin = wrist).
    i = int(round(from_baton.exchange_s * kth.rate_hz))
    baton = kth.objects["baton"][i]
    assert (
        np.linalg.norm(giver[i, 1] - baton) < 0.25 and np.linalg.norm(taker[i] - baton, axis=1).min() < 0.25
    )


def test_goal_detection_on_real_motion(kth):
    t = kth.times_s()
    giver, taker = person_wrists(kth, "giver"), person_wrists(kth, "taker")
    ex = exchange_from_object(t, kth.objects["baton"], giver, taker, 0.0, t[-1])
    start = carry_start(t, giver[:, ex.wrist], np.asarray(ex.location), 0.0, ex.exchange_s)
    # The baton leaves the table about 2.0-2.3 s in: the carry starts close to that.
    assert 1.5 < start < ex.exchange_s - 0.5
    event = HandoverEvent(start, ex.exchange_s, ex.location, ex.wrist)
    playback = Playback(kth, Roles("giver", "taker").partner)
    wrist = WRIST_INDICES[event.wrist]
    times = playback.frame_times()
    finals = {
        f.name: forecast_track(playback, f).joints[:, -1, wrist]
        for f in (CurrentPose(), PlaybackFuture(), ConstantVelocity())
    }
    t_cur = detection_time(times, finals["cur"], event)
    t_fut = detection_time(times, finals["fut"], event)
    assert t_cur is not None and start < t_cur < event.exchange_s
    # The 1 s oracle sees the goal at least half a second before the current pose does.
    assert t_fut is not None and t_cur - t_fut > 0.5
    # The release's offline rule on the same window: the oracle gains, CUR gains nothing.
    idx = np.flatnonzero((times >= start) & (times <= event.exchange_s))
    current = playback.current(idx)[:, wrist]
    assert offline_goal_detection(current, finals["cur"][idx]) == pytest.approx(0.0)
    assert offline_goal_detection(current, finals["fut"][idx]) > 300.0
