"""The report on a tiny run: planning tables, figures, the animation and report.md."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from manicast.config_overrides import apply_values
from manicast.data.synth.generate import generate_episode, participants
from manicast.report.animation import animate_run
from manicast.report.builder import ReportInputs, build_report
from manicast.report.figures import min_distance_figure, wrist_x_figure
from manicast.report.observations import observations, sanity_rows
from manicast.report.tables import format_cell, planning_csv, planning_markdown
from manicast.sim.evaluate import PlanEvalConfig, planning_table, run_planning
from manicast.sim.rollout import ClosedLoopConfig
from manicast.tasks.metrics.common import Rate, summarize
from manicast.tasks.metrics.table import MetricRow, PlanningTable


@pytest.fixture(scope="module")
def tiny_stirring():
    ep = generate_episode("reactive_stirring", 3, participants(0), 0, quick=True).episode
    config = PlanEvalConfig(
        closed_loop=apply_values(
            ClosedLoopConfig(settle_s=0.1, threads=1, start_s=1.5, end_s=4.5),
            {"mpc.mppi.num_particles": 16, "mpc.mppi.horizon": 8},
        )
    )
    recs = run_planning([ep], "stirring", {"cur": "cur", "fut": "fut", "worst": "worst"}, config)
    return recs, planning_table("stirring", recs, config)


def test_cells_and_best_marks():
    assert format_cell(summarize([1.0, 3.0], "ms")) == "2.0 (± 1.0)"
    assert format_cell(summarize([None], "ms")) == "n/a [1 missing]"
    assert format_cell(Rate(1, 4)) == "25% (1/4)"
    assert format_cell(None) == "–"
    table = PlanningTable(
        "handover",
        ["cur", "fut", "manicast"],
        [
            MetricRow(
                "goal_detection_ms",
                "Goal detection (ms)",
                {"cur": summarize([0.0]), "fut": summarize([1000.0]), "manicast": summarize([300.0])},
                "higher",
            )
        ],
    )
    md = planning_markdown(table)
    assert "**300.00 (± 0.00)**" in md and "**1000" not in md  # FUT is an oracle, never best
    rows = list(csv.DictReader(io.StringIO(planning_csv(table))))
    assert [r["model"] for r in rows] == ["cur", "fut", "manicast"] and rows[2]["mean"] == "300"


def test_report_on_a_tiny_run(tiny_stirring, tmp_path):
    recs, table = tiny_stirring
    assert table.row("stop_time_ms").cells["cur"].mean == pytest.approx(0.0)
    assert table.row("rest_share_pct").cells["worst"].mean == pytest.approx(100.0)
    first = {m: r[0] for m, r in recs.items()}
    figures = {
        "wrist_x": wrist_x_figure(first, tmp_path / "fig" / "wrist.png"),
        "min_distance": min_distance_figure(first, tmp_path / "fig" / "dist.png"),
        "animation": animate_run(first["cur"], tmp_path / "fig" / "run.gif", fps=4, max_seconds=1.0),
    }
    for path in figures.values():
        assert path.is_file() and path.stat().st_size > 1000
    assert figures["animation"].read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    inputs = ReportInputs(
        title="tiny",
        profile="test",
        command="pytest",
        timings_s={"plan": 1.0},
        planning={"reactive_stirring": table},
        figures=figures,
    )
    report = build_report(tmp_path, inputs)
    text = report.read_text(encoding="utf-8")
    assert "Stop time (ms)" in text and "![wrist_x](fig/wrist.png)" in text
    assert (tmp_path / "planning_reactive_stirring.csv").is_file()
    # Sanity rows and observations are sentences built from the measured numbers.
    fut_stop = table.row("stop_time_ms").cells["fut"].mean
    assert any(f"{fut_stop:.1f} ms" in s for s in sanity_rows({"reactive_stirring": table}))
    assert all(
        o.startswith(f"O{i + 1} ") for i, o in enumerate(observations({"reactive_stirring": table}, None))
    )
    assert np.isfinite(fut_stop)


def test_the_timings_show_the_mpc_step_of_the_planning_recordings(tiny_stirring, tmp_path):
    recs, table = tiny_stirring
    steps = []
    for model, runs in recs.items():
        for i, rec in enumerate(runs):
            rec.save(tmp_path / "plan" / "reactive_stirring" / "recordings" / "ep" / f"{i}_{model}.npz")
            steps.append(rec.compute_ms)
    ms = np.concatenate(steps)
    inputs = ReportInputs(title="t", profile="test", command="pytest", timings_s={"evaluate planning": 2.0})
    text = build_report(tmp_path, inputs).read_text(encoding="utf-8")
    row = f"| 16 x 8 | 1 | {ms.size} | {np.median(ms):.1f} | {np.percentile(ms, 99):.1f} |"
    assert row in text
    # after the stage table, whose numbers stay as they were
    assert text.index("| evaluate planning | 2.0 |") < text.index(row)
    assert "| total | 2.0 |" in text
    assert "MPC step" not in build_report(tmp_path / "none", inputs).read_text(encoding="utf-8")
