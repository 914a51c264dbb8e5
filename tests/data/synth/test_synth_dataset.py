"""The generated dataset: layout, CoMaD round trip, determinism, plausibility, annotations, hardness."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from manicast import world
from manicast.cli import main
from manicast.data.comad import read_comad_directory, read_splits_file
from manicast.data.synth.body import elbow_angles, torso_penetration
from manicast.data.synth.generate import (
    RELEASE_SPLITS,
    generate_dataset,
    generate_episode,
    generate_episodes,
    participants,
)
from manicast.data.synth.mocap import WRITE_DECIMALS
from manicast.data.synth.realism import transition_hardness
from manicast.skeleton import COMAD_MARKER_INDEX as M
from manicast.skeleton import COMAD_MARKERS

SEED = 3


@pytest.fixture(scope="module")
def generated():
    return generate_episodes(SEED, quick=True)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """The quick dataset written by ``manicast data generate --quick``."""
    root = tmp_path_factory.mktemp("synth") / "comad"
    assert main(["data", "generate", "--out", str(root), "--quick", "--seed", str(SEED)]) == 0
    return root, json.loads((root / "synth" / "summary.json").read_text())


@pytest.fixture(scope="module")
def test_split():
    """The release's test split at full scale (2 stirring, 3 handover, 2 table-setting episodes)."""
    people = participants(0)
    return [
        generate_episode(task, i, people, 0)
        for task in ("reactive_stirring", "handover", "table_setting")
        for i in RELEASE_SPLITS[task]["test"]
    ]


def test_layout_is_the_release_layout(written):
    root, summary = written
    for task in ("reactive_stirring", "handover", "table_setting"):
        for split, count in (("train", 2), ("val", 1), ("test", 1)):
            files = sorted((root / task / split).glob("*.json"))
            assert len(files) == count
            assert all(f.stem.startswith(f"{task}_") for f in files)
    assert (root / "handover" / "handover_transitions.json").is_file()
    assert (root / "reactive_stirring" / "reactive_stirring_transitions.json").is_file()
    meta = json.loads((root / "reactive_stirring" / "reactive_stirring_metadata.json").read_text())
    assert set(next(iter(meta.values()))) == {"reaching_human"}
    assert not (root / "table_setting" / "table_setting_transitions.json").exists()
    lines = (root / "splits.txt").read_text().splitlines()
    assert len(lines) == 12 and all(line.startswith("data/comad_data/") for line in lines)
    assert summary["seed"] == SEED and len(summary["episodes"]) == 12
    assert summary["tasks"]["handover"]["episodes"] == 4
    assert 0.0 < summary["tasks"]["reactive_stirring"]["transition_fraction"] < 0.6


def test_written_files_read_back_with_the_comad_reader(written, generated):
    root, _ = written
    episodes = {ep.name: ep for ep in read_comad_directory(root)}
    assert len(episodes) == 12
    for g in generated:
        mem, disk = g.episode, episodes[g.episode.name]
        assert disk.task == mem.task and disk.metadata["split"] == mem.metadata["split"]
        assert disk.reaching_person == mem.reaching_person
        assert disk.person_names == mem.person_names and disk.joint_names == COMAD_MARKERS
        got = [t for w in disk.transitions for t in (w.start_s, w.end_s)]
        assert got == pytest.approx([t for w in mem.transitions for t in (w.start_s, w.end_s)])
        for name, track in mem.persons.items():
            np.testing.assert_array_equal(disk.persons[name].missing, track.missing)
            np.testing.assert_allclose(
                disk.persons[name].positions, track.positions, atol=0.6 * 10**-WRITE_DECIMALS
            )
        if mem.task == "handover":
            assert disk.metadata["direction"] in ("ltr", "rtl")
        if mem.task == "table_setting":
            assert disk.metadata["all_transition"] and disk.reaching_person is None


def test_release_split_table_matches_the_real_splits_file(comad_annotations):
    real = read_splits_file(comad_annotations / "splits.txt")
    for task, splits in RELEASE_SPLITS.items():
        for split, indices in splits.items():
            assert sorted(int(f.rsplit("_", 1)[1][:-5]) for f in real[task][split]) == sorted(indices)


def test_generation_is_deterministic_for_a_seed(generated):
    again = generate_episodes(SEED, quick=True, tasks=("handover",))
    first = [g for g in generated if g.episode.task == "handover"]
    for a, b in zip(first, again, strict=True):
        for name in a.episode.persons:
            np.testing.assert_array_equal(
                a.episode.persons[name].positions, b.episode.persons[name].positions
            )
    other = generate_episodes(SEED + 1, quick=True, tasks=("handover",))
    assert not np.array_equal(
        next(iter(first[0].episode.persons.values())).positions,
        next(iter(other[0].episode.persons.values())).positions,
    )


def test_people_are_plausible_in_every_episode(generated):
    people = {p.name: p for p in participants(SEED)}
    assert len(people) == 2 and all(1.55 <= p.body.height <= 1.95 for p in people.values())
    assert any(t.missing.any() for g in generated for t in g.episode.persons.values())  # dropouts exist
    for g in generated:
        ep = g.episode
        assert set(ep.persons) == set(people)
        for name, track in ep.persons.items():
            observed = track.positions[~track.missing]
            assert np.isfinite(observed).all()
            assert track.missing.mean() < 0.05  # and are rare
            sk, body = g.skeletons[name], people[name].body
            j = sk.joints
            for side in "LR":
                upper = np.linalg.norm(j[f"{side}shoulder"] - j[f"{side}elbow"], axis=-1)
                fore = np.linalg.norm(j[f"{side}elbow"] - j[f"{side}wrist"], axis=-1)
                assert upper.std() < 1e-3 and fore.std() < 1e-3  # rigid bones (< 1 mm)
                reach = np.linalg.norm(j[f"{side}wrist"] - j[f"{side}shoulder"], axis=-1)
                assert reach.max() <= body.arm_length
            assert max(a.max() for a in elbow_angles(sk).values()) < np.deg2rad(178.0)
            points = np.stack([j["Lwrist"], j["Rwrist"], j["Lelbow"], j["Relbow"]], axis=1)
            assert not torso_penetration(body, sk, points).any()
            assert sk.reach_clamped.mean() < 0.05
            clean = g.clean_markers[name]
            assert (clean[:, :, 2] > 0.5).all()  # upper-body markers, standing
            noise = np.linalg.norm(track.positions - clean, axis=-1)[~track.missing]
            assert 0.0005 < float(np.sqrt(np.mean(noise**2))) < 0.003  # 1-2 mm of marker noise


def test_annotations_look_like_the_release(generated):
    for g in generated:
        ep = g.episode
        if ep.task == "table_setting":
            assert len(ep.transitions) == 1 and ep.transitions[0].start_s == 0.0
            assert ep.transitions[0].end_s == pytest.approx(ep.duration_s)
            continue
        assert ep.transitions, ep.name
        for w in ep.transitions:
            assert float(w.start_s).is_integer() and float(w.end_s).is_integer()  # whole seconds
            assert 0 <= w.start_s < w.end_s <= math.floor(ep.duration_s)
        assert 0.1 < ep.transition_mask().mean() < 0.6


def test_stirring_reaches_enter_the_pot_only_in_transitions(generated):
    for g in (g for g in generated if g.episode.task == "reactive_stirring"):
        ep = g.episode
        wrists = g.clean_markers[ep.reaching_person][:, [M["LWristOut"], M["RWristOut"]], 0].max(axis=1)
        near = wrists >= world.NEAR_POT_X
        inside = ep.transition_mask()
        assert near[inside].any()
        assert near[~inside].mean() < 0.02  # near the pot (x >= 0.4 m) almost only inside the windows
        for ev in (e for e in g.events if e["kind"] == "pot_reach"):
            i = int(round(0.5 * (ev["arrive_s"] + ev["leave_s"]) * 120))
            assert wrists[i] >= world.NEAR_POT_X
        stirrer = next(n for n in ep.persons if n != ep.reaching_person)
        sk = g.skeletons[stirrer]
        horiz = np.linalg.norm((sk.joints["Rwrist"] - sk.joints["Rshoulder"])[:, :2], axis=-1)
        horiz = np.minimum(
            horiz, np.linalg.norm((sk.joints["Lwrist"] - sk.joints["Lshoulder"])[:, :2], axis=-1)
        )
        assert np.median(horiz) < 0.7  # the stirring circle lies within the partner's reach


def test_full_scale_test_split_statistics_and_hardness(test_split):
    stir = [g.episode for g in test_split if g.episode.task == "reactive_stirring"]
    hand = [g.episode for g in test_split if g.episode.task == "handover"]
    for eps, (low, high) in ((stir, (2.0, 10.0)), (hand, (3.0, 9.0))):
        for ep in eps:
            assert 30.0 <= ep.duration_s <= 60.0
            assert 2 <= len(ep.transitions) <= 5
            assert all(low <= w.duration_s <= high for w in ep.transitions)
            assert 0.15 < ep.transition_mask().mean() < 0.5
    for eps in (stir, hand):
        hardness = transition_hardness(eps)
        assert hardness.ratio >= 1.5, hardness  # CUR's wrist error at 1 s: >= 1.5x inside transitions
        assert transition_hardness(eps, reaching_only=True).ratio >= 1.5


def test_generate_refuses_a_directory_with_other_episodes(tmp_path):
    foreign = tmp_path / "handover" / "train" / "handover_0.json"
    foreign.parent.mkdir(parents=True)
    foreign.write_text('{"someone": []}')
    with pytest.raises(ValueError, match="not generated here"):
        generate_dataset(tmp_path, seed=0, quick=True)
    assert foreign.read_text() == '{"someone": []}'
