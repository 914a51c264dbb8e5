"""``manicast data info``: the numbers of a small written episode, human and JSON output, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_data_comad import make_episode

from manicast.cli import main
from manicast.data.comad import write_comad_directory
from manicast.data.episode import TransitionWindow
from manicast.skeleton import COMAD_MARKERS

SECONDS = 10.0
MISSING_FRAMES = range(100, 220)  # LWristOut of Kushal unseen for 1 s


@pytest.fixture
def episode_dir(tmp_path):
    ep = make_episode(
        SECONDS,
        name="handover_7",
        missing_rate=0.0,
        transitions=[TransitionWindow(1.0, 3.0), TransitionWindow(2.0, 4.0)],  # overlapping, as annotated
    )
    kushal = ep.persons["Kushal"]
    wrist = COMAD_MARKERS.index("LWristOut")
    kushal.missing[MISSING_FRAMES, wrist] = True
    kushal.positions[MISSING_FRAMES, wrist] = 0.0
    write_comad_directory([ep, make_episode(2.0, name="handover_8", split="val", seed=5)], tmp_path)
    return tmp_path


def expected_windows() -> tuple[int, int, int]:
    """Windows, transition windows and dropped windows over both persons, counted by hand."""
    frames = int(SECONDS * 120)
    idx = np.round(np.linspace(0, frames - 1, round(frames * 25 / 120))).astype(int)  # 250 model frames
    starts = range(len(idx) - 35 + 1)
    touched = {k for k, i in enumerate(idx) if i in MISSING_FRAMES}
    dropped = [s for s in starts if touched & set(range(s, s + 35))]
    transition = {s for s in starts for a, b in ((25, 75), (50, 100)) if s >= a - 10 and s + 34 <= b}
    windows = 2 * len(starts) - len(dropped)
    return windows, 2 * len(transition) - len(transition & set(dropped)), len(dropped)


def test_info_json_numbers(episode_dir, capsys):
    path = episode_dir / "handover" / "train" / "handover_7.json"
    assert main(["data", "info", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["format"] == "comad" and len(out["episodes"]) == 1
    ep = out["episodes"][0]
    assert ep["persons"] == ["Kushal", "Prithwish"] and ep["reaching_person"] == "Kushal"
    assert (ep["frames"], ep["duration_s"], ep["rate_hz"], ep["joints"]) == (1200, 10.0, 120.0, 25)
    assert ep["missing_percent"] == pytest.approx(100 * 120 / (2 * 1200 * 25))
    assert ep["window_joints_missing_percent"] == pytest.approx(100 * 120 / (2 * 1200 * 8))
    assert (ep["transition_windows"], ep["transition_s"]) == (2, 4.0)
    assert ep["transition_frames_percent"] == pytest.approx(100 * 361 / 1200)  # frames 120..480 (1 s..4 s)
    windows, transition, dropped = expected_windows()
    assert (ep["windows"], ep["transition_model_windows"], ep["dropped_missing"]) == (
        windows,
        transition,
        dropped,
    )
    assert ep["model_rate_hz"] == 25.0 and ep["split"] == "train" and ep["task"] == "handover"
    assert out["total"]["frames"] == 1200 and out["total"]["windows"] == windows


def test_info_directory_table_and_totals(episode_dir, capsys):
    assert main(["data", "info", str(episode_dir), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [e["name"] for e in out["episodes"]] == ["handover_7", "handover_8"]
    total = out["total"]
    assert (total["episodes"], total["frames"], total["duration_s"]) == (2, 1440, 12.0)
    assert total["transition_windows"] == 3 and total["rate_hz"] == [120.0]
    assert total["windows"] == sum(e["windows"] for e in out["episodes"])
    assert main(["data", "info", str(episode_dir)]) == 0
    text = capsys.readouterr().out
    assert "(comad, 2 episodes)" in text and "total (2)" in text
    row = next(line for line in text.splitlines() if line.startswith("handover_7"))
    assert row.split()[:6] == ["handover_7", "handover", "train", "2", "1200", "10.0"]


def test_info_single_episode_text(episode_dir, capsys):
    assert main(["data", "info", str(episode_dir / "handover" / "train" / "handover_7.json")]) == 0
    text = capsys.readouterr().out
    assert "Kushal, Prithwish (reaching: Kushal)" in text
    assert "1200 (10.00 s at 120 Hz)" in text
    assert "2, 4.00 s, 30.1 % of frames" in text
    assert f"windows at 25 Hz    {expected_windows()[0]} " in text


def test_info_bad_input_is_one_line(tmp_path, capsys):
    bad = tmp_path / "handover_0.json"
    bad.write_text('{"Kushal": [[[0, 0, 1]]]}')
    assert main(["data", "info", str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("manicast: error:") and "handover_0.json" in err and "'Kushal' frame 0" in err
    assert len(err.splitlines()) == 1


def test_info_reports_how_bvh_files_were_read(tmp_path, capsys):
    from bvh_styles import UNITS, write_style_bvh

    corpus = tmp_path / "studio"
    corpus.mkdir()
    write_style_bvh(corpus / "take_bandai.bvh", "bandai", unit_m=UNITS["cm"])
    write_style_bvh(corpus / "take_smpl.bvh", "smpl", unit_m=UNITS["m"], up="z")
    assert main(["data", "info", str(corpus / "take_bandai.bvh")]) == 0
    text = capsys.readouterr().out
    assert (
        "read as             bandai joint names (detected), cm (detected: arm 0.530 m), y up (detected)"
        in text
    )
    assert main(["data", "info", str(corpus), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [e["reading"]["convention"] for e in out["episodes"]] == ["bandai", "smpl"]
    assert sorted((r["convention"], r["length_unit"], r["up_axis"]) for r in out["total"]["readings"]) == [
        ("bandai", "cm", "y"),
        ("smpl", "m", "z"),
    ]
    assert main(["data", "info", str(corpus)]) == 0
    assert "read as: smpl joint names (detected), m (detected: arm 0.530 m), z up (detected): 1 episode" in (
        capsys.readouterr().out
    )
    assert (
        main(["data", "info", str(corpus / "take_bandai.bvh"), "--length-unit", "m", "--up-axis", "y"]) == 1
    )
    assert "position beyond 100 m" in capsys.readouterr().err  # centimetres read as metres
    mapping = tmp_path / "map.json"
    mapping.write_text('{"BackTop": "Neck"}')
    assert main(["data", "info", str(corpus), "--joint-map", str(mapping)]) == 1
    err = capsys.readouterr().err
    assert "map.json: joint map: lacks required joint 'LShoulderBack'" in err
    assert main(["data", "info", str(corpus), "--length-unit", "furlong"]) == 2
