"""A third architecture is trained by registering it: the worked example of docs/adding_a_forecaster.md."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import torch

from forecast_train_episodes import comad_episodes, corpus_episodes
from manicast.forecast.checkpoint import architecture_names, get_architecture, load_checkpoint, read_metadata
from manicast.forecast.registry import load_forecaster
from manicast.forecast.training import measure_train_throughput, recipe_config, train

DOC = Path(__file__).resolve().parents[2] / "docs" / "adding_a_forecaster.md"
FAST = {"batch_size": 64, "eval_batch_size": 512}


def _example() -> dict:
    """Import the doc's first Python block (the architecture and its registration) as a module."""
    block = re.search(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert block is not None, f"{DOC}: no python block"
    module = types.ModuleType("adding_a_forecaster_example")
    sys.modules[module.__name__] = module  # dataclasses look their module up
    exec(compile(block.group(1), str(DOC), "exec", dont_inherit=True), module.__dict__)
    return module.__dict__


@pytest.fixture(scope="module")
def example():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield _example()
    torch.set_num_threads(threads)


def test_registering_makes_the_name_known(example):
    assert "velocity-gain" in architecture_names()
    arch = get_architecture("velocity-gain")
    assert arch.config_cls is example["VelocityGainConfig"] and arch.model_cls is example["VelocityGain"]
    cfg = recipe_config("scratch", architecture="velocity-gain")
    assert cfg.model == example["VelocityGainConfig"]()
    assert cfg.window_config().horizon == 25
    with pytest.raises(ValueError, match="architecture must be one of .*'velocity-gain'.*got 'nope'"):
        recipe_config("scratch", architecture="nope")


def test_a_registered_architecture_trains_saves_loads_and_fine_tunes(example, tmp_path):
    cfg = recipe_config("scratch", epochs=1, steps_per_epoch=1, architecture="velocity-gain", lr=1e-2, **FAST)
    result = train(cfg, comad_episodes(), tmp_path / "scratch")
    model = result.model
    assert isinstance(model, example["VelocityGain"]) and result.optimizer_steps == 1
    assert torch.count_nonzero(model.gain) > 0  # one Adam step moved the gains off zero
    meta = read_metadata(result.best_checkpoint)
    assert meta.architecture == "velocity-gain" and meta.model_config == {
        "joints": 7,
        "history": 10,
        "horizon": 25,
    }
    assert meta.extra["deviations"]["architecture"] == ["velocity-gain", "stsgcn"]
    loaded, _ = load_checkpoint(result.best_checkpoint)
    assert torch.equal(loaded.gain, model.gain.detach().cpu())

    # A fine-tune names the paper's architecture; the init checkpoint's wins and is recorded.
    ft_cfg = recipe_config("finetuned", epochs=1, steps_per_epoch=1, **FAST)
    ft = train(ft_cfg, comad_episodes(), tmp_path / "ft", init=result.best_checkpoint)
    assert ft.config.architecture == "velocity-gain" and isinstance(ft.model, example["VelocityGain"])
    assert read_metadata(ft.best_checkpoint).train_config["architecture"] == "velocity-gain"

    forecaster = load_forecaster(ft.best_checkpoint)
    history = np.zeros((2, 10, 7, 3), dtype=np.float32)
    history[:, -1] = 0.01  # moving 1 cm per frame
    future = forecaster.forecast(history)
    assert future.shape == (2, 25, 7, 3)
    expected = 0.01 + 0.01 * ft.model.gain.detach().cpu().numpy()
    np.testing.assert_allclose(future[0, :, 0, 0], expected, rtol=1e-5)


def test_throughput_builds_the_named_architecture(example):
    rate = measure_train_throughput(
        batch_size=8, steps=1, warmup=0, num_windows=16, architecture="velocity-gain"
    )
    assert rate > 0
    with pytest.raises(ValueError, match="architecture: expected one of"):
        measure_train_throughput(steps=1, architecture="nope")


def test_pretraining_a_registered_architecture_on_a_corpus(example, tmp_path):
    cfg = recipe_config("base", epochs=1, steps_per_epoch=1, architecture="velocity-gain", **FAST)
    result = train(cfg, corpus_episodes(), tmp_path / "base")
    assert read_metadata(result.last_checkpoint).recipe == "base"
    assert result.config.model == example["VelocityGainConfig"]()


def test_bench_forecast_builds_the_named_architecture(example):
    from manicast.forecast.bench import BenchConfig, bench_forecast

    config = BenchConfig(
        iterations=2, warmup=0, train_batch=8, train_steps=1, train_windows=16, architecture="velocity-gain"
    )
    result = bench_forecast(config)
    assert result["parameters"] == 25 and result["config"]["architecture"] == "velocity-gain"
    assert result["max_abs_diff_m"] < 1e-5  # the fast path runs the same network
    with pytest.raises(ValueError, match="BenchConfig.architecture must be one of"):
        BenchConfig(architecture="nope")
