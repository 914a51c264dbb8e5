"""Benchmark of one full MPC step against pytorch_kinematics and pytorch_mppi, in one process.

What is timed (milliseconds; median and p99; the three step timings interleaved call by call so
load from other processes hits all alike):

* ``mpc_step_ms``: one :meth:`ArmMPC.command` with the paper's configuration (sampling, rollout,
  every cost term including the human collision against a 7-joint forecast of a person reaching
  towards the gripper, update, the limited command), inside a closed-loop reach so the particle
  distribution is a realistic one;
* ``mpc_step_alone_ms``: the same step again, timed in a run of its own steps right after (when
  something else was interleaved): interleaved, each step starts after the others' rollouts have
  moved their own memory through the caches (measured at load 12: median 11.5 ms interleaved,
  7.5 ms alone); alone is how the live MPC thread runs it. Both carry ``gc_in_steps``, the
  garbage collections that ran inside our steps, warm-up included (count, full ones, total and
  longest ms: :func:`gc_summary`): interleaved, the others' garbage is collected in ours;
* ``mpc_step_serial_ms`` (with ``rollout_threads`` > 1): the same planner with one rollout thread,
  in its own closed loop, interleaved (``ratio_to_serial``), and ``mpc_step_serial_alone_ms``,
  its own steps in a row after ours alone (``ratio_alone_to_serial``: ours alone over it);
* ``mpc_step_reference_ms``: the same step with the reference torch rollout
  (``ArmMPCConfig.rollout="torch"``: :class:`~manicast.planner.rollout.ArmRollout`), in its own
  closed loop, when ours runs the fused one (``rollout``; ``ratio_to_reference``);
* ``pytorch_kinematics_fk_ms``: pytorch_kinematics forward kinematics of the same K x H
  configurations (pybullet_data's ``franka_panda/panda.urdf``, TCP frame), alone;
* ``pytorch_mppi_step_ms``: one ``MPPI.command()`` of pytorch_mppi with pytorch_kinematics on the
  same reaching cost (goal position and orientation error, same weights), same K, H and noise;
* convergence: both controllers reach the same goal pose from the same start in closed loop;
  the simulated time until the end-effector error drops below 1 cm, and the wall time spent;
* ``risk_bounded``: the human-collision term alone on the same rollout batch, against the plain
  forecast and against the same forecast with calibrated radii (:data:`BENCH_RADII`: the capsules
  inflated per step, :func:`~manicast.planner.human.inflate_capsules`), timed call by call in
  turn; ``ratio`` is the median time of the inflated over the plain term (the target: <= 1.1).

pytorch_kinematics and pytorch_mppi are development dependencies, imported here only.
"""

from __future__ import annotations

import contextlib
import gc
import logging
import math
import os
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, replace
from functools import partial
from typing import Any

import numpy as np
import torch

from manicast.planner.config import MPPIConfig
from manicast.planner.costs import GoalPoseCostConfig
from manicast.planner.fused import FusedArmRollout
from manicast.planner.goal import PoseGoal
from manicast.planner.human import HumanForecast
from manicast.planner.mpc import ArmMPC, ArmMPCConfig, JointState
from manicast.planner.rollout import ArmRollout, limited_step
from manicast.robot.config import READY_POSE

logger = logging.getLogger(__name__)

#: Start configuration and goal offset of the benchmark reach (joint-space offset from READY).
GOAL_OFFSET: tuple[float, ...] = (0.3, -0.4, 0.0, 0.5, -0.3, 0.2, 0.0)
#: Calibrated radius of the benchmark person at forecast time t (s): ``a + b t`` metres for every
#: joint (the growth of CVM's split-conformal radii at alpha = 0.1 on generated handovers: about
#: 3 cm after 0.04 s and 22 cm after 1 s).
BENCH_RADII: tuple[float, float] = (0.02, 0.20)


@dataclass(frozen=True)
class BenchConfig:
    """Options of :func:`bench_mpc`.

    Attributes:
        particles: K.
        horizon: H.
        steps: timed steps of each controller.
        warmup: untimed steps first (also moves the arm into the reach).
        human: include the human-collision term with a forecast (the target's setting).
        baselines: also time pytorch_kinematics and pytorch_mppi.
        converge_seconds: simulated-time budget of each convergence run (0 skips them).
        seed: sampling seed.
        threads: torch CPU threads (0 keeps torch's default).
        rollout: our rollout, ``ArmMPCConfig.rollout`` (``"auto"``: fused on the CPU).
        rollout_threads: ``ArmMPCConfig.rollout_threads`` of ours (the fused rollout's kernel split
            over this many threads); above 1, the same planner with one rollout thread is timed too,
            interleaved (``mpc_step_serial_ms``, ``ratio_to_serial``).
        reference: also time the reference torch rollout when ours is another one.
        defer_full_gc: time under the live runtime's garbage-collector policy
            (``LiveConfig.defer_full_gc``): the objects that exist when the timing starts are
            frozen and full (generation 2) collections wait until it ends; young collections
            still run. False: Python's defaults, under which a full collection (measured 333 ms
            under load) lands in some timed call, ours included (:func:`gc_summary`).
    """

    particles: int = 500
    horizon: int = 30
    steps: int = 40
    warmup: int = 10
    human: bool = True
    baselines: bool = True
    converge_seconds: float = 4.0
    seed: int = 0
    threads: int = 1
    rollout: str = "auto"
    rollout_threads: int = 1
    reference: bool = True
    defer_full_gc: bool = True


def summary(times_s: list[float]) -> dict[str, float]:
    """Median and p99 of durations in seconds, as milliseconds."""
    arr = np.asarray(times_s) * 1000.0
    return {"median": float(np.median(arr)), "p99": float(np.percentile(arr, 99)), "n": len(arr)}


def reach_goal(mpc: ArmMPC) -> tuple[np.ndarray, PoseGoal]:
    """The benchmark's start configuration and a reachable goal pose (FK of an offset pose)."""
    q0 = np.asarray(READY_POSE, dtype=np.float64)
    position, rotation = mpc.end_effector(q0 + np.asarray(GOAL_OFFSET))
    return q0, PoseGoal(tuple(position), _matrix_to_quaternion(rotation))


def _matrix_to_quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """``(w, x, y, z)`` of a rotation matrix (Shepperd's method)."""
    trace = float(np.trace(r))
    q: tuple[Any, ...]
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (r[j, i] + r[i, j]) / s
        v[k] = (r[k, i] + r[i, k]) / s
        q = ((r[k, j] - r[j, k]) / s, *v)
    w, x, y, z = (float(c) for c in q)
    return (w, x, y, z)


def reaching_person_joints(ee: np.ndarray, distance: float) -> tuple[np.ndarray, np.ndarray]:
    """A person facing the robot whose right hand reaches 0.35 m towards the gripper over 1 s.

    Args:
        ee: ``(3,)`` end-effector position, metres (world frame).
        distance: how far in front of the gripper (along +x) the right wrist starts, metres.

    Returns:
        ``(joints (25, 7, 3), waist (3,))``: a 25 Hz forecast in FORECAST_JOINTS order, metres.
    """
    pose = np.array(
        [
            [0.0, 0.0, 1.45],
            [0.0, -0.2, 1.40],
            [0.0, 0.2, 1.40],
            [0.0, -0.25, 1.12],
            [-0.05, 0.25, 1.15],
            [-0.28, -0.25, 1.12],
            [-0.40, 0.22, 1.20],
        ]
    )
    pose = pose - pose[6] + np.asarray(ee, dtype=np.float64) + np.array([distance, 0.0, 0.05])
    reach = np.linspace(0.0, -0.35, 25)[:, None] * np.array([1.0, 0.0, 0.0])
    joints = np.repeat(pose[None], 25, axis=0)
    joints[:, 4] += 0.5 * reach  # the right elbow follows half-way
    joints[:, 6] += reach
    return joints, pose[0] - np.array([0.0, 0.0, 0.5])


def reaching_person(mpc: ArmMPC, q0: np.ndarray) -> HumanForecast:
    """A person 0.6 m in front of the gripper whose right hand reaches towards it over 1 s."""
    ee, _ = mpc.end_effector(q0)
    return HumanForecast(*reaching_person_joints(ee, 0.6))


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence C-level stderr (the URDF parser prints every unknown tag)."""
    fd = os.dup(2)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(fd, 2)
            os.close(fd)


def panda_chain(dtype: torch.dtype = torch.float32) -> Any:
    """pytorch_kinematics serial chain of pybullet_data's Panda, to its grasp target."""
    import pybullet_data
    import pytorch_kinematics as pk

    path = os.path.join(pybullet_data.getDataPath(), "franka_panda", "panda.urdf")
    with open(path, "rb") as f, _quiet_stderr(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chain = pk.build_serial_chain_from_urdf(f.read(), "panda_grasptarget")
    return chain.to(dtype=dtype)


class PytorchMPPIReacher:
    """pytorch_mppi on the same reach: acceleration control, same limits, same pose cost.

    The arm is pybullet's Panda (same kinematic chain as the FR3) through pytorch_kinematics; the
    goal is expressed in its base frame. State ``(q, qd)`` (14,), action ``qdd`` (7,).
    """

    def __init__(self, mpc: ArmMPC, goal: PoseGoal, particles: int, horizon: int, seed: int):
        from pytorch_mppi import MPPI as TorchMPPI

        self.chain = panda_chain()
        cfg = mpc.config
        self.dt = mpc.dt
        lim = mpc.limits
        self.limits = lim
        base = torch.as_tensor(cfg.robot.base_position, dtype=torch.float32)
        rot = torch.as_tensor(cfg.robot.base_rotation, dtype=torch.float32).reshape(3, 3)
        self.goal_pos = rot.T @ (torch.as_tensor(goal.position, dtype=torch.float32) - base)
        goal_rot = goal.rotation
        self.goal_rot = None if goal_rot is None else rot.T @ torch.as_tensor(goal_rot, dtype=torch.float32)
        pose = cfg.costs["goal_pose"]
        assert isinstance(pose, GoalPoseCostConfig)
        self.position_weight = pose.weight * pose.position_weight
        self.orientation_weight = pose.weight * pose.orientation_weight
        a = cfg.acceleration_scale * lim.a_max
        std = cfg.mppi.init_std * a
        torch.manual_seed(seed)
        self.controller = TorchMPPI(
            self.dynamics,
            self.running_cost,
            nx=14,
            noise_sigma=torch.diag(std.square()),
            num_samples=particles,
            horizon=horizon,
            lambda_=cfg.mppi.beta,
            u_min=-a,
            u_max=a,
            device="cpu",
        )

    def dynamics(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Semi-implicit Euler under the velocity and position limits, ``(K, 14)``."""
        lim = self.limits
        q, qd = state[:, :7], state[:, 7:]
        qd = torch.clamp(qd + action * self.dt, -lim.v_max, lim.v_max)
        q = torch.clamp(q + qd * self.dt, lim.q_min, lim.q_max)
        return torch.cat([q, qd], dim=1)

    def pose_error(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Position distance (m) and orientation error of configurations ``(N, 7)``."""
        m = self.chain.forward_kinematics(q).get_matrix()
        dist = (m[:, :3, 3] - self.goal_pos).norm(dim=-1)
        if self.goal_rot is None:
            return dist, torch.zeros_like(dist)
        cos = (m[:, :3, :3] * self.goal_rot).sum(dim=-2)
        return dist, (2.0 - 2.0 * cos).clamp(min=0.0).sqrt().sum(-1)

    def running_cost(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The goal-pose cost of :class:`~manicast.planner.costs.GoalPoseCost`, ``(K,)``."""
        dist, rot = self.pose_error(state[:, :7])
        return self.position_weight * dist + self.orientation_weight * rot

    def command(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One pytorch_mppi step and its limited integration: next ``(q, qd)``."""
        state = torch.as_tensor(np.concatenate([q, qd]), dtype=torch.float32)
        action = self.controller.command(state)
        q1, qd1, _ = limited_step(state[:7], state[7:], action, self.dt, self.limits)
        return q1.numpy().astype(np.float64), qd1.numpy().astype(np.float64)

    def error(self, q: np.ndarray) -> float:
        """End-effector position error (m) of one configuration."""
        dist, _ = self.pose_error(torch.as_tensor(q, dtype=torch.float32).reshape(1, 7))
        return float(dist[0])


def _converge(
    step: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    error: Callable[[np.ndarray], float],
    q0: np.ndarray,
    dt: float,
    seconds: float,
) -> dict[str, float | None]:
    """Closed-loop reach: simulated seconds until the error is below 1 cm (None: never)."""
    q, qd = q0.copy(), np.zeros_like(q0)
    start = time.perf_counter()
    reached = None
    steps = int(round(seconds / dt))
    for i in range(steps):
        q, qd = step(q, qd)
        if error(q) < 0.01:
            reached = (i + 1) * dt
            break
    return {
        "reached_s": reached,
        "final_error_m": error(q),
        "wall_s": time.perf_counter() - start,
        "budget_s": seconds,
    }


def time_calls(fns: dict[str, Callable[[], None]], warmup: int, steps: int) -> dict[str, Any]:
    """Median and p99 (ms, :func:`summary`) of each function's call time, the calls interleaved.

    Args:
        fns: name -> function to time.
        warmup: untimed rounds of calls first.
        steps: timed rounds.
    """
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(steps):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: summary(values) for name, values in times.items()}


@contextlib.contextmanager
def collections_in(fn: Callable[[], None]) -> Iterator[tuple[Callable[[], None], list[tuple[int, float]]]]:
    """``fn`` wrapped to record the garbage collections that run inside its calls.

    Yields ``(wrapped, collected)``: ``collected`` gets ``(generation, seconds)`` of every
    collection that started during a call of ``wrapped`` (clear it between phases). The callback
    is removed after.
    """
    collected: list[tuple[int, float]] = []
    inside = [False]
    started = [0.0]

    def callback(phase: str, info: dict[str, Any]) -> None:
        if not inside[0]:
            return
        if phase == "start":
            started[0] = time.perf_counter()
        else:
            collected.append((int(info["generation"]), time.perf_counter() - started[0]))

    def wrapped() -> None:
        inside[0] = True
        try:
            fn()
        finally:
            inside[0] = False

    gc.callbacks.append(callback)
    try:
        yield wrapped, collected
    finally:
        gc.callbacks.remove(callback)


@contextlib.contextmanager
def deferred_full_gc() -> Iterator[None]:
    """The live runtime's collector policy for a block: existing objects frozen, no full collections.

    As ``manicast.runtime.live.live_threading`` with ``defer_full_gc``: ``gc.collect()``, then
    ``gc.freeze()`` and a generation-2 threshold no block reaches; restored (and unfrozen) after.
    """
    old = gc.get_threshold()
    gc.collect()
    gc.freeze()
    gc.set_threshold(old[0], old[1], 2**30)
    try:
        yield
    finally:
        gc.set_threshold(*old)
        gc.unfreeze()


def gc_summary(collected: list[tuple[int, float]]) -> dict[str, Any]:
    """Count, full (generation 2) count, total and longest time (ms) of recorded collections."""
    ms = [d * 1000.0 for _, d in collected]
    return {
        "collections": len(collected),
        "full": sum(1 for g, _ in collected if g == 2),
        "total_ms": float(sum(ms)),
        "max_ms": float(max(ms, default=0.0)),
    }


def _baseline_calls(
    torch_mppi: PytorchMPPIReacher, q0: np.ndarray, config: BenchConfig
) -> dict[str, Callable[[], None]]:
    """The baselines' timed calls: pytorch_kinematics FK of ``K*H`` configurations, a pytorch_mppi step."""
    chain = panda_chain()
    q_fk = torch.as_tensor(q0, dtype=torch.float32) + 0.3 * torch.randn(
        config.particles * config.horizon, 7, generator=torch.Generator().manual_seed(0)
    )
    state = {"q": q0.copy(), "qd": np.zeros(7)}

    def theirs() -> None:
        state["q"], state["qd"] = torch_mppi.command(state["q"], state["qd"])

    return {
        "pytorch_kinematics_fk_ms": lambda: chain.forward_kinematics(q_fk).get_matrix(),
        "pytorch_mppi_step_ms": theirs,
    }


#: Ratio name -> the timing ours is divided by (medians), where that timing was taken.
_RATIOS: dict[str, str] = {
    "ratio_to_serial": "mpc_step_serial_ms",
    "ratio_to_reference": "mpc_step_reference_ms",
    "ratio_to_pytorch_kinematics_fk": "pytorch_kinematics_fk_ms",
    "ratio_to_pytorch_mppi": "pytorch_mppi_step_ms",
}


def _ratios(result: dict[str, Any]) -> dict[str, float]:
    """Our step's median over each other timing's median that was taken (:data:`_RATIOS`)."""
    ours = result["mpc_step_ms"]["median"]
    return {name: ours / result[other]["median"] for name, other in _RATIOS.items() if other in result}


def bench_mpc(config: BenchConfig) -> dict[str, Any]:
    """Run the benchmark (see the module docstring) and return its numbers as a dict."""
    if config.threads > 0:
        torch.set_num_threads(config.threads)
    mpc_cfg = ArmMPCConfig(
        mppi=MPPIConfig(num_particles=config.particles, horizon=config.horizon, seed=config.seed),
        device="cpu",
        rollout=config.rollout,
        rollout_threads=config.rollout_threads,
    )
    mpc = ArmMPC(mpc_cfg)
    q0, goal = reach_goal(mpc)
    person = reaching_person(mpc, q0) if config.human else None
    result: dict[str, Any] = {
        "defer_full_gc": config.defer_full_gc,
        "particles": config.particles,
        "horizon": config.horizon,
        "human": config.human,
        "threads": torch.get_num_threads(),
        "device": str(mpc.device),
        "rollout": type(mpc.rollout).__name__,
        "rollout_threads": config.rollout_threads,
        "config": asdict(replace(config)),
    }

    def closed_loop(planner: ArmMPC) -> Callable[[], None]:
        """One command of ``planner`` in its own closed loop from ``q0``."""
        state = {"q": q0.copy(), "qd": np.zeros(7)}

        def step() -> None:
            c = planner.command(JointState(state["q"], state["qd"]), forecast=person, goal=goal)
            state["q"], state["qd"] = c.position, c.velocity

        return step

    fns: dict[str, Callable[[], None]] = {"mpc_step_ms": closed_loop(mpc)}
    if config.rollout_threads > 1:
        fns["mpc_step_serial_ms"] = closed_loop(ArmMPC(replace(mpc_cfg, rollout_threads=1)))
    reference = None
    if config.reference and type(mpc.rollout) is not ArmRollout:
        reference = ArmMPC(replace(mpc_cfg, rollout="torch"))
        fns["mpc_step_reference_ms"] = closed_loop(reference)
    torch_mppi = None
    if config.baselines:
        torch_mppi = PytorchMPPIReacher(mpc, goal, config.particles, config.horizon, config.seed)
        fns.update(_baseline_calls(torch_mppi, q0, config))

    gc_policy = deferred_full_gc() if config.defer_full_gc else contextlib.nullcontext()
    with torch.no_grad(), gc_policy, collections_in(fns["mpc_step_ms"]) as (ours_timed, collected):
        fns["mpc_step_ms"] = ours_timed
        result.update(time_calls(fns, config.warmup, config.steps))
        result["mpc_step_ms"]["gc_in_steps"] = gc_summary(collected)
        if len(fns) > 1:  # ours again, in a run of its own steps (the others' memory out of its caches)
            collected.clear()
            result["mpc_step_alone_ms"] = time_calls({"ours": ours_timed}, 3, config.steps)["ours"]
            result["mpc_step_alone_ms"]["gc_in_steps"] = gc_summary(collected)
        if "mpc_step_serial_ms" in fns:
            serial = {"serial": fns["mpc_step_serial_ms"]}
            result["mpc_step_serial_alone_ms"] = time_calls(serial, 3, config.steps)["serial"]
            alone = result["mpc_step_alone_ms"]["median"]
            result["ratio_alone_to_serial"] = alone / result["mpc_step_serial_alone_ms"]["median"]
        result["profile_ms"] = profile_step(mpc, q0, person, goal)
        if reference is not None:
            result["profile_reference_ms"] = profile_step(reference, q0, person, goal)
        if person is not None:
            result["risk_bounded"] = human_term_ratio(mpc, q0, person, goal, repeats=max(20, config.steps))
        result.update(_ratios(result))
        if config.converge_seconds > 0:
            result["converge"] = converge_both(mpc, torch_mppi, q0, goal, config)
    return result


def converge_both(
    mpc: ArmMPC,
    torch_mppi: PytorchMPPIReacher | None,
    q0: np.ndarray,
    goal: PoseGoal,
    config: BenchConfig,
) -> dict[str, Any]:
    """Closed-loop reach of the goal (no human) by our MPC and, if given, pytorch_mppi."""
    mpc.reset()
    goal_pos = np.asarray(goal.position)

    def ours(q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = mpc.command(JointState(q, qd), goal=goal)
        return c.position, c.velocity

    def ours_error(q: np.ndarray) -> float:
        return float(np.linalg.norm(mpc.end_effector(q)[0] - goal_pos))

    out = {"ours": _converge(ours, ours_error, q0, mpc.dt, config.converge_seconds)}
    if torch_mppi is not None:
        torch_mppi.controller.reset()
        out["pytorch_mppi"] = _converge(
            torch_mppi.command, torch_mppi.error, q0, mpc.dt, config.converge_seconds
        )
    return out


def profile_step(
    mpc: ArmMPC, q0: np.ndarray, person: HumanForecast | None, goal: PoseGoal, repeats: int = 10
) -> dict[str, float]:
    """Median time of each part of one step, milliseconds.

    Parts: sampling, then for the torch rollout the integration with the one kinematics sweep
    (FK, manipulability, both sphere models) and each cost term, for the fused rollout its
    stages (integration, sines and cosines, the kinematics-and-costs kernel, the terms it does
    not fuse and the sum), and the whole command.
    """
    arm = mpc._state(JointState(q0, np.zeros(7)))
    mpc.command(JointState(q0, np.zeros(7)), forecast=person, goal=goal)
    rollout = mpc.rollout
    parts: dict[str, list[float]] = {}

    def timed(name: str, fn: Callable[[], Any]) -> Any:
        start = time.perf_counter()
        out = fn()
        parts.setdefault(name, []).append(time.perf_counter() - start)
        return out

    for _ in range(repeats):
        actions = timed("sample", mpc.controller.sample)
        if isinstance(rollout, FusedArmRollout):
            # one fused pass: its stages, as the rollout timed them
            timed("fused_rollout", partial(rollout, arm, actions))
            for name, seconds in rollout.last_timing.items():
                parts.setdefault(f"fused_{name}", []).append(seconds)
        else:
            batch = timed("integrate_and_kinematics", partial(rollout.batch, arm, actions))
            for term in rollout.costs:
                if term.active(batch):
                    timed(f"cost_{term.name}", partial(term, batch))
        timed("command_total", lambda: mpc.command(JointState(q0, np.zeros(7)), forecast=person))
    return {name: float(np.median(v) * 1000.0) for name, v in parts.items()}


def calibrated_person(person: HumanForecast, radii: tuple[float, float] = BENCH_RADII) -> HumanForecast:
    """The same forecast with radii ``a + b t`` (metres, t the frame time in s) on every joint."""
    t = person.frame_times()[:, None]
    grid = np.repeat(radii[0] + radii[1] * t, person.joints.shape[1], axis=1)
    return HumanForecast(person.joints, person.waist, person.rate_hz, radii=grid)


def human_term_ratio(
    mpc: ArmMPC, q0: np.ndarray, person: HumanForecast, goal: PoseGoal, repeats: int = 40
) -> dict[str, Any]:
    """Time of the human-collision term with plain and with inflated capsules, same batch (ms).

    Returns:
        ``{"plain_ms": summary, "inflated_ms": summary, "ratio": median ratio, "capsules": [C, C'],
        "cost_plain": value, "cost_inflated": value}`` (costs: the term's mean over K x H, which
        the inflation must raise).
    """
    from manicast.planner.human import capsules_over_horizon

    term = next((t for t in mpc.rollout.costs if t.name == "human_collision"), None)
    if term is None or not term.enabled:
        return {"skipped": "the human-collision term is disabled"}
    mpc.command(JointState(q0, np.zeros(7)), forecast=person, goal=goal)
    arm = mpc._state(JointState(q0, np.zeros(7)))
    batch = mpc.rollout.batch(arm, mpc.controller.sample())
    times = mpc.rollout.times.cpu().numpy()
    body = mpc.config.body
    plain = capsules_over_horizon(person, times, mpc.device, mpc.dtype, body)
    inflated = capsules_over_horizon(calibrated_person(person), times, mpc.device, mpc.dtype, body)
    timings: dict[str, list[float]] = {"plain": [], "inflated": []}
    values = {}
    for i in range(repeats + 3):
        for name, caps in (("plain", plain), ("inflated", inflated)):
            batch.human = caps
            start = time.perf_counter()
            value = term(batch)
            if i >= 3:  # the first calls compile and warm the caches
                timings[name].append(time.perf_counter() - start)
            values[name] = float(value.mean())
    out: dict[str, Any] = {f"{k}_ms": summary(v) for k, v in timings.items()}
    out["ratio"] = out["inflated_ms"]["median"] / out["plain_ms"]["median"]
    out["capsules"] = [plain.num_capsules, inflated.num_capsules]
    out["cost_plain"], out["cost_inflated"] = values["plain"], values["inflated"]
    return out
