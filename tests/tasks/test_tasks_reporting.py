"""What a task declares to the report (``TaskSpec.report``): evidence checks, sanity rows, the registry."""

from __future__ import annotations

import pytest

from manicast.tasks.metrics.common import summarize
from manicast.tasks.metrics.table import MetricRow, PlanningTable
from manicast.tasks.registry import TASK_SPECS
from manicast.tasks.reporting import Evidence, TaskReport


def _table(values: dict[str, float]) -> PlanningTable:
    cells = {m: summarize([v], "ms") for m, v in values.items()}
    return PlanningTable("toy", list(values), [MetricRow("gain_ms", "Gain (ms)", cells, "higher")])


@pytest.mark.parametrize(
    ("check", "models", "threshold", "expected"),
    [
        ("positive", ("a",), 0.0, True),
        ("above", ("b",), 25.0, False),
        ("greater", ("a", "b"), 0.0, False),
        ("at_least", ("b", "c"), 0.0, True),
        ("at_most", ("a", "c"), 0.0, True),
        (None, ("a",), 0.0, None),
    ],
)
def test_evidence_checks_its_numbers(check, models, threshold, expected):
    table = _table({"a": 10.0, "b": 20.0, "c": 20.0})
    ev = Evidence("O1", "gain_ms", "toy gain", models, check, threshold, unit=" ms")
    assert ev.holds(ev.values(table)) is expected
    assert ev.text(ev.values(table), str.upper).startswith(f"toy gain {models[0].upper()} ")


def test_missing_numbers_are_not_checked_and_bad_declarations_are_refused():
    ev = Evidence("O1", "gain_ms", "toy gain", ("a", "zz"), "greater")
    values = ev.values(_table({"a": 1.0}))
    assert values == [1.0, None] and ev.holds(values) is None
    assert ev.text(values, str) == "toy gain a 1.0 vs zz n/a"
    with pytest.raises(ValueError, match="compares two models"):
        Evidence("O1", "gain_ms", "x", ("a",), "greater")
    with pytest.raises(ValueError, match="expected one of"):
        Evidence("O1", "gain_ms", "x", ("a",), "bigger")
    with pytest.raises(ValueError, match="not in its metrics"):
        TaskReport(metrics=("other",), evidence=(ev,))


def test_comad_tasks_declare_their_metrics_evidence_and_claims():
    claims = [ev.label for spec in TASK_SPECS.values() for ev in spec.report.evidence if ev.claim]
    assert claims == ["stirring stop-time gain", "handover goal-detection gain"]
    assert [n for n, s in TASK_SPECS.items() if s.report.transitions] == ["reactive_stirring", "handover"]
    assert [n for n, s in TASK_SPECS.items() if s.report.risk is not None] == [
        "reactive_stirring",
        "table_setting",
    ]
    for name, spec in TASK_SPECS.items():
        assert spec.report.metrics, name
        assert all(ev.metric in spec.report.metrics for ev in spec.report.evidence), name
