import csv
import io

import numpy as np
import pytest

from _forecast_data import reaching_episode
from manicast.data.windows import WindowConfig, make_window_set
from manicast.forecast.baselines import ConstantVelocity, CurrentPose, RecordedFuture, WorstCase
from manicast.forecast.evaluate import ALL, evaluate, predict, write_report
from manicast.forecast.metrics import (
    BASE_METRICS,
    displacement_errors,
    horizon_curve,
    per_window,
    summarize,
)


def test_displacement_error_is_euclidean_distance():
    target = np.zeros((1, 25, 7, 3))
    forecast = target.copy()
    forecast[..., 0], forecast[..., 1] = 0.003, 0.004  # 5 mm everywhere
    np.testing.assert_allclose(displacement_errors(forecast, target), 0.005)
    with pytest.raises(ValueError, match="both be"):
        displacement_errors(forecast[:, :10], target)
    forecast[0, 3, 2, 1] = np.nan
    with pytest.raises(ValueError, match=r"\(0, 3, 2\)"):
        displacement_errors(forecast, target)


def test_ade_averages_frames_and_fde_takes_the_last():
    # Error grows 1 mm per frame on every joint: ADE = 13 mm, FDE = 25 mm.
    errors = np.broadcast_to(np.arange(1, 26)[None, :, None] / 1000.0, (4, 25, 7)).copy()
    m = summarize(errors)
    assert m["all_joints_ade"].mean_mm == pytest.approx(13.0)
    assert m["all_joints_fde"].mean_mm == pytest.approx(25.0)
    assert m["all_joints_ade"].se_mm == pytest.approx(0.0)
    assert list(m) == list(BASE_METRICS)


def test_wrist_metrics_use_only_the_wrists():
    errors = np.zeros((2, 25, 7))
    errors[:, :, [5, 6]] = 0.07  # only wrists wrong, 70 mm
    m = summarize(errors)
    assert m["wrists_ade"].mean_mm == pytest.approx(70.0)
    assert m["all_joints_ade"].mean_mm == pytest.approx(20.0)  # 2 of 7 joints


def test_standard_error_over_windows():
    errors = np.zeros((4, 25, 7))
    errors[:, -1] = np.array([0.01, 0.02, 0.03, 0.04])[:, None]
    m = summarize(errors)["all_joints_fde"]
    values = np.array([10.0, 20.0, 30.0, 40.0])
    assert m.mean_mm == pytest.approx(25.0)
    assert m.se_mm == pytest.approx(values.std() / 2.0)
    assert m.count == 4


def test_transition_metrics_cover_only_transition_windows():
    errors = np.zeros((3, 25, 7))
    errors[0] = 0.1
    m = summarize(errors, np.array([True, False, False]))
    assert m["t_wrists_fde"].mean_mm == pytest.approx(100.0)
    assert m["t_wrists_fde"].count == 1
    assert "t_all_joints_ade" not in summarize(errors, np.zeros(3, bool))


def test_horizon_curve_and_per_window():
    errors = np.broadcast_to(np.arange(1, 26)[None, :, None] / 1000.0, (3, 25, 7)).copy()
    mean, se = horizon_curve(errors, joints=[5, 6])
    np.testing.assert_allclose(mean, np.arange(1, 26))
    np.testing.assert_allclose(se, 0.0, atol=1e-9)
    np.testing.assert_allclose(per_window(errors, "wrists_fde"), 0.025)
    with pytest.raises(ValueError, match="metric"):
        per_window(errors, "t_wrists_fde")


def _windows():
    eps = [reaching_episode(0, "handover"), reaching_episode(1, "reactive_stirring"), reaching_episode(2)]
    return make_window_set(eps, WindowConfig(stride=2))


def test_evaluate_groups_by_task_and_marks_the_best():
    ws = _windows()
    result = evaluate([CurrentPose(), ConstantVelocity(), RecordedFuture(ws)], ws, dataset="synthetic")
    assert result.groups == [ALL, "handover", "reactive_stirring"]
    assert result.counts[ALL]["windows"] == len(ws)
    assert result.counts["handover"]["transition_windows"] == int(
        ws.is_transition[ws.task == "handover"].sum()
    )
    assert result.metrics[ALL]["fut"]["wrists_fde"].mean_mm == 0.0
    # The oracle is never the best; the best of the others is bold in the markdown.
    best = result.best(ALL, "wrists_fde")
    assert best in ("cur", "cvm")
    row = next(line for line in result.to_markdown().splitlines() if "| Wrists FDE |" in line)
    cells = row.split("|")[3:-1]
    bold = [i for i, c in enumerate(cells) if "**" in c]
    assert [result.models[i] for i in bold] == [best]
    summary = result.summary()
    assert set(summary) == {"cur", "cvm", "fut"}
    assert set(summary["cur"]) == {*BASE_METRICS, *("t_" + m for m in BASE_METRICS)}


def test_evaluate_omits_t_rows_where_every_window_is_transition():
    ws = _windows()
    ws.is_transition[:] = True
    result = evaluate([CurrentPose()], ws)
    assert result.metric_names(ALL) == list(BASE_METRICS)


def test_csv_matches_the_metrics(tmp_path):
    ws = _windows()
    result = evaluate([CurrentPose(), ConstantVelocity()], ws)
    rows = list(csv.DictReader(io.StringIO(result.to_csv())))
    row = next(r for r in rows if r["group"] == "handover" and r["metric"] == "t_wrists_ade")
    assert float(row["cvm_mm"]) == pytest.approx(
        result.metrics["handover"]["cvm"]["t_wrists_ade"].mean_mm, abs=1e-3
    )
    paths = write_report(result, tmp_path / "report")
    assert paths["plot"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "T-Wrists FDE" in paths["markdown"].read_text()


def test_heading_of_a_forecaster_does_not_change_its_errors():
    # CUR in the canonical frame and in the paper's frame must give identical errors.
    ws = _windows()

    class CanonicalCur(CurrentPose):
        name = "cur-canonical"
        heading = "canonical"

    a = displacement_errors(predict(CurrentPose(), ws), ws.future)
    b = displacement_errors(predict(CanonicalCur(), ws), ws.future)
    np.testing.assert_allclose(a, b, atol=1e-5)


def test_evaluate_refuses_worst_and_empty_sets():
    ws = _windows()
    with pytest.raises(ValueError, match="occupancy"):
        evaluate([WorstCase()], ws)
    with pytest.raises(ValueError, match="no windows"):
        evaluate([CurrentPose()], ws.subset(np.zeros(len(ws), bool)))


def test_duplicate_names_are_made_unique():
    ws = _windows()
    result = evaluate([CurrentPose(), CurrentPose()], ws, by_task=False)
    assert result.models == ["cur", "cur-2"]
    assert result.groups == [ALL]


class _Shifted(CurrentPose):
    """CUR moved by a fixed offset (metres): a second 'seed' of a model with a known error change."""

    def __init__(self, name: str, dx: float) -> None:
        super().__init__()
        self.name, self.dx = name, dx

    def forecast(self, history: np.ndarray) -> np.ndarray:
        out = super().forecast(history).copy()
        out[..., 0] += self.dx
        return out


def test_pooled_seeds_average_their_errors_and_keep_each_seed():
    ws = _windows()
    members = [_Shifted("model", 0.01), _Shifted("model", 0.03)]
    pooled = evaluate(members, ws, pool=True)
    alone = [evaluate([m], ws).metrics[ALL]["model"]["all_joints_ade"].mean_mm for m in members]
    assert pooled.models == ["model"] and pooled.members == {"model": 2}
    value = pooled.metrics[ALL]["model"]["all_joints_ade"]
    assert value.mean_mm == pytest.approx(np.mean(alone))
    assert pooled.member_means[ALL]["model"]["all_joints_ade"] == pytest.approx(alone)
    assert value.ci95 is not None and value.ci95[0] <= value.mean_mm <= value.ci95[1]
    assert value.episodes == 3
    # Without pooling, repeated names stay separate columns.
    assert evaluate(members, ws).models == ["model", "model-2"]


def test_paired_comparison_on_the_same_windows():
    ws = _windows()
    result = evaluate([CurrentPose(), _Shifted("far", 0.05)], ws)
    d = result.paired("cur", "far", "handover", "t_wrists_fde")
    mask = (ws.task == "handover") & ws.is_transition
    expect = (result.values["cur"]["wrists_fde"][mask] - result.values["far"]["wrists_fde"][mask]).mean()
    assert d.diff_mm == pytest.approx(expect * 1000.0)
    assert d.count == int(mask.sum()) and d.episodes == 2 and d.a_better_episodes == 2
    assert d.a == "cur" and d.b == "far" and d.metric == "t_wrists_fde"
    with pytest.raises(KeyError, match="model 'nope'"):
        result.paired("nope", "far", ALL, "wrists_fde")
    with pytest.raises(KeyError, match="metric"):
        result.paired("cur", "far", ALL, "wrists_xyz")


def test_event_aligned_curves_follow_the_reach():
    from manicast.forecast.evaluate import transition_onsets

    eps = [reaching_episode(0, "handover"), reaching_episode(1, "reactive_stirring"), reaching_episode(2)]
    ws = make_window_set(eps, WindowConfig(stride=1))
    onsets = transition_onsets(ws, eps)
    assert [(o.episode, o.time_s) for o in onsets] == [(0, 2.5), (1, 2.5), (2, 2.5)]
    result = evaluate([CurrentPose(), RecordedFuture(ws)], ws, onsets=onsets, by_task=False)
    # The reach starts 0.5 s after the onset (3.0 s): CUR's 1 s-ahead wrist error peaks after it.
    curve = result.events[ALL]["cur"]
    t, fde = curve["t_s"], curve["wrists_fde"]
    assert t[0] == pytest.approx(-1.0) and t[-1] == pytest.approx(2.0) and (curve["n"] > 0).all()
    assert fde[t < -0.5].max() < 60.0 and fde[(t > 0.0) & (t < 1.5)].max() > 2 * fde[t < -0.5].max()
    assert np.nanmax(result.events[ALL]["fut"]["wrists_fde"]) == pytest.approx(0.0, abs=1e-6)
