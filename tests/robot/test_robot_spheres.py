"""Sphere models: they cover pybullet's Panda collision meshes; the self-collision pairs are sound."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import torch

from manicast.robot import (
    FRANKA_COARSE_SPHERES,
    FRANKA_SPHERES,
    FrankaKinematics,
    JointLimits,
    SelfCollisionDistance,
    SphereModel,
)
from manicast.robot.spheres import SELF_COLLISION_LINK_PAIRS, SPHERE_LINKS

pybullet_data = pytest.importorskip("pybullet_data")
MESHES = Path(pybullet_data.getDataPath()) / "franka_panda" / "meshes" / "collision"
MODELS = [FRANKA_SPHERES, FRANKA_COARSE_SPHERES]


def mesh_vertices(name: str) -> np.ndarray:
    rows = [
        line.split()[1:4]
        for line in (MESHES / f"{name}.obj").read_text().splitlines()
        if line.startswith("v ")
    ]
    return np.asarray(rows, dtype=np.float64)


def link_vertices(link: str) -> np.ndarray:
    """Collision-mesh vertices in the link frame (the hand with both fingers fully open)."""
    if link != "hand":
        return mesh_vertices(link)
    finger = mesh_vertices("finger")
    left = finger + np.array([0.0, 0.04, 0.0584])
    right = finger * np.array([-1.0, -1.0, 1.0]) + np.array([0.0, -0.04, 0.0584])  # yaw by pi
    return np.concatenate([mesh_vertices("hand"), left, right])


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_every_mesh_vertex_is_inside_a_sphere_of_its_link(model: SphereModel):
    for link, (start, stop) in model.link_slices().items():
        v = link_vertices(link)
        centres = np.asarray(model.centres[start:stop])
        radii = np.asarray(model.radii[start:stop])
        inside = np.linalg.norm(v[:, None] - centres[None], axis=-1) <= radii[None] + 1e-9
        assert inside.any(axis=1).all(), f"{model.name}: {link} has uncovered vertices"


def test_coarse_model_is_smaller_and_models_are_ordered_base_first():
    assert FRANKA_COARSE_SPHERES.num_spheres < FRANKA_SPHERES.num_spheres
    for model in MODELS:
        assert model.links[0] == "link0" and set(model.links) == set(SPHERE_LINKS)
        assert all(model.links[i] != "link0" for i in model.moving)


@pytest.fixture(scope="module")
def sampled_link_distances():
    """Per model: (link a, link b) -> min sphere distance of each of 3,000 random configs."""
    lim = JointLimits()
    g = torch.Generator().manual_seed(0)
    lo = torch.tensor(lim.q_min, dtype=torch.float64)
    hi = torch.tensor(lim.q_max, dtype=torch.float64)
    q = lo + (hi - lo) * torch.rand(3000, 7, generator=g, dtype=torch.float64)
    out = {}
    for model in MODELS:
        sp = FrankaKinematics(spheres=model, dtype=torch.float64).forward(q).spheres
        r = torch.tensor(model.radii, dtype=torch.float64)
        sl = model.link_slices()
        table = {}
        for ia, ib in itertools.combinations(range(len(SPHERE_LINKS)), 2):
            if ib - ia < 2:
                continue
            a, b = SPHERE_LINKS[ia], SPHERE_LINKS[ib]
            (i0, i1), (j0, j1) = sl[a], sl[b]
            d = (sp[:, i0:i1, None] - sp[:, None, j0:j1]).norm(dim=-1)
            d = d - r[i0:i1, None] - r[None, j0:j1]
            table[(a, b)] = d.flatten(1).amin(dim=1)
        out[model.name] = table
    return out


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_checked_link_pairs_can_collide_and_skipped_ones_carry_no_information(model, sampled_link_distances):
    checked = {frozenset(p) for p in SELF_COLLISION_LINK_PAIRS}
    for (a, b), d in sampled_link_distances[model.name].items():
        if frozenset((a, b)) in checked:
            assert d.min() < 0, f"{a}-{b} never collides: checking it is wasted work"
        else:
            never = d.min() > -0.01
            always_close = d.max() < 0.05
            assert never or always_close, f"{a}-{b} collides sometimes but is not checked"


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_self_collision_pairs_follow_the_link_pairs(model):
    pairs = model.self_collision_pairs
    links = model.links
    checked = {frozenset(p) for p in SELF_COLLISION_LINK_PAIRS}
    assert all(frozenset((links[i], links[j])) in checked for i, j in pairs)
    sizes = {link: stop - start for link, (start, stop) in model.link_slices().items()}
    assert len(pairs) == sum(sizes[a] * sizes[b] for a, b in SELF_COLLISION_LINK_PAIRS)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_rest_and_stir_poses_are_free_and_a_folded_arm_collides(model):
    kin = FrankaKinematics(spheres=model, dtype=torch.float64)
    dist = SelfCollisionDistance(model)
    poses = torch.stack([kin.rest_pose, kin.stir_pose])
    assert (dist.reference(kin.forward(poses).spheres) > 0.05).all()
    # elbow fully bent with the wrist turned back: the hand reaches the shoulder
    folded = torch.tensor([[0.0, 0.0, 0.0, -3.0, 0.0, 0.6, 0.0]], dtype=torch.float64)
    assert dist.reference(kin.forward(folded).spheres).item() < 0


def test_bad_sphere_models_raise():
    with pytest.raises(ValueError, match="unknown link"):
        SphereModel("x", (("link9", (0.0, 0.0, 0.0), 0.1),))
    with pytest.raises(ValueError, match="chain order"):
        SphereModel("x", (("link2", (0.0, 0.0, 0.0), 0.1), ("link1", (0.0, 0.0, 0.0), 0.1)))
    with pytest.raises(ValueError, match="radius"):
        SphereModel("x", (("link1", (0.0, 0.0, 0.0), 0.0),))
