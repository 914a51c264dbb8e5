"""The Acclaim AMC motion file: per frame, the root's channels and each bone's dof values.

Angles follow ``:DEGREES`` / ``:RADIANS`` (default: the skeleton's unit). A regular file (every frame
lists the same bones in the same order, as CMU's do) is parsed in one numpy conversion; anything else
line by line, with an error naming the first offending line.
"""

from __future__ import annotations

import logging
import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from manicast.data.cmu.asf import AsfSkeleton
from manicast.errors import DataError

logger = logging.getLogger(__name__)

_NAME_AT_LINE_START = re.compile(r"\n[ \t]*([A-Za-z_][^ \t\n]*)")  # a bone name opening a line


@dataclass(frozen=True)
class AmcMotion:
    """Per-frame AMC values.

    Attributes:
        source: the AMC file.
        frame_numbers: ``(F,)`` int frame numbers as written (consecutive).
        values: bone -> ``(F, n)`` float64 values in file order and file units (``root``
            included; bones without dof absent).
        degrees: whether angles are in degrees.
    """

    source: str
    frame_numbers: np.ndarray
    values: dict[str, np.ndarray]
    degrees: bool

    @property
    def num_frames(self) -> int:
        """Number of frames ``F``."""
        return int(self.frame_numbers.shape[0])


def _is_frame_marker(tokens: list[str]) -> bool:
    return len(tokens) == 1 and tokens[0].isdigit()


def parse_amc(path: str | Path, skeleton: AsfSkeleton) -> AmcMotion:
    """Parse an AMC motion file against its skeleton (vectorised for regular files).

    A regular file (every frame lists the same bones in the same order, as CMU's do) is parsed
    with one numpy conversion; anything else goes through a line-by-line reader that either
    succeeds (bones in varying order) or reports the first offending line.

    Args:
        path: the ``.amc`` file.
        skeleton: the trial's skeleton from :func:`parse_asf`.

    Returns:
        The motion, ``F`` frames.

    Raises:
        DataError: for a bone missing from the ASF, a bone missing from a frame, a wrong number of
            values, a malformed or non-finite number, or non-consecutive frame numbers.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as err:
        raise DataError(path, "file", "cannot be read", str(err)) from None
    lines = text.splitlines()
    degrees = skeleton.degrees
    start = 0
    while start < len(lines):
        stripped = lines[start].strip()
        if stripped and not stripped.startswith("#") and not stripped.startswith(":"):
            break
        if stripped.upper() == ":DEGREES":
            degrees = True
        elif stripped.upper() == ":RADIANS":
            degrees = False
        start += 1
    first = lines[start].split() if start < len(lines) else []
    if not _is_frame_marker(first):
        raise DataError(path, f"line {start + 1}", "expected a frame number", lines[start] if first else "")
    layout: list[tuple[str, int]] = []
    for line in lines[start + 1 :]:
        tokens = line.split()
        if not tokens:
            continue
        if _is_frame_marker(tokens):
            break
        layout.append((tokens[0], len(tokens) - 1))
    fast = _parse_amc_regular(path, skeleton, "\n" + "\n".join(lines[start:]), layout, degrees)
    if fast is not None:
        return fast
    logger.debug("%s: not a regular layout (or a bad value); parsing line by line", path)
    return _parse_amc_lines(path, skeleton, lines, start, degrees)


def _expected_bones(skeleton: AsfSkeleton) -> set[str]:
    return {"root"} | {b.name for b in skeleton.bones.values() if b.dof}


def _parse_amc_regular(
    path: Path, skeleton: AsfSkeleton, body: str, layout: list[tuple[str, int]], degrees: bool
) -> AmcMotion | None:
    """One-shot numpy parse; ``None`` when the file is not regular or has a bad value.

    Bone names are checked against frame 0's layout repeated, then removed, and every number is
    read by one C-level ``np.fromstring``.
    """
    names = [n for n, _ in layout]
    if set(names) != _expected_bones(skeleton) or len(set(names)) != len(names):
        return None
    if any(count != skeleton.dof_count(n) for n, count in layout):
        return None
    found = _NAME_AT_LINE_START.findall(body)
    frames, rest = divmod(len(found), len(names))
    if rest or found != names * frames:
        return None
    period = 1 + sum(count for _, count in layout)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            numbers = np.fromstring(_NAME_AT_LINE_START.sub("\n", body), sep=" ")
        except (ValueError, DeprecationWarning):
            return None
    if numbers.size != frames * period:
        return None
    table = numbers.reshape(frames, period)
    frame_numbers = table[:, 0].astype(np.int64)
    if (frame_numbers != table[:, 0]).any() or (np.diff(frame_numbers) != 1).any():
        return None
    if not np.isfinite(table).all():
        return None
    values, col = {}, 1
    for bname, count in layout:
        values[bname] = table[:, col : col + count]
        col += count
    return AmcMotion(source=str(path), frame_numbers=frame_numbers, values=values, degrees=degrees)


def _bone_row(
    path: Path,
    skeleton: AsfSkeleton,
    expected: set[str],
    frame: dict[str, list[float]],
    tokens: list[str],
    where: str,
) -> list[float]:
    """The values of one bone line ``<bone> <v1> ... <vn>`` of the frame being read (degrees or rad)."""
    bname, raw_values = tokens[0], tokens[1:]
    if bname != "root" and bname not in skeleton.bones:
        raise DataError(path, where, f"bone not in the ASF {skeleton.source}", bname)
    if bname not in expected:
        raise DataError(path, where, "bone has no dof in the ASF", raw_values)
    if bname in frame:
        raise DataError(path, where, "bone listed twice in one frame", bname)
    count = skeleton.dof_count(bname)
    if len(raw_values) != count:
        raise DataError(path, where, f"expected {count} values", raw_values)
    row = []
    for token in raw_values:
        try:
            value = float(token)
        except ValueError:
            raise DataError(path, where, "malformed number", token) from None
        if not math.isfinite(value):
            raise DataError(path, where, "must be finite", token)
        row.append(value)
    return row


def _parse_amc_lines(
    path: Path, skeleton: AsfSkeleton, lines: list[str], start: int, degrees: bool
) -> AmcMotion:
    """Line-by-line parse with precise errors (irregular files and diagnostics)."""
    expected = _expected_bones(skeleton)
    frames: list[dict[str, list[float]]] = []
    numbers: list[int] = []
    marker_line = start + 1

    def close_frame() -> None:
        if frames:
            absent = sorted(expected - set(frames[-1]))
            if absent:
                raise DataError(path, f"frame {numbers[-1]} (line {marker_line})", "bone missing", absent[0])

    for lineno in range(start + 1, len(lines) + 1):
        tokens = lines[lineno - 1].split()
        if not tokens:
            continue
        if _is_frame_marker(tokens):
            close_frame()
            number = int(tokens[0])
            if numbers and number != numbers[-1] + 1:
                raise DataError(
                    path, f"line {lineno}: frame number", f"expected {numbers[-1] + 1} (consecutive)", number
                )
            numbers.append(number)
            frames.append({})
            marker_line = lineno
            continue
        if not frames:
            raise DataError(path, f"line {lineno}", "expected a frame number", lines[lineno - 1])
        where = f"line {lineno}: frame {numbers[-1]} bone {tokens[0]!r}"
        frames[-1][tokens[0]] = _bone_row(path, skeleton, expected, frames[-1], tokens, where)
    close_frame()
    if not frames:
        raise DataError(path, "frames", "the file has no frames", 0)
    values = {b: np.array([f[b] for f in frames], dtype=np.float64) for b in sorted(expected)}
    return AmcMotion(
        source=str(path), frame_numbers=np.array(numbers, dtype=np.int64), values=values, degrees=degrees
    )
