"""BVH joint-naming conventions, length units and up axes: what a studio's file calls its joints.

A BVH file from some studio names its joints in that studio's convention and writes lengths in its
own unit. :func:`detect_convention` picks the convention from the joint names (a small registry,
:data:`CONVENTIONS`; :func:`register_convention` adds one), :func:`detect_length_unit` the unit from
the arm's length against human ranges, and :func:`detect_up_axis` the up axis from the trunk's
direction. :func:`manicast.data.bvh.read_bvh` uses all three when it is not told.

Joint names, per convention (the joints the forecast needs; each file joint is the joint at the
*start* of its bone, so "shoulder" is the upper arm's origin):

=========  ===================================================================================
cmu        CMU's BVH release (the cgspeed conversion): ``Hips, LowerBack, Spine, Spine1, Neck,
           Neck1, Head, LeftShoulder, LeftArm, LeftForeArm, LeftHand, LHipJoint, ...`` (the
           names :data:`manicast.data.bvh.ASF_TO_CMU_BVH` writes)
bandai     Bandai Namco Research Motion Dataset 1/2: ``joint_Root, Hips, Spine, Chest, Neck,
           Head, Shoulder_L, UpperArm_L, LowerArm_L, Hand_L, UpperLeg_L, LowerLeg_L, Foot_L,
           Toes_L`` (and ``_R``), read from the dataset's own files
lafan1     Ubisoft LaFAN1: ``Hips, LeftUpLeg, LeftLeg, LeftFoot, LeftToe, RightUpLeg, ...,
           Spine, Spine1, Spine2, Neck, Head, LeftShoulder, LeftArm, LeftForeArm, LeftHand,
           RightShoulder, ...`` (22 joints; the LaFAN1 hierarchy as listed in
           AmmarkoV/RGBDAcquisition ``opengl_depth_and_color_renderer/Motions/*.profile``,
           section ``#LAFAN``, and in Unity readers of the release)
mixamo     Adobe Mixamo: the same names as LaFAN1's upper body with a ``mixamorig:`` namespace
           (``mixamorig:Hips, mixamorig:Spine, mixamorig:Spine1, mixamorig:Spine2,
           mixamorig:Neck, mixamorig:Head, mixamorig:HeadTop_End, mixamorig:LeftShoulder,
           mixamorig:LeftArm, mixamorig:LeftForeArm, mixamorig:LeftHand,
           mixamorig:LeftHandThumb1 ...``; some tools drop the colon: ``mixamorigHips``, see
           jkbell-git/playAIdes ``incarnation/src/mixamoVRMRigMap.js``)
smpl       the SMPL body joints, as AMASS-to-BVH converters name them: ``pelvis, left_hip,
           right_hip, spine1, left_knee, right_knee, spine2, left_ankle, right_ankle, spine3,
           left_foot, right_foot, neck, left_collar, right_collar, head, left_shoulder,
           right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist, left_hand,
           right_hand`` (vchoutas/smplx ``smplx/joint_names.py``) or capitalised ``Pelvis,
           L_Hip, R_Hip, Spine1, ..., Neck, L_Collar, R_Collar, Head, L_Shoulder, R_Shoulder,
           L_Elbow, R_Elbow, L_Wrist, R_Wrist, L_Hand, R_Hand`` (e.g.
           edoardocompagnucci/HSyn9DHPE ``src/utils/skeleton.py``)
=========  ===================================================================================

Names are matched case-insensitively after a namespace prefix (``anything:``) is dropped.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from manicast.errors import DataError
from manicast.skeleton import HEAD_JOINT, REQUIRED_JOINTS

#: Metres per file unit of the length units a BVH file may be written in.
LENGTH_UNITS: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    # CMU ASF/BVH: inches scaled by 1/0.45 (CMU FAQ); the same constant as manicast.data.cmu.
    "cmu": 0.056444,
}

#: Human arm length (shoulder joint -> elbow -> wrist, the sum of the upper-arm and forearm bones)
#: accepted by :func:`detect_length_unit`, in metres. Adult upper arm (acromion-radiale) plus
#: forearm (radiale-stylion) run from about 0.47 m (5th-percentile women) to 0.63 m (95th-percentile
#: men) in ANSUR II; mocap skeletons put joint centres a little inside the bony landmarks (Bandai
#: Namco's actors: 0.45-0.50 m, CMU subjects 0.50-0.56 m), so the range is widened on both sides.
#: In every unit of :data:`LENGTH_UNITS` the ranges are disjoint, so at most one unit fits.
ARM_LENGTH_RANGE_M: tuple[float, float] = (0.36, 0.78)

#: Least share of the trunk's median direction (waist -> neck) along one axis, and least ratio of it
#: to the next axis's, for :func:`detect_up_axis` to name that axis up. An upright person: 0.95 or
#: more; Bandai Namco's "sad" and "old" styles walk bent forward by up to ~40 degrees (0.77, ratio
#: 1.4); 0.6 and 1.25 refuse leans past ~50 degrees (and a body lying down), where the trunk no
#: longer tells up from forward.
UP_AXIS_MIN_SHARE: float = 0.6
UP_AXIS_MIN_RATIO: float = 1.25

_NAMESPACE = re.compile(r"^.*:")


def normalise_name(name: str) -> str:
    """A joint name as conventions compare it: namespace (``mixamorig:``) dropped, lower case."""
    return _NAMESPACE.sub("", name).lower()


@dataclass(frozen=True)
class BvhConvention:
    """One joint-naming convention.

    Attributes:
        name: registry key (``"cmu"``, ``"bandai"``, ...).
        description: what it is, for ``data info``.
        joint_map: output joint (``REQUIRED_JOINTS`` and ``Head``) -> candidate file joint names,
            first match wins (compared by :func:`normalise_name`).
        markers: file joints that tell this convention apart from others with the same mapped
            names; each one present adds 1 to the recognition score.
        prefixes: joint-name prefixes (compared case-insensitively, before the namespace is
            dropped) that identify the convention; a file whose joints carry one adds 10.
        unit_hint: the unit the convention's releases use (informative; the unit is detected).
    """

    name: str
    description: str
    joint_map: Mapping[str, tuple[str, ...]]
    markers: tuple[str, ...] = ()
    prefixes: tuple[str, ...] = ()
    unit_hint: str | None = None

    def __post_init__(self) -> None:
        needed = (*REQUIRED_JOINTS, HEAD_JOINT)
        absent = [j for j in needed if not self.joint_map.get(j)]
        if absent:
            raise ValueError(f"convention {self.name!r}: joint_map lacks {absent[0]!r} (needs {needed})")

    def resolve(self, joint_names: Sequence[str]) -> dict[str, str] | None:
        """Output joint -> the file's joint name, or None when a mapped joint is absent."""
        lookup: dict[str, str] = {}
        for name in joint_names:
            lookup.setdefault(normalise_name(name), name)
        out: dict[str, str] = {}
        for joint, candidates in self.joint_map.items():
            found = next((lookup[normalise_name(c)] for c in candidates if normalise_name(c) in lookup), None)
            if found is None:
                return None
            out[joint] = found
        return out

    def score(self, joint_names: Sequence[str]) -> int:
        """Recognition score: markers present, plus 10 when the names carry one of the prefixes."""
        present = {normalise_name(n) for n in joint_names}
        score = sum(normalise_name(m) in present for m in self.markers)
        if self.prefixes and any(n.lower().startswith(p.lower()) for n in joint_names for p in self.prefixes):
            score += 10
        return score


def _cmu_like(head: str = "Head") -> dict[str, tuple[str, ...]]:
    return {
        "BackTop": ("Neck",),
        "LShoulderBack": ("LeftArm",),
        "RShoulderBack": ("RightArm",),
        "LElbowOut": ("LeftForeArm",),
        "RElbowOut": ("RightForeArm",),
        "LWristOut": ("LeftHand",),
        "RWristOut": ("RightHand",),
        "WaistLBack": ("Hips",),
        "Head": (head,),
    }


#: The registry, in priority order (a tie in score between conventions that map the same joints
#: goes to the earlier one).
CONVENTIONS: dict[str, BvhConvention] = {}


def register_convention(convention: BvhConvention) -> BvhConvention:
    """Add (or replace) a convention in :data:`CONVENTIONS`; returns it."""
    CONVENTIONS[convention.name] = convention
    return convention


register_convention(
    BvhConvention(
        "cmu",
        "CMU Graphics Lab BVH (cgspeed conversion)",
        _cmu_like(),
        markers=("LowerBack", "Neck1", "LHipJoint", "RHipJoint", "LeftFingerBase", "LThumb", "RThumb"),
        unit_hint="cmu",
    )
)
register_convention(
    BvhConvention(
        "bandai",
        "Bandai Namco Research Motion Dataset",
        {
            "BackTop": ("Neck",),
            "LShoulderBack": ("UpperArm_L",),
            "RShoulderBack": ("UpperArm_R",),
            "LElbowOut": ("LowerArm_L",),
            "RElbowOut": ("LowerArm_R",),
            "LWristOut": ("Hand_L",),
            "RWristOut": ("Hand_R",),
            "WaistLBack": ("Hips",),
            "Head": ("Head",),
        },
        markers=("joint_Root", "Chest", "Shoulder_L", "Shoulder_R", "UpperLeg_L", "Toes_L"),
        unit_hint="cm",
    )
)
register_convention(
    BvhConvention(
        "lafan1",
        "Ubisoft La Forge LaFAN1",
        _cmu_like(),
        markers=("Spine2", "LeftToe", "RightToe"),
        unit_hint="cm",
    )
)
register_convention(
    BvhConvention(
        "mixamo",
        "Adobe Mixamo (mixamorig: namespace)",
        {
            **{k: (*v, *(f"mixamorig{n}" for n in v)) for k, v in _cmu_like().items()},
        },
        markers=("HeadTop_End", "LeftHandThumb1", "LeftToe_End", "LeftToeBase"),
        prefixes=("mixamorig",),
        unit_hint="cm",
    )
)
register_convention(
    BvhConvention(
        "smpl",
        "SMPL body joints (AMASS-derived BVH)",
        {
            "BackTop": ("neck",),
            "LShoulderBack": ("left_shoulder", "L_Shoulder"),
            "RShoulderBack": ("right_shoulder", "R_Shoulder"),
            "LElbowOut": ("left_elbow", "L_Elbow"),
            "RElbowOut": ("right_elbow", "R_Elbow"),
            "LWristOut": ("left_wrist", "L_Wrist"),
            "RWristOut": ("right_wrist", "R_Wrist"),
            "WaistLBack": ("pelvis",),
            "Head": ("head",),
        },
        markers=("left_collar", "L_Collar", "spine3", "left_ankle", "L_Ankle"),
        unit_hint="m",
    )
)


@dataclass(frozen=True)
class ConventionMatch:
    """What :func:`detect_convention` found.

    Attributes:
        name: the convention's name (``"custom"`` for a user's joint map).
        joint_map: output joint -> the file's joint name.
        score: its recognition score.
        also: other conventions that map the file's joints the same way with the same score.
    """

    name: str
    joint_map: dict[str, str]
    score: int = 0
    also: tuple[str, ...] = field(default_factory=tuple)


def detect_convention(joint_names: Sequence[str], source: str | Path | None = None) -> ConventionMatch:
    """The registered convention that names these joints.

    Every convention whose mapped joints the file has is a candidate; the highest score wins.

    Raises:
        DataError: naming the file, when no convention fits (with what each one lacks), or when two
            conventions with different joint maps fit equally well (pass a joint map).
    """
    candidates = []
    for conv in CONVENTIONS.values():
        resolved = conv.resolve(joint_names)
        if resolved is not None:
            candidates.append((conv.score(joint_names), conv, resolved))
    if not candidates:
        present = {normalise_name(n) for n in joint_names}
        lacking = {
            conv.name: next(
                c[0] for c in conv.joint_map.values() if not any(normalise_name(x) in present for x in c)
            )
            for conv in CONVENTIONS.values()
        }
        raise DataError(
            source,
            "HIERARCHY",
            "joint names fit no known convention (first joint each lacks: "
            + ", ".join(f"{k}: {v!r}" for k, v in lacking.items())
            + "); give a joint map (--joint-map FILE: JSON forecast joint -> file joint)",
            sorted(joint_names)[:40],
        )
    best = max(score for score, _, _ in candidates)
    top = [(conv, resolved) for score, conv, resolved in candidates if score == best]
    first_conv, first_map = top[0]
    differing = [conv.name for conv, resolved in top[1:] if resolved != first_map]
    if differing:
        raise DataError(
            source,
            "HIERARCHY",
            f"joint names fit conventions {[first_conv.name, *differing]} equally well with different "
            "joints; give a joint map (--joint-map FILE)",
            sorted(joint_names)[:40],
        )
    return ConventionMatch(first_conv.name, first_map, best, tuple(c.name for c, _ in top[1:]))


def parse_length_unit(text: str | float) -> tuple[str, float]:
    """``(name, metres per unit)`` of a unit name of :data:`LENGTH_UNITS` or a positive number.

    Raises:
        ValueError: for anything else.
    """
    if isinstance(text, str) and text.lower() in LENGTH_UNITS:
        return text.lower(), LENGTH_UNITS[text.lower()]
    try:
        value = float(text)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValueError(
            f"length unit: expected one of {sorted(LENGTH_UNITS)} or metres per unit > 0 (got {text!r})"
        )
    return f"{value:g} m", value


@dataclass(frozen=True)
class UnitDetection:
    """What :func:`detect_length_unit` found.

    Attributes:
        unit: a key of :data:`LENGTH_UNITS`.
        metres_per_unit: its scale.
        arm_length: median arm length (shoulder -> elbow -> wrist, mean of both sides) in file units.
    """

    unit: str
    metres_per_unit: float
    arm_length: float


def arm_length(positions: np.ndarray, shoulder: int, elbow: int, wrist: int) -> float:
    """Median over frames of ``|elbow - shoulder| + |wrist - elbow|`` (file units), ``(F, N, 3)`` in."""
    upper = np.linalg.norm(positions[:, elbow] - positions[:, shoulder], axis=-1)
    fore = np.linalg.norm(positions[:, wrist] - positions[:, elbow], axis=-1)
    return float(np.median(upper + fore))


def detect_length_unit(arm: float, source: str | Path | None = None) -> UnitDetection:
    """The unit in which an arm of length ``arm`` (file units) is a human arm.

    Raises:
        DataError: naming the file and the arm length, when no unit of :data:`LENGTH_UNITS` puts it
            inside :data:`ARM_LENGTH_RANGE_M` (give ``--length-unit``).
    """
    lo, hi = ARM_LENGTH_RANGE_M
    fits = [(name, scale) for name, scale in LENGTH_UNITS.items() if lo <= arm * scale <= hi]
    if len(fits) != 1:
        options = ", ".join(f"{arm * s:.3g} m in {n}" for n, s in LENGTH_UNITS.items())
        raise DataError(
            source,
            "length unit",
            f"cannot be detected: the arm (shoulder-elbow-wrist) is {arm:.4g} file units ({options}); "
            f"a human arm is {lo}-{hi} m; give --length-unit ({'/'.join(LENGTH_UNITS)} or metres per unit)",
            arm,
        )
    name, scale = fits[0]
    return UnitDetection(name, scale, arm)


def detect_up_axis(
    positions: np.ndarray, waist: int, top: int, source: str | Path | None = None
) -> tuple[str, float]:
    """The file's up axis from the trunk (waist -> ``top`` joint), ``(F, N, 3)`` positions in.

    Returns:
        The axis (a key of :func:`manicast.data.rotations.up_axis_rotation`: ``"y"``, ``"-z"``, ...)
        and the share of the median trunk direction along it.

    Raises:
        DataError: naming the file, when no axis has :data:`UP_AXIS_MIN_SHARE` of the median trunk
            direction and :data:`UP_AXIS_MIN_RATIO` times the next axis's share (a body bent or
            lying down all along, or a joint map that is wrong).
    """
    trunk = positions[:, top] - positions[:, waist]
    norms = np.linalg.norm(trunk, axis=-1, keepdims=True)
    unit = np.median(trunk / np.maximum(norms, 1e-12), axis=0)
    length = float(np.linalg.norm(unit))
    if length < 1e-9:
        raise DataError(
            source, "up axis", "cannot be detected: the trunk has no direction; give --up-axis", None
        )
    unit = unit / length
    axis = int(np.argmax(np.abs(unit)))
    share = float(abs(unit[axis]))
    second = float(np.sort(np.abs(unit))[-2])
    name = ("-" if unit[axis] < 0 else "") + "xyz"[axis]
    if share < UP_AXIS_MIN_SHARE or share < UP_AXIS_MIN_RATIO * second:
        raise DataError(
            source,
            "up axis",
            f"cannot be detected: the trunk's median direction is {np.round(unit, 2).tolist()} (the "
            f"up axis needs {UP_AXIS_MIN_SHARE:g} of it and {UP_AXIS_MIN_RATIO:g}x the next axis); "
            "give --up-axis",
            name,
        )
    return name, share
