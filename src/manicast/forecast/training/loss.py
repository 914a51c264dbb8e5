"""The training loss: the weighted mean per-joint L2 distance.

``sum_j w_j ||x_hat_j - x_j|| / sum_j w_j`` averaged over batch and frames. We normalise by
``sum_j w_j`` so that logged losses stay comparable mean distances in mm; the release multiplies the
error vectors by ``w_j`` and averages over joints (``sum_j w_j d_j / J``), the same objective up to a
constant factor (15/7 for wrist weight 5), which Adam is nearly blind to. Like the release, the loss is
taken in millimetres (:func:`~manicast.forecast.training.steps.train_step`), which sets the relative
strength of the weight decay.
"""

from __future__ import annotations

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
