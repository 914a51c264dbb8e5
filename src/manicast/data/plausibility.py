"""Plausibility limits: positions, bone lengths and speeds a human body can have.

Every reader (CoMaD, CMU, BVH, AMASS, OptiTrack) passes its episode through :func:`check_episode`
before returning it, so no reader returns a non-finite or absurd position: a value beyond the
limits is a :class:`~manicast.errors.DataError` naming the file, the person, the frame, the
joint and the value. Missing entries (``missing=True``) are not checked; whatever non-finite value
a source left there is replaced by 0 so that no array a reader returns holds NaN/inf.

The defaults are deliberately generous: they reject what no body and no capture volume can
produce (1e30 m, NaN, a forearm of 3 m, a joint faster than sound) and keep everything a real
recording holds, tracking glitches included. Measured on the real reference data of the project,
18 CMU trials and the KTH OptiTrack handover: the longest bone of :data:`BONES` in any frame is
0.31 m (CMU) and 0.28 m (KTH); joints move below 7 m/s except in tracking glitches, the largest a
one-frame jump of 82 m/s (CMU trial 03_02, right wrist, frame 49); positions stay within 3.4 m of
the origin.

Limits are configurable: pass ``plausibility=PlausibilityLimits(...)`` to
:func:`manicast.data.io.read_episodes`, or read inside ``with using_limits(limits): ...``;
``PlausibilityLimits.off()`` keeps only the finiteness check.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from manicast.errors import DataError

if TYPE_CHECKING:  # episode.py imports this module
    from manicast.data.episode import Episode

#: Named bones whose length is checked when both ends are among an episode's joints.
BONES: tuple[tuple[str, str], ...] = (
    ("BackTop", "LShoulderBack"),
    ("BackTop", "RShoulderBack"),
    ("LShoulderBack", "LElbowOut"),
    ("RShoulderBack", "RElbowOut"),
    ("LElbowOut", "LWristOut"),
    ("RElbowOut", "RWristOut"),
)


@dataclass(frozen=True)
class PlausibilityLimits:
    """What a recorded human body can do.

    Attributes:
        max_abs_position_m: largest coordinate (any axis) from the world origin, metres (100: far
            beyond any capture volume; 30x the farthest measured on real data).
        max_bone_m: largest distance between the two ends of a bone in :data:`BONES` (back top to
            shoulder, shoulder to elbow, elbow to wrist) in any frame, metres (1.5: about 5x the
            longest measured; markers sit on the skin and mislabelled markers happen).
        max_speed_m_s: largest speed of any joint between two consecutive observed frames, m/s
            (340, the speed of sound: 4x the largest real tracking glitch measured, 82 m/s).
    """

    max_abs_position_m: float = 100.0
    max_bone_m: float = 1.5
    max_speed_m_s: float = 340.0

    def __post_init__(self) -> None:
        for name in ("max_abs_position_m", "max_bone_m", "max_speed_m_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0 and not math.isnan(value)):
                raise ValueError(f"PlausibilityLimits.{name}={value!r}: must be a positive number (inf: off)")

    @classmethod
    def off(cls) -> PlausibilityLimits:
        """No magnitude limits; positions must still be finite."""
        return cls(math.inf, math.inf, math.inf)


#: The limits readers apply unless told otherwise.
DEFAULT_LIMITS: PlausibilityLimits = PlausibilityLimits()
_CURRENT: contextvars.ContextVar[PlausibilityLimits | None] = contextvars.ContextVar(
    "manicast_plausibility", default=None
)


def current_limits() -> PlausibilityLimits:
    """The limits readers apply now (the defaults unless inside :func:`using_limits`)."""
    current = _CURRENT.get()
    return DEFAULT_LIMITS if current is None else current


@contextlib.contextmanager
def using_limits(limits: PlausibilityLimits | None) -> Iterator[PlausibilityLimits]:
    """Apply ``limits`` to every reader called inside the block (None: keep the current ones)."""
    if limits is None:
        yield current_limits()
        return
    token = _CURRENT.set(limits)
    try:
        yield limits
    finally:
        _CURRENT.reset(token)


def check_positions(
    positions: np.ndarray,
    missing: np.ndarray,
    *,
    source: str | None,
    field: str,
    joint_names: tuple[str, ...],
    rate_hz: float,
    limits: PlausibilityLimits | None = None,
) -> np.ndarray:
    """Check one track against the limits; returns the positions with missing non-finite values as 0.

    Args:
        positions: ``(F, M, 3)`` metres.
        missing: ``(F, M)`` bool; missing entries are not checked.
        source: the file, for messages.
        field: where in the file, e.g. ``"person 'Alex'"``.
        joint_names: the ``M`` names.
        rate_hz: frame rate in Hz (for speeds).
        limits: default :func:`current_limits`.

    Raises:
        DataError: a non-finite observed value, or one beyond a limit (naming frame, joint, value).
    """
    limits = current_limits() if limits is None else limits
    observed = ~missing
    finite = np.isfinite(positions).all(axis=-1)
    bad = observed & ~finite
    if bad.any():
        f, m = np.argwhere(bad)[0]
        raise DataError(
            source,
            f"{field} frame {f} joint {joint_names[m]}",
            "position must be finite",
            positions[f, m].tolist(),
        )
    if (~finite).any():  # non-finite values under missing=True: never handed on
        positions = np.where(finite[..., None], positions, 0.0).astype(positions.dtype)
    if math.isfinite(limits.max_abs_position_m):
        far = observed & (np.abs(positions).max(axis=-1) > limits.max_abs_position_m)
        if far.any():
            f, m = np.argwhere(far)[0]
            raise DataError(
                source,
                f"{field} frame {f} joint {joint_names[m]}",
                f"position beyond {limits.max_abs_position_m:g} m of the origin (PlausibilityLimits)",
                positions[f, m].tolist(),
            )
    if math.isfinite(limits.max_bone_m):
        _check_bones(positions, observed, source, field, joint_names, limits.max_bone_m)
    if math.isfinite(limits.max_speed_m_s) and positions.shape[0] > 1:
        _check_speeds(positions, observed, source, field, joint_names, rate_hz, limits.max_speed_m_s)
    return positions


def _check_bones(
    positions: np.ndarray,
    observed: np.ndarray,
    source: str | None,
    field: str,
    joint_names: tuple[str, ...],
    max_bone_m: float,
) -> None:
    """Raise for the first frame where a bone of :data:`BONES` with both ends observed is too long."""
    index = {n: i for i, n in enumerate(joint_names)}
    for a, b in BONES:
        if a not in index or b not in index:
            continue
        i, j = index[a], index[b]
        both = observed[:, i] & observed[:, j]
        length = np.linalg.norm(positions[:, i].astype(np.float64) - positions[:, j], axis=-1)
        long = both & (length > max_bone_m)
        if long.any():
            f = int(np.argmax(long))
            raise DataError(
                source,
                f"{field} frame {f} bone {a}-{b}",
                f"longer than {max_bone_m:g} m (PlausibilityLimits)",
                round(float(length[f]), 6),
            )


def _check_speeds(
    positions: np.ndarray,
    observed: np.ndarray,
    source: str | None,
    field: str,
    joint_names: tuple[str, ...],
    rate_hz: float,
    max_speed_m_s: float,
) -> None:
    """Raise for the first pair of frames where an observed joint moves faster than ``max_speed_m_s``."""
    step = np.linalg.norm(np.diff(positions.astype(np.float64), axis=0), axis=-1) * rate_hz
    both = observed[1:] & observed[:-1]
    fast = both & (step > max_speed_m_s)
    if fast.any():
        f, m = np.argwhere(fast)[0]
        raise DataError(
            source,
            f"{field} frames {f}-{f + 1} joint {joint_names[m]}",
            f"moves faster than {max_speed_m_s:g} m/s (PlausibilityLimits)",
            round(float(step[f, m]), 3),
        )


def check_episode(episode: Episode, limits: PlausibilityLimits | None = None) -> Episode:
    """Check every person and object track of an :class:`~manicast.data.episode.Episode` in place.

    Args:
        episode: the episode a reader is about to return.
        limits: default :func:`current_limits`.

    Returns:
        The same episode (missing non-finite entries set to 0).

    Raises:
        DataError: see :func:`check_positions`; objects are checked for finiteness and position.
    """
    limits = current_limits() if limits is None else limits
    for name, track in episode.persons.items():
        track.positions = check_positions(
            track.positions,
            track.missing,
            source=episode.source,
            field=f"person {name!r}",
            joint_names=episode.joint_names,
            rate_hz=episode.rate_hz,
            limits=limits,
        )
    object_limits = PlausibilityLimits(limits.max_abs_position_m, math.inf, math.inf)
    for name, pos in episode.objects.items():
        check_positions(
            pos[:, None, :],
            np.zeros(pos.shape[:1] + (1,), dtype=bool),
            source=episode.source,
            field=f"object {name!r}",
            joint_names=(name,),
            rate_hz=episode.rate_hz,
            limits=object_limits,
        )
    return episode
