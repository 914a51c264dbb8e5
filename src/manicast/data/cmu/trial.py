"""CMU trials as :class:`~manicast.data.episode.Episode` objects: one subject, the forecast joints, z up.

Output joints (``REQUIRED_JOINTS`` then ``Head``, :data:`CMU_JOINT_BONES`): BackTop = end of
``thorax``, shoulders = ends of ``l/rclavicle``, elbows = ends of ``l/rhumerus``, wrists = ends of
``l/rradius``, waist reference = ``root``, Head = end of ``upperneck`` (the base of the head). CMU is
y-up; positions are rotated +90 degrees about x into the canonical z-up frame,
``(x, y, z)_cmu -> (x, -z, y)`` (see :func:`manicast.data.rotations.up_axis_rotation`).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

from tqdm import tqdm

from manicast.data.cmu.amc import parse_amc
from manicast.data.cmu.asf import AsfSkeleton, parse_asf
from manicast.data.cmu.kinematics import CMU_LENGTH_TO_METRES, AsfPose, asf_forward_kinematics
from manicast.data.episode import Episode, PersonTrack
from manicast.data.plausibility import check_episode
from manicast.data.rotations import up_axis_rotation
from manicast.errors import DataError

logger = logging.getLogger(__name__)

#: CMU's documented capture rate in Hz (ASF/AMC carry no rate).
CMU_RATE_HZ = 120.0


#: CMU's up axis (see :func:`manicast.data.rotations.up_axis_rotation`).
CMU_UP_AXIS = "y"


#: Output joint name -> ASF bone whose far end it is (``root``: the root position).
CMU_JOINT_BONES: dict[str, str] = {
    "BackTop": "thorax",
    "LShoulderBack": "lclavicle",
    "RShoulderBack": "rclavicle",
    "LElbowOut": "lhumerus",
    "RElbowOut": "rhumerus",
    "LWristOut": "lradius",
    "RWristOut": "rradius",
    "WaistLBack": "root",
    "Head": "upperneck",
}


def _subject_of(amc_path: Path) -> str:
    return amc_path.stem.split("_", 1)[0]


def _episode_from_pose(
    pose: AsfPose,
    skeleton: AsfSkeleton,
    amc_path: Path,
    rate_hz: float,
    length_scale_m: float,
    first_frame_number: int,
) -> Episode:
    index = {n: i for i, n in enumerate(pose.bone_names)}
    missing_bones = [b for b in CMU_JOINT_BONES.values() if b not in index]
    if missing_bones:
        raise DataError(
            skeleton.source, "bonedata", "bone needed for the joint set is absent", missing_bones[0]
        )
    picked = pose.ends[:, [index[b] for b in CMU_JOINT_BONES.values()]]
    positions = picked @ up_axis_rotation(CMU_UP_AXIS).T
    return check_episode(
        Episode(
            persons={"subject": PersonTrack.from_positions(positions)},
            joint_names=tuple(CMU_JOINT_BONES),
            rate_hz=rate_hz,
            name=amc_path.stem,
            source=str(amc_path),
            metadata={
                "format": "cmu-asf-amc",
                "subject": _subject_of(amc_path),
                "asf": skeleton.source,
                "length_scale_m": length_scale_m,
                "source_up_axis": CMU_UP_AXIS,
                "first_frame_number": first_frame_number,
            },
        )
    )


def read_cmu_trial(
    asf_path: str | Path,
    amc_path: str | Path,
    *,
    rate_hz: float = CMU_RATE_HZ,
    length_scale_m: float = CMU_LENGTH_TO_METRES,
) -> Episode:
    """Read one CMU trial into an :class:`Episode` (one person, ``"subject"``).

    Args:
        asf_path: the subject's ``.asf`` skeleton.
        amc_path: the trial's ``.amc`` motion.
        rate_hz: frame rate in Hz (CMU: 120; the files do not store it).
        length_scale_m: metres per ASF length unit (CMU: 0.056444).

    Returns:
        ``F`` frames (as many as the AMC has) of the joints in :data:`CMU_JOINT_BONES`, metres,
        z up, float32.

    Raises:
        DataError: for any malformed skeleton or motion (see :func:`parse_asf`, :func:`parse_amc`).
    """
    return _read_trial(parse_asf(asf_path), Path(amc_path), rate_hz, length_scale_m)


def _read_trial(skeleton: AsfSkeleton, amc_path: Path, rate_hz: float, length_scale_m: float) -> Episode:
    if not (math.isfinite(length_scale_m) and length_scale_m > 0):
        raise DataError(amc_path, "length_scale_m", "must be a positive number", length_scale_m)
    motion = parse_amc(amc_path, skeleton)
    pose = asf_forward_kinematics(skeleton, motion, length_scale_m=length_scale_m)
    first = int(motion.frame_numbers[0])
    return _episode_from_pose(pose, skeleton, amc_path, rate_hz, length_scale_m, first)


def asf_for_trial(amc_path: str | Path) -> Path:
    """The trial's skeleton: ``<subject>.asf`` beside it (``01_06.amc`` -> ``01.asf``), else the only one.

    Raises:
        DataError: if neither exists.
    """
    amc_path = Path(amc_path)
    named = amc_path.with_name(f"{_subject_of(amc_path)}.asf")
    if named.is_file():
        return named
    candidates = sorted(amc_path.parent.glob("*.asf"))
    if len(candidates) == 1:
        return candidates[0]
    raise DataError(
        amc_path,
        "skeleton",
        f"no {named.name} and not exactly one .asf beside it",
        [c.name for c in candidates],
    )


def read_cmu_directory(
    path: str | Path,
    *,
    rate_hz: float = CMU_RATE_HZ,
    length_scale_m: float = CMU_LENGTH_TO_METRES,
    progress: bool = False,
) -> list[Episode]:
    """Read every ``.amc`` trial under ``path`` (recursively), sorted by path.

    Each trial uses ``<subject>.asf`` from its own directory (``01_06.amc`` -> ``01.asf``), or the
    only ``.asf`` there; each skeleton is parsed once.

    Args:
        path: a directory such as ``cmu/asfamc`` or ``cmu/asfamc/01``.
        rate_hz: frame rate in Hz (CMU: 120).
        length_scale_m: metres per ASF length unit.
        progress: show a tqdm progress bar.

    Returns:
        One :class:`Episode` per trial.

    Raises:
        DataError: if ``path`` is not a directory, holds no ``.amc``, or a trial is malformed.
    """
    root = Path(path)
    if not root.is_dir():
        raise DataError(root, "directory", "is not a directory", str(root))
    amc_files = sorted(root.rglob("*.amc"))
    if not amc_files:
        raise DataError(root, "directory", "contains no .amc trials", str(root))
    skeletons: dict[Path, AsfSkeleton] = {}
    episodes = []
    for amc in tqdm(amc_files, desc="CMU trials", unit="trial", disable=not progress):
        asf = asf_for_trial(amc)
        if asf not in skeletons:
            skeletons[asf] = parse_asf(asf)
        episodes.append(_read_trial(skeletons[asf], amc, rate_hz, length_scale_m))
        logger.debug("read %s: %d frames", amc, episodes[-1].num_frames)
    return episodes
