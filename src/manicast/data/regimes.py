"""Motion regimes of forecasting windows: the partner walking (locomotion) or staying put (in place).

A window's regime is set by its person's **waist speed over the window**: the horizontal (x-y)
distance the waist reference (``WaistLBack``, the hips in BVH) travels from the window's first
observed frame to its last forecast frame, divided by that time (``T_hist + T_fut - 1`` model
frames: 1.36 s at 25 Hz). The net displacement, not the path length, so swaying, bowing or turning
on the spot counts as in place.

**The threshold** (:data:`LOCOMOTION_MIN_SPEED_M_S`, 0.30 m/s) is the valley of that speed's
distribution over the windows of real recordings, measured with ``benchmarks/regime_threshold.py``
(stride 5 model frames, 0.05 m/s bins): Bandai Namco Research Motion Datasets 1 and 2 (3,076 BVH,
3.86 h) and CMU subjects 01 and 03 (18 ASF/AMC trials), 52,334 windows. The distribution is
bimodal: 27,727 windows below 0.05 m/s (in place) and a walking mode at 1.10-1.15 m/s (1,761); the
least populated bins between them are 0.25-0.30 and 0.30-0.35 m/s (211 windows each), whose shared
edge is the threshold. The valley is flat: 893 windows (1.7 %) lie between 0.2 and 0.4 m/s, so
nearby thresholds change little; 43 % of these windows are locomotion at 0.30 m/s.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from manicast.data.episode import Episode
from manicast.data.windows import WindowSet, resample_indices

#: Waist speed (m/s) from which a window counts as locomotion (see the module docstring).
LOCOMOTION_MIN_SPEED_M_S: float = 0.30
#: The regimes, in report order.
REGIMES: tuple[str, ...] = ("locomotion", "in_place")


def window_waist_speed(windows: WindowSet, episodes: Sequence[Episode]) -> np.ndarray:
    """Each window's waist speed over the window (see the module docstring).

    Args:
        windows: ``N`` windows made from ``episodes`` (``windows.episode`` indexes them, in order).
        episodes: the episodes, as passed to :func:`~manicast.data.windows.make_window_set`.

    Returns:
        ``(N,)`` float64 speeds in m/s.

    Raises:
        ValueError: if the windows do not come from these episodes (names differ) or a person has
            no waist joint.
    """
    names = [ep.name for ep in episodes]
    if list(windows.episode_names) != names:
        raise ValueError(
            f"window_waist_speed: windows come from episodes {windows.episode_names[:3]}..., "
            f"not from {names[:3]}..."
        )
    cfg = windows.config
    speed = np.zeros(len(windows), np.float64)
    keys = np.stack([windows.episode.astype(np.int64), np.unique(windows.person, return_inverse=True)[1]], 1)
    for e, p in np.unique(keys, axis=0):
        sel = np.flatnonzero((keys[:, 0] == e) & (keys[:, 1] == p))
        ep = episodes[int(e)]
        person = str(windows.person[sel[0]])
        if cfg.waist not in ep.joint_names:
            raise ValueError(f"{ep.source or ep.name}: person {person!r} has no {cfg.waist} joint")
        waist = ep.persons[person].positions[:, ep.joint_names.index(cfg.waist), :2].astype(np.float64)
        if cfg.resample == "linear":
            # model frames at exact times: the source frames nearest the window's first and last
            t_last = windows.time_s[sel]
            t_first = np.maximum(t_last - (cfg.history - 1) / cfg.model_rate_hz, 0.0)
            t_end = t_last + cfg.horizon / cfg.model_rate_hz
            first = np.clip(np.round(t_first * ep.rate_hz).astype(np.int64), 0, ep.num_frames - 1)
            end = np.clip(np.round(t_end * ep.rate_hz).astype(np.int64), 0, ep.num_frames - 1)
        else:
            idx = resample_indices(ep.num_frames, ep.rate_hz, cfg.model_rate_hz)
            # the model frame of each window's last observed frame, from its time (exact: time = idx / rate)
            last = np.searchsorted(idx, np.round(windows.time_s[sel] * ep.rate_hz).astype(np.int64))
            # (a source slower than 25 Hz repeats frames)
            first = idx[np.maximum(last - (cfg.history - 1), 0)]
            end = idx[np.minimum(last + cfg.horizon, idx.size - 1)]
        dt = (end - first) / ep.rate_hz
        speed[sel] = np.linalg.norm(waist[end] - waist[first], axis=-1) / np.maximum(dt, 1e-9)
    return speed


def regime_masks(speed: np.ndarray, threshold_m_s: float = LOCOMOTION_MIN_SPEED_M_S) -> dict[str, np.ndarray]:
    """``{"locomotion": (N,) bool, "in_place": (N,) bool}`` from waist speeds (m/s)."""
    moving = np.asarray(speed) >= threshold_m_s
    return {"locomotion": moving, "in_place": ~moving}
