"""Planning tables as markdown and CSV, in the paper's Table 2 layout (metrics as rows, models as columns).

A cell is a :class:`~manicast.tasks.metrics.common.Summary` (printed ``mean (± se)``; ``n/a`` when no
event had a value, with the number of events without a value noted as ``[k missing]``) or a
:class:`~manicast.tasks.metrics.common.Rate` (printed as a percentage with ``hits/total``), or None
(``–``: the metric does not apply, e.g. goal detection for WORST). The best non-oracle value of a
row is bold when the row says which direction is better; FUT is an oracle.
"""

from __future__ import annotations

import csv
import io

from manicast.tasks.metrics.common import Rate, Summary
from manicast.tasks.metrics.table import MetricRow, PlanningTable
from manicast.tasks.registry import TASK_SPECS

#: Forecasters that see the recorded future: never marked best.
ORACLES: frozenset[str] = frozenset({"fut"})

#: Column labels of the paper's models, by forecaster name.
MODEL_LABELS: dict[str, str] = {
    "cur": "CUR",
    "fut": "FUT",
    "cvm": "CVM",
    "worst": "WORST",
    "base": "Base",
    "scratch": "Scratch",
    "finetuned": "FineTuned",
    "manicast-t": "ManiCast-T",
    "manicast": "ManiCast",
    "manicast-w": "ManiCast-W",
}


def model_label(name: str) -> str:
    """The paper's name of a forecaster (its own name when unknown)."""
    return MODEL_LABELS.get(name, name)


def task_title(task: str) -> str:
    """The report's heading of a task (its data name when it is not registered)."""
    spec = TASK_SPECS.get(task)
    return spec.title if spec is not None else task


def _decimals(unit: str) -> int:
    return {"s": 2, "%": 1, "ms": 1, "mm": 1, "": 2}.get(unit, 2)


def cell_value(cell: Summary | Rate | None) -> float | None:
    """The number a cell is compared by (mean, or rate as a fraction); None when undefined."""
    if cell is None:
        return None
    if isinstance(cell, Rate):
        return cell.value
    return cell.mean


def format_cell(cell: Summary | Rate | None) -> str:
    """Markdown text of one cell (see the module docstring)."""
    if cell is None:
        return "–"
    if isinstance(cell, Rate):
        if cell.value is None:
            return "n/a (0/0)"
        return f"{100.0 * cell.value:.0f}% ({cell.hits}/{cell.total})"
    d = _decimals(cell.unit)
    if cell.mean is None:
        text = "n/a"
    else:
        text = f"{cell.mean:.{d}f} (± {cell.stderr:.{d}f})"
    if cell.missing:
        text += f" [{cell.missing} missing]"
    return text


def best_model(row: MetricRow, models: list[str]) -> str | None:
    """The non-oracle model with the best defined value of a row, or None."""
    if row.better is None:
        return None
    values = {m: cell_value(row.cells.get(m)) for m in models if m not in ORACLES}
    defined = {m: v for m, v in values.items() if v is not None}
    if len(defined) < 2:
        return None
    pick = max if row.better == "higher" else min
    target = pick(defined.values())
    winners = [m for m, v in defined.items() if v == target]
    return winners[0] if len(winners) == 1 else None


def planning_markdown(table: PlanningTable, title: bool = True) -> str:
    """The table as markdown, with its notes underneath."""
    header = ["Metric", *[model_label(m) for m in table.models]]
    lines = []
    if title:
        lines.append(f"### {task_title(table.task)}\n")
    lines += ["| " + " | ".join(header) + " |", "|---|" + "|".join(["---:"] * len(table.models)) + "|"]
    for row in table.rows:
        best = best_model(row, table.models)
        cells = []
        for m in table.models:
            text = format_cell(row.cells.get(m))
            cells.append(f"**{text}**" if m == best else text)
        arrow = {"higher": " ↑", "lower": " ↓"}.get(row.better or "", "")
        lines.append(f"| {row.label}{arrow} | " + " | ".join(cells) + " |")
    notes = [
        *table.notes,
        "Standard errors over events in parentheses; best non-oracle value per row in bold.",
    ]
    return "\n".join(lines) + "\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"


def planning_csv(table: PlanningTable) -> str:
    """The table as CSV: one line per (metric, model) with mean, standard error, n, missing, hits, total."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["task", "metric", "model", "mean", "stderr", "n", "missing", "hits", "total", "unit"])
    for row in table.rows:
        for m in table.models:
            cell = row.cells.get(m)
            if cell is None:
                writer.writerow([table.task, row.key, m, "", "", "", "", "", "", ""])
            elif isinstance(cell, Rate):
                value = "" if cell.value is None else f"{cell.value:.6g}"
                writer.writerow(
                    [table.task, row.key, m, value, "", cell.total, "", cell.hits, cell.total, "fraction"]
                )
            else:
                mean = "" if cell.mean is None else f"{cell.mean:.6g}"
                se = "" if cell.stderr is None else f"{cell.stderr:.6g}"
                writer.writerow([table.task, row.key, m, mean, se, cell.n, cell.missing, "", "", cell.unit])
    return buffer.getvalue()
