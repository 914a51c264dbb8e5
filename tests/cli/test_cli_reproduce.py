"""``manicast reproduce --set``: closed-loop overrides after the profile's, checked before anything runs."""

from __future__ import annotations

import dataclasses

import pytest

from manicast.cli import main
from manicast.reproduce import PROFILES, plan_config


def test_the_profile_sets_the_closed_loop_and_overrides_come_last():
    quick = PROFILES["quick"]
    config = plan_config(quick)
    mpc = config.closed_loop.mpc
    assert (mpc.mppi.num_particles, mpc.mppi.horizon, mpc.mppi.seed) == (128, 30, 0)
    assert config.closed_loop.settle_s == quick.settle_s and config.segments == quick.segments
    assert mpc.costs["human_collision"].weight == 0.0
    changed = plan_config(
        dataclasses.replace(quick, seed=4),
        ["mpc.mppi.num_particles=64", "mpc.costs.goal_pose.orientation_weight=0"],
    ).closed_loop.mpc
    assert (changed.mppi.num_particles, changed.mppi.seed) == (64, 4)
    assert changed.costs["goal_pose"].orientation_weight == 0.0
    with pytest.raises(ValueError, match="unknown key 'mpc.mppi.particles'"):
        plan_config(quick, ["mpc.mppi.particles=64"])


def test_a_bad_set_fails_before_the_run_directory_is_made(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["reproduce", "--quick", "--out", str(out), "--set", "mpc.costs.stop.weight=-1"]) == 1
    assert "mpc.costs.stop.weight: StopCostConfig.weight=-1.0: must be >= 0" in capsys.readouterr().err
    assert not out.exists()


def test_from_needs_a_run_and_takes_its_settings_from_it(tmp_path, capsys):
    assert main(["reproduce", "--from", "plan"]) == 1
    assert "--from plan needs --out" in capsys.readouterr().err
    assert main(["reproduce", "--from", "plan", "--out", str(tmp_path)]) == 1
    assert "holds no reproduce run" in capsys.readouterr().err
    assert main(["reproduce", "--from", "plan", "--quick", "--seed", "3", "--out", str(tmp_path)]) == 1
    assert "--quick, --seed are the run's own" in capsys.readouterr().err
