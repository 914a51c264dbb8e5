"""The tasks, found by name: :data:`TASK_SPECS` and :func:`task_spec`.

Every dispatch on a task's name (building the task of a recording, the segments the planning
evaluation simulates, the planning table, the report's heading, the ``C_max`` of cost-defined
transitions) goes through the task's :class:`~manicast.tasks.spec.TaskSpec` here. CoMaD's three
tasks are registered in the order of :data:`manicast.conventions.TASK_NAMES`, which is the order the
command line and the report print them in; :func:`register_task` adds another (see
``docs/adding_a_task.md``).
"""

from __future__ import annotations

import logging
from typing import Any

from manicast.conventions import TASK_ALIASES, TASK_NAMES
from manicast.data.episode import Episode
from manicast.forecast.transition_costs import CMAX_FACTORIES, register_cmax, unregister_cmax
from manicast.tasks import handover, stirring, table_setting
from manicast.tasks.base import CollaborativeTask
from manicast.tasks.spec import TaskInputs, TaskSpec

logger = logging.getLogger(__name__)

#: Data task name -> spec, in the order tasks are printed.
TASK_SPECS: dict[str, TaskSpec] = {
    spec.name: spec for spec in (stirring.SPEC, handover.SPEC, table_setting.SPEC)
}
if tuple(TASK_SPECS) != TASK_NAMES:  # pragma: no cover - a broken edit of conventions or the list above
    raise RuntimeError(f"manicast.tasks.registry: specs {tuple(TASK_SPECS)} != TASK_NAMES {TASK_NAMES}")
_BUILTIN: frozenset[str] = frozenset(TASK_SPECS)


def task_spec(name: str) -> TaskSpec:
    """The spec of a task by any accepted spelling (:data:`manicast.conventions.TASK_ALIASES`).

    Raises:
        ValueError: naming the unknown task and the registered ones.
    """
    key = str(name).strip().lower().replace("-", "_")
    key = TASK_ALIASES.get(key, key)
    if key not in TASK_SPECS:
        raise ValueError(f"unknown task {name!r}; expected one of {sorted({*TASK_ALIASES, *TASK_SPECS})}")
    return TASK_SPECS[key]


def register_task(spec: TaskSpec) -> TaskSpec:
    """Add a task (printed after the registered ones); its ``cmax``, if any, is registered too.

    Raises:
        ValueError: if the name (or an alias of it) is taken.
    """
    if spec.name in TASK_SPECS or spec.name in TASK_ALIASES:
        raise ValueError(f"register_task: task {spec.name!r} is already registered")
    if spec.cmax is not None:
        register_cmax(spec.name, spec.cmax)
    TASK_SPECS[spec.name] = spec
    logger.debug("registered task %s", spec.name)
    return spec


def unregister_task(name: str) -> None:
    """Remove a task added by :func:`register_task` (CoMaD's three cannot be removed).

    Raises:
        ValueError: for one of CoMaD's tasks or an unknown name.
    """
    if name in _BUILTIN or name not in TASK_SPECS:
        raise ValueError(f"unregister_task: {name!r} is not a task added by register_task")
    spec = TASK_SPECS.pop(name)
    if spec.cmax is not None and CMAX_FACTORIES.get(name) is spec.cmax:
        unregister_cmax(name)


def default_scenes() -> dict[str, Any]:
    """Data task name -> the default scene of every registered task."""
    return {name: spec.scene() for name, spec in TASK_SPECS.items()}


def make_task(
    task: str,
    source: Episode | TaskInputs,
    scenes: dict[str, Any] | None = None,
    start_s: float = 0.0,
    end_s: float | None = None,
) -> tuple[CollaborativeTask, TaskInputs]:
    """The task of a recording's span, or of explicit inputs, and its inputs.

    Args:
        task: any accepted spelling of a registered task (``stirring``, ``handover``, ...).
        source: the recording (the robot replaces the person nearest the scene's robot base; the
            ground truth is read from it) or the explicit :class:`~manicast.tasks.spec.TaskInputs`.
        scenes: data task name -> scene (missing tasks: their default scene).
        start_s: start of the simulated segment (table goals are taken from it), seconds.
        end_s: its end, seconds (None: the episode's end).

    Returns:
        ``(task, inputs)``; ``inputs.partner`` is the replayed person, ``inputs.replaced`` the one
        the robot replaces.
    """
    spec = task_spec(task)
    scene = (scenes or {}).get(spec.name)
    return spec.make(source, scene, start_s, end_s)
