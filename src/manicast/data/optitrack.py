"""OptiTrack (Motive) skeleton segments exported one CSV per segment, as in the KTH handovers.

Each pose file (``<person>_<segment>_pose_saved.csv``, or ``<object>_pose_saved.csv`` for a rigid
body such as the baton) has the header ``x,y,z,q0,q1,q2,q3``: the segment origin in metres and its
orientation quaternion, one row per frame at 120 Hz. Wrench (force/torque) files, whose header is
``Fx,...``, are not motion; they are listed in ``metadata["ignored_files"]`` (and logged). Every file
named ``*_pose_saved.csv`` must be a valid pose table: a malformed one, needed or optional, is an
error naming the file and the problem (a bad header is never reported as a missing segment).

A segment's origin is its proximal joint, so: shoulders = ``L/RUArm``, elbows = ``L/RFArm``,
wrists = ``L/RHand``, BackTop = ``neck`` (top of the chest), waist reference = ``hip``,
Head = ``head`` (its base).

Conventions measured on the KTH sample (tests check them):

* quaternions are ``(x, y, z, w)``, scalar last (ROS order): with that reading a child segment's
  origin is fixed in its parent's frame to 1e-6 m, and it drifts by centimetres with ``w`` first.
  :func:`quaternion_order` repeats that check; the reader stores its verdict in
  ``metadata["quaternion_order"]``. Only positions enter the episode.
* the up axis is found from the data: the axis along which head-minus-hip is largest (the KTH
  export is already z up, Motive's own default is y up); positions are rotated by
  :func:`manicast.data.rotations.up_axis_rotation` into z up.
"""

from __future__ import annotations

import logging
import math
import re
from pathlib import Path

import numpy as np

from manicast.conventions import MOCAP_RATE_HZ
from manicast.data.episode import Episode, PersonTrack
from manicast.data.plausibility import check_episode
from manicast.data.rotations import UP_AXES, quaternion_to_matrix, up_axis_rotation
from manicast.errors import DataError

logger = logging.getLogger(__name__)

#: Header of a pose file.
POSE_COLUMNS = ("x", "y", "z", "q0", "q1", "q2", "q3")
#: The 13 upper-body segments of an OptiTrack skeleton (lower-case).
SEGMENTS = (
    "hip",
    "ab",
    "chest",
    "neck",
    "head",
    "lshoulder",
    "rshoulder",
    "luarm",
    "ruarm",
    "lfarm",
    "rfarm",
    "lhand",
    "rhand",
)
#: Output joint name -> segment whose origin it is.
OPTITRACK_JOINT_SEGMENTS: dict[str, str] = {
    "BackTop": "neck",
    "LShoulderBack": "luarm",
    "RShoulderBack": "ruarm",
    "LElbowOut": "lfarm",
    "RElbowOut": "rfarm",
    "LWristOut": "lhand",
    "RWristOut": "rhand",
    "WaistLBack": "hip",
    "Head": "head",
}
#: Suffix of a pose file; every such file must be a valid ``x,y,z,q0,q1,q2,q3`` table.
_POSE_SUFFIX = "_pose_saved.csv"
_STEM = re.compile(r"^(?P<name>.+?)(?:_pose)?(?:_saved)?$", flags=re.IGNORECASE)


def _text_lines(path: Path) -> list[str]:
    """The lines of a UTF-8 text file (a byte-order mark dropped); :class:`DataError` if unreadable."""
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise DataError(path, "file", "cannot be read", err.strerror or str(err)) from None
    try:
        return raw.decode("utf-8-sig").splitlines()
    except UnicodeDecodeError as err:
        raise DataError(path, f"byte {err.start}", "not UTF-8 text", raw[err.start : err.start + 8]) from None


def read_pose_csv(path: str | Path) -> np.ndarray:
    """Read one ``x,y,z,q0,q1,q2,q3`` file.

    Args:
        path: the CSV file.

    Returns:
        ``(F, 7)`` float64: position in metres, then the four quaternion columns as written.

    Raises:
        DataError: for a wrong header, a row with the wrong column count, a malformed number, or
            a NaN/inf, naming the row and column.
    """
    path = Path(path)
    lines = _text_lines(path)
    if not lines:
        raise DataError(path, "header", f"empty file; expected the header {','.join(POSE_COLUMNS)}", "")
    header = tuple(c.strip() for c in lines[0].split(","))
    if header != POSE_COLUMNS:
        raise DataError(path, "header", f"expected {','.join(POSE_COLUMNS)}", lines[0][:200])
    rows = [(n, line.split(",")) for n, line in enumerate(lines[1:], start=2) if line.strip()]
    if not rows:
        raise DataError(path, "rows", "no data rows", 0)
    for lineno, cells in rows:
        if len(cells) != len(POSE_COLUMNS):
            raise DataError(path, f"line {lineno}", f"expected {len(POSE_COLUMNS)} columns", len(cells))
    try:
        table = np.array([cells for _, cells in rows], dtype=np.float64)
    except ValueError:
        for lineno, cells in rows:
            for column, cell in zip(POSE_COLUMNS, cells, strict=True):
                try:
                    float(cell)
                except ValueError:
                    raise DataError(
                        path, f"line {lineno} column {column}", "malformed number", cell
                    ) from None
        raise
    bad = np.argwhere(~np.isfinite(table))
    if bad.size:
        r, c = bad[0]
        raise DataError(path, f"line {rows[r][0]} column {POSE_COLUMNS[c]}", "must be finite", table[r, c])
    return table


def quaternion_order(parent: np.ndarray, child: np.ndarray) -> str:
    """Which quaternion order makes a child's origin fixed in its parent's frame.

    Args:
        parent: ``(F, 7)`` parent segment rows (position, quaternion columns as written).
        child: ``(F, 7)`` child segment rows.

    Returns:
        ``"xyzw"`` or ``"wxyz"``, whichever gives the smaller spread (metres) of
        ``R(q_parent)^T (p_child - p_parent)`` over frames.
    """
    delta = child[:, :3] - parent[:, :3]
    spread = {}
    for order, scalar_first in (("xyzw", False), ("wxyz", True)):
        rot = quaternion_to_matrix(parent[:, 3:], scalar_first=scalar_first)
        local = np.einsum("fji,fj->fi", rot, delta)
        spread[order] = float(np.linalg.norm(local.std(axis=0)))
    return min(spread, key=lambda order: spread[order])


def _detect_up_axis(directory: Path, persons: dict[str, dict[str, np.ndarray]]) -> str:
    """Signed axis along which heads sit above hips (mean over persons and frames)."""
    rise = np.mean(
        [(seg["head"][:, :3] - seg["hip"][:, :3]).mean(axis=0) for seg in persons.values()], axis=0
    )
    axis = int(np.argmax(np.abs(rise)))
    if not float(np.linalg.norm(rise)) >= 0.1:
        raise DataError(
            directory,
            "up axis",
            "heads sit within 10 cm of hips: cannot find the up axis; pass up_axis",
            rise.tolist(),
        )
    if abs(rise[axis]) < 0.8 * float(np.linalg.norm(rise)):
        raise DataError(directory, "up axis", "head-minus-hip does not point along one axis", rise.tolist())
    return ("" if rise[axis] > 0 else "-") + "xyz"[axis]


def read_optitrack_segments(
    directory: str | Path, *, rate_hz: float = MOCAP_RATE_HZ, up_axis: str | None = None
) -> Episode:
    """Read a directory of per-segment OptiTrack CSVs into an :class:`Episode`.

    Persons come from ``<person>_<segment>`` file names (KTH: ``giver``, ``taker``, sorted by name);
    any other pose file is an object track (KTH: ``baton``). If the persons are ``giver`` and
    ``taker``, ``reaching_person`` is the giver.

    Args:
        directory: the folder of CSVs.
        rate_hz: frame rate in Hz (the files store none; KTH: 120).
        up_axis: the source up axis (one of :data:`manicast.data.rotations.UP_AXES`); default:
            found from the data.

    Returns:
        Per person ``F`` frames of the joints in :data:`OPTITRACK_JOINT_SEGMENTS`, metres, z up,
        float32; ``objects`` holds each object's ``(F, 3)`` origin.

    Raises:
        DataError: if the folder has no person, a person lacks a needed segment, a file is
            malformed, or the files disagree on the number of frames.
    """
    root = Path(directory)
    if not root.is_dir():
        raise DataError(root, "directory", "is not a directory", str(root))
    if up_axis is not None and up_axis not in UP_AXES:
        raise ValueError(f"read_optitrack_segments: up_axis must be one of {UP_AXES} (got {up_axis!r})")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"read_optitrack_segments: rate_hz must be positive (got {rate_hz!r})")
    persons, objects, ignored, frames = _read_pose_files(root)
    if len(set(frames.values())) > 1:
        raise DataError(root, "frames", "pose files differ in length", frames)
    if not persons:
        raise DataError(root, "persons", "no <person>_<segment> pose files", sorted(frames))
    for person, segments in persons.items():
        absent = [s for s in OPTITRACK_JOINT_SEGMENTS.values() if s not in segments]
        if absent:
            raise DataError(root, f"person {person!r}", "segment file missing", absent[0])
    source_up = _detect_up_axis(root, persons) if up_axis is None else up_axis
    rotation = up_axis_rotation(source_up)
    tracks = {
        person: PersonTrack.from_positions(
            np.stack([segments[s][:, :3] for s in OPTITRACK_JOINT_SEGMENTS.values()], axis=1) @ rotation.T
        )
        for person, segments in persons.items()
    }
    first_person = next(iter(persons.values()))
    return check_episode(
        Episode(
            persons=tracks,
            joint_names=tuple(OPTITRACK_JOINT_SEGMENTS),
            rate_hz=rate_hz,
            name=root.name,
            source=str(root),
            reaching_person="giver" if set(persons) == {"giver", "taker"} else None,
            objects={name: table[:, :3] @ rotation.T for name, table in objects.items()},
            metadata={
                "format": "optitrack-segments",
                "source_up_axis": source_up,
                "quaternion_order": quaternion_order(first_person["luarm"], first_person["lfarm"]),
                "segments": {p: sorted(s) for p, s in persons.items()},
                "ignored_files": ignored,
            },
        )
    )


def _read_pose_files(
    root: Path,
) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, np.ndarray], list[str], dict[str, int]]:
    """The pose CSVs of ``root``, read.

    Returns:
        Per person its segments' tables, the objects' tables, the files ignored (not pose files), and
        each pose file's frame count.
    """
    persons: dict[str, dict[str, np.ndarray]] = {}
    objects: dict[str, np.ndarray] = {}
    ignored: list[str] = []
    frames: dict[str, int] = {}
    for csv in sorted(root.glob("*.csv")):
        if not csv.is_file():
            raise DataError(csv, "file", "is not a regular file", csv.name)
        if not _is_pose_file(csv):
            ignored.append(csv.name)
            continue
        table = read_pose_csv(csv)  # a pose file with a bad header or rows is an error, never dropped
        frames[csv.name] = table.shape[0]
        name = _stem_name(csv)
        person, _, segment = name.partition("_")
        if segment.lower() in SEGMENTS:
            persons.setdefault(person, {})[segment.lower()] = table
        else:
            objects[name] = table
    return persons, objects, ignored, frames


def _stem_name(csv: Path) -> str:
    """The name part of a CSV's stem (without ``_pose`` / ``_saved``)."""
    match = _STEM.match(csv.stem)
    if match is None:  # the pattern matches every non-empty stem
        raise DataError(csv, "file name", "has no name before .csv", csv.name)
    return match["name"]


def _is_pose_file(csv: Path) -> bool:
    """Named as a pose file (``*_pose.csv`` or ``<person>_<segment>``), or with a pose header."""
    stem_name = _stem_name(csv)
    named_segment = stem_name.partition("_")[2].lower() in SEGMENTS
    if csv.name.lower().endswith(_POSE_SUFFIX) or named_segment:
        return True
    with csv.open("rb") as fh:
        first = fh.readline().decode("utf-8-sig", errors="replace")
    if tuple(c.strip() for c in first.split(",")) != POSE_COLUMNS:
        # Not named as a pose file and no pose header (KTH: Wrench_*_saved.csv): not motion.
        logger.info("%s: not a pose file (header %r); ignored", csv, first.strip()[:80])
        return False
    return True
