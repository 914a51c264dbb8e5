"""One CoMaD episode file with its annotations: task, split, transition windows, reaching person."""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from manicast.conventions import MOCAP_RATE_HZ, TASK_NAMES
from manicast.data.comad.annotations import (
    ALL_TRANSITION_TASK,
    SPLITS,
    TaskAnnotations,
    check_windows,
    load_annotations,
    resolve_person_name,
)
from manicast.data.comad.parse import check_up_axis, read_comad_tracks
from manicast.data.episode import Episode, PersonTrack, TransitionWindow
from manicast.data.plausibility import check_episode
from manicast.errors import DataError
from manicast.skeleton import COMAD_MARKERS

logger = logging.getLogger(__name__)

_STEM = re.compile(r"(?P<task>[A-Za-z][A-Za-z_]*?)_(?P<index>\d+)")


def infer_task(path: str | Path) -> str | None:
    """Task of an episode file, or None.

    ``<task>/<split>/<file>.json`` gives ``<task>`` when it is a release task or the file name starts
    with it (``pouring/test/pouring_3.json``); otherwise a file name ``<task>_<n>.json`` of a release
    task does (``handover_3.json``).
    """
    path = Path(path)
    if path.parent.name in SPLITS:
        task = path.parent.parent.name
        if task in TASK_NAMES or (task and path.stem.startswith(f"{task}_")):
            return task
    match = _STEM.fullmatch(path.stem)
    return match.group("task") if match and match.group("task") in TASK_NAMES else None


def infer_split(path: str | Path) -> str | None:
    """Split of an episode file from its directory (``.../<split>/<file>``), or None."""
    parent = Path(path).parent.name
    return parent if parent in SPLITS else None


def _annotation_dirs(path: Path) -> list[Path]:
    """Where annotation files of an episode file may live: its directory, task directory, root."""
    dirs = [path.parent]
    if path.parent.name in SPLITS:
        dirs += [path.parent.parent, path.parent.parent.parent]
    return dirs


def build_episode(
    path: Path,
    tracks: dict[str, PersonTrack],
    *,
    task: str | None,
    split: str | None,
    annotations: TaskAnnotations,
    transitions: Sequence[TransitionWindow] | None,
    reaching_person: str | None,
) -> Episode:
    """Attach annotations to the tracks of one episode file (``transitions``/``reaching_person`` win)."""
    num_frames = next(iter(tracks.values())).num_frames
    metadata: dict[str, Any] = {}
    if split is not None:
        metadata["split"] = split
    entry = annotations.transitions.get(path.name) if annotations.transitions is not None else None
    if entry is not None and entry.direction is not None:
        metadata["direction"] = entry.direction
    windows = _windows(path, task, annotations, transitions, num_frames / MOCAP_RATE_HZ, metadata)
    if reaching_person is not None:
        if reaching_person not in tracks:
            raise DataError(
                path, "reaching_person", f"not a person of the episode {sorted(tracks)}", reaching_person
            )
        resolved: str | None = reaching_person
    else:
        resolved = _annotated_reaching_person(path, list(tracks), annotations, metadata)
    return check_episode(
        Episode(
            persons=tracks,
            joint_names=COMAD_MARKERS,
            rate_hz=MOCAP_RATE_HZ,
            transitions=windows,
            task=task,
            name=path.stem,
            source=str(path),
            reaching_person=resolved,
            metadata=metadata,
        )
    )


def _windows(
    path: Path,
    task: str | None,
    annotations: TaskAnnotations,
    transitions: Sequence[TransitionWindow] | None,
    duration_s: float,
    metadata: dict[str, Any],
) -> list[TransitionWindow]:
    """The episode's transition windows: given, annotated, the whole episode (table setting) or none."""
    entry = annotations.transitions.get(path.name) if annotations.transitions is not None else None
    if transitions is not None:
        windows = list(transitions)
        check_windows(windows, duration_s, path=path, field="transitions")
        return windows
    if entry is not None:
        windows = list(entry.windows)
        check_windows(windows, duration_s, path=annotations.transitions_path, field=f"{path.name}.timestamps")
        return windows
    if task == ALL_TRANSITION_TASK:
        metadata["all_transition"] = True
        return [TransitionWindow(0.0, duration_s)]
    if annotations.transitions is not None:
        logger.warning(
            "%s: no entry for %s; the episode has no transition windows",
            annotations.transitions_path,
            path.name,
        )
    return []


def _annotated_reaching_person(
    path: Path, persons: list[str], annotations: TaskAnnotations, metadata: dict[str, Any]
) -> str | None:
    """The reaching person the transitions and metadata files name (they must agree), or None."""
    entry = annotations.transitions.get(path.name) if annotations.transitions is not None else None
    candidates = []
    if entry is not None and entry.name is not None:
        candidates.append((entry.name, annotations.transitions_path, f"{path.name}.name"))
    if annotations.reaching is not None and path.name in annotations.reaching:
        candidates.append(
            (annotations.reaching[path.name], annotations.reaching_path, f"{path.name}.reaching_human")
        )
    resolved = None
    for name, source, field in candidates:
        person = resolve_person_name(name, persons, path=source, field=field)
        if resolved is not None and person != resolved:
            raise DataError(
                source, field, f"contradicts the transitions file, which names {resolved!r}", name
            )
        resolved = person
        if person != name:
            metadata["reaching_person_annotated"] = name
    return resolved


def read_tracks(
    path: Path, up_axis: str, marker_order: tuple[str, ...], cache: bool
) -> dict[str, PersonTrack]:
    """The persons of one file, through the binary cache when asked."""
    if not cache:
        return read_comad_tracks(path, up_axis=up_axis, marker_order=marker_order)
    from manicast.data.cache import read_tracks_cached  # the cache module imports this one

    return read_tracks_cached(path, up_axis=up_axis, marker_order=marker_order)


def read_comad_episode(
    path: str | Path,
    *,
    transitions: Sequence[TransitionWindow] | None = None,
    reaching_person: str | None = None,
    task: str | None = None,
    split: str | None = None,
    up_axis: str = "z",
    find_annotations: bool = True,
    cache: bool = True,
) -> Episode:
    """Read one CoMaD episode file with its annotations.

    Args:
        path: the episode ``.json`` (120 Hz, metres).
        transitions: windows in seconds; None takes them from the release's transitions file found
            beside the episode (its directory, task directory or root), if any.
        reaching_person: the reaching participant; None takes it from the annotation files.
        task: task name; None infers it from the directories or the file name (``handover_3.json``).
        split: ``"train"``/``"val"``/``"test"``; None infers it from the directory.
        up_axis: ``"z"`` (default, as the authors used the files) or ``"y"`` (Motive's native frame).
        find_annotations: look for ``mapping.json`` and the transitions/metadata files at all.
        cache: keep a binary copy of the parsed positions beside the file
            (:mod:`manicast.data.cache`) and use it while the JSON is unchanged.

    Returns:
        An :class:`Episode` of 25 markers ``(F, 25, 3)`` float32 metres, z up, at 120 Hz; ``name`` is
        the file stem and ``metadata`` holds ``split``, ``direction``, ``all_transition`` and
        ``reaching_person_annotated`` when they apply.

    Raises:
        DataError: for any bad input (see :func:`read_comad_tracks` and the module rules).
    """
    check_up_axis(up_axis)
    path = Path(path)
    task = task if task is not None else infer_task(path)
    split = split if split is not None else infer_split(path)
    annotations = load_annotations(_annotation_dirs(path), task) if find_annotations else TaskAnnotations()
    tracks = read_tracks(path, up_axis, annotations.marker_order, cache)
    return build_episode(
        path,
        tracks,
        task=task,
        split=split,
        annotations=annotations,
        transitions=transitions,
        reaching_person=reaching_person,
    )
