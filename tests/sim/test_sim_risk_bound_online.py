"""RiskBound's online update (per-step feedback, quantile tracking) and risk_bound's calibration cache."""

from __future__ import annotations

import os

import numpy as np
import pytest

from manicast.data.synth.generate import generate_episode, participants
from manicast.data.windows import WindowConfig, make_window_set
from manicast.forecast.baselines import ConstantVelocity
from manicast.forecast.conformal import calibrate
from manicast.robot.human_model import HumanBodyConfig
from manicast.sim import rollout
from manicast.sim.forecasts import RiskBound, forecast_track
from manicast.sim.playback import Playback
from manicast.sim.rollout import ClosedLoopConfig, cached_calibrations, risk_bound

HAND = HumanBodyConfig().hand_length


@pytest.fixture(scope="module")
def setting():
    episode = generate_episode("handover", 2, participants(0), 0, quick=True).episode
    windows = make_window_set([episode], WindowConfig(stride=2))
    cal = calibrate(ConstantVelocity(), windows, (0.1,), hand_length=HAND)
    person = next(iter(episode.persons))
    playback = Playback(episode, person)
    return episode, person, cal, playback, forecast_track(playback, ConstantVelocity())


@pytest.mark.parametrize("method", ["aci", "quantile"])
@pytest.mark.parametrize("feedback", ["horizon", "per_step"])
def test_online_radii_use_no_truth_after_the_frame(setting, method, feedback):
    episode, person, cal, playback, track = setting
    x = 400
    changed = Playback(episode, person)
    changed.joints = changed.joints.copy()
    changed.joints[x + 1 :] += 0.3  # the partner's future differs after frame x
    step = 0.05 if method == "aci" else 0.02
    kwargs = {"adaptive": True, "gamma": step, "method": method, "feedback": feedback}
    a, b = RiskBound(cal, 0.1, playback, track, **kwargs), RiskBound(cal, 0.1, changed, track, **kwargs)
    frames = np.arange(0, x + 40, 2)  # the MPC asks every 2-3 human frames
    ra = np.stack([a.radii(int(k)) for k in frames])
    rb = np.stack([b.radii(int(k)) for k in frames])
    before = frames <= x
    assert np.array_equal(ra[before], rb[before])  # nothing issued at frame <= x depends on later frames
    assert not np.allclose(ra[~before], rb[~before])  # the changed truths are used once they exist
    summary = a.summary()
    assert summary["aci_updates"] > 0 and 0.0 <= summary["aci_miss_rate"] <= 1.0
    if (method, feedback) == ("aci", "horizon"):
        assert "online_method" not in summary and "alpha_final" in summary  # the default's summary as before
    else:
        assert summary["online_method"] == method and summary["feedback"] == feedback
        assert ("threshold_final_mean" in summary) == (method == "quantile")


def test_per_step_feedback_learns_step_h_after_h_plus_one_model_frames(setting):
    _, _, cal, playback, track = setting
    per_step = RiskBound(cal, 0.1, playback, track, adaptive=True, gamma=0.05, feedback="per_step")
    whole = RiskBound(cal, 0.1, playback, track, adaptive=True, gamma=0.05)
    assert list(per_step.arrival[:3]) == [5, 10, 15] and per_step.arrival[-1] == whole.delay_frames == 120
    for k in (0, 4):
        per_step.radii(k)
    assert per_step.aci.counts.sum() == 0  # step 0 of frame 0 is the pose at 1/25 s: frame 4.8
    per_step.radii(5)
    assert per_step.aci.counts[0].min() == 1 and per_step.aci.counts[1:].sum() == 0  # frame 0's step 0
    for k in range(0, 120, 3):
        whole.radii(k)
    assert whole.aci.counts.sum() == 0  # the whole truth of frame 0 exists at frame 120
    whole.radii(120)
    assert whole.aci.counts.min() == 1


def test_risk_bound_loads_each_calibration_once_per_files_version(setting, tmp_path, monkeypatch):
    _, _, cal, playback, track = setting
    folder = tmp_path / "cvm"
    cal.save(folder)
    monkeypatch.setattr(rollout, "_CALIBRATION_CACHE", {})
    config = ClosedLoopConfig(calibrations=(str(tmp_path),), alpha=0.1)
    first = risk_bound(config, playback, track)
    second = risk_bound(config, playback, track)
    assert first is not None and second is not None and first is not second
    assert first.calibration is second.calibration  # loaded once
    st = (folder / "radii.npz").stat()
    os.utime(folder / "radii.npz", ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))  # rewritten
    third = risk_bound(config, playback, track)
    assert third is not None and third.calibration is not first.calibration
    assert np.array_equal(third.calibration.radii(0.1), first.calibration.radii(0.1))
    for n in range(rollout.CALIBRATION_CACHE_SIZE + 2):  # the cache stays small
        (tmp_path / f"other{n}").mkdir()
        cal.save(tmp_path / f"other{n}" / "cvm")
        cached_calibrations((str(tmp_path / f"other{n}"),))
    assert len(rollout._CALIBRATION_CACHE) == rollout.CALIBRATION_CACHE_SIZE


def test_closed_loop_config_refuses_bad_online_settings():
    with pytest.raises(ValueError, match="online_method/online_feedback.*method must be one of"):
        ClosedLoopConfig(online_method="pid")
    with pytest.raises(ValueError, match="marginal variant"):
        ClosedLoopConfig(adaptive=True, online_feedback="per_step", risk_variant="whole_horizon")
    # Fixed whole-horizon radii never read the feedback: the (per-step) default is no error there.
    assert ClosedLoopConfig(risk_variant="whole_horizon").online_feedback == "per_step"
    with pytest.raises(ValueError, match="quantile_step must be > 0"):
        ClosedLoopConfig(quantile_step=0.0)
