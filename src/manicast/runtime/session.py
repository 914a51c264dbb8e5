"""What ``manicast run`` opens: a human source, an arm, the task and the loop, from their specs.

Specs (the command line's spelling):

* source: ``replay:FILE`` (a recording replayed in this process, at its own rate) or
  ``natnet:HOST[:PORT]`` (an OptiTrack NatNet server: Motive, or ``manicast stream``);
* robot: ``sim`` (the kinematic arm) or ``franka:HOST`` (a Franka FR3 over libfranka; the arm is
  first moved to the task's start configuration and waits there).

The task is built from a recording (the partner, and the handover events or the table goals of
its span): the replayed file, or ``episode`` for a NatNet stream. Without a recording a task is
built from explicit inputs (:class:`~manicast.tasks.spec.TaskInputs`: the tracked person; the
table setting then takes its scene's own goals); the handover needs a recording (its events say
which hand holds the object).
"""

from __future__ import annotations

import logging
import time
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
from manicast.runtime.safety import SafetyWatchdog
from manicast.sim.arm import KinematicArm
from manicast.sim.forecasts import resolve_forecaster
from manicast.sim.playback import Playback, PlaybackSource
from manicast.sim.rollout import start_arm
from manicast.tasks.base import CollaborativeTask
from manicast.tasks.registry import make_task
from manicast.tasks.spec import TaskInputs

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunSpec:
    """One ``manicast run``.

    Attributes:
        source: ``replay:FILE`` or ``natnet:HOST[:PORT]``.
        robot: ``sim`` or ``franka:HOST``.
        task: ``stirring``, ``handover`` or ``table_setting`` (or an alias).
        forecaster: a checkpoint path, ``cur``, ``cvm`` or ``worst``.
        episode: the recording the task is built from (default: the replayed file).
        person: the partner (default: the task's partner in the recording).
        live: everything the run is set up with (its planner: ``live.planner``, its watchdog:
            ``live.safety``, pacing and end conditions).
    """

    source: str
    robot: str = "sim"
    task: str = "stirring"
    forecaster: str = "cvm"
    episode: str | None = None
    person: str | None = None
    live: LiveConfig = field(default_factory=LiveConfig)

    def __post_init__(self) -> None:
        kind = self.source.split(":", 1)[0]
        if kind not in ("replay", "natnet") or ":" not in self.source:
            raise ValueError(f"source: expected replay:FILE or natnet:HOST[:PORT] (got {self.source!r})")
        if self.robot != "sim" and not self.robot.startswith("franka:"):
            raise ValueError(f"robot: expected sim or franka:HOST (got {self.robot!r})")
        canonical_task(self.task)

    @property
    def replay_file(self) -> str | None:
        """The replayed file, or None for a NatNet source."""
        kind, _, rest = self.source.partition(":")
        return rest if kind == "replay" else None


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
) -> tuple[HumanSource, int | None]:
    """The human source and, for a replay, its number of frames.

    A NatNet source is checked against the stream's model definition (waited for up to
    ``timeout_s`` s): the partner's marker set must be there (:func:`check_marker_set`).

    Raises:
        ValueError: for a malformed address or a marker set the stream lacks; ConnectionError when
            the NatNet server is silent; TimeoutError when it sends no model definition.
    """
    if spec.replay_file is not None:
        assert episode is not None and partner is not None
        playback = Playback(episode, partner)
        return PlaybackSource(playback), playback.num_frames
    from manicast.runtime.natnet_source import NatNetHumanSource, NatNetSourceConfig

    host, _, port = spec.source.split(":", 1)[1].partition(":")
    if port and not port.isdigit():
        raise ValueError(f"source: port must be a number (got {port!r} in {spec.source!r})")
    config = NatNetSourceConfig(server=host, command_port=int(port or 1510), marker_set=partner)
    source = NatNetHumanSource(config).connect()
    try:
        check_marker_set(source, spec.source, timeout_s)
    except BaseException:
        source.close()
        raise
    return source, None


def check_marker_set(source: Any, address: str, timeout_s: float) -> None:
    """Wait up to ``timeout_s`` s for the stream's model definition; refuse a person it does not hold.

    Args:
        source: a connected :class:`~manicast.runtime.natnet_source.NatNetHumanSource`.
        address: the source's spec, for the message.
        timeout_s: seconds to wait for the model definition.

    Raises:
        ValueError: the model has no marker set of the configured name (or, without a name, none
            holding every tracked marker), naming it and listing the stream's sets.
        TimeoutError: no model definition came in time.
    """
    deadline = time.monotonic() + timeout_s
    while not source.marker_sets:
        if time.monotonic() > deadline:
            raise TimeoutError(f"{address}: no model definition from the NatNet server in {timeout_s:g} s")
        time.sleep(0.01)
    sets: dict[str, tuple[str, ...]] = dict(source.marker_sets)
    wanted = set(source.config.markers)
    name = source.config.marker_set
    listing = ", ".join(f"{n!r} ({len(m)} markers)" for n, m in sorted(sets.items())) or "none"
    if name is not None and name not in sets:
        raise ValueError(
            f"{address}: --person {name}: the stream has no marker set {name!r} (it has: {listing})"
        )
    if name is not None and not wanted <= set(sets[name]):
        missing = sorted(wanted - set(sets[name]))
        raise ValueError(f"{address}: --person {name}: marker set {name!r} lacks the markers {missing}")
    if name is None and not any(wanted <= set(m) for m in sets.values()):
        raise ValueError(
            f"{address}: no marker set of the stream holds the tracked markers {sorted(wanted)} "
            f"(it has: {listing}); name one with --person"
        )


def open_arm(spec: RunSpec, task: CollaborativeTask, robot: Any, dt: float) -> Arm:
    """The arm, at the task's start configuration.

    Raises:
        ConnectionError: when the Franka cannot be reached; TimeoutError when it does not reach the start.
    """
    sim, _ = start_arm(task, robot, dt)
    if spec.robot == "sim":
        return sim
    from manicast.runtime.franka_arm import FrankaArm, FrankaArmConfig

    arm = FrankaArm(FrankaArmConfig(host=spec.robot.split(":", 1)[1])).connect()
    arm.command(sim.q)
    if not arm.wait_until(sim.q, 0.02, timeout_s=30.0):
        arm.close()
        raise TimeoutError(f"{spec.robot}: the arm did not reach the start configuration in 30 s")
    return arm


def open_run(spec: RunSpec, view_port: int | None = None) -> tuple[LiveRun, dict[str, Any]]:
    """A ready :class:`LiveRun` for ``spec`` and the recording's metadata (call ``run()``, then close).

    Every run has a :class:`~manicast.runtime.safety.SafetyWatchdog` between the loop and the arm
    (``spec.live.safety``: its config; its period is the run's), started here and closed by
    :func:`close_run`; with ``view_port`` a
    :class:`~manicast.runtime.view.LiveView` serves the run on that port (0: a free one).

    With ``spec.live.planner.alpha`` the forecasts carry calibrated radii
    (:func:`~manicast.runtime.live_risk.live_risk_bound`; its summary goes into the recording's
    metadata under ``"risk"``).

    A Franka gets no settling steps (its start configuration was reached for real) and is planned
    from its previous command while it tracks it (:attr:`LiveConfig.plan_from_command`).
    """
    task, partner, episode = build_task(spec)
    forecaster = resolve_forecaster(spec.forecaster)
    risk = live_risk_bound(spec.live.planner, forecaster, spec.live.stream_rate_hz)
    loop, robot = build_loop(task, spec.live.planner)
    arm = open_arm(spec, task, robot, spec.live.period_s)
    try:
        source, _ = open_source(spec, partner, episode, spec.live.first_frame_timeout_s)
    except BaseException:
        arm.close()
        raise
    live = (
        spec.live
        if isinstance(arm, KinematicArm)
        else replace(spec.live, planner=replace(spec.live.planner, settle_s=0.0), plan_from_command=True)
    )
    watchdog = SafetyWatchdog(arm, live.safety, robot=robot, period_s=live.period_s).start()
    view = None
    if view_port is not None:
        from manicast.runtime.view import LiveView, ViewConfig

        view = LiveView(ViewConfig(port=view_port, robot=robot)).start()
    run = LiveRun(loop, source, arm, forecaster, live, safety=watchdog, view=view, risk=risk)
    meta = {
        "task": task.name,
        "modes": list(task.modes),
        "forecaster": str(getattr(forecaster, "name", spec.forecaster)),
        "episode": None if episode is None else episode.name,
        "source": spec.source,
        "robot": spec.robot,
        "partner": partner,
        "seed": spec.live.planner.mpc.mppi.seed,
        "robot_base": list(robot.base_position),
        "task_description": task.describe(),
        "start_q": np.asarray(arm.state().q).tolist(),
    }
    return run, meta


def close_run(run: LiveRun) -> None:
    """Stop the watchdog's thread, release the run's source and arm (idempotent)."""
    if run.safety is not None:
        run.safety.close()
    if run.view is not None:
        run.view.close()
    run.source.close()
    run.arm.close()
