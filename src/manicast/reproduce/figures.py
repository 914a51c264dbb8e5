"""Stage 6, figures: Fig. 3-5 style figures, the table-setting distances, event-aligned errors, a GIF.

Writes ``OUT/figures/`` (``forecast_errors.png``, ``event_aligned.png``, ``stirring_wrist_x.png``,
``handover_paths.png``, ``table_setting_distance.png``, ``closed_loop.gif``); its record is
``OUT/stages/figures.json`` (:class:`~manicast.reproduce.records.FiguresOutput`). The risk stage's
coverage and trade-off figures are written beside them by that stage.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from manicast.reproduce.profile import ReproduceProfile
from manicast.reproduce.records import FiguresOutput, RunInputs
from manicast.sim.evaluate import PlanEvalConfig
from manicast.sim.recording import Recording

logger = logging.getLogger(__name__)

#: The stage's name in the report's timing table.
TIMING = "figures"


def _stirring_figures(
    recs: dict[str, list[Recording]], config: PlanEvalConfig, fig_dir: Path, profile: ReproduceProfile
) -> dict[str, Path]:
    """Stirring: the wrist-x figure (Fig. 4) and the animation of one closed loop."""
    from manicast.report.animation import animate_run
    from manicast.report.figures import wrist_x_figure

    first = {m: r[0] for m, r in recs.items() if r}
    pick = next((m for m in ("manicast", "manicast-w", "finetuned", "cur") if m in first), next(iter(first)))
    return {
        "wrist_x": wrist_x_figure(first, fig_dir / "stirring_wrist_x.png"),
        "animation": animate_run(first[pick], fig_dir / "closed_loop.gif", max_seconds=profile.animation_s),
    }


def _handover_figures(
    recs: dict[str, list[Recording]], config: PlanEvalConfig, fig_dir: Path, profile: ReproduceProfile
) -> dict[str, Path]:
    """Handover: the end-effector paths during the first recorded handover (Fig. 5)."""
    from manicast.report.figures import handover_paths_figure
    from manicast.tasks.handover.table import recorded_handovers

    for i, rec in enumerate(next(iter(recs.values()))):
        events = recorded_handovers(rec)
        if events:
            ev = events[0]
            chosen = {m: r[i] for m, r in recs.items() if m != "worst"}
            grasp = config.scene("handover").grasp_position(np.asarray(ev.location))
            return {
                "handover_paths": handover_paths_figure(chosen, ev, grasp, fig_dir / "handover_paths.png")
            }
    return {}


def _table_setting_figures(
    recs: dict[str, list[Recording]], config: PlanEvalConfig, fig_dir: Path, profile: ReproduceProfile
) -> dict[str, Path]:
    """Table setting: the human-robot distance over the first test episode."""
    from manicast.report.figures import min_distance_figure

    first = {m: r[0] for m, r in recs.items() if r}
    threshold = config.scene("table_setting").contact_threshold
    return {"min_distance": min_distance_figure(first, fig_dir / "table_setting_distance.png", threshold)}


#: Task -> the drawing of its figures (the keys and captions are the task's ``TaskSpec.report.figures``).
TASK_FIGURES: dict[str, Callable[..., dict[str, Path]]] = {
    "reactive_stirring": _stirring_figures,
    "handover": _handover_figures,
    "table_setting": _table_setting_figures,
}


def _figures(
    out: Path,
    forecast: dict[str, Any] | None,
    recordings: dict[str, dict[str, list[Recording]]],
    config: PlanEvalConfig,
    profile: ReproduceProfile,
) -> dict[str, Path]:
    """The forecasting figure, then each registered task's that has recordings and a drawing."""
    from manicast.report.figures import forecast_error_figure
    from manicast.tasks.registry import TASK_SPECS

    fig_dir = out / "figures"
    figures: dict[str, Path] = {}
    if forecast is not None:
        figures["forecast_errors"] = forecast_error_figure(forecast, fig_dir / "forecast_errors.png")
    for name in TASK_SPECS:
        if recordings.get(name) and name in TASK_FIGURES:
            figures.update(TASK_FIGURES[name](recordings[name], config, fig_dir, profile))
    return figures


def run_figures(
    out: Path,
    inputs: RunInputs,
    forecast: dict[str, Any] | None,
    recordings: dict[str, dict[str, list[Recording]]],
    config: PlanEvalConfig,
) -> FiguresOutput:
    """Draw every figure of the report from the forecasting results and the closed-loop recordings.

    Args:
        out: the run directory.
        inputs: the run's profile (the animation's length).
        forecast: the forecasting evaluation's ``to_dict()`` (None: its figures are left out).
        recordings: task -> forecaster -> closed-loop runs (the plan stage's).
        config: the planning evaluation (the tasks' scenes).
    """
    from manicast.report.figures import event_aligned_figure

    t0 = time.perf_counter()
    figures = _figures(out, forecast, recordings, config, inputs.profile)
    event = (
        None if forecast is None else event_aligned_figure(forecast, out / "figures" / "event_aligned.png")
    )
    if event is not None:
        figures["event_aligned"] = event
    rel = {
        k: str(Path(p).relative_to(out)) if Path(p).is_relative_to(out) else str(p)
        for k, p in figures.items()
    }
    return FiguresOutput(rel, {TIMING: time.perf_counter() - t0})
