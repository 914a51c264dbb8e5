"""Table-setting metrics: minimum human-robot distance, contacts below 5 cm, completion time.

Definitions:

* **Human-robot distance** at an MPC step: the smallest surface distance between any robot
  collision sphere and any capsule of the partner's *actual* (recorded, not forecast) body at that
  time, in metres; negative when they overlap.
* **Minimum distance**: its minimum over the run.
* **Time below threshold**: total time (s) during which the distance is below ``threshold_m``
  (5 cm), each MPC step counting for its duration.
* **Contacts**: number of separate entries below ``threshold_m`` (rising edges of the
  "below" signal).
* **Completion time**: time at which the end effector reached the last goal of the sequence,
  seconds from the start; None when the sequence was not completed. Goals reached are counted too.

Standard errors are taken over episodes (one value per run).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from manicast.tasks.metrics.common import Summary, check_times, rising_edges, summarize


@dataclass(frozen=True)
class ContactStats:
    """Proximity statistics of one run.

    Attributes:
        min_distance_m: smallest human-robot distance, metres.
        time_below_s: time spent below the threshold, seconds.
        contacts: number of entries below the threshold.
    """

    min_distance_m: float
    time_below_s: float
    contacts: int


def contact_stats(times: np.ndarray, distances: np.ndarray, threshold_m: float = 0.05) -> ContactStats:
    """Minimum distance, time and count below ``threshold_m`` of one run.

    Args:
        times: ``(N,)`` MPC step times in seconds (steps of equal duration, or the duration of a
            step is the gap to the next one; the last step lasts as long as the one before).
        distances: ``(N,)`` human-robot distances in metres.
        threshold_m: contact threshold in metres.

    Returns:
        The statistics.
    """
    t = check_times(times)
    d = np.asarray(distances, dtype=np.float64)
    if d.shape != t.shape:
        raise ValueError(f"distances must have the shape of times {t.shape} (got {d.shape})")
    if not np.isfinite(d).all():
        raise ValueError(f"distances must be finite (got {d[~np.isfinite(d)][:3]!r})")
    if t.size == 0:
        raise ValueError("contact_stats needs at least one sample")
    dt = np.diff(t)
    durations = np.append(dt, dt[-1] if dt.size else 0.0)
    below = d < threshold_m
    return ContactStats(
        min_distance_m=float(d.min()),
        time_below_s=float(durations[below].sum()),
        contacts=int(rising_edges(t, below).size),
    )


@dataclass(frozen=True)
class TableSettingMetrics:
    """Table-setting metrics of one model over episodes.

    Attributes:
        min_distance: per-episode minimum distance, mm.
        time_below: per-episode time below the threshold, s.
        contacts: per-episode number of contacts.
        completion_time: per-episode completion time, s (None = not completed).
        goals_reached: per-episode share of goals reached, %.
    """

    min_distance: Summary
    time_below: Summary
    contacts: Summary
    completion_time: Summary
    goals_reached: Summary


def table_setting_metrics(
    stats: list[ContactStats],
    completion_s: list[float | None],
    goals_reached: list[tuple[int, int]],
) -> TableSettingMetrics:
    """Pool per-episode results.

    Args:
        stats: per-episode :class:`ContactStats`.
        completion_s: per-episode completion time in seconds (None = not completed).
        goals_reached: per-episode ``(reached, total)`` goal counts.

    Returns:
        The metrics with standard errors over episodes.
    """
    if not len(stats) == len(completion_s) == len(goals_reached):
        raise ValueError(
            f"table_setting_metrics: need one entry per episode (got {len(stats)}, "
            f"{len(completion_s)}, {len(goals_reached)})"
        )
    return TableSettingMetrics(
        min_distance=summarize([s.min_distance_m * 1000.0 for s in stats], "mm"),
        time_below=summarize([s.time_below_s for s in stats], "s"),
        contacts=summarize([float(s.contacts) for s in stats], ""),
        completion_time=summarize(completion_s, "s"),
        goals_reached=summarize([100.0 * r / n if n else None for r, n in goals_reached], "%"),
    )
