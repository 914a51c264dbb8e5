"""What every task reads from a recording: who is replayed, who the robot replaces, their wrists.

* **Roles.** The robot takes the place of the person who stood where its base is (the stirrer, the
  receiver, one table setter; :data:`~manicast.world.ROBOT_BASE` in the generated scene): the
  person whose mean waist position is nearest the base. The other person is the *partner*,
  replayed at 120 Hz (:func:`assign_roles`).
* **Wrists** (:func:`person_wrists`): a person's left and right wrists with dropped markers filled,
  and their smoothed speed (:func:`smoothed_speed`), from which the tasks locate their ground truth
  (handover events: :mod:`manicast.tasks.handover.events`; table goals:
  :mod:`manicast.tasks.table_setting.goals`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from manicast.data.episode import Episode
from manicast.data.gaps import fill_gaps
from manicast.errors import DataError
from manicast.skeleton import FORECAST_JOINTS, WAIST_JOINT, WRIST_INDICES


@dataclass(frozen=True)
class Roles:
    """Who is who in a closed-loop episode.

    Attributes:
        partner: the replayed person.
        replaced: the person whose place the robot takes (kept for ground truth only).
    """

    partner: str
    replaced: str


def assign_roles(episode: Episode, robot_base: tuple[float, float, float]) -> Roles:
    """The robot replaces the person whose mean waist lies nearest ``robot_base`` (see module docs).

    Raises:
        DataError: unless the episode has exactly two persons.
    """
    if len(episode.persons) != 2:
        raise DataError(
            episode.source, "persons", "a closed-loop episode needs two persons", episode.person_names
        )
    dist = {}
    for name in episode.person_names:
        pos, miss = episode.joints(name, (WAIST_JOINT,))
        seen = pos[~miss[:, 0], 0]
        if seen.size == 0:
            raise DataError(episode.source, f"persons[{name!r}]", "waist never observed", WAIST_JOINT)
        dist[name] = float(np.linalg.norm(seen[:, :2].mean(axis=0) - np.asarray(robot_base[:2])))
    replaced = min(dist, key=lambda n: dist[n])
    partner = next(n for n in episode.person_names if n != replaced)
    return Roles(partner, replaced)


def person_wrists(episode: Episode, person: str) -> np.ndarray:
    """``(F, 2, 3)`` left and right wrists, metres, gaps filled (:func:`manicast.data.gaps.fill_gaps`)."""
    names = tuple(FORECAST_JOINTS[i] for i in WRIST_INDICES)
    pos, miss = episode.joints(person, names)
    return fill_gaps(pos, miss, episode.source).astype(np.float64)


def smoothed_speed(times: np.ndarray, points: np.ndarray, window_s: float = 0.1) -> np.ndarray:
    """Speed ``(F,)`` in m/s of a ``(F, 3)`` track after a centred moving average of ``window_s``.

    Motion capture noise of 1-2 mm per frame at 120 Hz is 0.1-0.2 m/s of speed noise; averaging over
    0.1 s first keeps "the wrist is still" meaningful.
    """
    t = np.asarray(times, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    if t.size > 1:
        n = max(1, int(round(window_s / float(np.median(np.diff(t))))))
        if n > 1 and p.shape[0] > n:
            kernel = np.ones(n) / n
            pad = np.pad(p, ((n // 2, n - 1 - n // 2), (0, 0)), mode="edge")
            p = np.stack([np.convolve(pad[:, c], kernel, mode="valid") for c in range(3)], axis=1)
    return np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
