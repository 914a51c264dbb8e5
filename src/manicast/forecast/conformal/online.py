"""Online conformal methods: adaptive conformal inference and quantile tracking, elementwise.

A split-conformal radius holds for test windows exchangeable with the calibration; a stream that
drifts away from it (another person, other data) needs a set that adapts as each truth arrives. Both
methods share :class:`OnlineConformal` (the elementwise state, truths that arrive late, a whole
forecast at a time or step by step) and differ in what they move: :class:`AdaptiveConformal` the
level (Gibbs and Candes 2021), :class:`QuantileTracker` the threshold itself (Angelopoulos, Candes
and Tibshirani 2023). They start from a :class:`~manicast.forecast.conformal.calibration.Calibration`'s
scores (:meth:`~manicast.forecast.conformal.calibration.Calibration.online`); the closed loop and the
live runtime drive them forecast by forecast, :mod:`~manicast.forecast.conformal.replay` over a
test set.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque

import numpy as np

from manicast.forecast.conformal.scores import VARIANTS, quantile_rank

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
