"""OptiTrack Motive "Export Tracking Data" CSV: one file per take, every asset of the take.

Layout (format versions 1.2x, Motive 2 and 3)::

    Format Version,1.24,Take Name,T,...,Export Frame Rate,120.000000,...,Length Units,Millimeters,...
    <blank>
    ,Type,Rigid Body,Rigid Body,...,Marker,Marker,Marker,...
    ,Name,Glider,Glider,...,Glider:Marker 001,Glider:Marker 001,...
    ,ID,<id>,<id>,...
    ,Parent,...                      (Motive 3 only)
    ,,Rotation,Rotation,...,Position,Position,Position,...
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,...
    0,0.000000,...

One column per coordinate; the ``Type``/``Name``/``ID``/``Parent`` labels may sit in the first or
the second cell. Trackables are ``Marker``, ``Rigid Body``, ``Rigid Body Marker``, ``Bone``
(skeleton segments) and ``Bone Marker``; only their ``Position`` X/Y/Z columns are read (rotations,
``Mean Marker Error`` and ``Marker Quality`` are skipped). Names are ``Asset:Name``: the asset is
the person (a skeleton or a marker set), the name goes through a joint map
(:mod:`manicast.data.joint_maps`: default ``motive-skeleton`` bones, else ``comad`` markers; or a
user map). An asset that lacks a mapped name is not a person; a rigid body that is not a person's
is kept as an object track. Where one short name is used by several types in an asset, the first
of :data:`TYPE_PRIORITY` wins.

* Missing: an empty cell, or an exact ``(0, 0, 0)``, is ``missing=True``; a frame number the file
  skips is a missing frame.
* Units from ``Length Units`` (``Millimeters``, ``Centimeters``, ``Meters``; none: metres, the
  Motive 1.x export, with a warning); rate from ``Export Frame Rate`` (else ``Capture Frame Rate``)
  and checked against the ``Time`` column; up axis found from the data (Motive's default is y up)
  unless given.
"""

from __future__ import annotations

import csv
import io
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from manicast.data.episode import Episode, PersonTrack
from manicast.data.joint_maps import detect_up_axis, fit_joint_map
from manicast.data.plausibility import check_episode
from manicast.data.rotations import UP_AXES, up_axis_rotation
from manicast.errors import DataError

logger = logging.getLogger(__name__)

#: ``Length Units`` value (lower case) -> metres per unit.
LENGTH_UNITS_M: dict[str, float] = {"millimeters": 1e-3, "centimeters": 1e-2, "meters": 1.0}
#: Trackable types whose positions are read, in the order that wins a name clash within an asset.
TYPE_PRIORITY: tuple[str, ...] = ("Bone", "Rigid Body", "Marker", "Bone Marker", "Rigid Body Marker")
#: Presets tried, in order, when no joint map is given.
MOTIVE_PRESETS: tuple[str, ...] = ("motive-skeleton", "comad")
_HEADER_LABELS = ("Type", "Name", "ID", "Parent")


@dataclass
class MotiveTrackable:
    """One trackable's position track.

    Attributes:
        type: a :data:`TYPE_PRIORITY` type.
        asset: the asset (``Skeleton 001``, a marker set, ``""`` for a rigid body's own name).
        name: the name within the asset (a rigid body's is its asset name).
        id: Motive's ID cell.
        positions: ``(F, 3)`` float64 in file units, NaN where missing.
    """

    type: str
    asset: str
    name: str
    id: str
    positions: np.ndarray


@dataclass
class MotiveTake:
    """A parsed Motive CSV.

    Attributes:
        source: the file.
        info: the first line's ``key -> value`` pairs (``Format Version``, ``Take Name``, ...).
        frame_numbers: ``(F,)`` int64 frame numbers, consecutive (frames the file skips added).
        rate_hz: frames per second.
        length_scale_m: metres per file unit.
        trackables: positional trackables in column order.
        skipped_columns: how many data columns were not positions (rotations, quality, ...).
    """

    source: str
    info: dict[str, str]
    frame_numbers: np.ndarray
    rate_hz: float
    length_scale_m: float
    trackables: list[MotiveTrackable] = field(default_factory=list)
    skipped_columns: int = 0


def _split_name(kind: str, name: str) -> tuple[str, str]:
    if kind == "Rigid Body":
        return name, name
    asset, sep, short = name.rpartition(":")
    return (asset, short) if sep else ("", name)


def _number(text: str, path: Path, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise DataError(path, where, "malformed number", text) from None
    if not math.isfinite(value):
        raise DataError(path, where, "must be finite", text)
    return value


def _cell(row: list[str], i: int) -> str:
    return row[i].strip() if i < len(row) else ""


def _read_rows(path: Path) -> list[list[str]]:
    """The CSV rows of a UTF-8 file (byte-order mark dropped) that starts as a Motive export."""
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as err:
        raise DataError(path, "file", "cannot be read", err.strerror or str(err)) from None
    except UnicodeDecodeError as err:
        raise DataError(path, f"byte {err.start}", "not UTF-8 text", None) from None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or _cell(rows[0], 0) != "Format Version":
        first = rows[0][:4] if rows else []
        raise DataError(path, "line 1", "not a Motive export (expected 'Format Version,...')", first)
    return rows


def _parse_header(
    path: Path, rows: list[list[str]], frame_row: int
) -> tuple[dict[str, list[str]], list[str]]:
    """The ``Type``/``Name``/``ID``/``Parent`` rows (label in cell 1 or 2) and the property row."""
    header: dict[str, list[str]] = {}
    props: list[str] | None = None
    for lineno, row in enumerate(rows[1:frame_row], start=2):
        if not any(c.strip() for c in row):
            continue
        label = _cell(row, 0) or _cell(row, 1)
        if label in _HEADER_LABELS:
            header[label] = [c.strip() for c in row[2:]]
        elif not label:
            props = [c.strip() for c in row[2:]]
        else:
            raise DataError(path, f"line {lineno}", "unexpected header row", row[:4])
    for needed in ("Type", "Name"):
        if needed not in header:
            raise DataError(path, "header", f"no '{needed}' row", sorted(header))
    if props is None:
        raise DataError(path, "header", "no Rotation/Position row above the 'Frame' row", None)
    return header, props


def _position_columns(
    header: dict[str, list[str]], props: list[str], axes: list[str]
) -> tuple[dict[tuple[str, str, str], dict[str, int]], int]:
    """``(type, name, id) -> {axis: column}`` of the Position columns, and how many were skipped.

    Some versions write a trackable's type/name/ID only in its first column; an empty cell takes
    the one on its left.
    """
    types, names, ids = header["Type"], header["Name"], header.get("ID", [])
    groups: dict[tuple[str, str, str], dict[str, int]] = {}
    skipped = 0
    last = ("", "", "")
    for i, axis in enumerate(axes):
        named = _cell(names, i)
        key = (_cell(types, i) or last[0], named or last[1], _cell(ids, i) or (last[2] if not named else ""))
        last = key
        if _cell(props, i) != "Position" or key[0] not in TYPE_PRIORITY or axis not in ("X", "Y", "Z"):
            skipped += 1
            continue
        groups.setdefault(key, {})[axis] = i + 2
    return groups, skipped


def _frame_numbers(path: Path, data: list[tuple[int, list[str]]]) -> np.ndarray:
    """``(rows,)`` int64 frame numbers, checked to increase."""
    frames = np.array([_number(r[0], path, f"line {n} column Frame") for n, r in data])
    if np.any(frames != np.round(frames)) or np.any(np.diff(frames) <= 0):
        bad = int(np.argmax(np.diff(frames) <= 0)) + 1 if len(frames) > 1 else 0
        where = f"line {data[bad][0]} column Frame"
        raise DataError(path, where, "frame numbers must be increasing integers", data[bad][1][0])
    return frames.astype(np.int64)


def _position_table(path: Path, data: list[tuple[int, list[str]]], columns: list[int]) -> np.ndarray:
    """``(rows, len(columns))`` float64 of the given columns, NaN at empty cells."""
    cells = np.array([[_cell(r, c) for c in columns] for _, r in data], dtype=object).reshape(len(data), -1)
    empty = cells == ""
    try:
        table = np.where(empty, "nan", cells).astype(np.float64)
    except ValueError:
        table = None
    if table is None or not np.isfinite(table[~empty]).all():
        for (lineno, _), row_cells, row_empty in zip(data, cells, empty, strict=True):
            for c, cell, blank in zip(columns, row_cells, row_empty, strict=True):
                if not blank:
                    _number(cell, path, f"line {lineno} column {c + 1}")
    assert table is not None  # every cell parsed (a bad one raised above)
    return table


def _length_scale(path: Path, info: dict[str, str]) -> float:
    units = info.get("Length Units")
    if units is None:
        logger.warning("%s: no 'Length Units' in the header; taking metres (Motive 1.x exports)", path)
        return 1.0
    scale = LENGTH_UNITS_M.get(units.lower())
    if scale is None:
        raise DataError(
            path, "Length Units", f"unknown unit (expected one of {sorted(LENGTH_UNITS_M)})", units
        )
    return scale


def parse_motive_csv(path: str | Path) -> MotiveTake:
    """Parse a Motive tracking-data CSV (see the module docstring).

    Returns:
        The take, positions in file units.

    Raises:
        DataError: for a file that is not a Motive export, a header without ``Frame`` row or
            positions, bad units or rate, a row of the wrong width, a malformed number, or frame
            numbers that do not increase (naming the line and column).
    """
    path = Path(path)
    rows = _read_rows(path)
    cells = [c.strip() for c in rows[0]]
    info = {cells[i]: cells[i + 1] for i in range(0, len(cells) - 1, 2) if cells[i]}
    frame_row = next((i for i, r in enumerate(rows) if _cell(r, 0) == "Frame"), None)
    if frame_row is None:
        raise DataError(path, "header", "no 'Frame,Time (Seconds),...' row", None)
    header, props = _parse_header(path, rows, frame_row)
    axes = [c.strip() for c in rows[frame_row][2:]]
    groups, skipped = _position_columns(header, props, axes)
    if not groups:
        kinds = sorted(set(header["Type"]))
        raise DataError(path, "header", "no Position X/Y/Z columns of markers, rigid bodies or bones", kinds)
    for (kind, name, _), cols in groups.items():
        if set(cols) != {"X", "Y", "Z"}:
            raise DataError(path, f"{kind} {name!r}", "needs Position X, Y and Z columns", sorted(cols))
    start = frame_row + 2
    data = [(n, r) for n, r in enumerate(rows[frame_row + 1 :], start=start) if any(c.strip() for c in r)]
    if not data:
        raise DataError(path, "rows", "no frames", 0)
    width = len(axes) + 2
    for lineno, row in data:
        if len(row) > width and any(c.strip() for c in row[width:]):
            raise DataError(path, f"line {lineno}", f"expected at most {width} cells", len(row))
    frames = _frame_numbers(path, data)
    keys = list(groups)
    table = _position_table(path, data, [groups[k][axis] for k in keys for axis in "XYZ"])
    count = int(frames[-1] - frames[0]) + 1
    positions = np.full((count, table.shape[1]), np.nan)
    positions[frames - frames[0]] = table
    trackables = [
        MotiveTrackable(kind, *_split_name(kind, name), ident, positions[:, 3 * k : 3 * k + 3].copy())
        for k, (kind, name, ident) in enumerate(keys)
    ]
    return MotiveTake(
        source=str(path),
        info=info,
        frame_numbers=np.arange(count, dtype=np.int64) + int(frames[0]),
        rate_hz=_rate(path, info, data),
        length_scale_m=_length_scale(path, info),
        trackables=trackables,
        skipped_columns=skipped,
    )


def _rate(path: Path, info: dict[str, str], data: list[tuple[int, list[str]]]) -> float:
    """``Export Frame Rate`` (else ``Capture Frame Rate``), checked against the Time column."""
    key = "Export Frame Rate" if "Export Frame Rate" in info else "Capture Frame Rate"
    if key not in info:
        raise DataError(path, "header", "no 'Export Frame Rate' or 'Capture Frame Rate'", sorted(info))
    rate = _number(info[key], path, key)
    if not rate > 0:
        raise DataError(path, key, "must be a positive number of Hz", info[key])
    if len(data) > 1 and len(data[0][1]) > 1 and data[0][1][1].strip():
        frames = np.array([float(r[0]) for _, r in data])
        times = np.array([_number(r[1], path, f"line {n} column Time") for n, r in data])
        measured = float(np.median(np.diff(times) / np.diff(frames)))
        if not abs(measured * rate - 1.0) < 0.01:
            raise DataError(path, key, f"disagrees with the Time column ({1 / measured:.3f} Hz)", info[key])
    return rate


def read_motive_csv(
    path: str | Path,
    *,
    joint_map: Mapping[str, str] | str | None = None,
    up_axis: str | None = None,
) -> Episode:
    """Read a Motive tracking-data CSV into an :class:`Episode`.

    Args:
        path: the ``.csv`` export.
        joint_map: output joint -> bone or marker name (without the asset prefix), a preset name
            of :mod:`manicast.data.joint_maps`, or None (the first of :data:`MOTIVE_PRESETS` that
            fits).
        up_axis: the export's up axis (one of :data:`manicast.data.rotations.UP_AXES`); default:
            found from the data.

    Returns:
        One person per asset holding every mapped name, ``F`` frames, metres, z up, float32,
        with the missing mask; rigid bodies of no person as ``objects`` (NaN-free: missing
        samples of an object are held from the nearest seen one, and listed in
        ``metadata["object_missing_frames"]``).

    Raises:
        DataError: for a malformed file (see :func:`parse_motive_csv`) or no asset that holds
            the mapped names.
        ValueError: for a bad ``up_axis``.
    """
    path = Path(path)
    if up_axis is not None and up_axis not in UP_AXES:
        raise ValueError(f"read_motive_csv: up_axis must be one of {UP_AXES} (got {up_axis!r})")
    take = parse_motive_csv(path)
    by_asset: dict[str, dict[str, MotiveTrackable]] = {}
    for kind in TYPE_PRIORITY:
        for t in take.trackables:
            if t.type == kind:
                by_asset.setdefault(t.asset, {}).setdefault(t.name, t)
    order = sorted(by_asset, key=lambda a: (a == "", -len(by_asset[a]), a))  # named, most names first
    groups = [(asset, set(by_asset[asset])) for asset in order]
    map_name, mapping = fit_joint_map(joint_map, groups, path, MOTIVE_PRESETS)
    persons = [a for a, names in by_asset.items() if all(src in names for src in mapping.values())]
    joint_names = tuple(mapping)
    raw: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for asset in persons:
        pos = np.stack([by_asset[asset][src].positions for src in mapping.values()], axis=1)
        missing = ~np.isfinite(pos).all(axis=2) | (pos == 0).all(axis=2)
        raw[asset or "subject"] = (pos, missing)
    source_up = detect_up_axis(raw, joint_names, path) if up_axis is None else up_axis
    rotation = up_axis_rotation(source_up)
    scale = take.length_scale_m
    tracks = {
        name: PersonTrack(positions=np.where(miss[..., None], 0.0, pos * scale) @ rotation.T, missing=miss)
        for name, (pos, miss) in raw.items()
    }
    used = {id(by_asset[a][src]) for a in persons for src in mapping.values()}
    objects: dict[str, np.ndarray] = {}
    object_missing: dict[str, int] = {}
    for t in take.trackables:
        if t.type != "Rigid Body" or id(t) in used:
            continue
        seen = np.isfinite(t.positions).all(axis=1) & ~(t.positions == 0).all(axis=1)
        if not seen.any():
            continue
        frames = np.arange(len(seen))
        held = np.stack([np.interp(frames, frames[seen], t.positions[seen, k]) for k in range(3)], axis=1)
        objects[t.name] = (held * scale) @ rotation.T
        object_missing[t.name] = int((~seen).sum())
    return check_episode(
        Episode(
            persons=tracks,
            joint_names=joint_names,
            rate_hz=take.rate_hz,
            name=take.info.get("Take Name") or path.stem,
            source=str(path),
            objects=objects,
            metadata={
                "format": "motive-csv",
                "format_version": take.info.get("Format Version"),
                "joint_map": map_name,
                "names": {j: mapping[j] for j in joint_names},
                "length_units": take.info.get("Length Units", "Meters (assumed)"),
                "length_scale_m": scale,
                "source_up_axis": source_up,
                "first_frame": int(take.frame_numbers[0]),
                "assets": sorted(by_asset),
                "object_missing_frames": object_missing,
            },
        )
    )
