"""The arm rollout with its kinematics and built-in cost terms fused into numba kernels (CPU).

:class:`FusedArmRollout` computes what :class:`~manicast.planner.rollout.ArmRollout` computes
(the reference, kept as it is; the torch path on CUDA and wherever numba is missing), in three
calls per control step instead of a few hundred small tensor operations:

1. :func:`~manicast.planner._fused_kernels.integrate`: the clamped double integration of the
   ``K x H`` sampled accelerations, batch-last ``(H, D, K)``;
2. ``numpy.sin``/``numpy.cos`` of the joint angles (vectorised);
3. :func:`~manicast.planner._fused_kernels.step_costs`: per horizon step, the forward kinematics
   of the ``K`` configurations and every built-in term of the paper's objective (stop, joint
   bounds, manipulability, self collision, human collision, goal pose, joint velocity), the
   collision hinges with the per-step culling of link pairs described in that module.

Step 3 can be split over threads by ranges of horizon steps (``threads``; bit for bit the same
results, see :class:`FusedArmRollout`).

Terms it does not know (the task terms, any registered extension, subclasses of the built-in
terms) are evaluated by their own ``forward`` on a :class:`~manicast.planner.costs.RolloutBatch`
built from the kernel's outputs (joint states, end-effector pose, the rollout's sphere centres),
so every term sees what it sees on the reference path. Results agree with the reference to
float32 rounding (fused multiply-adds and reordered sums): ``tests/planner/test_planner_fused.py``.
Everything is float32; scratch memory is allocated once per ``(K, H)`` and reused.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
import torch

from manicast.planner import _fused_kernels as kernels
from manicast.planner.costs.base import CostTerm, RolloutBatch
from manicast.planner.costs.goal_pose import GoalPoseCost
from manicast.planner.costs.human_collision import HumanCollisionCost
from manicast.planner.costs.joint_bounds import JointBoundsCost
from manicast.planner.costs.joint_velocity import JointVelocityCost
from manicast.planner.costs.manipulability import ManipulabilityCost
from manicast.planner.costs.self_collision import SelfCollisionCost
from manicast.planner.costs.stop import StopCost
from manicast.planner.costs.task import TaskTerms
from manicast.planner.rollout import ArmRollout, ArmState, Limits
from manicast.robot.config import LINK_NAMES, NUM_JOINTS
from manicast.robot.kinematics import FrankaKinematics
from manicast.robot.spheres import SphereModel

#: Built-in term classes the kernel computes, by slot (see ``_fused_kernels``).
FUSED_TERMS: dict[type[CostTerm], int] = {
    StopCost: kernels.STOP,
    JointBoundsCost: kernels.JOINT_BOUNDS,
    ManipulabilityCost: kernels.MANIPULABILITY,
    SelfCollisionCost: kernels.SELF_COLLISION,
    HumanCollisionCost: kernels.HUMAN_COLLISION,
    GoalPoseCost: kernels.GOAL_POSE,
    JointVelocityCost: kernels.JOINT_VELOCITY,
}


#: Fewest particles for which :class:`FusedArmRollout` splits a call over its threads (below it,
#: handing work to another thread costs more than the work: one plan's kinematics is K = 1).
PARALLEL_MIN_PARTICLES: int = 64


def _check_state(state: ArmState, where: str) -> None:
    """A ``ValueError`` naming ``where`` unless the start state's ``q`` and ``qd`` are ``(D,)``."""
    if state.q.shape != (NUM_JOINTS,) or state.qd.shape != (NUM_JOINTS,):
        raise ValueError(
            f"{where}: state: expected q and qd of shape ({NUM_JOINTS},) (got "
            f"{tuple(state.q.shape)} and {tuple(state.qd.shape)})"
        )


def horizon_chunks(horizon: int, threads: int) -> list[tuple[int, int]]:
    """Contiguous ``[start, stop)`` ranges of the ``horizon`` steps, one per thread, sizes within 1.

    ``min(threads, horizon)`` ranges (at least one); the first ``horizon % n`` are one step longer.
    """
    n = max(1, min(threads, horizon))
    size, extra = divmod(horizon, n)
    out, start = [], 0
    for i in range(n):
        stop = start + size + (1 if i < extra else 0)
        out.append((start, stop))
        start = stop
    return out


def fused_unavailable(kinematics: Any, device: torch.device, dtype: torch.dtype) -> str | None:
    """Why the fused rollout cannot run for this robot, device and dtype (None when it can)."""
    if not kernels.AVAILABLE:
        return "numba is not installed"
    if device.type != "cpu":
        return f"the fused kernels run on the CPU (device {device})"
    if dtype != torch.float32:
        return f"the fused kernels are float32 (dtype {dtype})"
    if type(kinematics) is not FrankaKinematics:
        return f"the fused kernels know FrankaKinematics only (got {type(kinematics).__name__})"
    return None


def _reads(term: CostTerm) -> frozenset[str]:
    """What ``term`` reads of a batch: its ``requires``, and for the task term its task terms'."""
    if isinstance(term, TaskTerms):
        return term.requires | term.reads()
    return term.requires


def _f32(values: Any) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(values, dtype=np.float32))


def _numpy(t: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(t.detach().cpu().numpy(), dtype=np.float32)


class _SphereLayout:
    """A sphere model as the kernel reads it: frame, centre, radius per sphere, culling radii.

    Attributes:
        frames: ``(S,)`` index of each sphere's frame in ``LINK_NAMES``.
        centres: ``(S, 3)`` centres in their frames, metres.
        radii: ``(S,)`` metres.
        span: ``(F, 2)`` first and stop sphere index of each frame (empty ranges for none).
    """

    def __init__(self, model: SphereModel):
        self.model = model
        self.frames = np.asarray(model.frame_indices, dtype=np.int64)
        self.centres = _f32(model.centres)
        self.radii = _f32(model.radii)
        self.span = np.zeros((len(LINK_NAMES), 2), dtype=np.int64)
        for f in range(len(LINK_NAMES)):
            where = np.flatnonzero(self.frames == f)
            if where.size:
                self.span[f] = (where[0], where[-1] + 1)

    def rho(self, used: Sequence[int]) -> np.ndarray:
        """``(F,)`` largest ``|centre| + radius`` over the ``used`` spheres of each frame, metres."""
        out = np.zeros(len(LINK_NAMES), dtype=np.float64)
        c64 = np.asarray(self.model.centres, dtype=np.float64)
        r64 = np.asarray(self.model.radii, dtype=np.float64)
        for s in used:
            f = self.frames[s]
            out[f] = max(out[f], float(np.linalg.norm(c64[s])) + float(r64[s]))
        # rounded up so the float32 bound stays conservative
        return _f32(np.nextafter(out.astype(np.float32), np.float32(np.inf)))


class FusedArmRollout(ArmRollout):
    """:class:`~manicast.planner.rollout.ArmRollout` with its hot path in fused numba kernels.

    Same constructor, same call contract (``(costs (K, H), applied accelerations (K, H, D))``),
    same ``last_terms``; see the module docstring.

    ``threads`` > 1 splits the kinematics-and-costs kernel of a call into contiguous ranges of
    horizon steps (:func:`horizon_chunks`), one per thread, run at once by one parallel numba call
    (:func:`~manicast.planner._fused_kernels.step_costs_ranges`, on numba's own threads: the
    interpreter lock is released once per call; a pool of Python threads, used before, had to take
    it back for every range, and in the live run beside the stream, forecaster and watchdog threads
    the tick waited longer for its second range than that range computed; a child forked after a
    parallel call computes its ranges in turn: :func:`~manicast.planner._fused_kernels.parallel_allowed`).
    Each step is computed by the same compiled code from the same inputs whichever range it falls
    in, so the results are bit for bit those of one thread (``tests/planner/test_planner_fused.py``).
    Calls of fewer than :data:`PARALLEL_MIN_PARTICLES` particles stay on the calling thread. The
    integration (0.4 ms at 500 x 30) stays serial.

    Raises:
        ValueError: when the fused kernels cannot run here (:func:`fused_unavailable`), or
            ``threads`` is not a positive int.
    """

    def __init__(
        self,
        kinematics: Any,
        limits: Limits,
        durations: torch.Tensor,
        costs: Sequence[CostTerm],
        threads: int = 1,
    ):
        super().__init__(kinematics, limits, durations, costs)
        why = fused_unavailable(kinematics, durations.device, durations.dtype)
        if why is not None:
            raise ValueError(f"FusedArmRollout: {why}")
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"FusedArmRollout: threads must be a positive int (got {threads!r})")
        #: Threads a call's kernel is split over (see the class docstring).
        self.threads = threads
        self.dt_np = _numpy(durations)
        self.limits_np = tuple(_numpy(t) for t in (limits.q_min, limits.q_max, limits.v_max, limits.a_max))
        #: Terms computed by the kernel, slot -> term, and the others (evaluated on a batch).
        self.fused: dict[int, CostTerm] = {}
        self.generic: list[CostTerm] = []
        for term in self.costs:
            if isinstance(term, TaskTerms) and not term.task_costs:
                continue  # never active (see TaskTerms.active)
            slot = FUSED_TERMS.get(type(term))
            if slot is not None and self._fusable(term):
                self.fused[slot] = term
            else:
                self.generic.append(term)
        #: Whether a term evaluated on a batch reads the sphere centres (else the controller's
        #: rollout does not write them: 2.25 M floats per 500 x 30 call of the human model).
        self.generic_reads_spheres = any("spheres" in _reads(term) for term in self.generic)
        self._weights = np.zeros(kernels.NUM_SLOTS, dtype=np.float32)
        for slot, term in self.fused.items():
            self._weights[slot] = term.weight
        self._constants()
        self._buffers: dict[tuple[int, int], dict[str, np.ndarray]] = {}
        self._kernel_buffers: dict[tuple[int, int, int], tuple[np.ndarray, ...]] = {}
        #: split_pose's outputs when no pose is asked for (never written).
        self._no_pose = (np.empty((0, 0, 3), np.float32), np.empty((0, 0, 9), np.float32))
        self._reused: dict[tuple[int, int], dict[str, torch.Tensor]] = {}
        #: Whether the controller's rollout (:meth:`__call__`) writes into the same output
        #: tensors every call (:meth:`_outputs`); False: fresh ones each call (as before).
        self.reuse_outputs = True
        #: Seconds spent in each stage by the last call: integrate, kernel (the sines and cosines
        #: with the kinematics and costs, over all threads), generic_and_sum.
        self.last_timing: dict[str, float] = {}

    def _fusable(self, term: CostTerm) -> bool:
        if isinstance(term, HumanCollisionCost):
            return term.distance.model == self.kinematics.sphere_model
        return True

    def _constants(self) -> None:
        """Robot and term constants in the kernel's layout (float32)."""
        kin: FrankaKinematics = self.kinematics
        self._base, self._dh_a, self._dh_d, self._swap, self._hand = kin.host_chain(np.float32)
        stop = self.fused.get(kernels.STOP)
        remaining = torch.flip(torch.cumsum(torch.flip(self.durations, (0,)), 0), (0,))
        decel = stop.config.deceleration if isinstance(stop, StopCost) else 1.0
        self._allowed = _numpy(decel * remaining)
        bounds = self.fused.get(kernels.JOINT_BOUNDS)
        if isinstance(bounds, JointBoundsCost):
            self._q_low, self._q_high, self._v_high = (
                _numpy(t) for t in (bounds.q_low, bounds.q_high, bounds.v_high)
            )
        else:
            self._q_low = self._q_high = self._v_high = np.zeros(NUM_JOINTS, np.float32)
        self._params = np.zeros(5, dtype=np.float32)
        goal = self.fused.get(kernels.GOAL_POSE)
        if isinstance(goal, GoalPoseCost):
            self._params[0] = goal.config.position_weight
            self._params[1] = goal.config.orientation_weight
        manip = self.fused.get(kernels.MANIPULABILITY)
        self._params[3] = manip.config.threshold if isinstance(manip, ManipulabilityCost) else 1.0
        self._self_constants()
        self._human_constants()
        self._robot = (self._base, self._dh_a, self._dh_d, self._swap, self._hand)
        sc_l = self._sc
        self._self_model = (
            sc_l.frames,
            sc_l.centres,
            sc_l.span,
            self._sc_group,
            self._sc_i,
            self._sc_j,
            self._sc_rsum,
            self._sc_rho,
            self._sc_thr,
        )
        hc_l = self._hc
        self._human_model = (
            hc_l.frames,
            hc_l.centres,
            hc_l.radii,
            self._hc_group,
            self._hc_rho,
            self._h_margin,
        )
        #: The fused slots in summation order (the order of the cost terms).
        self._order = [s for t in self.costs for s, ft in self.fused.items() if ft is t]
        self._no_caps = (np.zeros((self.durations.numel(), 0, 3), np.float32),) * 2 + (
            np.zeros((self.durations.numel(), 0), np.float32),
            np.zeros(0, np.float32),
        )

    def _self_constants(self) -> None:
        """The self-collision term's sphere model, its pairs grouped by link pair."""
        sc = self.fused.get(kernels.SELF_COLLISION)
        sc_model = sc.sphere_model if isinstance(sc, SelfCollisionCost) else self.kinematics.sphere_model
        self._sc = _SphereLayout(sc_model)
        self._sc_thr = np.float32(sc.config.threshold if isinstance(sc, SelfCollisionCost) else 1.0)
        if isinstance(sc, SelfCollisionCost):
            pairs = sorted(
                sc.distance.pairs,
                key=lambda p: (self._sc.frames[p[0]], self._sc.frames[p[1]], p[0], p[1]),
            )
        else:
            pairs = []
        self._sc_i = np.asarray([i for i, _ in pairs], dtype=np.int64)
        self._sc_j = np.asarray([j for _, j in pairs], dtype=np.int64)
        radii64 = np.asarray(sc_model.radii, dtype=np.float64)
        self._sc_rsum = _f32(radii64[self._sc_i] + radii64[self._sc_j]) if pairs else np.zeros(0, np.float32)
        groups: list[list[int]] = []
        for n, (i, j) in enumerate(pairs):
            key = (int(self._sc.frames[i]), int(self._sc.frames[j]))
            if groups and (groups[-1][0], groups[-1][1]) == key:
                groups[-1][3] = n + 1
            else:
                groups.append([key[0], key[1], n, n + 1])
        self._sc_group = np.asarray(groups, dtype=np.int64).reshape(-1, 4)
        used_sc = sorted({i for p in pairs for i in p})
        self._sc_rho = self._sc.rho(used_sc)

    def _human_constants(self) -> None:
        """The rollout's sphere model and the spheres the human term uses, grouped by frame."""
        self._hc = _SphereLayout(self.kinematics.sphere_model)
        hc = self.fused.get(kernels.HUMAN_COLLISION)
        self._h_margin = np.float32(hc.config.margin if isinstance(hc, HumanCollisionCost) else 1.0)
        if isinstance(hc, HumanCollisionCost):
            used = list(range(self._hc.frames.size))[hc.distance.used]
        else:
            used = []
        hgroups: list[list[int]] = []
        for s in used:
            f = int(self._hc.frames[s])
            if hgroups and hgroups[-1][0] == f:
                hgroups[-1][2] = s + 1
            else:
                hgroups.append([f, s, s + 1])
        self._hc_group = np.asarray(hgroups, dtype=np.int64).reshape(-1, 3)
        self._hc_rho = self._hc.rho(used)

    def _scratch(self, k: int, h: int) -> dict[str, np.ndarray]:
        """Scratch memory for ``K`` particles and ``H`` steps, allocated once per shape."""
        if (k, h) not in self._buffers:
            d = NUM_JOINTS
            self._buffers[(k, h)] = {
                "actions": np.empty((h, d, k), np.float32),
                "sin": np.empty((h, d, k), np.float32),
                "cos": np.empty((h, d, k), np.float32),
                "no_spheres": np.empty((0, 3, h, k), np.float32),
            }
        return self._buffers[(k, h)]

    def _kernel_scratch(self, k: int, h: int, ranges: int) -> tuple[np.ndarray, ...]:
        """The kernel's scratch for ``K`` particles (frames, work rows, the two sphere buffers).

        Each array has a leading axis of one set per horizon range of a split call, so ranges
        computed at once never share it; allocated once per shape and number of ranges.
        """
        key = (k, h, ranges)
        if key not in self._kernel_buffers:
            self._kernel_buffers[key] = (
                np.empty((ranges, kernels.NUM_FRAMES, 12, k), np.float32),
                np.empty((ranges, 6 * NUM_JOINTS + 26, k), np.float32),
                np.empty((ranges, self._sc.frames.size, 3, k), np.float32),
                np.empty((ranges, self._hc.frames.size, 3, k), np.float32),
            )
        return self._kernel_buffers[key]

    def plan(self, state: ArmState, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint positions ``(H, D)`` and TCP positions ``(H, 3)`` of one plan ``actions (H, D)``.

        The integration kernel's joint positions (as :meth:`run`'s) and their TCP from
        :meth:`~manicast.robot.kinematics.FrankaKinematics.tcp_host` (one compiled call, the
        kinematics' float32; it agrees with the cost kernel's fast-math TCP to rounding). No cost
        is computed: a whole :meth:`run` for this one particle was 8 % of the live tick.
        """
        h = self.durations.numel()
        if actions.shape != (h, NUM_JOINTS):
            raise ValueError(
                f"FusedArmRollout.plan: actions: expected ({h}, {NUM_JOINTS}) (got {tuple(actions.shape)})"
            )
        _check_state(state, "FusedArmRollout.plan")
        acts = np.ascontiguousarray(actions.detach().to(torch.float32).numpy()[:, :, None])  # (H, D, 1)
        q, qd, qdd = (np.empty((h, NUM_JOINTS, 1), np.float32) for _ in range(3))
        kernels.integrate(acts, _numpy(state.q), _numpy(state.qd), self.dt_np, *self.limits_np, q, qd, qdd)
        plan_q = q[:, :, 0]
        tcp = self.kinematics.tcp_host(plan_q)[0].astype(np.float32)
        return torch.from_numpy(plan_q), torch.from_numpy(tcp)

    def _capsules(self) -> tuple[np.ndarray, ...]:
        """The scene's capsules as the kernel reads them: ``a``, ``b - a`` (H, C, 3), 1/|u|^2, radii."""
        human = self.human
        if human is None or kernels.HUMAN_COLLISION not in self.fused:
            return self._no_caps
        if human.horizon != self.durations.numel():
            raise ValueError(
                f"FusedArmRollout: human capsules with horizon {human.horizon}, the rollout's "
                f"horizon is {self.durations.numel()}"
            )
        a = human.a.detach().to(torch.float32)
        u = human.b.detach().to(torch.float32) - a
        inv = 1.0 / (u * u).sum(-1).clamp(min=1e-12)
        return tuple(_numpy(t) for t in (a, u, inv, human.radii.detach()))

    def _goal(self) -> np.ndarray:
        """The goal as the kernel reads it (12,): position, rotation row-major (zeros: none)."""
        goal = np.zeros(12, dtype=np.float32)
        self._params[2] = 0.0
        if self.goal is not None:
            goal[:3] = _numpy(self.goal.position)
            if self.goal.rotation is not None:
                self._params[2] = 1.0
                goal[3:] = _numpy(self.goal.rotation).reshape(-1)
        return goal

    def _active_slots(self) -> tuple[np.ndarray, np.ndarray]:
        """Weights per slot for this scene (0: inactive) and the active slots in summation order."""
        weights = self._weights.copy()
        if self.goal is None:
            weights[kernels.GOAL_POSE] = 0.0
        if self.human is None:
            weights[kernels.HUMAN_COLLISION] = 0.0
        order = [s for s in self._order if weights[s] != 0.0]
        return weights, np.asarray(order, dtype=np.int64)

    def _outputs(self, k: int, h: int, write: bool, reuse: bool) -> dict[str, torch.Tensor | None]:
        """The kernels' output tensors for ``K x H``: fresh, or (``reuse``) the same ones every call.

        Reused outputs live with the scratch (one set per shape), so a call overwrites the last
        call's: only for a caller that is done with them before the next call (the controller's
        rollout, :meth:`__call__`). Fresh ones cost about 2.5 MB of new memory per call at
        500 x 30 (more with the spheres), first touched by the kernels each step.
        """
        shapes = {
            "q": (h, NUM_JOINTS, k),
            "qd": (h, NUM_JOINTS, k),
            "qdd": (h, NUM_JOINTS, k),
            "costs": (kernels.NUM_SLOTS + 1, h, k),
            "ee": (h, 12, k),
            "spheres": (self._hc.frames.size, 3, h, k),
        }
        if not write:
            del shapes["spheres"]
        if not reuse:
            return {name: torch.empty(shape) for name, shape in shapes.items()} | (
                {} if write else {"spheres": None}
            )
        kept = self._reused.setdefault((k, h), {})
        for name, shape in shapes.items():
            if name not in kept:
                kept[name] = torch.empty(shape)
        return {name: kept[name] for name in shapes} | ({} if write else {"spheres": None})

    def run(
        self, state: ArmState, actions: torch.Tensor, with_spheres: bool = False, reuse: bool = False
    ) -> dict[str, Any]:
        """Integrate and score ``actions (K, H, D)``; the raw outputs as torch views.

        ``reuse``: write into this shape's kept outputs (:meth:`_outputs`): the returned tensors
        are overwritten by the next call with ``reuse``.

        Returns:
            ``q``, ``qd``, ``qdd`` ``(K, H, D)``; ``costs`` ``(slots, H, K)`` weighted per-step
            costs of the fused terms; ``ee`` ``(K, H, 12)`` TCP position then row-major rotation;
            ``spheres`` ``(K, H, S, 3)`` of the rollout's sphere model when ``with_spheres`` (or
            when a term evaluated on a batch needs them), else None.
        """
        t0 = time.perf_counter()
        if actions.ndim != 3 or actions.shape[1:] != (self.durations.numel(), NUM_JOINTS):
            raise ValueError(
                f"FusedArmRollout: actions: expected (K, {self.durations.numel()}, {NUM_JOINTS}) "
                f"(got {tuple(actions.shape)})"
            )
        _check_state(state, "FusedArmRollout")
        k, h = actions.shape[0], actions.shape[1]
        buf = self._scratch(k, h)
        acts = buf["actions"]
        np.copyto(acts, actions.detach().to(torch.float32).numpy().transpose(1, 2, 0))
        write = with_spheres or self.generic_reads_spheres
        outputs = self._outputs(k, h, write, reuse and self.reuse_outputs)
        q, qd, qdd, costs, ee = (cast(torch.Tensor, outputs[n]) for n in ("q", "qd", "qdd", "costs", "ee"))
        spheres = outputs["spheres"]
        qn, qdn, qddn = q.numpy(), qd.numpy(), qdd.numpy()
        kernels.integrate(acts, _numpy(state.q), _numpy(state.qd), self.dt_np, *self.limits_np, qn, qdn, qddn)
        t1 = time.perf_counter()
        self._params[4] = 1.0 if write else 0.0
        goal = self._goal()
        weights, order = self._active_slots()
        terms = (weights, order, self._params, self._allowed, self._q_low, self._q_high, self._v_high, goal)
        caps = self._capsules()
        outs = (costs.numpy(), ee.numpy(), buf["no_spheres"] if spheres is None else spheres.numpy())
        sin, cos = buf["sin"], buf["cos"]
        # A batch is built from these outputs (with_spheres: batch(); generic terms: __call__):
        # its particle-major pose is copied out by each range's own thread (as _batch_from would).
        pose = (torch.empty((k, h, 3)), torch.empty((k, h, 3, 3))) if with_spheres or self.generic else None
        pose_out = None if pose is None else (pose[0].numpy(), pose[1].numpy().reshape(k, h, 9))

        chunks = horizon_chunks(h, self.threads if k >= PARALLEL_MIN_PARTICLES else 1)
        # The sines and cosines of every step (element-wise: the numbers of any split), then the
        # kinematics and costs of each range of steps, the ranges at once on numba's threads.
        np.sin(qn, out=sin)
        np.cos(qn, out=cos)
        scratch = self._kernel_scratch(k, h, len(chunks))
        if len(chunks) == 1 or not kernels.parallel_allowed():
            kernels.step_costs(
                qn, qdn, sin, cos, self._robot, terms, self._self_model, self._human_model, caps, outs,
                tuple(a[0] for a in scratch), 0, h,
            )  # fmt: skip
            if pose_out is not None:
                kernels.split_pose(outs[1], pose_out[0], pose_out[1], 0, h)
        else:
            bounds = np.array([c[0] for c in chunks] + [h], dtype=np.int64)
            flag = np.array([0 if pose_out is None else 1], dtype=np.int64)
            pose_args = (flag, *(pose_out if pose_out is not None else self._no_pose))
            with kernels.PARALLEL_LOCK:
                kernels.numba.set_num_threads(min(len(chunks), kernels.numba.config.NUMBA_NUM_THREADS))
                kernels.step_costs_ranges(
                    qn, qdn, sin, cos, self._robot, terms, self._self_model, self._human_model, caps, outs,
                    scratch, bounds, pose_args,
                )  # fmt: skip
        t2 = time.perf_counter()
        self.last_timing = {"integrate": t1 - t0, "kernel": t2 - t1}
        return {
            "q": q.permute(2, 0, 1),
            "qd": qd.permute(2, 0, 1),
            "qdd": qdd.permute(2, 0, 1),
            "costs": costs,
            "ee": ee.permute(2, 0, 1),
            "ee_position": None if pose is None else pose[0],
            "ee_rotation": None if pose is None else pose[1],
            "spheres": None if spheres is None else spheres.permute(3, 2, 0, 1),
        }

    def _batch_from(self, out: dict[str, Any], terms: Sequence[CostTerm]) -> RolloutBatch:
        """A :class:`RolloutBatch` of the kernel's outputs with what ``terms`` need beyond them."""
        ee = out["ee"]
        position, rotation = out.get("ee_position"), out.get("ee_rotation")
        if position is None or rotation is None:  # a run that did not copy the pose out
            position = ee[..., :3].contiguous()
            rotation = ee[..., 3:].reshape(*ee.shape[:2], 3, 3).contiguous()
        manipulability = any("manipulability" in t.requires for t in terms)
        # A term requiring "other_spheres" has a ``sphere_model`` (see CostTerm.requires).
        spheres = [cast(Any, t).sphere_model for t in terms if "other_spheres" in t.requires]
        models = tuple({m.name: m for m in spheres}.values())
        fk = None
        if manipulability or models:
            fk = self.kinematics.forward(out["q"], with_manipulability=manipulability, other_spheres=models)
        return RolloutBatch(
            q=out["q"],
            qd=out["qd"],
            qdd=out["qdd"],
            durations=self.durations,
            times=self.times,
            ee_position=position,
            ee_rotation=rotation,
            spheres=out["spheres"],
            sphere_radii=self.sphere_radii,
            manipulability=None if fk is None else fk.manipulability,
            other_spheres={} if fk is None else fk.other_spheres,
            human=self.human,
            goal=self.goal,
            forecast=self.forecast,
        )

    def batch(self, state: ArmState, actions: torch.Tensor) -> RolloutBatch:
        """The :class:`RolloutBatch` of ``actions (K, H, D)``, from the fused kernels."""
        return self._batch_from(self.run(state, actions, with_spheres=True), self.costs)

    def _active(self, term: CostTerm) -> bool:
        if isinstance(term, HumanCollisionCost):
            return term.enabled and self.human is not None
        if isinstance(term, GoalPoseCost):
            return term.enabled and self.goal is not None
        return term.enabled

    def __call__(self, state: ArmState, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The controller's rollout: per-step costs ``(K, H)`` and the applied accelerations."""
        out = self.run(state, actions, reuse=True)  # MPPI is done with them before its next rollout
        t0 = time.perf_counter()
        batch = self._batch_from(out, self.generic) if self.generic else None
        slot_of = {id(t): s for s, t in self.fused.items()}
        terms: dict[str, torch.Tensor] = {}
        for term in self.costs:
            slot = slot_of.get(id(term))
            if slot is not None:
                if self._active(term):
                    terms[term.name] = out["costs"][slot].t()
            elif batch is not None and term.active(batch):
                terms[term.name] = term(batch)
        total = out["costs"][kernels.TOTAL].t()
        extra = [terms[t.name] for t in self.generic if t.name in terms]
        if extra:
            total = torch.stack([total, *extra]).sum(dim=0)
        self.last_terms = terms
        self.last_timing["generic_and_sum"] = time.perf_counter() - t0
        return total, out["qdd"]
