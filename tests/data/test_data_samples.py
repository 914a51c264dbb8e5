"""``manicast data info`` on every real sample shipped in ``tests/data/samples`` (one per format).

Each sample is read by the command a user runs first, with the joint map it needs (the Vicon C3D
fits the Plug-in Gait preset by default; the Motive CSV export is a glider, read with a user map
onto its rigid body and markers). A sample added to the directory without an entry here fails
the last test, so every shipped format stays shown to work.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from manicast.cli import main

SAMPLES = Path(__file__).parent / "samples"

#: sample -> (format, episode name, frames, rate Hz, joints, extra ``data info`` arguments)
EXPECTED: dict[str, tuple[str, str, int, float, int, tuple[str, ...]]] = {
    "Movement_trial.c3d": ("c3d", "Movement_trial", 323, 120.0, 9, ()),
    "V4_throw_003.csv": ("motive", "V4_throw_003", 354, 120.0, 8, ("--up-axis", "y")),
}
#: The glider's rigid body and markers onto the forecast joints (as in test_data_motive_csv.py).
GLIDER_MAP = {
    "BackTop": "V4Glider",
    "LShoulderBack": "Marker 001",
    "RShoulderBack": "Marker 002",
    "LElbowOut": "Marker 003",
    "RElbowOut": "Marker 004",
    "LWristOut": "Marker 005",
    "RWristOut": "Marker 005",
    "WaistLBack": "V4Glider",
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_data_info_runs_on_each_sample(name, tmp_path, capsys):
    pytest.importorskip("ezc3d")
    fmt, episode, frames, rate, joints, extra = EXPECTED[name]
    args = ["data", "info", str(SAMPLES / name), *extra]
    if name == "V4_throw_003.csv":
        map_file = tmp_path / "glider.json"
        map_file.write_text(json.dumps(GLIDER_MAP))
        args += ["--joint-map", str(map_file)]
    assert main([*args, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["episodes"]
    assert (out["format"], row["name"], row["frames"], row["rate_hz"], row["joints"]) == (
        fmt,
        episode,
        frames,
        rate,
        joints,
    )
    assert main(args) == 0  # the human-readable summary too
    assert f"{frames} (" in capsys.readouterr().out


def test_every_shipped_sample_is_covered():
    shipped = {
        p.name
        for p in SAMPLES.iterdir()
        if p.is_file() and not p.name.startswith("LICENSE") and p.suffix not in (".md", ".py")
    }
    assert shipped == set(EXPECTED)
