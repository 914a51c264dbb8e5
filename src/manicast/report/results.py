"""``results.json``: the numbers of a reproduction in one machine-readable file.

The fixed part of its schema (more keys may be added, these never change)::

    forecasting  -> task -> model -> metric -> value (mm)
    paired       -> task -> "<a>_vs_<b>" -> metric -> {"diff": mm, "ci95": [lo, hi]}
    planning     -> task -> model -> metric -> value (the planning table's unit; rates as fractions)
    observations -> "O1".."O5" -> {"holds": bool, "why": text}

Tasks are the registered ones with test windows (CoMaD's ``reactive_stirring``, ``handover`` and
``table_setting``, in the registry's order); metrics are
:data:`~manicast.forecast.metrics.METRICS`. ``diff`` is ``a - b`` averaged over the same windows
(negative: ``a`` is better), its interval an episode-level bootstrap. Table setting is annotated as
one transition window per episode, so its ``t_`` values equal the plain ones (every window is a
transition window). Extra keys: ``forecasting_ci95`` (the interval of every value), ``counts``
(windows, transition windows and episodes per task), ``seeds``, ``members`` (seeds pooled per model),
``seed_means`` (each seed's value), ``notes``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from manicast.forecast.evaluate import EvaluationResult
from manicast.forecast.metrics import BASE_METRICS, METRICS, TRANSITION_PREFIX, PairedDifference
from manicast.report.tables import cell_value
from manicast.tasks.metrics.table import PlanningTable

#: Tasks of ``results.json``.
#: The paired comparisons: (first, reference); the key is ``"<first>_vs_<reference>"``.
PAIRS: tuple[tuple[str, str], ...] = (
    ("manicast", "finetuned"),
    ("manicast-w", "finetuned"),
    ("manicast-t", "finetuned"),
    ("manicast-random", "finetuned"),
    ("manicast-shuffled", "finetuned"),
    ("manicast", "manicast-random"),
    ("manicast", "manicast-shuffled"),
    ("finetuned", "cur"),
    ("finetuned", "base"),
    ("manicast", "cur"),
    ("given:manicast", "given:finetuned"),
    ("given:manicast-w", "given:finetuned"),
    ("given:finetuned", "finetuned"),
    ("given:manicast", "manicast"),
    ("given:base", "base"),
)


def pair_key(a: str, b: str) -> str:
    """``"manicast_vs_finetuned"``."""
    return f"{a}_vs_{b}"


def _metric_of(result: EvaluationResult, group: str, model: str, metric: str) -> Any:
    """The group's value of a metric; a ``t_`` metric of an all-transition group is the plain one."""
    values = result.metrics[group][model]
    if metric in values:
        return values[metric]
    base = metric.removeprefix(TRANSITION_PREFIX)
    counts = result.counts[group]
    if metric != base and counts["transition_windows"] == counts["windows"] and base in values:
        return values[base]
    return None


def paired_comparisons(
    result: EvaluationResult,
    pairs: Sequence[tuple[str, str]] = PAIRS,
    groups: Sequence[str] | None = None,
    metrics: Sequence[str] = METRICS,
) -> dict[str, dict[str, dict[str, PairedDifference]]]:
    """Paired comparisons: group -> ``"<a>_vs_<b>"`` -> metric -> :class:`PairedDifference`.

    Only pairs whose two models are both in ``result`` are compared.
    """
    groups = list(groups) if groups is not None else list(result.groups)
    out: dict[str, dict[str, dict[str, PairedDifference]]] = {}
    for group in groups:
        if group not in result.group_masks:
            continue
        by_pair: dict[str, dict[str, PairedDifference]] = {}
        for a, b in pairs:
            if a not in result.values or b not in result.values:
                continue
            cells = {}
            for metric in metrics:
                try:
                    cells[metric] = result.paired(a, b, group, metric)
                except KeyError:
                    continue
            by_pair[pair_key(a, b)] = cells
        out[group] = by_pair
    return out


def _round(v: float | None, nd: int = 3) -> float | None:
    return None if v is None else round(float(v), nd)


def _registered() -> list[str]:
    from manicast.tasks.registry import TASK_SPECS

    return list(TASK_SPECS)


def forecasting_section(result: EvaluationResult, tasks: Sequence[str] | None = None) -> dict[str, Any]:
    """``forecasting``, ``forecasting_ci95``, ``counts``, ``members`` and ``seed_means`` of results.json.

    ``tasks``: the groups reported, in order (None: every registered task the result has a group of).
    """
    tasks = _registered() if tasks is None else tasks
    values: dict[str, Any] = {}
    cis: dict[str, Any] = {}
    seed_means: dict[str, Any] = {}
    groups = [t for t in tasks if t in result.metrics]
    if not groups and len(result.groups) == 1:
        groups = list(result.groups)  # one task's data: its only group
    for group in groups:
        values[group], cis[group], seed_means[group] = {}, {}, {}
        for model in result.models:
            v_m, c_m = {}, {}
            for metric in METRICS:
                v = _metric_of(result, group, model, metric)
                if v is None:
                    continue
                v_m[metric] = _round(v.mean_mm)
                c_m[metric] = None if v.ci95 is None else [_round(v.ci95[0]), _round(v.ci95[1])]
            values[group][model], cis[group][model] = v_m, c_m
            if model in result.member_means.get(group, {}):
                seed_means[group][model] = {
                    k: [_round(x) for x in xs] for k, xs in result.member_means[group][model].items()
                }
    return {
        "forecasting": values,
        "forecasting_ci95": cis,
        "counts": {g: result.counts[g] for g in groups},
        "members": dict(result.members),
        "seed_means": seed_means,
    }


def paired_section(
    result: EvaluationResult, tasks: Sequence[str] | None = None, pairs: Sequence[tuple[str, str]] = PAIRS
) -> dict[str, Any]:
    """``paired`` of results.json (every metric; ``t_`` of table setting over all its windows).

    ``tasks``: the groups compared (None: every registered task the result has a group of).
    """
    tasks = _registered() if tasks is None else tasks
    groups = [t for t in tasks if t in result.group_masks] or list(result.groups)[:1]
    comparisons = paired_comparisons(result, pairs, groups)
    return {
        g: {k: {m: d.to_dict() for m, d in cells.items()} for k, cells in by.items()}
        for g, by in comparisons.items()
    }


def planning_section(tables: dict[str, PlanningTable]) -> dict[str, Any]:
    """``planning``: task -> model -> metric key -> value (None where it does not apply)."""
    out: dict[str, Any] = {}
    for task, table in tables.items():
        out[task] = {
            model: {row.key: _round(cell_value(row.cells.get(model)), 4) for row in table.rows}
            for model in table.models
        }
    return out


def build_results(
    forecast: EvaluationResult | None,
    planning: dict[str, PlanningTable],
    observations: dict[str, dict[str, Any]],
    **extra: Any,
) -> dict[str, Any]:
    """The whole ``results.json`` (see the module docstring); ``extra`` keys are added as given."""
    out: dict[str, Any] = {"forecasting": {}, "paired": {}}
    if forecast is not None:
        out.update(forecasting_section(forecast))
        out["paired"] = paired_section(forecast)
    out["planning"] = planning_section(planning)
    out["observations"] = {
        k: {"holds": bool(v["holds"]), "why": str(v["why"])} for k, v in observations.items()
    }
    out["notes"] = [
        "forecasting values in mm: mean over the test windows of the seed-averaged per-window errors; "
        "forecasting_ci95 and paired ci95: episode-level bootstrap (whole test episodes resampled).",
        "paired diff = first - second on the same windows; negative: the first model is better.",
        "table_setting is annotated as all transition: its t_ values are its plain values.",
        f"base metrics: {list(BASE_METRICS)}",
    ]
    out.update(extra)
    return out
