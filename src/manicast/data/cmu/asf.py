"""The Acclaim ASF skeleton file: bones, their rest directions, lengths, axis frames, dof and hierarchy.

Each bone has a unit ``direction`` in the world rest frame, a ``length`` (ASF length units), a local
``axis`` frame given as Euler angles and the rotational ``dof`` the AMC animates. Euler orders are
application orders: ``axis ... XYZ`` rotates about x first, then y, then z. Angles follow
``:units angle``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from manicast.errors import DataError

#: Rotational channels of the ASF ``dof`` and the root ``order``.
ROTATION_DOFS = ("rx", "ry", "rz")


#: Translational channels of the root ``order``.
TRANSLATION_DOFS = ("tx", "ty", "tz")


@dataclass(frozen=True)
class AsfBone:
    """One ASF bone.

    Attributes:
        name: bone name (``lhumerus``).
        parent: parent bone name (``root`` for the first level).
        direction: ``(3,)`` unit direction in the world rest frame.
        length: length in ASF length units.
        axis_rad: ``(3,)`` local-frame Euler angles in radians, in the order of ``axis_order``.
        axis_order: application order of ``axis_rad``, e.g. ``"XYZ"``.
        dof: rotational degrees of freedom in AMC value order, e.g. ``("rx", "ry", "rz")``.
    """

    name: str
    parent: str
    direction: np.ndarray
    length: float
    axis_rad: np.ndarray
    axis_order: str
    dof: tuple[str, ...]


@dataclass(frozen=True)
class AsfSkeleton:
    """A parsed ASF skeleton.

    Attributes:
        name: the ``:name`` field.
        source: the file it was read from.
        length_unit: the ``:units length`` multiplier (CMU: 0.45), kept for reference.
        degrees: whether ASF angles (``axis``, root ``orientation``) are in degrees.
        root_order: AMC value order of the root, e.g. ``("tx", "ty", "tz", "rx", "ry", "rz")``.
        root_position: ``(3,)`` rest root position in ASF units.
        root_axis_rad: ``(3,)`` root ``orientation`` in radians, in ``root_axis_order``.
        root_axis_order: application order of the root orientation, e.g. ``"XYZ"``.
        bones: name -> :class:`AsfBone`, parents before children.
    """

    name: str
    source: str
    length_unit: float
    degrees: bool
    root_order: tuple[str, ...]
    root_position: np.ndarray
    root_axis_rad: np.ndarray
    root_axis_order: str
    bones: dict[str, AsfBone]

    def dof_count(self, bone: str) -> int:
        """Number of AMC values of ``bone`` (``root`` included)."""
        return len(self.root_order) if bone == "root" else len(self.bones[bone].dof)


def _asf_float(path: Path, lineno: int, field: str, token: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise DataError(path, f"line {lineno}: {field}", "malformed number", token) from None
    if not math.isfinite(value):
        raise DataError(path, f"line {lineno}: {field}", "must be finite", token)
    return value


def _asf_vector(path: Path, lineno: int, field: str, tokens: list[str], n: int) -> np.ndarray:
    if len(tokens) < n:
        raise DataError(path, f"line {lineno}: {field}", f"expected {n} numbers", tokens)
    return np.array([_asf_float(path, lineno, field, t) for t in tokens[:n]], dtype=np.float64)


def _axis_order(path: Path, lineno: int, field: str, token: str) -> str:
    order = token.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise DataError(path, f"line {lineno}: {field}", "expected an axis order like XYZ", token)
    return order


_Line = tuple[int, list[str]]  # (1-based line number, tokens)


def _asf_sections(lines: list[str]) -> tuple[dict[str, list[_Line]], dict[str, list[str]]]:
    """Lines grouped by ``:section`` keyword (comments dropped), and each keyword line's own tokens."""
    sections: dict[str, list[_Line]] = {}
    headers: dict[str, list[str]] = {}
    current: list[_Line] = []
    for lineno, raw in enumerate(lines, start=1):
        tokens = raw.split("#", 1)[0].split()
        if not tokens:
            continue
        if tokens[0].startswith(":"):
            key = tokens[0][1:].lower()
            headers[key] = tokens[1:]
            current = sections.setdefault(key, [])
        else:
            current.append((lineno, tokens))
    return sections, headers


def _read_units(path: Path, lines: list[_Line]) -> tuple[float, bool]:
    length_unit, degrees = 1.0, True
    for lineno, tokens in lines:
        key = tokens[0].lower()
        if key == "length" and len(tokens) > 1:
            length_unit = _asf_float(path, lineno, "units length", tokens[1])
        elif key == "angle" and len(tokens) > 1:
            unit = tokens[1].lower()
            if unit not in ("deg", "rad"):
                raise DataError(path, f"line {lineno}: units angle", "expected deg or rad", unit)
            degrees = unit == "deg"
    return length_unit, degrees


def _read_root(path: Path, lines: list[_Line]) -> dict:
    root = {"order": (), "position": np.zeros(3), "orientation": np.zeros(3), "axis": "XYZ"}
    for lineno, tokens in lines:
        key = tokens[0].lower()
        if key == "order":
            order = tuple(t.lower() for t in tokens[1:])
            unknown = [t for t in order if t not in ROTATION_DOFS + TRANSLATION_DOFS]
            if unknown or len(set(order)) != len(order):
                raise DataError(path, f"line {lineno}: root order", "unknown or repeated channel", tokens[1:])
            root["order"] = order
        elif key == "axis":
            root["axis"] = _axis_order(path, lineno, "root axis", tokens[1] if len(tokens) > 1 else "")
        elif key in ("position", "orientation"):
            root[key] = _asf_vector(path, lineno, f"root {key}", tokens[1:], 3)
    if not root["order"]:
        raise DataError(path, ":root order", "missing", None)
    return root


def _read_bonedata(path: Path, lines: list[_Line]) -> dict[str, dict]:
    """Raw fields of each ``begin ... end`` block, by bone name."""
    blocks: list[dict] = []
    current: dict | None = None
    for lineno, tokens in lines:
        key = tokens[0].lower()
        if key == "begin":
            current = {"line": lineno, "dof": (), "axis": np.zeros(3), "axis_order": "XYZ"}
            blocks.append(current)
        elif key == "end":
            current = None
        elif current is not None:
            _read_bone_field(path, lineno, tokens, current)
    return _named_bones(path, blocks)


def _read_bone_field(path: Path, lineno: int, tokens: list[str], current: dict) -> None:
    """Store one field line of a ``begin ... end`` block in ``current`` (other keys are ignored)."""
    key = tokens[0].lower()
    if key == "name":
        current["name"] = tokens[1] if len(tokens) > 1 else ""
    elif key == "direction":
        current["direction"] = _asf_vector(path, lineno, "bone direction", tokens[1:], 3)
    elif key == "length":
        current["length"] = _asf_vector(path, lineno, "bone length", tokens[1:], 1)[0]
    elif key == "axis":
        current["axis"] = _asf_vector(path, lineno, "bone axis", tokens[1:], 3)
        order = tokens[4] if len(tokens) > 4 else "XYZ"
        current["axis_order"] = _axis_order(path, lineno, "bone axis order", order)
    elif key == "dof":
        dof = tuple(t.lower() for t in tokens[1:])
        if any(d not in ROTATION_DOFS for d in dof) or len(set(dof)) != len(dof):
            where = f"line {lineno}: bone {current.get('name', '?')!r} dof"
            raise DataError(path, where, "only distinct rotational dof rx/ry/rz are supported", tokens[1:])
        current["dof"] = dof


def _named_bones(path: Path, blocks: list[dict]) -> dict[str, dict]:
    """The blocks by bone name; :class:`DataError` for a block without name, direction or length."""
    bones: dict[str, dict] = {}
    for block in blocks:
        name = block.get("name")
        if not name:
            raise DataError(path, f"line {block['line']}: bone", "has no name", None)
        for key in ("direction", "length"):
            if key not in block:
                raise DataError(path, f"bone {name!r}", f"has no {key}", None)
        if name in bones or name == "root":
            raise DataError(path, f"bone {name!r}", "defined twice", name)
        bones[name] = block
    return bones


def _read_hierarchy(
    path: Path, lines: list[_Line], bones: dict[str, dict]
) -> tuple[list[str], dict[str, str]]:
    """Bones in breadth-first order from the root, and each bone's parent."""
    children: dict[str, list[str]] = {}
    parent_of: dict[str, str] = {}
    for _, tokens in lines:
        if tokens[0].lower() in ("begin", "end"):
            continue
        parent = tokens[0]
        if parent != "root" and parent not in bones:
            raise DataError(path, ":hierarchy", "names a bone not in :bonedata", parent)
        for kid in tokens[1:]:
            if kid not in bones:
                raise DataError(path, ":hierarchy", "names a bone not in :bonedata", kid)
            if kid in parent_of:
                raise DataError(path, ":hierarchy", "bone has two parents", kid)
            parent_of[kid] = parent
            children.setdefault(parent, []).append(kid)
    order: list[str] = []
    frontier = ["root"]
    while frontier:
        kids = children.get(frontier.pop(0), [])
        order.extend(kids)
        frontier.extend(kids)
    if len(order) != len(bones):
        raise DataError(path, ":hierarchy", "bones not reachable from root", sorted(set(bones) - set(order)))
    return order, parent_of


def parse_asf(path: str | Path) -> AsfSkeleton:
    """Parse an Acclaim ASF skeleton file.

    Args:
        path: the ``.asf`` file.

    Returns:
        The skeleton, bones ordered parents first.

    Raises:
        DataError: on a malformed number, a missing bone field, an unsupported dof, or a hierarchy
            naming an unknown bone, naming the line and value.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as err:
        raise DataError(path, "file", "cannot be read", str(err)) from None
    sections, headers = _asf_sections(lines)
    length_unit, degrees = _read_units(path, sections.get("units", []))
    root = _read_root(path, sections.get("root", []))
    raw_bones = _read_bonedata(path, sections.get("bonedata", []))
    order, parent_of = _read_hierarchy(path, sections.get("hierarchy", []), raw_bones)
    scale = math.pi / 180.0 if degrees else 1.0
    bones: dict[str, AsfBone] = {}
    for bname in order:
        raw = raw_bones[bname]
        norm = float(np.linalg.norm(raw["direction"]))
        if raw["length"] > 0 and norm < 1e-12:
            raise DataError(path, f"bone {bname!r} direction", "is zero", raw["direction"].tolist())
        bones[bname] = AsfBone(
            name=bname,
            parent=parent_of[bname],
            direction=raw["direction"] / norm if norm > 0 else raw["direction"],
            length=float(raw["length"]),
            axis_rad=raw["axis"] * scale,
            axis_order=raw["axis_order"],
            dof=raw["dof"],
        )
    return AsfSkeleton(
        name=" ".join(headers.get("name", [])),
        source=str(path),
        length_unit=length_unit,
        degrees=degrees,
        root_order=root["order"],
        root_position=root["position"],
        root_axis_rad=root["orientation"] * scale,
        root_axis_order=root["axis"],
        bones=bones,
    )
