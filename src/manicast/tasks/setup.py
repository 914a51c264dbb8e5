"""From a recorded episode to a closed-loop task: who is replayed, who the robot replaces, what happens.

* **Roles.** The robot takes the place of the person who stood where its base is (the stirrer, the
  receiver, one table setter; :data:`~manicast.data.synth.scene.ROBOT_BASE` in the generated
  scene): the person whose mean waist position is nearest the base. The other person is the
  *partner*, replayed at 120 Hz (:func:`assign_roles`).
* **Handover events** (:func:`handover_events`). For each annotated window: the exchange is where
  the partner's and the replaced person's wrists come closest (or both hands are closest to a
  tracked object when the episode has one); the true handover location is the partner's wrist
  there. The object counts as *in hand* (eq. 9's ``IsObjectInHand``) once it has been picked up:
  from the end of the last still spell, before the exchange, nearly as far from the location as
  the wrist was ever still (the pick-up; :func:`carry_start`); when there is none, from the
  window's start.
* **Table-setting goals** (:func:`table_goals`): the spots where the replaced person's wrists dwelt.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from manicast.conventions import canonical_task
from manicast.data.episode import Episode
from manicast.data.errors import DataError
from manicast.skeleton import FORECAST_JOINTS, WAIST_JOINT, WRIST_INDICES
from manicast.tasks.base import CollaborativeTask
from manicast.tasks.handover import HandoverScene, HandoverTask
from manicast.tasks.metrics.handover import HandoverEvent, exchange_from_hands, exchange_from_object
from manicast.tasks.stirring import StirringScene, StirringTask
from manicast.tasks.table_setting import TableSettingScene, TableSettingTask, goals_from_track, smoothed_speed

logger = logging.getLogger(__name__)

@dataclass(frozen=True)
class Scenes:
    """The three scenes (defaults: the generated scene's geometry)."""

    stirring: StirringScene = StirringScene()
    handover: HandoverScene = HandoverScene()
    table_setting: TableSettingScene = TableSettingScene()


@dataclass(frozen=True)
class Roles:
    """Who is who in a closed-loop episode.

    Attributes:
        partner: the replayed person.
        replaced: the person whose place the robot takes (kept for ground truth only).
    """

    partner: str
    replaced: str


def assign_roles(episode: Episode, robot_base: tuple[float, float, float]) -> Roles:
    """The robot replaces the person whose mean waist lies nearest ``robot_base`` (see module docs).

    Raises:
        DataError: unless the episode has exactly two persons.
    """
    if len(episode.persons) != 2:
        raise DataError(
            episode.source, "persons", "a closed-loop episode needs two persons", episode.person_names
        )
    dist = {}
    for name in episode.person_names:
        pos, miss = episode.joints(name, (WAIST_JOINT,))
        seen = pos[~miss[:, 0], 0]
        if seen.size == 0:
            raise DataError(episode.source, f"persons[{name!r}]", "waist never observed", WAIST_JOINT)
        dist[name] = float(np.linalg.norm(seen[:, :2].mean(axis=0) - np.asarray(robot_base[:2])))
    replaced = min(dist, key=dist.get)
    partner = next(n for n in episode.person_names if n != replaced)
    return Roles(partner, replaced)


def person_wrists(episode: Episode, person: str) -> np.ndarray:
    """``(F, 2, 3)`` left and right wrists with gaps filled (see :func:`manicast.sim.playback.fill_gaps`)."""
    from manicast.sim.playback import fill_gaps

    names = tuple(FORECAST_JOINTS[i] for i in WRIST_INDICES)
    pos, miss = episode.joints(person, names)
    return fill_gaps(pos, miss, episode.source).astype(np.float64)


def carry_start(
    times: np.ndarray,
    wrist: np.ndarray,
    location: np.ndarray,
    window_start: float,
    exchange_s: float,
    still_speed: float = 0.05,
    min_carry: float = 0.15,
    pick_fraction: float = 0.8,
) -> float:
    """When the object starts being carried to the exchange, seconds (see the module docstring).

    Still moments are those of the window before the exchange with a smoothed speed below
    ``still_speed`` and at least ``min_carry`` from the exchange location. The pick-up is the last
    still moment at least ``pick_fraction`` as far from the location as the farthest one: a
    hesitation half-way does not count, a pause while reaching for the object does not either. The
    carry starts at the end of that still spell. Without still moments, the window's start.
    """
    speed = smoothed_speed(times, wrist)
    dist = np.linalg.norm(wrist - location, axis=1)
    inside = (times >= window_start) & (times < exchange_s)
    still = inside & (speed < still_speed) & (dist > min_carry)
    idx = np.flatnonzero(still)
    if idx.size == 0:
        return float(window_start)
    far = idx[dist[idx] >= pick_fraction * dist[idx].max()]
    j = int(far[-1])
    while j + 1 < times.size and still[j + 1]:
        j += 1
    return float(times[j])


def handover_events(
    episode: Episode, roles: Roles, still_speed: float = 0.05, min_carry: float = 0.15
) -> list[HandoverEvent]:
    """The handovers of an episode, located in the data (see the module docstring)."""
    t = episode.times_s()
    giver = person_wrists(episode, roles.partner)
    taker = person_wrists(episode, roles.replaced)
    obj = next(iter(episode.objects.values())) if episode.objects else None
    events = []
    for w in episode.transitions:
        end = min(w.end_s, float(t[-1]))
        if end <= w.start_s:
            continue
        if obj is not None:
            ev = exchange_from_object(t, obj, giver, taker, w.start_s, end)
        else:
            ev = exchange_from_hands(t, giver, taker, w.start_s, end)
        start = carry_start(
            t, giver[:, ev.wrist], np.asarray(ev.location), w.start_s, ev.exchange_s, still_speed, min_carry
        )
        events.append(HandoverEvent(start, ev.exchange_s, ev.location, ev.wrist))
    return events


def table_goals(
    episode: Episode, roles: Roles, scene: TableSettingScene, start_s: float = 0.0, end_s: float | None = None
) -> tuple[tuple[float, float, float], ...]:
    """Goals from where the replaced person's busier wrist dwelt over ``[start_s, end_s]``."""
    t = episode.times_s()
    wrists = person_wrists(episode, roles.replaced)
    keep = (t >= start_s) & (t <= (t[-1] if end_s is None else end_s))
    if keep.sum() < 2:
        raise ValueError(f"table_goals: no frames between {start_s} and {end_s} s")
    path = np.linalg.norm(np.diff(wrists[keep], axis=0), axis=2).sum(axis=0)  # (2,) path per wrist
    busy = int(np.argmax(path))
    goals = goals_from_track(t[keep], wrists[keep, busy], scene)
    if not goals:
        goals = (tuple(float(v) for v in scene.reachable(wrists[keep, busy].mean(axis=0))),)
    return goals


def make_task(
    task: str,
    episode: Episode,
    scenes: Scenes | None = None,
    start_s: float = 0.0,
    end_s: float | None = None,
) -> tuple[CollaborativeTask, Roles]:
    """The task of an episode and its roles.

    Args:
        task: ``stirring`` / ``reactive_stirring``, ``handover`` or ``table_setting``.
        episode: the recording.
        scenes: scene parameters (defaults: the generated scene's).
        start_s: start of the simulated segment (table goals are taken from it), seconds.
        end_s: its end, seconds (None: the episode's end).

    Returns:
        ``(task, roles)``.
    """
    scenes = scenes or Scenes()
    name = canonical_task(task)
    if name == "reactive_stirring":
        roles = assign_roles(episode, scenes.stirring.robot_base)
        return StirringTask(scenes.stirring), roles
    if name == "handover":
        roles = assign_roles(episode, scenes.handover.robot_base)
        return HandoverTask(scenes.handover, handover_events(episode, roles)), roles
    roles = assign_roles(episode, scenes.table_setting.robot_base)
    goals = table_goals(episode, roles, scenes.table_setting, start_s, end_s)
    return TableSettingTask(scenes.table_setting, goals), roles
