"""Planning evaluation: every forecaster in closed loop on the test episodes, and the Table 2 metrics.

:func:`run_planning` runs one closed loop per (episode, forecaster) pair, in parallel processes when
asked, and saves each :class:`~manicast.sim.recording.Recording`. :func:`planning_table` turns the
recordings of one task into a :class:`~manicast.tasks.metrics.table.PlanningTable` (metrics as rows,
forecasters as columns, each cell a mean with its standard error over events, or a rate). Which spans
of an episode are simulated, how its task is built and which rows its table has are the task's own
(its :class:`~manicast.tasks.spec.TaskSpec`, found by name in :mod:`manicast.tasks.registry`); the
rows of CoMaD's tasks are described in their ``table`` modules (e.g.
:mod:`manicast.tasks.stirring.table`).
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

from tqdm.auto import tqdm

from manicast.data.episode import Episode
from manicast.sim.forecasts import is_occupancy, resolve_forecaster
from manicast.sim.recording import Recording
from manicast.sim.rollout import ClosedLoopConfig, run_episode
from manicast.tasks.metrics.table import PlanningTable
from manicast.tasks.registry import default_scenes, make_task, task_spec
from manicast.tasks.segments import Segment

logger = logging.getLogger(__name__)

#: What a closed-loop run covers (see :attr:`PlanEvalConfig.segments`).
SEGMENT_MODES: tuple[str, ...] = ("episode", "events")


@dataclass(frozen=True)
class PlanEvalConfig:
    """How the planning evaluation runs and measures.

    Attributes:
        closed_loop: the simulation settings of every run.
        scenes: data task name -> the task's scene (every registered task; a missing one gets its
            defaults, a key may be any accepted spelling of the task).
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
    scenes: dict[str, Any] = field(default_factory=default_scenes)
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
        scenes = default_scenes()
        for key, scene in dict(self.scenes).items():
            spec = task_spec(key)
            scenes[spec.name] = spec.scene(scene)
        object.__setattr__(self, "scenes", scenes)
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

    def scene(self, task: str) -> Any:
        """The scene of a task (any accepted spelling of its name)."""
        return self.scenes[task_spec(task).name]


# ------------------------------------------------------------------------------------------ runs
def segments_for(task: str, episode: Episode, config: PlanEvalConfig) -> list[Segment]:
    """The time spans of an episode the closed loop simulates (see :attr:`PlanEvalConfig.segments`)."""
    if config.segments == "episode":
        return [(config.closed_loop.start_s, config.closed_loop.end_s)]
    spec = task_spec(task)
    return spec.segments(episode, config.scene(spec.name), config)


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
    task_obj, inputs = make_task(task, episode, config.scenes, segment[0], segment[1])
    forecaster = resolve_forecaster(spec)
    rec = run_episode(episode, inputs.partner, task_obj, forecaster, closed_loop)
    rec.meta["forecaster"] = name
    rec.meta["occupancy"] = bool(is_occupancy(forecaster))
    rec.meta["replaced"] = inputs.replaced
    rec.meta["segment"] = list(segment)
    if out is not None:
        rec.save(out / task_spec(task).name / episode.name / f"{segment[0]:07.2f}s_{name}.npz")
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
def planning_table(
    task: str, recordings: dict[str, list[Recording]], config: PlanEvalConfig | None = None
) -> PlanningTable:
    """The planning table of one task from its recordings (the rows of the task's spec)."""
    config = config or PlanEvalConfig()
    spec = task_spec(task)
    return spec.table(recordings, config.scene(spec.name), config)
