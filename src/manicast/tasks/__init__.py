"""The paper's three collaborative tasks, in CoMaD's world frame, and their planning metrics.

* :mod:`~manicast.tasks.stirring`: reactive stirring, eq. (8).
* :mod:`~manicast.tasks.handover`: handover, eq. (9).
* :mod:`~manicast.tasks.table_setting`: collaborative table setting, eq. (10).
* :mod:`~manicast.tasks.metrics`: the planning metrics of Table 2 (and the release's offline ones).
"""

from manicast.tasks.base import CollaborativeTask, TaskStatus
from manicast.tasks.handover import HandoverTask
from manicast.tasks.setup import Roles, Scenes, make_task
from manicast.tasks.stirring import StirringTask
from manicast.tasks.table_setting import TableSettingTask

__all__ = [
    "CollaborativeTask",
    "HandoverTask",
    "Roles",
    "Scenes",
    "StirringTask",
    "TableSettingTask",
    "TaskStatus",
    "make_task",
]
