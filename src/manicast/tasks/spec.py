"""What defines a task: a :class:`TaskSpec`, found by name in :mod:`manicast.tasks.registry`.

A spec bundles everything the pipeline asks of a task: its scene (a frozen dataclass of geometry
and weights, defaults in the world frame of :mod:`manicast.world`), how to build its
:class:`~manicast.tasks.base.CollaborativeTask` from a scene and :class:`TaskInputs`, how to read
those inputs from a recording, which spans of a recording the planning evaluation simulates, its
planning table, and its ``C_max`` for cost-defined transitions (a function of
:mod:`manicast.forecast.transition_costs`, which does not import the tasks).

A task is built **without a recording** from explicit inputs (a live run names the tracked partner
and gives the ground truth it has); :meth:`TaskSpec.make` with an episode derives the inputs from the
recording and builds the same task.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from manicast.data.episode import Episode
from manicast.forecast.transition_costs import CmaxFactory
from manicast.tasks.base import CollaborativeTask
from manicast.tasks.metrics.table import PlanningTable, Recordings, TableSettings
from manicast.tasks.recording import Roles, assign_roles
from manicast.tasks.reporting import TaskReport
from manicast.tasks.segments import Segment, SegmentSettings

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass(frozen=True)
class TaskInputs:
    """What a task needs besides its scene: who the partner is and the ground truth it is given.

    Attributes:
        partner: the person the robot works with (replayed, or tracked live).
        replaced: the person whose place the robot takes in a recording (None live).
        events: task-specific ground-truth events (handover:
            :class:`~manicast.tasks.handover.metrics.HandoverEvent` s, when the object is in hand).
        goals: task-specific goal positions ``(3,)`` in metres, world frame (table setting's
            sequence; empty: the scene's own goals).
    """

    partner: str
    replaced: str | None = None
    events: tuple[Any, ...] = ()
    goals: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.partner, str) or not self.partner:
            raise ValueError(f"TaskInputs.partner: expected a person's name (got {self.partner!r})")
        object.__setattr__(self, "events", tuple(self.events))
        object.__setattr__(self, "goals", tuple(tuple(float(v) for v in g) for g in self.goals))


def roles_inputs(
    episode: Episode, roles: Roles, scene: Any, start_s: float, end_s: float | None
) -> TaskInputs:
    """Inputs of a task that reads nothing from a recording but who is who."""
    return TaskInputs(roles.partner, roles.replaced)


@dataclass(frozen=True)
class TaskSpec:
    """One task, as the registry knows it.

    Attributes:
        name: the data's task name (one of :data:`manicast.conventions.TASK_NAMES` for CoMaD's).
        title: the report's heading of the task.
        scene_type: the task's scene dataclass; ``scene_type()`` gives its defaults.
        build: ``(scene, inputs) -> task``.
        segments: ``(episode, scene, settings) -> [(start_s, end_s), ...]``, the spans of a recording
            simulated in the planning evaluation's ``"events"`` mode.
        table: ``(recordings, scene, settings) -> PlanningTable``, the task's Table 2 rows.
        recorded_inputs: ``(episode, roles, scene, start_s, end_s) -> TaskInputs``, the inputs read
            from a recording's span (default: the roles only).
        cmax: the task's ``C_max`` factory (config -> windows -> ``(N,)``), or None when the task
            has none.
        recordings: the data task whose test recordings ``reproduce`` plays this task on (None:
            the task's own name; a task the generator does not make, e.g. a toy one, names one).
        report: what the task declares to the report (:class:`~manicast.tasks.reporting.TaskReport`:
            its metric names, its evidence for the paper's observations and how it is checked, its
            sanity rows, how its risk-bounded runs are pooled); default: nothing beyond its table.
    """

    name: str
    title: str
    scene_type: type
    build: Callable[[Any, TaskInputs], CollaborativeTask]
    segments: Callable[[Episode, Any, SegmentSettings], list[Segment]]
    table: Callable[[Recordings, Any, TableSettings], PlanningTable]
    recorded_inputs: Callable[[Episode, Roles, Any, float, float | None], TaskInputs] = roles_inputs
    cmax: CmaxFactory | None = None
    recordings: str | None = None
    report: TaskReport = TaskReport()

    def __post_init__(self) -> None:
        if not _NAME.match(str(self.name)):
            raise ValueError(f"TaskSpec.name: expected lower_snake_case (got {self.name!r})")
        if not (isinstance(self.scene_type, type) and dataclasses.is_dataclass(self.scene_type)):
            raise ValueError(
                f"TaskSpec({self.name}).scene_type: expected a dataclass (got {self.scene_type!r})"
            )
        for field in ("build", "segments", "table", "recorded_inputs"):
            if not callable(getattr(self, field)):
                raise ValueError(f"TaskSpec({self.name}).{field}: expected a callable")

    def scene(self, scene: Any = None) -> Any:
        """``scene``, checked to be this task's scene type, or the defaults when None.

        Raises:
            TypeError: naming the task and both types.
        """
        if scene is None:
            return self.scene_type()
        if not isinstance(scene, self.scene_type):
            raise TypeError(
                f"task {self.name}: scene: expected {self.scene_type.__name__} (got {type(scene).__name__})"
            )
        return scene

    def make(
        self,
        source: Episode | TaskInputs,
        scene: Any = None,
        start_s: float = 0.0,
        end_s: float | None = None,
    ) -> tuple[CollaborativeTask, TaskInputs]:
        """The task built from explicit inputs, or from a recording's span.

        Args:
            source: the inputs, or an episode (the robot replaces the person nearest the scene's
                ``robot_base``; the ground truth is read from ``[start_s, end_s]``).
            scene: the scene (None: the defaults).
            start_s: start of the simulated span, seconds (recordings only).
            end_s: its end, seconds (None: the episode's end).

        Returns:
            ``(task, inputs)``; ``inputs.partner`` is who the closed loop replays.
        """
        scene = self.scene(scene)
        if isinstance(source, TaskInputs):
            inputs = source
        else:
            roles = assign_roles(source, scene.robot_base)
            inputs = self.recorded_inputs(source, roles, scene, start_s, end_s)
        return self.build(scene, inputs), inputs
