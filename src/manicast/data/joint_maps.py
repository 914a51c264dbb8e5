"""Joint maps (which marker or bone of a lab's file is each forecast joint) and the up axis.

A joint map is ``{output joint: source name}``: the output joints are this project's names
(:data:`manicast.skeleton.REQUIRED_JOINTS`, the 7 forecast joints and the waist reference, must
all be there; any other name, e.g. ``Head``, is kept as an extra joint), the source names are marker
labels (C3D, Motive CSV markers) or bone names (Motive CSV skeletons), without any ``Subject:`` /
``Asset:`` prefix. Readers take a map, the name of a preset below, or None (the first preset whose
names a file holds).

Presets:

* ``comad``: marker labels named as CoMaD's 25 markers (``mapping.json`` of the release, which are
  also the names of Motive's upper-body marker sets): ``BackTop``, ``LShoulderBack``, ``LElbowOut``,
  ``LWristOut``, ... ``WaistLBack``; every CoMaD marker present is kept, the 8 required must be;
  a ``Head`` label (this project's own files) is kept too.
* ``plug-in-gait``: Vicon Plug-in Gait labels: BackTop = ``C7``, shoulders = ``LSHO``/``RSHO``
  (acromio-clavicular joint), elbows = ``LELB``/``RELB`` (lateral epicondyle), wrists =
  ``LWRB``/``RWRB`` (the little-finger side, as CoMaD's and Motive's ``WristOut``), waist
  reference = ``LPSI`` (left posterior superior iliac spine, CoMaD's ``WaistLBack``), Head =
  ``LBHD`` (back of the head, optional).
* ``motive-skeleton``: Motive Skeleton bones (Baseline / Conventional templates); a bone's
  position is its origin, the proximal joint, as in :mod:`manicast.data.optitrack`: BackTop =
  ``Neck``, shoulders = ``LUArm``/``RUArm``, elbows = ``LFArm``/``RFArm``, wrists =
  ``LHand``/``RHand``, waist reference = ``Hip``, Head = ``Head``.

A user map is a JSON file holding one object of strings (``manicast data info --joint-map FILE``).

Lab files do not agree on the up axis (Vicon: z, Motive: y by default), so :func:`detect_up_axis`
finds it from the data, as :mod:`manicast.data.optitrack` does: the signed axis along which the
back top sits above the waist.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from manicast.errors import DataError
from manicast.skeleton import COMAD_MARKERS, HEAD_JOINT, REQUIRED_JOINTS, WAIST_JOINT

#: CoMaD marker names, kept as they are, and ``Head`` (the extra joint the other readers add, so a
#: file :func:`manicast.data.c3d.write_c3d` wrote from any reader's episode reads back whole).
COMAD_JOINT_MAP: dict[str, str] = {**{name: name for name in COMAD_MARKERS}, HEAD_JOINT: HEAD_JOINT}

#: Vicon Plug-in Gait labels (see the module docstring).
PLUG_IN_GAIT_JOINT_MAP: dict[str, str] = {
    "BackTop": "C7",
    "LShoulderBack": "LSHO",
    "RShoulderBack": "RSHO",
    "LElbowOut": "LELB",
    "RElbowOut": "RELB",
    "LWristOut": "LWRB",
    "RWristOut": "RWRB",
    "WaistLBack": "LPSI",
    "Head": "LBHD",
}

#: Motive Skeleton bone names (see the module docstring).
MOTIVE_SKELETON_JOINT_MAP: dict[str, str] = {
    "BackTop": "Neck",
    "LShoulderBack": "LUArm",
    "RShoulderBack": "RUArm",
    "LElbowOut": "LFArm",
    "RElbowOut": "RFArm",
    "LWristOut": "LHand",
    "RWristOut": "RHand",
    "WaistLBack": "Hip",
    "Head": "Head",
}

#: Preset name -> map.
JOINT_MAP_PRESETS: dict[str, dict[str, str]] = {
    "comad": COMAD_JOINT_MAP,
    "plug-in-gait": PLUG_IN_GAIT_JOINT_MAP,
    "motive-skeleton": MOTIVE_SKELETON_JOINT_MAP,
}

#: A joint map as readers take it: a mapping, a preset name, or None (first preset that fits).
JointMapSpec = Mapping[str, str] | str | None


def check_joint_map(mapping: Mapping[str, str], where: str | Path | None = None) -> dict[str, str]:
    """A copy of ``mapping`` after checking it names every required joint, with string names.

    Raises:
        DataError: naming ``where`` and the first problem.
    """
    for key, value in mapping.items():
        if not (isinstance(key, str) and isinstance(value, str) and key and value):
            raise DataError(where, "joint map", "needs non-empty string names on both sides", (key, value))
    absent = [j for j in REQUIRED_JOINTS if j not in mapping]
    if absent:
        raise DataError(
            where,
            "joint map",
            f"lacks required joint {absent[0]!r} (needs {REQUIRED_JOINTS})",
            sorted(mapping),
        )
    return dict(mapping)


def load_joint_map(path: str | Path) -> dict[str, str]:
    """Read a user joint map: a JSON object ``{output joint: source name}``.

    Raises:
        DataError: for an unreadable file, bad JSON, or a map without the required joints.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise DataError(path, "file", "cannot be read", err.strerror or str(err)) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DataError(path, "JSON", "not a JSON joint map", str(err)) from None
    if not isinstance(data, dict):
        raise DataError(
            path, "JSON", "a joint map is a JSON object {output joint: source name}", type(data).__name__
        )
    return check_joint_map(data, path)


def resolve_joint_map(spec: JointMapSpec | Path) -> dict[str, str] | str | None:
    """A map, a preset name or None, from what a user gave: a preset name, a JSON file or a map.

    Raises:
        DataError: for a name that is neither a preset nor a readable map file.
    """
    if spec is None:
        return None
    if isinstance(spec, Mapping):
        return check_joint_map(spec)
    if isinstance(spec, str) and spec in JOINT_MAP_PRESETS:
        return spec
    path = Path(spec)
    if not path.is_file():
        raise DataError(
            path, "joint map", f"neither a preset {sorted(JOINT_MAP_PRESETS)} nor a file", str(spec)
        )
    return load_joint_map(path)


def choose_joint_map(
    spec: Mapping[str, str] | str | None,
    names: set[str],
    where: str | Path,
    presets: tuple[str, ...],
) -> tuple[str, dict[str, str]]:
    """The map to apply to a file whose source names are ``names``.

    Args:
        spec: a map (every name must be in ``names``), a preset name, or None (the first of
            ``presets`` whose required joints' names are all in ``names``).
        names: the file's marker labels / bone names (prefixes stripped).
        where: the file, for errors.
        presets: presets to try, in order, when ``spec`` is None.

    Returns:
        The map's name (``"user"`` for a mapping) and the map restricted to names the file holds
        (a preset's optional joints that the file lacks are dropped).

    Raises:
        DataError: if a required joint's source name is not in the file, or no preset fits.
    """
    if spec is None:
        for name in presets:
            preset = JOINT_MAP_PRESETS[name]
            if all(preset[j] in names for j in REQUIRED_JOINTS):
                spec = name
                break
        else:
            raise DataError(
                where,
                "labels",
                f"no joint map preset {list(presets)} fits; pass a joint map (--joint-map FILE)",
                sorted(names)[:40],
            )
    if isinstance(spec, str):
        if spec not in JOINT_MAP_PRESETS:
            raise DataError(
                where, "joint map", f"unknown preset (expected one of {sorted(JOINT_MAP_PRESETS)})", spec
            )
        label, mapping, strict = spec, JOINT_MAP_PRESETS[spec], False
    else:
        label, mapping, strict = "user", check_joint_map(spec, where), True
    for joint, source in mapping.items():
        if source not in names and (strict or joint in REQUIRED_JOINTS):
            raise DataError(
                where,
                f"joint map ({label}) {joint!r}",
                f"no marker or bone {source!r} in the file",
                sorted(names)[:40],
            )
    ordered = [*REQUIRED_JOINTS, *(j for j in mapping if j not in REQUIRED_JOINTS)]
    return label, {j: mapping[j] for j in ordered if mapping[j] in names}


def fit_joint_map(
    spec: Mapping[str, str] | str | None,
    groups: Sequence[tuple[str, set[str]]],
    where: str | Path,
    presets: tuple[str, ...],
) -> tuple[str, dict[str, str]]:
    """:func:`choose_joint_map` on the first of ``groups`` (name, source names) it fits, in order.

    A file with several subjects or assets is fitted on the first that the map fits.

    Raises:
        DataError: the first group's error when the map fits none (``groups`` must not be empty).
    """
    first_error: DataError | None = None
    for _, names in groups:
        try:
            return choose_joint_map(spec, names, where, presets)
        except DataError as err:
            first_error = first_error or err
    if first_error is None:
        raise ValueError(f"fit_joint_map: no names to fit a joint map on ({where})")
    raise first_error


def detect_up_axis(
    tracks: Mapping[str, tuple[np.ndarray, np.ndarray]], joint_names: tuple[str, ...], where: str | Path
) -> str:
    """The signed source axis along which ``BackTop`` sits above the waist reference.

    Args:
        tracks: per person ``(positions (F, M, 3), missing (F, M))`` in the source frame, any
            length unit.
        joint_names: the ``M`` names (must hold ``BackTop`` and the waist reference).
        where: the file, for errors.

    Returns:
        One of :data:`manicast.data.rotations.UP_AXES` (``"z"``, ``"y"``, ``"-y"``, ...).

    Raises:
        DataError: if the two are never seen together, or the mean offset is not along one axis.
    """
    top, waist = joint_names.index("BackTop"), joint_names.index(WAIST_JOINT)
    rises = []
    for positions, missing in tracks.values():
        seen = ~missing[:, top] & ~missing[:, waist]
        if seen.any():
            rises.append((positions[seen, top] - positions[seen, waist]).astype(np.float64).mean(axis=0))
    if not rises:
        raise DataError(where, "up axis", "BackTop and the waist are never seen together; pass up_axis", None)
    rise = np.mean(rises, axis=0)
    axis = int(np.argmax(np.abs(rise)))
    norm = float(np.linalg.norm(rise))
    if not norm > 0 or abs(rise[axis]) < 0.8 * norm:
        raise DataError(
            where,
            "up axis",
            "back-top-minus-waist does not point along one axis; pass up_axis",
            rise.tolist(),
        )
    return ("" if rise[axis] > 0 else "-") + "xyz"[axis]
