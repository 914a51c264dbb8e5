"""Small BVH files in each studio convention, written by the tests themselves (no corpus data).

One body (metres, y up): waist at 1.0 m, neck 0.5 m above it, arms out sideways (a T-pose), arm
0.53 m shoulder to wrist. Each style renames its joints, adds the joints that mark the convention,
writes lengths in its unit and may turn the file z up; its motion (the root walking forward and
turning, the left elbow swinging about the vertical) is the same body motion in every style.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from manicast.data.bvh import POSITION_CHANNELS, BvhJoint, write_bvh
from manicast.data.rotations import up_axis_rotation

#: Roles of the body: name -> (parent role, offset in metres, y up).
BODY: dict[str, tuple[str | None, tuple[float, float, float]]] = {
    "waist": (None, (0.0, 0.0, 0.0)),
    "spine": ("waist", (0.0, 0.25, 0.0)),
    "neck": ("spine", (0.0, 0.25, 0.0)),
    "head": ("neck", (0.0, 0.10, 0.0)),
    "lclav": ("spine", (0.02, 0.22, 0.0)),
    "lshoulder": ("lclav", (0.16, 0.0, 0.0)),
    "lelbow": ("lshoulder", (0.28, 0.0, 0.0)),
    "lwrist": ("lelbow", (0.25, 0.0, 0.0)),
    "rclav": ("spine", (-0.02, 0.22, 0.0)),
    "rshoulder": ("rclav", (-0.16, 0.0, 0.0)),
    "relbow": ("rshoulder", (-0.28, 0.0, 0.0)),
    "rwrist": ("relbow", (-0.25, 0.0, 0.0)),
    "lhip": ("waist", (0.1, -0.05, 0.0)),
    "lknee": ("lhip", (0.0, -0.42, 0.0)),
    "rhip": ("waist", (-0.1, -0.05, 0.0)),
    "rknee": ("rhip", (0.0, -0.42, 0.0)),
}
WAIST_HEIGHT_M = 1.0


@dataclass(frozen=True)
class Style:
    """How one convention writes the body."""

    names: dict[str, str]
    markers: tuple[str, ...] = ()  # extra leaf joints under the spine
    prefix: str = ""
    channels_everywhere: bool = False  # Bandai: every joint has position channels (= its offset)
    dummy_root: str | None = None  # Bandai: a motionless joint_Root above the hips
    extra: dict[str, str] = field(default_factory=dict)


_CMU_NAMES = {
    "waist": "Hips",
    "spine": "Spine1",
    "neck": "Neck",
    "head": "Head",
    "lclav": "LeftShoulder",
    "lshoulder": "LeftArm",
    "lelbow": "LeftForeArm",
    "lwrist": "LeftHand",
    "rclav": "RightShoulder",
    "rshoulder": "RightArm",
    "relbow": "RightForeArm",
    "rwrist": "RightHand",
    "lhip": "LeftUpLeg",
    "lknee": "LeftLeg",
    "rhip": "RightUpLeg",
    "rknee": "RightLeg",
}

STYLES: dict[str, Style] = {
    "cmu": Style(_CMU_NAMES, markers=("LowerBack", "Neck1", "LHipJoint", "RHipJoint")),
    "lafan1": Style({**_CMU_NAMES, "spine": "Spine2"}, markers=("Spine", "Spine1", "LeftToe", "RightToe")),
    "mixamo": Style({**_CMU_NAMES, "spine": "Spine2"}, markers=("HeadTop_End",), prefix="mixamorig:"),
    "bandai": Style(
        {
            "waist": "Hips",
            "spine": "Chest",
            "neck": "Neck",
            "head": "Head",
            "lclav": "Shoulder_L",
            "lshoulder": "UpperArm_L",
            "lelbow": "LowerArm_L",
            "lwrist": "Hand_L",
            "rclav": "Shoulder_R",
            "rshoulder": "UpperArm_R",
            "relbow": "LowerArm_R",
            "rwrist": "Hand_R",
            "lhip": "UpperLeg_L",
            "lknee": "LowerLeg_L",
            "rhip": "UpperLeg_R",
            "rknee": "LowerLeg_R",
        },
        markers=("Toes_L",),
        channels_everywhere=True,
        dummy_root="joint_Root",
    ),
    "smpl": Style(
        {
            "waist": "pelvis",
            "spine": "spine3",
            "neck": "neck",
            "head": "head",
            "lclav": "left_collar",
            "lshoulder": "left_shoulder",
            "lelbow": "left_elbow",
            "lwrist": "left_wrist",
            "rclav": "right_collar",
            "rshoulder": "right_shoulder",
            "relbow": "right_elbow",
            "rwrist": "right_wrist",
            "lhip": "left_hip",
            "lknee": "left_knee",
            "rhip": "right_hip",
            "rknee": "right_knee",
        }
    ),
    "smpl_capitalised": Style(
        {
            "waist": "Pelvis",
            "spine": "Spine3",
            "neck": "Neck",
            "head": "Head",
            "lclav": "L_Collar",
            "lshoulder": "L_Shoulder",
            "lelbow": "L_Elbow",
            "lwrist": "L_Wrist",
            "rclav": "R_Collar",
            "rshoulder": "R_Shoulder",
            "relbow": "R_Elbow",
            "rwrist": "R_Wrist",
            "lhip": "L_Hip",
            "lknee": "L_Knee",
            "rhip": "R_Hip",
            "rknee": "R_Knee",
        }
    ),
}

#: Metres per unit of the units the styles write.
UNITS = {"m": 1.0, "cm": 0.01, "cmu": 0.056444, "inch": 0.0254, "mm": 0.001}

ROT = ("Zrotation", "Xrotation", "Yrotation")


def write_style_bvh(
    path: Path,
    style: str | Style,
    *,
    unit_m: float = 0.01,
    up: str = "y",
    frames: int = 30,
    rate_hz: float = 30.0,
    body: dict[str, tuple[str | None, tuple[float, float, float]]] | None = None,
    walk_m_s: float = 0.5,
) -> Path:
    """Write the body in ``style``; lengths in units of ``unit_m`` metres, up axis ``up`` (y or z).

    The root walks forward at ``walk_m_s`` (0: in place).
    """
    st = STYLES[style] if isinstance(style, str) else style
    body = BODY if body is None else body
    to_file = up_axis_rotation(up).T @ up_axis_rotation("y")  # y-up body frame -> the file's frame
    vertical = {"y": "Yrotation", "z": "Zrotation"}[up]
    joints: list[BvhJoint] = []
    columns: list[np.ndarray] = []
    t = np.arange(frames) / rate_hz
    index: dict[str, int] = {}

    def name(role: str) -> str:
        return st.prefix + st.names[role]

    def add(jname: str, parent: int, offset_m: np.ndarray, motion: np.ndarray | None, root: bool) -> int:
        offset, chans, cols = _channels(
            st, to_file @ offset_m / unit_m, motion, root, walk_m_s * t, to_file / unit_m
        )
        joints.append(BvhJoint(jname, parent, offset, chans))
        columns.append(cols)
        return len(joints) - 1

    def swing(deg_per_s: float) -> np.ndarray:
        out = np.zeros((frames, 3))
        out[:, ROT.index(vertical)] = deg_per_s * t
        return out

    top = -1
    if st.dummy_root:
        top = len(joints)
        joints.append(BvhJoint(st.dummy_root, -1, np.zeros(3), POSITION_CHANNELS + ROT))
        columns.append(np.zeros((frames, 6)))

    def visit(role: str, parent: int) -> None:
        par_role, off = body[role]
        motion = swing(30.0) if role == "waist" else swing(-60.0) if role == "lelbow" else None
        i = add(name(role), parent, np.array(off, float), motion, root=par_role is None)
        index[role] = i
        if role == "spine":
            for m in st.markers:
                joints.append(BvhJoint(st.prefix + m, i, to_file @ np.array([0, 0.01, 0]) / unit_m, ROT))
                columns.append(np.zeros((frames, 3)))
        for child, (p, _) in body.items():
            if p == role:
                visit(child, i)
        if role in ("head", "lwrist", "rwrist", "lknee", "rknee"):
            joints.append(
                BvhJoint(f"{name(role)}_end", i, to_file @ np.array([0, 0.05, 0]) / unit_m, (), True)
            )

    visit("waist", top)
    return write_bvh(path, joints, np.concatenate(columns, axis=1), 1.0 / rate_hz)


def _channels(
    st: Style,
    offset: np.ndarray,
    motion: np.ndarray | None,
    root: bool,
    walked: np.ndarray,
    to_file: np.ndarray,
) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """A joint's ``(offset, channels, (F, C) values)``; ``to_file`` maps body metres to file units.

    ``walked``: ``(F,)`` metres the root has walked forward at each frame.
    """
    frames = len(walked)
    chans = (POSITION_CHANNELS + ROT) if (root or st.channels_everywhere) else ROT
    rot = np.zeros((frames, 3)) if motion is None else motion
    if root:
        pos = np.broadcast_to(to_file @ np.array([0.0, WAIST_HEIGHT_M, 0.0]), (frames, 3))
        pos = pos + np.outer(walked, to_file @ np.array([0.0, 0.0, 1.0]))
        if st.channels_everywhere:
            offset = np.array([1.0, 90.0, -450.0])  # a stale rest offset, replaced by the channels
        return offset, chans, np.concatenate([pos, rot], axis=1)
    if st.channels_everywhere:
        return offset, chans, np.concatenate([np.broadcast_to(offset, (frames, 3)), rot], axis=1)
    return offset, chans, rot


def expected_t_pose_zup() -> dict[str, np.ndarray]:
    """Frame 0 of every style, forecast joints in metres, z up (waist at x = y = 0)."""

    def at(role: str) -> np.ndarray:
        p, off = BODY[role]
        return np.array(off) + (at(p) if p else np.array([0.0, WAIST_HEIGHT_M, 0.0]))

    roles = {
        "BackTop": "neck",
        "LShoulderBack": "lshoulder",
        "RShoulderBack": "rshoulder",
        "LElbowOut": "lelbow",
        "RElbowOut": "relbow",
        "LWristOut": "lwrist",
        "RWristOut": "rwrist",
        "WaistLBack": "waist",
        "Head": "head",
    }
    rot = up_axis_rotation("y")
    return {k: rot @ at(v) for k, v in roles.items()}
