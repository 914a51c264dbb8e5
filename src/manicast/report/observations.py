"""Sanity rows and the paper's observations O1-O5, checked against the numbers of this run.

Every sentence here is computed from the tables it is given: a check says "holds", "does not
hold" or "cannot be checked" (a model or metric is missing), followed by the numbers it compared.
Nothing is asserted: the report prints what was measured.
"""

from __future__ import annotations

from typing import Any

from manicast.report.tables import format_cell, model_label
from manicast.tasks.metrics.common import Rate
from manicast.tasks.metrics.table import PlanningTable


def _value(table: PlanningTable | None, key: str, model: str) -> float | None:
    if table is None:
        return None
    try:
        cell = table.row(key).cells.get(model)
    except KeyError:
        return None
    if cell is None:
        return None
    return cell.value if isinstance(cell, Rate) else cell.mean


def _fmt(v: float | None, unit: str = "") -> str:
    return "n/a" if v is None else f"{v:.1f}{unit}"


def _verdict(ok: bool | None) -> str:
    return {True: "holds", False: "does not hold", None: "cannot be checked"}[ok]


def sanity_rows(tables: dict[str, PlanningTable]) -> list[str]:
    """The issue's sanity rows, measured: FUT's and CUR's stop gains, WORST retracted."""
    stir = tables.get("reactive_stirring")
    out = []
    fut = _value(stir, "stop_time_ms", "fut")
    cur = _value(stir, "stop_time_ms", "cur")
    out.append(
        f"FUT's stop-time gain is {_fmt(fut, ' ms')} (1000 ms by construction of the 1 s horizon); "
        f"CUR's is {_fmt(cur, ' ms')} (0 by definition)."
    )
    fut_r = _value(stir, "restart_time_ms", "fut")
    out.append(
        f"FUT's restart-time gain is {_fmt(fut_r, ' ms')}: with the rest mode held while any forecast "
        "step is "
        "near the pot, a restart can be anticipated by at most one forecast step (40 ms); the paper's "
        "1000 ms corresponds to the final-step signal of the offline evaluation "
        f"(measured offline here: {_fmt(_value(stir, 'restart_time_offline_ms', 'fut'), ' ms')}; the "
        "release's open window cs - 1 < fs < cs leaves out a gain of exactly 1 s)."
    )
    rest = _value(stir, "rest_share_pct", "worst")
    off = _value(stir, "off_circle_share_pct", "worst")
    out.append(
        f"WORST keeps the task in rest mode {_fmt(rest, ' %')} of the time and the arm off the stirring "
        f"circle {_fmt(off, ' %')} of the time."
    )
    hand = tables.get("handover")
    worst_goal = _value(hand, "correct_goal_rate", "worst")
    if hand is not None:
        out.append(
            "WORST's correct goal rate in handovers is "
            f"{'n/a' if worst_goal is None else f'{100 * worst_goal:.0f} %'} (it forecasts no wrist)."
        )
    return out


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
    stir, hand = tables.get("reactive_stirring"), tables.get("handover")
    checks = [
        _o1(stir, hand),
        _o2(stir, hand),
        _o3(stir, forecast),
        _o4(stir, hand, forecast, paired),
        _o5(stir, forecast, paired),
    ]
    return [{"ok": ok, "sentence": sentence} for ok, sentence in checks]


def _o1(stir: PlanningTable | None, hand: PlanningTable | None) -> tuple[bool | None, str]:
    """O1: ManiCast beats current-pose tracking in planning."""
    stop = _value(stir, "stop_time_ms", "manicast")
    gain = _value(hand, "goal_detection_ms", "manicast")
    path_m, path_c = _value(hand, "path_length_mm", "manicast"), _value(hand, "path_length_mm", "cur")
    checks = [v for v in (stop, gain) if v is not None]
    ok = None if not checks else all(v > 0 for v in checks)
    sentence = (
        f"O1 (ManiCast forecasts outperform current pose tracking) {_verdict(ok)}: stop-time gain "
        f"{_fmt(stop, ' ms')}, goal-detection gain {_fmt(gain, ' ms')}; handover path {_fmt(path_m, ' mm')} "
        f"vs CUR {_fmt(path_c, ' mm')}."
    )
    return ok, sentence


def _o2(stir: PlanningTable | None, hand: PlanningTable | None) -> tuple[bool | None, str]:
    """O2: CVM / WORST suboptimal."""
    fdr_cvm, fdr_m = _value(stir, "fdr", "cvm"), _value(stir, "fdr", "manicast")
    cg_cvm, cg_m = _value(hand, "correct_goal_rate", "cvm"), _value(hand, "correct_goal_rate", "manicast")
    rest_w = _value(stir, "rest_share_pct", "worst")
    parts = []
    if fdr_cvm is not None and fdr_m is not None:
        parts.append(fdr_cvm >= fdr_m)
    if cg_cvm is not None and cg_m is not None:
        parts.append(cg_cvm <= cg_m)
    if rest_w is not None:
        parts.append(rest_w > 90.0)
    ok = None if not parts else all(parts)
    sentence = (
        f"O2 (baselines plan worse: CVM over-predicts, WORST stays retracted) {_verdict(ok)}: FDR CVM "
        f"{_fmt(None if fdr_cvm is None else 100 * fdr_cvm, ' %')} vs ManiCast "
        f"{_fmt(None if fdr_m is None else 100 * fdr_m, ' %')}; correct goal CVM "
        f"{_fmt(None if cg_cvm is None else 100 * cg_cvm, ' %')} vs ManiCast "
        f"{_fmt(None if cg_m is None else 100 * cg_m, ' %')}; WORST at rest {_fmt(rest_w, ' %')}."
    )
    return ok, sentence


def _o3(stir: PlanningTable | None, forecast: dict[str, Any] | None) -> tuple[bool | None, str]:
    """O3: Base and Scratch alone are not enough (worse than CUR)."""
    fde = {m: _fde(forecast, m, "all_joints_fde") for m in ("cur", "base", "scratch", "finetuned")}
    stops = {m: _value(stir, "stop_time_ms", m) for m in ("base", "scratch")}
    parts = []
    reference = fde["finetuned"]
    for m in ("base", "scratch"):
        value = fde[m]
        if value is not None and reference is not None:
            parts.append(value > reference)
    ok = None if not parts else all(parts)
    sentence = (
        f"O3 (training on the corpus or on CoMaD alone is not enough) {_verdict(ok)}: all-joints FDE Base "
        f"{_fmt(fde['base'], ' mm')}, Scratch {_fmt(fde['scratch'], ' mm')}, FineTuned "
        f"{_fmt(fde['finetuned'], ' mm')}, CUR {_fmt(fde['cur'], ' mm')}; stop-time gain Base "
        f"{_fmt(stops['base'], ' ms')}, Scratch {_fmt(stops['scratch'], ' ms')}."
    )
    return ok, sentence


def _o4(
    stir: PlanningTable | None,
    hand: PlanningTable | None,
    forecast: dict[str, Any] | None,
    paired: dict[str, Any] | None,
) -> tuple[bool | None, str]:
    """O4: ManiCast vs FineTuned: transitions better (T-wrist FDE, stop time, goal detection)."""
    t_m, t_f = _fde(forecast, "manicast", "t_wrists_fde"), _fde(forecast, "finetuned", "t_wrists_fde")
    s_m, s_f = _value(stir, "stop_time_ms", "manicast"), _value(stir, "stop_time_ms", "finetuned")
    g_m, g_f = _value(hand, "goal_detection_ms", "manicast"), _value(hand, "goal_detection_ms", "finetuned")
    pair = {
        t: _paired_cell(paired, t, "manicast_vs_finetuned", "t_wrists_fde")
        for t in ("reactive_stirring", "handover")
    }
    parts = []
    if paired:  # the paired intervals decide; a task without one (e.g. 1 test episode) does not hold
        parts += [c is not None and c[2] < 0.0 for c in pair.values()]
    elif t_m is not None and t_f is not None:
        parts.append(t_m < t_f)
    if s_m is not None and s_f is not None:
        parts.append(s_m > s_f)
    if g_m is not None and g_f is not None:
        parts.append(g_m > g_f)
    ok = None if not parts else all(parts)
    sentence = (
        f"O4 (upsampling transitions helps where it matters) {_verdict(ok)}: T-wrists FDE ManiCast "
        f"{_fmt(t_m, ' mm')} vs FineTuned {_fmt(t_f, ' mm')} (all tasks); paired ManiCast - FineTuned "
        f"T-wrists FDE, 95 % CI: stirring {_fmt_paired(pair['reactive_stirring'])}, handover "
        f"{_fmt_paired(pair['handover'])} (holds only if both intervals lie below 0); stop-time gain "
        f"{_fmt(s_m, ' ms')} vs {_fmt(s_f, ' ms')}; goal-detection gain {_fmt(g_m, ' ms')} vs "
        f"{_fmt(g_f, ' ms')}."
    )
    return ok, sentence


def _o5(
    stir: PlanningTable | None, forecast: dict[str, Any] | None, paired: dict[str, Any] | None
) -> tuple[bool | None, str]:
    """O5: wrist weighting: lowest wrist error, good planning."""
    s_m = _value(stir, "stop_time_ms", "manicast")
    w = {m: _fde(forecast, m, "wrists_fde") for m in ("manicast-w", "manicast", "finetuned")}
    w_w, w_m, w_f = w["manicast-w"], w["manicast"], w["finetuned"]
    s_w = _value(stir, "stop_time_ms", "manicast-w")
    pw = {
        t: _paired_cell(paired, t, "manicast-w_vs_finetuned", "wrists_fde")
        for t in ("reactive_stirring", "handover")
    }
    parts = []
    if paired:
        parts += [c is not None and c[2] < 0.0 for c in pw.values()]
    elif w_w is not None and w_m is not None and w_f is not None:
        parts.append(w_w <= min(w_m, w_f))
    if s_w is not None and s_m is not None:
        parts.append(s_w >= s_m)
    ok = None if not parts else all(parts)
    sentence = (
        f"O5 (up-weighting wrists helps planning) {_verdict(ok)}: wrists FDE ManiCast-W "
        f"{_fmt(w['manicast-w'], ' mm')} vs ManiCast {_fmt(w['manicast'], ' mm')} and FineTuned "
        f"{_fmt(w['finetuned'], ' mm')} (all tasks); paired ManiCast-W - FineTuned wrists FDE, 95 % CI: "
        f"stirring {_fmt_paired(pw['reactive_stirring'])}, handover {_fmt_paired(pw['handover'])}; "
        f"stop-time gain ManiCast-W {_fmt(s_w, ' ms')} vs ManiCast {_fmt(s_m, ' ms')}."
    )
    return ok, sentence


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
    tasks: tuple[str, ...] = ("reactive_stirring", "handover", "table_setting"),
) -> list[dict[str, Any]]:
    """The method's claims as checks on this run: ``[{"check", "holds", "why"}, ...]``.

    * per task, FineTuned beats CUR and Base on all-joints ADE (paired interval below 0);
    * ManiCast or ManiCast-W beats FineTuned on T-wrists FDE for stirring and for handover
      (paired interval below 0);
    * ManiCast's all-joints ADE is within 5 % of FineTuned's (every task);
    * planning: ManiCast's stirring stop-time gain and handover goal-detection gain exceed FineTuned's.

    Args:
        tables: task -> planning table.
        forecasting: results.json's ``forecasting`` (task -> model -> metric -> mm).
        paired: results.json's ``paired``.
        tasks: the tasks checked per task.
    """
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
    for task in ("reactive_stirring", "handover"):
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
    stir, hand = tables.get("reactive_stirring"), tables.get("handover")
    s_m, s_f = _value(stir, "stop_time_ms", "manicast"), _value(stir, "stop_time_ms", "finetuned")
    g_m, g_f = _value(hand, "goal_detection_ms", "manicast"), _value(hand, "goal_detection_ms", "finetuned")
    out.append(
        {
            "check": "Planning: ManiCast's stirring stop-time gain and handover goal-detection gain exceed "
            "FineTuned's",
            "holds": None not in (s_m, s_f, g_m, g_f) and s_m > s_f and g_m > g_f,  # type: ignore[operator]
            "why": f"stop-time gain {_fmt(s_m, ' ms')} vs {_fmt(s_f, ' ms')}; goal-detection gain "
            f"{_fmt(g_m, ' ms')} vs {_fmt(g_f, ' ms')}.",
        }
    )
    return out
