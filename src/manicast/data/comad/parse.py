"""The JSON reader of one CoMaD episode file: ``{person: frames x 25 markers x [x, y, z]}``.

* **Up axis.** The JSON is taken as z-up, as the authors' robot stack consumed it. ``up_axis="y"`` reads
  Motive's native y-up instead and maps ``(x, y, z) -> (x, -z, y)`` (+90 degrees about x, the same
  turn as :func:`manicast.data.rotations.up_axis_rotation` gives every other reader); the writer
  applies the inverse ``(x, y, z) -> (x, z, -y)`` (:func:`from_z_up`).
* A marker that was not seen is written ``[0, 0, 0]`` and read as ``missing=True``.

Parsing uses ``orjson`` when it is installed (about 1.5x faster on a 60 s episode) and the standard
library otherwise; both give the same numbers. Validation is vectorised over all frames; only a file
that fails it (or holds ``true``/``false``/``null``) is walked frame by frame to name the bad place.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from manicast.data.episode import PersonTrack
from manicast.errors import DataError
from manicast.skeleton import COMAD_MARKERS

_orjson: ModuleType | None
try:  # optional accelerator: same numbers as the standard library, faster on large files
    import orjson

    _orjson = orjson
except ImportError:  # pragma: no cover - depends on the environment
    _orjson = None

#: Up axes the JSON may use.
UP_AXES: tuple[str, ...] = ("z", "y")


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


def to_z_up(positions: np.ndarray, up_axis: str) -> np.ndarray:
    """File frame -> z-up: y-up ``(x, y, z)`` becomes ``(x, -z, y)``; identity for ``"z"``."""
    if up_axis == "z":
        return positions
    return np.stack([positions[..., 0], -positions[..., 2], positions[..., 1]], axis=-1)


def from_z_up(positions: np.ndarray, up_axis: str) -> np.ndarray:
    """Inverse of :func:`to_z_up`: z-up ``(x, y, z)`` becomes y-up ``(x, z, -y)``."""
    if up_axis == "z":
        return positions
    return np.stack([positions[..., 0], positions[..., 2], -positions[..., 1]], axis=-1)


def check_up_axis(up_axis: str) -> None:
    """Raise ``ValueError`` unless ``up_axis`` is one of :data:`UP_AXES`."""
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
    check_up_axis(up_axis)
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
        positions = to_z_up(arr, up_axis).astype(np.float32)
        positions[missing] = 0.0  # the CoMaD convention, also after an axis change (no -0.0)
        tracks[person] = PersonTrack(positions=positions, missing=missing)
    lengths = {name: t.num_frames for name, t in tracks.items()}
    if len(set(lengths.values())) != 1:
        raise DataError(path, "<top level>", "persons have different numbers of frames", lengths)
    return tracks
