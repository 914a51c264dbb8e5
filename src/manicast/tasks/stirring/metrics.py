"""Reactive-stirring metrics: stop time, restart time and false detection rate (paper, Table 2).

Definitions (all times in seconds on the MPC clock, gains reported in ms):

* **Signal.** Each closed-loop run gives a boolean *rest* signal per MPC step. Two signals are
  measured: the **mode** signal (True where the task cost chose "move to rest", i.e. any forecast
  wrist was within ε of the pot over the horizon) and the **motion** signal (True where the end
  effector is more than ``off_circle_m`` away from the stirring circle, i.e. the arm has actually
  left it). The metrics below apply to either signal.
* **Events.** The reference is the current-pose forecaster (CUR). Each switch of the reference
  signal to rest, at time ``c``, starts an event; its switch back, at ``r``, ends it (``r`` is None
  when the episode ends first). For the mode signal the reference depends on the human data only,
  so it is the same for every robot run; :func:`reference_events` builds the events.
* **Stop time** of a model for event ``(c, r)``: if the model is at rest at ``c``, the start ``s``
  of that rest run; otherwise its first switch to rest in ``(c, r]``. Gain ``c - s`` (positive =
  earlier than CUR), capped at the forecast horizon ``horizon_s`` (a forecaster cannot anticipate a
  reach by more than its horizon; a rest run started earlier is a false detection of something
  else that happened to last, and is counted in the FDR). Undefined (missed) when the model never
  rests during the event.
* **Restart time** for an event the model stopped for: the start ``u`` of the model's stir run that
  contains ``r`` (the model resumed before CUR), else its first switch back to stirring after ``r``.
  Gain ``r - u``, capped at ``horizon_s``. Undefined when the model never resumes (WORST) or the
  reference never resumed.
* **False detection rate (FDR).** A model's switch to rest at ``s`` is *true* when some event
  satisfies ``c - horizon_s - tolerance_s <= s <= r`` (the switch anticipates the reach by at most
  one horizon plus a tolerance, or happens while the human is in the pot); otherwise it is *false*.
  FDR = false switches / all switches to rest (None when the model never switches).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from manicast.tasks.metrics.common import (
    Rate,
    Summary,
    check_mask,
    check_times,
    falling_edges,
    intervals,
    rising_edges,
    summarize,
    value_at,
)


@dataclass(frozen=True)
class StirEvent:
    """One reach of the partner into the pot, as the reference (CUR) saw it.

    Attributes:
        stop_s: time of the reference's switch to rest, seconds.
        restart_s: time of its switch back to stirring, seconds; None if the episode ended first.
    """

    stop_s: float
    restart_s: float | None


@dataclass(frozen=True)
class StirringEventResult:
    """A model's timing for one event.

    Attributes:
        event: the reference event.
        stop_gain_ms: how much earlier than the reference the model went to rest (None: missed).
        restart_gain_ms: how much earlier it resumed stirring (None: never resumed or not stopped).
    """

    event: StirEvent
    stop_gain_ms: float | None
    restart_gain_ms: float | None


@dataclass(frozen=True)
class StirringMetrics:
    """Stop time, restart time and FDR of one model over one or more episodes.

    Attributes:
        stop_time: per-event stop gains in ms.
        restart_time: per-event restart gains in ms.
        false_detections: false switches to rest over all switches to rest.
        events: the per-event results, in order.
    """

    stop_time: Summary
    restart_time: Summary
    false_detections: Rate
    events: tuple[StirringEventResult, ...]

    @property
    def fdr(self) -> float | None:
        """False detection rate in [0, 1] (None when the model never switched to rest)."""
        return self.false_detections.value


def reference_events(times: np.ndarray, reference_rest: np.ndarray) -> list[StirEvent]:
    """Events from the reference's rest signal: one per switch to rest.

    Args:
        times: ``(N,)`` MPC step times in seconds.
        reference_rest: ``(N,)`` bool, True where the reference chose rest.

    Returns:
        The events in time order.
    """
    t = check_times(times)
    m = check_mask(reference_rest, t, "reference_rest")
    return [StirEvent(s, e) for s, e in intervals(t, m)]


def _run_start(times: np.ndarray, mask: np.ndarray, at: float) -> float:
    """Start time of the run of equal values that contains ``at``."""
    idx = int(np.searchsorted(times, at, side="right")) - 1
    value = mask[idx]
    j = idx
    while j > 0 and mask[j - 1] == value:
        j -= 1
    return float(times[j])


def event_timing(
    times: np.ndarray, rest: np.ndarray, event: StirEvent, horizon_s: float = 1.0
) -> StirringEventResult:
    """Stop and restart gains of one model for one event (see the module docstring).

    Args:
        times: ``(N,)`` MPC step times in seconds.
        rest: ``(N,)`` bool rest signal of the model.
        event: the reference event.
        horizon_s: cap of a gain, the forecast horizon in seconds.

    Returns:
        The gains in ms (None where undefined).
    """
    t = check_times(times)
    m = check_mask(rest, t, "rest")
    c, r = event.stop_s, event.restart_s
    end = r if r is not None else float(t[-1])
    stop: float | None
    if value_at(t, m, c):
        stop = _run_start(t, m, c)
    else:
        switches = rising_edges(t, m)
        later = switches[(switches > c) & (switches <= end)]
        stop = float(later[0]) if later.size else None
    if stop is None:
        return StirringEventResult(event, None, None)
    stop_gain = min(c - stop, horizon_s) * 1000.0
    restart_gain = None
    if r is not None:
        resume: float | None
        if not value_at(t, m, r):
            resume = _run_start(t, m, r)  # after ``stop``: the model was at rest from there
        else:
            resumes = falling_edges(t, m)
            later = resumes[resumes > r]
            resume = float(later[0]) if later.size else None
        if resume is not None:
            restart_gain = min(r - resume, horizon_s) * 1000.0
    return StirringEventResult(event, stop_gain, restart_gain)


def false_detections(
    times: np.ndarray,
    rest: np.ndarray,
    events: list[StirEvent],
    horizon_s: float = 1.0,
    tolerance_s: float = 0.1,
) -> Rate:
    """Count a model's switches to rest that match no event (see the module docstring).

    Returns:
        :class:`Rate` of false switches over all switches to rest.
    """
    t = check_times(times)
    m = check_mask(rest, t, "rest")
    switches = rising_edges(t, m)
    false = 0
    for s in switches:
        matched = any(
            e.stop_s - horizon_s - tolerance_s <= s <= (e.restart_s if e.restart_s is not None else t[-1])
            for e in events
        )
        false += not matched
    return Rate(false, int(switches.size))


def stirring_metrics(
    runs: list[tuple[np.ndarray, np.ndarray, list[StirEvent]]],
    horizon_s: float = 1.0,
    tolerance_s: float = 0.1,
) -> StirringMetrics:
    """Stop time, restart time and FDR of one model over several episodes.

    Args:
        runs: per episode ``(times (N,), rest (N,) bool, reference events)``.
        horizon_s: forecast horizon in seconds (cap of the gains, FDR window).
        tolerance_s: extra slack of the FDR window in seconds.

    Returns:
        The pooled metrics; standard errors are over events of all episodes.
    """
    results: list[StirringEventResult] = []
    hits = total = 0
    for times, rest, events in runs:
        results.extend(event_timing(times, rest, e, horizon_s) for e in events)
        rate = false_detections(times, rest, events, horizon_s, tolerance_s)
        hits += rate.hits
        total += rate.total
    return StirringMetrics(
        stop_time=summarize([r.stop_gain_ms for r in results], "ms"),
        restart_time=summarize(
            [
                r.restart_gain_ms
                for r in results
                if r.event.restart_s is not None and r.stop_gain_ms is not None
            ],
            "ms",
        ),
        false_detections=Rate(hits, total),
        events=tuple(results),
    )


def distance_to_circle(points: np.ndarray, center: np.ndarray, radius: float) -> np.ndarray:
    """Distance from points to a horizontal circle (the stirring path), metres.

    Args:
        points: ``(N, 3)`` positions in metres.
        center: ``(3,)`` centre of the circle; the circle lies in the plane ``z = center[2]``.
        radius: circle radius in metres.

    Returns:
        ``(N,)`` distances in metres.
    """
    p = np.asarray(points, dtype=np.float64)
    c = np.asarray(center, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be (N, 3) metres (got shape {p.shape})")
    rho = np.hypot(p[:, 0] - c[0], p[:, 1] - c[1])
    return np.hypot(rho - radius, p[:, 2] - c[2])


def motion_rest_signal(
    ee_positions: np.ndarray, center: np.ndarray, radius: float, off_circle_m: float = 0.03
) -> np.ndarray:
    """Motion signal: True where the end effector is off the stirring circle by > ``off_circle_m``.

    Args:
        ee_positions: ``(N, 3)`` end-effector positions in metres, one per MPC step.
        center: ``(3,)`` stirring circle centre in metres.
        radius: circle radius in metres.
        off_circle_m: distance that counts as having left the circle.

    Returns:
        ``(N,)`` bool.
    """
    return distance_to_circle(ee_positions, center, radius) > off_circle_m
