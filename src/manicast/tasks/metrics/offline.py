"""The released evaluation's offline metrics, re-implemented so both versions can be compared.

The ManiCast release measures stop/restart times and goal detection *offline*, from forecasts of
a replayed episode, without a robot (its ``eval/reactive_stirring.py`` and ``eval/handover.py``).
Their rules, reproduced here:

* **Stirring** (sampled every 5th 120 Hz frame, i.e. 24 Hz). The *current* signal is the largest
  x coordinate over the 7 forecast joints and both back-waist markers at the current frame; the
  *forecast* signal is the x of the right wrist (``RWristOut``) at the last forecast step. Each
  signal is scanned in time with strict comparisons against ``threshold`` (0.4 m, "near the pot"
  in CoMaD's frame): being outside and going ``> threshold`` is a *stop* event, being inside and
  going ``< threshold`` is a *start* (restart) event; a value equal to the threshold keeps the
  state. For every current event time ``cs`` the first forecast event ``fs`` of the same kind with
  ``cs - 1 < fs < cs`` gives the gain ``cs - fs``; current events without such a forecast event
  are dropped (we count them as missing). The release prints the mean gain.
* **Handover** (every 120 Hz frame of a window ``[start, end)``). The goal is the current right
  wrist at the window's last frame; the forecast (current) detection time is ``(n - i) / 120`` s
  before the end for the first frame ``i`` whose forecast final right wrist (current right wrist)
  is within ``threshold`` (0.10 m) of the goal; the gain is the forecast time minus the current
  time; a forecast that never comes within the threshold is "goal not detected".

Differences we keep on purpose: our forecasters receive their history at true 25 Hz (the release
fed every 5th frame, 24 Hz, to a model trained at 25 Hz), and the threshold is applied in the
frame of the data handed in (CoMaD's world frame, where the pot lies at x >= 0.4 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from manicast.conventions import MOCAP_RATE_HZ
from manicast.tasks.metrics.common import Summary, check_times, summarize


def threshold_switches(
    times: np.ndarray, values: np.ndarray, threshold: float
) -> tuple[list[float], list[float]]:
    """Stop and start events of a scalar signal, with the release's strict comparisons.

    Args:
        times: ``(N,)`` seconds.
        values: ``(N,)`` signal (e.g. an x coordinate in metres).
        threshold: the level.

    Returns:
        ``(stop_times, start_times)`` in seconds: entries above and exits below the threshold.
    """
    t = check_times(times)
    v = np.asarray(values, dtype=np.float64)
    if v.shape != t.shape:
        raise ValueError(f"values must have the shape of times {t.shape} (got {v.shape})")
    if not np.isfinite(v).all():
        raise ValueError(f"values must be finite (got {v[~np.isfinite(v)][:3]!r})")
    stops: list[float] = []
    starts: list[float] = []
    inside = False
    for ti, vi in zip(t, v, strict=True):
        if inside and vi < threshold:
            starts.append(float(ti))
            inside = False
        if not inside and vi > threshold:
            stops.append(float(ti))
            inside = True
    return stops, starts


def matched_gains(current: list[float], forecast: list[float], window_s: float = 1.0) -> list[float | None]:
    """Per current event, ``cs - fs`` for the first forecast event with ``cs - window < fs < cs``.

    Returns:
        One gain in seconds per current event, None where no forecast event matched.
    """
    gains: list[float | None] = []
    for cs in current:
        match = next((fs for fs in forecast if cs - window_s < fs < cs), None)
        gains.append(None if match is None else cs - match)
    return gains


def _to_ms(gains: list[float | None]) -> list[float | None]:
    return [None if g is None else g * 1000.0 for g in gains]


@dataclass(frozen=True)
class OfflineStirring:
    """Offline stop and restart gains of one forecaster (release rules).

    Attributes:
        stop_time: per current stop event, the gain in ms (missing = no earlier forecast stop).
        restart_time: per current start event, the gain in ms.
    """

    stop_time: Summary
    restart_time: Summary


def offline_stirring(
    runs: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    threshold: float = 0.4,
    window_s: float = 1.0,
) -> OfflineStirring:
    """Offline stop/restart gains pooled over episodes.

    Args:
        runs: per episode ``(times (N,), current_x_max (N,), forecast_wrist_x (N,))``: the release's
            current signal (max x over the 7 joints and the back-waist markers) and forecast signal
            (final-step right-wrist x), sampled at the same times (every 5th 120 Hz frame).
        threshold: x level in metres.
        window_s: how far ahead a forecast event may be, seconds.

    Returns:
        Gains in ms with standard errors over events.
    """
    stops: list[float | None] = []
    restarts: list[float | None] = []
    for times, current, forecast in runs:
        c_stop, c_start = threshold_switches(times, current, threshold)
        f_stop, f_start = threshold_switches(times, forecast, threshold)
        stops += matched_gains(c_stop, f_stop, window_s)
        restarts += matched_gains(c_start, f_start, window_s)
    return OfflineStirring(summarize(_to_ms(stops), "ms"), summarize(_to_ms(restarts), "ms"))


def offline_goal_detection(
    current_wrist: np.ndarray,
    forecast_final_wrist: np.ndarray,
    rate_hz: float = MOCAP_RATE_HZ,
    threshold_m: float = 0.10,
) -> float | None:
    """The release's goal detection gain over one handover window, in ms.

    Args:
        current_wrist: ``(n, 3)`` current right wrist over the window's frames, metres.
        forecast_final_wrist: ``(n, 3)`` forecast final-step right wrist at the same frames.
        rate_hz: frame rate in Hz.
        threshold_m: detection radius in metres.

    Returns:
        ``forecast_time - current_time`` in ms (positive = the forecast saw the goal earlier), or
        None when the forecast never came within the threshold of the goal.
    """
    cur = np.asarray(current_wrist, dtype=np.float64)
    fc = np.asarray(forecast_final_wrist, dtype=np.float64)
    if cur.ndim != 2 or cur.shape[1] != 3 or fc.shape != cur.shape or cur.shape[0] == 0:
        raise ValueError(f"wrists must be (n, 3) metres with n >= 1 (got {cur.shape} and {fc.shape})")
    goal = cur[-1]
    n = cur.shape[0]
    f_hit = np.flatnonzero(np.linalg.norm(fc - goal, axis=1) < threshold_m)
    c_hit = np.flatnonzero(np.linalg.norm(cur - goal, axis=1) < threshold_m)  # includes the last frame
    if f_hit.size == 0:
        return None
    forecast_time = (n - f_hit[0]) / rate_hz
    current_time = (n - c_hit[0]) / rate_hz
    return (forecast_time - current_time) * 1000.0
