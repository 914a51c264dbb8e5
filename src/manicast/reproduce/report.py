"""Stage 7, report: ``report.md`` and ``results.json`` from the records of the stages before it.

Every number in the report comes from the stages' records of this run directory; nothing is
recomputed here but the text, the observations O1-O5 and the checks (from the registered tasks'
declarations, :mod:`manicast.report.observations`). Writes ``OUT/report.md`` (and the planning
tables as ``planning_<task>.csv``), ``OUT/results.json`` (:mod:`manicast.report.results`),
``OUT/timings.json``, ``OUT/config.json``; its record is ``OUT/stages/report.json``. A run
rerun from a stage (``--from``) says so in the report and in results.json (``rerun``).
"""

from __future__ import annotations

import json
import logging
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from manicast.reproduce.profile import (
    CONTROLS,
    GIVEN_FAMILY,
    GIVEN_PREFIX,
    RealMotion,
    ReproduceProfile,
)
from manicast.reproduce.records import (
    DataOutput,
    ForecastOutput,
    ReportOutput,
    RiskOutput,
    RunInputs,
    TrainOutput,
)
from manicast.sim.evaluate import PlanEvalConfig
from manicast.tasks.metrics.table import PlanningTable

logger = logging.getLogger(__name__)


def _origin(path: Path) -> str:
    """Where a checkpoint's weights came from (an imported release file or one of our runs)."""
    from manicast.forecast.checkpoint import read_metadata
    from manicast.forecast.release import describe_origin

    return describe_origin(read_metadata(path))


def data_table(comad: dict[str, Any], result: Any | None) -> str:
    """The data summary as a markdown table: per task, episodes per split, durations, annotations, windows."""
    splits: dict[str, dict[str, int]] = {}
    for rel in comad.get("episodes", []):
        parts = Path(rel).parts
        if len(parts) >= 3:
            splits.setdefault(parts[0], {}).setdefault(parts[1], 0)
            splits[parts[0]][parts[1]] += 1
    header = (
        "| task | episodes (train/val/test) | mean duration (s) | transition windows / episode | "
        "mean transition window (s) | transition share of time | test windows | test T windows |"
    )
    lines = [header, "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for task, st in comad.get("tasks", {}).items():
        sp = splits.get(task, {})
        counts = result.counts.get(task) if result is not None else None
        split_text = "/".join(str(sp.get(k, 0)) for k in ("train", "val", "test"))
        nan = float("nan")
        cells = [
            task,
            f"{st.get('episodes', '?')} ({split_text})",
            f"{st.get('duration_mean_s', nan):.1f}",
            f"{st.get('windows_per_episode', nan):.2f}",
            f"{st.get('window_mean_s', nan):.1f}",
            f"{100 * st.get('transition_fraction', nan):.0f} %",
            str(counts["windows"]) if counts else "–",
            str(counts["transition_windows"]) if counts else "–",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _statistics_lines(profile: ReproduceProfile, result: Any) -> list[str]:
    members = {m: k for m, k in result.members.items() if k > 1}
    return [
        f"Values: mean over the test windows (stride {profile.eval_stride}, 25 Hz) of each window's error, "
        "in mm. A learned "
        f"model trained with {profile.seeds} seeds ({', '.join(map(str, profile.train_seeds))}) is one "
        "column: its per-window, per-frame errors are averaged over the seeds' models first "
        + (f"(pooled: {', '.join(f'{m} x{k}' for m, k in members.items())}). " if members else ". ")
        + "Base is trained once and every fine-tune starts from it.",
        f"Intervals: episode-level bootstrap, {profile.bootstrap} resamples of whole test episodes "
        "(windows overlap, so windows are not independent); percentile 95 % interval of the "
        "window-weighted mean. They describe the variation over test episodes of the seed-averaged "
        "model; the seeds' own spread is in results.json (`seed_means`).",
        "Paired comparisons: the per-window difference of two models on the same windows, bootstrapped "
        "by episode the same way (negative: the first model is better). With as few test episodes as "
        "here an interval rests on few clusters: read the episode counts beside it.",
        "T- metrics per task: stirring and handover over their transition windows (stirring: the "
        "reaching partner's); table setting is annotated as all transition, so its T- values equal its "
        "plain ones and are not repeated in its table.",
    ]


def _control_lines(paired: dict[str, Any], supported: dict[str, bool]) -> list[str]:
    lines = []
    for name, ok in supported.items():
        if not ok:
            lines.append(
                f"{name}: not trained; the training code has no transitions={CONTROLS[name]!r} source yet."
            )
    from manicast.report.observations import transition_tasks

    for task in transition_tasks():
        for name in CONTROLS:
            cell = paired.get(task, {}).get(f"{name}_vs_finetuned", {}).get("t_wrists_fde")
            vs = paired.get(task, {}).get(f"manicast_vs_{name}", {}).get("t_wrists_fde")
            if cell is None:
                continue
            lo, hi = cell["ci95"]
            if cell.get("episodes", 2) < 2:
                lines.append(f"{task}: {name} - FineTuned T-wrists FDE {cell['diff']:+.1f} mm (1 episode).")
                continue
            if hi < 0:
                gain = "a gain (interval below 0)"
            elif lo <= 0:
                gain = "no gain (interval covers 0)"
            else:
                gain = "a loss (interval above 0)"
            text = (
                f"{task}: {name} - FineTuned T-wrists FDE {cell['diff']:+.1f} mm [{lo:+.1f}, {hi:+.1f}]: "
                f"{gain}"
            )
            if vs is not None:
                text += (
                    f"; ManiCast - {name} {vs['diff']:+.1f} mm [{vs['ci95'][0]:+.1f}, {vs['ci95'][1]:+.1f}]"
                )
            lines.append(text + ".")
    return lines


def _given_lines(base: Path, profile: ReproduceProfile) -> list[str]:
    """The report's data lines on the family fine-tuned from a given Base."""
    seeds = ", ".join(map(str, profile.given_train_seeds))
    planned = ", ".join(profile.given_planned)
    return [
        f"Given Base (columns given:...): {_origin(base)}.",
        f"The family fine-tuned from it (given:...) is trained with seed(s) {seeds} and compared with ours "
        f"on every forecasting table, in the paired comparisons and in the planning tables ({planned}).",
    ]


def _budget_line(profile: ReproduceProfile, records: Sequence[dict[str, Any]]) -> str:
    """The given-Base family's budget, with the measured fine-tune times of both families."""

    def mean_s(given: bool) -> str:
        names = {GIVEN_PREFIX + m for m in GIVEN_FAMILY} if given else set(GIVEN_FAMILY)
        times = [r["seconds"] for r in records if r["model"] in names]
        return f"{sum(times) / len(times):.0f} s" if times else "not measured"

    return (
        f"Given-Base family: {len(profile.given_train_seeds)} training seed(s) of {profile.seeds} "
        "(same recipes and iteration budgets as ours); planned: "
        + (", ".join(profile.given_planned) or "none")
        + f". A fine-tune from the given Base took {mean_s(True)} on average against {mean_s(False)} "
        "for ours (the given Base's architecture, e.g. the release's STS-GCN, costs more per step than "
        "the quick profile's residual MLP)."
    )


def _deviations(
    profile: ReproduceProfile,
    checkpoints: dict[str, dict[int, Path]],
    base: Path | None,
    config: PlanEvalConfig,
    overrides: Sequence[str],
    records: Sequence[dict[str, Any]] = (),
    real: RealMotion | None = None,
) -> list[str]:
    particles = config.closed_loop.mpc.mppi.num_particles
    real = real or RealMotion()
    if real.corpus:
        data = (
            "Data: generated CoMaD-format episodes stand in for the real CoMaD episodes, and Base is "
            "pre-trained on the real corpora "
            + ", ".join(real.corpus)
            + (" and a generated single-person corpus" if real.with_generated else "")
            + " instead of AMASS (not available here)"
        )
    else:
        data = (
            "Data: generated CoMaD-format episodes and a generated single-person corpus stand in for the "
            "real CoMaD episodes and AMASS (not available here)"
        )
    out = [
        data
        + (" (the quick data set: 4 short episodes per task)." if profile.quick_data else " (61 episodes)."),
        f"MPPI particles: {particles} (paper 500); closed loops "
        + ("around each interaction only." if profile.segments == "events" else "over whole test episodes."),
        f"Training seeds: {profile.seeds} per learned model (the paper reports one training); Base once"
        + (f"; the fine-tunes also from the given Base {base}." if base is not None else "."),
    ]
    if profile.quick_train:
        from manicast.forecast.training.recipes import QUICK_ARCHITECTURE_NOTE

        out.append(QUICK_ARCHITECTURE_NOTE)
    if base is not None:
        out.append(_budget_line(profile, records))
    if overrides:
        out.append("Closed-loop settings changed with --set: " + ", ".join(overrides) + ".")
    from manicast.forecast.checkpoint import read_metadata

    for name, by_seed in checkpoints.items():
        if name.startswith(GIVEN_PREFIX) and name != GIVEN_PREFIX + "base":
            continue
        path = by_seed.get(profile.seed, next(iter(by_seed.values())))
        try:
            found = read_metadata(path).extra.get("deviations")
        except (OSError, ValueError, KeyError) as exc:  # a checkpoint without readable metadata
            out.append(f"{name}: deviations unknown ({exc}).")
            continue
        if name == GIVEN_PREFIX + "base":
            out.append(f"Given Base: {_origin(path)}; fine-tuned from it with the same recipes and seeds.")
        elif found is None:
            out.append(f"{name}: the checkpoint records no deviations ({path}).")
        elif found:
            cells = ", ".join(f"{k} {v[0]!r} (paper {v[1]!r})" for k, v in found.items())
            out.append(f"{name} (recorded in its checkpoint; every seed alike): {cells}.")
    return out


def _data_lines(
    comad: dict[str, Any],
    profile: ReproduceProfile,
    base: str | Path | None,
    recordings: dict[str, Any],
    checkpoints: dict[str, dict[int, Path]],
    train_records: Sequence[dict[str, Any]],
    real: RealMotion | None = None,
) -> list[str]:
    """The report's data section: the episodes, closed-loop runs, the family's Base and the trainings."""
    real = real or RealMotion()
    generated = f"{profile.corpus_hours:g} h of generated single-person motion"
    if real.corpus:
        corpus = (
            "the real corpora "
            + ", ".join(real.corpus)
            + (f" with {generated}" if real.with_generated else "")
            + " (read as they come; splits by recording group, runs/base/data_sources.json)"
        )
    else:
        corpus = generated
    lines = [
        f"{len(comad['episodes'])} generated CoMaD-format episodes (seed {profile.seed}); pre-training "
        f"corpus: {corpus}"
        + (
            f"; the family is also fine-tuned from the given Base {base} (columns given:...)."
            if base is not None
            else "."
        ),
    ]
    for task, recs in recordings.items():
        n = len(next(iter(recs.values()), []))
        lines.append(
            f"{task}: {n} closed-loop run(s) per forecaster on the test split (models of training seed "
            f"{profile.seed}; the controls are not planned)."
        )
    lines.append(f"Base of the family: {_origin(checkpoints['base'][profile.seed])}.")
    if base is not None:
        lines += _given_lines(Path(base), profile)
    by_model: dict[str, list[str]] = {}
    for rec in train_records:
        by_model.setdefault(rec["model"], []).append(
            f"seed {rec['seed']}: {rec['best_val_loss_mm']:.1f} mm in {rec['seconds']:.0f} s"
        )
    lines += [f"Training {m}: " + "; ".join(v) + "." for m, v in by_model.items()]
    return lines


def _command(
    profile: ReproduceProfile,
    base: str | Path | None,
    overrides: Sequence[str],
    out: Path,
    alphas: Sequence[float] = (),
    adaptive: bool = False,
    real: RealMotion | None = None,
) -> str:
    """The ``manicast reproduce`` command line that reruns this run."""
    from manicast.forecast.conformal import level_key

    real = real or RealMotion()

    return (
        "manicast reproduce"
        + (" --quick" if profile.name == "quick" else "")
        + f" --seed {profile.seed}"
        + (f" --base {base}" if base is not None else "")
        + "".join(f" --set {item}" for item in overrides)
        + (f" --alpha {','.join(level_key(a) for a in alphas)}" if alphas else "")
        + (" --adaptive" if adaptive else "")
        + (" --corpus " + " ".join(real.corpus) if real.corpus else "")
        + (" --with-generated" if real.with_generated else "")
        + (" --real-eval " + " ".join(real.evaluate) if real.evaluate else "")
        + f" --out {out}"
    )


def _forecast_markdown(result: Any) -> str:
    """The forecasting tables: one per task (the registry's order), then all tasks together if several."""
    from manicast.tasks.registry import TASK_SPECS

    groups = [g for g in TASK_SPECS if g in result.groups] or list(result.groups)
    if len(result.groups) > 1:
        forecast_md = "\n".join(f"### {g}\n\n" + result.to_markdown(groups=[g]) for g in groups)
        forecast_md += "\n### All tasks together\n\n" + result.to_markdown(groups=["all"])
    else:
        forecast_md = result.to_markdown()
    return forecast_md


@dataclass
class StageResults:
    """What the report reads: the records of the stages before it and the objects they name, loaded.

    Attributes:
        data: the data stage's record.
        train: the train stage's record.
        checkpoints: its checkpoints as paths (model -> seed -> file).
        forecast: the forecast stage's record.
        evaluation: the :class:`~manicast.forecast.evaluate.EvaluationResult` it names.
        tables: task -> planning table (the plan stage's).
        recordings: task -> forecaster -> closed-loop runs (the plan stage's).
        config: the planning evaluation's settings.
        risk: the risk stage's record.
        figures: figure key -> file (the figures stage's).
    """

    data: DataOutput
    train: TrainOutput
    checkpoints: dict[str, dict[int, Path]]
    forecast: ForecastOutput
    evaluation: Any
    tables: dict[str, PlanningTable]
    recordings: dict[str, dict[str, Any]]
    config: PlanEvalConfig
    risk: RiskOutput
    figures: dict[str, Path]


#: The report's notes that every run has.
NOTES: tuple[str, ...] = (
    "The numbers measure this framework on generated data, not the paper's robot.",
    "Stirring mode switches use the issue's rule (rest while any forecast wrist is within epsilon of "
    "the pot over the horizon); the offline rows use the released evaluation's rule (final-step "
    "right wrist x >= 0.4 m, matched within 1 s).",
)


def run_settings(inputs: RunInputs, stages: StageResults) -> dict[str, Any]:
    """config.json's resolved settings (also printed at the end of the report)."""
    config = stages.config
    return {
        "profile": asdict(inputs.profile),
        "closed_loop": asdict(config.closed_loop),
        "overrides": list(inputs.overrides),
        "plan": {k: v for k, v in asdict(config).items() if k not in ("closed_loop",)},
        "checkpoints": {k: {str(s): str(p) for s, p in v.items()} for k, v in stages.checkpoints.items()},
        "base": inputs.base,
        "alphas": list(inputs.alphas),
        "adaptive": inputs.adaptive,
        "real_motion": asdict(inputs.real),
    }


def rerun_lines(rerun: dict[str, Any] | None) -> list[str]:
    """The report's lines on a run rerun from a stage (``--from``); none for a whole run."""
    if not rerun:
        return []
    return [
        f"Rerun with --from {rerun['from']}: stages {', '.join(rerun['reused'])} reused from this run "
        f"directory's records (OUT/stages/*.json, the trained checkpoints included); stages "
        f"{', '.join(rerun['recomputed'])} recomputed. Earlier outputs of the recomputed stages: "
        f"{rerun['superseded'] or 'none to move'}."
    ]


def report_inputs(
    out: Path,
    inputs: RunInputs,
    stages: StageResults,
    timings: dict[str, float],
    rerun: dict[str, Any] | None,
) -> Any:
    """The :class:`~manicast.report.builder.ReportInputs` of this run."""
    from manicast.report.builder import ReportInputs
    from manicast.report.observations import acceptance_checks
    from manicast.report.results import forecasting_section, paired_section

    profile, result, base = inputs.profile, stages.evaluation, inputs.base_path
    paired = paired_section(result)
    comad = stages.data.comad
    records = stages.train.records
    return ReportInputs(
        title="ManiCast reproduction",
        profile=profile.describe(),
        command=_command(
            profile, inputs.base, inputs.overrides, out, inputs.alphas, inputs.adaptive, inputs.real
        ),
        timings_s=timings,
        data=_data_lines(
            comad, profile, inputs.base, stages.recordings, stages.checkpoints, records, inputs.real
        ),
        data_table=data_table(comad, result),
        forecast_markdown=_forecast_markdown(result),
        forecast_results=result.to_dict(),
        planning=stages.tables,
        conformal_markdown=stages.risk.markdown,
        real_motion_markdown=stages.forecast.real_markdown,
        figures=stages.figures,
        settings=run_settings(inputs, stages),
        deviations=_deviations(
            profile, stages.checkpoints, base, stages.config, inputs.overrides, records, inputs.real
        )
        + stages.risk.deviations,
        paired=paired,
        controls=_control_lines(paired, inputs.supported),
        statistics=_statistics_lines(profile, result),
        checks=acceptance_checks(stages.tables, forecasting_section(result)["forecasting"], paired),
        notes=[*rerun_lines(rerun), *NOTES, f"Python {sys.version.split()[0]}."],
    )


def run_report(
    out: Path,
    inputs: RunInputs,
    stages: StageResults,
    timings: dict[str, float],
    rerun: dict[str, Any] | None = None,
) -> ReportOutput:
    """Write report.md, results.json, timings.json and config.json from the stages' results.

    Args:
        out: the run directory.
        inputs: what the run was asked.
        stages: the stages' records and objects.
        timings: stage -> wall time, seconds (the report's timing table; reused stages: their record's).
        rerun: ``{"from", "reused", "recomputed", "superseded"}`` for a run rerun from a stage, else None.
    """
    from manicast.report.builder import build_report
    from manicast.report.observations import observation_verdicts
    from manicast.report.results import build_results

    shown = report_inputs(out, inputs, stages, timings, rerun)
    report = build_report(out, shown)
    profile = inputs.profile
    verdicts = observation_verdicts(stages.tables, shown.forecast_results, shown.paired)
    entry = stages.forecast.real_entry
    results = build_results(
        stages.evaluation,
        stages.tables,
        verdicts,
        seed=profile.seed,
        seeds=list(profile.train_seeds),
        profile=profile.name,
        base=inputs.base,
        controls={name: name in inputs.controls for name in CONTROLS},
        checks=shown.checks,
        timings_s=timings,
        **stages.risk.results,
        **({"real_motion": entry} if entry is not None else {}),
        **({"rerun": rerun} if rerun else {}),
    )
    results_path = out / "results.json"
    results_path.write_text(json.dumps(results, indent=1), encoding="utf-8")
    (out / "timings.json").write_text(json.dumps(timings, indent=1), encoding="utf-8")
    (out / "config.json").write_text(json.dumps(shown.settings, indent=1, default=str), encoding="utf-8")
    logger.info("report written to %s (%.1f s in all)", report, sum(timings.values()))
    return ReportOutput(str(report.relative_to(out)), str(results_path.relative_to(out)), rerun)
