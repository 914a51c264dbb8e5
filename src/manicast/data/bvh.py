"""Biovision Hierarchy (BVH) motion: reader, writer, and CMU ASF/AMC -> BVH conversion.

A BVH file has a ``HIERARCHY`` (joints with an ``OFFSET`` from their parent in the parent's frame,
``CHANNELS`` they animate, ``End Site`` leaves) and a ``MOTION`` table, one line per frame, one
column per channel in file order. A joint's position is its origin (the start of its bone):

* local translation = ``OFFSET``, where the joint has position channels their values instead (per
  axis: a position channel replaces the offset, as Blender's ``io_anim_bvh`` and MotionBuilder read
  them; Bandai Namco's files give every joint position channels equal to its offset, CMU's root has
  a zero offset); local rotation = the product of its rotation channels in the order listed
  (``Zrotation Xrotation Yrotation`` -> ``Rz @ Rx @ Ry``);
* ``G = G_parent @ R_local`` and ``p = p_parent + G_parent @ t_local``.

:func:`read_bvh` takes a file as it comes: the joint-naming convention (CMU, Bandai Namco, LaFAN1,
Mixamo, SMPL; :mod:`manicast.data.bvh_conventions`), the length unit (from the arm's length) and
the up axis (from the trunk) are detected unless given, and recorded in the episode's metadata.
CMU's BVH release (the cgspeed conversion) comes out as before: ASF length units (0.056444 m each),
y up (rotated into z up like :mod:`manicast.data.cmu`). For the CoMaD joint set (CMU names):
shoulder = ``LeftArm`` (start of the upper arm), elbow = ``LeftForeArm``, wrist = ``LeftHand``,
BackTop = ``Neck`` (end of the thorax), waist reference = ``Hips``, Head = ``Head`` (its base).
"""

from __future__ import annotations

import io
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from manicast.data.bvh_conventions import (
    CONVENTIONS,
    LENGTH_UNITS,
    arm_length,
    detect_convention,
    detect_length_unit,
    detect_up_axis,
    parse_length_unit,
)
from manicast.data.cmu import (
    CMU_RATE_HZ,
    AsfSkeleton,
    asf_forward_kinematics,
    parse_amc,
    parse_asf,
)
from manicast.data.episode import Episode, PersonTrack
from manicast.data.plausibility import check_episode
from manicast.data.rotations import euler_to_matrix, matrix_to_euler, up_axis_rotation
from manicast.errors import DataError
from manicast.skeleton import REQUIRED_JOINTS

#: Output joint name -> BVH joint of CMU's BVH release (the ``cmu`` convention's map).
CMU_BVH_JOINTS: dict[str, str] = {k: v[0] for k, v in CONVENTIONS["cmu"].joint_map.items()}

#: ASF bone -> the CMU BVH joint at the bone's start (the BVH joint that rotates that bone).
ASF_TO_CMU_BVH: dict[str, str] = {
    "root": "Hips",
    "lhipjoint": "LHipJoint",
    "lfemur": "LeftUpLeg",
    "ltibia": "LeftLeg",
    "lfoot": "LeftFoot",
    "ltoes": "LeftToeBase",
    "rhipjoint": "RHipJoint",
    "rfemur": "RightUpLeg",
    "rtibia": "RightLeg",
    "rfoot": "RightFoot",
    "rtoes": "RightToeBase",
    "lowerback": "LowerBack",
    "upperback": "Spine",
    "thorax": "Spine1",
    "lowerneck": "Neck",
    "upperneck": "Neck1",
    "head": "Head",
    "lclavicle": "LeftShoulder",
    "lhumerus": "LeftArm",
    "lradius": "LeftForeArm",
    "lwrist": "LeftHand",
    "lhand": "LeftFingerBase",
    "lfingers": "LeftHandIndex1",
    "lthumb": "LThumb",
    "rclavicle": "RightShoulder",
    "rhumerus": "RightArm",
    "rradius": "RightForeArm",
    "rwrist": "RightHand",
    "rhand": "RightFingerBase",
    "rfingers": "RightHandIndex1",
    "rthumb": "RThumb",
}

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")


@dataclass(frozen=True)
class BvhJoint:
    """One BVH joint (or ``End Site``).

    Attributes:
        name: joint name; an End Site is named ``<parent>_end``.
        parent: index of the parent joint, ``-1`` for the root.
        offset: ``(3,)`` offset from the parent, in the parent's frame, file units.
        channels: animated channels in file order, from :data:`POSITION_CHANNELS` and
            :data:`ROTATION_CHANNELS`.
        end_site: whether this is an ``End Site`` (no channels, no children).
    """

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...] = ()
    end_site: bool = False


@dataclass(frozen=True)
class BvhFile:
    """A parsed BVH file.

    Attributes:
        source: the file.
        joints: joints in file (depth-first) order, End Sites included.
        frame_time_s: seconds per frame.
        values: ``(F, C)`` float64 channel values in file units (rotations in degrees).
    """

    source: str
    joints: tuple[BvhJoint, ...]
    frame_time_s: float
    values: np.ndarray

    @property
    def num_frames(self) -> int:
        """Number of frames ``F``."""
        return int(self.values.shape[0])


class _Tokens:
    """Hierarchy tokens with their line numbers, for precise errors."""

    def __init__(self, path: Path, lines: list[str]):
        self.path = path
        self.items = [(tok, n) for n, line in enumerate(lines, start=1) for tok in line.split()]
        self.pos = 0

    def line(self) -> int:
        return self.items[min(self.pos, len(self.items) - 1)][1] if self.items else 0

    def next(self, what: str) -> str:
        if self.pos >= len(self.items):
            raise DataError(self.path, "HIERARCHY", f"file ends where {what} was expected", None)
        tok = self.items[self.pos][0]
        self.pos += 1
        return tok

    def expect(self, word: str) -> None:
        line = self.line()
        tok = self.next(word)
        if tok.upper() != word.upper():
            raise DataError(self.path, f"line {line}", f"expected {word!r}", tok)

    def number(self, what: str) -> float:
        line = self.line()
        tok = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise DataError(self.path, f"line {line}: {what}", "malformed number", tok) from None
        if not math.isfinite(value):
            raise DataError(self.path, f"line {line}: {what}", "must be finite", tok)
        return value


#: Deepest joint chain a BVH hierarchy may have (a human skeleton has about 10; the parser and the
#: forward kinematics recurse per level).
MAX_HIERARCHY_DEPTH: int = 256


def _read_channels(tokens: _Tokens, name: str, line: int) -> tuple[str, ...]:
    """The channel names after a joint's ``CHANNELS`` keyword (count, then distinct names)."""
    count = tokens.number(f"{name} CHANNELS count")
    if count != int(count) or count < 0:
        raise DataError(tokens.path, f"line {line}: {name} CHANNELS", "bad count", count)
    channels = tuple(tokens.next("a channel name") for _ in range(int(count)))
    allowed = POSITION_CHANNELS + ROTATION_CHANNELS
    bad = [c for c in channels if c not in allowed]
    if bad or len(set(channels)) != len(channels):
        where = f"line {line}: {name} CHANNELS"
        raise DataError(tokens.path, where, f"expected distinct {allowed}", channels)
    return channels


def _parse_hierarchy(tokens: _Tokens) -> list[BvhJoint]:
    joints: list[BvhJoint] = []

    def block(name: str, parent: int, end_site: bool, depth: int = 0) -> None:
        if depth > MAX_HIERARCHY_DEPTH:
            raise DataError(
                tokens.path,
                f"line {tokens.line()}: joint {name!r}",
                f"hierarchy nested deeper than {MAX_HIERARCHY_DEPTH} joints",
                depth,
            )
        tokens.expect("{")
        offset = None
        channels: tuple[str, ...] = ()
        index = len(joints)
        joints.append(BvhJoint(name, parent, np.zeros(3), (), end_site))
        while True:
            line = tokens.line()
            tok = tokens.next("'}'")
            key = tok.upper()
            if key == "OFFSET":
                offset = np.array([tokens.number(f"{name} OFFSET") for _ in range(3)])
            elif key == "CHANNELS" and not end_site:
                channels = _read_channels(tokens, name, line)
            elif key == "JOINT" and not end_site:
                block(tokens.next("a joint name"), index, False, depth + 1)
            elif key == "END" and not end_site:
                tokens.expect("Site")
                block(f"{name}_end", index, True, depth + 1)
            elif tok == "}":
                break
            else:
                raise DataError(tokens.path, f"line {line}: joint {name!r}", "unexpected token", tok)
        if offset is None:
            raise DataError(tokens.path, f"joint {name!r}", "has no OFFSET", None)
        joints[index] = BvhJoint(name, parent, offset, channels, end_site)

    tokens.expect("HIERARCHY")
    tokens.expect("ROOT")
    block(tokens.next("the root name"), -1, False)
    if tokens.pos < len(tokens.items):
        raise DataError(
            tokens.path,
            f"line {tokens.line()}",
            "unexpected token after the root (one ROOT only)",
            tokens.items[tokens.pos][0],
        )
    names = [j.name for j in joints]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise DataError(tokens.path, "HIERARCHY", "joint name used twice", dup)
    return joints


def parse_bvh(path: str | Path) -> BvhFile:
    """Parse a BVH file (one skeleton).

    Args:
        path: the ``.bvh`` file.

    Returns:
        The hierarchy and the ``(F, C)`` channel table.

    Raises:
        DataError: for a malformed hierarchy, a ``Frames:`` count that does not match the table,
            a frame line with the wrong number of values, or a malformed or non-finite number.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as err:
        raise DataError(path, "file", "cannot be read", str(err)) from None
    lines = text.splitlines()
    motion_line = next((i for i, line in enumerate(lines) if line.strip().upper() == "MOTION"), None)
    if motion_line is None:
        raise DataError(path, "MOTION", "section missing", None)
    joints = _parse_hierarchy(_Tokens(path, lines[:motion_line]))
    num_channels = sum(len(j.channels) for j in joints)
    header: dict[str, str] = {}
    row = motion_line + 1
    for key in ("frames", "frame time"):
        while row < len(lines) and not lines[row].strip():
            row += 1
        label, _, value = lines[row].partition(":") if row < len(lines) else ("", "", "")
        if label.strip().lower() != key:
            raise DataError(
                path, f"line {row + 1}", f"expected '{key.title()}:'", lines[row] if row < len(lines) else ""
            )
        header[key] = value.strip()
        row += 1
    try:
        frames = int(header["frames"])
        frame_time = float(header["frame time"])
    except ValueError:
        raise DataError(path, "Frames / Frame Time", "malformed number", header) from None
    if frames < 1 or not (math.isfinite(frame_time) and frame_time > 0):
        raise DataError(path, "Frames / Frame Time", "need frames >= 1 and a positive frame time", header)
    data_lines = [(n, line) for n, line in enumerate(lines[row:], start=row + 1) if line.strip()]
    if len(data_lines) != frames:
        raise DataError(
            path, "Frames", f"header says {frames} but the table has {len(data_lines)} lines", frames
        )
    values = _parse_table(path, data_lines, num_channels)
    if not np.isfinite(values).all():
        f, c = np.argwhere(~np.isfinite(values))[0]
        raise DataError(
            path, f"line {data_lines[f][0]}: frame {f} channel {c}", "must be finite", values[f, c]
        )
    return BvhFile(source=str(path), joints=tuple(joints), frame_time_s=frame_time, values=values)


def _parse_table(path: Path, data_lines: list[tuple[int, str]], num_channels: int) -> np.ndarray:
    """Check each line's width, then read every number in one C-level parse."""
    for frame, (lineno, line) in enumerate(data_lines):
        width = len(line.split())
        if width != num_channels:
            raise DataError(path, f"line {lineno}: frame {frame}", f"expected {num_channels} values", width)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            flat = np.fromstring("\n".join(line for _, line in data_lines), sep=" ")
        except (ValueError, DeprecationWarning):
            flat = None
    if flat is None or flat.size != len(data_lines) * num_channels:
        for frame, (lineno, line) in enumerate(data_lines):
            for tok in line.split():
                try:
                    float(tok)
                except ValueError:
                    raise DataError(path, f"line {lineno}: frame {frame}", "malformed number", tok) from None
        raise DataError(path, "MOTION", "table could not be parsed as numbers", None)
    return flat.reshape(len(data_lines), num_channels)


def bvh_forward_kinematics(bvh: BvhFile) -> np.ndarray:
    """Origin of every joint (End Sites included) in every frame, batched over frames.

    Args:
        bvh: from :func:`parse_bvh`, ``F`` frames, ``N`` joints.

    Returns:
        ``(F, N, 3)`` float64 positions in file units and the file's frame.
    """
    frames = bvh.num_frames
    positions: list[np.ndarray] = []
    rotations: list[np.ndarray | None] = []  # None: identity
    col = 0
    for joint in bvh.joints:
        cols = {c: col + k for k, c in enumerate(joint.channels)}
        col += len(joint.channels)
        translation = np.broadcast_to(joint.offset, (frames, 3)).copy()
        moves = False
        for axis, channel in enumerate(POSITION_CHANNELS):
            if channel in cols:  # replaces the OFFSET on this axis (see the module docstring)
                translation[:, axis] = bvh.values[:, cols[channel]]
                moves = True
        rot = [c for c in joint.channels if c in ROTATION_CHANNELS]
        local = None
        if rot:
            angles = np.radians(bvh.values[:, [cols[c] for c in rot]])
            local = euler_to_matrix(angles, "".join(c[0] for c in rot))
        if joint.parent < 0:
            positions.append(translation)
            rotations.append(local)
            continue
        parent_rot = rotations[joint.parent]
        if parent_rot is None:
            step = translation
        elif moves:
            step = np.einsum("fij,fj->fi", parent_rot, translation)
        else:
            step = parent_rot @ joint.offset
        positions.append(positions[joint.parent] + step)
        if local is None:
            rotations.append(parent_rot)
        else:
            rotations.append(local if parent_rot is None else parent_rot @ local)
    return np.stack(positions, axis=1)


def _snap_rate(frame_time_s: float) -> float:
    """``1 / frame_time``, snapped to a whole Hz within 0.05% (files round ``0.0083333``)."""
    rate = 1.0 / frame_time_s
    whole = round(rate)
    return float(whole) if whole > 0 and abs(rate - whole) <= 5e-4 * whole else rate


def read_bvh(
    path: str | Path,
    *,
    length_scale_m: float | None = None,
    length_unit: str | float | None = None,
    up_axis: str | None = None,
    joint_map: Mapping[str, str] | None = None,
    rate_hz: float | None = None,
) -> Episode:
    """Read a BVH file into an :class:`Episode` (one person, ``"subject"``).

    What is not given is detected (:mod:`manicast.data.bvh_conventions`) and recorded in
    ``metadata``: ``convention``, ``length_unit`` (+ ``arm_length_m``), ``source_up_axis`` and which
    of them were ``detected``.

    Args:
        path: the ``.bvh`` file.
        length_scale_m: metres per file unit (CMU's BVH: 0.056444; a file in cm: 0.01); default:
            ``length_unit``, else detected from the arm's length.
        length_unit: a unit name of :data:`~manicast.data.bvh_conventions.LENGTH_UNITS` (``"cm"``,
            ``"cmu"``, ...) or metres per unit; not with ``length_scale_m``.
        up_axis: the file's up axis (see :func:`manicast.data.rotations.up_axis_rotation`); default:
            detected from the trunk's direction.
        joint_map: output joint name -> BVH joint name; must cover ``REQUIRED_JOINTS``; default: the
            detected convention's.
        rate_hz: frame rate in Hz; default ``1 / Frame Time`` (snapped to a whole Hz within 0.05%).

    Returns:
        ``F`` frames of the mapped joints, metres, z up, float32.

    Raises:
        DataError: for a malformed file, a mapped joint the file lacks, joint names no convention
            fits, or a unit or up axis that cannot be detected (each naming the file).
        ValueError: for a ``joint_map`` without the required joints or a bad scale.
    """
    path = Path(path)
    if joint_map is not None:
        absent = [j for j in REQUIRED_JOINTS if j not in joint_map]
        if absent:
            raise ValueError(
                f"read_bvh: joint_map lacks required joint {absent[0]!r} (got {sorted(joint_map)})"
            )
    unit_name, length_scale_m = _given_scale(length_scale_m, length_unit)
    if up_axis is not None:
        up_axis_rotation(up_axis)  # a bad axis is refused before the file is read
    bvh = parse_bvh(path)
    index = {j.name: i for i, j in enumerate(bvh.joints)}
    if joint_map is None:
        match = detect_convention([j.name for j in bvh.joints if not j.end_site], path)
        convention, mapping = match.name, match.joint_map
    else:
        convention, mapping = "custom", dict(joint_map)
    ordered = [*REQUIRED_JOINTS, *(j for j in mapping if j not in REQUIRED_JOINTS)]
    for name in ordered:
        if mapping[name] not in index:
            raise DataError(
                path,
                "HIERARCHY",
                f"no joint {mapping[name]!r} for {name}; joints: {sorted(index)}",
                mapping[name],
            )
    positions = bvh_forward_kinematics(bvh)[:, [index[mapping[n]] for n in ordered]]
    at = {n: i for i, n in enumerate(ordered)}
    arm = 0.5 * sum(
        arm_length(positions, at[f"{s}ShoulderBack"], at[f"{s}ElbowOut"], at[f"{s}WristOut"]) for s in "LR"
    )
    detected = [] if joint_map is not None else ["convention"]
    if length_scale_m is None:
        found = detect_length_unit(arm, path)
        unit_name, length_scale_m = found.unit, found.metres_per_unit
        detected.append("length_unit")
    if up_axis is None:
        up_axis, _share = detect_up_axis(positions, at["WaistLBack"], at["BackTop"], path)
        detected.append("up_axis")
    rotation = up_axis_rotation(up_axis)
    positions = (positions * length_scale_m) @ rotation.T
    return check_episode(
        Episode(
            persons={"subject": PersonTrack.from_positions(positions)},
            joint_names=tuple(ordered),
            rate_hz=_snap_rate(bvh.frame_time_s) if rate_hz is None else rate_hz,
            name=path.stem,
            source=str(path),
            metadata={
                "format": "bvh",
                "frame_time_s": bvh.frame_time_s,
                "convention": convention,
                "length_unit": unit_name or f"{length_scale_m:g} m",
                "length_scale_m": length_scale_m,
                "arm_length_m": round(arm * length_scale_m, 4),
                "source_up_axis": up_axis,
                "detected": detected,
                "joint_map": {n: mapping[n] for n in ordered},
            },
        )
    )


def _given_scale(
    length_scale_m: float | None, length_unit: str | float | None
) -> tuple[str | None, float | None]:
    """``(unit name, metres per unit)`` from :func:`read_bvh`'s arguments, ``(None, None)`` for neither."""
    if length_scale_m is not None and length_unit is not None:
        raise ValueError("read_bvh: give length_scale_m or length_unit, not both")
    if length_unit is not None:
        return parse_length_unit(length_unit)
    if length_scale_m is None:
        return None, None
    if not (math.isfinite(length_scale_m) and length_scale_m > 0):
        raise ValueError(f"read_bvh: length_scale_m must be positive (got {length_scale_m!r})")
    return next((n for n, v in LENGTH_UNITS.items() if math.isclose(v, length_scale_m)), None), length_scale_m


def _check_depth_first(joints: Sequence[BvhJoint]) -> None:
    """Column order of a BVH table is the depth-first order of its hierarchy; insist on it."""
    if not joints or joints[0].parent != -1:
        raise ValueError("write_bvh: the first joint must be the root (parent -1)")
    children: dict[int, list[int]] = {}
    for i, joint in enumerate(joints[1:], start=1):
        if not 0 <= joint.parent < i:
            raise ValueError(f"write_bvh: joint {joint.name!r} needs an earlier parent (got {joint.parent})")
        if joints[joint.parent].end_site:
            raise ValueError(f"write_bvh: joint {joint.name!r} has an End Site as parent")
        children.setdefault(joint.parent, []).append(i)
    order: list[int] = []
    stack = [0]
    while stack:
        node = stack.pop()
        order.append(node)
        stack.extend(reversed(children.get(node, [])))
    if order != list(range(len(joints))):
        raise ValueError("write_bvh: joints must be listed in depth-first order")


def write_bvh(
    path: str | Path,
    joints: Sequence[BvhJoint],
    values: np.ndarray,
    frame_time_s: float,
    *,
    decimals: int = 6,
) -> Path:
    """Write a BVH file.

    Args:
        path: destination ``.bvh``.
        joints: hierarchy in depth-first order (as :func:`parse_bvh` returns it), End Sites
            included as joints with ``end_site=True``.
        values: ``(F, C)`` channel values, columns in joint order then channel order; rotations in
            degrees.
        frame_time_s: seconds per frame.
        decimals: digits after the decimal point for offsets and values.

    Returns:
        The written path.

    Raises:
        ValueError: for a hierarchy out of order, a table of the wrong width, or non-finite values.
    """
    path = Path(path)
    _check_depth_first(joints)
    values = np.asarray(values, dtype=np.float64)
    width = sum(len(j.channels) for j in joints)
    if values.ndim != 2 or values.shape[1] != width:
        raise ValueError(f"write_bvh: values need shape (frames, {width}) (got {values.shape})")
    if not np.isfinite(values).all():
        raise ValueError("write_bvh: values must be finite")
    if not (math.isfinite(frame_time_s) and frame_time_s > 0):
        raise ValueError(f"write_bvh: frame_time_s must be positive (got {frame_time_s!r})")
    fmt = f"%.{decimals}f"
    children: dict[int, list[int]] = {}
    for i, joint in enumerate(joints[1:], start=1):
        children.setdefault(joint.parent, []).append(i)
    out: list[str] = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        joint = joints[i]
        pad = "\t" * depth
        head = "ROOT" if i == 0 else ("End Site" if joint.end_site else "JOINT")
        out.append(f"{pad}{head}" if joint.end_site else f"{pad}{head} {joint.name}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET " + " ".join(fmt % v for v in joint.offset))
        if not joint.end_site:
            out.append(f"{pad}\tCHANNELS {len(joint.channels)} " + " ".join(joint.channels))
        for child in children.get(i, []):
            emit(child, depth + 1)
        out.append(f"{pad}}}")

    emit(0, 0)
    out += ["MOTION", f"Frames: {values.shape[0]}", f"Frame Time: {frame_time_s:.10g}"]
    table = io.StringIO()
    np.savetxt(table, values, fmt=fmt, delimiter=" ")
    path.write_text("\n".join(out) + "\n" + table.getvalue(), encoding="utf-8")
    return path


def write_cmu_trial_bvh(
    asf_path: str | Path,
    amc_path: str | Path,
    bvh_path: str | Path,
    *,
    frame_time_s: float = 1.0 / CMU_RATE_HZ,
) -> Path:
    """Convert a CMU ASF/AMC trial to BVH the way CMU's BVH release lays it out.

    Each ASF bone becomes the BVH joint at its start, named by :data:`ASF_TO_CMU_BVH` (unknown
    bones keep their ASF name), offset by its parent bone's vector (``length * direction``, ASF
    units), with channels ``Zrotation Yrotation Xrotation`` holding ``W_parent^T @ W``; the root
    also carries its position. Leaf bones end in an End Site. Reading the result with
    :func:`read_bvh` defaults gives the positions :func:`manicast.data.cmu.read_cmu_trial` gives.

    Args:
        asf_path: the subject's ``.asf``.
        amc_path: the trial's ``.amc``.
        bvh_path: destination ``.bvh``.
        frame_time_s: seconds per frame (CMU: 1/120).

    Returns:
        The written path.
    """
    skeleton = parse_asf(asf_path)
    motion = parse_amc(amc_path, skeleton)
    pose = asf_forward_kinematics(skeleton, motion, length_scale_m=1.0)
    bone_index = {n: i for i, n in enumerate(pose.bone_names)}
    kids: dict[str, list[str]] = {}
    for bone in skeleton.bones.values():
        kids.setdefault(bone.parent, []).append(bone.name)
    joints: list[BvhJoint] = []
    columns: list[np.ndarray] = []
    joint_of: dict[str, int] = {}
    rot_channels = ("Zrotation", "Yrotation", "Xrotation")

    def visit(bone: str) -> None:
        joint_of[bone] = len(joints)
        if bone == "root":
            joints.append(BvhJoint(ASF_TO_CMU_BVH["root"], -1, np.zeros(3), POSITION_CHANNELS + rot_channels))
            columns.append(pose.ends[:, 0])
            local = pose.world[:, 0]
        else:
            parent = skeleton.bones[bone].parent
            offset = np.zeros(3) if parent == "root" else _bone_vector(skeleton, parent)
            joints.append(BvhJoint(ASF_TO_CMU_BVH.get(bone, bone), joint_of[parent], offset, rot_channels))
            world = pose.world[:, bone_index[bone]]
            local = np.swapaxes(pose.world[:, bone_index[parent]], -1, -2) @ world
        columns.append(np.degrees(matrix_to_euler(local, "ZYX")))
        for child in kids.get(bone, []):
            visit(child)
        if bone != "root" and not kids.get(bone):
            joints.append(
                BvhJoint(
                    f"{joints[joint_of[bone]].name}_end",
                    joint_of[bone],
                    _bone_vector(skeleton, bone),
                    (),
                    True,
                )
            )

    visit("root")
    return write_bvh(bvh_path, joints, np.concatenate(columns, axis=1), frame_time_s)


def _bone_vector(skeleton: AsfSkeleton, bone: str) -> np.ndarray:
    b = skeleton.bones[bone]
    return b.direction * b.length
