"""The report's calibrated-uncertainty section (issue 14): coverage and the planning trade-off.

:func:`risk_summary` pools the planning tables of the risk-bounded runs (and the plain ones of the
same models) into the few numbers the issue asks the report to state; :func:`conformal_results`
is what ``results.json`` gains; :func:`conformal_markdown` lays the section out from exactly those
numbers (every value in its text is read from the dictionaries it is given).

results.json keys added when ``reproduce`` is given levels (``--alpha``)::

    coverage          -> model -> level ("0.1") -> {"mean", "per_step" (25 fractions), "whole_horizon",
                         "nominal", "windows", "transition", "hand_tips", "calibrated_on"}  (eval forecast's)
    coverage_adaptive -> model -> level -> {"mean", "per_step", "split_mean", "windows", "gamma", ...}
    planning_alpha    -> setting ("0.1", "0.1 ACI") -> task -> model -> metric -> value
    conformal         -> {"levels", "models", "adaptive", "calibration", "summary", "checks", "seconds"}

``conformal.summary`` -> task -> setting (``"plain"``, ``"0.1"``, ...) -> pooled numbers (see
:func:`risk_summary`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from manicast.report.tables import model_label, task_title
from manicast.tasks.metrics.table import PlanningTable
from manicast.tasks.reporting import fmt

#: The setting key of the plain (point-forecast) runs in ``conformal.summary``.
PLAIN = "plain"


def _risk_reports() -> dict[str, Any]:
    """Task -> its ``RiskReport`` (:mod:`manicast.tasks.reporting`), for the tasks that declare one."""
    from manicast.tasks.registry import TASK_SPECS

    return {name: spec.report.risk for name, spec in TASK_SPECS.items() if spec.report.risk is not None}


def risk_summary(
    plain: Mapping[str, PlanningTable],
    risk: Mapping[str, Mapping[str, PlanningTable]],
    models: Sequence[str],
) -> dict[str, dict[str, dict[str, Any]]]:
    """Task -> setting (``"plain"``, ``"0.1"``, ``"0.1 ACI"``) -> pooled numbers of ``models``.

    Table setting: ``runs`` (models x episodes), ``contacts`` below the contact threshold (summed
    over the runs), ``min_distance_mm`` (smallest over the runs) and ``mean_min_distance_mm`` (mean
    of the runs' minima), ``completed`` runs, ``completion_time_s`` (mean over those completed),
    ``goals_reached_pct`` (mean over the runs). Stirring: ``stop_time_gain_ms`` and
    ``restart_time_gain_ms`` (mean over the reaches of every model), ``false_detections`` of
    ``detections`` (summed), ``rest_share_pct``. Values are None where no run defines them. The
    pooling is each task's ``TaskSpec.report.risk.pool`` (:mod:`manicast.tasks.reporting`).
    """
    out: dict[str, dict[str, dict[str, Any]]] = {}
    reports = _risk_reports()
    tasks = [t for t in reports if any(t in by_task for by_task in risk.values())]
    for task in tasks:
        pool = reports[task].pool
        by_setting: dict[str, dict[str, Any]] = {}
        if task in plain:
            by_setting[PLAIN] = pool(plain[task], models)
        for key, by_task in risk.items():
            if task in by_task:
                by_setting[key] = pool(by_task[task], models)
        out[task] = by_setting
    return out


def conformal_checks(summary: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> list[dict[str, Any]]:
    """Each task's closed-loop criterion per level (table setting: no contact below 5 cm in any run)."""
    reports = _risk_reports()
    checks = []
    for task, by_setting in summary.items():
        check = reports[task].check if task in reports else None
        if check is None:
            continue
        plain = by_setting.get(PLAIN, {})
        checks += [check(key, plain, numbers) for key, numbers in by_setting.items() if key != PLAIN]
    return checks


def conformal_results(
    coverage: dict[str, Any],
    coverage_adaptive: dict[str, Any],
    plain: Mapping[str, PlanningTable],
    risk: Mapping[str, Mapping[str, PlanningTable]],
    info: dict[str, Any],
) -> dict[str, Any]:
    """The keys results.json gains (see the module docstring).

    Args:
        coverage: model -> level -> split-conformal coverage on the test split.
        coverage_adaptive: model -> level -> ACI's long-run coverage on the same stream.
        plain: task -> the plain planning table (its columns include the risk models).
        risk: setting -> task -> the risk-bounded planning table.
        info: ``levels``, ``models``, ``adaptive``, ``calibration``, ``seconds`` (copied as given).
    """
    from manicast.report.results import planning_section

    summary = risk_summary(plain, risk, list(info["models"]))
    return {
        "coverage": coverage,
        "coverage_adaptive": coverage_adaptive,
        "planning_alpha": {key: planning_section(dict(tables)) for key, tables in risk.items()},
        "conformal": {**info, "summary": summary, "checks": conformal_checks(summary)},
    }


def _coverage_lines(results: Mapping[str, Any]) -> list[str]:
    """The coverage table: split conformal and ACI per model and level, in %."""
    lines = [
        "| model | alpha | nominal | split: mean | min step | max step | hand tips | whole horizon "
        "| ACI: mean | test windows |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for model, levels in results["coverage"].items():
        for level, e in levels.items():
            ada = results["coverage_adaptive"].get(model, {}).get(level, {})
            tips = e.get("hand_tips", {}).get("mean")
            cells = [
                fmt(100 * e["nominal"]),
                fmt(100 * e["mean"]),
                fmt(100 * min(e["per_step"])),
                fmt(100 * max(e["per_step"])),
                fmt(None if tips is None else 100 * tips),
                fmt(100 * e["whole_horizon"]),
                fmt(None if "mean" not in ada else 100 * ada["mean"]),
                str(e["windows"]),
            ]
            lines.append(f"| {model_label(model)} | {level} | " + " | ".join(cells) + " |")
    return lines


def tradeoff_sentences(summary: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> list[str]:
    """What each level costs and buys, one sentence per (task, level), from ``conformal.summary``."""
    reports = _risk_reports()
    lines = []
    for task, by_setting in summary.items():
        plain = by_setting.get(PLAIN, {})
        for key, numbers in by_setting.items():
            if key != PLAIN:
                lines.append(reports[task].sentence(key, plain, numbers))
    return lines


def _per_model_table(results: Mapping[str, Any], task: str, rows: Sequence[tuple[str, str]]) -> list[str]:
    """Per model, plain beside each setting: the chosen rows of ``planning`` and ``planning_alpha``."""
    settings = [(PLAIN, results["planning"].get(task, {}))]
    settings += [(k, by_task.get(task, {})) for k, by_task in results["planning_alpha"].items()]
    header = "| model | setting | " + " | ".join(label for _, label in rows) + " |"
    lines = [header, "|---|---|" + "|".join(["---:"] * len(rows)) + "|"]
    for model in results["conformal"]["models"]:
        for key, by_model in settings:
            values = by_model.get(model)
            if values is None:
                continue
            cells = [fmt(values.get(r), digits=2 if r.endswith("_s") else 1) for r, _ in rows]
            name = key if key == PLAIN else f"alpha {key}"
            lines.append(f"| {model_label(model)} | {name} | " + " | ".join(cells) + " |")
    return lines


def conformal_markdown(
    results: Mapping[str, Any], figures: Mapping[str, str], notes: Sequence[str] = ()
) -> str:
    """The section: calibration, coverage table and figure(s), trade-off sentences, tables, figures.

    Args:
        results: results.json (its ``coverage``, ``coverage_adaptive``, ``planning``,
            ``planning_alpha`` and ``conformal`` keys).
        figures: figure key (``coverage_<model>``, ``tradeoff_<task>``) -> path relative to the report.
        notes: sentences on what was run (models, levels, tasks, what was left out and why).
    """
    conf = results["conformal"]
    lines = ["## Calibrated uncertainty and risk-bounded planning", "", *[f"- {n}" for n in notes], ""]
    for model, cal in conf["calibration"].items():
        radii = ", ".join(f"alpha {k}: {fmt(100 * v, 'cm')}" for k, v in cal["radius_1s_m"].items())
        lines.append(
            f"- {model_label(model)}: calibrated on {cal['windows']} windows of {cal['episodes']} episodes "
            f"({cal['independent_windows']} non-overlapping); mean joint radius at 1 s {radii}."
        )
    lines += ["", "### Coverage on the test split", "", *_coverage_lines(results), ""]
    lines += [
        "Coverage in % of (window, joint) pairs inside the marginal radius, per horizon step (min/max over "
        "the 25 steps); hand tips likewise; whole horizon: % of windows inside the simultaneous radii at "
        "every step and point. ACI: adaptive conformal inference replayed over the test windows in time "
        "order per person, each truth arriving 1 s later.",
        "",
    ]
    lines += [f"![{k}]({v})" for k, v in figures.items() if k.startswith("coverage_")]
    lines += ["", "### What each level costs and buys (from this run's planning)", ""]
    lines += [f"- {s}" for s in tradeoff_sentences(conf["summary"])]
    lines += [
        f"- {c['check']}: {'holds' if c['holds'] else 'does not hold'} ({c['why']})." for c in conf["checks"]
    ]
    lines.append("")
    for task, report in _risk_reports().items():
        rows = report.rows
        if not any(task in by_task for by_task in results["planning_alpha"].values()):
            continue
        lines += [
            f"### {task_title(task)}: plain vs each level",
            "",
            *_per_model_table(results, task, rows),
            "",
        ]
        if f"tradeoff_{task}" in figures:
            lines += [f"![tradeoff_{task}]({figures[f'tradeoff_{task}']})", ""]
    return "\n".join(lines)
