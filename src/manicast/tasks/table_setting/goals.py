"""Table-setting goals: the spots on the table where the replaced person's wrist dwelt.

:func:`goals_from_track` turns a wrist track into a goal sequence (each dwell of at least
``min_dwell_s`` below ``speed_threshold``, hovered above and pulled into the robot's workspace);
:func:`table_goals` picks the replaced person's busier wrist over a recording's span.
"""

from __future__ import annotations

import numpy as np

from manicast.data.episode import Episode
from manicast.tasks.base import as_point
from manicast.tasks.recording import Roles, person_wrists, smoothed_speed
from manicast.tasks.segments import Segment, SegmentSettings, last_frame_s
from manicast.tasks.spec import TaskInputs
from manicast.tasks.table_setting.scene import TableSettingScene


def goals_from_track(
    times: np.ndarray,
    wrist: np.ndarray,
    scene: TableSettingScene,
    speed_threshold: float = 0.08,
    min_dwell_s: float = 0.25,
    min_separation: float = 0.12,
    max_goals: int = 12,
) -> tuple[tuple[float, float, float], ...]:
    """Goal sequence from where a wrist dwelt over the table.

    Args:
        times: ``(F,)`` seconds.
        wrist: ``(F, 3)`` wrist positions in metres.
        scene: gives the hover height and the reachable workspace.
        speed_threshold: wrist speed below which it dwells, m/s.
        min_dwell_s: shortest dwell that counts, seconds.
        min_separation: a dwell closer than this to the previous goal is skipped, metres.
        max_goals: longest sequence returned.

    Returns:
        The goals in time order (reachable, ``hover`` above the dwell point).
    """
    t = np.asarray(times, dtype=np.float64)
    w = np.asarray(wrist, dtype=np.float64)
    if w.shape != (t.size, 3) or t.size < 2:
        raise ValueError(f"wrist must be (F, 3) metres with F >= 2 matching times (got {w.shape}, {t.shape})")
    slow = smoothed_speed(t, w) < speed_threshold
    goals: list[np.ndarray] = []
    start = None
    for i in range(t.size + 1):
        if i < t.size and slow[i]:
            start = i if start is None else start
            continue
        if start is not None and t[i - 1] - t[start] >= min_dwell_s:
            point = w[start:i].mean(axis=0)
            point[2] += scene.hover
            goal = scene.reachable(point)
            if not goals or np.linalg.norm(goal - goals[-1]) >= min_separation:
                goals.append(goal)
        start = None
    return tuple(as_point(g) for g in goals[:max_goals])


def table_goals(
    episode: Episode, roles: Roles, scene: TableSettingScene, start_s: float = 0.0, end_s: float | None = None
) -> tuple[tuple[float, float, float], ...]:
    """Goals from where the replaced person's busier wrist dwelt over ``[start_s, end_s]``."""
    t = episode.times_s()
    wrists = person_wrists(episode, roles.replaced)
    keep = (t >= start_s) & (t <= (t[-1] if end_s is None else end_s))
    if keep.sum() < 2:
        raise ValueError(f"table_goals: no frames between {start_s} and {end_s} s")
    path = np.linalg.norm(np.diff(wrists[keep], axis=0), axis=2).sum(axis=0)  # (2,) path per wrist
    busy = int(np.argmax(path))
    goals = goals_from_track(t[keep], wrists[keep, busy], scene)
    if not goals:
        goals = (as_point(scene.reachable(wrists[keep, busy].mean(axis=0))),)
    return goals


def recorded_inputs(
    episode: Episode, roles: Roles, scene: TableSettingScene, start_s: float, end_s: float | None
) -> TaskInputs:
    """The roles and the goals of the replaced person over ``[start_s, end_s]``."""
    goals = table_goals(episode, roles, scene, start_s, end_s)
    return TaskInputs(roles.partner, roles.replaced, goals=goals)


def table_setting_segments(
    episode: Episode, scene: TableSettingScene, settings: SegmentSettings
) -> list[Segment]:
    """The episode's first ``table_window_s`` seconds (table setting has no discrete interaction)."""
    return [(0.0, min(last_frame_s(episode), settings.table_window_s))]
