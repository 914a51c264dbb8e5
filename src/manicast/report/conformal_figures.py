"""Figures of calibrated uncertainty and risk-bounded planning (matplotlib, Agg backend, PNG).

* :func:`coverage_figure`: nominal against empirical coverage per level (split conformal, and the
  adaptive version when given), and the per-step coverage of each level over the horizon.
* :func:`planning_tradeoff_figure`: the planning metrics of one task against the miss level alpha
  (plain point forecasts at the left, then decreasing alpha, i.e. growing radii; an adaptive run
  ``"0.1 ACI"`` beside its split-conformal level), one line per model: minimum distance, contacts
  below 5 cm, completion time, goals reached, stop-time gain, false detections, time to goal,
  whichever rows the tables hold.

Inputs are the plain data the commands write: the ``coverage`` entries of ``eval forecast``'s
``results.json`` or the ``levels`` of ``calibrate --check``'s ``check.json``, and the
``results.json`` of ``eval plan`` runs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

from manicast.conventions import MODEL_RATE_HZ

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

#: Planning rows drawn by :func:`planning_tradeoff_figure`, in panel order, with their labels.
TRADEOFF_ROWS: tuple[tuple[str, str], ...] = (
    ("min_distance_mm", "min human-robot distance (mm)"),
    ("contacts", "contacts below 5 cm"),
    ("completion_time_s", "completion time (s)"),
    ("goals_reached_pct", "goals reached (%)"),
    ("stop_time_ms", "stop-time gain (ms)"),
    ("fdr", "false detection rate"),
    ("time_to_goal_s", "time to goal (s)"),
)


def coverage_figure(
    split: Mapping[str, Mapping[str, Any]],
    path: str | Path,
    adaptive: Mapping[str, Mapping[str, Any]] | None = None,
    title: str = "",
    rate_hz: float = MODEL_RATE_HZ,
) -> Path:
    """Coverage, nominal vs empirical, and per horizon step.

    Args:
        split: level string (``"0.1"``) -> ``{"mean": fraction, "per_step": [T_fut fractions]}``
            (one model's ``coverage`` in ``eval forecast``'s ``results.json``).
        path: PNG to write.
        adaptive: the same for the adaptive version (optional).
        title: figure title.
        rate_hz: model rate of the steps (step ``t`` is ``(t + 1) / rate_hz`` s ahead).

    Raises:
        ValueError: for an empty ``split``.
    """
    if not split:
        raise ValueError("coverage_figure: split: no levels to draw")
    levels = sorted(split, key=float)
    nominal = [1.0 - float(a) for a in levels]
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 4))
    ax0.plot(nominal, [split[a]["mean"] for a in levels], "o-", label="split conformal")
    if adaptive:
        have = [a for a in levels if a in adaptive]
        ax0.plot(
            [1 - float(a) for a in have], [adaptive[a]["mean"] for a in have], "s--", label="adaptive (ACI)"
        )
    lo = min(min(nominal), min(split[a]["mean"] for a in levels)) - 0.05
    ax0.plot([lo, 1.0], [lo, 1.0], color="#999999", linestyle=":", label="nominal")
    ax0.set_xlim(lo, 1.0)
    ax0.set_ylim(lo, 1.0)
    ax0.set_xlabel("nominal coverage 1 - alpha")
    ax0.set_ylabel("empirical coverage")
    ax0.grid(alpha=0.3)
    ax0.legend(fontsize=8)
    for a in levels:
        steps = np.asarray(split[a]["per_step"])
        t = np.arange(1, len(steps) + 1) / rate_hz
        (line,) = ax1.plot(t, steps, label=f"alpha {a}")
        ax1.axhline(1 - float(a), color=line.get_color(), linestyle=":", linewidth=1)
        if adaptive and a in adaptive:
            ax1.plot(t, adaptive[a]["per_step"], color=line.get_color(), linestyle="--", linewidth=1)
    ax1.set_xlabel("forecast horizon (s)")
    ax1.set_ylabel("coverage per step")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _cell_value(cell: Mapping[str, Any] | None) -> float:
    if cell is None:
        return float("nan")
    value = cell.get("mean", cell.get("value"))
    return float("nan") if value is None else float(value)


def setting_order(key: str) -> tuple[int, float, bool]:
    """Sort key of a planning setting: ``"none"`` (plain) first, then decreasing alpha, ACI after split."""
    if key == "none":
        return (0, 0.0, False)
    level, _, variant = key.partition(" ")
    return (1, -float(level), bool(variant))


def setting_label(key: str) -> str:
    """``"plain"``, ``"alpha 0.1"`` or ``"alpha 0.1 ACI"``."""
    return "plain" if key == "none" else f"alpha {key}"


def planning_tradeoff_figure(
    tables: Mapping[str, Mapping[str, Any]],
    path: str | Path,
    model: str | Sequence[str],
    title: str = "",
) -> Path:
    """Planning metrics of one or more models against the miss level.

    Args:
        tables: ``"none"`` (plain forecasts), a level string (``"0.1"``) or an adaptive run
            (``"0.1 ACI"``) -> an ``eval plan`` ``results.json`` (``{"rows": {key: {model: cell}}}``).
        path: PNG to write.
        model: the forecaster column(s) to draw (one line each).
        title: figure title.

    Raises:
        ValueError: when no table holds a drawable row for the models.
    """
    models = [model] if isinstance(model, str) else list(model)
    order = sorted(tables, key=setting_order)
    labels = [setting_label(k) for k in order]
    rows = [
        (key, label)
        for key, label in TRADEOFF_ROWS
        if any(m in tables[k].get("rows", {}).get(key, {}) for k in order for m in models)
    ]
    if not rows:
        raise ValueError(f"planning_tradeoff_figure: no planning rows for model(s) {models!r}")
    fig, axes = plt.subplots(1, len(rows), figsize=(3.2 * len(rows), 3.4), squeeze=False)
    x = np.arange(len(order))
    for ax, (key, label) in zip(axes[0], rows, strict=True):
        for m in models:
            values = [_cell_value(tables[k].get("rows", {}).get(key, {}).get(m)) for k in order]
            ax.plot(x, values, "o-", label=m)
        if key == "min_distance_mm":
            ax.axhline(50.0, color="#d62728", linestyle=":", linewidth=1)
        ax.set_xticks(x, labels, rotation=30, fontsize=8)
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
    if len(models) > 1:
        axes[0][0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
