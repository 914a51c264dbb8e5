"""Smoke test of the whole ``reproduce`` pipeline at a tiny scale: results.json's schema and report.md."""

from __future__ import annotations

import json

import pytest

from manicast.forecast.metrics import METRICS
from manicast.reproduce import CONTROLS, ReproduceProfile, controls_supported, reproduce

#: One epoch, small data, 8 particles, short segments: a run of the pipeline, not of the method.
TINY = ReproduceProfile(
    "tiny",
    quick_data=True,
    corpus_hours=0.02,
    quick_train=True,
    num_particles=8,
    segments="events",
    jobs=1,
    seed=3,
    seeds=2,
    bootstrap=200,
    animation_s=0.5,
    epochs=1,
    horizon=6,
    pre_s=0.6,
    post_s=0.4,
    table_window_s=0.8,
    train_overrides=(("steps_per_epoch", 2), ("stride", 8), ("batch_size", 32)),
    plan_models=("cur", "fut", "finetuned", "manicast"),
    settle_s=0.1,
    eval_stride=4,
)

MODELS = ("cur", "cvm", "base", "scratch", "finetuned", "manicast-t", "manicast", "manicast-w")
TASKS = ("reactive_stirring", "handover", "table_setting")


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "run"
    return out, reproduce(out, TINY, progress=False)


def test_results_json_schema(tiny_run):
    out, result = tiny_run
    assert result.results == out / "results.json"
    data = json.loads(result.results.read_text(encoding="utf-8"))
    assert set(data) >= {"forecasting", "paired", "planning", "observations"}
    for task in TASKS:
        for model in MODELS:
            values = data["forecasting"][task][model]
            assert set(values) == set(METRICS), (task, model)
            assert all(isinstance(v, float) and v >= 0 for v in values.values())
        pairs = data["paired"][task]
        assert {"manicast_vs_finetuned", "manicast-w_vs_finetuned", "manicast-t_vs_finetuned"} <= set(pairs)
        for cells in pairs.values():
            assert set(cells) == set(METRICS)
            for cell in cells.values():
                lo, hi = cell["ci95"]
                assert lo <= cell["diff"] <= hi
        assert set(data["planning"][task]) >= {"cur", "fut", "manicast", "finetuned"}
    assert set(data["observations"]) == {"O1", "O2", "O3", "O4", "O5"}
    for verdict in data["observations"].values():
        assert isinstance(verdict["holds"], bool) and verdict["why"].startswith("O")
    # The controls are trained and compared wherever the training code knows them.
    for name, ok in controls_supported().items():
        assert data["controls"][name] is ok
        if ok:
            assert f"{name}_vs_finetuned" in data["paired"]["handover"]
            assert data["members"][name] == 2
    assert set(data["controls"]) == set(CONTROLS)
    assert len(data["checks"]) == 7 and all(isinstance(c["holds"], bool) for c in data["checks"])
    # Two seeds were pooled into each learned model; Base was trained once.
    assert data["members"]["manicast"] == 2 and data["members"]["base"] == 1
    assert data["seeds"] == [3, 4]


def test_report_reads_as_a_results_section(tiny_run):
    out, result = tiny_run
    text = result.report.read_text(encoding="utf-8")
    for heading in (
        "## Deviations from the paper",
        "## Data",
        "## Forecasting (Table 1 layout, per task)",
        "## Paired comparisons (same windows)",
        "## The paper's observations O1-O5, here",
        "## The method's claims, checked on this run",
    ):
        assert heading in text
    assert "| task | episodes (train/val/test)" in text  # the data summary is a table
    assert "MPPI particles: 8 (paper 500)" in text
    assert (out / "forecast" / "window_values.npz").is_file()
    if "event_aligned" in text:
        assert (out / "figures" / "event_aligned.png").is_file()


def test_refuses_a_used_directory_and_a_missing_base(tiny_run, tmp_path):
    out, _ = tiny_run
    with pytest.raises(ValueError, match="already holds files"):
        reproduce(out, TINY, progress=False)
    with pytest.raises(ValueError, match="--base"):
        reproduce(tmp_path / "new", TINY, progress=False, base=tmp_path / "missing.pt")


def test_numbers_unchanged(tiny_run):
    """The redesign keeps every number of the tiny run (golden values from before it).

    See ``test_behaviour_unchanged`` for how the golden file is regenerated on purpose.
    """
    from test_behaviour_unchanged import check_golden

    out, result = tiny_run
    data = json.loads(result.results.read_text(encoding="utf-8"))
    keys = ("forecasting", "paired", "forecasting_ci95", "counts", "members", "seed_means", "planning")
    keys += ("checks",)
    check_golden("reproduce_tiny", {key: data[key] for key in keys})
