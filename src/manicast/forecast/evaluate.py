"""Evaluate forecasters on windows and write the paper's Table 1: markdown, CSV, a horizon plot.

Errors are rigid-motion invariant, so each forecaster is run in its own local frame (its
``heading``) and compared in the frame of the windows. Groups are all windows together and, when the
windows come from several tasks, each task; the ``t_`` metrics cover the transition windows of a
group, and are left out of a group whose windows are all transition windows (table setting in the
release counts whole episodes as transition, so its ``T-`` rows would repeat the plain ones).

Statistics (see :mod:`manicast.forecast.metrics`): every metric carries an episode-level bootstrap
95 % interval; :meth:`EvaluationResult.paired` compares two forecasters on the same windows. Several
forecasters with the same name (one recipe trained with several seeds) are **pooled** when asked
(``pool=True``): their per-window errors are averaged over the seeds' models, and the bootstrap then
resamples episodes of those seed-averaged errors (the interval covers the data's variation around
the seed-average model; the spread between seeds is kept as ``member_means``). Event-aligned curves
give the error of the forecast made at time ``t`` relative to each reach onset (the start of an
annotated transition window), per forecaster.
"""

from __future__ import annotations

import csv
import io
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from manicast.conventions import MODEL_RATE_HZ, TASK_ALIASES
from manicast.data.windows import HEADINGS, WindowConfig, WindowSet, make_window_set, reaching_person_mask
from manicast.forecast.metrics import (
    BASE_METRICS,
    METRIC_LABELS,
    METRICS,
    TRANSITION_PREFIX,
    BootstrapConfig,
    MetricValue,
    PairedDifference,
    displacement_errors,
    horizon_curve,
    paired_difference,
    per_window,
    summarize,
)
from manicast.forecast.protocol import Forecaster, WorldForecaster, needs_waist
from manicast.skeleton import WRIST_INDICES

logger = logging.getLogger(__name__)

#: Group holding every window.
ALL = "all"
#: Seconds before and after each reach onset covered by the event-aligned curves.
EVENT_SPAN_S: tuple[float, float] = (-1.0, 2.0)
#: Metrics of the event-aligned curves.
EVENT_METRICS: tuple[str, ...] = ("wrists_fde", "all_joints_ade")


@dataclass(frozen=True)
class EventOnset:
    """One reach onset of one person: the start of an annotated transition window.

    Attributes:
        episode: index into ``WindowSet.episode_names``.
        person: the person whose windows are aligned to it (in stirring: the reaching partner only).
        time_s: onset time in the episode, seconds.
    """

    episode: int
    person: str
    time_s: float


def transition_onsets(windows: WindowSet, episodes: Sequence[Any]) -> list[EventOnset]:
    """Reach onsets of the episodes the windows come from (one per annotated window and eligible person).

    Eligible persons are those whose windows can be transitions
    (:func:`~manicast.data.windows.reaching_person_mask`): the reaching partner in stirring, everyone
    elsewhere. Episodes whose whole length is one transition window (table setting) have no onset
    inside them and are skipped.

    Args:
        windows: the windows (their ``episode_names`` index the result).
        episodes: the :class:`~manicast.data.episode.Episode` objects they were cut from.
    """
    eligible = reaching_person_mask(windows, list(episodes))
    by_name = {ep.name: ep for ep in episodes}
    out: list[EventOnset] = []
    for e, name in enumerate(windows.episode_names):
        ep = by_name.get(name)
        if ep is None:
            continue
        in_ep = windows.episode == e
        if in_ep.any() and windows.is_transition[in_ep & eligible].all():
            continue
        persons = sorted({str(p) for p in windows.person[in_ep & eligible]})
        for w in ep.transitions:
            out += [EventOnset(e, p, float(w.start_s)) for p in persons]
    return out


def predict(forecaster: Forecaster, windows: WindowSet, batch_size: int = 4096) -> np.ndarray:
    """Forecasts of every window, in the windows' local frame.

    Args:
        forecaster: any :class:`~manicast.forecast.protocol.Forecaster`; an oracle with
            ``forecast_windows(windows)`` (FUT) is asked through that.
        windows: the windows to forecast.
        batch_size: windows per call.

    Returns:
        ``(N, T_fut, J, 3)`` float32 positions in metres.
    """
    if hasattr(forecaster, "forecast_windows"):
        return np.asarray(forecaster.forecast_windows(windows), dtype=np.float32)
    heading = getattr(forecaster, "heading", "none")
    same_frame = heading == windows.config.heading
    world = None if same_frame else WorldForecaster(forecaster, heading)
    takes_waist = needs_waist(forecaster)
    if takes_waist and windows.waist is None:
        raise ValueError(
            f"forecaster {forecaster.name!r} takes the waist's history, but these windows carry none "
            "(WindowSet.waist is None)"
        )
    out = np.empty(windows.future.shape, np.float32)
    for start in range(0, len(windows), batch_size):
        part = slice(start, start + batch_size)
        if world is None:
            if takes_waist:
                local = forecaster.forecast(windows.history[part], waist=windows.waist[part])  # type: ignore[call-arg,index]
            else:
                local = forecaster.forecast(windows.history[part])
        else:
            origin, rotation = windows.origin[part], windows.rotation[part]
            chunk = windows.subset(np.arange(len(windows))[part])
            hist_world = chunk.history_world()
            waist_world = chunk.waist_world() if takes_waist else None
            world_future = world.forecast(hist_world, origin, waist_world)
            local = np.einsum("btjk,bkl->btjl", world_future - origin[:, None, None, :], rotation)
        if local.shape != out[part].shape:
            raise ValueError(
                f"forecaster {forecaster.name!r} returned shape {local.shape}, expected {out[part].shape}"
            )
        out[part] = local
    return out


@dataclass
class EvaluationResult:
    """Metrics of several forecasters on one data set.

    Attributes:
        models: forecaster names, in column order.
        groups: group names (``"all"`` first, then tasks), in section order.
        metrics: group -> model -> metric name -> :class:`MetricValue` (mm).
        horizon: group -> model -> curve (``"all_joints"``, ``"wrists"``, ``"t_..."``) ->
            ``(mean_mm, se_mm)``, each ``(T_fut,)``.
        counts: group -> ``{"windows": n, "transition_windows": n_t}``.
        oracles: models that see the recorded future (FUT), never marked best.
        rate_hz: model rate of the windows (for the horizon axis).
        dataset: description of the data.
        values: model -> base metric -> ``(N,)`` per-window values over every window, metres
            (seed-averaged for a pooled model); what :meth:`paired` compares.
        episode: ``(N,)`` episode index of each window (the bootstrap's clusters).
        is_transition: ``(N,)`` transition flag of each window.
        group_masks: group -> ``(N,)`` bool windows of the group.
        members: model -> number of forecasters pooled into it (seeds; 1 when not pooled).
        member_means: group -> model -> metric -> mean (mm) of each pooled member, in input order.
        events: group -> model -> ``{"t_s": (M,), "n": (M,), <metric>: (M,) mm}``: event-aligned
            curves (see :func:`event_aligned_curves`); only groups with reach onsets.
        bootstrap: the bootstrap's settings.
        episode_names: names of the episodes ``episode`` indexes (the recordings).
    """

    models: list[str]
    groups: list[str]
    metrics: dict[str, dict[str, dict[str, MetricValue]]]
    horizon: dict[str, dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]]
    counts: dict[str, dict[str, int]]
    oracles: set[str] = field(default_factory=set)
    rate_hz: float = MODEL_RATE_HZ
    dataset: str = ""
    values: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    episode: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    is_transition: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    group_masks: dict[str, np.ndarray] = field(default_factory=dict)
    members: dict[str, int] = field(default_factory=dict)
    member_means: dict[str, dict[str, dict[str, list[float]]]] = field(default_factory=dict)
    events: dict[str, dict[str, dict[str, np.ndarray]]] = field(default_factory=dict)
    bootstrap: BootstrapConfig = field(default_factory=BootstrapConfig)
    episode_names: list[str] = field(default_factory=list)

    def paired(self, a: str, b: str, group: str, metric: str) -> PairedDifference:
        """Paired comparison ``a - b`` of one metric on one group's windows (negative: ``a`` better).

        Args:
            a: first model.
            b: reference model.
            group: ``"all"`` or a task.
            metric: any of :data:`~manicast.forecast.metrics.METRICS`; a ``t_`` metric compares the
                group's transition windows (every window of an all-transition group).

        Raises:
            KeyError: for an unknown model, group or metric.
        """
        for m in (a, b):
            if m not in self.values:
                raise KeyError(f"paired: model {m!r} is not in this evaluation (models: {self.models})")
        if group not in self.group_masks:
            raise KeyError(f"paired: group {group!r} is not in this evaluation (groups: {self.groups})")
        base = metric.removeprefix(TRANSITION_PREFIX)
        if base not in BASE_METRICS:
            raise KeyError(f"paired: unknown metric {metric!r} (metrics: {METRICS})")
        mask = self.group_masks[group].copy()
        if metric.startswith(TRANSITION_PREFIX):
            mask &= self.is_transition
        if not mask.any():
            raise KeyError(f"paired: group {group!r} has no windows for {metric!r}")
        return paired_difference(
            self.values[a][base][mask],
            self.values[b][base][mask],
            self.episode[mask],
            self.bootstrap,
            names=(a, b),
            metric=metric,
        )

    def by_recording(
        self, metrics: Sequence[str] = ("all_joints_fde", "wrists_fde"), group: str = ALL
    ) -> list[dict[str, Any]]:
        """One row per recording (episode) of ``group``: its windows and each model's mean per metric.

        Rows are in episode order; a model's value is the mean over the recording's windows in mm
        (no interval: a recording's windows overlap and share one person, so they are one cluster of
        the episode bootstrap; the pooled rows, :attr:`metrics`, carry the intervals).

        Raises:
            KeyError: for an unknown group or a metric that is not a base metric.
        """
        bad = [m for m in metrics if m not in BASE_METRICS]
        if bad:
            raise KeyError(f"by_recording: {bad[0]!r} is not one of {BASE_METRICS}")
        mask = self.group_masks[group]
        episodes = self.episode[mask]
        rows = []
        for e in np.unique(episodes):
            sel = episodes == e
            row: dict[str, Any] = {
                "recording": self.episode_names[int(e)] if int(e) < len(self.episode_names) else str(e),
                "windows": int(sel.sum()),
            }
            for model in self.models:
                row[model] = {
                    m: round(1000.0 * float(self.values[model][m][mask][sel].mean()), 3) for m in metrics
                }
            rows.append(row)
        return rows

    def metric_names(self, group: str) -> list[str]:
        """Metrics present for ``group``, in table order."""
        have = set(next(iter(self.metrics[group].values())))
        return [m for m in METRICS if m in have]

    def summary(self, group: str = ALL) -> dict[str, dict[str, float]]:
        """``{model: {metric: mean_mm}}`` of one group (what ``eval forecast --json`` prints)."""
        return {
            model: {m: round(v.mean_mm, 3) for m, v in self.metrics[group][model].items()}
            for model in self.models
        }

    def best(self, group: str, metric: str) -> str | None:
        """The non-oracle model with the lowest mean for a metric (``None`` if there is none)."""
        candidates = [m for m in self.models if m not in self.oracles]
        if not candidates:
            return None
        return min(candidates, key=lambda m: self.metrics[group][m][metric].mean_mm)

    def to_markdown(self, groups: Sequence[str] | None = None) -> str:
        """The paper's Table 1 layout: metrics as rows, models as columns, best per row in bold.

        Args:
            groups: the groups to show, in order (default all).
        """
        header = ["Data", "Metric (mm) ↓", *self.models]
        lines = [
            "| " + " | ".join(header) + " |",
            "|" + "|".join(["---"] * 2 + ["---:"] * len(self.models)) + "|",
        ]
        for group in self.groups if groups is None else groups:
            n = self.counts[group]
            label = f"{group} (n={n['windows']}, T n={n['transition_windows']}, {n.get('episodes', '?')} ep.)"
            for metric in self.metric_names(group):
                best = self.best(group, metric)
                cells = []
                for model in self.models:
                    v = self.metrics[group][model][metric]
                    mean = f"**{v.mean_mm:.1f}**" if model == best else f"{v.mean_mm:.1f}"
                    if v.ci95 is not None and np.isfinite(v.ci95[0]) and v.episodes >= 2:
                        cells.append(f"{mean} [{v.ci95[0]:.1f}, {v.ci95[1]:.1f}]")
                    else:
                        cells.append(f"{mean} (± {v.se_mm:.1f})")
                lines.append(f"| {label} | {METRIC_LABELS[metric]} | " + " | ".join(cells) + " |")
                label = ""
        with_ci = any(
            v.ci95 is not None
            for by_model in self.metrics.values()
            for vals in by_model.values()
            for v in vals.values()
        )
        if with_ci:
            note = (
                f"Episode-bootstrap {100 * self.bootstrap.level:.0f} % intervals in brackets "
                f"({self.bootstrap.resamples} resamples of whole episodes)"
            )
        else:
            note = "Standard errors in parentheses (windows taken as independent)"
        pooled = {m: k for m, k in self.members.items() if k > 1}
        if pooled:
            note += "; pooled over seeds: " + ", ".join(f"{m} ({k})" for m, k in pooled.items())
        note += "; best per row in bold" + (" (oracles excluded)." if self.oracles else ".")
        return "\n".join(lines) + "\n\n" + note + "\n"

    def to_csv(self) -> str:
        """Table 1 as CSV: one row per (group, metric), a mean and a standard-error column per model."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(
            [
                "group",
                "metric",
                "windows",
                *[f"{m}{suffix}" for m in self.models for suffix in ("_mm", "_se_mm")],
            ]
        )
        for group in self.groups:
            for metric in self.metric_names(group):
                values = [self.metrics[group][m][metric] for m in self.models]
                row: list[Any] = [group, metric, values[0].count]
                for v in values:
                    row += [f"{v.mean_mm:.3f}", f"{v.se_mm:.3f}"]
                writer.writerow(row)
        return buffer.getvalue()

    def to_dict(self) -> dict[str, Any]:
        """Everything, as plain data (means, standard errors, counts, horizon curves)."""
        return {
            "dataset": self.dataset,
            "models": self.models,
            "oracles": sorted(self.oracles),
            "counts": self.counts,
            "metrics": {
                g: {
                    m: {
                        k: {
                            "mean_mm": v.mean_mm,
                            "se_mm": v.se_mm,
                            "count": v.count,
                            "ci95_mm": None if v.ci95 is None else [v.ci95[0], v.ci95[1]],
                            "episodes": v.episodes,
                        }
                        for k, v in vals.items()
                    }
                    for m, vals in by_model.items()
                }
                for g, by_model in self.metrics.items()
            },
            "members": dict(self.members),
            "member_means_mm": self.member_means,
            "bootstrap": {"resamples": self.bootstrap.resamples, "level": self.bootstrap.level},
            "events": {
                g: {m: {k: _json_list(v) for k, v in c.items()} for m, c in by_model.items()}
                for g, by_model in self.events.items()
            },
            "horizon_s": [(k + 1) / self.rate_hz for k in range(self._horizon_len())],
            "horizon_mm": {
                g: {
                    m: {c: {"mean": mean.tolist(), "se": se.tolist()} for c, (mean, se) in curves.items()}
                    for m, curves in by_model.items()
                }
                for g, by_model in self.horizon.items()
            },
        }

    def _horizon_len(self) -> int:
        first = next(iter(self.horizon[self.groups[0]].values()))
        return int(next(iter(first.values()))[0].shape[0])

    def plot_horizon(self, path: str | Path, group: str = ALL) -> Path:
        """Per-horizon error curves (PNG): all joints and wrists, all and transition windows."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        curves = [c for c in ("all_joints", "wrists", "t_all_joints", "t_wrists") if c in self._curves(group)]
        cols = 2
        rows = (len(curves) + 1) // 2
        fig, axes = plt.subplots(rows, cols, figsize=(5.5 * cols, 3.6 * rows), squeeze=False, sharex=True)
        t = np.arange(1, self._horizon_len() + 1) / self.rate_hz
        titles = {
            "all_joints": "All joints",
            "wrists": "Wrists",
            "t_all_joints": "All joints, transition windows",
            "t_wrists": "Wrists, transition windows",
        }
        for ax, curve in zip(axes.flat, curves, strict=False):
            for model in self.models:
                mean, se = self.horizon[group][model][curve]
                (line,) = ax.plot(t, mean, label=model, linestyle="--" if model in self.oracles else "-")
                ax.fill_between(t, mean - se, mean + se, color=line.get_color(), alpha=0.2, linewidth=0)
            ax.set_title(titles[curve])
            ax.set_xlabel("forecast horizon (s)")
            ax.set_ylabel("displacement error (mm)")
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(curves) :]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=8)
        fig.suptitle(f"Error by horizon ({group}; {self.dataset})", fontsize=10)
        fig.tight_layout()
        path = Path(path)
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return path

    def _curves(self, group: str) -> set[str]:
        return set(next(iter(self.horizon[group].values())))


def _json_list(values: np.ndarray) -> list[Any]:
    """Numbers as a JSON-ready list; NaN (an empty bin) becomes None."""
    return [None if isinstance(v, float) and not np.isfinite(v) else v for v in np.asarray(values).tolist()]


def _unique(names: Sequence[str]) -> list[str]:
    out: list[str] = []
    for name in names:
        candidate, k = name, 2
        while candidate in out:
            candidate, k = f"{name}-{k}", k + 1
        out.append(candidate)
    return out


def event_aligned_curves(
    values: dict[str, np.ndarray],
    windows: WindowSet,
    onsets: Sequence[EventOnset],
    mask: np.ndarray | None = None,
    span_s: tuple[float, float] = EVENT_SPAN_S,
) -> dict[str, np.ndarray]:
    """Error of the forecast made at each time relative to the reach onsets, averaged over onsets.

    A window's time is its last observed frame (``WindowSet.time_s``: when the forecast is made);
    every window of an onset's episode and person within ``span_s`` of the onset counts, at its
    offset rounded to the model frame.

    Args:
        values: metric name -> ``(N,)`` per-window values in metres (e.g. ``"wrists_fde"``).
        windows: the windows.
        onsets: the reach onsets (:func:`transition_onsets`).
        mask: ``(N,)`` windows to use (default all).
        span_s: seconds before (negative) and after the onset.

    Returns:
        ``{"t_s": (M,), "n": (M,), metric: (M,) mm}``; a bin no window fell in holds NaN.
    """
    rate = windows.config.model_rate_hz
    lo, hi = int(np.floor(span_s[0] * rate)), int(np.ceil(span_s[1] * rate))
    bins = np.arange(lo, hi + 1)
    sums = {k: np.zeros(bins.size) for k in values}
    counts = np.zeros(bins.size)
    use = np.ones(len(windows), bool) if mask is None else np.asarray(mask, bool)
    for onset in onsets:
        sel = np.flatnonzero(use & (windows.episode == onset.episode) & (windows.person == onset.person))
        if sel.size == 0:
            continue
        offset = np.rint((windows.time_s[sel] - onset.time_s) * rate).astype(np.int64)
        keep = (offset >= lo) & (offset <= hi)
        idx = offset[keep] - lo
        np.add.at(counts, idx, 1.0)
        for k, v in values.items():
            np.add.at(sums[k], idx, v[sel[keep]])
    out: dict[str, np.ndarray] = {"t_s": bins / rate, "n": counts.astype(np.int64)}
    with np.errstate(invalid="ignore", divide="ignore"):
        for k in values:
            out[k] = np.where(counts > 0, sums[k] / np.maximum(counts, 1.0) * 1000.0, np.nan)
    return out


def evaluate(
    forecasters: Sequence[Forecaster],
    windows: WindowSet,
    *,
    by_task: bool = True,
    dataset: str = "",
    batch_size: int = 4096,
    progress: bool = False,
    pool: bool = False,
    bootstrap: BootstrapConfig | None = None,
    onsets: Sequence[EventOnset] | None = None,
    groups: Mapping[str, np.ndarray] | None = None,
) -> EvaluationResult:
    """Table-1 metrics, intervals, horizon curves and event-aligned curves of forecasters on windows.

    Args:
        forecasters: the forecasters; WORST (``pose_forecast = False``) has no pose errors and is
            refused, as the paper leaves it out of its forecasting tables.
        windows: the windows (``N >= 1``).
        by_task: add one group per task when the windows come from two tasks or more.
        dataset: description of the data, kept in the result.
        batch_size: windows per forecaster call.
        progress: show a progress bar over the forecasters.
        pool: forecasters sharing a name are one model whose per-window, per-frame, per-joint errors
            are averaged over them (seeds of one recipe); otherwise repeated names get ``-2``, ``-3``.
        bootstrap: episode-bootstrap settings (default :class:`BootstrapConfig`; ``resamples=0``:
            standard errors only).
        onsets: reach onsets for the event-aligned curves (:func:`transition_onsets`); none: no curves.
        groups: further groups, name -> ``(N,)`` bool windows (e.g. the motion regimes,
            :func:`regime_groups`), scored like the tasks after them; empty ones are left out.

    Raises:
        ValueError: if there are no windows or no forecasters, a forecaster is not a pose forecast,
            or a group mask has the wrong shape or a name already used.
    """
    _check_inputs(forecasters, windows, dataset)
    bootstrap = bootstrap or BootstrapConfig()
    names, members_of = _members(forecasters, pool)
    tasks = sorted({str(t) for t in windows.task if str(t)})
    extra = dict(groups or {})
    groups = {ALL: np.ones(len(windows), bool)}
    if by_task and len(tasks) > 1:
        groups.update({t: windows.task == t for t in tasks})
    for gname, gmask in extra.items():
        gmask = np.asarray(gmask, bool)
        if gmask.shape != (len(windows),) or gname in groups:
            raise ValueError(
                f"groups: {gname!r} needs a new name and shape ({len(windows)},), got {gmask.shape}"
            )
        if gmask.any():
            groups[gname] = gmask
    result = _empty_result(names, members_of, groups, windows, dataset, bootstrap)
    for name in tqdm(names, desc="forecasters", disable=not progress):
        member_errors = [
            displacement_errors(predict(f, windows, batch_size), windows.future) for f in members_of[name]
        ]
        errors = member_errors[0] if len(member_errors) == 1 else np.mean(member_errors, axis=0)
        result.values[name] = {m: per_window(errors, m) for m in BASE_METRICS}
        for group, mask in groups.items():
            _score_group(result, name, group, mask, errors, member_errors, windows, onsets)
        logger.info("%s: %s", name, {k: round(v.mean_mm, 1) for k, v in result.metrics[ALL][name].items()})
    return result


def _check_inputs(forecasters: Sequence[Forecaster], windows: WindowSet, dataset: str) -> None:
    """Refuse no windows, no forecasters, and occupancy forecasters (no pose errors)."""
    if len(windows) == 0:
        raise ValueError(f"no windows to evaluate in {dataset or 'the given data'}")
    if not forecasters:
        raise ValueError("evaluate needs at least one forecaster")
    for f in forecasters:
        if getattr(f, "pose_forecast", True) is False:
            raise ValueError(
                f"forecaster {f.name!r} is an occupancy, not a pose forecast: it has no ADE/FDE "
                "(the paper leaves WORST out of its forecasting tables)"
            )


def _members(forecasters: Sequence[Forecaster], pool: bool) -> tuple[list[str], dict[str, list[Forecaster]]]:
    """Model names in order, and the forecasters of each (several when pooling seeds of one name)."""
    if pool:
        raw = [f.name for f in forecasters]
        names = list(dict.fromkeys(raw))
        return names, {n: [f for f, r in zip(forecasters, raw, strict=True) if r == n] for n in names}
    names = _unique([f.name for f in forecasters])
    return names, {n: [f] for n, f in zip(names, forecasters, strict=True)}


def _empty_result(
    names: list[str],
    members_of: dict[str, list[Forecaster]],
    groups: dict[str, np.ndarray],
    windows: WindowSet,
    dataset: str,
    bootstrap: BootstrapConfig,
) -> EvaluationResult:
    """The result before any forecaster is scored: names, groups and their window counts."""
    return EvaluationResult(
        models=names,
        groups=list(groups),
        metrics={g: {} for g in groups},
        horizon={g: {} for g in groups},
        counts={
            g: {
                "windows": int(mask.sum()),
                "transition_windows": int(windows.is_transition[mask].sum()),
                "episodes": int(np.unique(windows.episode[mask]).size),
            }
            for g, mask in groups.items()
        },
        oracles={n for n in names if any(hasattr(f, "forecast_windows") for f in members_of[n])},
        rate_hz=windows.config.model_rate_hz,
        dataset=dataset,
        episode=np.asarray(windows.episode),
        is_transition=np.asarray(windows.is_transition, bool),
        group_masks=groups,
        members={n: len(members_of[n]) for n in names},
        member_means={g: {} for g in groups},
        bootstrap=bootstrap,
        episode_names=list(windows.episode_names),
    )


def _score_group(
    result: EvaluationResult,
    name: str,
    group: str,
    mask: np.ndarray,
    errors: np.ndarray,
    member_errors: list[np.ndarray],
    windows: WindowSet,
    onsets: Sequence[EventOnset] | None,
) -> None:
    """One model's metrics, member means, horizon curves and event curves on one group's windows."""
    bootstrap = result.bootstrap
    e, tr = errors[mask], windows.is_transition[mask]
    use_t = bool(tr.any() and not tr.all())
    clusters = windows.episode[mask] if bootstrap.resamples else None
    result.metrics[group][name] = summarize(e, tr if use_t else None, clusters, bootstrap)
    if len(member_errors) > 1:
        per_member = [summarize(me[mask], tr if use_t else None) for me in member_errors]
        result.member_means[group][name] = {
            k: [mv[k].mean_mm for mv in per_member] for k in result.metrics[group][name]
        }
    curves = {"all_joints": horizon_curve(e), "wrists": horizon_curve(e, WRIST_INDICES)}
    if use_t:
        curves[TRANSITION_PREFIX + "all_joints"] = horizon_curve(e[tr])
        curves[TRANSITION_PREFIX + "wrists"] = horizon_curve(e[tr], WRIST_INDICES)
    result.horizon[group][name] = curves
    if onsets and use_t:
        values = {m: result.values[name][m] for m in EVENT_METRICS}
        curve = event_aligned_curves(values, windows, onsets, mask)
        if curve["n"].sum() > 0:
            result.events.setdefault(group, {})[name] = curve


def resolve_tasks(tasks: Sequence[str] | None) -> list[str] | None:
    """Task directory names from command-line names (``stirring`` -> ``reactive_stirring``)."""
    if tasks is None:
        return None
    return [TASK_ALIASES.get(t.strip().lower().replace("-", "_"), t.strip()) for t in tasks if t.strip()]


#: Prefix of the regime groups (:func:`regime_groups`).
REGIME_PREFIX = "regime:"


def regime_groups(windows: WindowSet, episodes: Sequence[Any]) -> dict[str, np.ndarray]:
    """``{"regime:locomotion": mask, "regime:in_place": mask}`` by the waist speed over each window.

    See :mod:`manicast.data.regimes` for the speed and its threshold.
    """
    from manicast.data.regimes import regime_masks, window_waist_speed

    masks = regime_masks(window_waist_speed(windows, episodes))
    return {REGIME_PREFIX + k: v for k, v in masks.items()}


@dataclass(frozen=True)
class EvalData:
    """Evaluation windows with the episodes they come from and their reach onsets."""

    windows: WindowSet
    onsets: list[EventOnset]
    episodes: list[Any]


def load_windows(
    path: str | Path,
    *,
    heading: str = "none",
    split: str = "test",
    tasks: Sequence[str] | None = None,
    stride: int = 1,
) -> WindowSet:
    """Evaluation windows of a data directory (see :func:`load_eval_set`, which also gives the onsets)."""
    return load_eval_set(path, heading=heading, split=split, tasks=tasks, stride=stride)[0]


def load_eval_set(
    path: str | Path | Sequence[str | Path],
    *,
    heading: str = "none",
    split: str = "test",
    tasks: Sequence[str] | None = None,
    stride: int = 1,
    read_options: Mapping[str, Any] | None = None,
) -> tuple[WindowSet, list[EventOnset]]:
    """Evaluation windows of a data directory and the reach onsets in them.

    A CoMaD-format directory (episodes that carry ``metadata["split"]``) gives the windows of the
    ``split`` episodes (``"test"`` by default, ``"all"`` for every split); a motion corpus without
    splits (CMU ASF/AMC, AMASS, BVH) gives all its windows.

    Args:
        path: the directory (any format :func:`manicast.data.io.read_episodes` reads), or several
            (:func:`manicast.data.sources.read_sources`).
        heading: ``"none"`` or ``"canonical"``; forecasters trained in the other convention are still
            evaluated correctly (see :func:`predict`).
        split: ``"train"``, ``"val"``, ``"test"`` or ``"all"``.
        tasks: tasks to keep (CoMaD names or :data:`manicast.conventions.TASK_ALIASES`); default all.
        stride: model frames between window starts.
        read_options: keyword options of the reader (``joint_map``, ``length_unit``, ...).

    Returns:
        The windows and their reach onsets (:func:`transition_onsets`).

    Raises:
        ValueError / DataError: for an unknown split or heading, a task that is not in the data, or no
            windows left.
    """
    data = load_eval_data(
        path, heading=heading, split=split, tasks=tasks, stride=stride, read_options=read_options
    )
    return data.windows, data.onsets


def load_eval_data(
    path: str | Path | Sequence[str | Path],
    *,
    heading: str = "none",
    split: str = "test",
    tasks: Sequence[str] | None = None,
    stride: int = 1,
    read_options: Mapping[str, Any] | None = None,
) -> EvalData:
    """:func:`load_eval_set` with the episodes the windows come from (for regimes and recordings)."""
    from manicast.data.sources import read_sources

    if split not in ("train", "val", "test", "all"):
        raise ValueError(f"split must be train, val, test or all (got {split!r})")
    if heading not in HEADINGS:
        raise ValueError(f"heading must be one of {HEADINGS} (got {heading!r})")
    paths = [path] if isinstance(path, str | Path) else list(path)
    where = ", ".join(str(p) for p in paths)
    episodes = read_sources(paths, **dict(read_options or {}))
    has_splits = any(ep.metadata.get("split") is not None for ep in episodes)
    if has_splits and split != "all":
        episodes = [ep for ep in episodes if ep.metadata.get("split") in (split, None)]
    wanted = resolve_tasks(tasks)
    if wanted is not None:
        present = sorted({ep.task or "" for ep in episodes})
        missing = [t for t in wanted if t not in present]
        if missing:
            raise ValueError(f"{where}: tasks: {missing[0]!r} is not in the data (tasks present: {present})")
        episodes = [ep for ep in episodes if ep.task in wanted]
    if not episodes:
        raise ValueError(f"{where}: split: no episodes in split {split!r}")
    windows = make_window_set(episodes, WindowConfig(heading=heading, stride=stride))
    # The same transition windows as training: in stirring, the reaching partner's only.
    windows.is_transition &= reaching_person_mask(windows, episodes)
    if len(windows) == 0:
        raise ValueError(
            f"{where}: no complete {WindowConfig().length}-frame window in the selected episodes"
        )
    logger.info(
        "%s: %d windows (%d transition) from %d episodes%s",
        where,
        len(windows),
        windows.num_transition,
        len(episodes),
        f", split {split}" if has_splits else "",
    )
    return EvalData(windows, transition_onsets(windows, episodes), episodes)


def write_report(result: EvaluationResult, out_dir: str | Path) -> dict[str, Path]:
    """Write ``table.md``, ``table.csv``, ``results.json``, ``horizon.png`` and ``window_values.npz``.

    ``window_values.npz`` holds each model's per-window values (metres; ``<model>/<metric>``), the
    windows' episode index, transition flags and group masks (``group/<name>``): enough to recompute
    every interval and paired test.
    """
    import json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "markdown": out / "table.md",
        "csv": out / "table.csv",
        "json": out / "results.json",
        "plot": out / "horizon.png",
    }
    title = f"# Forecasting metrics (mm)\n\nData: {result.dataset}\n\n"
    paths["markdown"].write_text(title + result.to_markdown(), encoding="utf-8")
    paths["csv"].write_text(result.to_csv(), encoding="utf-8")
    paths["json"].write_text(json.dumps(result.to_dict(), indent=1), encoding="utf-8")
    result.plot_horizon(paths["plot"])
    paths["values"] = out / "window_values.npz"
    arrays = {f"{m}/{k}": v.astype(np.float32) for m, by in result.values.items() for k, v in by.items()}
    masks = {f"group/{g}": m for g, m in result.group_masks.items()}
    np.savez_compressed(
        paths["values"],
        episode=result.episode,
        is_transition=result.is_transition,
        **masks,  # type: ignore[arg-type]  # numpy's stub matches **kwds to allow_pickle
        **arrays,  # type: ignore[arg-type]  # (as above)
    )
    return paths
