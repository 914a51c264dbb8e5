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

One concept per module (each imports only those above it in this list):

* :mod:`~manicast.forecast.conformal.scores`: miss levels, the scored points (joints, hand tips),
  the L2 score, its finite-sample quantile, the normalised score's scale ``sigma(history)``.
* :mod:`~manicast.forecast.conformal.online`: :class:`OnlineConformal` and its two methods,
  :class:`AdaptiveConformal` (ACI) and :class:`QuantileTracker`.
* :mod:`~manicast.forecast.conformal.replay`: a test set replayed as a stream (tracks in time
  order, :func:`arrival_schedule`, :func:`replay_online`).
* :mod:`~manicast.forecast.conformal.calibration`: the :class:`Calibration` record, its radii, the
  online methods started from it, its files (:func:`load_calibrations`).
* :mod:`~manicast.forecast.conformal.split`: :func:`calibrate`, the split-conformal fit.
* :mod:`~manicast.forecast.conformal.coverage`: :func:`coverage_of`, :func:`coverage_table`,
  :func:`adaptive_coverage`.
* :mod:`~manicast.forecast.conformal.report`: :func:`evaluation_coverage`,
  :func:`check_calibration`, :func:`coverage_markdown` (``eval forecast``, ``calibrate --check``).

Every public name is importable from ``manicast.forecast.conformal`` itself, as before the split.
"""

from manicast.forecast.conformal.calibration import (
    CALIBRATION_JSON,
    FORMAT_VERSION,
    RADII_NPZ,
    Calibration,
    GroupCalibration,
    load_calibrations,
)
from manicast.forecast.conformal.coverage import (
    adaptive_coverage,
    coverage_of,
    coverage_table,
)
from manicast.forecast.conformal.online import (
    ACI_GAMMA,
    FEEDBACK,
    ONLINE_FEEDBACK,
    ONLINE_METHODS,
    QUANTILE_STEP,
    AdaptiveConformal,
    OnlineConformal,
    QuantileTracker,
    check_online,
)
from manicast.forecast.conformal.replay import (
    arrival_schedule,
    replay_online,
    stream_order,
    stream_tracks,
)
from manicast.forecast.conformal.report import (
    check_calibration,
    coverage_markdown,
    evaluation_coverage,
)
from manicast.forecast.conformal.scores import (
    GROUPS,
    HAND_TIPS,
    MIN_SIGMA,
    RECENT_INTERVALS,
    SCORES,
    SIGMA_FEATURES,
    VARIANTS,
    conformal_quantile,
    fit_sigma,
    hand_tips,
    history_features,
    level_key,
    nonconformity,
    parse_alphas,
    quantile_rank,
    scored_points,
    sigma_of,
)
from manicast.forecast.conformal.split import (
    calibrate,
    calibrate_group,
    calibrate_group_normalized,
    independent_windows,
)

__all__ = [
    "ACI_GAMMA",
    "AdaptiveConformal",
    "CALIBRATION_JSON",
    "Calibration",
    "FEEDBACK",
    "FORMAT_VERSION",
    "GROUPS",
    "GroupCalibration",
    "HAND_TIPS",
    "MIN_SIGMA",
    "ONLINE_FEEDBACK",
    "ONLINE_METHODS",
    "OnlineConformal",
    "QUANTILE_STEP",
    "QuantileTracker",
    "RADII_NPZ",
    "RECENT_INTERVALS",
    "SCORES",
    "SIGMA_FEATURES",
    "VARIANTS",
    "adaptive_coverage",
    "arrival_schedule",
    "calibrate",
    "calibrate_group",
    "calibrate_group_normalized",
    "check_calibration",
    "check_online",
    "conformal_quantile",
    "coverage_markdown",
    "coverage_of",
    "coverage_table",
    "evaluation_coverage",
    "fit_sigma",
    "hand_tips",
    "history_features",
    "independent_windows",
    "level_key",
    "load_calibrations",
    "nonconformity",
    "parse_alphas",
    "quantile_rank",
    "replay_online",
    "scored_points",
    "sigma_of",
    "stream_order",
    "stream_tracks",
]
