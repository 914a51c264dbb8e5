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

:func:`fast_submovement_statistics` describes how fast limb motion ends: the sub-movements of each
wrist relative to the waist (between minima of its speed) whose peak speed exceeds
:data:`FAST_SUBMOVE_MPS`, how long and far they go, and whether the next one turns back. A forecaster
that has seen only reaches to targets extrapolates such motion; strikes, waves and play reverse it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from manicast.conventions import MODEL_RATE_HZ
from manicast.data.episode import Episode
from manicast.data.synth.realism import RealismStats
from manicast.data.windows import WindowConfig, make_window_set, resample_indices
from manicast.skeleton import REQUIRED_JOINTS

#: Peak speed above which a wrist sub-movement counts as fast, m/s.
FAST_SUBMOVE_MPS: float = 1.0
#: Common rate of the sub-movement statistics, Hz (the Bandai Namco data's 30 fps: every source is
#: brought to it by linear interpolation, so that speed minima mean the same at 30 and 120 Hz).
SUBMOVE_RATE_HZ: float = 30.0
#: Speed minima bound a sub-movement when they are the lowest within this many frames either side.
SUBMOVE_MIN_ORDER: int = 3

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


def _wrist_submovements(rel: np.ndarray) -> tuple[list[tuple[float, float, float]], list[float]]:
    """Fast sub-movements of one observed wrist track ``(T, 3)`` metres at :data:`SUBMOVE_RATE_HZ`.

    Returns ``(duration s, peak m/s, chord m)`` per fast sub-movement and, for each fast one whose
    successor starts where it ends, the cosine between their chords.
    """
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import argrelextrema

    smooth = gaussian_filter1d(rel, 1.0, axis=0)
    speed = np.linalg.norm(np.gradient(smooth, 1.0 / SUBMOVE_RATE_HZ, axis=0), axis=-1)
    minima = argrelextrema(speed, np.less_equal, order=SUBMOVE_MIN_ORDER)[0]
    minima = minima[np.r_[True, np.diff(minima) > 1]] if minima.size else minima
    moves: list[tuple[float, float, float]] = []
    turns: list[float] = []
    previous: tuple[int, np.ndarray] | None = None
    for a, b in zip(minima[:-1], minima[1:], strict=True):
        peak = float(speed[a : b + 1].max())
        if peak < FAST_SUBMOVE_MPS:
            previous = None
            continue
        chord = smooth[b] - smooth[a]
        length = float(np.linalg.norm(chord))
        moves.append(((b - a) / SUBMOVE_RATE_HZ, peak, length))
        if previous is not None and previous[0] == a:
            before = previous[1]
            turns.append(float(chord @ before / max(length * float(np.linalg.norm(before)), 1e-9)))
        previous = (b, chord)
    return moves, turns


def fast_submovement_statistics(episodes: Sequence[Episode]) -> RealismStats:
    """How fast wrist motion relative to the waist goes and ends (module docstring).

    * ``fast_submoves_per_min``: fast sub-movements per minute of observed motion (both wrists).
    * ``fast_submove_duration_p50``, ``fast_submove_peak_p50``, ``fast_submove_chord_p50``: s, m/s, m.
    * ``fast_submove_reversal_share``: share of fast sub-movements followed at once by one that turns
      back (chords at more than 120 degrees); ``fast_submove_continue_share``: by one that goes on
      (less than 60 degrees).

    Args:
        episodes: episodes with ``LWristOut``, ``RWristOut`` and ``WaistLBack``; stretches with a
            missing one of them are skipped.

    Raises:
        ValueError: if no episode has a fast sub-movement.
    """
    moves: list[tuple[float, float, float]] = []
    turns: list[float] = []
    minutes = 0.0
    step = 1.0 / SUBMOVE_RATE_HZ
    for ep in episodes:
        names = ("LWristOut", "RWristOut", "WaistLBack")
        for person in ep.person_names:
            pos, missing = ep.joints(person, names)
            ok = ~missing.any(axis=1)
            t = np.arange(ep.num_frames) / ep.rate_hz
            edges = np.flatnonzero(np.diff(np.r_[0, ok.astype(np.int8), 0]))
            for start, stop in zip(edges[::2], edges[1::2], strict=True):
                if (stop - start) / ep.rate_hz < 1.0:
                    continue
                grid = np.arange(t[start], t[stop - 1], step)
                run = pos[start:stop].astype(np.float64)
                flat = run.reshape(len(run), -1)
                cols = [np.interp(grid, t[start:stop], flat[:, k]) for k in range(flat.shape[1])]
                track = np.stack(cols, axis=-1).reshape(len(grid), *run.shape[1:])
                minutes += len(grid) * step / 60.0
                for wrist in (0, 1):
                    m, c = _wrist_submovements(track[:, wrist] - track[:, 2])
                    moves += m
                    turns += c
    if not moves:
        raise ValueError("fast_submovement_statistics: no fast wrist sub-movement in any episode")
    arr = np.asarray(moves)
    cos = np.asarray(turns) if turns else np.full(1, np.nan)
    values = {
        "fast_submoves_per_min": len(moves) / max(minutes, 1e-9),
        "fast_submove_duration_p50": float(np.median(arr[:, 0])),
        "fast_submove_peak_p50": float(np.median(arr[:, 1])),
        "fast_submove_chord_p50": float(np.median(arr[:, 2])),
        "fast_submove_reversal_share": float(np.mean(cos < -0.5)),
        "fast_submove_continue_share": float(np.mean(cos > 0.5)),
    }
    units = dict.fromkeys(values, "")
    units.update(fast_submove_duration_p50="s", fast_submove_peak_p50="m/s", fast_submove_chord_p50="m")
    return RealismStats(values=values, units=units)
