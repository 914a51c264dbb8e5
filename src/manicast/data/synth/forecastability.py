"""Forecastability statistics: how much a 0.4 s history tells about the next second of motion.

These are data statistics (nothing is learned), computed per task where the episodes carry one, so
generated data can be set against real recordings (KTH handover, CMU) on the properties that decide
whether a learned forecaster can beat holding the current pose:

* **Onset predictability** (:func:`onset_auc`). Every 25 Hz window of the paper's protocol (10
  frames = 0.4 s observed, 25 frames = 1 s future, positions relative to the waist at the last observed
  frame, :mod:`manicast.data.windows`) gets the label "a move is coming": ``max_{k=1..25} max_{w}
  ||x_w(t+k) - x_w(t)|| >= ONSET_DISPLACEMENT_M`` (15 cm), ``w`` over both wrists, ``t`` the last
  observed frame. It is scored by a history-motion score, the mean speed in m/s over the observed
  0.36 s (displacement over the 9 frame intervals, last minus first frame, averaged over the joints):

  - ``onset_auc_all``: all 7 forecast joints;
  - ``onset_auc_wrists``: the two wrists;
  - ``onset_auc_trunk``: BackTop and both ShoulderBack markers (trunk and shoulder girdle);
  - ``onset_auc_trunk_still``: the trunk score, over the windows whose wrists are still in the history
    (see below) — the anticipatory cue alone, with "already moving" taken out.

  AUC is the probability that a random positive window scores above a random negative one (ties count
  one half), computed by the rank (Mann-Whitney U) statistic (:func:`rank_auc`). 0.5 = no cue.
* **Still-history share** ``still_history_share``: the fraction of windows whose wrists stay within
  ``STILL_RADIUS_M`` (2 cm) of their last observed position over the whole 0.4 s history.
* **Positive share** ``move_coming_share``: the fraction of windows labelled "a move is coming".
* **Lead time** of trunk and shoulder motion before wrist motion onset (:func:`lead_times`), at the
  data's own rate, in the waist-relative frame (positions minus the waist at the same frame, not
  rotated, so trunk flexion and rotation show but walking does not). Wrist movements are found from
  speed (Savitzky-Golay, as :mod:`~manicast.data.synth.realism`): runs above ``MOVE_ON_SPEED`` with a
  peak of at least ``MIN_PEAK_SPEED``, lasting ``MIN_REACH_S`` and preceded by ``REST_BEFORE_S`` below
  ``MOVE_ON_SPEED``. The onset of a speed profile is the last frame before its peak where the speed is
  below ``ONSET_FRACTION`` (10 %) of that peak (the usual kinematic onset criterion). The trunk (BackTop)
  and the same-side ShoulderBack take their peak within ``[wrist onset - LEAD_SEARCH_S, wrist peak]``; if
  that peak is below ``MIN_SEGMENT_PEAK_SPEED`` the segment did not take part. Lead = wrist onset -
  segment onset (seconds, positive = the segment starts first); reported as median and interquartile
  range, with the share of movements in which the segment took part.
* **CUR and CVM error at 1 s**: all-joints ADE (mean over the 25 future frames and 7 joints), all-joints
  FDE (at 1 s) and wrist FDE, millimetres, of :class:`~manicast.forecast.baselines.CurrentPose` and
  :class:`~manicast.forecast.baselines.ConstantVelocity` on the same windows (the caller hands the
  forecasters in, ``baselines=``: the data layer does not import the forecast layer).
* **Persistence of motion** per regime (:func:`persistence_statistics`, :func:`persistence_ratio`): how
  much of the coming displacement keeps the direction and speed of the last 3 history frames (1 =
  constant velocity, 0 = holding still, < 0 = turning back), for locomotion and in-place windows
  (:mod:`manicast.data.regimes`), with the in-place wrist speeds, stroke durations and reversal share
  that drive it. A forecaster that beats holding still must carry motion on about as far as the data
  do (issue 21; ``docs/corpus.md`` tables it for real and generated data).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.signal import find_peaks, savgol_filter
from scipy.stats import rankdata

from manicast.conventions import MODEL_RATE_HZ
from manicast.data.episode import Episode
from manicast.data.regimes import LOCOMOTION_MIN_SPEED_M_S, window_waist_speed
from manicast.data.synth.realism import RealismStats
from manicast.data.windows import WindowConfig, make_windows, resample_indices
from manicast.skeleton import (
    FORECAST_JOINT_INDEX,
    FORECAST_JOINTS,
    REQUIRED_JOINTS,
    SHOULDER_INDICES,
    WAIST_JOINT,
    WRIST_INDICES,
)

#: Wrist displacement within the next second that makes a window positive, metres.
ONSET_DISPLACEMENT_M: float = 0.15
#: Radius within which both wrists stay over the history for it to count as still, metres.
STILL_RADIUS_M: float = 0.02
#: Wrist speed above which a wrist counts as moving, m/s (as :data:`realism.MOVE_ON_SPEED`).
MOVE_ON_SPEED: float = 0.1
#: Peak speed a wrist movement needs to count, m/s.
MIN_PEAK_SPEED: float = 0.3
#: Shortest wrist movement, seconds.
MIN_REACH_S: float = 0.2
#: Time the wrist must be slower than :data:`MOVE_ON_SPEED` before a movement, seconds.
REST_BEFORE_S: float = 0.2
#: Fraction of the peak speed that marks a movement's onset.
ONSET_FRACTION: float = 0.1
#: How long before the wrist onset a trunk or shoulder onset is looked for, seconds.
LEAD_SEARCH_S: float = 0.8
#: Peak speed below which a trunk or shoulder segment is taken not to move with the reach, m/s.
MIN_SEGMENT_PEAK_SPEED: float = 0.04
#: Window of the Savitzky-Golay derivative, seconds.
DERIVATIVE_WINDOW_S: float = 0.1

_TRUNK = [FORECAST_JOINT_INDEX["BackTop"], *SHOULDER_INDICES]
_WRISTS = list(WRIST_INDICES)


def rank_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve of ``scores`` for binary ``labels`` by the rank statistic.

    ``AUC = (R_pos - n_pos (n_pos + 1) / 2) / (n_pos n_neg)`` with ``R_pos`` the sum of the positives'
    ranks (ties get their average rank, so a tie counts one half).

    Args:
        scores: ``(N,)`` real scores (higher = more likely positive).
        labels: ``(N,)`` bool labels.

    Returns:
        AUC in [0, 1], NaN when one class is empty.
    """
    scores = np.asarray(scores, dtype=np.float64).ravel()
    labels = np.asarray(labels, dtype=bool).ravel()
    if scores.shape != labels.shape:
        raise ValueError(f"rank_auc: scores {scores.shape} and labels {labels.shape} differ in shape")
    n_pos = int(labels.sum())
    n_neg = labels.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return math.nan
    ranks = rankdata(scores)
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


class PoseForecaster(Protocol):
    """What the error columns need of a forecaster (e.g. :mod:`manicast.forecast.baselines`' CUR, CVM).

    The data layer does not import the forecasters; the caller hands them in.
    """

    def forecast(self, history: np.ndarray) -> np.ndarray:
        """``(N, T_hist, J, 3)`` metres -> ``(N, T_fut, J, 3)`` metres."""
        ...


@dataclass
class _WindowParts:
    """Per-window quantities of one group of windows (all ``(N,)``)."""

    label: np.ndarray
    score_all: np.ndarray
    score_wrists: np.ndarray
    score_trunk: np.ndarray
    still: np.ndarray
    errors: dict[str, np.ndarray]


def _window_parts(
    episode: Episode, config: WindowConfig, baselines: Mapping[str, PoseForecaster]
) -> _WindowParts | None:
    ws = make_windows(episode, config)
    if len(ws) == 0:
        return None
    hist = ws.history.astype(np.float64)  # (N, T_hist, J, 3) metres
    fut = ws.future.astype(np.float64)  # (N, T_fut, J, 3)
    last = hist[:, -1]  # (N, J, 3)
    disp = np.linalg.norm(fut[:, :, _WRISTS] - last[:, None, _WRISTS], axis=-1)  # (N, T_fut, 2)
    label = disp.max(axis=(1, 2)) >= ONSET_DISPLACEMENT_M
    span_s = (config.history - 1) / config.model_rate_hz
    speed = np.linalg.norm(hist[:, -1] - hist[:, 0], axis=-1) / span_s  # (N, J) m/s
    back = np.linalg.norm(hist[:, :, _WRISTS] - last[:, None, _WRISTS], axis=-1)  # (N, T_hist, 2)
    still = back.max(axis=(1, 2)) < STILL_RADIUS_M
    errors = {}
    for name, model in baselines.items():
        pred = model.forecast(ws.history).astype(np.float64)
        err = np.linalg.norm(pred - fut, axis=-1)  # (N, T_fut, J)
        errors[f"{name}_ade_all"] = err.mean(axis=(1, 2))
        errors[f"{name}_fde_all"] = err[:, -1].mean(axis=1)
        errors[f"{name}_fde_wrists"] = err[:, -1, _WRISTS].mean(axis=1)
    return _WindowParts(
        label=label,
        score_all=speed.mean(axis=1),
        score_wrists=speed[:, _WRISTS].mean(axis=1),
        score_trunk=speed[:, _TRUNK].mean(axis=1),
        still=still,
        errors=errors,
    )


def _concat(parts: Sequence[_WindowParts]) -> _WindowParts:
    return _WindowParts(
        label=np.concatenate([p.label for p in parts]),
        score_all=np.concatenate([p.score_all for p in parts]),
        score_wrists=np.concatenate([p.score_wrists for p in parts]),
        score_trunk=np.concatenate([p.score_trunk for p in parts]),
        still=np.concatenate([p.still for p in parts]),
        errors={k: np.concatenate([p.errors[k] for p in parts]) for k in parts[0].errors},
    )


def onset_auc(episodes: Sequence[Episode], config: WindowConfig | None = None) -> dict[str, float]:
    """Onset AUCs, still share and move-coming share of the module docstring over all windows.

    Args:
        episodes: episodes with the joints of :data:`~manicast.skeleton.REQUIRED_JOINTS`.
        config: windowing (default: the paper's 10 in / 25 out at 25 Hz).

    Returns:
        ``{"onset_auc_all", "onset_auc_wrists", "onset_auc_trunk", "onset_auc_trunk_still",
        "still_history_share", "move_coming_share", "windows"}``.
    """
    config = config or WindowConfig()
    parts = [p for p in (_window_parts(ep, config, {}) for ep in episodes) if p is not None]
    if not parts:
        raise ValueError("onset_auc: no window of 0.4 s + 1 s without missing joints in the episodes")
    return _auc_values(_concat(parts))


def _auc_values(w: _WindowParts) -> dict[str, float]:
    return {
        "onset_auc_all": rank_auc(w.score_all, w.label),
        "onset_auc_wrists": rank_auc(w.score_wrists, w.label),
        "onset_auc_trunk": rank_auc(w.score_trunk, w.label),
        "onset_auc_trunk_still": rank_auc(w.score_trunk[w.still], w.label[w.still]),
        "still_history_share": float(w.still.mean()),
        "move_coming_share": float(w.label.mean()),
        "windows": float(w.label.size),
    }


def _savgol_speed(x: np.ndarray, rate_hz: float) -> np.ndarray:
    """Speed ``(T, ...)`` in m/s of positions ``(T, ..., 3)`` (cubic Savitzky-Golay derivative)."""
    n = max(5, int(round(DERIVATIVE_WINDOW_S * rate_hz)))
    n = n if n % 2 == 1 else n + 1
    v = savgol_filter(x, n, 3, deriv=1, delta=1.0 / rate_hz, axis=0)
    return np.linalg.norm(v, axis=-1)


def _onset_before_peak(speed: np.ndarray, peak: int) -> int:
    """Last frame at or before ``peak`` where ``speed`` is below ``ONSET_FRACTION`` of ``speed[peak]``."""
    below = np.flatnonzero(speed[: peak + 1] < ONSET_FRACTION * speed[peak])
    return int(below[-1]) if below.size else 0


def lead_times(
    episodes: Sequence[Episode],
) -> dict[str, list[float]]:
    """Lead of trunk and shoulder motion onset before wrist motion onset, per wrist movement.

    Args:
        episodes: episodes with the joints of :data:`~manicast.skeleton.REQUIRED_JOINTS`, any rate.

    Returns:
        ``{"trunk": [...], "shoulder": [...], "movements": [n]}``: leads in seconds (positive = the
        segment started first) of the movements in which the segment took part (module docstring), and
        the number of wrist movements found.
    """
    names = {n: i for i, n in enumerate(REQUIRED_JOINTS)}
    wrists = ("LWristOut", "RWristOut")
    shoulders = ("LShoulderBack", "RShoulderBack")
    trunk_leads: list[float] = []
    shoulder_leads: list[float] = []
    movements = 0
    for ep in episodes:
        rate = ep.rate_hz
        min_len = max(2, int(round(MIN_REACH_S * rate)))
        rest = max(1, int(round(REST_BEFORE_S * rate)))
        search = int(round(LEAD_SEARCH_S * rate))
        for person in ep.person_names:
            pos, missing = ep.joints(person, REQUIRED_JOINTS)
            observed = ~missing.any(axis=1)
            padded = np.concatenate([[False], observed, [False]])
            edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                if b - a < 4 * min_len:
                    continue
                p = pos[a:b].astype(np.float64)
                rel = p - p[:, names["WaistLBack"]][:, None, :]
                speed = _savgol_speed(rel, rate)  # (T, J)
                for side in range(2):
                    sw = speed[:, names[wrists[side]]]
                    moving = np.concatenate([[False], sw > MOVE_ON_SPEED, [False]])
                    e = np.flatnonzero(np.diff(moving.astype(np.int8)))
                    for s0, s1 in zip(e[::2], e[1::2], strict=True):
                        if s1 - s0 < min_len or s0 < rest or sw[s0 - rest : s0].max() > MOVE_ON_SPEED:
                            continue
                        peak = s0 + int(np.argmax(sw[s0:s1]))
                        if sw[peak] < MIN_PEAK_SPEED:
                            continue
                        movements += 1
                        onset = _onset_before_peak(sw, peak)
                        lo = max(0, onset - search)
                        for joint, out in (("BackTop", trunk_leads), (shoulders[side], shoulder_leads)):
                            sj = speed[lo : peak + 1, names[joint]]
                            jp = int(np.argmax(sj))
                            if sj[jp] < MIN_SEGMENT_PEAK_SPEED:
                                continue
                            out.append((onset - (lo + _onset_before_peak(sj, jp))) / rate)
    return {"trunk": trunk_leads, "shoulder": shoulder_leads, "movements": [float(movements)]}


def _groups(episodes: Sequence[Episode]) -> dict[str, list[Episode]]:
    groups: dict[str, list[Episode]] = {"all": list(episodes)}
    for task in sorted({ep.task for ep in episodes if ep.task}):
        groups[task] = [ep for ep in episodes if ep.task == task]
    return groups


def forecastability_statistics(
    episodes: Sequence[Episode],
    config: WindowConfig | None = None,
    baselines: Mapping[str, PoseForecaster] | None = None,
) -> dict[str, RealismStats]:
    """The statistics of the module docstring, for all episodes and for each task among them.

    Args:
        episodes: episodes with the joints of :data:`~manicast.skeleton.REQUIRED_JOINTS`.
        config: windowing (default: the paper's 10 in / 25 out at 25 Hz, heading "none").
        baselines: name -> forecaster whose errors become the ``<name>_*_mm`` columns (``manicast data
            compare`` passes CUR and CVM as ``cur``, ``cvm``); None: no error columns.

    Returns:
        Group name (``"all"`` and each task) -> :class:`~manicast.data.synth.realism.RealismStats`
        (AUCs and shares unitless, lead times s, errors mm).

    Raises:
        ValueError: if no episode has a window without missing joints.
    """
    config = config or WindowConfig()
    per_episode = [_window_parts(ep, config, baselines or {}) for ep in episodes]
    if all(p is None for p in per_episode):
        raise ValueError("forecastability_statistics: no window of 0.4 s + 1 s without missing joints")
    out: dict[str, RealismStats] = {}
    for group, eps in _groups(episodes).items():
        wanted = {id(ep) for ep in eps}
        parts = [p for ep, p in zip(episodes, per_episode, strict=True) if id(ep) in wanted and p is not None]
        if not parts:
            continue
        w = _concat(parts)
        values: dict[str, float] = {}
        units: dict[str, str] = {}
        for k, v in _auc_values(w).items():
            values[k] = v
            units[k] = "" if k != "windows" else "count"
        leads = lead_times(eps)
        n_moves = leads["movements"][0]
        values["wrist_movements"] = n_moves
        units["wrist_movements"] = "count"
        for seg in ("trunk", "shoulder"):
            arr = np.asarray(leads[seg])
            q25, q50, q75 = np.percentile(arr, (25, 50, 75)) if arr.size else (math.nan,) * 3
            values[f"{seg}_lead_p50"], units[f"{seg}_lead_p50"] = float(q50), "s"
            values[f"{seg}_lead_iqr"], units[f"{seg}_lead_iqr"] = float(q75 - q25), "s"
            values[f"{seg}_leads_share"] = float((arr > 0).sum() / n_moves) if n_moves else math.nan
            units[f"{seg}_leads_share"] = ""
        for k, err in w.errors.items():
            values[f"{k}_mm"] = 1000.0 * float(err.mean())
            units[f"{k}_mm"] = "mm"
        out[group] = RealismStats(values=values, units=units)
    return out


def format_groups(columns: dict[str, RealismStats]) -> str:
    """A fixed-width text table: one row per statistic, one column per named group."""
    keys: list[str] = []
    for st in columns.values():
        keys += [k for k in st.values if k not in keys]
    units = {k: u for st in columns.values() for k, u in st.units.items()}
    width = max(12, *(len(c) for c in columns))
    name_width = max(24, *(len(k) for k in keys))
    header = f"{'statistic':<{name_width}} {'unit':<6} " + " ".join(f"{c:>{width}}" for c in columns)
    lines = [header, "-" * len(header)]
    for k in keys:
        cells = []
        for st in columns.values():
            v = st.values.get(k, math.nan)
            cells.append(f"{v:>{width}.4g}")
        lines.append(f"{k:<{name_width}} {units[k]:<6} " + " ".join(cells))
    return "\n".join(lines)


#: Horizons of :func:`persistence_statistics`, model frames at 25 Hz (120 ms, 280 ms, 520 ms, 1 s).
PERSISTENCE_FRAMES: tuple[int, ...] = (3, 7, 13, 25)
#: Joint speed (m/s, last 3 history frames) from which a joint's window enters the persistence mean.
PERSISTENCE_MIN_SPEED: float = 0.3
#: Height (m/s) of a wrist speed peak that makes an in-place stroke, and its least prominence as a
#: fraction of its height (the speed falls to at most half of the peak between two strokes).
STROKE_MIN_PEAK: float = 0.3
STROKE_MIN_PROMINENCE: float = 0.5


def persistence_ratio(
    history: np.ndarray, future: np.ndarray, frames: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Per joint-window persistence of motion: how much of the coming displacement keeps the last velocity.

    ``v = (x[-1] - x[-3]) / (2 dt)`` is the velocity of the last 3 history frames; for a horizon of
    ``k`` model frames, ``r_k = (x(t+k) - x(t)) . v / (|v|^2 k dt)``: the displacement along the last
    direction of motion over what constant velocity would travel. Constant velocity gives 1, holding
    still 0, a reversal < 0; a sinusoid of angular frequency ``w`` averaged over its phases gives
    ``sinc(w k dt / 2) cos(w (k dt / 2 + dt)) / sinc(w dt)`` (``sinc(x) = sin(x) / x``), which is
    ``sin(w k dt) / (w k dt)`` as ``dt -> 0``.

    Args:
        history: ``(N, T_hist >= 3, J, 3)`` positions, metres, at ``dt`` steps (any rigid frame per window).
        future: ``(N, T_fut, J, 3)`` positions.
        frames: horizons, 1-based future frames.

    Returns:
        ``(ratios (N, J, len(frames)), speed (N, J) in metres per frame)``; the caller selects the moving
        joints (speed is per frame: multiply by the rate for m/s).
    """
    h = np.asarray(history, np.float64)
    f = np.asarray(future, np.float64)
    if h.ndim != 4 or h.shape[1] < 3 or f.ndim != 4 or f.shape[0] != h.shape[0] or f.shape[2:] != h.shape[2:]:
        raise ValueError(
            f"persistence_ratio: history {h.shape} / future {f.shape} are not (N, T>=3, J, 3) alike"
        )
    if max(frames) > f.shape[1] or min(frames) < 1:
        raise ValueError(f"persistence_ratio: frames {tuple(frames)} outside 1..{f.shape[1]}")
    v = 0.5 * (h[:, -1] - h[:, -3])  # (N, J, 3) metres per frame
    v2 = np.maximum((v * v).sum(axis=-1), 1e-300)
    disp = f[:, [k - 1 for k in frames]] - h[:, -1:]  # (N, K, J, 3)
    along = np.einsum("nkjc,njc->njk", disp, v)
    ratios = along / (v2[:, :, None] * np.asarray(frames, np.float64)[None, None, :])
    return ratios, np.sqrt((v * v).sum(axis=-1))


def _strokes(wrist: np.ndarray, in_place: np.ndarray, rate_hz: float) -> tuple[list[float], list[bool]]:
    """Stroke durations (s) and reversals of one wrist track ``(T, 3)`` at ``rate_hz``, in-place frames only.

    Velocity: cubic Savitzky-Golay derivative over :data:`DERIVATIVE_WINDOW_S`.
    A stroke is a wrist speed peak of at least :data:`STROKE_MIN_PEAK` m/s whose prominence is at least
    :data:`STROKE_MIN_PROMINENCE` of its height; it lasts from the speed minimum before it to the one after it
    (between it and its neighbouring peaks). Two consecutive strokes in one in-place stretch
    *reverse* when their peak velocities point more than 90 degrees apart.
    """
    n = max(5, int(round(DERIVATIVE_WINDOW_S * rate_hz)))
    n = n if n % 2 == 1 else n + 1
    if wrist.shape[0] < n:
        return [], []
    vel = savgol_filter(wrist, n, 3, deriv=1, delta=1.0 / rate_hz, axis=0)  # (T, 3) m/s
    speed = np.linalg.norm(vel, axis=-1)
    peaks, props = find_peaks(speed, height=STROKE_MIN_PEAK, prominence=0.0)
    peaks = peaks[props["prominences"] >= STROKE_MIN_PROMINENCE * props["peak_heights"]]
    peaks = peaks[in_place[peaks]]
    durations: list[float] = []
    reversals: list[bool] = []
    run = np.cumsum(~in_place)  # equal on a stretch of in-place frames
    for i in range(1, len(peaks) - 1):
        a, p, b = peaks[i - 1], peaks[i], peaks[i + 1]
        if not (run[a] == run[p] == run[b]):
            continue
        lo = a + int(np.argmin(speed[a : p + 1]))
        hi = p + int(np.argmin(speed[p : b + 1]))
        durations.append((hi - lo) / rate_hz)
    for a, b in zip(peaks[:-1], peaks[1:], strict=True):
        if run[a] == run[b]:
            reversals.append(bool(vel[a] @ vel[b] < 0.0))
    return durations, reversals


def _episode_strokes(ep: Episode, threshold: float) -> tuple[list[float], list[bool]]:
    """In-place wrist strokes of every person of ``ep`` (:func:`_strokes`), at the data's own rate.

    A frame is in place when the model frame nearest to it ends the history of a complete window whose
    waist speed is below ``threshold`` m/s.
    """
    rate = MODEL_RATE_HZ
    durations: list[float] = []
    reversals: list[bool] = []
    dw = make_windows(ep, WindowConfig(stride=1))
    if len(dw) == 0:
        return durations, reversals
    waist_d = window_waist_speed(dw, [ep])
    idx = resample_indices(ep.num_frames, ep.rate_hz, rate)
    model_of = np.clip(
        np.round(np.arange(ep.num_frames) * rate / ep.rate_hz).astype(np.int64), 0, idx.size - 1
    )
    for person in np.unique(dw.person):
        sel = np.flatnonzero(dw.person == person)
        frame = np.round(dw.time_s[sel] * rate).astype(np.int64)
        ok = frame < idx.size
        in_model = np.zeros(idx.size, bool)
        in_model[frame[ok]] = waist_d[sel][ok] < threshold
        pos, missing = ep.joints(str(person), ("LWristOut", "RWristOut"))
        in_place = in_model[model_of] & ~missing.any(axis=1)
        for w in range(2):
            d, rv = _strokes(pos[:, w].astype(np.float64), in_place, ep.rate_hz)
            durations += d
            reversals += rv
    return durations, reversals


def persistence_statistics(
    episodes: Sequence[Episode], stride: int = 1, threshold_m_s: float | None = None
) -> RealismStats:
    """Persistence of motion per regime, and the in-place wrist statistics that drive it.

    Windows of the paper's protocol (10 in / 25 out at 25 Hz, heading "none", every ``stride`` model
    frames) are split into locomotion and in-place by the waist speed over the window
    (:func:`manicast.data.regimes.window_waist_speed`, threshold
    :data:`~manicast.data.regimes.LOCOMOTION_MIN_SPEED_M_S` unless given). Statistics:

    * ``persistence_<regime>_<ms>ms``: the mean of :func:`persistence_ratio` over the forecast joints
      of the regime's windows moving faster than :data:`PERSISTENCE_MIN_SPEED` (last 3 history frames),
      at 120 / 280 / 520 / 1000 ms; ``persistence_<regime>_samples`` counts those joint-windows.
      ``persistence_in_place_body_<ms>ms``: the same for in-place windows with every frame's joints taken
      relative to the waist at that frame (limb and trunk motion without the whole body's sway, rise
      or climb).
    * ``in_place_wrist_speed_p50/p90/p99`` (m/s): wrist speed of the last 3 history frames, every
      in-place window; ``in_place_wrist_moving_share``: the share above :data:`PERSISTENCE_MIN_SPEED`.
    * ``in_place_stroke_s_p25/p50/p75`` (s): durations of in-place wrist strokes (:func:`_strokes`; a
      frame is in place when the window whose last observed frame it is, is); ``in_place_reversal_share``:
      the share of consecutive strokes that reverse; ``in_place_strokes``: their count.

    Args:
        episodes: episodes with the forecast joints and the waist reference, any rate.
        stride: window stride, model frames.
        threshold_m_s: locomotion threshold of the waist speed, m/s.

    Returns:
        :class:`~manicast.data.synth.realism.RealismStats` (NaN where a regime has no moving joint).

    Raises:
        ValueError: if no episode has a complete window.
    """
    threshold = LOCOMOTION_MIN_SPEED_M_S if threshold_m_s is None else float(threshold_m_s)
    config = WindowConfig(stride=stride, joints=(*FORECAST_JOINTS, WAIST_JOINT))
    rate = config.model_rate_hz
    ratios: dict[str, list[np.ndarray]] = {"locomotion": [], "in_place": [], "in_place_body": []}
    wrist_speed: list[np.ndarray] = []
    durations: list[float] = []
    reversals: list[bool] = []
    windows = 0
    wrist_cols = [config.joints.index(n) for n in ("LWristOut", "RWristOut")]
    joints = len(FORECAST_JOINTS)
    for ep in episodes:
        ws = make_windows(ep, config)
        if len(ws):
            windows += len(ws)
            waist = window_waist_speed(ws, [ep])
            hist, fut = ws.history[:, :, :joints], ws.future[:, :, :joints]
            r, sp = persistence_ratio(hist, fut, PERSISTENCE_FRAMES)
            sp = sp * rate
            for regime, mask in (("locomotion", waist >= threshold), ("in_place", waist < threshold)):
                moving = sp[mask] > PERSISTENCE_MIN_SPEED  # (n, J)
                ratios[regime].append(r[mask][moving])  # (m, K)
            still = waist < threshold
            rb, sb = persistence_ratio(
                hist[still] - ws.history[still, :, joints:],
                fut[still] - ws.future[still, :, joints:],
                PERSISTENCE_FRAMES,
            )
            ratios["in_place_body"].append(rb[sb * rate > PERSISTENCE_MIN_SPEED])
            wrist_speed.append(sp[waist < threshold][:, wrist_cols].ravel())
        d, rv = _episode_strokes(ep, threshold)
        durations += d
        reversals += rv
    if windows == 0:
        raise ValueError("persistence_statistics: no window of 0.4 s + 1 s without missing joints")
    return _persistence_values(ratios, wrist_speed, durations, reversals, windows)


def _persistence_values(
    ratios: dict[str, list[np.ndarray]],
    wrist_speed: list[np.ndarray],
    durations: list[float],
    reversals: list[bool],
    windows: int,
) -> RealismStats:
    """The :func:`persistence_statistics` table from its collected parts."""
    values: dict[str, float] = {}
    units: dict[str, str] = {}
    for regime, parts in ratios.items():
        arr = np.concatenate(parts) if parts else np.zeros((0, len(PERSISTENCE_FRAMES)))
        for j, k in enumerate(PERSISTENCE_FRAMES):
            key = f"persistence_{regime}_{round(1000 * k / MODEL_RATE_HZ)}ms"
            values[key] = float(arr[:, j].mean()) if arr.shape[0] else math.nan
            units[key] = ""
        values[f"persistence_{regime}_samples"], units[f"persistence_{regime}_samples"] = (
            float(arr.shape[0]),
            "count",
        )
    speeds = np.concatenate(wrist_speed) if wrist_speed else np.zeros(0)
    for q in (50, 90, 99):
        key = f"in_place_wrist_speed_p{q}"
        values[key] = float(np.percentile(speeds, q)) if speeds.size else math.nan
        units[key] = "m/s"
    values["in_place_wrist_moving_share"] = (
        float((speeds > PERSISTENCE_MIN_SPEED).mean()) if speeds.size else math.nan
    )
    units["in_place_wrist_moving_share"] = ""
    dur = np.asarray(durations)
    for q in (25, 50, 75):
        key = f"in_place_stroke_s_p{q}"
        values[key] = float(np.percentile(dur, q)) if dur.size else math.nan
        units[key] = "s"
    values["in_place_reversal_share"] = float(np.mean(reversals)) if reversals else math.nan
    units["in_place_reversal_share"] = ""
    values["in_place_strokes"], units["in_place_strokes"] = float(dur.size), "count"
    values["windows"], units["windows"] = float(windows), "count"
    return RealismStats(values=values, units=units)
