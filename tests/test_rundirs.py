"""manicast.rundirs: every command that writes a run goes through one policy, never overwrite a run.

A directory holding a file the user put there is refused by each command with the same message, before
any work, and afterwards holds exactly what it held before.
"""

import hashlib
import os
from pathlib import Path

import pytest

from _forecast_data import reaching_episode
from manicast.cli import main
from manicast.data.comad import write_comad_directory
from manicast.errors import DataError
from manicast.forecast.training.runlog import run_dir
from manicast.rundirs import check_run_dir, new_run_dir

REFUSAL = "the directory already holds files; a run never overwrites another"


def _snapshot(root: Path) -> dict[str, str]:
    out = {}
    for dirpath, _, filenames in os.walk(root):
        for name in filenames:
            path = Path(dirpath) / name
            out[str(path.relative_to(root))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("rundirs") / "comad"
    splits = ["train", "val", "val", "test"]
    episodes = [
        reaching_episode(i, "handover", seconds=10.0, split=s, name=f"h{i}") for i, s in enumerate(splits)
    ]
    write_comad_directory(episodes, root)
    return root


COMMANDS = {
    "eval forecast": lambda d: ["eval", "forecast", "--data", str(d), "--baselines", "cur"],
    "eval plan": lambda d: ["eval", "plan", "--data", str(d), "--task", "handover", "--forecasters", "cur"],
    "calibrate": lambda d: ["calibrate", "--data", str(d), "--forecaster", "cvm"],
    "train": lambda d: ["train", "base", "--data", str(d), "--epochs", "1"],
    "reproduce": lambda d: ["reproduce", "--quick"],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_refuses_a_directory_holding_files(command, data, tmp_path, capsys):
    out = tmp_path / "earlier-run"
    out.mkdir()
    (out / "results.json").write_text('{"mine": 1}\n', encoding="utf-8")
    (out / "sub").mkdir()
    (out / "sub" / "notes.md").write_text("keep me\n", encoding="utf-8")
    before = _snapshot(out)
    assert main([*COMMANDS[command](data), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert REFUSAL in err and str(out) in err, err
    assert _snapshot(out) == before
    assert sorted(p.name for p in out.iterdir()) == ["results.json", "sub"]


def test_second_run_into_the_same_directory_is_refused_and_the_first_kept(data, tmp_path, capsys):
    out = tmp_path / "cal"
    argv = [*COMMANDS["calibrate"](data), "--alpha", "0.1", "--out", str(out)]
    assert main(argv) == 0
    first = _snapshot(out)
    assert {"calibration.json", "radii.npz", "config.json"} <= set(first)
    capsys.readouterr()
    assert main(argv) == 1
    assert REFUSAL in capsys.readouterr().err
    assert _snapshot(out) == first


def test_default_run_directories_are_new_and_distinct(tmp_path):
    made = [new_run_dir(None, "calibrate", runs_root=tmp_path) for _ in range(3)]
    made += [run_dir(None, "base", runs_root=tmp_path) for _ in range(3)]
    assert len(set(made)) == 6 and all(p.is_dir() and not any(p.iterdir()) for p in made)
    assert {p.parent.name for p in made} == {"calibrate", "train-base"}


def test_an_empty_directory_is_accepted_and_a_file_is_not(tmp_path):
    (tmp_path / "empty").mkdir()
    assert new_run_dir(tmp_path / "empty", "x") == tmp_path / "empty"
    (tmp_path / "f.txt").write_text("x", encoding="utf-8")
    with pytest.raises(DataError, match="is a file, not a directory"):
        check_run_dir(tmp_path / "f.txt")
    with pytest.raises(DataError, match=REFUSAL):
        check_run_dir(tmp_path)
