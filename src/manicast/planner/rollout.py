"""Arm rollout: integrate sampled joint accelerations under the limits, then score the plans.

STORM's split: the controller (:mod:`manicast.planner.mppi`) only sees ``rollout(state, actions)
-> costs``; this module owns the dynamics and the cost terms. The dynamics are a triple
integrator of the joint state ``(q, qd, qdd)`` with the acceleration as the action:

* plans (K x H at once): accelerations clamped to the limits, velocities integrated by a
  cumulative sum and clamped to the velocity limits (a clamp is 1-Lipschitz, so the implied
  accelerations stay within their limits too), positions integrated from the clamped velocities
  and clamped to the position limits; the accelerations actually applied are returned so the
  controller's mean stays feasible. The joint-bound cost keeps plans off the position limits.
* the command (one step, :func:`limited_step`): exact, also braking-aware, so the state a command
  leads to always lies within every limit and can still stop before a position limit.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, cast

import numpy as np
import torch

from manicast.planner import _limited_step_kernel
from manicast.planner.costs.base import CostTerm, RolloutBatch

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Limits:
    """Joint limits ``(D,)`` as tensors on the planner's device (radians, seconds)."""

    q_min: torch.Tensor
    q_max: torch.Tensor
    v_max: torch.Tensor
    a_max: torch.Tensor

    @cached_property
    def host(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(q_min, q_max, v_max, a_max)`` as NumPy arrays of the tensors' dtype (made once; CPU views)."""
        tensors = (self.q_min, self.q_max, self.v_max, self.a_max)
        q_min, q_max, v_max, a_max = (t.detach().cpu().contiguous().numpy() for t in tensors)
        return q_min, q_max, v_max, a_max


@dataclass(frozen=True)
class ArmState:
    """The measured joint state the plans start from: each ``(D,)`` on the planner's device."""

    q: torch.Tensor
    qd: torch.Tensor
    qdd: torch.Tensor


def limited_step(
    q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor, dt: float, limits: Limits
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One exact semi-implicit Euler step that respects every limit (:func:`limited_step_torch`).

    For one joint vector ``(D,)`` of CPU tensors (the command of a control step) it runs as one
    compiled call where numba is installed (:mod:`manicast.planner._limited_step_kernel`: the
    same IEEE operations, with a correctly rounded square root where PyTorch's is not: the two
    agree to an ulp of the braking bound). Everything else goes through the torch reference.
    Arguments and results as :func:`limited_step_torch`.
    """
    if _limited_step_kernel.AVAILABLE and _one_cpu_vector(q, qd, qdd, limits):
        return _limited_step_compiled(q, qd, qdd, dt, limits)
    return limited_step_torch(q, qd, qdd, dt, limits)


def _one_cpu_vector(q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor, limits: Limits) -> bool:
    """Whether the compiled step applies: ``(D,)`` CPU float tensors of the limits' dtype, no autograd."""
    dtype = limits.a_max.dtype
    if dtype not in (torch.float32, torch.float64) or limits.a_max.device.type != "cpu":
        return False
    shape = limits.a_max.shape
    for t in (q, qd, qdd):
        if t.dtype != dtype or t.device.type != "cpu" or t.shape != shape or t.requires_grad:
            return False
    return True


def _limited_step_compiled(
    q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor, dt: float, limits: Limits
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`limited_step_torch` in one call of the compiled kernel (see :func:`limited_step`)."""
    lim = limits.host
    dtype = lim[0].dtype
    out = np.empty((3, lim[0].shape[0]), dtype=dtype)
    _limited_step_kernel.limited_step_into(
        q.numpy(), qd.numpy(), qdd.numpy(), _limited_step_kernel.step_scalars(dt, dtype), *lim, *out
    )
    t = torch.from_numpy(out)
    return t[0], t[1], t[2]


def limited_step_torch(
    q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor, dt: float, limits: Limits
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One exact semi-implicit Euler step that respects every limit: the reference, any device.

    The next velocity is the commanded one, clamped to (in this order) what still lets the joint
    stop before its position limits at full deceleration, the velocity limits, and what the
    acceleration limits can reach from ``qd`` in ``dt``. Then ``q' = q + qd' dt``.

    Whenever the start state itself is stoppable (as every state this function produces is),
    the result is consistent (``qd' = qd + qdd' dt``, ``q' = q + qd' dt``) and within all limits.
    From a state that cannot stop in time, every returned field is still within its limits (the
    position is clamped onto the limit), at the price of that consistency.

    Args:
        q: ``(..., D)`` positions, radians.
        qd: ``(..., D)`` velocities, rad/s.
        qdd: ``(..., D)`` commanded accelerations, rad/s^2.
        dt: step, seconds.
        limits: the joint limits.

    Returns:
        ``(q', qd', qdd')``: next position and velocity, and the acceleration applied.
    """
    a_max = limits.a_max
    room_up = torch.clamp(limits.q_max - q, min=0.0)
    room_down = torch.clamp(q - limits.q_min, min=0.0)
    # Largest v with q + v dt + v^2 / (2 a) <= q_max: still stoppable after this step.
    brake_up = a_max * (torch.sqrt(dt * dt + 2.0 * room_up / a_max) - dt)
    brake_down = a_max * (torch.sqrt(dt * dt + 2.0 * room_down / a_max) - dt)
    v_high = torch.minimum(brake_up, limits.v_max)
    v_low = torch.maximum(-brake_down, -limits.v_max)
    v = qd + torch.clamp(qdd, -a_max, a_max) * dt
    v = torch.minimum(torch.maximum(v, v_low), v_high)
    reach = a_max * dt
    v = torch.minimum(torch.maximum(v, qd - reach), qd + reach)
    v = torch.minimum(torch.maximum(v, -limits.v_max), limits.v_max)
    a = torch.clamp((v - qd) / dt, -a_max, a_max)
    q_next = torch.minimum(torch.maximum(q + v * dt, limits.q_min), limits.q_max)
    return q_next, v, a


class ArmRollout:
    """Integrates plans, runs the robot's kinematics and sums the weighted cost terms.

    Args:
        kinematics: the robot (:class:`manicast.robot.kinematics.FrankaKinematics` or anything
            with the same ``forward(q (K, H, D), with_manipulability, other_spheres)`` and
            ``sphere_radii (S,)``).
        limits: joint limits on the planner's device.
        durations: ``(H,)`` step durations, seconds.
        costs: the cost terms in summation order (disabled ones are skipped); the task terms
            come as one of them (:class:`~manicast.planner.costs.task.TaskTerms`).
    """

    def __init__(
        self,
        kinematics: Any,
        limits: Limits,
        durations: torch.Tensor,
        costs: Sequence[CostTerm],
    ):
        self.kinematics = kinematics
        self.limits = limits
        self.durations = durations
        self.times = torch.cumsum(durations, dim=0)
        self.costs = [c for c in costs if c.enabled]
        self.sphere_radii = kinematics.sphere_radii
        # Scene of the current control step, set by the MPC before each optimisation.
        self.human: Any = None
        self.goal: Any = None
        self.forecast: Any = None
        #: Each active term's weighted per-step cost ``(K, H)`` in the last call.
        self.last_terms: dict[str, torch.Tensor] = {}

    def set_scene(self, human: Any = None, goal: Any = None, forecast: Any = None) -> None:
        """What the next rollouts are scored against (human occupancy, goal, raw forecast)."""
        self.human, self.goal, self.forecast = human, goal, forecast

    def integrate(
        self, state: ArmState, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Joint states of K plans ``(K, H, D)`` each: positions, velocities, applied accels.

        Args:
            state: the start state.
            actions: ``(K, H, D)`` commanded accelerations, rad/s^2.
        """
        lim = self.limits
        dt = self.durations.view(1, -1, 1)
        acc = torch.maximum(torch.minimum(actions, lim.a_max), -lim.a_max)
        qd = state.qd + torch.cumsum(acc * dt, dim=1)
        qd = torch.maximum(torch.minimum(qd, lim.v_max), -lim.v_max)
        q = state.q + torch.cumsum(qd * dt, dim=1)
        q = torch.maximum(torch.minimum(q, lim.q_max), lim.q_min)
        previous = torch.cat([state.qd.expand(qd.shape[0], 1, -1), qd[:, :-1]], dim=1)
        applied = (qd - previous) / dt
        return q, qd, applied

    def _requests(self) -> tuple[bool, tuple[Any, ...]]:
        """What the active terms need from the kinematics: manipulability, more sphere models."""
        manipulability = any("manipulability" in t.requires for t in self.costs)
        # A term requiring "other_spheres" has a ``sphere_model`` (see CostTerm.requires).
        spheres = [cast(Any, t).sphere_model for t in self.costs if "other_spheres" in t.requires]
        models = {m.name: m for m in spheres}
        return manipulability, tuple(models.values())

    def batch(self, state: ArmState, actions: torch.Tensor) -> RolloutBatch:
        """Integrate and run the kinematics: the :class:`RolloutBatch` of ``actions (K, H, D)``."""
        q, qd, qdd = self.integrate(state, actions)
        manipulability, models = self._requests()
        # One sweep over the joints; (K, H, ...) views of the robot's batch-last storage.
        # q is a clamped integral of finite samples; checking it on a GPU would synchronise
        fk = self.kinematics.forward(
            q, with_manipulability=manipulability, other_spheres=models, validate=q.device.type == "cpu"
        )
        return RolloutBatch(
            q=q,
            qd=qd,
            qdd=qdd,
            durations=self.durations,
            times=self.times,
            # Costs read the pose many times: one contiguous copy beats strided reads.
            ee_position=fk.ee_pos.contiguous(),
            ee_rotation=fk.ee_rot.contiguous(),
            spheres=fk.spheres,
            sphere_radii=self.sphere_radii,
            manipulability=fk.manipulability,
            other_spheres=fk.other_spheres,
            human=self.human,
            goal=self.goal,
            forecast=self.forecast,
        )

    def evaluate(self, batch: RolloutBatch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Total per-step cost ``(K, H)`` and each active term's weighted share ``(K, H)``."""
        terms: dict[str, torch.Tensor] = {}
        for term in self.costs:
            if term.active(batch):
                terms[term.name] = term(batch)
        if not terms:
            return torch.zeros(batch.q.shape[:2], dtype=batch.q.dtype, device=batch.q.device), terms
        total = torch.stack(list(terms.values())).sum(dim=0) if len(terms) > 1 else next(iter(terms.values()))
        return total, terms

    def __call__(self, state: ArmState, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The controller's rollout: per-step costs ``(K, H)`` and the applied accelerations."""
        batch = self.batch(state, actions)
        total, self.last_terms = self.evaluate(batch)
        return total, batch.qdd
