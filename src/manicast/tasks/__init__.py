"""The paper's collaborative tasks, in CoMaD's world frame, one folder per task, found by name.

* :mod:`~manicast.tasks.registry`: :func:`~manicast.tasks.registry.task_spec` and
  :data:`~manicast.tasks.registry.TASK_SPECS`; :func:`~manicast.tasks.registry.make_task`;
* :mod:`~manicast.tasks.spec`: what defines a task (:class:`~manicast.tasks.spec.TaskSpec`) and
  what it is built from (:class:`~manicast.tasks.spec.TaskInputs`);
* :mod:`~manicast.tasks.stirring`: reactive stirring, eq. (8);
* :mod:`~manicast.tasks.handover`: handover, eq. (9);
* :mod:`~manicast.tasks.table_setting`: collaborative table setting, eq. (10);
* :mod:`~manicast.tasks.base`, :mod:`~manicast.tasks.recording`, :mod:`~manicast.tasks.segments`,
  :mod:`~manicast.tasks.metrics`: what the tasks share (the task base class, roles and wrists of a
  recording, event segments, metric summaries and the planning table).

Adding a task: ``docs/adding_a_task.md``.
"""

from manicast.tasks.base import CollaborativeTask, TaskStatus
from manicast.tasks.handover import HandoverTask
from manicast.tasks.recording import Roles
from manicast.tasks.registry import TASK_SPECS, make_task, register_task, task_spec
from manicast.tasks.spec import TaskInputs, TaskSpec
from manicast.tasks.stirring import StirringTask
from manicast.tasks.table_setting import TableSettingTask

__all__ = [
    "TASK_SPECS",
    "CollaborativeTask",
    "HandoverTask",
    "Roles",
    "StirringTask",
    "TableSettingTask",
    "TaskInputs",
    "TaskSpec",
    "TaskStatus",
    "make_task",
    "register_task",
    "task_spec",
]
