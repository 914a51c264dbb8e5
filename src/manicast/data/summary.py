"""Statistics of episodes: what ``manicast data info`` prints, as data other code can reuse.

Transition seconds are the sum of the annotated window lengths (overlaps counted twice, as the
paper's "windows of 6.0 s on average" counts them); the transition share of frames is the union
(a frame inside any window). Windows at the model rate are cut with :func:`make_windows` and the
paper's protocol (:class:`WindowConfig` defaults: 25 Hz, 10 in, 25 out, stride 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from manicast.data.episode import Episode
from manicast.data.windows import WindowConfig, make_windows


@dataclass(frozen=True)
class EpisodeSummary:
    """Statistics of one episode.

    Attributes:
        name: episode name.
        source: file it was read from, or None.
        task: task name, or None.
        split: ``metadata["split"]``, or None.
        persons: person names.
        objects: names of object tracks (e.g. a handed baton).
        reaching_person: the annotated reaching person, or None.
        frames: frames ``F``.
        duration_s: ``F / rate_hz`` in seconds.
        rate_hz: frame rate in Hz.
        joints: joints or markers per person ``M``.
        missing_percent: % of (person, frame, joint) entries that are missing.
        window_joints_missing_percent: the same over the joints a window needs (the forecast joints
            and the waist), or None when the episode lacks some of them.
        transition_windows: annotated transition windows.
        transition_s: sum of their lengths in seconds.
        transition_frames_percent: % of frames inside at least one window.
        all_transition: the whole episode counts as transition (table setting in the release).
        model_rate_hz: rate of the forecasting windows in Hz.
        windows: forecasting windows at ``model_rate_hz`` over all persons (None: joints lacking).
        transition_model_windows: those of them that are transition windows.
        dropped_missing: windows dropped because they touch a missing joint.
        reading: how the file was read where the reader detects it (BVH): ``convention``,
            ``length_unit``, ``length_scale_m``, ``arm_length_m``, ``up_axis`` and ``detected`` (which
            of them were detected rather than given); None for other formats.
    """

    name: str
    source: str | None
    task: str | None
    split: str | None
    persons: tuple[str, ...]
    objects: tuple[str, ...]
    reaching_person: str | None
    frames: int
    duration_s: float
    rate_hz: float
    joints: int
    missing_percent: float
    window_joints_missing_percent: float | None
    transition_windows: int
    transition_s: float
    transition_frames_percent: float
    all_transition: bool
    model_rate_hz: float
    windows: int | None
    transition_model_windows: int | None
    dropped_missing: int | None
    reading: dict | None = None


#: Episode metadata keys that say how a file was read (BVH), as ``reading`` names them.
_READING_KEYS = {
    "convention": "convention",
    "length_unit": "length_unit",
    "length_scale_m": "length_scale_m",
    "arm_length_m": "arm_length_m",
    "source_up_axis": "up_axis",
    "detected": "detected",
}


def _reading(episode: Episode) -> dict | None:
    if "convention" not in episode.metadata:
        return None
    return {out: episode.metadata[key] for key, out in _READING_KEYS.items() if key in episode.metadata}


def readings_total(rows: Sequence[EpisodeSummary]) -> list[dict]:
    """Episodes per distinct way of reading (convention, unit, up axis, what was detected), by count.

    Each entry has the range ``[min, max]`` of its episodes' arm lengths in metres.
    """
    groups: dict[tuple, list[float]] = {}
    for r in rows:
        if r.reading is not None:
            key = (
                r.reading["convention"],
                r.reading["length_unit"],
                r.reading["up_axis"],
                tuple(r.reading["detected"]),
            )
            groups.setdefault(key, []).append(float(r.reading.get("arm_length_m", float("nan"))))
    return [
        {
            "convention": c,
            "length_unit": u,
            "up_axis": a,
            "detected": list(d),
            "episodes": len(arms),
            "arm_length_m": [min(arms), max(arms)],
        }
        for (c, u, a, d), arms in sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0]))
    ]


@dataclass(frozen=True)
class DataSummary:
    """Statistics of a set of episodes (a file or a directory) and their totals.

    Attributes:
        path: what was read, or None.
        format: its format (see :data:`manicast.data.io.FORMATS`), or None.
        episodes: one :class:`EpisodeSummary` per episode, in reading order.
        total: totals over all episodes (same keys as an episode where a sum or a frame-weighted
            mean makes sense; ``persons`` is the set of names).
    """

    path: str | None
    format: str | None
    episodes: tuple[EpisodeSummary, ...]
    total: dict

    def to_dict(self) -> dict:
        """A JSON-serialisable dict (what ``data info --json`` prints)."""
        return {
            "path": self.path,
            "format": self.format,
            "episodes": [
                asdict(e) | {"persons": list(e.persons), "objects": list(e.objects)} for e in self.episodes
            ],
            "total": self.total,
        }


def _percent(mask: np.ndarray) -> float:
    return 100.0 * float(mask.mean()) if mask.size else 0.0


def summarize_episode(episode: Episode, config: WindowConfig | None = None) -> EpisodeSummary:
    """Statistics of one episode; windows are cut with ``config`` (default: the paper's protocol)."""
    config = config or WindowConfig()
    missing = np.stack([t.missing for t in episode.persons.values()])  # (P, F, M)
    wanted = (*config.joints, config.waist)
    has_joints = set(wanted) <= set(episode.joint_names)
    windows = transition = dropped = None
    window_missing = None
    if has_joints:
        index = [episode.joint_names.index(j) for j in wanted]
        window_missing = _percent(missing[:, :, index])
        cut = make_windows(episode, config)
        windows, transition, dropped = len(cut), cut.num_transition, cut.dropped_missing
    return EpisodeSummary(
        name=episode.name,
        source=episode.source,
        task=episode.task,
        split=episode.metadata.get("split"),
        persons=tuple(episode.person_names),
        objects=tuple(episode.objects),
        reaching_person=episode.reaching_person,
        frames=episode.num_frames,
        duration_s=episode.duration_s,
        rate_hz=episode.rate_hz,
        joints=len(episode.joint_names),
        missing_percent=_percent(missing),
        window_joints_missing_percent=window_missing,
        transition_windows=len(episode.transitions),
        transition_s=float(sum(w.duration_s for w in episode.transitions)),
        transition_frames_percent=_percent(episode.transition_mask()),
        all_transition=bool(episode.metadata.get("all_transition", False)),
        model_rate_hz=config.model_rate_hz,
        windows=windows,
        transition_model_windows=transition,
        dropped_missing=dropped,
        reading=_reading(episode),
    )


def _weighted(values: Sequence[float | None], weights: Sequence[float]) -> float | None:
    pairs = [(v, w) for v, w in zip(values, weights, strict=True) if v is not None]
    total = sum(w for _, w in pairs)
    return sum(v * w for v, w in pairs) / total if pairs and total else None


def _sum(values: Sequence[int | None]) -> int | None:
    known = [v for v in values if v is not None]
    return sum(known) if known else None


def summarize(
    episodes: Sequence[Episode],
    *,
    path: str | None = None,
    format: str | None = None,
    config: WindowConfig | None = None,
) -> DataSummary:
    """Statistics of each episode and their totals (frame-weighted percentages)."""
    rows = tuple(summarize_episode(e, config) for e in episodes)
    frames = [r.frames for r in rows]
    entries = [r.frames * len(r.persons) * r.joints for r in rows]
    total = {
        "episodes": len(rows),
        "persons": sorted({p for r in rows for p in r.persons}),
        "frames": sum(frames),
        "duration_s": sum(r.duration_s for r in rows),
        "rate_hz": sorted({r.rate_hz for r in rows}),
        "missing_percent": _weighted([r.missing_percent for r in rows], entries),
        "window_joints_missing_percent": _weighted(
            [r.window_joints_missing_percent for r in rows],
            [f * len(r.persons) for f, r in zip(frames, rows, strict=True)],
        ),
        "transition_windows": sum(r.transition_windows for r in rows),
        "transition_s": sum(r.transition_s for r in rows),
        "transition_frames_percent": _weighted([r.transition_frames_percent for r in rows], frames),
        "windows": _sum([r.windows for r in rows]),
        "transition_model_windows": _sum([r.transition_model_windows for r in rows]),
        "dropped_missing": _sum([r.dropped_missing for r in rows]),
        "readings": readings_total(rows),
    }
    return DataSummary(path=path, format=format, episodes=rows, total=total)
