"""Realism statistics of a motion dataset, to set generated data side by side with real recordings.

All statistics use the joints every reader provides (the 7 forecast joints and ``WaistLBack``), so they
apply to CoMaD, CMU, AMASS, BVH and OptiTrack data alike:

* **wrist speed and acceleration** percentiles, in the world frame and in the **body frame**
  (relative to the waist, turned with the shoulder line's heading). Whole-body motion such as CMU's
  climbing and walking moves the wrists in the world without moving them in the body, so the body
  frame is the fair comparison for upper-body work. Derivatives are Savitzky-Golay estimates over
  :data:`DERIVATIVE_WINDOW_S` (cubic fit), as usual for mocap, so 1-2 mm marker noise does not dominate them.
* **peak speed per reach**: wrist movements are cut where the body-frame speed rises above
  :data:`MOVE_ON_SPEED` and falls below it again; a movement counts as a reach when its peak exceeds
  :data:`MIN_PEAK_SPEED`, it lasts :data:`MIN_REACH_S` and travels :data:`MIN_REACH_PATH`.
* **path curvature** of those reaches: path length over straight-line distance, and the largest
  deviation from the straight line over its length.
* **bone lengths**: per person mean and within-episode standard deviation of upper arm
  (ShoulderBack-ElbowOut), forearm (ElbowOut-WristOut) and shoulder width (between the ShoulderBack
  markers); real markers sit on skin, so marker-to-marker "bones" vary by a few millimetres.
* **near-stationary frames**: the share of wrist frames slower than :data:`STATIONARY_SPEED` (body frame).

Frames where any needed joint is missing are left out (each observed run is differentiated on its own).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

from manicast.data.episode import Episode, PersonTrack
from manicast.data.windows import WindowConfig, heading_rotation, make_window_set
from manicast.skeleton import REQUIRED_JOINTS, WRIST_INDICES

#: Window of the Savitzky-Golay derivative, seconds.
DERIVATIVE_WINDOW_S: float = 0.1
#: Speed above which a wrist counts as moving, m/s.
MOVE_ON_SPEED: float = 0.1
#: Peak speed a movement needs to count as a reach, m/s.
MIN_PEAK_SPEED: float = 0.3
#: Shortest reach, seconds.
MIN_REACH_S: float = 0.2
#: Shortest reach path, metres.
MIN_REACH_PATH: float = 0.08
#: Speed below which a wrist counts as near-stationary, m/s.
STATIONARY_SPEED: float = 0.05
#: Percentiles reported for speeds and accelerations.
PERCENTILES: tuple[int, ...] = (5, 25, 50, 75, 95, 99)

_WRISTS = ("LWristOut", "RWristOut")
_BONES = {
    "upper_arm": (("LShoulderBack", "LElbowOut"), ("RShoulderBack", "RElbowOut")),
    "forearm": (("LElbowOut", "LWristOut"), ("RElbowOut", "RWristOut")),
    "shoulder_width": (("LShoulderBack", "RShoulderBack"),),
}


@dataclass(frozen=True)
class RealismStats:
    """Named statistics of one dataset (ordered), with their units.

    Attributes:
        values: statistic name -> value.
        units: statistic name -> unit text.
    """

    values: dict[str, float]
    units: dict[str, str]

    def __getitem__(self, key: str) -> float:
        return self.values[key]


def _observed_runs(mask: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """``[start, end)`` runs of True in ``mask`` that are at least ``min_len`` long."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a >= min_len]


def _window_frames(rate_hz: float) -> int:
    n = max(5, int(round(DERIVATIVE_WINDOW_S * rate_hz)))
    return n if n % 2 == 1 else n + 1


@dataclass
class _Track:
    """One observed run of one person: world and body-frame wrist positions ``(T, 2, 3)``."""

    rate_hz: float
    world: np.ndarray
    body: np.ndarray
    bones: dict[str, np.ndarray]


def _tracks(episodes: Iterable[Episode]) -> list[_Track]:
    out = []
    for ep in episodes:
        win = _window_frames(ep.rate_hz)
        for person in ep.person_names:
            pos, missing = ep.joints(person, REQUIRED_JOINTS)
            pos = pos.astype(np.float64)
            names = {n: i for i, n in enumerate(REQUIRED_JOINTS)}
            observed = ~missing.any(axis=1)
            for a, b in _observed_runs(np.asarray(observed), 2 * win + 1):
                p = pos[a:b]
                wrists = p[:, [names[w] for w in _WRISTS]]
                waist = p[:, names["WaistLBack"]]
                rot = heading_rotation(p[:, names["LShoulderBack"]], p[:, names["RShoulderBack"]]).astype(
                    np.float64
                )
                body = np.einsum("tjk,tkl->tjl", wrists - waist[:, None, :], rot)
                bones = {}
                for bone, pairs in _BONES.items():
                    bones[bone] = np.stack(
                        [np.linalg.norm(p[:, names[i]] - p[:, names[j]], axis=-1) for i, j in pairs], axis=1
                    )
                out.append(_Track(ep.rate_hz, wrists, body, bones))
    return out


def _derivatives(x: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Speed ``(T, W)`` and acceleration magnitude ``(T, W)`` of positions ``(T, W, 3)``."""
    win = _window_frames(rate_hz)
    dt = 1.0 / rate_hz
    v = savgol_filter(x, win, 3, deriv=1, delta=dt, axis=0)
    acc = savgol_filter(
        x, 2 * win - 1, 3, deriv=2, delta=dt, axis=0
    )  # a second derivative needs more support
    return np.linalg.norm(v, axis=-1), np.linalg.norm(acc, axis=-1)


def _reaches(
    body: np.ndarray, speed: np.ndarray, rate_hz: float
) -> tuple[list[float], list[float], list[float]]:
    """Peak speed, path/chord ratio and max deviation/chord of each reach of one wrist track."""
    peaks, ratios, deviations = [], [], []
    for a, b in _observed_runs(speed > MOVE_ON_SPEED, max(2, int(MIN_REACH_S * rate_hz))):
        s = speed[a:b]
        if s.max() < MIN_PEAK_SPEED:
            continue
        seg = body[a:b]
        path = float(np.linalg.norm(np.diff(seg, axis=0), axis=-1).sum())
        chord_vec = seg[-1] - seg[0]
        chord = float(np.linalg.norm(chord_vec))
        if path < MIN_REACH_PATH or chord < 0.5 * MIN_REACH_PATH:
            continue
        u = chord_vec / chord
        rel = seg - seg[0]
        perp = rel - np.outer(rel @ u, u)
        peaks.append(float(s.max()))
        ratios.append(path / chord)
        deviations.append(float(np.linalg.norm(perp, axis=-1).max()) / chord)
    return peaks, ratios, deviations


def realism_statistics(episodes: Sequence[Episode]) -> RealismStats:
    """The statistics of the module docstring for a list of episodes.

    Args:
        episodes: any episodes with the joints of :data:`~manicast.skeleton.REQUIRED_JOINTS`.

    Returns:
        :class:`RealismStats` (speeds m/s, accelerations m/s^2, lengths mm, fractions, counts).

    Raises:
        ValueError: if no person of any episode has a long enough observed stretch.
    """
    tracks = _tracks(episodes)
    if not tracks:
        raise ValueError("realism_statistics: no observed stretch long enough to differentiate")
    speeds_w, speeds_b, accs_b, accs_w = [], [], [], []
    peaks, ratios, deviations = [], [], []
    bone_means: dict[str, list[float]] = {k: [] for k in _BONES}
    bone_sds: dict[str, list[float]] = {k: [] for k in _BONES}
    seconds = 0.0
    for tr in tracks:
        vw, aw = _derivatives(tr.world, tr.rate_hz)
        vb, ab = _derivatives(tr.body, tr.rate_hz)
        speeds_w.append(vw.ravel())
        accs_w.append(aw.ravel())
        speeds_b.append(vb.ravel())
        accs_b.append(ab.ravel())
        seconds += tr.world.shape[0] / tr.rate_hz
        for w in range(tr.body.shape[1]):
            p, r, d = _reaches(tr.body[:, w], vb[:, w], tr.rate_hz)
            peaks += p
            ratios += r
            deviations += d
        for bone, lengths in tr.bones.items():
            bone_means[bone].append(float(lengths.mean()))
            bone_sds[bone].append(float(lengths.std(axis=0).mean()))
    vw, vb = np.concatenate(speeds_w), np.concatenate(speeds_b)
    aw, ab = np.concatenate(accs_w), np.concatenate(accs_b)
    values: dict[str, float] = {}
    units: dict[str, str] = {}

    def put(name: str, value: float, unit: str) -> None:
        values[name] = float(value)
        units[name] = unit

    put("episodes", len(episodes), "")
    put("person_hours", seconds / 3600.0, "h")
    for q in PERCENTILES:
        put(f"wrist_speed_world_p{q}", np.percentile(vw, q), "m/s")
    for q in PERCENTILES:
        put(f"wrist_speed_body_p{q}", np.percentile(vb, q), "m/s")
    for q in (50, 95):
        put(f"wrist_accel_world_p{q}", np.percentile(aw, q), "m/s^2")
    for q in (50, 95):
        put(f"wrist_accel_body_p{q}", np.percentile(ab, q), "m/s^2")
    put("stationary_fraction_body", float(np.mean(vb < STATIONARY_SPEED)), "")
    put("stationary_fraction_world", float(np.mean(vw < STATIONARY_SPEED)), "")
    put("reaches_per_min", len(peaks) / max(seconds / 60.0, 1e-9) / 2.0, "1/min/wrist")
    for q in (10, 50, 90):
        put(f"reach_peak_speed_p{q}", np.percentile(peaks, q) if peaks else math.nan, "m/s")
    put("reach_path_ratio_p50", np.percentile(ratios, 50) if ratios else math.nan, "")
    put("reach_path_ratio_p90", np.percentile(ratios, 90) if ratios else math.nan, "")
    put("reach_deviation_p50", np.percentile(deviations, 50) if deviations else math.nan, "")
    for bone in _BONES:
        put(f"{bone}_mean", 1000.0 * float(np.mean(bone_means[bone])), "mm")
        put(f"{bone}_sd_within", 1000.0 * float(np.mean(bone_sds[bone])), "mm")
    return RealismStats(values=values, units=units)


@dataclass(frozen=True)
class TransitionHardness:
    """How much harder the current-pose baseline (CUR) is inside transition windows than outside.

    Attributes:
        inside_mm: mean wrist error at the horizon (1 s) of CUR over transition windows, millimetres.
        outside_mm: the same over the other windows, millimetres.
        inside_windows: number of transition windows.
        outside_windows: number of other windows.
    """

    inside_mm: float
    outside_mm: float
    inside_windows: int
    outside_windows: int

    @property
    def ratio(self) -> float:
        """``inside_mm / outside_mm``."""
        return self.inside_mm / self.outside_mm if self.outside_mm > 0 else math.nan


def transition_hardness(
    episodes: Sequence[Episode], config: WindowConfig | None = None, reaching_only: bool = False
) -> TransitionHardness:
    """Wrist error at 1 s of the held last pose (CUR), inside vs. outside transition windows.

    Args:
        episodes: annotated episodes.
        config: windowing (default: the paper's 10 in / 25 out at 25 Hz, so the horizon is 1 s).
        reaching_only: only windows of each episode's reaching person (all persons otherwise).

    Raises:
        ValueError: if there are no windows inside or none outside transitions.
    """
    config = config or WindowConfig()
    parts = []
    for ep in episodes:
        persons = [ep.reaching_person] if (reaching_only and ep.reaching_person) else None
        parts.append(make_window_set([ep], config, persons=persons))
    inside, outside = [], []
    wrists = list(WRIST_INDICES)
    for ws in parts:
        if len(ws) == 0:
            continue
        err = np.linalg.norm(ws.future[:, -1, wrists] - ws.history[:, -1, wrists], axis=-1).mean(axis=-1)
        inside.append(err[ws.is_transition])
        outside.append(err[~ws.is_transition])
    a = np.concatenate(inside) if inside else np.zeros(0)
    b = np.concatenate(outside) if outside else np.zeros(0)
    if a.size == 0 or b.size == 0:
        raise ValueError(
            f"transition_hardness: need windows inside and outside transitions (got {a.size}, {b.size})"
        )
    return TransitionHardness(1000.0 * float(a.mean()), 1000.0 * float(b.mean()), int(a.size), int(b.size))


def transition_segments(episodes: Iterable[Episode]) -> list[Episode]:
    """Each annotated transition window of each episode as an episode of its own.

    Used to set short real clips (a single handover) against the matching parts of longer episodes.
    Episodes that are transition as a whole (table setting) are kept whole.
    """
    out = []
    for ep in episodes:
        for k, w in enumerate(ep.transitions):
            a = max(0, int(round(w.start_s * ep.rate_hz)))
            b = min(ep.num_frames, int(round(w.end_s * ep.rate_hz)))
            if b - a < 2:
                continue
            persons = {n: PersonTrack(t.positions[a:b], t.missing[a:b]) for n, t in ep.persons.items()}
            out.append(
                Episode(
                    persons=persons,
                    joint_names=ep.joint_names,
                    rate_hz=ep.rate_hz,
                    task=ep.task,
                    name=f"{ep.name}_window{k}",
                    source=ep.source,
                )
            )
    return out


def compare_table(
    a: RealismStats, b: RealismStats, names: tuple[str, str] = ("A", "B")
) -> list[dict[str, object]]:
    """Rows ``{statistic, unit, A, B, ratio}`` (ratio = A / B, NaN where B is 0 or missing)."""
    rows = []
    for key in a.values:
        va, vb = a.values[key], b.values.get(key, math.nan)
        ratio = va / vb if (vb and math.isfinite(vb) and math.isfinite(va)) else math.nan
        rows.append({"statistic": key, "unit": a.units[key], names[0]: va, names[1]: vb, "ratio": ratio})
    return rows


def format_table(rows: list[dict[str, object]], names: tuple[str, str] = ("A", "B")) -> str:
    """A fixed-width text table of :func:`compare_table` rows."""
    header = f"{'statistic':<28} {'unit':<12} {names[0]:>12} {names[1]:>12} {'A/B':>8}"
    lines = [header, "-" * len(header)]
    for r in rows:
        a, b = r[names[0]], r[names[1]]
        lines.append(f"{r['statistic']:<28} {r['unit']:<12} {a:>12.4g} {b:>12.4g} {r['ratio']:>8.3g}")
    return "\n".join(lines)
