"""CMU ASF/AMC reader: real trials (subjects 01, 03), a closed-form skeleton, and bad input."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from manicast.data.cmu import (
    CMU_LENGTH_TO_METRES,
    parse_amc,
    parse_asf,
    read_cmu_directory,
    read_cmu_trial,
)
from manicast.errors import DataError
from manicast.skeleton import FORECAST_BONES, REQUIRED_JOINTS

# A tiny skeleton along the axes (y up): thorax up, clavicles/arms along +-x. Unit = 0.1 m.
TOY_ASF = """\
# toy skeleton
:version 1.10
:name TOY
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name thorax
     direction 0 1 0
     length 10
     axis 0 0 0 XYZ
    dof rx ry rz
  end
  begin
     id 2
     name upperneck
     direction 0 1 0
     length 2
     axis 0 0 0 XYZ
  end
  begin
     id 3
     name lclavicle
     direction 1 0 0
     length 3
     axis 0 0 0 XYZ
  end
  begin
     id 4
     name lhumerus
     direction 1 0 0
     length 5
     axis 0 0 90 XYZ
    dof rx
    limits (-180 180)
  end
  begin
     id 5
     name lradius
     direction 1 0 0
     length 4
     axis 0 0 90 XYZ
  end
  begin
     id 6
     name rclavicle
     direction -1 0 0
     length 3
     axis 0 0 0 XYZ
  end
  begin
     id 7
     name rhumerus
     direction -1 0 0
     length 5
     axis 0 0 0 XYZ
    dof rx ry rz
  end
  begin
     id 8
     name rradius
     direction -1 0 0
     length 4
     axis 0 0 0 XYZ
  end
:hierarchy
  begin
    root thorax
    thorax upperneck lclavicle rclavicle
    lclavicle lhumerus
    lhumerus lradius
    rclavicle rhumerus
    rhumerus rradius
  end
"""

# Frame 1: rest pose, root 10 units up. Frame 2: lhumerus rx=90 about its local x, which the axis
# (Rz 90) turns into the world y axis; rhumerus rx=90 then rz=90 (x applied first). Frame 3: the
# root turned 90 degrees about y and moved.
TOY_AMC = """\
:FULLY-SPECIFIED
:DEGREES
1
root 0 10 0 0 0 0
thorax 0 0 0
lhumerus 0
rhumerus 0 0 0
2
root 0 10 0 0 0 0
thorax 0 0 0
lhumerus 90
rhumerus 90 0 90
3
root 5 10 -2 0 90 0
thorax 0 0 0
lhumerus 0
rhumerus 0 0 0
"""


def _cmu_to_zup(p: np.ndarray) -> np.ndarray:
    """The documented mapping (x, y, z)_cmu -> (x, -z, y)."""
    p = np.asarray(p, dtype=np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


@pytest.fixture
def toy(tmp_path: Path) -> tuple[Path, Path]:
    asf = tmp_path / "toy.asf"
    amc = tmp_path / "toy_01.amc"
    asf.write_text(TOY_ASF)
    amc.write_text(TOY_AMC)
    return asf, amc


def _joint(episode, name: str) -> np.ndarray:
    return episode.persons["subject"].positions[:, episode.joint_names.index(name)].astype(np.float64)


def test_toy_skeleton_closed_form(toy: tuple[Path, Path]) -> None:
    asf, amc = toy
    ep = read_cmu_trial(asf, amc, length_scale_m=0.1)
    assert ep.joint_names[:8] == REQUIRED_JOINTS
    assert ep.num_frames == 3 and ep.rate_hz == 120.0
    # ASF frame (y up), metres.
    expected = {
        "WaistLBack": [[0, 1, 0], [0, 1, 0], [0.5, 1, -0.2]],
        "BackTop": [[0, 2, 0], [0, 2, 0], [0.5, 2, -0.2]],
        "Head": [[0, 2.2, 0], [0, 2.2, 0], [0.5, 2.2, -0.2]],
        "LShoulderBack": [[0.3, 2, 0], [0.3, 2, 0], [0.5, 2, -0.5]],
        # lhumerus turned +90 about world y: +x becomes -z.
        "LElbowOut": [[0.8, 2, 0], [0.3, 2, -0.5], [0.5, 2, -1.0]],
        "LWristOut": [[1.2, 2, 0], [0.3, 2, -0.9], [0.5, 2, -1.4]],
        "RShoulderBack": [[-0.3, 2, 0], [-0.3, 2, 0], [0.5, 2, 0.1]],
        # rhumerus: Rz(90) @ Rx(90) sends -x to -y (the arm hangs down).
        "RElbowOut": [[-0.8, 2, 0], [-0.3, 1.5, 0], [0.5, 2, 0.6]],
        "RWristOut": [[-1.2, 2, 0], [-0.3, 1.1, 0], [0.5, 2, 1.0]],
    }
    for name, points in expected.items():
        np.testing.assert_allclose(_joint(ep, name), _cmu_to_zup(points), atol=1e-6, err_msg=name)


def test_toy_metadata_and_units(toy: tuple[Path, Path]) -> None:
    asf, amc = toy
    ep = read_cmu_trial(asf, amc, rate_hz=60.0)
    assert ep.rate_hz == 60.0 and ep.name == "toy_01" and ep.source == str(amc)
    assert ep.metadata["format"] == "cmu-asf-amc" and ep.metadata["subject"] == "toy"
    # default scale is CMU's: the root 10 units up is 0.56444 m up (z after the y-up mapping)
    np.testing.assert_allclose(_joint(ep, "WaistLBack")[0], [0, 0, 10 * CMU_LENGTH_TO_METRES], atol=1e-6)


def test_line_parser_accepts_bones_in_any_order(toy: tuple[Path, Path]) -> None:
    asf, amc = toy
    swapped = amc.with_name("toy_02.amc")
    swapped.write_text(TOY_AMC.replace("thorax 0 0 0\nlhumerus 90", "lhumerus 90\nthorax 0 0 0"))
    skeleton = parse_asf(asf)
    regular, reordered = parse_amc(amc, skeleton), parse_amc(swapped, skeleton)
    for bone, values in regular.values.items():
        np.testing.assert_array_equal(reordered.values[bone], values)


def _frame_count(amc: Path) -> int:
    return len(re.findall(r"^\s*\d+\s*$", amc.read_text(), flags=re.MULTILINE))


@pytest.mark.parametrize("trial", ["01/01_01", "03/03_02"])
def test_real_trial_geometry(cmu_mocap: Path, trial: str) -> None:
    subject = trial.split("/")[0]
    amc = cmu_mocap / f"{trial}.amc"
    ep = read_cmu_trial(cmu_mocap / subject / f"{subject}.asf", amc)
    assert ep.joint_names[:8] == REQUIRED_JOINTS
    assert ep.num_frames == _frame_count(amc)
    assert ep.metadata["subject"] == subject
    pos = ep.persons["subject"].positions.astype(np.float64)
    assert np.isfinite(pos).all() and not ep.persons["subject"].missing.any()
    for a, b in FORECAST_BONES:
        length = np.linalg.norm(pos[:, a] - pos[:, b], axis=-1)
        assert np.ptp(length) < 1e-5, (ep.joint_names[a], ep.joint_names[b])
    shoulders = np.linalg.norm(pos[:, 1] - pos[:, 2], axis=-1)
    assert 0.25 < shoulders.mean() < 0.5
    for s, e in ((1, 3), (2, 4)):
        assert 0.2 < np.linalg.norm(pos[0, s] - pos[0, e]) < 0.4
    # z up: the head sits above the waist on average, by a torso's length
    rise = pos[:, 8, 2] - pos[:, 7, 2]
    assert 0.3 < rise.mean() < 0.8


def test_real_root_follows_the_amc_translation(cmu_mocap: Path) -> None:
    amc = cmu_mocap / "03" / "03_02.amc"
    roots = np.array(
        [line.split()[1:4] for line in amc.read_text().splitlines() if line.startswith("root ")], dtype=float
    )
    ep = read_cmu_trial(cmu_mocap / "03" / "03.asf", amc)
    np.testing.assert_allclose(_joint(ep, "WaistLBack"), _cmu_to_zup(roots * CMU_LENGTH_TO_METRES), atol=1e-5)


def test_directory_reader_pairs_trials_with_skeletons(cmu_mocap: Path, tmp_path: Path) -> None:
    for name in ("03.asf", "03_01.amc", "03_02.amc"):
        shutil.copy(cmu_mocap / "03" / name, tmp_path / name)
    other = tmp_path / "sub"
    other.mkdir()
    shutil.copy(cmu_mocap / "03" / "03.asf", other / "skeleton.asf")  # the only .asf there
    shutil.copy(cmu_mocap / "03" / "03_02.amc", other / "99_02.amc")
    episodes = read_cmu_directory(tmp_path)
    assert [e.name for e in episodes] == ["03_01", "03_02", "99_02"]
    assert episodes[2].metadata["asf"].endswith("skeleton.asf")
    np.testing.assert_array_equal(
        episodes[1].persons["subject"].positions, episodes[2].persons["subject"].positions
    )
    (other / "second.asf").write_text(TOY_ASF)
    with pytest.raises(DataError, match="99_02.amc: skeleton"):
        read_cmu_directory(tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataError, match="no .amc"):
        read_cmu_directory(empty)


@pytest.mark.parametrize(
    ("old", "new", "field", "value"),
    [
        ("lhumerus 90", "ltail 90", "bone 'ltail'", "ltail"),
        ("lhumerus 90", "lhumerus 9x0", "line 11: frame 2 bone 'lhumerus'", "9x0"),
        ("lhumerus 90", "lhumerus 90 1", "frame 2 bone 'lhumerus'", "['90', '1']"),
        ("lhumerus 90", "lhumerus nan", "frame 2 bone 'lhumerus'", "nan"),
        ("rhumerus 90 0 90\n", "", "frame 2", "rhumerus"),
        ("\n3\n", "\n4\n", "line 13: frame number", "4"),
        (
            "root 0 10 0 0 0 0\nthorax 0 0 0\nlhumerus 90",
            "root 0 10 0 inf 0 0\nthorax 0 0 0\nlhumerus 90",
            "root",
            "inf",
        ),
    ],
)
def test_bad_amc_raises_one_clear_error(
    toy: tuple[Path, Path], old: str, new: str, field: str, value: str
) -> None:
    asf, amc = toy
    assert old in TOY_AMC
    amc.write_text(TOY_AMC.replace(old, new, 1))
    with pytest.raises(DataError) as err:
        read_cmu_trial(asf, amc)
    assert err.value.path == str(amc)
    assert field in err.value.field
    assert value in repr(err.value.value)


@pytest.mark.parametrize(
    ("old", "new", "field", "value"),
    [
        ("length 5\n", "length 5,0\n", "bone length", "5,0"),
        ("direction 0 1 0\n     length 10", "direction 0 1\n     length 10", "bone direction", "['0', '1']"),
        ("thorax upperneck lclavicle", "thorax upperneck lclavicle ltail", ":hierarchy", "ltail"),
        ("dof rx ry rz\n  end\n  begin\n     id 2", "dof rx tx\n  end\n  begin\n     id 2", "dof", "tx"),
    ],
)
def test_bad_asf_raises_one_clear_error(
    toy: tuple[Path, Path], old: str, new: str, field: str, value: str
) -> None:
    asf, amc = toy
    assert old in TOY_ASF
    asf.write_text(TOY_ASF.replace(old, new, 1))
    with pytest.raises(DataError) as err:
        read_cmu_trial(asf, amc)
    assert err.value.path == str(asf)
    assert field in err.value.field
    assert value in repr(err.value.value)


def test_skeleton_without_a_mapped_bone_is_refused(toy: tuple[Path, Path]) -> None:
    asf, amc = toy
    asf.write_text(TOY_ASF.replace("name upperneck", "name neck").replace("thorax upperneck", "thorax neck"))
    with pytest.raises(DataError, match="upperneck"):
        read_cmu_trial(asf, amc)
