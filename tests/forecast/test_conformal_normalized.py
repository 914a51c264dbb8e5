"""Normalised (locally weighted) split conformal: guarantee, history-only scale, files, ACI, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from _forecast_data import one_torch_thread, reaching_episode  # noqa: F401 (autouse fixture)
from manicast.cli import main
from manicast.data.comad import write_comad_directory
from manicast.data.synth.generate import generate_episode, participants
from manicast.data.windows import WindowConfig, WindowSet
from manicast.forecast.baselines import ConstantVelocity
from manicast.forecast.conformal import (
    Calibration,
    adaptive_coverage,
    calibrate,
    coverage_of,
    history_features,
    sigma_of,
)
from manicast.robot.human_model import HumanBodyConfig
from manicast.sim.forecasts import RiskBound, forecast_track
from manicast.sim.playback import Playback

HAND = HumanBodyConfig().hand_length
STEP_S = (np.arange(25) + 1) / 25.0


def iid_windows(n: int, seed: int, noise: float = 1.0, one_track: bool = False) -> WindowSet:
    """``n`` independent windows: straight-line histories (speed 0 to 1.5 m/s per window), a future
    of the constant-velocity forecast plus noise of scale ``0.005 + 0.3 * speed * t`` metres."""
    rng = np.random.default_rng(seed)
    config = WindowConfig()
    speed = rng.uniform(0.0, 1.5, n) * (rng.random(n) < 0.6)  # 40 % of the windows still
    direction = rng.standard_normal((n, 1, 3))
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    pose = rng.normal(0.0, 0.3, (n, 7, 3))
    t_hist = (np.arange(config.history) - config.history + 1) / 25.0
    history = pose[:, None] + (speed[:, None, None, None] * t_hist[None, :, None, None]) * direction[:, None]
    forecast = ConstantVelocity().forecast(history.astype(np.float32)).astype(np.float64)
    sd = (0.005 + 0.3 * speed[:, None] * STEP_S[None]) * noise  # (n, T_fut)
    future = forecast + rng.standard_normal(forecast.shape) * sd[:, :, None, None]
    return WindowSet(
        history=history.astype(np.float32),
        future=future.astype(np.float32),
        origin=np.zeros((n, 3), np.float32),
        rotation=np.repeat(np.eye(3, dtype=np.float32)[None], n, axis=0),
        is_transition=np.zeros(n, bool),
        time_s=np.arange(n) / 25.0 if one_track else np.zeros(n),
        episode=np.zeros(n, int) if one_track else np.arange(n),
        person=np.full(n, "p"),
        task=np.full(n, "synthetic"),
        episode_names=["track"] if one_track else [f"w{i}" for i in range(n)],
        config=config,
    )


@pytest.fixture(scope="module")
def iid():
    """A normalised and an absolute calibration on 4,000 i.i.d. windows, and 20,000 test windows."""
    cal_windows = iid_windows(4000, 0)
    test = iid_windows(20000, 1)
    normalized = calibrate(ConstantVelocity(), cal_windows, (0.1, 0.2), score="normalized")
    absolute = calibrate(ConstantVelocity(), cal_windows, (0.1, 0.2))
    scores = normalized.scores(ConstantVelocity().forecast(test.history), test.future)
    return normalized, absolute, test, scores


def test_normalized_coverage_on_exchangeable_windows_is_nominal(iid):
    normalized, _, test, scores = iid
    assert normalized.score == "normalized" and normalized.groups["all"].quantile_windows == 2000
    for alpha in (0.1, 0.2):
        radii = normalized.radii(alpha, history=test.history)
        assert radii.shape == (20000, 25, 7)
        cov = coverage_of(scores, radii)
        # calibration-conditional coverage ~ Beta: SD sqrt(a(1-a)/2000) <= 0.009; 0.035 is ~4 SD
        assert all(abs(c - (1 - alpha)) < 0.035 for c in cov["per_step"]), (alpha, cov["per_step"])
        whole = coverage_of(scores, normalized.radii(alpha, "whole_horizon", history=test.history))
        assert abs(whole["whole_horizon"] - (1 - alpha)) < 0.035


def test_normalized_radii_follow_the_history_where_absolute_ones_do_not(iid):
    normalized, absolute, test, scores = iid
    speed = history_features(test.history, None)[:, 0, 1]
    still, fast = speed < 1e-6, speed > 1.0
    r_norm = normalized.radii(0.1, history=test.history)
    r_abs = absolute.radii(0.1)
    assert r_norm[still, -1].mean() < 0.3 * r_abs[-1].mean()  # small while still
    cov_fast_norm = coverage_of(scores[fast], r_norm[fast])["mean"]
    cov_fast_abs = coverage_of(scores[fast], r_abs)["mean"]
    assert cov_fast_abs < 0.8 and abs(cov_fast_norm - 0.9) < 0.05  # absolute radii miss fast motion


def test_the_scale_reads_the_history_only(iid):
    normalized, _, test, _ = iid
    changed = test.subset(np.arange(100))
    changed.future[:] += 1.0  # another future: same radii
    assert np.array_equal(
        normalized.radii(0.1, history=changed.history), normalized.radii(0.1, history=test.history[:100])
    )
    moved = changed.history.copy()
    moved[:, -1] += 0.05  # another history: other radii
    assert not np.allclose(
        normalized.radii(0.1, history=moved), normalized.radii(0.1, history=changed.history)
    )


def test_normalized_calibration_round_trips_and_needs_a_history(iid, tmp_path):
    normalized, absolute, test, _ = iid
    normalized.save(tmp_path / "n")
    absolute.save(tmp_path / "a")
    meta = json.loads((tmp_path / "n" / "calibration.json").read_text())
    assert meta["score"] == "normalized" and len(meta["sigma_features"]) == 3
    assert "score" not in json.loads((tmp_path / "a" / "calibration.json").read_text())  # files as before
    back = Calibration.load(tmp_path / "n")
    assert back.score == "normalized" and Calibration.load(tmp_path / "a").score == "absolute"
    h = test.history[:50]
    assert np.allclose(back.radii(0.2, history=h), normalized.radii(0.2, history=h))
    assert np.allclose(
        back.radii(0.1, "whole_horizon", history=h[0]), normalized.radii(0.1, "whole_horizon", history=h)[0]
    )
    with pytest.raises(ValueError, match="normalized scores: radii need the observed history"):
        back.radii(0.1)
    with pytest.raises(ValueError, match="score must be one of"):
        calibrate(ConstantVelocity(), test.subset(np.arange(100)), (0.2,), score="relative")


def test_sigma_is_fitted_non_negative_and_floored(iid):
    normalized, _, test, _ = iid
    coef = normalized.groups["all"].sigma_coef
    assert coef.shape == (25, 7, 3) and (coef >= 0).all()
    sigma = sigma_of(coef, history_features(test.history[:10], None))
    assert sigma.shape == (10, 25, 7) and (sigma >= 1e-3).all()
    assert np.allclose(normalized.sigma(test.history[:10]), sigma)


def test_aci_on_the_normalized_score_restores_coverage_under_shift(iid):
    normalized, _, _, _ = iid
    stream = iid_windows(6000, 2, noise=1.5, one_track=True)  # errors 1.5x those calibrated
    scores = normalized.scores(ConstantVelocity().forecast(stream.history), stream.future)
    out = adaptive_coverage(scores, stream, normalized, 0.1, gamma=0.02)
    assert out["split_mean"] < 0.85  # split conformal misses under the shift
    assert abs(out["mean"] - 0.9) < 0.02, out["mean"]


@pytest.fixture(scope="module")
def episode():
    return generate_episode("handover", 2, participants(0), 0, quick=True).episode


def test_risk_bound_applies_sigma_of_the_live_history_only(episode):
    from manicast.data.windows import make_window_set

    windows = make_window_set([episode], WindowConfig(stride=2))
    cal = calibrate(ConstantVelocity(), windows, (0.1, 0.2), hand_length=HAND, score="normalized")
    person = next(iter(episode.persons))
    playback = Playback(episode, person)
    track = forecast_track(playback, ConstantVelocity())
    split = RiskBound(cal, 0.1, playback, track)
    frames = np.arange(40, playback.num_frames - 200, 37)
    radii = np.stack([split.radii(int(k)) for k in frames])
    expected = cal.radii(0.1, history=playback.histories(frames))
    assert radii.shape == (len(frames), 25, 9) and np.allclose(radii, expected)
    assert radii[:, -1].mean(-1).std() > 0.01  # the radii follow the partner
    k = int(frames[len(frames) // 2])
    changed = Playback(episode, person)
    changed.joints = changed.joints.copy()
    changed.joints[k + 1 :] += 0.3  # the partner's future differs, the past does not
    other = RiskBound(cal, 0.1, changed, track)
    assert np.array_equal(other.radii(k), split.radii(k))
    assert not np.allclose(other.radii(k + 30), split.radii(k + 30))  # once the change is history
    adaptive = RiskBound(cal, 0.1, playback, track, adaptive=True, gamma=0.05)
    first = adaptive.radii(k)
    assert np.allclose(first, adaptive.aci.threshold() * cal.sigma(playback.histories([k]))[0])
    assert adaptive.summary()["score"] == "normalized"


def test_calibrate_cli_normalized_and_eval_forecast_coverage(tmp_path, capsys):
    root = tmp_path / "data"
    episodes = [
        reaching_episode(i, "handover", seconds=10.0, split=split, name=f"handover_{i}")
        for i, split in enumerate(["val", "val", "val", "val", "test", "test"])
    ]
    write_comad_directory(episodes, root)
    cal_dir = tmp_path / "cal"
    argv = ["calibrate", "--data", str(root), "--forecaster", "cvm", "--alpha", "0.1,0.2"]
    assert main(argv + ["--score", "normalized", "--out", str(cal_dir)]) == 0
    assert "normalized scores" in capsys.readouterr().out
    meta = json.loads((cal_dir / "calibration.json").read_text())
    assert meta["score"] == "normalized"
    assert json.loads((cal_dir / "config.json").read_text())["score"] == "normalized"
    out = tmp_path / "eval"
    code = main(
        ["eval", "forecast", "--data", str(root), "--baselines", "cvm", "--out", str(out)]
        + ["--calibration", str(cal_dir), "--coverage", "0.1,0.2", "--json"]
    )
    assert code == 0
    entry = json.loads((out / "results.json").read_text())["coverage"]["cvm"]["0.1"]
    assert entry["score"] == "normalized" and len(entry["per_step"]) == 25
    assert 0.0 < entry["mean"] <= 1.0 and "hand_tips" in entry
