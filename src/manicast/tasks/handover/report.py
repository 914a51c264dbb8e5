"""What handover declares to the report: its metrics, its evidence for O1-O5 and its sanity row."""

from __future__ import annotations

from manicast.tasks.metrics.table import PlanningTable
from manicast.tasks.reporting import Evidence, TaskReport, cell_value


def sanity_rows(table: PlanningTable) -> list[str]:
    """WORST's correct goal rate (it forecasts no wrist)."""
    worst = cell_value(table, "correct_goal_rate", "worst")
    return [
        "WORST's correct goal rate in handovers is "
        f"{'n/a' if worst is None else f'{100 * worst:.0f} %'} (it forecasts no wrist)."
    ]


REPORT = TaskReport(
    metrics=(
        "goal_detection_ms",
        "correct_goal_rate",
        "path_length_mm",
        "time_to_goal_s",
        "goal_detection_offline_ms",
    ),
    evidence=(
        Evidence(
            "O1", "goal_detection_ms", "handover goal-detection gain", ("manicast",), "positive", unit=" ms"
        ),
        Evidence("O1", "path_length_mm", "handover path", ("manicast", "cur"), unit=" mm"),
        Evidence(
            "O2",
            "correct_goal_rate",
            "handover correct goal",
            ("cvm", "manicast"),
            "at_most",
            unit=" %",
            scale=100.0,
        ),
        Evidence(
            "O4",
            "goal_detection_ms",
            "handover goal-detection gain",
            ("manicast", "finetuned"),
            "greater",
            unit=" ms",
            claim=True,
        ),
    ),
    sanity=sanity_rows,
    transitions=True,
    figures=(
        (
            "handover_paths",
            "End-effector paths during one handover, top and side views (the paper's Fig. 5).",
        ),
    ),
)
