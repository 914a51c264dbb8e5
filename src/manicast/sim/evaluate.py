"""Planning evaluation: every forecaster in closed loop on the test episodes, and the Table 2 metrics.

:func:`run_planning` runs one closed loop per (episode, forecaster) pair, in parallel processes when
asked, and saves each :class:`~manicast.sim.recording.Recording`. :func:`planning_table` turns the
recordings of one task into a :class:`PlanningTable` (metrics as rows, forecasters as columns, each
cell a mean with its standard error over events, or a rate), with the definitions of
:mod:`manicast.tasks.metrics`:

* **stirring**: stop time, restart time and FDR from the task's *mode* (the MPC step at which eq.
  (8) switched to rest), the same stop and restart times from the arm's *motion* (the end effector
  leaving / regaining the stirring circle, reference: the CUR run of the same episode), the released
  evaluation's *offline* stop and restart times (forecast right wrist x >= 0.4 m), and the share of
  time spent at rest (a sanity row: WORST should keep the arm retracted);
* **handover**: goal detection gain over CUR, correct goal rate, end-effector path length and time
  to goal, and the release's offline goal detection gain;
* **table setting**: minimum human-robot distance, time and number of contacts below 5 cm,
  completion time and share of goals reached.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from manicast.conventions import canonical_task
from manicast.data.episode import Episode
from manicast.sim.forecasts import is_occupancy, resolve_forecaster
from manicast.sim.recording import Recording
from manicast.sim.rollout import ClosedLoopConfig, run_episode
from manicast.skeleton import WRIST_INDICES
from manicast.tasks.metrics.common import Rate, Summary, summarize
from manicast.tasks.metrics.handover import HandoverEvent, detection_time, handover_metrics, path_until_goal
from manicast.tasks.metrics.offline import offline_goal_detection, offline_stirring
from manicast.tasks.metrics.stirring import motion_rest_signal, reference_events, stirring_metrics
from manicast.tasks.metrics.table_setting import contact_stats, table_setting_metrics
from manicast.tasks.setup import Scenes, make_task
from manicast.tasks.stirring import pot_distance

logger = logging.getLogger(__name__)

#: Offline (released) evaluation: every 5th 120 Hz frame, as its scripts step.
OFFLINE_STRIDE: int = 5
#: What a closed-loop run covers (see :attr:`PlanEvalConfig.segments`).
SEGMENT_MODES: tuple[str, ...] = ("episode", "events")


@dataclass(frozen=True)
class PlanEvalConfig:
    """How the planning evaluation runs and measures.

    Attributes:
        closed_loop: the simulation settings of every run.
        scenes: the tasks' scene parameters.
        horizon_s: forecast horizon, seconds (cap of the stirring gains, FDR window).
        fdr_tolerance_s: slack of the FDR window, seconds.
        off_circle_m: distance from the stirring circle at which the arm counts as having left it.
        offline_threshold_x: the release's "near the pot" x threshold, metres.
        jobs: parallel processes (1: run in this process).
        segments: ``"episode"`` (simulate whole episodes) or ``"events"`` (only around each
            interaction, found in the data: reaches into the pot, handovers; table setting keeps
            its first ``table_window_s``), which is much cheaper; every forecaster runs on the same
            segments, and the metrics pool over them.
        pre_s: simulated time before an interaction in ``"events"`` mode, seconds.
        post_s: simulated time after it, seconds.
        table_window_s: table-setting time simulated per episode in ``"events"`` mode, seconds.
    """

    closed_loop: ClosedLoopConfig = field(default_factory=ClosedLoopConfig)
    scenes: Scenes = field(default_factory=Scenes)
    horizon_s: float = 1.0
    fdr_tolerance_s: float = 0.1
    off_circle_m: float = 0.06
    offline_threshold_x: float = 0.4
    jobs: int = 1
    segments: str = "episode"
    pre_s: float = 2.5
    post_s: float = 2.5
    table_window_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("horizon_s", "off_circle_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PlanEvalConfig.{name} must be > 0 (got {getattr(self, name)!r})")
        if self.fdr_tolerance_s < 0:
            raise ValueError(f"PlanEvalConfig.fdr_tolerance_s must be >= 0 (got {self.fdr_tolerance_s!r})")
        if self.jobs < 1:
            raise ValueError(f"PlanEvalConfig.jobs must be >= 1 (got {self.jobs!r})")
        if self.segments not in SEGMENT_MODES:
            raise ValueError(
                f"PlanEvalConfig.segments must be one of {SEGMENT_MODES} (got {self.segments!r})"
            )
        for name in ("pre_s", "post_s", "table_window_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PlanEvalConfig.{name} must be > 0 (got {getattr(self, name)!r})")


# ------------------------------------------------------------------------------------------ runs
def _merge(spans: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def segments_for(task: str, episode: Episode, config: PlanEvalConfig) -> list[tuple[float, float | None]]:
    """The time spans of an episode the closed loop simulates (see :attr:`PlanEvalConfig.segments`)."""
    if config.segments == "episode":
        return [(config.closed_loop.start_s, config.closed_loop.end_s)]
    duration = episode.duration_s - 1.0 / episode.rate_hz
    name = canonical_task(task)
    if name == "table_setting":
        return [(0.0, min(duration, config.table_window_s))]
    task_obj, roles = make_task(name, episode, config.scenes)
    if name == "reactive_stirring":
        from manicast.sim.playback import Playback

        scene = config.scenes.stirring
        pb = Playback(episode, roles.partner)
        near = (pot_distance(pb.joints[:, list(WRIST_INDICES)], scene.pot_center) <= scene.epsilon).any(
            axis=1
        )
        events = reference_events(pb.frame_times(), near)
        spans = [(e.stop_s, duration if e.restart_s is None else e.restart_s) for e in events]
    else:
        spans = [(e.start_s, e.exchange_s + config.scenes.handover.finish_timeout_s) for e in task_obj.events]
    spans = [(max(0.0, a - config.pre_s), min(duration, b + config.post_s)) for a, b in spans]
    return _merge(spans) or [(0.0, None)]


def _run_one(
    episode: Episode,
    task: str,
    segment: tuple[float, float | None],
    name: str,
    spec: Any,
    config: PlanEvalConfig,
    out: Path | None,
) -> Recording:
    closed_loop = replace(config.closed_loop, start_s=segment[0], end_s=segment[1])
    task_obj, roles = make_task(task, episode, config.scenes, segment[0], segment[1])
    forecaster = resolve_forecaster(spec)
    rec = run_episode(episode, roles.partner, task_obj, forecaster, closed_loop)
    rec.meta["forecaster"] = name
    rec.meta["occupancy"] = bool(is_occupancy(forecaster))
    rec.meta["replaced"] = roles.replaced
    rec.meta["segment"] = list(segment)
    if out is not None:
        rec.save(out / canonical_task(task) / episode.name / f"{segment[0]:07.2f}s_{name}.npz")
    return rec


def _worker(args: tuple) -> Recording:
    import torch

    torch.set_num_threads(1)
    return _run_one(*args)


def run_planning(
    episodes: Sequence[Episode],
    task: str,
    forecasters: dict[str, Any],
    config: PlanEvalConfig | None = None,
    out: str | Path | None = None,
    progress: bool = False,
) -> dict[str, list[Recording]]:
    """Closed-loop runs of every forecaster on every episode of one task.

    Args:
        episodes: the test episodes (two persons each).
        task: ``stirring``, ``handover`` or ``table_setting``.
        forecasters: table name -> forecaster, name (``cur``, ``fut``, ...) or checkpoint path
            (names and paths can be sent to worker processes; objects only with ``jobs=1``).
        config: settings.
        out: directory for the recordings (``out/<task>/<episode>/<name>.npz``); None keeps them
            in memory only.
        progress: show a progress bar over the runs.

    Returns:
        forecaster name -> recordings in (episode, segment) order, the same for every forecaster.
    """
    config = config or PlanEvalConfig()
    out_path = None if out is None else Path(out)
    jobs = [
        (ep, task, seg, name, spec, config, out_path)
        for ep in episodes
        for seg in segments_for(task, ep, config)
        for name, spec in forecasters.items()
    ]
    results: list[Recording] = []
    bar = tqdm(total=len(jobs), desc=f"closed loop {task}", unit="run", disable=not progress)
    if config.jobs > 1 and len(jobs) > 1:
        workers = min(config.jobs, len(jobs), os.cpu_count() or 1)
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            for rec in pool.map(_worker, jobs):
                results.append(rec)
                bar.update()
    else:
        for job in jobs:
            results.append(_run_one(*job))
            bar.update()
    bar.close()
    by_model: dict[str, list[Recording]] = {name: [] for name in forecasters}
    for rec in results:
        by_model[rec.meta["forecaster"]].append(rec)
    return by_model


# ------------------------------------------------------------------------------------------ tables
Cell = Summary | Rate | None


@dataclass
class MetricRow:
    """One row of a planning table.

    Attributes:
        key: machine name (``stop_time_ms`` ...).
        label: the row's label in the table.
        cells: forecaster name -> its value (None: not applicable).
        better: ``"higher"``, ``"lower"`` or None (which cell to mark as best).
    """

    key: str
    label: str
    cells: dict[str, Cell]
    better: str | None = None


@dataclass
class PlanningTable:
    """Planning metrics of one task (the layout of the paper's Table 2).

    Attributes:
        task: the task's data name.
        models: the forecasters, in column order.
        rows: the metric rows.
        notes: sentences printed under the table (definitions, counts).
    """

    task: str
    models: list[str]
    rows: list[MetricRow]
    notes: list[str] = field(default_factory=list)

    def row(self, key: str) -> MetricRow:
        """The row with ``key``."""
        for r in self.rows:
            if r.key == key:
                return r
        raise KeyError(f"no row {key!r} in the {self.task} table (rows: {[r.key for r in self.rows]})")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: ``{task, models, rows: {key: {model: cell dict}}, notes}``."""
        rows = {
            r.key: {m: (None if c is None else c.as_dict()) for m, c in r.cells.items()} for r in self.rows
        }
        return {"task": self.task, "models": self.models, "rows": rows, "notes": self.notes}


def _stir_reference_rest(rec: Recording, config: PlanEvalConfig) -> np.ndarray:
    """CUR's mode decision at every MPC step: a current wrist within epsilon of the pot."""
    scene = config.scenes.stirring
    wrists = rec.human[:, list(WRIST_INDICES)]
    return (pot_distance(wrists, scene.pot_center) <= scene.epsilon).any(axis=1)


def stirring_table(recordings: dict[str, list[Recording]], config: PlanEvalConfig) -> PlanningTable:
    """The stirring rows (see the module docstring); ``cur`` must be among the models for motion."""
    scene = config.scenes.stirring
    models = list(recordings)
    rows = {
        k: {}
        for k in (
            "stop",
            "restart",
            "fdr",
            "stop_motion",
            "restart_motion",
            "stop_offline",
            "restart_offline",
            "rest_share",
            "off_circle_share",
        )
    }
    cur = recordings.get("cur")
    n_events = None
    for model, recs in recordings.items():
        mode_runs, motion_runs, offline_runs = [], [], []
        for i, rec in enumerate(recs):
            rest = rec.mode_mask("rest")
            events = reference_events(rec.times, _stir_reference_rest(rec, config))
            mode_runs.append((rec.times, rest, events))
            motion = motion_rest_signal(
                rec.ee, np.asarray(scene.stir_center), scene.stir_radius, config.off_circle_m
            )
            if cur is not None:
                ref_motion = motion_rest_signal(
                    cur[i].ee, np.asarray(scene.stir_center), scene.stir_radius, config.off_circle_m
                )
                motion_runs.append((rec.times, motion, reference_events(cur[i].times, ref_motion)))
            s = slice(None, None, OFFLINE_STRIDE)
            offline_runs.append(
                (rec.frame_times[s], rec.frame_current_x_max[s], rec.frame_forecast_wrists[s, 1, 0])
            )
        m = stirring_metrics(mode_runs, config.horizon_s, config.fdr_tolerance_s)
        n_events = sum(len(r[2]) for r in mode_runs)
        rows["stop"][model] = m.stop_time
        rows["restart"][model] = m.restart_time
        rows["fdr"][model] = m.false_detections
        if motion_runs:
            mm = stirring_metrics(motion_runs, config.horizon_s, config.fdr_tolerance_s)
            rows["stop_motion"][model] = mm.stop_time
            rows["restart_motion"][model] = mm.restart_time
        else:
            rows["stop_motion"][model] = rows["restart_motion"][model] = None
        occupancy = any(r.meta.get("occupancy") for r in recs)
        if occupancy:
            rows["stop_offline"][model] = rows["restart_offline"][model] = None
        else:
            off = offline_stirring(offline_runs, config.offline_threshold_x, config.horizon_s)
            rows["stop_offline"][model] = off.stop_time
            rows["restart_offline"][model] = off.restart_time
        rows["rest_share"][model] = summarize([100.0 * float(r.mode_mask("rest").mean()) for r in recs], "%")
        rows["off_circle_share"][model] = summarize(
            [
                100.0
                * float(
                    motion_rest_signal(
                        r.ee, np.asarray(scene.stir_center), scene.stir_radius, config.off_circle_m
                    ).mean()
                )
                for r in recs
            ],
            "%",
        )
    table_rows = [
        MetricRow("stop_time_ms", "Stop time (ms)", rows["stop"], "higher"),
        MetricRow("restart_time_ms", "Restart time (ms)", rows["restart"], "higher"),
        MetricRow("fdr", "FDR", rows["fdr"], "lower"),
        MetricRow("stop_time_motion_ms", "Stop time, arm motion (ms)", rows["stop_motion"], "higher"),
        MetricRow(
            "restart_time_motion_ms", "Restart time, arm motion (ms)", rows["restart_motion"], "higher"
        ),
        MetricRow(
            "stop_time_offline_ms", "Stop time, offline x >= 0.4 m (ms)", rows["stop_offline"], "higher"
        ),
        MetricRow(
            "restart_time_offline_ms",
            "Restart time, offline x >= 0.4 m (ms)",
            rows["restart_offline"],
            "higher",
        ),
        MetricRow("rest_share_pct", "Time in rest mode (%)", rows["rest_share"], None),
        MetricRow("off_circle_share_pct", "Time off the stirring circle (%)", rows["off_circle_share"], None),
    ]
    episodes = len(next(iter(recordings.values()))) if recordings else 0
    notes = [f"{n_events} reaches into the pot (reference: CUR's switches to rest) in {episodes} episode(s)."]
    return PlanningTable("reactive_stirring", models, table_rows, notes)


def recorded_handovers(rec: Recording) -> list[HandoverEvent]:
    """The handovers of a recording's task that lie inside its simulated span."""
    events = rec.meta.get("task_description", {}).get("events", [])
    return [
        HandoverEvent(e["start_s"], e["exchange_s"], tuple(e["location"]), int(e["wrist"]))
        for e in events
        if rec.times[0] <= e["start_s"] and e["exchange_s"] <= rec.times[-1]
    ]


def handover_table(recordings: dict[str, list[Recording]], config: PlanEvalConfig) -> PlanningTable:
    """The handover rows (see the module docstring)."""
    scene = config.scenes.handover
    models = list(recordings)
    rows: dict[str, dict[str, Cell]] = {k: {} for k in ("gain", "correct", "path", "time", "offline")}
    n_events = 0
    for model, recs in recordings.items():
        detections, references, paths, offline = [], [], [], []
        for rec in recs:
            occupancy = bool(rec.meta.get("occupancy"))
            for ev in recorded_handovers(rec):
                ref = detection_time(
                    rec.frame_times, rec.frame_wrists[:, ev.wrist], ev, scene.detection_tolerance
                )
                det = (
                    None
                    if occupancy
                    else detection_time(
                        rec.frame_times, rec.frame_forecast_wrists[:, ev.wrist], ev, scene.detection_tolerance
                    )
                )
                detections.append(det)
                references.append(ref)
                target = scene.grasp_position(np.asarray(ev.location))
                paths.append(path_until_goal(rec.times, rec.ee, target, ev.start_s, scene.arrival_tolerance))
                idx = np.flatnonzero((rec.frame_times >= ev.start_s) & (rec.frame_times <= ev.exchange_s))
                if occupancy or idx.size == 0:
                    offline.append(None)
                else:
                    offline.append(
                        offline_goal_detection(
                            rec.frame_wrists[idx, ev.wrist],
                            rec.frame_forecast_wrists[idx, ev.wrist],
                            1.0 / float(np.median(np.diff(rec.frame_times))),
                            scene.detection_tolerance,
                        )
                    )
        n_events = len(detections)
        m = handover_metrics(detections, references, paths)
        occupancy_model = any(r.meta.get("occupancy") for r in recs)
        rows["gain"][model] = None if occupancy_model else m.detection_gain
        rows["correct"][model] = m.correct_goal
        rows["path"][model] = m.path_length
        rows["time"][model] = m.time_to_goal
        rows["offline"][model] = None if occupancy_model else summarize(offline, "ms")
    table_rows = [
        MetricRow("goal_detection_ms", "Goal detection (ms)", rows["gain"], "higher"),
        MetricRow("correct_goal_rate", "Correct goal rate", rows["correct"], "higher"),
        MetricRow("path_length_mm", "Path length (mm)", rows["path"], "lower"),
        MetricRow("time_to_goal_s", "Time to goal (s)", rows["time"], "lower"),
        MetricRow("goal_detection_offline_ms", "Goal detection, offline (ms)", rows["offline"], "higher"),
    ]
    notes = [
        f"{n_events} handovers; goal = forecast final wrist within "
        f"{scene.detection_tolerance * 100:.0f} cm of "
        "the true location until the exchange; path and time until the end effector is within "
        f"{scene.arrival_tolerance * 100:.0f} cm of the grasp position, among detected events."
    ]
    return PlanningTable("handover", models, table_rows, notes)


def table_setting_table(recordings: dict[str, list[Recording]], config: PlanEvalConfig) -> PlanningTable:
    """The table-setting rows (see the module docstring)."""
    scene = config.scenes.table_setting
    models = list(recordings)
    rows: dict[str, dict[str, Cell]] = {k: {} for k in ("min", "below", "contacts", "done", "goals")}
    for model, recs in recordings.items():
        stats, completion, reached = [], [], []
        for rec in recs:
            stats.append(contact_stats(rec.times, rec.distance, scene.contact_threshold))
            total = len(rec.meta.get("task_description", {}).get("goals", []))
            done = rec.mode_mask("done")
            completion.append(float(rec.times[np.argmax(done)] - rec.times[0]) if done.any() else None)
            reached.append((int(rec.progress[-1]) if rec.num_steps else 0, total))
        m = table_setting_metrics(stats, completion, reached)
        rows["min"][model] = m.min_distance
        rows["below"][model] = m.time_below
        rows["contacts"][model] = m.contacts
        rows["done"][model] = m.completion_time
        rows["goals"][model] = m.goals_reached
    thr = f"{scene.contact_threshold * 100:.0f} cm"
    table_rows = [
        MetricRow("min_distance_mm", "Min human-robot distance (mm)", rows["min"], "higher"),
        MetricRow("time_below_s", f"Time below {thr} (s)", rows["below"], "lower"),
        MetricRow("contacts", f"Contacts below {thr}", rows["contacts"], "lower"),
        MetricRow("completion_time_s", "Completion time (s)", rows["done"], "lower"),
        MetricRow("goals_reached_pct", "Goals reached (%)", rows["goals"], "higher"),
    ]
    episodes = len(next(iter(recordings.values()))) if recordings else 0
    notes = [f"{episodes} episode(s); distances between the arm's spheres and the partner's actual capsules."]
    return PlanningTable("table_setting", models, table_rows, notes)


def planning_table(
    task: str, recordings: dict[str, list[Recording]], config: PlanEvalConfig | None = None
) -> PlanningTable:
    """The planning table of one task from its recordings."""
    config = config or PlanEvalConfig()
    name = canonical_task(task)
    if name == "reactive_stirring":
        return stirring_table(recordings, config)
    if name == "handover":
        return handover_table(recordings, config)
    return table_setting_table(recordings, config)
