from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest
import torch
from torch import nn

from forecast_train_episodes import TINY_MODEL
from manicast import __version__
from manicast.data.windows import WindowConfig
from manicast.forecast.checkpoint import (
    CheckpointMetadata,
    expected_for_windows,
    load_checkpoint,
    read_metadata,
    register_architecture,
    save_checkpoint,
)
from manicast.forecast.stsgcn import STSGCN
from manicast.skeleton import FORECAST_JOINTS


def _model(seed: int = 0) -> STSGCN:
    torch.manual_seed(seed)
    model = STSGCN(TINY_MODEL)
    # Make BatchNorm buffers non-trivial so that the round trip is checked for them too.
    model.train()
    with torch.no_grad():
        model(torch.randn(16, 10, 7, 3))
    return model.eval()


def _meta(**fields):
    return {"heading": "none", "recipe": "finetuned", "seed": 3, "data_path": "data/comad", **fields}


def test_round_trip_restores_weights_outputs_and_metadata(tmp_path):
    model = _model()
    path = save_checkpoint(
        tmp_path / "sub" / "best.pt", model, _meta(tasks=("handover",), epoch=4, val_loss_mm=12.5)
    )
    loaded, meta = load_checkpoint(path)
    assert isinstance(loaded, STSGCN) and not loaded.training
    assert loaded.config == model.config
    for key, value in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value), key
    x = torch.randn(5, 10, 7, 3)
    with torch.no_grad():
        assert torch.equal(loaded(x), model(x))
    assert meta.architecture == "stsgcn"
    assert meta.joints == FORECAST_JOINTS
    assert (meta.model_rate_hz, meta.history, meta.horizon) == (25.0, 10, 25)
    assert (meta.recipe, meta.seed, meta.epoch, meta.tasks) == ("finetuned", 3, 4, ("handover",))
    assert meta.package_version == __version__
    assert meta.created_utc
    assert read_metadata(path) == meta


def test_expected_field_mismatch_names_file_field_and_values(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", _model(), _meta(heading="canonical"))
    with pytest.raises(ValueError) as err:
        load_checkpoint(path, expected={"heading": "none"})
    message = str(err.value)
    assert str(path) in message and "heading" in message
    assert "expected 'none'" in message and "found 'canonical'" in message


def test_expected_for_windows_checks_history_and_joints(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", _model(), _meta())
    load_checkpoint(path, expected=expected_for_windows(WindowConfig()))  # fits
    with pytest.raises(ValueError, match="history: checkpoint does not fit: expected 12, found 10"):
        load_checkpoint(path, expected=expected_for_windows(WindowConfig(history=12)))
    with pytest.raises(ValueError, match="joints"):
        load_checkpoint(path, expected={"joints": FORECAST_JOINTS[::-1]})


def test_partial_model_config_and_unknown_field(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", _model(), _meta())
    load_checkpoint(path, expected={"model_config": {"channels": (3, 8, 3)}})
    with pytest.raises(ValueError, match=r"model_config\.tcn_layers: .*expected 4, found 2"):
        load_checkpoint(path, expected={"model_config": {"tcn_layers": 4}})
    with pytest.raises(ValueError, match="no_such_field: not a checkpoint metadata field"):
        load_checkpoint(path, expected={"no_such_field": 1})


def test_weights_that_do_not_fit_the_architecture(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", _model(), _meta())
    payload = torch.load(path, weights_only=True)
    key = next(k for k, v in payload["state_dict"].items() if v.ndim == 3)
    payload["state_dict"][key] = torch.zeros(1, 2, 3)
    torch.save(payload, tmp_path / "bad_shape.pt")
    with pytest.raises(ValueError, match=rf"bad_shape.pt: state_dict\.{key}: expected shape"):
        load_checkpoint(tmp_path / "bad_shape.pt")
    del payload["state_dict"][key]
    torch.save(payload, tmp_path / "missing.pt")
    with pytest.raises(ValueError, match=rf"missing.pt: state_dict\.{key}: expected by the architecture"):
        load_checkpoint(tmp_path / "missing.pt")


def test_bad_files_give_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing.pt"):
        load_checkpoint(tmp_path / "nothing.pt")
    (tmp_path / "garbage.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="garbage.pt: not a readable manicast checkpoint"):
        load_checkpoint(tmp_path / "garbage.pt")
    torch.save({"weights": torch.zeros(2)}, tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match="foreign.pt: format: expected 'manicast-forecaster', found None"):
        load_checkpoint(tmp_path / "foreign.pt")
    path = save_checkpoint(tmp_path / "c.pt", _model(), _meta())
    payload = torch.load(path, weights_only=True)
    torch.save({**payload, "format_version": 99}, tmp_path / "future.pt")
    with pytest.raises(ValueError, match="future.pt: format_version: .* found 99"):
        load_checkpoint(tmp_path / "future.pt")
    for key in ("state_dict", "metadata"):
        torch.save({k: v for k, v in payload.items() if k != key}, tmp_path / f"no_{key}.pt")
        with pytest.raises(ValueError, match=f"no_{key}.pt: {key}: missing from the checkpoint"):
            load_checkpoint(tmp_path / f"no_{key}.pt")
    torch.save({**payload, "state_dict": [1, 2]}, tmp_path / "list.pt")
    with pytest.raises(ValueError, match="list.pt: state_dict: expected a mapping, found list"):
        load_checkpoint(tmp_path / "list.pt")
    payload["metadata"]["architecture"] = "transformer"
    torch.save(payload, tmp_path / "arch.pt")
    with pytest.raises(ValueError, match="arch.pt: architecture: expected one of .*found 'transformer'"):
        load_checkpoint(tmp_path / "arch.pt")
    payload["metadata"]["architecture"] = "stsgcn"
    payload["metadata"]["model_config"] = {**payload["metadata"]["model_config"], "depth": 9}
    torch.save(payload, tmp_path / "cfg.pt")
    with pytest.raises(ValueError, match=r"cfg.pt: model_config\.depth: not a field of STSGCNConfig"):
        load_checkpoint(tmp_path / "cfg.pt")


def test_metadata_must_agree_with_the_model_and_be_plain(tmp_path):
    config = dataclasses.asdict(dataclasses.replace(TINY_MODEL, tcn_layers=3))
    with pytest.raises(ValueError, match="metadata describes architecture"):
        save_checkpoint(tmp_path / "c.pt", _model(), _meta(model_config=config))
    with pytest.raises(ValueError, match="not plain data"):
        save_checkpoint(tmp_path / "c.pt", _model(), _meta(extra={"array": object()}))
    with pytest.raises(ValueError, match="heading must be 'none' or 'canonical'"):
        save_checkpoint(tmp_path / "c.pt", _model(), _meta(heading="sideways"))
    # NumPy scalars and paths are stored as built-in types.
    path = save_checkpoint(tmp_path / "c.pt", _model(), _meta(seed=np.int64(7), data_path=tmp_path))
    meta = read_metadata(path)
    assert meta.seed == 7 and type(meta.seed) is int and meta.data_path == str(tmp_path)


@dataclass(frozen=True)
class _LinearConfig:
    joints: int = 7
    history: int = 10
    horizon: int = 25


class _LinearForecaster(nn.Module):
    def __init__(self, config: _LinearConfig) -> None:
        super().__init__()
        self.config = config
        self.map = nn.Linear(config.history, config.horizon)

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        return self.map(history.permute(0, 2, 3, 1)).permute(0, 3, 1, 2)


def test_registered_architectures_round_trip_and_unregistered_are_refused(tmp_path):
    class Unregistered(_LinearForecaster):
        pass

    with pytest.raises(ValueError, match="not a registered forecaster architecture"):
        save_checkpoint(tmp_path / "u.pt", Unregistered(_LinearConfig()), _meta())
    register_architecture("test-linear", _LinearConfig, _LinearForecaster)
    model = _LinearForecaster(_LinearConfig())
    path = save_checkpoint(tmp_path / "l.pt", model, _meta())
    loaded, meta = load_checkpoint(path)
    assert meta.architecture == "test-linear" and isinstance(loaded, _LinearForecaster)
    assert torch.equal(loaded.map.weight, model.map.weight)


def test_metadata_from_newer_writers_keeps_unknown_fields():
    meta = CheckpointMetadata.from_dict({"architecture": "stsgcn", "model_config": {}, "colour": "blue"})
    assert meta.extra == {"colour": "blue"}
    with pytest.raises(ValueError, match="metadata.model_config: missing"):
        CheckpointMetadata.from_dict({"architecture": "stsgcn"}, path="x.pt")
