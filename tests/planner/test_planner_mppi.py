"""The MPPI controller on toy problems (it knows nothing about robots)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from manicast.planner.config import MPPIConfig, SamplingConfig, TimeStepConfig
from manicast.planner.mppi import MPPI
from manicast.planner.sampling import NoiseSampler, bspline_basis, quasi_random_normal

DT = 0.05
TARGET = torch.tensor([1.0, -0.5])


@pytest.fixture(autouse=True)
def one_torch_thread():
    """One torch thread: small batched ops on a shared, loaded CPU are far slower on two."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def point_mass_rollout(state, actions):
    """2-D double integrator; cost: distance to TARGET plus a small velocity penalty."""
    p0, v0 = state
    v = v0 + torch.cumsum(actions * DT, dim=1)
    p = p0 + torch.cumsum(v * DT, dim=1)
    return 10.0 * (p - TARGET).norm(dim=-1) + 0.1 * v.square().sum(-1)


def run_point_mass(controller: MPPI, steps: int):
    p, v = torch.zeros(2), torch.zeros(2)
    actions = []
    for _ in range(steps):
        a = controller.optimize((p, v)).actions[0]
        actions.append(a)
        v = v + a * DT
        p = p + v * DT
    return p, v, torch.stack(actions)


def make(seed=0, particles=200, horizon=20, sampling=None, rollout=point_mass_rollout):
    cfg = MPPIConfig(num_particles=particles, horizon=horizon, seed=seed)
    return MPPI(cfg, -torch.ones(2), torch.ones(2), rollout, sampling=sampling, device="cpu")


@pytest.mark.parametrize("sequence", ["halton", "sobol"])
def test_point_mass_reaches_target(sequence):
    controller = make(sampling=SamplingConfig(sequence=sequence))
    p, v, _ = run_point_mass(controller, 100)
    assert float((p - TARGET).norm()) < 0.01
    assert float(v.norm()) < 0.05


def test_actions_respect_bounds_and_costs_drop():
    controller = make()
    particles = controller.sample()
    assert particles.shape == (200, 20, 2)
    assert bool(torch.all(particles.abs() <= 1.0))
    first = controller.optimize((torch.zeros(2), torch.zeros(2))).best_cost
    _, _, actions = run_point_mass(controller, 60)
    assert bool(torch.all(actions.abs() <= 1.0))
    assert controller.last.best_cost < 0.1 * first


def test_deterministic_for_a_seed_and_after_reset():
    _, _, a = run_point_mass(make(seed=3), 15)
    _, _, b = run_point_mass(make(seed=3), 15)
    _, _, c = run_point_mass(make(seed=4), 15)
    assert torch.equal(a, b)
    assert not torch.equal(a, c)
    again = make(seed=3)
    run_point_mass(again, 7)
    again.reset()
    _, _, d = run_point_mass(again, 15)
    assert torch.equal(a, d)


def test_non_finite_costs_keep_the_plan():
    def broken(state, actions):
        return torch.full(actions.shape[:2], float("nan"))

    controller = make(rollout=broken)
    step = controller.optimize(None)
    assert not step.updated
    assert math.isinf(step.best_cost)
    assert bool(torch.all(torch.isfinite(step.actions)))


def test_partially_non_finite_costs_are_ignored():
    def half_broken(state, actions):
        costs = point_mass_rollout(state, actions)
        costs[::3] = float("inf")
        costs[1::7] = float("nan")
        return costs

    controller = make(rollout=half_broken)
    p, _, actions = run_point_mass(controller, 100)
    assert bool(torch.all(torch.isfinite(actions)))
    assert float((p - TARGET).norm()) < 0.02


def test_rollout_may_return_applied_actions():
    def clamp_first_dim(state, actions):
        applied = actions.clone()
        applied[..., 0] = applied[..., 0].clamp(-0.1, 0.1)
        return point_mass_rollout(state, applied), applied

    controller = make(rollout=clamp_first_dim)
    _, _, actions = run_point_mass(controller, 20)
    assert bool(torch.all(actions[:, 0].abs() <= 0.1 + 1e-6))


def test_wrong_cost_shape_is_a_clear_error():
    controller = make(rollout=lambda s, a: torch.zeros(a.shape[0]))
    with pytest.raises(ValueError, match="expected \\(K, H\\)"):
        controller.optimize(None)


def test_shift_repeats_the_last_action():
    controller = make()
    controller.mean_actions = torch.arange(40, dtype=torch.float32).reshape(20, 2) / 100
    controller.shift(1)
    assert torch.allclose(controller.mean_actions[0], torch.tensor([0.02, 0.03]))
    assert torch.equal(controller.mean_actions[-1], controller.mean_actions[-2])


def test_special_particles_are_mean_best_and_zero():
    controller = make()
    controller.mean_actions = torch.full((20, 2), 0.3)
    controller.best_actions = torch.full((20, 2), -0.2)
    particles = controller.sample()
    n = controller.config.num_noisy
    assert torch.equal(particles[n], controller.mean_actions)
    assert torch.equal(particles[n + 1], controller.best_actions)
    assert bool(torch.all(particles[n + 2 :] == 0.0))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"horizon": 0},
        {"beta": 0.0},
        {"gamma": 1.5},
        {"num_particles": 2},
        {"base_action": "random"},
        {"min_std": 2.0},
    ],
)
def test_bad_config_is_rejected(kwargs):
    with pytest.raises(ValueError, match="MPPIConfig"):
        MPPIConfig(**kwargs)


def test_bad_bounds_are_rejected():
    with pytest.raises(ValueError, match="action_high"):
        MPPI(MPPIConfig(), torch.ones(2), torch.zeros(2), point_mass_rollout, device="cpu")


def test_paper_defaults():
    cfg = MPPIConfig()
    assert (cfg.num_particles, cfg.horizon, cfg.n_iters) == (500, 30, 1)
    assert cfg.num_null == 5
    assert TimeStepConfig().dt == 0.02


def test_growing_time_steps():
    steps = TimeStepConfig(growing=True).durations(30)
    assert steps.shape == (30,)
    assert np.allclose(steps[:15], 0.02)
    assert math.isclose(steps[-1], 0.2)
    assert np.all(np.diff(steps) >= -1e-12)
    assert np.allclose(TimeStepConfig().times(30)[-1], 0.6)


def test_quasi_random_points_are_deterministic_and_normal():
    a = quasi_random_normal(512, 14, "sobol", seed=1)
    b = quasi_random_normal(512, 14, "sobol", seed=1)
    c = quasi_random_normal(512, 14, "halton", seed=1)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    assert abs(a.mean()) < 0.05 and abs(a.std() - 1.0) < 0.05
    assert np.all(np.isfinite(c))


def test_bspline_noise_is_smooth_centred_unit_variance():
    basis = bspline_basis(30, 7, 2)
    assert basis.shape == (30, 7)
    assert np.allclose(np.linalg.norm(basis, axis=1), 1.0)
    sampler = NoiseSampler(
        SamplingConfig(random_fraction=0.0, wide_fraction=0.0),
        400,
        30,
        7,
        0,
        torch.device("cpu"),
        torch.float32,
    )
    x = sampler.sample()
    assert x.shape == (400, 30, 7)
    assert float(x.mean(0).abs().max()) < 1e-5
    assert abs(float(x.std()) - 1.0) < 0.1
    white = torch.randn(400, 30, 7, generator=torch.Generator().manual_seed(0))
    roughness = lambda y: float(torch.diff(y, n=2, dim=1).square().mean())  # noqa: E731
    assert roughness(x) < 0.1 * roughness(white)


def test_white_noise_share_is_redrawn_each_step():
    sampler = NoiseSampler(
        SamplingConfig(random_fraction=0.25), 100, 10, 3, 0, torch.device("cpu"), torch.float32
    )
    a, b = sampler.sample().clone(), sampler.sample().clone()
    assert torch.equal(a[:75], b[:75])
    assert not torch.equal(a[75:], b[75:])
    sampler.reset()
    assert torch.equal(sampler.sample(), a)


def test_wide_particles_are_spread_over_both_kinds():
    cfg = SamplingConfig(random_fraction=0.5, wide_fraction=0.25, wide_scale=4.0)
    sampler = NoiseSampler(cfg, 400, 30, 7, 0, torch.device("cpu"), torch.float32)
    x = sampler.sample()
    std = x.std(dim=(1, 2))
    wide = std > 2.0
    assert int(wide.sum()) == 100
    assert 0 < int(wide[:200].sum()) < 100  # in the spline and in the white-noise share
    assert abs(float(x[wide].std()) - 4.0) < 0.4
    assert abs(float(x[~wide].std()) - 1.0) < 0.1
