"""Coverage: the share of truths inside the radii, split conformal's and the online methods'.

:func:`coverage_of` and :func:`coverage_table` measure a fixed set of radii on test scores;
:func:`adaptive_coverage` replays the test windows through an online method
(:mod:`~manicast.forecast.conformal.replay`) and reports its long-run coverage beside split
conformal's, with the method's bound on the miss rate. The reports of ``eval forecast`` and
``calibrate --check`` are built on these (:mod:`~manicast.forecast.conformal.report`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from manicast.data.windows import WindowSet
from manicast.forecast.conformal.calibration import Calibration
from manicast.forecast.conformal.online import (
    AdaptiveConformal,
    OnlineConformal,
    QuantileTracker,
    check_online,
)
from manicast.forecast.conformal.replay import replay_online, stream_tracks
from manicast.forecast.conformal.scores import level_key
from manicast.skeleton import FORECAST_JOINTS


def coverage_of(scores: np.ndarray, radii: np.ndarray) -> dict[str, Any]:
    """Empirical coverage of radii on test scores.

    Args:
        scores: ``(N, T_fut, J)`` test errors, metres.
        radii: ``(T_fut, J)`` radii, metres, or ``(N, T_fut, J)`` one set per window (normalised scores).

    Returns:
        ``{"mean": fraction, "per_step": [T_fut fractions], "whole_horizon": fraction,
        "windows": N}``: per step the share of (window, joint) pairs inside (the 7 joints), the
        mean over steps, and the share of windows whose whole horizon lies inside at once (every
        scored point). With hand-tip scores (9 points) also ``"hand_tips": {"mean", "per_step"}``.
    """
    radii = np.asarray(radii)
    inside = np.asarray(scores) <= (radii[None] if radii.ndim == 2 else radii)
    j = len(FORECAST_JOINTS)
    per_step = inside[..., :j].mean(axis=(0, 2))
    out: dict[str, Any] = {
        "mean": float(per_step.mean()),
        "per_step": [float(x) for x in per_step],
        "whole_horizon": float(inside.all(axis=(1, 2)).mean()),
        "windows": int(len(inside)),
    }
    if inside.shape[2] > j:
        tips = inside[..., j:].mean(axis=(0, 2))
        out["hand_tips"] = {"mean": float(tips.mean()), "per_step": [float(x) for x in tips]}
    return out


def coverage_table(
    scores: np.ndarray,
    calibration: Calibration,
    levels: Sequence[float],
    variant: str = "marginal",
    group: str = "all",
    history: np.ndarray | None = None,
) -> dict[str, dict[str, Any]]:
    """``level string -> coverage_of(...)`` of a calibration on test scores (see :func:`coverage_of`).

    ``history`` ``(N, T_hist, 7, 3)`` metres: the test windows' observed joints (needed for
    normalised scores). Each entry also carries ``"nominal"`` (``1 - alpha``) and ``"variant"``.
    """
    out = {}
    for alpha in levels:
        entry = coverage_of(scores, calibration.radii(alpha, variant, group, history))
        entry["nominal"] = 1.0 - float(alpha)
        entry["variant"] = variant
        out[level_key(alpha)] = entry
    return out


def _stream_bound(
    online: OnlineConformal, scores: np.ndarray, sigma: np.ndarray | None, delay: int | np.ndarray
) -> float:
    """The online method's bound after the replay (the tracker's ``B``: the stream's largest score)."""
    if isinstance(online, QuantileTracker):
        if online.scale is not None:  # whole horizon: the largest normalised maximum
            unit = online.scale[None] if sigma is None else sigma
            return online.bound(delay, float((scores / unit).max(axis=(1, 2)).max()))
        normalised = scores if sigma is None else scores / sigma
        return online.bound(delay, normalised.max(axis=0))
    return online.bound(delay)


def adaptive_coverage(
    scores: np.ndarray,
    windows: WindowSet,
    calibration: Calibration,
    alpha: float,
    gamma: float = 0.005,
    variant: str = "marginal",
    group: str = "all",
    feedback: str = "horizon",
    method: str = "aci",
) -> dict[str, Any]:
    """Long-run coverage of an online conformal method on a stream of test windows.

    The windows are replayed in time order per track (:func:`stream_order`), each track starting
    with no truth of the previous one pending (the method's state carries over: long-run
    coverage of the whole stream). ``feedback="horizon"``: the truth of each forecast
    arrives ``T_fut`` forecasts later (1 s at stride 1) and updates every step at once;
    ``"per_step"``: step ``h``'s truth updates step ``h`` from the first forecast issued
    ``(h + 1) / 25`` s or more after it (:func:`arrival_schedule`; marginal variant only). With
    normalised scores the state adapts on the normalised score and each window's radii are the
    threshold times its ``sigma(history)`` (``windows.history``).

    Args:
        scores: ``(N, T_fut, P)`` the windows' true scores, metres.
        windows: the same windows (episode, person and time of each).
        calibration: the calibration the method starts from.
        alpha: target miss level.
        gamma: step size: ACI's ``gamma``, or the tracker's ``step`` (a fraction of each element's
            largest calibration score, :class:`QuantileTracker`).
        variant: ``"marginal"`` or ``"whole_horizon"``.
        group: calibration group.
        feedback: one of :data:`FEEDBACK`.
        method: one of :data:`ONLINE_METHODS`.

    Returns:
        ``{"mean": coverage, "per_step": [...], "split_mean": ..., "windows": N, "gamma": gamma,
        "method", "feedback", "truths": truths absorbed per score element (the ``T`` of the bound),
        "tracks", "bound": the method's bound on ``|miss rate - alpha|`` after the stream (per
        element, the largest; with a ``T_fut``-forecast delay for horizon feedback; None when an
        element got no truth),
        "final_alpha_mean" (ACI) or "final_threshold_mean" (tracker)}`` (per-step coverage of the 7
        joints for the marginal variant; for whole horizon ``per_step`` is the share of windows
        inside at each step).
    """
    check_online(method, feedback, variant)
    normalized = calibration.score == "normalized"
    sigma = calibration.sigma(windows.history, group) if normalized else None
    online = calibration.online(alpha, method, gamma, variant, group)
    covered = replay_online(scores, windows, online, feedback, sigma, calibration.rate_hz)
    tracks = stream_tracks(windows)
    delay = scores.shape[1] if feedback == "horizon" else np.arange(scores.shape[1])
    bound = _stream_bound(online, scores, sigma, delay)
    per_step = covered[..., : len(FORECAST_JOINTS)].mean(axis=(0, 2))  # joints (hand tips excluded)
    split = coverage_of(
        scores, calibration.radii(alpha, variant, group, windows.history if normalized else None)
    )
    out: dict[str, Any] = {
        "mean": float(per_step.mean()) if variant == "marginal" else float(covered.all(axis=(1, 2)).mean()),
        "per_step": [float(x) for x in per_step],
        "split_mean": split["mean"] if variant == "marginal" else split["whole_horizon"],
        "windows": int(len(scores)),
        "tracks": len(tracks),
        "gamma": gamma,
        "variant": variant,
        "method": method,
        "feedback": feedback,
        "truths": int(online.counts.reshape(-1)[0]),
        "bound": bound if math.isfinite(bound) else None,  # None: an element got no truth
    }
    if isinstance(online, QuantileTracker):
        out["final_threshold_mean"] = float(np.mean(online.q_t))
    elif isinstance(online, AdaptiveConformal):
        out["final_alpha_mean"] = float(np.mean(online.alpha_t))
    return out
