"""Posture, arm IK and marker placement of the generated people."""

from __future__ import annotations

import numpy as np
import pytest

from manicast import world
from manicast.data.synth.actor import Actor
from manicast.data.synth.anthropometry import Person
from manicast.data.synth.body import MAX_REACH, elbow_angles, torso_penetration
from manicast.skeleton import COMAD_MARKER_INDEX as M

RATE = 120.0


def _reacher(height: float, seed: int = 0) -> Actor:
    rng = np.random.default_rng(seed)
    person = Person.sample("P", rng, height)
    station = world.STATIONS["human"]
    return Actor(
        person, world.HUMAN_STANCE, world.HUMAN_YAW, {"L": station.rest_left, "R": station.rest_right}, rng
    )


@pytest.mark.parametrize("height", [1.55, 1.75, 1.95])
def test_reaching_into_the_pot_needs_lean_and_stays_within_reach(height):
    actor = _reacher(height)
    pot = np.array([0.5, 0.0, 1.15])
    t = actor.reach("R", pot, 0.5)
    actor.reach("R", world.STATIONS["human"].board, t + 1.0)
    frames = int((t + 3.0) * RATE)
    rendered = actor.render(frames)
    sk = rendered.skeleton
    j = sk.joints
    at_pot = int((t + 0.5) * RATE)
    np.testing.assert_allclose(j["Rwrist"][at_pot], pot, atol=0.02)
    assert rendered.markers[at_pot, M["RWristOut"], 0] >= world.NEAR_POT_X
    assert sk.lean[at_pot] > sk.lean[0] + 0.05  # the trunk leans for the far target
    assert sk.protraction["R"][at_pot] > 0.01  # and the shoulder girdle comes forward
    body = actor.person.body
    for side in "LR":
        upper = np.linalg.norm(j[f"{side}shoulder"] - j[f"{side}elbow"], axis=-1)
        fore = np.linalg.norm(j[f"{side}elbow"] - j[f"{side}wrist"], axis=-1)
        assert upper.std() < 1e-6 and fore.std() < 1e-6  # rigid bones
        assert upper.mean() == pytest.approx(body.upper_arm) and fore.mean() == pytest.approx(body.forearm)
        reach = np.linalg.norm(j[f"{side}wrist"] - j[f"{side}shoulder"], axis=-1)
        assert reach.max() <= MAX_REACH * body.arm_length + 1e-9
    angles = elbow_angles(sk)
    assert max(a.max() for a in angles.values()) < np.deg2rad(175.0)  # never hyperextends
    assert min(a.min() for a in angles.values()) > np.deg2rad(25.0)
    points = np.stack([j["Lwrist"], j["Rwrist"], j["Lelbow"], j["Relbow"]], axis=1)
    assert not torso_penetration(body, sk, points).any()


def test_the_trunk_moves_before_the_hand():
    actor = _reacher(1.75)
    start = 1.0
    actor.reach("R", [0.52, 0.0, 1.1], start)
    sk = actor.render(int(3.0 * RATE)).skeleton
    i0 = int(start * RATE)
    assert sk.lean[i0] > sk.lean[i0 - int(0.3 * RATE)] + 0.005  # lean has begun when the hand starts


def test_markers_sit_at_consistent_offsets_from_the_joints():
    actor = _reacher(1.7, seed=4)
    t = actor.reach("L", [0.35, 0.25, 1.2], 0.3)
    actor.rotate_forearm("L", 1.2, t, 0.5)
    rendered = actor.render(int((t + 1.5) * RATE))
    m, j = rendered.markers, rendered.skeleton.joints
    body = actor.person.body
    for side in "LR":
        w_in, w_out = m[:, M[f"{side}WristIn"]], m[:, M[f"{side}WristOut"]]
        np.testing.assert_allclose(0.5 * (w_in + w_out), j[f"{side}wrist"], atol=1e-9)
        width = np.linalg.norm(w_out - w_in, axis=-1)
        np.testing.assert_allclose(width, 2 * body.wrist_half_width, rtol=1e-9)
        # WristOut on the outer side: farther from the body's midline than WristIn at rest.
        assert abs(w_out[0, 1] - world.HUMAN_STANCE[1]) > abs(w_in[0, 1] - world.HUMAN_STANCE[1])
        elbow_gap = np.linalg.norm(m[:, M[f"{side}ElbowOut"]] - j[f"{side}elbow"], axis=-1)
        assert elbow_gap.std() < 1e-9
        hand = np.linalg.norm(m[:, M[f"{side}HandOut"]] - j[f"{side}wrist"], axis=-1)
        assert 0.05 < hand.min() and hand.max() < 0.2
        assert (m[:, M[f"{side}HandOut"], 2] > world.TABLE_TOP_Z - 0.02).all()  # hands stay above the table
    head_top = m[:, M["HeadTop"], 2]
    assert (head_top > 0.85 * body.height).all() and (head_top < body.height + 0.05).all()
    waist = m[:, M["WaistLBack"]]
    assert (np.abs(waist[:, 2] - body.hip_height) < 0.2).all()
