"""Reactive-stirring segments: each reach of the partner into the pot, found in the recording.

A reach lasts from the first frame a partner's wrist comes within ``epsilon`` of the pot's axis
until the last one leaves it (the reference events of :mod:`manicast.tasks.stirring.metrics`), or
until the end of the recording.
"""

from __future__ import annotations

import numpy as np

from manicast.data.episode import Episode
from manicast.tasks.recording import assign_roles, person_wrists
from manicast.tasks.segments import Segment, SegmentSettings, event_segments, last_frame_s
from manicast.tasks.stirring.metrics import reference_events
from manicast.tasks.stirring.scene import StirringScene, pot_distance


def stirring_segments(episode: Episode, scene: StirringScene, settings: SegmentSettings) -> list[Segment]:
    """Each reach into the pot, padded by ``settings.pre_s`` / ``post_s`` seconds and merged."""
    duration = last_frame_s(episode)
    partner = assign_roles(episode, scene.robot_base).partner
    wrists = person_wrists(episode, partner)  # (F, 2, 3)
    near = np.asarray((pot_distance(wrists, scene.pot_center) <= scene.epsilon).any(axis=1))
    events = reference_events(episode.times_s(), near)
    spans = [(e.stop_s, duration if e.restart_s is None else e.restart_s) for e in events]
    return event_segments(spans, duration, settings)
