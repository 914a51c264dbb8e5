"""Handover (eq. 9): the robot receives an object from the partner at the forecast handover location.

* :mod:`~manicast.tasks.handover.scene`: home pose, grasp stand-off, tolerances, weights;
* :mod:`~manicast.tasks.handover.cost`: the task cost and its modes (``wait``, ``reach``, ``finish``);
* :mod:`~manicast.tasks.handover.events`: the handovers of a recording (its ground truth) and the
  segments around them;
* :mod:`~manicast.tasks.handover.metrics`: goal detection gain, correct goal rate, path, time;
* :mod:`~manicast.tasks.handover.table`: the task's planning table.
"""

from manicast.forecast.transition_costs import handover_cmax_of
from manicast.tasks.handover.cost import HandoverTask
from manicast.tasks.handover.events import handover_segments, recorded_inputs
from manicast.tasks.handover.report import REPORT
from manicast.tasks.handover.scene import HandoverScene
from manicast.tasks.handover.table import handover_table
from manicast.tasks.spec import TaskInputs, TaskSpec


def build(scene: HandoverScene, inputs: TaskInputs) -> HandoverTask:
    """The handover task of a scene and its events (``inputs.events``: when the object is in hand)."""
    return HandoverTask(scene, inputs.events)


SPEC = TaskSpec(
    name="handover",
    title="Handover",
    scene_type=HandoverScene,
    build=build,
    segments=handover_segments,
    table=handover_table,
    recorded_inputs=recorded_inputs,
    cmax=handover_cmax_of,
    report=REPORT,
)

__all__ = ["SPEC", "HandoverScene", "HandoverTask"]
