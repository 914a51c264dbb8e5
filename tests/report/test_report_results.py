"""results.json sections, the paired table of the report, and the job list of ``reproduce --base``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from _forecast_data import reaching_episode
from manicast.data.windows import WindowConfig, make_window_set
from manicast.forecast.baselines import ConstantVelocity, CurrentPose
from manicast.forecast.evaluate import evaluate
from manicast.forecast.metrics import METRICS, BootstrapConfig
from manicast.report.builder import paired_markdown
from manicast.report.observations import observation_verdicts
from manicast.report.results import build_results, pair_key
from manicast.reproduce import GIVEN_PREFIX, PROFILES, training_jobs


class _Renamed(CurrentPose):
    def __init__(self, name: str, dx: float = 0.0) -> None:
        super().__init__()
        self.name, self.dx = name, dx

    def forecast(self, history: np.ndarray) -> np.ndarray:
        out = super().forecast(history).copy()
        out[..., 0] += self.dx
        return out


@pytest.fixture(scope="module")
def result():
    eps = [
        reaching_episode(0, "handover"),
        reaching_episode(1, "handover"),
        reaching_episode(2, "reactive_stirring"),
        reaching_episode(3, "reactive_stirring"),
        reaching_episode(4, "table_setting"),
    ]
    ws = make_window_set(eps, WindowConfig(stride=3))
    ws.is_transition[ws.task == "table_setting"] = True  # annotated as all transition, as in CoMaD
    models = [CurrentPose(), ConstantVelocity(), _Renamed("finetuned", 0.02), _Renamed("manicast", 0.01)]
    return evaluate(models, ws, bootstrap=BootstrapConfig(resamples=300))


def test_results_schema_and_table_setting_t_values(result):
    verdicts = observation_verdicts({}, result.to_dict())
    data = build_results(result, {}, verdicts, seed=5)
    assert set(data["forecasting"]) == {"handover", "reactive_stirring", "table_setting"}
    for task, by_model in data["forecasting"].items():
        assert set(by_model) == {"cur", "cvm", "finetuned", "manicast"}
        assert all(set(v) == set(METRICS) for v in by_model.values()), task
    ts = data["forecasting"]["table_setting"]["cur"]
    assert ts["t_wrists_fde"] == ts["wrists_fde"]  # every window is a transition window
    cell = data["paired"]["handover"][pair_key("manicast", "finetuned")]["t_wrists_fde"]
    assert cell["diff"] < 0 and cell["ci95"][1] < 0 and cell["episodes"] == 2  # 1 cm closer everywhere
    assert pair_key("manicast-random", "finetuned") not in data["paired"]["handover"]  # absent model
    assert data["planning"] == {} and data["seed"] == 5
    assert data["observations"]["O1"]["holds"] is False  # no planning table: cannot be checked
    assert "cannot be checked" in data["observations"]["O1"]["why"]
    # O4 on the paired intervals: ManiCast is 1 cm closer on every window of stirring and handover.
    o4 = observation_verdicts({}, result.to_dict(), data["paired"])["O4"]
    assert o4["holds"] is True and "stirring -" in o4["why"]


def test_paired_markdown_marks_intervals_that_exclude_zero(result):
    data = build_results(result, {}, {})
    text = paired_markdown(data["paired"])
    assert "### Handover" in text and "| ManiCast - FineTuned |" in text
    row = next(line for line in text.splitlines() if line.startswith("| ManiCast - FineTuned"))
    assert row.count("**") >= 2
    one = {
        "handover": {
            "manicast_vs_finetuned": {"wrists_fde": {"diff": -1.0, "ci95": [-1.0, -1.0], "episodes": 1}}
        }
    }
    assert "1 episode: no interval" in paired_markdown(one, columns=("wrists_fde",))


def test_given_base_jobs_fine_tune_the_family_from_it():
    jobs = training_jobs(Path("/tmp/x"), PROFILES["quick"], [], given_base=True)
    given = [j for j in jobs if j.given_base]
    assert {j.name for j in given} == {
        GIVEN_PREFIX + r for r in ("finetuned", "manicast-t", "manicast", "manicast-w")
    }
    assert all(j.needs_base for j in given) and len(given) == 4 * len(PROFILES["quick"].given_train_seeds)
    plain = training_jobs(Path("/tmp/x"), PROFILES["quick"], ["manicast-random"])
    assert not any(j.given_base for j in plain)
    assert [j.name for j in plain].count("base") == 1
    assert sum(j.name == "manicast-random" for j in plain) == PROFILES["quick"].seeds
