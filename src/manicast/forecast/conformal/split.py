"""Split-conformal calibration: radii with a finite-sample guarantee from a calibration window set.

:func:`calibrate` scores a forecaster on calibration windows (episodes disjoint from any
evaluation) and fits, per group of windows (all, and the transition windows alone), the marginal
and whole-horizon radii of absolute scores (:func:`calibrate_group`) or of normalised ones
(:func:`calibrate_group_normalized`: ``sigma`` on one half of the episodes, quantiles on the other).
The result is a :class:`~manicast.forecast.conformal.calibration.Calibration`; the method and its
guarantees: :mod:`manicast.forecast.conformal`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from manicast.data.windows import WindowSet
from manicast.forecast.conformal.calibration import Calibration, GroupCalibration
from manicast.forecast.conformal.scores import (
    HAND_TIPS,
    SCORES,
    conformal_quantile,
    fit_sigma,
    history_features,
    nonconformity,
    parse_alphas,
    sigma_of,
)
from manicast.skeleton import FORECAST_JOINTS

logger = logging.getLogger(__name__)


def independent_windows(windows: WindowSet) -> int:
    """Number of non-overlapping windows the calibration pool holds (its effective size).

    Per (episode, person) track, the time span of the window ends divided by the window length
    (35 model frames), at least one per track.
    """
    length_s = windows.config.length / windows.config.model_rate_hz
    total = 0
    keys = {(int(e), str(p)) for e, p in zip(windows.episode, windows.person, strict=True)}
    for ep, person in keys:
        mask = (windows.episode == ep) & (windows.person == person)
        span = float(windows.time_s[mask].max() - windows.time_s[mask].min())
        total += 1 + int(span // length_s)
    return total


def _halves(windows: WindowSet) -> tuple[np.ndarray, np.ndarray]:
    """Masks of two disjoint halves of the windows, by episode (by person track if one episode)."""
    episodes = np.unique(windows.episode)
    if len(episodes) >= 2:
        first = np.isin(windows.episode, episodes[::2])
    else:
        people = np.unique(windows.person)
        if len(people) >= 2:
            first = np.isin(windows.person, people[::2])
        else:  # one track: first half of its time
            first = windows.time_s <= np.median(windows.time_s)
    return first, ~first


def calibrate_group(scores: np.ndarray, windows: WindowSet, alphas: Sequence[float]) -> GroupCalibration:
    """Marginal and whole-horizon radii of one group (see the module docstring).

    Args:
        scores: ``(n, T_fut, J)`` scores of the group's windows, metres.
        windows: the same windows (episode and person of each, for the halves and counts).
        alphas: miss levels.
    """
    marginal = np.stack([conformal_quantile(scores, a) for a in alphas])
    first, second = _halves(windows)
    scale = scores[first].mean(axis=0)
    scale = np.maximum(scale, 1e-4)  # a joint that never moves (CUR on a still person): 0.1 mm
    whole = (scores[second] / scale[None]).max(axis=(1, 2))
    whole_q = np.array([float(conformal_quantile(whole, a)) for a in alphas])
    return GroupCalibration(
        marginal=marginal,
        scale=scale,
        whole_quantile=whole_q,
        windows=int(len(scores)),
        episodes=int(len(np.unique(windows.episode))),
        scale_windows=int(first.sum()),
        quantile_windows=int(second.sum()),
        independent_windows=independent_windows(windows),
        scores=scores,
        whole_scores=whole,
    )


def calibrate_group_normalized(
    scores: np.ndarray, features: np.ndarray, windows: WindowSet, alphas: Sequence[float]
) -> GroupCalibration:
    """Normalised-score radii of one group: ``sigma`` fitted on one half, quantiles on the other.

    Args:
        scores: ``(n, T_fut, P)`` scores of the group's windows, metres.
        features: ``(n, P, F)`` their :func:`history_features`.
        windows: the same windows (episodes for the halves and counts).
        alphas: miss levels.

    Returns:
        The group, its radii in units of ``sigma`` (see :class:`GroupCalibration`).
    """
    first, second = _halves(windows)
    coef = fit_sigma(scores[first], features[first])
    sigma = sigma_of(coef, features[second])
    normalised = scores[second] / sigma
    whole = normalised.max(axis=(1, 2))
    return GroupCalibration(
        marginal=np.stack([conformal_quantile(normalised, a) for a in alphas]),
        scale=np.ones(scores.shape[1:]),
        whole_quantile=np.array([float(conformal_quantile(whole, a)) for a in alphas]),
        windows=int(second.sum()),
        episodes=int(len(np.unique(windows.episode))),
        scale_windows=int(first.sum()),
        quantile_windows=int(second.sum()),
        independent_windows=independent_windows(windows.subset(second)),
        scores=normalised,
        whole_scores=whole,
        sigma_coef=coef,
        mean_sigma=sigma.mean(axis=0),
    )


def _groups(
    scores: np.ndarray, features: np.ndarray | None, windows: WindowSet, alphas: Sequence[float]
) -> dict[str, GroupCalibration]:
    """The ``all`` group and, with enough transition windows, the ``transition`` group."""

    def group_of(mask: np.ndarray) -> GroupCalibration:
        subset = windows if mask.all() else windows.subset(mask)
        if features is None:
            return calibrate_group(scores[mask], subset, alphas)
        return calibrate_group_normalized(scores[mask], features[mask], subset, alphas)

    groups = {"all": group_of(np.ones(len(windows), dtype=bool))}
    tr = windows.is_transition
    need = math.ceil(1.0 / min(alphas)) * 2 * (2 if features is not None else 1)
    if tr.sum() >= need:
        groups["transition"] = group_of(tr)
    elif tr.any():
        logger.warning(
            "calibrate: only %d transition windows (need %d for alpha=%g): no transition group",
            int(tr.sum()),
            need,
            min(alphas),
        )
    return groups


def calibrate(
    forecaster: Any,
    windows: WindowSet,
    alphas: Sequence[float] = (0.05, 0.1, 0.2),
    info: dict[str, Any] | None = None,
    batch_size: int = 4096,
    hand_length: float | None = None,
    score: str = "absolute",
) -> Calibration:
    """Split-conformal calibration of a forecaster on a calibration window set.

    Args:
        forecaster: any :class:`~manicast.forecast.protocol.Forecaster`.
        windows: calibration windows (episodes disjoint from any evaluation).
        alphas: miss levels in (0, 1).
        info: provenance to keep (data, split, ...); the forecaster's name and counts are added.
        batch_size: windows per forecaster call.
        hand_length: metres; when given, the two hand tips are calibrated too (:func:`hand_tips`;
            use the planner's ``HumanBodyConfig.hand_length``, whose hand capsules they bound).
        score: ``"absolute"`` (the L2 error, radii in metres) or ``"normalized"`` (the error over
            ``sigma(history)``, :func:`calibrate_group_normalized`; radii ``q * sigma(history)``).

    Raises:
        ValueError: too few windows for a level (overall or in a group), a bad level or score.
    """
    from manicast.forecast.evaluate import predict

    alphas = parse_alphas(alphas)
    if score not in SCORES:
        raise ValueError(f"calibrate: score must be one of {SCORES} (got {score!r})")
    if len(windows) == 0:
        raise ValueError("calibrate: no calibration windows")
    scores = nonconformity(predict(forecaster, windows, batch_size), windows.future, hand_length)
    features = None
    if score == "normalized":
        features = history_features(windows.history, hand_length, windows.config.model_rate_hz)
    groups = _groups(scores, features, windows, alphas)
    meta = dict(info or {})
    meta.update(
        {
            "forecaster": str(getattr(forecaster, "name", type(forecaster).__name__)),
            "heading": str(getattr(forecaster, "heading", "none")),
            "stride": int(windows.config.stride),
            "windows": int(len(windows)),
            "transition_windows": int(windows.is_transition.sum()),
            "hand_length_m": None if hand_length is None else float(hand_length),
            "points": [*FORECAST_JOINTS, *(HAND_TIPS if hand_length is not None else ())],
            "episodes": list(windows.episode_names),
        }
    )
    cal = Calibration(alphas, groups, float(windows.config.model_rate_hz), meta)
    logger.info(
        "calibrated %s (%s scores) on %d windows (%d episodes): mean radius at 1 s, alpha=%g: %.3f m",
        cal.forecaster,
        score,
        len(windows),
        groups["all"].episodes,
        alphas[len(alphas) // 2],
        float(groups["all"].mean_radii(len(alphas) // 2)[-1].mean()),
    )
    return cal
