"""Reactive stirring: the partner stirs; the human-side person reaches into the pot to add vegetables.

About three reaches per episode (sometimes hesitating half-way, sometimes with both hands, with
dwell times that vary), now and then an aborted reach that is not annotated; the stirrer reacts to
each reach by pulling the ladle back and resumes afterwards. Long interactions are sometimes
annotated as two windows (arrival, departure), as in the released files. Entry:
:func:`stirring_episode`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manicast import world as scene
from manicast.data.episode import TransitionWindow
from manicast.data.synth.actor import Actor
from manicast.data.synth.anthropometry import Person
from manicast.data.synth.mocap import MocapNoise
from manicast.data.synth.motion import circle_overlay, shake_overlay
from manicast.data.synth.tasks.common import (
    GeneratedEpisode,
    annotate_window,
    clip_windows,
    dominant_hand,
    event_times,
    head_of,
    local_point,
    other_hand,
    place_actors,
    render_episode,
    uniform_in,
)
from manicast.data.synth.tasks.solo import SoloWork


@dataclass
class _PotReach:
    """One interaction at the pot: the hands used, the trips and their times (s), the target (m)."""

    hands: list[str]
    trips: int
    onset: float
    go: float
    arrive: float
    leave: float
    back: float
    target: np.ndarray


@dataclass
class _Stirrer:
    """The partner at the pot: the stirring hand, the other hand's handle, and its stirring pauses (s)."""

    actor: Actor
    hand: str
    free_hand: str
    handle: np.ndarray
    breaks: list[tuple[float, float]] = field(default_factory=list)


def _stirrer_at_pot(actor: Actor) -> _Stirrer:
    """The partner at the pot: the dominant hand stirs, the other one's handle is on its side (m)."""
    pot = np.asarray(scene.POT_CENTER)
    stir_hand = dominant_hand(actor)
    free_hand = other_hand(stir_hand)
    handle = pot + np.array([0.0, 0.17 if free_hand == "R" else -0.17, 0.12])
    return _Stirrer(actor, stir_hand, free_hand, handle)


def _start_stirring(stirrer: _Stirrer, rng: np.random.Generator) -> None:
    """The stirrer starts stirring at once; its other hand holds the pot handle or rests."""
    actor = stirrer.actor
    actor.start_at(stirrer.hand, np.asarray(scene.STIR_CENTER))
    actor.gaze_start(np.asarray(scene.POT_CENTER) + np.array([0, 0, 0.1]))
    if rng.random() < 0.6:
        actor.start_at(stirrer.free_hand, stirrer.handle)


def _stirring_plan(rng: np.random.Generator, quick: bool) -> tuple[int, list[float], list[float]]:
    """``(long_reach, dwell, starts)``: which reach is long (-1: none), each dwell and start (s)."""
    # How many reaches and which are long (annotated as two windows: arrival and departure).
    if quick:
        n_reach, long_reach = 2, -1
    else:
        n_reach = int(rng.choice([2, 3, 4], p=[0.3, 0.6, 0.1]))
        long_reach = (
            int(rng.integers(n_reach))
            if n_reach == 2
            else (int(rng.integers(n_reach)) if rng.random() < 0.15 else -1)
        )
    dwell = [rng.uniform(2.6, 4.5) if k == long_reach else rng.uniform(0.3, 1.3) for k in range(n_reach)]
    lengths = [2.2 + d for d in dwell]
    first = (2.0, 5.0) if quick else (2.0, 12.0)
    gap = (2.5, 5.0) if quick else (3.0, 11.0)
    starts = event_times(rng, n_reach, first, gap, lengths, latest=(11.0 if quick else 50.0))
    return long_reach, dwell, starts


def _stirring_aborted_reach(
    reacher: Actor,
    stirrer: _Stirrer,
    solo: SoloWork,
    t: float,
    onset: float,
    rng: np.random.Generator,
    events: list[dict[str, Any]],
) -> float:
    """An aborted reach towards the pot in a long gap before ``onset`` (not annotated); returns the new t."""
    t_abort = t + rng.uniform(1.0, onset - t - 3.5)
    solo.fill(t, t_abort)
    hand = dominant_hand(reacher)
    target = uniform_in(rng, scene.POT_DROP_ZONE)
    back = reacher.aborted_reach(hand, target, t_abort, fraction=rng.uniform(0.25, 0.5))
    if rng.random() < 0.5:  # the stirrer flinches but does not leave
        stirrer.breaks.append((t_abort + stirrer.actor.person.style.reaction_time + 0.2, back + 0.3))
    events.append({"kind": "aborted_reach", "person": reacher.name, "start_s": t_abort, "end_s": back})
    return back + rng.uniform(0.3, 0.8)


def _vegetable_reach(
    reacher: Actor, solo: SoloWork, onset: float, dwell: float, quick: bool, rng: np.random.Generator
) -> _PotReach:
    """The human-side person's reach into the pot at ``onset`` (one or two trips, one or both hands)."""
    # Which hands: the dominant one, sometimes the other, sometimes both (tipping the board).
    u = rng.random()
    dominant = dominant_hand(reacher)
    hands = [dominant] if u < 0.7 else ([other_hand(dominant)] if u < 0.85 else ["L", "R"])
    onset = max(onset, reacher.free_at["L"], reacher.free_at["R"])
    # One trip to the pot, now and then two (a second handful) within the same interaction.
    trips = 2 if (not quick and rng.random() < 0.1) else 1
    t_trip, trip_log = onset, []
    for trip in range(trips):
        trip_dwell = dwell if trip == trips - 1 else rng.uniform(0.3, 1.0)
        go, arrive, leave, back, target = _pot_trip(
            reacher, solo, hands, t_trip, trip_dwell, rng, first=trip == 0
        )
        trip_log.append((go, arrive, leave, back))
        t_trip = back + rng.uniform(0.1, 0.5)
    go, arrive = trip_log[0][0], trip_log[0][1]
    leave, back = trip_log[-1][2], trip_log[-1][3]
    return _PotReach(hands, trips, onset, go, arrive, leave, back, target)


def _stirrer_reacts(
    stirrer: _Stirrer, reacher: Actor, reach: _PotReach, rng: np.random.Generator
) -> tuple[float, float]:
    """The stirrer sees the hand coming, pulls back, waits, returns; returns ``(react, resume)`` (s)."""
    actor, stir_hand = stirrer.actor, stirrer.hand
    stir_center, pot = np.asarray(scene.STIR_CENTER), np.asarray(scene.POT_CENTER)
    react = reach.go + actor.person.style.reaction_time + rng.uniform(-0.1, 0.25)
    resume = reach.leave + actor.person.style.reaction_time + rng.uniform(0.1, 0.6)
    if rng.random() < 0.75:
        rest = np.asarray(scene.STIR_REST) + rng.normal(0.0, 0.025, 3)
        actor.reach(stir_hand, rest, react, tolerance=0.08, factor=rng.uniform(0.75, 0.95), look=False)
    else:
        actor.reach(stir_hand, stir_center + np.array([0.08, 0.05, 0.12]), react, tolerance=0.08, look=False)
    actor.look_at(reacher.position(reach.hands[0]), react - 0.15)
    back_at_pot = actor.reach(
        stir_hand, stir_center + rng.normal(0, 0.01, 3), resume, tolerance=0.05, look=False
    )
    actor.look_at(pot + np.array([0, 0, 0.1]), resume)
    stirrer.breaks.append((react - 0.1, back_at_pot - 0.2))
    return react, resume


def _pot_reach_windows(reach: _PotReach, long: bool, rng: np.random.Generator) -> list[TransitionWindow]:
    """The annotation of one reach: one window, or arrival and departure for a long one."""
    if not long:
        return [annotate_window(rng, reach.onset, reach.back, 1e9)]
    mid = float(math.floor(0.5 * (reach.arrive + reach.leave) + 0.5))
    w1 = annotate_window(rng, reach.onset, mid, 1e9)
    return [
        TransitionWindow(w1.start_s, max(w1.start_s + 1.0, mid)),
        annotate_window(rng, mid + 0.2, reach.back, 1e9, lead=(0.0, 0.2)),
    ]


def _pot_reach_event(reacher: Actor, reach: _PotReach, react: float, resume: float) -> dict[str, Any]:
    return {
        "kind": "pot_reach",
        "person": reacher.name,
        "hands": reach.hands,
        "trips": reach.trips,
        "onset_s": reach.onset,
        "go_s": reach.go,
        "arrive_s": reach.arrive,
        "leave_s": reach.leave,
        "back_s": reach.back,
        "target": reach.target.round(4).tolist(),
        "stirrer_react_s": react,
        "stirrer_resume_s": resume,
    }


def stirring_episode(
    people: tuple[Person, Person],
    name: str,
    rng: np.random.Generator,
    *,
    human_index: int,
    noise: MocapNoise,
    quick: bool = False,
) -> GeneratedEpisode:
    """A reactive-stirring episode: the partner stirs, the human-side person adds vegetables.

    Args:
        people: the two participants.
        name: episode name (``reactive_stirring_<i>``).
        rng: random stream of this episode.
        human_index: which of ``people`` stands on the human side (reaches into the pot).
        noise: mocap artefacts.
        quick: a short episode (about 15-20 s, two reaches) for tests.
    """
    reacher, stirrer_actor = place_actors(people, human_index, rng)
    solo = SoloWork(reacher, "human", rng, head_of(stirrer_actor))
    stirrer = _stirrer_at_pot(stirrer_actor)
    long_reach, dwell, starts = _stirring_plan(rng, quick)
    _start_stirring(stirrer, rng)
    solo.to_work_pose(0.0)
    events: list[dict[str, Any]] = []
    windows: list[TransitionWindow] = []
    t = 0.0
    aborted_done = quick or rng.random() > 0.35
    for k, onset in enumerate(starts):
        if not aborted_done and onset - t > 5.0:  # maybe an aborted reach in a long gap
            t = _stirring_aborted_reach(reacher, stirrer, solo, t, onset, rng, events)
            aborted_done = True
        solo.fill(t, onset)
        reach = _vegetable_reach(reacher, solo, onset, dwell[k], quick, rng)
        react, resume = _stirrer_reacts(stirrer, reacher, reach, rng)
        events.append(_pot_reach_event(reacher, reach, react, resume))
        windows += _pot_reach_windows(reach, k == long_reach, rng)
        t = reach.back + rng.uniform(0.2, 0.8)
    duration = max(30.0 if not quick else 15.0, t + rng.uniform(3.0, 12.0))
    duration = min(duration, 60.0)
    solo.fill(t, duration)
    _stirring_background(stirrer, rng, duration, head_of(reacher))
    return render_episode(
        "reactive_stirring",
        name,
        (reacher, stirrer_actor),
        duration,
        clip_windows(windows, duration),
        rng,
        noise,
        reaching=reacher.name,
        metadata={},
        events=events,
    )


def _pot_trip(
    reacher: Actor,
    solo: SoloWork,
    hands: list[str],
    start: float,
    dwell: float,
    rng: np.random.Generator,
    *,
    first: bool,
) -> tuple[float, float, float, float, np.ndarray]:
    """One trip of vegetables into the pot: scoop, anticipatory lift, reach, pour, return.

    Returns:
        ``(go, arrive, leave, back, target)``: when the hand(s) leave the station, reach the pot, leave
        it and are back, in seconds, and the wrist target over the pot (metres).
    """
    go = _scoop_and_lift(reacher, hands, start, rng, first=first)
    target, arrive = _reach_pot(reacher, hands, go, rng)
    leave = _pour(reacher, hands, arrive, dwell, rng)
    back = leave
    for h in hands:
        home = solo.knife_home if h == solo.knife else solo.holder_home
        end = reacher.reach(
            h,
            home + rng.normal(0, 0.015, 3) * np.array([1, 1, 0.3]),
            leave,
            tolerance=0.04,
            factor=rng.uniform(0.85, 1.25),
        )
        back = max(back, end)
    reacher.look_at(scene.STATIONS["human"].board, leave + 0.2)
    return go, arrive, leave, back, target


def _scoop_and_lift(
    reacher: Actor, hands: list[str], start: float, rng: np.random.Generator, *, first: bool
) -> float:
    """Scoop from the board (or the bowl) and lift a little in anticipation; returns when the hands go (s)."""
    station = scene.STATIONS["human"]
    from_bowl = rng.random() < 0.35 and len(hands) == 1
    gather_end = start
    for h in hands:
        if from_bowl:
            scoop = np.asarray(station.bowl) + rng.normal(0.0, 0.02, 3) * np.array([1, 1, 0.3])
        else:
            scoop = local_point(
                "human", station.board, rng.uniform(-0.03, 0.03), 0.05 if h == "L" else -0.05, 0.01
            )
        gather_end = max(gather_end, reacher.reach(h, scoop, start, tolerance=0.05))
    lift_start = gather_end + rng.uniform(0.1, 0.5 if first else 0.3)
    for h in hands:
        reacher.reach(
            h,
            reacher.position(h) + np.array([-0.02, 0.0, rng.uniform(0.015, 0.035)]),
            lift_start,
            duration=rng.uniform(0.22, 0.38),
            look=False,
        )
    return lift_start + rng.uniform(0.12, 0.25)


def _reach_pot(
    reacher: Actor, hands: list[str], go: float, rng: np.random.Generator
) -> tuple[np.ndarray, float]:
    """The hand(s) reach over the pot from ``go`` (s); returns the wrist target (m) and the arrival (s)."""
    target = uniform_in(rng, scene.POT_DROP_ZONE)
    arrive = go
    for h in hands:
        tgt = target + (np.array([0.0, 0.07 if h == "L" else -0.07, 0.0]) if len(hands) == 2 else 0.0)
        if rng.random() < 0.15:
            end = reacher.hesitant_reach(
                h, tgt, go, fraction=rng.uniform(0.4, 0.7), pause=rng.uniform(0.2, 0.6), tolerance=0.06
            )
        else:
            end = reacher.reach(
                h, tgt, go, tolerance=0.06, lift=rng.uniform(0.03, 0.10), factor=rng.uniform(0.8, 1.15)
            )
        arrive = max(arrive, end)
        reacher.rotate_forearm(h, rng.uniform(0.9, 1.5), end - 0.15, 0.4)
        reacher.pitch_hand(h, 0.7, end - 0.1)
    reacher.look_at(scene.POT_CENTER, go - 0.3)
    return target, arrive


def _pour(reacher: Actor, hands: list[str], arrive: float, dwell: float, rng: np.random.Generator) -> float:
    """Pour for ``dwell`` s over the pot (now and then shaking the hand); returns when the hands leave."""
    leave = arrive + dwell
    for h in hands:
        if rng.random() < 0.6:
            reacher.overlay(
                h,
                arrive + 0.1,
                arrive + min(dwell, rng.uniform(0.4, 1.0)),
                shake_overlay(rng, rng.uniform(0.006, 0.015), rng.uniform(3, 5)),
                fade=0.1,
            )
        reacher.rotate_forearm(h, 0.0, leave - 0.1, 0.4)
        reacher.pitch_hand(h, 0.1, leave)
    return leave


def _stirring_background(
    at_pot: _Stirrer, rng: np.random.Generator, duration: float, partner_head: np.ndarray
) -> None:
    """Stirring overlays between the reaction breaks (``at_pot.breaks``), with the stirrer's variations."""
    stirrer, stir_hand, free_hand, handle = at_pot.actor, at_pot.hand, at_pot.free_hand, at_pot.handle
    pot = np.asarray(scene.POT_CENTER)
    breaks = sorted(at_pot.breaks)
    intervals, t = [], 0.0
    for b0, b1 in breaks:
        if b0 > t:
            intervals.append((t, b0))
        t = max(t, b1)
    if t < duration:
        intervals.append((t, duration))
    direction = 1 if rng.random() < 0.7 else -1
    for s0, s1 in intervals:
        t = s0
        while t < s1 - 0.2:
            length = min(s1 - t, rng.uniform(3.0, 10.0))
            if rng.random() < 0.2:
                direction = -direction
            radius = rng.uniform(*scene.STIR_RADIUS_RANGE)
            stirrer.overlay(
                stir_hand,
                t,
                t + length,
                circle_overlay(rng, radius, rng.uniform(0.6, 1.3), direction=direction),
                fade=0.35,
            )
            t += length
            if t < s1 - 2.0 and rng.random() < 0.3:  # a short pause in stirring (tasting, looking around)
                pause = rng.uniform(0.4, 1.5)
                stirrer.look_at(partner_head, t)
                stirrer.look_at(pot + np.array([0, 0, 0.1]), t + pause)
                t += pause
    # The free hand: holds the pot handle or rests, switching now and then.
    t = rng.uniform(2.0, 8.0)
    rest = np.asarray(
        scene.STATIONS["partner"].rest_left if free_hand == "L" else scene.STATIONS["partner"].rest_right
    )
    while t < duration - 2.0:
        target = handle if np.linalg.norm(stirrer.position(free_hand) - handle) > 0.05 else rest
        target = target + rng.normal(0.0, 0.01, 3)
        t = stirrer.reach(free_hand, target, t, tolerance=0.05, look=False) + rng.uniform(3.0, 12.0)
