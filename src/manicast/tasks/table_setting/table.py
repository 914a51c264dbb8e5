"""The table-setting rows of the planning table (Table 2), from closed-loop recordings.

Minimum human-robot distance, time and number of contacts below the scene's contact threshold
(5 cm), completion time and share of goals reached; distances are between the arm's spheres and the
partner's actual capsules.
"""

from __future__ import annotations

import numpy as np

from manicast.tasks.metrics.table import Cell, MetricRow, PlanningTable, Recordings, TableSettings
from manicast.tasks.table_setting.metrics import contact_stats, table_setting_metrics
from manicast.tasks.table_setting.scene import TableSettingScene


def table_setting_table(
    recordings: Recordings, scene: TableSettingScene, settings: TableSettings
) -> PlanningTable:
    """The table-setting rows (see the module docstring); ``settings`` is not needed by this task."""
    rows: dict[str, dict[str, Cell]] = {k: {} for k in ("min", "below", "contacts", "done", "goals")}
    for model, recs in recordings.items():
        stats, completion, reached = [], [], []
        for rec in recs:
            stats.append(contact_stats(rec.times, rec.distance, scene.contact_threshold))
            total = len(rec.meta.get("task_description", {}).get("goals", []))
            done = rec.mode_mask("done")
            completion.append(float(rec.times[np.argmax(done)] - rec.times[0]) if done.any() else None)
            reached.append((int(rec.progress[-1]) if rec.num_steps else 0, total))
        m = table_setting_metrics(stats, completion, reached)
        rows["min"][model] = m.min_distance
        rows["below"][model] = m.time_below
        rows["contacts"][model] = m.contacts
        rows["done"][model] = m.completion_time
        rows["goals"][model] = m.goals_reached
    thr = f"{scene.contact_threshold * 100:.0f} cm"
    table_rows = [
        MetricRow("min_distance_mm", "Min human-robot distance (mm)", rows["min"], "higher"),
        MetricRow("time_below_s", f"Time below {thr} (s)", rows["below"], "lower"),
        MetricRow("contacts", f"Contacts below {thr}", rows["contacts"], "lower"),
        MetricRow("completion_time_s", "Completion time (s)", rows["done"], "lower"),
        MetricRow("goals_reached_pct", "Goals reached (%)", rows["goals"], "higher"),
    ]
    episodes = len(next(iter(recordings.values()))) if recordings else 0
    notes = [f"{episodes} episode(s); distances between the arm's spheres and the partner's actual capsules."]
    return PlanningTable("table_setting", list(recordings), table_rows, notes)
