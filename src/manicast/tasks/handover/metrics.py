"""Handover metrics: goal detection gain, correct goal rate, end-effector path length, time to goal.

Definitions (times in seconds, positions in metres in one frame):

* **Event.** One handover: the partner (giver) holds the object from ``start_s`` and the object
  changes hands at ``exchange_s``. The **true handover location** is the giver's wrist (the one
  holding the object) at ``exchange_s``: where the wrist dwells at the exchange. It is found from
  the data by :func:`exchange_from_hands` (both people's wrists closest to each other inside the
  annotated window) or, when the object is tracked, by :func:`exchange_from_object` (the moment
  both hands are closest to the object).
* **Goal detection.** A forecaster has *detected the goal* at time ``t`` when its forecast final
  wrist (the last step of the horizon) is within ``tolerance_m`` (default 10 cm, the release's
  threshold) of the true location at ``t`` and stays within it for ``hold_s`` (default 0.3 s, or
  until the exchange if that comes first): a forecast sweeping through the goal does not count.
  (Staying until the exchange itself would fail the FUT oracle, whose final step looks 1 s past
  the exchange, when the hand is already withdrawing.) The detection time is the first such ``t``
  in ``[start_s, exchange_s]``; None when there is none.
* **Goal detection gain** = detection time of CUR - detection time of the model, in ms (positive =
  earlier than the current pose). Undefined when either missed.
* **Correct goal rate** = share of events whose goal the model detected.
* **End-effector path length** (mm) and **time to goal** (s): from ``start_s`` until the end
  effector first comes within ``ee_tolerance_m`` of the grasp target (the true location moved
  back by the task's stand-off); the path is the summed length of the end-effector segments.
  Reported among events whose goal was detected, as the paper does; undefined when the arm never
  got there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from manicast.tasks.base import as_point
from manicast.tasks.metrics.common import Rate, Summary, check_times, summarize


@dataclass(frozen=True)
class HandoverEvent:
    """One handover, located in the data.

    Attributes:
        start_s: time from which the giver holds the object (the task becomes active), seconds.
        exchange_s: time the object changes hands, seconds.
        location: ``(3,)`` true handover location in metres (giver's wrist at the exchange).
        wrist: which of the giver's wrists holds the object: 0 left, 1 right (order of
            :data:`manicast.skeleton.WRIST_INDICES`).
    """

    start_s: float
    exchange_s: float
    location: tuple[float, float, float]
    wrist: int

    def __post_init__(self) -> None:
        if not self.start_s <= self.exchange_s:
            raise ValueError(
                f"HandoverEvent: need start_s <= exchange_s (got {self.start_s!r}, {self.exchange_s!r})"
            )
        if self.wrist not in (0, 1):
            raise ValueError(f"HandoverEvent.wrist must be 0 (left) or 1 (right) (got {self.wrist!r})")


def _window_indices(times: np.ndarray, start_s: float, end_s: float) -> np.ndarray:
    idx = np.flatnonzero((times >= start_s) & (times <= end_s))
    if idx.size == 0:
        raise ValueError(f"no sample inside the window [{start_s}, {end_s}] s")
    return idx


def exchange_from_hands(
    times: np.ndarray,
    giver_wrists: np.ndarray,
    taker_wrists: np.ndarray,
    start_s: float,
    end_s: float,
) -> HandoverEvent:
    """Locate a handover from both people's wrists: the moment they come closest in the window.

    Args:
        times: ``(F,)`` seconds.
        giver_wrists: ``(F, 2, 3)`` giver's left and right wrists in metres.
        taker_wrists: ``(F, 2, 3)`` taker's left and right wrists in metres.
        start_s: start of the annotated window, seconds (the event's ``start_s``).
        end_s: end of the annotated window, seconds.

    Returns:
        The event; ``location`` is the giver's wrist nearest to a taker wrist, at that moment.
    """
    t = check_times(times)
    g = np.asarray(giver_wrists, dtype=np.float64)
    k = np.asarray(taker_wrists, dtype=np.float64)
    if g.shape != (t.size, 2, 3) or k.shape != (t.size, 2, 3):
        raise ValueError(f"wrists must be ({t.size}, 2, 3) metres (got {g.shape} and {k.shape})")
    idx = _window_indices(t, start_s, end_s)
    # (F, giver wrist, taker wrist) distances.
    d = np.linalg.norm(g[idx, :, None, :] - k[idx, None, :, :], axis=-1)
    flat = d.reshape(idx.size, 4).min(axis=1)
    best = int(np.argmin(flat))
    gw = int(np.argmin(d[best].min(axis=1)))
    frame = idx[best]
    return HandoverEvent(float(start_s), float(t[frame]), as_point(g[frame, gw]), gw)


def exchange_from_object(
    times: np.ndarray,
    object_track: np.ndarray,
    giver_wrists: np.ndarray,
    taker_wrists: np.ndarray,
    start_s: float,
    end_s: float,
) -> HandoverEvent:
    """Locate a handover from a tracked object: the moment both hands are closest to it.

    The exchange is where ``max(d_giver, d_taker)`` is smallest, ``d`` being each person's nearest
    wrist-to-object distance: both hold the object then.

    Args:
        times: ``(F,)`` seconds.
        object_track: ``(F, 3)`` object positions in metres.
        giver_wrists: ``(F, 2, 3)`` metres.
        taker_wrists: ``(F, 2, 3)`` metres.
        start_s: start of the search window (and of the event), seconds.
        end_s: end of the search window, seconds.

    Returns:
        The event; ``location`` is the giver's wrist nearest to the object at that moment.
    """
    t = check_times(times)
    o = np.asarray(object_track, dtype=np.float64)
    g = np.asarray(giver_wrists, dtype=np.float64)
    k = np.asarray(taker_wrists, dtype=np.float64)
    if o.shape != (t.size, 3):
        raise ValueError(f"object_track must be ({t.size}, 3) metres (got {o.shape})")
    if g.shape != (t.size, 2, 3) or k.shape != (t.size, 2, 3):
        raise ValueError(f"wrists must be ({t.size}, 2, 3) metres (got {g.shape} and {k.shape})")
    idx = _window_indices(t, start_s, end_s)
    dg = np.linalg.norm(g[idx] - o[idx, None], axis=-1)  # (F, 2)
    dk = np.linalg.norm(k[idx] - o[idx, None], axis=-1)
    both = np.maximum(dg.min(axis=1), dk.min(axis=1))
    best = int(np.argmin(both))
    gw = int(np.argmin(dg[best]))
    frame = idx[best]
    return HandoverEvent(float(start_s), float(t[frame]), as_point(g[frame, gw]), gw)


def detection_time(
    times: np.ndarray,
    forecast_final: np.ndarray,
    event: HandoverEvent,
    tolerance_m: float = 0.10,
    hold_s: float | None = 0.3,
) -> float | None:
    """First time in ``[start_s, exchange_s]`` the forecast final wrist is within tolerance of the goal.

    Args:
        times: ``(N,)`` seconds of the forecasts.
        forecast_final: ``(N, 3)`` forecast final-step wrist (the event's wrist) in metres.
        event: the handover.
        tolerance_m: detection radius in metres.
        hold_s: how long the forecast must then stay within tolerance (cut at the exchange),
            seconds; None takes the first entry (the released script's rule).

    Returns:
        The detection time in seconds, or None when the goal is never detected.
    """
    t = check_times(times)
    f = np.asarray(forecast_final, dtype=np.float64)
    if f.shape != (t.size, 3):
        raise ValueError(f"forecast_final must be ({t.size}, 3) metres (got {f.shape})")
    inside = (t >= event.start_s) & (t <= event.exchange_s)
    if not inside.any():
        return None
    near = np.linalg.norm(f - np.asarray(event.location), axis=1) < tolerance_m
    idx = np.flatnonzero(inside)
    near_w = near[idx]
    if not near_w.any():
        return None
    if hold_s is None:
        return float(t[idx[np.argmax(near_w)]])
    tw = t[idx]
    for i in np.flatnonzero(near_w):
        until = min(tw[i] + hold_s, event.exchange_s)
        span = (tw >= tw[i]) & (tw <= until + 1e-9)
        if near_w[span].all():
            return float(tw[i])
    return None


def detection_gain_ms(reference_s: float | None, model_s: float | None) -> float | None:
    """Goal detection gain in ms, ``reference - model`` (None when either is undefined)."""
    if reference_s is None or model_s is None:
        return None
    return (reference_s - model_s) * 1000.0


def path_until_goal(
    times: np.ndarray,
    ee_positions: np.ndarray,
    target: np.ndarray,
    start_s: float,
    tolerance_m: float = 0.05,
) -> tuple[float | None, float | None]:
    """End-effector path length and time from ``start_s`` until it is within tolerance of a target.

    Args:
        times: ``(N,)`` seconds of the end-effector samples.
        ee_positions: ``(N, 3)`` metres.
        target: ``(3,)`` metres.
        start_s: where the count starts, seconds.
        tolerance_m: arrival radius in metres.

    Returns:
        ``(path_length_m, time_to_goal_s)``, both None when the end effector never arrives.
    """
    t = check_times(times)
    p = np.asarray(ee_positions, dtype=np.float64)
    if p.shape != (t.size, 3):
        raise ValueError(f"ee_positions must be ({t.size}, 3) metres (got {p.shape})")
    idx = np.flatnonzero(t >= start_s)
    if idx.size == 0:
        return None, None
    dist = np.linalg.norm(p[idx] - np.asarray(target, dtype=np.float64), axis=1)
    arrived = np.flatnonzero(dist < tolerance_m)
    if arrived.size == 0:
        return None, None
    end = idx[arrived[0]]
    seg = p[idx[0] : end + 1]
    length = float(np.linalg.norm(np.diff(seg, axis=0), axis=1).sum()) if seg.shape[0] > 1 else 0.0
    return length, float(t[end] - t[idx[0]])


@dataclass(frozen=True)
class HandoverMetrics:
    """Handover metrics of one model over its events.

    Attributes:
        detection_gain: per-event goal detection gain vs CUR, ms.
        correct_goal: events whose goal was detected over all events.
        path_length: per-event end-effector path length, mm (detected events only).
        time_to_goal: per-event time to goal, s (detected events only).
        detection_s: per-event detection time of the model (None = missed).
    """

    detection_gain: Summary
    correct_goal: Rate
    path_length: Summary
    time_to_goal: Summary
    detection_s: tuple[float | None, ...]


def handover_metrics(
    detections: list[float | None],
    reference_detections: list[float | None],
    paths: list[tuple[float | None, float | None]],
) -> HandoverMetrics:
    """Pool per-event results into the table's metrics.

    Args:
        detections: the model's detection time per event (None = missed).
        reference_detections: CUR's detection time per event.
        paths: per event ``(path_length_m, time_to_goal_s)`` of the model's closed-loop run.

    Returns:
        The metrics; path and time are averaged over events the model detected.
    """
    if not len(detections) == len(reference_detections) == len(paths):
        raise ValueError(
            f"handover_metrics: need one entry per event (got {len(detections)} detections, "
            f"{len(reference_detections)} reference detections, {len(paths)} paths)"
        )
    gains = [detection_gain_ms(r, m) for r, m in zip(reference_detections, detections, strict=True)]
    detected = [d is not None for d in detections]
    kept = [p for p, ok in zip(paths, detected, strict=True) if ok]
    return HandoverMetrics(
        detection_gain=summarize(gains, "ms"),
        correct_goal=Rate(sum(detected), len(detected)),
        path_length=summarize([None if p[0] is None else p[0] * 1000.0 for p in kept], "mm"),
        time_to_goal=summarize([p[1] for p in kept], "s"),
        detection_s=tuple(detections),
    )
