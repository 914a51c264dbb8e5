"""What ``manicast run`` opens: a human source, an arm, the task and the loop, from their specs.

Specs (the command line's spelling) name a registered kind (:mod:`manicast.runtime.registry`):

* source: ``replay:FILE`` (a recording replayed in this process, at its own rate) or
  ``natnet:HOST[:PORT]`` (an OptiTrack NatNet server: Motive, or ``manicast stream``), or another
  registered one;
* robot: ``sim`` (the kinematic arm) or ``franka:HOST`` (a Franka FR3 over libfranka; the arm is
  first moved to the task's start configuration and waits there), or another registered one.

The task is built from a recording (the partner, and the handover events or the table goals of
its span): the replayed file, or ``episode`` for a NatNet stream. Without a recording a task is
built from explicit inputs (:class:`~manicast.tasks.spec.TaskInputs`: the tracked person; the
table setting then takes its scene's own goals); the handover needs a recording (its events say
which hand holds the object).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from manicast.conventions import canonical_task
from manicast.data.episode import Episode
from manicast.data.io import read_episodes
from manicast.runtime.interfaces import Arm, HumanSource
from manicast.runtime.live import LiveConfig, LiveRun, build_loop
from manicast.runtime.live_risk import live_risk_bound
from manicast.runtime.registry import ArmContext, SourceContext, arm_kind, source_kind
from manicast.runtime.safety import SafetyWatchdog
from manicast.runtime.sizing import SizingResult, probe_and_size, sized_config, sized_planner, smaller_rungs
from manicast.sim.forecasts import resolve_forecaster
from manicast.sim.loop import ControlLoop
from manicast.sim.rollout import robot_config, start_arm
from manicast.tasks.base import CollaborativeTask
from manicast.tasks.registry import make_task
from manicast.tasks.spec import TaskInputs

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunSpec:
    """One ``manicast run``.

    Attributes:
        source: a registered source kind and its address, e.g. ``replay:FILE``, ``natnet:HOST[:PORT]``.
        robot: a registered arm kind and its address, e.g. ``sim``, ``franka:HOST``.
        task: ``stirring``, ``handover`` or ``table_setting`` (or an alias).
        forecaster: a checkpoint path, ``cur``, ``cvm`` or ``worst``.
        episode: the recording the task is built from (default: the replayed file).
        person: the partner (default: the task's partner in the recording).
        live: everything the run is set up with (its planner: ``live.planner``, its watchdog:
            ``live.safety``, pacing and end conditions).
        source_settings: ``(field, value)`` pairs of the source's config (e.g. NatNet's
            ``("up_axis", "y")``); a field its kind does not take is refused.
    """

    source: str
    robot: str = "sim"
    task: str = "stirring"
    forecaster: str = "cvm"
    episode: str | None = None
    person: str | None = None
    live: LiveConfig = field(default_factory=LiveConfig)
    source_settings: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        kind, _ = source_kind(self.source)
        arm_kind(self.robot)
        canonical_task(self.task)
        for name, _ in self.source_settings:
            if name not in kind.settings:
                takes = ", ".join(kind.settings) or "none"
                raise ValueError(
                    f"source {self.source!r}: {kind.name} takes no setting {name!r} (takes: {takes})"
                )

    @property
    def replay_file(self) -> str | None:
        """The replayed file (a source kind that ``needs_episode``), or None."""
        kind, address = source_kind(self.source)
        return address if kind.needs_episode else None


def load_episode(path: str | Path) -> Episode:
    """The first episode of a recording file (any supported format)."""
    episodes = read_episodes(path)
    if not episodes:
        raise ValueError(f"{path}: no episode in this file")
    return episodes[0]


def build_task(spec: RunSpec) -> tuple[CollaborativeTask, str | None, Episode | None]:
    """The task, the partner's name (None: the stream's first full marker set) and its recording.

    Raises:
        ValueError: for a NatNet handover without ``episode``.
    """
    path = spec.episode or spec.replay_file
    name = canonical_task(spec.task)
    if path is None:
        if name == "handover":
            raise ValueError(
                f"--task {spec.task} over NatNet needs --episode FILE (its handover events say which "
                "hand holds the object)"
            )
        task, _ = make_task(name, TaskInputs(spec.person or "partner"))
        return task, spec.person, None
    episode = load_episode(path)
    task, inputs = make_task(name, episode)
    return task, spec.person or inputs.partner, episode


def open_source(
    spec: RunSpec, partner: str | None, episode: Episode | None, timeout_s: float = 10.0
) -> HumanSource:
    """The human source of ``spec`` (its registered kind's opener).

    A NatNet source is checked against the stream's model definition (waited for up to
    ``timeout_s`` s): the partner's marker set must be there
    (:func:`~manicast.runtime.registry.check_marker_set`).

    Raises:
        ValueError: for a malformed address, a bad setting or a marker set the stream lacks;
            ConnectionError when the NatNet server is silent; TimeoutError when it sends no model.
    """
    kind, address = source_kind(spec.source)
    context = SourceContext(partner, episode, dict(spec.source_settings), timeout_s)
    return kind.open(address, context)


def open_arm(spec: RunSpec, task: CollaborativeTask, robot: Any, dt: float) -> Arm:
    """The arm of ``spec`` (its registered kind's opener), at the task's start configuration.

    Raises:
        ConnectionError: when a real arm cannot be reached; TimeoutError when it does not reach the start.
    """
    sim, _ = start_arm(task, robot, dt)  # the start configuration, by inverse kinematics
    kind, address = arm_kind(spec.robot)
    return kind.open(address, ArmContext(task, robot, dt, np.asarray(sim.q, dtype=np.float64).copy()))


def size_run(spec: RunSpec) -> SizingResult | None:
    """Size the planner of ``spec`` on this machine now (None when ``spec.live.sizing.mode`` is off).

    For a caller that must size before something else starts (``bench runtime``: before its
    stream); hand the result to :func:`open_run`, which then plans at that size unmeasured. The
    step is timed beside the spec's forecaster forecasting at the stream's rate.
    """
    if spec.live.sizing.mode == "off":
        return None
    task, _, _ = build_task(spec)
    robot = robot_config(task.scene.robot_base, spec.live.planner.mpc.robot)
    return probe_and_size(task, spec.live, robot, resolve_forecaster(spec.forecaster))[0]


def open_run(
    spec: RunSpec, view_port: int | None = None, sizing: SizingResult | None = None
) -> tuple[LiveRun, dict[str, Any]]:
    """A ready :class:`LiveRun` for ``spec`` and the recording's metadata (call ``run()``, then close).

    Every run has a :class:`~manicast.runtime.safety.SafetyWatchdog` between the loop and the arm
    (``spec.live.safety``: its config; its period is the run's), started here and closed by
    :func:`close_run`; with ``view_port`` a
    :class:`~manicast.runtime.view.LiveView` serves the run on that port (0: a free one).

    With ``spec.live.planner.alpha`` the forecasts carry calibrated radii
    (:func:`~manicast.runtime.live_risk.live_risk_bound`; its summary goes into the recording's
    metadata under ``"risk"``).

    With ``spec.live.sizing`` not ``off`` the planner is sized first, before the arm is opened
    (and moved to its start): :func:`~manicast.runtime.sizing.probe_and_size`; the run plans
    at the chosen size (``run.sizing``: the choice and its measured step times). A ``sizing``
    result given (:func:`size_run`, done earlier) is used instead of measuring again.

    A Franka gets no settling steps (its start configuration was reached for real) and is planned
    from its previous command while it tracks it (:attr:`LiveConfig.plan_from_command`).
    """
    task, partner, episode = build_task(spec)
    forecaster = resolve_forecaster(spec.forecaster)
    risk = live_risk_bound(spec.live.planner, forecaster, spec.live.stream_rate_hz)
    config = spec.live
    if sizing is not None:  # sized already (size_run)
        config = sized_config(config, sizing.particles, sizing.horizon)
    if sizing is not None or config.sizing.mode == "off":
        loop, robot = build_loop(task, config.planner)
    else:  # timed on this machine before the arm moves (manicast.runtime.sizing)
        robot = robot_config(task.scene.robot_base, config.planner.mpc.robot)
        sizing, loop = probe_and_size(task, config, robot, forecaster)
        config = sized_config(config, sizing.particles, sizing.horizon)
    arm = open_arm(spec, task, robot, config.period_s)
    try:
        source = open_source(spec, partner, episode, config.first_frame_timeout_s)
    except BaseException:
        arm.close()
        raise
    live = adapted_to(config, arm)
    fallbacks = fallback_loops(task, live, sizing)
    watchdog = SafetyWatchdog(arm, live.safety, robot=robot, period_s=live.period_s).start()
    view = None
    if view_port is not None:
        from manicast.runtime.view import LiveView, ViewConfig

        view = LiveView(ViewConfig(port=view_port, robot=robot)).start()
    run = LiveRun(
        loop,
        source,
        arm,
        forecaster,
        live,
        safety=watchdog,
        view=view,
        risk=risk,
        sizing=sizing,
        fallbacks=fallbacks,
    )
    meta = {
        "task": task.name,
        "modes": list(task.modes),
        "forecaster": str(getattr(forecaster, "name", spec.forecaster)),
        "episode": None if episode is None else episode.name,
        "source": spec.source,
        "robot": spec.robot,
        "partner": partner,
        "seed": config.planner.mpc.mppi.seed,
        "robot_base": list(robot.base_position),
        "task_description": task.describe(),
        "start_q": np.asarray(arm.state().q).tolist(),
    }
    return run, meta


def fallback_loops(
    task: CollaborativeTask, config: LiveConfig, sizing: SizingResult | None
) -> list[tuple[int, int, ControlLoop]]:
    """The smaller ladder sizes a run sized by the ladder may step down to, each loop built on ``task``.

    Empty unless ``config.sizing`` is ``ladder`` mode with ``adapt`` (a size the user gave stays).
    """
    if sizing is None or config.sizing.mode != "ladder" or not config.sizing.adapt:
        return []
    out = []
    for particles, horizon in smaller_rungs(config.sizing, (sizing.particles, sizing.horizon)):
        out.append(
            (particles, horizon, build_loop(task, sized_planner(config.planner, particles, horizon))[0])
        )
    return out


def adapted_to(config: LiveConfig, arm: Arm) -> LiveConfig:
    """``config`` as ``arm``'s capabilities need it: no settle steps, planning from the command.

    An arm that does not ``settles`` (one already at its start configuration for real) gets
    ``planner.settle_s`` 0; one that ``plans_from_command`` (position-controlled) gets
    :attr:`LiveConfig.plan_from_command`.
    """
    caps = arm.capabilities
    if not caps.settles:
        config = replace(config, planner=replace(config.planner, settle_s=0.0))
    if caps.plans_from_command:
        config = replace(config, plan_from_command=True)
    return config


def close_run(run: LiveRun) -> None:
    """Stop the watchdog's thread, release the run's source and arm (idempotent)."""
    if run.safety is not None:
        run.safety.close()
    if run.view is not None:
        run.view.close()
    run.source.close()
    run.arm.close()
