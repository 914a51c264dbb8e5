"""``report.md``: the tables, figures and checks of one reproduction run, in one markdown file.

:func:`build_report` only lays out what it is given; every number comes from the run that produced
its inputs (the forecasting result, the planning tables, the timings). Figures are referenced by
paths relative to the report.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from manicast.report.observations import manicast_vs_finetuned, observations, sanity_rows
from manicast.report.tables import planning_csv, planning_markdown
from manicast.sim.evaluate import PlanningTable

#: The figures the report knows, in order, with their captions.
FIGURE_CAPTIONS: dict[str, str] = {
    "wrist_x": "Wrist x of the partner over a stirring test episode and each model's forecast final wrist x "
    "(x >= 0.4 m: near the pot; the paper's Fig. 4).",
    "forecast_errors": "Forecasting errors with standard-error bars (the paper's Fig. 3).",
    "handover_paths": "End-effector paths during one handover, top and side views (the paper's Fig. 5).",
    "min_distance": "Human-robot distance over a table-setting episode (5 cm line).",
    "animation": "One closed-loop episode: the partner's skeleton (black), the forecast (dashed) with both "
    "wrists' forecast paths, and the arm (blue).",
}


@dataclass
class ReportInputs:
    """What a report shows.

    Attributes:
        title: first heading.
        profile: ``"quick"`` or ``"full"`` and what that meant (a sentence).
        command: the command that produced the run.
        timings_s: stage -> wall time in seconds.
        data: sentences describing the data (episodes, windows, transition counts).
        forecast_markdown: Table 1 as markdown (from ``manicast.forecast.evaluate``), or None.
        forecast_results: its ``to_dict()``, for the checks, or None.
        planning: task -> planning table.
        figures: figure key (see :data:`FIGURE_CAPTIONS`) -> file, relative to the report or absolute.
        settings: the resolved settings, printed as JSON at the end.
        notes: further sentences (deviations, what is missing).
    """

    title: str
    profile: str
    command: str
    timings_s: dict[str, float] = field(default_factory=dict)
    data: list[str] = field(default_factory=list)
    forecast_markdown: str | None = None
    forecast_results: dict[str, Any] | None = None
    planning: dict[str, PlanningTable] = field(default_factory=dict)
    figures: dict[str, Path] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _rel(path: Path, root: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(root.resolve()))
    except ValueError:
        return str(path)


def build_report(out_dir: str | Path, inputs: ReportInputs) -> Path:
    """Write ``out_dir/report.md`` (and the planning tables as ``planning_<task>.csv``).

    Returns:
        The report's path.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"# {inputs.title}", "", f"Profile: {inputs.profile}", "", f"Command: `{inputs.command}`", ""]
    if inputs.timings_s:
        total = sum(inputs.timings_s.values())
        lines += ["## Timings", "", "| stage | wall time (s) |", "|---|---:|"]
        lines += [f"| {k} | {v:.1f} |" for k, v in inputs.timings_s.items()]
        lines += [f"| total | {total:.1f} |", ""]
    if inputs.data:
        lines += ["## Data", "", *[f"- {d}" for d in inputs.data], ""]
    lines += ["## Forecasting (Table 1 layout)", ""]
    lines += [inputs.forecast_markdown.strip(), ""] if inputs.forecast_markdown else ["Not run.", ""]
    lines += ["## Planning (Table 2 layout)", ""]
    if not inputs.planning:
        lines += ["Not run.", ""]
    for task, table in inputs.planning.items():
        lines += [planning_markdown(table), ""]
        csv_path = out / f"planning_{task}.csv"
        csv_path.write_text(planning_csv(table), encoding="utf-8")
        lines += [f"CSV: [{csv_path.name}]({csv_path.name})", ""]
    lines += ["## Sanity rows (measured)", "", *[f"- {s}" for s in sanity_rows(inputs.planning)], ""]
    comparisons = manicast_vs_finetuned(inputs.planning, inputs.forecast_results)
    lines += ["## ManiCast vs FineTuned", ""]
    lines += [f"- {c}" for c in comparisons] if comparisons else ["- Not both in this run."]
    lines += ["", "## The paper's observations O1-O5, here", ""]
    lines += [f"- {o}" for o in observations(inputs.planning, inputs.forecast_results)]
    lines += [""]
    if inputs.figures:
        lines += ["## Figures", ""]
        for key, caption in FIGURE_CAPTIONS.items():
            if key in inputs.figures:
                lines += [f"![{key}]({_rel(inputs.figures[key], out)})", "", f"*{caption}*", ""]
    if inputs.notes:
        lines += ["## Notes", "", *[f"- {n}" for n in inputs.notes], ""]
    if inputs.settings:
        lines += ["## Settings", "", "```json", json.dumps(inputs.settings, indent=1, default=str), "```", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
