"""The training loss: the weighted mean per-joint L2 distance.

``sum_j w_j ||x_hat_j - x_j|| / sum_j w_j`` averaged over batch and frames. We normalise by
``sum_j w_j`` so that logged losses stay comparable mean distances in mm; the release multiplies the
error vectors by ``w_j`` and averages over joints (``sum_j w_j d_j / J``), the same objective up to a
constant factor (15/7 for wrist weight 5), which Adam is nearly blind to. Like the release, the loss is
taken in millimetres (:func:`~manicast.forecast.training.steps.train_step`), which sets the relative
strength of the weight decay.

**Options** (:func:`forecast_loss`; ``TrainConfig.velocity_weight`` and ``TrainConfig.step_ramp``, both
0 by default, which is :func:`weighted_mpjpe` itself, bit for bit):

* a *velocity term*: ``velocity_weight`` times the same weighted mean L2 distance between the forecast's
  and the truth's frame-to-frame displacements, the first being the step from the last observed frame
  to the first forecast frame. The last observed frame is common to both, so that first displacement
  error is the first frame's position error: the term needs no history.
* *per-step weights*: a linear ramp over the horizon, ``w_t = 1 + r (2 t / (T - 1) - 1)`` for forecast
  frames ``t = 0 .. T - 1`` with ``r = step_ramp`` in ``[-1, 1]``: ``r > 0`` weighs the horizon's end
  more (``r = 1``: 0 at the first frame, 2 at the last), ``r < 0`` its start. The weights have mean 1,
  so the loss stays a mean distance (of a forecast whose error is the same at every frame, whatever
  ``r``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from manicast.skeleton import FORECAST_JOINTS, WRIST_INDICES


def joint_weights(wrist_weight: float = 1.0, joints: Sequence[str] = FORECAST_JOINTS) -> torch.Tensor:
    """``(J,)`` float32 loss weights: ``wrist_weight`` at the wrists, 1 elsewhere."""
    weights = torch.ones(len(joints), dtype=torch.float32)
    if tuple(joints) == FORECAST_JOINTS:
        weights[list(WRIST_INDICES)] = float(wrist_weight)
    elif wrist_weight != 1.0:
        raise ValueError(f"wrist weights need the forecast joints {FORECAST_JOINTS} (got {tuple(joints)})")
    return weights


def per_window_weighted_error(
    pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor
) -> torch.Tensor:
    """Weighted mean per-joint L2 distance of each window.

    Args:
        pred: ``(B, T_fut, J, 3)`` forecast positions in metres.
        target: ``(B, T_fut, J, 3)`` recorded positions in metres.
        weights: ``(J,)`` joint weights.

    Returns:
        ``(B,)`` ``mean_t sum_j w_j ||pred - target|| / sum_j w_j``, in metres.
    """
    distance = torch.linalg.vector_norm(pred - target, dim=-1)  # (B, T, J)
    return (distance * weights).sum(dim=-1).mean(dim=-1) / weights.sum()


def weighted_mpjpe(pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """The training loss: batch mean of :func:`per_window_weighted_error`, in metres (scalar)."""
    return per_window_weighted_error(pred, target, weights).mean()


def step_weights(horizon: int, ramp: float) -> torch.Tensor:
    """``(T_fut,)`` float32 per-step loss weights of mean 1: ``1 + ramp (2 t / (T_fut - 1) - 1)``.

    Args:
        horizon: forecast frames ``T_fut`` (>= 1; one frame gets weight 1 whatever ``ramp``).
        ramp: slope in ``[-1, 1]``; positive weighs the horizon's end more, negative its start.

    Raises:
        ValueError: ``horizon`` < 1 or ``ramp`` outside ``[-1, 1]`` (or not finite).
    """
    if horizon < 1:
        raise ValueError(f"step_weights: horizon must be >= 1 frame (got {horizon!r})")
    if not (math.isfinite(ramp) and -1.0 <= ramp <= 1.0):
        raise ValueError(f"step_weights: ramp must be in [-1, 1] (got {ramp!r})")
    if horizon == 1:
        return torch.ones(1, dtype=torch.float32)
    position = torch.arange(horizon, dtype=torch.float64) * (2.0 / (horizon - 1)) - 1.0  # -1 .. 1
    return (1.0 + float(ramp) * position).to(torch.float32)


def per_window_forecast_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    weights: torch.Tensor,
    velocity_weight: float = 0.0,
    step_ramp: float = 0.0,
) -> torch.Tensor:
    """The training loss of each window, with the options of the module docstring.

    Args:
        pred: ``(B, T_fut, J, 3)`` forecast positions in metres.
        target: ``(B, T_fut, J, 3)`` recorded positions in metres (same local frame as ``pred``).
        weights: ``(J,)`` joint weights.
        velocity_weight: weight (>= 0) of the displacement error per model frame; 0: none.
        step_ramp: slope of the per-step weights (:func:`step_weights`) in ``[-1, 1]``; 0: uniform.

    Returns:
        ``(B,)`` in metres: ``mean_t s_t sum_j w_j (||e_tj|| + velocity_weight ||e_tj - e_(t-1)j||) /
        sum_j w_j`` with ``e = pred - target``, ``e_(-1) = 0`` and ``s`` the step weights. With both
        options 0 it is :func:`per_window_weighted_error` (the same operations).

    Raises:
        ValueError: ``velocity_weight`` < 0 or ``step_ramp`` outside ``[-1, 1]`` (or not finite).
    """
    if not (math.isfinite(velocity_weight) and velocity_weight >= 0.0):
        raise ValueError(f"velocity_weight must be >= 0 (got {velocity_weight!r})")
    if not (math.isfinite(step_ramp) and -1.0 <= step_ramp <= 1.0):
        raise ValueError(f"step_ramp must be in [-1, 1] (got {step_ramp!r})")
    if velocity_weight == 0.0 and step_ramp == 0.0:
        return per_window_weighted_error(pred, target, weights)
    error = pred - target
    distance = torch.linalg.vector_norm(error, dim=-1)  # (B, T, J)
    if velocity_weight > 0.0:
        # Displacement errors; the first step starts from the last observed frame, common to both.
        step_error = torch.diff(error, dim=1, prepend=torch.zeros_like(error[:, :1]))
        distance = distance + velocity_weight * torch.linalg.vector_norm(step_error, dim=-1)
    per_step = (distance * weights).sum(dim=-1) / weights.sum()  # (B, T)
    if step_ramp != 0.0:
        per_step = per_step * step_weights(per_step.shape[1], step_ramp).to(per_step.device)
    return per_step.mean(dim=-1)


def forecast_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    weights: torch.Tensor,
    velocity_weight: float = 0.0,
    step_ramp: float = 0.0,
) -> torch.Tensor:
    """Batch mean of :func:`per_window_forecast_loss`, in metres (scalar).

    Both options 0 is :func:`weighted_mpjpe` itself (the default training loss, bit for bit).
    """
    if velocity_weight == 0.0 and step_ramp == 0.0:
        return weighted_mpjpe(pred, target, weights)
    return per_window_forecast_loss(pred, target, weights, velocity_weight, step_ramp).mean()
