"""BVH files as studios write them: naming convention, length unit and up axis detected, or given."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from bvh_styles import BODY, STYLES, UNITS, expected_t_pose_zup, write_style_bvh

from manicast.data.bvh import read_bvh, write_cmu_trial_bvh
from manicast.data.bvh_conventions import (
    CONVENTIONS,
    BvhConvention,
    detect_convention,
    register_convention,
)
from manicast.data.io import read_episodes
from manicast.data.joint_maps import load_joint_map
from manicast.errors import DataError
from manicast.skeleton import REQUIRED_JOINTS

CASES = [
    ("cmu", "cmu", "y", "cmu"),
    ("lafan1", "cm", "y", "lafan1"),
    ("mixamo", "cm", "y", "mixamo"),
    ("bandai", "cm", "y", "bandai"),
    ("smpl", "m", "z", "smpl"),
    ("smpl_capitalised", "m", "y", "smpl"),
    ("cmu", "inch", "z", "cmu"),
    ("lafan1", "mm", "y", "lafan1"),
]


def _reference(tmp_path: Path) -> np.ndarray:
    path = write_style_bvh(tmp_path / "ref.bvh", "cmu", unit_m=1.0, up="y")
    return read_bvh(path, length_scale_m=1.0, up_axis="y").persons["subject"].positions


@pytest.mark.parametrize(("style", "unit", "up", "convention"), CASES)
def test_each_convention_is_detected_and_reads_the_same_body(tmp_path, style, unit, up, convention):
    path = write_style_bvh(tmp_path / f"{style}.bvh", style, unit_m=UNITS[unit], up=up)
    ep = read_bvh(path)
    meta = ep.metadata
    assert (meta["convention"], meta["length_unit"], meta["source_up_axis"]) == (convention, unit, up)
    assert meta["detected"] == ["convention", "length_unit", "up_axis"]
    assert meta["arm_length_m"] == pytest.approx(0.53, abs=1e-4)
    pos = ep.persons["subject"].positions
    expected = expected_t_pose_zup()
    for joint, point in expected.items():
        np.testing.assert_allclose(pos[0, ep.joint_names.index(joint)], point, atol=1e-4, err_msg=joint)
    np.testing.assert_allclose(pos, _reference(tmp_path), atol=1e-4)
    assert ep.rate_hz == 30.0


def test_position_channels_replace_the_offset(tmp_path):
    """Bandai writes a stale root OFFSET and position channels on every joint: the channels count."""
    path = write_style_bvh(tmp_path / "b.bvh", "bandai", unit_m=0.01)
    pos = read_bvh(path).persons["subject"].positions
    waist = pos[:, REQUIRED_JOINTS.index("WaistLBack")]
    np.testing.assert_allclose(waist[0], [0, 0, 1.0], atol=1e-6)  # not 1.0 + 0.9 m, not -4.5 m away
    np.testing.assert_allclose(np.linalg.norm(waist[-1] - waist[0]), 0.5 * 29 / 30, atol=1e-6)


def test_given_unit_up_axis_and_joint_map_override_detection(tmp_path):
    path = write_style_bvh(tmp_path / "c.bvh", "lafan1", unit_m=0.01)
    ep = read_bvh(path, length_unit="cm", up_axis="y")
    assert ep.metadata["detected"] == ["convention"] and ep.metadata["length_unit"] == "cm"
    ep = read_bvh(path, length_unit=0.01)
    assert ep.metadata["length_unit"] == "0.01 m"
    np.testing.assert_allclose(ep.persons["subject"].positions, _reference(tmp_path), atol=1e-4)
    with pytest.raises(ValueError, match="length unit"):
        read_bvh(path, length_unit="furlong")
    with pytest.raises(ValueError, match="not both"):
        read_bvh(path, length_unit="cm", length_scale_m=0.01)


def test_unknown_names_need_a_joint_map_file(tmp_path):
    style = STYLES["cmu"]
    odd = type(style)({k: f"bone_{v}" for k, v in style.names.items()})
    path = write_style_bvh(tmp_path / "odd.bvh", odd, unit_m=0.01)
    with pytest.raises(
        DataError, match=r"odd\.bvh: HIERARCHY: joint names fit no known convention.*joint-map"
    ):
        read_bvh(path)
    mapping = {
        "BackTop": "bone_Neck",
        "LShoulderBack": "bone_LeftArm",
        "RShoulderBack": "bone_RightArm",
        "LElbowOut": "bone_LeftForeArm",
        "RElbowOut": "bone_RightForeArm",
        "LWristOut": "bone_LeftHand",
        "RWristOut": "bone_RightHand",
        "WaistLBack": "bone_Hips",
        "Head": "bone_Head",
    }
    map_file = tmp_path / "map.json"
    map_file.write_text(json.dumps(mapping))
    (ep,) = read_episodes(path, joint_map=load_joint_map(map_file))
    assert ep.metadata["convention"] == "custom" and ep.metadata["length_unit"] == "cm"
    np.testing.assert_allclose(ep.persons["subject"].positions, _reference(tmp_path), atol=1e-4)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({k: v for k, v in mapping.items() if k != "LWristOut"}))
    with pytest.raises(DataError, match=r"bad\.json: joint map: lacks required joint 'LWristOut'"):
        load_joint_map(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(DataError, match="JSON object"):
        load_joint_map(bad)
    with pytest.raises(ValueError, match="joint_map applies to"):
        read_episodes(tmp_path, format="comad", joint_map=mapping)


def test_undetectable_unit_and_up_axis_name_the_file(tmp_path):
    path = write_style_bvh(tmp_path / "dm.bvh", "cmu", unit_m=0.1)  # decimetres: arm 5.3 units
    with pytest.raises(
        DataError, match=r"dm\.bvh: length unit: cannot be detected: the arm .* 5\.3 file units"
    ):
        read_bvh(path)
    assert read_bvh(path, length_unit=0.1).metadata["arm_length_m"] == pytest.approx(0.53, abs=1e-4)
    lying = {k: (p, (o[1], -o[0], o[2])) for k, (p, o) in BODY.items()}  # the body turned onto its side
    path = write_style_bvh(tmp_path / "lying.bvh", "cmu", unit_m=0.01, body=lying)
    ep = read_bvh(path)  # the trunk lies along +x in the y-up file: detected as such
    assert ep.metadata["source_up_axis"] == "x"
    tilted = {k: (p, (o[0], 0.7 * o[1] + 0.7 * o[0], o[2])) for k, (p, o) in BODY.items()}
    tilted["spine"] = ("waist", (0.18, 0.18, 0.0))
    tilted["neck"] = ("spine", (0.18, 0.18, 0.0))
    path = write_style_bvh(tmp_path / "tilted.bvh", "cmu", unit_m=0.01, body=tilted)
    with pytest.raises(DataError, match=r"tilted\.bvh: up axis: cannot be detected.*--up-axis"):
        read_bvh(path)
    assert read_bvh(path, up_axis="y").metadata["detected"] == ["convention", "length_unit"]


def test_registry_is_extendable_and_ties_are_refused(tmp_path):
    names = ["Root", "Torso", "NeckBase", "Skull", "LUpper", "LLower", "LHand", "RUpper", "RLower", "RHand"]
    with pytest.raises(DataError, match="no known convention"):
        detect_convention(names, "x.bvh")
    studio = BvhConvention(
        "studio",
        "a studio's own names",
        {
            "BackTop": ("NeckBase",),
            "LShoulderBack": ("LUpper",),
            "RShoulderBack": ("RUpper",),
            "LElbowOut": ("LLower",),
            "RElbowOut": ("RLower",),
            "LWristOut": ("LHand",),
            "RWristOut": ("RHand",),
            "WaistLBack": ("Root",),
            "Head": ("Skull",),
        },
    )
    try:
        register_convention(studio)
        assert detect_convention(names).name == "studio"
        twin = BvhConvention(
            "twin", "the same names, other joints", {**studio.joint_map, "BackTop": ("Torso",)}
        )
        register_convention(twin)
        with pytest.raises(
            DataError, match=r"x\.bvh: HIERARCHY: joint names fit conventions \['studio', 'twin'\]"
        ):
            detect_convention(names, "x.bvh")
    finally:
        CONVENTIONS.pop("studio", None)
        CONVENTIONS.pop("twin", None)
    with pytest.raises(ValueError, match="lacks 'Head'"):
        BvhConvention("broken", "", {k: v for k, v in studio.joint_map.items() if k != "Head"})


def test_cmu_bvh_reads_as_before(cmu_mocap, tmp_path):
    """CMU 01 and 03 through BVH: detected as CMU, CMU units, y up; positions as the ASF/AMC reader."""
    from manicast.data.cmu import read_cmu_trial

    for trial in ("01/01_01", "03/03_02"):
        subject = trial.split("/")[0]
        asf, amc = cmu_mocap / subject / f"{subject}.asf", cmu_mocap / f"{trial}.amc"
        if not amc.exists():
            amc = next((cmu_mocap / subject).glob("*.amc"))
        path = write_cmu_trial_bvh(asf, amc, tmp_path / f"{amc.stem}.bvh")
        ep = read_bvh(path)
        assert (ep.metadata["convention"], ep.metadata["length_unit"], ep.metadata["source_up_axis"]) == (
            "cmu",
            "cmu",
            "y",
        )
        np.testing.assert_allclose(
            ep.persons["subject"].positions, read_cmu_trial(asf, amc).persons["subject"].positions, atol=1e-4
        )


def test_json_side_files_beside_bvh_do_not_make_a_comad_directory(tmp_path):
    """Bandai Namco ships ``{"content": i, "style": j}`` beside each BVH: still a BVH directory."""
    from manicast.data.io import detect_format

    write_style_bvh(tmp_path / "dataset-1_bow_active_001.bvh", "bandai", unit_m=UNITS["cm"])
    (tmp_path / "dataset-1_bow_active_001.json").write_text('{"content": 6, "style": 11}')
    assert detect_format(tmp_path) == "bvh"
    (ep,) = read_episodes(tmp_path)
    assert ep.metadata["convention"] == "bandai"
    (tmp_path / "dataset-1_dance-long_normal_001.json").write_text('{"content": 15, "style": 0}')  # no BVH
    assert detect_format(tmp_path) == "bvh"
    (tmp_path / "other.json").write_text('{"frames": [[1, 2, 3]]}')  # not an annotation: ambiguous
    with pytest.raises(DataError, match="several formats"):
        detect_format(tmp_path)
