"""Realism statistics, generated against real (CMU, KTH), and the data generate/compare commands."""

from __future__ import annotations

import json

import numpy as np
import pytest

from manicast.cli import main
from manicast.data.episode import Episode, PersonTrack, TransitionWindow
from manicast.data.io import read_episodes
from manicast.data.synth.corpus import corpus_episode, corpus_splits
from manicast.data.synth.generate import RELEASE_SPLITS, generate_episode, participants
from manicast.data.synth.realism import compare_table, realism_statistics, transition_segments
from manicast.skeleton import REQUIRED_JOINTS

RATE = 120.0


def _moving_wrists(speed: float, seconds: float = 4.0) -> Episode:
    """Both wrists sliding along y at ``speed`` m/s, the rest of the body still."""
    n = int(seconds * RATE)
    base = np.array(
        [[0.0, 0, 1.45], [0, 0.2, 1.4], [0, -0.2, 1.4], [0, 0.25, 1.1], [0, -0.25, 1.1], [0.25, 0.25, 1.0],
         [0.25, -0.25, 1.0], [-0.1, 0.05, 1.0]]
    )  # fmt: skip
    pos = np.repeat(base[None], n, axis=0)
    pos = np.concatenate([pos, pos[:, :1] + [0.0, 0.0, 0.3]], axis=1)  # + Head
    t = np.arange(n) / RATE
    pos[:, 5:7, 0] += speed * t[:, None]
    return Episode(
        persons={"p": PersonTrack.from_positions(pos)},
        joint_names=(*REQUIRED_JOINTS, "Head"),
        rate_hz=RATE,
        transitions=[TransitionWindow(1.0, 2.0)],
    )


def test_statistics_of_a_known_motion():
    stats = realism_statistics([_moving_wrists(0.5)])
    assert stats["wrist_speed_world_p50"] == pytest.approx(0.5, rel=1e-3)
    assert stats["wrist_speed_body_p95"] == pytest.approx(0.5, rel=1e-3)
    assert stats["wrist_accel_world_p95"] < 1e-3
    assert stats["stationary_fraction_world"] == 0.0
    assert stats["upper_arm_mean"] == pytest.approx(1000 * np.hypot(0.05, 0.3))
    assert stats["upper_arm_sd_within"] == pytest.approx(0.0, abs=1e-6)
    still = realism_statistics([_moving_wrists(0.0)])
    assert still["stationary_fraction_body"] == 1.0
    rows = compare_table(stats, still, ("moving", "still"))
    assert rows[0]["statistic"] == "episodes" and rows[0]["ratio"] == 1.0
    segments = transition_segments([_moving_wrists(0.5)])
    assert len(segments) == 1 and segments[0].num_frames == int(RATE)


def test_realism_needs_data():
    with pytest.raises(ValueError, match="no observed stretch"):
        realism_statistics([_moving_wrists(0.5, seconds=0.1)])


def _within_factor_two(generated: float, real: float) -> bool:
    return 0.5 <= generated / real <= 2.0


def test_corpus_wrist_speeds_are_within_a_factor_two_of_cmu(cmu_mocap):
    real = realism_statistics(read_episodes(cmu_mocap))
    corpus = realism_statistics([corpus_episode(i, 0) for i in range(6)])
    for frame in ("world", "body"):
        for q in (50, 95):
            key = f"wrist_speed_{frame}_p{q}"
            assert _within_factor_two(corpus[key], real[key]), (key, corpus[key], real[key])
    assert 0.5 < corpus["reach_peak_speed_p50"] < 2.5  # the human range of reach peak speeds


def test_generated_handovers_are_within_a_factor_two_of_the_kth_handover(kth_handover):
    real = realism_statistics(read_episodes(kth_handover))
    people = participants(0)
    generated = realism_statistics(
        [generate_episode("handover", i, people, 0).episode for i in RELEASE_SPLITS["handover"]["test"]]
    )
    for frame in ("world", "body"):
        for q in (50, 95):
            key = f"wrist_speed_{frame}_p{q}"
            assert _within_factor_two(generated[key], real[key]), (key, generated[key], real[key])


def test_corpus_episodes_are_single_people_of_varied_size():
    eps = [corpus_episode(i, 1, duration_s=5.0) for i in range(3)]
    assert all(len(ep.persons) == 1 and ep.task == "corpus" and ep.num_frames == 600 for ep in eps)
    heights = {ep.metadata["height_m"] for ep in eps}
    assert len(heights) == 3
    assert corpus_splits(40).count("val") == 2 and corpus_splits(40).count("test") == 2
    assert corpus_splits(2) == ["train", "train"]


def test_generate_corpus_and_compare_commands(tmp_path, kth_handover, capsys):
    assert main(["data", "generate-corpus", "--out", str(tmp_path / "corpus"), "--hours", "0.005"]) == 0
    assert "1 corpus episodes" in capsys.readouterr().out
    corpus = read_episodes(tmp_path / "corpus")
    assert len(corpus) == 1 and corpus[0].duration_s == pytest.approx(18.0)
    code = main(
        ["data", "compare", str(tmp_path / "corpus"), str(kth_handover), "--json", "--transitions-only"]
    )
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    rows = {r["statistic"]: r for r in report["rows"]}
    assert rows["episodes"][report["names"][0]] == 1 and rows["episodes"][report["names"][1]] == 1
    assert rows["wrist_speed_world_p95"]["ratio"] > 0
    fc = report["forecastability"]
    assert set(fc) == set(report["names"])
    assert set(fc[report["names"][0]]) == {"all", "corpus"}  # all episodes, then per task
    kth = fc[report["names"][1]]["all"]
    assert 0.0 <= kth["onset_auc_all"] <= 1.0 and kth["cur_ade_all_mm"] > 0
    persistence = report["persistence"]
    assert set(persistence) == set(report["names"])
    kth_p = persistence[report["names"][1]]
    assert kth_p["persistence_locomotion_samples"] == 0 and kth_p["persistence_locomotion_1000ms"] is None
    assert -1.0 < kth_p["persistence_in_place_1000ms"] < 1.0 and kth_p["persistence_in_place_samples"] > 0
    assert main(["data", "compare", str(tmp_path / "corpus"), str(kth_handover)]) == 0
    out = capsys.readouterr().out
    assert "wrist_speed_body_p50" in out and "onset_auc_trunk_still" in out and "cvm_fde_wrists_mm" in out
    assert "persistence_in_place_280ms" in out and "in_place_reversal_share" in out
    assert main(["data", "compare", str(tmp_path / "corpus"), str(kth_handover), "--task", "cooking"]) == 1
    assert "no episodes of this task" in capsys.readouterr().err
