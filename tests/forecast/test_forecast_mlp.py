from __future__ import annotations

import numpy as np
import pytest
import torch

from forecast_train_episodes import comad_episodes, corpus_episodes
from manicast.forecast.checkpoint import architecture_of, load_checkpoint, read_metadata, save_checkpoint
from manicast.forecast.inference import FastForecaster, ModelForecaster
from manicast.forecast.mlp import MLPConfig, ResidualMLP
from manicast.forecast.registry import load_forecaster
from manicast.forecast.training import deviations, prepare_data, read_log, recipe_config, train
from manicast.forecast.training.loss import joint_weights, weighted_mpjpe
from manicast.forecast.training.recipes import REAL_MOTION_BASE

SMALL = MLPConfig(hidden=32)
FAST = {"architecture": "mlp", "model": SMALL, "batch_size": 64, "eval_batch_size": 512}


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _history(batch: int = 5, seed: int = 0) -> torch.Tensor:
    return torch.from_numpy(np.random.default_rng(seed).normal(0, 0.3, (batch, 10, 7, 3)).astype(np.float32))


def _trained_weights(model: ResidualMLP, seed: int = 1) -> ResidualMLP:
    """The model with random (nonzero) output weights, as if trained."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.05)
    return model


def test_a_fresh_mlp_forecasts_the_current_pose_with_the_right_shape():
    history = _history()
    model = ResidualMLP()
    future = model(history)
    assert future.shape == (5, 25, 7, 3)
    assert torch.equal(future, history[:, -1:].expand(-1, 25, -1, -1))
    other = ResidualMLP(MLPConfig(history=4, horizon=6, joints=2, hidden=8, layers=1))
    assert other(torch.zeros(3, 4, 2, 3)).shape == (3, 6, 2, 3)


def test_mlp_rejects_bad_input_and_bad_configs():
    with pytest.raises(ValueError, match=r"ResidualMLP input must be \(B, 10, 7, 3\).*\(5, 9, 7, 3\)"):
        ResidualMLP()(torch.zeros(5, 9, 7, 3))
    with pytest.raises(ValueError, match="MLPConfig.hidden must be a positive int"):
        MLPConfig(hidden=0)
    with pytest.raises(ValueError, match="MLPConfig.dropout must be in"):
        MLPConfig(dropout=1.0)
    with pytest.raises(ValueError, match="unknown field"):
        MLPConfig.from_dict({"width": 3})


def test_mlp_is_translation_equivariant():
    """Offsets are computed from the history relative to its last frame: shifting it shifts the forecast."""
    model = _trained_weights(ResidualMLP(SMALL)).eval()
    history = _history()
    shift = torch.tensor([0.3, -0.2, 0.1])
    with torch.no_grad():
        assert torch.allclose(model(history + shift), model(history) + shift, atol=1e-5)


def test_mlp_checkpoint_round_trip_and_forecasters(tmp_path):
    model = _trained_weights(ResidualMLP(SMALL)).eval()
    assert architecture_of(model) == ("mlp", SMALL.to_dict())
    path = save_checkpoint(tmp_path / "mlp.pt", model, {"recipe": "scratch", "seed": 0, "heading": "none"})
    loaded, meta = load_checkpoint(path)
    assert isinstance(loaded, ResidualMLP) and loaded.config == SMALL and meta.architecture == "mlp"
    history = _history()
    with torch.no_grad():
        assert torch.equal(loaded(history), model(history))
    eager = load_forecaster(path)
    fast = load_forecaster(path, fast=True)
    assert isinstance(eager, ModelForecaster) and isinstance(fast, FastForecaster)
    probe = history.numpy()
    np.testing.assert_allclose(fast.forecast(probe), eager.forecast(probe), atol=1e-5)
    np.testing.assert_allclose(fast.forecast(probe[:1]), eager.forecast(probe[:1]), atol=1e-5)
    script = FastForecaster(model, backend="torchscript")
    np.testing.assert_allclose(script.forecast(probe), eager.forecast(probe), atol=1e-5)


def test_training_the_mlp_lowers_the_validation_loss_and_fine_tunes_inherit_it(tmp_path):
    cfg = recipe_config("scratch", epochs=2, steps_per_epoch=15, lr=1e-3, **FAST)
    run = train(cfg, comad_episodes(), tmp_path / "s")
    meta = read_metadata(run.best_checkpoint)
    assert meta.architecture == "mlp" and meta.model_config == SMALL.to_dict()
    assert meta.extra["deviations"]["architecture"] == ["mlp", "stsgcn"]
    rows = read_log(run.out_dir / "log.csv")
    # A fresh MLP forecasts CUR; training must beat it on the validation windows.
    cur = ResidualMLP(SMALL)
    bundle = prepare_data(cfg, comad_episodes())
    with torch.no_grad():
        h = torch.from_numpy(np.ascontiguousarray(bundle.val.history, dtype=np.float32))
        f = torch.from_numpy(np.ascontiguousarray(bundle.val.future, dtype=np.float32))
        cur_mm = 1000 * float(weighted_mpjpe(cur(h), f, joint_weights()))
    assert rows[-1]["val_loss_mm"] < cur_mm

    base = train(
        recipe_config("base", epochs=1, steps_per_epoch=3, lr=1e-3, **FAST), corpus_episodes(), tmp_path / "b"
    )
    # The fine-tune's config names the STS-GCN; the init checkpoint's architecture wins and is recorded.
    ft_cfg = recipe_config("finetuned", epochs=1, steps_per_epoch=2, batch_size=64)
    assert ft_cfg.architecture == "stsgcn"
    ft = train(ft_cfg, comad_episodes(), tmp_path / "f", init=base.best_checkpoint)
    ft_meta = read_metadata(ft.best_checkpoint)
    assert ft_meta.architecture == "mlp" and ft_meta.model_config == SMALL.to_dict()
    assert ft_meta.train_config["architecture"] == "mlp"
    assert ft_meta.extra["deviations"]["architecture"] == ["mlp", "stsgcn"]


def test_pose_input_sees_where_the_body_is_and_starts_as_cur():
    config = MLPConfig(hidden=32, pose_input=True)
    history = _history()
    fresh = ResidualMLP(config)
    assert torch.equal(fresh(history), history[:, -1:].expand(-1, 25, -1, -1))
    model = _trained_weights(ResidualMLP(config)).eval()
    shift = torch.tensor([0.3, -0.2, 0.1])
    with torch.no_grad():
        moved, here = model(history + shift), model(history) + shift
    # The same motion somewhere else in the waist frame (a raised arm, a lowered one) is forecast otherwise.
    assert not torch.allclose(moved, here, atol=1e-4)
    assert model.hidden[0].in_features == 11 * 7 * 3
    with pytest.raises(ValueError, match="MLPConfig.pose_input must be a bool"):
        MLPConfig(pose_input=1)


def test_pose_input_mlp_exports_and_round_trips(tmp_path):
    config = MLPConfig(hidden=32, pose_input=True, dropout=0.5)
    model = _trained_weights(ResidualMLP(config)).eval()
    path = save_checkpoint(tmp_path / "mlp.pt", model, {"recipe": "base", "seed": 0, "heading": "canonical"})
    loaded, _ = load_checkpoint(path)
    assert loaded.config == config
    probe = _history().numpy()
    np.testing.assert_allclose(
        load_forecaster(path, fast=True).forecast(probe), load_forecaster(path).forecast(probe), atol=1e-5
    )


def test_quick_profile_trains_the_mlp_for_every_recipe():
    # issue 21 part 3's validation choice, kept as overrides (not the profile): pose, dropout, augmentation
    real = recipe_config("base", quick=True, **REAL_MOTION_BASE)
    assert real.model == MLPConfig(dropout=0.5, pose_input=True)
    assert (real.augment.mirror, real.augment.scale) == (True, 0.1)
    assert deviations(real)["augment"][1] == {
        "mirror": False,
        "scale": 0.0,
        "rotate_deg": 0.0,
        "speeds": [],
        "sway_m": 0.0,
        "lean_deg": 0.0,
    }
    assert recipe_config("base", quick=True, model=real.model, architecture="mlp").model == real.model
    for recipe in ("base", "scratch", "finetuned", "manicast", "manicast-t", "manicast-w"):
        cfg = recipe_config(recipe, quick=True)
        assert cfg.architecture == "mlp" and cfg.model == MLPConfig()
        assert deviations(cfg)["architecture"] == ["mlp", "stsgcn"]
        assert recipe_config(recipe).architecture == "stsgcn"  # the paper's network without --quick
    control = recipe_config("manicast", quick=True, seed=1, transitions="random")
    assert control.architecture == "mlp"
