"""Franka kinematics against pytorch_kinematics on pybullet's Panda URDF (same geometry as FR3)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from manicast.robot import (
    FRANKA_COARSE_SPHERES,
    FRANKA_SPHERES,
    LINK_NAMES,
    FrankaConfig,
    FrankaKinematics,
    JointLimits,
    manipulability_from_jacobian,
)

pk = pytest.importorskip("pytorch_kinematics")
pybullet_data = pytest.importorskip("pybullet_data")

URDF = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
URDF_LINKS = [f"panda_link{i}" for i in range(9)] + ["panda_hand"]


@pytest.fixture(scope="module")
def chain():
    import logging

    logging.getLogger("pytorch_kinematics").setLevel(logging.ERROR)
    return pk.build_serial_chain_from_urdf(URDF.read_bytes(), "panda_hand").to(dtype=torch.float64)


def random_q(n: int, seed: int = 0) -> torch.Tensor:
    lim = JointLimits()
    g = torch.Generator().manual_seed(seed)
    lo = torch.tensor(lim.q_min, dtype=torch.float64)
    hi = torch.tensor(lim.q_max, dtype=torch.float64)
    return lo + (hi - lo) * torch.rand(n, 7, generator=g, dtype=torch.float64)


def test_link_frames_match_pytorch_kinematics(chain):
    q = random_q(300)
    kin = FrankaKinematics(FrankaConfig(base_position=(0.0, 0.0, 0.0)), dtype=torch.float64)
    fk = kin.forward(q, with_links=True)
    ref = chain.forward_kinematics(q, end_only=False)
    for i, name in enumerate(URDF_LINKS):
        m = ref[name].get_matrix()
        assert LINK_NAMES[i] in (name.removeprefix("panda_"), "hand")
        torch.testing.assert_close(fk.link_pos[:, i], m[:, :3, 3], atol=1e-5, rtol=0)
        # the URDF rounds pi/2 and pi/4 to 11-12 digits
        torch.testing.assert_close(fk.link_rot[:, i], m[:, :3, :3], atol=1e-6, rtol=0)


def test_tcp_is_hand_offset_and_matches_sphere_frames(chain):
    q = random_q(50, seed=1)
    kin = FrankaKinematics(FrankaConfig(base_position=(0.0, 0.0, 0.0)), dtype=torch.float64)
    fk = kin.forward(q, with_links=True)
    hand = chain.forward_kinematics(q).get_matrix()
    expected = hand[:, :3, 3] + 0.1034 * hand[:, :3, 2]
    torch.testing.assert_close(fk.ee_pos, expected, atol=1e-5, rtol=0)
    torch.testing.assert_close(fk.ee_rot, hand[:, :3, :3], atol=1e-6, rtol=0)
    # sphere centres are the link-frame offsets carried by the link poses
    model = kin.sphere_model
    poses = kin.link_poses(q)
    for s, (frame, centre) in enumerate(zip(model.frame_indices, model.centres, strict=True)):
        homog = torch.tensor([*centre, 1.0], dtype=torch.float64)
        torch.testing.assert_close(fk.spheres[:, s], (poses[:, frame] @ homog)[:, :3])


def test_base_placement_is_a_rigid_transform():
    q = random_q(40, seed=2)
    c, s = math.cos(0.7), math.sin(0.7)
    rot = (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    moved = FrankaKinematics(
        FrankaConfig(base_position=(0.3, -0.2, 0.8), base_rotation=rot), dtype=torch.float64
    )
    origin = FrankaKinematics(FrankaConfig(base_position=(0.0, 0.0, 0.0)), dtype=torch.float64)
    r = torch.tensor(rot, dtype=torch.float64).reshape(3, 3)
    t = torch.tensor((0.3, -0.2, 0.8), dtype=torch.float64)
    a, b = moved.forward(q), origin.forward(q)
    torch.testing.assert_close(a.ee_pos, b.ee_pos @ r.T + t)
    torch.testing.assert_close(a.ee_rot, r @ b.ee_rot)
    torch.testing.assert_close(a.spheres, b.spheres @ r.T + t)


def test_default_base_is_the_authors_mocap_offset():
    kin = FrankaKinematics(dtype=torch.float64)
    fk = kin.forward(torch.zeros(1, 7, dtype=torch.float64), with_links=True)
    torch.testing.assert_close(fk.link_pos[0, 0], torch.tensor([-1.22, 0.90, 0.85], dtype=torch.float64))
    # mocap + (1.22, -0.90, -0.85) is the robot-base frame: joint 2 sits 0.333 m above the base
    base_frame = fk.link_pos[0, 2] + torch.tensor([1.22, -0.90, -0.85], dtype=torch.float64)
    torch.testing.assert_close(base_frame, torch.tensor([0.0, 0.0, 0.333], dtype=torch.float64))


def test_particle_horizon_batches_equal_flat_batches():
    q = random_q(6 * 5, seed=3).reshape(6, 5, 7)
    kin = FrankaKinematics(spheres=FRANKA_COARSE_SPHERES, dtype=torch.float64)
    a = kin.forward(q, with_links=True)
    b = kin.forward(q.reshape(30, 7), with_links=True)
    for name in ("ee_pos", "ee_rot", "spheres", "link_pos", "link_rot"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape[:2] == (6, 5)
        torch.testing.assert_close(x.reshape(30, *x.shape[2:]), y, rtol=0, atol=0)
    torch.testing.assert_close(kin.jacobian(q).reshape(30, 6, 7), kin.jacobian(q.reshape(30, 7)))
    torch.testing.assert_close(kin.manipulability(q).reshape(30), kin.manipulability(q.reshape(30, 7)))


def test_one_sweep_extras_equal_the_separate_calls():
    q = random_q(4 * 9, seed=7).reshape(4, 9, 7)
    kin = FrankaKinematics(spheres=FRANKA_COARSE_SPHERES, dtype=torch.float64)
    fk = kin.forward(q, with_jacobian=True, with_manipulability=True, other_spheres=(FRANKA_SPHERES,))
    torch.testing.assert_close(fk.jacobian, kin.jacobian(q), rtol=0, atol=0)
    torch.testing.assert_close(fk.manipulability, kin.manipulability(q), rtol=0, atol=0)
    torch.testing.assert_close(manipulability_from_jacobian(fk.jacobian), fk.manipulability)
    snug = FrankaKinematics(spheres=FRANKA_SPHERES, dtype=torch.float64).forward(q).spheres
    torch.testing.assert_close(fk.other_spheres["fine"], snug, rtol=0, atol=0)
    plain = kin.forward(q)
    assert plain.jacobian is None and plain.manipulability is None and plain.other_spheres == {}


def test_jacobian_matches_pytorch_kinematics(chain):
    q = random_q(100, seed=4)
    kin = FrankaKinematics(FrankaConfig(base_position=(0.0, 0.0, 0.0)), dtype=torch.float64)
    ref = chain.jacobian(q, locations=torch.tensor([0.0, 0.0, 0.1034], dtype=torch.float64))
    torch.testing.assert_close(kin.jacobian(q), ref, atol=1e-6, rtol=0)


def test_jacobian_matches_finite_differences_with_a_moved_base():
    c, s = math.cos(-1.1), math.sin(-1.1)
    kin = FrankaKinematics(
        FrankaConfig(base_rotation=(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)), dtype=torch.float64
    )
    q = random_q(8, seed=5)
    jac = kin.jacobian(q)
    eps = 1e-6
    for j in range(7):
        dq = torch.zeros(7, dtype=torch.float64)
        dq[j] = eps
        plus, minus = kin.forward(q + dq), kin.forward(q - dq)
        lin = (plus.ee_pos - minus.ee_pos) / (2 * eps)
        torch.testing.assert_close(jac[:, :3, j], lin, atol=1e-7, rtol=0)
        # angular: R' R^T is the skew matrix of the angular velocity
        dr = (plus.ee_rot - minus.ee_rot) / (2 * eps)
        w = dr @ kin.forward(q).ee_rot.transpose(1, 2)
        ang = torch.stack((w[:, 2, 1], w[:, 0, 2], w[:, 1, 0]), dim=1)
        torch.testing.assert_close(jac[:, 3:, j], ang, atol=1e-7, rtol=0)


def test_manipulability_is_sqrt_det_j_jt_and_zero_at_a_singularity():
    kin = FrankaKinematics(dtype=torch.float64)
    q = random_q(200, seed=6)
    jac = kin.jacobian(q)
    expected = torch.sqrt(torch.linalg.det(jac @ jac.transpose(1, 2)).clamp(min=0))
    torch.testing.assert_close(kin.manipulability(q), expected, atol=1e-9, rtol=1e-6)
    # joint 4 and 6 straight (q4 = 0 is outside FR3 limits but is a textbook singularity)
    straight = torch.zeros(1, 7, dtype=torch.float64)
    assert kin.manipulability(straight).item() < 1e-6


def test_limits_are_the_fr3_datasheet_values():
    kin = FrankaKinematics()
    lim = kin.limits
    assert lim.q_min.tolist() == pytest.approx([-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])
    assert lim.q_max.tolist() == pytest.approx([2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])
    assert lim.v_max.tolist() == pytest.approx([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])
    assert lim.a_max.tolist() == pytest.approx([10.0] * 7)
    assert lim.j_max.tolist() == pytest.approx([5000.0] * 7)
    cfg = FrankaConfig()
    assert cfg.limits.contains(cfg.rest_pose) and cfg.limits.contains(cfg.stir_pose)


def test_bad_configs_and_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="base_rotation"):
        FrankaConfig(base_rotation=(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0))
    with pytest.raises(ValueError, match="rest_pose"):
        FrankaConfig(rest_pose=(0.0,) * 7)  # q4 = 0 and q6 = 0 are outside the FR3 limits
    with pytest.raises(ValueError, match="q_min"):
        JointLimits(q_min=(3.0,) * 7)
    with pytest.raises(ValueError, match="v_max"):
        JointLimits(v_max=(0.0,) * 7)
    with pytest.raises(ValueError, match=r"q: expected a tensor of shape \(\.\.\., 7\)"):
        FrankaKinematics().forward(torch.zeros(4, 6))
    with pytest.raises(ValueError, match=r"non-finite joint angle at index \[1, 3\]"):
        q = torch.zeros(2, 7)
        q[1, 3] = float("nan")
        FrankaKinematics().forward(q)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_tcp_alone_is_forwards_tcp_bit_for_bit(dtype):
    kin = FrankaKinematics(spheres=FRANKA_COARSE_SPHERES, dtype=dtype)
    for q in (random_q(1, seed=1), random_q(12, seed=2), random_q(4 * 6, seed=4).reshape(4, 6, 7)):
        q = q.to(dtype)
        fk = kin.forward(q)
        pos, rot = kin.tcp(q)
        assert pos.shape == fk.ee_pos.shape and rot.shape == fk.ee_rot.shape
        assert torch.equal(pos, fk.ee_pos) and torch.equal(rot, fk.ee_rot)
    with pytest.raises(ValueError, match="non-finite"):
        kin.tcp(torch.full((1, 7), float("nan"), dtype=dtype))
