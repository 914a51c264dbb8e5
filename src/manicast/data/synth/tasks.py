"""Episode scripts of the three CoMaD tasks: reactive stirring, handover, table setting (paper, appendix).

Each script places two :class:`~manicast.data.synth.actor.Actor` s in the scene of
:mod:`manicast.world`, schedules what they do, renders them, adds mocap artefacts and returns
an :class:`~manicast.data.episode.Episode` in CoMaD's form (25 markers, 120 Hz, world frame) with its
annotations, plus the ground-truth event times.

As in CoMaD, most of a stirring or handover episode is **solo work** (chopping, fetching from a bowl,
scraping the board, pauses, glances), and the interactions are short, rare and abrupt:

* **Reactive stirring**: the partner stirs; the human-side person reaches into the pot about three times
  to add vegetables (sometimes hesitating half-way, sometimes with both hands, with dwell times that
  vary), and now and then starts a reach and aborts it, which is not annotated. The stirrer reacts to
  each reach by pulling the ladle back and resumes afterwards.
* **Handover**: the human-side person picks an object up and hands it to the partner about three times, at
  a different place each time; the partner reaches out to meet it, takes it and puts it down.
* **Table setting**: both move objects over the shared table all the time, often close to each other, and
  yield when the other's hand is where they want to go.

Transition windows are whole seconds, as a human annotator marks them: from a little before the reach
starts to a little after the hand is back. Long stirring interactions are sometimes annotated as two
windows (arrival, departure), as in the released files.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from manicast import world as scene
from manicast.conventions import MOCAP_RATE_HZ
from manicast.data.episode import Episode, PersonTrack, TransitionWindow
from manicast.data.synth.actor import Actor
from manicast.data.synth.anthropometry import Person
from manicast.data.synth.body import Skeleton
from manicast.data.synth.mocap import MocapNoise, apply_mocap_artifacts
from manicast.data.synth.motion import Point, chop_overlay, circle_overlay, shake_overlay, wipe_overlay
from manicast.skeleton import COMAD_MARKERS


@dataclass
class GeneratedEpisode:
    """A generated episode and what only the generator knows about it.

    Attributes:
        episode: the CoMaD-form episode (noisy markers, dropouts as missing, annotations).
        skeletons: person name -> the clean solved skeleton (joint centres), for checks.
        clean_markers: person name -> ``(F, 25, 3)`` markers before mocap noise, metres.
        events: ground-truth interaction events (times in seconds, positions in metres).
    """

    episode: Episode
    skeletons: dict[str, Skeleton]
    clean_markers: dict[str, np.ndarray]
    events: list[dict[str, Any]] = field(default_factory=list)


# --------------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------------


def _uniform_in(rng: np.random.Generator, box: tuple[Point, Point]) -> np.ndarray:
    low, high = (np.asarray(b, dtype=np.float64) for b in box)
    return rng.uniform(low, high)


def _facing(side: str) -> tuple[float, float]:
    """Unit (forward x, lateral-left y) signs in the world for a side's local frame."""
    return (1.0, 1.0) if side == "human" else (-1.0, -1.0)


def _local(side: str, origin: Point, forward: float, left: float, up: float = 0.0) -> np.ndarray:
    """World point ``origin`` + an offset given in the person's frame (forward, left, up), metres."""
    fx, ly = _facing(side)
    o = np.asarray(origin, dtype=np.float64)
    return o + np.array([fx * forward, ly * left, up])


def _dominant(actor: Actor) -> str:
    return "R" if actor.person.style.handedness > 0 else "L"


def _other(side: str) -> str:
    return "L" if side == "R" else "R"


def annotate_window(
    rng: np.random.Generator,
    onset: float,
    back: float,
    duration: float,
    lead: tuple[float, float] = (0.1, 0.9),
) -> TransitionWindow:
    """A whole-second window around ``[onset, back]`` seconds, as an annotator would mark it.

    The start is taken a little before the onset, the end a little after the hand is back, then both are
    rounded to whole seconds; the window stays inside ``[0, floor(duration)]``.
    """
    start = max(0.0, math.floor(onset - rng.uniform(*lead) + 0.5))
    end: float = min(math.floor(duration), math.floor(back + rng.uniform(0.0, 0.8) + 0.5))
    end = max(end, start + 1.0)
    return TransitionWindow(float(start), float(end))


class SoloWork:
    """Fills time with a person's own cooking work at their station (what happens between interactions).

    Activities: chopping bouts (knife hand strokes at 2-4 Hz while the other hand holds the food),
    pauses, fetching from the bowl, scraping the board, shifting hands, glances at the partner.

    Args:
        actor: who works.
        side: ``"human"`` or ``"partner"`` (which station).
        rng: random stream.
        partner_head: where the partner's head is (for glances), metres.
    """

    def __init__(self, actor: Actor, side: str, rng: np.random.Generator, partner_head: Point):
        self.actor = actor
        self.side = side
        self.rng = rng
        self.station = scene.STATIONS[side]
        self.partner_head = np.asarray(partner_head, dtype=np.float64)
        self.knife = _dominant(actor)
        self.holder = _other(self.knife)
        hand_sign = 1.0 if self.knife == "R" else -1.0
        self.knife_home = _local(side, self.station.board, 0.0, -hand_sign * 0.07, 0.04)
        self.holder_home = _local(side, self.station.board, 0.01, hand_sign * 0.08, 0.0)

    def _rest(self, hand: str) -> np.ndarray:
        return np.asarray(
            self.station.rest_left if hand == "L" else self.station.rest_right, dtype=np.float64
        )

    def fill(self, t0: float, t1: float) -> float:
        """Schedule solo work over ``[t0, t1]`` seconds; returns the time it ends (``<= t1``)."""
        a, rng = self.actor, self.rng
        t = max(t0, a.free_at["L"], a.free_at["R"])
        while t < t1 - 0.4:
            left = t1 - t
            choice = rng.choice(
                ["chop", "pause", "fetch", "scrape", "shift", "glance", "wipe"],
                p=[0.34, 0.18, 0.14, 0.1, 0.1, 0.07, 0.07],
            )
            if choice == "chop" and left > 1.6:
                t = self._chop(t, min(left, rng.uniform(1.2, 5.5)))
            elif choice == "fetch" and left > 2.6:
                t = self._fetch(t)
            elif choice == "scrape" and left > 1.8:
                t = self._scrape(t)
            elif choice == "shift" and left > 1.0:
                t = self._shift(t)
            elif choice == "wipe" and left > 2.5:
                t = self._wipe(t, min(left - 0.8, rng.uniform(1.5, 4.0)))
            elif choice == "glance" and left > 1.2:
                t = self._glance(t, min(left, rng.uniform(0.8, 2.0)))
            else:
                t = t + min(left, rng.uniform(0.3, 2.0))  # a pause: hands stay where they are
        return t

    def to_work_pose(self, t: float) -> float:
        """Bring both hands to the board (knife and holding hand); returns the arrival time."""
        a, rng = self.actor, self.rng
        end = t
        for hand, home in ((self.knife, self.knife_home), (self.holder, self.holder_home)):
            jitter = rng.normal(0.0, 0.012, 3) * np.array([1, 1, 0.3])
            if np.linalg.norm(a.position(hand) - home) > 0.03:
                end = max(end, a.reach(hand, home + jitter, t + rng.uniform(0.0, 0.15), tolerance=0.03))
        return end

    def _chop(self, t: float, duration: float) -> float:
        a, rng = self.actor, self.rng
        start = self.to_work_pose(t)
        end = start + duration
        freq = rng.uniform(1.5, 3.2)
        amp = rng.uniform(0.015, 0.04)
        a.overlay(self.knife, start, end, chop_overlay(rng, amp, freq, (0.0, 0.0, 0.0)), fade=0.2)
        # The holding hand creeps back along the food, the knife follows it.
        creep = (
            _local(self.side, np.zeros(3), -0.0, 1.0, 0.0)
            * (0.012 * duration)
            * (1 if self.holder == "L" else -1)
        )
        a.reach(
            self.holder,
            a.position(self.holder) + creep,
            start + 0.1,
            duration=max(0.3, duration - 0.2),
            look=False,
        )
        a.reach(
            self.knife,
            a.position(self.knife) + creep,
            start + 0.2,
            duration=max(0.3, duration - 0.3),
            look=False,
        )
        a.look_at(self.station.board, start - 0.2)
        return end + rng.uniform(0.0, 0.3)

    def _fetch(self, t: float) -> float:
        a, rng = self.actor, self.rng
        # The hand on the bowl's side of the body fetches (the other one only now and then).
        _, ly = _facing(self.side)
        bowl_side = "L" if (self.station.bowl[1] - self.actor.pelvis.start[1]) * ly > 0 else "R"
        hand = bowl_side if rng.random() < 0.85 else _other(bowl_side)
        bowl = np.asarray(self.station.bowl) + rng.normal(0.0, 0.02, 3) * np.array([1, 1, 0.3])
        arrive = a.reach(hand, bowl, t, tolerance=0.04, lift=rng.uniform(0.02, 0.06))
        a.pitch_hand(hand, 0.6, arrive - 0.2)
        grasp = arrive + rng.uniform(0.25, 0.7)
        a.pitch_hand(hand, 0.1, grasp)
        drop = _local(self.side, self.station.board, rng.uniform(-0.04, 0.04), rng.uniform(-0.05, 0.05), 0.05)
        back = a.reach(hand, drop, grasp, tolerance=0.04, lift=rng.uniform(0.02, 0.05))
        if rng.random() < 0.5:
            a.overlay(
                hand,
                back,
                back + rng.uniform(0.3, 0.7),
                shake_overlay(rng, 0.01, rng.uniform(3, 5)),
                fade=0.1,
            )
        return back + rng.uniform(0.3, 0.8)

    def _scrape(self, t: float) -> float:
        a, rng = self.actor, self.rng
        start = self.to_work_pose(t)
        edge = _local(
            self.side, self.station.board, rng.uniform(-0.05, 0.03), rng.uniform(-0.14, -0.08), 0.02
        )
        if self.knife == "L":
            edge = _local(
                self.side, self.station.board, rng.uniform(-0.05, 0.03), rng.uniform(0.08, 0.14), 0.02
            )
        home = a.position(self.knife)
        t_mid = a.reach(self.knife, edge, start, tolerance=0.05, look=True)
        t_back = a.reach(self.knife, home, t_mid + rng.uniform(0.05, 0.2), tolerance=0.04, look=False)
        if rng.random() < 0.5:
            t_mid = a.reach(self.knife, edge, t_back + 0.05, tolerance=0.05, look=False)
            t_back = a.reach(self.knife, home, t_mid + 0.1, tolerance=0.04, look=False)
        return t_back + rng.uniform(0.1, 0.5)

    def _wipe(self, t: float, duration: float) -> float:
        """Wipe the table beside the board with the free hand (a cloth), then put the hand back."""
        a, rng = self.actor, self.rng
        hand = self.holder
        spot = _local(
            self.side, self.station.board, rng.uniform(-0.05, 0.1), 0.22 if hand == "L" else -0.22, -0.03
        )
        home = a.position(hand)
        start = a.reach(hand, spot, t, tolerance=0.06)
        direction = (
            _local(self.side, np.zeros(3), 0.0, 1.0, 0.0)
            if rng.random() < 0.5
            else _local(self.side, np.zeros(3), 1.0, 0.0, 0.0)
        )
        a.overlay(
            hand,
            start,
            start + duration,
            wipe_overlay(rng, rng.uniform(0.05, 0.12), rng.uniform(0.8, 1.6), direction),
            fade=0.3,
        )
        return a.reach(hand, home, start + duration, tolerance=0.04, look=False) + rng.uniform(0.1, 0.4)

    def _shift(self, t: float) -> float:
        a, rng = self.actor, self.rng
        hand = "L" if rng.random() < 0.5 else "R"
        if rng.random() < 0.5:
            target = self._rest(hand) + rng.normal(0, 0.02, 3) * np.array([1, 1, 0.2])
        else:
            target = a.position(hand) + rng.normal(0, 0.06, 3) * np.array([1, 1, 0.3])
            target[2] = max(target[2], scene.TABLE_TOP_Z + 0.05)
        return a.reach(hand, target, t, tolerance=0.05, look=False) + rng.uniform(0.0, 0.5)

    def _glance(self, t: float, duration: float) -> float:
        a = self.actor
        a.look_at(self.partner_head, t)
        a.look_at(self.station.board, t + duration - 0.3)
        return t + duration


def _render_episode(
    task: str,
    name: str,
    actors: Sequence[Actor],
    duration: float,
    windows: list[TransitionWindow],
    rng: np.random.Generator,
    noise: MocapNoise,
    *,
    reaching: str | None,
    metadata: dict[str, Any],
    events: list[dict[str, Any]],
) -> GeneratedEpisode:
    num_frames = int(round(duration * MOCAP_RATE_HZ))
    if metadata.get("all_transition"):
        windows = [TransitionWindow(0.0, num_frames / MOCAP_RATE_HZ)]
    persons, skeletons, clean = {}, {}, {}
    for actor in actors:
        rendered = actor.render(num_frames, MOCAP_RATE_HZ)
        positions, missing = apply_mocap_artifacts(rendered.markers, rng, MOCAP_RATE_HZ, noise)
        persons[actor.name] = PersonTrack(positions=positions, missing=missing)
        skeletons[actor.name] = rendered.skeleton
        clean[actor.name] = rendered.markers
    episode = Episode(
        persons=persons,
        joint_names=COMAD_MARKERS,
        rate_hz=MOCAP_RATE_HZ,
        transitions=windows,
        task=task,
        name=name,
        reaching_person=reaching,
        metadata=metadata,
    )
    return GeneratedEpisode(episode=episode, skeletons=skeletons, clean_markers=clean, events=events)


def _place(people: tuple[Person, Person], human_index: int, rng: np.random.Generator) -> tuple[Actor, Actor]:
    """Actors on the human side and the partner side (stance jittered by a few centimetres)."""
    human_p, partner_p = people[human_index], people[1 - human_index]
    hs = np.asarray(scene.HUMAN_STANCE) + rng.normal(0.0, 0.02, 2)
    ps = np.asarray(scene.PARTNER_STANCE) + rng.normal(0.0, 0.02, 2)
    h_station, p_station = scene.STATIONS["human"], scene.STATIONS["partner"]
    human = Actor(
        human_p,
        hs,
        scene.HUMAN_YAW + rng.normal(0, 0.04),
        {"L": h_station.rest_left, "R": h_station.rest_right},
        rng,
    )
    partner = Actor(
        partner_p,
        ps,
        scene.PARTNER_YAW + rng.normal(0, 0.04),
        {"L": p_station.rest_left, "R": p_station.rest_right},
        rng,
    )
    return human, partner


def _head_of(actor: Actor) -> np.ndarray:
    p = actor.pelvis.start
    return np.array([p[0], p[1], actor.person.body.height * 0.93])


def _clip_windows(windows: list[TransitionWindow], duration: float) -> list[TransitionWindow]:
    """Windows cut to the episode's last whole second (a window that would start there is left out)."""
    last = math.floor(duration)
    return [TransitionWindow(w.start_s, min(w.end_s, last)) for w in windows if w.start_s + 1.0 <= last]


def _event_times(
    rng: np.random.Generator,
    count: int,
    first: tuple[float, float],
    gap: tuple[float, float],
    lengths: Point,
    latest: float,
) -> list[float]:
    """Start times of ``count`` interactions of the given ``lengths`` (s), spaced by random gaps (s).

    Gaps shrink (to no less than the smallest allowed gap) so that the last interaction starts by
    ``latest`` seconds; interactions that still do not fit are left out.
    """
    t0 = rng.uniform(*first)
    gaps = rng.uniform(*gap, size=max(count - 1, 0))
    busy = float(np.sum(lengths[: count - 1]))
    if count > 1 and t0 + busy + gaps.sum() > latest:
        room = max(latest - t0 - busy, 0.0)
        gaps = np.maximum(gaps * room / gaps.sum(), gap[0])
    times = [t0]
    for k in range(1, count):
        times.append(times[-1] + lengths[k - 1] + gaps[k - 1])
    return [t for t in times if t <= latest]


# --------------------------------------------------------------------------------------------------
# Reactive stirring
# --------------------------------------------------------------------------------------------------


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
    starts = _event_times(rng, n_reach, first, gap, lengths, latest=(11.0 if quick else 50.0))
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
    hand = _dominant(reacher)
    target = _uniform_in(rng, scene.POT_DROP_ZONE)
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
    hands = [_dominant(reacher)] if u < 0.7 else ([_other(_dominant(reacher))] if u < 0.85 else ["L", "R"])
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
    reacher, stirrer_actor = _place(people, human_index, rng)
    solo = SoloWork(reacher, "human", rng, _head_of(stirrer_actor))
    pot = np.asarray(scene.POT_CENTER)
    stir_hand = _dominant(stirrer_actor)
    free_hand = _other(stir_hand)
    handle = pot + np.array([0.0, 0.17 if free_hand == "R" else -0.17, 0.12])
    stirrer = _Stirrer(stirrer_actor, stir_hand, free_hand, handle)
    long_reach, dwell, starts = _stirring_plan(rng, quick)
    # The stirrer starts stirring at once; its other hand holds the pot handle or rests.
    stirrer_actor.start_at(stir_hand, np.asarray(scene.STIR_CENTER))
    stirrer_actor.gaze_start(pot + np.array([0, 0, 0.1]))
    if rng.random() < 0.6:
        stirrer_actor.start_at(free_hand, handle)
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
    _stirring_background(
        stirrer_actor, rng, stir_hand, free_hand, handle, duration, stirrer.breaks, pot, _head_of(reacher)
    )
    return _render_episode(
        "reactive_stirring",
        name,
        (reacher, stirrer_actor),
        duration,
        _clip_windows(windows, duration),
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
            scoop = _local(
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
    target = _uniform_in(rng, scene.POT_DROP_ZONE)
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
    stirrer: Actor,
    rng: np.random.Generator,
    stir_hand: str,
    free_hand: str,
    handle: np.ndarray,
    duration: float,
    breaks: list[tuple[float, float]],
    pot: np.ndarray,
    partner_head: np.ndarray,
) -> None:
    """Stirring overlays between the reaction breaks, with the stirrer's own variations."""
    breaks = sorted(breaks)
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


# --------------------------------------------------------------------------------------------------
# Handover
# --------------------------------------------------------------------------------------------------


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
    hand = _dominant(giver)
    back = giver.aborted_reach(
        hand, _uniform_in(rng, scene.HANDOVER_ZONE), t_abort, fraction=rng.uniform(0.25, 0.5)
    )
    events.append({"kind": "aborted_reach", "person": giver.name, "start_s": t_abort, "end_s": back})
    return back + rng.uniform(0.3, 0.8)


def _giver_offers(giver: Actor, receiver: Actor, onset: float, rng: np.random.Generator) -> _Offer:
    """Giver: reach, grasp, carry to the handover spot (sometimes pausing to get attention)."""
    pick = _uniform_in(rng, scene.HANDOVER_PICK_ZONE)
    g_hand = "R" if pick[1] < 0.05 else "L"
    if rng.random() < 0.15:
        g_hand = _other(g_hand)
    spot = _uniform_in(rng, scene.HANDOVER_ZONE)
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
    giver.look_at(_head_of(receiver), carry)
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
    place = _uniform_in(rng, scene.HANDOVER_PLACE_ZONE)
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
    giver, receiver = _place(people, human_index, rng)
    g_solo = SoloWork(giver, "human", rng, _head_of(receiver))
    r_solo = SoloWork(receiver, "partner", rng, _head_of(giver))
    n = 2 if quick else int(rng.choice([2, 3, 4], p=[0.08, 0.78, 0.14]))
    first = (1.0, 3.0) if quick else (0.5, 5.0)
    gap = (3.0, 6.0) if quick else (7.0, 20.0)
    starts = _event_times(rng, n, first, gap, [5.5] * n, latest=(9.0 if quick else 48.0))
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
    return _render_episode(
        "handover",
        name,
        (giver, receiver),
        duration,
        _clip_windows(windows, duration),
        rng,
        noise,
        reaching=giver.name,
        metadata={"direction": majority},
        events=events,
    )


# --------------------------------------------------------------------------------------------------
# Table setting
# --------------------------------------------------------------------------------------------------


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
    _, ly = _facing(side)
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
    idle = _other(hand)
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
        other = _other(hand)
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
    actors = _place(people, human_index, rng)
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
    return _render_episode(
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


class EpisodeScript(Protocol):
    """The script of one task's episodes (:data:`EPISODE_SCRIPTS`).

    Args:
        people: the two participants.
        name: episode name (``<task>_<i>``).
        rng: the episode's random stream.
        human_index: which of ``people`` stands on the human side (reaches, gives).
        noise: mocap artefacts.
        quick: a short episode for tests.
    """

    def __call__(
        self,
        people: tuple[Person, Person],
        name: str,
        rng: np.random.Generator,
        *,
        human_index: int,
        noise: MocapNoise,
        quick: bool = False,
    ) -> GeneratedEpisode:
        """Generate one episode."""
        ...


#: Task name (:data:`~manicast.conventions.TASK_NAMES`) -> the script that generates its episodes.
EPISODE_SCRIPTS: dict[str, EpisodeScript] = {
    "reactive_stirring": stirring_episode,
    "handover": handover_episode,
    "table_setting": table_setting_episode,
}
