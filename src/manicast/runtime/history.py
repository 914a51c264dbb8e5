"""A streaming history buffer: motion-capture frames in one at a time, the forecaster's input out.

**One rule, offline and live.** The closed loop's offline playback
(:meth:`manicast.sim.playback.Playback.histories`) gives the forecaster, at 120 Hz frame ``k``
(time ``t_k``), the forecast joints at ``t_k + (i - T_hist + 1) / 25`` s, ``i = 0..T_hist-1``,
linearly interpolated between the two recorded frames around each time, the first frame held
before the start. The buffer applies that rule to a stream: it places each frame on the stream's
frame grid (grid number ``round(time_s * stream_rate_hz)``), computes the same fractional frame
positions ``f = t * stream_rate_hz`` and interpolates with the same arithmetic
(:func:`interpolate_frames`), so a replayed recording gives the offline
histories to the last float32 bit wherever the playback interpolates between two frames the
stream has delivered (tested on every frame; where the product ``(k / 120) * 120`` rounds one
ulp above ``k`` the playback mixes in frame ``k + 1`` with a weight of about ``1e-13``, which does
not reach float32).

**Why not the windows of** :mod:`manicast.data.windows`: those resample a whole recording with
``round(linspace(0, n - 1, round(n * 25 / 120)))``, whose spacing ``(n - 1) / (round(n / 4.8) - 1)``
source frames depends on the recording's length ``n``: the same moment of the same recording gets
other source frames when the recording is cut shorter (``tests/runtime/test_runtime_history.py`` shows it),
so no causal buffer can reproduce it. Those windows train and score the forecasters (the release's
protocol); the closed loop, offline and live, uses the rule above.

Missing data: a frame with any needed joint unobserved makes every history that interpolates
from it unavailable (the offline playback fills such gaps from both sides, which a stream cannot).
Two frames more than ``max_gap_s`` apart (a hole in the stream) give no history across them.
Frames whose grid number is not later than the newest one are dropped and counted (out of order
or repeated). The waist-relative transform is the offline one (:func:`manicast.data.windows.to_local`).
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass

import numpy as np

from manicast.conventions import MOCAP_RATE_HZ
from manicast.data.windows import WindowConfig, to_local
from manicast.runtime.interfaces import OBSERVATION_JOINTS, HumanObservation

logger = logging.getLogger(__name__)


def history_offsets_s(history: int, model_rate_hz: float) -> np.ndarray:
    """``(T_hist,)`` seconds of a history's frames relative to its newest frame: ``(i - T_hist + 1) / rate``.

    The one history rule of the closed loop, offline
    (:meth:`~manicast.sim.playback.Playback.histories`) and streaming (:class:`HistoryBuffer`).
    """
    return (np.arange(history) - (history - 1)) / model_rate_hz


def interpolate_frames(track: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Linear interpolation of a ``(F, ...)`` float32 track at fractional frame positions.

    Args:
        track: ``(F, ...)`` samples at consecutive frames ``0..F-1``.
        f: fractional frame positions (any shape), already within ``[0, F - 1]``.

    Returns:
        ``f.shape + track.shape[1:]``: ``track[lo] * (1 - w) + track[lo + 1] * w`` with
        ``lo = floor(f)`` and ``w = f - lo`` in float32 (the last frame held).
    """
    lo = np.floor(f).astype(np.int64)
    hi = np.minimum(lo + 1, track.shape[0] - 1)
    w = (f - lo).astype(np.float32)
    w = w.reshape(w.shape + (1,) * (track.ndim - 1))
    return track[lo] * (1.0 - w) + track[hi] * w


@dataclass(frozen=True)
class StreamHistory:
    """The forecaster's input at one stream frame.

    Attributes:
        world: ``(T_hist, J, 3)`` float32 world positions in metres (what
            :class:`~manicast.forecast.protocol.WorldForecaster` takes).
        waist: ``(3,)`` float32 world position in metres of the waist at the newest frame.
        history: ``(T_hist, J, 3)`` float32 positions in metres relative to the waist at the newest
            frame (rotated when the config's heading is ``"canonical"``).
        origin: ``(3,)`` float32 world position of the local frame's origin, metres (the waist).
        rotation: ``(3, 3)`` float32 world-from-local rotation (``world = local @ R.T + origin``).
        time_s: stream time in seconds of the newest frame.
        frame: stream frame number of the newest frame.
        frames: ``(T_hist, 2)`` int64 stream frame numbers each model frame interpolates between.
        weights: ``(T_hist,)`` float32 weight of the second of them.
        waist_world: ``(T_hist, 3)`` float32 world positions in metres of the waist over the
            history (its last row is ``waist``), for a forecaster that takes the waist's own history
            (:class:`~manicast.forecast.protocol.WorldForecaster`'s ``waist_history_world``).
    """

    world: np.ndarray
    waist: np.ndarray
    history: np.ndarray
    origin: np.ndarray
    rotation: np.ndarray
    time_s: float
    frame: int
    frames: np.ndarray
    weights: np.ndarray
    waist_world: np.ndarray | None = None


class HistoryBuffer:
    """Streaming 120 -> 25 Hz history of the forecast joints (see the module docstring).

    Args:
        config: the window protocol (model rate, ``history`` frames, joints, waist, heading); its
            joints and waist must be among :data:`~manicast.runtime.interfaces.OBSERVATION_JOINTS`.
        stream_rate_hz: the stream's frame rate in Hz (its frame grid).
        max_gap_s: largest time in seconds between the two frames a model frame is interpolated
            between (default 0.025 s: up to two dropped frames at 120 Hz are bridged).

    Raises:
        ValueError: for joints the observations do not carry, a non-positive rate or ``max_gap_s``.
    """

    def __init__(
        self,
        config: WindowConfig | None = None,
        stream_rate_hz: float = MOCAP_RATE_HZ,
        max_gap_s: float = 0.025,
    ) -> None:
        self.config = config or WindowConfig()
        wanted = (*self.config.joints, self.config.waist)
        unknown = [name for name in wanted if name not in OBSERVATION_JOINTS]
        if unknown:
            raise ValueError(
                f"HistoryBuffer: joints {unknown} are not in an observation {OBSERVATION_JOINTS}"
            )
        if not stream_rate_hz > 0:
            raise ValueError(f"HistoryBuffer.stream_rate_hz must be > 0 Hz (got {stream_rate_hz!r})")
        if not max_gap_s > 0:
            raise ValueError(f"HistoryBuffer.max_gap_s must be > 0 s (got {max_gap_s!r})")
        self._index = np.array([OBSERVATION_JOINTS.index(name) for name in wanted], dtype=np.int64)
        self.stream_rate_hz = float(stream_rate_hz)
        self.max_gap_s = float(max_gap_s)
        self._offsets = history_offsets_s(self.config.history, self.config.model_rate_hz)
        self._frames: deque[tuple[int, float, int, np.ndarray, bool]] = deque()
        self.dropped_out_of_order = 0
        self.pushed = 0

    def reset(self) -> None:
        """Forget every frame (e.g. after the stream restarted); the next first frame is held again."""
        self._frames.clear()

    @property
    def newest_time_s(self) -> float | None:
        """Stream time in seconds of the newest accepted frame, or None."""
        return self._frames[-1][1] if self._frames else None

    def push(self, observation: HumanObservation) -> bool:
        """Add one frame; returns False (and counts it) when it is not newer than the newest frame."""
        t = float(observation.time_s)
        grid = int(round(t * self.stream_rate_hz))
        if self._frames and grid <= self._frames[-1][0]:
            self.dropped_out_of_order += 1
            return False
        joints = np.asarray(observation.joints, dtype=np.float32)[self._index]
        missing = bool(np.asarray(observation.missing, dtype=bool)[self._index].any())
        self._frames.append((grid, t, int(observation.frame), joints, missing))
        self.pushed += 1
        earliest = (t + self._offsets[0]) * self.stream_rate_hz
        while len(self._frames) > 1 and self._frames[1][0] <= earliest:
            self._frames.popleft()  # the frame before the earliest target time stays
        return True

    def _positions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``(lo, hi, w)`` buffer indices and weights of each model frame, or None across a hole."""
        grid = np.fromiter((f[0] for f in self._frames), dtype=np.int64, count=len(self._frames))
        f = (self._frames[-1][1] + self._offsets) * self.stream_rate_hz
        f = np.clip(f, float(grid[0]), float(grid[-1]))  # before the first frame: held
        pos = np.searchsorted(grid, f, side="right")
        lo = np.clip(pos - 1, 0, grid.size - 1)
        hi = np.minimum(lo + 1, grid.size - 1)
        span = grid[hi] - grid[lo]
        if span.max() > self.max_gap_s * self.stream_rate_hz + 1e-9:
            return None
        w = (f - grid[lo]) / np.maximum(span, 1)
        return lo, hi, w.astype(np.float32)

    def latest(self) -> StreamHistory | None:
        """The history ending at the newest frame, or None (no frame, a hole, or a missing joint)."""
        if not self._frames:
            return None
        picked = self._positions()
        if picked is None:
            return None
        lo, hi, w = picked
        used = np.unique(np.concatenate([lo, hi[w > 0]]))
        if any(self._frames[i][4] for i in used):
            return None
        track = np.stack([self._frames[i][3] for i in range(lo[0], hi[-1] + 1)])  # (n, J + 1, 3)
        wr = w[:, None, None]
        seq = track[lo - lo[0]] * (1.0 - wr) + track[hi - lo[0]] * wr  # (T_hist, J + 1, 3)
        world = seq[:, :-1].astype(np.float32)
        waist = np.asarray(self._frames[-1][3][-1], dtype=np.float32)
        local, origin, rotation = to_local(world[None], waist[None], self.config.heading)
        numbers = np.array([f[2] for f in self._frames], dtype=np.int64)
        return StreamHistory(
            world=world,
            waist=waist,
            history=local[0],
            origin=origin[0],
            rotation=rotation[0],
            time_s=float(self._frames[-1][1]),
            frame=int(self._frames[-1][2]),
            frames=np.stack([numbers[lo], numbers[hi]], axis=1),
            weights=w,
            waist_world=seq[:, -1].astype(np.float32),
        )
