"""The read_episodes dispatcher: format detection for files and directories, and one reader per format."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from test_data_comad import assert_same_episode, make_episode

from manicast.data.comad import read_comad_directory, write_comad_directory, write_comad_episode
from manicast.data.io import FORMATS, detect_format, read_episodes
from manicast.errors import DataError
from manicast.skeleton import REQUIRED_JOINTS


@pytest.fixture
def comad_dir(tmp_path):
    episodes = [
        make_episode(1.0, name="handover_0"),
        make_episode(1.0, name="handover_1", split="test", seed=1),
    ]
    write_comad_directory(episodes, tmp_path / "comad")
    return tmp_path / "comad"


def test_comad_file_and_directories(comad_dir, tmp_path):
    assert detect_format(comad_dir) == "comad"
    assert detect_format(comad_dir / "handover") == "comad"  # one task's directory
    assert detect_format(comad_dir / "handover" / "test" / "handover_1.json") == "comad"
    flat = tmp_path / "flat"
    flat.mkdir()
    shutil.copy(comad_dir / "handover" / "test" / "handover_1.json", flat)
    assert detect_format(flat) == "comad"
    for got, want in zip(read_episodes(comad_dir), read_comad_directory(comad_dir), strict=True):
        assert_same_episode(got, want)
    (one,) = read_episodes(comad_dir / "handover" / "test" / "handover_1.json")
    assert (one.name, one.metadata["split"]) == ("handover_1", "test")


def test_comad_up_axis_option(tmp_path):
    ep = make_episode(1.0, split=None)
    path = write_comad_episode(ep, tmp_path / "handover_0.json", up_axis="y")
    (back,) = read_episodes(path, up_axis="y")
    seen = ~ep.persons["Kushal"].missing
    np.testing.assert_array_equal(
        back.persons["Kushal"].positions[seen], ep.persons["Kushal"].positions[seen]
    )


def test_cmu_trial_and_directory(cmu_mocap, tmp_path):
    trial = tmp_path / "03"
    trial.mkdir()
    shutil.copy(cmu_mocap / "03" / "03.asf", trial)
    shutil.copy(cmu_mocap / "03" / "03_02.amc", trial)
    assert detect_format(trial / "03_02.amc") == "cmu"
    assert detect_format(tmp_path) == "cmu"  # .amc found below
    (episode,) = read_episodes(trial / "03_02.amc")
    assert set(REQUIRED_JOINTS) <= set(episode.joint_names) and episode.rate_hz == 120.0
    (same,) = read_episodes(tmp_path)
    np.testing.assert_array_equal(same.persons["subject"].positions, episode.persons["subject"].positions)
    with pytest.raises(DataError, match=r"03.asf: format: an ASF skeleton holds no motion"):
        detect_format(trial / "03.asf")
    with pytest.raises(ValueError, match="up_axis applies to"):
        read_episodes(trial / "03_02.amc", up_axis="y")


def test_bvh_file_and_directory(cmu_mocap, tmp_path):
    from manicast.data.bvh import write_cmu_trial_bvh

    path = write_cmu_trial_bvh(
        cmu_mocap / "03" / "03.asf", cmu_mocap / "03" / "03_02.amc", tmp_path / "03_02.bvh"
    )
    assert detect_format(path) == "bvh" and detect_format(tmp_path) == "bvh"
    (episode,) = read_episodes(path)
    assert episode.num_frames == 365 and set(REQUIRED_JOINTS) <= set(episode.joint_names)
    (from_dir,) = read_episodes(tmp_path)
    np.testing.assert_array_equal(from_dir.persons["subject"].positions, episode.persons["subject"].positions)


def test_amass_needs_a_skeleton(tmp_path):
    from manicast.data.amass import save_smpl_skeleton

    rng = np.random.default_rng(0)
    (tmp_path / "skeleton").mkdir()
    skeleton = save_smpl_skeleton(tmp_path / "skeleton" / "smpl_skeleton.npz", rng.normal(0, 0.3, (22, 3)))
    motion = tmp_path / "motion" / "walk_poses.npz"
    motion.parent.mkdir()
    np.savez(
        motion, poses=rng.normal(0, 0.1, (30, 66)), trans=np.zeros((30, 3)), mocap_framerate=np.array(120.0)
    )
    assert detect_format(motion) == "amass" and detect_format(motion.parent) == "amass"
    with pytest.raises(DataError, match=r"walk_poses.npz: smpl_skeleton: AMASS motion needs a SMPL skeleton"):
        read_episodes(motion)
    (episode,) = read_episodes(motion, smpl_skeleton=skeleton)
    assert episode.num_frames == 30 and set(REQUIRED_JOINTS) <= set(episode.joint_names)
    assert len(read_episodes(motion.parent, smpl_skeleton=skeleton)) == 1
    with pytest.raises(ValueError, match="smpl_skeleton applies to AMASS only"):
        read_episodes(tmp_path, format="comad", smpl_skeleton=skeleton)


def test_optitrack_directory(kth_handover):
    assert detect_format(kth_handover) == "optitrack"
    (episode,) = read_episodes(kth_handover)
    assert sorted(episode.persons) == ["giver", "taker"] and episode.num_frames == 801
    assert "baton" in episode.objects
    with pytest.raises(
        DataError, match="giver_hip_pose_saved.csv: format: an OptiTrack recording is a directory"
    ):
        detect_format(kth_handover / "giver_hip_pose_saved.csv")


def test_unknown_and_ambiguous(tmp_path, comad_dir):
    with pytest.raises(DataError, match=r"nope: path: does not exist"):
        detect_format(tmp_path / "nope")
    notes = tmp_path / "notes.txt"
    notes.write_text("hello")
    with pytest.raises(DataError, match=r"notes.txt: format: unknown file type.*'.txt'"):
        read_episodes(notes)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataError, match=r"empty: format: no supported motion"):
        read_episodes(empty)
    with pytest.raises(DataError, match=r"handover_transitions.json: format: a CoMaD annotation file"):
        detect_format(comad_dir / "handover" / "handover_transitions.json")
    (comad_dir / "extra.bvh").write_text("HIERARCHY\n")
    with pytest.raises(DataError, match=r"several formats.*'comad', 'bvh'"):
        detect_format(comad_dir)
    assert len(read_episodes(comad_dir, format="comad")) == 2  # forcing the format resolves it
    with pytest.raises(ValueError, match="format must be one of"):
        read_episodes(comad_dir, format="fbx")
    assert set(FORMATS) == {"comad", "cmu", "bvh", "amass", "optitrack", "c3d", "motive"}
