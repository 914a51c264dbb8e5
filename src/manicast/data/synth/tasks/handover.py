"""Handover: the human-side person picks an object up and hands it to the partner about three times.

At a different place each time; the partner reads the giver's preparation, reaches out to meet the
object, takes it in motion and puts it down. The timing constants below are measured on the real
KTH handover (``docs/generator.md``). Entry: :func:`handover_episode`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from manicast import world as scene
from manicast.data.episode import TransitionWindow
from manicast.data.synth.actor import Actor
from manicast.data.synth.anthropometry import Person
from manicast.data.synth.mocap import MocapNoise
from manicast.data.synth.tasks.common import (
    GeneratedEpisode,
    annotate_window,
    clip_windows,
    dominant_hand,
    event_times,
    head_of,
    other_hand,
    place_actors,
    render_episode,
    uniform_in,
)
from manicast.data.synth.tasks.solo import SoloWork

#: Mean wrist speed (path chord over duration) of the giver's carry and the receiver's reach in a
#: handover, m/s. Measured on the real KTH handover (``docs/generator.md``): 0.45 m in 1.37 s (giver)
#: and 0.42 m in 1.05 s (taker), 0.33 and 0.40 m/s; handover reaches are slower than solo reaches.
HANDOVER_MEAN_SPEED: tuple[float, float] = (0.30, 0.42)


#: Onset of the receiver's reach relative to the onset of the giver's carry, seconds. Measured on the
#: real KTH handover (``docs/generator.md``): the taker starts 0.06-0.08 s before the giver's carry
#: (wrist onsets 1.84 s and 1.92 s); the range is centred there.
RECEIVER_ONSET_S: tuple[float, float] = (-0.3, 0.15)


#: Time from the end of the giver's reach to the object until the carry starts, seconds (grasp and
#: lift). Measured on the real KTH handover (``docs/generator.md``): the pick reach ends at 1.26 s and
#: the carry starts at 1.92 s (0.66 s, with small grasp adjustments of the hand in between).
GRASP_TO_CARRY_S: tuple[float, float] = (0.45, 0.9)


#: Size of the giver's grasp adjustment between the pick reach and the carry, metres. Measured on the
#: real KTH handover: the giver's wrist moves 0.10 m (path 0.11 m, speed up to 0.2 m/s) in those 0.66 s
#: while the baton stays put.
GRASP_ADJUST_M: tuple[float, float] = (0.05, 0.12)


#: How long giver and receiver hold the object together once both hands have arrived, seconds, before
#: the receiver takes it away. Measured on the real KTH handover (``docs/generator.md``): the taker
#: arrives at 2.94 s, the giver's carry slows to its dwell speed at 3.30 s and the taker leaves at
#: 3.41 s; the baton never stops (the exchange happens in motion, Strabala et al. 2013 and Chan et al.
#: 2012 describe the same overlapping transfer).
HANDOFF_DWELL_S: tuple[float, float] = (0.1, 0.45)


#: Share of the giver's carry (from its end) over which the carry already flows into the exchange: the
#: hands' joint motion starts this much of the carry's duration before the carry ends. Measured on the
#: real KTH handover: the giver's carry (1.92-3.30 s) falls from its peak 0.57 m/s to 0.15 m/s and
#: then keeps that speed through the exchange instead of stopping (minimum 0.084 m/s between carry
#: and return); the last 0.3 of the carry is its slow approach.
CARRY_FLOW: float = 0.3


#: How far both hands move on together, towards the receiver, while they hold the object, metres.
#: Measured on the real KTH handover: the giver's hand moves 0.073 m between the taker's arrival and
#: departure (2.94-3.41 s, at 0.14-0.15 m/s) and the baton does not stop between the two carries.
HANDOFF_DRIFT_M: tuple[float, float] = (0.04, 0.10)


#: Delay of the giver's return after the receiver starts to take the object away, seconds. Measured on
#: the real KTH handover: the taker leaves at 3.41 s, the giver's return starts at 3.56 s.
GIVER_RELEASE_S: tuple[float, float] = (0.05, 0.3)


def _handover_duration(actor: Actor, hand: str, target: np.ndarray, rng: np.random.Generator) -> float:
    """Duration in seconds of a handover reach to ``target``: its distance over a measured mean speed."""
    distance = float(np.linalg.norm(np.asarray(target, float) - actor.position(hand)))
    fitts = actor.reach_duration(hand, target, 0.06, 1.0)
    return max(fitts, distance / rng.uniform(*HANDOVER_MEAN_SPEED))


@dataclass
class _Offer:
    """The giver's part of one handover up to the handover spot: hand, places (m) and times (s)."""

    hand: str
    pick: np.ndarray
    spot: np.ndarray
    carry: float
    grasp: float
    arrive: float


@dataclass
class _Reception:
    """The receiver's part of one handover: hand, meeting point (m), notice and arrival times (s)."""

    hand: str
    meet: np.ndarray
    notice: float
    arrive: float


def _handover_false_start(
    giver: Actor,
    g_solo: SoloWork,
    tg: float,
    onset: float,
    rng: np.random.Generator,
    events: list[dict[str, Any]],
) -> float:
    """The giver starts to offer, then doesn't (an aborted reach before ``onset``); returns the new time."""
    t_abort = tg + rng.uniform(1.5, onset - tg - 4.0)
    g_solo.fill(tg, t_abort)
    hand = dominant_hand(giver)
    back = giver.aborted_reach(
        hand, uniform_in(rng, scene.HANDOVER_ZONE), t_abort, fraction=rng.uniform(0.25, 0.5)
    )
    events.append({"kind": "aborted_reach", "person": giver.name, "start_s": t_abort, "end_s": back})
    return back + rng.uniform(0.3, 0.8)


def _giver_offers(giver: Actor, receiver: Actor, onset: float, rng: np.random.Generator) -> _Offer:
    """Giver: reach, grasp, carry to the handover spot (sometimes pausing to get attention)."""
    pick = uniform_in(rng, scene.HANDOVER_PICK_ZONE)
    g_hand = "R" if pick[1] < 0.05 else "L"
    if rng.random() < 0.15:
        g_hand = other_hand(g_hand)
    spot = uniform_in(rng, scene.HANDOVER_ZONE)
    at_pick = giver.reach(g_hand, pick, onset, tolerance=0.03, lift=rng.uniform(0.02, 0.06))
    giver.pitch_hand(g_hand, 0.5, at_pick - 0.2)
    carry = at_pick + rng.uniform(*GRASP_TO_CARRY_S)
    grasp = at_pick + 0.6 * (carry - at_pick)
    # The hand settles on the object (regrasp, slight lift) before the carry starts.
    adjust = rng.normal(0.0, 1.0, 3) * np.array([1.0, 1.0, 0.3]) + np.array([0.0, 0.0, 0.5])
    adjust *= rng.uniform(*GRASP_ADJUST_M) / float(np.linalg.norm(adjust))
    giver.reach(g_hand, pick + adjust, at_pick + 0.05, duration=carry - at_pick - 0.05, look=False)
    giver.pitch_hand(g_hand, 0.0, grasp)
    giver.rotate_forearm(g_hand, rng.uniform(0.6, 1.3), grasp, 0.5)
    if rng.random() < 0.12:
        fraction, pause = rng.uniform(0.4, 0.7), rng.uniform(0.2, 0.6)
        g_arrive = giver.hesitant_reach(g_hand, spot, carry, fraction=fraction, pause=pause, tolerance=0.06)
    else:
        lift = rng.uniform(0.0, 0.05)
        duration = _handover_duration(giver, g_hand, spot, rng)
        g_arrive = giver.reach(g_hand, spot, carry, tolerance=0.06, lift=lift, duration=duration)
    giver.look_at(head_of(receiver), carry)
    return _Offer(g_hand, pick, spot, carry, grasp, g_arrive)


def _receiver_meets(
    receiver: Actor, r_solo: SoloWork, tr: float, offer: _Offer, rng: np.random.Generator
) -> _Reception:
    """Receiver: reads the giver's preparation and starts to reach about when the carry starts."""
    r_solo.fill(tr, offer.grasp)
    notice = max(offer.carry + rng.uniform(*RECEIVER_ONSET_S), receiver.free_at["L"], receiver.free_at["R"])
    spot = offer.spot
    r_hand = "R" if spot[1] > -0.05 else "L"  # the partner faces -x: their right is +y
    meet = spot + np.array([0.05 + rng.uniform(0.0, 0.03), rng.normal(0, 0.02), rng.normal(0, 0.02)])
    receiver.rotate_forearm(r_hand, rng.uniform(0.6, 1.3), notice, 0.5)
    r_arrive = receiver.reach(
        r_hand, meet, notice, tolerance=0.05, duration=_handover_duration(receiver, r_hand, meet, rng)
    )
    receiver.look_at(spot, notice - 0.1)
    return _Reception(r_hand, meet, notice, r_arrive)


def _exchange(
    giver: Actor, receiver: Actor, offer: _Offer, got: _Reception, rng: np.random.Generator
) -> tuple[float, float]:
    """Both hands hold the object and move on together; returns ``(transfer, giver_release)`` (s).

    The exchange happens in motion, the giver's carry flowing into it (started before the carry has
    quite ended).
    """
    g_arrive, r_arrive = offer.arrive, got.arrive
    together = max(g_arrive, r_arrive)
    transfer = together + rng.uniform(*HANDOFF_DWELL_S)
    drift = (got.meet - giver.position(offer.hand)) * np.array([1.0, 1.0, 0.0])
    drift = drift / max(float(np.linalg.norm(drift)), 1e-6) * rng.uniform(*HANDOFF_DRIFT_M)
    flow = min(g_arrive - CARRY_FLOW * (g_arrive - offer.carry), together)
    g_release = transfer + rng.uniform(*GIVER_RELEASE_S)
    giver.reach(offer.hand, offer.spot + drift, flow, duration=g_release + 0.15 - flow, look=False)
    joins = max(r_arrive - 0.1, together - 0.15)
    receiver.reach(got.hand, got.meet + drift, joins, duration=transfer + 0.1 - joins, look=False)
    return transfer, g_release


def _giver_returns(
    giver: Actor, g_solo: SoloWork, hand: str, transfer: float, release: float, rng: np.random.Generator
) -> float:
    """The giver lets go and goes back to work; returns when the hand is home (s)."""
    giver.rotate_forearm(hand, 0.0, transfer + 0.1, 0.5)
    home = g_solo.knife_home if hand == g_solo.knife else g_solo.holder_home
    g_back = giver.reach(
        hand, home + rng.normal(0, 0.015, 3) * np.array([1, 1, 0.3]), release, tolerance=0.04
    )
    giver.look_at(scene.STATIONS["human"].board, transfer + 0.2)
    return g_back


def _receiver_places(
    receiver: Actor, r_solo: SoloWork, hand: str, transfer: float, rng: np.random.Generator
) -> tuple[np.ndarray, float, float]:
    """The receiver puts the object down on their side; returns ``(place, placed_s, back_s)``."""
    place = uniform_in(rng, scene.HANDOVER_PLACE_ZONE)
    # Put it down on the side of the receiving hand (the partner's right is +y).
    place[1] = abs(place[1]) * (1.0 if hand == "R" else -1.0) + rng.normal(0.0, 0.03)
    r_place = receiver.reach(hand, place, transfer, tolerance=0.04, lift=rng.uniform(0.02, 0.06))
    receiver.look_at(place, transfer + 0.1)
    receiver.pitch_hand(hand, 0.5, r_place - 0.2)
    receiver.rotate_forearm(hand, 0.0, r_place, 0.5)
    release = r_place + rng.uniform(0.15, 0.5)
    receiver.pitch_hand(hand, 0.1, release)
    r_home = r_solo.knife_home if hand == r_solo.knife else r_solo.holder_home
    r_back = receiver.reach(
        hand, r_home + rng.normal(0, 0.015, 3) * np.array([1, 1, 0.3]), release, tolerance=0.04
    )
    receiver.look_at(scene.STATIONS["partner"].board, release)
    return place, r_place, r_back


def _one_handover(
    giver: Actor,
    receiver: Actor,
    solos: tuple[SoloWork, SoloWork],
    onset: float,
    tr: float,
    rng: np.random.Generator,
) -> tuple[dict[str, Any], float, float]:
    """One handover from ``onset`` (s); returns its event and when giver and receiver are back (s)."""
    offer = _giver_offers(giver, receiver, onset, rng)
    got = _receiver_meets(receiver, solos[1], tr, offer, rng)
    transfer, g_release = _exchange(giver, receiver, offer, got, rng)
    g_back = _giver_returns(giver, solos[0], offer.hand, transfer, g_release, rng)
    place, r_place, r_back = _receiver_places(receiver, solos[1], got.hand, transfer, rng)
    event = {
        "kind": "handover",
        "giver": giver.name,
        "receiver": receiver.name,
        "onset_s": onset,
        "grasp_s": offer.grasp,
        "carry_s": offer.carry,
        "giver_arrive_s": offer.arrive,
        "receiver_notice_s": got.notice,
        "receiver_arrive_s": got.arrive,
        "transfer_s": transfer,
        "giver_back_s": g_back,
        "place_s": r_place,
        "receiver_back_s": r_back,
        "pick": offer.pick.round(4).tolist(),
        "location": offer.spot.round(4).tolist(),
        "place": place.round(4).tolist(),
        "direction": "ltr" if place[1] > offer.pick[1] else "rtl",
        "giver_hand": offer.hand,
        "receiver_hand": got.hand,
    }
    return event, g_back, r_back


def handover_episode(
    people: tuple[Person, Person],
    name: str,
    rng: np.random.Generator,
    *,
    human_index: int,
    noise: MocapNoise,
    quick: bool = False,
) -> GeneratedEpisode:
    """A handover episode: the human-side person hands objects to the partner about three times.

    Args:
        people: the two participants.
        name: episode name (``handover_<i>``).
        rng: random stream.
        human_index: which of ``people`` stands on the human side (gives; the annotated ``name``).
        noise: mocap artefacts.
        quick: a short episode (two handovers) for tests.
    """
    giver, receiver = place_actors(people, human_index, rng)
    g_solo = SoloWork(giver, "human", rng, head_of(receiver))
    r_solo = SoloWork(receiver, "partner", rng, head_of(giver))
    n = 2 if quick else int(rng.choice([2, 3, 4], p=[0.08, 0.78, 0.14]))
    first = (1.0, 3.0) if quick else (0.5, 5.0)
    gap = (3.0, 6.0) if quick else (7.0, 20.0)
    starts = event_times(rng, n, first, gap, [5.5] * n, latest=(9.0 if quick else 48.0))
    g_solo.to_work_pose(0.0)
    r_solo.to_work_pose(0.0)
    events: list[dict[str, Any]] = []
    windows: list[TransitionWindow] = []
    directions = []
    tg = tr = 0.0
    false_start = not quick and rng.random() < 0.3  # once in a while the giver starts to offer, then doesn't
    for onset in starts:
        if false_start and onset - tg > 6.0:
            tg = _handover_false_start(giver, g_solo, tg, onset, rng, events)
            false_start = False
        g_solo.fill(tg, onset)
        onset = max(onset, giver.free_at["L"], giver.free_at["R"])
        event, g_back, r_back = _one_handover(giver, receiver, (g_solo, r_solo), onset, tr, rng)
        windows.append(annotate_window(rng, onset, max(g_back, r_back), 1e9, lead=(0.3, 1.2)))
        directions.append(event["direction"])
        events.append(event)
        tg = g_back + rng.uniform(0.2, 0.8)
        tr = r_back + rng.uniform(0.2, 0.8)
    duration = min(60.0, max(15.0 if quick else 30.0, max(tg, tr) + rng.uniform(2.0, 8.0)))
    g_solo.fill(tg, duration)
    r_solo.fill(tr, duration)
    majority = max(set(directions), key=directions.count) if directions else "ltr"
    return render_episode(
        "handover",
        name,
        (giver, receiver),
        duration,
        clip_windows(windows, duration),
        rng,
        noise,
        reaching=giver.name,
        metadata={"direction": majority},
        events=events,
    )
