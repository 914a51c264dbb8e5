"""Minimum-jerk sub-movements, Fitts timing, superposition, noise and mocap artefacts."""

from __future__ import annotations

import numpy as np
import pytest

from manicast.data.synth.anthropometry import Body, MotorStyle, Person
from manicast.data.synth.mocap import MocapNoise, apply_mocap_artifacts
from manicast.data.synth.motion import (
    SuperposedPath,
    bump_profile,
    fitts_duration,
    minimum_jerk,
    skewed_time,
    smooth_noise,
)

RATE = 120.0


def _speed(path: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(path, axis=0), axis=-1) * RATE


def test_minimum_jerk_is_bell_shaped_and_rests_at_both_ends():
    tau = np.linspace(0.0, 1.0, 1001)
    s = minimum_jerk(tau)
    v = np.gradient(s, tau)
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0)
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3
    assert tau[np.argmax(v)] == pytest.approx(0.5, abs=0.01)
    assert v.max() == pytest.approx(1.875, rel=1e-3)  # the textbook peak of 15/8 D/T
    # Single-peaked: speed rises then falls.
    peak = int(np.argmax(v))
    assert np.all(np.diff(v[: peak + 1]) >= -1e-9) and np.all(np.diff(v[peak:]) <= 1e-9)


def test_skew_moves_the_speed_peak_earlier_and_keeps_rest_at_the_end():
    tau = np.linspace(0.0, 1.0, 2001)
    v = np.gradient(minimum_jerk(skewed_time(tau, 1.3)), tau)
    assert tau[np.argmax(v)] < 0.48
    assert abs(v[-1]) < 1e-3 and abs(v[0]) < 1e-3
    b = bump_profile(tau)
    assert b.max() == pytest.approx(1.0) and b[0] == 0.0 and b[-1] == 0.0


def test_fitts_time_grows_with_distance_and_precision():
    style = MotorStyle.sample(np.random.default_rng(0))
    times = [fitts_duration(d, 0.05, style) for d in (0.1, 0.2, 0.4, 0.8)]
    assert all(a < b for a, b in zip(times, times[1:], strict=False))
    assert fitts_duration(0.4, 0.01, style) > fitts_duration(0.4, 0.1, style)
    with pytest.raises(ValueError, match="tolerance"):
        fitts_duration(0.4, 0.0, style)


def test_superposed_reach_ends_on_target_and_peak_speed_is_human():
    path = SuperposedPath([0.0, 0.0, 1.0])
    end = path.move_to([0.4, 0.1, 1.1], 0.5, 0.7, bump=[0.0, 0.0, 0.03], skew=1.2)
    out = path.render(int(2.0 * RATE), RATE)
    assert end == pytest.approx(1.2)
    np.testing.assert_allclose(out[-1], [0.4, 0.1, 1.1], atol=1e-9)
    np.testing.assert_allclose(out[: int(0.5 * RATE)], np.tile([0.0, 0.0, 1.0], (int(0.5 * RATE), 1)))
    peak = _speed(out).max()
    assert 0.5 < peak < 2.5  # the human range of reaching speeds
    # The arc lifts the path above the straight line mid-movement.
    mid = out[int(0.85 * RATE)]
    straight_z = 1.0 + 0.1 * minimum_jerk(skewed_time(np.array([0.5]), 1.2))[0]
    assert mid[2] > straight_z


def test_overlapping_moves_blend_smoothly_and_an_aborted_reach_returns_home():
    path = SuperposedPath([0.0, 0.0, 0.0])
    path.move_to([0.3, 0.0, 0.0], 0.0, 0.6)
    path.move_to([0.0, 0.0, 0.0], 0.3, 0.6)  # turn back before arriving
    out = path.render(int(1.5 * RATE), RATE)
    np.testing.assert_allclose(out[-1], 0.0, atol=1e-12)
    assert 0.05 < out[:, 0].max() < 0.3  # went part of the way only
    accel = np.diff(out[:, 0], n=2) * RATE**2
    assert np.abs(np.diff(accel)).max() * RATE < 1e4  # no step in acceleration: jerk stays bounded


def test_render_rejects_a_zero_duration_move():
    with pytest.raises(ValueError, match="duration"):
        SuperposedPath([0.0]).move_to([1.0], 0.0, 0.0)


def test_smooth_noise_is_deterministic_with_the_asked_spread():
    a = smooth_noise(np.random.default_rng(3), 60000, RATE, 2, 0.01, 0.5)
    b = smooth_noise(np.random.default_rng(3), 60000, RATE, 2, 0.01, 0.5)
    np.testing.assert_array_equal(a, b)
    assert a.std() == pytest.approx(0.01, rel=0.15)
    assert np.abs(np.diff(a, axis=0)).max() < 0.01 * 0.5  # smooth: small steps between frames


def test_mocap_artifacts_add_millimetre_noise_and_zeroed_dropouts():
    rng = np.random.default_rng(0)
    clean = np.ones((6000, 25, 3))
    noise = MocapNoise(dropouts_per_min=2.0)
    positions, missing = apply_mocap_artifacts(clean, rng, RATE, noise)
    err = np.linalg.norm(positions[~missing] - 1.0, axis=-1)
    assert 0.001 < np.sqrt(np.mean(err**2)) < 0.002  # 1-2 mm of marker noise
    assert missing.any() and (positions[missing] == 0.0).all()
    with pytest.raises(ValueError, match="jitter_m"):
        MocapNoise(jitter_m=-1.0)


def test_bodies_follow_anthropometric_ratios():
    body = Body.from_height(1.75)
    assert body.upper_arm == pytest.approx(0.186 * 1.75)
    assert body.forearm == pytest.approx(0.146 * 1.75)
    assert body.shoulder_height == pytest.approx(0.81 * 1.75, rel=0.02)
    people = [Person.sample(f"p{i}", np.random.default_rng(i)) for i in range(50)]
    heights = [p.body.height for p in people]
    assert 1.55 <= min(heights) and max(heights) <= 1.95
    ratios = [p.body.upper_arm / p.body.height for p in people]
    assert 0.17 < min(ratios) and max(ratios) < 0.2
    with pytest.raises(ValueError, match="upper_arm"):
        Body(**{**body.__dict__, "upper_arm": -0.3})
