"""The redesign changes no number: ``eval plan`` and a tiny ``reproduce`` against values saved before it.

The golden files in ``tests/golden/`` were written by the code at commit 820516a (before the issue-10
redesign). A change that is meant to change a number regenerates them on purpose:
``MANICAST_REGEN_GOLDEN=1 python -m pytest tests/test_behaviour_unchanged.py tests/reproduce``
and says so in its commit message.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from manicast.cli import main
from manicast.data.synth.generate import generate_dataset

GOLDEN = Path(__file__).parent / "golden"
REGEN = os.environ.get("MANICAST_REGEN_GOLDEN") == "1"
TASKS = ("stirring", "handover", "table_setting")


def assert_close(got, want, path: str = "") -> None:
    """Nested dicts/lists of numbers equal to 1e-6 relative (or 1e-9 absolute); None and strings exactly."""
    if isinstance(want, dict):
        assert isinstance(got, dict), f"{path}: {got!r} is not a mapping"
        assert set(got) == set(want), f"{path}: keys {sorted(got)} != {sorted(want)}"
        for key in want:
            assert_close(got[key], want[key], f"{path}.{key}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), f"{path}: length {len(got)} != {len(want)}"
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            assert_close(g, w, f"{path}[{i}]")
    elif isinstance(want, float) and not isinstance(want, bool):
        assert isinstance(got, (int, float)), f"{path}: {got!r} is not a number"
        assert math.isclose(got, want, rel_tol=1e-6, abs_tol=1e-9), f"{path}: {got!r} != {want!r}"
    else:
        assert got == want, f"{path}: {got!r} != {want!r}"


def check_golden(name: str, values: dict) -> None:
    """Compare ``values`` with ``tests/golden/<name>.json`` (or write it when regenerating)."""
    path = GOLDEN / f"{name}.json"
    values = json.loads(json.dumps(values))  # the same float/list normal form as the saved file
    if REGEN:
        path.write_text(json.dumps(values, indent=1, sort_keys=True) + "\n", encoding="utf-8")
        return
    assert path.is_file(), f"{path} is missing; see this module's docstring"
    assert_close(values, json.loads(path.read_text(encoding="utf-8")), name)


def recording_summary(directory: Path) -> dict:
    """Per recording: the arm's last joint angles and mean joint angles, the mode sequence's sum."""
    summary = {}
    for file in sorted(directory.rglob("*.npz")):
        with np.load(file, allow_pickle=False) as rec:
            summary[str(file.relative_to(directory))] = {
                "steps": int(rec["q"].shape[0]),
                "q_last": [float(v) for v in rec["q"][-1]],
                "q_mean": [float(v) for v in rec["q"].mean(axis=0)],
                "mode_sum": int(rec["mode"].sum()),
                "cost_sum": float(rec["cost"].sum()),
            }
    return summary


@pytest.fixture(scope="module")
def quick_data(tmp_path_factory):
    data = tmp_path_factory.mktemp("golden") / "comad"
    generate_dataset(data, seed=0, quick=True)
    return data


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_eval_plan_numbers_unchanged(task, quick_data, tmp_path, capsys):
    out = tmp_path / "plan"
    args = ["eval", "plan", "--data", str(quick_data), "--task", task, "--forecasters", "cvm,fut"]
    args += ["--particles", "16", "--segments", "events", "--out", str(out), "--json", "--no-progress"]
    assert main(args) == 0
    table = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    check_golden(f"eval_plan_{task}", {"table": table, "recordings": recording_summary(out / "recordings")})
