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
from manicast.report.tables import model_label, planning_csv, planning_markdown, task_title
from manicast.tasks.metrics.table import PlanningTable

#: Metrics shown in the report's paired-comparison tables (results.json has all of them).
PAIRED_COLUMNS: tuple[str, ...] = ("all_joints_ade", "wrists_fde", "t_all_joints_ade", "t_wrists_fde")

#: The figures of no one task, with their captions (each task's are its ``TaskSpec.report.figures``).
FIGURE_CAPTIONS: dict[str, str] = {
    "forecast_errors": "Forecasting errors with standard-error bars (the paper's Fig. 3).",
    "event_aligned": "Forecast error vs time since reach onset (the start of each annotated transition "
    "window; a window's time is its last observed frame, when the forecast is made), averaged over the "
    "onsets of the test split, per forecaster (learned models: seed-averaged errors).",
    "animation": "One closed-loop episode: the partner's skeleton (black), the forecast (dashed) with both "
    "wrists' forecast paths, and the arm (blue).",
}


def figure_captions() -> dict[str, str]:
    """Every figure the report knows, in order, with its caption: Fig. 3, each registered task's, the rest."""
    from manicast.tasks.registry import TASK_SPECS

    first, *rest = FIGURE_CAPTIONS.items()
    tasks = {key: caption for spec in TASK_SPECS.values() for key, caption in spec.report.figures}
    return {first[0]: first[1], **tasks, **dict(rest)}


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
        notes: further sentences (what is missing, caveats).
        deviations: every way the run departs from the paper's protocol, listed in one place.
        data_table: the data summary as a markdown table.
        paired: results.json's ``paired`` section (task -> ``"a_vs_b"`` -> metric -> diff, ci95).
        controls: sentences on the two controls (random P_T, shuffled annotations).
        statistics: sentences saying how the intervals and paired tests were computed.
        checks: the method's claims checked on this run (``acceptance_checks``).
        conformal_markdown: the calibrated-uncertainty section
            (:func:`~manicast.report.conformal_section.conformal_markdown`), or None (not run).
        real_motion_markdown: the real-motion section (held-out real recordings per regime and
            recording, ``reproduce --real-eval``), or None (not run).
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
    deviations: list[str] = field(default_factory=list)
    data_table: str | None = None
    paired: dict[str, Any] | None = None
    controls: list[str] = field(default_factory=list)
    statistics: list[str] = field(default_factory=list)
    checks: list[dict[str, Any]] = field(default_factory=list)
    conformal_markdown: str | None = None
    real_motion_markdown: str | None = None


def _paired_cell(cell: dict[str, Any] | None) -> str:
    if cell is None:
        return "–"
    if cell.get("episodes", 2) < 2:
        return f"{cell['diff']:+.1f} (1 episode: no interval)"
    lo, hi = cell["ci95"]
    text = f"{cell['diff']:+.1f} [{lo:+.1f}, {hi:+.1f}]"
    return f"**{text}**" if lo > 0 or hi < 0 else text


def paired_markdown(paired: dict[str, Any], columns: tuple[str, ...] = PAIRED_COLUMNS) -> str:
    """Paired differences as one table per task: comparisons as rows, metrics as columns (mm).

    A cell is ``diff [lo, hi]``; bold when the 95 % interval excludes 0 (negative: the first model
    of the row is better).
    """
    from manicast.forecast.metrics import METRIC_LABELS

    lines: list[str] = []
    for task, by_pair in paired.items():
        if not by_pair:
            continue
        lines += [f"### {task_title(task)}", ""]
        lines += ["| comparison (a - b) | " + " | ".join(METRIC_LABELS[c] for c in columns) + " | episodes |"]
        lines += ["|---|" + "|".join(["---:"] * (len(columns) + 1)) + "|"]
        for key, cells in by_pair.items():
            a, b = key.split("_vs_")
            n = next(iter(cells.values()))["episodes"] if cells else 0
            row = [_paired_cell(cells.get(c)) for c in columns]
            lines.append(f"| {model_label(a)} - {model_label(b)} | " + " | ".join(row) + f" | {n} |")
        lines.append("")
    return "\n".join(lines)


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
    lines = _head_lines(inputs, mpc_step_markdown(out))
    lines += _forecast_lines(inputs, out)
    if inputs.real_motion_markdown:
        lines += [inputs.real_motion_markdown.strip(), ""]
    lines += _planning_lines(inputs, out)
    if inputs.conformal_markdown:
        lines += [inputs.conformal_markdown.strip(), ""]
    lines += _tail_lines(inputs, out)
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def mpc_step_markdown(out: Path) -> str | None:
    """The planner's step time in the run's closed loops, as a markdown table (None: no recording).

    Read from the planning recordings the run wrote (``out/plan/<task>/recordings/**/*.npz``:
    each step's :attr:`~manicast.sim.recording.Recording.compute_ms`, the wall time of one MPC
    command), per planner size (particles x horizon of the recording's config): steps, median
    and p99, milliseconds. The closed loops run on the offline clock (not against a deadline),
    so these are the step's times on this machine under the run's own load.
    """
    import numpy as np

    steps: dict[tuple[int, int, Any], list[np.ndarray]] = {}
    for path in sorted((out / "plan").glob("*/recordings/**/*.npz")):
        with np.load(path) as data:
            if "compute_ms" not in data.files or "meta" not in data.files:
                continue
            config = json.loads(str(data["meta"])).get("config", {})
            mppi = config.get("mpc", {}).get("mppi", {})
            key = (mppi.get("num_particles"), mppi.get("horizon"), config.get("threads"))
            steps.setdefault(key, []).append(np.asarray(data["compute_ms"], dtype=np.float64))
    rows = []
    for (k, h, threads), parts in steps.items():
        ms = np.concatenate(parts)
        if ms.size:
            thread_text = "torch's default" if threads is None else str(threads)
            median, p99 = np.median(ms), np.percentile(ms, 99)
            rows.append(f"| {k} x {h} | {thread_text} | {ms.size} | {median:.1f} | {p99:.1f} |")
    if not rows:
        return None
    head = [
        "| MPC step: particles x horizon | threads | steps | median (ms) | p99 (ms) |",
        "|---|---|---:|---:|---:|",
    ]
    return "\n".join([*head, *rows])


def _head_lines(inputs: ReportInputs, mpc_steps: str | None = None) -> list[str]:
    """Title, timings (and the MPC step's, :func:`mpc_step_markdown`), deviations, data and statistics."""
    lines = [f"# {inputs.title}", "", f"Profile: {inputs.profile}", "", f"Command: `{inputs.command}`", ""]
    if inputs.timings_s:
        total = sum(inputs.timings_s.values())
        lines += ["## Timings", "", "| stage | wall time (s) |", "|---|---:|"]
        lines += [f"| {k} | {v:.1f} |" for k, v in inputs.timings_s.items()]
        lines += [f"| total | {total:.1f} |", ""]
    if mpc_steps:
        if not inputs.timings_s:
            lines += ["## Timings", ""]
        lines += [
            "The planner's step in the closed loops of the planning evaluation (wall time of one MPC "
            "command, every recorded step):",
            "",
            mpc_steps,
            "",
        ]
    if inputs.deviations:
        lines += ["## Deviations from the paper", "", *[f"- {d}" for d in inputs.deviations], ""]
    if inputs.data or inputs.data_table:
        lines += ["## Data", ""]
        lines += [inputs.data_table.strip(), ""] if inputs.data_table else []
        lines += [*[f"- {d}" for d in inputs.data], ""]
    if inputs.statistics:
        lines += ["## How the statistics are computed", "", *[f"- {d}" for d in inputs.statistics], ""]
    return lines


def _forecast_lines(inputs: ReportInputs, out: Path) -> list[str]:
    """Forecasting, paired-comparison, control and event-aligned sections."""
    lines = ["## Forecasting (Table 1 layout, per task)", ""]
    lines += [inputs.forecast_markdown.strip(), ""] if inputs.forecast_markdown else ["Not run.", ""]
    if inputs.paired:
        lines += [
            "## Paired comparisons (same windows)",
            "",
            "Mean per-window difference a - b in mm with its episode-bootstrap 95 % interval; negative: "
            "a is better; bold: the interval excludes 0.",
            "",
            paired_markdown(inputs.paired),
        ]
    if inputs.controls:
        lines += ["## Controls", "", *[f"- {c}" for c in inputs.controls], ""]
    if "event_aligned" in inputs.figures:
        lines += [
            "## Event-aligned errors",
            "",
            f"![event_aligned]({_rel(inputs.figures['event_aligned'], out)})",
            "",
            f"*{FIGURE_CAPTIONS['event_aligned']}*",
            "",
        ]
    return lines


def _planning_lines(inputs: ReportInputs, out: Path) -> list[str]:
    """Planning tables (each also written to ``out/planning_<task>.csv``), sanity rows, O1-O5, checks."""
    lines = ["## Planning (Table 2 layout)", ""]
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
    lines += [f"- {o}" for o in observations(inputs.planning, inputs.forecast_results, inputs.paired)]
    lines += [""]
    if inputs.checks:
        lines += [
            "## The method's claims, checked on this run",
            "",
            "| check | holds | numbers |",
            "|---|---|---|",
        ]
        lines += [f"| {c['check']} | {'yes' if c['holds'] else 'no'} | {c['why']} |" for c in inputs.checks]
        lines += [""]
    return lines


def _tail_lines(inputs: ReportInputs, out: Path) -> list[str]:
    """Figures, notes and settings sections."""
    lines: list[str] = []
    if inputs.figures:
        lines += ["## Figures", ""]
        for key, caption in figure_captions().items():
            if key in inputs.figures and key != "event_aligned":
                lines += [f"![{key}]({_rel(inputs.figures[key], out)})", "", f"*{caption}*", ""]
    if inputs.notes:
        lines += ["## Notes", "", *[f"- {n}" for n in inputs.notes], ""]
    if inputs.settings:
        lines += ["## Settings", "", "```json", json.dumps(inputs.settings, indent=1, default=str), "```", ""]
    return lines
