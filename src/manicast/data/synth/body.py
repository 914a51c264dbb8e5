"""A small kinematic upper body: posture from hand targets, analytic arm IK, and the 25 CoMaD markers.

Skeleton (per frame, world frame, metres): the pelvis (hip-joint centre) with a heading; a rigid trunk that
leans forward, bends sideways and twists about the pelvis; a neck base between the shoulders; shoulder
joints carried by a moving shoulder girdle (protraction, elevation); two-link arms (upper arm, forearm)
and a head. Every bone has a fixed length, so the skeleton is rigid by construction.

What the task scripts give (:class:`PoseCommand`): pelvis path and heading, wrist targets, gaze target,
optional extra lean/twist and per-arm pronation and wrist flexion. What this module adds, as people do:

* **Trunk lean and twist for far targets.** When a target lies beyond a comfortable fraction of the arm's
  length, the trunk leans (and twists towards a sideways target, and bends sideways for a lateral one)
  until it is within reach; the pelvis shifts back a little to keep balance. The posture is computed from
  the targets slightly *ahead* in time, so the trunk starts moving before the hand (anticipatory postural
  adjustment) and the head turns to the gaze target before the hand arrives.
* **Shoulder girdle.** The shoulder protracts (up to 5 cm) for far forward reaches and elevates for high
  hands.
* **Arm IK with swivel.** Given shoulder and wrist, the elbow lies on a circle; the swivel angle picks the
  point: the elbow hangs down for low targets and swings out for high, far or cross-body ones. The
  shoulder-wrist distance is clamped inside ``[d_min, 0.995 L]`` so the elbow never hyperextends and never
  folds completely.
* **Markers** at consistent offsets from the joints: WristIn/WristOut either side of the wrist along the
  forearm's width axis (which turns with pronation), HandOut on the back of the hand near the knuckles,
  ElbowOut on the lateral epicondyle, UArmHigh on the upper arm, ShoulderTop/ShoulderBack on the
  girdle, BackTop (C7), BackLeft/BackRight (scapulae), Chest (sternum), three head markers and four
  waist markers (anterior and posterior iliac spines).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import maximum_filter1d

from manicast.data.synth.anthropometry import Body, MotorStyle
from manicast.skeleton import COMAD_MARKER_INDEX, COMAD_MARKERS

#: Fraction of the arm length within which a target is reached without leaning.
COMFORT_REACH: float = 0.96
#: Largest shoulder-to-wrist distance as a fraction of the arm length (the elbow stays bent a little).
MAX_REACH: float = 0.995
#: Smallest elbow angle (interior, between upper arm and forearm), radians.
MIN_ELBOW_ANGLE: float = np.deg2rad(30.0)
#: Wrist range: extension (negative) and flexion limits, radians.
WRIST_EXTENSION: float = -1.0
WRIST_FLEXION: float = 1.1
#: Largest forward lean of the trunk, radians.
MAX_LEAN: float = 0.85
#: Seconds the trunk lean leads the hand targets (anticipatory adjustment). Measured on the real KTH
#: handover (``docs/generator.md``): BackTop starts 0.02-0.09 s before the wrist in its two large reaches.
POSTURE_LEAD_S: float = 0.12
#: Seconds the shoulder girdle (protraction, elevation) and the trunk twist lead the hand targets.
#: Measured on real motion (``docs/generator.md``): the same-side ShoulderBack starts 0.33 and 0.51 s
#: before the wrist in the two >= 40 cm reaches of the KTH handover (giver and taker), median 0.36 s over
#: the CMU trials' wrist movements.
GIRDLE_LEAD_S: float = 0.4
#: Width in seconds of the moving average (applied twice) that smooths the trunk and girdle posture.
#: Set from the real KTH handover (``docs/generator.md``): in its two large reaches BackTop and
#: ShoulderBack move for 0.8-1.0 s (displacement over mean speed) against 1.0-1.3 s for the wrist, and
#: peak at 0.2 times the wrist's peak speed.
TRUNK_SMOOTH_S: float = 0.3
#: Seconds the head leads the gaze target.
GAZE_LEAD_S: float = 0.25
SIDES: tuple[str, str] = ("L", "R")
#: Lateral direction sign of each side in the person's frame (+y is the person's left).
SIDE_SIGN: dict[str, float] = {"L": 1.0, "R": -1.0}


# --------------------------------------------------------------------------------------------------
# Rotations, vectorised over frames
# --------------------------------------------------------------------------------------------------


def rot_z(angle: np.ndarray) -> np.ndarray:
    """``(F, 3, 3)`` rotations about z by ``angle`` ``(F,)`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros((*np.shape(angle), 3, 3))
    r[..., 0, 0], r[..., 0, 1], r[..., 1, 0], r[..., 1, 1], r[..., 2, 2] = c, -s, s, c, 1.0
    return r


def rot_y(angle: np.ndarray) -> np.ndarray:
    """``(F, 3, 3)`` rotations about y; a positive angle tilts +x down (a forward lean tilts +z to +x)."""
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros((*np.shape(angle), 3, 3))
    r[..., 0, 0], r[..., 0, 2], r[..., 2, 0], r[..., 2, 2], r[..., 1, 1] = c, s, -s, c, 1.0
    return r


def rot_x(angle: np.ndarray) -> np.ndarray:
    """``(F, 3, 3)`` rotations about x by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros((*np.shape(angle), 3, 3))
    r[..., 1, 1], r[..., 1, 2], r[..., 2, 1], r[..., 2, 2], r[..., 0, 0] = c, -s, s, c, 1.0
    return r


def apply(rot: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Rotate ``(F, 3)`` or ``(3,)`` vectors by ``(F, 3, 3)`` rotations -> ``(F, 3)``."""
    if vec.ndim == 1:
        return np.einsum("fij,j->fi", rot, vec)
    return np.einsum("fij,fj->fi", rot, vec)


def apply_inverse(rot: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Rotate ``(F, 3)`` vectors by the transposes of ``(F, 3, 3)`` rotations (world -> local)."""
    return np.einsum("fji,fj->fi", rot, vec)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _softplus(x: np.ndarray, k: float) -> np.ndarray:
    """Smooth ``max(x, 0)`` with a knee of width ``k``."""
    return k * np.logaddexp(0.0, x / k)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    t = np.clip(x, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _lead(values: np.ndarray, frames: int) -> np.ndarray:
    """``values`` shifted ``frames`` earlier in time (the last value repeats at the end)."""
    if frames <= 0:
        return values
    return np.concatenate([values[frames:], np.repeat(values[-1:], frames, axis=0)], axis=0)


def _moving_average(values: np.ndarray, frames: int) -> np.ndarray:
    """Centred moving average over ``frames`` frames along axis 0 (edges padded by repetition)."""
    if frames <= 1:
        return values
    half = frames // 2
    pad = np.concatenate(
        [np.repeat(values[:1], half, axis=0), values, np.repeat(values[-1:], frames - half - 1, axis=0)]
    )
    csum = np.cumsum(np.concatenate([np.zeros_like(values[:1]), pad]), axis=0)
    return (csum[frames:] - csum[:-frames]) / frames


# --------------------------------------------------------------------------------------------------
# Commands and results
# --------------------------------------------------------------------------------------------------


@dataclass
class ArmCommand:
    """What one arm is asked to do, per frame.

    Attributes:
        wrist: ``(F, 3)`` wrist-joint target, world frame, metres.
        swivel: ``(F,)`` extra elbow swivel, radians (positive swings the elbow out and up).
        pronation: ``(F,)`` forearm rotation, radians (0 = palm down).
        hand_pitch: ``(F,)`` wanted pitch of the hand below the horizontal, radians, reached by wrist
            flexion/extension as far as the wrist's range allows (while the palm faces down; a hand
            turned on its side keeps the forearm's direction).
    """

    wrist: np.ndarray
    swivel: np.ndarray
    pronation: np.ndarray
    hand_pitch: np.ndarray


@dataclass
class PoseCommand:
    """A person's motion as the task script specifies it, per frame (world frame, metres, radians).

    Attributes:
        pelvis: ``(F, 3)`` hip-joint centre.
        yaw: ``(F,)`` heading of the pelvis about z (0 faces +x).
        arms: ``{"L": ArmCommand, "R": ArmCommand}``.
        gaze: ``(F, 3)`` point the head looks at.
        lean: ``(F,)`` extra forward lean of the trunk (sway, looking down), radians.
        side_bend: ``(F,)`` extra sideways bend of the trunk, radians (positive bends to the left).
        twist: ``(F,)`` extra trunk twist about the vertical, radians (positive turns left).
        pelvis_tilt: ``(F, 2)`` pelvis (roll, pitch) sway, radians.
    """

    pelvis: np.ndarray
    yaw: np.ndarray
    arms: dict[str, ArmCommand]
    gaze: np.ndarray
    lean: np.ndarray
    side_bend: np.ndarray
    twist: np.ndarray
    pelvis_tilt: np.ndarray

    @property
    def num_frames(self) -> int:
        """Number of frames ``F``."""
        return int(self.pelvis.shape[0])


@dataclass
class Skeleton:
    """Joint centres and segment frames of a solved pose, world frame, metres.

    Attributes:
        joints: name -> ``(F, 3)``: ``pelvis``, ``neck`` (neck base), ``head``, and per side ``L``/``R``
            ``shoulder``, ``elbow``, ``wrist`` (``"Lshoulder"``, ...).
        pelvis_rot: ``(F, 3, 3)`` pelvis frame (world from local; x forward, y left, z up).
        trunk_rot: ``(F, 3, 3)`` trunk frame.
        head_rot: ``(F, 3, 3)`` head frame.
        elbow_axis: side -> ``(F, 3)`` unit lateral elbow-flexion axis (fixed in the upper arm).
        width_axis: side -> ``(F, 3)`` unit wrist width axis, pointing to WristOut.
        palm_normal: side -> ``(F, 3)`` unit palm normal.
        hand_dir: side -> ``(F, 3)`` unit direction from the wrist to the knuckles.
        lean: ``(F,)`` solved trunk lean, radians.
        protraction: side -> ``(F,)`` shoulder protraction, metres.
        reach_clamped: ``(F, 2)`` True where a wrist target was out of reach and was pulled in.
    """

    joints: dict[str, np.ndarray]
    pelvis_rot: np.ndarray
    trunk_rot: np.ndarray
    head_rot: np.ndarray
    elbow_axis: dict[str, np.ndarray] = field(default_factory=dict)
    width_axis: dict[str, np.ndarray] = field(default_factory=dict)
    palm_normal: dict[str, np.ndarray] = field(default_factory=dict)
    hand_dir: dict[str, np.ndarray] = field(default_factory=dict)
    lean: np.ndarray | None = None
    protraction: dict[str, np.ndarray] = field(default_factory=dict)
    reach_clamped: np.ndarray | None = None


# --------------------------------------------------------------------------------------------------
# Posture and forward kinematics
# --------------------------------------------------------------------------------------------------


def _trunk_frames(
    yaw: np.ndarray, twist: np.ndarray, lean: np.ndarray, side: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Heading-only frame (yaw + twist) and the full trunk frame (then lean, then side bend)."""
    heading = rot_z(yaw + twist)
    return heading, heading @ rot_y(lean) @ rot_x(-side)


def _girdle(
    body: Body, trunk_rot: np.ndarray, neck: np.ndarray, protraction: dict, elevation: dict
) -> dict[str, np.ndarray]:
    out = {}
    for s in SIDES:
        local = np.zeros((neck.shape[0], 3))
        local[:, 0] = protraction[s]
        local[:, 1] = SIDE_SIGN[s] * body.shoulder_half_width
        local[:, 2] = -body.shoulder_drop + elevation[s]
        out[s] = neck + apply(trunk_rot, local)
    return out


def solve_skeleton(body: Body, style: MotorStyle, cmd: PoseCommand, rate_hz: float) -> Skeleton:
    """Posture (lean, twist, side bend, girdle), arm IK and head orientation for every frame.

    Args:
        body: the person's dimensions.
        style: the person's motor style (habitual lean, elbow swivel, lean readiness).
        cmd: the scripted motion, ``F`` frames.
        rate_hz: frame rate in Hz (sets the anticipation lead and smoothing windows).

    Returns:
        The :class:`Skeleton` (joint centres in metres, world frame).
    """
    f = cmd.num_frames
    trunk = body.trunk_length
    pelvis = cmd.pelvis
    targets = _ahead_targets(body, cmd, int(round(POSTURE_LEAD_S * rate_hz)))
    girdle_targets = _ahead_targets(body, cmd, int(round(GIRDLE_LEAD_S * rate_hz)))
    twist = _twist_to_targets(body, cmd, girdle_targets)
    lean, side, protraction, elevation = _posture(body, style, cmd, targets, girdle_targets, twist)
    # Trunk and girdle are heavy and slow: their posture is smoothed over TRUNK_SMOOTH_S (twice, a
    # triangular kernel), so a trunk movement lasts about as long as the reach it serves.
    slow = max(1, int(round(TRUNK_SMOOTH_S * rate_hz)))

    def trunk_filter(x: np.ndarray) -> np.ndarray:
        return _moving_average(_moving_average(x, slow), slow)

    # The lean a target needs is held over the filter's support first, so smoothing never leaves a hand
    # short of its target.
    lean = trunk_filter(maximum_filter1d(lean, size=slow, mode="nearest"))
    side = trunk_filter(side)
    twist = trunk_filter(twist)
    protraction = {s: trunk_filter(protraction[s]) for s in SIDES}
    elevation = {s: trunk_filter(elevation[s]) for s in SIDES}

    heading, trunk_rot = _trunk_frames(cmd.yaw, twist, lean, side)
    zero = np.zeros(f)
    back_shift = apply(heading, np.stack([-0.22 * trunk * np.sin(lean), zero, zero], axis=-1))
    hip = pelvis + back_shift
    neck = hip + apply(trunk_rot, np.array([0.0, 0.0, trunk]))
    shoulders = _girdle(body, trunk_rot, neck, protraction, elevation)
    pelvis_rot = (
        rot_z(cmd.yaw + 0.3 * twist)
        @ rot_y(0.4 * lean + cmd.pelvis_tilt[:, 1])
        @ rot_x(cmd.pelvis_tilt[:, 0])
    )
    joints: dict[str, np.ndarray] = {"pelvis": hip, "neck": neck}
    skel = Skeleton(joints=joints, pelvis_rot=pelvis_rot, trunk_rot=trunk_rot, head_rot=trunk_rot, lean=lean)
    skel.protraction = protraction
    _solve_arms(skel, body, style, cmd, shoulders, trunk_rot)
    _solve_head(skel, body, cmd, heading, trunk_rot, lean, rate_hz)
    return skel


def _ahead_targets(body: Body, cmd: PoseCommand, lead_frames: int) -> dict[str, np.ndarray]:
    """The wrist targets the posture follows, ``(F, 3)`` per side, metres.

    The posture follows the hand targets a little ahead of time when they move away from the body
    (the trunk starts first), and the current targets when they come back (the trunk waits for them).
    The shoulder girdle and the trunk twist orient to the target earlier than the trunk leans.
    """
    heading0 = rot_z(cmd.yaw)
    out = {}
    for s in SIDES:
        now = cmd.arms[s].wrist
        ahead = _lead(now, lead_frames)
        shoulder0 = cmd.pelvis + apply(
            heading0, np.array([0.0, SIDE_SIGN[s] * body.shoulder_half_width, body.trunk_length])
        )
        farther = np.linalg.norm(ahead - shoulder0, axis=-1) > np.linalg.norm(now - shoulder0, axis=-1)
        out[s] = np.where(farther[:, None], ahead, now)
    return out


def _twist_to_targets(body: Body, cmd: PoseCommand, girdle_targets: dict[str, np.ndarray]) -> np.ndarray:
    """Trunk twist ``(F,)`` radians: towards targets off to the side of their shoulder, weighted by reach."""
    heading0 = rot_z(cmd.yaw)
    arm = body.arm_length
    twist = cmd.twist.copy()
    for s in SIDES:
        rel = apply_inverse(heading0, girdle_targets[s] - cmd.pelvis)
        lateral = rel[:, 1] - SIDE_SIGN[s] * body.shoulder_half_width
        forward = np.maximum(rel[:, 0], 0.05)
        horizontal = np.hypot(lateral, forward)
        weight = _smoothstep((horizontal - 0.25 * arm) / (0.6 * arm))
        twist += 0.32 * weight * np.arctan2(lateral, forward)
    return np.clip(twist, -0.7, 0.7)


def _posture(
    body: Body,
    style: MotorStyle,
    cmd: PoseCommand,
    targets: dict[str, np.ndarray],
    girdle_targets: dict[str, np.ndarray],
    twist: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Lean and side bend ``(F,)`` radians, girdle protraction and elevation per side (m), unsmoothed.

    Five fixed-point rounds: the trunk leans and bends until the targets are within comfortable reach
    of the shoulders, and the girdle follows the girdle targets.
    """
    f, arm, trunk = cmd.num_frames, body.arm_length, body.trunk_length
    lean = style.upright_lean + cmd.lean.copy()
    side = cmd.side_bend.copy()
    zero = np.zeros(f)
    protraction = {s: zero for s in SIDES}
    elevation = {s: zero for s in SIDES}
    for _ in range(5):
        heading, trunk_rot = _trunk_frames(cmd.yaw, twist, lean, side)
        back_shift = apply(heading, np.stack([-0.22 * trunk * np.sin(lean), zero, zero], axis=-1))
        neck = cmd.pelvis + back_shift + apply(trunk_rot, np.array([0.0, 0.0, trunk]))
        shoulders = _girdle(body, trunk_rot, neck, protraction, elevation)
        d_lean = np.zeros(f)
        d_side = np.zeros(f)
        new_prot, new_elev = {}, {}
        for s in SIDES:
            vec = targets[s] - shoulders[s]
            dist = np.linalg.norm(vec, axis=-1)
            local = apply_inverse(heading, vec) / np.maximum(dist, 1e-9)[:, None]
            excess = _softplus(dist - COMFORT_REACH * arm, 0.012)
            toward = np.clip(local[:, 0] - 0.6 * local[:, 2], 0.15, 1.0)  # forward or downward: lean
            d_lean = np.maximum(d_lean, 0.75 * excess * toward / (trunk * np.cos(lean)))
            d_side += 0.35 * excess * local[:, 1] / trunk
            gvec = girdle_targets[s] - shoulders[s]
            glocal = apply_inverse(heading, gvec) / np.maximum(np.linalg.norm(gvec, axis=-1), 1e-9)[:, None]
            horizontal = np.hypot(gvec[:, 0], gvec[:, 1])
            new_prot[s] = (
                0.05 * _smoothstep((horizontal - 0.2 * arm) / (0.7 * arm)) * np.clip(glocal[:, 0] + 0.3, 0, 1)
            )
            new_elev[s] = 0.035 * _smoothstep((gvec[:, 2] + 0.05) / (0.5 * arm))
        lean = np.clip(lean + d_lean, -0.15, MAX_LEAN)
        side = np.clip(side + d_side, -0.3, 0.3)
        protraction, elevation = new_prot, new_elev
    return lean, side, protraction, elevation


def _solve_arms(
    skel: Skeleton,
    body: Body,
    style: MotorStyle,
    cmd: PoseCommand,
    shoulders: dict[str, np.ndarray],
    trunk_rot: np.ndarray,
) -> None:
    """Arm IK of both sides into ``skel``: shoulder, elbow, wrist, and the hand's axes."""
    clamped = np.zeros((cmd.num_frames, 2), dtype=bool)
    joints = skel.joints
    for k, s in enumerate(SIDES):
        shoulder = shoulders[s]
        wrist, elbow, axis, was_clamped = _arm_ik(
            body, style, s, shoulder, cmd.arms[s].wrist, trunk_rot, cmd.arms[s].swivel
        )
        clamped[:, k] = was_clamped
        joints[f"{s}shoulder"] = shoulder
        joints[f"{s}elbow"] = elbow
        joints[f"{s}wrist"] = wrist
        forearm = _unit(wrist - elbow)
        width0 = _unit(axis - np.sum(axis * forearm, axis=-1, keepdims=True) * forearm)
        sign = -SIDE_SIGN[s]  # +1 right, -1 left: mirror pronation and the palm side
        other = np.cross(forearm, width0)
        p = sign * cmd.arms[s].pronation
        width = np.cos(p)[:, None] * width0 + np.sin(p)[:, None] * other
        palm = sign * np.cross(forearm, width)
        forearm_pitch = np.arcsin(np.clip(-forearm[:, 2], -1.0, 1.0))
        palm_down = np.clip(-palm[:, 2], 0.0, 1.0)
        flex = np.clip((cmd.arms[s].hand_pitch - forearm_pitch) * palm_down, WRIST_EXTENSION, WRIST_FLEXION)
        skel.elbow_axis[s] = axis
        skel.width_axis[s] = width
        skel.palm_normal[s] = palm
        skel.hand_dir[s] = np.cos(flex)[:, None] * forearm + np.sin(flex)[:, None] * palm
    skel.reach_clamped = clamped


def _solve_head(
    skel: Skeleton,
    body: Body,
    cmd: PoseCommand,
    heading: np.ndarray,
    trunk_rot: np.ndarray,
    lean: np.ndarray,
    rate_hz: float,
) -> None:
    """Head: turn (with the neck) towards the gaze target, led a little ahead of time."""
    smooth = max(1, int(round(0.08 * rate_hz)))
    neck = skel.joints["neck"]
    gaze = _lead(cmd.gaze, int(round(GAZE_LEAD_S * rate_hz)))
    head_base = neck + apply(trunk_rot, np.array([0.015, 0.0, body.neck]))
    g = apply_inverse(heading, gaze - head_base)
    # The eyes do part of the work: the head turns about 70 % and pitches about 55 % of the gaze angle.
    head_yaw = np.clip(0.7 * np.arctan2(g[:, 1], g[:, 0]), -1.1, 1.1)
    head_pitch = np.clip(0.55 * np.arctan2(-g[:, 2], np.hypot(g[:, 0], g[:, 1])) - 0.5 * lean, -0.4, 0.7)
    head_yaw = _moving_average(head_yaw, smooth)
    head_pitch = _moving_average(head_pitch, smooth)
    head_rot = trunk_rot @ rot_z(head_yaw) @ rot_y(head_pitch)
    half = trunk_rot @ rot_z(0.5 * head_yaw) @ rot_y(0.5 * head_pitch)
    skel.joints["head"] = neck + apply(half, np.array([0.02, 0.0, body.neck]))
    skel.head_rot = head_rot


def _arm_ik(
    body: Body,
    style: MotorStyle,
    side: str,
    shoulder: np.ndarray,
    target: np.ndarray,
    trunk_rot: np.ndarray,
    extra_swivel: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Two-link IK with swivel: ``(wrist, elbow, lateral elbow axis, clamped mask)``, ``(F, 3)``/``(F,)``."""
    l1, l2 = body.upper_arm, body.forearm
    vec = target - shoulder
    dist = np.linalg.norm(vec, axis=-1)
    d_max = MAX_REACH * (l1 + l2)
    d_min = np.sqrt(l1 * l1 + l2 * l2 - 2 * l1 * l2 * np.cos(MIN_ELBOW_ANGLE))
    clamped = dist > d_max
    d = np.clip(dist, d_min, d_max)
    n = vec / np.maximum(dist, 1e-9)[:, None]
    wrist = shoulder + n * d[:, None]
    a = (l1 * l1 - l2 * l2 + d * d) / (2 * d)
    r = np.sqrt(np.maximum(l1 * l1 - a * a, 0.0))
    forward = trunk_rot[:, :, 0]
    lateral = SIDE_SIGN[side] * trunk_rot[:, :, 1]
    down = -trunk_rot[:, :, 2]
    ref = down - 0.25 * forward + 0.05 * lateral
    u = _unit(ref - np.sum(ref * n, axis=-1, keepdims=True) * n)
    v = np.cross(u, n) if side == "R" else np.cross(n, u)
    # Swivel: elbow out/up for high, far and cross-body targets.
    rel = apply_inverse(trunk_rot, vec)
    height = rel[:, 2]
    across = -SIDE_SIGN[side] * rel[:, 1]  # > 0 when the hand goes towards the other side
    reach = np.hypot(rel[:, 0], rel[:, 1]) / (l1 + l2)
    phi = (
        style.elbow_swivel
        + 0.5 * _smoothstep((height + 0.10) / 0.45)
        + 0.25 * _smoothstep(across / 0.35)
        + 0.1 * _smoothstep((reach - 0.5) / 0.4)
        + extra_swivel
    )
    phi = np.clip(phi, 0.0, 1.5)
    e_dir = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v
    elbow = shoulder + a[:, None] * n + r[:, None] * e_dir
    axis = np.cross(e_dir, n) if side == "R" else np.cross(n, e_dir)
    return wrist, elbow, _unit(axis), clamped


# --------------------------------------------------------------------------------------------------
# Markers
# --------------------------------------------------------------------------------------------------


def place_markers(body: Body, skel: Skeleton, breathing: np.ndarray | None = None) -> np.ndarray:
    """The 25 CoMaD markers ``(F, 25, 3)`` (order of :data:`~manicast.skeleton.COMAD_MARKERS`), metres.

    Args:
        body: the person's dimensions (marker offsets scale with the body).
        skel: the solved skeleton.
        breathing: optional ``(F,)`` chest expansion in metres (moves Chest forward, shoulders up).
    """
    j = skel.joints
    f = j["pelvis"].shape[0]
    s = body.height / 1.75
    d = body.torso_depth
    out = np.zeros((f, len(COMAD_MARKERS), 3))
    breath = np.zeros(f) if breathing is None else breathing
    tr, pr, hr = skel.trunk_rot, skel.pelvis_rot, skel.head_rot

    def put(name: str, value: np.ndarray) -> None:
        out[:, COMAD_MARKER_INDEX[name]] = value

    neck = j["neck"]
    put("BackTop", neck + apply(tr, np.array([-0.085 * d * s, 0.0, 0.035 * s])))
    for side, sign in (("L", 1.0), ("R", -1.0)):
        name = "BackLeft" if side == "L" else "BackRight"
        prot = skel.protraction.get(side, np.zeros(f))
        local = np.stack(
            [-0.095 * d * s + 0.5 * prot, np.full(f, sign * 0.085 * s), np.full(f, -0.13 * s)], axis=-1
        )
        put(name, neck + apply(tr, local))
        sh = j[f"{side}shoulder"]
        lift = np.stack([np.zeros(f), np.zeros(f), 0.4 * breath], axis=-1)
        put(f"{side}ShoulderTop", sh + apply(tr, np.array([0.0, sign * 0.015 * s, 0.05 * s])) + lift)
        put(
            f"{side}ShoulderBack",
            sh + apply(tr, np.array([-0.045 * d * s, -sign * 0.005 * s, 0.03 * s])) + lift,
        )
        el, wr = j[f"{side}elbow"], j[f"{side}wrist"]
        axis = skel.elbow_axis[side]
        put(f"{side}UArmHigh", sh + 0.35 * (el - sh) + 0.045 * s * axis)
        put(f"{side}ElbowOut", el + 0.035 * s * axis)
        width = skel.width_axis[side]
        put(f"{side}WristOut", wr + body.wrist_half_width * width)
        put(f"{side}WristIn", wr - body.wrist_half_width * width)
        hand = wr + 0.75 * body.hand * skel.hand_dir[side] + 0.3 * body.wrist_half_width * width
        put(f"{side}HandOut", hand - 0.012 * s * skel.palm_normal[side])
    chest = np.stack([0.105 * d * s + breath, np.zeros(f), np.full(f, -0.12 * s)], axis=-1)
    put("Chest", neck + apply(tr, chest))
    head = j["head"]
    put("HeadTop", head + apply(hr, np.array([0.0, 0.0, 0.95 * body.head_radius])))
    put("HeadFront", head + apply(hr, np.array([0.095 * s, 0.0, 0.03 * s])))
    put("HeadSide", head + apply(hr, np.array([0.0, 0.08 * s, 0.035 * s])))
    pel = j["pelvis"]
    pw = body.pelvis_half_width
    put("WaistLFront", pel + apply(pr, np.array([0.085 * d * s, pw, 0.085 * s])))
    put("WaistRFront", pel + apply(pr, np.array([0.085 * d * s, -pw, 0.085 * s])))
    put("WaistLBack", pel + apply(pr, np.array([-0.10 * d * s, 0.055 * s, 0.10 * s])))
    put("WaistRBack", pel + apply(pr, np.array([-0.10 * d * s, -0.055 * s, 0.10 * s])))
    return out


# --------------------------------------------------------------------------------------------------
# Checks the generator guarantees (used by tests and by the generator's own sanity log)
# --------------------------------------------------------------------------------------------------


def elbow_angles(skel: Skeleton) -> dict[str, np.ndarray]:
    """Interior elbow angle per side ``(F,)`` in radians (pi = straight arm)."""
    out = {}
    for s in SIDES:
        j = skel.joints
        upper = j[f"{s}shoulder"] - j[f"{s}elbow"]
        fore = j[f"{s}wrist"] - j[f"{s}elbow"]
        cos = np.sum(upper * fore, axis=-1) / (np.linalg.norm(upper, axis=-1) * np.linalg.norm(fore, axis=-1))
        out[s] = np.arccos(np.clip(cos, -1.0, 1.0))
    return out


def torso_penetration(body: Body, skel: Skeleton, points: np.ndarray) -> np.ndarray:
    """``(F, P)`` True where a point ``(F, P, 3)`` lies inside the torso (an elliptic cylinder).

    The torso is modelled from the pelvis to the neck base, 0.11 m deep and 0.15 m wide (half-axes,
    scaled with the body), in the trunk frame.
    """
    s = body.height / 1.75
    pel = skel.joints["pelvis"]
    rel = np.einsum("fji,fpj->fpi", skel.trunk_rot, points - pel[:, None, :])
    inside_height = (rel[..., 2] > 0.0) & (rel[..., 2] < body.trunk_length)
    ellipse = (rel[..., 0] / (0.11 * s * body.torso_depth)) ** 2 + (rel[..., 1] / (0.15 * s)) ** 2
    return inside_height & (ellipse < 1.0)
