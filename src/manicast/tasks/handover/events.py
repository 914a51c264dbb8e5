"""Handover events from a recording: when the partner holds the object, where it changes hands.

For each annotated window: the exchange is where the partner's and the replaced person's wrists come
closest (or both hands are closest to a tracked object when the episode has one); the true handover
location is the partner's wrist there. The object counts as *in hand* (eq. 9's ``IsObjectInHand``)
once it has been picked up: from the end of the last still spell, before the exchange, nearly as far
from the location as the wrist was ever still (the pick-up; :func:`carry_start`); when there is
none, from the window's start.
"""

from __future__ import annotations

import numpy as np

from manicast.data.episode import Episode
from manicast.tasks.handover.metrics import HandoverEvent, exchange_from_hands, exchange_from_object
from manicast.tasks.handover.scene import HandoverScene
from manicast.tasks.recording import Roles, assign_roles, person_wrists, smoothed_speed
from manicast.tasks.segments import Segment, SegmentSettings, event_segments, last_frame_s
from manicast.tasks.spec import TaskInputs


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


def recorded_inputs(
    episode: Episode, roles: Roles, scene: HandoverScene, start_s: float, end_s: float | None
) -> TaskInputs:
    """The roles and every handover of the episode (the span does not restrict them)."""
    return TaskInputs(roles.partner, roles.replaced, events=tuple(handover_events(episode, roles)))


def handover_segments(episode: Episode, scene: HandoverScene, settings: SegmentSettings) -> list[Segment]:
    """Each handover from the start of its carry until ``finish_timeout_s`` after the exchange, padded."""
    events = handover_events(episode, assign_roles(episode, scene.robot_base))
    spans = [(e.start_s, e.exchange_s + scene.finish_timeout_s) for e in events]
    return event_segments(spans, last_frame_s(episode), settings)
