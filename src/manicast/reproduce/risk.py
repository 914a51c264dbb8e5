"""Stage 5, risk: calibrated uncertainty (``--alpha``, issue 14; nothing without levels).

Every model of :func:`risk_models` is calibrated (split conformal, hand tips) on the generated
data's ``profile.risk_split`` split at :data:`COVERAGE_LEVELS` and the levels asked for; its
coverage is measured on every ``test`` window; then it plans ``profile.risk_tasks`` at each level.
Writes ``OUT/conformal/calibration/<model>/`` (``manicast calibrate``'s files),
``OUT/conformal/plan/<level>/<task>/`` and the coverage and trade-off figures under
``OUT/figures/``; its record is ``OUT/stages/risk.json``
(:class:`~manicast.reproduce.records.RiskOutput`: results.json's keys, the report's section and its
deviation lines).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from manicast.reproduce.profile import FAMILY, ReproduceProfile
from manicast.reproduce.records import RiskOutput, RunInputs
from manicast.sim.evaluate import PlanEvalConfig, planning_table, run_planning
from manicast.sim.rollout import ClosedLoopConfig
from manicast.tasks.metrics.table import PlanningTable

logger = logging.getLogger(__name__)


#: Levels always calibrated and covered (planning uses only the levels asked for).
COVERAGE_LEVELS: tuple[float, ...] = (0.05, 0.1, 0.2)


@dataclass
class ConformalRun:
    """What the calibrated-uncertainty stage produced (``reproduce(alphas=...)``).

    Attributes:
        models: table name -> forecaster spec (``cur``, ``cvm``, a first-seed checkpoint path).
        levels: miss levels planned with (split conformal; with ``adaptive`` also ACI).
        adaptive: planned with adaptive conformal inference as well.
        calibration_dir: the ``manicast calibrate``-format directories, one per model.
        calibration: model -> ``{"windows", "episodes", "independent_windows", "radius_1s_m"}``
            (the ``all`` group on the calibration split; radius: mean over the 7 joints at 1 s per level).
        coverage: results.json's ``coverage`` (:func:`~manicast.forecast.conformal.evaluation_coverage`).
        coverage_adaptive: model -> level -> :func:`~manicast.forecast.conformal.adaptive_coverage`.
        planning: setting (``"0.1"``, ``"0.1 ACI"``) -> task -> planning table.
        seconds: wall time of calibration and coverage, and of the planning, seconds.
    """

    models: dict[str, str]
    levels: tuple[float, ...]
    adaptive: bool
    calibration_dir: Path
    calibration: dict[str, dict[str, Any]]
    coverage: dict[str, Any]
    coverage_adaptive: dict[str, Any]
    planning: dict[str, dict[str, PlanningTable]] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)


def risk_models(profile: ReproduceProfile, checkpoints: dict[str, dict[int, Path]]) -> dict[str, str]:
    """Forecasters calibrated and planned with risk bounds: CUR, CVM and the family's first-seed models.

    ``profile.risk_models`` (None: all of them) picks a subset; FUT and WORST are never calibrated,
    the controls and the given-Base family are not (their checkpoints share recipe names with ours,
    and a calibration is matched to a closed-loop forecaster by that name).
    """
    specs = {"cur": "cur", "cvm": "cvm"}
    specs.update(
        {m: str(checkpoints[m][profile.seed]) for m in FAMILY if profile.seed in checkpoints.get(m, {})}
    )
    if profile.risk_models is not None:
        specs = {k: v for k, v in specs.items() if k in profile.risk_models}
    return specs


def _calibrate_models(
    out: Path, models: dict[str, str], levels: Sequence[float], split: str, score: str = "absolute"
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split-conformal calibration of every model on ``split`` (hand tips at the planner's hand length).

    Writes ``out/conformal/calibration/<model>/`` (``manicast calibrate``'s files).

    Returns:
        model -> :class:`~manicast.forecast.conformal.Calibration`, and model -> its summary.
    """
    from manicast.forecast.conformal import calibrate, level_key
    from manicast.forecast.evaluate import load_windows
    from manicast.robot.human_model import HumanBodyConfig
    from manicast.sim.forecasts import resolve_forecaster

    data = out / "data" / "comad"
    windows = load_windows(data, split=split)
    hand = HumanBodyConfig().hand_length
    cals: dict[str, Any] = {}
    summary: dict[str, Any] = {}
    for name, spec in models.items():
        info = {"data": str(data), "split": split, "tasks": None, "forecaster_spec": spec}
        cal = calibrate(resolve_forecaster(spec), windows, levels, info, hand_length=hand, score=score)
        cal.save(out / "conformal" / "calibration" / name)
        group = cal.groups["all"]
        cals[name] = cal
        summary[name] = {
            "forecaster": cal.forecaster,
            "windows": group.windows,
            "episodes": group.episodes,
            "independent_windows": group.independent_windows,
            "hand_length_m": hand,
            "score": cal.score,
            "radius_1s_m": {  # metres for both scores (normalised: averaged over the calibration windows)
                level_key(a): float(group.mean_radii(i)[-1, :7].mean()) for i, a in enumerate(cal.alphas)
            },
        }
    return cals, summary


def _coverage(
    out: Path,
    models: dict[str, str],
    cals: dict[str, Any],
    levels: Sequence[float],
    gamma: float,
    feedback: str = "horizon",
    method: str = "aci",
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Coverage on the test split (every window, stride 1): split conformal and an online method.

    The online method is the closed loop's (``method``, ``feedback``, step ``gamma``), replayed in
    time order.
    """
    from manicast.forecast.conformal import adaptive_coverage, evaluation_coverage, level_key
    from manicast.forecast.evaluate import load_windows, predict
    from manicast.sim.forecasts import resolve_forecaster

    windows = load_windows(out / "data" / "comad", split="test")
    forecasters = {name: resolve_forecaster(spec) for name, spec in models.items()}
    by_name = {name: cals[name] for name in models}
    coverage = evaluation_coverage(list(forecasters.items()), windows, by_name, levels)
    adaptive: dict[str, Any] = {}
    for name, forecaster in forecasters.items():
        scores = cals[name].scores(predict(forecaster, windows), windows.future)
        adaptive[name] = {
            level_key(a): adaptive_coverage(
                scores, windows, cals[name], a, gamma, feedback=feedback, method=method
            )
            for a in levels
        }
    return coverage, adaptive


def risk_plan_config(
    plan_eval: PlanEvalConfig, calibration_dir: Path, alpha: float, adaptive: bool
) -> PlanEvalConfig:
    """The planning evaluation at ``alpha``: inflated capsules, and stirring's inflated trigger.

    Table setting's beta term avoids the inflated capsules; stirring's cost has no human term at the
    closed loop's default weight, so there it is the trigger (rest once a wrist's calibrated ball
    reaches the pot) that the level changes.
    """
    import dataclasses

    closed = dataclasses.replace(
        plan_eval.closed_loop, calibrations=(str(calibration_dir),), alpha=float(alpha), adaptive=adaptive
    )
    stirring = dataclasses.replace(plan_eval.scene("reactive_stirring"), inflated_trigger=True)
    return dataclasses.replace(
        plan_eval, closed_loop=closed, scenes={**plan_eval.scenes, "reactive_stirring": stirring}
    )


def setting_key(alpha: float, adaptive: bool) -> str:
    """``"0.1"`` (split conformal) or ``"0.1 ACI"`` (adaptive): the key of a risk-bounded planning run."""
    from manicast.forecast.conformal import level_key

    return level_key(alpha) + (" ACI" if adaptive else "")


def _plan_risk(
    out: Path, run: ConformalRun, profile: ReproduceProfile, plan_eval: PlanEvalConfig, progress: bool
) -> None:
    """Closed loops of ``run.models`` on ``profile.risk_tasks`` at each level into ``run.planning``."""
    from manicast.data.comad import read_comad_directory
    from manicast.report.tables import planning_markdown

    episodes = read_comad_directory(out / "data" / "comad", splits=("test",))
    for alpha in run.levels:
        for adaptive in (False, True) if run.adaptive else (False,):
            key = setting_key(alpha, adaptive)
            config = risk_plan_config(plan_eval, run.calibration_dir, alpha, adaptive)
            for task in profile.risk_tasks:
                eps = [e for e in episodes if e.task == task]
                if not eps:
                    continue
                task_dir = out / "conformal" / "plan" / key.replace(" ", "_") / task
                recs = run_planning(
                    eps, task, run.models, config, out=task_dir / "recordings", progress=progress
                )
                table = planning_table(task, recs, config)
                (task_dir / "table.md").write_text(planning_markdown(table), encoding="utf-8")
                (task_dir / "results.json").write_text(
                    json.dumps(table.to_dict(), indent=1), encoding="utf-8"
                )
                run.planning.setdefault(key, {})[task] = table


def run_conformal(
    out: Path,
    checkpoints: dict[str, dict[int, Path]],
    profile: ReproduceProfile,
    plan_eval: PlanEvalConfig,
    alphas: Sequence[float],
    adaptive: bool = False,
    progress: bool = False,
) -> ConformalRun:
    """Calibrate, measure coverage and plan with risk bounds (the ``--alpha`` stage of ``reproduce``).

    Every model of :func:`risk_models` is calibrated (split conformal, hand tips) on the generated
    data's ``profile.risk_split`` split at :data:`COVERAGE_LEVELS` and ``alphas``; its coverage is
    measured on every ``test`` window; then it plans ``profile.risk_tasks`` at each of ``alphas``.
    """
    from manicast.forecast.conformal import parse_alphas

    levels = parse_alphas(alphas)
    models = risk_models(profile, checkpoints)
    t0 = time.perf_counter()
    all_levels = tuple(sorted({*COVERAGE_LEVELS, *levels}))
    cals, summary = _calibrate_models(out, models, all_levels, profile.risk_split, profile.risk_score)
    closed = plan_eval.closed_loop
    step = closed.quantile_step if closed.online_method == "quantile" else closed.aci_gamma
    coverage, ada = _coverage(
        out, models, cals, all_levels, step, closed.online_feedback, closed.online_method
    )
    run = ConformalRun(models, levels, adaptive, out / "conformal" / "calibration", summary, coverage, ada)
    run.seconds["calibrate and coverage"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    _plan_risk(out, run, profile, plan_eval, progress)
    run.seconds["plan with alpha"] = time.perf_counter() - t0
    logger.info("calibrated uncertainty: %s", {k: round(v, 1) for k, v in run.seconds.items()})
    return run


def _online_text(closed: ClosedLoopConfig) -> str:
    """The closed loop's online conformal method in words (the report's notes)."""
    if closed.online_method == "quantile":
        method = f"quantile tracking, step {closed.quantile_step:g} of each element's largest score"
    else:
        method = f"ACI, step size {closed.aci_gamma:g}"
    if closed.online_feedback == "per_step":
        feedback = "each step's truth as soon as it exists"
    else:
        feedback = "each forecast's truth 1 s later"
    return f"{method}, {feedback}"


def _conformal_notes(run: ConformalRun, profile: ReproduceProfile, plan_eval: PlanEvalConfig) -> list[str]:
    """What the calibrated-uncertainty stage ran, for the report (also a deviation line)."""
    from manicast.forecast.conformal import level_key

    weight = plan_eval.closed_loop.mpc.costs["human_collision"].weight
    span = (
        f"the first {profile.table_window_s:g} s of each test episode (table setting) and "
        f"{profile.pre_s:g} s before to {profile.post_s:g} s after each reach (stirring)"
        if profile.segments == "events"
        else "whole test episodes"
    )
    return [
        "Models calibrated and planned with risk bounds: "
        + ", ".join(run.models)
        + (
            f" (the profile's subset; left out: {', '.join(left)})"
            if (left := [m for m in ("cur", "cvm", *FAMILY) if m not in run.models])
            else ""
        )
        + f"; the learned ones are training seed {profile.seed}'s checkpoints (the forecasting tables pool "
        "the seeds, the coverage here is of that one seed's model).",
        f"Calibration: split conformal on the `{profile.risk_split}` split of the generated data, per "
        "horizon step and point (7 joints and the 2 hand tips at the planner's hand length), levels "
        + ", ".join(level_key(a) for a in sorted({*COVERAGE_LEVELS, *run.levels}))
        + f"; online method: {_online_text(plan_eval.closed_loop)}. Files: `conformal/calibration/<model>/`.",
        "Planned with risk bounds at alpha "
        + ", ".join(level_key(a) for a in run.levels)
        + (" (split conformal, and adaptive: ACI)" if run.adaptive else " (split conformal)")
        + f": {', '.join(profile.risk_tasks)}, over {span}, "
        f"{plan_eval.closed_loop.mpc.mppi.num_particles} MPPI particles, the segments of the plain runs.",
        "Table setting avoids the inflated capsules (its beta term); stirring rests once a forecast wrist's "
        "calibrated ball reaches the pot (the inflated trigger). Handover is not planned with risk bounds: "
        "it has no forecast-driven trigger, and the planner's own human-collision term has weight "
        f"{weight:g} here, so the inflated capsules enter none of its costs.",
        "Stirring's arm-motion rows of the risk-bounded tables (`conformal/plan/`) are measured against "
        "that run's own CUR column; the section quotes the mode rows only.",
    ]


def _conformal_report(
    out: Path,
    run: ConformalRun,
    tables: dict[str, PlanningTable],
    profile: ReproduceProfile,
    plan_eval: PlanEvalConfig,
) -> tuple[dict[str, Any], str, list[str]]:
    """results.json's keys, the figures, the report's section from them, and the deviation lines."""
    from manicast.report.conformal_figures import coverage_figure, planning_tradeoff_figure
    from manicast.report.conformal_section import conformal_markdown, conformal_results
    from manicast.report.results import planning_section

    info = {
        "levels": list(run.levels),
        "models": list(run.models),
        "adaptive": run.adaptive,
        "tasks": list(profile.risk_tasks),
        "calibration": run.calibration,
        "seconds": run.seconds,
    }
    extra = conformal_results(run.coverage, run.coverage_adaptive, tables, run.planning, info)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    figures: dict[str, str] = {}
    for model, levels in run.coverage.items():
        path = coverage_figure(
            levels, fig_dir / f"coverage_{model}.png", run.coverage_adaptive.get(model), f"coverage: {model}"
        )
        figures[f"coverage_{model}"] = str(path.relative_to(out))
    for task in profile.risk_tasks:
        by_setting = {"none": tables[task].to_dict()} if task in tables else {}
        by_setting.update({k: t[task].to_dict() for k, t in run.planning.items() if task in t})
        if len(by_setting) > 1:
            path = planning_tradeoff_figure(
                by_setting, fig_dir / f"tradeoff_{task}.png", list(run.models), task
            )
            figures[f"tradeoff_{task}"] = str(path.relative_to(out))
    shown = {**extra, "planning": planning_section(tables)}
    notes = _conformal_notes(run, profile, plan_eval)
    deviations = ["Beyond the paper (--alpha, issue 14): " + notes[0] + " " + notes[2]]
    return extra, conformal_markdown(shown, figures, notes), deviations


def run_risk(
    out: Path,
    inputs: RunInputs,
    checkpoints: dict[str, dict[int, Path]],
    plan_eval: PlanEvalConfig,
    tables: dict[str, PlanningTable],
    progress: bool = False,
) -> RiskOutput:
    """The conformal stage at ``inputs.alphas`` (an empty record when there are none).

    Args:
        out: the run directory.
        inputs: the run's profile (risk models, tasks, split, score), levels and ``adaptive``.
        checkpoints: model name -> seed -> checkpoint (the train stage's).
        plan_eval: the plain planning evaluation; each level inflates it (:func:`risk_plan_config`).
        tables: the plain planning tables (the section compares each level with them).
        progress: show progress bars.
    """
    if not inputs.alphas:
        return RiskOutput()
    run = run_conformal(out, checkpoints, inputs.profile, plan_eval, inputs.alphas, inputs.adaptive, progress)
    results, markdown, deviations = _conformal_report(out, run, tables, inputs.profile, plan_eval)
    return RiskOutput(results, markdown, deviations, dict(run.seconds))
