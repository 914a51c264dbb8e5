"""Model Predictive Path Integral control (MPPI), STORM-style, knowing nothing about robots.

The controller keeps a Gaussian over action sequences: a mean ``(H, D)`` and a diagonal
standard deviation ``(D,)``. Every iteration it samples particles (noisy sequences from
:class:`~manicast.planner.sampling.NoiseSampler`, plus the mean itself, the previous best and a
few zero-action sequences), asks an injected rollout for their per-step costs, and moves the mean
to the softmax-weighted average of the particles (temperature ``beta``, step size
``step_size_mean``); the variance follows the weighted spread. Between control steps the mean is
shifted one step ahead (warm start), the last step repeated.

The rollout is any callable ``rollout(state, actions (K, H, D)) -> costs (K, H)``. It may also
return ``(costs, actions)`` with the actions it actually applied (after clamping to state limits);
the update then averages those, so the mean stays feasible.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from manicast.device import resolve_device
from manicast.planner.config import MPPIConfig, SamplingConfig
from manicast.planner.sampling import NoiseSampler

logger = logging.getLogger(__name__)

#: ``rollout(state, actions (K, H, D)) -> costs (K, H)`` or ``(costs, applied actions)``.
RolloutFn = Callable[[Any, torch.Tensor], "torch.Tensor | tuple[torch.Tensor, torch.Tensor]"]


@dataclass(frozen=True)
class MPPIStep:
    """What one :meth:`MPPI.optimize` call found (last iteration).

    Attributes:
        actions: ``(H, D)`` the new mean action sequence, within the action bounds.
        best_actions: ``(H, D)`` the lowest-cost particle.
        best_cost: discounted cost of the best particle (inf when every particle was invalid).
        mean_cost: discounted cost of the mean particle of the last iteration.
        costs: ``(K,)`` discounted cost of every particle (non-finite ones as inf).
        updated: False when every particle cost was non-finite and the mean was kept.
    """

    actions: torch.Tensor
    best_actions: torch.Tensor
    best_cost: float
    mean_cost: float
    costs: torch.Tensor
    updated: bool


@dataclass(frozen=True)
class MPPIStepTensors:
    """:class:`MPPIStep` as tensors on the controller's device (:meth:`MPPI.optimize_tensors`).

    Attributes:
        actions: ``(H, D)`` the new mean action sequence.
        best_actions: ``(H, D)`` the lowest-cost particle.
        best_cost: ``()`` its discounted cost (inf when every particle was invalid).
        mean_cost: ``()`` discounted cost of the mean particle of the last iteration.
        costs: ``(K,)`` discounted cost of every particle (non-finite ones as inf).
        best: ``()`` index of the best particle.
        updated: ``()`` bool, False when every particle cost was non-finite and the plan kept.
    """

    actions: torch.Tensor
    best_actions: torch.Tensor
    best_cost: torch.Tensor
    mean_cost: torch.Tensor
    costs: torch.Tensor
    best: torch.Tensor
    updated: torch.Tensor


class MPPI:
    """Sampling-based MPC over open-loop action sequences (see the module docstring)."""

    def __init__(
        self,
        config: MPPIConfig,
        action_low: torch.Tensor,
        action_high: torch.Tensor,
        rollout: RolloutFn,
        sampling: SamplingConfig | None = None,
        device: str | torch.device | None = "auto",
        dtype: torch.dtype = torch.float32,
    ):
        """Build the controller.

        Args:
            config: controller options.
            action_low: ``(D,)`` lower bound of every action.
            action_high: ``(D,)`` upper bound, > ``action_low``.
            rollout: the injected rollout (see the module docstring).
            sampling: noise options (default :class:`SamplingConfig`).
            device: ``"auto"`` (GPU if present), ``"cpu"``, ``"cuda"``, ...
            dtype: float dtype of every tensor.
        """
        self.config = config
        self.device = resolve_device(device)
        self.dtype = dtype
        low = torch.as_tensor(action_low, dtype=dtype, device=self.device).reshape(-1)
        high = torch.as_tensor(action_high, dtype=dtype, device=self.device).reshape(-1)
        if low.shape != high.shape or not bool(torch.all(high > low)):
            raise ValueError(
                f"MPPI: action_high must exceed action_low element-wise, with the same shape "
                f"(got low={low.tolist()}, high={high.tolist()})"
            )
        if not bool(torch.all(torch.isfinite(low) & torch.isfinite(high))):
            raise ValueError(f"MPPI: action bounds must be finite (low={low.tolist()}, high={high.tolist()})")
        self.action_low, self.action_high = low, high
        self.dof = low.numel()
        self.horizon = config.horizon
        self._half_range = 0.5 * (high - low)
        self._rollout = rollout
        self.sampler = NoiseSampler(
            sampling or SamplingConfig(),
            config.num_noisy,
            config.horizon,
            self.dof,
            config.seed,
            self.device,
            dtype,
        )
        steps = torch.arange(config.horizon, dtype=dtype, device=self.device)
        #: ``(H,)`` discount of each step's cost, ``gamma ** h``.
        self.discount = torch.pow(torch.as_tensor(config.gamma, dtype=dtype), steps.cpu()).to(self.device)
        self._zero_seq = torch.zeros(
            config.num_null, config.horizon, self.dof, dtype=dtype, device=self.device
        ).clamp(low, high)
        self.reset()

    # ------------------------------------------------------------------ distribution state
    def reset(self) -> None:
        """Forget the warm start: zero mean (clamped into bounds), initial variance, step 0."""
        zero = torch.zeros(self.horizon, self.dof, dtype=self.dtype, device=self.device)
        self.mean_actions = zero.clamp(self.action_low, self.action_high)
        self.best_actions = self.mean_actions.clone()
        self.std = self.config.init_std * self._half_range.clone()
        self.num_steps = 0
        self.sampler.reset()
        self.last: MPPIStep | None = None

    def continue_from(self, other: MPPI) -> None:
        """Take over ``other``'s warm start: another size of the same controller, mid-run.

        The mean and best plans (cut to this horizon, or held / zero-extended as :meth:`shift`
        extends them), the sampling spread and the step count; the sampler keeps its own stream.

        Raises:
            ValueError: when the two control different numbers of joints.
        """
        if other.dof != self.dof:
            raise ValueError(f"MPPI.continue_from: {other.dof} joints, this controller has {self.dof}")
        for name in ("mean_actions", "best_actions"):
            seq = getattr(other, name).to(device=self.device, dtype=self.dtype)[: self.horizon]
            if seq.shape[0] < self.horizon:
                pad = self.horizon - seq.shape[0]
                tail = seq[-1:] if self.config.base_action == "repeat" else torch.zeros_like(seq[-1:])
                seq = torch.cat([seq, tail.expand(pad, -1)], dim=0)
            setattr(self, name, seq.clamp(self.action_low, self.action_high).clone())
        self.std = other.std.to(device=self.device, dtype=self.dtype).clone()
        self.num_steps = other.num_steps
        self.last = None

    def shift(self, steps: int = 1) -> None:
        """Move the plan ``steps`` control steps ahead (warm start of the next step)."""
        if steps <= 0:
            return
        steps = min(steps, self.horizon)
        for name in ("mean_actions", "best_actions"):
            seq = getattr(self, name).roll(-steps, dims=0)
            if self.config.base_action == "repeat":
                seq[-steps:] = seq[-steps - 1] if steps < self.horizon else seq[-1]
            else:
                seq[-steps:] = 0.0
            setattr(self, name, seq.clamp(self.action_low, self.action_high))
        if self.config.update_cov and self.config.kappa > 0.0:
            var = self.std.square() + self.config.kappa * self._half_range.square()
            self.std = var.sqrt()

    # ------------------------------------------------------------------ one control step
    def sample(self) -> torch.Tensor:
        """Particles ``(K, H, D)``: noisy ones, then the mean, the previous best, zero actions."""
        noise = self.sampler.sample()
        noisy = self.mean_actions.unsqueeze(0) + noise * self.std
        special = [self.mean_actions.unsqueeze(0), self.best_actions.unsqueeze(0), self._zero_seq]
        particles = torch.cat([noisy, *special], dim=0)
        return torch.maximum(torch.minimum(particles, self.action_high), self.action_low)

    def optimize(self, state: Any, shift_steps: int = 1) -> MPPIStep:
        """Improve the plan from ``state`` and return it.

        Args:
            state: passed unchanged to the rollout.
            shift_steps: control steps since the previous call (0: refine the same plan). The
                first call after :meth:`reset` never shifts.

        Returns:
            The :class:`MPPIStep`; its ``actions[0]`` is the action to apply now.
        """
        step = self.optimize_tensors(state, shift_steps)
        best_cost, mean_cost = float(step.best_cost), float(step.mean_cost)
        updated = best_cost != float("inf")
        if not updated:
            logger.warning("MPPI: every particle cost is non-finite; keeping the previous plan")
        out = MPPIStep(step.actions, step.best_actions, best_cost, mean_cost, step.costs, updated=updated)
        self.last = out
        return out

    def optimize_tensors(self, state: Any, shift_steps: int = 1) -> MPPIStepTensors:
        """:meth:`optimize` without leaving the device: every result stays a tensor.

        Nothing here synchronises with the host (no ``float()``, no data-dependent branch), so
        on a GPU the whole step is queued at once and its results can be fetched in one copy.
        When every particle is non-finite the plan is kept (``updated`` False), as in
        :meth:`optimize`, by selection instead of a branch.
        """
        if self.num_steps > 0:
            self.shift(shift_steps)
        step = self._iterate(state)
        for _ in range(self.config.n_iters - 1):
            step = self._iterate(state)
        self.num_steps += 1
        return step

    def _iterate(self, state: Any) -> MPPIStepTensors:
        particles = self.sample()
        out = self._rollout(state, particles)
        costs, applied = out if isinstance(out, tuple) else (out, particles)
        k, h = particles.shape[:2]
        if costs.shape != (k, h):
            raise ValueError(
                f"MPPI: rollout returned costs of shape {tuple(costs.shape)}, expected (K, H) = ({k}, {h})"
            )
        total = (costs * self.discount).sum(dim=1)
        total = torch.where(torch.isfinite(total), total, torch.full_like(total, float("inf")))
        best = torch.argmin(total).reshape(1)
        best_cost = total.index_select(0, best)[0]
        mean_cost = total[self.config.num_noisy]
        updated = torch.isfinite(best_cost)
        # Every particle non-finite: the weights below are NaN and every update is deselected.
        weights = torch.softmax(-(total - best_cost) / self.config.beta, dim=0)
        weighted_mean = torch.einsum("k,khd->hd", weights, applied)
        alpha = self.config.step_size_mean
        mean = ((1.0 - alpha) * self.mean_actions + alpha * weighted_mean).clamp(
            self.action_low, self.action_high
        )
        self.mean_actions = torch.where(updated, mean, self.mean_actions)
        self.best_actions = torch.where(updated, applied.index_select(0, best)[0], self.best_actions)
        if self.config.update_cov:
            spread = torch.einsum("k,khd->d", weights, (applied - mean).square())
            beta_c = self.config.step_size_cov
            var = (1.0 - beta_c) * self.std.square() + beta_c * spread / self.horizon
            floor = (self.config.min_std * self._half_range).square()
            self.std = torch.where(updated, torch.maximum(var, floor).sqrt(), self.std)
        return MPPIStepTensors(
            self.mean_actions.clone(),
            self.best_actions.clone(),
            best_cost,
            mean_cost,
            total,
            best[0],
            updated,
        )
