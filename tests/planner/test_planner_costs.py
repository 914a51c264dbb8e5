"""Each cost term of the MPC objective on hand-made rollout batches."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from manicast.planner.costs import (
    GoalPoseCost,
    GoalPoseCostConfig,
    HumanCollisionCost,
    HumanCollisionCostConfig,
    JointBoundsCost,
    JointBoundsCostConfig,
    JointVelocityCost,
    JointVelocityCostConfig,
    ManipulabilityCost,
    ManipulabilityCostConfig,
    RolloutBatch,
    SelfCollisionCost,
    SelfCollisionCostConfig,
    StopCost,
    StopCostConfig,
    TaskTerms,
    TaskTermsConfig,
    default_costs,
)
from manicast.planner.costs.goal_pose import orientation_error
from manicast.planner.goal import PoseGoal, quaternion_to_matrix
from manicast.planner.rollout import ArmRollout, ArmState, Limits
from manicast.robot import (
    FRANKA_COARSE_SPHERES,
    FRANKA_SPHERES,
    READY_POSE,
    FrankaKinematics,
    HumanCapsules,
)

COARSE = FrankaKinematics(spheres=FRANKA_COARSE_SPHERES)
LIM = COARSE.limits
LIMITS = Limits(LIM.q_min, LIM.q_max, LIM.v_max, LIM.a_max)
READY = torch.tensor(READY_POSE)


@pytest.fixture(autouse=True)
def one_torch_thread():
    """One torch thread: small batched ops on a shared, loaded CPU are far slower on two."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def batch_of(q: torch.Tensor, qd: torch.Tensor | None = None, human=None, goal=None):
    """A RolloutBatch of joint states ``(K, H, 7)`` with their kinematics."""
    k, h, _ = q.shape
    qd = torch.zeros_like(q) if qd is None else qd
    fk = COARSE.forward(q, with_manipulability=True, other_spheres=(FRANKA_SPHERES,))
    durations = torch.full((h,), 0.02)
    return RolloutBatch(
        q=q,
        qd=qd,
        qdd=torch.zeros_like(q),
        durations=durations,
        times=torch.cumsum(durations, 0),
        ee_position=fk.ee_pos.contiguous(),
        ee_rotation=fk.ee_rot.contiguous(),
        spheres=fk.spheres,
        sphere_radii=COARSE.sphere_radii,
        manipulability=fk.manipulability,
        other_spheres=fk.other_spheres,
        human=human,
        goal=goal,
    )


def still(q: torch.Tensor, k: int = 1, h: int = 4) -> torch.Tensor:
    return q.expand(k, h, 7).clone()


def test_stop_cost_allows_what_can_stop_by_the_horizon_end():
    cost = StopCost(StopCostConfig(weight=1.0, deceleration=2.0))
    h = 10
    qd = torch.zeros(1, h, 7)
    assert float(cost(batch_of(still(READY, h=h), qd)).abs().max()) == 0.0
    # 0.3 rad/s is stoppable at 2 rad/s^2 with 0.2 s left, not with 0.02 s left.
    qd[..., 0] = 0.3
    per_step = cost(batch_of(still(READY, h=h), qd))[0]
    remaining = 0.02 * torch.arange(h, 0, -1)
    expected = torch.relu(0.3 - 2.0 * remaining).square()
    assert torch.allclose(per_step, expected, atol=1e-6)
    assert per_step[0] == 0.0 and per_step[-1] > 0.0


def test_joint_bounds_cost_is_zero_inside_and_grows_outside_the_margin():
    cost = JointBoundsCost(JointBoundsCostConfig(weight=1.0), LIM.q_min, LIM.q_max, LIM.v_max)
    mid = 0.5 * (LIM.q_min + LIM.q_max)
    assert float(cost(batch_of(still(mid))).max()) == 0.0
    half = 0.5 * (LIM.q_max - LIM.q_min)
    near = mid.clone()
    near[0] = LIM.q_max[0] - 0.05 * half[0]  # inside the limit, beyond the 10 % margin
    nearer = mid.clone()
    nearer[0] = LIM.q_max[0] - 0.01 * half[0]
    c_near = float(cost(batch_of(still(near))).max())
    c_nearer = float(cost(batch_of(still(nearer))).max())
    assert 0.0 < c_near < c_nearer
    assert math.isclose(c_near, float(0.05 * half[0]), rel_tol=1e-4)
    fast = torch.zeros(1, 4, 7)
    fast[..., 4] = LIM.v_max[4]
    assert float(cost(batch_of(still(mid), fast)).min()) > 0.0


def test_manipulability_cost_is_high_near_a_singularity():
    cost = ManipulabilityCost(ManipulabilityCostConfig(weight=1.0))
    stretched = torch.zeros(7)  # straight up: a singular arm
    values = cost(batch_of(torch.stack([still(READY, h=2)[0], still(stretched, h=2)[0]])))
    assert float(values[0].max()) == 0.0
    assert float(values[1].min()) == pytest.approx(1.0, abs=1e-3)


def test_self_collision_cost_sees_a_folded_arm():
    cost = SelfCollisionCost(SelfCollisionCostConfig(weight=1.0), FRANKA_SPHERES)
    folded = torch.tensor([0.0, 0.0, 0.0, -3.0, 0.0, 0.6, 0.0])
    values = cost(batch_of(torch.stack([still(READY, h=3)[0], still(folded, h=3)[0]])))
    assert float(values[0].max()) == 0.0
    assert float(values[1].min()) > 0.05


def hand_capsule_at(point: torch.Tensor, h: int) -> HumanCapsules:
    """A forearm-sized capsule through ``point``, along world y."""
    a = (point - torch.tensor([0.0, 0.15, 0.0])).expand(h, 1, 3).contiguous()
    b = (point + torch.tensor([0.0, 0.15, 0.0])).expand(h, 1, 3).contiguous()
    return HumanCapsules(a, b, torch.tensor([0.05]), ("forearm",))


def test_human_collision_cost_grows_as_the_human_comes_closer():
    cost = HumanCollisionCost(HumanCollisionCostConfig(weight=1.0, margin=0.1), FRANKA_COARSE_SPHERES)
    ee = COARSE.forward(READY.view(1, 7)).ee_pos[0]
    q = still(READY)
    assert not cost.active(batch_of(q))
    values = [
        float(cost(batch_of(q, human=hand_capsule_at(ee + torch.tensor([dx, 0, 0]), 4))).max())
        for dx in (1.0, 0.25, 0.15, 0.0)
    ]
    assert values[0] == 0.0 and values[1] == 0.0
    assert 0.0 < values[2] < values[3]


def test_goal_pose_cost_is_distance_plus_axis_error():
    cost = GoalPoseCost(GoalPoseCostConfig())
    q = still(READY)
    ee = COARSE.forward(READY.view(1, 7))
    assert not cost.active(batch_of(q))
    at = PoseGoal(tuple(ee.ee_pos[0].tolist()), (0.0, 1.0, 0.0, 0.0)).to_tensors("cpu", torch.float32)
    assert torch.allclose(torch.as_tensor(at.rotation), ee.ee_rot[0], atol=1e-5)
    assert float(cost(batch_of(q, goal=at)).max()) < 0.05  # float32 rounding under the sqrt
    moved = PoseGoal(tuple((ee.ee_pos[0] + torch.tensor([0.0, 0.1, 0.0])).tolist()))
    value = cost(batch_of(q, goal=moved.to_tensors("cpu", torch.float32)))
    assert torch.allclose(value, torch.full_like(value, 10.0), atol=1e-3)


def test_orientation_error_of_known_rotations():
    eye = torch.eye(3)
    assert float(orientation_error(eye, eye)) == 0.0
    angle = 0.3
    rz = torch.tensor(
        quaternion_to_matrix(np.array([math.cos(angle / 2), 0, 0, math.sin(angle / 2)])), dtype=torch.float32
    )
    # two axes turn by the angle: 2 * chord(angle)
    assert float(orientation_error(rz, eye)) == pytest.approx(4 * math.sin(angle / 2), rel=1e-5)
    flip = torch.diag(torch.tensor([1.0, -1.0, -1.0]))
    assert float(orientation_error(flip, eye)) == pytest.approx(4.0, rel=1e-6)


def test_joint_velocity_cost_is_the_squared_speed():
    cost = JointVelocityCost(JointVelocityCostConfig(weight=2.0))
    qd = torch.zeros(1, 3, 7)
    qd[0, 1, 2] = 0.5
    assert torch.allclose(cost(batch_of(still(READY, h=3), qd))[0], torch.tensor([0.0, 0.5, 0.0]))


def rollout_with(costs, task_costs=(), task_weight=1.0):
    task = TaskTerms(TaskTermsConfig(weight=task_weight), task_costs)
    return ArmRollout(COARSE, LIMITS, torch.full((5,), 0.02), [*costs, task])


def test_zero_weight_disables_a_term_and_task_terms_add_with_alpha_t():
    stop = StopCost(StopCostConfig(weight=0.0))
    velocity = JointVelocityCost(JointVelocityCostConfig(weight=1.0))
    seen = {}

    def task(batch, forecast):
        seen["forecast"] = forecast
        return batch.ee_position[..., 2]  # height of the end effector, (K, H)

    rollout = rollout_with([stop, velocity], [task], task_weight=3.0)
    assert [c.name for c in rollout.costs] == ["joint_velocity", "task"]
    rollout.set_scene(forecast="the forecast")
    state = ArmState(READY, torch.zeros(7), torch.zeros(7))
    batch = rollout.batch(state, torch.zeros(2, 5, 7))
    total, terms = rollout.evaluate(batch)
    assert set(terms) == {"joint_velocity", "task"}
    assert torch.allclose(total, 3.0 * batch.ee_position[..., 2] + terms["joint_velocity"])
    assert seen["forecast"] == "the forecast"


def test_costs_config_defaults_are_storms():
    cfg = default_costs()
    assert cfg["stop"].weight == 100.0
    assert cfg["joint_bounds"].weight == 100.0 and cfg["joint_bounds"].position_margin == 0.1
    assert (cfg["manipulability"].weight, cfg["manipulability"].threshold) == (100.0, 0.05)
    assert (cfg["self_collision"].weight, cfg["self_collision"].threshold) == (5000.0, 0.05)
    assert cfg["self_collision"].spheres == "fine"
    assert cfg["human_collision"].weight == 5000.0
    assert (cfg["goal_pose"].position_weight, cfg["goal_pose"].orientation_weight) == (100.0, 10.0)
    assert (cfg["joint_velocity"].weight, cfg["task"].weight) == (1.0, 1.0)


@pytest.mark.parametrize(
    "make",
    [
        lambda: StopCostConfig(weight=-1.0),
        lambda: StopCostConfig(deceleration=0.0),
        lambda: JointBoundsCostConfig(position_margin=1.0),
        lambda: ManipulabilityCostConfig(threshold=0.0),
        lambda: SelfCollisionCostConfig(threshold=0.0),
        lambda: HumanCollisionCostConfig(margin=-0.1),
        lambda: GoalPoseCostConfig(position_weight=-1.0),
        lambda: JointVelocityCostConfig(weight=-2.0),
        lambda: TaskTermsConfig(weight=-1.0),
        lambda: SelfCollisionCostConfig(spheres="nope"),
    ],
)
def test_bad_cost_configs_are_rejected(make):
    with pytest.raises(ValueError, match="Config"):
        make()


def test_the_kinematics_sweep_computes_only_what_active_terms_need():
    state = ArmState(READY, torch.zeros(7), torch.zeros(7))
    lean = rollout_with([JointVelocityCost(JointVelocityCostConfig())]).batch(state, torch.zeros(2, 5, 7))
    assert lean.manipulability is None and lean.other_spheres == {}
    full = rollout_with(
        [
            ManipulabilityCost(ManipulabilityCostConfig()),
            SelfCollisionCost(SelfCollisionCostConfig(), FRANKA_SPHERES),
        ]
    ).batch(state, torch.zeros(2, 5, 7))
    assert full.manipulability.shape == (2, 5)
    assert full.other_spheres["fine"].shape == (2, 5, FRANKA_SPHERES.num_spheres, 3)
