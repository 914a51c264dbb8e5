"""Sanity rows and the paper's observations O1-O5, checked against the numbers of this run.

The planning numbers come from what the registered tasks declare (``TaskSpec.report``,
:mod:`manicast.tasks.reporting`): each task's sanity rows, its evidence for each observation and
how it is checked, whether its paired T-metric comparisons count (``transitions``), its planning
claims. The forecasting parts (all tasks pooled, and the paired intervals of the tasks with
transitions) are checked here.

Every sentence here is computed from the tables it is given: a check says "holds", "does not
hold" or "cannot be checked" (a model or metric is missing), followed by the numbers it compared.
Nothing is asserted: the report prints what was measured.
"""

from __future__ import annotations

from typing import Any

from manicast.report.tables import format_cell, model_label
from manicast.tasks.metrics.table import PlanningTable
from manicast.tasks.reporting import cell_value


def _value(table: PlanningTable | None, key: str, model: str) -> float | None:
    return cell_value(table, key, model)


def _fmt(v: float | None, unit: str = "") -> str:
    return "n/a" if v is None else f"{v:.1f}{unit}"


def _verdict(ok: bool | None) -> str:
    return {True: "holds", False: "does not hold", None: "cannot be checked"}[ok]


def _specs() -> dict[str, Any]:
    from manicast.tasks.registry import TASK_SPECS

    return TASK_SPECS


def sanity_rows(tables: dict[str, PlanningTable]) -> list[str]:
    """The sanity rows each registered task declares (``TaskReport.sanity``), measured on its table."""
    out: list[str] = []
    for name, spec in _specs().items():
        if spec.report.sanity is not None and name in tables:
            out += spec.report.sanity(tables[name])
    return out


def planning_evidence(tables: dict[str, PlanningTable], observation: str) -> tuple[list[bool], list[str]]:
    """The registered tasks' planning evidence for one observation: the checks' verdicts and the texts.

    Evidence whose numbers are missing (a model not planned, a task not run) is quoted as ``n/a``
    and not checked.
    """
    parts, texts = [], []
    for name, spec in _specs().items():
        for ev in spec.report.evidence:
            if ev.observation != observation:
                continue
            values = ev.values(tables.get(name))
            ok = ev.holds(values)
            if ok is not None:
                parts.append(ok)
            if name in tables:
                texts.append(ev.text(values, model_label))
    return parts, texts


def transition_tasks() -> list[str]:
    """Registered tasks whose paired T-metric comparisons are checked (``TaskReport.transitions``)."""
    return [name for name, spec in _specs().items() if spec.report.transitions]


def forecast_tasks() -> list[str]:
    """Registered tasks with test windows of their own (a task played on another's recordings has none)."""
    return [name for name, spec in _specs().items() if spec.recordings is None]


def manicast_vs_finetuned(tables: dict[str, PlanningTable], forecast: dict[str, Any] | None) -> list[str]:
    """ManiCast against FineTuned on every planning metric and on the forecasting metrics."""
    lines = []
    for table in tables.values():
        if "manicast" not in table.models or "finetuned" not in table.models:
            continue
        for row in table.rows:
            a, b = row.cells.get("manicast"), row.cells.get("finetuned")
            va = _value(table, row.key, "manicast")
            vb = _value(table, row.key, "finetuned")
            if row.better is None or va is None or vb is None:
                verdict = "not comparable"
            elif abs(va - vb) <= 1e-6 * max(1.0, abs(va), abs(vb)):
                verdict = "tie"
            else:
                better = va > vb if row.better == "higher" else va < vb
                verdict = "ManiCast better" if better else "FineTuned better"
            lines.append(
                f"{table.task} / {row.label}: ManiCast {format_cell(a)} vs FineTuned {format_cell(b)}: "
                f"{verdict}"
            )
    if forecast is not None and {"manicast", "finetuned"} <= set(forecast.get("models", [])):
        for group, by_model in forecast["metrics"].items():
            for metric in ("all_joints_fde", "t_wrists_fde", "wrists_fde"):
                if metric in by_model["manicast"]:
                    a = by_model["manicast"][metric]["mean_mm"]
                    b = by_model["finetuned"][metric]["mean_mm"]
                    tie = abs(a - b) <= 1e-6 * max(1.0, abs(a), abs(b))
                    verdict = "tie" if tie else ("ManiCast better" if a < b else "FineTuned better")
                    lines.append(
                        f"forecast {group} / {metric}: ManiCast {a:.1f} mm vs FineTuned {b:.1f} mm: {verdict}"
                    )
    return lines


def _fde(forecast: dict[str, Any] | None, model: str, metric: str, group: str = "all") -> float | None:
    if forecast is None:
        return None
    return forecast.get("metrics", {}).get(group, {}).get(model, {}).get(metric, {}).get("mean_mm")


def _paired_cell(
    paired: dict[str, Any] | None, task: str, key: str, metric: str
) -> tuple[float, float, float] | None:
    if not paired:
        return None
    cell = paired.get(task, {}).get(key, {}).get(metric)
    if cell is None or cell.get("episodes", 2) < 2:
        return None  # no interval from fewer than 2 episodes
    return float(cell["diff"]), float(cell["ci95"][0]), float(cell["ci95"][1])


def _fmt_paired(cell: tuple[float, float, float] | None) -> str:
    if cell is None:
        return "n/a"
    return f"{cell[0]:+.1f} mm [{cell[1]:+.1f}, {cell[2]:+.1f}]"


def observations(
    tables: dict[str, PlanningTable], forecast: dict[str, Any] | None, paired: dict[str, Any] | None = None
) -> list[str]:
    """One sentence per observation O1-O5 of the paper, with the numbers it rests on.

    Args:
        tables: task -> planning table.
        forecast: :meth:`~manicast.forecast.evaluate.EvaluationResult.to_dict` of the forecasting run.
        paired: results.json's ``paired`` section (task -> ``"a_vs_b"`` -> metric -> diff and ci95);
            when given, O4 and O5 rest on the paired per-task intervals.
    """
    return [v["sentence"] for v in _observations(tables, forecast, paired)]


def observation_verdicts(
    tables: dict[str, PlanningTable], forecast: dict[str, Any] | None, paired: dict[str, Any] | None = None
) -> dict[str, dict[str, Any]]:
    """``{"O1": {"holds": bool, "why": sentence}, ...}`` (results.json); "cannot be checked" is False."""
    return {
        f"O{i + 1}": {"holds": v["ok"] is True, "why": v["sentence"]}
        for i, v in enumerate(_observations(tables, forecast, paired))
    }


def _observations(
    tables: dict[str, PlanningTable], forecast: dict[str, Any] | None, paired: dict[str, Any] | None
) -> list[dict[str, Any]]:
    checks = [_o1(tables), _o2(tables), _o3(tables, forecast), _o4(tables, forecast, paired)]
    checks.append(_o5(tables, forecast, paired))
    return [{"ok": ok, "sentence": sentence} for ok, sentence in checks]


def _sentence(head: str, ok: bool | None, texts: list[str]) -> str:
    return f"{head} {_verdict(ok)}: " + "; ".join(texts) + "."


def _o1(tables: dict[str, PlanningTable]) -> tuple[bool | None, str]:
    """O1: ManiCast beats current-pose tracking in planning (the tasks' O1 evidence)."""
    parts, texts = planning_evidence(tables, "O1")
    ok = None if not parts else all(parts)
    return ok, _sentence(
        "O1 (ManiCast forecasts outperform current pose tracking)", ok, texts or ["no evidence"]
    )


def _o2(tables: dict[str, PlanningTable]) -> tuple[bool | None, str]:
    """O2: CVM / WORST suboptimal (the tasks' O2 evidence)."""
    parts, texts = planning_evidence(tables, "O2")
    ok = None if not parts else all(parts)
    head = "O2 (baselines plan worse: CVM over-predicts, WORST stays retracted)"
    return ok, _sentence(head, ok, texts or ["no evidence"])


def _o3(tables: dict[str, PlanningTable], forecast: dict[str, Any] | None) -> tuple[bool | None, str]:
    """O3: Base and Scratch alone are not enough (all-joints FDE above FineTuned's)."""
    fde = {m: _fde(forecast, m, "all_joints_fde") for m in ("cur", "base", "scratch", "finetuned")}
    parts = []
    reference = fde["finetuned"]
    for m in ("base", "scratch"):
        value = fde[m]
        if value is not None and reference is not None:
            parts.append(value > reference)
    more, texts = planning_evidence(tables, "O3")
    parts += more
    ok = None if not parts else all(parts)
    texts.insert(
        0,
        f"all-joints FDE Base {_fmt(fde['base'], ' mm')}, Scratch {_fmt(fde['scratch'], ' mm')}, FineTuned "
        f"{_fmt(fde['finetuned'], ' mm')}, CUR {_fmt(fde['cur'], ' mm')}",
    )
    return ok, _sentence("O3 (training on the corpus or on CoMaD alone is not enough)", ok, texts)


def _paired_parts(paired: dict[str, Any] | None, key: str, metric: str) -> tuple[list[bool], str]:
    """Per transition task, whether the paired interval of ``key`` on ``metric`` lies below 0; the text."""
    pair = {t: _paired_cell(paired, t, key, metric) for t in transition_tasks()}
    text = ", ".join(f"{t} {_fmt_paired(c)}" for t, c in pair.items())
    return [c is not None and c[2] < 0.0 for c in pair.values()], text


def _o4(
    tables: dict[str, PlanningTable], forecast: dict[str, Any] | None, paired: dict[str, Any] | None
) -> tuple[bool | None, str]:
    """O4: ManiCast vs FineTuned: transitions better (T-wrist FDE, and the tasks' O4 evidence)."""
    t_m, t_f = _fde(forecast, "manicast", "t_wrists_fde"), _fde(forecast, "finetuned", "t_wrists_fde")
    parts, pair_text = _paired_parts(paired, "manicast_vs_finetuned", "t_wrists_fde")
    if not paired:  # the paired intervals decide; a task without one (e.g. 1 test episode) does not hold
        parts = [t_m < t_f] if t_m is not None and t_f is not None else []
    more, texts = planning_evidence(tables, "O4")
    parts += more
    ok = None if not parts else all(parts)
    texts[:0] = [
        f"T-wrists FDE ManiCast {_fmt(t_m, ' mm')} vs FineTuned {_fmt(t_f, ' mm')} (all tasks)",
        f"paired ManiCast - FineTuned T-wrists FDE, 95 % CI: {pair_text} (holds only if every interval lies "
        "below 0)",
    ]
    return ok, _sentence("O4 (upsampling transitions helps where it matters)", ok, texts)


def _o5(
    tables: dict[str, PlanningTable], forecast: dict[str, Any] | None, paired: dict[str, Any] | None
) -> tuple[bool | None, str]:
    """O5: wrist weighting: lowest wrist error, good planning (and the tasks' O5 evidence)."""
    w = {m: _fde(forecast, m, "wrists_fde") for m in ("manicast-w", "manicast", "finetuned")}
    w_w, w_m, w_f = w["manicast-w"], w["manicast"], w["finetuned"]
    parts, pair_text = _paired_parts(paired, "manicast-w_vs_finetuned", "wrists_fde")
    if not paired:
        parts = [w_w <= min(w_m, w_f)] if w_w is not None and w_m is not None and w_f is not None else []
    more, texts = planning_evidence(tables, "O5")
    parts += more
    ok = None if not parts else all(parts)
    texts[:0] = [
        f"wrists FDE ManiCast-W {_fmt(w_w, ' mm')} vs ManiCast {_fmt(w_m, ' mm')} and FineTuned "
        f"{_fmt(w_f, ' mm')} (all tasks)",
        f"paired ManiCast-W - FineTuned wrists FDE, 95 % CI: {pair_text}",
    ]
    return ok, _sentence("O5 (up-weighting wrists helps planning)", ok, texts)


def label_models(models: list[str]) -> str:
    """Comma-separated paper names of models."""
    return ", ".join(model_label(m) for m in models)


def _cell_text(cell: dict[str, Any] | None) -> str:
    if cell is None:
        return "n/a"
    if cell.get("episodes", 2) < 2:
        return f"{cell['diff']:+.1f} mm (1 episode: no interval)"
    return f"{cell['diff']:+.1f} mm [{cell['ci95'][0]:+.1f}, {cell['ci95'][1]:+.1f}]"


def _below_zero(cell: dict[str, Any] | None) -> bool:
    return cell is not None and cell.get("episodes", 2) >= 2 and cell["ci95"][1] < 0.0


def acceptance_checks(
    tables: dict[str, PlanningTable],
    forecasting: dict[str, Any],
    paired: dict[str, Any],
    tasks: tuple[str, ...] | None = None,
) -> list[dict[str, Any]]:
    """The method's claims as checks on this run: ``[{"check", "holds", "why"}, ...]``.

    * per task, FineTuned beats CUR and Base on all-joints ADE (paired interval below 0);
    * ManiCast or ManiCast-W beats FineTuned on T-wrists FDE for every task with transitions
      (``TaskReport.transitions``: stirring and handover; paired interval below 0);
    * ManiCast's all-joints ADE is within 5 % of FineTuned's (every task);
    * planning: ManiCast's gains that the tasks declare as claims (``Evidence.claim``: stirring's
      stop-time gain, handover's goal-detection gain) exceed FineTuned's.

    Args:
        tables: task -> planning table.
        forecasting: results.json's ``forecasting`` (task -> model -> metric -> mm).
        paired: results.json's ``paired``.
        tasks: the tasks checked per task (None: every registered task with test windows of its own).
    """
    tasks = tuple(forecast_tasks()) if tasks is None else tasks
    out: list[dict[str, Any]] = []
    for task in tasks:
        by = paired.get(task, {})
        cur = by.get("finetuned_vs_cur", {}).get("all_joints_ade")
        base = by.get("finetuned_vs_base", {}).get("all_joints_ade")
        out.append(
            {
                "check": f"{task}: FineTuned beats CUR and Base on all-joints ADE",
                "holds": _below_zero(cur) and _below_zero(base),
                "why": f"FineTuned - CUR {_cell_text(cur)}; FineTuned - Base {_cell_text(base)}.",
            }
        )
    for task in transition_tasks():
        by = paired.get(task, {})
        m = by.get("manicast_vs_finetuned", {}).get("t_wrists_fde")
        w = by.get("manicast-w_vs_finetuned", {}).get("t_wrists_fde")
        out.append(
            {
                "check": f"{task}: ManiCast or ManiCast-W beats FineTuned on T-wrists FDE",
                "holds": _below_zero(m) or _below_zero(w),
                "why": f"ManiCast - FineTuned {_cell_text(m)}; ManiCast-W - FineTuned {_cell_text(w)}.",
            }
        )
    ratios = []
    for task in tasks:
        f = forecasting.get(task, {}).get("finetuned", {}).get("all_joints_ade")
        m = forecasting.get(task, {}).get("manicast", {}).get("all_joints_ade")
        if f and m is not None:
            ratios.append((task, m / f - 1.0))
    out.append(
        {
            "check": "ManiCast's all-joints ADE within 5 % of FineTuned's (every task)",
            "holds": bool(ratios) and all(abs(r) <= 0.05 for _, r in ratios),
            "why": "; ".join(f"{t}: {100 * r:+.1f} %" for t, r in ratios) or "n/a",
        }
    )
    out.append(_planning_claim(tables))
    return out


def _planning_claim(tables: dict[str, PlanningTable]) -> dict[str, Any]:
    """The tasks' planning claims (``Evidence.claim``) as one check: every one holds."""
    claims = [(name, ev) for name, spec in _specs().items() for ev in spec.report.evidence if ev.claim]
    values = [ev.values(tables.get(name)) for name, ev in claims]
    verdicts = [ev.holds(v) for (_, ev), v in zip(claims, values, strict=True)]
    return {
        "check": "Planning: ManiCast's " + " and ".join(ev.label for _, ev in claims) + " exceed FineTuned's",
        "holds": bool(claims) and all(v is True for v in verdicts),
        "why": "; ".join(
            f"{ev.label} " + " vs ".join(_fmt(x, ev.unit) for x in v)
            for (_, ev), v in zip(claims, values, strict=True)
        )
        + ".",
    }
