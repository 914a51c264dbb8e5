"""Gap filling of motion-capture tracks: dropped markers interpolated linearly in time.

Used wherever a recorded person must be complete at every frame: the closed loop's playback
(:mod:`manicast.sim.playback`) and the tasks' ground truth from a recording (:mod:`manicast.tasks`).
"""

from __future__ import annotations

import numpy as np

from manicast.errors import DataError


def fill_gaps(positions: np.ndarray, missing: np.ndarray, where: str | None = None) -> np.ndarray:
    """Fill missing samples by linear interpolation in time, per joint and coordinate.

    Args:
        positions: ``(F, M, 3)`` metres.
        missing: ``(F, M)`` bool, True where a sample was not observed.
        where: source named in errors.

    Returns:
        ``(F, M, 3)`` float32 with every missing sample filled (ends held).

    Raises:
        DataError: if a joint is missing in every frame.
    """
    pos = np.array(positions, dtype=np.float64, copy=True)
    frames = np.arange(pos.shape[0])
    for j in range(pos.shape[1]):
        miss = missing[:, j]
        if not miss.any():
            continue
        seen = np.flatnonzero(~miss)
        if seen.size == 0:
            raise DataError(where, f"joint {j}", "never observed, cannot be replayed", int(miss.sum()))
        for c in range(3):
            pos[miss, j, c] = np.interp(frames[miss], seen, pos[seen, j, c])
    return pos.astype(np.float32)
