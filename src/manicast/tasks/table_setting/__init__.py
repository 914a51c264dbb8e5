"""Collaborative table setting (eq. 10): a sequence of goals on the table, avoiding the partner.

* :mod:`~manicast.tasks.table_setting.scene`: home pose, goal workspace, dwell, margin, weights;
* :mod:`~manicast.tasks.table_setting.cost`: the task cost and its modes (``goal``, ``done``);
* :mod:`~manicast.tasks.table_setting.goals`: the goals of a recording (its ground truth) and its
  simulated segment;
* :mod:`~manicast.tasks.table_setting.metrics`: minimum distance, contacts, completion time;
* :mod:`~manicast.tasks.table_setting.table`: the task's planning table.
"""

from manicast.forecast.transition_costs import table_setting_cmax_of
from manicast.tasks.spec import TaskInputs, TaskSpec
from manicast.tasks.table_setting.cost import TableSettingTask
from manicast.tasks.table_setting.goals import recorded_inputs, table_setting_segments
from manicast.tasks.table_setting.report import REPORT
from manicast.tasks.table_setting.scene import TableSettingScene
from manicast.tasks.table_setting.table import table_setting_table


def build(scene: TableSettingScene, inputs: TaskInputs) -> TableSettingTask:
    """The table-setting task of a scene and its goals (``inputs.goals``; empty: the scene's)."""
    return TableSettingTask(scene, inputs.goals)


SPEC = TaskSpec(
    name="table_setting",
    title="Table setting",
    scene_type=TableSettingScene,
    build=build,
    segments=table_setting_segments,
    table=table_setting_table,
    recorded_inputs=recorded_inputs,
    cmax=table_setting_cmax_of,
    report=REPORT,
)

__all__ = ["SPEC", "TableSettingScene", "TableSettingTask"]
