"""ArmMPC end to end: free-space reaching, going round a forearm, properties, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from manicast.planner import (
    ArmMPC,
    ArmMPCConfig,
    HumanForecast,
    JointState,
    MPPIConfig,
    PoseGoal,
    TimeStepConfig,
    WorstOccupancy,
)
from manicast.planner.bench import _matrix_to_quaternion
from manicast.robot import FRANKA_COARSE_SPHERES, READY_POSE, HumanCapsules, SphereCapsuleDistance

READY = np.asarray(READY_POSE)


@pytest.fixture(autouse=True)
def one_torch_thread():
    """One torch thread: small batched ops on a shared, loaded CPU are far slower on two."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def small(particles: int = 64, horizon: int = 30, seed: int = 0, growing: bool = False) -> ArmMPC:
    """The paper's configuration with fewer particles (tests must be fast)."""
    cfg = ArmMPCConfig(
        mppi=MPPIConfig(num_particles=particles, horizon=horizon, seed=seed),
        time=TimeStepConfig(growing=growing),
        device="cpu",
    )
    return ArmMPC(cfg)


def within_limits(mpc: ArmMPC, c) -> bool:
    lim = mpc.config.robot.limits
    eps = 1e-5
    return bool(
        np.all(c.position >= np.asarray(lim.q_min) - eps)
        and np.all(c.position <= np.asarray(lim.q_max) + eps)
        and np.all(np.abs(c.velocity) <= np.asarray(lim.v_max) + eps)
        and np.all(np.abs(c.acceleration) <= np.asarray(lim.a_max) + eps)
    )


def pose_goal(mpc: ArmMPC, q: np.ndarray) -> PoseGoal:
    position, rotation = mpc.end_effector(q)
    return PoseGoal(tuple(position), _matrix_to_quaternion(rotation))


def test_default_config_is_the_papers():
    cfg = ArmMPCConfig()
    assert (cfg.mppi.num_particles, cfg.mppi.horizon, cfg.mppi.n_iters) == (500, 30, 1)
    assert cfg.time.dt == 0.02 and not cfg.time.growing
    assert cfg.sampling.sequence == "halton"


def test_free_space_reach_converges_within_3_s_without_violating_limits():
    mpc = small()
    goal = pose_goal(mpc, READY + np.array([0.3, -0.4, 0.0, 0.5, -0.3, 0.2, 0.0]))
    target = np.asarray(goal.position)
    q, qd = READY.copy(), np.zeros(7)
    assert np.linalg.norm(mpc.end_effector(q)[0] - target) > 0.4
    reached = None
    for i in range(150):  # 3 s at 50 Hz
        c = mpc.command(JointState(q, qd), goal=goal)
        assert c.status == "ok" and within_limits(mpc, c)
        # the command is a consistent step of the integrator
        np.testing.assert_allclose(c.velocity, qd + c.acceleration * c.dt, atol=1e-5)
        np.testing.assert_allclose(c.position, q + c.velocity * c.dt, atol=1e-5)
        q, qd = c.position, c.velocity
        if np.linalg.norm(mpc.end_effector(q)[0] - target) < 0.01:
            reached = (i + 1) * c.dt
            break
    assert reached is not None and reached <= 3.0


def forearm_across(mpc: ArmMPC, start: np.ndarray, goal: np.ndarray) -> HumanCapsules:
    """A forearm (0.27 m, radius 5 cm) across the middle of the straight start-goal path."""
    mid = 0.5 * (start + goal)
    half = np.array([0.135, 0.0, 0.0])  # along x, the path runs along y
    h = mpc.controller.horizon
    a = torch.tensor(mid - half, dtype=torch.float32).expand(h, 1, 3).contiguous()
    b = torch.tensor(mid + half, dtype=torch.float32).expand(h, 1, 3).contiguous()
    return HumanCapsules(a, b, torch.tensor([0.05]), ("right_forearm",))


def test_goes_round_a_forearm_across_the_path_keeping_5_cm():
    # STORM's growing step (30 steps over 1.95 s): a 0.6 s look-ahead cannot see past the arm.
    mpc = small(growing=True)
    start = mpc.end_effector(READY)[0]
    target = start + np.array([0.0, 0.5, 0.0])
    forearm = forearm_across(mpc, start, target)
    one_step = HumanCapsules(forearm.a[:1], forearm.b[:1], forearm.radii, forearm.names)
    distance = SphereCapsuleDistance(FRANKA_COARSE_SPHERES, margin=10.0)

    def clearance(q: np.ndarray) -> float:
        spheres = mpc.kinematics.forward(torch.tensor(q, dtype=torch.float32).view(1, 1, 7)).spheres
        return float(distance.reference(spheres, one_step))

    goal = PoseGoal(tuple(target), (0.0, 1.0, 0.0, 0.0))  # gripper down, as at READY
    q, qd = READY.copy(), np.zeros(7)
    assert clearance(q) > 0.05
    passed = False
    for _ in range(175):
        c = mpc.command(JointState(q, qd), forecast=forearm, goal=goal)
        assert within_limits(mpc, c)
        q, qd = c.position, c.velocity
        assert clearance(q) >= 0.05
        ee = mpc.end_effector(q)[0]
        if ee[1] > forearm.a[0, 0, 1].item() + 0.1:
            passed = True
            break
    assert passed, f"the end effector never got past the forearm (ended at {ee})"


def person_at(offset: np.ndarray) -> HumanForecast:
    """A standing person (waist-up), shifted by ``offset``, raising the right hand over 1 s."""
    pose = np.array(
        [
            [0.0, 0.0, 1.45],
            [0.0, -0.2, 1.40],
            [0.0, 0.2, 1.40],
            [0.0, -0.25, 1.12],
            [-0.05, 0.25, 1.15],
            [-0.1, -0.25, 0.9],
            [-0.3, 0.22, 1.20],
        ]
    )
    joints = np.repeat(pose[None], 25, axis=0) + offset
    joints[:, 6, 2] += np.linspace(0.0, 0.2, 25)
    return HumanForecast(joints, pose[0] + offset - np.array([0.0, 0.0, 0.5]))


reachable_q = st.lists(st.floats(-0.6, 0.6, allow_nan=False), min_size=7, max_size=7)
unit = st.lists(st.floats(0.05, 0.95, allow_nan=False), min_size=7, max_size=7)
speeds = st.lists(st.floats(-0.5, 0.5, allow_nan=False), min_size=7, max_size=7)
human = st.one_of(
    st.none(),
    st.tuples(st.floats(-0.9, -0.2), st.floats(0.3, 1.5), st.floats(-0.3, 0.3)).map(
        lambda o: person_at(np.asarray(o))
    ),
)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(unit, speeds, reachable_q, human, st.integers(0, 3))
def test_commands_are_finite_within_limits_and_deterministic(fractions, speed, goal_dq, person, seed):
    mpc = small(particles=16, horizon=8, seed=seed)
    lim = mpc.config.robot.limits
    lo, hi = np.asarray(lim.q_min), np.asarray(lim.q_max)
    q = lo + np.asarray(fractions) * (hi - lo)
    qd = np.asarray(speed) * np.asarray(lim.v_max) * 0.5
    goal = pose_goal(mpc, np.clip(READY + np.asarray(goal_dq), lo, hi))
    twin = small(particles=16, horizon=8, seed=seed)
    for _ in range(3):
        a = mpc.command(JointState(q, qd), forecast=person, goal=goal)
        b = twin.command(JointState(q, qd), forecast=person, goal=goal)
        for field in ("acceleration", "velocity", "position", "plan", "plan_ee"):
            assert np.all(np.isfinite(getattr(a, field)))
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert within_limits(mpc, a)
        q, qd = a.position, a.velocity


def test_nan_forecast_holds_and_stops():
    mpc = small(particles=16, horizon=8)
    person = person_at(np.array([-0.5, 0.9, 0.0]))
    joints = person.joints.copy()
    joints[3, 6, 1] = np.nan
    qd = np.full(7, 0.3)
    c = mpc.command(JointState(READY, qd), forecast=HumanForecast(joints, person.waist))
    assert c.stopped and "not finite" in c.status and "joints[3, 6, 1]" in c.status
    assert np.all(np.isfinite(c.acceleration)) and within_limits(mpc, c)
    assert np.all(np.abs(c.velocity) < np.abs(qd))  # braking
    inf_worst = WorstOccupancy(np.array([[0.0, np.inf, 1.0]]), np.array([0.6]))
    assert mpc.command(JointState(READY, qd), forecast=inf_worst).stopped


def test_worst_occupancy_and_tuple_forecasts_are_accepted():
    mpc = small(particles=16, horizon=8)
    person = person_at(np.array([-0.5, 0.9, 0.0]))
    worst = WorstOccupancy.from_pose(person.joints[0])
    assert worst.centres.shape == (2, 3) and np.all(worst.radii > 0.5)
    assert mpc.command(JointState(READY, np.zeros(7)), forecast=worst).status == "ok"
    c = mpc.command(JointState(READY, np.zeros(7)), forecast=(person.joints, person.waist))
    assert c.status == "ok"


@pytest.mark.parametrize(
    ("state", "match"),
    [
        (np.zeros((4, 7)), "state"),
        (JointState(np.zeros(6), np.zeros(6)), "state.position"),
        (JointState(np.r_[READY[:6], np.nan], np.zeros(7)), r"state.position\[6\]"),
        (JointState(READY, np.r_[np.inf, np.zeros(6)]), r"state.velocity\[0\]"),
    ],
)
def test_bad_states_raise(state, match):
    with pytest.raises(ValueError, match=match):
        small(particles=16, horizon=8).command(state)


def test_bad_goals_and_forecasts_raise():
    mpc = small(particles=16, horizon=8)
    state = JointState(READY, np.zeros(7))
    with pytest.raises(ValueError, match="out of reach"):
        mpc.command(state, goal=np.array([1.0, 0.9, 1.2]))
    with pytest.raises(ValueError, match="PoseGoal.position"):
        mpc.command(state, goal=np.array([np.nan, 0.9, 1.2]))
    with pytest.raises(ValueError, match=r"\(7,\) position"):
        mpc.command(state, goal=np.zeros(5))
    with pytest.raises(ValueError, match="HumanForecast.joints"):
        mpc.command(state, forecast=(np.zeros((25, 5, 3)), np.zeros(3)))
    with pytest.raises(ValueError, match="forecast"):
        mpc.command(state, forecast=np.zeros((25, 7, 3)))
    wrong_horizon = HumanCapsules(torch.zeros(3, 1, 3), torch.zeros(3, 1, 3), torch.tensor([0.1]), ("x",))
    with pytest.raises(ValueError, match="horizon"):
        mpc.command(state, forecast=wrong_horizon)


def test_goal_is_kept_until_changed_and_reset_forgets_it():
    mpc = small(particles=16, horizon=8)
    goal = pose_goal(mpc, READY + 0.2)
    mpc.command(JointState(READY, np.zeros(7)), goal=goal)
    assert mpc.goal == goal
    mpc.command(JointState(READY, np.zeros(7)))
    assert mpc.goal == goal
    mpc.reset()
    assert mpc.goal is None


def test_plan_describes_the_horizon():
    mpc = small(particles=16, horizon=8, growing=True)
    c = mpc.command(JointState(READY, np.zeros(7)), goal=pose_goal(mpc, READY + 0.1))
    assert c.plan.shape == (8, 7) and c.plan_ee.shape == (8, 3) and c.plan_times.shape == (8,)
    assert {"stop", "goal_pose", "joint_bounds"} <= set(c.cost_terms)
    assert sum(c.cost_terms.values()) == pytest.approx(c.cost, rel=1e-4)
    assert math.isclose(c.plan_times[-1], float(TimeStepConfig(growing=True).times(8)[-1]), rel_tol=1e-5)


def test_retreats_from_a_hand_reaching_for_the_gripper():
    mpc = small()
    ee, rotation = mpc.end_effector(READY)
    goal = PoseGoal(tuple(ee), _matrix_to_quaternion(rotation))  # hold the start pose
    start = person_at(np.zeros(3)).joints[0]
    start = start - start[6] + ee + np.array([0.5, 0.0, 0.0])
    waist = start[0] - np.array([0.0, 0.0, 0.5])

    def pose_at(t: float) -> np.ndarray:
        """The right wrist (and half-way the elbow) reach the gripper's start in 2 s."""
        pose, s = start.copy(), min(t / 2.0, 1.0)
        pose[6, 0] -= 0.5 * s
        pose[4, 0] -= 0.25 * s
        return pose

    distance = SphereCapsuleDistance(FRANKA_COARSE_SPHERES, margin=10.0)
    q, qd = READY.copy(), np.zeros(7)
    for i in range(125):
        t = i * 0.02
        future = np.stack([pose_at(t + (k + 1) / 25) for k in range(25)])  # a perfect forecast
        c = mpc.command(JointState(q, qd), forecast=HumanForecast(future, waist), goal=goal)
        assert within_limits(mpc, c)
        q, qd = c.position, c.velocity
        now = torch.tensor(pose_at(t + c.dt)[None], dtype=torch.float32)
        body = HumanCapsules.from_joints(now, torch.tensor(waist, dtype=torch.float32))
        spheres = mpc.kinematics.forward(torch.tensor(q, dtype=torch.float32).view(1, 1, 7)).spheres
        assert float(distance.reference(spheres, body)) >= 0.05
    assert np.linalg.norm(mpc.end_effector(q)[0] - ee) > 0.1  # it made way


# ----------------------------------------------------------------------------- the state envelope
_MPC_ENVELOPE = None


def _envelope_mpc() -> ArmMPC:
    """One small planner shared by the envelope properties (building one costs more than a step)."""
    global _MPC_ENVELOPE
    if _MPC_ENVELOPE is None:
        _MPC_ENVELOPE = small(particles=16, horizon=8)
    _MPC_ENVELOPE.reset()
    return _MPC_ENVELOPE


def _stoppable(mpc: ArmMPC, q: np.ndarray, qd: np.ndarray) -> bool:
    lim = mpc.config.robot.limits
    a = np.asarray(lim.a_max)
    up = np.asarray(lim.q_max) - q
    down = q - np.asarray(lim.q_min)
    return bool(
        np.all(np.maximum(qd, 0) ** 2 / (2 * a) <= up) and np.all(np.minimum(qd, 0) ** 2 / (2 * a) <= down)
    )


# Fractions of the whole envelope, edges included: 0 and 1 are the position limits, -1 and 1 the
# velocity limits.
edge_unit = st.lists(st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0.0, 1.0)), min_size=7, max_size=7)
edge_speed = st.lists(
    st.one_of(st.sampled_from([-1.0, 0.0, 1.0]), st.floats(-1.0, 1.0)), min_size=7, max_size=7
)


@settings(max_examples=25, deadline=None, derandomize=True, database=None)
@given(edge_unit, edge_speed)
def test_every_state_of_the_declared_envelope_gives_a_finite_command_within_limits(fractions, speed):
    mpc = _envelope_mpc()
    lim = mpc.config.robot.limits
    lo, hi = np.asarray(lim.q_min), np.asarray(lim.q_max)
    q = lo + np.asarray(fractions) * (hi - lo)
    qd = np.asarray(speed) * np.asarray(lim.v_max)
    c = mpc.command(JointState(q, qd), goal=pose_goal(mpc, READY))
    for field in ("acceleration", "velocity", "position", "plan", "plan_ee"):
        assert np.all(np.isfinite(getattr(c, field))), field
    assert within_limits(mpc, c)
    assert not c.status.startswith("stop: state")  # inside the envelope: never refused
    if _stoppable(mpc, q, qd):  # consistent (up to float32 rounding)
        np.testing.assert_allclose(c.velocity, qd + c.acceleration * c.dt, atol=2e-4)
        np.testing.assert_allclose(c.position, q + c.velocity * c.dt, atol=2e-4)


outside = st.tuples(
    st.integers(0, 6),
    st.sampled_from(["below", "above", "fast+", "fast-"]),
    st.floats(1e-3, 50.0),
)


@settings(max_examples=25, deadline=None, derandomize=True, database=None)
@given(outside, edge_unit, st.lists(st.floats(-0.9, 0.9), min_size=7, max_size=7))
def test_a_state_outside_the_limits_stops_and_brakes_without_jumping(where, fractions, speed):
    joint, kind, excess = where
    mpc = _envelope_mpc()
    lim = mpc.config.robot.limits
    lo, hi, vmax, amax = (np.asarray(x) for x in (lim.q_min, lim.q_max, lim.v_max, lim.a_max))
    q = lo + np.asarray(fractions) * (hi - lo)
    qd = np.asarray(speed) * vmax
    if kind == "below":
        q[joint] = lo[joint] - excess
    elif kind == "above":
        q[joint] = hi[joint] + excess
    else:
        qd[joint] = (1 if kind == "fast+" else -1) * (vmax[joint] + excess)
    c = mpc.command(JointState(q, qd), goal=pose_goal(mpc, READY))
    assert c.status.startswith("stop: state outside the joint limits") and c.stopped
    assert f"[{joint}]" in c.status
    for field in ("acceleration", "velocity", "position", "plan", "plan_ee"):
        assert np.all(np.isfinite(getattr(c, field))), field
    assert np.all(np.abs(c.acceleration) <= amax + 1e-6)  # brakes within the acceleration limit
    assert np.all(np.abs(c.velocity) <= np.abs(qd) + 1e-6)  # no joint speeds up
    assert np.all(c.velocity * qd >= -1e-6)  # braking never reverses a joint
    np.testing.assert_allclose(c.velocity, qd + c.acceleration * c.dt, atol=1e-6)  # consistent:
    np.testing.assert_allclose(c.position, q + c.velocity * c.dt, atol=1e-6)  # no jump
    assert np.isnan(c.cost) and c.cost_terms == {}


@pytest.mark.parametrize("value", [1e4, -1e30, 1e300])
@pytest.mark.parametrize("field", ["position", "velocity"])
def test_a_state_no_arm_can_have_is_a_clear_error(value, field):
    q, qd = READY.copy(), np.zeros(7)
    (q if field == "position" else qd)[2] = value
    with pytest.raises(ValueError, match=rf"state.{field}\[2\].*not a joint state"):
        _envelope_mpc().command(JointState(q, qd))


@pytest.mark.parametrize("value", [1e3, -1e30, 3e38])
def test_an_absurd_forecast_is_a_safe_stop(value):
    mpc = _envelope_mpc()
    person = person_at(np.array([-0.5, 0.9, 0.0]))
    joints = person.joints.copy()
    joints[4, 2, 0] = value
    qd = np.full(7, 0.3)
    c = mpc.command(JointState(READY, qd), forecast=HumanForecast(joints, person.waist))
    assert c.stopped and "forecast implausible" in c.status and "joints[4, 2, 0]" in c.status
    assert within_limits(mpc, c) and np.all(np.abs(c.velocity) < np.abs(qd))
    far_worst = WorstOccupancy(np.array([[0.0, value, 1.0]]), np.array([0.6]))
    assert "implausible" in mpc.command(JointState(READY, qd), forecast=far_worst).status
