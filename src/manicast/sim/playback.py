"""The paper's playback protocol: one recorded person replayed as the robot's partner.

A :class:`Playback` holds the partner's forecast joints and waist at the recording's rate
(120 Hz for CoMaD), gap-filled, and answers what an online system would see at a human frame
``k`` (time ``t_k = k / rate``):

* :meth:`histories`: the latest 0.4 s resampled to the model rate (10 frames at 25 Hz, at
  ``t_k - (9 - i) / 25`` s, linearly interpolated between recorded frames; before the start of the
  recording the first frame is held);
* :meth:`waists`: the waist reference at ``t_k`` (the last observed frame);
* :meth:`futures`: the recorded future at ``t_k + j / 25`` s, ``j = 1..25`` (the FUT oracle; after
  the end of the recording the last frame is held);
* :meth:`current`: the pose at ``t_k``.

Dropped markers (``missing`` in the episode) are filled by linear interpolation in time between the
nearest observed frames (held at the ends), as an online tracker holding its last estimate would;
how many frames were filled is kept in :attr:`Playback.filled_fraction`. A joint that is never
observed raises :class:`~manicast.errors.DataError`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import numpy as np

from manicast.conventions import HISTORY_FRAMES, HORIZON_FRAMES, MODEL_RATE_HZ
from manicast.data.episode import Episode
from manicast.data.gaps import fill_gaps
from manicast.runtime.history import history_offsets_s, interpolate_frames
from manicast.runtime.interfaces import HumanObservation
from manicast.skeleton import FORECAST_JOINTS, WAIST_JOINT

logger = logging.getLogger(__name__)

#: How often a consumer polls a replay between frames, s (it cannot be woken by them).
POLL_INTERVAL_S = 0.0005
#: The second back-waist marker: part of the release's "current" stirring signal when present.
WAIST_RIGHT: str = "WaistRBack"


class Playback:
    """A recorded partner, replayed (see the module docstring).

    Args:
        episode: the recording; needs the joints of :data:`~manicast.skeleton.FORECAST_JOINTS` and
            the waist reference.
        person: which person is replayed (the partner of the robot).
        model_rate_hz: rate of the forecasters' frames in Hz.
        history: history frames ``T_hist``.
        horizon: future frames ``T_fut``.

    Raises:
        DataError: for an unknown person, missing joint names or a never-observed joint.
    """

    def __init__(
        self,
        episode: Episode,
        person: str,
        model_rate_hz: float = MODEL_RATE_HZ,
        history: int = HISTORY_FRAMES,
        horizon: int = HORIZON_FRAMES,
    ) -> None:
        names = (*FORECAST_JOINTS, WAIST_JOINT)
        extra = (WAIST_RIGHT,) if WAIST_RIGHT in episode.joint_names else ()
        pos, miss = episode.joints(person, names + extra)
        self.episode = episode
        self.person = person
        self.rate_hz = float(episode.rate_hz)
        self.model_rate_hz = float(model_rate_hz)
        self.history = int(history)
        self.horizon = int(horizon)
        self.filled_fraction = float(miss.mean()) if miss.size else 0.0
        filled = fill_gaps(pos, miss, episode.source)
        self.joints = filled[:, : len(FORECAST_JOINTS)]  # (F, J, 3)
        self.waist = filled[:, len(FORECAST_JOINTS)]  # (F, 3)
        self.waist_right = filled[:, len(FORECAST_JOINTS) + 1] if extra else None
        if self.filled_fraction > 0:
            logger.debug(
                "playback of %s in %s: filled %.2f%% missing samples",
                person,
                episode.name,
                100 * self.filled_fraction,
            )

    @property
    def num_frames(self) -> int:
        """Recorded frames ``F``."""
        return int(self.joints.shape[0])

    @property
    def duration_s(self) -> float:
        """Duration in seconds."""
        return self.num_frames / self.rate_hz

    def frame_times(self) -> np.ndarray:
        """``(F,)`` seconds of every recorded frame."""
        return np.arange(self.num_frames) / self.rate_hz

    def _sample(self, track: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Linear interpolation of a ``(F, ...)`` track at ``times`` (any shape), ends held."""
        f = np.clip(np.asarray(times, dtype=np.float64) * self.rate_hz, 0.0, self.num_frames - 1)
        return interpolate_frames(track, f)

    def _frames(self, frames: np.ndarray | list[int]) -> np.ndarray:
        k = np.asarray(frames, dtype=np.int64).reshape(-1)
        if k.size and (k.min() < 0 or k.max() >= self.num_frames):
            raise ValueError(f"frames must lie in [0, {self.num_frames}) (got {k.min()}..{k.max()})")
        return k

    def histories(self, frames: np.ndarray | list[int]) -> np.ndarray:
        """Histories ``(B, T_hist, J, 3)`` world metres at the model rate, ending at each frame."""
        k = self._frames(frames)
        times = k[:, None] / self.rate_hz + history_offsets_s(self.history, self.model_rate_hz)[None, :]
        return self._sample(self.joints, times).astype(np.float32)

    def futures(self, frames: np.ndarray | list[int]) -> np.ndarray:
        """Recorded futures ``(B, T_fut, J, 3)`` world metres at the model rate after each frame."""
        k = self._frames(frames)
        offsets = np.arange(1, self.horizon + 1) / self.model_rate_hz
        times = k[:, None] / self.rate_hz + offsets[None, :]
        return self._sample(self.joints, times).astype(np.float32)

    def waists(self, frames: np.ndarray | list[int]) -> np.ndarray:
        """Waist reference ``(B, 3)`` world metres at each frame."""
        return self.waist[self._frames(frames)].copy()

    def waist_histories(self, frames: np.ndarray | list[int]) -> np.ndarray:
        """The waist reference's histories ``(B, T_hist, 3)`` world metres at the model rate.

        Sampled at the times of :meth:`histories`, so its last frame is :meth:`waists` (for a
        forecaster that takes the waist's own history, ``needs_waist``).
        """
        k = self._frames(frames)
        times = k[:, None] / self.rate_hz + history_offsets_s(self.history, self.model_rate_hz)[None, :]
        return self._sample(self.waist, times).astype(np.float32)

    def current(self, frames: np.ndarray | list[int]) -> np.ndarray:
        """Current pose ``(B, J, 3)`` world metres at each frame."""
        return self.joints[self._frames(frames)].copy()


class PlaybackSource:
    """A :class:`Playback` as a :class:`~manicast.runtime.interfaces.HumanSource`.

    Stream frame ``k`` has stream time ``k / rate`` seconds and carries the playback's gap-filled
    forecast joints and waist (what the offline closed loop replays, every joint observed). Frames
    are delivered once the source's clock has reached their stream time.

    Args:
        playback: the replayed partner.
        clock: stream time now, seconds; default the wall clock since the first :meth:`poll`.
        start_frame: first frame delivered.
    """

    def __init__(
        self, playback: Playback, clock: Callable[[], float] | None = None, start_frame: int = 0
    ) -> None:
        if not 0 <= start_frame < playback.num_frames:
            raise ValueError(
                f"PlaybackSource.start_frame must lie in [0, {playback.num_frames}) (got {start_frame!r})"
            )
        self.playback = playback
        self._clock = clock
        self._t0: float | None = None
        self._next = int(start_frame)
        self._latest: HumanObservation | None = None
        self.closed = False

    @property
    def finished(self) -> bool:
        """True once the last frame was delivered (or the source closed)."""
        return self.closed or self._next >= self.playback.num_frames

    def observation(self, frame: int) -> HumanObservation:
        """The observation of frame ``frame`` (``(J + 1, 3)`` joints: forecast joints, then the waist)."""
        k = int(self.playback._frames([frame])[0])
        joints = np.concatenate([self.playback.joints[k], self.playback.waist[k][None]]).astype(np.float32)
        return HumanObservation(k / self.playback.rate_hz, k, joints, np.zeros(joints.shape[0], dtype=bool))

    def _now(self) -> float:
        if self._clock is not None:
            return float(self._clock())
        if self._t0 is None:
            self._t0 = time.monotonic() - self._next / self.playback.rate_hz
        return time.monotonic() - self._t0

    def poll(self) -> list[HumanObservation]:
        """Frames whose stream time has come since the last call, oldest first."""
        if self.finished:
            return []
        now = self._now()
        last = self.playback.num_frames - 1
        if now * self.playback.rate_hz < last:
            last = int(np.floor(now * self.playback.rate_hz + 1e-9))
        out = [self.observation(k) for k in range(self._next, last + 1)]
        self._next = max(self._next, last + 1)
        if out:
            self._latest = out[-1]
        return out

    def latest(self) -> HumanObservation | None:
        """The newest delivered observation, or None."""
        return self._latest

    def wait_for_frames(self, timeout_s: float) -> bool:
        """Sleep one poll interval (:data:`POLL_INTERVAL_S`, at most ``timeout_s``); True if a frame is due.

        A replay cannot be woken by its frames, so its consumer polls at this interval.
        """
        time.sleep(max(0.0, min(timeout_s, POLL_INTERVAL_S)))
        return not self.finished and self._now() * self.playback.rate_hz >= self._next - 1e-9

    def close(self) -> None:
        """Deliver nothing more (idempotent)."""
        self.closed = True
