import numpy as np
import pytest

from _forecast_data import reaching_episode
from manicast.data.windows import make_window_set
from manicast.forecast.baselines import (
    ConstantVelocity,
    CurrentPose,
    RecordedFuture,
    WorstCase,
    arm_length,
    worst_case_spheres,
)
from manicast.forecast.protocol import Forecaster
from manicast.forecast.registry import forecaster_names, make_forecaster, register_forecaster


def _linear_history(batch=2, velocity=(0.01, -0.02, 0.005)):
    """Every joint moves at a constant velocity (metres per 25 Hz frame)."""
    rng = np.random.default_rng(0)
    start = rng.normal(size=(batch, 1, 7, 3)).astype(np.float32)
    steps = np.arange(10, dtype=np.float32)[None, :, None, None]
    return start + steps * np.asarray(velocity, np.float32), np.asarray(velocity, np.float32)


def test_cur_holds_the_last_pose():
    hist, _ = _linear_history()
    out = CurrentPose().forecast(hist)
    assert out.shape == (2, 25, 7, 3)
    np.testing.assert_array_equal(out, np.repeat(hist[:, -1:], 25, axis=1))


def test_cvm_extrapolates_constant_velocity_exactly():
    hist, v = _linear_history()
    out = ConstantVelocity().forecast(hist)
    expected = hist[:, -1:] + np.arange(1, 26, dtype=np.float32)[None, :, None, None] * v
    np.testing.assert_allclose(out, expected, atol=1e-5)


def test_cvm_release_divisor_is_ten_percent_slower():
    hist, v = _linear_history()
    out = ConstantVelocity(intervals=10).forecast(hist)
    np.testing.assert_allclose(out[:, -1] - hist[:, -1], np.broadcast_to(25 * 0.9 * v, (2, 7, 3)), atol=1e-5)


def test_baselines_commute_with_rigid_motions():
    hist, _ = _linear_history()
    c, s = np.cos(0.7), np.sin(0.7)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float32)
    shift = np.array([1.0, -2.0, 0.3], np.float32)
    for f in (CurrentPose(), ConstantVelocity()):
        moved = f.forecast(hist @ rot.T + shift)
        np.testing.assert_allclose(moved, f.forecast(hist) @ rot.T + shift, atol=1e-5)


def test_baselines_reject_bad_input():
    with pytest.raises(ValueError, match=r"\(B, T_hist, J, 3\)"):
        CurrentPose().forecast(np.zeros((10, 7, 3)))
    bad = np.zeros((1, 10, 7, 3), np.float32)
    bad[0, 0, 0, 0] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        ConstantVelocity().forecast(bad)
    with pytest.raises(ValueError, match="horizon"):
        CurrentPose(horizon=0)


def test_every_baseline_satisfies_the_protocol():
    ws = make_window_set([reaching_episode(0)])
    for f in (CurrentPose(), ConstantVelocity(), RecordedFuture(ws), WorstCase()):
        assert isinstance(f, Forecaster)


def test_fut_returns_the_recorded_future_and_refuses_unknown_histories():
    ws = make_window_set([reaching_episode(0)])
    fut = RecordedFuture(ws)
    np.testing.assert_array_equal(fut.forecast_windows(ws), ws.future)
    idx = np.array([5, 0, 40])
    np.testing.assert_array_equal(fut.forecast(ws.history[idx]), ws.future[idx])
    with pytest.raises(ValueError, match="not one of"):
        fut.forecast(ws.history[:1] + 1.0)


def test_fut_refuses_a_history_shared_by_different_futures():
    ws = make_window_set([reaching_episode(0)])
    ws = ws.subset(np.array([0, 1]))
    ws.history[1] = ws.history[0]
    with pytest.raises(ValueError, match="different recorded futures"):
        RecordedFuture(ws).forecast(ws.history[:1])


def test_worst_spheres_sit_at_the_shoulders_with_arm_length_radius():
    hist = np.zeros((1, 10, 7, 3), np.float32)
    hist[:, :, 1] = [0, 0.2, 1.4]  # left shoulder
    hist[:, :, 2] = [0, -0.2, 1.4]
    hist[:, :, 3] = [0, 0.2, 1.1]  # left elbow: 0.3 m upper arm
    hist[:, :, 4] = [0, -0.2, 1.1]
    hist[:, :, 5] = [0.25, 0.2, 1.1]  # left wrist: 0.25 m forearm
    hist[:, :, 6] = [0.0, -0.2, 0.9]  # right forearm 0.2 m: the shorter arm
    centres, radius = worst_case_spheres(hist)
    np.testing.assert_allclose(centres, [[[0, 0.2, 1.4], [0, -0.2, 1.4]]], atol=1e-6)
    np.testing.assert_allclose(radius, [0.55], atol=1e-6)
    np.testing.assert_allclose(arm_length(hist), [0.55], atol=1e-6)
    worst = WorstCase()
    assert worst.pose_forecast is False
    np.testing.assert_array_equal(worst.forecast(hist), CurrentPose().forecast(hist))


def test_registry_builds_by_name_and_explains_unknown_names():
    assert {"cur", "cvm", "fut", "worst"} <= set(forecaster_names())
    assert make_forecaster("CVM").name == "cvm"
    with pytest.raises(ValueError, match="known"):
        make_forecaster("kalman")
    with pytest.raises(ValueError, match="windows"):
        make_forecaster("fut")
    with pytest.raises(ValueError, match="taken"):
        register_forecaster("cur", CurrentPose)
