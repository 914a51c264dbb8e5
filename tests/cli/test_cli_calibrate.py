"""``manicast calibrate``: radii files, the printed summary and ``--check`` coverage on other data."""

import json

from _forecast_data import reaching_episode
from manicast.cli import main
from manicast.data.comad import write_comad_directory


def _data(root, seed):
    splits = ["val", "val", "val", "test"]
    eps = [
        reaching_episode(seed + i, "handover", seconds=10.0, split=s, name=f"handover_{i}")
        for i, s in enumerate(splits)
    ]
    write_comad_directory(eps, root)
    return root


def test_calibrate_with_check_writes_coverage_and_prints_it(tmp_path, capsys):
    data, other, out = _data(tmp_path / "a", 0), _data(tmp_path / "b", 10), tmp_path / "cal"
    argv = ["calibrate", "--data", str(data), "--forecaster", "cvm", "--alpha", "0.1,0.2"]
    assert main([*argv, "--out", str(out), "--check", str(other), "--gamma", "0.05"]) == 0
    text = capsys.readouterr().out
    assert "calibrated cvm" in text and "alpha   0.1: radius at 1 s" in text
    assert f"check on {other}" in text and "ACI gamma 0.05" in text
    check = json.loads((out / "check.json").read_text())[str(other)]
    assert set(check["levels"]) == {"0.1", "0.2"}
    for level in check["levels"].values():
        assert 0.0 <= level["split"]["mean"] <= 1.0 and set(level["adaptive"]) == {"0.05"}
    config = json.loads((out / "config.json").read_text())
    assert config["command"] == "calibrate" and config["alpha"] == ["0.1", "0.2"]


def test_calibrate_refuses_bad_gamma_and_uncalibratable_forecasters(tmp_path, capsys):
    data = _data(tmp_path / "a", 0)
    base = ["calibrate", "--data", str(data), "--alpha", "0.1"]
    assert main([*base, "--forecaster", "fut", "--out", str(tmp_path / "x")]) == 1
    assert "cannot be calibrated" in capsys.readouterr().err
    assert main([*base, "--forecaster", "missing.pt", "--out", str(tmp_path / "y")]) == 1
    assert "no such checkpoint file" in capsys.readouterr().err
    argv = [*base, "--forecaster", "cur", "--out", str(tmp_path / "z"), "--check", str(data), "--gamma", "0"]
    assert main(argv) == 1
    assert "--gamma: step sizes must be > 0" in capsys.readouterr().err


def test_calibrate_check_runs_quantile_tracking_and_per_step_feedback(tmp_path, capsys):
    data, other, out = _data(tmp_path / "a", 0), _data(tmp_path / "b", 10), tmp_path / "cal"
    argv = ["calibrate", "--data", str(data), "--forecaster", "cvm", "--alpha", "0.1", "--out", str(out)]
    argv += ["--check", str(other), "--gamma", "0.05", "--quantile-step", "0.02", "--feedback", "per_step"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "quantile/per_step/0.02:" in text and "aci/per_step/0.05:" in text and "truths, bound" in text
    level = json.loads((out / "check.json").read_text())[str(other)]["levels"]["0.1"]
    assert set(level["online"]) == {"aci/per_step/0.05", "quantile/per_step/0.02"}
    assert level["adaptive"] == {}  # ACI with horizon feedback was not asked for
    bad = ["calibrate", "--data", str(data), "--forecaster", "cvm", "--out", str(tmp_path / "bad")]
    assert main([*bad, "--check", str(other), "--feedback", "sideways"]) == 1
    assert "--feedback: give one or both of horizon, per_step" in capsys.readouterr().err
    assert main([*bad, "--quantile-step", "-1"]) == 1
    assert "--quantile-step: step sizes must be > 0" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()  # refused before any work
