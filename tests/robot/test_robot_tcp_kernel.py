"""``FrankaKinematics.tcp_host`` (one compiled call on host arrays) against ``tcp`` (torch).

The same chain of operations; sines, cosines and PyTorch's fused multiply-adds round differently,
so the two agree to a few ulps of a metre, not bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from manicast.robot import FrankaConfig, FrankaKinematics, _tcp_kernel

pytestmark = pytest.mark.skipif(not _tcp_kernel.AVAILABLE, reason="numba is not installed")


@pytest.mark.parametrize(("dtype", "tol"), [(torch.float64, 1e-13), (torch.float32, 2e-6)])
def test_tcp_host_is_tcp_to_rounding(dtype, tol):
    yawed = (0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)  # 90 degrees about z
    placed = FrankaConfig(base_position=(0.3, -0.2, 0.75), base_rotation=yawed)
    for config in (FrankaConfig(), placed):
        kin = FrankaKinematics(config, dtype=dtype)
        rng = np.random.default_rng(0)
        for shape in ((7,), (5, 7), (2, 3, 7)):
            q = rng.uniform(-2.8, 2.8, shape)
            pos, rot = kin.tcp_host(q)
            want_pos, want_rot = kin.tcp(torch.from_numpy(q))
            assert pos.shape == shape[:-1] + (3,) and rot.shape == shape[:-1] + (3, 3)
            assert pos.dtype == np.float64 and rot.dtype == np.float64
            np.testing.assert_allclose(pos, want_pos.double().numpy(), rtol=0, atol=tol)
            np.testing.assert_allclose(rot, want_rot.double().numpy(), rtol=0, atol=tol)


def test_tcp_host_rejects_bad_joint_angles():
    kin = FrankaKinematics(dtype=torch.float64)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 7\)"):
        kin.tcp_host(np.zeros(6))
    q = np.zeros((2, 7))
    q[1, 4] = np.inf
    with pytest.raises(ValueError, match=r"non-finite joint angle at index \[1, 4\]"):
        kin.tcp_host(q)
