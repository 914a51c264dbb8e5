"""Joint and marker names: the one source of truth for names and indices.

CoMaD skeletons carry 25 OptiTrack markers (order of the release's ``mapping.json``). ManiCast
forecasts 7 upper-body joints, expressed relative to the ``WaistLBack`` marker at the last
observed frame. Every reader in :mod:`manicast.data` names its output joints with these names, so
a CMU, AMASS, BVH or OptiTrack track carries the same 7 forecast joints plus the waist reference.
"""

from __future__ import annotations

from typing import Final

#: The 25 CoMaD markers, in the order of a frame in the released episode JSON (``mapping.json``).
COMAD_MARKERS: Final[tuple[str, ...]] = (
    "BackLeft",
    "BackRight",
    "BackTop",
    "Chest",
    "HeadFront",
    "HeadSide",
    "HeadTop",
    "LElbowOut",
    "LHandOut",
    "LShoulderBack",
    "LShoulderTop",
    "LUArmHigh",
    "LWristIn",
    "LWristOut",
    "RElbowOut",
    "RHandOut",
    "RShoulderBack",
    "RShoulderTop",
    "RUArmHigh",
    "RWristIn",
    "RWristOut",
    "WaistLBack",
    "WaistLFront",
    "WaistRBack",
    "WaistRFront",
)
COMAD_MARKER_INDEX: Final[dict[str, int]] = {name: i for i, name in enumerate(COMAD_MARKERS)}

#: The 7 joints ManiCast forecasts (the ``J`` axis of every forecast), in this order.
FORECAST_JOINTS: Final[tuple[str, ...]] = (
    "BackTop",
    "LShoulderBack",
    "RShoulderBack",
    "LElbowOut",
    "RElbowOut",
    "LWristOut",
    "RWristOut",
)
FORECAST_JOINT_INDEX: Final[dict[str, int]] = {name: i for i, name in enumerate(FORECAST_JOINTS)}

#: The waist reference: positions are taken relative to it at the last observed frame.
WAIST_JOINT: Final[str] = "WaistLBack"

#: Base of the head: the extra joint the CMU, BVH, AMASS and OptiTrack readers add after the required ones.
HEAD_JOINT: Final[str] = "Head"

#: Joints every reader must provide: the forecast joints plus the waist reference.
REQUIRED_JOINTS: Final[tuple[str, ...]] = (*FORECAST_JOINTS, WAIST_JOINT)

#: Indices of the wrists in :data:`FORECAST_JOINTS` (used by wrist metrics and wrist weights).
WRIST_INDICES: Final[tuple[int, int]] = (
    FORECAST_JOINT_INDEX["LWristOut"],
    FORECAST_JOINT_INDEX["RWristOut"],
)
SHOULDER_INDICES: Final[tuple[int, int]] = (
    FORECAST_JOINT_INDEX["LShoulderBack"],
    FORECAST_JOINT_INDEX["RShoulderBack"],
)
ELBOW_INDICES: Final[tuple[int, int]] = (
    FORECAST_JOINT_INDEX["LElbowOut"],
    FORECAST_JOINT_INDEX["RElbowOut"],
)

#: Bones between forecast joints, as index pairs into :data:`FORECAST_JOINTS`.
FORECAST_BONES: Final[tuple[tuple[int, int], ...]] = (
    (0, 1),  # BackTop - LShoulderBack
    (0, 2),  # BackTop - RShoulderBack
    (1, 3),  # LShoulderBack - LElbowOut (upper arm)
    (2, 4),  # RShoulderBack - RElbowOut
    (3, 5),  # LElbowOut - LWristOut (forearm)
    (4, 6),  # RElbowOut - RWristOut
)


def joint_indices(names: tuple[str, ...] | list[str], wanted: tuple[str, ...]) -> list[int]:
    """Indices of ``wanted`` joints inside ``names``.

    Raises:
        KeyError: naming the first joint of ``wanted`` that ``names`` lacks.
    """
    lookup = {n: i for i, n in enumerate(names)}
    missing = [w for w in wanted if w not in lookup]
    if missing:
        raise KeyError(f"unknown joint name {missing[0]!r}; available: {list(names)}")
    return [lookup[w] for w in wanted]
