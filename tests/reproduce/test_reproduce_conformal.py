"""``reproduce`` with miss levels (issue 14): coverage and risk-bounded planning, results.json, report.

A tiny run (``test_reproduce``'s profile, CUR and ManiCast calibrated) at alpha 0.1, split conformal
and adaptive (ACI). The report's
section must quote the numbers results.json holds: the sentences are rebuilt from the JSON file as
written, and the pooled numbers are checked against the per-model planning entries.
"""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
from test_reproduce import TINY

from manicast.cli import main
from manicast.report.conformal_figures import setting_order
from manicast.report.conformal_section import fmt, tradeoff_sentences
from manicast.reproduce import ReproduceProfile, reproduce

RISK = dataclasses.replace(TINY, risk_models=("cur", "manicast"))
LEVELS = ("0.05", "0.1", "0.2")  # always calibrated and covered
TASKS = ("table_setting", "reactive_stirring")


@pytest.fixture(scope="module")
def alpha_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce-alpha") / "run"
    result = reproduce(out, RISK, progress=False, alphas=(0.1,), adaptive=True)
    data = json.loads(result.results.read_text(encoding="utf-8"))
    return out, result.report.read_text(encoding="utf-8"), data


def _finite_fraction(x) -> bool:
    return isinstance(x, float) and math.isfinite(x) and 0.0 <= x <= 1.0


def test_coverage_entries(alpha_run):
    _, _, data = alpha_run
    assert data["conformal"]["models"] == ["cur", "manicast"]
    assert data["conformal"]["levels"] == [0.1]
    for model in ("cur", "manicast"):
        for level in LEVELS:
            split = data["coverage"][model][level]
            assert _finite_fraction(split["mean"]) and len(split["per_step"]) == 25
            assert all(_finite_fraction(x) for x in split["per_step"])
            assert split["nominal"] == pytest.approx(1 - float(level))
            assert split["windows"] > 0 and _finite_fraction(split["hand_tips"]["mean"])
            ada = data["coverage_adaptive"][model][level]
            assert _finite_fraction(ada["mean"]) and len(ada["per_step"]) == 25
        cal = data["conformal"]["calibration"][model]
        assert cal["windows"] > 0 and cal["hand_length_m"] == pytest.approx(0.12)
        # A smaller miss level never has a smaller radius.
        radii = [cal["radius_1s_m"][level] for level in LEVELS]
        assert radii[0] >= radii[1] >= radii[2] > 0


def test_planning_with_alpha_entries(alpha_run):
    _, _, data = alpha_run
    assert set(data["planning_alpha"]) == {"0.1", "0.1 ACI"}
    assert set(data["planning_alpha"]["0.1 ACI"]) == set(TASKS)
    by_task = data["planning_alpha"]["0.1"]
    assert set(by_task) == set(TASKS)  # handover is not planned with risk bounds
    for task in TASKS:
        assert set(by_task[task]) == {"cur", "manicast"}
    for model in ("cur", "manicast"):
        assert math.isfinite(by_task["table_setting"][model]["min_distance_mm"])
        assert math.isfinite(by_task["reactive_stirring"][model]["rest_share_pct"])
    summary = data["conformal"]["summary"]
    for task in TASKS:
        assert set(summary[task]) == {"plain", "0.1", "0.1 ACI"}
    # The pooled numbers are those of the per-model entries (4-decimal rounding in planning_alpha).
    ts = summary["table_setting"]["0.1"]
    per_model = [by_task["table_setting"][m]["min_distance_mm"] for m in ("cur", "manicast")]
    assert ts["min_distance_mm"] == pytest.approx(min(per_model), abs=1e-3)
    assert ts["runs"] == 2 and ts["contacts"] >= 0
    plain_rest = [data["planning"]["reactive_stirring"][m]["rest_share_pct"] for m in ("cur", "manicast")]
    assert summary["reactive_stirring"]["plain"]["rest_share_pct"] == pytest.approx(
        sum(plain_rest) / 2, abs=1e-3
    )
    split_check, aci_check = data["conformal"]["checks"]
    assert split_check["holds"] is (ts["contacts"] == 0)
    assert aci_check["holds"] is (summary["table_setting"]["0.1 ACI"]["contacts"] == 0)


def test_report_quotes_results_json(alpha_run):
    out, text, data = alpha_run
    section = text.split("## Calibrated uncertainty and risk-bounded planning", 1)[1]
    for sentence in tradeoff_sentences(data["conformal"]["summary"]):
        assert f"- {sentence}" in section
    ts = data["conformal"]["summary"]["table_setting"]["0.1"]
    assert fmt(ts["min_distance_mm"], "mm") in section
    for model, label in (("cur", "CUR"), ("manicast", "ManiCast")):
        e = data["coverage"][model]["0.1"]
        ada = data["coverage_adaptive"][model]["0.1"]
        row = f"| {label} | 0.1 | 90.0 | {100 * e['mean']:.1f} |"
        assert row in section
        line = next(x for x in section.splitlines() if x.startswith(row))
        assert f"| {100 * ada['mean']:.1f} | {e['windows']} |" in line
        assert (out / "figures" / f"coverage_{model}.png").stat().st_size > 1000
    for task in TASKS:
        assert (out / "figures" / f"tradeoff_{task}.png").stat().st_size > 1000
        assert (out / "conformal" / "plan" / "0.1" / task / "results.json").is_file()
        assert (out / "conformal" / "plan" / "0.1_ACI" / task / "results.json").is_file()
    assert (out / "conformal" / "calibration" / "cvm").exists() is False  # only the chosen models
    assert (out / "conformal" / "calibration" / "manicast" / "radii.npz").is_file()
    assert "Beyond the paper (--alpha, issue 14)" in text.split("## Deviations from the paper", 1)[1]
    assert "--alpha 0.1 --adaptive" in text


def test_levels_refused_before_any_work(tmp_path):
    with pytest.raises(ValueError, match="must lie in"):
        reproduce(tmp_path / "a", RISK, progress=False, alphas=(1.5,))
    with pytest.raises(ValueError, match="needs levels"):
        reproduce(tmp_path / "b", RISK, progress=False, adaptive=True)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    with pytest.raises(ValueError, match="risk_models"):
        dataclasses.replace(TINY, risk_models=("fut",))
    with pytest.raises(ValueError, match="risk_tasks"):
        dataclasses.replace(TINY, risk_tasks=("juggling",))
    assert isinstance(RISK, ReproduceProfile)


def test_cli_flags(tmp_path, capsys):
    assert main(["reproduce", "--quick", "--adaptive", "--out", str(tmp_path / "c")]) == 1
    assert "--adaptive and --conformal-score need --alpha" in capsys.readouterr().err
    normalized = ["--conformal-score", "normalized"]
    assert main(["reproduce", "--quick", *normalized, "--out", str(tmp_path / "e")]) == 1
    assert "need --alpha" in capsys.readouterr().err
    assert main(["reproduce", "--quick", "--alpha", "0,0.1", "--out", str(tmp_path / "d")]) == 2
    assert "argument --alpha: alpha: 0.0 must lie in (0, 1)" in capsys.readouterr().err
    assert not any((tmp_path / name).exists() for name in ("c", "d", "e"))


def test_tradeoff_order_puts_plain_first():
    keys = ["0.05", "none", "0.1 ACI", "0.2", "0.1"]
    assert sorted(keys, key=setting_order) == ["none", "0.2", "0.1", "0.1 ACI", "0.05"]


def test_normalized_score_goes_through_calibration_and_coverage(alpha_run, tmp_path):
    from manicast.reproduce import _calibrate_models, _coverage

    run_dir, _, _ = alpha_run
    out = tmp_path / "run"
    (out / "data").mkdir(parents=True)
    (out / "data" / "comad").symlink_to(run_dir / "data" / "comad")
    models = {"cvm": "cvm"}
    cals, summary = _calibrate_models(out, models, (0.1, 0.2), "val", "normalized")
    assert cals["cvm"].score == "normalized" and summary["cvm"]["score"] == "normalized"
    radii = summary["cvm"]["radius_1s_m"]  # metres, averaged over the calibration windows
    assert math.isfinite(radii["0.1"]) and radii["0.1"] > radii["0.2"] > 0
    assert (out / "conformal" / "calibration" / "cvm" / "calibration.json").exists()
    coverage, adaptive = _coverage(out, models, cals, (0.1,), 0.005)
    assert _finite_fraction(coverage["cvm"]["0.1"]["mean"])
    assert coverage["cvm"]["0.1"]["score"] == "normalized"
    assert _finite_fraction(adaptive["cvm"]["0.1"]["mean"])


def test_profile_refuses_an_unknown_score():
    with pytest.raises(ValueError, match="risk_score"):
        dataclasses.replace(TINY, risk_score="relative")
