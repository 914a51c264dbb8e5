"""CMU Graphics Lab motion capture in the Acclaim ASF (skeleton) / AMC (motion) format.

An ASF file defines bones (a unit ``direction`` in the world rest frame, a ``length``, a local
``axis`` frame given as Euler angles, and the rotational ``dof`` the AMC animates) and their
hierarchy; an AMC file gives, per frame, the root translation and rotation and each bone's dof
values. A bone's position is its far end:

* the bone's local rotation is ``L = C @ M @ C^-1`` (``C`` from ``axis``, ``M`` from the frame's dof
  angles), its world rotation ``W = W_parent @ L``, and its end ``end_parent + W @ (length * dir)``;
* Euler orders in ASF/AMC are application orders: ``axis ... XYZ`` and ``dof rx ry rz`` rotate about
  x first, then y, then z (``C = Rz @ Ry @ Rx``); values are listed in the order of the letters.

Units: CMU lengths (and root translations) are in the ASF length unit; ``0.056444`` turns them into
metres (CMU FAQ: inches / 0.45). Angles follow ``:units angle`` (ASF) and ``:DEGREES`` /
``:RADIANS`` (AMC). CMU recorded at 120 Hz; neither file stores the rate, so it is an option.

Frame: CMU is y-up. Positions are rotated +90 degrees about x into the canonical z-up frame,
``(x, y, z)_cmu -> (x, -z, y)`` (right-handed, see :func:`manicast.data.rotations.up_axis_rotation`).

Output joints (``REQUIRED_JOINTS`` then ``Head``): BackTop = end of ``thorax``, shoulders = ends of
``l/rclavicle``, elbows = ends of ``l/rhumerus``, wrists = ends of ``l/rradius``, waist reference =
``root``, Head = end of ``upperneck`` (the base of the head).

One concern per module: :mod:`~manicast.data.cmu.asf` (the skeleton file),
:mod:`~manicast.data.cmu.amc` (the motion file), :mod:`~manicast.data.cmu.kinematics` (bone ends
from both), :mod:`~manicast.data.cmu.trial` (trials and directories as episodes).
"""

from manicast.data.cmu.amc import AmcMotion, parse_amc
from manicast.data.cmu.asf import AsfBone, AsfSkeleton, parse_asf
from manicast.data.cmu.kinematics import CMU_LENGTH_TO_METRES, AsfPose, asf_forward_kinematics
from manicast.data.cmu.trial import (
    CMU_JOINT_BONES,
    CMU_RATE_HZ,
    CMU_UP_AXIS,
    asf_for_trial,
    read_cmu_directory,
    read_cmu_trial,
)

__all__ = [
    "CMU_JOINT_BONES",
    "CMU_LENGTH_TO_METRES",
    "CMU_RATE_HZ",
    "CMU_UP_AXIS",
    "AmcMotion",
    "AsfBone",
    "AsfPose",
    "AsfSkeleton",
    "asf_for_trial",
    "asf_forward_kinematics",
    "parse_amc",
    "parse_asf",
    "read_cmu_directory",
    "read_cmu_trial",
]
