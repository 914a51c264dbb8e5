"""The planning step with explicit device placement: one upload and one download per step.

``ArmMPCConfig.transfers="packed"`` (the default on a GPU) moves the state, the human's capsules
and the goal to the device in one copy, keeps sampling, rollout, costs and the MPPI update there,
and brings the command back in one copy. On the CPU it must give exactly the direct path's
commands (same arithmetic, deterministic by construction). The CUDA tests run only where torch
sees a GPU and are skipped, saying so, elsewhere.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from manicast.device import download, upload
from manicast.planner.bench import reach_goal, reaching_person_joints
from manicast.planner.config import SamplingConfig
from manicast.planner.human import HumanForecast, WorstOccupancy
from manicast.planner.mpc import ArmMPC, ArmMPCConfig, JointState
from manicast.robot.config import READY_POSE

CUDA = torch.cuda.is_available()
needs_cuda = pytest.mark.skipif(
    not CUDA,
    reason="no CUDA device here: the GPU path (ArmMPC on cuda, one upload and one download per "
    "step) is checked only where torch sees a GPU",
)


@pytest.fixture(autouse=True)
def one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def small(**changes) -> ArmMPCConfig:
    """A small planner (fast on a loaded CPU) with the paper's terms."""
    config = ArmMPCConfig(device="cpu")
    return replace(config, mppi=replace(config.mppi, num_particles=64, horizon=12), **changes)


def episode(mpc: ArmMPC, steps: int, worst: bool = False, goal_rotation: bool = True):
    """Commands of a short closed loop towards a goal, a person reaching towards the gripper."""
    q, qd = np.asarray(READY_POSE), np.zeros(7)
    _, goal = reach_goal(mpc)
    if not goal_rotation:
        goal = replace(goal, quaternion=None)
    ee, _ = mpc.end_effector(q)
    joints, waist = reaching_person_joints(ee, 0.3)
    person = WorstOccupancy.from_pose(joints[0]) if worst else HumanForecast(joints, waist)
    out = []
    for i in range(steps):
        c = mpc.command(JointState(q, qd), forecast=None if i == 1 else person, goal=goal)
        q, qd = c.position, c.velocity
        out.append(c)
    return out


def assert_same_commands(a, b, atol: float = 0.0):
    for x, y in zip(a, b, strict=True):
        assert x.status == y.status
        for name in ("acceleration", "velocity", "position", "plan", "plan_ee", "plan_times"):
            np.testing.assert_allclose(getattr(x, name), getattr(y, name), rtol=0, atol=atol, err_msg=name)
        assert set(x.cost_terms) == set(y.cost_terms)
        for name, value in x.cost_terms.items():
            assert value == pytest.approx(y.cost_terms[name], rel=1e-4 if atol else 0.0, abs=atol)


@pytest.mark.parametrize("rollout", ["torch", "fused"])
@pytest.mark.parametrize("worst", [False, True])
def test_packed_steps_equal_direct_steps_on_the_cpu(rollout, worst):
    packed = ArmMPC(small(rollout=rollout, transfers="packed"))
    direct = ArmMPC(small(rollout=rollout, transfers="direct"))
    assert packed.packed and not direct.packed
    assert_same_commands(episode(packed, 4, worst), episode(direct, 4, worst))
    assert packed.last_step is not None and packed.last_step.updated


def test_packed_step_without_goal_rotation_and_when_every_plan_is_non_finite():
    packed = ArmMPC(small(rollout="torch", transfers="packed"))
    direct = ArmMPC(small(rollout="torch", transfers="direct"))
    assert_same_commands(episode(packed, 2, goal_rotation=False), episode(direct, 2, goal_rotation=False))
    for mpc in (packed, direct):  # a cost term that scores every plan NaN: hold and stop
        mpc.rollout.costs[0].weight = float("nan")
    qd = np.full(7, 0.2)
    a = packed.command(JointState(np.asarray(READY_POSE), qd))
    b = direct.command(JointState(np.asarray(READY_POSE), qd))
    assert a.status == b.status == "stop: every sampled plan scored non-finite"
    np.testing.assert_array_equal(a.acceleration, b.acceleration)
    np.testing.assert_array_equal(a.plan, b.plan)
    assert np.isnan(a.cost) and a.cost_terms == {}


def test_upload_and_download_keep_shapes_and_values():
    parts = [np.arange(3.0), np.ones((2, 4)), np.array([[1.5]])]
    dev = upload(parts, torch.device("cpu"), torch.float32)
    assert [tuple(t.shape) for t in dev] == [(3,), (2, 4), (1, 1)]
    back = download(dev)
    for a, b in zip(parts, back, strict=True):
        np.testing.assert_array_equal(a, b)
        assert b.dtype == np.float64


def cuda_config(device: str) -> ArmMPCConfig:
    # white noise comes from a per-device generator: without it the samples are the same on
    # every device (the quasi-random splines), so CPU and GPU plans can be compared
    return replace(
        small(rollout="torch"), device=device, sampling=replace(SamplingConfig(), random_fraction=0.0)
    )


@needs_cuda
def test_cuda_step_keeps_sampling_rollout_and_costs_on_the_device():
    mpc = ArmMPC(cuda_config("cuda"))
    assert mpc.packed and mpc.device.type == "cuda"
    episode(mpc, 2)
    assert mpc.controller.mean_actions.device.type == "cuda"
    assert mpc.controller.sampler.sample().device.type == "cuda"
    assert all(v.device.type == "cuda" for v in mpc.rollout.last_terms.values())
    assert {"human_collision", "self_collision", "goal_pose"} <= set(mpc.rollout.last_terms)


@needs_cuda
def test_cuda_step_matches_the_cpu_reference():
    gpu = episode(ArmMPC(cuda_config("cuda")), 4)
    cpu = episode(ArmMPC(cuda_config("cpu")), 4)
    # float32 on another device (other reduction orders, fused multiply-adds): the commands
    # agree to ~1e-4 of the sampling range, like the fused CPU rollout
    for g, c in zip(gpu, cpu, strict=True):
        assert g.status == c.status == "ok"
        np.testing.assert_allclose(g.acceleration, c.acceleration, rtol=0, atol=5e-4)
        np.testing.assert_allclose(g.position, c.position, rtol=0, atol=1e-5)


@needs_cuda
def test_cuda_step_transfers_once_each_way():
    from torch.profiler import ProfilerActivity, profile

    mpc = ArmMPC(cuda_config("cuda"))
    episode(mpc, 3)  # warm: constants cached on the device
    q, qd = np.asarray(READY_POSE), np.zeros(7)
    _, goal = reach_goal(mpc)
    ee, _ = mpc.end_effector(q)
    person = HumanForecast(*reaching_person_joints(ee, 0.3))
    torch.cuda.synchronize()
    with profile(activities=[ProfilerActivity.CPU, ProfilerActivity.CUDA]) as prof:
        mpc.command(JointState(q, qd), forecast=person, goal=goal)
        torch.cuda.synchronize()
    names = [e.name for e in prof.events()]
    h2d = [n for n in names if "Memcpy HtoD" in n]
    d2h = [n for n in names if "Memcpy DtoH" in n]
    assert len(h2d) == 1, h2d
    assert len(d2h) == 1, d2h
