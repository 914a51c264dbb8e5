"""Stirring's trigger on the inflated set (risk-bounded planning; off by default)."""

from __future__ import annotations

import numpy as np

from manicast.planner.bench import reaching_person_joints
from manicast.planner.human import HumanForecast
from manicast.skeleton import WRIST_INDICES
from manicast.tasks.stirring import StirringScene, StirringTask
from manicast.tasks.stirring.cost import human_near_pot
from manicast.tasks.stirring.scene import pot_distance


def _person_near_pot(scene: StirringScene, gap: float) -> HumanForecast:
    """A forecast whose nearest wrist, at its last step only, is ``epsilon + gap`` from the pot axis."""
    joints, waist = reaching_person_joints(np.array([0.5, 0.0, 1.0]), 0.5)
    joints = joints.copy()
    far = np.asarray(scene.pot_center) + np.array([2.0, 2.0, 0.0])
    joints[:, list(WRIST_INDICES)] = far  # every step far from the pot ...
    joints[-1, WRIST_INDICES[0]] = np.asarray(scene.pot_center) + np.array([scene.epsilon + gap, 0.0, 0.3])
    return HumanForecast(joints, waist)


def _with_radii(person: HumanForecast, wrist_radius: float, points: int = 9) -> HumanForecast:
    radii = np.zeros((person.joints.shape[0], points))
    radii[:, list(WRIST_INDICES)] = wrist_radius
    return HumanForecast(person.joints, person.waist, radii=radii)


def test_inflated_trigger_rests_when_a_wrist_ball_reaches_the_pot():
    scene = StirringScene(inflated_trigger=True)
    person = _person_near_pot(scene, 0.05)
    assert pot_distance(person.joints[-1, WRIST_INDICES[0]], scene.pot_center) > scene.epsilon
    assert not human_near_pot(person, scene)  # no radii: the paper's trigger
    assert human_near_pot(_with_radii(person, 0.06), scene)
    assert human_near_pot(_with_radii(person, 0.06, points=7), scene)
    assert not human_near_pot(_with_radii(person, 0.04), scene)


def test_the_default_trigger_ignores_the_radii():
    scene = StirringScene()
    person = _with_radii(_person_near_pot(scene, 0.05), 0.5)
    assert not scene.inflated_trigger and not human_near_pot(person, scene)
    task = StirringTask(StirringScene(inflated_trigger=True))
    assert task.prepare(0.0, np.array(task.start_position()), person).mode == "rest"
    assert StirringTask(scene).prepare(0.0, np.array(scene.rest_position), person).mode == "stir"


def test_final_step_trigger_reads_only_the_last_step_radius():
    scene = StirringScene(inflated_trigger=True, trigger="final")
    person = _person_near_pot(scene, 0.05)
    radii = np.zeros((person.joints.shape[0], 7))
    radii[:-1, list(WRIST_INDICES)] = 5.0  # huge before the last step: ignored under "final"
    assert not human_near_pot(HumanForecast(person.joints, person.waist, radii=radii), scene)
    radii[-1, WRIST_INDICES[0]] = 0.06
    assert human_near_pot(HumanForecast(person.joints, person.waist, radii=radii), scene)
