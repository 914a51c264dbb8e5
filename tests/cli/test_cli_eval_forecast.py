import json

import pytest
import torch

from _forecast_data import one_torch_thread, reaching_episode  # noqa: F401 (autouse fixture)
from manicast.cli import main
from manicast.data.comad import write_comad_directory
from manicast.forecast.checkpoint import save_checkpoint
from manicast.forecast.stsgcn import STSGCN


@pytest.fixture(scope="module")
def comad_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("comad")
    episodes = [
        reaching_episode(i, task, split=split, name=f"{task}_{i}")
        for i, (task, split) in enumerate(
            [("handover", "train"), ("handover", "test"), ("reactive_stirring", "test"), ("handover", "val")]
        )
    ]
    write_comad_directory(episodes, root)
    return root


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "best.pt"
    return save_checkpoint(path, STSGCN(), {"recipe": "finetuned", "heading": "canonical"})


def test_eval_forecast_json_and_report_files(comad_dir, checkpoint, tmp_path, capsys):
    out = tmp_path / "eval"
    code = main(
        ["eval", "forecast", "--data", str(comad_dir), "--checkpoints", str(checkpoint), "--out", str(out)]
        + ["--baselines", "cur,cvm", "--stride", "3", "--json"]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) == {"cur", "cvm", "finetuned"}
    assert {"all_joints_ade", "all_joints_fde", "wrists_ade", "wrists_fde", "t_wrists_fde"} <= set(
        summary["cur"]
    )
    for name in ("table.md", "table.csv", "results.json", "horizon.png", "config.json"):
        assert (out / name).is_file(), name
    config = json.loads((out / "config.json").read_text())
    assert config["headings"]["finetuned"] == "canonical"  # the checkpoint's own setting
    # Only the test split (two episodes, two tasks) is evaluated, per task.
    results = json.loads((out / "results.json").read_text())
    assert set(results["counts"]) == {"all", "handover", "reactive_stirring"}
    header = next(line for line in (out / "table.md").read_text().splitlines() if line.startswith("| Data"))
    assert [c.strip() for c in header.split("|")[3:-1]] == ["cur", "cvm", "finetuned"]


def test_eval_forecast_heading_override_is_recorded(comad_dir, checkpoint, tmp_path, capsys):
    out = tmp_path / "eval"
    code = main(
        ["eval", "forecast", "--data", str(comad_dir), "--checkpoints", str(checkpoint), "--out", str(out)]
        + ["--baselines", "", "--heading", "none", "--tasks", "handover", "--stride", "5"]
    )
    assert code == 0
    assert "Wrists FDE" in capsys.readouterr().out
    config = json.loads((out / "config.json").read_text())
    assert config["headings"] == {"finetuned": "none"}


def test_eval_forecast_ensemble_of_identical_members_scores_as_the_member(
    comad_dir, checkpoint, tmp_path, capsys
):
    out = tmp_path / "eval"
    args = ["eval", "forecast", "--data", str(comad_dir), "--checkpoints", str(checkpoint), "--out", str(out)]
    code = main(
        [*args, "--ensemble", str(checkpoint), str(checkpoint), "--baselines", "", "--stride", "5", "--json"]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) == {"finetuned", "ensemble2:finetuned"}
    for metric in ("all_joints_ade", "all_joints_fde", "wrists_fde"):
        assert summary["ensemble2:finetuned"][metric] == pytest.approx(summary["finetuned"][metric], abs=1e-3)
    config = json.loads((out / "config.json").read_text())
    assert config["ensembles"] == [[str(checkpoint), str(checkpoint)]]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--baselines", "worst"], "occupancy"),
        (["--baselines", "kalman"], "unknown forecaster"),
        (["--checkpoints", "missing.pt"], "no such checkpoint"),
        (["--ensemble", "gone.pt"], "gone.pt: no such checkpoint"),
        (["--tasks", "cooking"], "not in the data"),
    ],
)
def test_eval_forecast_bad_arguments_give_one_clear_line(comad_dir, tmp_path, capsys, extra, message):
    code = main(["eval", "forecast", "--data", str(comad_dir), "--out", str(tmp_path / "x"), *extra])
    assert code == 1
    assert message in capsys.readouterr().err


def test_eval_forecast_on_a_real_cmu_trial(cmu_mocap, tmp_path, capsys):
    trial = sorted(cmu_mocap.rglob("*.amc"))[0]
    code = main(
        ["eval", "forecast", "--data", str(trial), "--out", str(tmp_path / "cmu"), "--stride", "4", "--json"]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) == {"cur", "cvm"}
    assert "t_wrists_fde" not in summary["cur"]  # no transition windows in a motion corpus
    assert 0 < summary["cur"]["all_joints_ade"] < summary["cur"]["all_joints_fde"]


def test_bench_forecast_json(capsys):
    code = main(["bench", "forecast", "--json", "--iterations", "5", "--warmup", "1", "--train-steps", "1"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert {"eager_ms", "fast_ms", "speedup", "train_windows_per_s"} <= set(result)
    assert result["max_abs_diff_m"] < 1e-5


def test_eval_forecast_json_carries_the_coverage_of_results_json(comad_dir, tmp_path, capsys):
    cal = tmp_path / "cal"
    argv = ["calibrate", "--data", str(comad_dir), "--forecaster", "cvm", "--alpha", "0.1", "--split", "val"]
    assert main([*argv, "--out", str(cal)]) == 0
    capsys.readouterr()
    out = tmp_path / "eval"
    argv = ["eval", "forecast", "--data", str(comad_dir), "--baselines", "cur,cvm", "--stride", "3"]
    assert main([*argv, "--calibration", str(cal), "--coverage", "0.1", "--json", "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    stored = json.loads((out / "results.json").read_text())
    assert printed["cvm"]["coverage"] == stored["coverage"]["cvm"]
    assert "coverage" not in printed["cur"]  # not calibrated
    assert printed["cvm"]["all_joints_fde"] == round(
        stored["metrics"]["all"]["cvm"]["all_joints_fde"]["mean_mm"], 3
    )


def test_eval_forecast_by_regime_and_recording_on_two_bvh_sources(tmp_path, capsys):
    from bvh_styles import UNITS, write_style_bvh

    a, b = tmp_path / "walks", tmp_path / "still"
    a.mkdir()
    b.mkdir()
    for i, speed in enumerate((1.2, 1.0)):
        write_style_bvh(a / f"walk_{i}.bvh", "bandai", unit_m=UNITS["cm"], frames=90, walk_m_s=speed)
    for i in range(2):
        write_style_bvh(b / f"still_{i}.bvh", "smpl", unit_m=UNITS["m"], up="z", frames=90, walk_m_s=0.0)
    out = tmp_path / "eval"
    argv = ["eval", "forecast", "--data", str(a), str(b), "--baselines", "cur,cvm", "--stride", "2"]
    assert (
        main([*argv, "--by", "recording", "regime", "--bootstrap", "200", "--json", "--out", str(out)]) == 0
    )
    printed = json.loads(capsys.readouterr().out)
    stored = json.loads((out / "results.json").read_text())
    assert stored["regimes"]["groups"]["locomotion"]["episodes"] == 2
    assert stored["regimes"]["groups"]["in_place"]["episodes"] == 2
    loco = stored["metrics"]["regime:locomotion"]["cvm"]["all_joints_fde"]
    assert loco["ci95_mm"] is not None and loco["episodes"] == 2  # the same episode bootstrap as "all"
    # walking at constant speed: CVM forecasts it, CUR (holding still) is far off; standing: CUR is exact
    assert printed["cvm"]["vs_cur"]["locomotion"]["percent"] < -50
    assert (
        printed["cur"]["regimes"]["in_place"]["all_joints_fde"]
        < printed["cur"]["regimes"]["locomotion"]["all_joints_fde"]
    )
    names = [r["recording"] for r in stored["recordings"]]
    assert names == ["walk_0", "walk_1", "still_0", "still_1"]
    assert [r["locomotion_share"] for r in stored["recordings"]] == [1.0, 1.0, 0.0, 0.0]
    assert set(printed["cvm"]["recordings"]) == set(names)
    assert (
        (out / "recordings.csv").read_text().splitlines()[0].startswith("recording,windows,locomotion_share")
    )
    table = (out / "table.md").read_text()
    assert "per regime" in table and "| walk_0 |" in table and "regime:in_place" in table
    config = json.loads((out / "config.json").read_text())
    assert config["data"] == [str(a), str(b)] and config["by"] == ["recording", "regime"]
