"""The handover rows of the planning table (Table 2), from closed-loop recordings.

Goal detection gain over CUR, correct goal rate, end-effector path length and time to goal (among
detected events), and the release's offline goal detection gain; the events are those the task
recorded in its description (:meth:`~manicast.tasks.handover.cost.HandoverTask.describe`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from manicast.tasks.handover.metrics import HandoverEvent, detection_time, handover_metrics, path_until_goal
from manicast.tasks.handover.scene import HandoverScene
from manicast.tasks.metrics.common import summarize
from manicast.tasks.metrics.offline import offline_goal_detection
from manicast.tasks.metrics.table import Cell, MetricRow, PlanningTable, Recordings, TableSettings


def recorded_handovers(rec: Any) -> list[HandoverEvent]:
    """The handovers of a recording's task that lie inside its simulated span."""
    events = rec.meta.get("task_description", {}).get("events", [])
    return [
        HandoverEvent(e["start_s"], e["exchange_s"], tuple(e["location"]), int(e["wrist"]))
        for e in events
        if rec.times[0] <= e["start_s"] and e["exchange_s"] <= rec.times[-1]
    ]


def _offline_gain(rec: Any, ev: HandoverEvent, scene: HandoverScene) -> float | None:
    """The release's goal detection gain (ms) of one event, or None (occupancy, no frames)."""
    idx = np.flatnonzero((rec.frame_times >= ev.start_s) & (rec.frame_times <= ev.exchange_s))
    if rec.meta.get("occupancy") or idx.size == 0:
        return None
    return offline_goal_detection(
        rec.frame_wrists[idx, ev.wrist],
        rec.frame_forecast_wrists[idx, ev.wrist],
        1.0 / float(np.median(np.diff(rec.frame_times))),
        scene.detection_tolerance,
    )


def _event_values(recs: Sequence[Any], scene: HandoverScene) -> tuple[list, list, list, list]:
    """Per event of every recording: model and CUR detection times, path to goal, offline gain."""
    detections, references, paths, offline = [], [], [], []
    for rec in recs:
        occupancy = bool(rec.meta.get("occupancy"))
        for ev in recorded_handovers(rec):
            tol = scene.detection_tolerance
            references.append(detection_time(rec.frame_times, rec.frame_wrists[:, ev.wrist], ev, tol))
            detections.append(
                None
                if occupancy
                else detection_time(rec.frame_times, rec.frame_forecast_wrists[:, ev.wrist], ev, tol)
            )
            target = scene.grasp_position(np.asarray(ev.location))
            paths.append(path_until_goal(rec.times, rec.ee, target, ev.start_s, scene.arrival_tolerance))
            offline.append(_offline_gain(rec, ev, scene))
    return detections, references, paths, offline


def handover_table(recordings: Recordings, scene: HandoverScene, settings: TableSettings) -> PlanningTable:
    """The handover rows (see the module docstring); ``settings`` is not needed by this task."""
    rows: dict[str, dict[str, Cell]] = {k: {} for k in ("gain", "correct", "path", "time", "offline")}
    n_events = 0
    for model, recs in recordings.items():
        detections, references, paths, offline = _event_values(recs, scene)
        n_events = len(detections)
        m = handover_metrics(detections, references, paths)
        occupancy_model = any(r.meta.get("occupancy") for r in recs)
        rows["gain"][model] = None if occupancy_model else m.detection_gain
        rows["correct"][model] = m.correct_goal
        rows["path"][model] = m.path_length
        rows["time"][model] = m.time_to_goal
        rows["offline"][model] = None if occupancy_model else summarize(offline, "ms")
    table_rows = [
        MetricRow("goal_detection_ms", "Goal detection (ms)", rows["gain"], "higher"),
        MetricRow("correct_goal_rate", "Correct goal rate", rows["correct"], "higher"),
        MetricRow("path_length_mm", "Path length (mm)", rows["path"], "lower"),
        MetricRow("time_to_goal_s", "Time to goal (s)", rows["time"], "lower"),
        MetricRow("goal_detection_offline_ms", "Goal detection, offline (ms)", rows["offline"], "higher"),
    ]
    notes = [
        f"{n_events} handovers; goal = forecast final wrist within "
        f"{scene.detection_tolerance * 100:.0f} cm of "
        "the true location until the exchange; path and time until the end effector is within "
        f"{scene.arrival_tolerance * 100:.0f} cm of the grasp position, among detected events."
    ]
    return PlanningTable("handover", list(recordings), table_rows, notes)
