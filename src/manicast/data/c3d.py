"""C3D motion capture files (Vicon, Qualisys, OptiTrack, most biomechanics labs): reader and writer.

Read and written with `ezc3d <https://github.com/pyomeca/ezc3d>`_, chosen over the ``c3d`` package
by measurement (``benchmarks/bench_c3d_libraries.py``, 2 shared cores): both read six real Vicon
Nexus files (pyCGM's samples) identically (labels, rate, gaps, positions bit for bit) and both match
Nexus's own CSV export of one of them to its print precision (5e-7 mm); ezc3d reads a 60 000-frame
file in 0.34 s of CPU with 10 markers (``c3d``: 1.83 s) and 1.51 s with 40 (2.31 s), ``c3d`` is
faster only from about 100 markers (2.82 s against 4.15 s); marker sets here have 8 to 60. What is
read:

* points ``POINT:LABELS`` (and ``LABELS2``, ``LABELS3``... beyond 255), ``Subject:Label`` labels
  split into persons (a label without prefix belongs to person ``"subject"``); each person's
  labels go through a joint map (:mod:`manicast.data.joint_maps`: default the first preset that
  fits, ``comad`` or ``plug-in-gait``; or a user map). A subject lacking a mapped label is left out
  (listed in ``metadata["ignored_subjects"]``).
* gaps: a negative residual (the format's "invalid point"), a non-finite coordinate, or a point
  at exactly ``(0, 0, 0)`` (how exporters fill a gap, as in CoMaD) -> ``missing=True``.
* units ``POINT:UNITS`` (``mm``, ``cm``, ``m``; anything else is an error), rate ``POINT:RATE``
  (the header's), the up axis found from the data (back top above the waist) unless given.

:func:`write_c3d` writes an episode (and its objects) in millimetres, z up, residual -1 at missing
samples, transition windows as ``Transition start`` / ``Transition end`` events, so Mokka, Nexus
and other C3D tools open it; reading it back gives the same persons to float32 precision (objects
come back as labelled points of :func:`read_c3d_points`, not as episode objects).

Limits: a header counts at most 65535 frames (9 min at 120 Hz); :func:`write_c3d` refuses more,
and :func:`read_c3d` refuses a file whose ``TRIAL`` fields say the take is longer than what was
read, rather than return it cut short.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from manicast.data.episode import Episode, PersonTrack
from manicast.data.joint_maps import detect_up_axis, fit_joint_map
from manicast.data.plausibility import check_episode
from manicast.data.rotations import UP_AXES, up_axis_rotation
from manicast.errors import DataError

logger = logging.getLogger(__name__)

#: ``POINT:UNITS`` value (lower case) -> metres per unit.
LENGTH_UNITS_M: dict[str, float] = {
    "mm": 1e-3,
    "millimeters": 1e-3,
    "cm": 1e-2,
    "centimeters": 1e-2,
    "m": 1.0,
    "meters": 1.0,
}
#: Person name of labels that carry no ``Subject:`` prefix.
DEFAULT_SUBJECT = "subject"
#: Most frames a C3D header counts (16 bits); longer files need ``TRIAL`` fields ezc3d does not write.
MAX_FRAMES: int = 65535
#: Presets tried, in order, when no joint map is given.
C3D_PRESETS: tuple[str, ...] = ("comad", "plug-in-gait")


def _ezc3d() -> Any:
    try:
        import ezc3d
    except ImportError:  # pragma: no cover - a declared dependency
        raise ImportError("reading or writing C3D needs ezc3d: pip install ezc3d") from None
    return ezc3d


def _parameter(params: Mapping[str, Any], group: str, name: str) -> list[Any] | None:
    value = params.get(group, {}).get(name, {}).get("value")
    if value is None:
        return None
    return list(np.asarray(value).ravel()) if not isinstance(value, list) else value


def _labels(params: Mapping[str, Any], count: int, path: Path) -> list[str]:
    """``POINT:LABELS`` then ``LABELS2``, ``LABELS3``... (the format's rule past 255 points)."""
    labels = list(_parameter(params, "POINT", "LABELS") or [])
    extra = 2
    while len(labels) < count and _parameter(params, "POINT", f"LABELS{extra}") is not None:
        labels += list(_parameter(params, "POINT", f"LABELS{extra}") or [])
        extra += 1
    if len(labels) < count:
        raise DataError(path, "POINT:LABELS", f"{count} points but {len(labels)} labels", labels[:20])
    return [str(label).strip() for label in labels[:count]]


def _split_label(label: str) -> tuple[str, str]:
    subject, sep, name = label.rpartition(":")
    return (subject, name) if sep and subject else (DEFAULT_SUBJECT, label)


@dataclass(frozen=True)
class C3dPoints:
    """The 3D points of a C3D file, as stored.

    Attributes:
        labels: ``M`` point labels (``POINT:LABELS``, ``LABELS2``, ...), stripped.
        positions: ``(F, M, 3)`` float64 in file units (anything at gaps).
        gaps: ``(F, M)`` bool: negative residual, non-finite, or exactly ``(0, 0, 0)``.
        units: ``POINT:UNITS`` as written.
        length_scale_m: metres per file unit.
        rate_hz: the point rate.
        first_frame: the file's first frame number (counted from 1, as C3D counts).
        software: ``MANUFACTURER:SOFTWARE`` or None.
    """

    labels: list[str]
    positions: np.ndarray
    gaps: np.ndarray
    units: str
    length_scale_m: float
    rate_hz: float
    first_frame: int
    software: str | None


def read_c3d_points(path: str | Path) -> C3dPoints:
    """Read the 3D points of a C3D file (any processor type, integer or float storage).

    Raises:
        DataError: for a missing or unreadable file, no points, too few labels, unknown units or a
            bad rate.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "file", "does not exist or is not a file", str(path))
    ezc3d = _ezc3d()
    try:
        c3d = ezc3d.c3d(str(path))
    except Exception as err:  # ezc3d raises RuntimeError / IndexError / ValueError on bad files
        raise DataError(path, "file", "not a readable C3D file", f"{type(err).__name__}: {err}") from None
    params = c3d["parameters"]
    points = np.asarray(c3d["data"]["points"], dtype=np.float64)  # (4, M, F)
    if points.ndim != 3 or points.shape[1] == 0 or points.shape[2] == 0:
        raise DataError(path, "POINT", "no 3D points in the file", points.shape)
    units = str((_parameter(params, "POINT", "UNITS") or ["mm"])[0]).strip()
    scale = LENGTH_UNITS_M.get(units.lower())
    if scale is None:
        expected = sorted(LENGTH_UNITS_M)
        raise DataError(path, "POINT:UNITS", f"unknown length unit (expected one of {expected})", units)
    rate = float(c3d["header"]["points"]["frame_rate"])
    if not (math.isfinite(rate) and rate > 0):
        raise DataError(path, "POINT:RATE", "must be a positive number of Hz", rate)
    _check_frame_count(path, params, points.shape[2])
    residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=np.float64)[0]  # (M, F)
    xyz = np.transpose(points[:3], (2, 1, 0))
    software = _parameter(params, "MANUFACTURER", "SOFTWARE")
    return C3dPoints(
        labels=_labels(params, points.shape[1], path),
        positions=xyz,
        gaps=(residuals.T < 0) | ~np.isfinite(xyz).all(axis=2) | (xyz == 0).all(axis=2),
        units=units,
        length_scale_m=scale,
        rate_hz=rate,
        first_frame=int(c3d["header"]["points"]["first_frame"]) + 1,  # ezc3d counts from 0
        software=None if software is None else str(software[0]).strip(),
    )


def _check_frame_count(path: Path, params: Mapping[str, Any], frames: int) -> None:
    """Refuse a file whose ``TRIAL:ACTUAL_START/END_FIELD`` count more frames than were read.

    The header counts frames in 16 bits; a longer take (9 min at 120 Hz) keeps its length in the
    ``TRIAL`` fields (low word, high word), which the reader does not follow: better an error than a
    silently shortened recording.
    """
    start = _parameter(params, "TRIAL", "ACTUAL_START_FIELD")
    end = _parameter(params, "TRIAL", "ACTUAL_END_FIELD")
    if start is None or end is None or len(start) < 2 or len(end) < 2:
        return
    first = int(start[0]) + 65536 * int(start[1])
    last = int(end[0]) + 65536 * int(end[1])
    if last - first + 1 > frames:
        raise DataError(
            path,
            "TRIAL:ACTUAL_END_FIELD",
            f"the take has {last - first + 1} frames, only {frames} were read",
            last,
        )


def read_c3d(
    path: str | Path,
    *,
    joint_map: Mapping[str, str] | str | None = None,
    up_axis: str | None = None,
) -> Episode:
    """Read a C3D file into an :class:`Episode`.

    Args:
        path: the ``.c3d`` file.
        joint_map: output joint -> marker label (no subject prefix), a preset name of
            :mod:`manicast.data.joint_maps`, or None (the first of :data:`C3D_PRESETS` that fits).
        up_axis: the file's up axis (one of :data:`manicast.data.rotations.UP_AXES`); default:
            found from the data.

    Returns:
        ``F`` frames per person of the mapped joints, metres, z up, float32, with the missing
        mask; ``rate_hz`` from the file; ``metadata`` holds the labels used, units, first frame
        (as the file numbers it, from 1), manufacturer software and subjects left out.

    Raises:
        DataError: for an unreadable or malformed file, unknown units, a bad rate, or no subject
            that holds the mapped labels (naming file, parameter and value).
        ValueError: for a bad ``up_axis``.
    """
    path = Path(path)
    if up_axis is not None and up_axis not in UP_AXES:
        raise ValueError(f"read_c3d: up_axis must be one of {UP_AXES} (got {up_axis!r})")
    points = read_c3d_points(path)
    by_subject: dict[str, dict[str, int]] = {}
    for index, label in enumerate(points.labels):
        subject, name = _split_label(label)
        by_subject.setdefault(subject, {}).setdefault(name, index)
    order = sorted(by_subject, key=lambda subject: -len(by_subject[subject]))  # most labels first
    groups = [(subject, set(by_subject[subject])) for subject in order]
    map_name, mapping = fit_joint_map(joint_map, groups, path, C3D_PRESETS)
    persons = [s for s, names in by_subject.items() if all(src in names for src in mapping.values())]
    ignored = sorted(s for s in by_subject if s not in persons)
    if ignored:
        logger.info("%s: subjects without the mapped labels left out: %s", path, ignored)
    joint_names = tuple(mapping)
    raw: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for subject in persons:
        idx = [by_subject[subject][src] for src in mapping.values()]
        raw[subject] = (points.positions[:, idx], points.gaps[:, idx])
    source_up = detect_up_axis(raw, joint_names, path) if up_axis is None else up_axis
    rotation = up_axis_rotation(source_up)
    scale = points.length_scale_m
    tracks = {
        subject: PersonTrack(positions=np.where(miss[..., None], 0.0, pos * scale) @ rotation.T, missing=miss)
        for subject, (pos, miss) in raw.items()
    }
    return check_episode(
        Episode(
            persons=tracks,
            joint_names=joint_names,
            rate_hz=points.rate_hz,
            name=path.stem,
            source=str(path),
            metadata={
                "format": "c3d",
                "joint_map": map_name,
                "labels": {j: mapping[j] for j in joint_names},
                "units": points.units,
                "length_scale_m": scale,
                "source_up_axis": source_up,
                "first_frame": points.first_frame,
                "manufacturer_software": points.software,
                "ignored_subjects": ignored,
            },
        )
    )


def write_c3d(path: str | Path, episode: Episode, *, units: str = "mm") -> Path:
    """Write an episode as a C3D file (z up, ``units``), readable by :func:`read_c3d` and C3D tools.

    Labels are the joint names, prefixed ``person:`` when the episode has several persons (or a
    person not named ``"subject"``); each object is one more point named as the object. Missing
    samples are written as ``(0, 0, 0)`` with residual -1 (the format's invalid point); transition
    windows become ``Transition start`` / ``Transition end`` events (context ``General``).

    Args:
        path: destination ``.c3d``.
        episode: the episode (metres, z up).
        units: ``"mm"`` (default, what C3D tools expect), ``"cm"`` or ``"m"``.

    Returns:
        The written path.

    Raises:
        ValueError: for unknown units, more than :data:`MAX_FRAMES` frames, or an episode whose
            points are not finite where observed.
    """
    path = Path(path)
    scale = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}.get(units)
    if scale is None:
        raise ValueError(f"write_c3d: units must be 'mm', 'cm' or 'm' (got {units!r})")
    prefix = len(episode.persons) > 1 or next(iter(episode.persons)) != DEFAULT_SUBJECT
    labels: list[str] = []
    columns: list[np.ndarray] = []
    gaps: list[np.ndarray] = []
    for person, track in episode.persons.items():
        labels += [f"{person}:{j}" if prefix else j for j in episode.joint_names]
        columns.append(track.positions.astype(np.float64))
        gaps.append(track.missing)
    for name, pos in episode.objects.items():
        labels.append(name)
        columns.append(np.asarray(pos, dtype=np.float64)[:, None])
        gaps.append(~np.isfinite(pos).all(axis=1)[:, None])
    xyz = np.concatenate(columns, axis=1) / scale  # (F, M, 3)
    missing = np.concatenate(gaps, axis=1)
    xyz[missing] = 0.0
    if not np.isfinite(xyz).all():
        raise ValueError("write_c3d: observed positions must be finite")
    ezc3d = _ezc3d()
    c3d = ezc3d.c3d()
    point = c3d["parameters"]["POINT"]
    point["RATE"]["value"] = [float(episode.rate_hz)]
    point["LABELS"]["value"] = labels
    point["UNITS"]["value"] = [units]
    frames, count = xyz.shape[:2]
    if frames > MAX_FRAMES:
        raise ValueError(
            f"write_c3d: {frames} frames; a C3D header counts at most {MAX_FRAMES} "
            f"({MAX_FRAMES / episode.rate_hz:.0f} s at {episode.rate_hz:g} Hz): write shorter pieces"
        )
    data = np.ones((4, count, frames))
    data[:3] = np.transpose(xyz, (2, 1, 0))
    c3d["data"]["points"] = data
    residuals = np.where(missing.T, -1.0, 0.0)[None]
    c3d["data"]["meta_points"] = {
        "residuals": residuals,
        "camera_masks": np.zeros((7, count, frames), dtype=bool),
    }
    c3d.add_parameter("POINT", "X_SCREEN", ["+X"])
    c3d.add_parameter("POINT", "Y_SCREEN", ["+Z"])
    c3d.add_parameter("MANUFACTURER", "COMPANY", ["manicast"])
    c3d.add_parameter("MANUFACTURER", "SOFTWARE", ["manicast"])
    subject = episode.reaching_person or ""
    for window in episode.transitions:
        for label, t in (("Transition start", window.start_s), ("Transition end", window.end_s)):
            c3d.add_event([int(t // 60), float(t % 60)], context="General", label=label, subject=subject)
    path.parent.mkdir(parents=True, exist_ok=True)
    c3d.write(str(path))
    return path
