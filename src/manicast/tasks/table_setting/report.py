"""What table setting declares to the report: its metrics and how the conformal stage reports it.

Its windows are annotated as all transition, so it brings no paired T-metric checks
(``transitions=False``) and no planning evidence to O1-O5 (the paper's observations rest on
stirring and handover); with risk bounds it is the task whose capsules are inflated.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from manicast.tasks.metrics.table import PlanningTable
from manicast.tasks.reporting import RiskReport, TaskReport, fmt, mean_of, summary_cells


def pooled(table: PlanningTable, models: Sequence[str]) -> dict[str, Any]:
    """Pooled table-setting numbers over the runs of ``models`` (every episode of each)."""
    dist = summary_cells(table, "min_distance_mm", models)
    contacts = summary_cells(table, "contacts", models)
    done = summary_cells(table, "completion_time_s", models)
    goals = summary_cells(table, "goals_reached_pct", models)
    all_done = [v for c in done for v in c.values]
    return {
        "runs": sum(c.n + c.missing for c in done),
        "contacts": int(round(sum(v for c in contacts for v in c.values))),
        "min_distance_mm": min((v for c in dist for v in c.values), default=None),
        "mean_min_distance_mm": mean_of([v for c in dist for v in c.values]),
        "completed": len(all_done),
        "completion_time_s": mean_of(all_done),
        "goals_reached_pct": mean_of([v for c in goals for v in c.values]),
    }


def risk_sentence(key: str, plain: Mapping[str, Any], risk: Mapping[str, Any]) -> str:
    """What a level costs and buys in table setting against the plain runs."""

    def pair(name: str, unit: str = "", digits: int = 1) -> str:
        return f"{fmt(plain.get(name), unit, digits)} → {fmt(risk[name], unit, digits)}"

    return (
        f"Table setting, alpha {key} vs plain ({risk['runs']} runs): contacts below 5 cm "
        f"{plain.get('contacts', '–')} → {risk['contacts']}; smallest human-robot distance "
        f"{pair('min_distance_mm', 'mm')} (mean of the runs' minima {pair('mean_min_distance_mm', 'mm')}); "
        f"runs completed {plain.get('completed', '–')} → {risk['completed']} of {risk['runs']}, mean "
        f"completion time of those {pair('completion_time_s', 's', 2)}; goals reached "
        f"{pair('goals_reached_pct', '%')}."
    )


def risk_check(key: str, plain: Mapping[str, Any], risk: Mapping[str, Any]) -> dict[str, Any]:
    """The issue's closed-loop criterion at a level: no contact below 5 cm in any run."""
    return {
        "check": f"Table setting, alpha {key}: no contact below 5 cm in the evaluated runs",
        "holds": risk["contacts"] == 0,
        "why": f"{risk['contacts']} contact(s) in {risk['runs']} run(s) "
        f"(plain: {plain.get('contacts', 'not run')})",
    }


REPORT = TaskReport(
    metrics=("min_distance_mm", "time_below_s", "contacts", "completion_time_s", "goals_reached_pct"),
    risk=RiskReport(
        pool=pooled,
        sentence=risk_sentence,
        rows=(
            ("min_distance_mm", "min distance (mm)"),
            ("contacts", "contacts < 5 cm (per run)"),
            ("completion_time_s", "completion time (s)"),
            ("goals_reached_pct", "goals reached (%)"),
        ),
        check=risk_check,
    ),
    figures=(("min_distance", "Human-robot distance over a table-setting episode (5 cm line)."),),
)
