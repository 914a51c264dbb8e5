"""Risk-bounded planning: capsules inflated by calibrated radii, in the MPC and the closed loop."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from manicast.config_overrides import apply_values
from manicast.data.synth.generate import generate_episode, participants
from manicast.forecast.baselines import ConstantVelocity
from manicast.forecast.conformal import calibrate
from manicast.planner.bench import calibrated_person, human_term_ratio, reach_goal, reaching_person
from manicast.planner.config import MPPIConfig
from manicast.planner.human import HumanForecast, capsule_inflation, capsules_over_horizon, inflate_capsules
from manicast.planner.mpc import ArmMPC, ArmMPCConfig
from manicast.robot.distances import sphere_capsule_distance
from manicast.robot.human_model import HumanBodyConfig, HumanCapsules
from manicast.sim.rollout import ClosedLoopConfig, run_episode
from manicast.tasks.registry import make_task

TIMES = (np.arange(30) + 1) * 0.02


def _person(seed: int = 0) -> HumanForecast:
    joints, waist = reaching_person_joints_at(seed)
    return HumanForecast(joints, waist)


def reaching_person_joints_at(seed: int) -> tuple[np.ndarray, np.ndarray]:
    from manicast.planner.bench import reaching_person_joints

    joints, waist = reaching_person_joints(np.array([0.5, 0.0, 1.0]), 0.5)
    return joints + 0.01 * np.random.default_rng(seed).standard_normal(joints.shape), waist


def _min_distance(points: torch.Tensor, caps: HumanCapsules) -> torch.Tensor:
    # points (H, P, 3) as zero-radius spheres -> (H, P) distance to the nearest capsule
    d = sphere_capsule_distance(
        points, torch.zeros(points.shape[1], dtype=points.dtype), caps.a, caps.b, caps.radii
    )
    return d.amin(dim=-1)


def test_inflated_capsules_contain_every_pose_inside_the_radii():
    rng = np.random.default_rng(0)
    person = _person()
    radii = 0.02 + 0.2 * person.frame_times()[:, None] * np.ones(7)
    inflated = capsules_over_horizon(
        HumanForecast(person.joints, person.waist, radii=radii), TIMES, torch.device("cpu"), torch.float64
    )
    r_steps = HumanForecast(person.joints, person.waist, radii=radii).radii_at(TIMES)
    for trial in range(20):
        # a true pose: every joint moved by at most its radius, in a random direction
        joints = person.joints_at(TIMES)
        u = rng.standard_normal(joints.shape)
        u /= np.linalg.norm(u, axis=-1, keepdims=True)
        true = joints + u * (r_steps[..., None] * rng.uniform(0, 1, joints.shape[:2] + (1,)))
        caps = HumanCapsules.from_joints(torch.as_tensor(true), torch.as_tensor(person.waist))
        # points on the true capsules' surfaces lie inside the inflated capsules
        t = torch.rand(
            30, caps.num_capsules, 1, dtype=torch.float64, generator=torch.Generator().manual_seed(trial)
        )
        axis = caps.a + t * (caps.b - caps.a)
        d = torch.as_tensor(rng.standard_normal(axis.shape))
        surface = axis + d / d.norm(dim=-1, keepdim=True) * caps.radii[None, :, None]
        assert (_min_distance(surface, inflated) <= 1e-9).all()


def test_inflate_capsules_segments_use_the_segment_maximum():
    person = _person()
    caps = capsules_over_horizon(person, TIMES, torch.device("cpu"), torch.float64)
    inflation = torch.linspace(0.0, 0.29, 30, dtype=torch.float64)[:, None].expand(30, 7).contiguous()
    out = inflate_capsules(caps, inflation, segments=3)
    assert out.num_capsules == 21 and out.names[7] == "torso@1"
    # one point 2 m away: distance to the inflated set at step h = plain distance - segment max
    p = torch.tensor([[[2.0, 2.0, 2.0]]], dtype=torch.float64).expand(30, 1, 3)
    plain, grown = _min_distance(p, caps), _min_distance(p, out)
    seg_max = torch.tensor([0.09] * 10 + [0.19] * 10 + [0.29] * 10, dtype=torch.float64)
    assert torch.allclose(plain[:, 0] - grown[:, 0], seg_max, atol=1e-9)
    with pytest.raises(ValueError, match="expected shape"):
        inflate_capsules(caps, inflation[:5], 3)


def test_capsule_inflation_of_zero_radii_is_zero_and_the_hand_grows_most():
    joints = torch.as_tensor(_person().joints_at(TIMES))
    assert torch.count_nonzero(capsule_inflation(joints, torch.zeros(30, 7, dtype=torch.float64))) == 0
    grown = capsule_inflation(joints, torch.full((30, 7), 0.05, dtype=torch.float64))
    assert torch.allclose(grown[:, :5], torch.full((30, 5), 0.05, dtype=torch.float64))
    assert (grown[:, 5:] > 0.05).all()


def test_forecast_radii_are_checked():
    person = _person()
    with pytest.raises(ValueError, match="HumanForecast.radii: expected shape"):
        HumanForecast(person.joints, person.waist, radii=np.zeros((3, 7)))
    with pytest.raises(ValueError, match="must be >= 0"):
        HumanForecast(person.joints, person.waist, radii=-np.ones((25, 7)))
    bad = np.zeros((25, 7))
    bad[4, 2] = np.nan
    assert "radii[4, 2]" in HumanForecast(person.joints, person.waist, radii=bad).non_finite()


def test_mpc_human_term_grows_with_the_radii_and_ratio_is_reported():
    torch.manual_seed(0)
    mpc = ArmMPC(ArmMPCConfig(mppi=MPPIConfig(num_particles=64, horizon=30, seed=0), device="cpu"))
    q0, goal = reach_goal(mpc)
    person = reaching_person(mpc, q0)
    out = human_term_ratio(mpc, q0, person, goal, repeats=3)
    assert out["capsules"] == [7, 35]
    assert out["cost_inflated"] > out["cost_plain"] >= 0.0
    assert out["ratio"] > 0
    assert calibrated_person(person).radii[-1, 0] == pytest.approx(0.02 + 0.2 * 1.0)


@pytest.fixture(scope="module")
def table_episode():
    return generate_episode("table_setting", 3, participants(0), 0, quick=True).episode


def test_closed_loop_with_split_and_adaptive_radii(table_episode, tmp_path):
    from manicast.data.windows import WindowConfig, make_window_set

    windows = make_window_set([table_episode], WindowConfig(stride=2))
    calibrate(ConstantVelocity(), windows, (0.1,), hand_length=HumanBodyConfig().hand_length).save(
        tmp_path / "cvm"
    )
    runs = {}
    for label, extra in (
        ("plain", {}),
        ("split", {"calibrations": (str(tmp_path),), "alpha": 0.1}),
        ("adaptive", {"calibrations": (str(tmp_path),), "alpha": 0.1, "adaptive": True, "aci_gamma": 0.05}),
    ):
        config = apply_values(
            ClosedLoopConfig(settle_s=0.2, threads=1, end_s=2.5, **extra),
            {"mpc.mppi.num_particles": 16, "mpc.mppi.horizon": 10},
        )
        task, roles = make_task("table_setting", table_episode, end_s=2.5)
        runs[label] = run_episode(table_episode, roles.partner, task, ConstantVelocity(), config)
    assert runs["plain"].meta["risk"] is None
    split = runs["split"].meta["risk"]
    assert split["alpha"] == 0.1 and not split["adaptive"] and split["mean_radius_1s_m"] > 0
    adaptive = runs["adaptive"].meta["risk"]
    assert adaptive["adaptive"] and adaptive["aci_updates"] > 0  # truths arrived after 1 s
    assert not np.array_equal(runs["plain"].q, runs["split"].q)  # the inflated set changes the plan
    with pytest.raises(ValueError, match="needs calibrations"):
        ClosedLoopConfig(alpha=0.1)
