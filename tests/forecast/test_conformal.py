"""Split conformal radii, coverage, saved calibrations and adaptive conformal inference."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from _forecast_data import one_torch_thread, reaching_episode  # noqa: F401 (autouse fixture)
from manicast.cli import main
from manicast.data.comad import write_comad_directory
from manicast.data.windows import WindowConfig, make_window_set
from manicast.forecast.baselines import ConstantVelocity
from manicast.forecast.conformal import (
    AdaptiveConformal,
    Calibration,
    calibrate,
    conformal_quantile,
    coverage_of,
    nonconformity,
    parse_alphas,
    quantile_rank,
)


def test_finite_sample_quantile_rank_and_too_few_scores():
    scores = np.arange(1.0, 20.0)  # n = 19
    assert quantile_rank(19, 0.1) == 18
    assert conformal_quantile(scores, 0.1) == 18.0
    assert conformal_quantile(scores[:, None] * [1.0, 2.0], 0.1).tolist() == [18.0, 36.0]
    with pytest.raises(ValueError, match="too few for alpha=0.01"):
        conformal_quantile(scores, 0.01)


def test_parse_alphas_sorts_and_names_bad_values():
    assert parse_alphas("0.2,0.05,0.1,0.1") == (0.05, 0.1, 0.2)
    with pytest.raises(ValueError, match="1.5"):
        parse_alphas("0.1,1.5")
    with pytest.raises(ValueError, match="'x'"):
        parse_alphas("x")


def test_coverage_on_exchangeable_scores_matches_nominal():
    rng = np.random.default_rng(0)
    scale = np.linspace(0.01, 0.3, 25)[:, None] * np.ones(7)
    cal = np.abs(rng.standard_normal((4000, 25, 7))) * scale
    test = np.abs(rng.standard_normal((20000, 25, 7))) * scale
    for alpha in (0.05, 0.1, 0.2):
        radii = conformal_quantile(cal, alpha)
        cov = coverage_of(test, radii)
        assert all(abs(c - (1 - alpha)) < 0.02 for c in cov["per_step"]), (alpha, cov["per_step"])
        assert cov["windows"] == 20000


def test_nonconformity_is_the_l2_error_per_step_and_joint():
    f = np.zeros((2, 25, 7, 3))
    t = np.zeros((2, 25, 7, 3))
    t[1, 3, 2] = (0.3, 0.4, 0.0)
    s = nonconformity(f, t)
    assert s.shape == (2, 25, 7) and s[1, 3, 2] == pytest.approx(0.5) and s.sum() == pytest.approx(0.5)
    with pytest.raises(ValueError, match="must both be"):
        nonconformity(f, t[:, :10])


def _shifting_stream(rng, n):
    # the scale of the errors doubles half-way: the calibration no longer holds
    scale = np.where(np.arange(n) < n // 2, 1.0, 2.0)
    return np.abs(rng.standard_normal(n)) * scale


@pytest.mark.parametrize("delay", [0, 25])
def test_aci_long_run_miss_rate_under_shift(delay):
    rng = np.random.default_rng(1)
    calib = np.abs(rng.standard_normal(2000))
    stream = _shifting_stream(rng, 20000)
    alpha = 0.1
    aci = AdaptiveConformal(calib[:, None], alpha, gamma=0.01)
    fixed = conformal_quantile(calib, alpha)
    misses = []
    for x in stream:
        radii = aci.radii()
        misses.append(float(x > radii[0]))
        aci.issue(radii)
        aci.observe_delayed(np.array([x]), delay)
    aci.flush()
    assert abs(np.mean(misses) - alpha) < 0.01
    assert abs(aci.miss_rate - alpha) < 0.01
    # split conformal with the stale calibration misses far more often after the shift
    assert np.mean(stream[10000:] > fixed) > 0.3
    assert aci.bound() < 0.01 or delay


def test_aci_whole_horizon_variant_issues_scaled_radii():
    rng = np.random.default_rng(2)
    scale = np.full((25, 7), 0.1)
    aci = AdaptiveConformal(np.abs(rng.standard_normal(500)), 0.1, gamma=0.05, scale=scale)
    r0 = aci.radii()
    assert r0.shape == (25, 7) and np.allclose(r0, r0[0, 0])
    err = aci.update(np.full((25, 7), 10.0))  # far outside: one miss for the whole horizon
    assert float(err) == 1.0 and aci.radii()[0, 0] > r0[0, 0]
    with pytest.raises(ValueError, match="alpha"):
        AdaptiveConformal(np.ones(10), 1.5)


@pytest.fixture(scope="module")
def windows():
    episodes = [reaching_episode(i, "handover", seconds=12.0, name=f"e{i}") for i in range(4)]
    return make_window_set(episodes, WindowConfig(stride=2))


def test_calibrate_saves_what_it_was_calibrated_on(windows, tmp_path):
    cal = calibrate(ConstantVelocity(), windows, (0.2, 0.1), {"data": "synthetic", "split": "val"})
    assert cal.alphas == (0.1, 0.2)
    r10, r20 = cal.radii(0.1), cal.radii(0.2)
    assert r10.shape == (25, 7) and (r10 >= r20).all()
    assert (cal.radii(0.1, "whole_horizon") >= r10 - 1e-12).mean() > 0.5  # simultaneous is wider
    cal.save(tmp_path)
    meta = json.loads((tmp_path / "calibration.json").read_text())
    assert meta["forecaster"] == "cvm" and meta["split"] == "val" and meta["data"] == "synthetic"
    assert meta["alphas"] == ["0.1", "0.2"] and meta["windows"] == len(windows)
    assert meta["groups"]["all"]["episodes"] == 4
    back = Calibration.load(tmp_path)
    assert np.allclose(back.radii(0.1), r10) and back.forecaster == "cvm"
    assert set(back.groups) == set(cal.groups)
    with pytest.raises(ValueError, match="alpha=0.05 was not calibrated"):
        back.radii(0.05)


def test_calibrate_and_eval_forecast_coverage_cli(tmp_path, capsys):
    root = tmp_path / "data"
    episodes = [
        reaching_episode(i, "handover", seconds=10.0, split=split, name=f"handover_{i}")
        for i, split in enumerate(["val", "val", "val", "test", "test"])
    ]
    write_comad_directory(episodes, root)
    cal_dir = tmp_path / "cal"
    argv = ["calibrate", "--data", str(root), "--forecaster", "cvm", "--alpha", "0.1,0.2"]
    assert main(argv + ["--out", str(cal_dir)]) == 0
    assert "calibrated cvm" in capsys.readouterr().out
    meta = json.loads((cal_dir / "calibration.json").read_text())
    assert meta["split"] == "val" and meta["groups"]["all"]["episodes"] == 3
    assert main(argv + ["--out", str(cal_dir)]) == 1  # never overwrites
    out = tmp_path / "eval"
    code = main(
        ["eval", "forecast", "--data", str(root), "--baselines", "cur,cvm", "--out", str(out)]
        + ["--calibration", str(cal_dir), "--coverage", "0.1,0.2", "--json"]
    )
    assert code == 0
    results = json.loads((out / "results.json").read_text())
    cov = results["coverage"]
    assert set(cov) == {"cvm"} and set(cov["cvm"]) == {"0.1", "0.2"}
    entry = cov["cvm"]["0.1"]
    assert len(entry["per_step"]) == 25 and 0.0 <= entry["mean"] <= 1.0
    assert math.isclose(entry["nominal"], 0.9)
    assert "Coverage of the conformal radii" in (out / "table.md").read_text()


def test_conformal_figures_are_written(tmp_path):
    from manicast.report.conformal_figures import coverage_figure, planning_tradeoff_figure

    split = {"0.1": {"mean": 0.89, "per_step": [0.9] * 25}, "0.2": {"mean": 0.79, "per_step": [0.8] * 25}}
    adaptive = {"0.1": {"mean": 0.9, "per_step": [0.9] * 25}}
    assert coverage_figure(split, tmp_path / "cov.png", adaptive, "t").stat().st_size > 1000
    cell = {"mean": 120.0, "stderr": 3.0, "n": 4}
    tables = {
        "none": {"rows": {"min_distance_mm": {"cvm": cell}, "contacts": {"cvm": {"mean": 2.0}}}},
        "0.1": {"rows": {"min_distance_mm": {"cvm": {**cell, "mean": 180.0}}, "contacts": {"cvm": None}}},
    }
    assert planning_tradeoff_figure(tables, tmp_path / "plan.png", "cvm").stat().st_size > 1000
    with pytest.raises(ValueError, match="no planning rows"):
        planning_tradeoff_figure(tables, tmp_path / "x.png", "cur")
    with pytest.raises(ValueError, match="no levels"):
        coverage_figure({}, tmp_path / "y.png")
