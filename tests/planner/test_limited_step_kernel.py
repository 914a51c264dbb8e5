"""The compiled limited step (one joint vector on the CPU) against the torch reference.

The kernel does the reference's IEEE operations in its order and precision; the one difference is
the square root of the braking bound, correctly rounded in the kernel and not always in PyTorch
(about 17 % of float32 values differ there by an ulp, measured with torch 2.13 on an AMD EPYC). So
positions and velocities agree to a few ulps of their size, accelerations to that over ``dt``, and
most calls agree bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from manicast.planner import _limited_step_kernel
from manicast.planner.rollout import Limits, limited_step, limited_step_torch
from manicast.robot import FrankaKinematics

pytestmark = pytest.mark.skipif(not _limited_step_kernel.AVAILABLE, reason="numba is not installed")

DTS = (0.02, 0.01, 1.0 / 120.0, 0.001)


def limits(dtype: torch.dtype) -> Limits:
    lim = FrankaKinematics(dtype=dtype).limits
    return Limits(lim.q_min, lim.q_max, lim.v_max, lim.a_max)


def states(lim: Limits, n: int, seed: int):
    """Random states: inside the range, hugging a limit, and beyond the limits."""
    rng = np.random.default_rng(seed)
    lo, hi = lim.q_min.double().numpy(), lim.q_max.double().numpy()
    vmax = lim.v_max.double().numpy()
    for i in range(n):
        if i % 3 == 0:
            q = rng.uniform(lo, hi)
        elif i % 3 == 1:
            q = np.where(rng.random(7) < 0.5, lo, hi) + rng.normal(0.0, 1e-3, 7)
        else:
            q = rng.uniform(lo - 0.3, hi + 0.3)
        qd = rng.uniform(-1.2, 1.2, 7) * vmax
        qdd = rng.normal(0.0, 20.0, 7)
        yield float(DTS[i % len(DTS)]), [torch.tensor(x, dtype=lim.a_max.dtype) for x in (q, qd, qdd)]


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_compiled_step_is_the_reference_to_rounding(dtype):
    lim = limits(dtype)
    eps = torch.finfo(dtype).eps
    v_scale = float(lim.v_max.max())
    identical = 0
    n = 3000
    for dt, (q, qd, qdd) in states(lim, n, seed=0):
        got = limited_step(q, qd, qdd, dt, lim)
        want = limited_step_torch(q, qd, qdd, dt, lim)
        identical += all(torch.equal(a, b) for a, b in zip(got, want, strict=True))
        dv = float((got[1] - want[1]).abs().max())
        assert float((got[0] - want[0]).abs().max()) <= 8 * eps * 5.0
        assert dv <= 8 * eps * v_scale
        assert float((got[2] - want[2]).abs().max()) <= 2 * (8 * eps * v_scale) / dt
        assert got[0].dtype == dtype and got[0].shape == (7,)
    assert identical >= 0.9 * n  # the square root differs only where the braking bound binds


def test_a_non_finite_command_comes_out_as_the_reference_does():
    lim = limits(torch.float64)
    q = 0.5 * (lim.q_min + lim.q_max)
    qd = torch.zeros(7, dtype=torch.float64)
    qdd = torch.zeros(7, dtype=torch.float64)
    qdd[2] = float("nan")
    got = limited_step(q, qd, qdd, 0.02, lim)
    want = limited_step_torch(q, qd, qdd, 0.02, lim)
    for a, b in zip(got, want, strict=True):
        assert torch.equal(torch.isnan(a), torch.isnan(b))
        assert torch.equal(torch.nan_to_num(a), torch.nan_to_num(b))
    assert bool(torch.isnan(got[1][2]))


def test_batches_and_autograd_take_the_reference():
    lim = limits(torch.float64)
    _, (q, qd, qdd) = next(states(lim, 1, seed=3))
    batch = [t.expand(4, 7) for t in (q, qd, qdd)]
    for a, b in zip(limited_step(*batch, 0.02, lim), limited_step_torch(*batch, 0.02, lim), strict=True):
        assert torch.equal(a, b) and a.shape == (4, 7)
    qdd_grad = qdd.clone().requires_grad_(True)
    out = limited_step(q, qd, qdd_grad, 0.02, lim)
    assert out[2].requires_grad  # the reference keeps the graph
