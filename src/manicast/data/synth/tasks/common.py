"""What the three task scripts share: the episode they return, the scene's frames, rendering, timing.

Every script places two actors at the table of :mod:`manicast.world` (:func:`place_actors`), works in
each person's own frame (:func:`local_point`, :func:`facing`, :func:`dominant_hand`), spaces its
interactions (:func:`event_times`), marks them as an annotator would (:func:`annotate_window`,
:func:`clip_windows`) and renders the actors with mocap artefacts into a CoMaD-form episode
(:func:`render_episode`, a :class:`GeneratedEpisode`). :class:`EpisodeScript` is the signature of a
script (:data:`~manicast.data.synth.tasks.EPISODE_SCRIPTS`).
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
from manicast.data.synth.motion import Point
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


def uniform_in(rng: np.random.Generator, box: tuple[Point, Point]) -> np.ndarray:
    """A point drawn uniformly in the axis-aligned ``box`` ``(low corner, high corner)``, metres."""
    low, high = (np.asarray(b, dtype=np.float64) for b in box)
    return rng.uniform(low, high)


def facing(side: str) -> tuple[float, float]:
    """Unit (forward x, lateral-left y) signs in the world for a side's local frame."""
    return (1.0, 1.0) if side == "human" else (-1.0, -1.0)


def local_point(side: str, origin: Point, forward: float, left: float, up: float = 0.0) -> np.ndarray:
    """World point ``origin`` + an offset given in the person's frame (forward, left, up), metres."""
    fx, ly = facing(side)
    o = np.asarray(origin, dtype=np.float64)
    return o + np.array([fx * forward, ly * left, up])


def dominant_hand(actor: Actor) -> str:
    """``"R"`` or ``"L"``: the actor's dominant hand (its style's handedness)."""
    return "R" if actor.person.style.handedness > 0 else "L"


def other_hand(side: str) -> str:
    """The other hand of ``"L"`` or ``"R"``."""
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


def render_episode(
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
    """Render the actors over ``duration`` s at 120 Hz, add mocap artefacts, wrap it as a CoMaD episode.

    Args:
        task: task name.
        name: episode name.
        actors: the scheduled actors (rendered in this order: the noise draws follow it).
        duration: seconds.
        windows: annotated transition windows (replaced by one whole-episode window when
            ``metadata["all_transition"]`` is set).
        rng: the episode's random stream (mocap artefacts).
        noise: mocap artefacts.
        reaching: the annotated reaching person's name, or None.
        metadata: the episode's metadata.
        events: ground-truth events.
    """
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


def place_actors(
    people: tuple[Person, Person], human_index: int, rng: np.random.Generator
) -> tuple[Actor, Actor]:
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


def head_of(actor: Actor) -> np.ndarray:
    """Where the actor's head is at the start (over the pelvis, at 0.93 of the body height), metres."""
    p = actor.pelvis.start
    return np.array([p[0], p[1], actor.person.body.height * 0.93])


def clip_windows(windows: list[TransitionWindow], duration: float) -> list[TransitionWindow]:
    """Windows cut to the episode's last whole second (a window that would start there is left out)."""
    last = math.floor(duration)
    return [TransitionWindow(w.start_s, min(w.end_s, last)) for w in windows if w.start_s + 1.0 <= last]


def event_times(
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
