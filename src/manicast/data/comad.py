"""Reader and writer for the released CoMaD format (ManiCast, CoRL 2023).

Files of a release, as the authors published them::

    <root>/<task>/<split>/<task>_<n>.json          one episode: {person: frames x 25 markers x [x, y, z]}
    <root>/handover/handover_transitions.json      {episode file: {"timestamps": [["m:ss", "m:ss"], ...],
    <root>/reactive_stirring/reactive_stirring_transitions.json    "name": reaching person, "direction": ...}}
    <root>/reactive_stirring/reactive_stirring_metadata.json       {episode file: {"reaching_human": name}}
    <root>/splits.txt                              lines like data/comad_data/handover/test/handover_10.json
    <root>/mapping.json                            {marker name: index in a frame} (optional)

Annotation files are also accepted directly in ``<root>``. Episodes are 120 Hz, metres; a marker that
was not seen is written ``[0, 0, 0]`` and read as ``missing=True``.

Rules this module applies to the real files (each is logged where it matters):

* **Up axis.** The JSON is taken as z-up, as the authors' robot stack consumed it. ``up_axis="y"`` reads
  Motive's native y-up instead and maps ``(x, y, z) -> (x, -z, y)`` (+90 degrees about x, the same
  turn as :func:`manicast.data.rotations.up_axis_rotation` gives every other reader); the writer
  applies the inverse ``(x, y, z) -> (x, z, -y)``.
* **Timestamps** are ``"m:ss"``; the seconds may exceed 59 (``"0:61"`` in handover_2 means 61 s) and may
  carry a fraction (``"m:ss.s"``, written by :func:`format_timestamp` only when a time is fractional).
* **Windows** are kept as annotated, overlaps included. A window must start inside the episode and may
  end at most :data:`ANNOTATION_RESOLUTION_S` (the annotations' 1 s resolution) after its last frame;
  anything else raises :class:`DataError`. Table setting has no transitions file: the whole episode
  counts as transition (as in the release), stored as one window ``[0, duration]`` with
  ``metadata["all_transition"] = True``.
* **Person names** in the annotations that are not a person of the episode (the release's stirring
  metadata spells ``"Priwthish"`` once) are resolved to the unique person within Levenshtein distance
  :data:`MAX_NAME_EDIT_DISTANCE`, with a warning; the annotated spelling is kept in
  ``metadata["reaching_person_annotated"]``. No unique match raises :class:`DataError`. The files
  themselves are never changed.
* **Round trip.** :func:`write_comad_episode` writes each float32 coordinate as the shortest decimal
  that reads back to the same float32 (or rounds to ``decimals`` places when asked), so
  ``read(write(episode))`` returns the positions bit for bit (after that rounding).

Parsing uses ``orjson`` when it is installed (about 1.5x faster on a 60 s episode) and the standard
library otherwise; both give the same numbers. Validation is vectorised over all frames.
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
from tqdm.auto import tqdm

from manicast.conventions import MOCAP_RATE_HZ, TASK_NAMES
from manicast.data.episode import Episode, PersonTrack, TransitionWindow
from manicast.data.errors import DataError
from manicast.data.plausibility import check_episode
from manicast.skeleton import COMAD_MARKER_INDEX, COMAD_MARKERS

try:  # optional accelerator: same numbers as the standard library, faster on large files
    import orjson as _orjson
except ImportError:  # pragma: no cover - depends on the environment
    _orjson = None

logger = logging.getLogger(__name__)

#: Tasks of the release.
#: Splits of the release, in reading order.
SPLITS: tuple[str, ...] = ("train", "val", "test")
#: The task whose episodes count as transition as a whole (no transitions file in the release).
ALL_TRANSITION_TASK: str = "table_setting"
#: Resolution of the annotated windows in seconds: how far a window may end after the last frame.
ANNOTATION_RESOLUTION_S: float = 1.0
#: Largest edit distance at which an annotated person name is matched to a person of the episode.
MAX_NAME_EDIT_DISTANCE: int = 2
#: Up axes the JSON may use.
UP_AXES: tuple[str, ...] = ("z", "y")
#: Path prefix of the lines of the released ``splits.txt``.
RELEASE_SPLITS_PREFIX: str = "data/comad_data"

_TIMESTAMP = re.compile(r"\s*(\d+):(\d+(?:\.\d+)?)\s*")
_STEM = re.compile(r"(?P<task>[A-Za-z][A-Za-z_]*?)_(?P<index>\d+)")
_ANNOTATION_SUFFIXES = ("_transitions.json", "_metadata.json")
_RESERVED_JSON = ("mapping.json",)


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
class _Annotations:
    """Annotation files found for one task (each may be absent)."""

    transitions: dict[str, TransitionAnnotation] | None = None
    transitions_path: Path | None = None
    reaching: dict[str, str] | None = None
    reaching_path: Path | None = None
    marker_order: tuple[str, ...] = COMAD_MARKERS


# --------------------------------------------------------------------------------------------------
# Small files: timestamps, transitions, stirring metadata, splits, mapping
# --------------------------------------------------------------------------------------------------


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


def _load_small_json(path: Path) -> Any:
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
    data = _load_small_json(path)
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
    data = _load_small_json(path)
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
    data = _load_small_json(path)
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


# --------------------------------------------------------------------------------------------------
# Episode files
# --------------------------------------------------------------------------------------------------


def _decode_json(path: Path, raw: bytes) -> Any:
    """Parse JSON bytes; orjson first, the standard library for NaN literals and exact messages."""
    if _orjson is not None:
        try:
            return _orjson.loads(raw)
        except _orjson.JSONDecodeError:
            pass  # re-parse below: the stdlib accepts NaN/Infinity (rejected later, with a locator)
    try:
        return json.loads(raw)
    except json.JSONDecodeError as err:
        raise DataError(
            path, "json", f"malformed JSON: {err.msg}", f"line {err.lineno} column {err.colno}"
        ) from None
    except UnicodeDecodeError as err:
        raise DataError(path, "json", "not UTF-8 text", f"byte {err.start}") from None
    except RecursionError:
        raise DataError(path, "json", "nested too deeply (an episode is 3 levels deep)", None) from None


def _reject_duplicate_keys(path: Path, raw: bytes) -> None:
    """Raise if the top-level object names a person twice (json keeps only the last one)."""

    def hook(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        keys = [k for k, _ in pairs]
        for key in keys:
            if keys.count(key) > 1:
                raise DataError(path, "<top level>", "person named twice", key)
        return dict(pairs)

    json.loads(raw, object_pairs_hook=hook)


def _locate_bad_frame(path: Path, person: str, frames: list, num_markers: int) -> None:
    """Find the first frame/marker/coordinate that is not a number triple and raise (slow path)."""
    for f, frame in enumerate(frames):
        if not isinstance(frame, list) or len(frame) != num_markers:
            got = len(frame) if isinstance(frame, list) else frame
            raise DataError(path, f"{person!r} frame {f}", f"expected {num_markers} markers", got)
        for m, marker in enumerate(frame):
            where = f"{person!r} frame {f} marker {m}"
            if not isinstance(marker, list) or len(marker) != 3:
                raise DataError(path, where, "expected [x, y, z]", marker)
            for c, value in enumerate(marker):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise DataError(path, f"{where} coordinate {c}", "expected a number", value)
                try:
                    finite = math.isfinite(float(value))
                except OverflowError:  # an integer beyond the float range
                    finite = False
                if not finite:
                    raise DataError(path, f"{where} coordinate {c}", "must be a finite number", value)


def _person_positions(
    path: Path, person: str, frames: Any, marker_order: tuple[str, ...], strict: bool
) -> np.ndarray:
    """``(F, 25, 3)`` float64 positions of one person, validated, in the file's marker order."""
    num_markers = len(marker_order)
    if not isinstance(frames, list):
        raise DataError(path, f"{person!r}", "expected a list of frames", type(frames).__name__)
    if not frames:
        raise DataError(path, f"{person!r}", "has no frames", 0)
    try:
        arr = np.array(frames)  # no dtype: strings or null show up as a non-numeric dtype
    except (ValueError, TypeError, OverflowError):
        arr = None  # ragged
    if (
        arr is None
        or arr.dtype.kind not in "iuf"
        or arr.ndim != 3
        or arr.shape[1:] != (num_markers, 3)
        or strict
    ):
        _locate_bad_frame(path, person, frames, num_markers)
    if arr is None or arr.ndim != 3 or arr.shape[1:] != (num_markers, 3):  # pragma: no cover - located above
        raise DataError(
            path, f"{person!r}", f"expected frames x {num_markers} x 3", getattr(arr, "shape", None)
        )
    arr = arr.astype(np.float64, copy=False)
    with np.errstate(over="ignore"):  # beyond the float32 range becomes inf: reported below
        finite = np.isfinite(arr.astype(np.float32))
    if not finite.all():
        f, m, c = (int(i) for i in np.argwhere(~finite)[0])
        where = f"{person!r} frame {f} marker {m} ({marker_order[m]}) coordinate {c}"
        raise DataError(path, where, "must be a finite float32 number", float(arr[f, m, c]))
    return arr


def _to_z_up(positions: np.ndarray, up_axis: str) -> np.ndarray:
    """File frame -> z-up: y-up ``(x, y, z)`` becomes ``(x, -z, y)``; identity for ``"z"``."""
    if up_axis == "z":
        return positions
    return np.stack([positions[..., 0], -positions[..., 2], positions[..., 1]], axis=-1)


def _from_z_up(positions: np.ndarray, up_axis: str) -> np.ndarray:
    """Inverse of :func:`_to_z_up`: z-up ``(x, y, z)`` becomes y-up ``(x, z, -y)``."""
    if up_axis == "z":
        return positions
    return np.stack([positions[..., 0], positions[..., 2], -positions[..., 1]], axis=-1)


def _check_up_axis(up_axis: str) -> None:
    if up_axis not in UP_AXES:
        raise ValueError(f"up_axis must be one of {UP_AXES} (got {up_axis!r})")


def read_comad_tracks(
    path: str | Path, *, up_axis: str = "z", marker_order: tuple[str, ...] = COMAD_MARKERS
) -> dict[str, PersonTrack]:
    """Read the persons of one CoMaD episode file (no annotations).

    Args:
        path: the episode ``.json``.
        up_axis: ``"z"`` (the release, as the authors used it) or ``"y"`` (Motive's native frame).
        marker_order: marker names in the order of a frame in the file (``mapping.json``).

    Returns:
        Person name -> :class:`PersonTrack` of ``(F, 25, 3)`` float32 metres, z up, markers in
        :data:`~manicast.skeleton.COMAD_MARKERS` order; ``[0, 0, 0]`` markers are ``missing``.

    Raises:
        DataError: for malformed JSON, a person named twice, ragged frames, a wrong marker count,
            a non-number or a non-finite coordinate; the message names the person and frame.
    """
    _check_up_axis(up_axis)
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DataError(path, "file", "does not exist", str(path)) from None
    except OSError as err:
        raise DataError(path, "file", f"cannot be read ({err.strerror or err})", str(path)) from None
    data = _decode_json(path, raw)
    if not isinstance(data, dict) or not data:
        raise DataError(
            path,
            "<top level>",
            "expected an object {person: frames}",
            data if not data else type(data).__name__,
        )
    # Cheap guards for what np.array would silently convert (true/false/null) or what a dict hides
    # (a person named twice): only then take the slow, exact path.
    strict = any(token in raw for token in (b"true", b"false", b"null"))
    if raw.count(b'"') != 2 * len(data):
        _reject_duplicate_keys(path, raw)
    reorder = None
    if marker_order != COMAD_MARKERS:
        reorder = [marker_order.index(name) for name in COMAD_MARKERS]
    tracks = {}
    for person, frames in data.items():
        if not person.strip():
            raise DataError(path, "<top level>", "person name is empty", person)
        arr = _person_positions(path, person, frames, marker_order, strict)
        if reorder is not None:
            arr = arr[:, reorder]
        missing = (arr == 0.0).all(axis=-1)
        positions = _to_z_up(arr, up_axis).astype(np.float32)
        positions[missing] = 0.0  # the CoMaD convention, also after an axis change (no -0.0)
        tracks[person] = PersonTrack(positions=positions, missing=missing)
    lengths = {name: t.num_frames for name, t in tracks.items()}
    if len(set(lengths.values())) != 1:
        raise DataError(path, "<top level>", "persons have different numbers of frames", lengths)
    return tracks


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


def _check_windows(
    windows: Sequence[TransitionWindow], duration_s: float, *, path: Path | None, field: str
) -> None:
    for i, w in enumerate(windows):
        if not (w.start_s < duration_s and w.end_s <= duration_s + ANNOTATION_RESOLUTION_S):
            raise DataError(
                path,
                f"{field}[{i}]",
                f"window outside the episode (0 to {duration_s:.3f} s; ends may pass it by at most "
                f"{ANNOTATION_RESOLUTION_S:g} s)",
                [format_timestamp(w.start_s), format_timestamp(w.end_s)],
            )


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


def _find_file(directories: Iterable[Path], filename: str) -> Path | None:
    for directory in directories:
        candidate = directory / filename
        if candidate.is_file():
            return candidate
    return None


def _load_annotations(directories: Sequence[Path], task: str | None) -> _Annotations:
    """Annotation files of ``task`` found in the first of ``directories`` that has each."""
    mapping_path = _find_file(directories, "mapping.json")
    order = read_mapping_file(mapping_path) if mapping_path else COMAD_MARKERS
    if task is None:
        return _Annotations(marker_order=order)
    transitions_path = _find_file(directories, f"{task}_transitions.json")
    reaching_path = _find_file(directories, f"{task}_metadata.json")
    return _Annotations(
        transitions=read_transitions_file(transitions_path) if transitions_path else None,
        transitions_path=transitions_path,
        reaching=read_reaching_metadata(reaching_path) if reaching_path else None,
        reaching_path=reaching_path,
        marker_order=order,
    )


def _annotation_dirs(path: Path) -> list[Path]:
    """Where annotation files of an episode file may live: its directory, task directory, root."""
    dirs = [path.parent]
    if path.parent.name in SPLITS:
        dirs += [path.parent.parent, path.parent.parent.parent]
    return dirs


def _build_episode(
    path: Path,
    tracks: dict[str, PersonTrack],
    *,
    task: str | None,
    split: str | None,
    annotations: _Annotations,
    transitions: Sequence[TransitionWindow] | None,
    reaching_person: str | None,
) -> Episode:
    """Attach annotations to the tracks of one episode file."""
    persons = list(tracks)
    num_frames = next(iter(tracks.values())).num_frames
    duration_s = num_frames / MOCAP_RATE_HZ
    metadata: dict[str, Any] = {}
    if split is not None:
        metadata["split"] = split
    entry = annotations.transitions.get(path.name) if annotations.transitions is not None else None
    if entry is not None and entry.direction is not None:
        metadata["direction"] = entry.direction
    if transitions is not None:
        windows = list(transitions)
        _check_windows(windows, duration_s, path=path, field="transitions")
    elif entry is not None:
        windows = list(entry.windows)
        _check_windows(
            windows, duration_s, path=annotations.transitions_path, field=f"{path.name}.timestamps"
        )
    elif task == ALL_TRANSITION_TASK:
        windows = [TransitionWindow(0.0, duration_s)]
        metadata["all_transition"] = True
    else:
        windows = []
        if annotations.transitions is not None:
            logger.warning(
                "%s: no entry for %s; the episode has no transition windows",
                annotations.transitions_path,
                path.name,
            )
    resolved = None
    if reaching_person is not None:
        if reaching_person not in tracks:
            raise DataError(
                path, "reaching_person", f"not a person of the episode {sorted(persons)}", reaching_person
            )
        resolved = reaching_person
    else:
        candidates = []
        if entry is not None and entry.name is not None:
            candidates.append((entry.name, annotations.transitions_path, f"{path.name}.name"))
        if annotations.reaching is not None and path.name in annotations.reaching:
            candidates.append(
                (annotations.reaching[path.name], annotations.reaching_path, f"{path.name}.reaching_human")
            )
        for name, source, field in candidates:
            person = resolve_person_name(name, persons, path=source, field=field)
            if resolved is not None and person != resolved:
                raise DataError(
                    source, field, f"contradicts the transitions file, which names {resolved!r}", name
                )
            resolved = person
            if person != name:
                metadata["reaching_person_annotated"] = name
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


def _read_tracks(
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
    _check_up_axis(up_axis)
    path = Path(path)
    task = task if task is not None else infer_task(path)
    split = split if split is not None else infer_split(path)
    annotations = _load_annotations(_annotation_dirs(path), task) if find_annotations else _Annotations()
    tracks = _read_tracks(path, up_axis, annotations.marker_order, cache)
    return _build_episode(
        path,
        tracks,
        task=task,
        split=split,
        annotations=annotations,
        transitions=transitions,
        reaching_person=reaching_person,
    )


def natural_key(name: str) -> list[Any]:
    """Sort key that orders ``handover_2`` before ``handover_10``."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def is_episode_file(path: Path) -> bool:
    """True for a ``.json`` that is not one of the release's annotation files."""
    name = path.name
    return (
        path.is_file()
        and name.endswith(".json")
        and name not in _RESERVED_JSON
        and not name.endswith(_ANNOTATION_SUFFIXES)
    )


def _episode_files(directory: Path) -> list[Path]:
    return sorted((p for p in directory.iterdir() if is_episode_file(p)), key=lambda p: natural_key(p.name))


def _split_dirs(directory: Path) -> list[str]:
    return [s for s in SPLITS if (directory / s).is_dir()]


def find_comad_layout(root: str | Path) -> str | None:
    """Which CoMaD directory layout ``root`` has.

    Returns:
        ``"tasks"`` (``root/<task>/<split>/*.json``), ``"splits"`` (``root/<split>/*.json``, root is a
        task directory), ``"flat"`` (``root/*.json`` episodes) or None.
    """
    root = Path(root)
    if not root.is_dir():
        return None
    if any(child.is_dir() and _split_dirs(child) for child in root.iterdir()):
        return "tasks"
    if _split_dirs(root):
        return "splits"
    if _episode_files(root):
        return "flat"
    return None


def read_comad_directory(
    root: str | Path,
    *,
    splits: Sequence[str] = SPLITS,
    tasks: Sequence[str] | None = None,
    up_axis: str = "z",
    progress: bool = False,
    cache: bool = True,
) -> list[Episode]:
    """Read every episode of a CoMaD directory with its annotations.

    Layouts: ``root/<task>/<split>/*.json`` (the release), ``root/<split>/*.json`` (root is one task's
    directory) or a flat ``root/*.json`` (task from the file name, split from ``root/splits.txt`` when
    present; ``splits`` does not filter a flat directory). Annotation files are looked up in the task
    directory, then in ``root``. A ``root/splits.txt`` must agree with the directories.

    Args:
        root: the directory.
        splits: splits to read, in this order.
        tasks: tasks to read (default: all found).
        up_axis: ``"z"`` or ``"y"`` (see :func:`read_comad_episode`).
        progress: show a progress bar.
        cache: use and keep the binary cache beside each file (see :func:`read_comad_episode`).

    Returns:
        Episodes ordered by task name, then split (in ``splits`` order), then natural file order.

    Raises:
        DataError: if no episode is found, a requested task is absent, a file is listed in two
            splits, or any file is bad.
    """
    _check_up_axis(up_axis)
    root = Path(root)
    for split in splits:
        if split not in SPLITS:
            raise ValueError(f"splits must be among {SPLITS} (got {split!r})")
    layout = find_comad_layout(root)
    if layout is None:
        raise DataError(
            root, "layout", "no CoMaD episodes (<task>/<split>/*.json, <split>/*.json or *.json)", str(root)
        )
    splits_path = root / "splits.txt"
    listed = read_splits_file(splits_path) if splits_path.is_file() else {}
    listed_split = {
        (t, f): s for t, by_split in listed.items() for s, files in by_split.items() for f in files
    }
    # (task, split, file, directories where its annotations may live)
    jobs: list[tuple[str | None, str | None, Path, tuple[Path, ...]]] = []
    if layout == "tasks":
        for task_dir in sorted(
            (c for c in root.iterdir() if c.is_dir() and _split_dirs(c)), key=lambda p: p.name
        ):
            for split in splits:
                if (task_dir / split).is_dir():
                    jobs += [
                        (task_dir.name, split, f, (task_dir, root)) for f in _episode_files(task_dir / split)
                    ]
    elif layout == "splits":
        for split in splits:
            if (root / split).is_dir():
                jobs += [(root.name, split, f, (root, root.parent)) for f in _episode_files(root / split)]
    else:
        for f in _episode_files(root):
            task = infer_task(f)
            listed_as = [(t, s) for (t, name), s in listed_split.items() if name == f.name]
            if task is None and len(listed_as) == 1:
                task = listed_as[0][0]  # splits.txt names the task of a file named otherwise
            split = next((s for t, s in listed_as if t == task), None)
            jobs.append((task, split, f, (root,)))
        jobs.sort(
            key=lambda job: (job[0] or "", SPLITS.index(job[1]) if job[1] else -1, natural_key(job[2].name))
        )
    if tasks is not None:
        found = {job[0] for job in jobs}
        for task in tasks:
            if task not in found:
                raise DataError(
                    root, "tasks", f"no episodes of this task (found {sorted(t for t in found if t)})", task
                )
        jobs = [job for job in jobs if job[0] in set(tasks)]
    seen: dict[tuple[str | None, str], Path] = {}
    for task, split, f, _ in jobs:
        if (task, f.name) in seen:
            raise DataError(f, "split", f"the same episode is also in {seen[task, f.name]}", split)
        seen[task, f.name] = f
        if layout != "flat" and (task, f.name) in listed_split and listed_split[task, f.name] != split:
            raise DataError(
                splits_path, f.name, f"lists it in {listed_split[task, f.name]!r}, but it is in", split
            )
    annotation_sets: dict[tuple[str | None, tuple[Path, ...]], _Annotations] = {}
    episodes = []
    for task, split, f, dirs in tqdm(jobs, desc="reading CoMaD", unit="episode", disable=not progress):
        if (task, dirs) not in annotation_sets:
            annotation_sets[task, dirs] = _load_annotations(dirs, task)
        annotations = annotation_sets[task, dirs]
        tracks = _read_tracks(f, up_axis, annotations.marker_order, cache)
        episodes.append(
            _build_episode(
                f,
                tracks,
                task=task,
                split=split,
                annotations=annotations,
                transitions=None,
                reaching_person=None,
            )
        )
    logger.debug("read %d CoMaD episodes from %s", len(episodes), root)
    return episodes


# --------------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------------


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
    _check_up_axis(up_axis)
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
        observed = ~track.missing
        bad = observed & ~np.isfinite(track.positions).all(axis=-1)
        if bad.any():
            f, m = (int(i) for i in np.argwhere(bad)[0])
            raise DataError(
                where,
                f"{person!r} frame {f} marker {episode.joint_names[m]}",
                "non-finite position",
                track.positions[f, m].tolist(),
            )
        local = _from_z_up(track.positions, up_axis)
        values = (
            shortest_float32_values(local)
            if decimals is None
            else np.round(local.astype(np.float64), decimals)
        )
        zero = observed & (values == 0.0).all(axis=-1)
        if zero.any():
            f, m = (int(i) for i in np.argwhere(zero)[0])
            raise DataError(
                where,
                f"{person!r} frame {f} marker {episode.joint_names[m]}",
                "observed marker at [0, 0, 0] would read back as missing",
                track.positions[f, m].tolist(),
            )
        frames = np.zeros((track.num_frames, len(COMAD_MARKERS), 3), dtype=np.float64)
        frames[:, columns] = np.where(observed[..., None], values, 0.0)
        out[person] = frames
    return out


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
    transitions: dict[str, dict[str, Any]] = {}
    reaching: dict[str, dict[str, Any]] = {}
    lines: list[tuple[str, str, str]] = []
    seen: set[tuple[str, str]] = set()
    for ep in episodes:
        split = ep.metadata.get("split")
        for field, value in (("task", ep.task), ("name", ep.name), ("metadata.split", split)):
            if not value:
                raise DataError(ep.source, field, "needed to place the episode in a CoMaD directory", value)
        if split not in SPLITS:
            raise DataError(ep.source, "metadata.split", f"must be one of {SPLITS}", split)
        filename = f"{ep.name}.json"
        if (ep.task, filename) in seen:
            raise DataError(ep.source, "name", f"two episodes of task {ep.task!r} share this name", ep.name)
        seen.add((ep.task, filename))
        lines.append((ep.task, split, filename))
        if ep.metadata.get("all_transition"):
            if ep.task != ALL_TRANSITION_TASK or ep.reaching_person is not None:
                raise DataError(
                    ep.source,
                    "metadata.all_transition",
                    f"only {ALL_TRANSITION_TASK} episodes without a reaching person can be stored so",
                    ep.task,
                )
            continue
        entry: dict[str, Any] = {
            "timestamps": [[format_timestamp(w.start_s), format_timestamp(w.end_s)] for w in ep.transitions]
        }
        if ep.reaching_person is not None:
            entry["name"] = ep.reaching_person
        if ep.metadata.get("direction") is not None:
            entry["direction"] = ep.metadata["direction"]
        transitions.setdefault(ep.task, {})[filename] = entry
        if ep.task == "reactive_stirring" and ep.reaching_person is not None:
            reaching.setdefault(ep.task, {})[filename] = {"reaching_human": ep.reaching_person}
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
