"""The paper's non-learned forecasters: CUR, CVM, FUT (oracle) and WORST (an occupancy).

All work in whatever frame the history is given in (they commute with translations and rotations),
so their ``heading`` is ``"none"``.
"""

from __future__ import annotations

import numpy as np

from manicast.conventions import HORIZON_FRAMES
from manicast.data.windows import WindowSet
from manicast.forecast.protocol import check_history
from manicast.skeleton import ELBOW_INDICES, SHOULDER_INDICES, WRIST_INDICES


def _check_horizon(horizon: int) -> int:
    if not isinstance(horizon, int) or horizon < 1:
        raise ValueError(f"horizon must be a positive int of frames (got {horizon!r})")
    return horizon


class CurrentPose:
    """CUR: the last observed pose held for the whole horizon.

    Args:
        horizon: forecast frames ``T_fut``.
    """

    name = "cur"
    heading = "none"

    def __init__(self, horizon: int = HORIZON_FRAMES) -> None:
        self.horizon = _check_horizon(horizon)

    def forecast(self, history: np.ndarray) -> np.ndarray:
        """``(B, T_hist, J, 3)`` metres -> ``(B, T_fut, J, 3)``: the last frame repeated."""
        history = check_history(history)
        return np.repeat(history[:, -1:], self.horizon, axis=1)


class ConstantVelocity:
    """CVM: each joint keeps the mean velocity of the observed history (paper, Sec. 5.1).

    The velocity is ``(last - first) / intervals`` per frame. With the default ``intervals =
    T_hist - 1`` it is the true mean velocity over the 0.36 s spanned by the 10 frames at 25 Hz. The
    authors' evaluation script divides by ``T_hist`` instead (``intervals=10``), a 10 % slower
    extrapolation; pass that to reproduce its numbers.

    Args:
        horizon: forecast frames ``T_fut``.
        intervals: frame intervals the displacement is divided by (``None``: ``T_hist - 1``).
    """

    name = "cvm"
    heading = "none"

    def __init__(self, horizon: int = HORIZON_FRAMES, intervals: int | None = None) -> None:
        self.horizon = _check_horizon(horizon)
        if intervals is not None and (not isinstance(intervals, int) or intervals < 1):
            raise ValueError(f"intervals must be a positive int or None (got {intervals!r})")
        self.intervals = intervals
        self._steps = np.arange(1, self.horizon + 1, dtype=np.float32)[None, :, None, None]

    def forecast(self, history: np.ndarray) -> np.ndarray:
        """``(B, T_hist, J, 3)`` metres -> ``(B, T_fut, J, 3)`` linear extrapolation."""
        history = check_history(history)
        if history.shape[1] < 2:
            raise ValueError(f"CVM needs at least 2 history frames (got shape {history.shape})")
        intervals = self.intervals or history.shape[1] - 1
        velocity = (history[:, -1] - history[:, 0]) / np.float32(intervals)  # (B, J, 3) per frame
        return history[:, -1:] + self._steps * velocity[:, None]


class RecordedFuture:
    """FUT: the recorded future, an oracle for evaluation and closed-loop upper bounds.

    It can only answer for histories it has seen: :meth:`forecast_windows` returns a window set's own
    future, and :meth:`forecast` looks each history up (exact match) among the windows given at
    construction.

    Args:
        windows: the windows whose futures are known.
    """

    name = "fut"
    heading = "none"

    def __init__(self, windows: WindowSet) -> None:
        self.windows = windows
        self._index: dict[bytes, int] = {}
        self._ambiguous: set[bytes] = set()
        for i, key in enumerate(self._keys(windows.history)):
            if key in self._index and not np.array_equal(windows.future[self._index[key]], windows.future[i]):
                self._ambiguous.add(key)
            self._index.setdefault(key, i)

    @staticmethod
    def _keys(history: np.ndarray) -> list[bytes]:
        arr = np.ascontiguousarray(history, dtype=np.float32)
        return [row.tobytes() for row in arr]

    def forecast_windows(self, windows: WindowSet) -> np.ndarray:
        """The recorded futures ``(N, T_fut, J, 3)`` of ``windows`` (local frame, metres)."""
        return windows.future.copy()

    def forecast(self, history: np.ndarray) -> np.ndarray:
        """Recorded futures of known histories ``(B, T_hist, J, 3)`` -> ``(B, T_fut, J, 3)``.

        Raises:
            ValueError: if a history is not among the known windows, or is shared by windows with
                different futures.
        """
        history = check_history(history)
        rows = []
        for b, key in enumerate(self._keys(history)):
            if key not in self._index:
                raise ValueError(f"FUT: history[{b}] is not one of the {len(self.windows)} known windows")
            if key in self._ambiguous:
                raise ValueError(f"FUT: history[{b}] is shared by windows with different recorded futures")
            rows.append(self._index[key])
        return self.windows.future[np.asarray(rows, dtype=np.int64)].copy()


def arm_length(history: np.ndarray) -> np.ndarray:
    """Longest arm (shoulder-elbow plus elbow-wrist) per window, median over the history frames.

    Args:
        history: ``(B, T_hist, J, 3)`` positions in metres, joints of
            :data:`~manicast.skeleton.FORECAST_JOINTS`.

    Returns:
        ``(B,)`` float32 arm lengths in metres.
    """
    history = check_history(history)
    shoulder = history[:, :, list(SHOULDER_INDICES)]
    elbow = history[:, :, list(ELBOW_INDICES)]
    wrist = history[:, :, list(WRIST_INDICES)]
    length = np.linalg.norm(elbow - shoulder, axis=-1) + np.linalg.norm(wrist - elbow, axis=-1)  # (B, T, 2)
    return np.median(length, axis=1).max(axis=1).astype(np.float32)


def worst_case_spheres(history: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """WORST's occupancy: two spheres of arm length centred at the shoulders (paper, Sec. 5.1).

    Everything the arms can reach in the horizon lies inside them (the torso is assumed to stay).

    Args:
        history: ``(B, T_hist, J, 3)`` positions in metres (any frame; the spheres are in the same
            frame), joints of :data:`~manicast.skeleton.FORECAST_JOINTS`.

    Returns:
        ``(centres, radius)``: ``(B, 2, 3)`` float32 left and right shoulder positions at the last
        observed frame, and ``(B,)`` float32 radius in metres (the longest arm).
    """
    history = check_history(history)
    centres = history[:, -1, list(SHOULDER_INDICES)].copy()
    return centres, arm_length(history)


class WorstCase:
    """WORST: the conservative model, an occupancy rather than a pose forecast.

    The planner consumes :meth:`occupancy`; :meth:`forecast` gives a nominal pose (the current pose
    held) for code that needs one. It has no displacement errors of its own, so the evaluation leaves
    it out of the ADE/FDE tables, as the paper does (``pose_forecast = False``).

    Args:
        horizon: forecast frames ``T_fut`` of the nominal pose.
    """

    name = "worst"
    heading = "none"
    pose_forecast = False

    def __init__(self, horizon: int = HORIZON_FRAMES) -> None:
        self._nominal = CurrentPose(horizon)

    def forecast(self, history: np.ndarray) -> np.ndarray:
        """Nominal pose: ``(B, T_hist, J, 3)`` -> ``(B, T_fut, J, 3)`` (the last frame held)."""
        return self._nominal.forecast(history)

    def occupancy(self, history: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(centres (B, 2, 3), radius (B,))`` in metres; see :func:`worst_case_spheres`."""
        return worst_case_spheres(history)
