"""The fused numba rollout against the reference torch rollout: same costs, same command.

Both rollouts score the same fixed state and the same fixed samples, so any difference is float32
arithmetic (fused multiply-adds, reordered sums): per-term costs agree to 5e-5 of the term's range
(float32 has 24 bits, about 6e-8; the kinematics chain, the 6x6 Cholesky and the sums over terms
cost a few hundred roundings), hinge terms are zero exactly where the reference's are (the culling
only skips groups whose exact cost is zero), and the best particle is the same particle.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from manicast.planner import _fused_kernels
from manicast.planner.bench import reach_goal, reaching_person_joints
from manicast.planner.costs import RolloutBatch, StopCost
from manicast.planner.fused import FusedArmRollout, fused_unavailable
from manicast.planner.human import HumanForecast, WorstOccupancy
from manicast.planner.mpc import ArmMPC, ArmMPCConfig, JointState
from manicast.planner.rollout import ArmRollout
from manicast.robot.config import READY_POSE

pytestmark = pytest.mark.skipif(not _fused_kernels.AVAILABLE, reason="numba is not installed")

#: A folded configuration whose wrist nearly touches the shoulder (self-collision gap ~3 cm).
_FOLDED_END = np.array([0.222, 1.77, -0.14, -2.768, 0.346, 0.814, -1.776])
FOLDED = np.asarray(READY_POSE) + 0.45 * (_FOLDED_END - np.asarray(READY_POSE))
#: Relative tolerance on each term (of its largest value over the batch), see the module docstring.
TERM_TOL = 5e-5


@pytest.fixture(autouse=True)
def one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def planner(rollout: str, **changes) -> ArmMPC:
    return ArmMPC(replace(ArmMPCConfig(device="cpu", rollout=rollout), **changes))


def scene(mpc: ArmMPC, q: np.ndarray, distance: float, worst: bool = False):
    """Goal, and a person ``distance`` m in front of the gripper (forecast or WORST spheres)."""
    _, goal = reach_goal(mpc)
    ee, _ = mpc.end_effector(q)
    joints, waist = reaching_person_joints(ee, distance)
    person = WorstOccupancy.from_pose(joints[0]) if worst else HumanForecast(joints, waist)
    return goal, person


def both_rollouts(q: np.ndarray, qd: np.ndarray, distance: float, worst: bool = False):
    """Reference and fused rollouts of one planner, scene set, and the arm state."""
    mpc = planner("torch")
    goal, person = scene(mpc, q, distance, worst)
    mpc.command(JointState(q, qd), forecast=person, goal=goal)  # sets the scene of the rollout
    ref = mpc.rollout
    assert type(ref) is ArmRollout
    fused = FusedArmRollout(ref.kinematics, ref.limits, ref.durations, ref.costs)
    fused.set_scene(ref.human, ref.goal, ref.forecast)
    return mpc, ref, fused, mpc._state(JointState(q, qd))


def fixed_samples(mpc: ArmMPC, scale: float) -> torch.Tensor:
    """The controller's particles, spread ``scale`` times wider (reaching limits and folds)."""
    g = torch.Generator().manual_seed(3)
    noise = torch.randn(mpc.config.mppi.num_particles, mpc.config.mppi.horizon, 7, generator=g)
    return mpc.controller.mean_actions + scale * mpc.controller.std * noise


def assert_same_costs(ref, fused, arm, actions):
    with torch.no_grad():
        total_r, applied_r = ref(arm, actions)
        total_f, applied_f = fused(arm, actions)
    torch.testing.assert_close(applied_f, applied_r, rtol=0.0, atol=1e-5)
    assert list(fused.last_terms) == list(ref.last_terms)
    for name, value in ref.last_terms.items():
        scale = max(1.0, float(value.abs().max()))
        torch.testing.assert_close(fused.last_terms[name], value, rtol=0.0, atol=TERM_TOL * scale, msg=name)
        if name in ("self_collision", "human_collision", "joint_bounds", "manipulability"):
            # hinges: zero where the reference is zero, up to values within the tolerance
            assert torch.all(
                (fused.last_terms[name] == 0) | (value > 0) | (fused.last_terms[name] < TERM_TOL * scale)
            )
    torch.testing.assert_close(total_f, total_r, rtol=0.0, atol=TERM_TOL * float(total_r.abs().max()))
    discount = torch.pow(0.98, torch.arange(total_r.shape[1], dtype=torch.float32))
    assert int((total_f * discount).sum(1).argmin()) == int((total_r * discount).sum(1).argmin())
    return ref.last_terms


@pytest.mark.parametrize("scale", [1.0, 40.0])
def test_fused_costs_match_the_reference_near_a_person(scale):
    q = np.asarray(READY_POSE)
    mpc, ref, fused, arm = both_rollouts(q, np.zeros(7), distance=0.25)
    terms = assert_same_costs(ref, fused, arm, fixed_samples(mpc, scale))
    assert float(terms["human_collision"].max()) > 0  # the person is within the margin
    if scale > 1:
        assert float(terms["joint_bounds"].max()) > 0 and float(terms["manipulability"].max()) > 0


def test_fused_costs_match_the_reference_folded_and_worst_case():
    qd = np.array([0.3, -0.2, 0.1, 0.4, -0.3, 0.2, 0.5])
    mpc, ref, fused, arm = both_rollouts(FOLDED, qd, distance=0.4, worst=True)
    terms = assert_same_costs(ref, fused, arm, fixed_samples(mpc, 3.0))
    assert float(terms["self_collision"].max()) > 0  # wrist against shoulder


def test_fused_and_reference_planners_choose_the_same_command():
    q = np.asarray(READY_POSE)
    qd = np.array([0.1, -0.1, 0.0, 0.2, 0.0, -0.1, 0.1])
    commands = {}
    for rollout in ("torch", "fused"):
        mpc = planner(rollout)
        goal, person = scene(mpc, q, 0.3)
        commands[rollout] = [mpc.command(JointState(q, qd), forecast=person, goal=goal) for _ in range(3)]
    assert type(planner("auto").rollout) is FusedArmRollout
    for ref, fused in zip(commands["torch"], commands["fused"], strict=True):
        # MPPI's softmax turns cost differences of ~1e-5 (relative) into weight differences of
        # the same order: the averaged command agrees to ~1e-4 of the 2 rad/s^2 sampling range
        np.testing.assert_allclose(fused.acceleration, ref.acceleration, rtol=0, atol=2e-4)
        np.testing.assert_allclose(fused.velocity, ref.velocity, rtol=0, atol=1e-5)
        np.testing.assert_allclose(fused.position, ref.position, rtol=0, atol=1e-6)
        assert fused.status == ref.status == "ok"
        assert fused.cost == pytest.approx(ref.cost, rel=1e-4)
        assert set(fused.cost_terms) == set(ref.cost_terms)


class SphereHeight:
    """A task term that reads what the kernel does not fuse: sphere heights and the tool axis."""

    def __call__(self, batch: RolloutBatch, forecast) -> torch.Tensor:
        assert batch.spheres is not None
        return batch.spheres[..., 2].mean(dim=-1) + (1.0 - batch.ee_rotation[..., 2, 2])


class ToolDown:
    """A task term that says it reads nothing beyond the pose (``requires``, as the stirring task)."""

    requires = frozenset()

    def __init__(self) -> None:
        self.saw_spheres: bool | None = None

    def __call__(self, batch: RolloutBatch, forecast) -> torch.Tensor:
        self.saw_spheres = batch.spheres is not None
        return 1.0 - batch.ee_rotation[..., 2, 2] + batch.ee_position[..., 2]


class Stop2(StopCost):
    """A subclass of a fused term: it must run its own ``forward``, not the kernel's."""

    def forward(self, batch: RolloutBatch) -> torch.Tensor:
        return 2.0 * super().forward(batch)


def test_terms_the_kernel_does_not_know_run_on_the_kernel_outputs():
    mpc = planner("torch")
    ref = ArmMPC(mpc.config, task_costs=[SphereHeight()]).rollout
    goal, person = scene(mpc, np.asarray(READY_POSE), 0.3)
    terms = [Stop2(t.config) if type(t) is StopCost else t for t in ref.costs]
    ref = ArmRollout(ref.kinematics, ref.limits, ref.durations, terms)
    fused = FusedArmRollout(ref.kinematics, ref.limits, ref.durations, terms)
    assert {t.name for t in fused.generic} == {"stop", "task"}
    mpc.command(JointState(np.asarray(READY_POSE), np.zeros(7)), forecast=person, goal=goal)
    for r in (ref, fused):
        r.set_scene(mpc.rollout.human, mpc.rollout.goal, mpc.rollout.forecast)
    arm = mpc._state(JointState(np.asarray(READY_POSE), np.zeros(7)))
    terms_out = assert_same_costs(ref, fused, arm, fixed_samples(mpc, 2.0))
    assert {"stop", "task", "human_collision"} <= set(terms_out)


def test_sphere_centres_are_written_only_for_a_task_term_that_reads_them():
    mpc = planner("fused")
    goal, person = scene(mpc, np.asarray(READY_POSE), 0.3)
    state = JointState(np.asarray(READY_POSE), np.zeros(7))
    reads = {"undeclared": SphereHeight(), "declared": ToolDown()}
    planners = {name: ArmMPC(mpc.config, task_costs=[cost]) for name, cost in reads.items()}
    assert planners["undeclared"].rollout.generic_reads_spheres  # no ``requires``: everything
    assert not planners["declared"].rollout.generic_reads_spheres
    from manicast.tasks.handover.cost import HandoverTask
    from manicast.tasks.stirring.cost import StirringTask
    from manicast.tasks.table_setting.cost import TableSettingTask

    assert StirringTask.requires == HandoverTask.requires == frozenset()
    assert "spheres" in TableSettingTask.requires  # its clearance term reads them
    # Writing them or not changes no bit of the plan (they are an output only).
    forced_cost = ToolDown()
    forced = ArmMPC(mpc.config, task_costs=[forced_cost])
    forced.rollout.generic_reads_spheres = True
    with torch.no_grad():
        for _ in range(3):
            a = planners["declared"].command(state, forecast=person, goal=goal)
            b = forced.command(state, forecast=person, goal=goal)
            np.testing.assert_array_equal(a.acceleration, b.acceleration)
            assert a.cost == b.cost
    assert reads["declared"].saw_spheres is False and forced_cost.saw_spheres is True


def test_the_pose_is_copied_particle_major_by_each_range():
    rng = np.random.default_rng(0)
    ee = rng.standard_normal((6, 12, 5)).astype(np.float32)  # (H, 12, K)
    position = np.full((5, 6, 3), np.nan, np.float32)
    rotation = np.full((5, 6, 9), np.nan, np.float32)
    for start, stop in ((0, 2), (2, 5), (5, 6)):
        _fused_kernels.split_pose(ee, position, rotation, start, stop)
    view = torch.from_numpy(ee).permute(2, 0, 1)  # (K, H, 12), what _batch_from copied before
    np.testing.assert_array_equal(position, view[..., :3].contiguous().numpy())
    np.testing.assert_array_equal(rotation, view[..., 3:].contiguous().numpy())


def test_fused_batch_carries_what_every_term_reads():
    q = np.asarray(READY_POSE)
    mpc, ref, fused, arm = both_rollouts(q, np.zeros(7), distance=0.3)
    actions = fixed_samples(mpc, 1.0)
    with torch.no_grad():
        a, b = ref.batch(arm, actions), fused.batch(arm, actions)
    for name in ("q", "qd", "qdd", "ee_position", "ee_rotation", "spheres", "manipulability"):
        torch.testing.assert_close(getattr(b, name), getattr(a, name), rtol=0, atol=2e-5, msg=name)
    assert set(b.other_spheres) == set(a.other_spheres)
    for term in ref.costs:
        if term.active(a):
            scale = max(1.0, float(term(a).abs().max()))
            torch.testing.assert_close(term(b), term(a), rtol=0, atol=TERM_TOL * scale, msg=term.name)


def test_fused_rollout_says_where_it_cannot_run():
    mpc = planner("torch")
    assert fused_unavailable(mpc.kinematics, torch.device("cpu"), torch.float64) is not None
    with pytest.raises(ValueError, match="float32"):
        planner("fused", dtype="float64")
    assert type(planner("auto", dtype="float64").rollout) is ArmRollout
    with pytest.raises(ValueError, match="rollout"):
        ArmMPCConfig(rollout="fast")


def closed_loop_commands(mpc: ArmMPC, distance: float, steps: int) -> np.ndarray:
    """``(steps, ...)`` each command's position, plan and cost, in closed loop from the ready pose."""
    q0 = np.asarray(READY_POSE, dtype=np.float64)
    goal, person = scene(mpc, q0, distance)
    state, out = JointState(q0, np.zeros(7)), []
    for _ in range(steps):
        c = mpc.command(state, forecast=person, goal=goal)
        state = JointState(c.position, c.velocity)
        out.append(np.concatenate([c.position, c.plan.ravel(), [c.cost]]))
    return np.array(out)


def test_reused_rollout_outputs_give_the_same_commands_and_leave_batches_alone():
    def commands(reuse: bool) -> np.ndarray:
        mpc = planner("fused", mppi=replace(ArmMPCConfig().mppi, num_particles=64, horizon=12))
        mpc.rollout.reuse_outputs = reuse
        return closed_loop_commands(mpc, 0.5, 8)

    np.testing.assert_array_equal(commands(True), commands(False))
    # batch() and plan() outputs are fresh: a later controller rollout does not overwrite them
    mpc = planner("fused", mppi=replace(ArmMPCConfig().mppi, num_particles=16, horizon=6))
    q0 = np.asarray(READY_POSE, dtype=np.float64)
    goal, person = scene(mpc, q0, 0.5)
    mpc.command(JointState(q0, np.zeros(7)), forecast=person, goal=goal)
    rollout, arm = mpc.rollout, mpc._state(JointState(q0, np.zeros(7)))
    actions = mpc.controller.sample()
    batch = rollout.batch(arm, actions)
    kept = batch.q.clone()
    applied = rollout(arm, actions)[1]  # the controller's rollout: its outputs are reused
    first = applied.clone()
    rollout(arm, 0.5 * actions)
    assert torch.equal(batch.q, kept)
    assert not torch.equal(applied, first)  # overwritten by the next controller rollout, as documented
    np.testing.assert_array_equal(rollout(arm, actions)[1].numpy(), first.numpy())


@pytest.mark.parametrize("threads", [2, 3, 30, 31])
def test_a_rollout_split_over_threads_gives_the_same_bits(threads):
    """Each horizon step is the same compiled code on the same inputs in any range: equality is exact."""
    q = FOLDED
    mpc, ref, one, arm = both_rollouts(q, 0.3 * np.ones(7), distance=0.25)
    split = FusedArmRollout(ref.kinematics, ref.limits, ref.durations, ref.costs, threads=threads)
    split.set_scene(ref.human, ref.goal, ref.forecast)
    actions = fixed_samples(mpc, 3.0)
    with torch.no_grad():
        a = one.run(arm, actions, with_spheres=True)
        b = split.run(arm, actions, with_spheres=True)
        total_a, applied_a = one(arm, actions)
        total_b, applied_b = split(arm, actions)
    for name in ("q", "qd", "qdd", "costs", "ee", "spheres"):
        np.testing.assert_array_equal(b[name].numpy(), a[name].numpy(), err_msg=name)
    assert float(a["costs"][_fused_kernels.HUMAN_COLLISION].abs().sum()) > 0  # the human term is live
    assert float(a["costs"][_fused_kernels.SELF_COLLISION].abs().sum()) > 0  # and the folded arm's
    np.testing.assert_array_equal(total_b.numpy(), total_a.numpy())
    np.testing.assert_array_equal(applied_b.numpy(), applied_a.numpy())


def test_planners_with_split_rollouts_give_the_same_commands():
    def commands(threads: int) -> np.ndarray:
        mpc = planner("fused", rollout_threads=threads)
        assert mpc.rollout.threads == threads
        return closed_loop_commands(mpc, 0.4, 6)

    np.testing.assert_array_equal(commands(2), commands(1))


def test_horizon_chunks_cover_the_horizon_once():
    from manicast.planner.fused import horizon_chunks

    assert horizon_chunks(30, 1) == [(0, 30)]
    assert horizon_chunks(30, 2) == [(0, 15), (15, 30)]
    assert horizon_chunks(7, 3) == [(0, 3), (3, 5), (5, 7)]
    assert horizon_chunks(2, 5) == [(0, 1), (1, 2)]
    with pytest.raises(ValueError, match="rollout_threads"):
        ArmMPCConfig(rollout_threads=0)
    ref = planner("torch")
    with pytest.raises(ValueError, match="threads"):
        FusedArmRollout(ref.kinematics, ref.limits, ref.durations, [], threads=0)


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="no fork on this platform")
def test_a_forked_child_computes_its_ranges_in_turn_with_the_same_results():
    """numba's GNU OpenMP threads do not survive a fork: a child computes its ranges in turn."""
    import multiprocessing as mp

    q = np.asarray(READY_POSE)
    mpc, ref, _, arm = both_rollouts(q, np.zeros(7), distance=0.4)
    split = FusedArmRollout(ref.kinematics, ref.limits, ref.durations, ref.costs, threads=2)
    split.set_scene(ref.human, ref.goal, ref.forecast)
    actions = fixed_samples(mpc, 1.0)
    with torch.no_grad():
        expected = split(arm, actions)[0].numpy().copy()  # the parent's parallel threads exist now
    ctx = mp.get_context("fork")
    queue = ctx.Queue()

    def child() -> None:
        with torch.no_grad():
            queue.put(split(arm, actions)[0].numpy().copy())

    proc = ctx.Process(target=child)
    proc.start()
    try:
        got = queue.get(timeout=60)
        proc.join(timeout=60)
    finally:
        if proc.is_alive():  # a hung child must not outlive the test
            proc.kill()
            proc.join()
    assert proc.exitcode == 0
    np.testing.assert_array_equal(got, expected)


def test_one_plans_joints_and_tcp_are_the_rollouts():
    """``plan`` (integration, then the TCP alone) against a whole rollout of that one particle."""
    q = np.asarray(READY_POSE)
    mpc, _, fused, arm = both_rollouts(q, np.full(7, 0.3), distance=0.4)
    actions = fixed_samples(mpc, 2.0)[:3]
    for plan_actions in actions:
        with torch.no_grad():
            out = fused.run(arm, plan_actions.unsqueeze(0))
            plan_q, plan_tcp = fused.plan(arm, plan_actions)
        assert plan_q.shape == (mpc.config.mppi.horizon, 7) and plan_tcp.shape == (mpc.config.mppi.horizon, 3)
        assert torch.equal(plan_q, out["q"][0])  # the same integration kernel
        torch.testing.assert_close(plan_tcp, out["ee"][0, :, :3], rtol=0.0, atol=2e-6)  # fast-math kinematics
    with pytest.raises(ValueError, match="FusedArmRollout.plan: actions"):
        fused.plan(arm, actions[0, :5])
    with pytest.raises(ValueError, match="FusedArmRollout.plan: state"):
        fused.plan(type(arm)(arm.q[:6], arm.qd, arm.qdd), actions[0])
