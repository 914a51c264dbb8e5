"""Reactive stirring (eq. 8): the robot stirs a pot and makes way when the partner reaches in.

* :mod:`~manicast.tasks.stirring.scene`: pot, stirring circle, rest pose, weights;
* :mod:`~manicast.tasks.stirring.cost`: the task cost and its modes (``stir``, ``rest``);
* :mod:`~manicast.tasks.stirring.metrics`: stop time, restart time, false detection rate;
* :mod:`~manicast.tasks.stirring.segments`: the reaches into the pot of a recording;
* :mod:`~manicast.tasks.stirring.table`: the task's planning table.
"""

from manicast.forecast.transition_costs import stirring_cmax_of
from manicast.tasks.spec import TaskInputs, TaskSpec
from manicast.tasks.stirring.cost import StirringTask
from manicast.tasks.stirring.report import REPORT
from manicast.tasks.stirring.scene import StirringScene
from manicast.tasks.stirring.segments import stirring_segments
from manicast.tasks.stirring.table import stirring_table


def build(scene: StirringScene, inputs: TaskInputs) -> StirringTask:
    """The stirring task of a scene (it needs no ground truth)."""
    return StirringTask(scene)


SPEC = TaskSpec(
    name="reactive_stirring",
    title="Reactive stirring",
    scene_type=StirringScene,
    build=build,
    segments=stirring_segments,
    table=stirring_table,
    cmax=stirring_cmax_of,
    report=REPORT,
)

__all__ = ["SPEC", "StirringScene", "StirringTask"]
