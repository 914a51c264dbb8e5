"""Human capsules, forecast resampling, and the fast sphere-capsule distance against the reference."""

from __future__ import annotations

import math

import pytest
import torch

from manicast.robot import (
    CAPSULE_NAMES,
    FRANKA_COARSE_SPHERES,
    FRANKA_SPHERES,
    FrankaKinematics,
    HumanBodyConfig,
    HumanCapsules,
    SelfCollisionDistance,
    SphereCapsuleDistance,
    _kernels,
    interpolate_to_horizon,
    sphere_capsule_distance,
)

BACKENDS = ["torch"] + (["numba"] if _kernels.AVAILABLE else [])
F64 = torch.float64


def t_pose(offset=(0.0, 0.0, 0.0)) -> torch.Tensor:
    """A person (FORECAST_JOINTS order) standing with forearms forward, world metres."""
    joints = torch.tensor(
        [
            [0.0, 0.0, 1.45],  # BackTop
            [0.0, 0.2, 1.40],  # LShoulderBack
            [0.0, -0.2, 1.40],  # RShoulderBack
            [0.0, 0.25, 1.12],  # LElbowOut
            [0.0, -0.25, 1.12],  # RElbowOut
            [0.28, 0.25, 1.12],  # LWristOut
            [0.28, -0.25, 1.12],  # RWristOut
        ],
        dtype=F64,
    )
    return joints + torch.tensor(offset, dtype=F64)


def test_interpolation_follows_the_clock_of_both_rates():
    # a joint moving at 1 m/s along x: forecast step k is at (k + 1) / 25 s
    times = torch.arange(1, 26, dtype=F64) / 25.0
    forecast = torch.zeros(25, 7, 3, dtype=F64)
    forecast[..., 0] = times.view(25, 1)
    current = torch.zeros(7, 3, dtype=F64)
    out = interpolate_to_horizon(forecast, horizon=30, dt=0.02, current=current)
    expected = torch.arange(1, 31, dtype=F64) * 0.02
    torch.testing.assert_close(out[:, 3, 0], expected)
    # without the current pose, times before the first forecast frame hold that frame
    held = interpolate_to_horizon(forecast, horizon=30, dt=0.02)
    assert held[0, 0, 0].item() == pytest.approx(0.04)
    torch.testing.assert_close(held[1:, 0, 0], expected[1:])
    # past the last frame the last frame is held
    late = interpolate_to_horizon(forecast, horizon=60, dt=0.02)
    assert late[-1, 0, 0].item() == pytest.approx(1.0)


def test_capsules_from_a_forecast():
    pose = t_pose()
    forecast = pose.expand(25, 7, 3)
    waist = torch.tensor([0.0, 0.1, 0.95], dtype=F64)
    body = HumanBodyConfig(hand_length=0.1)
    caps = HumanCapsules.from_forecast(forecast, waist, horizon=30, dt=0.02, body=body)
    assert caps.names == CAPSULE_NAMES and caps.a.shape == (30, 7, 3)
    torch.testing.assert_close(caps.a[0, 0], pose[0])
    torch.testing.assert_close(caps.b[0, 0], waist)
    # the hand extends the forearm beyond the wrist by hand_length
    torch.testing.assert_close(caps.a[0, 5], pose[5])
    torch.testing.assert_close(caps.b[0, 5] - pose[5], torch.tensor([0.1, 0.0, 0.0], dtype=F64))
    assert caps.radii[0].item() == pytest.approx(body.torso_radius)


def test_worst_case_spheres_have_arm_length_radius():
    pose = t_pose()
    caps = HumanCapsules.reach_spheres(pose, horizon=5)
    arm = (0.05**2 + 0.28**2) ** 0.5 + 0.28 + HumanBodyConfig().hand_length
    torch.testing.assert_close(caps.radii, torch.tensor([arm, arm], dtype=F64))
    torch.testing.assert_close(caps.a, caps.b)
    fixed = HumanCapsules.reach_spheres(pose, horizon=5, body=HumanBodyConfig(reach_radius=0.8))
    assert fixed.radii.tolist() == [0.8, 0.8]


def test_segment_distance_matches_dense_sampling():
    g = torch.Generator().manual_seed(0)
    p = torch.rand(50, 1, 3, generator=g, dtype=F64)
    a = torch.rand(50, 4, 3, generator=g, dtype=F64)
    b = torch.rand(50, 4, 3, generator=g, dtype=F64)
    b[:, 3] = a[:, 3]  # a degenerate capsule: a sphere
    r = torch.tensor([0.05], dtype=F64)
    cr = torch.tensor([0.01, 0.02, 0.03, 0.04], dtype=F64)
    d = sphere_capsule_distance(p, r, a, b, cr)[:, 0]  # (50, 4)
    s = torch.linspace(0, 1, 20001, dtype=F64).view(1, 1, -1, 1)
    pts = a.unsqueeze(2) + s * (b - a).unsqueeze(2)  # (50, 4, T, 3)
    dense = (pts - p.unsqueeze(2)).norm(dim=-1).amin(dim=-1) - 0.05 - cr
    torch.testing.assert_close(d, dense, atol=1e-4, rtol=0)
    assert (d <= dense + 1e-12).all()


def particles(model, k=64, h=12, spread=0.15, seed=0, dtype=F64):
    """Smooth MPPI-like rollouts around the stir pose: (K, H, S, 3) spheres."""
    kin = FrankaKinematics(spheres=model, dtype=dtype)
    g = torch.Generator().manual_seed(seed)
    acc = spread * torch.randn(k, 1, 7, generator=g, dtype=dtype) * torch.ones(1, h, 1, dtype=dtype)
    t = (torch.arange(1, h + 1, dtype=dtype) * 0.02).view(1, h, 1)
    q = kin.stir_pose + 50 * acc * t * t
    q = torch.maximum(torch.minimum(q, kin.limits.q_max), kin.limits.q_min)
    return kin, kin.forward(q)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("model", [FRANKA_SPHERES, FRANKA_COARSE_SPHERES], ids=lambda m: m.name)
@pytest.mark.parametrize("offset", [0.0, 0.25, 0.6])
def test_fast_distance_equals_reference_below_margin_and_bounds_it_above(model, backend, offset):
    kin, fk = particles(model, seed=int(offset * 10))
    h = fk.spheres.shape[1]
    ee = fk.ee_pos[0, 0]
    pose = t_pose() - t_pose()[6] + ee + torch.tensor([offset, 0.05, 0.0], dtype=F64)
    motion = torch.linspace(0.0, -0.2, 25, dtype=F64).view(25, 1, 1) * torch.tensor([1.0, 0, 0])
    caps = HumanCapsules.from_forecast(pose + motion, pose[0] - 0.5, horizon=h, dt=0.02)
    dist = SphereCapsuleDistance(model, margin=0.2, backend=backend)
    ref = dist.reference(fk.spheres, caps)
    fast = dist(fk.spheres, caps)
    assert fast.shape == ref.shape == fk.spheres.shape[:2]
    below = ref < dist.margin
    torch.testing.assert_close(fast[below], ref[below], atol=1e-6, rtol=0)
    assert (fast[~below] >= dist.margin).all() and (fast <= ref + 1e-9).all()
    exact = SphereCapsuleDistance(model, margin=math.inf, backend=backend)(fk.spheres, caps)
    torch.testing.assert_close(exact, ref, atol=1e-9, rtol=0)
    # reference agrees with the explicit pairwise table, which excludes the fixed base
    pair = dist.pairwise(fk.spheres, caps)
    assert pair.shape[2] == len(model.moving)
    torch.testing.assert_close(pair.amin(dim=(-2, -1)), ref)


@pytest.mark.parametrize("backend", BACKENDS)
def test_float32_fast_distance_and_random_capsules(backend):
    kin, fk = particles(FRANKA_COARSE_SPHERES, k=40, h=8, spread=0.4, seed=3, dtype=torch.float32)
    g = torch.Generator().manual_seed(1)
    centre = fk.ee_pos[0, 0]
    a = centre + 0.4 * torch.randn(8, 7, 3, generator=g)
    b = a + 0.3 * torch.randn(8, 7, 3, generator=g)
    caps = HumanCapsules(a=a, b=b, radii=torch.full((7,), 0.05), names=CAPSULE_NAMES)
    dist = SphereCapsuleDistance(FRANKA_COARSE_SPHERES, margin=0.3, backend=backend)
    ref = dist.reference(fk.spheres, caps)
    fast = dist(fk.spheres, caps)
    below = ref < dist.margin
    assert below.any() and (ref < 0).any()
    torch.testing.assert_close(fast[below], ref[below], atol=2e-6, rtol=0)
    assert (fast[~below] >= dist.margin).all()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("model", [FRANKA_SPHERES, FRANKA_COARSE_SPHERES], ids=lambda m: m.name)
def test_fast_self_collision_equals_reference_below_margin(model, backend):
    kin = FrankaKinematics(spheres=model, dtype=F64)
    g = torch.Generator().manual_seed(2)
    base = torch.tensor([0.0, 0.3, 0.0, -2.9, 0.0, 0.7, 0.0], dtype=F64)  # close to folding
    q = base + 0.3 * torch.randn(48, 6, 7, generator=g, dtype=F64)
    spheres = kin.forward(q).spheres
    dist = SelfCollisionDistance(model, margin=0.1, backend=backend)
    ref = dist.reference(spheres)
    fast = dist(spheres)
    below = ref < dist.margin
    assert below.any() and (ref < 0).any() and (~below).any()
    torch.testing.assert_close(fast[below], ref[below], atol=1e-9, rtol=0)
    assert (fast[~below] >= dist.margin).all() and (fast <= ref + 1e-12).all()
    torch.testing.assert_close(dist.pairwise(spheres).amin(dim=-1), ref)
    exact = SelfCollisionDistance(model, margin=math.inf, backend=backend)(spheres)
    torch.testing.assert_close(exact, ref, atol=1e-9, rtol=0)


def test_bad_inputs_raise_clear_errors():
    kin, fk = particles(FRANKA_COARSE_SPHERES, k=4, h=3)
    caps = HumanCapsules.from_forecast(t_pose().expand(25, 7, 3), t_pose()[0], horizon=5, dt=0.02)
    dist = SphereCapsuleDistance(FRANKA_COARSE_SPHERES)
    with pytest.raises(ValueError, match="horizon 3 does not match"):
        dist(fk.spheres, caps)
    with pytest.raises(ValueError, match=r"expected \(K, H, 38, 3\)"):
        SphereCapsuleDistance(FRANKA_SPHERES)(fk.spheres, caps)
    bad = t_pose().clone()
    bad[2, 1] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        HumanCapsules.from_joints(bad.expand(5, 7, 3), t_pose()[0])
    with pytest.raises(ValueError, match="margin"):
        SphereCapsuleDistance(FRANKA_SPHERES, margin=0.0)
    with pytest.raises(ValueError, match="backend"):
        SphereCapsuleDistance(FRANKA_SPHERES, backend="cuda-magic")
    with pytest.raises(ValueError, match="torso_radius"):
        HumanBodyConfig(torso_radius=-0.1)
