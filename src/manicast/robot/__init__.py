"""The robot: Franka Research 3 kinematics, collision spheres, and distances to the human.

Public API (all tensors torch, world-frame metres and radians, any device):

* :class:`FrankaConfig`, :class:`JointLimits`: base placement, rest / stir poses, FR3 limits.
* :class:`FrankaKinematics`: batched ``forward(q (N, 7) or (K, H, 7)) -> FKResult`` (TCP pose,
  sphere centres ``(N, S, 3)``; optionally link frames, Jacobian, manipulability and other sphere
  models, all from one sweep), ``jacobian`` ``(N, 6, 7)``, ``manipulability`` ``(N,)``,
  ``sphere_radii`` ``(S,)``, ``limits`` (tensors); :func:`manipulability_from_jacobian`.
* :data:`FRANKA_SPHERES` (38, snug) and :data:`FRANKA_COARSE_SPHERES` (16, fast) sphere models.
* :class:`HumanCapsules` (from a 25 Hz forecast resampled to the MPC clock, or the WORST-case
  shoulder spheres), :class:`HumanBodyConfig` (radii).
* :class:`SphereCapsuleDistance`: ``(K, H, S, 3)`` spheres x capsules -> ``(K, H)`` minimum signed
  distance; fast (culled, exact below a margin) and reference paths.
* :class:`SelfCollisionDistance`: ``(K, H, S, 3)`` -> ``(K, H)`` minimum signed distance between
  spheres of non-adjacent links.
"""

from manicast.robot.config import (
    LINK_NAMES,
    NUM_JOINTS,
    READY_POSE,
    STIR_POSE,
    FrankaConfig,
    JointLimits,
)
from manicast.robot.distances import SphereCapsuleDistance, sphere_capsule_distance
from manicast.robot.human_model import CAPSULE_NAMES, HumanBodyConfig, HumanCapsules, interpolate_to_horizon
from manicast.robot.kinematics import (
    FKResult,
    FrankaKinematics,
    JointLimitTensors,
    manipulability_from_jacobian,
)
from manicast.robot.self_collision import SelfCollisionDistance
from manicast.robot.spheres import (
    FRANKA_COARSE_SPHERES,
    FRANKA_SPHERES,
    SPHERE_MODELS,
    SphereModel,
)

__all__ = [
    "CAPSULE_NAMES",
    "FRANKA_COARSE_SPHERES",
    "FRANKA_SPHERES",
    "LINK_NAMES",
    "NUM_JOINTS",
    "READY_POSE",
    "SPHERE_MODELS",
    "STIR_POSE",
    "FKResult",
    "FrankaConfig",
    "FrankaKinematics",
    "HumanBodyConfig",
    "HumanCapsules",
    "JointLimitTensors",
    "JointLimits",
    "SelfCollisionDistance",
    "SphereCapsuleDistance",
    "SphereModel",
    "interpolate_to_horizon",
    "manipulability_from_jacobian",
    "sphere_capsule_distance",
]
