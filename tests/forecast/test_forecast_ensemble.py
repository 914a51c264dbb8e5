from __future__ import annotations

import numpy as np
import pytest
import torch

from manicast.forecast import EnsembleForecaster, load_ensemble
from manicast.forecast.baselines import ConstantVelocity, CurrentPose
from manicast.forecast.checkpoint import save_checkpoint
from manicast.forecast.inference import ModelForecaster
from manicast.forecast.mlp import MLPConfig, ResidualMLP

SMALL = MLPConfig(hidden=16)


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _history(batch: int = 4, frames: int = 10, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(0, 0.3, (batch, frames, 7, 3)).astype(np.float32)


def _net(seed: int, config: MLPConfig = SMALL) -> ResidualMLP:
    """An MLP with random nonzero weights (as if trained from seed ``seed``)."""
    model = ResidualMLP(config)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.05)
    return model.eval()


def _ckpt(tmp_path, seed: int, config: MLPConfig = SMALL, heading: str = "none"):
    meta = {"recipe": "base", "seed": seed, "heading": heading, "history": config.history}
    return save_checkpoint(tmp_path / f"m{seed}-{heading}-{config.history}.pt", _net(seed, config), meta)


def test_the_mean_of_identical_members_is_that_member_with_zero_spread(tmp_path):
    history = _history()
    one = ModelForecaster(_net(3))
    ens = EnsembleForecaster([one, ModelForecaster(_net(3)), ModelForecaster(_net(3))])
    out = ens.forecast_spread(history)
    np.testing.assert_allclose(out.mean, one.forecast(history), atol=1e-7)
    assert out.mean.shape == (4, 25, 7, 3) and out.mean.dtype == np.float32
    assert out.spread.shape == (4, 25, 7) and out.members.shape == (3, 4, 25, 7, 3)
    np.testing.assert_allclose(out.spread, 0.0, atol=1e-7)
    assert ens.forecast(history).shape == (4, 25, 7, 3)


def test_the_ensemble_is_the_mean_of_its_members_and_its_spread_their_rms_distance():
    history = _history(batch=3)
    cur, cvm = CurrentPose(), ConstantVelocity()
    out = EnsembleForecaster([cur, cvm], name="two").forecast_spread(history)
    a, b = cur.forecast(history), cvm.forecast(history)
    np.testing.assert_allclose(out.mean, (a + b) / 2, atol=1e-6)
    half = np.linalg.norm(a - b, axis=-1) / 2  # each member is half the gap from the mean
    np.testing.assert_allclose(out.spread, half, atol=1e-6)
    assert (out.spread[:, -1] > 0).all()


def test_load_ensemble_from_checkpoints_matches_the_members_mean(tmp_path):
    paths = [_ckpt(tmp_path, s) for s in (0, 1, 2)]
    ens = load_ensemble(paths)
    assert ens.name == "ensemble3:base" and ens.heading == "none" and not ens.needs_waist
    history = _history()
    members = [ModelForecaster(_net(s)).forecast(history) for s in (0, 1, 2)]
    np.testing.assert_allclose(ens.forecast(history), np.mean(members, axis=0), atol=1e-6)
    assert float(ens.forecast_spread(history).spread.mean()) > 0


def test_load_ensemble_names_bad_paths_and_disagreeing_members(tmp_path):
    good = _ckpt(tmp_path, 0)
    with pytest.raises(ValueError, match="no checkpoint paths"):
        load_ensemble([])
    missing = tmp_path / "absent.pt"
    gone = r"absent\.pt: no such checkpoint file \(ensemble member 1 of 2\)"
    with pytest.raises(FileNotFoundError, match=gone):
        load_ensemble([good, missing])
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="junk.pt"):
        load_ensemble([good, junk])
    canonical = _ckpt(tmp_path, 1, heading="canonical")
    with pytest.raises(ValueError, match=r"canonical.*\.pt: heading: ensemble members must agree"):
        load_ensemble([good, canonical])
    longer = _ckpt(tmp_path, 2, MLPConfig(hidden=16, history=25))
    with pytest.raises(ValueError, match=r"history: ensemble members must agree.*10.*25"):
        load_ensemble([good, longer])
    with pytest.raises(ValueError, match="history"):
        load_ensemble([good], expected={"history": 25})


def test_ensemble_refuses_no_members_and_mixed_frames():
    with pytest.raises(ValueError, match="at least one member"):
        EnsembleForecaster([])
    canonical = ModelForecaster(_net(0), heading="canonical")
    with pytest.raises(ValueError, match="different local frames"):
        EnsembleForecaster([CurrentPose(), canonical])
    with pytest.raises(ValueError, match="history must have 10 frames"):
        EnsembleForecaster([ModelForecaster(_net(0))]).forecast(_history(frames=9))


def test_a_checkpoint_states_the_history_its_network_takes(tmp_path):
    from manicast.forecast.checkpoint import read_metadata

    longer = MLPConfig(hidden=16, history=25)
    path = save_checkpoint(tmp_path / "long.pt", _net(0, longer), {"recipe": "base"})
    assert read_metadata(path).history == 25 and read_metadata(path).horizon == 25
    with pytest.raises(ValueError, match=r"metadata\.history: 10 frames, but the model's config takes 25"):
        save_checkpoint(tmp_path / "bad.pt", _net(0, longer), {"recipe": "base", "history": 10})
    forecaster = load_ensemble([path])
    assert forecaster.forecast(_history(frames=25)).shape == (4, 25, 7, 3)
    with pytest.raises(ValueError, match="history must have 25 frames"):
        forecaster.forecast(_history(frames=10))
