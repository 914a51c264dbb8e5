"""Online conformal: quantile tracking, per-step feedback (no truth before it exists), bounds, check."""

from __future__ import annotations

import numpy as np
import pytest

from _forecast_data import one_torch_thread, reaching_episode  # noqa: F401 (autouse fixture)
from manicast.data.windows import WindowConfig, WindowSet, make_window_set
from manicast.forecast.baselines import ConstantVelocity
from manicast.forecast.conformal import (
    AdaptiveConformal,
    QuantileTracker,
    adaptive_coverage,
    arrival_schedule,
    calibrate,
    check_calibration,
    check_online,
    conformal_quantile,
    replay_online,
    stream_tracks,
)

RATE = 25.0


def stream(scores: np.ndarray, times: np.ndarray | None = None, tracks: int = 1) -> WindowSet:
    """Windows carrying only what a replay reads: ``tracks`` people one after another in one episode."""
    n = len(scores)
    times = np.arange(n) / RATE if times is None else times
    z = np.zeros((n, 10, 7, 3), np.float32)
    return WindowSet(
        history=z,
        future=np.zeros((n, 25, 7, 3), np.float32),
        origin=np.zeros((n, 3), np.float32),
        rotation=np.repeat(np.eye(3, dtype=np.float32)[None], n, axis=0),
        is_transition=np.zeros(n, bool),
        time_s=np.asarray(times, np.float64),
        episode=np.zeros(n, int),
        person=np.array([f"p{i * tracks // n}" for i in range(n)]),
        task=np.full(n, "synthetic"),
        episode_names=["e"],
        config=WindowConfig(),
    )


def test_arrival_schedule_uses_each_truth_once_and_never_early():
    times = np.r_[np.arange(40), np.arange(52, 80)] / RATE  # a 0.48 s gap in the track
    k, h, bounds = arrival_schedule(times, 25, RATE)
    seen = set()
    for p in range(len(times)):
        for kk, hh in zip(k[bounds[p] : bounds[p + 1]], h[bounds[p] : bounds[p + 1]], strict=True):
            due = times[kk] + (hh + 1) / RATE
            assert kk < p and times[p] >= due - 1e-9  # the truth exists when forecast p is issued
            assert p == 0 or times[p - 1] < due - 1e-9  # and is used by the first forecast after it
            seen.add((int(kk), int(hh)))
    due = times[:, None] + np.arange(1, 26)[None] / RATE
    assert seen == {(int(a), int(b)) for a, b in zip(*np.nonzero(due <= times[-1] + 1e-9), strict=True)}
    # regular stride 1: step h of forecast k is used from forecast k + h + 1 exactly
    k, h, bounds = arrival_schedule(np.arange(60) / RATE, 25, RATE)
    owner = np.repeat(np.arange(60), np.diff(bounds))
    assert np.array_equal(owner, k + h + 1)
    with pytest.raises(ValueError, match="strictly increasing"):
        arrival_schedule(np.zeros(3), 25, RATE)


@pytest.mark.parametrize("method", ["aci", "quantile"])
def test_per_step_feedback_uses_no_truth_before_it_exists(method):
    rng = np.random.default_rng(0)
    calib = rng.uniform(0.0, 1.0, (400, 25, 2))
    n, k, h = 80, 10, 6  # window 10 step 6 is inside in the base run
    base = np.full((n, 25, 2), 0.6)
    changed = base.copy()
    changed[k, h, 0] = 50.0  # one truth: a miss instead of a hit
    windows = stream(base)

    def run(scores, feedback):
        if method == "aci":
            online = AdaptiveConformal(calib, 0.1, gamma=0.2)
        else:
            online = QuantileTracker(calib, 0.1, step=0.5)
        return replay_online(scores, windows, online, feedback)

    for feedback, first_use in (("per_step", k + h + 1), ("horizon", k + 26)):
        a, b = run(base, feedback), run(changed, feedback)
        assert a[k, h, 0] and not b[k, h, 0]  # a hit made a miss
        b[k, h, 0] = a[k, h, 0]  # the changed truth itself
        assert np.array_equal(a[:first_use], b[:first_use]), feedback  # nothing issued before it knows
        assert not np.array_equal(a[first_use:], b[first_use:]), feedback  # and the first after it does
    a, b = run(base, "per_step"), run(changed, "per_step")
    b[k, h, 0] = a[k, h, 0]
    differs = np.argwhere(a != b)
    assert set(differs[:, 2]) == {0} and set(differs[:, 1]) == {h}  # elementwise: step h, point 0 only


def test_quantile_tracker_starts_at_split_and_holds_its_bound_under_shift():
    rng = np.random.default_rng(1)
    calib = np.abs(rng.standard_normal(2000))[:, None]
    tracker = QuantileTracker(calib, 0.1, step=0.05)
    assert tracker.radii()[0] == pytest.approx(conformal_quantile(calib[:, 0], 0.1))
    scale = np.where(np.arange(20000) < 10000, 1.0, 3.0)
    xs = np.abs(rng.standard_normal(20000)) * scale
    misses = []
    for x in xs:
        r = tracker.radii()
        misses.append(float(x > r[0]))
        tracker.issue(r)
        tracker.observe_delayed(np.array([x]), 25)
    assert tracker.counts[0] == 20000 - 25 and abs(tracker.miss_rate - 0.1) < 0.01
    bound = tracker.bound(25, xs.max())
    assert abs(tracker.miss_rate - 0.1) <= bound < 0.05
    late = np.mean(misses[15000:])
    assert abs(late - 0.1) < 0.02  # it has tracked the tripled scale


@pytest.mark.parametrize("method", ["aci", "quantile"])
def test_bounds_hold_on_an_adversarial_stream_with_delay(method):
    # scores that jump between far inside and far outside: the worst case for the bound's argument
    rng = np.random.default_rng(2)
    calib = rng.uniform(0.0, 1.0, (500, 1))
    aci = method == "aci"
    online = AdaptiveConformal(calib, 0.2, gamma=0.05) if aci else QuantileTracker(calib, 0.2, 0.05)
    xs = np.where((np.arange(600) // 37) % 2 == 0, 0.99, 0.0)
    for x in xs:
        online.issue(online.radii())
        online.observe_delayed(np.array([x]), 10)
    bound = online.bound(10) if method == "aci" else online.bound(10, 1.0)
    assert abs(online.miss_rate - 0.2) <= bound


def test_per_step_updates_one_row_and_refuse_whole_horizon():
    rng = np.random.default_rng(3)
    aci = AdaptiveConformal(rng.uniform(size=(100, 25, 3)), 0.1, gamma=0.1)
    err = aci.update_steps(np.array([2, 2, 5]), np.full((3, 3), 9.0), np.ones((3, 3)))
    assert err.shape == (3, 3) and err.all()
    assert np.allclose(aci.alpha_t[2], 0.1 - 2 * 0.1 * 0.9) and np.allclose(aci.alpha_t[5], 0.1 - 0.09)
    assert np.allclose(np.delete(aci.alpha_t, [2, 5], axis=0), 0.1)
    assert aci.counts[2, 0] == 2 and aci.counts[0, 0] == 0 and aci.miss_rate == 1.0
    whole = AdaptiveConformal(rng.uniform(size=100), 0.1, scale=np.ones((25, 3)))
    with pytest.raises(ValueError, match="per-step feedback needs per-step radii"):
        whole.update_steps(np.array([0]), np.ones((1, 3)), np.ones((1, 3)))
    with pytest.raises(ValueError, match="marginal variant"):
        check_online("aci", "per_step", "whole_horizon")
    with pytest.raises(ValueError, match="method must be one of"):
        check_online("pid", "horizon")
    with pytest.raises(ValueError, match="step=0"):
        QuantileTracker(np.ones((5, 1)), 0.1, step=0.0)


@pytest.fixture(scope="module")
def calibration_and_stream():
    episodes = [reaching_episode(i, "handover", seconds=12.0, name=f"e{i}") for i in range(6)]
    cal_w = make_window_set(episodes[:4], WindowConfig(stride=1))
    test_w = make_window_set(episodes[4:], WindowConfig(stride=1))
    cal = calibrate(ConstantVelocity(), cal_w, (0.1, 0.2), hand_length=0.12)
    return cal, test_w


def test_adaptive_coverage_default_is_the_one_second_aci_replay(calibration_and_stream):
    cal, windows = calibration_and_stream
    scores = cal.scores(ConstantVelocity().forecast(windows.history), windows.future)
    out = adaptive_coverage(scores, windows, cal, 0.1, 0.05)
    # the replay as it was written before per-step feedback: one ACI across tracks, 25 forecasts late
    aci = cal.adaptive(0.1, 0.05)
    covered = np.zeros(scores.shape, bool)
    for track in stream_tracks(windows):
        for i in track:
            r = aci.radii()
            covered[i] = scores[i] <= r
            aci.issue(r)
            aci.observe_delayed(scores[i], 25)
        aci.flush()
    assert out["mean"] == pytest.approx(covered[..., :7].mean())
    assert out["final_alpha_mean"] == pytest.approx(float(aci.alpha_t.mean()))
    assert out["truths"] == len(windows) - 25 * out["tracks"] and out["feedback"] == "horizon"
    per_step = adaptive_coverage(scores, windows, cal, 0.1, 0.05, feedback="per_step")
    assert per_step["truths"] > out["truths"] and per_step["feedback"] == "per_step"
    tracked = adaptive_coverage(scores, windows, cal, 0.1, 0.05, feedback="per_step", method="quantile")
    assert tracked["method"] == "quantile" and 0.0 < tracked["mean"] <= 1.0
    assert np.isfinite(tracked["bound"]) and "final_threshold_mean" in tracked


def test_check_calibration_reports_each_method_and_feedback(calibration_and_stream):
    cal, windows = calibration_and_stream
    check = check_calibration(
        ConstantVelocity(), windows, cal, (0.05,), quantile_steps=(0.02,), feedbacks=("horizon", "per_step")
    )
    level = check["levels"]["0.1"]
    assert set(level["online"]) == {"aci/horizon/0.05", "aci/per_step/0.05", "quantile/horizon/0.02"} | {
        "quantile/per_step/0.02"
    }
    assert level["adaptive"]["0.05"]["mean"] == level["online"]["aci/horizon/0.05"]["mean"]
    for entry in level["online"].values():
        assert entry["miss"] == pytest.approx(1 - entry["mean"]) and entry["truths"] > 0
