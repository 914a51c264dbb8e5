"""``reproduce --corpus ... --real-eval ...``: Base pre-trained on real corpora, the real-motion section."""

from __future__ import annotations

import dataclasses
import json

import pytest
from bvh_styles import UNITS, write_style_bvh
from test_data_sources import _names_for
from test_reproduce import TINY

from manicast.errors import DataError
from manicast.reproduce import RealMotion, reproduce, training_jobs

SMALL = dataclasses.replace(TINY, seeds=1, controls=False)


@pytest.fixture(scope="module")
def real_dirs(tmp_path_factory):
    root = tmp_path_factory.mktemp("real")
    studio, cmu_like, held = root / "bandai", root / "smpl", root / "held_out"
    for d in (studio, cmu_like, held):
        d.mkdir()
    for name in _names_for(["train", "train", "val"], "bow_"):
        write_style_bvh(studio / f"{name}.bvh", "bandai", unit_m=UNITS["cm"], frames=120, walk_m_s=0.0)
    for name in _names_for(["train", "val"], "walk_"):
        write_style_bvh(cmu_like / f"{name}.bvh", "smpl", unit_m=UNITS["m"], up="z", frames=120, walk_m_s=1.1)
    write_style_bvh(held / "walk_a.bvh", "lafan1", unit_m=UNITS["cm"], frames=90, walk_m_s=1.2)
    write_style_bvh(held / "stand_b.bvh", "mixamo", unit_m=UNITS["cm"], frames=90, walk_m_s=0.0)
    return studio, cmu_like, held


def test_base_on_real_corpora_and_the_real_motion_section(real_dirs, tmp_path):
    studio, cmu_like, held = real_dirs
    real = RealMotion(corpus=(str(studio), str(cmu_like)), evaluate=(str(held),))
    out = tmp_path / "run"
    result = reproduce(out, SMALL, progress=False, real=real)
    assert not (out / "data" / "corpus").exists()  # Base read the real corpora only
    record = json.loads((out / "runs" / "base" / "data_sources.json").read_text())
    assert record["sources"] == [str(studio), str(cmu_like)]
    assert record["episodes"] == {str(studio): {"train": 2, "val": 1}, str(cmu_like): {"train": 1, "val": 1}}
    data = json.loads(result.results.read_text())
    section = data["real_motion"]
    assert section["sources"] == [str(held)]
    assert section["counts"]["locomotion"]["episodes"] == 1 and section["counts"]["in_place"]["episodes"] == 1
    assert set(section["metrics"]["locomotion"]) >= {"cur", "cvm", "base", "finetuned", "manicast"}
    assert [r["recording"] for r in section["recordings"]] == ["stand_b", "walk_a"]
    vs = section["vs_cur_all_joints_fde"]["cvm"]["locomotion"]
    assert vs["percent"] < -50  # constant walking: CVM far better than holding still
    report = result.report.read_text()
    assert "## Real motion (held-out recordings)" in report and "| walk_a |" in report
    assert "pre-trained on the real corpora" in report and "--corpus" in report
    assert (out / "forecast-real" / "results.json").is_file()
    config = json.loads((out / "config.json").read_text())
    assert config["real_motion"]["corpus"] == [str(studio), str(cmu_like)]


def test_real_motion_is_checked_before_anything_runs(real_dirs, tmp_path):
    studio, _, _ = real_dirs
    with pytest.raises(ValueError, match="--with-generated"):
        RealMotion(with_generated=True)
    with pytest.raises(DataError, match="does not exist"):
        reproduce(tmp_path / "x", SMALL, progress=False, real=RealMotion(evaluate=(str(tmp_path / "nope"),)))
    assert not (tmp_path / "x").exists()
    mixed = RealMotion(corpus=(str(studio),), with_generated=True)
    (base,) = [j for j in training_jobs(tmp_path, SMALL, (), real=mixed) if j.name == "base"]
    assert base.sources == (str(studio), str(tmp_path / "data" / "corpus"))
    (plain,) = [j for j in training_jobs(tmp_path, SMALL, ()) if j.name == "base"]
    assert plain.sources == () and plain.data == str(tmp_path / "data" / "corpus")  # the embedded default
