"""The streaming history buffer: the offline closed loop's histories, one frame at a time."""

from __future__ import annotations

import numpy as np
import pytest

from manicast.data.episode import Episode
from manicast.data.synth.generate import generate_episode, participants
from manicast.data.windows import WindowConfig, resample_indices, to_local
from manicast.runtime.history import HistoryBuffer
from manicast.runtime.interfaces import OBSERVATION_JOINTS, HumanObservation
from manicast.sim.playback import Playback, PlaybackSource


@pytest.fixture(scope="module")
def recorded() -> Episode:
    return generate_episode("handover", 3, participants(0), 0, quick=True).episode


@pytest.fixture(scope="module")
def playback(recorded) -> Playback:
    return Playback(recorded, next(iter(recorded.persons)))


def _stream(playback: Playback) -> list[HumanObservation]:
    return PlaybackSource(playback, clock=lambda: float("inf")).poll()


@pytest.mark.parametrize("heading", ["none", "canonical"])
def test_streamed_histories_equal_the_offline_playback_at_every_frame(playback, heading):
    config = WindowConfig(heading=heading)
    offline = playback.histories(np.arange(playback.num_frames))
    waists = playback.waists(np.arange(playback.num_frames))
    buf = HistoryBuffer(config)
    observations = _stream(playback)
    assert len(observations) == playback.num_frames
    for obs in observations:
        assert buf.push(obs)
        h = buf.latest()
        k = obs.frame
        np.testing.assert_array_equal(h.world, offline[k])  # bit for bit, the first frame held
        np.testing.assert_array_equal(h.waist, waists[k])
        local, origin, rotation = to_local(offline[k][None], waists[k][None], heading)
        np.testing.assert_array_equal(h.history, local[0])
        np.testing.assert_array_equal(h.rotation, rotation[0])
    assert len(buf._frames) <= 45  # only the last 0.36 s (+ one frame) is kept


def test_the_release_windows_depend_on_the_recording_length(recorded):
    # Why the buffer cannot reproduce manicast.data.windows: the same moment of the same recording
    # is resampled from other source frames once the recording is cut shorter.
    n = recorded.num_frames
    full = resample_indices(n, 120.0, 25.0)
    cut = resample_indices(n - 7, 120.0, 25.0)
    m = min(len(full), len(cut))
    assert np.abs(full[:m] - cut[:m]).max() >= 1  # model frame i comes from another source frame
    assert np.count_nonzero(full[:m] != cut[:m]) > 0.1 * m


def test_a_missing_joint_hides_exactly_the_histories_that_interpolate_from_it(playback):
    observations = _stream(playback)[:900]
    hole = 600
    bad = observations[hole]
    missing = bad.missing.copy()
    missing[7] = True  # the waist
    observations[hole] = HumanObservation(bad.time_s, bad.frame, bad.joints, missing)
    buf = HistoryBuffer()
    hidden = 0
    for obs in observations:
        buf.push(obs)
        h = buf.latest()
        k = obs.frame
        f = (k / 120.0 + (np.arange(10) - 9) / 25.0) * 120.0
        lo = np.floor(np.clip(f, 0, k)).astype(int)
        uses = bool(((lo == hole) | ((lo + 1 == hole) & (f > lo))).any())
        assert (h is None) == uses, k
        hidden += uses
    assert 10 <= hidden <= 20


def test_out_of_order_repeated_and_holes(playback):
    observations = _stream(playback)
    buf = HistoryBuffer()
    for obs in observations[:60]:
        buf.push(obs)
    assert not buf.push(observations[40])
    assert not buf.push(observations[59])
    assert buf.dropped_out_of_order == 2
    assert buf.latest().frame == 59
    # Drop 5 frames (42 ms > max_gap_s): no history until the hole has left the 0.36 s window.
    got = []
    for obs in observations[65:120]:
        buf.push(obs)
        got.append(buf.latest() is not None)
    assert not got[0] and got[-1]
    first_ok = got.index(True)
    assert all(got[first_ok:])
    # Two dropped frames (25 ms) are bridged by interpolation.
    bridged = HistoryBuffer()
    for obs in observations[:100] + observations[102:160]:
        bridged.push(obs)
        assert bridged.latest() is not None


def test_config_errors():
    with pytest.raises(ValueError, match="max_gap_s"):
        HistoryBuffer(max_gap_s=0.0)
    with pytest.raises(ValueError, match="stream_rate_hz"):
        HistoryBuffer(stream_rate_hz=0.0)
    with pytest.raises(ValueError, match="not in an observation"):
        HistoryBuffer(WindowConfig(joints=("Head",)))
    assert OBSERVATION_JOINTS[-1] == "WaistLBack"
