"""The one data model every reader produces and every later stage consumes.

An :class:`Episode` is a recording of one or more people (and optional object tracks) at one rate,
in the canonical world frame: metres, z up. Each person is a :class:`PersonTrack` of positions
``(F, M, 3)`` float32 for ``M`` named joints or markers, with a boolean ``missing`` mask ``(F, M)``
(CoMaD writes an unseen marker as ``[0, 0, 0]``; readers turn that into ``missing=True``).
Transition windows are kept in seconds, never in frame indices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manicast.errors import DataError
from manicast.skeleton import joint_indices


@dataclass(frozen=True)
class TransitionWindow:
    """An annotated transition, in seconds from the start of the episode.

    Attributes:
        start_s: start time in seconds (inclusive).
        end_s: end time in seconds (inclusive), ``end_s >= start_s``.
    """

    start_s: float
    end_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_s) and math.isfinite(self.end_s)):
            raise DataError(None, "transition window", "times must be finite", (self.start_s, self.end_s))
        if self.start_s < 0 or self.end_s < self.start_s:
            raise DataError(None, "transition window", "needs 0 <= start <= end", (self.start_s, self.end_s))

    @property
    def duration_s(self) -> float:
        """Length of the window in seconds."""
        return self.end_s - self.start_s


@dataclass
class PersonTrack:
    """One person's motion.

    Attributes:
        positions: ``(F, M, 3)`` float32 positions in metres, world frame (z up). Entries that are
            missing hold whatever the source had (CoMaD: zeros); consult ``missing``.
        missing: ``(F, M)`` bool, True where the marker/joint was not observed.
    """

    positions: np.ndarray
    missing: np.ndarray

    def __post_init__(self) -> None:
        with np.errstate(over="ignore"):  # a value beyond float32 becomes inf: the readers reject it
            self.positions = np.asarray(self.positions, dtype=np.float32)
        self.missing = np.asarray(self.missing, dtype=bool)
        if self.positions.ndim != 3 or self.positions.shape[2] != 3:
            raise DataError(None, "positions", "expected shape (frames, joints, 3)", self.positions.shape)
        if self.missing.shape != self.positions.shape[:2]:
            raise DataError(None, "missing", f"expected shape {self.positions.shape[:2]}", self.missing.shape)

    @property
    def num_frames(self) -> int:
        """Number of frames ``F``."""
        return int(self.positions.shape[0])

    @classmethod
    def from_positions(cls, positions: np.ndarray) -> PersonTrack:
        """Track with nothing missing (e.g. from forward kinematics)."""
        with np.errstate(over="ignore"):  # beyond float32 becomes inf: the readers reject it
            positions = np.asarray(positions, dtype=np.float32)
        return cls(positions=positions, missing=np.zeros(positions.shape[:2], dtype=bool))


@dataclass
class Episode:
    """A multi-person recording at one rate, in the canonical world frame (metres, z up).

    Attributes:
        persons: person name -> :class:`PersonTrack`; all tracks share ``joint_names`` and have
            the same number of frames.
        joint_names: names of the ``M`` joints/markers of every track (see :mod:`manicast.skeleton`).
        rate_hz: frame rate in Hz (CoMaD and OptiTrack: 120).
        transitions: annotated transition windows, in seconds.
        task: task name (``"reactive_stirring"``, ``"handover"``, ``"table_setting"``) or None.
        name: episode name, e.g. ``"handover_3"``.
        source: the file or directory it was read from.
        reaching_person: the participant who reaches / hands over, when annotated.
        objects: object name -> ``(F, 3)`` float32 position track in metres (e.g. a handed baton).
        metadata: anything else a reader wants to keep (JSON-serialisable values).
    """

    persons: dict[str, PersonTrack]
    joint_names: tuple[str, ...]
    rate_hz: float
    transitions: list[TransitionWindow] = field(default_factory=list)
    task: str | None = None
    name: str = ""
    source: str | None = None
    reaching_person: str | None = None
    objects: dict[str, np.ndarray] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.joint_names = tuple(self.joint_names)
        where = self.source
        if not self.persons:
            raise DataError(where, "persons", "an episode needs at least one person", {})
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise DataError(where, "rate_hz", "must be a positive number of Hz", self.rate_hz)
        frames = {name: track.num_frames for name, track in self.persons.items()}
        if len(set(frames.values())) != 1:
            raise DataError(where, "persons", "all persons need the same number of frames", frames)
        for name, track in self.persons.items():
            if track.positions.shape[1] != len(self.joint_names):
                raise DataError(
                    where,
                    f"persons[{name!r}]",
                    f"track has {track.positions.shape[1]} joints but {len(self.joint_names)} names",
                    track.positions.shape,
                )
        for obj, pos in list(self.objects.items()):
            pos = np.asarray(pos, dtype=np.float32)
            if pos.shape != (self.num_frames, 3):
                raise DataError(where, f"objects[{obj!r}]", f"expected ({self.num_frames}, 3)", pos.shape)
            self.objects[obj] = pos
        if self.reaching_person is not None and self.reaching_person not in self.persons:
            raise DataError(
                where, "reaching_person", f"not one of {sorted(self.persons)}", self.reaching_person
            )

    @property
    def num_frames(self) -> int:
        """Number of frames ``F`` (shared by all persons)."""
        return next(iter(self.persons.values())).num_frames

    @property
    def duration_s(self) -> float:
        """Duration in seconds, ``F / rate_hz``."""
        return self.num_frames / self.rate_hz

    @property
    def person_names(self) -> list[str]:
        """Names of the persons, in insertion order."""
        return list(self.persons)

    def times_s(self) -> np.ndarray:
        """``(F,)`` float64 time of each frame in seconds."""
        return np.arange(self.num_frames, dtype=np.float64) / self.rate_hz

    def joints(self, person: str, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(F, len(names), 3)`` and missing mask ``(F, len(names))`` of named joints.

        Raises:
            DataError: if the person or a joint name is unknown.
        """
        if person not in self.persons:
            raise DataError(self.source, "person", f"not one of {sorted(self.persons)}", person)
        try:
            idx = joint_indices(self.joint_names, names)
        except KeyError as err:
            raise DataError(self.source, "joint_names", str(err.args[0]), names) from None
        track = self.persons[person]
        return track.positions[:, idx], track.missing[:, idx]

    def transition_mask(self, times_s: np.ndarray | None = None) -> np.ndarray:
        """Boolean mask over ``times_s`` (default: every frame) that is True inside a window."""
        t = self.times_s() if times_s is None else np.asarray(times_s, dtype=np.float64)
        mask = np.zeros(t.shape, dtype=bool)
        for w in self.transitions:
            mask |= (t >= w.start_s) & (t <= w.end_s)
        return mask
