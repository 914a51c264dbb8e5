"""Event segments: the spans of an episode a closed loop simulates when it runs around interactions.

Each task finds its interactions in the recording (reaches into the pot, handovers) and hands their
spans to :func:`event_segments`, which pads them by the settings' ``pre_s`` / ``post_s`` (seconds),
clips them to the episode and merges the overlapping ones.
"""

from __future__ import annotations

from typing import Protocol

from manicast.data.episode import Episode

#: A simulated span ``(start_s, end_s)`` in seconds; ``end_s`` None: until the episode's end.
Segment = tuple[float, float | None]


class SegmentSettings(Protocol):
    """What the tasks' segment finders read (:class:`~manicast.sim.evaluate.PlanEvalConfig` has it).

    Attributes:
        pre_s: simulated time before an interaction, seconds.
        post_s: simulated time after it, seconds.
        table_window_s: table-setting time simulated per episode, seconds.
    """

    @property
    def pre_s(self) -> float: ...  # noqa: D102
    @property
    def post_s(self) -> float: ...  # noqa: D102
    @property
    def table_window_s(self) -> float: ...  # noqa: D102


def last_frame_s(episode: Episode) -> float:
    """Time of the episode's last frame, seconds (its duration less one frame)."""
    return episode.duration_s - 1.0 / episode.rate_hz


def merge_spans(spans: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Overlapping or touching spans ``(start_s, end_s)`` merged, in time order."""
    out: list[tuple[float, float]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def event_segments(
    spans: list[tuple[float, float]], duration_s: float, settings: SegmentSettings
) -> list[Segment]:
    """Interaction spans padded by ``pre_s`` / ``post_s``, clipped to ``[0, duration_s]``, merged.

    Returns:
        The segments; the whole episode ``[(0.0, None)]`` when there is no interaction.
    """
    padded = [(max(0.0, a - settings.pre_s), min(duration_s, b + settings.post_s)) for a, b in spans]
    return list(merge_spans(padded)) or [(0.0, None)]
