"""The waist's own history as a forecaster input (issue 21 part 3): windows, MLP, training, callers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from forecast_train_episodes import comad_episodes, make_episode
from manicast.data.windows import WindowConfig, WindowSet, make_window_set, make_windows
from manicast.forecast.checkpoint import load_checkpoint, save_checkpoint
from manicast.forecast.evaluate import predict
from manicast.forecast.inference import FastForecaster, ModelForecaster
from manicast.forecast.mlp import MLPConfig, ResidualMLP
from manicast.forecast.protocol import WorldForecaster, needs_waist
from manicast.forecast.training import recipe_config, train
from manicast.forecast.training.augment import AugmentConfig, augment_batch, augment_windows
from manicast.runtime.history import HistoryBuffer
from manicast.runtime.live import forecast_now
from manicast.sim.forecasts import forecast_track
from manicast.sim.playback import Playback, PlaybackSource
from manicast.skeleton import FORECAST_JOINTS, WAIST_JOINT

WAIST = MLPConfig(hidden=32, waist_input=True)


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _trained(config: MLPConfig, seed: int = 1) -> ResidualMLP:
    """A network of ``config`` with random nonzero weights (a fresh one forecasts CUR whatever it is fed)."""
    model = ResidualMLP(config)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.05)
    return model.eval()


def _walking_episode() -> object:
    """A swinging-arms episode whose whole body also drifts (so the waist track is not constant)."""
    ep = make_episode(3, seconds=6.0)
    persons = {}
    for name, track in ep.persons.items():
        t = np.arange(track.positions.shape[0])[:, None] / ep.rate_hz
        drift = np.concatenate([0.4 * t, 0.1 * np.sin(2.0 * t), 0.02 * np.sin(5.0 * t)], axis=1)
        persons[name] = dataclasses.replace(
            track, positions=track.positions + drift[:, None, :].astype(np.float32)
        )
    return dataclasses.replace(ep, persons=persons)


@pytest.mark.parametrize("heading", ["none", "canonical"])
def test_windows_carry_the_waist_history_in_the_local_frame(heading):
    ep = _walking_episode()
    windows = make_windows(ep, WindowConfig(heading=heading))
    assert windows.waist is not None and windows.waist.shape == (len(windows), 10, 3)
    assert windows.waist.dtype == np.float32
    np.testing.assert_allclose(windows.waist[:, -1], 0.0, atol=1e-6)  # the origin is the last waist
    # The same numbers as the waist cut as an 8th joint of the window.
    with_joint = make_windows(ep, WindowConfig(heading=heading, joints=(*FORECAST_JOINTS, WAIST_JOINT)))
    np.testing.assert_allclose(windows.waist, with_joint.history[:, :, -1], atol=1e-6)
    # Back in the world: the recorded waist.
    world = windows.waist_world()
    pos, _ = ep.joints(windows.person[0], (WAIST_JOINT,))
    assert np.abs(world[:, -1] - windows.origin).max() < 1e-5
    assert np.abs(world).max() > 1.0 and np.isfinite(pos).all()
    assert np.abs(np.diff(windows.waist, axis=1)).max() > 1e-3  # the body travels


def test_subset_concat_and_empty_keep_the_waist():
    windows = make_window_set(comad_episodes()[:2])
    assert windows.waist is not None
    part = windows.subset(np.arange(5, 12))
    np.testing.assert_array_equal(part.waist, windows.waist[5:12])
    both = WindowSet.concat([part, windows.subset(np.arange(3))])
    assert both.waist is not None and both.waist.shape == (10, 10, 3)
    assert WindowSet.empty().waist is not None and WindowSet.empty().waist.shape == (0, 10, 3)
    # A set built without it (another construction) stays one type: concat drops it, subset keeps None.
    bare = dataclasses.replace(part, waist=None)
    assert WindowSet.concat([part, bare]).waist is None
    assert bare.subset([0]).waist is None
    with pytest.raises(ValueError, match="no waist history"):
        bare.waist_world()
    with pytest.raises(ValueError, match=r"WindowSet.waist must be \(7, 10, 3\)"):
        dataclasses.replace(part, waist=np.zeros((7, 9, 3), np.float32))


@pytest.mark.parametrize("per_frame", [False, True])
def test_the_waist_history_reaches_the_network_only_when_on(per_frame):
    rng = np.random.default_rng(0)
    history = torch.from_numpy(rng.normal(0, 0.3, (4, 10, 7, 3)).astype(np.float32))
    waist_a = torch.from_numpy(rng.normal(0, 0.1, (4, 10, 3)).astype(np.float32))
    waist_b = waist_a.clone()
    waist_b[:, :-1] += 0.05  # differs only in the waist track (its last frame is the origin in both)
    on = _trained(dataclasses.replace(WAIST, per_frame_waist=per_frame))
    assert on.needs_waist
    out_a, out_b = on(history, waist_a), on(history, waist_b)
    assert out_a.shape == (4, 25, 7, 3)
    assert not torch.allclose(out_a, out_b)
    off = _trained(MLPConfig(hidden=32))
    assert not off.needs_waist
    assert torch.equal(off(history, waist_a), off(history, waist_b))
    assert torch.equal(off(history, waist_a), off(history))
    # The eager and world-frame forecasters pass it through the same way.
    fc_on, fc_off = ModelForecaster(on), ModelForecaster(off)
    assert needs_waist(fc_on) and not needs_waist(fc_off)
    a = fc_on.forecast(history.numpy(), waist=waist_a.numpy())
    np.testing.assert_allclose(a, out_a.detach().numpy(), atol=1e-6)
    assert not np.allclose(a, fc_on.forecast(history.numpy(), waist=waist_b.numpy()))
    np.testing.assert_array_equal(fc_off.forecast(history.numpy()), off(history).detach().numpy())


def test_a_waist_network_refuses_a_missing_or_misshapen_waist_and_bad_configs():
    model = ResidualMLP(WAIST)
    history = torch.zeros(2, 10, 7, 3)
    with pytest.raises(ValueError, match=r"forward needs waist, the \(B, T_hist, 3\)"):
        model(history)
    with pytest.raises(ValueError, match=r"waist must be \(2, 10, 3\) metres \(got shape \(2, 9, 3\)\)"):
        model(history, torch.zeros(2, 9, 3))
    with pytest.raises(ValueError, match="per_frame_waist needs waist_input=True"):
        MLPConfig(per_frame_waist=True)
    with pytest.raises(ValueError, match="MLPConfig.waist_input must be a bool"):
        MLPConfig(waist_input=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="none was given"):
        ModelForecaster(model).forecast(history.numpy())
    with pytest.raises(ValueError, match="non-finite"):
        ModelForecaster(model).forecast(history.numpy(), waist=np.full((2, 10, 3), np.nan, np.float32))


def test_checkpoint_round_trip_restores_the_waist_input(tmp_path):
    model = _trained(dataclasses.replace(WAIST, pose_input=True, per_frame_waist=True))
    path = save_checkpoint(tmp_path / "w.pt", model, {"recipe": "base", "heading": "canonical"})
    loaded, meta = load_checkpoint(path)
    assert loaded.config == model.config and loaded.needs_waist
    assert meta.model_config["waist_input"] is True
    history, waist = torch.randn(3, 10, 7, 3) * 0.3, torch.randn(3, 10, 3) * 0.1
    assert torch.equal(loaded.eval()(history, waist), model(history, waist))
    # A checkpoint written before the field existed loads with it off.
    assert MLPConfig.from_dict({"hidden": 8}).waist_input is False


@pytest.mark.parametrize("backend", ["onnxruntime", "torchscript"])
def test_the_fast_path_takes_the_waist_too(backend):
    model = _trained(WAIST)
    fast = FastForecaster(model, backend=backend)
    assert fast.needs_waist
    rng = np.random.default_rng(2)
    history = rng.normal(0, 0.3, (5, 10, 7, 3)).astype(np.float32)
    waist = rng.normal(0, 0.05, (5, 10, 3)).astype(np.float32)
    np.testing.assert_allclose(
        fast.forecast(history, waist=waist), ModelForecaster(model).forecast(history, waist=waist), atol=1e-5
    )
    assert fast.forecast(history[:0], waist=waist[:0]).shape == (0, 25, 7, 3)
    with pytest.raises(ValueError, match="none was given"):
        fast.forecast(history)


def test_augmentation_moves_the_waist_with_its_window():
    rng = np.random.default_rng(3)
    history = torch.from_numpy(rng.normal(0, 0.3, (64, 10, 7, 3)).astype(np.float32))
    future = torch.from_numpy(rng.normal(0, 0.3, (64, 25, 7, 3)).astype(np.float32))
    waist = torch.from_numpy(rng.normal(0, 0.1, (64, 10, 3)).astype(np.float32))
    waist[:, -1] = 0.0
    config = AugmentConfig(mirror=True, scale=0.1, rotate_deg=30.0, sway_m=0.05, lean_deg=10.0)
    h, f, w = augment_windows(history, future, waist, config, torch.Generator().manual_seed(0))
    h0, f0 = augment_batch(history, future, config, torch.Generator().manual_seed(0))
    assert torch.equal(h, h0) and torch.equal(f, f0)  # the same draws with and without the waist
    assert w is not None and w.shape == waist.shape
    assert torch.allclose(w[:, -1], torch.zeros(64, 3), atol=1e-6)  # still the origin at the last frame
    # Only scale: the waist scales with the body.
    hs, _, ws = augment_windows(
        history, future, waist, AugmentConfig(scale=0.2), torch.Generator().manual_seed(1)
    )
    factor = hs[:, 0, 0, 0] / history[:, 0, 0, 0]
    assert ws is not None
    assert torch.allclose(ws[:, 0], waist[:, 0] * factor[:, None], atol=1e-5)
    # Only mirror: the waist is reflected where its window is (y -> -y), never swapped away.
    hm, _, wm = augment_windows(
        history, future, waist, AugmentConfig(mirror=True), torch.Generator().manual_seed(2)
    )
    flipped = ~torch.isclose(hm[:, 0, 0], history[:, 0, 0]).all(dim=-1)
    assert flipped.any() and (~flipped).any() and wm is not None
    assert torch.equal(wm[flipped, :, 1], -waist[flipped, :, 1])
    assert torch.equal(wm[~flipped], waist[~flipped])
    assert augment_windows(history, future, None, config, torch.Generator())[2] is None


def test_training_with_the_waist_input_learns_and_saves_it(tmp_path):
    cfg = recipe_config(
        "base",
        quick=True,
        device="cpu",
        architecture="mlp",
        model=WAIST,
        batch_size=64,
        eval_batch_size=512,
        max_iterations=30,
        augment={"mirror": True, "scale": 0.1},
    )
    result = train(cfg, comad_episodes(), tmp_path / "w")
    assert result.model.needs_waist
    assert result.history[-1]["val_loss_mm"] < result.history[0]["train_loss_mm"] * 10  # finite, trained
    forecaster = ModelForecaster(load_checkpoint(result.last_checkpoint)[0])
    assert forecaster.needs_waist
    windows = make_window_set(comad_episodes()[3:4])
    local = predict(forecaster, windows)
    assert local.shape == windows.future.shape and np.isfinite(local).all()
    # The other heading goes through the world frame: the waist track is mapped there and back.
    canon = ModelForecaster(forecaster.model, heading="canonical")
    world = predict(canon, windows)
    direct_windows = make_window_set(comad_episodes()[3:4], WindowConfig(heading="canonical"))
    direct = direct_windows.future_world(
        forecaster.forecast(direct_windows.history, waist=direct_windows.waist)
    )
    np.testing.assert_allclose(windows.future_world(world), direct, atol=2e-5)


def test_the_closed_loop_and_the_live_runtime_supply_the_waist_history():
    ep = _walking_episode()
    playback = Playback(ep, "A")
    model = _trained(WAIST)
    forecaster = ModelForecaster(model, heading="canonical")
    world = WorldForecaster(forecaster)
    assert world.needs_waist
    frames = np.array([60, 300, 500])
    hist, waist = playback.histories(frames), playback.waists(frames)
    track_world = playback.waist_histories(frames)
    np.testing.assert_allclose(track_world[:, -1], waist, atol=1e-6)
    with pytest.raises(ValueError, match="waist_history_world"):
        world.forecast(hist, waist)
    expected = world.forecast(hist, waist, track_world)
    # A different waist track (same joints) changes the world forecast: it really is used.
    moved = track_world.copy()
    moved[:, :-1] += 0.1
    assert not np.allclose(world.forecast(hist, waist, moved), expected)
    # The offline closed loop's forecasts.
    track = forecast_track(playback, forecaster)
    np.testing.assert_allclose(track.joints[frames], expected, atol=1e-5)
    # The live runtime: the streamed history carries the same waist track.
    buffer = HistoryBuffer(WindowConfig(heading="canonical"))
    source = PlaybackSource(playback)
    for k in range(301):
        buffer.push(source.observation(k))
    streamed = buffer.latest()
    assert streamed is not None and streamed.waist_world is not None
    np.testing.assert_allclose(streamed.waist_world, track_world[1], atol=1e-5)
    _, joints = forecast_now(forecaster, streamed)
    np.testing.assert_allclose(joints, expected[1], atol=1e-4)
    with pytest.raises(ValueError, match="the stream has none"):
        forecast_now(forecaster, dataclasses.replace(streamed, waist_world=None))
