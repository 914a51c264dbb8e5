"""A test set as the stream an online method sees: tracks in time order, truths as they arrive.

Offline, the windows of a split are replayed one (episode, person) track after another
(:func:`stream_tracks`); each forecast's truth reaches the method either whole, ``T_fut`` forecasts
later, or step by step as each step's pose exists (:func:`arrival_schedule`), as it would in the
closed loop. :func:`replay_online` says which truths fell inside the sets issued;
:func:`~manicast.forecast.conformal.coverage.adaptive_coverage` turns that into coverage.
"""

from __future__ import annotations

import numpy as np

from manicast.conventions import MODEL_RATE_HZ
from manicast.data.windows import WindowSet
from manicast.forecast.conformal.online import OnlineConformal, check_online


def stream_order(windows: WindowSet) -> np.ndarray:
    """Window indices in playback order: per (episode, person) track, by time; tracks one after another."""
    return np.lexsort((windows.time_s, windows.person, windows.episode))


def stream_tracks(windows: WindowSet) -> list[np.ndarray]:
    """:func:`stream_order` cut into its (episode, person) tracks: one index array per track, by time."""
    order = stream_order(windows)
    if order.size == 0:
        return []
    person = np.unique(windows.person[order], return_inverse=True)[1]
    episode = windows.episode[order]
    new = np.r_[True, (episode[1:] != episode[:-1]) | (person[1:] != person[:-1])]
    return np.split(order, np.flatnonzero(new)[1:])


def arrival_schedule(
    time_s: np.ndarray, horizon: int, rate_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """When each horizon step's truth of one track's forecasts arrives, as forecast positions.

    Step ``h`` of the forecast issued at ``time_s[k]`` is the pose at ``time_s[k] + (h + 1) / rate_hz``:
    it exists from then on, so the first forecast that may use it is the first one issued at or
    after that time (``1e-6`` s tolerance). Truths that arrive after the track's last forecast never
    arrive.

    Args:
        time_s: ``(n,)`` strictly increasing issue times of the track's forecasts, seconds.
        horizon: T_fut.
        rate_hz: model rate of the horizon steps, Hz.

    Returns:
        ``(k, h, bounds)``: the forecast and step of each truth that arrives, sorted by arrival, and
        ``bounds (n + 1,)``: the truths absorbed just before forecast ``p`` is issued are
        ``k[bounds[p]:bounds[p + 1]]``, ``h[...]`` (all of them with ``k < p``).

    Raises:
        ValueError: for times that do not increase.
    """
    t = np.asarray(time_s, dtype=np.float64)
    if t.ndim != 1 or (t.size > 1 and not np.all(np.diff(t) > 0)):
        raise ValueError(f"arrival_schedule: time_s must be (n,) strictly increasing seconds (got {t.shape})")
    due = t[:, None] + np.arange(1, horizon + 1)[None, :] / float(rate_hz)
    arrive = np.searchsorted(t, due - 1e-6, side="left")  # (n, horizon) forecast position
    k, h = np.nonzero(arrive < t.size)
    at = arrive[k, h]
    order = np.argsort(at, kind="stable")
    bounds = np.searchsorted(at[order], np.arange(t.size + 1), side="left")
    return k[order], h[order], bounds


def _replay_horizon(
    scores: np.ndarray,
    track: np.ndarray,
    online: OnlineConformal,
    sigma: np.ndarray | None,
    covered: np.ndarray,
) -> None:
    """One track, each forecast's whole truth ``T_fut`` forecasts late (stride 1: 1 s); fills ``covered``."""
    horizon = scores.shape[1]
    for i in track:
        radii = online.radii() if sigma is None else online.radii(scale=sigma[i])
        covered[i] = scores[i] <= radii
        online.issue(radii)
        online.observe_delayed(scores[i], delay=horizon)
    online.flush()  # a new person: no truth of the last one is pending


def _replay_per_step(
    scores: np.ndarray,
    track: np.ndarray,
    time_s: np.ndarray,
    rate_hz: float,
    online: OnlineConformal,
    sigma: np.ndarray | None,
    covered: np.ndarray,
) -> None:
    """One track, each step's truth as soon as it exists (:func:`arrival_schedule`); fills ``covered``."""
    k, h, bounds = arrival_schedule(time_s[track], scores.shape[1], rate_hz)
    issued = np.empty((len(track), *scores.shape[1:]))
    track_scores = scores[track]
    for p, i in enumerate(track):
        lo, hi = bounds[p], bounds[p + 1]
        if hi > lo:
            ks, hs = k[lo:hi], h[lo:hi]
            online.update_steps(hs, track_scores[ks, hs], issued[ks, hs])
        issued[p] = online.radii() if sigma is None else online.radii(scale=sigma[i])
        covered[i] = track_scores[p] <= issued[p]


def replay_online(
    scores: np.ndarray,
    windows: WindowSet,
    online: OnlineConformal,
    feedback: str = "horizon",
    sigma: np.ndarray | None = None,
    rate_hz: float = MODEL_RATE_HZ,
) -> np.ndarray:
    """Replay test windows through an online method; which truths fell inside the set issued.

    Tracks one after another (:func:`stream_tracks`), each with no truth of the previous one
    pending; ``online`` keeps its state across them.

    Args:
        scores: ``(N, T_fut, P)`` the windows' true scores, metres.
        windows: the same windows (episode, person, ``time_s`` of each).
        online: the method (its state is changed).
        feedback: ``"horizon"`` (each forecast's whole truth ``T_fut`` forecasts later) or
            ``"per_step"`` (:func:`arrival_schedule`).
        sigma: ``(N, T_fut, P)`` metres, each window's scale (normalised scores) or None.
        rate_hz: model rate of the horizon steps, Hz.

    Returns:
        ``(N, T_fut, P)`` bool, True where the truth lay inside the radius issued with its window.
    """
    check_online("aci", feedback)
    covered = np.zeros(scores.shape, dtype=bool)
    for track in stream_tracks(windows):
        if feedback == "horizon":
            _replay_horizon(scores, track, online, sigma, covered)
        else:
            _replay_per_step(scores, track, windows.time_s, rate_hz, online, sigma, covered)
    return covered
