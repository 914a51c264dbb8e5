"""Breakdowns of an evaluation by motion regime and by recording, as data and as markdown.

What ``manicast eval forecast --by regime recording`` and the reproduction's real-motion section
show: each model's all-joints FDE against CUR per regime (paired, episode bootstrap), and a row per
recording. The regimes are :mod:`manicast.data.regimes`'s.
"""

from __future__ import annotations

from typing import Any

from manicast.forecast.evaluate import ALL, REGIME_PREFIX, EvaluationResult


def vs_cur(
    result: EvaluationResult, groups: list[str], metric: str = "all_joints_fde", reference: str = "cur"
) -> dict[str, dict[str, Any]]:
    """Each model's ``metric`` against ``reference`` (paired, episode bootstrap) on ``all`` and ``groups``.

    Returns:
        model -> group (regime prefix dropped) -> ``diff_mm``, ``ci95_mm``, ``percent`` (of the
        reference's mean), ``ci95_percent``, ``episodes``, ``windows``.
    """
    out: dict[str, dict[str, Any]] = {}
    for model in result.models:
        if model == reference:
            continue
        out[model] = {}
        for group in [ALL, *groups]:
            d = result.paired(model, reference, group, metric)
            ref = result.metrics[group][reference][metric].mean_mm
            out[model][group.removeprefix(REGIME_PREFIX)] = {
                "diff_mm": round(d.diff_mm, 3),
                "ci95_mm": [round(d.ci95[0], 3), round(d.ci95[1], 3)],
                "percent": round(100.0 * d.diff_mm / ref, 2),
                "ci95_percent": [round(100.0 * d.ci95[0] / ref, 2), round(100.0 * d.ci95[1] / ref, 2)],
                "episodes": d.episodes,
                "windows": d.count,
            }
    return out


def vs_cur_markdown(vs: dict[str, dict[str, Any]], threshold: float) -> str:
    """The per-regime comparison against CUR as a markdown section."""
    groups = list(next(iter(vs.values()))) if vs else []
    lines = [
        "## All-joints FDE (1 s) against CUR, per regime",
        "",
        f"Regime by the partner's waist speed over the window: locomotion from {threshold:g} m/s "
        "(manicast.data.regimes). Paired difference model - CUR, % of CUR's FDE, with the episode-bootstrap "
        "95 % interval; negative: better than holding still.",
        "",
        "| model | " + " | ".join(groups) + " |",
        "|---|" + "---:|" * len(groups),
    ]
    for model, by_group in vs.items():
        cells = [
            f"{v['percent']:+.1f} % [{v['ci95_percent'][0]:+.1f}, {v['ci95_percent'][1]:+.1f}]"
            for v in by_group.values()
        ]
        lines.append(f"| {model} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def recordings_markdown(rows: list[dict[str, Any]], models: list[str]) -> str:
    """One row per recording: windows, locomotion share and each model's all-joints FDE (mm)."""
    lines = [
        "## All-joints FDE (1 s, mm) per recording",
        "",
        "Mean over each recording's windows (no interval: one recording is one bootstrap cluster).",
        "",
        "| recording | windows | locomotion | " + " | ".join(models) + " |",
        "|---|---:|---:|" + "---:|" * len(models),
    ]
    for r in rows:
        cells = [f"{r[m]['all_joints_fde']:.1f}" for m in models]
        lines.append(
            f"| {r['recording']} | {r['windows']} | {100 * r['locomotion_share']:.0f} % | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines) + "\n"


def recordings_csv(rows: list[dict[str, Any]], models: list[str]) -> str:
    """``recording, windows, locomotion_share, <model>_<metric>_mm ...``."""
    metrics = list(rows[0][models[0]]) if rows else []
    head = ["recording", "windows", "locomotion_share", *[f"{m}_{k}_mm" for m in models for k in metrics]]
    body = [
        [r["recording"], str(r["windows"]), str(r["locomotion_share"])]
        + [str(r[m][k]) for m in models for k in metrics]
        for r in rows
    ]
    return "\n".join(",".join(cells) for cells in [head, *body]) + "\n"
