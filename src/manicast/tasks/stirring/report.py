"""What reactive stirring declares to the report: its metrics, its evidence for O1-O5, sanity rows, risk."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from manicast.tasks.metrics.common import Rate
from manicast.tasks.metrics.table import PlanningTable
from manicast.tasks.reporting import Evidence, RiskReport, TaskReport, cell_value, fmt, mean_of, summary_cells
from manicast.tasks.stirring.table import ROWS


def _f(v: float | None, unit: str = "") -> str:
    return "n/a" if v is None else f"{v:.1f}{unit}"


def sanity_rows(table: PlanningTable) -> list[str]:
    """FUT's and CUR's stop gains, FUT's restart gain (and why it is not 1 s), WORST retracted."""
    fut, cur = cell_value(table, "stop_time_ms", "fut"), cell_value(table, "stop_time_ms", "cur")
    offline = cell_value(table, "restart_time_offline_ms", "fut")
    rest, off = (
        cell_value(table, "rest_share_pct", "worst"),
        cell_value(table, "off_circle_share_pct", "worst"),
    )
    return [
        f"FUT's stop-time gain is {_f(fut, ' ms')} (1000 ms by construction of the 1 s horizon); "
        f"CUR's is {_f(cur, ' ms')} (0 by definition).",
        f"FUT's restart-time gain is {_f(cell_value(table, 'restart_time_ms', 'fut'), ' ms')}: with the rest "
        "mode held while any forecast step is near the pot, a restart can be anticipated by at most one "
        "forecast step (40 ms); the paper's 1000 ms corresponds to the final-step signal of the offline "
        f"evaluation (measured offline here: {_f(offline, ' ms')}; the release's open window "
        "cs - 1 < fs < cs leaves out a gain of exactly 1 s).",
        f"WORST keeps the task in rest mode {_f(rest, ' %')} of the time and the arm off the stirring "
        f"circle {_f(off, ' %')} of the time.",
    ]


def pooled(table: PlanningTable, models: Sequence[str]) -> dict[str, Any]:
    """Pooled stirring numbers: gains averaged over the reaches of every model, detections summed."""
    stop = summary_cells(table, "stop_time_ms", models)
    restart = summary_cells(table, "restart_time_ms", models)
    rest = summary_cells(table, "rest_share_pct", models)
    fdr_row = next((r for r in table.rows if r.key == "fdr"), None)
    rates = [c for m in models if fdr_row is not None and isinstance(c := fdr_row.cells.get(m), Rate)]
    return {
        "stop_time_gain_ms": mean_of([v for c in stop for v in c.values]),
        "restart_time_gain_ms": mean_of([v for c in restart for v in c.values]),
        "false_detections": sum(r.hits for r in rates),
        "detections": sum(r.total for r in rates),
        "rest_share_pct": mean_of([v for c in rest for v in c.values]),
    }


def risk_sentence(key: str, plain: Mapping[str, Any], risk: Mapping[str, Any]) -> str:
    """What a level changes in stirring (the inflated trigger) against the plain runs."""
    return (
        f"Stirring, alpha {key} with the inflated trigger vs plain: stop-time gain "
        f"{fmt(plain.get('stop_time_gain_ms'), 'ms')} → {fmt(risk['stop_time_gain_ms'], 'ms')}; restart-time "
        f"gain {fmt(plain.get('restart_time_gain_ms'), 'ms')} → {fmt(risk['restart_time_gain_ms'], 'ms')}; "
        f"false detections {plain.get('false_detections', '–')}/{plain.get('detections', '–')} → "
        f"{risk['false_detections']}/{risk['detections']}; time in rest mode "
        f"{fmt(plain.get('rest_share_pct'), '%')} → {fmt(risk['rest_share_pct'], '%')}."
    )


REPORT = TaskReport(
    metrics=tuple(key for key, _, _ in ROWS),
    evidence=(
        Evidence("O1", "stop_time_ms", "stirring stop-time gain", ("manicast",), "positive", unit=" ms"),
        Evidence("O2", "fdr", "stirring FDR", ("cvm", "manicast"), "at_least", unit=" %", scale=100.0),
        Evidence("O2", "rest_share_pct", "stirring time at rest", ("worst",), "above", 90.0, unit=" %"),
        Evidence("O3", "stop_time_ms", "stirring stop-time gain", ("base", "scratch"), unit=" ms"),
        Evidence(
            "O4",
            "stop_time_ms",
            "stirring stop-time gain",
            ("manicast", "finetuned"),
            "greater",
            unit=" ms",
            claim=True,
        ),
        Evidence(
            "O5",
            "stop_time_ms",
            "stirring stop-time gain",
            ("manicast-w", "manicast"),
            "at_least",
            unit=" ms",
        ),
    ),
    sanity=sanity_rows,
    transitions=True,
    figures=(
        (
            "wrist_x",
            "Wrist x of the partner over a stirring test episode and each model's forecast final wrist x "
            "(x >= 0.4 m: near the pot; the paper's Fig. 4).",
        ),
    ),
    risk=RiskReport(
        pool=pooled,
        sentence=risk_sentence,
        rows=(
            ("stop_time_ms", "stop-time gain (ms)"),
            ("restart_time_ms", "restart-time gain (ms)"),
            ("fdr", "false detection rate"),
            ("rest_share_pct", "time in rest (%)"),
        ),
    ),
)
