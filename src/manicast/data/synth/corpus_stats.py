"""Whole-body statistics of a motion corpus, to set the generated pre-training corpus beside real motion.

:func:`manicast.data.synth.realism.realism_statistics` describes the wrists (speeds, reaches, bones);
a pre-training corpus also has to teach how the whole body moves over the 1 s forecast horizon, which
is what separates real corpora such as CMU (walking, climbing, hanging) from table-top work. These
statistics use the forecast joints and ``WaistLBack`` of every reader, resampled to the model rate
(25 Hz), so CMU, KTH and generated data are measured alike:

* ``waist_speed_p10/p50/p90``: horizontal speed of the waist reference, m/s (frame differences).
* ``locomotion_share``: share of frames whose waist moves faster than :data:`LOCOMOTION_SPEED` m/s.
* ``backtop_rise_1s_p50/p90/p99``: vertical displacement of BackTop over 1 s (absolute), metres
  (squatting, climbing, pulling up).
* ``wrist_above_shoulder_share``: share of wrist frames above the mid-shoulder height (arms raised).
* ``history_path_p10/p50``: mean path of the 7 joints over the 0.4 s history of a window, metres
  (how much is going on before a forecast; 0 for a still person).
* ``cur_fde_1s_mean``, ``cvm_fde_1s_mean``: all-joints error at 1 s of holding the last pose and of
  constant velocity (last frame difference), metres, over stride-2 windows.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from manicast.conventions import MODEL_RATE_HZ
from manicast.data.episode import Episode
from manicast.data.synth.realism import RealismStats
from manicast.data.windows import WindowConfig, make_window_set, resample_indices
from manicast.skeleton import REQUIRED_JOINTS

#: Waist speed above which a frame counts as locomotion, m/s.
LOCOMOTION_SPEED: float = 0.3

_J = {name: i for i, name in enumerate(REQUIRED_JOINTS)}


def whole_body_statistics(episodes: Sequence[Episode]) -> RealismStats:
    """The statistics of the module docstring for a list of episodes.

    Args:
        episodes: episodes with the joints of :data:`~manicast.skeleton.REQUIRED_JOINTS`.

    Returns:
        :class:`~manicast.data.synth.realism.RealismStats` (m/s, metres, fractions).

    Raises:
        ValueError: if no episode has two consecutive observed frames or a complete window.
    """
    waist_speed, rise, above = [], [], []
    lag = int(round(MODEL_RATE_HZ))
    for ep in episodes:
        idx = resample_indices(ep.num_frames, ep.rate_hz, MODEL_RATE_HZ)
        for person in ep.person_names:
            pos, missing = ep.joints(person, REQUIRED_JOINTS)
            pos, ok = pos[idx].astype(np.float64), ~missing[idx].any(axis=1)
            waist = pos[:, _J["WaistLBack"]]
            both = ok[1:] & ok[:-1]
            waist_speed.append(np.linalg.norm(np.diff(waist[:, :2], axis=0), axis=-1)[both] * MODEL_RATE_HZ)
            if pos.shape[0] > lag:
                top = pos[:, _J["BackTop"], 2]
                pair = ok[lag:] & ok[:-lag]
                rise.append(np.abs(top[lag:] - top[:-lag])[pair])
            shoulder_z = 0.5 * (pos[:, _J["LShoulderBack"], 2] + pos[:, _J["RShoulderBack"], 2])
            for wrist in ("LWristOut", "RWristOut"):
                above.append((pos[:, _J[wrist], 2] > shoulder_z)[ok])
    speeds = np.concatenate(waist_speed) if waist_speed else np.zeros(0)
    if speeds.size == 0:
        raise ValueError("whole_body_statistics: no two consecutive observed frames in any episode")
    windows = make_window_set(list(episodes), WindowConfig(stride=2))
    if len(windows) == 0:
        raise ValueError("whole_body_statistics: no complete window in any episode")
    h, f = windows.history.astype(np.float64), windows.future.astype(np.float64)
    cur = np.linalg.norm(f[:, -1] - h[:, -1], axis=-1).mean(axis=-1)
    velocity = h[:, -1] - h[:, -2]
    cvm = np.linalg.norm(f[:, -1] - (h[:, -1] + f.shape[1] * velocity), axis=-1).mean(axis=-1)
    path = np.linalg.norm(np.diff(h, axis=1), axis=-1).sum(axis=1).mean(axis=-1)
    rises = np.concatenate(rise) if rise else np.zeros(1)
    values: dict[str, float] = {}
    units: dict[str, str] = {}

    def put(name: str, value: float, unit: str) -> None:
        values[name] = float(value)
        units[name] = unit

    for q in (10, 50, 90):
        put(f"waist_speed_p{q}", np.percentile(speeds, q), "m/s")
    put("locomotion_share", float(np.mean(speeds > LOCOMOTION_SPEED)), "")
    for q in (50, 90, 99):
        put(f"backtop_rise_1s_p{q}", np.percentile(rises, q), "m")
    put("wrist_above_shoulder_share", float(np.mean(np.concatenate(above))), "")
    for q in (10, 50):
        put(f"history_path_p{q}", np.percentile(path, q), "m")
    put("cur_fde_1s_mean", float(cur.mean()), "m")
    put("cvm_fde_1s_mean", float(cvm.mean()), "m")
    put("windows", len(windows), "")
    return RealismStats(values=values, units=units)
