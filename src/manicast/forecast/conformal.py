"""Calibrated forecast uncertainty: split conformal radii and adaptive conformal inference.

Any forecaster (CUR, CVM, a checkpoint) gets, from a calibration set of windows, a radius per
horizon step and joint such that the true future joint lies within that radius of the forecast
with probability at least ``1 - alpha`` (split conformal prediction; Vovk, Gammerman and Shafer,
*Algorithmic Learning in a Random World*, 2005; Lei et al., "Distribution-free predictive inference
for regression", JASA 2018).

Scores (nonconformity), per window ``i``, horizon step ``t`` and joint ``j``: the L2 error
``e[i, t, j]`` in metres (:func:`nonconformity`). With a ``hand_length`` the two hand tips are
scored like joints after the seven forecast joints (:data:`HAND_TIPS`, points ``j = 7, 8``): the
derived point ``wrist + hand_length * (wrist - elbow) / |wrist - elbow|`` of the forecast against
the same point of the truth, the far end of the planner's hand capsule.

* **Marginal** radii ``r[t, j]`` (per step and joint): the finite-sample conformal quantile of
  ``e[:, t, j]``, the ``k``-th smallest of the ``n`` calibration scores with
  ``k = ceil((n + 1)(1 - alpha))`` (:func:`conformal_quantile`). Guarantee, for a test window
  exchangeable with the calibration windows: ``P(e[t, j] <= r[t, j]) >= 1 - alpha`` for each
  ``(t, j)`` separately.
* **Whole horizon** (simultaneous): a scale ``s[t, j]`` (the mean calibration error of a disjoint
  half of the calibration episodes), the normalised score ``m_i = max_{t, j} e[i, t, j] / s[t, j]``
  and its conformal quantile ``q`` on the other half; radii ``q * s[t, j]``. Guarantee:
  ``P(e[t, j] <= q s[t, j] for every t and j) >= 1 - alpha`` (the whole 1 s future of every joint
  inside its ball at once). Fitting the scale on other episodes than the quantile keeps the
  scores exchangeable.
* Both are also computed on the transition windows alone (group ``"transition"``), which are
  harder than the average window.

**Normalised (locally weighted) scores** (``score="normalized"``; Papadopoulos et al. 2002/2008,
Lei et al. JASA 2018 sec. 5.2): the score is ``e[i, t, j] / sigma(x_i)[t, j]``, where the scale
``sigma`` is computed from the observed history ``x_i`` alone (:func:`history_features`: per point,
a constant, its recent speed and its peak speed over the 0.4 s history;
``sigma = c0 + c1 * recent + c2 * peak`` with non-negative coefficients per step and point, fitted by
least squares to the errors of one half of the calibration episodes, :func:`fit_sigma`). On the
other half, the conformal quantile ``q`` of the normalised scores (per step and point, or of their
maximum for the whole horizon); a forecast's radius is ``q * sigma(x)``: small while the partner is
still, large while they move. As the scale is fixed before the quantile half is scored, the
normalised scores of that half and of a test window are exchangeable, so the same finite-sample
guarantees hold: ``P(e[t, j] <= q[t, j] sigma(x)[t, j]) >= 1 - alpha`` (marginal over windows, not
conditional on the history), and the simultaneous one for the whole-horizon variant. Such a
calibration's stored radii are in units of ``sigma`` (:meth:`Calibration.radii` multiplies them
by ``sigma(history)``), and the adaptive version runs on the normalised scores.

**Exchangeability.** Windows at stride 1 overlap (35 frames each, shifted by one), so the scores of
one episode are dependent. Calibration uses whole episodes disjoint from the evaluation (the
``val`` split of a CoMaD directory, while evaluation uses ``test``), so a test window and the
calibration pool are exchangeable at the level of episodes when episodes are drawn alike; within
the pool the dependence only makes the quantile noisier (its effective sample size is closer to
the number of non-overlapping windows, reported as ``independent_windows``), not biased. The
``stride`` of the calibration windows is recorded.

**Online, adaptive** (:class:`AdaptiveConformal`): Gibbs and Candes, "Adaptive conformal inference
under distribution shift", NeurIPS 2021. The level is updated as each forecast's truth arrives
(1 s later): ``alpha_{t+1} = alpha_t + gamma (alpha - err_t)``, ``err_t = 1`` when the truth fell
outside the set issued at ``alpha_t``. Whatever the data do, the long-run miss rate satisfies
``|mean(err) - alpha| <= (max(alpha_1, 1 - alpha_1) + gamma) / (gamma T)`` (their Proposition 4.1;
with ``d`` forecasts issued before each truth arrives, ``(d + 1) gamma`` replaces ``gamma`` in the
numerator). :class:`QuantileTracker` tracks the score threshold itself (Angelopoulos, Candes and
Tibshirani, "Conformal PID control for time series prediction", NeurIPS 2023: quantile tracking,
the P term), ``q_{t+1} = q_t + eta (err_t - alpha)``. Both take their truths either a whole
forecast at a time, 1 s late, or horizon step by horizon step as each exists (per-step feedback:
step ``h`` is the pose ``(h + 1) / 25`` s ahead, :func:`arrival_schedule`).

A :class:`Calibration` saves as ``calibration.json`` (what it was calibrated on: data, split,
forecaster, levels, window and episode counts) plus ``radii.npz`` (the arrays, metres).
"""

from __future__ import annotations

import json
import logging
import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from manicast.conventions import MODEL_RATE_HZ
from manicast.data.windows import WindowSet
from manicast.skeleton import ELBOW_INDICES, FORECAST_JOINTS, WRIST_INDICES

logger = logging.getLogger(__name__)

#: Calibration groups: every window, and the transition windows alone.
GROUPS: tuple[str, ...] = ("all", "transition")
#: Radius variants: per step and joint, or simultaneous over the whole horizon.
VARIANTS: tuple[str, ...] = ("marginal", "whole_horizon")
#: The derived points scored after the forecast joints when a calibration has a hand length.
HAND_TIPS: tuple[str, ...] = ("LHandTip", "RHandTip")
#: File names of a saved calibration.
CALIBRATION_JSON = "calibration.json"
RADII_NPZ = "radii.npz"
#: Format version of a saved calibration.
FORMAT_VERSION = 1
#: Nonconformity scores: the L2 error in metres, or that error over a scale ``sigma(history)``.
SCORES: tuple[str, ...] = ("absolute", "normalized")
#: The features of the normalised score's scale, per scored point (:func:`history_features`).
SIGMA_FEATURES: tuple[str, ...] = ("one_m", "recent_speed_m_per_s", "peak_speed_m_per_s")
#: History intervals (model frames) averaged into the recent speed (2: the last 0.08 s at 25 Hz).
RECENT_INTERVALS: int = 2
#: Smallest scale ``sigma(history)``, metres (a still point at the first step).
MIN_SIGMA: float = 1e-3
#: Online conformal methods: adaptive conformal inference on the level, quantile tracking.
ONLINE_METHODS: tuple[str, ...] = ("aci", "quantile")
#: How truths reach an online method: a forecast's whole truth 1 s late, or step by step.
FEEDBACK: tuple[str, ...] = ("horizon", "per_step")
#: Default step of :class:`QuantileTracker`, a fraction of each element's largest calibration score
#: (chosen on generated data, docs/conformal.md "Choosing the step sizes").
QUANTILE_STEP: float = 0.05
#: Default ACI step of the closed loop, the live runtime and ``reproduce`` (Gibbs and Candes's own
#: 0.005 adapts too slowly for a stream of seconds), with :data:`ONLINE_FEEDBACK`: the setting with
#: the smallest mean |coverage - nominal| over 133-window pieces of other participants' generated
#: episodes (docs/conformal.md "Choosing the step sizes"; chosen there before any real motion was scored).
ACI_GAMMA: float = 0.05
#: Default feedback of the closed loop: step ``h``'s truth is used as soon as it exists.
ONLINE_FEEDBACK: str = "per_step"


def check_online(method: str, feedback: str, variant: str = "marginal") -> None:
    """Refuse an unknown online method or feedback, or per-step feedback of whole-horizon radii.

    Raises:
        ValueError: naming the value.
    """
    if method not in ONLINE_METHODS:
        raise ValueError(f"online conformal: method must be one of {ONLINE_METHODS} (got {method!r})")
    if feedback not in FEEDBACK:
        raise ValueError(f"online conformal: feedback must be one of {FEEDBACK} (got {feedback!r})")
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS} (got {variant!r})")
    if feedback == "per_step" and variant != "marginal":
        raise ValueError(
            "online conformal: per_step feedback needs the marginal variant (a whole-horizon miss "
            "is known only once every step's truth is)"
        )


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


@dataclass
class GroupCalibration:
    """Radii of one group of windows.

    Attributes:
        marginal: ``(A, T_fut, J)`` per-step-and-joint radii, metres, one per level.
        scale: ``(T_fut, J)`` normaliser of the whole-horizon score, metres.
        whole_quantile: ``(A,)`` conformal quantile of the normalised whole-horizon score.
        windows: calibration windows of the marginal radii.
        episodes: episodes they come from.
        scale_windows: windows of the scale half (whole-horizon variant).
        quantile_windows: windows of the quantile half (whole-horizon variant).
        independent_windows: non-overlapping windows among them (see :func:`independent_windows`).
        scores: ``(n, T_fut, J)`` the marginal calibration scores, metres (kept for the adaptive
            version, which needs every quantile).
        whole_scores: ``(m,)`` normalised whole-horizon scores of the quantile half.
        sigma_coef: ``(T_fut, J, F)`` coefficients of the scale ``sigma(history)`` (normalised
            scores, :func:`fit_sigma`), or None (absolute scores). With it, ``marginal``,
            ``scores`` and the whole-horizon radii are in units of ``sigma``, ``scale`` is ones and
            ``windows`` counts the quantile half.
        mean_sigma: ``(T_fut, J)`` mean ``sigma`` over the quantile half, metres (normalised only).
    """

    marginal: np.ndarray
    scale: np.ndarray
    whole_quantile: np.ndarray
    windows: int
    episodes: int
    scale_windows: int
    quantile_windows: int
    independent_windows: int
    scores: np.ndarray
    whole_scores: np.ndarray
    sigma_coef: np.ndarray | None = None
    mean_sigma: np.ndarray | None = None

    def whole_horizon(self) -> np.ndarray:
        """``(A, T_fut, J)`` whole-horizon radii, metres (units of ``sigma`` for normalised scores)."""
        return self.whole_quantile[:, None, None] * self.scale[None]

    def mean_radii(self, index: int, variant: str = "marginal") -> np.ndarray:
        """``(T_fut, J)`` radii in metres at level ``index``, averaged over the calibration windows."""
        radii = self.marginal[index] if variant == "marginal" else self.whole_horizon()[index]
        return radii if self.mean_sigma is None else radii * self.mean_sigma


@dataclass
class Calibration:
    """Split-conformal radii of one forecaster, and what they were calibrated on.

    Attributes:
        alphas: miss levels, ascending.
        groups: ``"all"`` and (when the data have any) ``"transition"`` -> :class:`GroupCalibration`.
        rate_hz: model rate of the horizon steps (step ``t`` is ``(t + 1) / rate_hz`` s ahead).
        info: provenance: data, split, forecaster, stride, counts.
    """

    alphas: tuple[float, ...]
    groups: dict[str, GroupCalibration]
    rate_hz: float = MODEL_RATE_HZ
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def forecaster(self) -> str:
        """Name of the calibrated forecaster."""
        return str(self.info.get("forecaster", ""))

    @property
    def horizon(self) -> int:
        """T_fut."""
        return int(self.groups["all"].scale.shape[0])

    @property
    def hand_length(self) -> float | None:
        """Hand length of the scored hand tips, metres (None: the seven joints only)."""
        value = self.info.get("hand_length_m")
        return None if value is None else float(value)

    @property
    def score(self) -> str:
        """``"absolute"`` (radii in metres) or ``"normalized"`` (radii ``q * sigma(history)``)."""
        return "absolute" if self.groups["all"].sigma_coef is None else "normalized"

    def sigma(self, history: np.ndarray, group: str = "all") -> np.ndarray:
        """The scale ``(N, T_fut, P)`` metres of histories ``(N, T_hist, 7, 3)`` (normalised scores).

        Raises:
            ValueError: for a calibration with absolute scores.
        """
        coef = self._group(group).sigma_coef
        if coef is None:
            raise ValueError(
                f"calibration of {self.forecaster!r}: absolute scores have no scale sigma(history)"
            )
        return sigma_of(coef, history_features(history, self.hand_length, self.rate_hz))

    def _group(self, group: str) -> GroupCalibration:
        if group not in self.groups:
            raise ValueError(
                f"calibration of {self.forecaster!r}: no group {group!r} (groups: {sorted(self.groups)})"
            )
        return self.groups[group]

    def scores(self, forecast: np.ndarray, future: np.ndarray) -> np.ndarray:
        """Scores ``(N, T_fut, P)`` of forecasts ``(N, T_fut, 7, 3)`` against truths, as calibrated.

        ``P`` is 7, or 9 when the calibration scores the hand tips (:func:`nonconformity`).
        """
        return nonconformity(forecast, future, self.hand_length)

    def _index(self, alpha: float) -> int:
        for i, a in enumerate(self.alphas):
            if abs(a - alpha) < 1e-9:
                return i
        raise ValueError(
            f"calibration of {self.forecaster!r}: alpha={alpha:g} was not calibrated "
            f"(levels: {[level_key(a) for a in self.alphas]})"
        )

    def radii(
        self, alpha: float, variant: str = "marginal", group: str = "all", history: np.ndarray | None = None
    ) -> np.ndarray:
        """``(T_fut, P)`` radii in metres at one calibrated level.

        ``P`` points: the 7 joints, then the 2 hand tips when :attr:`hand_length` is set. With
        normalised scores the radii are ``q * sigma(history)``: ``history`` ``(T_hist, 7, 3)`` gives
        ``(T_fut, P)``, ``(N, T_hist, 7, 3)`` gives ``(N, T_fut, P)`` (ignored for absolute scores).

        Raises:
            ValueError: for an uncalibrated level, an unknown variant, a missing group, or
                normalised scores without a history.
        """
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS} (got {variant!r})")
        g = self._group(group)
        i = self._index(alpha)
        radii = g.marginal[i] if variant == "marginal" else g.whole_horizon()[i]
        if g.sigma_coef is None:
            return radii
        if history is None:
            raise ValueError(
                f"calibration of {self.forecaster!r}: normalized scores: radii need the observed "
                f"history (T_hist, 7, 3) or (N, T_hist, 7, 3)"
            )
        hist = np.asarray(history, dtype=np.float64)
        single = hist.ndim == 3
        out = radii[None] * self.sigma(hist[None] if single else hist, group)
        return out[0] if single else out

    def adaptive(
        self,
        alpha: float,
        gamma: float = 0.005,
        variant: str = "marginal",
        group: str = "all",
        max_radius: float = math.inf,
    ) -> AdaptiveConformal:
        """An :class:`AdaptiveConformal` started from this calibration's scores at target ``alpha``."""
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS} (got {variant!r})")
        g = self.groups[group]
        if variant == "marginal":
            return AdaptiveConformal(g.scores, alpha, gamma, max_radius=max_radius)
        return AdaptiveConformal(g.whole_scores, alpha, gamma, scale=g.scale, max_radius=max_radius)

    def online(
        self,
        alpha: float,
        method: str = "aci",
        step: float | None = None,
        variant: str = "marginal",
        group: str = "all",
        max_radius: float = math.inf,
    ) -> OnlineConformal:
        """An online method (:data:`ONLINE_METHODS`) started from this calibration's scores.

        Args:
            alpha: target miss level.
            method: ``"aci"`` (:class:`AdaptiveConformal`, ``step`` is ``gamma``, default 0.005) or
                ``"quantile"`` (:class:`QuantileTracker`, default :data:`QUANTILE_STEP`).
            step: the method's step size.
            variant: ``"marginal"`` or ``"whole_horizon"``.
            group: calibration group.
            max_radius: cap of the issued radii, metres.
        """
        check_online(method, "horizon", variant)
        if method == "aci":
            return self.adaptive(alpha, 0.005 if step is None else step, variant, group, max_radius)
        g = self._group(group)
        eta = QUANTILE_STEP if step is None else step
        if variant == "marginal":
            return QuantileTracker(g.scores, alpha, eta, max_radius=max_radius)
        return QuantileTracker(g.whole_scores, alpha, eta, scale=g.scale, max_radius=max_radius)

    # ----------------------------------------------------------------------------- files
    def save(self, out_dir: str | Path) -> dict[str, Path]:
        """Write ``calibration.json`` and ``radii.npz`` into ``out_dir``; returns the paths."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {"alphas": np.asarray(self.alphas)}
        summary: dict[str, Any] = {}
        for name, g in self.groups.items():
            arrays[f"{name}/marginal"] = g.marginal
            arrays[f"{name}/scale"] = g.scale
            arrays[f"{name}/whole_quantile"] = g.whole_quantile
            arrays[f"{name}/scores"] = g.scores.astype(np.float32)
            arrays[f"{name}/whole_scores"] = g.whole_scores
            if g.sigma_coef is not None and g.mean_sigma is not None:
                arrays[f"{name}/sigma_coef"] = g.sigma_coef
                arrays[f"{name}/mean_sigma"] = g.mean_sigma
            summary[name] = {
                "windows": g.windows,
                "episodes": g.episodes,
                "scale_windows": g.scale_windows,
                "quantile_windows": g.quantile_windows,
                "independent_windows": g.independent_windows,
                "radii_m": {
                    level_key(a): {
                        "marginal_mean": float(g.mean_radii(i).mean()),
                        "marginal_final_step_max": float(g.mean_radii(i)[-1].max()),
                        "whole_horizon_mean": float(g.mean_radii(i, "whole_horizon").mean()),
                    }
                    for i, a in enumerate(self.alphas)
                },
            }
        meta = {
            "format_version": FORMAT_VERSION,
            "method": _METHODS[self.score],
            **self._score_meta(),
            "alphas": [level_key(a) for a in self.alphas],
            "rate_hz": self.rate_hz,
            "horizon": self.horizon,
            "groups": summary,
            **self.info,
        }
        paths = {"json": out / CALIBRATION_JSON, "arrays": out / RADII_NPZ}
        paths["json"].write_text(json.dumps(meta, indent=1), encoding="utf-8")
        np.savez_compressed(paths["arrays"], **arrays)  # type: ignore[arg-type]  # numpy's stub matches **kwds to allow_pickle
        return paths

    def _score_meta(self) -> dict[str, Any]:
        """The score's entries of ``calibration.json`` (none for absolute scores: files as before)."""
        if self.score == "absolute":
            return {}
        return {
            "score": self.score,
            "sigma_features": list(SIGMA_FEATURES),
            "recent_intervals": RECENT_INTERVALS,
        }

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a calibration directory written by :meth:`save` (or its ``calibration.json``).

        Raises:
            FileNotFoundError: when a file is missing; ValueError for a bad file.
        """
        path = Path(path)
        folder = path.parent if path.name == CALIBRATION_JSON else path
        meta_path, arrays_path = folder / CALIBRATION_JSON, folder / RADII_NPZ
        for p in (meta_path, arrays_path):
            if not p.is_file():
                raise FileNotFoundError(f"{p}: no such calibration file (write one with manicast calibrate)")
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as err:
            raise ValueError(f"{meta_path}: not valid JSON ({err})") from None
        if meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(
                f"{meta_path}: format_version: expected {FORMAT_VERSION} (got {meta.get('format_version')!r})"
            )
        with np.load(arrays_path) as data:
            arrays = {k: data[k] for k in data.files}
        alphas = tuple(float(a) for a in arrays["alphas"])
        groups = {}
        for name, counts in meta["groups"].items():
            groups[name] = GroupCalibration(
                marginal=arrays[f"{name}/marginal"],
                scale=arrays[f"{name}/scale"],
                whole_quantile=arrays[f"{name}/whole_quantile"],
                windows=int(counts["windows"]),
                episodes=int(counts["episodes"]),
                scale_windows=int(counts["scale_windows"]),
                quantile_windows=int(counts["quantile_windows"]),
                independent_windows=int(counts["independent_windows"]),
                scores=arrays[f"{name}/scores"].astype(np.float64),
                whole_scores=arrays[f"{name}/whole_scores"],
                sigma_coef=arrays.get(f"{name}/sigma_coef"),
                mean_sigma=arrays.get(f"{name}/mean_sigma"),
            )
        skip = {"format_version", "method", "alphas", "rate_hz", "horizon", "groups", "score"}
        skip |= {"sigma_features", "recent_intervals"}
        info = {k: v for k, v in meta.items() if k not in skip}
        return cls(alphas, groups, float(meta["rate_hz"]), info)


_METHODS = {
    "absolute": "split conformal; scores = L2 error per step and joint (metres)",
    "normalized": (
        "split conformal, normalised scores: L2 error / sigma(history) per step and point; "
        "sigma fitted on one half of the episodes, quantiles on the other; radii in units of sigma"
    ),
}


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


# ------------------------------------------------------------------------------------- coverage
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


# ------------------------------------------------------------------------------------ online
class OnlineConformal(ABC):
    """Shared part of the online conformal methods: elementwise sets, truths that arrive late.

    A state per score element (a ``(T_fut, P)`` array for per-step-and-point radii, a scalar for the
    whole-horizon score) sets the score threshold; each truth moves it (:meth:`_increment`, which
    depends on the miss alone, not on the state, so truths that arrive together can be applied in
    any order). Subclasses: :class:`AdaptiveConformal` (the level) and :class:`QuantileTracker`
    (the threshold itself).

    Truths reach it in one of two ways (:data:`FEEDBACK`): a whole forecast at once, ``T_fut``
    forecasts late (:meth:`issue` and :meth:`observe_delayed`, or :meth:`update`), or horizon step
    by horizon step as each step's truth exists (:meth:`update_steps`: step ``h`` of a forecast made
    at time ``t`` is the pose at ``t + (h + 1) / 25`` s, known from then on).

    Args:
        scores: ``(n, *shape)`` calibration scores (metres, or normalised with ``scale``).
        alpha: target miss level in (0, 1).
        scale: optional ``(T_fut, P)`` multiplier of a scalar normalised score (whole-horizon
            variant): radii are ``threshold * scale``.
        max_radius: cap of the issued radii, metres (``inf``: none). A truth outside a capped
            radius is a miss.
    """

    def __init__(
        self,
        scores: np.ndarray,
        alpha: float,
        scale: np.ndarray | None = None,
        max_radius: float = math.inf,
    ) -> None:
        scores = np.asarray(scores, dtype=np.float64)
        name = type(self).__name__
        if scores.ndim < 1 or scores.shape[0] < 2:
            raise ValueError(f"{name}: scores: need (n >= 2, ...) (got shape {scores.shape})")
        if not 0.0 < alpha < 1.0:
            raise ValueError(f"{name}: alpha={alpha!r} must lie in (0, 1)")
        if not max_radius > 0.0:
            raise ValueError(f"{name}: max_radius={max_radius!r} must be > 0")
        self.sorted = np.sort(scores, axis=0)
        self.n = scores.shape[0]
        self.alpha = float(alpha)
        self.scale = None if scale is None else np.asarray(scale, dtype=np.float64)
        self.max_radius = float(max_radius)
        #: Truths absorbed per score element, and how many of them were misses.
        self.counts = np.zeros(scores.shape[1:], dtype=np.int64)
        self.miss_counts = np.zeros(scores.shape[1:])
        self.updates = 0
        self._pending: deque[np.ndarray] = deque()
        self._scores: deque[np.ndarray] = deque()

    # -- the method: subclasses
    @abstractmethod
    def threshold(self) -> np.ndarray:
        """Score threshold of the set issued now (``inf`` where the set is the whole space)."""

    @abstractmethod
    def _increment(self, err: np.ndarray, rows: np.ndarray | None) -> None:
        """Move the state by the misses ``err`` (of the elements ``rows`` along the horizon, or all)."""

    @abstractmethod
    def bound(self, delay: int | np.ndarray = 0) -> float:
        """The method's bound on ``|miss_rate - alpha|`` after the truths so far (see the subclass)."""

    # -- shared
    def radii(self, scale: np.ndarray | None = None) -> np.ndarray:
        """Radii in metres of the set issued now (``(T_fut, P)``, or the scores' shape).

        Args:
            scale: ``(T_fut, P)`` metres multiplying the threshold in place of the constructor's
                ``scale``: the forecast's ``sigma(history)`` for normalised scores.
        """
        thr = self.threshold()
        factor = self.scale if scale is None else np.asarray(scale, dtype=np.float64)
        if factor is not None:
            thr = thr * factor
        return np.minimum(thr, self.max_radius)

    def update(self, score: np.ndarray, radii: np.ndarray | None = None) -> np.ndarray:
        """One step with the whole truth of the forecast issued with ``radii`` (default: now's).

        Args:
            score: the forecast's true score (same shape as one calibration score): metres for the
                per-step radii; for the whole-horizon variant, the ``(T_fut, P)`` errors in metres.
            radii: the radii that forecast was issued with (metres).

        Returns:
            ``err_t`` (1.0 where the truth fell outside), elementwise.
        """
        score = np.asarray(score, dtype=np.float64)
        radii = self.radii() if radii is None else np.asarray(radii, dtype=np.float64)
        if self.scale is not None:  # one miss for the whole horizon
            err = np.asarray(float(np.any(score > radii)))
        else:
            err = (score > radii).astype(np.float64)
        self._increment(err, None)
        self.counts += 1
        self.miss_counts += err
        self.updates += 1
        return err

    def update_steps(self, steps: np.ndarray, score: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Absorb the truths of single horizon steps (per-step feedback; per-step radii only).

        Args:
            steps: ``(m,)`` horizon step of each truth (0 is 1 / 25 s ahead); a step may repeat
                (truths of several forecasts).
            score: ``(m, P)`` the true scores of those steps, metres.
            radii: ``(m, P)`` the radii issued for them with their forecasts, metres.

        Returns:
            ``(m, P)`` misses (1.0 outside).

        Raises:
            ValueError: for the whole-horizon variant, whose miss needs every step's truth.
        """
        if self.scale is not None or self.counts.ndim != 2:
            raise ValueError(
                f"{type(self).__name__}: per-step feedback needs per-step radii (T_fut, P) "
                f"(got scores of shape {self.counts.shape}, whole horizon: {self.scale is not None})"
            )
        steps = np.asarray(steps, dtype=np.int64)
        err = (np.asarray(score, dtype=np.float64) > np.asarray(radii, dtype=np.float64)).astype(np.float64)
        self._increment(err, steps)
        np.add.at(self.counts, steps, 1)
        np.add.at(self.miss_counts, steps, err)
        self.updates += int(steps.size)
        return err

    def issue(self, radii: np.ndarray) -> None:
        """Remember the radii issued with a forecast whose truth arrives later (:meth:`observe_delayed`)."""
        self._pending.append(np.asarray(radii, dtype=np.float64))

    def observe_delayed(self, score: np.ndarray, delay: int) -> None:
        """Queue the truth of the newest issued forecast; update with those ``delay`` forecasts old.

        The closed loop learns a forecast's truth ``delay`` forecasts after issuing it. Scores
        wait in a queue beside their radii; once more than ``delay`` are pending, the oldest is
        scored.
        """
        self._scores.append(np.asarray(score, dtype=np.float64))
        while len(self._scores) > delay:
            self.update(self._scores.popleft(), self._pending.popleft())

    def flush(self) -> None:
        """Drop forecasts whose truth never arrives (end of a track)."""
        self._pending.clear()
        self._scores.clear()

    @property
    def miss_rate(self) -> float:
        """Share of misses among the truths absorbed so far, over all elements (NaN before the first)."""
        total = int(self.counts.sum())
        return float(self.miss_counts.sum()) / total if total else float("nan")

    def _per_element(self, delay: int | np.ndarray) -> np.ndarray | None:
        """``delay`` broadcast to the elements (one per horizon step along axis 0); None before a truth."""
        if self.counts.size == 0 or int(self.counts.min()) == 0:
            return None
        d = np.asarray(delay, dtype=np.float64)
        if d.ndim == 1:
            d = d.reshape(-1, *([1] * (self.counts.ndim - 1)))
        return np.broadcast_to(d, self.counts.shape)


class AdaptiveConformal(OnlineConformal):
    """Adaptive conformal inference (Gibbs and Candes, NeurIPS 2021), elementwise.

    Holds a level ``alpha_t`` per score element and issues the empirical ``1 - alpha_t`` quantile of
    the calibration scores (rank ``ceil((n + 1)(1 - alpha_t))``, the whole space when
    ``alpha_t <= 1 / (n + 1)``, empty when ``alpha_t >= 1``). After each truth,
    ``alpha_t += gamma (alpha - err_t)``.

    Args:
        scores: ``(n, *shape)`` calibration scores (metres, or normalised with ``scale``).
        alpha: target miss level in (0, 1).
        gamma: step size (Gibbs and Candes use 0.005; larger adapts faster, is noisier).
        scale: see :class:`OnlineConformal`.
        max_radius: see :class:`OnlineConformal`.
    """

    def __init__(
        self,
        scores: np.ndarray,
        alpha: float,
        gamma: float = 0.005,
        scale: np.ndarray | None = None,
        max_radius: float = math.inf,
    ) -> None:
        super().__init__(scores, alpha, scale, max_radius)
        if not gamma > 0.0:
            raise ValueError(f"AdaptiveConformal: gamma={gamma!r} must be > 0")
        self.gamma = float(gamma)
        self.alpha_t = np.full(self.counts.shape, self.alpha)

    def threshold(self) -> np.ndarray:
        """Score threshold at the current level (``inf`` where the set is the whole space)."""
        k = np.ceil((self.n + 1) * (1.0 - self.alpha_t) - 1e-12).astype(np.int64)
        value = np.take_along_axis(self.sorted, np.clip(k - 1, 0, self.n - 1)[None], axis=0)[0]
        value = np.where(k > self.n, np.inf, value)
        return np.where(k < 1, 0.0, value)

    def _increment(self, err: np.ndarray, rows: np.ndarray | None) -> None:
        if rows is None:
            self.alpha_t = self.alpha_t + self.gamma * (self.alpha - err)
        else:
            np.add.at(self.alpha_t, rows, self.gamma * (self.alpha - err))

    def bound(self, delay: int | np.ndarray = 0) -> float:
        """Bound on ``|miss rate - alpha|`` of each element after its ``T`` truths; the largest.

        Gibbs and Candes's Proposition 4.1, ``(max(alpha_1, 1 - alpha_1) + gamma) / (gamma T)``, for
        any sequence; when ``d`` forecasts are issued before a truth arrives (``d = T_fut`` with
        horizon feedback, ``d = h`` for step ``h`` with per-step feedback, stride 1) ``alpha_t`` can
        overshoot ``[0, 1]`` by ``(d + 1) gamma`` instead of ``gamma``, hence
        ``(max(alpha_1, 1 - alpha_1) + (d + 1) gamma) / (gamma T)``.

        Args:
            delay: ``d``, one number or one per horizon step ``(T_fut,)``.
        """
        d = self._per_element(delay)
        if d is None:
            return float("inf")
        lead = max(self.alpha, 1.0 - self.alpha)
        return float(np.max((lead + (d + 1) * self.gamma) / (self.gamma * self.counts)))


class QuantileTracker(OnlineConformal):
    """Conformal quantile tracking: the P part of conformal PID control, elementwise.

    Angelopoulos, Candes and Tibshirani, "Conformal PID control for time series prediction",
    NeurIPS 2023, sec. 2 (quantile tracking; their integral and scorecasting terms are not
    implemented). The score threshold itself is tracked,
    ``q_{t+1} = q_t + eta (err_t - alpha)``, started at the split-conformal quantile of the
    calibration scores at ``alpha``; the set issued is ``score <= max(q_t, 0)``. The step is scaled
    to the scores: ``eta = step * B_cal`` per element, ``B_cal`` the element's largest calibration
    score, so ``step`` is a fraction of the calibration scores' range.

    Bound (their Proposition 1, for any sequence of scores in ``[0, B]`` and ``q_1`` in
    ``[0, B]``): ``|miss rate - alpha| <= (B + eta) / (eta T)``; with truths ``delay`` forecasts
    late ``q_t`` can overshoot ``[0, B]`` by ``(delay + 1) eta`` instead of ``eta``, hence
    ``(B + (delay + 1) eta) / (eta T)`` (:meth:`bound`, with ``B`` the larger of the stream's
    largest score and the calibration's). With a finite ``max_radius`` it holds while the scores
    stay below it.

    Args:
        scores: ``(n, *shape)`` calibration scores (metres, or normalised with ``scale``).
        alpha: target miss level in (0, 1).
        step: ``eta`` as a fraction of each element's largest calibration score, > 0.
        scale: see :class:`OnlineConformal`.
        max_radius: see :class:`OnlineConformal`.
    """

    def __init__(
        self,
        scores: np.ndarray,
        alpha: float,
        step: float = QUANTILE_STEP,
        scale: np.ndarray | None = None,
        max_radius: float = math.inf,
    ) -> None:
        super().__init__(scores, alpha, scale, max_radius)
        if not step > 0.0:
            raise ValueError(f"QuantileTracker: step={step!r} must be > 0")
        self.step = float(step)
        k = min(quantile_rank(self.n, self.alpha), self.n)  # too few scores: start at the largest
        self.q_t = self.sorted[k - 1].copy()
        self.score_max = self.sorted[-1].copy()
        self.eta = self.step * np.maximum(self.score_max, 1e-9)

    def threshold(self) -> np.ndarray:
        """The tracked threshold, floored at 0 (a negative one issues the empty set: every truth misses)."""
        return np.maximum(self.q_t, 0.0)

    def _increment(self, err: np.ndarray, rows: np.ndarray | None) -> None:
        if rows is None:
            self.q_t = self.q_t + self.eta * (err - self.alpha)
        else:
            np.add.at(self.q_t, rows, self.eta[rows] * (err - self.alpha))

    def bound(self, delay: int | np.ndarray = 0, score_bound: np.ndarray | float | None = None) -> float:
        """``max`` over elements of ``(B + (d + 1) eta) / (eta T)`` (see the class docstring).

        Args:
            delay: ``d``, forecasts issued before a truth arrives (as :meth:`AdaptiveConformal.bound`),
                one number or one per horizon step ``(T_fut,)``.
            score_bound: the largest score of the stream, in the scores' units (normalised for
                normalised scores), elementwise or one number; ``B`` is the larger of it and the
                largest calibration score (default: the calibration's alone).
        """
        d = self._per_element(delay)
        if d is None:
            return float("inf")
        b = self.score_max if score_bound is None else np.maximum(self.score_max, score_bound)
        return float(np.max((b + (d + 1) * self.eta) / (self.eta * self.counts)))


# ------------------------------------------------------------------------- evaluation reports
def load_calibrations(paths: Sequence[str | Path]) -> dict[str, Calibration]:
    """Calibrations by forecaster name from calibration directories.

    Each path is a directory written by ``manicast calibrate`` or a directory of such directories.

    Raises:
        FileNotFoundError: a path holds no calibration; ValueError: two calibrations of one name.
    """
    out: dict[str, Calibration] = {}
    for path in paths:
        path = Path(path)
        if (path / CALIBRATION_JSON).is_file() or path.name == CALIBRATION_JSON:
            found = [path]
        else:
            found = sorted(p.parent for p in path.glob(f"*/{CALIBRATION_JSON}"))
        if not found:
            raise FileNotFoundError(f"{path}: --calibration: no {CALIBRATION_JSON} here or one level below")
        for folder in found:
            cal = Calibration.load(folder)
            if cal.forecaster in out:
                raise ValueError(f"{folder}: a second calibration of forecaster {cal.forecaster!r}")
            out[cal.forecaster] = cal
    return out


def evaluation_coverage(
    named_forecasters: Sequence[tuple[str, Any]],
    windows: WindowSet,
    calibrations: dict[str, Calibration],
    levels: Sequence[float],
    batch_size: int = 4096,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Empirical coverage of each calibrated model on evaluation windows.

    Args:
        named_forecasters: ``(table name, forecaster)`` pairs; a model is covered when a
            calibration carries its table name or its forecaster name.
        windows: evaluation windows (another split than the calibration's).
        calibrations: from :func:`load_calibrations`.
        levels: miss levels (each must be calibrated).
        batch_size: windows per forecaster call.

    Returns:
        ``model -> level string -> {"mean", "per_step" (T_fut fractions), "whole_horizon",
        "nominal", "windows", "transition": {...}, "calibrated_on": {...}}`` (marginal radii;
        ``whole_horizon`` is the simultaneous variant's share of windows entirely inside).
    """
    from manicast.forecast.evaluate import predict

    out: dict[str, dict[str, dict[str, Any]]] = {}
    for name, forecaster in named_forecasters:
        cal = calibrations.get(name) or calibrations.get(str(getattr(forecaster, "name", "")))
        if cal is None:
            logger.warning("coverage: no calibration of %r (calibrated: %s)", name, sorted(calibrations))
            continue
        scores = cal.scores(predict(forecaster, windows, batch_size), windows.future)
        history = windows.history if cal.score == "normalized" else None
        marginal = coverage_table(scores, cal, levels, "marginal", history=history)
        whole = coverage_table(scores, cal, levels, "whole_horizon", history=history)
        tr = windows.is_transition
        for level, entry in marginal.items():
            entry["whole_horizon"] = whole[level]["whole_horizon"]
            if cal.score != "absolute":
                entry["score"] = cal.score
            if tr.any() and "transition" in cal.groups:
                tr_history = None if history is None else history[tr]
                t = coverage_of(scores[tr], cal.radii(float(level), "marginal", "transition", tr_history))
                entry["transition"] = {"mean": t["mean"], "per_step": t["per_step"], "windows": t["windows"]}
            entry["calibrated_on"] = {
                k: cal.info.get(k) for k in ("data", "split", "forecaster", "windows") if k in cal.info
            }
        out[name] = marginal
    return out


def coverage_markdown(coverage: dict[str, dict[str, dict[str, Any]]], rate_hz: float = MODEL_RATE_HZ) -> str:
    """Coverage table: one row per (model, level), nominal, mean, min/max over steps, 0.2/0.6/1.0 s."""
    lines = [
        "| Model | alpha | nominal | mean | min step | max step | 0.2 s | 0.6 s | 1.0 s | whole horizon |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for model, levels in coverage.items():
        for level, e in levels.items():
            ps = e["per_step"]
            at = [ps[min(len(ps) - 1, max(0, round(s * rate_hz) - 1))] for s in (0.2, 0.6, 1.0)]
            cells = [e["nominal"], e["mean"], min(ps), max(ps), *at, e["whole_horizon"]]
            lines.append(f"| {model} | {level} | " + " | ".join(f"{100 * c:.1f}" for c in cells) + " |")
    return (
        "\n".join(lines)
        + "\n\nCoverage in % of (window, joint) pairs inside the marginal split-conformal radius per "
        "step; whole horizon: % of windows inside the simultaneous radii at every step and joint.\n"
    )


def check_calibration(
    forecaster: Any,
    windows: WindowSet,
    calibration: Calibration,
    gammas: Sequence[float] = (0.005, 0.05),
    variant: str = "marginal",
    batch_size: int = 4096,
    quantile_steps: Sequence[float] = (),
    feedbacks: Sequence[str] = ("horizon",),
) -> dict[str, Any]:
    """Split conformal's and the online methods' coverage of a calibration on other data (e.g. real motion).

    Args:
        forecaster: the calibrated forecaster.
        windows: the data to check on (its windows are replayed in time order per track online).
        calibration: the calibration.
        gammas: ACI step sizes to run.
        variant: ``"marginal"`` or ``"whole_horizon"``.
        batch_size: windows per forecaster call.
        quantile_steps: :class:`QuantileTracker` steps to run (fractions of the scores' range).
        feedbacks: :data:`FEEDBACK` modes to run each method with.

    Returns:
        ``{"windows", "tracks", "levels": {level: {"nominal", "split": {mean, per_step, miss},
        "adaptive": {gamma: {mean, per_step, miss}}, "online": {"METHOD/FEEDBACK/STEP": {mean,
        per_step, miss, truths, bound}}}}}`` (fractions; miss = 1 - coverage; ``adaptive`` is ACI
        with horizon feedback, when ``feedbacks`` holds it; :func:`adaptive_coverage` for the rest).
    """
    from manicast.forecast.evaluate import predict

    for feedback in feedbacks:
        check_online("aci", feedback, variant)
    scores = calibration.scores(predict(forecaster, windows, batch_size), windows.future)
    tracks = {(int(e), str(p)) for e, p in zip(windows.episode, windows.person, strict=True)}
    out: dict[str, Any] = {"windows": len(windows), "tracks": len(tracks), "variant": variant, "levels": {}}
    history = windows.history if calibration.score == "normalized" else None
    runs = [("aci", f, g) for f in feedbacks for g in gammas]
    runs += [("quantile", f, s) for f in feedbacks for s in quantile_steps]
    for alpha in calibration.alphas:
        split = coverage_of(scores, calibration.radii(alpha, variant, history=history))
        split_mean = split["mean"] if variant == "marginal" else split["whole_horizon"]
        entry: dict[str, Any] = {
            "nominal": 1.0 - alpha,
            "split": {"mean": split_mean, "per_step": split["per_step"], "miss": 1.0 - split_mean},
            "adaptive": {},
            "online": {},
        }
        for method, feedback, step in runs:
            a = adaptive_coverage(scores, windows, calibration, alpha, step, variant, "all", feedback, method)
            result = {"mean": a["mean"], "per_step": a["per_step"], "miss": 1 - a["mean"]}
            entry["online"][f"{method}/{feedback}/{step:g}"] = {
                **result,
                "truths": a["truths"],
                "bound": a["bound"],
            }
            if method == "aci" and feedback == "horizon":
                entry["adaptive"][f"{step:g}"] = result
        out["levels"][level_key(alpha)] = entry
    return out
