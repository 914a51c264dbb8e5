"""``reproduce --base``: the family fine-tuned from an imported release-layout Base, beside ours.

The release's files are not ours to ship, so the Base is a random-weight state dict in the release's
key layout (tests/forecast/test_forecast_release.py), imported with
:func:`manicast.forecast.release.import_release`.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import pytest
import torch

from manicast.forecast.release import import_release
from manicast.reproduce import FAMILY, GIVEN_FAMILY, GIVEN_PREFIX, PROFILES, reproduce, training_jobs

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_forecast_release import release_state  # noqa: E402
from test_reproduce import TINY  # noqa: E402


def test_family_from_an_imported_release_base_is_compared_with_ours(tmp_path):
    raw = tmp_path / "base_release.pt"
    torch.save(release_state(seed=4), raw)
    base = import_release(raw, "base", tmp_path / "base_imported.pt")
    profile = dataclasses.replace(
        TINY,
        seeds=2,
        given_seeds=1,
        given_plan=("manicast",),
        controls=False,
        plan_models=("cur", "manicast", GIVEN_PREFIX + "manicast"),
        name="tiny-base",
    )
    out = tmp_path / "run"
    result = reproduce(out, profile, progress=False, base=base)
    data = json.loads((out / "results.json").read_text(encoding="utf-8"))
    for task, models in data["forecasting"].items():
        for recipe in ("base", "finetuned", "manicast"):
            assert recipe in models, (task, recipe)
            assert GIVEN_PREFIX + recipe in models, (task, recipe)
            ours, given = models[recipe], models[GIVEN_PREFIX + recipe]
            assert ours.keys() == given.keys()
            assert all(v == v and v > 0 for v in given.values())  # finite, measured errors in mm
        assert data["members"][GIVEN_PREFIX + "manicast"] == 1 and data["members"]["manicast"] == 2
        pairs = data["paired"][task]
        assert {
            "given:manicast_vs_manicast",
            "given:base_vs_base",
            "given:manicast_vs_given:finetuned",
        } <= set(pairs)
        assert set(data["planning"][task]) == {"cur", "manicast", GIVEN_PREFIX + "manicast"}
    given_runs = sorted(p.name for p in (out / "runs" / "given-base" / "manicast").iterdir())
    assert given_runs == [f"seed{TINY.seed}"]  # one seed of the given family, two of ours
    report = result.report.read_text(encoding="utf-8")
    assert "Given Base" in report and "release" in report.lower()
    assert GIVEN_PREFIX + "manicast" in report
    assert "Given-Base family: 1 training seed(s) of 2" in report


def test_the_given_family_budget_is_checked_and_sized():
    with pytest.raises(ValueError, match="given_seeds"):
        dataclasses.replace(TINY, given_seeds=3)
    with pytest.raises(ValueError, match="given_plan.*'scratch'"):
        dataclasses.replace(TINY, given_plan=("scratch",))
    quick = PROFILES["quick"]
    assert quick.given_train_seeds == (quick.seed,)
    assert quick.given_planned == tuple(GIVEN_PREFIX + m for m in ("base", "finetuned", "manicast"))
    jobs = training_jobs(Path("out"), quick, controls=(), given_base=True)
    given = [j for j in jobs if j.given_base]
    assert sorted(j.recipe for j in given) == sorted(GIVEN_FAMILY)
    assert {j.seed for j in given} == {quick.seed}
    assert len(jobs) == 1 + quick.seeds * (len(FAMILY) - 1) + len(GIVEN_FAMILY)
