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
observed raises :class:`~manicast.data.errors.DataError`.
"""

from __future__ import annotations

import logging

import numpy as np

from manicast.conventions import MODEL_RATE_HZ
from manicast.data.episode import Episode
from manicast.data.gaps import fill_gaps
from manicast.forecast.protocol import HISTORY_FRAMES, HORIZON_FRAMES
from manicast.skeleton import FORECAST_JOINTS, WAIST_JOINT

logger = logging.getLogger(__name__)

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
        lo = np.floor(f).astype(np.int64)
        hi = np.minimum(lo + 1, self.num_frames - 1)
        w = (f - lo).astype(np.float32)
        w = w.reshape(w.shape + (1,) * (track.ndim - 1))
        return track[lo] * (1.0 - w) + track[hi] * w

    def _frames(self, frames: np.ndarray | list[int]) -> np.ndarray:
        k = np.asarray(frames, dtype=np.int64).reshape(-1)
        if k.size and (k.min() < 0 or k.max() >= self.num_frames):
            raise ValueError(f"frames must lie in [0, {self.num_frames}) (got {k.min()}..{k.max()})")
        return k

    def histories(self, frames: np.ndarray | list[int]) -> np.ndarray:
        """Histories ``(B, T_hist, J, 3)`` world metres at the model rate, ending at each frame."""
        k = self._frames(frames)
        offsets = (np.arange(self.history) - (self.history - 1)) / self.model_rate_hz
        times = k[:, None] / self.rate_hz + offsets[None, :]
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

    def current(self, frames: np.ndarray | list[int]) -> np.ndarray:
        """Current pose ``(B, J, 3)`` world metres at each frame."""
        return self.joints[self._frames(frames)].copy()
