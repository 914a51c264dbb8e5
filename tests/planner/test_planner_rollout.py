"""Integration of joint accelerations under the FR3 limits (plans and the executed command)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from manicast.planner.rollout import ArmRollout, ArmState, Limits, limited_step, limited_step_torch
from manicast.robot import FRANKA_COARSE_SPHERES, READY_POSE, FrankaKinematics

KIN = FrankaKinematics(spheres=FRANKA_COARSE_SPHERES, dtype=torch.float64)
LIM = Limits(KIN.limits.q_min, KIN.limits.q_max, KIN.limits.v_max, KIN.limits.a_max)
DT = 0.02
EPS = 1e-9


@pytest.fixture(autouse=True)
def one_torch_thread():
    """One torch thread: small batched ops on a shared, loaded CPU are far slower on two."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def within(q, qd, qdd) -> bool:
    return bool(
        torch.all(q >= LIM.q_min - EPS)
        and torch.all(q <= LIM.q_max + EPS)
        and torch.all(qd.abs() <= LIM.v_max + EPS)
        and torch.all(qdd.abs() <= LIM.a_max + EPS)
    )


unit = st.floats(0.0, 1.0, allow_nan=False)
signed = st.floats(-1.0, 1.0, allow_nan=False)


def state_from(fractions, speeds):
    q = LIM.q_min + torch.tensor(fractions, dtype=torch.float64) * (LIM.q_max - LIM.q_min)
    qd = torch.tensor(speeds, dtype=torch.float64) * LIM.v_max
    return q, qd


def stoppable(q, qd) -> bool:
    """Whether every joint can stop before its limits at full deceleration."""
    stop = qd.square() / (2 * LIM.a_max)
    up = torch.where(qd > 0, q + stop <= LIM.q_max + EPS, torch.ones_like(q, dtype=torch.bool))
    down = torch.where(qd < 0, q - stop >= LIM.q_min - EPS, torch.ones_like(q, dtype=torch.bool))
    return bool(torch.all(up & down))


@settings(max_examples=200, deadline=None)
@given(
    st.lists(unit, min_size=7, max_size=7),
    st.lists(signed, min_size=7, max_size=7),
    st.lists(st.floats(-50.0, 50.0, allow_nan=False), min_size=7, max_size=7),
)
def test_limited_step_always_respects_the_limits(fractions, speeds, acc):
    q, qd = state_from(fractions, speeds)
    for step in (limited_step, limited_step_torch):  # the compiled one (where numba is), the reference
        check_limited_step(step, q, qd, torch.tensor(acc, dtype=torch.float64))


def check_limited_step(step, q, qd, acc):
    q1, qd1, qdd1 = step(q, qd, acc, DT, LIM)
    assert within(q1, qd1, qdd1)
    if stoppable(q, qd):
        # consistent semi-implicit Euler from a state that can still stop
        assert torch.allclose(qd1, qd + qdd1 * DT, atol=1e-9)
        assert torch.allclose(q1, q + qd1 * DT, atol=1e-9)
        assert stoppable(q1, qd1)


def test_pushing_into_a_position_limit_brakes_before_it():
    q = torch.tensor(READY_POSE, dtype=torch.float64)
    qd = torch.zeros(7, dtype=torch.float64)
    push = LIM.a_max.clone()  # full acceleration towards every upper limit
    for _ in range(400):
        q, qd, qdd = limited_step(q, qd, push, DT, LIM)
        assert within(q, qd, qdd)
        assert stoppable(q, qd)
    assert torch.all(qd.abs() < 0.2)  # parked at the limits
    assert torch.all(LIM.q_max - q < 0.01)


def test_plans_stay_within_limits_and_report_applied_accelerations():
    rollout = ArmRollout(KIN, LIM, torch.full((30,), DT, dtype=torch.float64), [])
    state = ArmState(
        torch.tensor(READY_POSE, dtype=torch.float64),
        0.9 * LIM.v_max,
        torch.zeros(7, dtype=torch.float64),
    )
    g = torch.Generator().manual_seed(0)
    actions = 40.0 * torch.randn(64, 30, 7, generator=g, dtype=torch.float64)
    q, qd, qdd = rollout.integrate(state, actions)
    assert within(q, qd, qdd)
    # the applied accelerations reproduce the velocities
    assert torch.allclose(state.qd + torch.cumsum(qdd * DT, dim=1), qd, atol=1e-9)


def test_plan_integration_matches_stepping_inside_the_limits():
    rollout = ArmRollout(KIN, LIM, torch.full((10,), DT, dtype=torch.float64), [])
    q0 = torch.tensor(READY_POSE, dtype=torch.float64)
    state = ArmState(q0, torch.zeros(7, dtype=torch.float64), torch.zeros(7, dtype=torch.float64))
    actions = torch.linspace(-1, 1, 70, dtype=torch.float64).reshape(1, 10, 7)
    q, qd, _ = rollout.integrate(state, actions)
    qs, qds = q0, torch.zeros(7, dtype=torch.float64)
    for h in range(10):
        qs, qds, _ = limited_step(qs, qds, actions[0, h], DT, LIM)
        np.testing.assert_allclose(q[0, h], qs, atol=1e-12)
        np.testing.assert_allclose(qd[0, h], qds, atol=1e-12)
