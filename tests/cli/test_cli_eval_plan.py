"""``manicast eval plan``: any registered forecaster, ``--set`` on every closed-loop field, config.json."""

from __future__ import annotations

import json

import pytest

from manicast.cli import build_parser, main
from manicast.cli.eval_plan import check_forecasters, closed_loop_config, parse_forecasters
from manicast.data.synth.generate import generate_dataset
from manicast.forecast.baselines import CurrentPose
from manicast.forecast.registry import forecaster_names, register_forecaster

#: A forecaster known to the registry but to no hard-coded list.
REGISTERED = "test_still"
if REGISTERED not in forecaster_names():
    register_forecaster(REGISTERED, CurrentPose)


def plan_args(*extra: str):
    return build_parser().parse_args(["eval", "plan", "--data", "d", "--task", "handover", *extra])


def test_any_registered_name_or_checkpoint_is_a_forecaster(tmp_path):
    ckpt = tmp_path / "runs" / "mine" / "best.pt"
    ckpt.parent.mkdir(parents=True)
    ckpt.write_bytes(b"")
    got = parse_forecasters(f"cur,Test_Still,alias=cvm,{ckpt}")
    assert got == {"cur": "cur", REGISTERED: REGISTERED, "alias": "cvm", "mine": str(ckpt)}
    check_forecasters(got)  # registered names and an existing file pass
    with pytest.raises(ValueError, match=f"unknown forecaster 'nope'; registered: .*{REGISTERED}"):
        check_forecasters(parse_forecasters("nope"))
    with pytest.raises(FileNotFoundError, match="no such checkpoint file"):
        check_forecasters(parse_forecasters("runs/missing/best.pt"))


def test_flags_are_sugar_over_the_nested_fields_and_set_comes_last():
    config = closed_loop_config(plan_args("--particles", "64", "--seed", "3", "--device", "cpu"))
    assert (config.mpc.mppi.num_particles, config.mpc.mppi.seed, config.mpc.device) == (64, 3, "cpu")
    config = closed_loop_config(plan_args("--particles", "64", "--set", "mpc.mppi.num_particles=32"))
    assert config.mpc.mppi.num_particles == 32
    default = closed_loop_config(plan_args())
    assert default.mpc.mppi.num_particles == 500 and default.mpc.costs["human_collision"].weight == 0.0
    assert default.mpc.device == "cpu" and default.aci_gamma == 0.05


def test_the_mpc_rate_sets_the_planner_step_and_the_step_itself_is_refused(capsys):
    config = closed_loop_config(plan_args("--set", "clock.mpc_rate_hz=25"))
    assert config.clock.mpc_rate_hz == 25 and config.mpc.time.dt == pytest.approx(0.04, abs=0)
    assert closed_loop_config(plan_args()).mpc.time.dt == 0.02
    with pytest.raises(ValueError, match="derived from clock.mpc_rate_hz"):
        closed_loop_config(plan_args("--set", "mpc.time.dt=0.04"))


def test_a_bad_set_is_one_error_line_naming_the_key(capsys):
    args = ["eval", "plan", "--data", "missing", "--task", "handover", "--forecasters", "cur"]
    assert main(args + ["--set", "mpc.costs.human_colision.weight=1"]) == 1
    err = capsys.readouterr().err
    assert "unknown key 'mpc.costs.human_colision'" in err and "did you mean 'human_collision'" in err
    assert main(args + ["--set", "mpc.mppi.seed=x"]) == 1
    assert "mpc.mppi.seed='x': expected an integer" in capsys.readouterr().err
    assert main(args + ["--forecasters", "nope"]) == 1
    assert "unknown forecaster 'nope'" in capsys.readouterr().err


def test_eval_plan_runs_a_registered_forecaster_and_saves_the_whole_config(tmp_path, capsys):
    data = tmp_path / "comad"
    generate_dataset(data, seed=0, quick=True)
    out = tmp_path / "plan"
    args = ["eval", "plan", "--data", str(data), "--task", "handover", "--forecasters", REGISTERED]
    args += ["--particles", "8", "--segments", "events", "--out", str(out), "--json", "--no-progress"]
    for item in ("mpc.mppi.horizon=6", "mpc.costs.human_collision.weight=7", "settle_s=0.1"):
        args += ["--set", item]
    assert main(args) == 0
    table = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert table["models"] == ["cur", REGISTERED]
    saved = json.loads((out / "config.json").read_text(encoding="utf-8"))
    mpc = saved["closed_loop"]["mpc"]
    assert (mpc["mppi"]["num_particles"], mpc["mppi"]["horizon"]) == (8, 6)
    assert mpc["costs"]["human_collision"] == {"weight": 7.0, "margin": 0.1}
    assert list(mpc["costs"])[-1] == "task" and mpc["costs"]["self_collision"]["spheres"] == "fine"
    assert saved["closed_loop"]["settle_s"] == 0.1 and len(saved["overrides"]) == 3
    from manicast.sim.recording import Recording

    rec = Recording.load(next((out / "recordings").rglob(f"*_{REGISTERED}.npz")))
    assert rec.meta["config"]["mpc"]["costs"]["human_collision"]["weight"] == 7.0
    assert rec.q.shape[1] == 7 and rec.meta["seed"] == 0
