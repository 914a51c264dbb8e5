"""One optimizer step, and the validation that picks the best epoch.

**Validation** (best checkpoint). The same objective on the validation split, under the same mixture:
``(1 - f) L(val) + f L(val transitions)`` (:func:`objective`); the release validated fine-tuning on
all plus transition windows. The best epoch by this loss is ``best.pt``; ``last.pt`` is the final epoch.
Validation measures positions only (the weighted mean per-joint distance), whatever velocity term or
per-step weights the training loss has (``TrainConfig.velocity_weight``, ``step_ramp``): epochs are
compared on the forecast's error, not on the training objective.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch
from torch import nn

from manicast.forecast.training.distributed import DistContext, all_sum
from manicast.forecast.training.loss import forecast_loss, per_window_weighted_error
from manicast.skeleton import WRIST_INDICES

_MM = 1000.0


def train_step(
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    history: torch.Tensor,
    future: torch.Tensor,
    weights: torch.Tensor,
    clip_grad_norm: float | None,
    waist: torch.Tensor | None = None,
    velocity_weight: float = 0.0,
    step_ramp: float = 0.0,
) -> torch.Tensor:
    """One optimizer step on a batch (the step ``train`` and ``measure_train_throughput`` run).

    Args:
        model: the forecaster (or its DDP wrapper), in train mode.
        optimizer: its optimizer.
        history: ``(B, T_hist, J, 3)`` observed positions in metres.
        future: ``(B, T_fut, J, 3)`` recorded future positions in metres.
        weights: ``(J,)`` joint weights.
        clip_grad_norm: max gradient norm, or None.
        waist: ``(B, T_hist, 3)`` the waist's observed positions in metres, for a model that takes
            them (``needs_waist``); ``None``: the model is called on the history alone.
        velocity_weight: weight of the loss's displacement-error term
            (:func:`~manicast.forecast.training.loss.forecast_loss`); 0: none.
        step_ramp: slope of the loss's per-step weights in ``[-1, 1]``; 0: uniform.

    Returns:
        The detached scalar loss in millimetres (both options 0: the weighted mean per-joint error).
    """
    pred = _forward(model, history, waist)
    loss = forecast_loss(pred, future, weights, velocity_weight, step_ramp) * _MM
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if clip_grad_norm is not None:
        nn.utils.clip_grad_norm_(model.parameters(), clip_grad_norm)
    optimizer.step()
    return loss.detach()


@torch.no_grad()
def validate(
    model: nn.Module,
    history: torch.Tensor,
    future: torch.Tensor,
    is_transition: torch.Tensor,
    weights: torch.Tensor,
    batch_size: int,
    ctx: DistContext,
    waist: torch.Tensor | None = None,
) -> dict[str, float]:
    """Mean errors in mm over all and over transition windows (this rank's shard, summed over ranks).

    ``model`` must be the bare module, not its DDP wrapper: shards may differ in chunk count, and the
    wrapper's buffer broadcast is a collective every rank would have to join.

    Args:
        model: the forecaster (put in eval mode for the pass, back in train mode after).
        history: ``(N, T_hist, J, 3)`` validation histories in metres.
        future: ``(N, T_fut, J, 3)`` their recorded futures in metres.
        is_transition: ``(N,)`` bool transition mask.
        weights: ``(J,)`` the run's joint weights.
        batch_size: windows per forward pass.
        ctx: the distributed context.
        waist: ``(N, T_hist, 3)`` the validation windows' waist histories in metres, for a model
            that takes them; ``None``: the history alone.

    Returns:
        ``n``, ``n_transition`` and, in mm, ``loss_all``, ``mpjpe``, ``wrist`` and their
        ``*_transition`` counterparts (NaN without transition windows).
    """
    model.eval()
    index = torch.arange(ctx.rank, history.shape[0], ctx.world_size, device=history.device)
    ones = torch.ones_like(weights)
    wrist = torch.zeros_like(weights)
    wrist[list(WRIST_INDICES)] = 1.0
    sums = torch.zeros(8, dtype=torch.float64, device=history.device)
    for chunk in index.split(batch_size):
        pred = _forward(model, history[chunk], None if waist is None else waist[chunk])
        target = future[chunk]
        tr = is_transition[chunk].to(torch.float64)
        errors = [
            per_window_weighted_error(pred, target, w).to(torch.float64) for w in (weights, ones, wrist)
        ]
        sums[0] += chunk.numel()
        sums[1] += tr.sum()
        for k, e in enumerate(errors):
            sums[2 + k] += e.sum()
            sums[5 + k] += (e * tr).sum()
    n, n_tr, *rest = all_sum(sums.tolist(), ctx)
    out = {
        "n": n,
        "n_transition": n_tr,
        "loss_all": rest[0] / max(n, 1) * _MM,
        "mpjpe": rest[1] / max(n, 1) * _MM,
        "wrist": rest[2] / max(n, 1) * _MM,
        "loss_transition": rest[3] / n_tr * _MM if n_tr else math.nan,
        "mpjpe_transition": rest[4] / n_tr * _MM if n_tr else math.nan,
        "wrist_transition": rest[5] / n_tr * _MM if n_tr else math.nan,
    }
    model.train()
    return out


def _forward(model: nn.Module, history: torch.Tensor, waist: torch.Tensor | None) -> torch.Tensor:
    """``model(history)``, or ``model(history, waist)`` when a waist history is given."""
    return model(history) if waist is None else model(history, waist)


def objective(val: Mapping[str, float], transition_fraction: float) -> float:
    """The validation loss in mm: ``(1 - f) L(val) + f L(val transitions)`` (``L(val)`` without any)."""
    if transition_fraction == 0 or not val["n_transition"]:
        return val["loss_all"]
    return (1.0 - transition_fraction) * val["loss_all"] + transition_fraction * val["loss_transition"]
