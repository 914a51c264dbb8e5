"""How fast the real training step runs, in windows per second (for ``manicast bench forecast``)."""

from __future__ import annotations

import time

import torch
from torch import nn

from manicast.forecast.checkpoint import get_architecture, network_shape
from manicast.forecast.training.config import PAPER_ARCHITECTURE
from manicast.forecast.training.loss import joint_weights
from manicast.forecast.training.steps import train_step
from manicast.skeleton import FORECAST_JOINTS


def measure_train_throughput(
    model: nn.Module | None = None,
    batch_size: int = 256,
    steps: int = 20,
    warmup: int = 3,
    num_windows: int = 4096,
    device: str | torch.device = "cpu",
    seed: int = 0,
    architecture: str = PAPER_ARCHITECTURE,
) -> float:
    """Training throughput of the real training step, in windows per second.

    Runs ``warmup`` untimed then ``steps`` timed optimizer steps (index a pre-stacked window tensor,
    forward, weighted loss, backward, Adam) on random windows of realistic scale. The model is trained in
    place; pass a copy to keep yours.

    Args:
        model: the forecaster; default: a fresh model of ``architecture`` with its default config.
        batch_size: windows per step.
        steps: timed steps.
        warmup: untimed steps first.
        num_windows: windows in the pre-stacked pool.
        device: where to run.
        seed: seed of the random windows and batches.
        architecture: registered architecture name built when ``model`` is None (the paper's STS-GCN).

    Returns:
        Windows per second.

    Raises:
        ValueError: for ``steps`` or ``batch_size`` below 1, an unknown architecture, or a model without
            a ``config`` giving ``joints``, ``history`` and ``horizon``.
    """
    if steps < 1 or batch_size < 1:
        raise ValueError(f"steps and batch_size must be >= 1 (got {steps}, {batch_size})")
    device = torch.device(device)
    generator = torch.Generator().manual_seed(seed)
    model = (model if model is not None else get_architecture(architecture).build()).to(device).train()
    config = network_shape(model)
    j = config.joints
    history = (torch.randn(num_windows, config.history, j, 3, generator=generator) * 0.3).to(device)
    future = (torch.randn(num_windows, config.horizon, j, 3, generator=generator) * 0.3).to(device)
    # A network that takes the waist's history (MLPConfig.waist_input) gets a random one too.
    waist = (
        (torch.randn(num_windows, config.history, 3, generator=generator) * 0.1).to(device)
        if getattr(model, "needs_waist", False)
        else None
    )
    weights = joint_weights(1.0, FORECAST_JOINTS if j == len(FORECAST_JOINTS) else tuple(map(str, range(j))))
    weights = weights.to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4, weight_decay=1e-5)
    batches = torch.randint(0, num_windows, (warmup + steps, batch_size), generator=generator).to(device)

    def run(k: int) -> None:
        idx = batches[k]
        train_step(
            model, optimizer, history[idx], future[idx], weights, None, None if waist is None else waist[idx]
        )

    for k in range(warmup):
        run(k)
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    t0 = time.perf_counter()
    for k in range(warmup, warmup + steps):
        run(k)
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return steps * batch_size / (time.perf_counter() - t0)
