"""Franka Research 3 description: kinematic parameters, joint limits, base placement and poses.

Everything numeric about the arm lives here, so the kinematics, the planner and the simulator
read one source. The geometry is Franka's published modified (Craig) Denavit-Hartenberg table,
which the Franka Research 3 shares with the Panda; the joint limits are the FR3 ones (they differ
from the Panda's).

Source: Franka Robotics, "Robot and interface specifications" / "Control parameters",
section *Limits for Franka Research 3* (frankaemika.github.io/docs/control_parameters.html) and the
FR3 datasheet. The FR3 values are also those of libfranka's ``rate_limiting.h`` for FR3.
The FR3 joint *velocity* limit additionally shrinks near the position limits (libfranka's
``computeUpperLimitsJointVelocity``); the planner uses the constant datasheet maxima below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

#: Number of actuated joints (the ``D`` axis).
NUM_JOINTS: int = 7

#: Modified DH parameters (Craig convention) of joints 1..7 and the flange (Franka's docs).
#: Transform of frame i from frame i-1: ``RotX(alpha) TransX(a) RotZ(theta) TransZ(d)``.
DH_A: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088, 0.0)
DH_D: tuple[float, ...] = (0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0, 0.107)
DH_ALPHA: tuple[float, ...] = (
    0.0,
    -math.pi / 2,
    math.pi / 2,
    math.pi / 2,
    -math.pi / 2,
    math.pi / 2,
    math.pi / 2,
    0.0,
)

#: Flange (``panda_link8``) to hand (``panda_hand``): -45 degrees about z, no translation.
HAND_YAW: float = -math.pi / 4
#: Hand to tool centre point (between the fingertips), along the hand z axis, metres.
TCP_OFFSET: float = 0.1034

#: The frames :class:`~manicast.robot.kinematics.FrankaKinematics` computes, in order.
#: ``link0`` is the base; ``link8`` the flange; ``hand`` the gripper; ``tcp`` the end effector.
LINK_NAMES: tuple[str, ...] = (
    "link0",
    "link1",
    "link2",
    "link3",
    "link4",
    "link5",
    "link6",
    "link7",
    "link8",
    "hand",
    "tcp",
)
LINK_INDEX: dict[str, int] = {name: i for i, name in enumerate(LINK_NAMES)}

#: Franka's "ready" pose, radians: a common, well-conditioned rest configuration.
READY_POSE: tuple[float, ...] = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)
#: A forward, lowered pose with the gripper pointing down, radians (stirring in front of the base).
STIR_POSE: tuple[float, ...] = (0.0, 0.35, 0.0, -2.0, 0.0, 2.35, math.pi / 4)


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits of the Franka Research 3 (FR3 datasheet, "Limits for Franka Research 3").

    Attributes:
        q_min: lower position limit per joint ``(D,)``, radians.
        q_max: upper position limit per joint ``(D,)``, radians.
        v_max: velocity limit per joint ``(D,)``, rad/s.
        a_max: acceleration limit per joint ``(D,)``, rad/s^2.
        j_max: jerk limit per joint ``(D,)``, rad/s^3.
    """

    q_min: tuple[float, ...] = (-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159)
    q_max: tuple[float, ...] = (2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159)
    v_max: tuple[float, ...] = (2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26)
    a_max: tuple[float, ...] = (10.0,) * NUM_JOINTS
    j_max: tuple[float, ...] = (5000.0,) * NUM_JOINTS

    def __post_init__(self) -> None:
        for name in ("q_min", "q_max", "v_max", "a_max", "j_max"):
            value = getattr(self, name)
            if len(value) != NUM_JOINTS or not all(math.isfinite(v) for v in value):
                raise ValueError(f"JointLimits: {name}: expected {NUM_JOINTS} finite numbers (got {value!r})")
        for name in ("v_max", "a_max", "j_max"):
            if min(getattr(self, name)) <= 0:
                raise ValueError(
                    f"JointLimits: {name}: limits must be positive (got {getattr(self, name)!r})"
                )
        if any(lo >= hi for lo, hi in zip(self.q_min, self.q_max, strict=True)):
            raise ValueError(
                f"JointLimits: q_min: must be below q_max per joint (got {self.q_min!r} vs {self.q_max!r})"
            )

    def contains(self, q: tuple[float, ...] | list[float]) -> bool:
        """Whether a joint vector ``(D,)`` (radians) lies within the position limits."""
        return all(lo <= v <= hi for v, lo, hi in zip(q, self.q_min, self.q_max, strict=True))


@dataclass(frozen=True)
class FrankaConfig:
    """Where the arm stands and which poses the tasks use.

    The default base placement follows the ManiCast authors' robot stack, which maps motion capture
    to the robot base by ``robot = mocap + (1.22, -0.90, -0.85)`` metres with no rotation: the base
    sits at ``(-1.22, 0.90, 0.85)`` in the CoMaD mocap world frame. All world-frame outputs of
    :mod:`manicast.robot` (link poses, spheres, end effector) are in that mocap frame, the frame of
    the human forecasts.

    Attributes:
        base_position: robot base (``link0``) origin in the world frame ``(3,)``, metres.
        base_rotation: base orientation as a row-major 3x3 rotation matrix (9 numbers).
        rest_pose: retracted joint configuration ``(D,)``, radians.
        stir_pose: joint configuration near the pot ``(D,)``, radians.
        limits: the joint limits (FR3 datasheet by default).
    """

    base_position: tuple[float, float, float] = (-1.22, 0.90, 0.85)
    base_rotation: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    rest_pose: tuple[float, ...] = READY_POSE
    stir_pose: tuple[float, ...] = STIR_POSE
    limits: JointLimits = field(default_factory=JointLimits)

    def __post_init__(self) -> None:
        if len(self.base_position) != 3 or not all(math.isfinite(v) for v in self.base_position):
            raise ValueError(
                f"FrankaConfig: base_position: expected 3 finite numbers (got {self.base_position!r})"
            )
        r = self.base_rotation
        if len(r) != 9 or not all(math.isfinite(v) for v in r):
            raise ValueError(f"FrankaConfig: base_rotation: expected 9 finite numbers (got {r!r})")
        rows = (r[0:3], r[3:6], r[6:9])
        for i in range(3):
            for j in range(3):
                dot = sum(a * b for a, b in zip(rows[i], rows[j], strict=True))
                if abs(dot - (1.0 if i == j else 0.0)) > 1e-6:
                    raise ValueError(f"FrankaConfig: base_rotation: not orthonormal (got {r!r})")
        det = (
            r[0] * (r[4] * r[8] - r[5] * r[7])
            - r[1] * (r[3] * r[8] - r[5] * r[6])
            + r[2] * (r[3] * r[7] - r[4] * r[6])
        )
        if det < 0:
            raise ValueError(f"FrankaConfig: base_rotation: a reflection, det < 0 (got {r!r})")
        for name in ("rest_pose", "stir_pose"):
            pose = getattr(self, name)
            if len(pose) != NUM_JOINTS:
                raise ValueError(f"FrankaConfig: {name}: expected {NUM_JOINTS} joint angles (got {pose!r})")
            if not self.limits.contains(pose):
                raise ValueError(
                    f"FrankaConfig: {name}: outside the joint limits "
                    f"[{self.limits.q_min}, {self.limits.q_max}] (got {pose!r})"
                )
