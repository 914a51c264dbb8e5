"""The stage records of ``reproduce``: written as JSON, read back the same, refused when wrong."""

from __future__ import annotations

import json

import pytest

from manicast.reproduce import PROFILES, RealMotion, RunInputs
from manicast.reproduce.records import (
    ForecastOutput,
    TrainOutput,
    dump_object,
    load_object,
    read_inputs,
    read_record,
    record_path,
    write_inputs,
    write_record,
)


def test_inputs_round_trip_with_tuples_restored(tmp_path):
    inputs = RunInputs(
        PROFILES["quick"],
        base="base.pt",
        overrides=("mpc.mppi.num_particles=64",),
        alphas=(0.1, 0.2),
        adaptive=True,
        real=RealMotion(corpus=("a", "b"), with_generated=True, evaluate=("c",)),
        supported={"manicast-random": True, "manicast-shuffled": False},
    )
    write_inputs(tmp_path, inputs)
    back = read_inputs(tmp_path)
    assert back == inputs
    assert back.controls == ["manicast-random"]
    assert isinstance(back.profile.given_plan, tuple) and isinstance(back.profile.risk_models, tuple)


def test_train_record_keeps_integer_seeds_and_relative_paths(tmp_path):
    record = TrainOutput(
        {"base": {0: "runs/base/best.pt"}, "manicast": {0: "a.pt", 1: "b.pt"}}, [], {"t": 1.5}
    )
    write_record(tmp_path, "train", record)
    back = read_record(tmp_path, "train", TrainOutput)
    assert back == record
    assert back.paths(tmp_path)["manicast"][1] == tmp_path / "b.pt"


def test_in_memory_objects_are_not_written(tmp_path):
    record = ForecastOutput(dump_object(tmp_path, "forecast/x.pkl", {"a": [1, 2]}), result=object())
    write_record(tmp_path, "forecast", record)
    data = json.loads(record_path(tmp_path, "forecast").read_text(encoding="utf-8"))
    assert "result" not in data and data["evaluation"] == "forecast/x.pkl"
    back = read_record(tmp_path, "forecast", ForecastOutput)
    assert back.result is None and load_object(tmp_path, back.evaluation) == {"a": [1, 2]}


def test_missing_or_foreign_records_are_refused_by_name(tmp_path):
    with pytest.raises(ValueError, match="no record of stage 'plan'"):
        read_record(tmp_path, "plan", TrainOutput)
    path = record_path(tmp_path, "train")
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"stage": "train", "version": 99}), encoding="utf-8")
    with pytest.raises(ValueError, match="not a version-1 record of stage 'train'"):
        read_record(tmp_path, "train", TrainOutput)
    path.write_text(json.dumps({"stage": "train", "version": 1, "records": []}), encoding="utf-8")
    with pytest.raises(ValueError, match=r"lacks field\(s\) \['checkpoints'\]"):
        read_record(tmp_path, "train", TrainOutput)
    with pytest.raises(ValueError, match="missing"):
        load_object(tmp_path, "nope.pkl")
