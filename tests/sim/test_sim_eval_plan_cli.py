"""``manicast eval plan`` on a generated quick data set, and its argument checks."""

from __future__ import annotations

import argparse
import json

import pytest

from manicast.cli import main
from manicast.cli.eval_plan import parse_forecasters
from manicast.data.synth.generate import generate_dataset


def test_forecaster_list_parsing():
    got = parse_forecasters("cur, FUT,runs/manicast/best.pt,w=ckpt/x.pt,other.pt")
    assert got == {
        "cur": "cur",
        "fut": "fut",
        "manicast": "runs/manicast/best.pt",
        "w": "ckpt/x.pt",
        "other": "other.pt",
    }
    with pytest.raises(argparse.ArgumentTypeError, match="unique"):
        parse_forecasters("cur,cur")
    with pytest.raises(argparse.ArgumentTypeError, match="at least one"):
        parse_forecasters(" , ")


def test_eval_plan_writes_the_table(tmp_path, capsys):
    data = tmp_path / "comad"
    generate_dataset(data, seed=0, quick=True)
    out = tmp_path / "plan"
    code = main(
        [
            "eval",
            "plan",
            "--data",
            str(data),
            "--task",
            "handover",
            "--forecasters",
            "worst",
            "--particles",
            "8",
            "--segments",
            "events",
            "--out",
            str(out),
            "--json",
            "--no-progress",
        ]
    )
    assert code == 0
    table = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert table["models"] == ["cur", "worst"]  # CUR, the reference, is added
    assert table["rows"]["correct_goal_rate"]["cur"]["value"] == 1.0
    assert table["rows"]["goal_detection_ms"]["worst"] is None
    for name in ("table.md", "table.csv", "results.json", "config.json"):
        assert (out / name).is_file()
    assert len(list((out / "recordings").rglob("*.npz"))) == 2
    # A missing checkpoint is one clear error line; an existing run is never overwritten.
    assert main(["eval", "plan", "--data", str(data), "--task", "handover", "--forecasters", "nope.pt"]) == 1
    assert "nope.pt" in capsys.readouterr().err
    assert main(["eval", "plan", "--data", str(data), "--task", "handover", "--out", str(out)]) == 1
    assert "already holds files" in capsys.readouterr().err


def test_eval_plan_risk_bounded_with_a_calibration(tmp_path, capsys):
    data = tmp_path / "comad"
    generate_dataset(data, seed=0, quick=True)
    cal = tmp_path / "cal"
    assert (
        main(["calibrate", "--data", str(data), "--forecaster", "cur", "--alpha", "0.1", "--out", str(cal)])
        == 0
    )
    base = ["eval", "plan", "--data", str(data), "--task", "handover", "--forecasters", "cur"]
    base += ["--particles", "8", "--segments", "events", "--no-progress", "--json"]
    assert main(base + ["--alpha", "0.1"]) == 1
    assert "--alpha needs --calibration" in capsys.readouterr().err
    out = tmp_path / "plan"
    assert main(base + ["--alpha", "0.1", "--calibration", str(cal), "--out", str(out)]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["closed_loop"]["alpha"] == 0.1 and config["closed_loop"]["calibrations"] == [str(cal)]
    from manicast.sim.recording import Recording

    rec = Recording.load(next((out / "recordings").rglob("*.npz")))
    assert rec.meta["risk"]["alpha"] == 0.1 and rec.meta["risk"]["mean_radius_1s_m"] > 0
