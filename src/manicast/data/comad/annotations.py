"""The small files of a CoMaD release: timestamps, transitions, stirring metadata, splits, mapping.

Rules (see :mod:`manicast.data.comad` for the whole format):

* **Timestamps** are ``"m:ss"``; the seconds may exceed 59 (``"0:61"`` in handover_2 means 61 s) and may
  carry a fraction (``"m:ss.s"``, written by :func:`format_timestamp` only when a time is fractional).
* **Windows** are kept as annotated, overlaps included. A window must start inside the episode and may
  end at most :data:`ANNOTATION_RESOLUTION_S` (the annotations' 1 s resolution) after its last frame
  (:func:`check_windows`). Table setting (:data:`ALL_TRANSITION_TASK`) has no transitions file.
* **Person names** that are not a person of the episode are resolved to the unique person within
  Levenshtein distance :data:`MAX_NAME_EDIT_DISTANCE`, with a warning (:func:`resolve_person_name`).
"""

from __future__ import annotations

import json
import logging
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from manicast.data.episode import TransitionWindow
from manicast.errors import DataError
from manicast.skeleton import COMAD_MARKER_INDEX, COMAD_MARKERS

logger = logging.getLogger(__name__)

#: Splits of the release, in reading order.
SPLITS: tuple[str, ...] = ("train", "val", "test")


#: The task whose episodes count as transition as a whole (no transitions file in the release).
ALL_TRANSITION_TASK: str = "table_setting"


#: Resolution of the annotated windows in seconds: how far a window may end after the last frame.
ANNOTATION_RESOLUTION_S: float = 1.0


#: Largest edit distance at which an annotated person name is matched to a person of the episode.
MAX_NAME_EDIT_DISTANCE: int = 2


_TIMESTAMP = re.compile(r"\s*(\d+):(\d+(?:\.\d+)?)\s*")


class TransitionAnnotation(NamedTuple):
    """One episode's entry of a transitions file.

    Attributes:
        windows: annotated windows in seconds, in file order (overlaps kept).
        name: the reaching participant as spelled in the file, or None.
        direction: handover direction as in the file (``"ltr"``/``"rtl"``), or None.
    """

    windows: list[TransitionWindow]
    name: str | None
    direction: str | None = None


@dataclass(frozen=True)
class TaskAnnotations:
    """Annotation files found for one task (each may be absent)."""

    transitions: dict[str, TransitionAnnotation] | None = None
    transitions_path: Path | None = None
    reaching: dict[str, str] | None = None
    reaching_path: Path | None = None
    marker_order: tuple[str, ...] = COMAD_MARKERS


def parse_timestamp(text: str, *, path: str | Path | None = None, field: str = "timestamp") -> float:
    """Seconds of an ``"m:ss"`` (or ``"m:ss.s"``) annotation time.

    Seconds may exceed 59 (``"0:61"`` is 61 s, as in the release's handover_2).

    Raises:
        DataError: if ``text`` is not of that form.
    """
    match = _TIMESTAMP.fullmatch(text) if isinstance(text, str) else None
    if match is None:
        raise DataError(path, field, 'expected a time "m:ss" or "m:ss.s"', text)
    return int(match.group(1)) * 60 + float(match.group(2))


def format_timestamp(seconds: float) -> str:
    """The ``"m:ss"`` text of a time in seconds; ``"m:ss.s..."`` only when it is fractional.

    The text always parses back to exactly ``seconds`` with :func:`parse_timestamp`.

    Raises:
        ValueError: for a negative or non-finite time.
    """
    seconds = float(seconds)
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"format_timestamp: seconds must be finite and >= 0 (got {seconds!r})")
    if seconds.is_integer():
        minutes, rest = divmod(int(seconds), 60)
        return f"{minutes}:{rest:02d}"
    shortest = np.format_float_positional(seconds, unique=True)  # shortest digits, no exponent
    whole, fraction = shortest.split(".")
    minutes, rest = divmod(int(whole), 60)
    text = f"{minutes}:{rest:02d}.{fraction}"
    if parse_timestamp(text) == seconds:
        return text
    return f"0:{shortest}"  # 0 * 60 + x == x exactly


def load_small_json(path: Path) -> Any:
    """A small JSON file's content; :class:`DataError` for malformed JSON or text that is not UTF-8."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except RecursionError:
        raise DataError(path, "json", "nested too deeply", None) from None
    except json.JSONDecodeError as err:
        raise DataError(
            path, "json", f"malformed JSON: {err.msg}", f"line {err.lineno} column {err.colno}"
        ) from None
    except UnicodeDecodeError as err:
        raise DataError(path, "json", "not UTF-8 text", f"byte {err.start}") from None


def read_transitions_file(path: str | Path) -> dict[str, TransitionAnnotation]:
    """Read a ``<task>_transitions.json`` file.

    Args:
        path: the file.

    Returns:
        Episode file name (``"handover_0.json"``) -> :class:`TransitionAnnotation` (windows in seconds,
        in file order; reaching person as spelled in the file; direction when given).

    Raises:
        DataError: for malformed JSON, a missing or unknown field, a bad time or a reversed window.
    """
    path = Path(path)
    data = load_small_json(path)
    if not isinstance(data, dict):
        raise DataError(path, "<top level>", "expected an object {episode file: entry}", type(data).__name__)
    out: dict[str, TransitionAnnotation] = {}
    for episode_file, entry in data.items():
        if not isinstance(entry, dict):
            raise DataError(path, episode_file, "expected an object with 'timestamps'", entry)
        unknown = sorted(set(entry) - {"timestamps", "name", "direction"})
        if unknown:
            raise DataError(path, f"{episode_file}.{unknown[0]}", "unknown field", entry[unknown[0]])
        stamps = entry.get("timestamps")
        if not isinstance(stamps, list):
            raise DataError(path, f"{episode_file}.timestamps", "expected a list of [start, end]", stamps)
        windows = []
        for i, pair in enumerate(stamps):
            where = f"{episode_file}.timestamps[{i}]"
            if not (isinstance(pair, list) and len(pair) == 2):
                raise DataError(path, where, 'expected ["m:ss", "m:ss"]', pair)
            start = parse_timestamp(pair[0], path=path, field=where)
            end = parse_timestamp(pair[1], path=path, field=where)
            if end < start:
                raise DataError(path, where, "window ends before it starts", pair)
            windows.append(TransitionWindow(start, end))
        for key in ("name", "direction"):
            if key in entry and not isinstance(entry[key], str):
                raise DataError(path, f"{episode_file}.{key}", "expected a string", entry[key])
        out[episode_file] = TransitionAnnotation(windows, entry.get("name"), entry.get("direction"))
    return out


def read_reaching_metadata(path: str | Path) -> dict[str, str]:
    """Read ``reactive_stirring_metadata.json``: episode file name -> reaching participant (as spelled).

    Raises:
        DataError: for malformed JSON or an entry without a string ``reaching_human``.
    """
    path = Path(path)
    data = load_small_json(path)
    if not isinstance(data, dict):
        raise DataError(path, "<top level>", "expected an object {episode file: entry}", type(data).__name__)
    out = {}
    for episode_file, entry in data.items():
        if not isinstance(entry, dict) or set(entry) != {"reaching_human"}:
            raise DataError(path, episode_file, 'expected {"reaching_human": name}', entry)
        if not isinstance(entry["reaching_human"], str):
            raise DataError(
                path, f"{episode_file}.reaching_human", "expected a string", entry["reaching_human"]
            )
        out[episode_file] = entry["reaching_human"]
    return out


def read_splits_file(path: str | Path) -> dict[str, dict[str, list[str]]]:
    """Read the released ``splits.txt``.

    Each non-empty line is a path ending in ``<task>/<split>/<file>.json``
    (``data/comad_data/handover/test/handover_10.json``); the prefix is ignored.

    Returns:
        task -> split -> episode file names, in file order.

    Raises:
        DataError: for a line of another shape, an unknown split or a file listed twice.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as err:
        raise DataError(path, "text", "not UTF-8 text", f"byte {err.start}") from None
    out: dict[str, dict[str, list[str]]] = {}
    seen: dict[tuple[str, str], int] = {}
    for number, line in enumerate(lines, start=1):
        text = line.strip()
        if not text:
            continue
        parts = text.replace("\\", "/").split("/")
        if len(parts) < 3 or not parts[-1].endswith(".json"):
            raise DataError(path, f"line {number}", "expected .../<task>/<split>/<file>.json", text)
        task, split, filename = parts[-3:]
        if split not in SPLITS:
            raise DataError(path, f"line {number}", f"split must be one of {SPLITS}", split)
        if (task, filename) in seen:
            raise DataError(path, f"line {number}", f"listed already on line {seen[task, filename]}", text)
        seen[task, filename] = number
        out.setdefault(task, {}).setdefault(split, []).append(filename)
    return out


def read_mapping_file(path: str | Path) -> tuple[str, ...]:
    """Read ``mapping.json`` (marker name -> index in a frame): the marker names in frame order.

    Raises:
        DataError: for an unknown marker name or indices that are not ``0..24`` once each.
    """
    path = Path(path)
    data = load_small_json(path)
    if not isinstance(data, dict):
        raise DataError(path, "<top level>", "expected an object {marker: index}", type(data).__name__)
    for name, index in data.items():
        if name not in COMAD_MARKER_INDEX:
            raise DataError(path, name, "unknown joint name (not a CoMaD marker)", name)
        if not isinstance(index, int) or isinstance(index, bool):
            raise DataError(path, name, "index must be an integer", index)
    indices = sorted(data.values())
    if indices != list(range(len(COMAD_MARKERS))):
        raise DataError(path, "<indices>", f"expected each of 0..{len(COMAD_MARKERS) - 1} once", indices)
    return tuple(sorted(data, key=data.__getitem__))


def _find_file(directories: Iterable[Path], filename: str) -> Path | None:
    for directory in directories:
        candidate = directory / filename
        if candidate.is_file():
            return candidate
    return None


def load_annotations(directories: Sequence[Path], task: str | None) -> TaskAnnotations:
    """Annotation files of ``task`` found in the first of ``directories`` that has each."""
    mapping_path = _find_file(directories, "mapping.json")
    order = read_mapping_file(mapping_path) if mapping_path else COMAD_MARKERS
    if task is None:
        return TaskAnnotations(marker_order=order)
    transitions_path = _find_file(directories, f"{task}_transitions.json")
    reaching_path = _find_file(directories, f"{task}_metadata.json")
    return TaskAnnotations(
        transitions=read_transitions_file(transitions_path) if transitions_path else None,
        transitions_path=transitions_path,
        reaching=read_reaching_metadata(reaching_path) if reaching_path else None,
        reaching_path=reaching_path,
        marker_order=order,
    )


def _levenshtein(a: str, b: str) -> int:
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, start=1):
        cur = [i]
        for j, cb in enumerate(b, start=1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (ca != cb)))
        prev = cur
    return prev[-1]


def resolve_person_name(name: str, persons: Sequence[str], *, path: str | Path | None, field: str) -> str:
    """Match an annotated person name to a person of the episode.

    An exact match wins. Otherwise the unique person within :data:`MAX_NAME_EDIT_DISTANCE` edits
    (Levenshtein, case-sensitive) that is strictly closer than every other person is taken, with a
    warning (the release spells ``"Priwthish"`` once for ``"Prithwish"``).

    Raises:
        DataError: naming the file, the field and the name when no unique match exists.
    """
    if name in persons:
        return name
    distances = sorted((_levenshtein(name, p), p) for p in persons)
    best, match = distances[0]
    unique = len(distances) == 1 or distances[1][0] > best
    if best > MAX_NAME_EDIT_DISTANCE or not unique:
        raise DataError(path, field, f"not a person of the episode {sorted(persons)}", name)
    logger.warning(
        "%s: %s: person %r is not in the episode; using %r (%d edit(s) away)", path, field, name, match, best
    )
    return match


def check_windows(
    windows: Sequence[TransitionWindow], duration_s: float, *, path: Path | None, field: str
) -> None:
    """Raise :class:`DataError` for a window that starts after the episode or ends too far past it."""
    for i, w in enumerate(windows):
        if not (w.start_s < duration_s and w.end_s <= duration_s + ANNOTATION_RESOLUTION_S):
            raise DataError(
                path,
                f"{field}[{i}]",
                f"window outside the episode (0 to {duration_s:.3f} s; ends may pass it by at most "
                f"{ANNOTATION_RESOLUTION_S:g} s)",
                [format_timestamp(w.start_s), format_timestamp(w.end_s)],
            )
