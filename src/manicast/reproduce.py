"""``manicast reproduce``: the paper's tables and figures from a fresh install, in one command.

The pipeline, every stage timed and its outputs kept under ``OUT``::

    OUT/data/comad/        1. generated CoMaD-format episodes (the three tasks, release layout)
    OUT/data/corpus/          and a single-person motion corpus (the role AMASS plays)
    OUT/runs/<recipe>/     2. the model family: Base (corpus), Scratch, then FineTuned, ManiCast-T,
                              ManiCast, ManiCast-W fine-tuned from Base (CoMaD train split)
    OUT/forecast/          3. forecasting metrics on the test split (Table 1 layout, horizon plot)
    OUT/plan/<task>/       4. closed-loop planning of every forecaster on the test episodes of each
                              task (Table 2 layout), recordings included
    OUT/figures/           5. Fig. 3-5 style figures, a table-setting distance plot, a GIF
    OUT/report.md             the report: every number in it comes from this run

Profiles: ``quick`` (a few short episodes, a small corpus, the training recipes' quick epochs, 128
MPPI particles, closed loops around each interaction only, two processes) finishes in about 20
minutes on a 2-core CPU; ``full`` uses the paper's settings (CoMaD's scale, 50 + 50 epochs, 500
particles, whole test episodes) and takes hours on a CPU.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from manicast.sim.evaluate import PlanEvalConfig, PlanningTable, planning_table, run_planning
from manicast.sim.recording import Recording
from manicast.sim.rollout import ClosedLoopConfig

logger = logging.getLogger(__name__)

#: The trained family, in training order (Base first: the others start from it).
FAMILY: tuple[str, ...] = ("base", "scratch", "finetuned", "manicast-t", "manicast", "manicast-w")
#: The baselines of the planning table, in the paper's column order.
BASELINES: tuple[str, ...] = ("cur", "fut", "cvm", "worst")
#: Tasks of the planning evaluation.
PLAN_TASKS: tuple[str, ...] = ("reactive_stirring", "handover", "table_setting")


@dataclass(frozen=True)
class ReproduceProfile:
    """The scale of a reproduction.

    Attributes:
        name: ``"quick"`` or ``"full"``.
        quick_data: generate the quick data set (a few short episodes per task).
        corpus_hours: hours of generated single-person motion for pre-training.
        quick_train: use the training recipes' quick profile.
        num_particles: MPPI particles of the closed loops.
        segments: ``"events"`` (around each interaction) or ``"episode"`` (whole test episodes).
        jobs: parallel closed-loop processes.
        seed: seed of the data, the training and the MPC.
        animation_s: seconds of closed loop animated.
        epochs: training epochs of every recipe (None: the recipe's, quick or paper); for smoke runs.
        horizon: MPC horizon steps (30: the paper's).
    """

    name: str
    quick_data: bool
    corpus_hours: float
    quick_train: bool
    num_particles: int
    segments: str
    jobs: int
    seed: int = 0
    animation_s: float = 12.0
    epochs: int | None = None
    horizon: int = 30

    def describe(self) -> str:
        """A sentence for the report."""
        data = "quick" if self.quick_data else "CoMaD-scale"
        epochs = "quick" if self.quick_train else "paper"
        span = "segments around each interaction" if self.segments == "events" else "whole episodes"
        return (
            f"{self.name}: {data} data, {self.corpus_hours:g} h corpus, {epochs} training epochs, "
            f"{self.num_particles} MPPI particles, closed loops over {span}, {self.jobs} process(es), "
            f"seed {self.seed}."
        )


PROFILES: dict[str, ReproduceProfile] = {
    "quick": ReproduceProfile("quick", True, 0.3, True, 128, "events", 2),
    "full": ReproduceProfile("full", False, 1.0, False, 500, "episode", 2, animation_s=20.0),
}


@dataclass
class ReproduceResult:
    """What a reproduction produced: the report, the tables and the stage timings (seconds)."""

    report: Path
    planning: dict[str, PlanningTable]
    forecast: dict[str, Any] | None
    timings_s: dict[str, float] = field(default_factory=dict)


def _timed(timings: dict[str, float], stage: str, fn: Callable[[], Any]) -> Any:
    logger.info("stage %s ...", stage)
    t0 = time.perf_counter()
    out = fn()
    timings[stage] = time.perf_counter() - t0
    logger.info("stage %s done in %.1f s", stage, timings[stage])
    return out


def _generate(out: Path, profile: ReproduceProfile, progress: bool) -> dict[str, Any]:
    from manicast.data.synth.generate import generate_corpus, generate_dataset

    summary = generate_dataset(
        out / "data" / "comad", seed=profile.seed, quick=profile.quick_data, progress=progress
    )
    corpus = generate_corpus(
        out / "data" / "corpus", hours=profile.corpus_hours, seed=profile.seed, progress=progress
    )
    return {"comad": summary, "corpus": corpus}


def _train_family(out: Path, profile: ReproduceProfile, progress: bool) -> dict[str, Path]:
    from manicast.forecast.train import recipe_config, train

    checkpoints: dict[str, Path] = {}
    for recipe in FAMILY:
        config = recipe_config(recipe, quick=profile.quick_train, seed=profile.seed, epochs=profile.epochs)
        data = out / "data" / ("corpus" if recipe == "base" else "comad")
        init = checkpoints["base"] if config.from_base else None
        result = train(config, data, out=out / "runs" / recipe, init=init, progress=progress)
        checkpoints[recipe] = result.best_checkpoint
        logger.info("trained %s: best validation loss %.1f mm", recipe, result.best_val_loss_mm)
    return checkpoints


def _evaluate_forecasts(
    out: Path, checkpoints: dict[str, Path], progress: bool
) -> tuple[dict[str, Any], str]:
    from manicast.forecast.baselines import ConstantVelocity, CurrentPose, RecordedFuture
    from manicast.forecast.evaluate import evaluate, load_windows, write_report
    from manicast.forecast.registry import load_forecaster

    windows = load_windows(out / "data" / "comad", split="test")
    forecasters = [CurrentPose(), RecordedFuture(windows), ConstantVelocity()]
    forecasters += [load_forecaster(path, fast=True, name=recipe) for recipe, path in checkpoints.items()]
    result = evaluate(forecasters, windows, dataset="generated CoMaD, test split", progress=progress)
    paths = write_report(result, out / "forecast")
    return result.to_dict(), paths["markdown"].read_text(encoding="utf-8").split("\n", 3)[-1]


def _plan(
    out: Path, checkpoints: dict[str, Path], profile: ReproduceProfile, progress: bool
) -> tuple[dict[str, PlanningTable], dict[str, dict[str, list[Recording]]], PlanEvalConfig]:
    from manicast.data.comad import read_comad_directory
    from manicast.report.tables import planning_csv, planning_markdown

    config = PlanEvalConfig(
        closed_loop=ClosedLoopConfig(
            num_particles=profile.num_particles, horizon=profile.horizon, seed=profile.seed
        ),
        segments=profile.segments,
        jobs=profile.jobs,
    )
    forecasters: dict[str, Any] = {name: name for name in BASELINES}
    forecasters.update({recipe: str(path) for recipe, path in checkpoints.items()})
    episodes = read_comad_directory(out / "data" / "comad", splits=("test",))
    tables: dict[str, PlanningTable] = {}
    recordings: dict[str, dict[str, list[Recording]]] = {}
    for task in PLAN_TASKS:
        eps = [e for e in episodes if e.task == task]
        if not eps:
            logger.warning("no test episode of %s: its planning table is left out", task)
            continue
        task_dir = out / "plan" / task
        recs = run_planning(eps, task, forecasters, config, out=task_dir / "recordings", progress=progress)
        table = planning_table(task, recs, config)
        task_dir.mkdir(parents=True, exist_ok=True)
        (task_dir / "table.md").write_text(planning_markdown(table), encoding="utf-8")
        (task_dir / "table.csv").write_text(planning_csv(table), encoding="utf-8")
        (task_dir / "results.json").write_text(json.dumps(table.to_dict(), indent=1), encoding="utf-8")
        tables[task], recordings[task] = table, recs
    return tables, recordings, config


def _figures(
    out: Path,
    forecast: dict[str, Any] | None,
    recordings: dict[str, dict[str, list[Recording]]],
    config: PlanEvalConfig,
    profile: ReproduceProfile,
) -> dict[str, Path]:
    from manicast.report.animation import animate_run
    from manicast.report.figures import (
        forecast_error_figure,
        handover_paths_figure,
        min_distance_figure,
        wrist_x_figure,
    )
    from manicast.sim.evaluate import recorded_handovers

    fig_dir = out / "figures"
    figures: dict[str, Path] = {}
    if forecast is not None:
        figures["forecast_errors"] = forecast_error_figure(forecast, fig_dir / "forecast_errors.png")
    stir = recordings.get("reactive_stirring")
    if stir:
        first = {m: recs[0] for m, recs in stir.items() if recs}
        figures["wrist_x"] = wrist_x_figure(first, fig_dir / "stirring_wrist_x.png")
        pick = next(
            (m for m in ("manicast", "manicast-w", "finetuned", "cur") if m in first), next(iter(first))
        )
        figures["animation"] = animate_run(
            first[pick], fig_dir / "closed_loop.gif", max_seconds=profile.animation_s
        )
    hand = recordings.get("handover")
    if hand:
        for i, rec in enumerate(next(iter(hand.values()))):
            events = recorded_handovers(rec)
            if events:
                ev = events[0]
                chosen = {m: recs[i] for m, recs in hand.items() if m != "worst"}
                grasp = config.scenes.handover.grasp_position(np.asarray(ev.location))
                figures["handover_paths"] = handover_paths_figure(
                    chosen, ev, grasp, fig_dir / "handover_paths.png"
                )
                break
    table = recordings.get("table_setting")
    if table:
        first = {m: recs[0] for m, recs in table.items() if recs}
        figures["min_distance"] = min_distance_figure(
            first, fig_dir / "table_setting_distance.png", config.scenes.table_setting.contact_threshold
        )
    return figures


def reproduce(out: str | Path, profile: ReproduceProfile, progress: bool = True) -> ReproduceResult:
    """Run the whole pipeline (see the module docstring) into ``out``.

    Args:
        out: output directory; it must not already hold a run (no run overwrites another).
        profile: :data:`PROFILES` ``["quick"]`` or ``["full"]`` (or a custom one).
        progress: show progress bars.

    Returns:
        The report path, the planning tables, the forecasting results and the timings.

    Raises:
        ValueError: if ``out`` already holds files.
    """
    from manicast.report.builder import ReportInputs, build_report

    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise ValueError(
            f"{out}: out: the directory already holds files; a reproduction never overwrites a run"
        )
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    data = _timed(timings, "generate data", lambda: _generate(out, profile, progress))
    checkpoints = _timed(timings, "train family", lambda: _train_family(out, profile, progress))
    forecast, forecast_md = _timed(
        timings, "evaluate forecasting", lambda: _evaluate_forecasts(out, checkpoints, progress)
    )
    tables, recordings, config = _timed(
        timings, "evaluate planning", lambda: _plan(out, checkpoints, profile, progress)
    )
    figures = _timed(timings, "figures", lambda: _figures(out, forecast, recordings, config, profile))
    comad = data["comad"]
    lines = [
        f"{len(comad['episodes'])} generated CoMaD-format episodes (seed {profile.seed}); per task: "
        + "; ".join(f"{t}: {json.dumps(s)}" for t, s in comad.get("tasks", {}).items()),
        f"Pre-training corpus: {profile.corpus_hours:g} h of generated single-person motion.",
    ]
    for task, recs in recordings.items():
        n = len(next(iter(recs.values()), []))
        lines.append(f"{task}: {n} closed-loop run(s) per forecaster on the test split.")
    settings = {
        "profile": asdict(profile),
        "closed_loop": asdict(config.closed_loop),
        "plan": {k: v for k, v in asdict(config).items() if k not in ("closed_loop",)},
        "checkpoints": {k: str(v) for k, v in checkpoints.items()},
    }
    command = "manicast reproduce" + (" --quick" if profile.name == "quick" else "") + f" --out {out}"
    inputs = ReportInputs(
        title="ManiCast reproduction",
        profile=profile.describe(),
        command=command,
        timings_s=timings,
        data=lines,
        forecast_markdown=forecast_md,
        forecast_results=forecast,
        planning=tables,
        figures=figures,
        settings=settings,
        notes=[
            "All data are generated (the real CoMaD episodes and AMASS are not available here); the "
            "numbers measure this framework on that data, not the paper's robot.",
            "Stirring mode switches use the issue's rule (rest while any forecast wrist is within epsilon of "
            "the pot over the horizon); the offline rows use the released evaluation's rule (final-step "
            "right wrist x >= 0.4 m, matched within 1 s).",
            f"Python {sys.version.split()[0]}.",
        ],
    )
    report = build_report(out, inputs)
    (out / "timings.json").write_text(json.dumps(timings, indent=1), encoding="utf-8")
    logger.info("report written to %s (%.1f s in all)", report, sum(timings.values()))
    return ReproduceResult(report, tables, forecast, timings)
