"""The report's figures (matplotlib, Agg backend, PNG), each drawn from recorded runs of this session.

* :func:`wrist_x_figure`: the partner's wrist x over a stirring episode and each model's forecast
  final wrist x, with the 0.4 m "near the pot" line (the paper's Fig. 4).
* :func:`forecast_error_figure`: forecasting errors with standard-error bars per model (Fig. 3).
* :func:`handover_paths_figure`: end-effector paths of each model during one handover (Fig. 5).
* :func:`min_distance_figure`: human-robot distance over a table-setting episode, 5 cm line.
* :func:`event_aligned_figure`: forecast error vs time since reach onset, per forecaster.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from manicast.sim.recording import Recording  # noqa: E402
from manicast.tasks.handover.metrics import HandoverEvent  # noqa: E402

#: One colour per model, fixed so every figure agrees.
COLORS: dict[str, str] = {
    "cur": "#444444",
    "fut": "#2ca02c",
    "cvm": "#ff7f0e",
    "worst": "#8c564b",
    "base": "#9467bd",
    "scratch": "#e377c2",
    "finetuned": "#1f77b4",
    "manicast-t": "#bcbd22",
    "manicast": "#d62728",
    "manicast-w": "#17becf",
    "manicast-random": "#c49c94",
    "manicast-shuffled": "#7f7f7f",
}


def color(name: str) -> str:
    """The colour of a model."""
    return COLORS.get(name, "#7f7f7f")


def _save(fig: Any, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def wrist_x_figure(
    recordings: dict[str, Recording], path: str | Path, threshold: float = 0.4, wrist: int | None = None
) -> Path:
    """Wrist x of the partner and of each model's forecast final wrist over one stirring run.

    Args:
        recordings: model name -> its run of the same episode segment.
        path: PNG to write.
        threshold: "near the pot" line, metres.
        wrist: 0 (left) or 1 (right); None takes the wrist that gets closest to the pot.
    """
    first = next(iter(recordings.values()))
    t = first.frame_times
    if wrist is None:
        wrist = int(np.argmax(first.frame_wrists[:, :, 0].max(axis=0)))
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True, height_ratios=(1, 2))
    axes[0].plot(t, first.frame_wrists[:, wrist, 0], color="black", lw=1.5)
    axes[0].axhline(threshold, color="grey", ls=":", lw=1)
    axes[0].set_ylabel("wrist x (m)")
    axes[0].set_title(f"{first.meta.get('episode', '')}: partner's {'right' if wrist else 'left'} wrist")
    axes[1].plot(t, first.frame_wrists[:, wrist, 0], color="black", lw=2.5, alpha=0.35, label="actual")
    for name, rec in recordings.items():
        if rec.meta.get("occupancy"):
            continue
        axes[1].plot(
            rec.frame_times, rec.frame_forecast_wrists[:, wrist, 0], color=color(name), lw=1, label=name
        )
    axes[1].axhline(threshold, color="grey", ls=":", lw=1)
    axes[1].set_ylabel("forecast final wrist x (m)")
    axes[1].set_xlabel("time (s)")
    axes[1].legend(ncol=5, fontsize=7, loc="upper left")
    return _save(fig, path)


def forecast_error_figure(
    results: dict[str, Any],
    path: str | Path,
    metrics: Sequence[str] = ("all_joints_fde", "t_all_joints_fde", "t_wrists_fde"),
    groups: Sequence[str] | None = None,
) -> Path:
    """Bars of forecasting errors (mm) per group and metric (Fig. 3).

    Error bars are the episode-bootstrap 95 % intervals when the results have them, else standard
    errors.

    Args:
        results: :meth:`manicast.forecast.evaluate.EvaluationResult.to_dict` output.
        path: PNG to write.
        metrics: metric names to plot (missing ones are skipped per group).
        groups: data groups (default: every task group, else ``"all"``).
    """
    all_groups = [g for g in results["metrics"] if g != "all"] or ["all"]
    groups = list(groups) if groups is not None else all_groups
    models = list(results["models"])
    panels = [(g, m) for g in groups for m in metrics if m in next(iter(results["metrics"][g].values()))]
    if not panels:
        panels = [(groups[0], next(iter(next(iter(results["metrics"][groups[0]].values())))))]
    cols = min(3, len(panels))
    rows = int(np.ceil(len(panels) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, (group, metric) in zip(axes.ravel(), panels, strict=False):
        cells = [results["metrics"][group][m][metric] for m in models]
        means = np.array([c["mean_mm"] for c in cells])
        if all(c.get("ci95_mm") for c in cells):
            ci = np.array([c["ci95_mm"] for c in cells], dtype=float)
            yerr = np.stack([means - ci[:, 0], ci[:, 1] - means]).clip(min=0.0)
        else:
            yerr = np.array([c["se_mm"] for c in cells])
        ax.bar(range(len(models)), means, yerr=yerr, color=[color(m) for m in models], capsize=2)
        ax.set_xticks(range(len(models)), models, rotation=45, ha="right", fontsize=7)
        ax.set_title(f"{group}: {metric}", fontsize=9)
        ax.set_ylabel("mm")
    for ax in axes.ravel()[len(panels) :]:
        ax.axis("off")
    fig.tight_layout()
    return _save(fig, path)


def handover_paths_figure(
    recordings: dict[str, Recording],
    event: HandoverEvent,
    grasp: np.ndarray,
    path: str | Path,
    after_s: float = 3.0,
) -> Path:
    """End-effector paths of each model from the event's start (top and side views), with the goal.

    A path ends when the task goes back to waiting (the reach is complete), or ``after_s`` after
    the exchange.

    Args:
        recordings: model name -> its run covering the event.
        event: the handover.
        grasp: ``(3,)`` the grasp position of the true handover location, metres.
        path: PNG to write.
        after_s: longest time after the exchange a path is drawn, seconds.
    """
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for name, rec in recordings.items():
        end = event.exchange_s + after_s
        if "wait" in rec.modes:
            waiting = rec.mode_mask("wait") & (rec.times > event.start_s)
            active = ~rec.mode_mask("wait") & (rec.times >= event.start_s)
            if active.any():
                after = waiting & (rec.times > rec.times[np.argmax(active)])
                if after.any():
                    end = min(end, float(rec.times[np.argmax(after)]))
        keep = (rec.times >= event.start_s) & (rec.times <= end)
        ee = rec.ee[keep]
        if ee.size == 0:
            continue
        axes[0].plot(ee[:, 0], ee[:, 1], color=color(name), lw=1.2, label=name)
        axes[1].plot(ee[:, 0], ee[:, 2], color=color(name), lw=1.2)
        axes[0].plot(ee[0, 0], ee[0, 1], "o", color=color(name), ms=3)
    for ax, (i, j), lab in zip(axes, ((0, 1), (0, 2)), ("y (m)", "z (m)"), strict=True):
        ax.plot(event.location[i], event.location[j], "kx", ms=9, mew=2, label="true location")
        ax.plot(grasp[i], grasp[j], "k+", ms=11, mew=1.5, label="grasp target")
        ax.set_xlabel("x (m)")
        ax.set_ylabel(lab)
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].set_title("top view")
    axes[1].set_title("side view")
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return _save(fig, path)


def min_distance_figure(recordings: dict[str, Recording], path: str | Path, threshold: float = 0.05) -> Path:
    """Human-robot distance over a table-setting run for each model, with the contact threshold."""
    fig, ax = plt.subplots(figsize=(9, 3.6))
    for name, rec in recordings.items():
        ax.plot(rec.times, rec.distance, color=color(name), lw=1, label=name)
    ax.axhline(threshold, color="red", ls=":", lw=1, label=f"{threshold * 100:.0f} cm")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("human-robot distance (m)")
    ax.legend(ncol=6, fontsize=7)
    return _save(fig, path)


def event_aligned_figure(
    results: dict[str, Any],
    path: str | Path,
    metrics: Sequence[str] = ("wrists_fde", "all_joints_ade"),
    min_onsets: int = 1,
) -> Path | None:
    """Error vs time since reach onset, per forecaster, one row per task with onsets.

    Args:
        results: :meth:`manicast.forecast.evaluate.EvaluationResult.to_dict` output (its ``events``).
        path: PNG to write.
        metrics: curves to draw (columns), from ``EVENT_METRICS``.
        min_onsets: bins with fewer contributing windows are not drawn.

    Returns:
        The path, or None when the results hold no event-aligned curve.
    """
    events = {g: by for g, by in results.get("events", {}).items() if g != "all" and by}
    if not events:
        events = {g: by for g, by in results.get("events", {}).items() if by}
    if not events:
        return None
    oracles = set(results.get("oracles", []))
    fig, axes = plt.subplots(
        len(events), len(metrics), figsize=(5.2 * len(metrics), 3.3 * len(events)), squeeze=False
    )
    titles = {"wrists_fde": "wrists FDE (1 s ahead)", "all_joints_ade": "all-joints ADE"}
    for r, (group, by_model) in enumerate(events.items()):
        for c, metric in enumerate(metrics):
            ax = axes[r, c]
            for model, curve in by_model.items():
                if model in oracles:
                    continue  # FUT's error is 0 by construction
                t = np.asarray(curve["t_s"], dtype=float)
                y = np.asarray(curve[metric], dtype=float)
                n = np.asarray(curve["n"], dtype=float)
                y = np.where(n >= min_onsets, y, np.nan)
                ax.plot(t, y, color=color(model), lw=1.2, label=model)
            ax.axvline(0.0, color="grey", ls=":", lw=1)
            ax.set_title(f"{group}: {titles.get(metric, metric)}", fontsize=9)
            ax.set_xlabel("time of the forecast since reach onset (s)")
            ax.set_ylabel("error (mm)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return _save(fig, path)
