"""Table setting: both people move objects over the shared table almost all the time.

Often close to each other: a person steps sideways for far objects, and yields (waits, or starts
and holds back) when the other's hand is where they want to go. The whole episode counts as
transition, as in the release (table setting has no transitions file). Entry:
:func:`table_setting_episode`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from manicast import world as scene
from manicast.data.synth.actor import Actor
from manicast.data.synth.anthropometry import Person
from manicast.data.synth.mocap import MocapNoise
from manicast.data.synth.tasks.common import (
    GeneratedEpisode,
    facing,
    other_hand,
    place_actors,
    render_episode,
)


def _table_spot(
    rng: np.random.Generator,
    low: np.ndarray,
    high: np.ndarray,
    x_range: tuple[float, float],
    y_center: float,
    spread: float,
) -> np.ndarray:
    """An object spot on the table: x within a person's reach, y around ``y_center`` (metres)."""
    p = rng.uniform(low, high)
    p[0] = rng.uniform(*x_range)
    p[1] = np.clip(y_center + rng.normal(0.0, spread), low[1], high[1])
    return p


@dataclass
class _Occupancy:
    """Where a hand will be, and when (for yielding to the other person)."""

    start: float
    end: float
    position: np.ndarray


def _plan_move(
    actor: Actor, side: str, t: float, low: np.ndarray, high: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, str, float]:
    """Where the next object is and goes, with which hand, and where the person stands (y, m).

    Steps sideways (at ``t`` s) when the object is far along the table, and drifts back towards home
    later. Returns ``(pick, place, hand, stance_y)``.
    """
    stance = actor.pelvis.planned
    x_range = scene.TABLE_SETTING_REACH_X[side]
    _, ly = facing(side)
    home_y = scene.side_stance(side)[0][1]
    pick = _table_spot(rng, low, high, x_range, stance[1], 0.25)
    new_y = stance[1]
    if abs(pick[1] - stance[1]) > 0.35:
        new_y = float(np.clip(pick[1] - np.sign(pick[1] - stance[1]) * rng.uniform(0.12, 0.25), -0.45, 0.45))
    elif abs(stance[1] - home_y) > 0.15 and rng.random() < 0.3:
        new_y = float(home_y + rng.normal(0.0, 0.05))
    if new_y != stance[1]:
        actor.step_to((stance[0], new_y), t)
    place = _table_spot(rng, low, high, x_range, pick[1], 0.22)
    place[1] = np.clip(place[1], new_y - 0.4, new_y + 0.4)
    # Hand on the side of the body where the object is (the person's left is +y on the human side).
    lateral = (0.5 * (pick[1] + place[1]) - new_y) * ly
    hand = "L" if lateral > 0.04 else ("R" if lateral < -0.04 else ("R" if rng.random() < 0.6 else "L"))
    # Objects a hand handles stay on its side of the body (at most 10 cm across the midline).
    hand_sign = (1.0 if hand == "L" else -1.0) * ly
    for p in (pick, place):
        p[1] = new_y + hand_sign * max(hand_sign * (p[1] - new_y), -0.1)
    return pick, place, hand, new_y


def _idle_hand_follows(
    actor: Actor, side: str, hand: str, stance_y: float, t: float, rng: np.random.Generator
) -> None:
    """The idle hand comes along when the person moves away from where it was left."""
    idle = other_hand(hand)
    if abs(actor.position(idle)[1] - stance_y) > 0.3:
        station = scene.STATIONS[side]
        home_y = scene.side_stance(side)[0][1]
        rest = np.asarray(station.rest_left if idle == "L" else station.rest_right)
        rest = (
            rest + np.array([0.0, stance_y - home_y, 0.0]) + rng.normal(0.0, 0.02, 3) * np.array([1, 1, 0.2])
        )
        actor.reach(idle, rest, t + rng.uniform(0.0, 0.3), tolerance=0.06, look=False)


def _yield_to(
    actor: Actor,
    hand: str,
    pick: np.ndarray,
    t: float,
    others: list[_Occupancy],
    rng: np.random.Generator,
    events: list[dict[str, Any]],
) -> float:
    """Yield: if the other person's hand is near ``pick`` around ``t``, wait; returns the new start (s)."""
    for occ in others:
        if occ.end > t and occ.start < t + 1.5 and np.linalg.norm(occ.position[:2] - pick[:2]) < 0.22:
            wait = occ.end - t + rng.uniform(0.1, 0.5)
            if rng.random() < 0.4:  # start, see the other hand, hold back: a hesitation
                actor.hesitant_reach(
                    hand,
                    pick,
                    t,
                    fraction=rng.uniform(0.3, 0.5),
                    pause=wait,
                    tolerance=0.03,
                    factor=rng.uniform(0.8, 1.0),
                )
                t_wait = actor.free_at[hand]
                events.append({"kind": "yield", "person": actor.name, "time_s": t, "wait_s": wait})
                return t_wait
            t += wait
            events.append({"kind": "yield", "person": actor.name, "time_s": t, "wait_s": wait})
            return t
    return t


def _move_object(
    actor: Actor, hand: str, pick: np.ndarray, place: np.ndarray, t: float, rng: np.random.Generator
) -> tuple[float, float, float, float]:
    """Reach, grasp, carry and put down; returns ``(at_pick, grasp, at_place, release)`` (s)."""
    factor = rng.uniform(0.75, 1.0)
    at_pick = max(t, actor.reach(hand, pick, t, tolerance=0.025, lift=rng.uniform(0.02, 0.08), factor=factor))
    actor.pitch_hand(hand, 0.6, at_pick - 0.2)
    grasp = at_pick + rng.uniform(0.12, 0.45)
    actor.pitch_hand(hand, 0.1, grasp)
    at_place = actor.reach(hand, place, grasp, tolerance=0.03, lift=rng.uniform(0.03, 0.10), factor=factor)
    release = at_place + rng.uniform(0.1, 0.35)
    return at_pick, grasp, at_place, release


def _after_move(actor: Actor, side: str, hand: str, t: float, rng: np.random.Generator) -> float:
    """Now and then a rest pose for a moment, or a small move of the other hand; returns the new time."""
    if rng.random() < 0.3:  # back to a rest pose for a moment
        station = scene.STATIONS[side]
        home_y = scene.side_stance(side)[0][1]
        rest = np.asarray(station.rest_left if hand == "L" else station.rest_right)
        rest = rest + np.array([0.0, actor.pelvis.planned[1] - home_y, 0.0])
        return actor.reach(hand, rest, t, tolerance=0.05, look=False) + rng.uniform(0.2, 1.2)
    if rng.random() < 0.25:  # the other hand does something small meanwhile
        other = other_hand(hand)
        target = actor.position(other) + rng.normal(0, 0.05, 3) * np.array([1, 1, 0.2])
        target[2] = max(target[2], scene.TABLE_TOP_Z + 0.05)
        actor.reach(other, target, t - 0.3, tolerance=0.05, look=False)
    return t


def table_setting_episode(
    people: tuple[Person, Person],
    name: str,
    rng: np.random.Generator,
    *,
    human_index: int,
    noise: MocapNoise,
    quick: bool = False,
) -> GeneratedEpisode:
    """A table-setting episode: both people move objects over the shared table almost all the time.

    The whole episode counts as transition (as in the release: table setting has no transitions file).

    Args:
        people: the two participants.
        name: episode name (``table_setting_<i>``).
        rng: random stream.
        human_index: which of ``people`` stands on the human side.
        noise: mocap artefacts.
        quick: a short episode (about 15 s) for tests.
    """
    actors = place_actors(people, human_index, rng)
    sides = ("human", "partner")
    duration = rng.uniform(14.0, 18.0) if quick else rng.uniform(30.0, 60.0)
    low, high = (np.asarray(b, dtype=np.float64) for b in scene.TABLE_SETTING_ZONE)
    occupancy: dict[int, list[_Occupancy]] = {0: [], 1: []}
    events: list[dict[str, Any]] = []
    clock = [rng.uniform(0.2, 1.0), rng.uniform(0.2, 1.0)]
    while min(clock) < duration - 2.5:
        i = int(np.argmin(clock))
        actor, side, t = actors[i], sides[i], clock[i]
        pick, place, hand, stance_y = _plan_move(actor, side, t, low, high, rng)
        _idle_hand_follows(actor, side, hand, stance_y, t, rng)
        t = _yield_to(actor, hand, pick, t, occupancy[1 - i], rng, events)
        at_pick, grasp, at_place, release = _move_object(actor, hand, pick, place, t, rng)
        occupancy[i].append(_Occupancy(t, at_pick + 0.3, pick))
        occupancy[i].append(_Occupancy(grasp, release + 0.2, place))
        events.append(
            {
                "kind": "move_object",
                "person": actor.name,
                "hand": hand,
                "start_s": t,
                "pick_s": at_pick,
                "place_s": at_place,
                "pick": pick.round(4).tolist(),
                "place": place.round(4).tolist(),
            }
        )
        clock[i] = _after_move(actor, side, hand, release, rng) + rng.uniform(0.0, 0.3)
    return render_episode(
        "table_setting",
        name,
        actors,
        duration,
        [],
        rng,
        noise,
        reaching=None,
        metadata={"all_transition": True},
        events=events,
    )
