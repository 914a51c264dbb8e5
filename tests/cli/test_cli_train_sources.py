"""``manicast train base --data A B``: several real corpora as they come, one run, splits recorded."""

from __future__ import annotations

import json

import pytest
from bvh_styles import UNITS, write_style_bvh
from test_data_sources import _names_for

from manicast.cli import main
from manicast.forecast.training import recipe_config


def test_train_base_on_two_bvh_studios(tmp_path, capsys):
    a, b = tmp_path / "bandai", tmp_path / "smpl"
    a.mkdir()
    b.mkdir()
    for name in _names_for(["train", "val"], "bow_"):
        write_style_bvh(a / f"{name}.bvh", "bandai", unit_m=UNITS["cm"], frames=150)
    for name in _names_for(["train", "test"], "walk_"):
        write_style_bvh(b / f"{name}.bvh", "smpl", unit_m=UNITS["m"], up="z", frames=150)
    out = tmp_path / "run"
    argv = ["train", "base", "--data", str(a), str(b), "--quick", "--max-iterations", "4", "--epochs", "1"]
    # the loss and resampling options reach the run's config
    loss = ["--velocity-weight", "4", "--step-ramp", "0.5", "--resample", "linear"]
    assert main([*argv, "--batch-size", "8", "--out", str(out), "--no-progress", *loss]) == 0
    text = capsys.readouterr().out
    assert "data: 4 episodes from 2 sources" in text and (out / "best.pt").is_file()
    record = json.loads((out / "data_sources.json").read_text())
    assert record["sources"] == [str(a), str(b)]
    assert record["episodes"] == {str(a): {"train": 1, "val": 1}, str(b): {"train": 1, "test": 1}}
    config = json.loads((out / "config.json").read_text())
    assert config["train_config"]["velocity_weight"] == 4.0 and config["train_config"]["step_ramp"] == 0.5
    assert config["train_config"]["resample"] == "linear"
    assert config["data"]["path"] == "<4 episodes in memory>"  # the sources are in data_sources.json


def test_an_unknown_resampling_is_refused_by_name():
    assert recipe_config("base", quick=True, resample="linear").window_config().resample == "linear"
    assert recipe_config("base", quick=True).val_window_config().resample == "nearest"  # the paper's
    with pytest.raises(ValueError, match=r"TrainConfig.resample must be one of \('nearest', 'linear'\)"):
        recipe_config("base", quick=True, resample="cubic")
