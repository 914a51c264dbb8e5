"""Writing episodes in the CoMaD format, losslessly: ``read(write(episode))`` gives the same positions.

:func:`write_comad_episode` writes each float32 coordinate as the shortest decimal that reads back to
the same float32 (or rounds to ``decimals`` places when asked), so ``read(write(episode))`` returns
the positions bit for bit (after that rounding); :func:`write_comad_directory` adds the annotation
files in the release's layout.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from manicast.conventions import MOCAP_RATE_HZ
from manicast.data.comad.annotations import ALL_TRANSITION_TASK, SPLITS, format_timestamp
from manicast.data.comad.layout import natural_key
from manicast.data.comad.parse import check_up_axis, from_z_up
from manicast.data.episode import Episode, PersonTrack
from manicast.errors import DataError
from manicast.skeleton import COMAD_MARKER_INDEX, COMAD_MARKERS

_orjson: ModuleType | None
try:  # optional accelerator: same numbers as the standard library, faster on large files
    import orjson

    _orjson = orjson
except ImportError:  # pragma: no cover - depends on the environment
    _orjson = None

#: Path prefix of the lines of the released ``splits.txt``.
RELEASE_SPLITS_PREFIX: str = "data/comad_data"


def shortest_float32_values(positions: np.ndarray) -> np.ndarray:
    """float64 values with the shortest decimal text that reads back to the same float32.

    For every element the fewest decimal places ``d`` (up to 12) with ``float32(round(x, d)) == x``
    are taken; elements without one keep their exact float64 value. ``repr`` of the result is short
    and ``float32(float(repr(v)))`` is bit-identical to the input.

    Args:
        positions: any float32 array.

    Returns:
        A float64 array of the same shape.
    """
    exact = np.asarray(positions, dtype=np.float32)
    wide = exact.astype(np.float64)
    out = wide.copy()
    todo = np.ones(exact.shape, dtype=bool)
    for places in range(13):
        candidate = np.round(wide, places)
        hit = todo & (candidate.astype(np.float32) == exact)
        out[hit] = candidate[hit]
        todo &= ~hit
        if not todo.any():
            break
    return out


def _dumps(obj: dict[str, np.ndarray]) -> bytes:
    if _orjson is not None:
        return _orjson.dumps(obj, option=_orjson.OPT_SERIALIZE_NUMPY)
    return json.dumps({k: v.tolist() for k, v in obj.items()}, separators=(",", ":")).encode()


def comad_frames(
    episode: Episode, *, decimals: int | None = None, up_axis: str = "z", path: str | Path | None = None
) -> dict[str, np.ndarray]:
    """Per person ``(F, 25, 3)`` float64 values exactly as :func:`write_comad_episode` writes them.

    Markers the episode lacks and missing markers become ``[0, 0, 0]``.

    Raises:
        DataError: if the episode cannot be stored in the CoMaD format without loss: a rate other
            than 120 Hz, an unknown joint name, object tracks, a non-finite observed position, or an
            observed marker at exactly ``[0, 0, 0]`` (after rounding), which would read as missing.
    """
    check_up_axis(up_axis)
    where = path if path is not None else episode.source
    if decimals is not None and (not isinstance(decimals, int) or decimals < 0):
        raise ValueError(f"decimals must be None or an int >= 0 (got {decimals!r})")
    if episode.rate_hz != MOCAP_RATE_HZ:
        raise DataError(
            where, "rate_hz", f"CoMaD episodes are {MOCAP_RATE_HZ:g} Hz; resample first", episode.rate_hz
        )
    if episode.objects:
        raise DataError(where, "objects", "the CoMaD format has no object tracks", sorted(episode.objects))
    unknown = [n for n in episode.joint_names if n not in COMAD_MARKER_INDEX]
    if unknown:
        raise DataError(where, "joint_names", "unknown joint name (not a CoMaD marker)", unknown[0])
    columns = [COMAD_MARKER_INDEX[n] for n in episode.joint_names]
    out = {}
    for person, track in episode.persons.items():
        if not isinstance(person, str) or not person.strip():
            raise DataError(where, "persons", "person names must be non-empty strings", person)
        out[person] = _person_frames(where, person, track, episode.joint_names, columns, decimals, up_axis)
    return out


def _person_frames(
    where: str | Path | None,
    person: str,
    track: PersonTrack,
    joint_names: Sequence[str],
    columns: list[int],
    decimals: int | None,
    up_axis: str,
) -> np.ndarray:
    """``(F, 25, 3)`` float64 values of one person as written, missing markers ``[0, 0, 0]``."""
    observed = ~track.missing
    bad = observed & ~np.isfinite(track.positions).all(axis=-1)
    if bad.any():
        f, m = (int(i) for i in np.argwhere(bad)[0])
        raise DataError(
            where,
            f"{person!r} frame {f} marker {joint_names[m]}",
            "non-finite position",
            track.positions[f, m].tolist(),
        )
    local = from_z_up(track.positions, up_axis)
    values = (
        shortest_float32_values(local) if decimals is None else np.round(local.astype(np.float64), decimals)
    )
    zero = observed & (values == 0.0).all(axis=-1)
    if zero.any():
        f, m = (int(i) for i in np.argwhere(zero)[0])
        raise DataError(
            where,
            f"{person!r} frame {f} marker {joint_names[m]}",
            "observed marker at [0, 0, 0] would read back as missing",
            track.positions[f, m].tolist(),
        )
    frames = np.zeros((track.num_frames, len(COMAD_MARKERS), 3), dtype=np.float64)
    frames[:, columns] = np.where(observed[..., None], values, 0.0)
    return frames


def write_comad_episode(
    episode: Episode, path: str | Path, *, decimals: int | None = None, up_axis: str = "z"
) -> Path:
    """Write one episode file in the CoMaD format (annotations go in :func:`write_comad_directory`).

    Args:
        episode: a 120 Hz episode whose joints are CoMaD markers (markers it lacks are written as
            missing, ``[0, 0, 0]``).
        path: the ``.json`` to write (parent directories are made).
        decimals: None writes each float32 exactly (shortest round-tripping decimal); an int rounds
            to that many decimal places.
        up_axis: ``"z"`` (default) or ``"y"`` to write Motive's y-up frame.

    Returns:
        The path written.

    Raises:
        DataError: if the episode cannot be stored without loss (see :func:`comad_frames`).
    """
    path = Path(path)
    frames = comad_frames(episode, decimals=decimals, up_axis=up_axis, path=path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(_dumps(frames))
    return path


def _write_json(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=4) + "\n", encoding="utf-8")


def write_comad_directory(
    episodes: Sequence[Episode],
    root: str | Path,
    *,
    decimals: int | None = None,
    up_axis: str = "z",
    splits_prefix: str = RELEASE_SPLITS_PREFIX,
    progress: bool = False,
) -> list[Path]:
    """Write episodes and their annotations in the release's layout.

    Writes ``root/<task>/<split>/<name>.json``, ``root/<task>/<task>_transitions.json`` (every episode
    that is not all-transition, with its windows, reaching person and direction),
    ``root/reactive_stirring/reactive_stirring_metadata.json`` (reaching persons, as the release) and
    ``root/splits.txt`` (lines ``<splits_prefix>/<task>/<split>/<file>``). Times are
    :func:`format_timestamp` texts; reading the directory back gives the same episodes.

    Args:
        episodes: each needs ``task``, ``name`` and ``metadata["split"]``.
        root: output directory.
        decimals: see :func:`write_comad_episode`.
        up_axis: see :func:`write_comad_episode`.
        splits_prefix: path prefix of the ``splits.txt`` lines.
        progress: show a progress bar.

    Returns:
        The episode files written, in input order.

    Raises:
        DataError: for an episode without task, name or split, a name used twice, or an episode the
            format cannot store (all-transition outside table setting, or with a reaching person).
    """
    root = Path(root)
    lines, transitions, reaching = _annotation_entries(episodes)
    written = []
    for ep, (task, split, filename) in tqdm(
        list(zip(episodes, lines, strict=True)), desc="writing CoMaD", unit="episode", disable=not progress
    ):
        written.append(
            write_comad_episode(ep, root / task / split / filename, decimals=decimals, up_axis=up_axis)
        )
    for task, entries in transitions.items():
        ordered = dict(sorted(entries.items(), key=lambda kv: natural_key(kv[0])))
        _write_json(root / task / f"{task}_transitions.json", ordered)
    for task, entries in reaching.items():
        ordered = dict(sorted(entries.items(), key=lambda kv: natural_key(kv[0])))
        _write_json(root / task / f"{task}_metadata.json", ordered)
    prefix = splits_prefix.rstrip("/")
    text = "".join(
        f"{prefix + '/' if prefix else ''}{t}/{s}/{f}\n"
        for t, s, f in sorted(lines, key=lambda x: (x[0], x[1], x[2]))
    )
    (root / "splits.txt").write_text(text, encoding="utf-8")
    return written


def _placement(ep: Episode) -> tuple[str, str]:
    """``(task, split)`` of an episode to write.

    Raises:
        DataError: for an episode without task, name or split, or with a split not in SPLITS.
    """
    split = ep.metadata.get("split")
    for field, value in (("task", ep.task), ("name", ep.name), ("metadata.split", split)):
        if not value:
            raise DataError(ep.source, field, "needed to place the episode in a CoMaD directory", value)
    if split not in SPLITS:
        raise DataError(ep.source, "metadata.split", f"must be one of {SPLITS}", split)
    return str(ep.task), str(split)


def _annotation_entries(
    episodes: Sequence[Episode],
) -> tuple[list[tuple[str, str, str]], dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
    """Each episode's ``(task, split, file)``, and the transitions and stirring-metadata entries per task.

    Raises:
        DataError: for an episode without task, name or split, a name used twice, or an all-transition
            episode the format cannot store.
    """
    transitions: dict[str, dict[str, Any]] = {}
    reaching: dict[str, dict[str, Any]] = {}
    lines: list[tuple[str, str, str]] = []
    seen: set[tuple[str, str]] = set()
    for ep in episodes:
        task, split = _placement(ep)
        filename = f"{ep.name}.json"
        if (task, filename) in seen:
            raise DataError(ep.source, "name", f"two episodes of task {task!r} share this name", ep.name)
        seen.add((task, filename))
        lines.append((task, split, filename))
        if ep.metadata.get("all_transition"):
            if task != ALL_TRANSITION_TASK or ep.reaching_person is not None:
                raise DataError(
                    ep.source,
                    "metadata.all_transition",
                    f"only {ALL_TRANSITION_TASK} episodes without a reaching person can be stored so",
                    task,
                )
            continue
        entry: dict[str, Any] = {
            "timestamps": [[format_timestamp(w.start_s), format_timestamp(w.end_s)] for w in ep.transitions]
        }
        if ep.reaching_person is not None:
            entry["name"] = ep.reaching_person
        if ep.metadata.get("direction") is not None:
            entry["direction"] = ep.metadata["direction"]
        transitions.setdefault(task, {})[filename] = entry
        if task == "reactive_stirring" and ep.reaching_person is not None:
            reaching.setdefault(task, {})[filename] = {"reaching_human": ep.reaching_person}
    return lines, transitions, reaching
