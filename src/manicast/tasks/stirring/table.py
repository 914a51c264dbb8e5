"""The reactive-stirring rows of the planning table (Table 2), from closed-loop recordings.

* stop time, restart time and FDR from the task's *mode* (the MPC step at which eq. (8) switched to
  rest), the reference being CUR's decision (a current wrist within ``epsilon`` of the pot);
* the same stop and restart times from the arm's *motion* (the end effector leaving / regaining the
  stirring circle, reference: the CUR run of the same episode);
* the released evaluation's *offline* stop and restart times (forecast right wrist x >= 0.4 m);
* the share of time spent at rest and off the circle (sanity rows: WORST keeps the arm retracted).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from manicast.skeleton import WRIST_INDICES
from manicast.tasks.metrics.common import summarize
from manicast.tasks.metrics.offline import offline_stirring
from manicast.tasks.metrics.table import Cell, MetricRow, PlanningTable, Recordings, TableSettings
from manicast.tasks.stirring.metrics import motion_rest_signal, reference_events, stirring_metrics
from manicast.tasks.stirring.scene import StirringScene, pot_distance

#: Offline (released) evaluation: every 5th 120 Hz frame, as its scripts step.
OFFLINE_STRIDE: int = 5

#: (key, label, better) of every row, in the table's order.
ROWS: tuple[tuple[str, str, str | None], ...] = (
    ("stop_time_ms", "Stop time (ms)", "higher"),
    ("restart_time_ms", "Restart time (ms)", "higher"),
    ("fdr", "FDR", "lower"),
    ("stop_time_motion_ms", "Stop time, arm motion (ms)", "higher"),
    ("restart_time_motion_ms", "Restart time, arm motion (ms)", "higher"),
    ("stop_time_offline_ms", "Stop time, offline x >= 0.4 m (ms)", "higher"),
    ("restart_time_offline_ms", "Restart time, offline x >= 0.4 m (ms)", "higher"),
    ("rest_share_pct", "Time in rest mode (%)", None),
    ("off_circle_share_pct", "Time off the stirring circle (%)", None),
)


def reference_rest(rec: Any, scene: StirringScene) -> np.ndarray:
    """CUR's mode decision ``(N,)`` at every MPC step: a current wrist within epsilon of the pot."""
    wrists = rec.human[:, list(WRIST_INDICES)]
    return np.asarray((pot_distance(wrists, scene.pot_center) <= scene.epsilon).any(axis=1))


def _off_circle(rec: Any, scene: StirringScene, settings: TableSettings) -> np.ndarray:
    """``(N,)`` True where the recorded end effector is off the stirring circle."""
    center = np.asarray(scene.stir_center)
    return motion_rest_signal(rec.ee, center, scene.stir_radius, settings.off_circle_m)


def _runs(
    recs: Sequence[Any], cur: Sequence[Any] | None, scene: StirringScene, settings: TableSettings
) -> tuple[list, list, list]:
    """Per recording: the mode, motion (needs CUR's runs) and offline signals the metrics pool."""
    mode_runs, motion_runs, offline_runs = [], [], []
    for i, rec in enumerate(recs):
        events = reference_events(rec.times, reference_rest(rec, scene))
        mode_runs.append((rec.times, rec.mode_mask("rest"), events))
        if cur is not None:
            ref_motion = _off_circle(cur[i], scene, settings)
            motion_runs.append(
                (rec.times, _off_circle(rec, scene, settings), reference_events(cur[i].times, ref_motion))
            )
        s = slice(None, None, OFFLINE_STRIDE)
        offline_runs.append(
            (rec.frame_times[s], rec.frame_current_x_max[s], rec.frame_forecast_wrists[s, 1, 0])
        )
    return mode_runs, motion_runs, offline_runs


def _model_cells(
    recs: Sequence[Any], cur: Sequence[Any] | None, scene: StirringScene, settings: TableSettings
) -> tuple[dict[str, Cell], int]:
    """Row key -> the cell of one forecaster, and the number of reference events."""
    mode_runs, motion_runs, offline_runs = _runs(recs, cur, scene, settings)
    m = stirring_metrics(mode_runs, settings.horizon_s, settings.fdr_tolerance_s)
    cells: dict[str, Cell] = {
        "stop_time_ms": m.stop_time,
        "restart_time_ms": m.restart_time,
        "fdr": m.false_detections,
    }
    cells["stop_time_motion_ms"] = cells["restart_time_motion_ms"] = None
    if motion_runs:
        mm = stirring_metrics(motion_runs, settings.horizon_s, settings.fdr_tolerance_s)
        cells["stop_time_motion_ms"], cells["restart_time_motion_ms"] = mm.stop_time, mm.restart_time
    cells["stop_time_offline_ms"] = cells["restart_time_offline_ms"] = None
    if not any(r.meta.get("occupancy") for r in recs):
        off = offline_stirring(offline_runs, settings.offline_threshold_x, settings.horizon_s)
        cells["stop_time_offline_ms"], cells["restart_time_offline_ms"] = off.stop_time, off.restart_time
    cells["rest_share_pct"] = summarize([100.0 * float(r.mode_mask("rest").mean()) for r in recs], "%")
    cells["off_circle_share_pct"] = summarize(
        [100.0 * float(_off_circle(r, scene, settings).mean()) for r in recs], "%"
    )
    return cells, sum(len(r[2]) for r in mode_runs)


def stirring_table(recordings: Recordings, scene: StirringScene, settings: TableSettings) -> PlanningTable:
    """The stirring rows (see the module docstring); ``cur`` must be among the models for motion."""
    cur = recordings.get("cur")
    by_row: dict[str, dict[str, Cell]] = {key: {} for key, _, _ in ROWS}
    n_events = None
    for model, recs in recordings.items():
        cells, n_events = _model_cells(recs, cur, scene, settings)
        for key, cell in cells.items():
            by_row[key][model] = cell
    rows = [MetricRow(key, label, by_row[key], better) for key, label, better in ROWS]
    episodes = len(next(iter(recordings.values()))) if recordings else 0
    notes = [f"{n_events} reaches into the pot (reference: CUR's switches to rest) in {episodes} episode(s)."]
    return PlanningTable("reactive_stirring", list(recordings), rows, notes)
