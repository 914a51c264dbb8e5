"""Hand tips scored like joints: calibration, files and the hand capsule's radius."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from manicast.data.synth.generate import generate_episode, participants
from manicast.data.windows import WindowConfig, make_window_set
from manicast.forecast.baselines import ConstantVelocity
from manicast.forecast.conformal import Calibration, calibrate, coverage_of, hand_tips, nonconformity
from manicast.planner.bench import reaching_person_joints
from manicast.planner.human import HumanForecast, capsule_inflation, capsules_over_horizon
from manicast.robot.distances import sphere_capsule_distance
from manicast.robot.human_model import HumanBodyConfig, HumanCapsules
from manicast.sim.forecasts import RiskBound, forecast_track
from manicast.sim.playback import Playback

TIMES = (np.arange(30) + 1) * 0.02
HAND = HumanBodyConfig().hand_length


@pytest.fixture(scope="module")
def episode():
    return generate_episode("handover", 2, participants(0), 0, quick=True).episode


def test_hand_tips_are_the_far_ends_of_the_hand_capsules():
    joints, waist = reaching_person_joints(np.array([0.5, 0.0, 1.0]), 0.5)
    caps = HumanCapsules.from_joints(torch.as_tensor(joints), torch.as_tensor(waist))
    tips = hand_tips(joints, HAND)
    assert tips.shape == (25, 2, 3)
    assert np.allclose(caps.b[:, 5:].numpy(), tips)  # left_hand, right_hand capsules end there
    assert np.allclose(np.linalg.norm(tips - joints[:, [5, 6]], axis=-1), HAND)


def test_nonconformity_with_a_hand_length_appends_the_tip_errors():
    rng = np.random.default_rng(1)
    truth = rng.standard_normal((4, 25, 7, 3))
    forecast = truth + 0.01 * rng.standard_normal(truth.shape)
    plain = nonconformity(forecast, truth)
    both = nonconformity(forecast, truth, HAND)
    assert both.shape == (4, 25, 9) and np.array_equal(both[..., :7], plain)
    tip_err = np.linalg.norm(hand_tips(forecast, HAND) - hand_tips(truth, HAND), axis=-1)
    assert np.allclose(both[..., 7:], tip_err)
    with pytest.raises(ValueError, match="hand tips need the 7 forecast joints"):
        nonconformity(forecast[:, :, :5], truth[:, :, :5], HAND)


def test_calibration_with_hand_tips_round_trips_and_reports_tip_coverage(episode, tmp_path):
    windows = make_window_set([episode], WindowConfig(stride=2))
    cal = calibrate(ConstantVelocity(), windows, (0.1, 0.2), hand_length=HAND)
    assert cal.radii(0.1).shape == (25, 9) and cal.hand_length == HAND
    assert cal.info["points"][7:] == ["LHandTip", "RHandTip"]
    cal.save(tmp_path / "cal")
    back = Calibration.load(tmp_path / "cal")
    assert back.hand_length == HAND and np.array_equal(back.radii(0.2), cal.radii(0.2))
    scores = back.scores(ConstantVelocity().forecast(windows.history), windows.future)
    cov = coverage_of(scores, back.radii(0.1))
    assert len(cov["per_step"]) == 25 and len(cov["hand_tips"]["per_step"]) == 25
    assert cov["mean"] >= 0.9 and cov["hand_tips"]["mean"] >= 0.9  # in-sample: at least nominal
    assert calibrate(ConstantVelocity(), windows, (0.1,)).hand_length is None


def test_tip_radii_make_the_hand_capsule_a_plain_segment_bound():
    joints, waist = reaching_person_joints(np.array([0.5, 0.0, 1.0]), 0.5)
    person = HumanForecast(joints, waist)
    mpc_joints = torch.as_tensor(person.joints_at(TIMES))
    radii = torch.full((30, 9), 0.05, dtype=torch.float64)
    radii[:, 7:] = 0.08
    grown = capsule_inflation(mpc_joints, radii)
    assert torch.allclose(grown[:, 5:], torch.full((30, 2), 0.08, dtype=torch.float64))
    bound = capsule_inflation(mpc_joints, radii[:, :7])
    assert (bound[:, 5:] > grown[:, 5:]).all()  # the worst-case bound is looser
    with pytest.raises(ValueError, match=r"\(T_fut, 9\) joints and hand tips"):
        HumanForecast(joints, waist, radii=np.zeros((25, 8)))


def test_true_capsules_lie_inside_when_every_joint_and_tip_is_inside():
    rng = np.random.default_rng(0)
    joints, waist = reaching_person_joints(np.array([0.5, 0.0, 1.0]), 0.5)
    frames = HumanForecast(joints, waist).frame_times()  # the guarantee holds at the forecast's frames
    for trial in range(10):
        u = rng.standard_normal(joints.shape)
        true = joints + 0.03 * u / np.linalg.norm(u, axis=-1, keepdims=True) * rng.uniform(0, 1, (25, 7, 1))
        radii = np.full((25, 9), 0.03)
        # each tip's radius: its actual error (the calibrated radius covers it)
        radii[:, 7:] = np.linalg.norm(hand_tips(true, HAND) - hand_tips(joints, HAND), axis=-1) + 1e-9
        inflated = capsules_over_horizon(
            HumanForecast(joints, waist, radii=radii, radius_segments=25),
            frames,
            torch.device("cpu"),
            torch.float64,
        )
        caps = HumanCapsules.from_joints(torch.as_tensor(true), torch.as_tensor(waist))
        g = torch.Generator().manual_seed(trial)
        t = torch.rand(25, caps.num_capsules, 1, dtype=torch.float64, generator=g)
        axis = caps.a + t * (caps.b - caps.a)
        d = torch.randn(axis.shape, dtype=torch.float64, generator=g)
        surface = axis + d / d.norm(dim=-1, keepdim=True) * caps.radii[None, :, None]
        dist = sphere_capsule_distance(
            surface,
            torch.zeros(surface.shape[1], dtype=torch.float64),
            inflated.a,
            inflated.b,
            inflated.radii,
        ).amin(dim=-1)
        assert (dist <= 1e-9).all()


def test_risk_bound_refuses_tips_of_another_hand_length(episode):
    windows = make_window_set([episode], WindowConfig(stride=4))
    cal = calibrate(ConstantVelocity(), windows, (0.1,), hand_length=0.2)
    playback = Playback(episode, next(iter(episode.persons)))
    track = forecast_track(playback, ConstantVelocity())
    with pytest.raises(ValueError, match="hand_length_m=0.2 differs from the planner's"):
        RiskBound(cal, 0.1, playback, track)
    bound = RiskBound(cal, 0.1, playback, track, hand_length=0.2)
    assert bound.radii(0).shape == (25, 9)
