"""``manicast bench mpc`` runs end to end on a tiny problem and reports the promised fields."""

from __future__ import annotations

import json

import pytest
import torch

from manicast.cli import main

pytest.importorskip("pytorch_kinematics")
pytest.importorskip("pytorch_mppi")
pytest.importorskip("pybullet_data")


@pytest.fixture(autouse=True)
def one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_bench_mpc_json_has_the_three_timings_and_the_ratios(capsys):
    args = ["bench", "mpc", "--json", "--particles", "16", "--horizon", "8", "--steps", "3"]
    assert main([*args, "--warmup", "1", "--converge-seconds", "0.1", "--threads", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("mpc_step_ms", "mpc_step_alone_ms", "pytorch_kinematics_fk_ms", "pytorch_mppi_step_ms"):
        assert set(result[key]) >= {"median", "p99"}
        assert 0.0 < result[key]["median"] <= result[key]["p99"]
    for key in ("mpc_step_ms", "mpc_step_alone_ms"):  # collections inside our steps, counted
        gc_in = result[key]["gc_in_steps"]
        assert (
            0 <= gc_in["full"] <= gc_in["collections"] and 0.0 <= gc_in["max_ms"] <= gc_in["total_ms"] + 1e-9
        )
    assert result["mpc_step_alone_ms"]["n"] == 3
    assert result["ratio_to_pytorch_mppi"] == pytest.approx(
        result["mpc_step_ms"]["median"] / result["pytorch_mppi_step_ms"]["median"]
    )
    assert {"ours", "pytorch_mppi"} <= set(result["converge"])
    profiles = {**result["profile_ms"], **result.get("profile_reference_ms", {})}
    assert "cost_human_collision" in profiles
    if result["rollout"] == "FusedArmRollout":
        assert {"fused_kernel", "fused_integrate"} <= set(result["profile_ms"])
        assert 0.0 < result["mpc_step_reference_ms"]["median"]
        assert result["ratio_to_reference"] == pytest.approx(
            result["mpc_step_ms"]["median"] / result["mpc_step_reference_ms"]["median"]
        )


def test_bench_mpc_times_a_split_rollout_beside_one_thread(capsys):
    args = ["bench", "mpc", "--json", "--particles", "70", "--horizon", "6", "--steps", "3", "--warmup", "1"]
    assert (
        main([*args, "--converge-seconds", "0", "--no-baselines", "--no-reference", "--rollout-threads", "2"])
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    if result["rollout"] != "FusedArmRollout":
        pytest.skip("numba is not installed: no fused rollout to split")
    assert result["rollout_threads"] == 2
    for key in ("mpc_step_serial_ms", "mpc_step_serial_alone_ms"):
        assert 0.0 < result[key]["median"] <= result[key]["p99"] and result[key]["n"] == 3
    assert result["ratio_to_serial"] == pytest.approx(
        result["mpc_step_ms"]["median"] / result["mpc_step_serial_ms"]["median"]
    )
    assert result["ratio_alone_to_serial"] == pytest.approx(
        result["mpc_step_alone_ms"]["median"] / result["mpc_step_serial_alone_ms"]["median"]
    )


def test_bench_mpc_rejects_bad_sizes(capsys):
    assert main(["bench", "mpc", "--particles", "0"]) == 1
    assert "--particles" in capsys.readouterr().err
