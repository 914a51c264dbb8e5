"""``reproduce`` stage by stage: each stage's record, ``--from`` reruns, a fourth task in the report.

One tiny run (the smoke profile of ``test_reproduce``) with the toy task of ``docs/adding_a_task.md``
registered at run time, played on the handover test recordings: it must reach the planning tables
of report.md and results.json with no edit outside its own (test) module. Then the same directory
is rerun ``--from figures`` (the plan stage's tables and recordings read back from disk) and
``--from plan`` (closed loops recomputed on the trained checkpoints, which are not retrained).
"""

from __future__ import annotations

import dataclasses
import json

import pytest
from test_reproduce import TINY
from test_tasks_registry import SPEC as POINT_HOLD

from manicast.reproduce import STAGES, reproduce
from manicast.reproduce.records import RECORDS_DIR, TrainOutput, read_inputs, read_record
from manicast.tasks.registry import register_task, unregister_task

#: The toy task, on the recordings of a task the generator makes.
TOY = dataclasses.replace(POINT_HOLD, recordings="handover")
#: The tiny profile, fewer models planned (the toy task adds a table, not the method's models).
PROFILE = dataclasses.replace(TINY, plan_models=("cur", "fut", "manicast"), seeds=1, controls=False)


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    """The tiny run with the toy task registered (until every test of this module has run)."""
    register_task(TOY)
    try:
        out = tmp_path_factory.mktemp("stages") / "run"
        result = reproduce(out, PROFILE, progress=False)
        yield out, result
    finally:
        unregister_task(TOY.name)


def _results(out):
    return json.loads((out / "results.json").read_text(encoding="utf-8"))


def test_every_stage_writes_its_record(toy_run):
    out, _ = toy_run
    for stage in STAGES:
        assert (out / RECORDS_DIR / f"{stage}.json").is_file(), stage
    assert read_inputs(out).profile == PROFILE
    train = read_record(out, "train", TrainOutput)
    assert set(train.checkpoints["manicast"]) == {PROFILE.seed}
    assert all((out / p).is_file() for by_seed in train.checkpoints.values() for p in by_seed.values())


def test_the_fourth_task_reaches_the_report(toy_run):
    out, result = toy_run
    text = result.report.read_text(encoding="utf-8")
    assert "### Point hold" in text  # its planning table, titled by its spec
    assert (out / "planning_point_hold.csv").is_file()
    assert (out / "plan" / "point_hold" / "table.md").is_file()
    data = _results(out)
    assert set(data["planning"]["point_hold"]) == {"cur", "fut", "manicast"}
    assert "final_distance_mm" in data["planning"]["point_hold"]["cur"]
    # It has no test windows of its own: the per-task forecasting checks stay CoMaD's three.
    assert "point_hold" not in data["forecasting"]
    assert not any(c["check"].startswith("point_hold") for c in data["checks"])
    assert "rerun" not in data


def test_rerun_from_figures_reads_the_plan_stage_back(toy_run):
    out, first = toy_run
    before = _results(out)
    result = reproduce(out, None, progress=False, start="figures")  # the toy task: still registered
    data = _results(out)
    assert data["rerun"]["from"] == "figures" and data["rerun"]["reused"] == list(STAGES[:5])
    assert data["planning"] == before["planning"] and data["forecasting"] == before["forecasting"]
    assert (out / "figures" / "forecast_errors.png").is_file()
    assert "Rerun with --from figures" in result.report.read_text(encoding="utf-8")


def test_rerun_from_plan_reuses_the_checkpoints(toy_run):
    out, _ = toy_run
    before = _results(out)
    train = read_record(out, "train", TrainOutput)
    stamps = {
        p: (out / p).stat().st_mtime_ns for by_seed in train.checkpoints.values() for p in by_seed.values()
    }
    result = reproduce(out, None, progress=False, start="plan", overrides=("mpc.mppi.num_particles=12",))
    data = _results(out)
    assert data["rerun"]["recomputed"] == list(STAGES[3:])
    assert data["forecasting"] == before["forecasting"]  # read back, not recomputed
    assert set(data["planning"]) == set(before["planning"])
    assert {p: (out / p).stat().st_mtime_ns for p in stamps} == stamps  # not retrained
    text = result.report.read_text(encoding="utf-8")
    assert "Rerun with --from plan" in text and "MPPI particles: 12 (paper 500)" in text
    assert list((out / "superseded").iterdir())  # the earlier closed loops moved aside, not deleted
    assert read_inputs(out).overrides == ("mpc.mppi.num_particles=12",)


def test_a_rerun_refuses_what_it_cannot_change(toy_run, tmp_path):
    out, _ = toy_run
    with pytest.raises(ValueError, match="changes stage plan"):
        reproduce(out, None, progress=False, start="figures", overrides=("mpc.mppi.num_particles=16",))
    with pytest.raises(ValueError, match="holds no reproduce run"):
        reproduce(tmp_path, None, progress=False, start="plan")
    with pytest.raises(ValueError, match="unknown stage"):
        reproduce(out, None, progress=False, start="planning")
