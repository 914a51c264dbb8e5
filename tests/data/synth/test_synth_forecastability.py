"""Forecastability statistics on small synthetic motions with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manicast.data.episode import Episode, PersonTrack
from manicast.data.synth.forecastability import (
    forecastability_statistics,
    lead_times,
    onset_auc,
    persistence_ratio,
    persistence_statistics,
    rank_auc,
)
from manicast.forecast.baselines import ConstantVelocity, CurrentPose
from manicast.skeleton import REQUIRED_JOINTS

RATE = 120.0
_BASE = np.array(
    [[0.0, 0, 1.45], [0, 0.2, 1.4], [0, -0.2, 1.4], [0, 0.25, 1.1], [0, -0.25, 1.1], [0.25, 0.25, 1.0],
     [0.25, -0.25, 1.0], [-0.1, 0.05, 1.0]]
)  # fmt: skip
_J = {n: i for i, n in enumerate(REQUIRED_JOINTS)}


def _min_jerk(t: np.ndarray, start: float, duration: float) -> np.ndarray:
    """Minimum-jerk progress 0 -> 1 between ``start`` and ``start + duration`` seconds."""
    s = np.clip((t - start) / duration, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _episode(pos: np.ndarray, task: str | None = None) -> Episode:
    return Episode(
        persons={"p": PersonTrack.from_positions(pos)}, joint_names=REQUIRED_JOINTS, rate_hz=RATE, task=task
    )


def _reaches(seconds: float, onsets: list[float], trunk_lead: float, shoulder_lead: float) -> np.ndarray:
    """Right-wrist reaches of 0.4 m in 0.8 s, each led by a 5 cm trunk and a 4 cm shoulder move."""
    t = np.arange(int(seconds * RATE)) / RATE
    pos = np.repeat(_BASE[None], t.size, axis=0)
    for k, t0 in enumerate(onsets):
        sign = 1.0 if k % 2 == 0 else -1.0  # out and back
        pos[:, _J["RWristOut"], 0] += sign * 0.4 * _min_jerk(t, t0, 0.8)
        pos[:, _J["BackTop"], 0] += sign * 0.05 * _min_jerk(t, t0 - trunk_lead, 0.8)
        pos[:, _J["RShoulderBack"], 0] += sign * 0.04 * _min_jerk(t, t0 - shoulder_lead, 0.8)
    return pos


def test_rank_auc_known_values():
    assert rank_auc(np.array([0.1, 0.2, 0.8, 0.9]), np.array([0, 0, 1, 1])) == 1.0
    assert rank_auc(np.array([0.9, 0.8, 0.2, 0.1]), np.array([0, 0, 1, 1])) == 0.0
    assert rank_auc(np.ones(6), np.array([0, 1, 0, 1, 0, 1])) == 0.5  # ties count one half
    # one of the 4 positive-negative pairs is ordered the wrong way
    assert rank_auc(np.array([0.1, 0.5, 0.4, 0.9]), np.array([0, 0, 1, 1])) == pytest.approx(0.75)
    assert math.isnan(rank_auc(np.arange(3.0), np.zeros(3, bool)))
    with pytest.raises(ValueError, match="differ in shape"):
        rank_auc(np.arange(3.0), np.zeros(4, bool))


def test_lead_times_recover_a_known_lead():
    pos = _reaches(12.0, [2.0, 5.0, 8.0], trunk_lead=0.2, shoulder_lead=0.1)
    leads = lead_times([_episode(pos)])
    assert leads["movements"] == [3.0]
    assert leads["trunk"] == pytest.approx([0.2] * 3, abs=1.5 / RATE)
    assert leads["shoulder"] == pytest.approx([0.1] * 3, abs=1.5 / RATE)
    lagging = lead_times([_episode(_reaches(12.0, [2.0, 5.0, 8.0], trunk_lead=-0.15, shoulder_lead=0.0))])
    assert lagging["trunk"] == pytest.approx([-0.15] * 3, abs=1.5 / RATE)
    assert lagging["shoulder"] == pytest.approx([0.0] * 3, abs=1.5 / RATE)


def test_still_body_has_no_moves_and_no_lead():
    pos = np.repeat(_BASE[None], int(4 * RATE), axis=0)
    auc = onset_auc([_episode(pos)])
    assert auc["still_history_share"] == 1.0
    assert auc["move_coming_share"] == 0.0
    assert math.isnan(auc["onset_auc_all"])
    assert lead_times([_episode(pos)])["movements"] == [0.0]


def test_the_onset_auc_grows_with_the_trunk_lead():
    onsets = [2.0 + 3.0 * k for k in range(8)]
    auc = {
        lead: onset_auc([_episode(_reaches(27.0, onsets, trunk_lead=lead, shoulder_lead=lead))])
        for lead in (0.0, 0.35, 0.6)
    }
    # no lead: the trunk moves with the wrist, so a still history tells nothing of what is coming
    assert 0.4 < auc[0.0]["onset_auc_trunk_still"] < 0.6
    # a lead of L s cues the windows in the last L s before onset, of the 1 s that are positive
    assert 0.75 < auc[0.35]["onset_auc_trunk_still"] < auc[0.6]["onset_auc_trunk_still"]
    assert auc[0.6]["onset_auc_trunk_still"] > 0.9
    assert auc[0.6]["onset_auc_trunk"] > auc[0.0]["onset_auc_trunk"] + 0.3
    assert auc[0.0]["still_history_share"] == pytest.approx(auc[0.6]["still_history_share"])
    assert 0.0 < auc[0.0]["still_history_share"] < 1.0


def test_cur_and_cvm_errors_of_a_constant_velocity_motion():
    t = np.arange(int(4 * RATE)) / RATE
    pos = np.repeat(_BASE[None], t.size, axis=0)
    pos[:, :, 1] += 0.3 * t[:, None]  # the whole body walks at 0.3 m/s
    baselines = {"cur": CurrentPose(25), "cvm": ConstantVelocity(25)}
    stats = forecastability_statistics([_episode(pos, task="walk")], baselines=baselines)
    assert set(stats) == {"all", "walk"}
    s = stats["walk"]
    # the release's resampling spaces 25 Hz frames by (n - 1) / (count - 1) source frames (4.84 here,
    # not 4.8) and rounds them to source frames, so CVM is nearly, not exactly, right
    step_s = (t.size - 1) / (round(t.size * 25 / RATE) - 1) / RATE
    assert s["cvm_ade_all_mm"] < 5.0
    assert s["cur_fde_all_mm"] == pytest.approx(300.0 * 25 * step_s, abs=1.5)  # 0.3 m/s for ~1 s
    assert s["cur_fde_wrists_mm"] == pytest.approx(300.0 * 25 * step_s, abs=1.5)
    assert s["cur_ade_all_mm"] == pytest.approx(300.0 * step_s * np.arange(1, 26).mean(), abs=1.5)
    assert s["move_coming_share"] == 1.0 and s["still_history_share"] == 0.0
    with pytest.raises(ValueError, match="no window"):
        forecastability_statistics([_episode(pos[:60])])


# --- persistence of motion -------------------------------------------------------------------------------

_P_RATE = 25.0  # the model rate: windows take every frame, no resampling jitter


def _still_body(seconds: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(seconds * _P_RATE)) / _P_RATE
    return t, np.repeat(_BASE[None], t.size, axis=0)


def _p_episode(pos: np.ndarray) -> Episode:
    return Episode(
        persons={"p": PersonTrack.from_positions(pos)}, joint_names=REQUIRED_JOINTS, rate_hz=_P_RATE
    )


def test_persistence_ratio_of_constant_velocity_is_one():
    t = np.arange(35)[:, None, None] * 0.04
    x = np.zeros((35, 2, 3)) + t * np.array([0.5, -0.2, 0.1])  # (T, J, 3) metres
    ratios, speed = persistence_ratio(x[None, :10], x[None, 10:], (1, 3, 25))
    np.testing.assert_allclose(ratios, 1.0, rtol=1e-12)
    np.testing.assert_allclose(speed, np.linalg.norm([0.5, -0.2, 0.1]) * 0.04)
    with pytest.raises(ValueError, match="frames"):
        persistence_ratio(x[None, :10], x[None, 10:], (26,))
    with pytest.raises(ValueError, match="not"):
        persistence_ratio(x[None, :2], x[None, 10:], (1,))


def test_in_place_constant_velocity_and_locomotion():
    t, pos = _still_body(12.0)
    pos[:, _J["RWristOut"], 0] += 0.5 * t  # a wrist at 0.5 m/s, the waist still: in place
    s = persistence_statistics([_p_episode(pos)])
    for ms in (120, 280, 520, 1000):
        assert s[f"persistence_in_place_{ms}ms"] == pytest.approx(1.0, abs=2e-3)  # float32 positions
        assert s[f"persistence_in_place_body_{ms}ms"] == pytest.approx(1.0, abs=2e-3)  # float32 positions
    assert math.isnan(s["persistence_locomotion_1000ms"]) and s["persistence_locomotion_samples"] == 0
    assert s["in_place_wrist_speed_p99"] == pytest.approx(0.5, rel=1e-3)
    t, walk = _still_body(12.0)
    walk[:, :, 0] += 1.2 * t[:, None]  # the whole body at 1.2 m/s: locomotion, every joint persistent
    s = persistence_statistics([_p_episode(walk)])
    assert s["persistence_locomotion_1000ms"] == pytest.approx(1.0, abs=2e-3)  # float32 positions
    assert s["persistence_in_place_samples"] == 0 and s["in_place_strokes"] == 0


@pytest.mark.parametrize("freq_hz", [0.7, 1.3])
def test_persistence_of_a_sinusoid_is_analytic(freq_hz):
    """A wrist oscillating at ``freq_hz``: persistence, stroke duration and reversals have closed forms."""
    t, pos = _still_body(60.0)
    pos[:, _J["RWristOut"], 1] += 0.12 * np.sin(2 * math.pi * freq_hz * t)
    s = persistence_statistics([_p_episode(pos)])
    w, dt = 2 * math.pi * freq_hz, 0.04

    def sinc(x: float) -> float:
        return math.sin(x) / x

    for k in (3, 7, 13, 25):
        expected = sinc(w * k * dt / 2) * math.cos(w * (k * dt / 2 + dt)) / sinc(w * dt)
        assert s[f"persistence_in_place_{round(40 * k)}ms"] == pytest.approx(expected, abs=0.02), k
    assert s["in_place_stroke_s_p50"] == pytest.approx(0.5 / freq_hz, abs=1.01 / _P_RATE)  # half a period
    assert s["in_place_reversal_share"] == 1.0
    assert 0.1 < s["in_place_wrist_moving_share"] < 0.5  # one wrist of two moves, part of each period


def test_persistence_needs_a_window():
    _, pos = _still_body(1.0)
    with pytest.raises(ValueError, match="no window"):
        persistence_statistics([_p_episode(pos)])
