"""Live risk bounds (runtime/live_risk.py): offline radii from a stream, causal adaptation, run's flags."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from _forecast_data import reaching_episode
from manicast.cli import build_parser, main
from manicast.cli.run import live_config, risk_flags
from manicast.config_overrides import apply_values
from manicast.data.comad import write_comad_directory, write_comad_episode
from manicast.data.synth.generate import generate_episode, participants
from manicast.forecast.baselines import ConstantVelocity
from manicast.runtime.history import HistoryBuffer
from manicast.runtime.interfaces import HumanObservation
from manicast.runtime.live import LiveConfig, LiveRun, ManualClock, build_loop, forecast_now
from manicast.runtime.live_risk import LiveRiskBound, live_risk_bound
from manicast.sim.forecasts import forecast_track
from manicast.sim.playback import Playback, PlaybackSource
from manicast.sim.recording import Recording
from manicast.sim.rollout import ClosedLoopConfig, risk_bound, run_episode, start_arm
from manicast.tasks.registry import make_task

PLANNER = apply_values(
    ClosedLoopConfig(settle_s=0.2, threads=1), {"mpc.mppi.num_particles": 48, "mpc.mppi.horizon": 10}
)
FRAMES = 400  # 3.3 s of the stream: past the 1 s horizon feedback


@pytest.fixture(scope="module")
def calibrations(tmp_path_factory):
    """CVM calibrated at alpha 0.1 on tiny generated data: absolute and normalised scores."""
    root = tmp_path_factory.mktemp("liverisk")
    eps = [reaching_episode(20 + i, "handover", seconds=8.0, split="val", name=f"h_{i}") for i in range(3)]
    data = root / "data"
    write_comad_directory(eps, data)
    out = {}
    for score in ("absolute", "normalized"):
        argv = ["calibrate", "--data", str(data), "--forecaster", "cvm", "--alpha", "0.1", "--split", "val"]
        assert main([*argv, "--score", score, "--out", str(root / score)]) == 0
        out[score] = str(root / score)
    return out


@pytest.fixture(scope="module")
def stirring():
    episode = generate_episode("reactive_stirring", 0, participants(0), 0, quick=True).episode
    task, roles = make_task("stirring", episode)
    return episode, Playback(episode, roles.partner)


def _observations(playback: Playback, joints: np.ndarray | None = None) -> list[HumanObservation]:
    """The replayed stream (optionally with other joints), as :class:`PlaybackSource` delivers it."""
    joints = playback.joints if joints is None else joints
    out = []
    for k in range(FRAMES):
        row = np.concatenate([joints[k], playback.waist[k][None]]).astype(np.float32)
        out.append(HumanObservation(k / playback.rate_hz, k, row, np.zeros(row.shape[0], dtype=bool)))
    return out


def _live_radii(bound: LiveRiskBound, stream: list[HumanObservation], ahead: int = 0) -> list[np.ndarray]:
    """Radii of the forecast step at every frame; the bound sees ``ahead`` frames past each forecast."""
    buffer, seen, radii = HistoryBuffer(), 0, []
    for k, obs in enumerate(stream):
        buffer.push(obs)
        while seen <= min(k + ahead, len(stream) - 1):
            bound.observe(stream[seen])
            seen += 1
        history = buffer.latest()
        assert history is not None and history.frame == k
        planner_input, _ = forecast_now(ConstantVelocity(), history, 5, bound)
        radii.append(planner_input.radii)
    return radii


@pytest.mark.parametrize(
    ("score", "adaptive", "method", "feedback"),
    [
        ("normalized", False, "aci", "horizon"),
        ("absolute", False, "aci", "horizon"),
        ("normalized", True, "aci", "per_step"),
        ("absolute", True, "aci", "horizon"),
        ("normalized", True, "quantile", "per_step"),
    ],
)
def test_live_radii_equal_the_offline_risk_bound_on_a_replayed_stream(
    calibrations, stirring, score, adaptive, method, feedback
):
    _, playback = stirring
    config = replace(
        PLANNER,
        calibrations=(calibrations[score],),
        alpha=0.1,
        adaptive=adaptive,
        online_method=method,
        online_feedback=feedback,
    )
    offline = risk_bound(config, playback, forecast_track(playback, ConstantVelocity()))
    assert offline is not None
    live = live_risk_bound(config, ConstantVelocity())
    assert live is not None
    radii = _live_radii(live, _observations(playback))
    for k, got in enumerate(radii):
        np.testing.assert_array_equal(got, offline.radii(k), err_msg=f"frame {k}")
    if adaptive:  # the same truths, scored at the same frames
        assert live.aci is not None and offline.aci is not None
        assert live.aci.updates == offline.aci.updates > 0
        summary = live.summary()
        assert summary["adaptive"] is True and summary["aci_miss_rate"] == offline.aci.miss_rate


@pytest.mark.parametrize(
    ("score", "feedback"), [("absolute", "per_step"), ("absolute", "horizon"), ("normalized", "per_step")]
)
def test_a_truth_changed_after_stream_time_t_changes_nothing_issued_up_to_t(
    calibrations, stirring, score, feedback
):
    """With absolute scores the radii depend on the online state alone: a later change is the truths'."""
    _, playback = stirring
    config = replace(
        PLANNER, calibrations=(calibrations[score],), alpha=0.1, adaptive=True, online_feedback=feedback
    )
    t_frame = 200
    changed = playback.joints.copy()
    changed[t_frame + 1 :] += np.float32(0.3)  # the partner jumps 0.3 m after t
    runs = []
    for joints in (None, changed):
        bound = live_risk_bound(config, ConstantVelocity())
        assert bound is not None
        runs.append(_live_radii(bound, _observations(playback, joints), ahead=30))  # the stream runs ahead
    for k in range(t_frame + 1):
        np.testing.assert_array_equal(runs[0][k], runs[1][k], err_msg=f"frame {k}")
    after = zip(runs[0][t_frame + 1 :], runs[1][t_frame + 1 :], strict=True)
    later = max(float(np.abs(a - b).max()) for a, b in after)
    assert later > 1e-3  # the changed truths do reach the radii, once the stream time has passed them


def test_lockstep_live_run_with_calibrated_radii_reproduces_run_episode(calibrations, stirring):
    episode, playback = stirring
    config = replace(PLANNER, calibrations=(calibrations["normalized"],), alpha=0.1, end_s=1.5)
    task, roles = make_task("stirring", episode)
    offline = run_episode(episode, roles.partner, task, ConstantVelocity(), config)
    loop, robot = build_loop(task, config)
    arm, _ = start_arm(task, robot, 0.02)
    clock = ManualClock()
    risk = live_risk_bound(config, ConstantVelocity())
    live = LiveRun(
        loop, PlaybackSource(playback, clock), arm, ConstantVelocity(), LiveConfig(PLANNER), risk=risk
    )
    live.run_lockstep(int(1.5 * 120) + 1, clock)
    rec = live.recording({"task": task.name, "modes": list(task.modes)})
    assert rec.num_steps == offline.num_steps
    for name in ("q", "cost", "distance", "mode"):
        np.testing.assert_array_equal(getattr(rec, name), getattr(offline, name), err_msg=name)
    for key in ("alpha", "adaptive", "variant", "score"):
        assert rec.meta["risk"][key] == offline.meta["risk"][key], key
    assert risk is not None and len(risk.issued) == live.stats.forecasts > 100  # every forecast got radii


def test_run_flags_reach_the_closed_loop_config(calibrations, tmp_path):
    base = ["run", "--source", "replay:x.json", "--task", "stirring"]
    args = build_parser().parse_args([*base, "--calibration", calibrations["absolute"], "--alpha", "0.1"])
    closed = live_config(args, None, risk_flags(args)).planner
    assert closed.calibrations == (calibrations["absolute"],) and closed.alpha == 0.1 and not closed.adaptive
    assert closed.mpc.mppi.num_particles == 48  # the live planner size stays
    args = build_parser().parse_args(
        [*base, "--calibration", calibrations["absolute"], "--alpha", "0.2", "--adaptive"]
    )
    assert live_config(args, None, risk_flags(args)).planner.adaptive
    args = build_parser().parse_args([*base, "--alpha", "0.1"])
    with pytest.raises(ValueError, match="--alpha needs --calibration"):
        risk_flags(args)
    args = build_parser().parse_args([*base, "--calibration", str(tmp_path / "nope"), "--alpha", "0.1"])
    with pytest.raises(FileNotFoundError, match="nope"):
        risk_flags(args)


def test_live_risk_bound_refuses_an_uncalibrated_forecaster_and_level(calibrations):
    from manicast.forecast.baselines import CurrentPose

    config = replace(PLANNER, calibrations=(calibrations["absolute"],), alpha=0.1)
    with pytest.raises(ValueError, match="no calibration of forecaster 'cur'"):
        live_risk_bound(config, CurrentPose())
    with pytest.raises(ValueError, match="levels"):
        live_risk_bound(replace(config, alpha=0.3), ConstantVelocity())
    assert live_risk_bound(replace(config, alpha=0.3, adaptive=True), ConstantVelocity()) is not None
    assert live_risk_bound(replace(config, alpha=None, calibrations=()), ConstantVelocity()) is None


def test_manicast_run_plans_with_adaptive_radii_and_records_them(calibrations, stirring, tmp_path, capsys):
    episode, _ = stirring
    path = write_comad_episode(episode, tmp_path / "stirring_0.json")
    small = ["--particles", "48", "--horizon", "10", "--threads", "1", "--duration", "1.0"]
    base = ["run", "--source", f"replay:{path}", "--task", "stirring", *small]
    risk = ["--calibration", calibrations["absolute"], "--alpha", "0.1"]
    assert main([*base, "--forecaster", "cur", *risk]) == 1
    assert "no calibration of forecaster 'cur'" in capsys.readouterr().err
    out = tmp_path / "rec"
    assert main([*base, *risk, "--adaptive", "--record", str(out)]) == 0
    meta = Recording.load(out / "run.npz").meta
    assert meta["risk"]["alpha"] == 0.1 and meta["risk"]["adaptive"] is True
    assert meta["risk"]["online_method"] == "aci" and 0.0 <= meta["risk"]["aci_miss_rate"] <= 1.0
    assert meta["config"]["live"]["planner"]["alpha"] == 0.1


def test_truths_of_frames_with_a_missing_joint_are_skipped_not_scored(calibrations, stirring):
    _, playback = stirring
    risk = {"calibrations": (calibrations["absolute"],), "alpha": 0.1, "adaptive": True}
    config = replace(PLANNER, **risk, online_feedback="per_step")
    counts = []
    for hole in (False, True):
        bound = live_risk_bound(config, ConstantVelocity())
        assert bound is not None
        buffer = HistoryBuffer()  # the histories from the complete stream; the bound's truths have the gap
        for k, obs in enumerate(_observations(playback)):
            buffer.push(obs)
            bound.observe(replace(obs, missing=obs.missing | (hole and 150 <= k < 160)))
            latest = buffer.latest()
            assert latest is not None
            _, joints = forecast_now(ConstantVelocity(), latest)
            assert np.isfinite(bound.issue(latest, joints)).all()
        assert bound.aci is not None
        counts.append(bound.aci.updates)
    assert 0 < counts[1] < counts[0]  # the truths that interpolate the 10 missing frames are not used
