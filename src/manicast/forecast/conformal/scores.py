"""What is scored and how a quantile of scores becomes a radius: the vocabulary of every method.

Split calibration (:mod:`~manicast.forecast.conformal.split`), the online methods
(:mod:`~manicast.forecast.conformal.online`) and the coverage checks all start from the same scores,
so they live here, below all of them: the miss levels (:func:`parse_alphas`, :func:`level_key`),
the scored points (the seven forecast joints and, with a hand length, the two :func:`hand_tips`),
the L2 score (:func:`nonconformity`), its finite-sample quantile (:func:`conformal_quantile`), and
the scale ``sigma(history)`` of the normalised score (:func:`history_features`, :func:`fit_sigma`,
:func:`sigma_of`). The method and its guarantees: :mod:`manicast.forecast.conformal`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from manicast.conventions import MODEL_RATE_HZ
from manicast.skeleton import ELBOW_INDICES, FORECAST_JOINTS, WRIST_INDICES

#: Calibration groups: every window, and the transition windows alone.
GROUPS: tuple[str, ...] = ("all", "transition")
#: Radius variants: per step and joint, or simultaneous over the whole horizon.
VARIANTS: tuple[str, ...] = ("marginal", "whole_horizon")
#: The derived points scored after the forecast joints when a calibration has a hand length.
HAND_TIPS: tuple[str, ...] = ("LHandTip", "RHandTip")
#: Nonconformity scores: the L2 error in metres, or that error over a scale ``sigma(history)``.
SCORES: tuple[str, ...] = ("absolute", "normalized")
#: The features of the normalised score's scale, per scored point (:func:`history_features`).
SIGMA_FEATURES: tuple[str, ...] = ("one_m", "recent_speed_m_per_s", "peak_speed_m_per_s")
#: History intervals (model frames) averaged into the recent speed (2: the last 0.08 s at 25 Hz).
RECENT_INTERVALS: int = 2
#: Smallest scale ``sigma(history)``, metres (a still point at the first step).
MIN_SIGMA: float = 1e-3


def level_key(alpha: float) -> str:
    """The string a miss level is stored under (``0.1`` -> ``"0.1"``)."""
    return f"{float(alpha):g}"


def parse_alphas(text: str | Sequence[float]) -> tuple[float, ...]:
    """Miss levels from ``"0.05,0.1,0.2"`` (or a sequence), each in (0, 1), sorted, unique.

    Raises:
        ValueError: naming the bad value.
    """
    items = [t for t in text.split(",") if t.strip()] if isinstance(text, str) else list(text)
    out = set()
    for item in items:
        try:
            value = float(item)
        except ValueError:
            raise ValueError(f"alpha: {item!r} is not a number") from None
        if not 0.0 < value < 1.0:
            raise ValueError(f"alpha: {value!r} must lie in (0, 1)")
        out.add(value)
    if not out:
        raise ValueError("alpha: give at least one level, e.g. 0.05,0.1,0.2")
    return tuple(sorted(out))


def hand_tips(joints: np.ndarray, hand_length: float) -> np.ndarray:
    """The far ends of the hands, ``(..., 2, 3)`` metres, left then right.

    Each is ``wrist + hand_length * (wrist - elbow) / |wrist - elbow|`` (the norm floored at 1e-6 m),
    the far end of :meth:`manicast.robot.human_model.HumanCapsules.from_joints`' hand capsule.

    Args:
        joints: ``(..., 7, 3)`` positions in the order of ``FORECAST_JOINTS``, metres.
        hand_length: metres, >= 0.
    """
    joints = np.asarray(joints, dtype=np.float64)
    wrist = joints[..., list(WRIST_INDICES), :]
    forearm = wrist - joints[..., list(ELBOW_INDICES), :]
    norm = np.maximum(np.linalg.norm(forearm, axis=-1, keepdims=True), 1e-6)
    return wrist + float(hand_length) * forearm / norm


def scored_points(joints: np.ndarray, hand_length: float | None = None) -> np.ndarray:
    """The scored points: ``(..., 7, 3)`` joints, then the two :func:`hand_tips` with a ``hand_length``."""
    joints = np.asarray(joints, dtype=np.float64)
    if hand_length is None:
        return joints
    return np.concatenate((joints, hand_tips(joints, hand_length)), axis=-2)


def nonconformity(forecast: np.ndarray, future: np.ndarray, hand_length: float | None = None) -> np.ndarray:
    """L2 error per window, step and scored point (joints, and hand tips with a ``hand_length``).

    Args:
        forecast: ``(N, T_fut, J, 3)`` forecast positions, metres.
        future: ``(N, T_fut, J, 3)`` true positions, metres (same frame).
        hand_length: metres; when given, ``J`` must be 7 and the two :func:`hand_tips` are scored
            after the joints.

    Returns:
        ``(N, T_fut, J)`` float64 errors, metres (``(N, T_fut, 9)`` with a ``hand_length``).

    Raises:
        ValueError: if the shapes differ or a value is not finite.
    """
    forecast = np.asarray(forecast, dtype=np.float64)
    future = np.asarray(future, dtype=np.float64)
    if forecast.shape != future.shape or forecast.ndim != 4 or forecast.shape[-1] != 3:
        raise ValueError(
            f"nonconformity: forecast and future must both be (N, T_fut, J, 3) "
            f"(got {forecast.shape} and {future.shape})"
        )
    if hand_length is not None:
        if forecast.shape[2] != len(FORECAST_JOINTS) or not (math.isfinite(hand_length) and hand_length >= 0):
            raise ValueError(
                f"nonconformity: hand tips need the 7 forecast joints and a hand_length >= 0 m "
                f"(got {forecast.shape[2]} joints, hand_length={hand_length!r})"
            )
        forecast, future = scored_points(forecast, hand_length), scored_points(future, hand_length)
    scores = np.linalg.norm(forecast - future, axis=-1)
    if not np.isfinite(scores).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(scores))[0])
        raise ValueError(f"nonconformity: non-finite score at index {bad}")
    return scores


def quantile_rank(n: int, alpha: float) -> int:
    """The 1-based rank ``ceil((n + 1)(1 - alpha))`` of the conformal quantile among n scores."""
    return int(math.ceil((n + 1) * (1.0 - alpha) - 1e-12))


def conformal_quantile(scores: np.ndarray, alpha: float) -> np.ndarray:
    """Finite-sample split-conformal quantile along axis 0.

    Args:
        scores: ``(n, ...)`` calibration scores.
        alpha: miss level in (0, 1).

    Returns:
        ``(...)`` the ``ceil((n + 1)(1 - alpha))``-th smallest score of each column.

    Raises:
        ValueError: when ``n`` is too small for ``alpha`` (the rank exceeds ``n``: the set would be
            unbounded), naming both.
    """
    scores = np.asarray(scores, dtype=np.float64)
    n = scores.shape[0]
    k = quantile_rank(n, alpha)
    if k > n:
        raise ValueError(
            f"conformal_quantile: {n} calibration scores are too few for alpha={alpha:g} "
            f"(need at least {math.ceil(1.0 / alpha) - 1})"
        )
    return np.partition(scores, k - 1, axis=0)[k - 1]


def history_features(
    history: np.ndarray, hand_length: float | None, rate_hz: float = MODEL_RATE_HZ
) -> np.ndarray:
    """Features of the normalised score's scale, from the observed history alone.

    Args:
        history: ``(N, T_hist, 7, 3)`` observed joints in metres (any rigid frame: only speeds are used).
        hand_length: metres, as calibrated (the hand tips' features follow the joints'), or None.
        rate_hz: frame rate of the history (25 Hz).

    Returns:
        ``(N, P, 3)`` per scored point: 1, its mean speed over the last :data:`RECENT_INTERVALS`
        frame intervals and its largest speed over the history, m/s (:data:`SIGMA_FEATURES`).

    Raises:
        ValueError: for a history of another shape or too few frames.
    """
    history = np.asarray(history, dtype=np.float64)
    if (
        history.ndim != 4
        or history.shape[2:] != (len(FORECAST_JOINTS), 3)
        or history.shape[1] <= RECENT_INTERVALS
    ):
        raise ValueError(
            f"history_features: history must be (N, T_hist > {RECENT_INTERVALS}, 7, 3) metres "
            f"(got {history.shape})"
        )
    points = scored_points(history, hand_length)
    speed = np.linalg.norm(np.diff(points, axis=1), axis=-1) * float(rate_hz)  # (N, T_hist - 1, P)
    recent = speed[:, -RECENT_INTERVALS:].mean(axis=1)
    return np.stack((np.ones_like(recent), recent, speed.max(axis=1)), axis=-1)


def fit_sigma(scores: np.ndarray, features: np.ndarray) -> np.ndarray:
    """Non-negative least-squares fit of the scale ``sigma = features @ coef`` to the errors.

    Args:
        scores: ``(n, T_fut, P)`` errors, metres (the scale half of the calibration windows).
        features: ``(n, P, F)`` their :func:`history_features`.

    Returns:
        ``(T_fut, P, F)`` coefficients, each >= 0 (metres per unit of the feature).
    """
    from scipy.optimize import nnls

    n, horizon, points = scores.shape
    if features.shape[:2] != (n, points):
        raise ValueError(f"fit_sigma: features {features.shape} do not match scores {scores.shape}")
    coef = np.zeros((horizon, points, features.shape[-1]))
    for j in range(points):
        design = features[:, j]
        for t in range(horizon):
            coef[t, j] = nnls(design, scores[:, t, j])[0]
    return coef


def sigma_of(coef: np.ndarray, features: np.ndarray) -> np.ndarray:
    """The scale ``(N, T_fut, P)`` metres of histories' ``features (N, P, F)``, >= :data:`MIN_SIGMA`."""
    return np.maximum(np.einsum("npf,tpf->ntp", features, coef), MIN_SIGMA)
