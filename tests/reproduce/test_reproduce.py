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


#: Forecasters without training: their numbers are deterministic by construction (float32 element-wise
#: arithmetic and NumPy sums on the same generated data), compared as golden numbers.
BASELINES = ("cur", "cvm", "fut")
#: Allowed difference of a trained model's metric, mm (values are rounded to 0.001 mm); see
#: test_numbers_unchanged.
LEARNED_TOLERANCE_MM = 0.05


def _split(section: dict, learned: bool) -> dict:
    """``section[task][model]`` restricted to the baselines (``learned=False``) or to the trained models."""
    return {
        task: {m: v for m, v in models.items() if (m not in BASELINES) == learned}
        for task, models in section.items()
    }


def _shape(value):
    """The keys and lengths of nested data; a number and None (a metric without events) alike."""
    if isinstance(value, dict):
        return {k: _shape(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_shape(v) for v in value]
    if value is None or (isinstance(value, int | float) and not isinstance(value, bool)):
        return "number or None"
    return type(value).__name__


def test_numbers_unchanged(tiny_run):
    """The tiny run's numbers stay what they were, as far as they are reproducible on another CPU.

    * Deterministic by construction, golden at 1e-6 relative: the data counts, the members and
      seeds, and every forecasting number of CUR, CVM and FUT (no training, no BLAS).
    * Trained models (one epoch of two float32 Adam steps): their weights depend on the CPU's float32
      reductions (oneDNN/MKL kernels differ per vector width; Adam's first step moves every weight by
      about the learning rate whatever the gradient's size, so a gradient entry near 0 whose sign a
      rounding flips moves its weight by twice that). Their metrics are compared at
      :data:`LEARNED_TOLERANCE_MM` absolute. Measured on an AMD EPYC: ``ATEN_CPU_CAPABILITY=default``
      and ``avx2`` give the same numbers but one last digit (0.001 mm, a rounding); the two training
      seeds of a model differ by a median 0.07 mm (up to 1.1 mm). So the tolerance is 50x the
      CPU effect measured and below what a change as small as another seed does to most metrics.
    * The planning section and the checks that read it: 8 particles on short segments, a chaotic
      closed loop whose numbers no tolerance reproduces across CPUs. Only their layout (keys, types)
      is golden; the planner's behaviour is guarded by ``tests/test_behaviour_unchanged.py``
      (float64 MPC steps golden, float32 closed-loop statistics inside measured bounds), which runs
      the same closed-loop code.

    See ``test_behaviour_unchanged`` for how the golden file is regenerated on purpose.
    """
    from test_behaviour_unchanged import GOLDEN, REGEN, assert_close, check_golden

    out, result = tiny_run
    data = json.loads(result.results.read_text(encoding="utf-8"))
    keys = ("forecasting", "paired", "forecasting_ci95", "counts", "members", "seed_means", "planning")
    keys += ("checks",)
    if REGEN:
        check_golden("reproduce_tiny", {key: data[key] for key in keys})
        return
    want = json.loads((GOLDEN / "reproduce_tiny.json").read_text(encoding="utf-8"))
    got = json.loads(json.dumps({key: data[key] for key in keys}))
    for key in ("counts", "members"):
        assert_close(got[key], want[key], f"reproduce_tiny.{key}")
    for key in ("forecasting", "forecasting_ci95"):
        assert_close(_split(got[key], False), _split(want[key], False), f"reproduce_tiny.{key}")
        assert_close(
            _split(got[key], True),
            _split(want[key], True),
            f"reproduce_tiny.{key}",
            0.0,
            LEARNED_TOLERANCE_MM,
        )
    for key in ("seed_means", "paired"):
        assert_close(got[key], want[key], f"reproduce_tiny.{key}", 0.0, LEARNED_TOLERANCE_MM)
    assert _shape(got["planning"]) == _shape(want["planning"])
    assert [c["check"] for c in got["checks"]] == [c["check"] for c in want["checks"]]


def test_the_quick_profile_states_why_it_trains_the_mlp():
    # issue 21 part 4: the report's deviations give the MLP's and STS-GCN's measured numbers.
    import dataclasses

    from manicast.forecast.training.recipes import QUICK_ARCHITECTURE_NOTE
    from manicast.reproduce.report import _deviations
    from manicast.sim.evaluate import PlanEvalConfig

    assert "STS-GCN" in QUICK_ARCHITECTURE_NOTE and "MLP" in QUICK_ARCHITECTURE_NOTE
    assert QUICK_ARCHITECTURE_NOTE in _deviations(TINY, {}, None, PlanEvalConfig(), ())
    paper = dataclasses.replace(TINY, quick_train=False)
    assert QUICK_ARCHITECTURE_NOTE not in _deviations(paper, {}, None, PlanEvalConfig(), ())
